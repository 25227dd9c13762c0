//! The manifests against the code: the library a game links (`--no-default-features`) pulls
//! in no async runtime, command line, progress bars, plotting or log subscriber; the binary
//! and the C library say which features they need; and every dependency a manifest declares
//! is used by its crate's code. Read with the `toml` crate (`cargo metadata` takes seconds);
//! `.ci/run` also builds the library without its default features.

use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn manifest(rel: &str) -> toml::Table {
    let path = root().join(rel);
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{rel}: {e}"));
    text.parse()
        .unwrap_or_else(|e| panic!("{rel} is not TOML: {e}"))
}

fn table<'a>(t: &'a toml::Table, key: &str) -> &'a toml::Table {
    t.get(key)
        .and_then(toml::Value::as_table)
        .unwrap_or_else(|| panic!("no [{key}]"))
}

fn strings(v: &toml::Value) -> Vec<&str> {
    v.as_array()
        .expect("an array")
        .iter()
        .map(|s| s.as_str().expect("a string"))
        .collect()
}

/// The features that switch on `dep:NAME`, directly.
fn enabling<'a>(features: &'a toml::Table, name: &str) -> Vec<&'a str> {
    let dep = format!("dep:{name}");
    features
        .iter()
        .filter(|(_, v)| strings(v).contains(&dep.as_str()))
        .map(|(k, _)| k.as_str())
        .collect()
}

/// What only the daemon and the command line need.
const HEAVY: [&str; 5] = [
    "tokio",
    "clap",
    "indicatif",
    "plotters",
    "tracing-subscriber",
];

#[test]
fn the_library_without_default_features_leaves_out_the_daemon_and_cli_dependencies() {
    let m = manifest("Cargo.toml");
    let deps = table(&m, "dependencies");
    let features = table(&m, "features");
    assert_eq!(strings(&features["default"]), ["cli"]);
    assert!(strings(&features["cli"]).contains(&"daemon"));
    for name in HEAVY {
        let d = deps[name]
            .as_table()
            .unwrap_or_else(|| panic!("{name}: a table"));
        assert_eq!(
            d.get("optional").and_then(toml::Value::as_bool),
            Some(true),
            "{name} must be optional"
        );
        let by = enabling(features, name);
        assert!(
            !by.is_empty() && by.iter().all(|f| ["daemon", "cli"].contains(f)),
            "{name} is switched on by {by:?}, not by `daemon` or `cli`"
        );
    }
    // The engine's clap derives follow the root's `cli`.
    let engine = manifest("engine/Cargo.toml");
    assert_eq!(
        table(&engine, "dependencies")["clap"].get("optional"),
        Some(&toml::Value::Boolean(true))
    );
    assert!(strings(&features["cli"]).contains(&"motionwarp-engine/clap"));
    // The binary and the tests that run it need the command line.
    let bins = m["bin"].as_array().unwrap();
    assert!(bins
        .iter()
        .all(|b| strings(&b["required-features"]) == ["cli"]));
}

#[test]
fn the_c_library_links_the_library_without_its_default_features() {
    let capi = manifest("capi/Cargo.toml");
    let mw = table(&capi, "dependencies")["mw"].as_table().unwrap();
    assert_eq!(mw["package"].as_str(), Some("motionwarp"));
    assert_eq!(
        mw.get("default-features"),
        Some(&toml::Value::Boolean(false))
    );
    assert!(mw.get("features").is_none(), "{mw:?}");
}

/// Every `.rs` file under `dir`, read.
fn sources(dir: &Path, out: &mut String) {
    for entry in std::fs::read_dir(dir).unwrap() {
        let p = entry.unwrap().path();
        if p.is_dir() {
            sources(&p, out);
        } else if p.extension().is_some_and(|e| e == "rs") {
            out.push_str(&std::fs::read_to_string(&p).unwrap());
            out.push('\n');
        }
    }
}

#[test]
fn every_declared_dependency_is_used_by_its_crate() {
    for (manifest_path, src) in [
        ("Cargo.toml", "src"),
        ("engine/Cargo.toml", "engine/src"),
        ("capi/Cargo.toml", "capi/src"),
    ] {
        let m = manifest(manifest_path);
        let mut code = String::new();
        sources(&root().join(src), &mut code);
        // A renamed dependency (`mw`) is used under its key.
        for name in table(&m, "dependencies").keys() {
            let ident = name.replace('-', "_");
            let used =
                code.contains(&format!("{ident}::")) || code.contains(&format!("use {ident}"));
            assert!(
                used,
                "{manifest_path} declares {name}, which {src}/ never uses"
            );
        }
    }
}

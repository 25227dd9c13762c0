//! The documentation against the program: the README's tour runs as written, every flag a
//! page names exists in that subcommand's `--help` and every flag of `--help` is in
//! docs/cli.md, every relative link resolves, and ARCHITECTURE.md names every module.

use crate::common::cli::stdout_of;
use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::Command;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn read(rel: &str) -> String {
    std::fs::read_to_string(root().join(rel)).unwrap_or_else(|e| panic!("{rel}: {e}"))
}

/// The user-facing pages: the README, the top-level guides and everything under docs/.
fn pages() -> Vec<String> {
    let mut v: Vec<String> = [
        "README.md",
        "ARCHITECTURE.md",
        "CONTRIBUTING.md",
        "CHANGELOG.md",
    ]
    .iter()
    .filter(|p| root().join(p).exists())
    .map(|p| p.to_string())
    .collect();
    let mut docs: Vec<String> = std::fs::read_dir(root().join("docs"))
        .expect("docs/")
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".md"))
        .map(|n| format!("docs/{n}"))
        .collect();
    docs.sort();
    v.extend(docs);
    v
}

fn help(sub: &[&str]) -> String {
    let out = Command::new(env!("CARGO_BIN_EXE_motionwarp"))
        .args(sub)
        .arg("--help")
        .output()
        .expect("running motionwarp --help");
    assert!(out.status.success(), "motionwarp {sub:?} --help failed");
    String::from_utf8(out.stdout).unwrap()
}

/// The long flags `--help` lists (each option line starts with `-x, --name` or `--name`).
fn help_flags(sub: &[&str]) -> BTreeSet<String> {
    help(sub)
        .lines()
        .filter_map(|l| {
            let t = l.trim_start();
            let t = t
                .strip_prefix('-')
                .filter(|r| r.len() > 2 && r.as_bytes()[1] == b',')
                .map(|r| r[2..].trim_start())
                .unwrap_or(t);
            t.strip_prefix("--").map(|r| {
                let name: String = r
                    .chars()
                    .take_while(|c| c.is_ascii_alphanumeric() || *c == '-')
                    .collect();
                format!("--{name}")
            })
        })
        .filter(|f| f != "--help" && f != "--version")
        .collect()
}

/// Every `--flag` token in `text`.
fn flags_in(text: &str) -> BTreeSet<String> {
    let b = text.as_bytes();
    let mut out = BTreeSet::new();
    let mut i = 0;
    while i + 2 < b.len() {
        let starts = b[i] == b'-'
            && b[i + 1] == b'-'
            && (i == 0 || (!b[i - 1].is_ascii_alphanumeric() && b[i - 1] != b'-'));
        if starts && b[i + 2].is_ascii_lowercase() {
            let mut j = i + 2;
            while j < b.len() && (b[j].is_ascii_alphanumeric() || b[j] == b'-') {
                j += 1;
            }
            out.insert(text[i..j].trim_end_matches('-').to_string());
            i = j;
        } else {
            i += 1;
        }
    }
    out
}

/// The subcommand names a `--help` lists under `Commands:` (none for a leaf command).
fn commands_in_help(path: &[String]) -> Vec<String> {
    let args: Vec<&str> = path.iter().map(String::as_str).collect();
    help(&args)
        .split("Commands:\n")
        .nth(1)
        .map(|list| {
            list.lines()
                .take_while(|l| l.starts_with("  "))
                .filter_map(|l| l.split_whitespace().next())
                .filter(|c| *c != "help")
                .map(str::to_string)
                .collect()
        })
        .unwrap_or_default()
}

/// Every subcommand with flags of its own, read from `motionwarp --help` (and one level
/// down, as `bench warp`), so a new subcommand is checked without editing this test.
fn subcommands() -> Vec<Vec<String>> {
    let mut out = Vec::new();
    for top in commands_in_help(&[]) {
        let children = commands_in_help(std::slice::from_ref(&top));
        if children.is_empty() {
            out.push(vec![top]);
        } else {
            out.extend(children.into_iter().map(|c| vec![top.clone(), c]));
        }
    }
    assert!(
        out.len() >= 8,
        "too few subcommands found in --help: {out:?}"
    );
    out
}

/// The subcommand a command line runs: `motionwarp bench stream …` → `["bench", "stream"]`.
fn subcommand_of(subs: &[Vec<String>], words: &[&str]) -> Option<Vec<String>> {
    subs.iter()
        .filter(|s| words.len() >= s.len() && s.iter().zip(words).all(|(a, b)| a == b))
        .max_by_key(|s| s.len())
        .cloned()
}

/// The section of docs/cli.md about one subcommand: from its heading to the next heading
/// of the same or a higher level.
fn cli_section<'a>(cli: &'a str, sub: &[&str]) -> &'a str {
    let title = format!("`motionwarp {}`", sub.join(" "));
    let level = if sub.len() == 1 { "## " } else { "### " };
    let start = cli
        .find(&format!("\n{level}{title}\n"))
        .unwrap_or_else(|| panic!("docs/cli.md has no heading `{level}{title}`"));
    let body = &cli[start + 1..];
    let body_start = body.find('\n').unwrap() + 1;
    let end = body[body_start..]
        .find("\n## ")
        .into_iter()
        .chain(body[body_start..].find("\n### "))
        .min()
        .map_or(body.len(), |e| body_start + e);
    &body[..end]
}

#[test]
fn cli_reference_lists_exactly_the_flags_of_help() {
    let cli = read("docs/cli.md");
    for sub in subcommands() {
        let sub: Vec<&str> = sub.iter().map(String::as_str).collect();
        let sub = sub.as_slice();
        let want = help_flags(sub);
        let section = cli_section(&cli, sub);
        let mut have = flags_in(section);
        have.remove("--help");
        let missing: Vec<_> = want.difference(&have).collect();
        let unknown: Vec<_> = have.difference(&want).collect();
        assert!(
            missing.is_empty() && unknown.is_empty(),
            "docs/cli.md, motionwarp {}: not documented {missing:?}; documented but not in --help {unknown:?}",
            sub.join(" ")
        );
    }
}

#[test]
fn every_default_is_shown_in_help() {
    // A flag that takes a value and has a default must say so: clap prints `[default: …]`,
    // or the help text names it ("default: …"). Flags without a default say what leaving
    // them out means in their text.
    for sub in subcommands() {
        let sub: Vec<&str> = sub.iter().map(String::as_str).collect();
        let sub = sub.as_slice();
        let text = help(sub);
        for block in text.split("\n      --").skip(1) {
            let name: String = block
                .chars()
                .take_while(|c| c.is_ascii_alphanumeric() || *c == '-')
                .collect();
            let takes_value = block.lines().next().is_some_and(|l| l.contains('<'));
            let enum_value = block.contains("Possible values:");
            if takes_value && enum_value {
                assert!(
                    block.contains("[default: "),
                    "motionwarp {} --{name}: a choice without a default shown in --help",
                    sub.join(" ")
                );
            }
        }
    }
}

/// Command lines in a page: every line that runs `motionwarp` (joined with its `\`
/// continuations), in code blocks or in inline code.
fn command_lines(text: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut lines = text.lines().peekable();
    while let Some(l) = lines.next() {
        let mut line = l.to_string();
        while line.trim_end().ends_with('\\') {
            line = line.trim_end().trim_end_matches('\\').to_string();
            match lines.next() {
                Some(n) => line.push_str(n),
                None => break,
            }
        }
        let mut rest = line.as_str();
        while let Some(p) = rest.find("motionwarp ") {
            let cmd = &rest[p + "motionwarp ".len()..];
            let end = cmd
                .find(['`', '|', ';', '&', ')', '#'])
                .unwrap_or(cmd.len());
            out.push(cmd[..end].to_string());
            rest = &cmd[end..];
        }
    }
    out
}

#[test]
fn every_flag_the_pages_use_exists() {
    let subs = subcommands();
    let mut known = std::collections::HashMap::new();
    let mut bad = Vec::new();
    for page in pages() {
        if page == "CHANGELOG.md" {
            continue; // history may name flags that are gone
        }
        for cmd in command_lines(&read(&page)) {
            let words: Vec<&str> = cmd.split_whitespace().collect();
            let Some(sub) = subcommand_of(&subs, &words) else {
                continue;
            };
            let flags = known.entry(sub.clone()).or_insert_with(|| {
                let args: Vec<&str> = sub.iter().map(String::as_str).collect();
                help_flags(&args)
            });
            for f in flags_in(&cmd) {
                if f != "--help" && !flags.contains(&f) {
                    bad.push(format!("{page}: `motionwarp {}` has no {f}", sub.join(" ")));
                }
            }
        }
    }
    assert!(bad.is_empty(), "{}", bad.join("\n"));
}

/// GitHub's anchor of a heading: lower case, punctuation dropped, spaces as dashes.
fn anchor(heading: &str) -> String {
    heading
        .trim()
        .to_lowercase()
        .chars()
        .filter(|c| c.is_alphanumeric() || *c == '-' || *c == ' ' || *c == '_')
        .map(|c| if c == ' ' { '-' } else { c })
        .collect()
}

fn anchors(text: &str) -> BTreeSet<String> {
    let mut in_code = false;
    let mut out = BTreeSet::new();
    for l in text.lines() {
        if l.starts_with("```") {
            in_code = !in_code;
        } else if !in_code && l.starts_with('#') {
            out.insert(anchor(l.trim_start_matches('#')));
        }
    }
    out
}

/// Text outside fenced code blocks, where a `](…)` is a link.
fn prose(text: &str) -> String {
    let mut in_code = false;
    let mut out = String::new();
    for l in text.lines() {
        if l.starts_with("```") {
            in_code = !in_code;
        } else if !in_code {
            out.push_str(l);
            out.push('\n');
        }
    }
    out
}

#[test]
fn every_relative_link_resolves() {
    let mut bad = Vec::new();
    for page in pages() {
        let text = prose(&read(&page));
        let dir = Path::new(&page).parent().unwrap().to_path_buf();
        let mut rest = text.as_str();
        while let Some(p) = rest.find("](") {
            let after = &rest[p + 2..];
            let end = after.find(')').unwrap_or(after.len());
            let target = &after[..end];
            rest = &after[end..];
            if target.contains("://") || target.starts_with("mailto:") || target.contains(' ') {
                continue;
            }
            let (file, frag) = target.split_once('#').unwrap_or((target, ""));
            let path = if file.is_empty() {
                PathBuf::from(&page)
            } else {
                dir.join(file)
            };
            let full = root().join(&path);
            if !full.exists() {
                bad.push(format!("{page}: {target}: no such file"));
            } else if !frag.is_empty()
                && path.extension().is_some_and(|e| e == "md")
                && !anchors(&std::fs::read_to_string(&full).unwrap()).contains(frag)
            {
                bad.push(format!("{page}: {target}: no such heading"));
            }
        }
    }
    assert!(bad.is_empty(), "{}", bad.join("\n"));
}

#[test]
fn readme_is_short_and_holds_both_commands() {
    let readme = read("README.md");
    let lines = readme.lines().count();
    assert!(lines <= 350, "README.md has {lines} lines, at most 350");
    assert!(readme.contains("cargo run --release -- demo"));
    assert!(readme.lines().any(|l| l.trim() == "cargo test"));
    for ex in readme.split("--example ").skip(1) {
        let name: String = ex
            .chars()
            .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
            .collect();
        assert!(
            root().join(format!("examples/{name}.rs")).exists(),
            "README runs --example {name}, which does not exist"
        );
    }
}

#[test]
fn architecture_names_every_module() {
    let arch = read("ARCHITECTURE.md");
    let mut missing = Vec::new();
    // The library's modules and the engine package's (`engine/src/`, re-exported by the library).
    for top in ["src", "engine/src"] {
        let base = root().join(top);
        let mut stack = vec![base.clone()];
        while let Some(dir) = stack.pop() {
            for e in std::fs::read_dir(&dir).unwrap() {
                let p = e.unwrap().path();
                if p.is_dir() {
                    stack.push(p);
                    continue;
                }
                if p.extension().is_none_or(|e| e != "rs") {
                    continue;
                }
                let rel = p.strip_prefix(&base).unwrap();
                let rel = rel.to_string_lossy().replace('\\', "/");
                let file = p.file_name().unwrap().to_string_lossy().into_owned();
                let named = match rel.split_once('/') {
                    // src/x.rs: the module `x` (lib.rs and main.rs by path).
                    None if file == "lib.rs" || file == "main.rs" => {
                        arch.contains(&format!("{top}/{file}"))
                    }
                    None => arch.contains(&format!("`{}`", file.trim_end_matches(".rs"))),
                    // src/dir/…/mod.rs by its folder, other files by name.
                    Some(_) if file == "mod.rs" => arch.contains(&rel),
                    Some(_) => arch.contains(&format!("`{file}`")) || arch.contains(&rel),
                };
                if !named {
                    missing.push(format!("{top}/{rel}"));
                }
            }
        }
    }
    missing.sort();
    assert!(
        missing.is_empty(),
        "ARCHITECTURE.md does not name {missing:?}"
    );
}

/// The README's commands outside the tour block run as written: the first of the two
/// commands (`cargo run --release -- demo`, here the binary under test, which the README says
/// it stands for) and the game's example, `cargo run --release --example game_loop` (the
/// build of it `cargo test` made beside this test; the C example is run by
/// `capi/tests/examples.rs`).
#[test]
fn readme_demo_and_game_example_run_as_written() {
    let readme = read("README.md");
    assert!(readme.contains("\n    cargo run --release -- demo\n"));
    let demo = Command::new(env!("CARGO_BIN_EXE_motionwarp"))
        .arg("demo")
        .current_dir(root())
        .output()
        .unwrap();
    let out = stdout_of(&demo);
    assert!(out.contains("events for 10 gestures: precision"), "{out}");

    assert!(readme.contains("\n    cargo run --release --example game_loop\n"));
    // `cargo test` builds every example (uplifted to `examples/` beside `deps/`) before it
    // runs a test; a run of this binary alone (`--test it`) builds none.
    let deps = std::env::current_exe().unwrap();
    let game = deps.parent().unwrap().parent().unwrap().join(format!(
        "examples/game_loop{}",
        std::env::consts::EXE_SUFFIX
    ));
    if !game.exists() {
        println!(
            "skipped game_loop: {} was not built (cargo test --test it builds no examples)",
            game.display()
        );
        return;
    }
    let run = Command::new(&game).current_dir(root()).output().unwrap();
    let out = stdout_of(&run);
    assert!(out.contains("→ trigger"), "no gesture triggered: {out}");
}

/// The sh block that follows the tour marker in the README.
fn tour_script(readme: &str) -> String {
    let marker = "<!-- tour:";
    let at = readme.find(marker).expect("README.md has no tour marker");
    let rest = &readme[at..];
    let open = rest
        .find("```sh\n")
        .expect("no ```sh block after the tour marker")
        + 6;
    let close = rest[open..].find("\n```").expect("unclosed tour block");
    rest[open..open + close].to_string()
}

fn free_udp_port() -> u16 {
    std::net::UdpSocket::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

#[test]
fn readme_tour_runs_as_written() {
    use std::os::unix::process::CommandExt;
    let script = tour_script(&read("README.md"));
    let tmp = tempfile::tempdir().unwrap();
    let work = tmp.path().join("mw");
    let bin_dir = tmp.path().join("bin");
    std::fs::create_dir_all(&bin_dir).unwrap();
    // `motionwarp` on PATH is the binary under test, so `motionwarp serve … &` and `$!`
    // are the daemon itself, as in a user's shell.
    std::os::unix::fs::symlink(env!("CARGO_BIN_EXE_motionwarp"), bin_dir.join("motionwarp"))
        .unwrap();
    // The labels the tour's daemon sends to "Max" arrive here.
    let osc_in = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    let osc_port = osc_in.local_addr().unwrap().port();
    let daemon_port = free_udp_port();
    let script = script
        .replace("/tmp/mw", work.to_str().unwrap())
        .replace("9000", &daemon_port.to_string())
        .replace("9001", &osc_port.to_string());
    let path = format!(
        "{}:{}",
        bin_dir.display(),
        std::env::var("PATH").unwrap_or_default()
    );
    let mut child = Command::new("bash")
        .args(["-euo", "pipefail", "-c", &script])
        .current_dir(root())
        .env("PATH", path)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .process_group(0)
        .spawn()
        .expect("bash");
    let pgid = child.id() as i32;
    // Bounded: the tour takes seconds; a hung daemon must not hang the suite.
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(300);
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break Some(s);
        }
        if std::time::Instant::now() > deadline {
            break None;
        }
        std::thread::sleep(std::time::Duration::from_millis(100));
    };
    // Whatever happened, nothing the tour started outlives the test.
    unsafe {
        libc::kill(-pgid, libc::SIGKILL);
    }
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    let stdout = String::from_utf8_lossy(&out.stdout);
    let status = status.unwrap_or_else(|| panic!("the tour did not finish in 300 s\n{stderr}"));
    assert!(status.success(), "the tour failed: {status}\n{stderr}");

    // Every step did its job: clips and a model, a JSON classification, an accuracy, and
    // events from both daemons, each a label of the synthetic classes.
    assert!(work.join("clips/labels.csv").exists());
    assert!(work.join("model.json").exists());
    assert!(
        stdout.contains("\"label\":\"wave\""),
        "classify --json: {stdout}"
    );
    assert!(stdout.contains("accuracy"), "eval: {stdout}");
    let events_of = |file: &str, what: &str| {
        let text = std::fs::read_to_string(work.join(file)).unwrap();
        let events: Vec<(String, i64)> = text
            .lines()
            .map(|l| {
                let e: serde_json::Value = serde_json::from_str(l).unwrap();
                let label = e["label"].as_str().unwrap().to_string();
                assert!(
                    motionwarp::synth::CLASSES.contains(&label.as_str()),
                    "{label}"
                );
                (label, e["start_frame"].as_i64().unwrap())
            })
            .collect();
        assert!(
            !events.is_empty(),
            "the {what} daemon emitted nothing\n{stderr}"
        );
        events
    };
    // The 120 fps replay gives the 30 fps replay's gestures, at four times its frame numbers.
    let at30 = events_of("events.jsonl", "30 fps");
    let at120 = events_of("at120.jsonl", "120 fps");
    let labels = |e: &[(String, i64)]| e.iter().map(|x| x.0.clone()).collect::<Vec<_>>();
    assert_eq!(labels(&at30), labels(&at120), "{at30:?}\n{at120:?}");
    for (a, b) in at30.iter().zip(&at120) {
        assert!((4 * a.1 - b.1).abs() <= 8, "{at30:?}\n{at120:?}");
    }
    // And the stage step's labels reached the OSC port as /mocap/label messages.
    osc_in.set_nonblocking(true).unwrap();
    let mut buf = [0u8; 1536];
    let mut labels = 0;
    while let Ok(n) = osc_in.recv(&mut buf) {
        if let Ok((_, rosc::OscPacket::Message(m))) = rosc::decoder::decode_udp(&buf[..n]) {
            labels += usize::from(m.addr == "/mocap/label");
        }
    }
    assert!(labels > 0, "no /mocap/label reached the OSC port");
}

#[test]
fn every_repository_path_the_pages_name_exists() {
    // A path in inline code (`src/warp/band.rs`, `tests/it/eval.rs::some_test`) must
    // still be there when files move.
    let roots = [
        "src/",
        "engine/",
        "tests/",
        "examples/",
        "tools/",
        "benches/",
        "models/",
        "include/",
        "capi/",
        "fuzz/",
    ];
    let mut bad = Vec::new();
    for page in pages() {
        if page == "CHANGELOG.md" {
            continue;
        }
        let text = prose(&read(&page));
        for code in text.split('`').skip(1).step_by(2) {
            if code.contains(' ') || !roots.iter().any(|r| code.starts_with(r)) {
                continue;
            }
            let path = code.split("::").next().unwrap();
            if !path.contains('*') && !root().join(path).exists() {
                bad.push(format!("{page}: `{code}` does not exist"));
            }
        }
    }
    assert!(bad.is_empty(), "{}", bad.join("\n"));
}

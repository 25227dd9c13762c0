//! `motionwarp generate` as users run it: train on synthetic clips, generate, read the
//! takes back, check them, draw them; and the errors that say what to do.

use crate::common::cli::succeeded;
use crate::common::svg::Svg;
use assert_cmd::Command;
use motionwarp::bvh;
use motionwarp::model::Model;
use motionwarp::synth::{self, SynthConfig};
use std::path::{Path, PathBuf};

fn mw() -> Command {
    Command::cargo_bin("motionwarp").unwrap()
}

/// Runs `cmd`, asserts it succeeded and returns its standard output.
fn ok(cmd: &mut Command) -> String {
    let out = cmd.output().unwrap();
    succeeded(&out);
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// A synthetic data set of three gestures and the model `train` makes of it.
fn trained(dir: &Path) -> PathBuf {
    let data = dir.join("data");
    synth::write_dataset(
        &data,
        &SynthConfig {
            per_class: 6,
            seed: 5,
            classes: vec!["wave".into(), "squat".into(), "bow".into()],
            ..SynthConfig::default()
        },
    )
    .unwrap();
    let model = dir.join("model.json");
    ok(mw()
        .args(["train", data.to_str().unwrap(), "--labels"])
        .arg(data.join("labels.csv"))
        .args(["--label-column", "label", "--no-accept-rule", "--out"])
        .arg(&model));
    model
}

fn generate(model: &Path, out: &Path, extra: &[&str]) -> String {
    ok(mw()
        .args(["generate", "--model"])
        .arg(model)
        .arg("--out")
        .arg(out)
        .args(extra))
}

#[test]
fn generated_takes_read_back_are_labelled_novel_within_range_and_drawn() {
    let tmp = tempfile::tempdir().unwrap();
    let model_path = trained(tmp.path());
    let model = Model::load(&model_path).unwrap();
    assert!(model.skeleton.is_some(), "train keeps the hierarchy");
    let out = tmp.path().join("gen");
    let svg = tmp.path().join("gen.svg");
    let stdout = generate(
        &model_path,
        &out,
        &["--count", "5", "--check", "--plot", svg.to_str().unwrap()],
    );
    assert!(stdout.contains("check:"), "{stdout}");

    // labels.csv names every take with its cluster's label.
    let csv = std::fs::read_to_string(out.join("labels.csv")).unwrap();
    let mut lines = csv.lines();
    assert_eq!(lines.next(), Some("file,label,cluster"));
    let rows: Vec<Vec<String>> = lines
        .map(|l| l.split(',').map(str::to_string).collect())
        .collect();
    assert_eq!(rows.len(), 5 * model.clusters.len());
    for r in &rows {
        let c: usize = r[2].parse().unwrap();
        let g = &model.clusters[c];
        assert_eq!(r[1], g.label);
        // Every take reads back as a BVH file of the training hierarchy, at the model's
        // frame rate and a length within its members'.
        let data = bvh::read(&out.join(&r[0])).unwrap();
        assert_eq!(
            data.skeleton.channel_names(),
            synth::skeleton().channel_names()
        );
        assert!((data.frame_time as f32 - model.frame_time).abs() < 1e-6);
        let (lo, hi) = (
            *g.member_frames.iter().min().unwrap(),
            *g.member_frames.iter().max().unwrap(),
        );
        assert!((lo..=hi).contains(&data.frames), "{} frames", data.frames);
    }

    // The check: read back, the model labels them as their cluster's label, none is a
    // copy, and (nearly) no value leaves the training range.
    let check: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("check.json")).unwrap()).unwrap();
    let takes = check["takes"].as_u64().unwrap();
    assert_eq!(takes as usize, rows.len());
    let right = check["labelled_right"].as_u64().unwrap();
    assert!(right * 100 >= 95 * takes, "{check}");
    let ratios: Vec<f64> = check["novelty_ratio"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    assert!(!ratios.is_empty());
    assert!(ratios.iter().all(|&r| r > 0.5), "{ratios:?}");
    let outside = &check["outside_training"];
    assert!(
        outside["outside"].as_f64().unwrap() <= 0.01 * outside["values"].as_f64().unwrap(),
        "{outside}"
    );

    // The picture: the ± 2σ band, the mean and one curve per take of the first cluster.
    let pic = Svg::read(&svg);
    let frames = model.clusters[0].frames;
    let curves = pic.of("polyline").filter(|m| m.points() == frames).count();
    assert_eq!(curves, 6, "the mean and the 5 takes");
    assert!(
        pic.of("polygon").any(|m| m.points() == 2 * frames),
        "no band"
    );
    assert!(pic
        .texts()
        .iter()
        .any(|t| t.contains("5 generated takes of cluster 0")));

    // The same seed writes the same bytes; another seed other takes.
    let again = tmp.path().join("again");
    generate(&model_path, &again, &["--count", "5"]);
    let other = tmp.path().join("other");
    generate(&model_path, &other, &["--count", "5", "--seed", "2"]);
    let first = &rows[0][0];
    let read = |d: &Path| std::fs::read(d.join(first)).unwrap();
    assert_eq!(read(&out), read(&again));
    assert_ne!(read(&out), read(&other));
}

#[test]
fn without_a_skeleton_the_error_says_to_pass_one_and_a_wrong_one_is_named() {
    let tmp = tempfile::tempdir().unwrap();
    let model_path = trained(tmp.path());
    // A model from before version 3: no hierarchy, no generation facts.
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&model_path).unwrap()).unwrap();
    let o = v.as_object_mut().unwrap();
    o.remove("skeleton");
    o.remove("feature_ranges");
    o["schema_version"] = 2.into();
    for c in o["clusters"].as_array_mut().unwrap() {
        let c = c.as_object_mut().unwrap();
        c.remove("member_frames");
        c.remove("deviation_time");
        c.remove("draw");
    }
    let old = tmp.path().join("old.json");
    std::fs::write(&old, v.to_string()).unwrap();
    let run = |extra: &[&str]| {
        mw().args(["generate", "--model"])
            .arg(&old)
            .arg("--out")
            .arg(tmp.path().join("g"))
            .args(extra)
            .output()
            .unwrap()
    };
    let o = run(&[]);
    assert!(!o.status.success());
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("--skeleton") && e.contains("retrain"), "{e}");

    // A file of the training skeleton supplies it; the takes keep the prototype's length.
    let file = tmp.path().join("data/wave_001.bvh");
    let o = run(&[
        "--skeleton",
        file.to_str().unwrap(),
        "--count",
        "2",
        "--cluster",
        "0",
    ]);
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{e}");
    // It says how the takes of an older model are drawn, and to retrain.
    assert!(
        e.contains("a model of version 2") && e.contains("retrain"),
        "{e}"
    );
    let model = Model::load(&old).unwrap();
    let data = bvh::read(
        &tmp.path()
            .join("g")
            .join(format!("{}-c0-000.bvh", model.clusters[0].label)),
    )
    .unwrap();
    assert_eq!(data.frames, model.clusters[0].frames);

    // A hierarchy without the model's channels is refused, naming one it lacks.
    let tiny = tmp.path().join("tiny.bvh");
    std::fs::write(
        &tiny,
        "HIERARCHY\nROOT Hips\n{\n\tOFFSET 0 0 0\n\tCHANNELS 3 Zrotation Xrotation Yrotation\n\tEnd Site\n\t{\n\t\tOFFSET 0 1 0\n\t}\n}\nMOTION\nFrames: 1\nFrame Time: 0.0333333\n0 0 0\n",
    )
    .unwrap();
    let o = run(&["--skeleton", tiny.to_str().unwrap()]);
    assert!(!o.status.success());
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("tiny.bvh") && e.contains("no channel"), "{e}");

    // An unknown label lists the model's labels.
    let o = run(&["--skeleton", file.to_str().unwrap(), "--label", "jump"]);
    assert!(!o.status.success());
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("jump") && e.contains("wave"), "{e}");
}

//! `motionwarp inspect` and `motionwarp synth` from the command line, and the issue's
//! "Done when": `inspect --json` agrees with an independent BVH header reader.

use crate::common::cli::succeeded;
use crate::common::data::shared_data;
use assert_cmd::Command;
use std::path::{Path, PathBuf};

fn motionwarp() -> Command {
    Command::cargo_bin("motionwarp").unwrap()
}

/// What an independent reader sees in a BVH file. Deliberately shares no code with
/// `motionwarp::bvh`: it tokenises the text on whitespace and follows the keywords.
#[derive(Debug, PartialEq)]
struct Header {
    frames: usize,
    frame_time: f64,
    joints: usize,
    channels: Vec<String>,
}

fn independent_header(path: &Path) -> Header {
    let text = std::fs::read_to_string(path).unwrap();
    let mut toks = text.split_whitespace();
    let (mut joints, mut channels) = (0, Vec::new());
    let mut current: Option<String> = None;
    let (mut frames, mut frame_time) = (None, None);
    while let Some(t) = toks.next() {
        match t {
            "ROOT" | "JOINT" => {
                joints += 1;
                current = toks.next().map(str::to_string);
            }
            "End" => current = None,
            "CHANNELS" => {
                let n: usize = toks.next().unwrap().parse().unwrap();
                let joint = current.clone().expect("CHANNELS inside a joint");
                for _ in 0..n {
                    channels.push(format!("{joint}.{}", toks.next().unwrap()));
                }
            }
            "Frames:" => frames = Some(toks.next().unwrap().parse().unwrap()),
            "Time:" => {
                frame_time = Some(toks.next().unwrap().parse().unwrap());
                break;
            }
            _ => {}
        }
    }
    // The rest of the file: one line of values per frame.
    let after = text.split("Time:").nth(1).unwrap();
    let lines = after
        .lines()
        .skip(1)
        .filter(|l| !l.trim().is_empty())
        .count();
    let frames = frames.unwrap();
    assert_eq!(
        lines,
        frames,
        "{}: Frames: disagrees with the data",
        path.display()
    );
    Header {
        frames,
        frame_time: frame_time.unwrap(),
        joints,
        channels,
    }
}

fn inspect_json(files: &[PathBuf]) -> Vec<serde_json::Value> {
    let out = motionwarp()
        .arg("inspect")
        .arg("--json")
        .args(files)
        .output()
        .unwrap();
    succeeded(&out);
    String::from_utf8(out.stdout)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

fn check_agreement(files: &[PathBuf]) {
    let got = inspect_json(files);
    assert_eq!(got.len(), files.len(), "one JSON line per file");
    for (v, path) in got.iter().zip(files) {
        let want = independent_header(path);
        assert_eq!(v["file"], path.display().to_string());
        assert_eq!(v["frames"], want.frames, "{}", path.display());
        assert_eq!(
            v["frame_time"].as_f64().unwrap(),
            want.frame_time,
            "{}",
            path.display()
        );
        assert_eq!(v["joints"], want.joints, "{}", path.display());
        let names: Vec<String> = v["channels"]
            .as_array()
            .unwrap()
            .iter()
            .map(|c| c.as_str().unwrap().to_string())
            .collect();
        assert_eq!(names, want.channels, "{}", path.display());
    }
}

#[test]
fn inspect_agrees_with_an_independent_reader_on_generated_files() {
    let dir = tempfile::tempdir().unwrap();
    motionwarp()
        .args(["synth", "--per-class", "1", "--fps", "24", "--out"])
        .arg(dir.path())
        .arg("--stream")
        .arg(dir.path().join("stream.bvh"))
        .args(["--gestures", "3"])
        .assert()
        .success();
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "bvh"))
        .collect();
    files.sort();
    assert_eq!(files.len(), motionwarp::synth::CLASSES.len() + 1);
    check_agreement(&files);
    assert!(dir.path().join("labels.csv").is_file());
    assert!(dir.path().join("stream.truth.csv").is_file());
}

#[test]
fn inspect_agrees_with_an_independent_reader_on_the_shared_data() {
    let Some(data) = shared_data() else {
        return;
    };
    let mut files: Vec<PathBuf> = std::fs::read_dir(data.join("bandai-2"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "bvh"))
        .collect();
    files.sort();
    files.push(data.join("cmu/131_01.bvh"));
    assert_eq!(files.len(), 301);
    check_agreement(&files);
    // The documented facts of the data.
    let got = inspect_json(&files);
    for v in &got[..300] {
        assert_eq!(v["joints"], 22);
        assert_eq!(v["channels"].as_array().unwrap().len(), 22 * 6);
        assert!((1.0 / v["frame_time"].as_f64().unwrap() - 30.0).abs() < 0.01);
    }
    assert_eq!(got[300]["joints"], 31);
    assert!((1.0 / got[300]["frame_time"].as_f64().unwrap() - 120.0).abs() < 0.1);
}

#[test]
fn a_bad_file_is_reported_and_the_others_still_inspected() {
    let dir = tempfile::tempdir().unwrap();
    motionwarp()
        .args(["synth", "--per-class", "1", "--classes", "wave", "--out"])
        .arg(dir.path())
        .assert()
        .success();
    let good = dir.path().join("wave_001.bvh");
    let text = std::fs::read_to_string(&good).unwrap();
    let bad = dir.path().join("bad.bvh");
    // Drop the last value of the third frame line.
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    let first_frame = lines
        .iter()
        .position(|l| l.starts_with("Frame Time"))
        .unwrap()
        + 1;
    let l = &mut lines[first_frame + 2];
    *l = l.rsplit_once(' ').unwrap().0.to_string();
    std::fs::write(&bad, lines.join("\n")).unwrap();
    let out = motionwarp()
        .arg("inspect")
        .arg(&bad)
        .arg(&good)
        .output()
        .unwrap();
    assert!(!out.status.success());
    let stderr = String::from_utf8_lossy(&out.stderr);
    let want = format!("{}:{}:", bad.display(), first_frame + 3);
    assert!(
        stderr.contains(&want),
        "stderr names file and line {want}: {stderr}"
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        stdout.contains("wave_001.bvh"),
        "the good file is still listed: {stdout}"
    );
    assert!(!stdout.contains("bad.bvh"));
}

#[test]
fn synth_rejects_unknown_classes_and_empty_requests() {
    motionwarp()
        .args(["synth", "--out", "/tmp/never", "--classes", "dance"])
        .assert()
        .failure();
    motionwarp().args(["synth"]).assert().failure();
}

#[test]
fn inspect_takes_folders_and_prints_trees() {
    let dir = tempfile::tempdir().unwrap();
    let sub = dir.path().join("a/b");
    motionwarp()
        .args([
            "synth",
            "--per-class",
            "1",
            "--classes",
            "kick,bow",
            "--out",
        ])
        .arg(&sub)
        .assert()
        .success();
    std::fs::write(dir.path().join("a/notes.txt"), "not a clip").unwrap();
    let found = motionwarp::bvh::find_files(&[dir.path()]).unwrap();
    let names: Vec<String> = found
        .iter()
        .map(|p| p.strip_prefix(dir.path()).unwrap().display().to_string())
        .collect();
    assert_eq!(names, ["a/b/bow_001.bvh", "a/b/kick_001.bvh"]);
    assert!(motionwarp::bvh::find_files(&[dir.path().join("missing")]).is_err());
    let out = motionwarp()
        .arg("inspect")
        .arg("--tree")
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    assert_eq!(text.matches("bvh").count(), 2, "{text}");
    assert!(text.contains("    LowerArm_R  offset"), "{text}");
    assert!(
        text.contains("Zrotation Xrotation Yrotation  end site"),
        "{text}"
    );
}

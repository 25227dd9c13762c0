//! End to end over real UDP on loopback: `motionwarp serve` (the built binary) on a model
//! trained from synthetic gestures, fed by `motionwarp replay` with a generated stream of known
//! gestures separated by rest; events scored against the truth; SIGTERM flushes and exits 0.

use motionwarp::recognizer::score::{score, Spotted, Truth};
use motionwarp::synth::{self, StreamConfig, SynthConfig};
use motionwarp::train::{self, TrainConfig};
use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Child, Command, Stdio};

const BIN: &str = env!("CARGO_BIN_EXE_motionwarp");

fn train_model(path: &Path) {
    let cfg = SynthConfig {
        per_class: 6,
        seed: 11,
        ..SynthConfig::default()
    };
    let data = synth::generate(&cfg);
    let (clips, labels): (Vec<_>, Vec<_>) = data.into_iter().unzip();
    let model = train::fit(&clips, Some(&labels), &TrainConfig::default(), &|_, _| {}).unwrap();
    model.save(path).unwrap();
}

/// Starts the daemon and returns it with the address from its ready line.
fn serve(model: &Path, events: &Path) -> (Child, String) {
    serve_with(model, events, &[])
}

fn serve_with(model: &Path, events: &Path, extra: &[&str]) -> (Child, String) {
    let mut child = Command::new(BIN)
        .args([
            "serve",
            "--listen",
            "127.0.0.1:0",
            "--stats-interval",
            "0",
            "--model",
        ])
        .arg(model)
        .arg("--events")
        .arg(events)
        .args(extra)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let stderr = child.stderr.take().unwrap();
    let mut lines = BufReader::new(stderr).lines();
    let addr = loop {
        let line = lines
            .next()
            .expect("the daemon exited before its ready line")
            .unwrap();
        if let Some(rest) = line.split("listening on ").nth(1) {
            break rest.split_whitespace().next().unwrap().to_string();
        }
    };
    // Keep draining stderr so the daemon never blocks on a full pipe.
    std::thread::spawn(move || for _ in lines {});
    (child, addr)
}

fn stop(mut child: Child) {
    let ok = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .unwrap()
        .success();
    assert!(ok, "kill -TERM failed");
    let status = child.wait().unwrap();
    assert!(status.success(), "the daemon exited with {status}");
}

fn replay(files: &[&Path], addr: &str, extra: &[&str]) {
    let status = Command::new(BIN)
        .arg("replay")
        .args(files)
        .args(["--to", addr, "--speed", "8"])
        .args(extra)
        .status()
        .unwrap();
    assert!(status.success());
}

fn events(path: &Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

fn spotted(ev: &[serde_json::Value], performer: &str) -> Vec<Spotted> {
    ev.iter()
        .filter(|e| e["performer"] == performer)
        .map(|e| Spotted {
            label: e["label"].as_str().unwrap().to_string(),
            start: e["start_frame"].as_i64().unwrap(),
            end: e["end_frame"].as_i64().unwrap(),
            emitted: e["emitted_frame"].as_i64().unwrap(),
        })
        .collect()
}

fn truth(spans: &[synth::TruthSpan]) -> Vec<Truth> {
    spans
        .iter()
        .map(|s| Truth {
            label: s.label.clone(),
            start: s.start_frame as i64,
            end: s.end_frame as i64 - 1,
        })
        .collect()
}

#[test]
fn replayed_stream_is_labelled_with_matching_spans() {
    stream_is_labelled(&[]);
}

#[test]
fn replayed_stream_is_labelled_by_segments_between_rests() {
    stream_is_labelled(&["--spotting", "segments"]);
}

fn stream_is_labelled(flags: &[&str]) {
    let dir = tempfile::tempdir().unwrap();
    let model = dir.path().join("model.json");
    train_model(&model);
    let bvh = dir.path().join("take.bvh");
    let cfg = StreamConfig {
        gestures: 14,
        seed: 5,
        ..StreamConfig::default()
    };
    let spans = synth::write_stream(&bvh, &cfg).unwrap();
    let ev_path = dir.path().join("events.jsonl");
    let (child, addr) = serve_with(&model, &ev_path, flags);
    replay(&[&bvh], &addr, &["--performer", "ana"]);
    stop(child);
    let ev = events(&ev_path);
    let s = score(&spotted(&ev, "ana"), &truth(&spans), 0.5);
    eprintln!("{flags:?}: {s:?}");
    assert!(
        s.precision >= 0.9 && s.recall >= 0.9,
        "{flags:?}: {s:?}\n{ev:#?}"
    );
}

/// A take at 120 fps (the 30 fps take resampled) replayed with no flags into the 30 fps model:
/// replay says the file's rate, serve resamples to the model's, and the events are the 30 fps
/// take's at four times its frame numbers (read as 30 fps, it would be a motion four times
/// slower: `tests/it/retime.rs` measures that).
#[test]
fn a_120_fps_take_replayed_without_flags_is_labelled_as_its_30_fps_original() {
    let dir = tempfile::tempdir().unwrap();
    let model = dir.path().join("model.json");
    train_model(&model);
    let at30 = dir.path().join("take30.bvh");
    let cfg = StreamConfig {
        gestures: 10,
        seed: 5,
        ..StreamConfig::default()
    };
    let spans = synth::write_stream(&at30, &cfg).unwrap();
    let d = motionwarp::bvh::read(&at30).unwrap();
    let m = motionwarp::retime::resample(&d.full_motion(), 1.0 / 120.0);
    let at120 = dir.path().join("take120.bvh");
    motionwarp::bvh::write_file(&at120, &d.skeleton, &m).unwrap();
    assert!((1.0 / motionwarp::bvh::read(&at120).unwrap().frame_time - 120.0).abs() < 0.1);
    let label = |bvh: &Path, name: &str| {
        let ev_path = dir.path().join(format!("{name}.jsonl"));
        let (child, addr) = serve(&model, &ev_path);
        replay(&[bvh], &addr, &["--performer", "ana"]);
        stop(child);
        spotted(&events(&ev_path), "ana")
    };
    let e30 = label(&at30, "at30");
    let e120 = label(&at120, "at120");
    let s = score(&e30, &truth(&spans), 0.5);
    assert!(s.precision >= 0.9 && s.recall >= 0.9, "{s:?}");
    let labels = |e: &[Spotted]| e.iter().map(|x| x.label.clone()).collect::<Vec<_>>();
    assert_eq!(labels(&e30), labels(&e120), "{e30:?}\n{e120:?}");
    for (a, b) in e30.iter().zip(&e120) {
        for (x, y) in [(a.start, b.start), (a.end, b.end)] {
            assert!((4 * x - y).abs() <= 8, "{a:?} vs {b:?}");
        }
    }
}

#[test]
fn two_interleaved_performers() {
    let dir = tempfile::tempdir().unwrap();
    let model = dir.path().join("model.json");
    train_model(&model);
    let mut all = Vec::new();
    for (name, seed) in [("a", 21u64), ("b", 22)] {
        let p = dir.path().join(format!("{name}.bvh"));
        let cfg = StreamConfig {
            gestures: 7,
            seed,
            ..StreamConfig::default()
        };
        all.push((p.clone(), synth::write_stream(&p, &cfg).unwrap()));
    }
    let ev_path = dir.path().join("events.jsonl");
    let (child, addr) = serve(&model, &ev_path);
    replay(&[&all[0].0, &all[1].0], &addr, &[]);
    stop(child);
    let ev = events(&ev_path);
    for (p, spans) in &all {
        let name = p.file_stem().unwrap().to_str().unwrap();
        let s = score(&spotted(&ev, name), &truth(spans), 0.5);
        eprintln!("{name}: {s:?}");
        assert!(s.precision >= 0.9 && s.recall >= 0.9, "{name}: {s:?}");
    }
}

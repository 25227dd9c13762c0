//! Input at another frame rate than the model's: clips resampled by `classify` (and refused
//! with `--no-resample`), and a 120 Hz stream with `/mocap/rate` spotted like its 30 Hz form,
//! its events in the sender's numbering.

use motionwarp::bvh::BvhData;
use motionwarp::daemon::{self, EventRecord, Spotting};
use motionwarp::osc;
use motionwarp::retime;
use motionwarp::score::{score, SpotScore, Spotted, Truth};
use motionwarp::synth::{self, StreamConfig, SynthConfig};
use motionwarp::train::{self, TrainConfig};
use std::path::Path;
use std::process::Command;
use std::sync::Arc;

const BIN: &str = env!("CARGO_BIN_EXE_motionwarp");

/// Synthetic clips: `per_class` of every class.
fn clip_set(per_class: usize, seed: u64) -> SynthConfig {
    SynthConfig {
        per_class,
        seed,
        ..SynthConfig::default()
    }
}

fn train_model(path: &Path) {
    let (clips, labels): (Vec<_>, Vec<_>) = synth::generate(&clip_set(6, 11)).into_iter().unzip();
    let model = train::fit(&clips, Some(&labels), &TrainConfig::default(), &|_, _| {}).unwrap();
    model.save(path).unwrap();
}

/// The daemon's engine with `serve`'s default spotting over the model file `model`.
fn engine(model: &Path) -> Arc<daemon::Engine> {
    Arc::new((daemon::spotting_loader(Spotting::default()))(model).unwrap())
}

/// A synthetic take of twelve gestures at 30 Hz, with its gestures' spans.
fn take(seed: u64) -> (BvhData, Vec<synth::TruthSpan>) {
    synth::stream_data(&StreamConfig {
        gestures: 12,
        seed,
        ..StreamConfig::default()
    })
}

/// A performer's skeleton, optional rate and frames, as a bridge sends them.
fn datagrams(performer: &str, m: &motionwarp::motion::Motion, fps: Option<f32>) -> Vec<Vec<u8>> {
    let mut out = vec![osc::encode_skeleton(performer, &m.names)];
    out.extend(fps.map(|f| osc::encode_rate(performer, f)));
    for t in 0..m.frames() {
        out.push(osc::encode_frame(performer, t as i64, m.frame(t)));
    }
    out
}

fn spot(engine: &Arc<daemon::Engine>, d: &[Vec<u8>], input_fps: Option<f32>) -> Vec<Spotted> {
    let refs: Vec<&[u8]> = d.iter().map(Vec::as_slice).collect();
    let (stats, events) = daemon::run_datagrams_events(engine, &refs, input_fps);
    assert_eq!(stats.frames_taken as usize, d.len() - 1 - rate_messages(d));
    events
        .iter()
        .map(|r: &EventRecord| Spotted::from(&r.event))
        .collect()
}

fn rate_messages(d: &[Vec<u8>]) -> usize {
    d.iter()
        .filter(|m| matches!(osc::decode(m)[0], Ok(osc::Input::Rate { .. })))
        .count()
}

fn truth(spans: &[synth::TruthSpan], scale: i64) -> Vec<Truth> {
    spans
        .iter()
        .map(|s| Truth {
            label: s.label.clone(),
            start: s.start_frame as i64 * scale,
            end: (s.end_frame as i64 - 1) * scale,
        })
        .collect()
}

fn f1(s: &SpotScore) -> f64 {
    if s.precision + s.recall == 0.0 {
        0.0
    } else {
        2.0 * s.precision * s.recall / (s.precision + s.recall)
    }
}

#[test]
fn a_120_hz_stream_with_its_rate_is_spotted_as_at_30_hz_in_its_own_numbering() {
    let dir = tempfile::tempdir().unwrap();
    let model = dir.path().join("model.json");
    train_model(&model);
    let engine = engine(&model);
    let (data, spans) = take(5);
    let at30 = data.full_motion();
    let at120 = retime::resample(&at30, 1.0 / 120.0);
    assert_eq!(at120.frames(), 4 * (at30.frames() - 1) + 1);

    let e30 = spot(&engine, &datagrams("ana", &at30, None), None);
    let e120 = spot(&engine, &datagrams("ana", &at120, Some(120.0)), None);
    // The same stream with the rate given by the daemon's default instead of the message.
    let e120_default = spot(&engine, &datagrams("ana", &at120, None), Some(120.0));
    let s30 = score(&e30, &truth(&spans, 1), 0.5);
    let s120 = score(&e120, &truth(&spans, 4), 0.5);
    eprintln!("30 Hz: {s30:?}\n120 Hz: {s120:?}");
    assert!(f1(&s30) >= 0.9, "{s30:?}");
    assert!((f1(&s120) - f1(&s30)).abs() <= 0.03, "{s30:?}\n{s120:?}");
    assert_eq!(e120, e120_default);
    // Sender numbering: every event is its 30 Hz twin at four times the frame numbers.
    assert_eq!(e30.len(), e120.len(), "{e30:?}\n{e120:?}");
    for (a, b) in e30.iter().zip(&e120) {
        assert_eq!(a.label, b.label);
        for (x, y) in [(a.start, b.start), (a.end, b.end), (a.emitted, b.emitted)] {
            assert!((4 * x - y).abs() <= 8, "{a:?} vs {b:?}");
        }
    }

    // Read as if it came at the model's rate, the 120 Hz stream is a motion four times
    // slower: that is what the rate fixes.
    let unannounced = spot(&engine, &datagrams("ana", &at120, None), None);
    let wrong = score(&unannounced, &truth(&spans, 4), 0.5);
    assert!(f1(&wrong) < f1(&s120) - 0.3, "{wrong:?}");
}

#[test]
fn a_stream_sent_as_quaternions_gives_the_events_of_its_euler_form() {
    let dir = tempfile::tempdir().unwrap();
    let model = dir.path().join("model.json");
    train_model(&model);
    let engine = engine(&model);
    let (data, spans) = take(7);
    let euler = data.full_motion();
    // Each joint's Euler channels replaced by its quaternion, in the joint's place.
    let mut qnames: Vec<String> = Vec::new();
    for n in &euler.names {
        let (j, ch) = n.rsplit_once('.').unwrap();
        if !ch.ends_with("rotation") {
            qnames.push(n.clone());
        } else if !qnames.iter().any(|q| q == &format!("{j}.Qw")) {
            qnames.extend(["Qw", "Qx", "Qy", "Qz"].map(|c| format!("{j}.{c}")));
        }
    }
    let map = motionwarp::stream::Mapping::new(&euler.names, &qnames);
    assert!(map.missing(&qnames).is_empty() && !map.convert.is_empty());
    let mut frame = vec![0.0; qnames.len()];
    let mut values = Vec::new();
    for t in 0..euler.frames() {
        map.apply(euler.frame(t), &mut frame);
        values.extend_from_slice(&frame);
    }
    let quat = motionwarp::motion::Motion::new(qnames, euler.frame_time, "q".into(), values);
    let a = spot(&engine, &datagrams("ana", &euler, None), None);
    let b = spot(&engine, &datagrams("ana", &quat, None), None);
    let s = score(&a, &truth(&spans, 1), 0.5);
    assert!(f1(&s) >= 0.9, "{s:?}");
    assert_eq!(a, b);
}

/// `m` with its position channels multiplied by `k` (a bridge sending another unit).
fn in_unit(m: &motionwarp::motion::Motion, k: f32) -> motionwarp::motion::Motion {
    let at = motionwarp::units::position_channels(&m.names);
    assert!(!at.is_empty(), "the stream has positions");
    let mut out = m.clone();
    motionwarp::units::scale_positions(&mut out.values, m.curves(), &at, k);
    out
}

fn spot_scaled(engine: &Arc<daemon::Engine>, d: &[Vec<u8>], position_scale: f32) -> Vec<Spotted> {
    let refs: Vec<&[u8]> = d.iter().map(Vec::as_slice).collect();
    let (_, events) = daemon::run_datagrams_scaled(engine, &refs, None, position_scale);
    events.iter().map(|r| Spotted::from(&r.event)).collect()
}

/// A model `train` writes from the clips in `clips` (with the root's travel, the default).
fn train_cli(clips: &Path, model: &Path) -> std::path::PathBuf {
    let out = Command::new(BIN)
        .arg("train")
        .arg(clips)
        .arg("--labels")
        .arg(clips.join("labels.csv"))
        .args(["--label-column", "label", "--out"])
        .arg(model)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    model.to_path_buf()
}

/// Spots `cm` sent in a unit `k` times smaller (positions multiplied by `k`): told, as the
/// daemon's default and by the performer's message, and untold.
fn spot_in_unit(
    engine: &Arc<daemon::Engine>,
    cm: &motionwarp::motion::Motion,
    k: f32,
) -> [Vec<Spotted>; 3] {
    let sent = in_unit(cm, k);
    let told = spot_scaled(engine, &datagrams("ana", &sent, None), 1.0 / k);
    let mut own = datagrams("ana", &sent, None);
    own.insert(1, osc::encode_scale("ana", 1.0 / k));
    let by_message = spot_scaled(engine, &own, 1.0);
    let untold = spot_scaled(engine, &datagrams("ana", &sent, None), 1.0);
    [told, by_message, untold]
}

#[test]
fn a_stream_in_another_unit_told_its_scale_gives_the_events_of_the_centimetre_stream() {
    let dir = tempfile::tempdir().unwrap();
    let clips = dir.path().join("clips");
    synth::write_dataset(&clips, &clip_set(6, 11)).unwrap();
    let model = train_cli(&clips, &dir.path().join("model.json"));
    let channels = motionwarp::model::Model::load(&model).unwrap().channels;
    assert!(channels.iter().any(|c| motionwarp::units::is_position(c)));
    let engine = engine(&model);
    let (data, spans) = take(5);
    let cm = data.full_motion();
    let want = spot_scaled(&engine, &datagrams("ana", &cm, None), 1.0);
    let s = score(&want, &truth(&spans, 1), 0.5);
    assert!(f1(&s) >= 0.9, "{s:?}");
    // Metres (`serve --position-scale 100`) and millimetres (0.1).
    for k in [0.01, 10.0] {
        let [told, by_message, untold] = spot_in_unit(&engine, &cm, k);
        // Scaling back is not always the same float: events may move only as much as a
        // rounding of the positions could move them.
        assert_eq!(want.len(), told.len(), "{k}: {want:?}\n{told:?}");
        for (a, b) in want.iter().zip(&told) {
            assert_eq!(a.label, b.label, "{k}");
            assert!(
                (a.start - b.start).abs() <= 1 && (a.end - b.end).abs() <= 1,
                "{k}"
            );
        }
        assert_eq!(told, by_message, "{k}");
        let wrong = score(&untold, &truth(&spans, 1), 0.5);
        eprintln!("{k}: untold {wrong:?}");
        if k > 1.0 {
            // Untold, a squat's dip of the hips is ten times too deep: its events change.
            assert_ne!(untold, want, "{k}");
        }
    }
}

#[test]
fn position_unit_flags_need_a_model_that_says_its_unit() {
    let dir = tempfile::tempdir().unwrap();
    let clips = dir.path().join("clips");
    let files = synth::write_dataset(&clips, &clip_set(3, 4)).unwrap();
    let model = train_cli(&clips, &dir.path().join("m.json"));
    let m = motionwarp::model::Model::load(&model).unwrap();
    assert_eq!(m.position_unit, Some(motionwarp::units::PositionUnit::Cm));
    // A clip written in metres is labelled as its centimetre original when told its unit.
    let bvh = files
        .iter()
        .find(|f| f.extension().is_some_and(|e| e == "bvh"))
        .unwrap();
    let d = motionwarp::bvh::read(bvh).unwrap();
    let metres = dir.path().join("metres.bvh");
    motionwarp::bvh::write_file(&metres, &d.skeleton, &in_unit(&d.full_motion(), 0.01)).unwrap();
    let classify = |model: &Path, file: &Path, extra: &[&str]| {
        Command::new(BIN)
            .args(["classify", "--json", "--model"])
            .arg(model)
            .args(extra)
            .arg(file)
            .output()
            .unwrap()
    };
    let label = |o: &std::process::Output| -> serde_json::Value {
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let l = String::from_utf8_lossy(&o.stdout);
        serde_json::from_str::<serde_json::Value>(l.lines().next().unwrap()).unwrap()["score"]
            .clone()
    };
    let original = label(&classify(&model, bvh, &[]));
    let told = label(&classify(&model, &metres, &["--position-unit", "m"]));
    let scaled = label(&classify(&model, &metres, &["--position-scale", "100"]));
    let untold = label(&classify(&model, &metres, &[]));
    let near = |a: &serde_json::Value, b: &serde_json::Value| {
        (a.as_f64().unwrap() - b.as_f64().unwrap()).abs() < 1e-3
    };
    assert!(
        near(&original, &told) && near(&told, &scaled),
        "{original} {told} {scaled}"
    );
    assert_ne!(untold, original);
    // A model without the unit cannot scale by unit, and says what to do.
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&model).unwrap()).unwrap();
    v.as_object_mut().unwrap().remove("position_unit");
    let old = dir.path().join("old.json");
    std::fs::write(&old, v.to_string()).unwrap();
    let e = classify(&old, &metres, &["--position-unit", "m"]);
    let msg = String::from_utf8_lossy(&e.stderr);
    assert!(!e.status.success() && msg.contains("retrain"), "{msg}");
    let bad = classify(&model, &metres, &["--position-scale", "-1"]);
    assert!(!bad.status.success());
}

#[test]
fn classify_resamples_a_120_fps_clip_and_no_resample_refuses_it_naming_it_once() {
    let dir = tempfile::tempdir().unwrap();
    let model = dir.path().join("model.json");
    train_model(&model);
    let cfg = clip_set(2, 99);
    let files = synth::write_dataset(&dir.path().join("clips"), &cfg).unwrap();
    let mut fast = Vec::new();
    for f in files
        .iter()
        .filter(|f| f.extension().is_some_and(|e| e == "bvh"))
    {
        let d = motionwarp::bvh::read(f).unwrap();
        let m = retime::resample(&d.full_motion(), 1.0 / 120.0);
        let out = dir.path().join(format!(
            "{}-120.bvh",
            f.file_stem().unwrap().to_string_lossy()
        ));
        motionwarp::bvh::write_file(&out, &d.skeleton, &m).unwrap();
        fast.push((f.clone(), out));
    }
    assert!(fast.len() >= 4);
    let classify = |files: &[&Path], extra: &[&str]| {
        Command::new(BIN)
            .args(["classify", "--json", "--model"])
            .arg(&model)
            .args(extra)
            .args(files)
            .output()
            .unwrap()
    };
    let labels = |out: &std::process::Output| -> Vec<serde_json::Value> {
        String::from_utf8_lossy(&out.stdout)
            .lines()
            .map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap()["label"].clone())
            .collect()
    };
    let slow: Vec<&Path> = fast.iter().map(|(a, _)| a.as_path()).collect();
    let quick: Vec<&Path> = fast.iter().map(|(_, b)| b.as_path()).collect();
    let a = classify(&slow, &[]);
    let b = classify(&quick, &[]);
    assert!(a.status.success() && b.status.success());
    assert_eq!(labels(&a), labels(&b));
    let note = String::from_utf8_lossy(&b.stderr);
    assert!(note.contains("120 fps resampled to 30 fps"), "{note}");

    let refused = classify(&quick[..1], &["--no-resample"]);
    assert!(!refused.status.success());
    let err = String::from_utf8_lossy(&refused.stderr);
    let name = quick[0].display().to_string();
    assert_eq!(err.matches(&name).count(), 1, "{err}");
    assert!(err.contains("frame time"), "{err}");
}

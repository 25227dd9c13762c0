//! The 20 distinct synthetic classes (the 7 gestures and 13 composites of them): names,
//! learnability on a performer never trained on, and `motionwarp bench stream` spotting them.

use crate::common::cli::succeeded;
use motionwarp::bvh::Selection;
use motionwarp::classify::Classifier;
use motionwarp::synth::{self, StreamConfig, SynthConfig, CLASSES};
use motionwarp::train::{self, TrainConfig};
use std::collections::BTreeSet;
use std::process::Command;

const BIN: &str = env!("CARGO_BIN_EXE_motionwarp");

#[test]
fn twenty_distinct_names_that_parse() {
    let names = synth::distinct_classes(synth::DISTINCT_CLASSES).unwrap();
    assert_eq!(names.len(), 20);
    assert_eq!(names.iter().collect::<BTreeSet<_>>().len(), 20);
    assert_eq!(&names[..CLASSES.len()], CLASSES);
    let mut parts = BTreeSet::new();
    for n in &names {
        let p = synth::parse_class(n).unwrap_or_else(|| panic!("{n} does not parse"));
        let mut sorted = p.clone();
        sorted.sort_unstable();
        assert!(
            parts.insert(sorted),
            "{n}: the same gestures as another class"
        );
    }
    assert_eq!(synth::distinct_classes(3).unwrap(), CLASSES[..3]);
    assert!(synth::distinct_classes(21).is_none());
    for bad in ["", "wave+", "wave+wave", "jump", "wave+jump"] {
        assert!(synth::parse_class(bad).is_none(), "{bad:?} parsed");
    }
}

#[test]
fn a_composite_moves_the_joints_of_both_gestures() {
    // Same seed and one class each: the same random draws, only the gesture differs.
    let take = |class: &str| {
        synth::generate(&SynthConfig {
            per_class: 1,
            classes: vec![class.into()],
            noise_deg: 0.0,
            ..SynthConfig::default()
        })
        .remove(0)
        .0
    };
    let (wave, kick, both) = (take("wave"), take("kick"), take("wave+kick"));
    let rest = take("wave");
    assert_eq!(rest.values, wave.values, "deterministic");
    let moved = |a: &motionwarp::motion::Motion, b: &motionwarp::motion::Motion, ch: &str| {
        let c = a.index_of(ch).unwrap();
        (0..a.frames())
            .map(|t| (a.frame(t)[c] - b.frame(t)[c]).abs())
            .fold(0.0f32, f32::max)
    };
    // The composite differs from the wave in the leg and from the kick in the forearm.
    assert!(moved(&both, &wave, "UpperLeg_R.Xrotation") > 30.0);
    assert!(moved(&both, &kick, "LowerArm_R.Zrotation") > 30.0);
    // And the default classes are unchanged by the composites' existence.
    assert_eq!(
        synth::takes(&SynthConfig::default()),
        synth::takes(&SynthConfig {
            classes: CLASSES.iter().map(|c| c.to_string()).collect(),
            ..SynthConfig::default()
        })
    );
}

#[test]
fn the_distinct_classes_are_learnable_on_an_unseen_performer() {
    let names = synth::distinct_classes(20).unwrap();
    let takes = synth::takes(&SynthConfig {
        per_class: 6,
        seed: 21,
        classes: names.clone(),
        performers: 3,
        ..SynthConfig::default()
    });
    let (mut train_clips, mut train_labels, mut test) = (Vec::new(), Vec::new(), Vec::new());
    for t in &takes {
        let m = t.data.motion(&Selection::default()).unwrap();
        if t.performer == "p3" {
            test.push((m, t.label.clone()));
        } else {
            train_clips.push(m);
            train_labels.push(t.label.clone());
        }
    }
    assert_eq!(test.len(), 2 * names.len());
    let model = train::fit(
        &train_clips,
        Some(&train_labels),
        &TrainConfig::default(),
        &|_, _| {},
    )
    .unwrap();
    let mut c = Classifier::new(&model);
    let mut right = 0;
    for (m, label) in &test {
        let d = c.classify_motion(m).unwrap();
        if d.label.as_deref() == Some(label.as_str()) {
            right += 1;
        } else {
            eprintln!("{label}: {:?} (rejected {})", d.label, d.rejected);
        }
    }
    // Held-out performer, rejection on: nearly all right.
    assert!(right * 10 >= test.len() * 9, "{right}/{} right", test.len());
}

#[test]
fn the_default_stream_is_what_it_was_and_a_distinct_stream_performs_every_class() {
    let names = synth::distinct_classes(20).unwrap();
    let (_, spans) = synth::stream_data(&StreamConfig {
        gestures: 20,
        classes: names.clone(),
        ..StreamConfig::default()
    });
    let seen: BTreeSet<&str> = spans.iter().map(|s| s.label.as_str()).collect();
    assert_eq!(seen, names.iter().map(String::as_str).collect());
    // Naming the 7 default classes draws the same stream as naming none.
    assert_eq!(
        synth::stream_data(&StreamConfig::default()),
        synth::stream_data(&StreamConfig {
            classes: CLASSES.iter().map(|c| c.to_string()).collect(),
            ..StreamConfig::default()
        })
    );
}

fn bench(extra: &[&str]) -> serde_json::Value {
    let out = Command::new(BIN)
        .args(["bench", "stream", "--performers", "2", "--fps", "60"])
        .args(["--seconds", "12", "--json"])
        .args(extra)
        .output()
        .unwrap();
    succeeded(&out);
    serde_json::from_slice(&out.stdout).unwrap()
}

#[test]
fn bench_stream_spots_the_distinct_classes() {
    let j = bench(&["--classes", "20", "--prototypes-per-class", "2"]);
    assert_eq!(j["model"], "distinct");
    assert_eq!(j["classes"], 20);
    let clusters = j["clusters"].as_u64().unwrap();
    assert!((20..=40).contains(&clusters), "{j}");
    assert_eq!(j["trained_clusters"], clusters);
    assert!(j["gestures"].as_u64().unwrap() >= 4, "{j}");
    assert!(j["events"].as_u64().unwrap() >= 4, "{j}");
    assert!(j["precision"].as_f64().unwrap() >= 0.8, "{j}");
    assert!(j["recall"].as_f64().unwrap() >= 0.8, "{j}");

    let j = bench(&["--classes", "4", "--prototypes-per-class", "2", "--copies"]);
    assert_eq!(j["model"], "copies");
    assert_eq!(j["clusters"], 8);
    assert_eq!(j["trained_clusters"], 7);
    assert!(j["precision"].as_f64().unwrap() >= 0.8, "{j}");
}

#[test]
fn bench_stream_refuses_more_distinct_classes_than_it_has() {
    let out = Command::new(BIN)
        .args(["bench", "stream", "--classes", "21", "--seconds", "1"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("--classes 21") && err.contains("--copies"),
        "{err}"
    );
}

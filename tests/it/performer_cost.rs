//! What a new performer costs the daemon: joining runs no classification (each spotter is
//! made from a template warmed up once at load, sharing its read-only model data and taking
//! its buffer sizes), and its push allocates nothing after (`recognizer_alloc_model`). The
//! memory a performer reserves (zeroed, untouched until used) and the time a join takes with
//! the real 58-cluster Bandai model are printed, never asserted; `tools/soak_join.py joins`
//! measures the daemon's worker CPU and RSS per join.

use crate::common::counting_alloc::{allocs, arm, live_bytes};
use crate::common::data::bandai;
use motionwarp::bvh::{self, Selection};
use motionwarp::daemon::{spotting_loader, Engine, Spotting};
use motionwarp::model::Model;
use motionwarp::recognizer::{Recognizer, RecognizerConfig};
use motionwarp::segment::SegmentConfig;
use motionwarp::synth::{self, SynthConfig};
use motionwarp::train::{self, TrainConfig};
use std::time::Instant;

/// Both ways of spotting, as `serve` makes them.
fn spottings() -> [(&'static str, Spotting); 2] {
    [
        ("segments", Spotting::Segments(SegmentConfig::default())),
        ("windows", Spotting::Windows(RecognizerConfig::default())),
    ]
}

/// The engine `serve` would load from `model` (written to a temporary file and read back,
/// as the daemon does).
fn engine(model: &Model, how: &Spotting) -> Engine {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("model.json");
    model.save(&path).unwrap();
    spotting_loader(how.clone())(&path).unwrap()
}

/// (bytes a performer's spotter holds, allocations, seconds) per join, over `n` joins.
fn join_cost(engine: &Engine, n: usize) -> (f64, f64, f64) {
    let mut kept = Vec::with_capacity(n);
    let (bytes, count) = (live_bytes(), allocs());
    let t = Instant::now();
    arm(true);
    for _ in 0..n {
        kept.push((engine.make)());
    }
    arm(false);
    let secs = t.elapsed().as_secs_f64();
    let per = |x: f64| x / n as f64;
    (
        per((live_bytes() - bytes) as f64),
        per((allocs() - count) as f64),
        per(secs),
    )
}

#[test]
fn a_new_performer_classifies_nothing() {
    let (clips, labels): (Vec<_>, Vec<_>) = synth::generate(&SynthConfig {
        per_class: 3,
        seed: 5,
        ..SynthConfig::default()
    })
    .into_iter()
    .unzip();
    let model = train::fit(&clips, Some(&labels), &TrainConfig::default(), &|_, _| {}).unwrap();
    for (name, how) in spottings() {
        let engine = engine(&model, &how);
        let first = (engine.make)();
        assert_eq!(first.rounds().0, 0, "{name}: joining ran a round");
    }
    // The recogniser's template warms up once; the performers made from it do not.
    let template = Recognizer::new(&model, &RecognizerConfig::default()).unwrap();
    assert!(template.classifier().windows() > 0);
    assert_eq!(template.another().classifier().windows(), 0);
}

#[test]
fn real_data_joining_classifies_nothing() {
    let Some(dir) = bandai() else { return };
    let csv = std::fs::read_to_string(dir.join("labels.csv")).unwrap();
    let (clips, labels): (Vec<_>, Vec<_>) = csv
        .lines()
        .skip(1)
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            let m = bvh::load(&dir.join(f[0]), &Selection::rotations()).unwrap();
            (m, f[1].to_string())
        })
        .unzip();
    let model = train::fit(&clips, Some(&labels), &TrainConfig::default(), &|_, _| {}).unwrap();
    for (name, how) in spottings() {
        let engine = engine(&model, &how);
        let (bytes, count, secs) = join_cost(&engine, 16);
        eprintln!(
            "{name}: {} clusters, {} channels: a performer reserves {:.3} MiB in {count:.0} allocations, joins in {:.3} ms (test build)",
            model.clusters.len(),
            model.channels.len(),
            bytes / 1048576.0,
            secs * 1e3
        );
        assert_eq!((engine.make)().rounds().0, 0, "{name}: joining ran a round");
    }
    let template = Recognizer::new(&model, &RecognizerConfig::default()).unwrap();
    assert_eq!(template.another().classifier().windows(), 0);
}

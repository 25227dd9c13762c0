//! Training with the early-abandoning cross-style nearest-prototype search gives the very
//! model training without it gives (the serialised JSON, byte for byte), and the search
//! really abandoned warps. On synthetic clips, and on the real Bandai clips
//! when `../shared/data` is present.

use crate::common::data::bandai;
use motionwarp::bvh::{self, Selection};
use motionwarp::motion::Motion;
use motionwarp::synth::{self, SynthConfig};
use motionwarp::train::{fit_with, FitOptions, FitStats, TrainConfig};

/// Trains with and without pruning; asserts the models are the same file and the
/// counters say what each did. Returns the pruned run's statistics.
fn same_model_both_ways(clips: &[Motion], labels: &[String], cfg: &TrainConfig) -> FitStats {
    let (pruned, with) = fit_with(clips, Some(labels), cfg, &FitOptions::default(), &|_, _| {})
        .expect("training with pruning");
    let (plain, without) = fit_with(
        clips,
        Some(labels),
        cfg,
        &FitOptions { prune: false },
        &|_, _| {},
    )
    .expect("training without pruning");
    assert_eq!(
        serde_json::to_string(&pruned).unwrap(),
        serde_json::to_string(&plain).unwrap(),
        "pruning changed the model"
    );
    assert_eq!(with.cross_candidates, without.cross_candidates);
    assert_eq!(
        without.cross_abandoned, 0,
        "nothing is abandoned without pruning"
    );
    assert!(
        with.cross_candidates > 0,
        "no label has several clusters: the test checks nothing"
    );
    assert!(
        with.cross_abandoned > 0,
        "pruning abandoned none of {} warps",
        with.cross_candidates
    );
    with
}

#[test]
fn synthetic_model_is_the_same_with_and_without_pruning() {
    // Three gestures per label (and a lone one): such a label has at least three clusters,
    // so each clip is searched against at least two other prototypes, and a search over
    // two or more has something to prune.
    let data = synth::generate(&SynthConfig {
        per_class: 9,
        seed: 11,
        ..SynthConfig::default()
    });
    let (clips, classes): (Vec<Motion>, Vec<String>) = data.into_iter().unzip();
    let pair = |c: &str| -> String {
        match c {
            "wave" | "punch" | "bow" => "upper",
            "kick" | "squat" | "clap" => "lower",
            other => other,
        }
        .to_string()
    };
    let labels: Vec<String> = classes.iter().map(|c| pair(c)).collect();
    let stats = same_model_both_ways(&clips, &labels, &TrainConfig::default());
    eprintln!(
        "synthetic: {} of {} warps abandoned",
        stats.cross_abandoned, stats.cross_candidates
    );
}

#[test]
fn real_model_is_the_same_with_and_without_pruning() {
    let Some(dir) = bandai() else {
        return;
    };
    let csv = std::fs::read_to_string(dir.join("labels.csv")).unwrap();
    let (mut clips, mut labels) = (Vec::new(), Vec::new());
    for line in csv.lines().skip(1) {
        let f: Vec<&str> = line.split(',').collect();
        // Two takes of each class and style: every style is its own cluster often enough.
        if ["001", "002"].contains(&f[3]) {
            clips.push(bvh::load(&dir.join(f[0]), &Selection::rotations()).unwrap());
            labels.push(f[1].to_string());
        }
    }
    let stats = same_model_both_ways(&clips, &labels, &TrainConfig::default());
    eprintln!(
        "bandai: {} of {} warps abandoned, cross-style step {:.3} s",
        stats.cross_abandoned, stats.cross_candidates, stats.seconds.cross
    );
}

//! Training's exact pruned search and the warp symmetry it relies on.

use super::gates::{nearest_prototype, Candidate};
use super::*;
use crate::warp::{Sequence, WarpConfig, Warper};
use rand::{rngs::StdRng, Rng, SeedableRng};

fn walk(rng: &mut StdRng, curves: usize) -> Sequence {
    let frames = rng.gen_range(15..25);
    walk_of(rng, frames, curves)
}

fn walk_of(rng: &mut StdRng, frames: usize, curves: usize) -> Sequence {
    Sequence::from_values(
        &crate::synth::random_walk(rng, frames, curves, 5.0, 1.0),
        curves,
    )
}

/// Whatever the hints say (here: random, so often farthest first), the pruned search
/// finds the full search's minimum and key bit for bit, and does abandon warps.
#[test]
fn nearest_prototype_is_exact_under_any_hint_order() {
    let mut rng = StdRng::seed_from_u64(5);
    let curves = 4;
    let names: Vec<String> = (0..curves).map(|k| format!("J{}.C{k}", k / 2)).collect();
    let mut abandoned = 0;
    for mode in crate::warp::Mode::ALL {
        let cfg = WarpConfig {
            band: 4,
            mode,
            ..WarpConfig::default()
        };
        let mut w = Warper::new(cfg, Layout::new(&names, mode, None));
        for _ in 0..40 {
            let x = walk(&mut rng, curves);
            let seqs: Vec<Sequence> = (0..rng.gen_range(2..7))
                .map(|_| walk(&mut rng, curves))
                .collect();
            // A duplicate prototype makes a tie, which must go to the smaller key.
            let dup = seqs[0].clone();
            let mut protos: Vec<Candidate> = seqs
                .iter()
                .chain(std::iter::once(&dup))
                .enumerate()
                .map(|(k, seq)| Candidate {
                    key: k,
                    seq,
                    hint: rng.gen(),
                })
                .collect();
            let (full, none) = nearest_prototype(&mut w, &mut protos, &x, false);
            let (pruned, a) = nearest_prototype(&mut w, &mut protos, &x, true);
            assert_eq!(none, 0);
            assert_eq!(full.0.to_bits(), pruned.0.to_bits(), "{mode}");
            assert_eq!(full.1, pruned.1, "{mode}");
            abandoned += a;
        }
    }
    assert!(abandoned > 0, "no warp was abandoned");
}

/// What the δ matrix's one-warp shortcut rests on: for equal lengths, warping B onto A
/// costs what warping A onto B costs, bit for bit, in every mode and measure, on the
/// kernel this build runs.
#[test]
fn equal_lengths_warp_symmetrically() {
    let mut rng = StdRng::seed_from_u64(9);
    for curves in [1usize, 3, 4, 17, 68] {
        let names: Vec<String> = (0..curves).map(|k| format!("J{}.C{k}", k / 3)).collect();
        for mode in crate::warp::Mode::ALL {
            for measure in crate::measure::MeasureKind::ALL {
                for band in [1usize, 4, 12] {
                    let cfg = WarpConfig {
                        band,
                        mode,
                        measure,
                    };
                    let weights: Vec<f32> = (0..curves).map(|_| rng.gen_range(0.5..2.0)).collect();
                    let mut w = Warper::new(cfg, Layout::new(&names, mode, Some(&weights)));
                    for _ in 0..20 {
                        let n = rng.gen_range(2..90);
                        let a = walk_of(&mut rng, n, curves);
                        let b = walk_of(&mut rng, n, curves);
                        let (ab, ba) = (w.cost(&a, &b), w.cost(&b, &a));
                        assert_eq!(
                            ab.to_bits(),
                            ba.to_bits(),
                            "{curves} curves, {mode}, {measure:?}, band {band}, {n} frames"
                        );
                    }
                }
            }
        }
    }
}

/// The held-out trainings report each group as it is trained, and progress changes nothing
/// in the models they make.
#[test]
fn held_out_progress_counts_every_group_and_changes_nothing() {
    let cfg = crate::synth::SynthConfig {
        per_class: 3,
        seed: 11,
        classes: vec!["wave".into(), "squat".into()],
        ..Default::default()
    };
    let (clips, labels): (Vec<Motion>, Vec<String>) =
        crate::synth::generate(&cfg).into_iter().unzip();
    let groups: Vec<String> = (0..clips.len()).map(|i| format!("g{}", i % 3)).collect();
    let tc = TrainConfig::default();
    let seen = std::sync::Mutex::new(Vec::new());
    let with = held_out_with_progress(&clips, &labels, &groups, &tc, &|d, t| {
        seen.lock().unwrap().push((d, t))
    })
    .unwrap();
    let mut seen = seen.into_inner().unwrap();
    seen.sort();
    assert_eq!(seen, vec![(0, 3), (1, 3), (2, 3), (3, 3)]);
    let without = held_out(&clips, &labels, &groups, &tc).unwrap();
    let bare = |m: &Model| {
        let mut v = serde_json::to_value(m).unwrap();
        v["training"] = serde_json::Value::Null;
        v
    };
    assert_eq!(with.len(), without.len());
    for (a, b) in with.iter().zip(&without) {
        assert_eq!((&a.group, &a.test), (&b.group, &b.test));
        assert_eq!(bare(&a.model), bare(&b.model));
    }
}

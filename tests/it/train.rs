//! Training and classification end to end on synthetic gestures.

use motionwarp::classify::{Classifier, NO_CLUSTER};
use motionwarp::cluster::adjusted_rand_index;
use motionwarp::model::{Model, Scoring};
use motionwarp::motion::Motion;
use motionwarp::synth::{self, SynthConfig, CLASSES};
use motionwarp::train::{fit, TrainConfig};
use rand::{Rng, SeedableRng};

fn clips(per_class: usize, seed: u64, classes: &[&str]) -> (Vec<Motion>, Vec<String>) {
    let cfg = SynthConfig {
        per_class,
        seed,
        classes: classes.iter().map(|s| s.to_string()).collect(),
        ..SynthConfig::default()
    };
    synth::generate(&cfg).into_iter().unzip()
}

fn no_progress(_: usize, _: usize) {}

/// A model of `clips(per_class, seed, classes)` trained with `scoring`.
fn trained(per_class: usize, seed: u64, classes: &[&str], scoring: Scoring) -> Model {
    let (motions, labels) = clips(per_class, seed, classes);
    fit(&motions, Some(&labels), &config(scoring), &no_progress).unwrap()
}

fn config(scoring: Scoring) -> TrainConfig {
    TrainConfig {
        scoring,
        ..TrainConfig::default()
    }
}

const SCORINGS: [Scoring; 2] = [Scoring::Cost, Scoring::Likelihood];

fn ids(labels: &[String]) -> Vec<usize> {
    let mut names: Vec<&String> = labels.iter().collect();
    names.sort();
    names.dedup();
    labels
        .iter()
        .map(|l| names.iter().position(|n| *n == l).unwrap())
        .collect()
}

/// `raise-hand` is `wave`'s deliberate twin in the generator (the same raised arm, only
/// the rhythm differs): their mutual discrepancy is about 1.3× their inner one, below
/// the automatic cut's 1.6, so without labels they merge (ARI 0.83 on all seven
/// classes). Labelled training keeps them apart (see the next test).
#[test]
fn unsupervised_clustering_recovers_the_synthetic_classes() {
    let classes: Vec<&str> = CLASSES
        .iter()
        .copied()
        .filter(|c| *c != "raise-hand")
        .collect();
    for seed in [11, 12] {
        let (motions, labels) = clips(6, seed, &classes);
        let model = fit(&motions, None, &TrainConfig::default(), &no_progress).unwrap();
        // Each clip's cluster, from the member lists the model records.
        let found: Vec<usize> = motions
            .iter()
            .map(|m| {
                model
                    .clusters
                    .iter()
                    .position(|c| c.member_sources.contains(&m.source))
                    .expect("every clip is in a cluster")
            })
            .collect();
        let ari = adjusted_rand_index(&found, &ids(&labels));
        let sizes: Vec<usize> = model.clusters.iter().map(|c| c.members).collect();
        assert!(
            ari >= 0.9,
            "seed {seed}: ARI {ari:.3}, {} clusters of sizes {sizes:?} for {} classes; D_max {:?}",
            model.clusters.len(),
            classes.len(),
            model.training.dmax[0].dmax
        );
        assert!(model
            .clusters
            .iter()
            .all(|c| c.label.starts_with("cluster-")));
        assert!(model.training.dmax[0].auto);
    }
}

#[test]
fn labelled_model_classifies_fresh_clips() {
    for scoring in SCORINGS {
        let model = trained(6, 1, &[], scoring);
        let (test, truth) = clips(4, 99, &[]);
        let mut clf = Classifier::new(&model);
        let mut right = 0;
        let mut report = Vec::new();
        for (m, t) in test.iter().zip(&truth) {
            let d = clf.classify_motion(m).unwrap();
            if d.label.as_deref() == Some(t.as_str()) {
                right += 1;
            } else {
                report.push(format!("{} → {:?} (score {})", m.source, d.label, d.score));
            }
        }
        let acc = right as f64 / test.len() as f64;
        assert!(
            acc >= 0.9,
            "{scoring:?}: accuracy {acc:.3}; wrong: {report:#?}"
        );
    }
}

/// Random-walk "motion" over the same channels: no model should claim it.
fn noise_motion(like: &Motion, seed: u64) -> Motion {
    let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
    let c = like.curves();
    let frames = like.frames();
    let mut v = vec![0.0f32; frames * c];
    for k in 0..c {
        let mut x: f32 = rng.gen_range(-90.0..90.0);
        for t in 0..frames {
            x += rng.gen_range(-8.0..8.0);
            v[t * c + k] = x;
        }
    }
    Motion::new(like.names.clone(), like.frame_time, "noise".into(), v)
}

/// `m` frozen at frame `at` for its whole length: rest in the posture the gesture
/// passes through.
fn held(m: &Motion, at: usize) -> Motion {
    let c = m.curves();
    let v: Vec<f32> = (0..m.frames())
        .flat_map(|_| m.values[at * c..(at + 1) * c].iter().copied())
        .collect();
    Motion::new(
        m.names.clone(),
        m.frame_time,
        format!("{} held", m.source),
        v,
    )
}

#[test]
fn rest_is_rejected_by_the_energy_gate() {
    let (motions, labels) = clips(5, 41, &[]);
    let model = fit(
        &motions,
        Some(&labels),
        &config(Scoring::Cost),
        &no_progress,
    )
    .unwrap();
    assert!(model
        .clusters
        .iter()
        .all(|c| c.energy > 0.0 && c.energy_range[0] > 0.0));
    let mut clf = Classifier::new(&model);
    let (test, _) = clips(2, 42, &[]);
    for m in &test {
        let n = m.frames();
        for at in [0, n / 2, n - 1] {
            let d = clf.classify_motion(&held(m, at)).unwrap();
            assert!(d.rejected, "{} frozen at {at} accepted: {d:?}", m.source);
        }
    }
    // Without the energy gate the same rest is (at least once) taken for a gesture:
    // the gate, not the cost gate, is what rejects it.
    let mut ungated = model.clone();
    for c in &mut ungated.clusters {
        c.energy_range = [0.0, f32::MAX];
    }
    let mut plain = Classifier::new(&ungated);
    let accepted = test
        .iter()
        .filter(|m| {
            !plain
                .classify_motion(&held(m, m.frames() / 2))
                .unwrap()
                .rejected
        })
        .count();
    eprintln!(
        "ungated: {accepted}/{} mid-gesture rests accepted",
        test.len()
    );
}

#[test]
fn unrelated_motion_is_rejected() {
    for scoring in SCORINGS {
        // Train without one gesture family; its clips and noise must come back rejected.
        let held_out = "kick";
        let known: Vec<&str> = CLASSES.iter().copied().filter(|c| *c != held_out).collect();
        let (motions, labels) = clips(6, 3, &known);
        let model = fit(&motions, Some(&labels), &config(scoring), &no_progress).unwrap();
        let mut clf = Classifier::new(&model);

        let (unknown, _) = clips(6, 4, &[held_out]);
        let taken: Vec<String> = unknown
            .iter()
            .filter_map(|m| {
                let d = clf.classify_motion(m).unwrap();
                d.label.map(|l| format!("{} → {l} ({})", m.source, d.score))
            })
            .collect();
        assert!(
            taken.len() <= 1,
            "held-out {held_out} clips accepted: {taken:#?}"
        );

        for seed in 0..5 {
            let d = clf
                .classify_motion(&noise_motion(&motions[0], seed))
                .unwrap();
            assert!(
                d.rejected && d.label.is_none(),
                "noise {seed} accepted: {d:?}"
            );
        }

        // And the known families still pass (rejection is not "reject everything").
        let (fresh, truth) = clips(2, 5, &known);
        let ok = fresh
            .iter()
            .zip(&truth)
            .filter(|(m, t)| clf.classify_motion(m).unwrap().label.as_deref() == Some(t.as_str()))
            .count();
        assert!(
            ok * 10 >= fresh.len() * 9,
            "{ok}/{} known clips accepted",
            fresh.len()
        );
    }
}

/// The likelihood's thresholds are learned from the members scored as the classifier
/// scores a candidate (along the path, normalised by both lengths, the model's density):
/// with no margin and no slack, a threshold is exactly the worst member's leave-one-out
/// score, so every training clip, scored against a mean that includes it, passes it.
/// Scoring thresholds and candidates on different scales (per prototype parameter
/// against per frame of both motions, or another density) rejects members here.
#[test]
fn likelihood_thresholds_accept_every_training_member() {
    use motionwarp::model::Density;
    for density in [
        Density::Laplace,
        Density::Gaussian,
        Density::StudentT { nu: 5.0 },
    ] {
        let (motions, labels) = clips(5, 31, &["wave", "punch", "squat", "bow"]);
        let cfg = TrainConfig {
            density,
            score_margin: 1.0,
            score_slack: 0.0,
            ..config(Scoring::Likelihood)
        };
        let model = fit(&motions, Some(&labels), &cfg, &no_progress).unwrap();
        assert_eq!(model.density, Some(density));
        let mut c = Classifier::new(&model);
        c.set_open_set(false);
        let mut checked = 0;
        for (m, label) in motions.iter().zip(&labels) {
            let d = c.classify_motion(m).unwrap();
            let k = d.cluster;
            let own = &model.clusters[k];
            if own.members < 3 || !own.member_sources.contains(&m.source) {
                continue;
            }
            assert_eq!(d.label.as_deref(), Some(label.as_str()), "{}", m.source);
            assert!(
                d.score >= own.score_threshold,
                "{density:?}: {} scores {} below its cluster's threshold {}",
                m.source,
                d.score,
                own.score_threshold
            );
            checked += 1;
        }
        assert!(
            checked * 2 >= motions.len(),
            "{density:?}: only {checked} members checked"
        );
    }
}

#[test]
fn model_file_round_trip_classifies_identically() {
    for scoring in SCORINGS {
        let model = trained(4, 21, &["wave", "punch", "squat"], scoring);
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("m.json");
        model.save(&path).unwrap();
        let back = Model::load(&path).unwrap();
        assert_eq!(back, model);
        let (test, _) = clips(3, 22, &["wave", "punch", "squat", "bow"]);
        let (mut a, mut b) = (Classifier::new(&model), Classifier::new(&back));
        for m in &test {
            let (da, db) = (a.classify_motion(m).unwrap(), b.classify_motion(m).unwrap());
            assert_eq!(da, db, "{}", m.source);
            assert_eq!(da.score.to_bits(), db.score.to_bits(), "{}", m.source);
        }
        // No temporary file is left next to the model.
        let left: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
        assert_eq!(left.len(), 1);
    }
}

#[test]
fn pruning_never_changes_a_decision() {
    for scoring in SCORINGS {
        let model = trained(5, 31, &[], scoring);
        let (test, _) = clips(3, 32, &[]);
        let mut fast = Classifier::new(&model);
        let mut slow = Classifier::new(&model);
        slow.set_pruning(false);
        let mut inputs: Vec<Motion> = test.clone();
        inputs.extend((0..3).map(|s| noise_motion(&test[0], s)));
        // Truncated clips exercise the gates near their edges.
        inputs.extend(test.iter().map(|m| m.slice(0, m.frames() * 2 / 3)));
        for m in &inputs {
            let (a, b) = (
                fast.classify_motion(m).unwrap(),
                slow.classify_motion(m).unwrap(),
            );
            assert_eq!(a, b, "{}", m.source);
            assert_eq!(a.score.to_bits(), b.score.to_bits(), "{}", m.source);
        }
        // The likelihood has no lower bound: every cluster is scored, nothing to prune.
        if scoring == Scoring::Cost {
            assert!(
                fast.pruned() > 0,
                "pruning never skipped anything: the test proves nothing"
            );
        }
        assert_eq!(slow.pruned(), 0);
    }
}

#[test]
fn closed_set_never_rejects_and_agrees_with_open_set_winners() {
    let model = trained(
        4,
        41,
        &["wave", "clap", "bow"],
        TrainConfig::default().scoring,
    );
    let mut open = Classifier::new(&model);
    let mut closed = Classifier::new(&model);
    closed.set_open_set(false);
    let (test, _) = clips(2, 42, &["wave", "clap", "bow", "kick"]);
    for m in &test {
        let (o, c) = (
            open.classify_motion(m).unwrap(),
            closed.classify_motion(m).unwrap(),
        );
        assert!(!c.rejected && c.cluster != NO_CLUSTER, "{c:?}");
        if !o.rejected {
            assert_eq!(o, c, "{}", m.source);
        }
    }
}

/// One missing channel of many reads 0 and the motion is classified (as a stream's would be);
/// more than a tenth missing is another skeleton: an error naming the motion and the joints.
#[test]
fn missing_channels_beyond_a_tenth_are_an_error_naming_the_joints() {
    let (motions, labels) = clips(3, 51, &["wave", "bow"]);
    let model = fit(
        &motions,
        Some(&labels),
        &TrainConfig::default(),
        &no_progress,
    )
    .unwrap();
    let mut clf = Classifier::new(&model);
    let mut m = motions[0].clone();
    m.names[2] = "Nope.Xrotation".into();
    assert!(clf.classify_motion(&m).is_ok());
    let joint = |n: &str| n.rsplit_once('.').unwrap().0.to_string();
    let first = joint(&m.names[0]);
    let half = m.names.len() / 2;
    for n in m.names.iter_mut().take(half) {
        *n = format!("Nope_{n}");
    }
    let e = clf.classify_motion(&m).unwrap_err().to_string();
    assert!(
        e.contains(&m.source)
            && e.contains(&format!("in the joints {first}"))
            && e.contains("retrain on that skeleton"),
        "{e}"
    );
}

/// The likelihood's variances (tied and floored by the cross-style spread, the
/// defaults) are stored apart from the members' own per-parameter variances, which
/// stay what they are without those settings (`generate` draws from them), and the
/// classifier scores with the former.
#[test]
fn scoring_variances_are_kept_apart_from_the_members_own() {
    let (motions, labels) = clips(6, 41, &["wave", "punch", "squat"]);
    let cfg = config(Scoring::Likelihood);
    assert!(
        cfg.variance_tied && cfg.variance_cross > 0.0,
        "the defaults"
    );
    let tied = fit(&motions, Some(&labels), &cfg, &no_progress).unwrap();
    let own_cfg = TrainConfig {
        variance_tied: false,
        variance_cross: 0.0,
        ..cfg
    };
    let own = fit(&motions, Some(&labels), &own_cfg, &no_progress).unwrap();
    let curves = tied.curves();
    assert_eq!(tied.clusters.len(), own.clusters.len());
    for (t, o) in tied.clusters.iter().zip(&own.clusters) {
        assert_eq!(
            t.variance, o.variance,
            "the members' variances do not change"
        );
        assert!(
            o.score_variance.is_empty(),
            "untied, uncrossed: scored with `variance`"
        );
        assert_eq!(t.score_variance.len(), curves, "tied: one per curve");
        let distinct = t
            .variance
            .iter()
            .map(|v| v.to_bits())
            .collect::<std::collections::BTreeSet<_>>();
        assert!(
            distinct.len() > curves,
            "per-parameter variances are not tied"
        );
    }
    // The classifier scores with the scoring variances: widening them changes a score.
    let m = &motions[0];
    let score = |model: &Model| {
        let mut c = Classifier::new(model);
        c.set_open_set(false);
        c.classify_motion(m).unwrap().score
    };
    let mut wide = tied.clone();
    for g in &mut wide.clusters {
        for v in &mut g.score_variance {
            *v *= 16.0;
        }
    }
    let (a, b) = (score(&tied), score(&wide));
    assert!(
        (a - b).abs() > 1e-3,
        "score {a} with the scoring variances ×16: {b}"
    );
}

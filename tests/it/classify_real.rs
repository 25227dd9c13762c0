//! On the real Bandai clips (skipped when `../shared/data` is absent): pruning with lower
//! bounds and early abandoning never changes a decision, and a model trained on four
//! styles labels the fifth, with rejection on, at least as well as 1-NN over its clips.

use crate::common::data::bandai;
use motionwarp::bvh::{self, Selection};
use motionwarp::classify::Classifier;
use motionwarp::model::Scoring;
use motionwarp::motion::Motion;
use motionwarp::train::{fit, TrainConfig};

/// (motion, content, style) for takes `takes` of every class and style.
fn load(dir: &std::path::Path, takes: &[&str]) -> Vec<(Motion, String, String)> {
    let csv = std::fs::read_to_string(dir.join("labels.csv")).unwrap();
    csv.lines()
        .skip(1)
        .filter_map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            takes.contains(&f[3]).then(|| {
                let m = bvh::load(&dir.join(f[0]), &Selection::rotations()).unwrap();
                (m, f[1].to_string(), f[2].to_string())
            })
        })
        .collect()
}

#[test]
fn real_data_pruning_is_exact_and_unseen_style_is_labelled() {
    let Some(dir) = bandai() else { return };
    let clips = load(&dir, &["001", "002", "003"]);
    let held = "elderly";
    let (train, test): (Vec<_>, Vec<_>) = clips.into_iter().partition(|c| c.2 != held);
    let motions: Vec<Motion> = train.iter().map(|c| c.0.clone()).collect();
    let labels: Vec<String> = train.iter().map(|c| c.1.clone()).collect();
    for scoring in [Scoring::Cost, Scoring::Likelihood] {
        let lik = scoring == Scoring::Likelihood;
        let cfg = TrainConfig {
            scoring,
            variance_tied: lik,
            variance_cross: if lik { 1.0 } else { 0.0 },
            ..TrainConfig::default()
        };
        check(&motions, &labels, &test, &cfg, held);
    }
}

/// The acceptance criterion of training: over every leave-one-style-out fold of all 300
/// clips, the default model *with rejection* labels at least as many unseen-style clips
/// right as 1-NN over the fold's training clips on the same features (a model whose
/// every clip is its own cluster, closed set).
#[test]
fn real_data_open_set_models_match_one_nearest_neighbour_on_unseen_styles() {
    let Some(dir) = bandai() else { return };
    let clips = load(&dir, &["001", "002", "003", "004", "005", "006"]);
    let mut styles: Vec<&str> = clips.iter().map(|c| c.2.as_str()).collect();
    styles.sort();
    styles.dedup();
    let (mut open_right, mut knn_right) = (0, 0);
    for held in styles {
        let (train, test): (Vec<_>, Vec<_>) = clips.iter().partition(|c| c.2 != held);
        let motions: Vec<Motion> = train.iter().map(|c| c.0.clone()).collect();
        let labels: Vec<String> = train.iter().map(|c| c.1.clone()).collect();
        let model = fit(&motions, Some(&labels), &TrainConfig::default(), &|_, _| {}).unwrap();
        let knn_cfg = TrainConfig {
            dmax: Some(0.0),
            ..TrainConfig::default()
        };
        let knn = fit(&motions, Some(&labels), &knn_cfg, &|_, _| {}).unwrap();
        assert_eq!(knn.clusters.len(), motions.len());
        let mut clf = Classifier::new(&model);
        let mut nn = Classifier::new(&knn);
        nn.set_open_set(false);
        let right = |c: &mut Classifier| {
            test.iter()
                .filter(|(m, label, _)| {
                    c.classify_motion(m).unwrap().label.as_deref() == Some(label)
                })
                .count()
        };
        let (o, k) = (right(&mut clf), right(&mut nn));
        eprintln!(
            "held out {held}: models (open set) {o}/{}, 1-NN {k}",
            test.len()
        );
        open_right += o;
        knn_right += k;
    }
    eprintln!(
        "all folds: models (open set) {open_right}/{}, 1-NN {knn_right}",
        clips.len()
    );
    assert!(
        open_right >= knn_right,
        "the generic models with rejection ({open_right}) label fewer unseen-style clips than 1-NN ({knn_right})"
    );
}

fn check(
    motions: &[Motion],
    labels: &[String],
    test: &[(Motion, String, String)],
    cfg: &TrainConfig,
    held: &str,
) -> usize {
    let model = fit(motions, Some(labels), cfg, &|_, _| {}).unwrap();
    let mut fast = Classifier::new(&model);
    let mut slow = Classifier::new(&model);
    slow.set_pruning(false);
    let mut closed = Classifier::new(&model);
    closed.set_open_set(false);
    let mut right = 0;
    let mut open_right = 0;
    for (m, label, _) in test {
        let (a, b) = (
            fast.classify_motion(m).unwrap(),
            slow.classify_motion(m).unwrap(),
        );
        assert_eq!(a, b, "{}", m.source);
        assert_eq!(a.score.to_bits(), b.score.to_bits(), "{}", m.source);
        if a.label.as_deref() == Some(label) {
            open_right += 1;
        }
        if closed.classify_motion(m).unwrap().label.as_deref() == Some(label) {
            right += 1;
        }
    }
    eprintln!(
        "{:?}: held-out style {held}: {right}/{} right (closed set); pruned {} of {} cluster evaluations",
        cfg.scoring,
        test.len(),
        fast.pruned(),
        test.len() * model.clusters.len()
    );
    // Ten classes: chance is 10 %. Both scorings are held to half right: the paper's
    // likelihood scored per prototype parameter with per-parameter Gaussians measured
    // 23/60 on this style; along the path with tied Laplace densities 48/60.
    assert!(
        right * 2 >= test.len(),
        "{:?}: {right}/{} right",
        cfg.scoring,
        test.len()
    );
    open_right
}

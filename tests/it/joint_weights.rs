//! Learned per-joint weights (the paper's `w_l`, `train::joint_weights`) on synthetic
//! gestures where one joint carries nothing but noise.

use motionwarp::bvh::Selection;
use motionwarp::classify::Classifier;
use motionwarp::model::Model;
use motionwarp::motion::Motion;
use motionwarp::synth::{self, SynthConfig};
use motionwarp::train::{self, joint_weights, TrainConfig, WeightConfig};
use rand::{Rng, SeedableRng};

/// The noisy joint: the head, which no synthetic gesture moves.
const NOISY: &str = "Head";
/// Its swings, degrees: at 40° uniform weights still get every held-out clip right, at
/// 60–150° they get 2–3 of 42 wrong.
const AMPLITUDE: f32 = 90.0;

/// Synthetic takes of three performers; every rotation of [`NOISY`] replaced by smooth
/// random swings (a few sines of random frequency and phase, ±[`AMPLITUDE`]): the same in every
/// class, so it only hides which gesture is which.
fn noisy_clips() -> (Vec<Motion>, Vec<String>, Vec<String>) {
    let cfg = SynthConfig {
        per_class: 6,
        seed: 7,
        performers: 3,
        ..SynthConfig::default()
    };
    let mut rng = rand::rngs::StdRng::seed_from_u64(11);
    let mut out = (Vec::new(), Vec::new(), Vec::new());
    for t in synth::takes(&cfg) {
        let mut m = t.data.motion(&Selection::default()).unwrap();
        let cols: Vec<usize> = (0..m.curves())
            .filter(|&c| Motion::joint_of(&m.names[c]) == NOISY)
            .collect();
        assert_eq!(cols.len(), 3, "{:?}", m.names);
        let c = m.curves();
        for &k in &cols {
            let waves: Vec<(f32, f32)> = (0..3)
                .map(|_| {
                    (
                        rng.gen_range(1.0..6.0),
                        rng.gen_range(0.0..std::f32::consts::TAU),
                    )
                })
                .collect();
            for f in 0..m.frames() {
                let s = f as f32 * m.frame_time * std::f32::consts::TAU;
                m.values[f * c + k] = waves
                    .iter()
                    .map(|(hz, ph)| AMPLITUDE / 3.0 * (hz * s + ph).sin())
                    .sum();
            }
        }
        out.0.push(m);
        out.1.push(t.label);
        out.2.push(t.performer);
    }
    out
}

/// Closed-set decisions of `model` on `test` that name the right label.
fn right(model: &Model, test: &[(&Motion, &String)]) -> usize {
    let mut c = Classifier::new(model);
    c.set_open_set(false);
    test.iter()
        .filter(|(m, l)| c.classify_motion(m).unwrap().label.as_ref() == Some(*l))
        .count()
}

#[test]
fn learned_weights_beat_uniform_ones_with_a_noisy_joint() {
    let (clips, labels, performers) = noisy_clips();
    let cfg = TrainConfig::default();
    let mut who: Vec<&String> = performers.iter().collect();
    who.sort();
    who.dedup();
    let (mut uniform, mut learned, mut total) = (0, 0, 0);
    for p in who {
        let (tr, te): (Vec<usize>, Vec<usize>) =
            (0..clips.len()).partition(|&i| &performers[i] != p);
        let c: Vec<Motion> = tr.iter().map(|&i| clips[i].clone()).collect();
        let l: Vec<String> = tr.iter().map(|&i| labels[i].clone()).collect();
        let g: Vec<String> = tr.iter().map(|&i| performers[i].clone()).collect();
        let test: Vec<(&Motion, &String)> = te.iter().map(|&i| (&clips[i], &labels[i])).collect();

        let plain = train::fit(&c, Some(&l), &cfg, &|_, _| {}).unwrap();
        let lw = joint_weights::learn(&c, &l, &g, &cfg, &WeightConfig::default()).unwrap();
        let w = lw.joints[NOISY];
        assert!(
            w <= 0.5,
            "without {p}: the noisy joint keeps weight {w} ({:?})",
            lw.joints
        );
        assert!(lw.nearest_after >= lw.nearest_before, "{lw:?}");
        let weighted = train::fit(
            &c,
            Some(&l),
            &TrainConfig {
                joint_weights: lw.all(),
                ..cfg.clone()
            },
            &|_, _| {},
        )
        .unwrap();
        uniform += right(&plain, &test);
        learned += right(&weighted, &test);
        total += test.len();
    }
    // Held-out performers: the learned weights must do strictly better (equal weights
    // would tie, so the test fails if learning left them uniform).
    assert!(
        learned > uniform,
        "learned weights {learned} of {total} right, uniform {uniform}"
    );
    eprintln!("learned weights {learned} of {total} right, uniform {uniform}");
}

#[test]
fn a_given_joint_weight_is_kept_and_the_model_round_trips_what_was_learned() {
    let (clips, labels, performers) = noisy_clips();
    let cfg = TrainConfig {
        joint_weights: [("Hips".to_string(), 2.0)].into_iter().collect(),
        ..TrainConfig::default()
    };
    let wc = WeightConfig {
        rounds: 1,
        ..WeightConfig::default()
    };
    let lw = joint_weights::learn(&clips, &labels, &performers, &cfg, &wc).unwrap();
    assert!(
        !lw.joints.contains_key("Hips"),
        "a given weight is not learned"
    );
    assert_eq!(lw.all()["Hips"], 2.0);
    let mut model = train::fit(
        &clips,
        Some(&labels),
        &TrainConfig {
            joint_weights: lw.all(),
            ..cfg
        },
        &|_, _| {},
    )
    .unwrap();
    model.learned_weights = Some(lw.clone());
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("m.json");
    model.save(&path).unwrap();
    let back = Model::load(&path).unwrap();
    assert_eq!(back.learned_weights, Some(lw));
    assert_eq!(back.weights, model.weights);
    // A bad weight in the file is refused with its joint named.
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    v["learned_weights"]["joints"][NOISY] = serde_json::json!(-1.0);
    std::fs::write(&path, v.to_string()).unwrap();
    let e = Model::load(&path).unwrap_err().to_string();
    assert!(e.contains(NOISY), "{e}");
}

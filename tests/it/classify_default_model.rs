//! The shipped `models/default.json` loads and labels freshly generated synthetic clips.
//!
//! Rebuild it with:
//! `motionwarp synth --out target/synth && motionwarp train target/synth --labels target/synth/labels.csv --label-column label --out models/default.json`

use motionwarp::classify::Classifier;
use motionwarp::model::Model;
use motionwarp::synth::{self, SynthConfig};

#[test]
fn shipped_model_classifies_fresh_synthetic_clips() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/models/default.json");
    let model = Model::load(path).unwrap_or_else(|e| panic!("{e}"));
    let mut clf = Classifier::new(&model);
    // Seeds other than the training seed (1): clips the model never saw.
    let mut wrong = Vec::new();
    let mut total = 0;
    for seed in [101, 202] {
        let cfg = SynthConfig {
            per_class: 4,
            seed,
            ..SynthConfig::default()
        };
        for (m, label) in synth::generate(&cfg) {
            let d = clf.classify_motion(&m).unwrap();
            total += 1;
            if d.label.as_deref() != Some(label.as_str()) {
                wrong.push(format!(
                    "{} ({label}) → {:?}, score {}",
                    m.source, d.label, d.score
                ));
            }
        }
    }
    assert!(
        wrong.len() * 20 <= total,
        "{} of {total} wrong: {wrong:#?}",
        wrong.len()
    );
    // Every class of the generator has a model.
    for c in synth::CLASSES {
        assert!(model.labels().any(|l| l == c), "no model for {c}");
    }
}

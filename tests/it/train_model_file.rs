//! Damaged model files are refused with an error that says what is wrong and where.

use motionwarp::model::{Model, ModelError};
use motionwarp::synth::{self, SynthConfig};
use motionwarp::train::{fit, TrainConfig};
use std::path::Path;

fn model_json() -> String {
    let cfg = SynthConfig {
        per_class: 3,
        seed: 5,
        classes: vec!["wave".into(), "squat".into()],
        ..SynthConfig::default()
    };
    let (m, l): (Vec<_>, Vec<_>) = synth::generate(&cfg).into_iter().unzip();
    fit(&m, Some(&l), &TrainConfig::default(), &|_, _| {})
        .unwrap()
        .to_json()
}

fn load_text(text: &str) -> Result<Model, ModelError> {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("damaged.json");
    std::fs::write(&p, text).unwrap();
    Model::load(&p)
}

fn err(text: &str) -> String {
    let s = match load_text(text) {
        Ok(_) => panic!("a damaged model was accepted"),
        Err(e) => e.to_string(),
    };
    assert!(
        s.contains("damaged.json"),
        "error does not name the file: {s}"
    );
    s
}

#[test]
fn intact_model_loads() {
    let m = load_text(&model_json()).unwrap();
    assert_eq!(m.clusters.len(), 2);
}

#[test]
fn bad_version() {
    let mut v: serde_json::Value = serde_json::from_str(&model_json()).unwrap();
    v["schema_version"] = serde_json::json!(99);
    let j = serde_json::to_string(&v).unwrap();
    let e = err(&j);
    assert!(
        e.contains("schema_version 99")
            && e.contains(&format!(
                "versions 1 to {}",
                motionwarp::model::SCHEMA_VERSION
            )),
        "{e}"
    );
}

#[test]
fn nan_and_out_of_range_values() {
    let v: serde_json::Value = serde_json::from_str(&model_json()).unwrap();
    // JSON has no NaN: a writer that emits it leaves a bare token (parse error) ...
    let mut text = serde_json::to_string_pretty(&v).unwrap();
    let first_var = text.find("\"variance\": [").unwrap();
    let at = first_var + "\"variance\": [".len();
    let end = at + text[at..].find(',').unwrap();
    text.replace_range(at..end, "\n NaN");
    let e = err(&text);
    assert!(e.contains("line") && e.contains("column"), "{e}");
    // ... or null (serde_json's rendering of NaN): both refused with a position.
    let mut v2 = v.clone();
    v2["clusters"][1]["mean"][7] = serde_json::Value::Null;
    let e = err(&serde_json::to_string(&v2).unwrap());
    assert!(e.contains("null") && e.contains("line"), "{e}");
    // A number too large for f32 becomes infinite: refused by validation, with the place.
    let mut v3 = v.clone();
    v3["clusters"][1]["variance"][7] = serde_json::json!(1e300);
    let e = err(&serde_json::to_string(&v3).unwrap());
    assert!(
        e.contains("clusters[1].variance[7]") && e.contains("inf"),
        "{e}"
    );
    // A zero variance would divide by zero.
    let mut v4 = v;
    v4["clusters"][0]["variance"][3] = serde_json::json!(0.0);
    let e = err(&serde_json::to_string(&v4).unwrap());
    assert!(e.contains("clusters[0].variance[3]"), "{e}");
}

#[test]
fn energy_gate_fields() {
    let v: serde_json::Value = serde_json::from_str(&model_json()).unwrap();
    let mut bad = v.clone();
    bad["clusters"][0]["energy_range"] = serde_json::json!([2.0, 1.0]);
    let e = err(&serde_json::to_string(&bad).unwrap());
    assert!(e.contains("clusters[0].energy_range"), "{e}");
    let mut neg = v.clone();
    neg["clusters"][1]["energy"] = serde_json::json!(-1.0);
    let e = err(&serde_json::to_string(&neg).unwrap());
    assert!(e.contains("clusters[1].energy"), "{e}");
    // A model written before the energy gate has neither field: it loads, ungated.
    let mut old = v;
    for c in old["clusters"].as_array_mut().unwrap() {
        let c = c.as_object_mut().unwrap();
        c.remove("energy");
        c.remove("energy_range");
    }
    let m = load_text(&serde_json::to_string(&old).unwrap()).unwrap();
    assert!(m
        .clusters
        .iter()
        .all(|c| c.energy == 0.0 && c.energy_range == [0.0, f32::MAX]));
}

#[test]
fn missing_field() {
    let mut v: serde_json::Value = serde_json::from_str(&model_json()).unwrap();
    v["clusters"][0].as_object_mut().unwrap().remove("mean");
    let e = err(&serde_json::to_string(&v).unwrap());
    assert!(e.contains("missing field `mean`"), "{e}");
    let mut v: serde_json::Value = serde_json::from_str(&model_json()).unwrap();
    v.as_object_mut().unwrap().remove("schema_version");
    let e = err(&serde_json::to_string(&v).unwrap());
    assert!(e.contains("schema_version"), "{e}");
}

#[test]
fn truncated_json() {
    let j = model_json();
    // Cut after a separator, so the file ends between values (cut inside a number, the
    // parser rightly reports an invalid number instead).
    let cut = j[..j.len() / 2].rfind(',').unwrap() + 1;
    let e = err(&j[..cut]);
    assert!(e.contains("EOF") && e.contains("truncated"), "{e}");
    let e = err("");
    assert!(e.contains("not a valid model file"), "{e}");
}

#[test]
fn shape_mismatch() {
    let mut v: serde_json::Value = serde_json::from_str(&model_json()).unwrap();
    v["clusters"][1]["prototype"]
        .as_array_mut()
        .unwrap()
        .truncate(10);
    let e = err(&serde_json::to_string(&v).unwrap());
    assert!(
        e.contains("clusters[1].prototype") && e.contains("has 10 values"),
        "{e}"
    );
    let mut v: serde_json::Value = serde_json::from_str(&model_json()).unwrap();
    v["weights"].as_array_mut().unwrap().pop();
    let e = err(&serde_json::to_string(&v).unwrap());
    assert!(e.contains("`weights`"), "{e}");
    let mut v: serde_json::Value = serde_json::from_str(&model_json()).unwrap();
    v["channels"][5] = serde_json::json!("Other.Zrotation");
    let e = err(&serde_json::to_string(&v).unwrap());
    assert!(e.contains("feature_names"), "{e}");
}

#[test]
fn missing_file_names_it() {
    let e = Model::load(Path::new("/nonexistent/model.json")).unwrap_err();
    assert!(e.to_string().contains("/nonexistent/model.json"), "{e}");
}

#[test]
fn save_is_atomic_and_refuses_invalid_models() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("m.json");
    let good: Model = serde_json::from_str(&model_json()).unwrap();
    good.save(&p).unwrap();
    let mut bad = good.clone();
    bad.clusters[0].variance[0] = f32::NAN;
    assert!(bad.save(&p).is_err());
    // The good file is untouched and nothing temporary is left behind.
    assert_eq!(Model::load(&p).unwrap(), good);
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
}

/// A model with the version 3 fields (a discriminative layer, relative positions) comes back
/// from its file equal; one written before them loads with raw positions and no layer; a
/// layer that does not fit the clusters is refused by name.
#[test]
fn version_3_fields_round_trip_and_older_files_load() {
    use motionwarp::rescore::{FitConfig, Rescorer};
    let mut m: Model = serde_json::from_str(&model_json()).unwrap();
    let mut classes: Vec<String> = m.clusters.iter().map(|c| c.label.clone()).collect();
    classes.sort();
    classes.dedup();
    let x = [0.0, 1.0, 1.0, 0.0, 0.1, 0.9, 0.8, 0.2];
    m.rescore = Some(Rescorer::fit(
        classes,
        Vec::new(),
        &x,
        &[0, 1, 0, 1],
        &FitConfig::default(),
    ));
    assert!(m.features.relative_positions);
    let back = load_text(&m.to_json()).unwrap();
    assert_eq!(back.rescore, m.rescore);
    assert_eq!(back.features, m.features);

    let mut old: serde_json::Value = serde_json::from_str(&model_json()).unwrap();
    old["schema_version"] = serde_json::json!(2);
    old["features"]
        .as_object_mut()
        .unwrap()
        .remove("relative_positions");
    let old = load_text(&serde_json::to_string(&old).unwrap()).unwrap();
    assert!(
        !old.features.relative_positions,
        "older files meant raw positions"
    );
    assert!(old.rescore.is_none());

    let mut bad: serde_json::Value = serde_json::from_str(&m.to_json()).unwrap();
    bad["rescore"]["classes"] = serde_json::json!(["wave", "jump"]);
    let e = err(&serde_json::to_string(&bad).unwrap());
    assert!(e.contains("rescore") && e.contains("squat"), "{e}");
}

/// A version 8 layer reads the step rate beside the costs: it comes back from its file, and
/// one whose model's features hold no root height is refused on load, not when classifying.
#[test]
fn version_8_step_rate_round_trips_and_needs_a_root_height() {
    use motionwarp::bvh::Selection;
    use motionwarp::rescore::{FitConfig, Rescorer};
    let takes = synth::takes(&SynthConfig {
        per_class: 3,
        seed: 5,
        classes: vec!["wave".into(), "squat".into()],
        ..SynthConfig::default()
    });
    let sel = Selection::rotations().with_root_position();
    let clips: Vec<_> = takes.iter().map(|t| t.data.motion(&sel).unwrap()).collect();
    let labels: Vec<String> = takes.iter().map(|t| t.label.clone()).collect();
    let mut with_height = fit(&clips, Some(&labels), &TrainConfig::default(), &|_, _| {}).unwrap();
    assert!(with_height
        .feature_names
        .iter()
        .any(|n| n.ends_with(".Yposition")));
    let mut classes = labels.clone();
    classes.sort();
    classes.dedup();
    let cues = motionwarp::cadence::CUES.map(String::from).to_vec();
    let x = [
        0.0, 1.0, 0.9, -0.1, 1.0, 0.0, 0.9, 0.3, 0.1, 0.9, 0.8, -0.2, 0.8, 0.2, 0.9, 0.2,
    ];
    let layer = Rescorer::fit(classes, cues, &x, &[0, 1, 0, 1], &FitConfig::default());
    with_height.rescore = Some(layer.clone());
    let back = load_text(&with_height.to_json()).unwrap();
    assert_eq!(back.rescore, with_height.rescore);
    motionwarp::classify::Classifier::try_new(&back).unwrap();

    let mut without: Model = serde_json::from_str(&model_json()).unwrap();
    assert!(!without
        .feature_names
        .iter()
        .any(|n| n.ends_with(".Yposition")));
    without.rescore = Some(layer);
    let e = err(&without.to_json());
    assert!(e.contains("root height"), "{e}");
}

//! The 1-NN baseline and leave-one-group-out on synthetic curves, and on a subset of
//! the real Bandai clips when `../shared/data` is present.

use crate::common::cli::succeeded;
use crate::common::data::bandai;
use crate::common::svg::Svg;
use motionwarp::eval::{self, CostNorm};
use motionwarp::measure::MeasureKind;
use motionwarp::motion::Motion;
use motionwarp::warp::{Mode, Sequence, WarpConfig, Warper};

fn names() -> Vec<String> {
    vec![
        "A.Xrotation".into(),
        "A.Yrotation".into(),
        "B.Xrotation".into(),
    ]
}

/// Class k is a distinct curve shape; the group (style) changes speed and amplitude.
fn clip(class: usize, style: usize, take: usize) -> Sequence {
    let frames = 30 + 7 * style + take;
    let amp = 20.0 + 5.0 * style as f32;
    let curves: Vec<Vec<f32>> = (0..3)
        .map(|c| {
            (0..frames)
                .map(|t| {
                    let x = t as f32 / frames as f32 * std::f32::consts::TAU;
                    let shape = match class {
                        0 => (x + c as f32).sin(),
                        1 => (2.0 * x).cos() * if c == 1 { -1.0 } else { 1.0 },
                        _ => (x / 2.0).sin().powi(2) - 0.5 * c as f32,
                    };
                    amp * shape + 0.3 * ((t * 7 + take * 13 + c) % 5) as f32
                })
                .collect()
        })
        .collect();
    Sequence::from_motion(&Motion::from_curves(
        names(),
        1.0 / 30.0,
        "s".into(),
        &curves,
    ))
}

#[test]
fn nearest_neighbour_with_abandoning_matches_brute_force() {
    let cfg = WarpConfig {
        measure: MeasureKind::VddtwSum,
        band: 5,
        mode: Mode::Independent,
    };
    let train: Vec<Sequence> = (0..9).map(|i| clip(i % 3, i / 3, i)).collect();
    let refs: Vec<&Sequence> = train.iter().collect();
    for norm in [CostNorm::None, CostNorm::Length] {
        for q in 0..4 {
            let query = clip(q % 3, 3, q);
            let mut w = Warper::for_names(cfg, &names());
            let (k, d) = eval::nearest_neighbour(&mut w, norm, &refs, &query).unwrap();
            let brute: Vec<f32> = train
                .iter()
                .map(|t| {
                    let c = w.cost(t, &query);
                    match norm {
                        CostNorm::None => c,
                        CostNorm::Length => c / (t.frames() + query.frames()) as f32,
                    }
                })
                .collect();
            let min = brute.iter().cloned().fold(f32::INFINITY, f32::min);
            assert_eq!(d, min);
            assert_eq!(brute[k], min);
        }
    }
}

#[test]
fn leave_one_style_out_knn_on_synthetic_classes() {
    let (mut seqs, mut labels, mut groups) = (Vec::new(), Vec::new(), Vec::new());
    for style in 0..3 {
        for class in 0..3 {
            for take in 0..2 {
                seqs.push(clip(class, style, take));
                labels.push(format!("class{class}"));
                groups.push(format!("style{style}"));
            }
        }
    }
    let cfg = WarpConfig {
        measure: MeasureKind::Dtw,
        band: 6,
        mode: Mode::Dependent,
    };
    let n = names();
    let pred = eval::nearest_neighbour_by_group(&seqs, &labels, &groups, CostNorm::Length, || {
        Warper::for_names(cfg, &n)
    });
    let report = eval::leave_one_group_out::<_, _, _, ()>(&labels, &groups, |f| {
        // The neighbour of a test clip must come from another style.
        Ok(f.test.iter().map(|&i| pred[i].clone()).collect())
    })
    .unwrap();
    assert_eq!(report.folds.len(), 3);
    assert_eq!(report.pooled.total(), 18);
    assert!(
        report.pooled.accuracy() > 0.9,
        "{}",
        report.pooled.to_text()
    );
}

#[test]
fn real_data_leave_one_style_out_knn_is_far_above_chance() {
    let Some(dir) = bandai() else { return };
    // Take 001 and 002 of every class and style: 100 clips, 10 classes (chance 0.1).
    let mut files: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .filter_map(|e| {
            let n = e.unwrap().file_name().to_string_lossy().to_string();
            (n.ends_with("_001.bvh") || n.ends_with("_002.bvh")).then_some(n)
        })
        .collect();
    files.sort();
    assert_eq!(files.len(), 100);
    let out = assert_cmd::Command::cargo_bin("motionwarp")
        .unwrap()
        .arg("eval")
        .arg("--knn")
        .arg("--labels")
        .arg(dir.join("labels.csv"))
        .args([
            "--label-column",
            "content",
            "--hold-out-column",
            "style",
            "--measure",
            "dtw",
            "--band",
            "4",
        ])
        .args([
            "--mode",
            "dependent",
            "--norm",
            "length",
            "--downsample",
            "3",
            "--json",
        ])
        .args(files.iter().map(|f| dir.join(f)))
        .output()
        .unwrap();
    succeeded(&out);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["clips"], 100);
    assert_eq!(v["folds"].as_object().unwrap().len(), 5);
    let acc = v["accuracy"].as_f64().unwrap();
    assert!(acc > 0.5, "leave-one-style-out 1-NN accuracy {acc}");
}

#[test]
fn model_leave_one_performer_out_on_synthetic_clips() {
    let dir = tempfile::tempdir().unwrap();
    let data = dir.path().join("data");
    let bin = || assert_cmd::Command::cargo_bin("motionwarp").unwrap();
    bin()
        .args([
            "synth",
            "--per-class",
            "6",
            "--performers",
            "3",
            "--classes",
            "wave,squat,bow",
        ])
        .arg("--out")
        .arg(&data)
        .assert()
        .success();
    let model = dir.path().join("m.json");
    bin()
        .arg("train")
        .arg("--labels")
        .arg(data.join("labels.csv"))
        .args(["--label-column", "label", "--out"])
        .arg(&model)
        .arg(&data)
        .assert()
        .success();
    let plot = dir.path().join("confusion.svg");
    let out = bin()
        .arg("eval")
        .arg("--model")
        .arg(&model)
        .arg("--labels")
        .arg(data.join("labels.csv"))
        .args([
            "--label-column",
            "label",
            "--hold-out-column",
            "performer",
            "--json",
        ])
        .arg("--plot")
        .arg(&plot)
        .arg(&data)
        .output()
        .unwrap();
    succeeded(&out);
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["method"], "model");
    assert_eq!(v["clips"], 18);
    assert_eq!(v["folds"].as_object().unwrap().len(), 3);
    // Three classes: chance is a third.
    let acc = v["closed_set_accuracy"].as_f64().unwrap();
    assert!(acc > 0.6, "closed-set accuracy {acc}");
    // The picture: a shaded and an outlined cell per class and column (the last column
    // the rejections), the counts in the cells adding up to the clips, every class named
    // on both axes.
    let svg = Svg::read(&plot);
    let (k, clips) = (3, 18);
    let cells = |fill_none: bool| {
        svg.of("rect")
            .filter(|m| m.num("width") == 44.0 && m.num("height") == 44.0)
            .filter(|m| (m.attr("fill") == "none") == fill_none)
            .count()
    };
    assert_eq!((cells(false), cells(true)), (k * (k + 1), k * (k + 1)));
    let texts = svg.texts();
    let counted: usize = texts.iter().filter_map(|t| t.parse::<usize>().ok()).sum();
    assert_eq!(counted, clips, "{texts:?}");
    for c in ["wave", "squat", "bow"] {
        assert_eq!(
            texts.iter().filter(|t| **t == c).count(),
            2,
            "{c}: {texts:?}"
        );
    }
    assert!(texts.contains(&"rejected"), "{texts:?}");
    assert!(
        texts
            .iter()
            .any(|t| t.starts_with("accuracy") && t.ends_with(&format!(" of {clips})"))),
        "{texts:?}"
    );
    // A setting that does not exist is a clear error.
    let bad = bin()
        .arg("eval")
        .arg("--model")
        .arg(&model)
        .arg("--labels")
        .arg(data.join("labels.csv"))
        .args(["--label-column", "label", "--hold-out-column", "performer"])
        .args(["--train-set", "no_such=1"])
        .arg(&data)
        .output()
        .unwrap();
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("no training setting `no_such`"));
    // The settings of --knn are refused with a model, which brings its own (they were
    // ignored while --help showed their defaults as if they applied).
    let knn_only = bin()
        .arg("eval")
        .arg("--model")
        .arg(&model)
        .arg("--labels")
        .arg(data.join("labels.csv"))
        .args(["--band", "3", "--rotation", "euler"])
        .arg(&data)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&knn_only.stderr);
    assert!(!knn_only.status.success(), "{err}");
    assert!(err.contains("--band, --rotation only with --knn"), "{err}");
}

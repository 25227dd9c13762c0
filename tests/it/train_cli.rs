//! `motionwarp train` and `motionwarp classify` as users run them.

use crate::common::cli::{stdout_of, succeeded};
use assert_cmd::Command;
use motionwarp::model::Model;
use motionwarp::synth::{self, SynthConfig};
use std::path::Path;

fn mw() -> Command {
    Command::cargo_bin("motionwarp").unwrap()
}

fn dataset(dir: &Path, seed: u64, classes: &[&str]) {
    let cfg = SynthConfig {
        per_class: 4,
        seed,
        classes: classes.iter().map(|s| s.to_string()).collect(),
        ..SynthConfig::default()
    };
    synth::write_dataset(dir, &cfg).unwrap();
}

#[test]
fn train_then_classify_json_with_a_bad_file() {
    let tmp = tempfile::tempdir().unwrap();
    let train_dir = tmp.path().join("train");
    dataset(&train_dir, 7, &["wave", "squat", "bow"]);
    let model = tmp.path().join("out/model.json");
    let out = mw()
        .args(["train", train_dir.to_str().unwrap(), "--labels"])
        .arg(train_dir.join("labels.csv"))
        .args(["--label-column", "label", "--out"])
        .arg(&model)
        .output()
        .unwrap();
    let stdout = stdout_of(&out);
    // The dendrogram summary names every label and D_max.
    for l in ["wave", "squat", "bow"] {
        assert!(stdout.contains(&format!("{l}: 4 clips")), "{stdout}");
    }
    assert!(stdout.contains("D_max"), "{stdout}");
    // Not a terminal: no progress bar on stderr, but a plain line per stage.
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        !stderr.contains('\r') && !stderr.contains('\u{1b}'),
        "{stderr}"
    );
    assert!(stderr.contains("train: δ matrix 18/18 pairs ("), "{stderr}");
    assert!(stderr.contains("train: held-out models 1/"), "{stderr}");
    let last = stderr
        .lines()
        .rfind(|l| l.starts_with("train: held-out models "))
        .unwrap();
    let (done, total) = last["train: held-out models ".len()..]
        .split_once(' ')
        .unwrap()
        .0
        .split_once('/')
        .unwrap();
    assert_eq!(done, total, "{stderr}");
    let m = Model::load(&model).unwrap();
    assert_eq!(m.training.clips, 12);
    assert!(!m.training.created.is_empty());

    let test_dir = tmp.path().join("test");
    dataset(&test_dir, 8, &["wave", "squat"]);
    let bad = tmp.path().join("broken.bvh");
    std::fs::write(&bad, "HIERARCHY\nROOT Hips\n{\n").unwrap();
    let out = mw()
        .args(["classify", "--model"])
        .arg(&model)
        .arg(&bad)
        .arg(&test_dir)
        .arg("--json")
        .output()
        .unwrap();
    assert!(
        !out.status.success(),
        "a bad file must give a non-zero exit"
    );
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("broken.bvh"), "{stderr}");
    let lines: Vec<serde_json::Value> = String::from_utf8_lossy(&out.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    // Every good file still gets its line after the bad one.
    assert_eq!(lines.len(), 8);
    let mut right = 0;
    for v in &lines {
        let file = v["file"].as_str().unwrap();
        for key in ["label", "cluster", "score", "rejected"] {
            assert!(v.get(key).is_some(), "{v}");
        }
        if v["rejected"].as_bool().unwrap() {
            assert!(v["label"].is_null(), "{v}");
        }
        let truth = Path::new(file).file_name().unwrap().to_str().unwrap();
        if v["label"]
            .as_str()
            .is_some_and(|l| truth.starts_with(&format!("{l}_")))
        {
            right += 1;
        }
    }
    assert!(right >= 7, "{right}/8 right: {lines:#?}");
}

#[test]
fn labels_csv_problems_are_named() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("d");
    dataset(&dir, 9, &["wave", "bow"]);
    // A CSV one folder up with paths relative to it, extra columns, and a missing file.
    let csv = tmp.path().join("labels.csv");
    let mut text = String::from("take,file,style,kind\n");
    for (i, e) in std::fs::read_dir(&dir).unwrap().enumerate() {
        let p = e.unwrap().path();
        let name = p.file_name().unwrap().to_str().unwrap().to_string();
        if name.ends_with(".bvh") && !name.starts_with("bow_004") {
            let kind = name.split('_').next().unwrap();
            text.push_str(&format!("{i},d/{name},x,{kind}\n"));
        }
    }
    std::fs::write(&csv, &text).unwrap();
    let model = tmp.path().join("m.json");
    let run = |col: &str| {
        mw().args(["train", dir.to_str().unwrap(), "--labels"])
            .arg(&csv)
            .args(["--label-column", col, "--out"])
            .arg(&model)
            .output()
            .unwrap()
    };
    let out = run("kind");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        err.contains("bow_004.bvh") && err.contains("not listed"),
        "{err}"
    );
    let out = run("nope");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("no `nope` column") && err.contains("kind"),
        "{err}"
    );
    // With the missing row added, training works and labels come from `kind`.
    std::fs::write(&csv, format!("{text}99,d/bow_004.bvh,x,bow\n")).unwrap();
    let out = run("kind");
    succeeded(&out);
    let m = Model::load(&model).unwrap();
    let mut labels: Vec<&str> = m.labels().collect();
    labels.dedup();
    assert_eq!(labels, ["bow", "wave"]);
}

#[test]
fn a_labels_row_naming_no_file_is_an_error_naming_the_csv_and_line() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("d");
    dataset(&dir, 9, &["wave", "bow"]);
    let csv = dir.join("labels.csv");
    let text = std::fs::read_to_string(&csv).unwrap();
    let rows = text.lines().count();
    let model = tmp.path().join("m.json");
    let csv_s = csv.to_str().unwrap();
    let dir_s = dir.to_str().unwrap();
    let model_s = model.to_str().unwrap();
    let train = ["train", dir_s, "--labels", csv_s, "--out", model_s];
    let eval = ["eval", "--model", model_s, "--labels", csv_s, dir_s];
    succeeded(&mw().args(train).output().unwrap());
    // A bare name and a path, each naming a file that is not there.
    for bad in ["wave_099.bvh", "sub/bow_001.bvh"] {
        // header `file,label,performer`
        std::fs::write(&csv, format!("{text}{bad},wave,p1\n")).unwrap();
        for args in [&train[..], &eval[..]] {
            let out = mw().args(args).output().unwrap();
            let err = String::from_utf8_lossy(&out.stderr);
            assert!(!out.status.success(), "{args:?} {bad}: {err}");
            let want = format!("{csv_s}: line {}: `{bad}` does not exist", rows + 1);
            assert!(err.contains(&want), "{args:?}: {err}");
        }
    }
}

#[test]
fn unlabelled_training_names_clusters() {
    let tmp = tempfile::tempdir().unwrap();
    dataset(tmp.path(), 10, &["squat", "clap"]);
    let model = tmp.path().join("m.json");
    let out = mw()
        .args(["train", tmp.path().to_str().unwrap(), "--out"])
        .arg(&model)
        .output()
        .unwrap();
    succeeded(&out);
    let m = Model::load(&model).unwrap();
    assert!(m.labels().all(|l| l.starts_with("cluster-")));
    assert_eq!(m.clusters.len(), 2, "{:?}", m.training.dmax);
    assert!(String::from_utf8_lossy(&out.stdout).contains("(all clips): 8 clips → 2 clusters"));
}

/// Each cause of an error is said once: the BVH error's message held its kind's and the I/O
/// error's, which the error chain then printed again (`"abc" is not a number: "abc" is not a
/// number`, `cannot read: No such file…` three times).
#[test]
fn each_cause_of_an_error_is_said_once() {
    let tmp = tempfile::tempdir().unwrap();
    dataset(tmp.path(), 3, &["wave"]);
    let good = std::fs::read_to_string(tmp.path().join("wave_001.bvh")).unwrap();
    let motion = good
        .lines()
        .position(|l| l.starts_with("Frame Time"))
        .unwrap();
    // The first value of the third frame line.
    let bad_line = motion + 4;
    let text: Vec<String> = good
        .lines()
        .enumerate()
        .map(|(i, l)| match i + 1 == bad_line {
            true => format!("abc {}", l.split_once(' ').unwrap().1),
            false => l.to_string(),
        })
        .collect();
    let nan = tmp.path().join("nan.bvh");
    std::fs::write(&nan, text.join("\n") + "\n").unwrap();
    let model = concat!(env!("CARGO_MANIFEST_DIR"), "/models/default.json");
    let missing = tmp.path().join("nope.bvh");
    let runs: [(Vec<&std::ffi::OsStr>, String, &str); 3] = [
        (
            vec![
                "classify".as_ref(),
                "--model".as_ref(),
                model.as_ref(),
                nan.as_os_str(),
            ],
            format!("nan.bvh:{bad_line}: \"abc\" is not a number"),
            "is not a number",
        ),
        (
            vec!["replay".as_ref(), missing.as_os_str()],
            "nope.bvh: cannot read: No such file".into(),
            "No such file",
        ),
        (
            vec!["inspect".as_ref(), nan.as_os_str()],
            format!("nan.bvh:{bad_line}: \"abc\" is not a number"),
            "is not a number",
        ),
    ];
    for (args, want, once) in runs {
        let out = mw().args(&args).output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{args:?}: {err}");
        assert!(err.contains(&want), "{args:?}: {err}");
        assert_eq!(
            err.matches(once).count(),
            1,
            "{args:?}: said more than once: {err}"
        );
    }
}

#[test]
fn train_finds_the_performers_or_learns_no_layer_and_says_which() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("clips");
    dataset(&dir, 3, &["wave", "squat", "bow"]);
    let train = |csv: &Path, out: &Path| {
        let o = mw()
            .args(["train", dir.to_str().unwrap(), "--labels"])
            .arg(csv)
            .arg("--out")
            .arg(out)
            .output()
            .unwrap();
        succeeded(&o);
        (
            Model::load(out).unwrap(),
            String::from_utf8_lossy(&o.stderr).into_owned(),
        )
    };
    // The synthetic labels have a `performer` column: the layers are judged on its groups.
    let (m, err) = train(&dir.join("labels.csv"), &tmp.path().join("a.json"));
    assert!(err.contains("groups of column `performer`"), "{err}");
    assert_eq!(m.training.settings["layers"]["rescore"], true);
    // Without it, and with file names that hold only the label and a take number, no
    // grouping is found: no layer is learned, and stderr says why.
    let csv = std::fs::read_to_string(dir.join("labels.csv")).unwrap();
    let bare: String = csv
        .lines()
        .map(|l| l.rsplit_once(',').unwrap().0.to_string() + "\n")
        .collect();
    let bare_csv = dir.join("bare.csv");
    std::fs::write(&bare_csv, bare).unwrap();
    let (m, err) = train(&bare_csv, &tmp.path().join("b.json"));
    assert!(err.contains("not learned"), "{err}");
    assert!(m.rescore.is_none() && m.accept.is_none());
    assert_eq!(m.training.settings["layers"]["rescore"], false);
}

#[test]
fn classify_refuses_another_skeleton_naming_its_missing_joints_and_takes_one_lacking_a_hand() {
    let tmp = tempfile::tempdir().unwrap();
    let cfg = SynthConfig {
        per_class: 1,
        seed: 3,
        classes: vec!["wave".into()],
        ..SynthConfig::default()
    };
    let files = synth::write_dataset(tmp.path(), &cfg).unwrap();
    let text = std::fs::read_to_string(&files[0]).unwrap();
    assert!(text.contains("ROOT Hips") && text.contains("JOINT Hand_L"));
    // Every joint renamed: another skeleton.
    let other = tmp.path().join("other.bvh");
    std::fs::write(
        &other,
        text.replace("ROOT ", "ROOT cmu_")
            .replace("JOINT ", "JOINT cmu_"),
    )
    .unwrap();
    // One hand renamed: 3 of the model's 51 channels missing.
    let handless = tmp.path().join("handless.bvh");
    std::fs::write(&handless, text.replace("JOINT Hand_L", "JOINT Glove_L")).unwrap();
    let model = concat!(env!("CARGO_MANIFEST_DIR"), "/models/default.json");
    let out = mw()
        .args(["classify", "--model", model])
        .arg(&other)
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    for says in [
        "other.bvh",
        "lacks 51 of the model's 51 channels",
        "in the joints Hips, Spine, Chest",
        "more",
        "retrain on that skeleton, or map its joints onto the model's by name",
    ] {
        assert!(err.contains(says), "{says:?} in {err}");
    }
    let out = mw()
        .args(["classify", "--model", model, "--json"])
        .arg(&handless)
        .output()
        .unwrap();
    let stdout = stdout_of(&out);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(stdout.contains("handless.bvh"), "{stdout}");
}

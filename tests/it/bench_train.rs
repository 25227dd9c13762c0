//! `motionwarp bench train`: the JSON counts the pairs training warps, the δ storage is
//! that many floats, δ and the clustering sums together take at most N² floats, and
//! the same-run baselines train the same model.

use crate::common::cli::succeeded;
use std::process::Command;

const BIN: &str = env!("CARGO_BIN_EXE_motionwarp");

fn bench(extra: &[&str]) -> serde_json::Value {
    let out = Command::new(BIN)
        .args(["bench", "train", "--json"])
        .args(extra)
        .output()
        .unwrap();
    succeeded(&out);
    serde_json::from_slice(&out.stdout).unwrap()
}

fn int(j: &serde_json::Value, k: &str) -> u64 {
    j[k].as_u64().unwrap_or_else(|| panic!("no {k} in {j}"))
}

#[test]
fn unlabelled_training_warps_every_pair_in_n_squared_floats() {
    let j = bench(&["--clips", "41", "--classes", "5", "--baseline-threads", "1"]);
    assert_eq!(j["labels"], false);
    assert_eq!(int(&j, "clips"), 41);
    assert_eq!(int(&j, "pairs"), 41 * 40 / 2);
    // Two warps a pair, one when both clips have the same length.
    let warps = int(&j, "warps");
    assert!(warps > 41 * 40 / 2 && warps <= 41 * 40, "{j}");
    assert_eq!(int(&j, "delta_bytes"), 4 * int(&j, "pairs"));
    // The agglomeration's f32 sums between groups: one a pair, so δ and they together,
    // the peak of what grows with N², stay within N² floats.
    assert_eq!(int(&j, "cluster_bytes"), 4 * int(&j, "pairs"));
    assert!(int(&j, "delta_bytes") + int(&j, "cluster_bytes") <= int(&j, "n2_float_bytes"));
    assert_eq!(int(&j["baseline"], "threads"), 1);
    let workers = j["worker_cpu_seconds"].as_array().unwrap();
    assert_eq!(workers.len() as u64, int(&j, "threads"), "{j}");
    assert!(j["steps_seconds"]["delta"].as_f64().unwrap() > 0.0, "{j}");
}

#[test]
fn clips_of_one_length_take_one_warp_a_pair() {
    let j = bench(&["--clips", "20", "--classes", "4", "--frames", "50"]);
    assert_eq!(int(&j, "pairs"), 20 * 19 / 2);
    assert_eq!(int(&j, "warps"), int(&j, "pairs"));
    assert_eq!(j["mean_frames"].as_f64(), Some(50.0));
}

#[test]
fn labelled_training_warps_pairs_inside_labels_and_prunes_exactly() {
    // 5 classes × 9 takes: 45 clips, 5 labels of 9; a low ratio splits the performers of
    // a label into clusters, so the cross-style search runs.
    let j = bench(&[
        "--clips",
        "45",
        "--classes",
        "5",
        "--labels",
        "--auto-dmax-ratio",
        "1.05",
        "--baseline-no-pruning",
    ]);
    assert_eq!(j["labels"], true);
    assert_eq!(int(&j, "pairs"), 5 * (9 * 8 / 2));
    assert!(int(&j, "cross_candidates") > 0, "{j}");
    // The baseline trained the same model byte for byte, or the command failed.
    assert!(j["no_pruning"]["cross_seconds"].as_f64().is_some(), "{j}");
}

//! `motionwarp plot align` and `motionwarp train --dendrogram`: the SVG files parse, and
//! they hold what was computed: every matched pair, the path, the band, every merge, the
//! cut and every clip's name.

use crate::common::cli::succeeded;
use crate::common::svg;
use assert_cmd::Command;
use motionwarp::bvh::{self, Selection};
use motionwarp::model::Model;
use motionwarp::synth::{self, SynthConfig};
use motionwarp::warp::{Sequence, WarpConfig, Warper};
use std::path::Path;

fn mw() -> Command {
    Command::cargo_bin("motionwarp").unwrap()
}

fn dataset(dir: &Path, per_class: usize, classes: &[&str]) {
    let cfg = SynthConfig {
        per_class,
        seed: 3,
        classes: classes.iter().map(|s| s.to_string()).collect(),
        ..SynthConfig::default()
    };
    synth::write_dataset(dir, &cfg).unwrap();
}

/// The number of points and the stroke of every `polyline`, the number of points of every
/// `polygon`, and the texts of the SVG (parsed and its root checked by [`svg::Svg::read`]).
struct Svg {
    polylines: Vec<(usize, String)>,
    polygons: Vec<usize>,
    texts: Vec<String>,
}

fn parse(path: &Path) -> Svg {
    let svg = svg::Svg::read(path);
    Svg {
        polylines: svg
            .of("polyline")
            .map(|m| (m.points(), m.attr("stroke").to_string()))
            .collect(),
        polygons: svg.of("polygon").map(|m| m.points()).collect(),
        texts: svg.texts().into_iter().map(String::from).collect(),
    }
}

#[test]
fn align_draws_every_matched_pair_the_path_its_band_and_the_warped_curve() {
    let tmp = tempfile::tempdir().unwrap();
    dataset(tmp.path(), 2, &["wave"]);
    let (a, b) = (
        tmp.path().join("wave_001.bvh"),
        tmp.path().join("wave_002.bvh"),
    );
    assert!(a.exists() && b.exists(), "synth names its files otherwise");
    // The curve that moves most in A.
    let ma = bvh::load(&a, &Selection::rotations()).unwrap();
    let mb = bvh::load(&b, &Selection::rotations()).unwrap();
    let range = |c: &[f32]| {
        c.iter().copied().fold(f32::MIN, f32::max) - c.iter().copied().fold(f32::MAX, f32::min)
    };
    let k = (0..ma.curves())
        .max_by(|&x, &y| range(&ma.curve(x)).total_cmp(&range(&ma.curve(y))))
        .unwrap();
    let curve = ma.names[k].clone();
    let svg_path = tmp.path().join("pics/align.svg");
    std::fs::create_dir_all(svg_path.parent().unwrap()).unwrap();
    let out = mw()
        .args(["plot", "align"])
        .args([&a, &b])
        .args(["--curve", &curve, "--band", "10", "--out"])
        .arg(&svg_path)
        .output()
        .unwrap();
    succeeded(&out);
    // The same warp, computed here.
    let (ca, cb) = (ma.curve(k), mb.curve(mb.index_of(&curve).unwrap()));
    let cfg = WarpConfig {
        band: 10,
        ..WarpConfig::default()
    };
    let w = Warper::for_names(cfg, std::slice::from_ref(&curve)).warp(
        &Sequence::from_values(&ca, 1),
        &Sequence::from_values(&cb, 1),
    );
    let (n, m, steps) = (ca.len(), cb.len(), w.paths[0].len());
    let svg = parse(&svg_path);
    let with = |p: usize| svg.polylines.iter().filter(|(q, _)| *q == p).count();
    // One line per matched pair (plus the legends' samples).
    assert!(
        with(2) >= steps,
        "{} two-point lines for {steps} pairs",
        with(2)
    );
    // A twice (over B and under the warped B) and B warped onto A's frames: n points each.
    assert!(
        with(n) >= 3 + usize::from(m == n) + usize::from(steps == n),
        "{:?}",
        svg.polylines
    );
    assert!(with(m) >= 1 && with(steps) >= 1, "B or the path is missing");
    // The band's outline: both edges of every row of A.
    assert!(svg.polygons.contains(&(2 * n)), "{:?}", svg.polygons);
    assert!(
        svg.texts.iter().any(|t| t.contains(&curve)),
        "{:?}",
        svg.texts
    );
}

#[test]
fn align_names_the_file_without_the_curve() {
    let tmp = tempfile::tempdir().unwrap();
    dataset(tmp.path(), 2, &["wave"]);
    let out = mw()
        .args(["plot", "align"])
        .arg(tmp.path().join("wave_001.bvh"))
        .arg(tmp.path().join("wave_002.bvh"))
        .args(["--curve", "Nobody.Xrotation", "--out"])
        .arg(tmp.path().join("x.svg"))
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("wave_001.bvh") && err.contains("Nobody.Xrotation"),
        "{err}"
    );
    assert!(!tmp.path().join("x.svg").exists());
}

#[test]
fn the_dendrogram_draws_every_merge_the_cut_and_every_clip() {
    let tmp = tempfile::tempdir().unwrap();
    let classes = ["wave", "squat"];
    let per = 5;
    dataset(tmp.path(), per, &classes);
    let (model, svg_path) = (tmp.path().join("m.json"), tmp.path().join("d.svg"));
    let out = mw()
        .arg("train")
        .arg(tmp.path())
        .arg("--labels")
        .arg(tmp.path().join("labels.csv"))
        .arg("--out")
        .arg(&model)
        .arg("--dendrogram")
        .arg(&svg_path)
        .output()
        .unwrap();
    succeeded(&out);
    let model = Model::load(&model).unwrap();
    let svg = parse(&svg_path);
    // Each merge is one bracket of four points; n − 1 merges per label.
    let brackets = svg.polylines.iter().filter(|(p, _)| *p == 4).count();
    assert_eq!(brackets, classes.len() * (per - 1), "{:?}", svg.polylines);
    // One D_max line across each panel, in red.
    let cuts = svg
        .polylines
        .iter()
        .filter(|(p, s)| *p == 2 && s.eq_ignore_ascii_case("#FF0000"))
        .count();
    assert!(cuts >= classes.len(), "{:?}", svg.polylines);
    // Every clip under its leaf, and each panel's title tells the clusters the model has.
    for c in classes {
        for i in 0..per {
            let leaf = format!("{c}_{:03}", i + 1);
            assert_eq!(
                svg.texts.iter().filter(|t| **t == leaf).count(),
                1,
                "{leaf}: {:?}",
                svg.texts
            );
        }
        let g = model
            .training
            .dmax
            .iter()
            .find(|g| g.label.as_deref() == Some(c))
            .unwrap();
        let title = format!("{c}: {per} clips, clusters: {}, D_max", g.clusters);
        assert!(
            svg.texts.iter().any(|t| t.starts_with(&title)),
            "{title}: {:?}",
            svg.texts
        );
    }
}

//! (From `engine/src/warp/tests.rs`: in `tests/it` so that they link the engine instead of compiling it
//! once more with its unit tests.)
use motionwarp_engine::measure::{Measure, MeasureKind};
use motionwarp_engine::motion::Motion;
use motionwarp_engine::warp::*;
use proptest::prelude::*;

fn names(c: usize) -> Vec<String> {
    // Two channels per joint, so per-joint mode has real groups.
    (0..c).map(|k| format!("J{}.C{}", k / 2, k % 2)).collect()
}

/// Textbook O(n·m) DTW over the band mask, one path per group: the reference the kernel must match.
fn reference(a: &Sequence, b: &Sequence, layout: &Layout, radius: usize, kind: MeasureKind) -> f32 {
    let (n, m) = (a.frames(), b.frames());
    let mut band = Band::new();
    band.compute(n, m, radius);
    let c = a.curves;
    let mut total = 0.0f64;
    for &(s, e) in &layout.ranges {
        let mut d = vec![vec![f64::INFINITY; m]; n];
        for i in 0..n {
            for j in band.lo[i] as usize..=band.hi[i] as usize {
                let mut cost = 0.0f64;
                for k in s as usize..e as usize {
                    let el = motionwarp_engine::with_measure!(kind, M => M::elem(
                        a.values[i * c + k], a.derivs[i * c + k], b.values[j * c + k], b.derivs[j * c + k]));
                    cost += (layout.weights[k] * el) as f64;
                }
                let best = if i == 0 && j == 0 {
                    0.0
                } else {
                    let mut x = f64::INFINITY;
                    if i > 0 {
                        x = x.min(d[i - 1][j]);
                    }
                    if j > 0 {
                        x = x.min(d[i][j - 1]);
                    }
                    if i > 0 && j > 0 {
                        x = x.min(d[i - 1][j - 1]);
                    }
                    x
                };
                d[i][j] = cost + best;
            }
        }
        total += d[n - 1][m - 1];
    }
    total as f32
}

fn seq(curves: &[Vec<f32>]) -> Sequence {
    let m = Motion::from_curves(names(curves.len()), 1.0, "t".into(), curves);
    Sequence::from_motion(&m)
}

fn cfg(measure: MeasureKind, band: usize, mode: Mode) -> WarpConfig {
    WarpConfig {
        measure,
        band,
        mode,
    }
}

#[test]
fn self_distance_is_zero_for_every_measure_and_mode() {
    let a = seq(&[
        vec![0.0, 1.0, 3.0, 2.0, -1.0, 0.5],
        vec![2.0, 2.0, 1.0, 0.0, 0.0, 1.0],
    ]);
    for kind in MeasureKind::ALL {
        for mode in Mode::ALL {
            let mut w = Warper::for_names(cfg(kind, 2, mode), &names(2));
            assert_eq!(w.cost(&a, &a), 0.0, "{kind} {mode}");
            let r = w.warp(&a, &a);
            assert_eq!(r.cost, 0.0);
            assert_eq!(r.warped, a.values, "{kind} {mode}");
        }
    }
}

#[test]
fn hand_computed_dtw() {
    // A = 0 1 2, B = 0 2: cells |a−b|: row0 (0,2) row1 (1,1) row2 (2,0).
    // D: row0 0 2; row1 1 2; row2 3 1 → cost 1 (path (0,0)(1,0)(2,1) or via (1,1)).
    let a = seq(&[vec![0.0, 1.0, 2.0]]);
    let b = seq(&[vec![0.0, 2.0]]);
    let mut w = Warper::for_names(cfg(MeasureKind::Dtw, 5, Mode::Independent), &names(1));
    assert_eq!(w.cost(&a, &b), 1.0);
}

#[test]
fn hand_computed_derivative_measures() {
    // A = 0 1 3 → D = 1 1 2 ; B = 0 2 3 → D = 2 2 1. Band 0, equal lengths: the diagonal only.
    let a = seq(&[vec![0.0, 1.0, 3.0]]);
    let b = seq(&[vec![0.0, 2.0, 3.0]]);
    // Δv = 0, −1, 0 ; ΔD = −1, −1, 1.
    let expect = [
        (MeasureKind::Dtw, 1.0),                    // 0 + 1 + 0
        (MeasureKind::Ddtw, 3.0),                   // 1 + 1 + 1
        (MeasureKind::Vddtw, 1.0),                  // 0·1 + 1·1 + 0·1
        (MeasureKind::VddtwSum, 2.0 + 2f32.sqrt()), // 1 + √2 + 1
    ];
    for (kind, e) in expect {
        let mut w = Warper::for_names(cfg(kind, 0, Mode::Independent), &names(1));
        let c = w.cost(&a, &b);
        assert!((c - e).abs() < 1e-6, "{kind}: {c} != {e}");
    }
}

#[test]
fn weights_scale_curve_costs() {
    let a = seq(&[vec![0.0, 1.0, 2.0], vec![0.0, 0.0, 0.0]]);
    let b = seq(&[vec![1.0, 2.0, 3.0], vec![1.0, 1.0, 1.0]]);
    let l = Layout::new(&names(2), Mode::Independent, Some(&[2.0, 0.5]));
    let mut w = Warper::new(cfg(MeasureKind::Dtw, 0, Mode::Independent), l);
    // curve 0 costs 3 on the diagonal, curve 1 costs 3: 2·3 + 0.5·3.
    assert_eq!(w.cost(&a, &b), 7.5);
}

#[test]
fn time_warped_copy_warps_back_onto_the_original() {
    let n = 90;
    let f = |t: f32| (t * 6.0).sin() + 0.5 * (t * 2.5).cos();
    let a: Vec<f32> = (0..n).map(|i| f(i as f32 / n as f32)).collect();
    // B: the same curve on a non-linearly warped, longer clock.
    let m = 120;
    let b: Vec<f32> = (0..m)
        .map(|j| {
            let s = j as f32 / m as f32;
            f(s + 0.08 * (s * std::f32::consts::PI).sin())
        })
        .collect();
    for mode in Mode::ALL {
        for kind in [MeasureKind::Dtw, MeasureKind::VddtwSum] {
            let (sa, sb) = (seq(&[a.clone(), a.clone()]), seq(&[b.clone(), b.clone()]));
            let mut w = Warper::for_names(cfg(kind, 20, mode), &names(2));
            let r = w.warp(&sa, &sb);
            assert_eq!(r.frames, n);
            assert_eq!(r.warped.len(), n * 2);
            let err = (0..n)
                .map(|i| (r.warped[i * 2] - a[i]).abs())
                .fold(0.0f32, f32::max);
            assert!(err < 0.1, "{kind} {mode}: max error {err}");
        }
    }
}

#[test]
fn paths_are_monotone_and_complete() {
    let a = seq(&[vec![0.0, 1.0, 2.0, 1.0, 0.0, 0.0, 3.0]]);
    let b = seq(&[vec![0.0, 0.0, 1.0, 2.0, 2.0, 1.0, 0.0, 3.0, 3.0, 1.0]]);
    let mut w = Warper::for_names(cfg(MeasureKind::Dtw, 3, Mode::Dependent), &names(1));
    let r = w.warp(&a, &b);
    let p = &r.paths[0];
    assert_eq!(p[0], (0, 0));
    assert_eq!(*p.last().unwrap(), (6, 9));
    for s in p.windows(2) {
        let (di, dj) = (s[1].0 - s[0].0, s[1].1 - s[0].1);
        assert!(di <= 1 && dj <= 1 && di + dj >= 1, "bad step {s:?}");
    }
    // The path's own cost is the reported cost.
    let along: f32 = p
        .iter()
        .map(|&(i, j)| (a.values[i as usize] - b.values[j as usize]).abs())
        .sum();
    assert!((along - r.cost).abs() < 1e-5);
}

#[test]
fn early_abandoning_never_changes_an_accepted_result() {
    let a = seq(&[vec![0.0, 1.0, 2.0, 3.0, 2.0], vec![1.0, 1.0, 0.0, 0.0, 1.0]]);
    let b = seq(&[
        vec![3.0, 1.0, 0.0, 3.0, 2.0, 1.0],
        vec![0.0, 1.0, 1.0, 0.0, 1.0, 0.0],
    ]);
    let mut w = Warper::for_names(cfg(MeasureKind::Dtw, 2, Mode::Independent), &names(2));
    let exact = w.cost(&a, &b);
    assert_eq!(w.cost_below(&a, &b, exact), Some(exact));
    assert_eq!(w.cost_below(&a, &b, exact * 2.0), Some(exact));
    assert_eq!(w.cost_below(&a, &b, exact * 0.99), None);
}

fn series(max_len: usize, curves: usize) -> impl Strategy<Value = Vec<Vec<f32>>> {
    (1..max_len).prop_flat_map(move |n| {
        prop::collection::vec(prop::collection::vec(-10.0f32..10.0, n), curves)
    })
}

fn any_measure() -> impl Strategy<Value = MeasureKind> {
    prop::sample::select(MeasureKind::ALL.to_vec())
}

fn any_mode() -> impl Strategy<Value = Mode> {
    prop::sample::select(Mode::ALL.to_vec())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]

    #[test]
    fn kernel_matches_reference(a in series(20, 4), b in series(20, 4), k in 0usize..25,
                                kind in any_measure(), mode in any_mode()) {
        let (sa, sb) = (seq(&a), seq(&b));
        let layout = Layout::new(&names(4), mode, Some(&[1.0, 0.5, 2.0, 1.5]));
        let mut w = Warper::new(cfg(kind, k, mode), layout.clone());
        let got = w.cost(&sa, &sb);
        let want = reference(&sa, &sb, &layout, k, kind);
        prop_assert!((got - want).abs() <= 1e-3 * want.max(1.0), "{} vs {}", got, want);
        let full = w.warp(&sa, &sb);
        prop_assert!((full.cost - got).abs() <= 1e-4 * got.max(1.0));
        prop_assert_eq!(full.warped.len(), sa.values.len());
    }

    #[test]
    fn full_band_equals_unbanded(a in series(25, 2), b in series(25, 2), kind in any_measure()) {
        let (sa, sb) = (seq(&a), seq(&b));
        let wide = a[0].len().max(b[0].len());
        let layout = Layout::new(&names(2), Mode::Independent, None);
        let mut w = Warper::new(cfg(kind, wide, Mode::Independent), layout.clone());
        let mut w_more = Warper::new(cfg(kind, wide * 3, Mode::Independent), layout);
        prop_assert_eq!(w.cost(&sa, &sb), w_more.cost(&sa, &sb));
    }

    #[test]
    fn cost_never_rises_as_the_band_widens(a in series(25, 3), b in series(25, 3),
                                            kind in any_measure(), mode in any_mode()) {
        let (sa, sb) = (seq(&a), seq(&b));
        let mut last = f32::INFINITY;
        for k in 0..28 {
            let mut w = Warper::for_names(cfg(kind, k, mode), &names(3));
            let c = w.cost(&sa, &sb);
            prop_assert!(c <= last * (1.0 + 1e-5) + 1e-5, "band {}: {} > {}", k, c, last);
            last = c;
        }
    }

    #[test]
    fn dependent_never_beats_independent(a in series(15, 3), b in series(15, 3), kind in any_measure()) {
        // One shared path is a constrained choice of the per-curve paths.
        let (sa, sb) = (seq(&a), seq(&b));
        let ind = Warper::for_names(cfg(kind, 4, Mode::Independent), &names(3)).cost(&sa, &sb);
        let joint = Warper::for_names(cfg(kind, 4, Mode::PerJoint), &names(3)).cost(&sa, &sb);
        let dep = Warper::for_names(cfg(kind, 4, Mode::Dependent), &names(3)).cost(&sa, &sb);
        prop_assert!(ind <= joint * (1.0 + 1e-5) + 1e-5);
        prop_assert!(joint <= dep * (1.0 + 1e-5) + 1e-5);
    }
}

//! The tests of `engine/src/warp/bounds.rs` (in `tests/it` so that they link the engine instead of
//! compiling it once more with its unit tests).

use motionwarp_engine::measure::MeasureKind;
use motionwarp_engine::warp::bounds::*;
use motionwarp_engine::warp::*;
use motionwarp_engine::warp::{Mode, WarpConfig, Warper};
use proptest::prelude::*;

fn names(c: usize) -> Vec<String> {
    (0..c).map(|k| format!("J{}.C{}", k / 2, k % 2)).collect()
}

fn seq(curves: &[Vec<f32>]) -> Sequence {
    let frames = curves[0].len();
    let c = curves.len();
    let mut v = vec![0.0; frames * c];
    for (k, cv) in curves.iter().enumerate() {
        for (t, &x) in cv.iter().enumerate() {
            v[t * c + k] = x;
        }
    }
    Sequence::from_values(&v, c)
}

/// The envelope by brute force over the band's cells.
#[test]
fn envelope_is_the_band_column_min_and_max() {
    let a = seq(&[
        (0..23).map(|t| ((t * 7) % 11) as f32).collect(),
        (0..23).map(|t| (t as f32 * 0.7).sin()).collect(),
    ]);
    for (m, radius) in [(23, 3), (40, 2), (9, 1), (23, 0), (5, 30)] {
        let env = Envelope::new(&a, m, radius);
        let mut band = Band::new();
        band.compute(23, m, radius);
        for j in 0..m {
            for k in 0..2 {
                let mut lo = f32::INFINITY;
                let mut hi = f32::NEG_INFINITY;
                let mut dlo = f32::INFINITY;
                let mut dhi = f32::NEG_INFINITY;
                for i in 0..23 {
                    if band.lo[i] as usize <= j && j <= band.hi[i] as usize {
                        lo = lo.min(a.values[i * 2 + k]);
                        hi = hi.max(a.values[i * 2 + k]);
                        dlo = dlo.min(a.derivs[i * 2 + k]);
                        dhi = dhi.max(a.derivs[i * 2 + k]);
                    }
                }
                assert_eq!(env.values_at(j, k), (lo, hi), "m={m} K={radius} j={j}");
                assert_eq!(env.derivs_at(j, k), (dlo, dhi), "m={m} K={radius} j={j}");
            }
        }
    }
}

#[test]
fn recompute_equals_new() {
    let a = seq(&[(0..30).map(|t| (t as f32).cos()).collect()]);
    let a2 = seq(&[(0..12).map(|t| t as f32).collect()]);
    let mut e = Envelope::new(&a, 50, 4);
    e.recompute(&a2, 7, 2);
    let f = Envelope::new(&a2, 7, 2);
    assert_eq!(e.rows_and_bounds(), f.rows_and_bounds());
    assert_eq!(e.candidate_len(), 7);
}

/// A prototype far from the candidate gets a bound that is tight for DTW:
/// constant curves 10 apart cost 10 per column of the path, and the path of
/// equal lengths at radius 0 is the diagonal.
#[test]
fn bounds_are_tight_for_constant_offsets() {
    let a = seq(&[vec![0.0; 8]]);
    let b = seq(&[vec![10.0; 8]]);
    let layout = Layout::new(&names(1), Mode::Independent, None);
    let env = Envelope::new(&a, 8, 0);
    let keogh = lb_keogh(&env, &b, &layout, MeasureKind::Dtw);
    let kim = lb_kim(&env, &b, &layout, MeasureKind::Dtw);
    assert!((keogh - 80.0).abs() < 1e-3, "{keogh}");
    assert!((kim - 40.0).abs() < 1e-3, "{kim}");
    let cfg = WarpConfig {
        measure: MeasureKind::Dtw,
        band: 0,
        mode: Mode::Independent,
    };
    let cost = Warper::new(cfg, layout).cost(&a, &b);
    assert!(keogh <= cost && kim <= cost);
}

fn series(max_len: usize, curves: usize) -> impl Strategy<Value = Vec<Vec<f32>>> {
    (1..max_len).prop_flat_map(move |n| {
        prop::collection::vec(prop::collection::vec(-10.0f32..10.0, n), curves)
    })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(300))]

    #[test]
    fn bounds_never_exceed_the_cost(a in series(30, 4), b in series(30, 4), k in 0usize..32,
                                    kind in prop::sample::select(MeasureKind::ALL.to_vec()),
                                    w in prop::collection::vec(0.05f32..3.0, 4)) {
        let (sa, sb) = (seq(&a), seq(&b));
        let env = Envelope::new(&sa, sb.frames(), k);
        for mode in Mode::ALL {
            let layout = Layout::new(&names(4), mode, Some(&w));
            let cfg = WarpConfig { measure: kind, band: k, mode };
            let cost = Warper::new(cfg, layout.clone()).cost(&sa, &sb);
            let keogh = lb_keogh(&env, &sb, &layout, kind);
            let kim = lb_kim(&env, &sb, &layout, kind);
            prop_assert!(keogh <= cost, "{} {}: keogh {} > cost {}", kind, mode, keogh, cost);
            prop_assert!(kim <= cost, "{} {}: kim {} > cost {}", kind, mode, kim, cost);
            prop_assert!(keogh >= 0.0 && kim >= 0.0);
        }
    }

    /// Curves on very different levels: the bounds must hold where they are tight too.
    #[test]
    fn bounds_hold_for_offset_series(a in series(25, 2), b in series(25, 2), k in 0usize..6,
                                      shift in -50.0f32..50.0,
                                      kind in prop::sample::select(MeasureKind::ALL.to_vec())) {
        let sa = seq(&a);
        let b: Vec<Vec<f32>> = b.iter().map(|c| c.iter().map(|x| x * 0.1 + shift).collect()).collect();
        let sb = seq(&b);
        let env = Envelope::new(&sa, sb.frames(), k);
        for mode in Mode::ALL {
            let layout = Layout::new(&names(2), mode, None);
            let cfg = WarpConfig { measure: kind, band: k, mode };
            let cost = Warper::new(cfg, layout.clone()).cost(&sa, &sb);
            prop_assert!(lb_keogh(&env, &sb, &layout, kind) <= cost);
            prop_assert!(lb_kim(&env, &sb, &layout, kind) <= cost);
        }
    }
}

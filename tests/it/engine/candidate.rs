//! The candidate-side bounds against the warping cost and against brute force.
//!
//! (From `engine/src/warp/candidate/tests.rs`: in `tests/it` so that they link the engine instead of compiling it
//! once more with its unit tests.)

use motionwarp_engine::measure::MeasureKind;
use motionwarp_engine::warp::candidate::*;
use motionwarp_engine::warp::Layout;
use motionwarp_engine::warp::*;
use motionwarp_engine::warp::{Mode, WarpConfig, Warper};
use proptest::prelude::*;

fn names(c: usize) -> Vec<String> {
    (0..c).map(|k| format!("J{}.C{}", k / 3, k % 3)).collect()
}

fn seq(frames: usize, c: usize, v: &[f32]) -> Sequence {
    Sequence::from_values(&v[..frames * c], c)
}

fn values(max_len: usize, c: usize) -> impl Strategy<Value = (usize, Vec<f32>)> {
    (1..max_len).prop_flat_map(move |n| (Just(n), prop::collection::vec(-10.0f32..10.0, n * c)))
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(300))]

    /// The sliding tables equal the brute-force min and max over the clipped window.
    #[test]
    fn envelope_is_the_window_min_and_max((m, v) in values(40, 3), r in 0usize..25) {
        let c = 3;
        let mut out = vec![0.0; 2 * m * c];
        envelope(&v, m, c, r, &mut Vec::new(), &mut Vec::new(), &mut out);
        for t in 0..m {
            for k in 0..c {
                let win = t.saturating_sub(r)..=(t + r).min(m - 1);
                let lo = win.clone().map(|j| v[j * c + k]).fold(f32::INFINITY, f32::min);
                let hi = win.map(|j| v[j * c + k]).fold(f32::NEG_INFINITY, f32::max);
                prop_assert_eq!((out[t * c + k], out[m * c + t * c + k]), (lo, hi), "t={} k={}", t, k);
            }
        }
    }

    /// Never above the kernel's cost, for every measure and mode, unequal lengths and
    /// curve counts that are not a multiple of the lane count (the remainder path).
    #[test]
    fn never_exceeds_the_cost((n, va) in values(40, 11), (m, vb) in values(40, 11),
                              k in 0usize..30,
                              kind in prop::sample::select(MeasureKind::ALL.to_vec()),
                              w in prop::collection::vec(0.05f32..3.0, 11),
                              rank in prop::collection::vec(0.0f32..1.0, 40),
                              shift in -30.0f32..30.0) {
        let c = 11;
        let a = seq(n, c, &va);
        let vb: Vec<f32> = vb.iter().map(|x| x * 0.3 + shift).collect();
        let b = seq(m, c, &vb);
        let mut env = CandidateEnvelope::new();
        env.reset(&b);
        for mode in Mode::ALL {
            let layout = Layout::new(&names(c), mode, Some(&w));
            let cfg = WarpConfig { measure: kind, band: k, mode };
            let cost = Warper::new(cfg, layout.clone()).cost(&a, &b);
            let lb = lb_keogh_rows(&mut env, &a, &b, &layout, k, kind);
            prop_assert!(lb <= cost, "{} {}: lb {} > cost {}", kind, mode, lb, cost);
            prop_assert!(lb >= 0.0);
            // An envelope widened for longer prototypes bounds too, no tighter.
            let mut wide = CandidateEnvelope::new();
            wide.reset(&b);
            wide.cover(3 * n + 7, k + 2);
            let loose = lb_keogh_rows(&mut wide, &a, &b, &layout, k, kind);
            prop_assert!(loose <= lb, "{} {}: widened {} > {}", kind, mode, loose, lb);
            // Blocks of rows bound the cost too, no tighter than the rows (up to the
            // f32 sums' rounding), in any order.
            let blocks = RowBlocks::new(&a, &rank[..n]);
            let coarse = lb_keogh_blocks_below(&mut env, &blocks, &b, &layout, k, kind, f32::INFINITY);
            prop_assert!(coarse <= cost, "{} {}: blocks {} > cost {}", kind, mode, coarse, cost);
            prop_assert!(coarse <= lb * (1.0 + 1e-5), "{} {}: blocks {} > rows {}", kind, mode, coarse, lb);
            prop_assert_eq!(env.rows_summed(), n.div_ceil(BLOCK));
        }
    }

    /// The block bound with fewer curves than a lane (the padded path).
    #[test]
    fn blocks_bound_few_curves((n, va) in values(40, 3), (m, vb) in values(40, 3),
                               k in 0usize..30,
                               kind in prop::sample::select(MeasureKind::ALL.to_vec()),
                               rank in prop::collection::vec(0.0f32..1.0, 40)) {
        let c = 3;
        let (a, b) = (seq(n, c, &va), seq(m, c, &vb));
        let mut env = CandidateEnvelope::new();
        env.reset(&b);
        let layout = Layout::new(&names(c), Mode::Independent, None);
        let cfg = WarpConfig { measure: kind, band: k, mode: Mode::Independent };
        let cost = Warper::new(cfg, layout.clone()).cost(&a, &b);
        let blocks = RowBlocks::new(&a, &rank[..n]);
        let coarse = lb_keogh_blocks_below(&mut env, &blocks, &b, &layout, k, kind, f32::INFINITY);
        prop_assert!(coarse <= cost && coarse >= 0.0, "{}: blocks {} > cost {}", kind, coarse, cost);
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]

    /// Abandoning with the rows' bound gives exactly `cost_below`'s answer, at limits
    /// just below, at and above the cost.
    #[test]
    fn rest_abandons_exactly((n, va) in values(30, 5), (m, vb) in values(30, 5),
                             k in 0usize..12,
                             kind in prop::sample::select(MeasureKind::ALL.to_vec()),
                             shift in -5.0f32..5.0, f in 0.5f32..1.5) {
        let c = 5;
        let a = seq(n, c, &va);
        let vb: Vec<f32> = vb.iter().map(|x| x * 0.5 + shift).collect();
        let b = seq(m, c, &vb);
        let mut env = CandidateEnvelope::new();
        env.reset(&b);
        for mode in Mode::ALL {
            let layout = Layout::new(&names(c), mode, None);
            let cfg = WarpConfig { measure: kind, band: k, mode };
            let mut w = Warper::new(cfg, layout.clone());
            let cost = w.cost(&a, &b);
            lb_keogh_rows(&mut env, &a, &b, &layout, k, kind);
            let rest = env.rest().to_vec();
            prop_assert_eq!(rest.len(), n);
            for limit in [cost * f, cost, cost * (1.0 - 1e-6), cost * (1.0 + 1e-6)] {
                let plain = w.cost_below(&a, &b, limit).map(f32::to_bits);
                let early = w.cost_below_rest(&a, &b, limit, &rest).map(f32::to_bits);
                prop_assert_eq!(plain, early, "{} {} limit {} cost {}", kind, mode, limit, cost);
            }
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]

    /// Stopping early returns either the full bound (bit for bit) or a smaller one that
    /// is past the limit, with no rows' bound left behind.
    #[test]
    fn stopping_early_stays_a_bound((n, va) in values(30, 9), (m, vb) in values(30, 9),
                                    k in 0usize..10, f in 0.0f32..1.2,
                                    kind in prop::sample::select(MeasureKind::ALL.to_vec())) {
        let c = 9;
        let (a, b) = (seq(n, c, &va), seq(m, c, &vb));
        let layout = Layout::new(&names(c), Mode::Dependent, None);
        let mut env = CandidateEnvelope::new();
        env.reset(&b);
        let full = lb_keogh_rows(&mut env, &a, &b, &layout, k, kind);
        let limit = full * f;
        let part = lb_keogh_rows_below(&mut env, &a, &b, &layout, k, kind, limit, &[]);
        if part.to_bits() != full.to_bits() {
            prop_assert!(part <= full && env.rest().is_empty(), "{} {}", part, full);
            prop_assert!(part as f64 >= limit as f64 * (1.0 - 1e-4), "{} {}", part, limit);
        } else {
            prop_assert!(env.rest().len() == n || part > limit);
        }
    }

    #[test]
    fn any_row_order_gives_the_same_bound((n, va) in values(30, 9), (m, vb) in values(30, 9),
                                          k in 0usize..10, f in 0.0f32..1.2, seed in 0u64..1000,
                                          kind in prop::sample::select(MeasureKind::ALL.to_vec())) {
        let c = 9;
        let (a, b) = (seq(n, c, &va), seq(m, c, &vb));
        let layout = Layout::new(&names(c), Mode::Dependent, None);
        let mut env = CandidateEnvelope::new();
        env.reset(&b);
        let full = lb_keogh_rows(&mut env, &a, &b, &layout, k, kind);
        let rest = env.rest().to_vec();
        // A permutation of the rows from the seed, and A's rows stored in that order.
        let mut order: Vec<u32> = (0..n as u32).collect();
        let mut x = seed.wrapping_mul(6364136223846793005).wrapping_add(1);
        for i in (1..n).rev() {
            x = x.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            order.swap(i, (x >> 33) as usize % (i + 1));
        }
        let rows = |v: &[f32]| -> Vec<f32> {
            order.iter().flat_map(|&i| v[i as usize * c..(i as usize + 1) * c].to_vec()).collect()
        };
        let a = Sequence { curves: c, values: rows(&a.values), derivs: rows(&a.derivs) };
        let all = lb_keogh_rows_below(&mut env, &a, &b, &layout, k, kind, f32::INFINITY, &order);
        prop_assert!((all as f64 - full as f64).abs() <= 1e-5 * (full as f64).max(1.0), "{} {}", all, full);
        prop_assert_eq!(env.rest(), &rest[..]);
        let limit = full * f;
        let part = lb_keogh_rows_below(&mut env, &a, &b, &layout, k, kind, limit, &order);
        prop_assert!(part <= all.max(full));
        if env.rest().is_empty() && n > 0 {
            prop_assert!(part as f64 >= limit as f64 * (1.0 - 1e-4), "{} {}", part, limit);
        }
    }
}

/// Constant curves 10 apart: every row costs 10 per curve, and the bound says so.
#[test]
fn tight_for_constant_offsets() {
    let a = Sequence::from_values(&[0.0; 8], 1);
    let b = Sequence::from_values(&[10.0; 12], 1);
    let layout = Layout::new(&names(1), Mode::Dependent, None);
    let mut env = CandidateEnvelope::new();
    env.reset(&b);
    let lb = lb_keogh_rows(&mut env, &a, &b, &layout, 2, MeasureKind::Dtw);
    assert!((lb - 80.0).abs() < 1e-3, "{lb}");
}

/// Reusing one envelope across prototypes of several lengths (several radii, more
/// than the slots) gives the same bounds as a fresh one each time.
#[test]
fn slots_are_reused_correctly() {
    let c = 4;
    let v: Vec<f32> = (0..400).map(|i| ((i * 37) % 17) as f32 * 0.5).collect();
    let b = seq(50, c, &v);
    let layout = Layout::new(&names(c), Mode::Independent, None);
    let mut shared = CandidateEnvelope::new();
    shared.reset(&b);
    for round in 0..2 {
        for n in (5..100).step_by(7) {
            let a = seq(n, c, &v.iter().rev().copied().collect::<Vec<_>>());
            let mut fresh = CandidateEnvelope::new();
            fresh.reset(&b);
            let x = lb_keogh_rows(&mut shared, &a, &b, &layout, 3, MeasureKind::VddtwSum);
            let y = lb_keogh_rows(&mut fresh, &a, &b, &layout, 3, MeasureKind::VddtwSum);
            assert_eq!(x.to_bits(), y.to_bits(), "round {round} n {n}");
        }
    }
}

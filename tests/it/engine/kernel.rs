//! The kernel against the scalar reference, and its schedules and instruction sets
//! against each other.
//!
//! (From `engine/src/warp/kernel/tests.rs`: in `tests/it` so that they link the engine instead of compiling it
//! once more with its unit tests.)

use motionwarp_engine::measure::MeasureKind;
use motionwarp_engine::warp::kernel::*;
use motionwarp_engine::warp::*;
use motionwarp_engine::warp::{Mode, WarpConfig, Warper};

fn walk(frames: usize, c: usize, seed: u64) -> Sequence {
    // A deterministic pseudo-random walk (an LCG: no shrinking needed here).
    let mut x = seed
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    let mut v = vec![0.0f32; frames * c];
    for k in 0..c {
        let mut y = 0.0f32;
        for t in 0..frames {
            x = x
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            y += ((x >> 40) as f32 / (1u64 << 24) as f32 - 0.5) * 4.0;
            v[t * c + k] = y;
        }
    }
    Sequence::from_values(&v, c)
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(120))]

    /// Wide motions: many vectors, remainder blocks, uneven groups, long rows.
    #[test]
    fn wide_motions_match_the_scalar_kernel(c in 1usize..40, n in 1usize..70, m in 1usize..70,
                                             k in 0usize..20, gs in 1usize..6, seed in 0u64..1000,
                                             kind in proptest::sample::select(MeasureKind::ALL.to_vec())) {
        let names: Vec<String> = (0..c).map(|x| format!("J{}.C{}", x / gs, x % gs)).collect();
        let (a, b) = (walk(n, c, seed), walk(m, c, seed + 7));
        let w: Vec<f32> = (0..c).map(|x| 0.5 + (x % 3) as f32).collect();
        for mode in Mode::ALL {
            let layout = Layout::new(&names, mode, Some(&w));
            let cfg = WarpConfig { measure: kind, band: k, mode };
            let mut wp = Warper::new(cfg, layout.clone());
            let got = wp.cost(&a, &b);
            let want = motionwarp_engine::warp::naive::cost(&a, &b, &layout, k, kind, &mut Default::default());
            proptest::prop_assert!((got - want).abs() <= 1e-4 * want.max(1.0), "{} {}: {} vs {}", kind, mode, got, want);
            let full = wp.warp(&a, &b);
            proptest::prop_assert!((full.cost - got).abs() <= 1e-4 * got.max(1.0));
            let sum: f32 = full.group_costs.iter().sum();
            proptest::prop_assert!((sum - got).abs() <= 1e-4 * got.max(1.0));
            // Early abandoning is exact: the same value at or above the cost, nothing below.
            for f in [0.3f32, 0.9, 0.999, 1.0, 1.001, 2.0] {
                let below = wp.cost_below(&a, &b, got * f);
                if got * f >= got {
                    proptest::prop_assert_eq!(below, Some(got));
                } else {
                    proptest::prop_assert_eq!(below, None);
                }
            }
        }
    }
}

/// The transposed B is reused only while B's contents are unchanged, even when the
/// caller refills the same buffers in place (same address, new values).
#[test]
fn reused_b_follows_its_contents() {
    let c = 30;
    let names: Vec<String> = (0..c).map(|k| format!("J{k}.X")).collect();
    for kind in MeasureKind::ALL {
        let cfg = WarpConfig {
            measure: kind,
            band: 5,
            mode: Mode::Dependent,
        };
        let a = walk(40, c, 1);
        let mut b = walk(37, c, 2);
        let mut w = Warper::for_names(cfg, &names);
        let first = w.cost(&a, &b);
        for _ in 0..3 {
            assert_eq!(w.cost(&a, &b).to_bits(), first.to_bits(), "{kind}");
        }
        let other = walk(37, c, 3);
        let addr = b.values.as_ptr();
        b.set_values(&other.values, c);
        assert_eq!(b.values.as_ptr(), addr, "the refill must reuse the buffer");
        let want = Warper::for_names(cfg, &names).cost(&a, &b);
        assert_eq!(w.cost(&a, &b).to_bits(), want.to_bits(), "{kind}");
        assert_ne!(want, first, "{kind}");
        // Another A against the kept B.
        let a2 = walk(44, c, 4);
        let want2 = Warper::for_names(cfg, &names).cost(&a2, &b);
        assert_eq!(w.cost(&a2, &b).to_bits(), want2.to_bits(), "{kind}");
    }
}

/// Every instruction set computes the same costs (the dispatch is process-wide,
/// so the portable body is called directly here).
#[test]
fn portable_body_matches_dispatched() {
    let c = 11;
    let names: Vec<String> = (0..c).map(|k| format!("J{}.C{}", k / 3, k % 3)).collect();
    let mk = |len: usize, ph: f32| {
        let v: Vec<f32> = (0..len * c)
            .map(|x| ((x as f32) * 0.37 + ph).sin() * 3.0)
            .collect();
        Sequence::from_values(&v, c)
    };
    let (a, b) = (mk(37, 0.0), mk(45, 1.3));
    for kind in MeasureKind::ALL {
        for mode in Mode::ALL {
            let cfg = WarpConfig {
                measure: kind,
                band: 6,
                mode,
            };
            let mut wp = Warper::for_names(cfg, &names);
            let want = wp.cost(&a, &b);
            let layout = Layout::new(&names, mode, None);
            let got = portable_rows(kind, &a, &b, &layout, 6);
            let Rows::Done(Some(got)) = got else {
                panic!("{kind} {mode}: {got:?}")
            };
            assert!(
                (got - want).abs() <= 1e-4 * want.max(1.0),
                "{kind} {mode}: {got} vs {want}"
            );
        }
    }
}

/// The kernel's `run` (its `run_rows` over every row) at radius 5, untraced, with no rest bound.
fn run(
    kind: MeasureKind,
    ab: (&Sequence, &Sequence, &Layout),
    s: &mut Scratch,
    limit: f32,
) -> Option<f32> {
    match untraced_rows(kind, ab, 5, s, limit, 0..usize::MAX) {
        Rows::Done(c) => c,
        Rows::Paused => unreachable!("every row was run"),
    }
}

/// A dynamic program run a few rows at a time gives `run`'s answer bit for bit, with and
/// without abandoning, for every measure and mode, and abandons at the same point.
#[test]
fn rows_in_pieces_are_the_whole_run() {
    let c = 13;
    let names: Vec<String> = (0..c)
        .map(|k| format!("J{}.{}", k / 3, ["qw", "qx", "qy"][k % 3]))
        .collect();
    let mk = |frames: usize, ph: f32| {
        let v: Vec<f32> = (0..frames * c)
            .map(|x| ((x as f32) * 0.29 + ph).sin() * 2.0)
            .collect();
        Sequence::from_values(&v, c)
    };
    let (a, b) = (mk(41, 0.0), mk(33, 0.7));
    let mut pieces_abandoned = 0;
    for kind in MeasureKind::ALL {
        for mode in Mode::ALL {
            let layout = Layout::new(&names, mode, None);
            let mut whole = Scratch::default();
            let full = run(kind, (&a, &b, &layout), &mut whole, INF).expect("no limit");
            for limit in [INF, full * 1.01, full * 0.6, full * 0.2] {
                let want = run(kind, (&a, &b, &layout), &mut whole, limit);
                for step in [1, 3, 8, 40] {
                    let mut s = Scratch::default();
                    let mut row = 0;
                    let got = loop {
                        let r = untraced_rows(
                            kind,
                            (&a, &b, &layout),
                            5,
                            &mut s,
                            limit,
                            row..row + step,
                        );
                        match r {
                            Rows::Paused => row += step,
                            Rows::Done(c) => break c,
                        }
                    };
                    assert_eq!(
                        got.map(f32::to_bits),
                        want.map(f32::to_bits),
                        "{kind} {mode} limit {limit} step {step}"
                    );
                    pieces_abandoned += got.is_none() as usize;
                }
            }
        }
    }
    assert!(pieces_abandoned > 0, "no limit was tight enough to abandon");
}

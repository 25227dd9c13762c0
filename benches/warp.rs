//! Criterion benchmarks of the warping engine, each next to its in-run baseline.
//!
//! Workload: motions of 120 frames × 54 curves (18 joints × 3 rotations), Sakoe-Chiba
//! radius 12 — one second of capture at 120 fps against a prototype. `naive/…` is the
//! textbook scalar kernel ([`motionwarp::warp::naive`]) on the same pairs, so results
//! read as ratios measured under the same machine load.
//!
//! Run: `cargo bench --bench warp` (add `-- kernel` to filter).

use criterion::{black_box, criterion_group, criterion_main, BenchmarkId, Criterion};
use motionwarp::measure::MeasureKind;
use motionwarp::warp::bounds::{lb_keogh, lb_kim, Envelope};
use motionwarp::warp::{
    naive, pairwise_mirrored, Layout, Mode, Sequence, Warp, WarpConfig, Warper,
};
use std::time::Duration;

const FRAMES: usize = 120;
const CURVES: usize = 54;
const RADIUS: usize = 12;

fn names() -> Vec<String> {
    (0..CURVES)
        .map(|k| format!("J{}.C{}", k / 3, k % 3))
        .collect()
}

/// A deterministic smooth random walk per curve.
fn motion(frames: usize, seed: u64) -> Sequence {
    let mut x = seed.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut v = vec![0.0f32; frames * CURVES];
    for k in 0..CURVES {
        let mut y = (k as f32 * 7.0) % 90.0;
        for t in 0..frames {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            y += ((x >> 40) as f32 / (1u64 << 24) as f32 - 0.5) * 6.0;
            v[t * CURVES + k] = y;
        }
    }
    Sequence::from_values(&v, CURVES)
}

fn cfg(measure: MeasureKind, mode: Mode) -> WarpConfig {
    WarpConfig {
        measure,
        band: RADIUS,
        mode,
    }
}

fn kernel(c: &mut Criterion) {
    let (a, b) = (motion(FRAMES, 1), motion(FRAMES, 2));
    let names = names();
    let mut g = c.benchmark_group("kernel");
    for mode in Mode::ALL {
        for measure in [MeasureKind::Dtw, MeasureKind::Vddtw, MeasureKind::VddtwSum] {
            let id = format!("{mode}/{measure}");
            let layout = Layout::new(&names, mode, None);
            let mut w = Warper::new(cfg(measure, mode), layout.clone());
            g.bench_function(BenchmarkId::new("simd", &id), |bch| {
                bch.iter(|| w.cost(black_box(&a), black_box(&b)))
            });
            let mut s = naive::NaiveScratch::default();
            g.bench_function(BenchmarkId::new("naive", &id), |bch| {
                bch.iter(|| {
                    naive::cost(
                        black_box(&a),
                        black_box(&b),
                        &layout,
                        RADIUS,
                        measure,
                        &mut s,
                    )
                })
            });
        }
    }
    g.finish();
}

fn full_warp(c: &mut Criterion) {
    let (a, b) = (motion(FRAMES, 3), motion(FRAMES + 17, 4));
    let names = names();
    let mut g = c.benchmark_group("warp_with_path");
    for mode in Mode::ALL {
        let mut w = Warper::for_names(cfg(MeasureKind::VddtwSum, mode), &names);
        let mut out = Warp::default();
        g.bench_function(BenchmarkId::new("warp_into", mode), |bch| {
            bch.iter(|| {
                w.warp_into(black_box(&a), black_box(&b), &mut out);
                out.cost
            })
        });
        g.bench_function(BenchmarkId::new("cost_only", mode), |bch| {
            bch.iter(|| w.cost(black_box(&a), black_box(&b)))
        });
    }
    g.finish();
}

fn bounds(c: &mut Criterion) {
    let (a, b) = (motion(FRAMES, 5), motion(FRAMES, 6));
    let layout = Layout::new(&names(), Mode::Dependent, None);
    let mut env = Envelope::new(&a, FRAMES, RADIUS);
    let m = MeasureKind::VddtwSum;
    let mut g = c.benchmark_group("bounds");
    g.bench_function("envelope", |bch| {
        bch.iter(|| env.recompute(black_box(&a), FRAMES, RADIUS))
    });
    g.bench_function("lb_kim", |bch| {
        bch.iter(|| lb_kim(&env, black_box(&b), &layout, m))
    });
    g.bench_function("lb_keogh", |bch| {
        bch.iter(|| lb_keogh(&env, black_box(&b), &layout, m))
    });
    let mut w = Warper::new(cfg(m, Mode::Dependent), layout.clone());
    g.bench_function("cost", |bch| bch.iter(|| w.cost(&a, black_box(&b))));
    g.finish();
}

fn delta_matrix(c: &mut Criterion) {
    let seqs: Vec<Sequence> = (0..40)
        .map(|s| motion(100 + (s as usize % 7) * 10, s))
        .collect();
    let names = names();
    let mut g = c.benchmark_group("pairwise");
    g.sample_size(10);
    for mode in [Mode::Independent, Mode::Dependent] {
        let layout = Layout::new(&names, mode, None);
        let config = cfg(MeasureKind::VddtwSum, mode);
        for threads in [1, 0] {
            let label = format!(
                "{mode}/40x40/{}",
                if threads == 0 {
                    "all-cores".to_string()
                } else {
                    format!("{threads}-thread")
                }
            );
            g.bench_function(label, |bch| {
                bch.iter(|| pairwise_mirrored(&seqs, config, &layout, threads))
            });
        }
    }
    g.finish();
}

fn config() -> Criterion {
    // Short runs: the machine is shared; repeat `cargo bench` for stable figures.
    Criterion::default()
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(2))
        .sample_size(20)
}

criterion_group! {
    name = benches;
    config = config();
    targets = kernel, full_warp, bounds, delta_matrix
}
criterion_main!(benches);

//! Criterion benchmarks of the warping engine, each next to its in-run baseline.
//!
//! Workload: motions of 120 frames × 54 curves (18 joints × 3 rotations), Sakoe-Chiba
//! radius 12 — one second of capture at 120 fps against a prototype. `naive/…` is the
//! textbook scalar kernel ([`motionwarp::warp::naive`]) on the same pairs, so results
//! read as ratios measured under the same machine load.
//!
//! `classify_window_…` classifies one 1 s window at 120 fps against 60 prototypes with
//! and without pruning.
//!
//! Run: `cargo bench --bench warp` (add `-- kernel` to filter).

use criterion::{black_box, criterion_group, criterion_main, BenchmarkId, Criterion};
use motionwarp::classify::Classifier;
use motionwarp::measure::MeasureKind;
use motionwarp::recognizer::{ModelClassifier, WindowClassifier};
use motionwarp::warp::bounds::{lb_keogh, lb_keogh_rows, lb_kim, CandidateEnvelope, Envelope};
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
    // The candidate-side bound the classifier uses: B's envelope once, then per prototype.
    let mut cand = CandidateEnvelope::new();
    cand.reset(&b);
    g.bench_function("lb_keogh_rows", |bch| {
        bch.iter(|| lb_keogh_rows(&mut cand, black_box(&a), &b, &layout, RADIUS, m))
    });
    g.bench_function("candidate_envelope", |bch| {
        bch.iter(|| {
            cand.reset(black_box(&b));
            lb_keogh_rows(&mut cand, &a, &b, &layout, RADIUS, m)
        })
    });
    let mut w = Warper::new(cfg(m, Mode::Dependent), layout.clone());
    g.bench_function("cost", |bch| bch.iter(|| w.cost(&a, black_box(&b))));
    g.finish();
}

/// One 1 s window at 120 fps against 20 classes × 3 prototypes (the target
/// workload), with the lower bounds and early abandoning (`decide`) and without them
/// (`decide-unpruned`, every prototype warped in full): the same decision, the ratio is
/// what pruning buys. The model is the one `motionwarp bench stream` uses: trained on the
/// synthetic gestures (1 s long), its clusters repeated with small shifts up to 60.
fn classify_window(c: &mut Criterion) {
    use motionwarp::stream::Feed;
    use motionwarp::synth::{self, StreamConfig, SynthConfig};
    use motionwarp::train::{self, TrainConfig};
    // Synthetic gestures last 2 s at their nominal rate: generated at 60 fps they are
    // 120 frames, one second of a 120 fps stream.
    let fps = 60.0;
    let (clips, labels): (Vec<_>, Vec<_>) = synth::generate(&SynthConfig {
        per_class: 4,
        seed: 3,
        fps,
        ..SynthConfig::default()
    })
    .into_iter()
    .unzip();
    let mut model = train::fit(&clips, Some(&labels), &TrainConfig::default(), &|_, _| {})
        .expect("training the synthetic model");
    let base = model.clusters.clone();
    model.clusters = (0..60)
        .map(|j| {
            let mut g = base[j % base.len()].clone();
            let shift = 0.01 * (j / base.len()) as f32;
            for v in g.prototype.iter_mut().chain(g.mean.iter_mut()) {
                *v += shift;
            }
            g.label = format!("class{:02}", j / 3);
            g.prior = 1.0 / 60.0;
            g
        })
        .collect();
    model.frame_time = 1.0 / 120.0;
    let (take, truth) = synth::stream_data(&StreamConfig {
        gestures: 4,
        seed: 7,
        fps,
        ..StreamConfig::default()
    });
    let mut feed = Feed::new(&model.channels);
    feed.skeleton(&synth::skeleton().channel_names());
    let w = take.skeleton.channel_count();
    let raw: Vec<f32> = (0..take.frames)
        .flat_map(|t| {
            feed.frame(Some(t as i64), &take.values[t * w..(t + 1) * w])
                .expect("a synthetic frame")
                .values
                .to_vec()
        })
        .collect();
    let ch = model.channels.len();
    let len = 120;
    let gesture_end = truth[1].end_frame;
    let windows = [
        ("gesture", &raw[(gesture_end - len) * ch..gesture_end * ch]),
        ("rest", &raw[..len * ch]),
    ];
    let mut g = c.benchmark_group("classify_window_120f_60protos");
    for (name, win) in windows {
        for pruning in [true, false] {
            let mut clf = Classifier::new(&model);
            clf.set_pruning(pruning);
            let id = if pruning { "decide" } else { "decide-unpruned" };
            g.bench_function(BenchmarkId::new(id, name), |bch| {
                bch.iter(|| clf.decide(black_box(win), len))
            });
        }
        // What the recogniser asks: the answer only if accepted (gates known up front).
        let mut mc = ModelClassifier::new(&model).expect("a valid model");
        g.bench_function(BenchmarkId::new("accepted-only", name), |bch| {
            bch.iter(|| mc.classify_window_above(black_box(win), len, f32::NEG_INFINITY))
        });
    }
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
    targets = kernel, full_warp, bounds, classify_window, delta_matrix
}
criterion_main!(benches);

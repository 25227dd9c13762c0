//! `motionwarp bench train`: the real training path ([`train::fit`]) on `N` synthetic clips
//! generated in memory, timed end to end.
//!
//! The clips are `classes` distinct synthetic classes ([`synth::distinct_classes`]) by three
//! synthetic performers, as `bench stream` trains them, `⌈N / classes⌉` takes per class cut
//! to `N`. With `--labels` training clusters inside each label, so only pairs of one label
//! are warped; without (the default, the hard case) all `N(N−1)/2` pairs are.
//!
//! Reported: wall and CPU seconds (the process's user + system time, every thread, and
//! each worker thread's own, whose equal shares show the work spread over the cores even
//! when a shared machine does not give them all), pairs
//! of the δ matrix per second, the peak resident memory (`VmHWM`) of the whole process and
//! what training added above the generated clips, the δ matrix's storage against
//! `N² × 4` bytes, and the seconds of each step ([`train::FitStats`]).
//!
//! `--baseline-threads T` trains again on `T` threads in the same run and
//! `--baseline-no-pruning` again without the early abandoning of the cross-style search;
//! both
//! fail unless the model comes out the same byte for byte, and report the ratio.

use super::cpu::{process_cpu_seconds, thread_cpu_seconds};
use anyhow::{bail, Context};
use motionwarp::model::Model;
use motionwarp::motion::Motion;
use motionwarp::synth::{self, SynthConfig};
use motionwarp::train::{self, FitOptions, FitStats, TrainConfig};
use std::time::Instant;

/// Arguments of `motionwarp bench train`.
#[derive(clap::Args, Debug)]
pub struct TrainArgs {
    /// Clips to train on.
    #[arg(long, default_value_t = 2000)]
    pub clips: usize,
    /// Distinct synthetic classes the clips are drawn from (at most 20).
    #[arg(long, default_value_t = 20)]
    pub classes: usize,
    /// Train with the class labels (only pairs inside a label are warped).
    #[arg(long, conflicts_with = "unlabelled")]
    pub labels: bool,
    /// Train without labels: every pair is warped (the default).
    #[arg(long)]
    pub unlabelled: bool,
    /// Worker threads (0: all cores).
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    /// Frames per second of the generated clips (a take lasts about 2 s).
    #[arg(long, default_value_t = 30.0)]
    pub fps: f32,
    /// Cut or pad (holding the last frame) every clip to this many frames, as recordings
    /// of a fixed length are: then every pair takes one warp instead of two.
    #[arg(long)]
    pub frames: Option<usize>,
    /// Synthetic performers (styles) the takes are split between.
    #[arg(long, default_value_t = 3)]
    pub performers: usize,
    /// `TrainConfig::auto_dmax_ratio` (default: training's own): lower values split a
    /// label's performers into clusters of their own, which gives the cross-style search
    /// something to do.
    #[arg(long)]
    pub auto_dmax_ratio: Option<f32>,
    /// Seed of the synthetic data.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Also train on this many threads in the same run (checking the model is the same)
    /// and report the ratio of the times.
    #[arg(long)]
    pub baseline_threads: Option<usize>,
    /// Also train without the cross-style search's early abandoning in the same run
    /// (checking the model is the same) and report the ratio of that step's times.
    #[arg(long)]
    pub baseline_no_pruning: bool,
    /// Print one JSON object instead of a sentence.
    #[arg(long)]
    pub json: bool,
}

/// `N` clips of `classes` distinct classes, with their labels.
fn clips(a: &TrainArgs) -> anyhow::Result<(Vec<Motion>, Vec<String>)> {
    let classes = synth::distinct_classes(a.classes).with_context(|| {
        format!(
            "--classes {}: the synthetic generator has fewer distinct classes",
            a.classes
        )
    })?;
    let data = synth::generate(&SynthConfig {
        per_class: a.clips.div_ceil(a.classes),
        seed: a.seed,
        fps: a.fps,
        classes,
        performers: a.performers,
        ..SynthConfig::default()
    });
    Ok(data
        .into_iter()
        .take(a.clips)
        .map(|(m, l)| match a.frames {
            Some(f) => (fixed_length(&m, f), l),
            None => (m, l),
        })
        .unzip())
}

/// `m` cut to `frames` frames, or padded by holding its last frame.
fn fixed_length(m: &Motion, frames: usize) -> Motion {
    let c = m.curves();
    let mut values: Vec<f32> = m.values.iter().copied().take(frames * c).collect();
    let last = m.frame(m.frames() - 1).to_vec();
    while values.len() < frames * c {
        values.extend_from_slice(&last);
    }
    Motion::new(m.names.clone(), m.frame_time, m.source.clone(), values)
}

/// A `kB` field of `/proc/self/status` (`VmHWM`, `VmRSS`), in bytes, if readable.
fn status_bytes(field: &str) -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with(field))?;
    let kb: u64 = line[field.len()..]
        .trim_start_matches(':')
        .split_whitespace()
        .next()?
        .parse()
        .ok()?;
    Some(kb * 1024)
}

/// Resets `VmHWM` to the current resident size (Linux ≥ 4.0), so the next reading is the
/// peak of what follows; false when the kernel refuses.
fn reset_peak() -> bool {
    std::fs::write("/proc/self/clear_refs", "5").is_ok()
}

/// One timed training.
struct Measured {
    model: Model,
    stats: FitStats,
    threads: usize,
    seconds: f64,
    cpu_seconds: Option<f64>,
    /// CPU seconds each worker thread spent training: equal shares mean the work was
    /// spread over the threads, whatever else the machine was running.
    worker_cpu_seconds: Vec<Option<f64>>,
    /// `VmHWM` after training (of the whole process).
    peak: Option<u64>,
    /// What training held at its peak above the resident size before it (when the
    /// kernel lets the peak be reset).
    peak_extra: Option<u64>,
}

fn measure(
    clips: &[Motion],
    labels: Option<&[String]>,
    cfg: &TrainConfig,
    threads: usize,
    opts: &FitOptions,
) -> anyhow::Result<Measured> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .context("cannot start the worker threads")?;
    let rss_before = status_bytes("VmRSS");
    let peak_reset = reset_peak();
    let workers_before = pool.broadcast(|_| thread_cpu_seconds());
    let (t, cpu) = (Instant::now(), process_cpu_seconds());
    let (model, stats) = pool
        .install(|| train::fit_with(clips, labels, cfg, opts, &|_, _| {}))
        .context("training")?;
    let seconds = t.elapsed().as_secs_f64();
    let cpu_seconds = process_cpu_seconds().zip(cpu).map(|(b, a)| b - a);
    let worker_cpu_seconds = pool
        .broadcast(|_| thread_cpu_seconds())
        .into_iter()
        .zip(workers_before)
        .map(|(b, a)| b.zip(a).map(|(b, a)| b - a))
        .collect();
    let peak = status_bytes("VmHWM");
    let peak_extra = match (peak, rss_before, peak_reset) {
        (Some(p), Some(r), true) => Some(p.saturating_sub(r)),
        _ => None,
    };
    Ok(Measured {
        model,
        stats,
        threads: pool.current_num_threads(),
        seconds,
        cpu_seconds,
        worker_cpu_seconds,
        peak,
        peak_extra,
    })
}

/// Whether two models are the same byte for byte as files (`==` on floats would take
/// `-0.0` for `0.0`).
fn same(a: &Model, b: &Model) -> anyhow::Result<bool> {
    Ok(serde_json::to_string(a)? == serde_json::to_string(b)?)
}

/// Runs `motionwarp bench train`.
pub fn run(a: TrainArgs) -> anyhow::Result<()> {
    if a.clips < 2 || a.classes == 0 || a.frames == Some(0) {
        bail!("--clips must be at least 2, --classes and --frames at least 1");
    }
    let (clips, labels) = clips(&a)?;
    let labels = a.labels.then_some(&labels[..]);
    let mut cfg = TrainConfig::default();
    if let Some(r) = a.auto_dmax_ratio {
        cfg.auto_dmax_ratio = r;
    }
    let r = measure(&clips, labels, &cfg, a.threads, &FitOptions::default())?;
    let (n, pairs) = (clips.len(), r.stats.pairs);
    let frames: usize = clips.iter().map(Motion::frames).sum();
    let mut out = serde_json::json!({
        "clips": n,
        "classes": a.classes,
        "labels": a.labels,
        "threads": r.threads,
        "pairs": pairs,
        "warps": r.stats.warps,
        "seconds": r.seconds,
        "pairs_per_s": pairs as f64 / r.seconds,
        "clusters": r.model.clusters.len(),
        "mean_frames": frames as f64 / n as f64,
        "curves": r.model.feature_names.len(),
        "delta_bytes": r.stats.delta_bytes,
        "cluster_bytes": r.stats.cluster_bytes,
        "n2_float_bytes": n * n * 4,
        "steps_seconds": r.stats.seconds,
        "cross_candidates": r.stats.cross_candidates,
        "cross_abandoned": r.stats.cross_abandoned,
        "auto_dmax_ratio": cfg.auto_dmax_ratio,
        "performers": a.performers,
        "frames": a.frames,
    });
    if let Some(c) = r.cpu_seconds {
        out["cpu_seconds"] = c.into();
        out["pairs_per_cpu_s"] = (pairs as f64 / c).into();
        // Cores kept busy on average: below `threads` when the machine is shared.
        out["cores_used"] = (c / r.seconds).into();
    }
    out["worker_cpu_seconds"] = r.worker_cpu_seconds.clone().into();
    if let Some(p) = r.peak {
        out["peak_rss_bytes"] = p.into();
    }
    if let Some(p) = r.peak_extra {
        out["fit_peak_extra_bytes"] = p.into();
    }
    if let Some(t) = a.baseline_threads {
        let b = measure(&clips, labels, &cfg, t, &FitOptions::default())?;
        if !same(&b.model, &r.model)? {
            bail!("training on {t} thread(s) gave another model");
        }
        out["baseline"] = serde_json::json!({
            "threads": b.threads,
            "seconds": b.seconds,
            "cpu_seconds": b.cpu_seconds,
            "worker_cpu_seconds": b.worker_cpu_seconds,
            "speedup": b.seconds / r.seconds,
        });
    }
    if a.baseline_no_pruning {
        let b = measure(
            &clips,
            labels,
            &cfg,
            a.threads,
            &FitOptions { prune: false },
        )?;
        out["no_pruning"] = serde_json::json!({
            "seconds": b.seconds,
            "cross_seconds": b.stats.seconds.cross,
            "cross_speedup": b.stats.seconds.cross / r.stats.seconds.cross,
        });
        if !same(&b.model, &r.model)? {
            bail!("training without pruning gave another model");
        }
    }
    if a.json {
        println!("{out}");
    } else {
        println!(
            "{n} clips ({}), {pairs} pairs on {} thread(s): {:.2} s, {:.0} pairs/s, {} clusters, peak {:.1} MiB",
            if a.labels { "labelled" } else { "unlabelled" },
            r.threads,
            r.seconds,
            pairs as f64 / r.seconds,
            r.model.clusters.len(),
            r.peak.unwrap_or(0) as f64 / (1 << 20) as f64,
        );
        if let Some(b) = out.get("baseline") {
            println!("on {} thread(s): {:.2}× slower", b["threads"], b["speedup"]);
        }
        if let Some(b) = out.get("no_pruning") {
            println!(
                "cross-style gates without pruning: {:.2}× slower",
                b["cross_speedup"]
            );
        }
    }
    Ok(())
}

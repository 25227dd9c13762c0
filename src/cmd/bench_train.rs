//! `motionwarp bench train`: the real training path ([`train::fit`]) on `N` synthetic clips
//! generated in memory, timed end to end.
//!
//! The clips are `classes` distinct synthetic classes ([`synth::distinct_classes`]) by three
//! synthetic performers, as `bench stream` trains them, `⌈N / classes⌉` takes per class cut
//! to `N`. With `--labels` training clusters inside each label, so only pairs of one label
//! are warped; without (the default, the hard case) all `N(N−1)/2` pairs are.
//!
//! Reported: wall and CPU seconds (the process's user + system time, every thread), pairs
//! of the δ matrix per second, the peak resident memory (`VmHWM`) of the whole process and
//! what training added above the generated clips, and the δ matrix's storage against
//! `N² × 4` bytes.

use anyhow::{bail, Context};
use motionwarp::motion::Motion;
use motionwarp::synth::{self, SynthConfig};
use motionwarp::train::{self, TrainConfig};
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
    /// Seed of the synthetic data.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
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
        ..SynthConfig::default()
    });
    Ok(data.into_iter().take(a.clips).unzip())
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

/// User + system CPU seconds of the whole process, every thread (`/proc/self/stat`, in
/// the 100 Hz ticks Linux reports there).
fn process_cpu_seconds() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/self/stat").ok()?;
    // The command name may hold spaces: fields count from after its closing parenthesis.
    let rest = &s[s.rfind(')')? + 2..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    let (utime, stime): (f64, f64) = (f.get(11)?.parse().ok()?, f.get(12)?.parse().ok()?);
    Some((utime + stime) / 100.0)
}

/// Runs `motionwarp bench train`.
pub fn run(a: TrainArgs) -> anyhow::Result<()> {
    if a.clips < 2 || a.classes == 0 {
        bail!("--clips must be at least 2 and --classes at least 1");
    }
    let (clips, labels) = clips(&a)?;
    let labelled = a.labels;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(a.threads)
        .build()
        .context("cannot start the worker threads")?;
    let rss_before = status_bytes("VmRSS");
    let peak_reset = reset_peak();
    let cfg = TrainConfig::default();
    let (t, cpu) = (Instant::now(), process_cpu_seconds());
    let model = pool
        .install(|| train::fit(&clips, labelled.then_some(&labels[..]), &cfg, &|_, _| {}))
        .context("training")?;
    let seconds = t.elapsed().as_secs_f64();
    let cpu_seconds = process_cpu_seconds().zip(cpu).map(|(b, a)| b - a);
    let peak = status_bytes("VmHWM");

    // The pairs fit warps: within each group (one per label, or all clips).
    let mut sizes = std::collections::BTreeMap::<&str, usize>::new();
    for l in &labels {
        *sizes
            .entry(if labelled { l.as_str() } else { "" })
            .or_default() += 1;
    }
    let pairs: usize = sizes.values().map(|&n| n * (n - 1) / 2).sum();
    let n = clips.len();
    let frames: usize = clips.iter().map(Motion::frames).sum();
    let mut out = serde_json::json!({
        "clips": n,
        "classes": a.classes,
        "labels": labelled,
        "threads": pool.current_num_threads(),
        "pairs": pairs,
        "warps": 2 * pairs,
        "seconds": seconds,
        "pairs_per_s": pairs as f64 / seconds,
        "clusters": model.clusters.len(),
        "mean_frames": frames as f64 / n as f64,
        "curves": model.feature_names.len(),
        "delta_bytes": pairs * 4,
        "n2_float_bytes": n * n * 4,
    });
    if let Some(c) = cpu_seconds {
        out["cpu_seconds"] = c.into();
        out["pairs_per_cpu_s"] = (pairs as f64 / c).into();
    }
    if let Some(p) = peak {
        out["peak_rss_bytes"] = p.into();
        if let (Some(r), true) = (rss_before, peak_reset) {
            // What training held above the generated clips at its peak.
            out["fit_peak_extra_bytes"] = p.saturating_sub(r).into();
        }
    }
    if a.json {
        println!("{out}");
    } else {
        println!(
            "{n} clips ({}), {pairs} pairs on {} thread(s): {seconds:.2} s, {:.0} pairs/s, {} clusters, peak {:.1} MiB",
            if labelled { "labelled" } else { "unlabelled" },
            out["threads"],
            pairs as f64 / seconds,
            model.clusters.len(),
            peak.unwrap_or(0) as f64 / (1 << 20) as f64,
        );
    }
    Ok(())
}

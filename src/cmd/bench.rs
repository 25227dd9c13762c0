//! `motionwarp bench`: measure the engine on generated workloads.
//!
//! `bench warp` times the cost-only banded warp (what classification and training
//! call millions of times) on random-walk curves and prints one JSON object with
//! `--json`. `--baseline` also times the textbook scalar kernel
//! ([`motionwarp::warp::naive`]) on the same pairs in the same run, so the speed-up
//! is a ratio measured under identical machine load.

use super::cpu::thread_cpu_seconds;
use anyhow::{bail, Context};
use motionwarp::measure::MeasureKind;
use motionwarp::warp::{self, naive, Band, Layout, Mode, Sequence, WarpConfig, Warper};
use rand::{rngs::StdRng, SeedableRng};
use rayon::prelude::*;
use std::time::Instant;

/// Arguments of `motionwarp bench`.
#[derive(clap::Args, Debug)]
pub struct Args {
    #[command(subcommand)]
    command: BenchCommand,
}

#[derive(clap::Subcommand, Debug)]
enum BenchCommand {
    /// Time the cost-only banded warp on random data.
    Warp(WarpArgs),
    /// Drive synthetic performers through the real spotting path (no sockets).
    Stream(super::bench_stream::StreamArgs),
    /// Train on synthetic clips generated in memory (the real training path).
    Train(super::bench_train::TrainArgs),
}

#[derive(clap::Args, Debug)]
struct WarpArgs {
    /// Frames of each series (A and B).
    #[arg(long, default_value_t = 120)]
    len: usize,
    /// Frames of B when it differs from A (default: `--len`).
    #[arg(long)]
    len_b: Option<usize>,
    /// Sakoe-Chiba radius K.
    #[arg(long, default_value_t = 12)]
    band: usize,
    /// Curves per motion.
    #[arg(long, default_value_t = 54)]
    curves: usize,
    /// Number of warps timed.
    #[arg(long, default_value_t = 2000)]
    pairs: usize,
    /// Element measure.
    #[arg(long, value_enum, default_value_t = MeasureKind::VddtwSum)]
    measure: MeasureKind,
    /// Warping mode (per-joint groups three consecutive curves).
    #[arg(long, value_enum, default_value_t = Mode::Dependent)]
    mode: Mode,
    /// Worker threads (0: all cores).
    #[arg(long, default_value_t = 1)]
    threads: usize,
    /// Also time the textbook scalar kernel on the same pairs and report the ratio.
    #[arg(long)]
    baseline: bool,
    /// Seed of the random curves.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Print one JSON object instead of a sentence.
    #[arg(long)]
    json: bool,
}

/// Runs `motionwarp bench`.
pub fn run(args: Args) -> anyhow::Result<()> {
    match args.command {
        BenchCommand::Warp(a) => bench_warp(a),
        BenchCommand::Stream(a) => super::bench_stream::run(a),
        BenchCommand::Train(a) => super::bench_train::run(a),
    }
}

/// Distinct series the pairs cycle through: enough to defeat caching of one pair,
/// few enough that generating them is not the benchmark.
const POOL: usize = 32;

fn random_walks(rng: &mut StdRng, frames: usize, curves: usize) -> Sequence {
    Sequence::from_values(
        &motionwarp::synth::random_walk(rng, frames, curves, 90.0, 3.0),
        curves,
    )
}

fn bench_warp(a: WarpArgs) -> anyhow::Result<()> {
    if a.len == 0 || a.curves == 0 || a.pairs == 0 {
        bail!("--len, --curves and --pairs must be at least 1");
    }
    let len_b = a.len_b.unwrap_or(a.len);
    if len_b == 0 {
        bail!("--len-b must be at least 1");
    }
    let cfg = WarpConfig {
        measure: a.measure,
        band: a.band,
        mode: a.mode,
    };
    let names: Vec<String> = (0..a.curves)
        .map(|k| format!("J{}.C{}", k / 3, k % 3))
        .collect();
    let layout = Layout::new(&names, a.mode, None);
    let mut rng = StdRng::seed_from_u64(a.seed);
    let pool = POOL.min(a.pairs);
    let sa: Vec<Sequence> = (0..pool)
        .map(|_| random_walks(&mut rng, a.len, a.curves))
        .collect();
    let sb: Vec<Sequence> = (0..pool)
        .map(|_| random_walks(&mut rng, len_b, a.curves))
        .collect();
    // Pair p warps sb[p % pool] onto sa[(p / pool + p) % pool]: every A meets every B.
    let pair = |p: usize| (&sa[(p / pool + p) % pool], &sb[p % pool]);

    let pool_threads = rayon::ThreadPoolBuilder::new()
        .num_threads(a.threads)
        .build()
        .context("cannot start the worker threads")?;
    let run_fast = || -> f64 {
        if a.threads == 1 {
            // On this thread, so its CPU clock measures exactly the work.
            let mut w = Warper::new(cfg, layout.clone());
            return (0..a.pairs)
                .map(|p| {
                    let (x, y) = pair(p);
                    w.cost(x, y) as f64
                })
                .sum();
        }
        pool_threads.install(|| {
            (0..a.pairs)
                .into_par_iter()
                .map_init(
                    || Warper::new(cfg, layout.clone()),
                    |w, p| {
                        let (x, y) = pair(p);
                        w.cost(x, y) as f64
                    },
                )
                .sum()
        })
    };
    // Warm-up: page in the data and grow every scratch buffer.
    pool_threads.install(|| {
        let mut w = Warper::new(cfg, layout.clone());
        for p in 0..pool {
            let (x, y) = pair(p);
            std::hint::black_box(w.cost(x, y));
        }
    });
    let (t, cpu) = (Instant::now(), thread_cpu_seconds());
    let checksum = run_fast();
    let seconds = t.elapsed().as_secs_f64();
    let cpu_seconds = thread_cpu_seconds().zip(cpu).map(|(b, a)| b - a);

    let mut band = Band::new();
    band.compute(a.len, len_b, a.band);
    let cells = band.cells as f64 * a.curves as f64 * a.pairs as f64;
    let mut out = serde_json::json!({
        "cells": cells as u64,
        "seconds": seconds,
        "cells_per_s": cells / seconds,
        "measure": a.measure.name(),
        "mode": a.mode.name(),
        "isa": warp::isa_name(),
        "threads": pool_threads.current_num_threads(),
        "len": a.len,
        "len_b": len_b,
        "band": a.band,
        "curves": a.curves,
        "pairs": a.pairs,
        "us_per_pair": seconds * 1e6 / a.pairs as f64,
        "checksum": checksum,
    });
    if a.threads == 1 {
        if let Some(c) = cpu_seconds {
            // On a shared machine the thread's CPU time is steadier than the wall clock.
            out["cpu_seconds"] = c.into();
            out["cells_per_cpu_s"] = (cells / c).into();
        }
    }
    if a.baseline {
        let run_naive = || -> f64 {
            if a.threads == 1 {
                let mut s = naive::NaiveScratch::default();
                return (0..a.pairs)
                    .map(|p| {
                        let (x, y) = pair(p);
                        naive::cost(x, y, &layout, a.band, a.measure, &mut s) as f64
                    })
                    .sum();
            }
            pool_threads.install(|| {
                (0..a.pairs)
                    .into_par_iter()
                    .map_init(naive::NaiveScratch::default, |s, p| {
                        let (x, y) = pair(p);
                        naive::cost(x, y, &layout, a.band, a.measure, s) as f64
                    })
                    .sum()
            })
        };
        let (t, cpu) = (Instant::now(), thread_cpu_seconds());
        let naive_sum = run_naive();
        let naive_seconds = t.elapsed().as_secs_f64();
        let naive_cpu = thread_cpu_seconds().zip(cpu).map(|(b, a)| b - a);
        let rel = (naive_sum - checksum).abs() / naive_sum.abs().max(1.0);
        if rel > 1e-3 {
            bail!("the kernel and the scalar baseline disagree: {checksum} vs {naive_sum}");
        }
        out["baseline_seconds"] = naive_seconds.into();
        out["speedup"] = (naive_seconds / seconds).into();
        if let (Some(nc), Some(c), 1) = (naive_cpu, cpu_seconds, a.threads) {
            out["baseline_cpu_seconds"] = nc.into();
            out["cpu_speedup"] = (nc / c).into();
        }
    }
    if a.json {
        println!("{out}");
    } else {
        println!(
            "{} {} warps of {}×{} frames, {} curves, band {}: {:.3} s, {:.3e} cells/s ({:.1} µs per warp, {} kernel, {} thread(s))",
            a.pairs,
            a.mode,
            a.len,
            len_b,
            a.curves,
            a.band,
            seconds,
            cells / seconds,
            seconds * 1e6 / a.pairs as f64,
            warp::isa_name(),
            out["threads"],
        );
        if let Some(s) = out.get("speedup") {
            println!("textbook scalar kernel on the same pairs: {s:.2}× slower");
        }
    }
    Ok(())
}

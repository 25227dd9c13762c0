//! `motionwarp bench stream`: N synthetic performers through the real spotting path
//! ([`motionwarp::stream::Feed`] → [`Recognizer`] → [`motionwarp::classify::Classifier`]),
//! in-process, no sockets.
//!
//! The model has `classes × prototypes-per-class` clusters: a model trained on the synthetic
//! gestures, its clusters repeated (each copy shifted by a small constant in feature space so
//! no two are equal) up to the asked count — the same work per cluster as a trained model of
//! that size. Gestures last `--gesture-seconds` at `--fps` (the synthetic gestures, nominally
//! 2 s, generated at the frame rate that makes them that long).

use anyhow::{bail, Context};
use motionwarp::model::Model;
use motionwarp::recognizer::{Recognizer, RecognizerConfig};
use motionwarp::stream::Feed;
use motionwarp::synth::{self, StreamConfig, SynthConfig};
use motionwarp::train::{self, TrainConfig};
use std::time::Instant;

/// Nominal length of a synthetic gesture, seconds.
const SYNTH_SECONDS: f32 = 2.0;

/// Arguments of `motionwarp bench stream`.
#[derive(clap::Args, Debug)]
pub struct StreamArgs {
    /// Simultaneous performers.
    #[arg(long, default_value_t = 50)]
    pub performers: usize,
    /// Frames per second of every performer.
    #[arg(long, default_value_t = 120.0)]
    pub fps: f32,
    /// Classes of the model.
    #[arg(long, default_value_t = 20)]
    pub classes: usize,
    /// Prototypes (clusters) per class.
    #[arg(long, default_value_t = 3)]
    pub prototypes_per_class: usize,
    /// Seconds of motion per performer.
    #[arg(long, default_value_t = 10.0)]
    pub seconds: f32,
    /// Length of a gesture (and so of the prototypes), seconds.
    #[arg(long, default_value_t = 1.0)]
    pub gesture_seconds: f32,
    /// Worker threads (performers split between them).
    #[arg(long, default_value_t = 1)]
    pub threads: usize,
    /// Seed of the synthetic data.
    #[arg(long, default_value_t = 3)]
    pub seed: u64,
    /// Print one JSON object instead of a sentence.
    #[arg(long)]
    pub json: bool,
}

fn model_for(a: &StreamArgs, synth_fps: f32) -> anyhow::Result<Model> {
    let data = synth::generate(&SynthConfig {
        per_class: 4,
        seed: a.seed,
        fps: synth_fps,
        ..SynthConfig::default()
    });
    let (clips, labels): (Vec<_>, Vec<_>) = data.into_iter().unzip();
    let mut model = train::fit(&clips, Some(&labels), &TrainConfig::default(), &|_, _| {})
        .context("training the base model")?;
    let base = model.clusters.clone();
    let want = a.classes * a.prototypes_per_class;
    model.clusters = (0..want)
        .map(|j| {
            let mut g = base[j % base.len()].clone();
            let shift = 0.01 * (j / base.len()) as f32;
            for v in g.prototype.iter_mut().chain(g.mean.iter_mut()) {
                *v += shift;
            }
            g.label = format!("class{:02}", j / a.prototypes_per_class);
            g.prior = 1.0 / want as f32;
            g
        })
        .collect();
    model.frame_time = 1.0 / a.fps;
    model.validate().map_err(anyhow::Error::msg)?;
    Ok(model)
}

struct Lane {
    feed: Feed,
    rec: Recognizer<motionwarp::recognizer::ModelClassifier>,
    stream: usize,
    offset: usize,
    rounds: u64,
}

#[derive(Default)]
struct Samples {
    frame_ns: Vec<u32>,
    round_ns: Vec<u32>,
    window_ns: Vec<u32>,
    windows: u64,
    events: u64,
}

fn drive(lanes: &mut [Lane], streams: &[(Vec<f32>, usize)], frames: usize) -> Samples {
    let mut s = Samples {
        frame_ns: Vec::with_capacity(lanes.len() * frames),
        ..Samples::default()
    };
    for t in 0..frames {
        for l in lanes.iter_mut() {
            let (values, width) = &streams[l.stream];
            let n = values.len() / width;
            let f = (t + l.offset) % n;
            let frame = &values[f * width..(f + 1) * width];
            let t0 = Instant::now();
            let ev = match l.feed.frame(Some(t as i64), frame) {
                Ok(a) => l.rec.push_indexed(a.values, a.index),
                Err(_) => None,
            };
            let ns = t0.elapsed().as_nanos().min(u32::MAX as u128) as u32;
            s.frame_ns.push(ns);
            if l.rec.rounds() != l.rounds {
                l.rounds = l.rec.rounds();
                // A round may be spread over the pushes of a hop: its own clock sums the parts.
                let round = l.rec.last_round_us().saturating_mul(1000);
                s.round_ns.push(round);
                s.windows += l.rec.last_round_windows() as u64;
                let w = l.rec.last_round_windows().max(1);
                s.window_ns.push(round / w);
            }
            s.events += ev.is_some() as u64;
        }
    }
    s
}

fn quantile_us(v: &mut [u32], q: f64) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    v.sort_unstable();
    let i = ((q * v.len() as f64).ceil() as usize).clamp(1, v.len()) - 1;
    v[i] as f64 / 1000.0
}

/// Runs `motionwarp bench stream`.
pub fn run(a: StreamArgs) -> anyhow::Result<()> {
    if a.performers == 0 || a.classes == 0 || a.prototypes_per_class == 0 {
        bail!("--performers, --classes and --prototypes-per-class must be at least 1");
    }
    if !(a.fps > 0.0 && a.seconds > 0.0 && a.gesture_seconds > 0.0) {
        bail!("--fps, --seconds and --gesture-seconds must be positive");
    }
    let synth_fps = a.fps * a.gesture_seconds / SYNTH_SECONDS;
    let model = model_for(&a, synth_fps)?;
    let frames = (a.seconds * a.fps).round() as usize;
    // A few distinct takes, shared by the performers at different offsets.
    let streams: Vec<(Vec<f32>, usize)> = (0..a.performers.min(8))
        .map(|i| {
            let (d, _) = synth::stream_data(&StreamConfig {
                gestures: ((a.seconds / a.gesture_seconds) as usize / 2).max(2),
                seed: a.seed + 100 + i as u64,
                fps: synth_fps,
                ..StreamConfig::default()
            });
            let w = d.skeleton.channel_count();
            (d.values, w)
        })
        .collect();
    let declared = synth::skeleton().channel_names();
    let cfg = RecognizerConfig::default();
    let mut lanes: Vec<Lane> = (0..a.performers)
        .map(|p| {
            let mut feed = Feed::new(&model.channels);
            feed.skeleton(&declared);
            Ok(Lane {
                feed,
                rec: Recognizer::new(&model, &cfg).map_err(anyhow::Error::msg)?,
                stream: p % streams.len(),
                offset: p * 37,
                rounds: 0,
            })
        })
        .collect::<anyhow::Result<_>>()?;
    let lengths = lanes[0].rec.lengths().to_vec();
    let threads = a.threads.clamp(1, a.performers);
    let chunk = a.performers.div_ceil(threads);
    let t0 = Instant::now();
    let parts: Vec<Samples> = std::thread::scope(|sc| {
        let hs: Vec<_> = lanes
            .chunks_mut(chunk)
            .map(|ls| {
                let streams = &streams;
                sc.spawn(move || drive(ls, streams, frames))
            })
            .collect();
        hs.into_iter()
            .map(|h| h.join().expect("a bench thread"))
            .collect()
    });
    let wall = t0.elapsed().as_secs_f64();
    let mut all = Samples::default();
    for p in parts {
        all.frame_ns.extend(p.frame_ns);
        all.round_ns.extend(p.round_ns);
        all.window_ns.extend(p.window_ns);
        all.events += p.events;
        all.windows += p.windows;
    }
    let total = (frames * a.performers) as f64;
    // Cluster evaluations the lower bounds and early abandoning skipped, as a fraction
    // of all window × cluster pairs classified (the construction's warm-up included).
    let pruned: u64 = lanes
        .iter()
        .map(|l| l.rec.classifier().inner().pruned())
        .sum();
    let classified: u64 = lanes.iter().map(|l| l.rec.classifier().windows()).sum();
    let pairs = classified * model.clusters.len() as u64;
    let pruned_fraction = pruned as f64 / pairs.max(1) as f64;
    let fps_done = total / wall;
    let rt = fps_done / (a.performers as f64 * a.fps as f64);
    let proto_mean =
        model.clusters.iter().map(|g| g.frames).sum::<usize>() as f64 / model.clusters.len() as f64;
    let timing = lanes[0].rec.timing();
    let out = serde_json::json!({
        "frames_per_s": fps_done,
        "realtime_factor": rt,
        "window_p50_us": quantile_us(&mut all.round_ns.clone(), 0.5),
        "window_p99_us": quantile_us(&mut all.round_ns.clone(), 0.99),
        "candidate_p50_us": quantile_us(&mut all.window_ns, 0.5),
        "candidate_p99_us": quantile_us(&mut all.window_ns, 0.99),
        "frame_p50_us": quantile_us(&mut all.frame_ns, 0.5),
        "frame_p99_us": quantile_us(&mut all.frame_ns, 0.99),
        "performers": a.performers,
        "fps": a.fps,
        "clusters": model.clusters.len(),
        "prototype_frames_mean": proto_mean,
        "candidate_lengths": lengths,
        "hop": timing.hop,
        "rounds": all.round_ns.len(),
        "windows": all.windows,
        "pruned_fraction": pruned_fraction,
        "events": all.events,
        "frames": total as u64,
        "seconds": wall,
        "threads": threads,
    });
    if a.json {
        println!("{out}");
    } else {
        println!(
            "{} performers × {} fps, {} clusters (prototypes ≈ {:.0} frames), {} candidate \
             lengths every {} frames: {:.0} frames/s on {} thread(s) = {:.2}× real time; \
             per round (all windows ending at one frame) p50 {:.0} µs, p99 {:.0} µs; per frame \
             p99 {:.0} µs; {} events",
            a.performers,
            a.fps,
            model.clusters.len(),
            proto_mean,
            lengths.len(),
            timing.hop,
            fps_done,
            threads,
            rt,
            out["window_p50_us"].as_f64().unwrap_or(0.0),
            out["window_p99_us"].as_f64().unwrap_or(0.0),
            out["frame_p99_us"].as_f64().unwrap_or(0.0),
            all.events
        );
    }
    Ok(())
}

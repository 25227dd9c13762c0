//! `motionwarp bench stream`: N performers through the real spotting path
//! ([`motionwarp::stream::Feed`] → [`Spotter`] → [`motionwarp::classify::Classifier`]),
//! in-process, no sockets. The spotter is the default one (whole movements cut at rests,
//! what `serve` runs), or sliding windows with `--spotting windows`.
//!
//! With `--model FILE` the performers spot with that model: synthetic takes (the model must
//! take the synthetic skeleton's channels), or with `--clips DIR --labels CSV` streams
//! composed from those clips with 1.5 s rests ([`motionwarp::compose`]). A model keeps its
//! own frame rate: performers sending at another `--fps` are resampled to it one frame at a
//! time ([`StreamRetimer`]), as `serve --input-fps` does, and the resampling is timed with
//! the push.
//!
//! Otherwise the model has `classes × prototypes-per-class` clusters, built one of two ways:
//!
//! - **distinct** (the default): [`train::fit`] on `classes` genuinely different synthetic
//!   classes ([`synth::distinct_classes`]: the 7 gestures, then gestures of the arms and of the
//!   body performed at once, such as `wave+kick`), keeping at most `prototypes-per-class`
//!   clusters per class. The performers' streams perform those classes, so the events are
//!   scored against the streams' truth.
//! - **copies** (`--copies`): a model trained on the 7 gestures, its clusters repeated (each
//!   copy shifted by a small constant in feature space so no two are equal) up to the asked
//!   count. The same work per cluster evaluated, but every copy of the winner has the winner's
//!   lower bound and cost, so none can be pruned: a pessimistic figure.
//!
//! Gestures last `--gesture-seconds` at `--fps` (the synthetic gestures, nominally 2 s,
//! generated at the frame rate that makes them that long).

use super::cpu::thread_cpu_ns;
use super::spot_args::SpottingArg;
use anyhow::{bail, Context};
use motionwarp::bvh::{self, Selection};
use motionwarp::compose::{self, ComposeConfig};
use motionwarp::model::Model;
use motionwarp::motion::Motion;
use motionwarp::recognizer::score::{score, Spotted, Truth};
use motionwarp::recognizer::{Event, RecognizerConfig};
use motionwarp::retime::{self, StreamRetimer};
use motionwarp::segment::SegmentConfig;
use motionwarp::spotter::{Spotter, Spotting};
use motionwarp::stream::Feed;
use motionwarp::synth::{self, StreamConfig, SynthConfig, TruthSpan};
use motionwarp::train::{self, TrainConfig};
use rand::seq::SliceRandom;
use rand::SeedableRng;
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::Instant;

/// Nominal length of a synthetic gesture, seconds.
const SYNTH_SECONDS: f32 = 2.0;

/// Training takes per class and style (synthetic performer) of the distinct model. A
/// cluster's gates are learned from its members alone (see [`distinct_model`]): with two,
/// 5 of 109 gestures of 50 performers were missed, with four 1 (a mislabel).
const TAKES_PER_STYLE: usize = 4;

/// Arguments of `motionwarp bench stream`.
#[derive(clap::Args, Debug)]
pub struct StreamArgs {
    /// Simultaneous performers.
    #[arg(long, default_value_t = 50)]
    pub performers: usize,
    /// Frames per second of every performer.
    #[arg(long, default_value_t = 120.0)]
    pub fps: f32,
    /// Classes of the model (at most 20 distinct ones; more only with --copies).
    #[arg(long, default_value_t = 20)]
    pub classes: usize,
    /// Prototypes (clusters) per class: at most this many with the distinct model (as many
    /// as training finds), exactly this many with --copies.
    #[arg(long, default_value_t = 3)]
    pub prototypes_per_class: usize,
    /// Instead of a model of distinct classes, repeat the clusters of a 7-class model, each
    /// copy shifted a little, up to classes × prototypes-per-class: nothing can be pruned
    /// between the copies, so this measures the worst case.
    #[arg(long)]
    pub copies: bool,
    /// Seconds of motion per performer.
    #[arg(long, default_value_t = 10.0)]
    pub seconds: f32,
    /// Length of a gesture (and so of the prototypes), seconds.
    #[arg(long, default_value_t = 1.0)]
    pub gesture_seconds: f32,
    /// Worker threads (performers split between them).
    #[arg(long, default_value_t = 1)]
    pub threads: usize,
    /// How each performer's stream is cut: `segments` (whole movements between rests, what
    /// `serve` does by default) or `windows` (sliding windows).
    #[arg(long, value_enum, default_value = "segments")]
    pub spotting: SpottingArg,
    /// Windows: classification work per push, in cells (`RecognizerConfig::budget`);
    /// default: none.
    #[arg(long)]
    pub budget: Option<u64>,
    /// Windows: seconds between classification rounds (`RecognizerConfig::hop`; default 0.1).
    #[arg(long)]
    pub hop_seconds: Option<f32>,
    /// Give every performer's spotter its own copy of the model (`Spotter::new` each)
    /// instead of sharing one (`Spotter::another`): for measuring what sharing buys.
    #[arg(long)]
    pub unshared: bool,
    /// Spot with this model file instead of a synthetic one (kept at its own frame rate;
    /// performers at another --fps are resampled to it as `serve --input-fps` does).
    /// --classes, --prototypes-per-class, --copies and --gesture-seconds do not apply.
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// With --model: the performers play streams composed from the BVH clips under this
    /// folder (1.5 s rests between clips, each performer its own order) instead of
    /// synthetic takes. Needs --labels.
    #[arg(long, requires = "model", requires = "labels")]
    pub clips: Option<PathBuf>,
    /// With --clips: the labels CSV (`file` column and --label-column).
    #[arg(long, requires = "clips")]
    pub labels: Option<PathBuf>,
    /// With --clips: the column of --labels holding each clip's label.
    #[arg(long, default_value = "label")]
    pub label_column: String,
    /// Seed of the synthetic data.
    #[arg(long, default_value_t = 3)]
    pub seed: u64,
    /// Print one JSON object instead of a sentence.
    #[arg(long)]
    pub json: bool,
}

/// A model for the bench, and what it was made of.
struct BenchModel {
    model: Model,
    /// Distinct clusters trained (the copies repeat fewer).
    trained: usize,
    /// The gesture class of each cluster, for scoring events: the cluster's label, or with
    /// copies the label of the cluster copied (a copy's own label is a made-up class name).
    gesture: Vec<String>,
}

/// The model of the 7 synthetic gestures, its clusters repeated up to the asked count.
fn copies_model(a: &StreamArgs, synth_fps: f32) -> anyhow::Result<BenchModel> {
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
    let gesture = (0..want)
        .map(|j| base[j % base.len()].label.clone())
        .collect();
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
    Ok(BenchModel {
        model,
        trained: base.len().min(want),
        gesture,
    })
}

/// The model trained on `classes` distinct synthetic classes with `prototypes_per_class`
/// styles each: as many synthetic performers, [`TAKES_PER_STYLE`] takes each per class.
/// Every class's takes of one performer are clustered on their own (trained under the label
/// `class@performer`, then relabelled `class`), so each class gets one cluster per style,
/// as the styles of the real data do. Clustering by class alone merges the synthetic
/// performers, whose styles differ less than real ones: at 20 × 3 it gave 23 clusters with
/// the default `auto_dmax_ratio`, and lowering the ratio split classes unevenly and halved
/// the precision. The price: a cluster's gates are learned from its own members, without the
/// cross-style floor [`train::fit`] takes from a label's other clusters.
fn distinct_model(
    a: &StreamArgs,
    synth_fps: f32,
    classes: &[String],
) -> anyhow::Result<BenchModel> {
    let takes = synth::takes(&SynthConfig {
        per_class: TAKES_PER_STYLE * a.prototypes_per_class,
        seed: a.seed,
        fps: synth_fps,
        classes: classes.to_vec(),
        performers: a.prototypes_per_class,
        ..SynthConfig::default()
    });
    let mut clips = Vec::with_capacity(takes.len());
    let mut styles = Vec::with_capacity(takes.len());
    for t in takes {
        clips.push(t.data.motion(&Selection::default())?);
        styles.push(format!("{}@{}", t.label, t.performer));
    }
    let mut model = train::fit(&clips, Some(&styles), &TrainConfig::default(), &|_, _| {})
        .context("training the model of distinct classes")?;
    for g in &mut model.clusters {
        if let Some((class, _style)) = g.label.rsplit_once('@') {
            g.label = class.to_string();
        }
    }
    // Training finds as many clusters as it sees fit: keep the largest per class, at most
    // the asked number.
    let mut by_label: BTreeMap<String, Vec<usize>> = BTreeMap::new();
    for (i, g) in model.clusters.iter().enumerate() {
        by_label.entry(g.label.clone()).or_default().push(i);
    }
    let mut keep = vec![false; model.clusters.len()];
    for idx in by_label.values_mut() {
        // Stable: among equally large clusters the first trained stays.
        idx.sort_by_key(|&i| std::cmp::Reverse(model.clusters[i].members));
        for &i in idx.iter().take(a.prototypes_per_class) {
            keep[i] = true;
        }
    }
    let mut k = keep.iter();
    model
        .clusters
        .retain(|_| *k.next().expect("one flag per cluster"));
    let n = model.clusters.len() as f32;
    for g in &mut model.clusters {
        g.prior = 1.0 / n;
    }
    model.frame_time = 1.0 / a.fps;
    model.validate().map_err(anyhow::Error::msg)?;
    Ok(BenchModel {
        trained: model.clusters.len(),
        gesture: model.clusters.iter().map(|g| g.label.clone()).collect(),
        model,
    })
}

struct Lane {
    feed: Feed,
    rec: Spotter,
    /// The sender's rate to the model's, when they differ (`serve --input-fps`).
    retime: Option<StreamRetimer>,
    stream: usize,
    offset: usize,
    rounds: u64,
    /// What the lane spotted, kept for scoring after the clock stops.
    events: Vec<Event>,
}

#[derive(Default)]
struct Samples {
    frame_ns: Vec<u32>,
    /// The same pushes in CPU time of the driving thread: what a push computes, without
    /// the time another process held the core (this machine is shared).
    frame_cpu_ns: Vec<u32>,
    round_ns: Vec<u32>,
    window_ns: Vec<u32>,
    windows: u64,
}

/// One performer's take: all channels time-major, the channel count and the truth spans.
struct Take {
    values: Vec<f32>,
    width: usize,
    spans: Vec<TruthSpan>,
}

impl Take {
    /// A generated take (`synth::stream_data`), with its gestures' spans.
    fn generated(cfg: &StreamConfig) -> Take {
        let (d, spans) = synth::stream_data(cfg);
        Take {
            width: d.skeleton.channel_count(),
            values: d.values,
            spans,
        }
    }

    fn frames(&self) -> usize {
        self.values.len() / self.width
    }
}

fn drive(lanes: &mut [Lane], streams: &[Take], frames: usize) -> Samples {
    let mut s = Samples {
        frame_ns: Vec::with_capacity(lanes.len() * frames),
        frame_cpu_ns: Vec::with_capacity(lanes.len() * frames),
        ..Samples::default()
    };
    for t in 0..frames {
        for l in lanes.iter_mut() {
            let take = &streams[l.stream];
            let f = (t + l.offset) % take.frames();
            let frame = &take.values[f * take.width..(f + 1) * take.width];
            let (t0, c0) = (Instant::now(), thread_cpu_ns());
            let ev = match l.feed.frame(Some(t as i64), frame) {
                Ok(a) => match &mut l.retime {
                    None => l.rec.push_indexed(a.values, a.index),
                    Some(r) => {
                        r.push(a.values, a.index);
                        while let Some((f, k)) = r.pop() {
                            if let Some(e) = l.rec.push_indexed(f, k) {
                                l.events.push(sender_numbering(r, e));
                            }
                        }
                        None
                    }
                },
                Err(_) => None,
            };
            let c1 = thread_cpu_ns();
            let ns = t0.elapsed().as_nanos().min(u32::MAX as u128) as u32;
            s.frame_ns.push(ns);
            s.frame_cpu_ns
                .push(c1.saturating_sub(c0).min(u32::MAX as u64) as u32);
            let (rounds, us) = l.rec.rounds();
            if rounds != l.rounds {
                l.rounds = rounds;
                // A round may be spread over the pushes of a hop: its own clock sums the
                // parts. A segment is one classification.
                let round = us.saturating_mul(1000);
                s.round_ns.push(round);
                let w = l.rec.windows().map_or(1, |r| r.last_round_windows());
                s.windows += w as u64;
                s.window_ns.push(round / w.max(1));
            }
            if let Some(e) = ev {
                l.events.push(e);
            }
        }
    }
    s
}

/// An event of a resampled stream in the sender's numbering, as `serve` reports it.
fn sender_numbering(r: &StreamRetimer, mut e: Event) -> Event {
    e.start_frame = r.to_sender(e.start_frame);
    e.end_frame = r.to_sender(e.end_frame);
    e.emitted_frame = r.to_sender(e.emitted_frame);
    e
}

fn quantile_us(v: &mut [u32], q: f64) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    v.sort_unstable();
    let i = ((q * v.len() as f64).ceil() as usize).clamp(1, v.len()) - 1;
    v[i] as f64 / 1000.0
}

/// The gestures lane `l` performed in frames `0..frames`, as inclusive spans in its own
/// frame index: `(whole, cut)`, the ones the recogniser had the chance to spot, and the
/// ones the run's start cut or its end came too soon after (within `tail` frames; clipped
/// to the run).
fn lane_truth(l: &Lane, take: &Take, frames: usize, tail: usize) -> (Vec<Truth>, Vec<Truth>) {
    let (n, last) = (take.frames() as i64, frames as i64 - 1);
    let (mut whole, mut cut) = (Vec::new(), Vec::new());
    // Lane frame t plays take frame (t + offset) mod n: take frame f appears at t = f − offset + k·n.
    let mut shift = -(l.offset as i64);
    while shift <= last {
        for sp in &take.spans {
            let (s, e) = (
                sp.start_frame as i64 + shift,
                sp.end_frame as i64 - 1 + shift,
            );
            if e < 0 || s > last {
                continue;
            }
            let t = Truth {
                label: sp.label.clone(),
                start: s.max(0),
                end: e.min(last),
            };
            if s >= 0 && e + tail as i64 <= last {
                whole.push(t);
            } else {
                cut.push(t);
            }
        }
        shift += n;
    }
    (whole, cut)
}

/// Event precision and recall of every lane against its take's truth (labels must match and
/// overlap at least half the gesture, as `motionwarp demo` scores). Recall counts only the
/// gestures wholly inside the run that end at least `tail` frames before it (two hops of
/// windows, by when a round has classified the windows ending at the gesture's end, or 1 s
/// for segments, by when the rest has closed the movement; the final flush emits what is
/// pending); an event on another gesture is still a correct one for precision.
fn spotting_score(
    lanes: &[Lane],
    streams: &[Take],
    frames: usize,
    tail: usize,
    gesture: &[String],
) -> (usize, usize, f64, f64) {
    let (mut tp_all, mut tp_whole, mut events, mut whole_n) = (0, 0, 0, 0);
    for l in lanes {
        let (whole, cut) = lane_truth(l, &streams[l.stream], frames, tail);
        let spotted: Vec<Spotted> = l
            .events
            .iter()
            .map(|e| Spotted {
                label: gesture[e.cluster].clone(),
                ..Spotted::from(e)
            })
            .collect();
        let all: Vec<Truth> = whole.iter().chain(&cut).cloned().collect();
        tp_all += score(&spotted, &all, 0.5).true_positives;
        tp_whole += score(&spotted, &whole, 0.5).true_positives;
        events += spotted.len();
        whole_n += whole.len();
    }
    let ratio = |a: usize, b: usize| if b == 0 { 1.0 } else { a as f64 / b as f64 };
    (
        events,
        whole_n,
        ratio(tp_all, events),
        ratio(tp_whole, whole_n),
    )
}

/// The model file's spotting streams: synthetic takes in the synthetic skeleton, or clips
/// composed with rests (`--clips`), at the model's rate, and the skeleton they declare.
fn file_streams(a: &StreamArgs, model: &Model) -> anyhow::Result<(Vec<Take>, Vec<String>)> {
    let Some(dir) = &a.clips else {
        let names = synth::skeleton().channel_names();
        let mut feed = Feed::new(&model.channels);
        let change = feed.skeleton(&names);
        if let Some(u) = change.refused {
            bail!(
                "the synthetic skeleton: {u}; give the model's clips with --clips DIR --labels CSV"
            );
        }
        let missing = change.newly_missing.unwrap_or_default();
        if !missing.is_empty() {
            bail!(
                "the model takes {} channels the synthetic skeleton lacks ({}…): give its \
                 clips with --clips DIR --labels CSV",
                missing.len(),
                missing[0]
            );
        }
        let seconds = model.clusters.iter().map(|g| g.frames).sum::<usize>() as f32
            * model.frame_time
            / model.clusters.len() as f32;
        let takes = (0..a.performers.min(8))
            .map(|i| {
                Take::generated(&StreamConfig {
                    gestures: ((a.seconds / seconds.max(0.5)) as usize / 2).max(2),
                    seed: a.seed + 100 + i as u64,
                    fps: 1.0 / model.frame_time,
                    ..StreamConfig::default()
                })
            })
            .collect();
        return Ok((takes, names));
    };
    let labels_csv = a.labels.as_ref().context("--clips needs --labels")?;
    let labels = super::labels::Labels::read(labels_csv, &a.label_column, None)?;
    let files = bvh::find_files(std::slice::from_ref(dir))?;
    if files.is_empty() {
        bail!("{}: no .bvh files", dir.display());
    }
    labels.check_rows(&files)?;
    let mut clips = Vec::with_capacity(files.len());
    for f in &files {
        let (label, _) = labels.get(f)?;
        let data = bvh::read(f)?;
        if retime::rates_differ(data.frame_time as f32, model.frame_time) {
            bail!(
                "{}: {} s per frame, the model {} s: the clips must be at the model's rate",
                f.display(),
                data.frame_time,
                model.frame_time
            );
        }
        let values = data.channels_named(&model.channels).map_err(|c| {
            anyhow::anyhow!(
                "{}: has no channel `{c}`, which the model needs",
                f.display()
            )
        })?;
        clips.push((values, label));
    }
    let kinds = compose::channel_kinds(&model.channels);
    let fps = 1.0 / model.frame_time;
    let mut rng = rand::rngs::StdRng::seed_from_u64(a.seed);
    let takes = (0..a.performers.min(8))
        .map(|i| {
            let mut order: Vec<usize> = (0..clips.len()).collect();
            order.shuffle(&mut rng);
            // About as many clips as fill the run (they repeat when it is longer).
            let mut playing = Vec::new();
            let mut frames = 0.0;
            for &k in order.iter().cycle() {
                if frames > a.seconds * fps {
                    break;
                }
                frames += (clips[k].0.len() / kinds.len()) as f32 + 1.5 * fps;
                playing.push(compose::Clip {
                    values: &clips[k].0,
                    label: &clips[k].1,
                });
            }
            let c = compose::compose(
                &playing,
                &kinds,
                fps,
                &ComposeConfig {
                    seed: a.seed + i as u64,
                    ..ComposeConfig::default()
                },
            );
            Take {
                values: c.values,
                width: kinds.len(),
                spans: c
                    .truth
                    .into_iter()
                    .map(|t| TruthSpan {
                        label: t.label,
                        start_frame: t.start as usize,
                        end_frame: t.end as usize + 1,
                    })
                    .collect(),
            }
        })
        .collect();
    Ok((takes, model.channels.clone()))
}

/// `take` (at `from` seconds per frame) as a sender at `to` seconds per frame sends it: every
/// channel resampled ([`retime::resample`]), the truth spans moved to the new frames.
fn resend(take: Take, names: &[String], from: f32, to: f32) -> Take {
    let m = Motion::new(names.to_vec(), from, "bench".into(), take.values);
    let r = retime::resample(&m, to);
    let at = |f: usize| ((f as f64 * from as f64 / to as f64).round() as usize).min(r.frames());
    Take {
        width: take.width,
        spans: take
            .spans
            .into_iter()
            .map(|s| TruthSpan {
                start_frame: at(s.start_frame),
                end_frame: at(s.end_frame),
                label: s.label,
            })
            .collect(),
        values: r.values,
    }
}

/// Runs `motionwarp bench stream`.
pub fn run(a: StreamArgs) -> anyhow::Result<()> {
    if a.performers == 0 || a.classes == 0 || a.prototypes_per_class == 0 {
        bail!("--performers, --classes and --prototypes-per-class must be at least 1");
    }
    if !(a.fps > 0.0 && a.seconds > 0.0 && a.gesture_seconds > 0.0) {
        bail!("--fps, --seconds and --gesture-seconds must be positive");
    }
    let (bm, streams, declared, kind) = match &a.model {
        Some(path) => {
            let model = Model::load(path)?;
            let (streams, declared) = file_streams(&a, &model)?;
            let from = model.frame_time;
            let streams = if retime::rates_differ(1.0 / a.fps, from) {
                streams
                    .into_iter()
                    .map(|t| resend(t, &declared, from, 1.0 / a.fps))
                    .collect()
            } else {
                streams
            };
            let bm = BenchModel {
                trained: model.clusters.len(),
                gesture: model.clusters.iter().map(|g| g.label.clone()).collect(),
                model,
            };
            (bm, streams, declared, "file")
        }
        None => {
            let (bm, streams) = synthetic(&a)?;
            let kind = if a.copies { "copies" } else { "distinct" };
            (bm, streams, synth::skeleton().channel_names(), kind)
        }
    };
    let model = &bm.model;
    let frames = (a.seconds * a.fps).round() as usize;
    let how = match a.spotting {
        SpottingArg::Windows => Spotting::Windows(RecognizerConfig {
            budget: a.budget,
            hop: a
                .hop_seconds
                .map(|s| ((s / model.frame_time).round() as usize).max(1)),
            ..RecognizerConfig::default()
        }),
        SpottingArg::Segments => {
            if a.budget.is_some() || a.hop_seconds.is_some() {
                bail!("--budget and --hop-seconds are settings of --spotting windows");
            }
            Spotting::Segments(SegmentConfig::default())
        }
    };
    let input = 1.0 / a.fps;
    let resampled = retime::rates_differ(input, model.frame_time);
    let template = Spotter::new(model, &how).map_err(anyhow::Error::msg)?;
    let mut lanes: Vec<Lane> = (0..a.performers)
        .map(|p| {
            let mut feed = Feed::new(&model.channels);
            feed.skeleton(&declared);
            Ok(Lane {
                feed,
                rec: if a.unshared {
                    Spotter::new(model, &how).map_err(anyhow::Error::msg)?
                } else {
                    template.another()
                },
                retime: resampled
                    .then(|| StreamRetimer::new(&model.channels, input, model.frame_time)),
                stream: p % streams.len(),
                offset: p * 37,
                rounds: 0,
                events: Vec::with_capacity(64),
            })
        })
        .collect::<anyhow::Result<_>>()?;
    let windows = template.windows();
    let lengths = windows.map(|r| r.lengths().to_vec());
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
        all.frame_cpu_ns.extend(p.frame_cpu_ns);
        all.round_ns.extend(p.round_ns);
        all.window_ns.extend(p.window_ns);
        all.windows += p.windows;
    }
    // Untimed from here: what the last candidates still pending become, and the scoring.
    for l in &mut lanes {
        while let Some(e) = l.rec.flush() {
            let e = match &l.retime {
                Some(r) => sender_numbering(r, e),
                None => e,
            };
            l.events.push(e);
        }
    }
    // Sender frames per model frame.
    let ratio = model.frame_time as f64 / input as f64;
    let tail = match windows {
        Some(r) => (2.0 * r.timing().hop as f64 * ratio).ceil() as usize,
        None => a.fps.ceil() as usize,
    };
    let (events, gestures, precision, recall) =
        spotting_score(&lanes, &streams, frames, tail, &bm.gesture);
    let total = (frames * a.performers) as f64;
    // Cluster evaluations the lower bounds and early abandoning skipped, as a fraction
    // of all window × cluster pairs classified (the construction's warm-up included).
    let pruned_fraction = windows.map(|_| {
        let of = lanes
            .iter()
            .filter_map(|l| l.rec.windows())
            .map(|r| r.classifier());
        let (pruned, classified) = of.fold((0, 0), |(p, c), m| {
            (p + m.inner().pruned(), c + m.windows())
        });
        pruned as f64 / (classified * model.clusters.len() as u64).max(1) as f64
    });
    let fps_done = total / wall;
    let rt = fps_done / (a.performers as f64 * a.fps as f64);
    // CPU time of every push over the stream's duration: below 1 per thread, one core
    // keeps up with the performers whatever else the machine runs.
    let cpu_s = all.frame_cpu_ns.iter().map(|&n| n as f64).sum::<f64>() * 1e-9;
    let cpu_load = cpu_s / (frames as f64 * input as f64) / threads as f64;
    let proto_mean =
        model.clusters.iter().map(|g| g.frames).sum::<usize>() as f64 / model.clusters.len() as f64;
    let labels: std::collections::BTreeSet<&str> =
        model.clusters.iter().map(|g| g.label.as_str()).collect();
    let hop = windows.map(|r| r.timing().hop);
    let out = serde_json::json!({
        "model": kind,
        "model_file": a.model.as_ref().map(|p| p.display().to_string()),
        "spotting": how.name(),
        "frames_per_s": fps_done,
        "realtime_factor": rt,
        "cpu_load": cpu_load,
        "window_p50_us": quantile_us(&mut all.round_ns.clone(), 0.5),
        "window_p99_us": quantile_us(&mut all.round_ns.clone(), 0.99),
        "candidate_p50_us": quantile_us(&mut all.window_ns, 0.5),
        "candidate_p99_us": quantile_us(&mut all.window_ns, 0.99),
        "frame_p50_us": quantile_us(&mut all.frame_ns, 0.5),
        "frame_p99_us": quantile_us(&mut all.frame_ns, 0.99),
        "frame_cpu_p50_us": quantile_us(&mut all.frame_cpu_ns.clone(), 0.5),
        "frame_cpu_p99_us": quantile_us(&mut all.frame_cpu_ns.clone(), 0.99),
        "frame_cpu_max_us": quantile_us(&mut all.frame_cpu_ns, 1.0),
        "performers": a.performers,
        "fps": a.fps,
        "model_fps": 1.0 / model.frame_time,
        "resampled": resampled,
        "classes": labels.len(),
        "clusters": model.clusters.len(),
        "trained_clusters": bm.trained,
        "prototype_frames_mean": proto_mean,
        "candidate_lengths": lengths,
        "hop": hop,
        "rounds": all.round_ns.len(),
        "windows": all.windows,
        "pruned_fraction": pruned_fraction,
        "events": events,
        "gestures": gestures,
        "precision": precision,
        "recall": recall,
        "budget": a.budget,
        "shared_model": !a.unshared,
        "dropped_rounds": lanes.iter().map(|l| l.rec.dropped_rounds()).sum::<u64>(),
        "frames": total as u64,
        "seconds": wall,
        "threads": threads,
    });
    if a.json {
        println!("{out}");
    } else {
        let cut = match (&lengths, hop) {
            (Some(l), Some(h)) => format!("{} candidate lengths every {h} frames", l.len()),
            _ => "segments cut at rests".to_string(),
        };
        println!(
            "{} performers × {} fps{}, {} model: {} clusters of {} classes (prototypes ≈ {:.0} \
             frames), {cut}: {:.0} frames/s on {} thread(s) = {:.2}× real time, CPU {:.2} of \
             the stream's time per thread; per classification (a round of windows, or a \
             segment) p50 {:.0} µs, p99 {:.0} µs; per frame p99 {:.0} µs; {} events for {} \
             whole gestures: precision {:.2}, recall {:.2}",
            a.performers,
            a.fps,
            if resampled {
                format!(
                    " (resampled to the model's {:.0} fps)",
                    1.0 / model.frame_time
                )
            } else {
                String::new()
            },
            kind,
            model.clusters.len(),
            labels.len(),
            proto_mean,
            fps_done,
            threads,
            rt,
            cpu_load,
            out["window_p50_us"].as_f64().unwrap_or(0.0),
            out["window_p99_us"].as_f64().unwrap_or(0.0),
            out["frame_p99_us"].as_f64().unwrap_or(0.0),
            events,
            gestures,
            precision,
            recall,
        );
    }
    Ok(())
}

/// The synthetic model the options ask for and the performers' takes of its classes.
fn synthetic(a: &StreamArgs) -> anyhow::Result<(BenchModel, Vec<Take>)> {
    let synth_fps = a.fps * a.gesture_seconds / SYNTH_SECONDS;
    // The classes the streams perform: the model's with the distinct model, the 7 gestures
    // the copies were trained on otherwise.
    let (bm, performed) = if a.copies {
        (copies_model(a, synth_fps)?, Vec::new())
    } else {
        let names = synth::distinct_classes(a.classes).with_context(|| {
            format!(
                "--classes {}: the synthetic generator has {} distinct classes ({} gestures \
                 and {} composites of them); ask for at most that many, or add --copies to \
                 repeat a smaller model's clusters",
                a.classes,
                synth::DISTINCT_CLASSES,
                synth::CLASSES.len(),
                synth::COMPOSITES.len()
            )
        })?;
        (distinct_model(a, synth_fps, &names)?, names)
    };
    let class_count = performed.len().max(synth::CLASSES.len());
    // A few distinct takes, shared by the performers at different offsets. Each performs
    // every class at least once, and about as many gestures as fit in the run.
    let streams: Vec<Take> = (0..a.performers.min(8))
        .map(|i| {
            Take::generated(&StreamConfig {
                gestures: ((a.seconds / a.gesture_seconds) as usize / 2)
                    .max(2)
                    .max(if a.copies { 0 } else { class_count }),
                seed: a.seed + 100 + i as u64,
                fps: synth_fps,
                classes: performed.clone(),
                ..StreamConfig::default()
            })
        })
        .collect();
    Ok((bm, streams))
}

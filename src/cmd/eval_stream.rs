//! `motionwarp eval --stream`: spotting measured offline. The serve path in-process (the same
//! spotter, built from the same options as `serve`) over streams composed from labelled
//! clips of a held-out group, leave-one-group-out as the clip evaluation does.

use super::spot_args::SpotArgs;
use anyhow::{bail, Context, Result};
use motionwarp::accept;
use motionwarp::bvh;
use motionwarp::compose::{self, Clip, ComposeConfig};
use motionwarp::daemon::{make_spotter, Spotter, Spotting};
use motionwarp::model::Model;
use motionwarp::motion::Motion;
use motionwarp::recognizer::Event;
use motionwarp::retime::{self, StreamRetimer};
use motionwarp::score::{judge_stream, score_stream, Spotted, StreamScore, Truth};
use motionwarp::segment::{Outcome, Segmenter, Tried};
use motionwarp::train;
use rand::seq::SliceRandom;
use rand::SeedableRng;
use rayon::prelude::*;
use std::path::{Path, PathBuf};

/// The options of `eval --stream` (with `--model` and the clips of `eval`).
#[derive(clap::Args, Debug, Clone)]
pub struct StreamArgs {
    /// Measure spotting instead of clip classification: the held-out clips are played as a
    /// stream (shuffled, rests between them) through the spotter `serve` would run.
    #[arg(long)]
    pub stream: bool,
    /// Seconds between clips, comma-separated for several streams (0: back to back); half
    /// of it holds the last pose, the other half blends to the next clip's first pose.
    #[arg(long, value_delimiter = ',', default_value = "1.5")]
    pub gap: Vec<f32>,
    /// Sensor noise on the rests, degrees (standard deviation per rotation channel).
    #[arg(long, default_value_t = 0.0)]
    pub noise: f32,
    /// Add `--noise` to the clips' frames too: a sensor that is noisy while the performer
    /// moves as well as at rest (the clips are otherwise played as recorded).
    #[arg(long)]
    pub noise_clips: bool,
    /// Performers per fold: the held-out clips are dealt among them, each with its own
    /// spotter (as the daemon gives each performer one).
    #[arg(long, default_value_t = 1)]
    pub performers: usize,
    /// Seconds of an idle performer per fold (held poses of the held-out clips with
    /// `--idle-noise`, drifts of `--drift` seconds between them); every label on it is a
    /// false trigger. 0: none.
    #[arg(long, default_value_t = 60.0)]
    pub idle: f32,
    /// Sensor noise of the idle performer, degrees.
    #[arg(long, default_value_t = 0.3)]
    pub idle_noise: f32,
    /// Seconds each drift between two idle poses takes.
    #[arg(long, default_value_t = 1.5)]
    pub drift: f32,
    /// An event is right when the midpoint of its span lies inside its clip widened by this
    /// many frames.
    #[arg(long, default_value_t = 15)]
    pub tolerance: i64,
    /// Seed of the clip order and the noise.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Print every clip and event of every stream (on stderr), each event marked right (✓)
    /// or wrong (✗) with the clip its midpoint falls in, and every candidate segment that
    /// was not emitted (·) with why (too short, the gates, the learned rule's probability).
    #[arg(long)]
    pub list: bool,
    /// Keep the model's learned acceptance rule as it is in every fold instead of learning
    /// it again from the fold's training groups (which is what a held-out measurement
    /// needs: the model's own rule has seen the held-out group).
    #[arg(long)]
    pub no_relearn: bool,
    /// Learn an acceptance rule in every fold (from its training groups, inner
    /// leave-one-group-out) even when the model has none.
    #[arg(long)]
    pub learn: bool,
    /// Draw truth and events on one timeline per fold and gap (SVG).
    #[arg(long)]
    pub timeline: Option<PathBuf>,
    /// Send each composed stream at this rate instead of the model's: it is resampled to
    /// F frames a second, then back to the model's rate frame by frame as `serve
    /// --input-fps F` does, and the events (numbered in the sender's frames) are scored
    /// at the model's rate.
    #[arg(long, value_name = "F")]
    pub input_fps: Option<f32>,
    /// How each performer's stream is cut (the options of `serve`).
    #[command(flatten)]
    pub spot: SpotArgs,
}

/// One labelled clip: its raw frames in the model's channel order.
struct RawClip {
    values: Vec<f32>,
    label: String,
    group: String,
    motion: Motion,
}

/// What one fold and gap gave.
#[derive(Clone, Debug, serde::Serialize)]
struct Row {
    group: String,
    gap_s: f32,
    #[serde(flatten)]
    figures: Figures,
    #[serde(skip)]
    score: StreamScore,
    #[serde(skip)]
    timeline: Vec<(Vec<Truth>, Vec<Spotted>, usize)>,
}

#[derive(Clone, Debug, serde::Serialize)]
struct Figures {
    clips: usize,
    events: usize,
    true_positives: usize,
    precision: f64,
    recall: f64,
    f1: f64,
    delay_p50_ms: Option<f64>,
    delay_p90_ms: Option<f64>,
}

impl Figures {
    fn of(s: &StreamScore, frame_ms: f64) -> Self {
        Figures {
            clips: s.truths,
            events: s.events,
            true_positives: s.true_positives,
            precision: s.precision(),
            recall: s.recall(),
            f1: s.f1(),
            delay_p50_ms: s.delay_quantile(0.5).map(|d| d as f64 * frame_ms),
            delay_p90_ms: s.delay_quantile(0.9).map(|d| d as f64 * frame_ms),
        }
    }
}

fn load(
    paths: &[PathBuf],
    labels_csv: &Path,
    label_col: &str,
    group_col: Option<&str>,
    model: &Model,
    resample: &super::rate::ResampleArgs,
) -> Result<Vec<RawClip>> {
    let labels = super::labels::Labels::read(labels_csv, label_col, group_col)?;
    let files = bvh::find_files(paths)?;
    if files.is_empty() {
        bail!("no .bvh files found in the given paths");
    }
    labels.check_rows(&files)?;
    let sel = super::eval::selection_of(model);
    files
        .par_iter()
        .map(|f| -> Result<RawClip> {
            let (label, group) = labels.get(f)?;
            let data = bvh::read(f)?;
            motionwarp::stream::check_skeleton(&data.skeleton.channel_names(), &model.channels)
                .map_err(|u| anyhow::anyhow!("{}: {u}", f.display()))?;
            let values = data.channels_named(&model.channels).map_err(|c| {
                anyhow::anyhow!("{}: has no channel `{c}`, which the model needs", f.display())
            })?;
            let raw = Motion::new(
                model.channels.clone(),
                data.frame_time as f32,
                f.display().to_string(),
                values,
            );
            let raw = resample.apply_one(raw, model.frame_time, "the model's rate");
            if retime::rates_differ(raw.frame_time, model.frame_time) {
                bail!(
                    "{}: {} s per frame, the model {} s: streams must come at the model's rate (or leave out --no-resample)",
                    f.display(),
                    data.frame_time,
                    model.frame_time
                );
            }
            let motion = bvh::load(f, &sel)?;
            let motion = if retime::rates_differ(motion.frame_time, model.frame_time) {
                retime::resample(&motion, model.frame_time)
            } else {
                motion
            };
            Ok(RawClip {
                values: raw.values,
                label,
                group: group.unwrap_or_else(|| "all".into()),
                motion,
            })
        })
        .collect()
}

/// Runs `spotting` over one performer's frames from a fresh spotter; the events, flushed
/// at the end as the daemon does when a performer stops. With `input_fps`, the frames are
/// first resampled to that rate and fed back through a [`StreamRetimer`] as `serve
/// --input-fps` does; the events come back in the sender's numbering and are turned into
/// the model's frames here, for scoring.
fn spot(
    model: &Model,
    how: &Spotting,
    values: &[f32],
    input_fps: Option<f32>,
    tried: Option<&mut Vec<Tried>>,
) -> Result<Vec<Event>> {
    let mut traced = None;
    let mut boxed = None;
    let s: &mut dyn Spotter = match (how, &tried) {
        (Spotting::Segments(c), Some(_)) => {
            let t = traced.insert(Segmenter::new(model, c).map_err(anyhow::Error::msg)?);
            t.trace(true);
            t
        }
        _ => boxed
            .insert(make_spotter(model, how).map_err(anyhow::Error::msg)?)
            .as_mut(),
    };
    let w = model.channels.len();
    let Some(f) = input_fps.filter(|&f| retime::rates_differ(1.0 / f, model.frame_time)) else {
        let mut events: Vec<Event> = values
            .chunks_exact(w)
            .enumerate()
            .filter_map(|(i, f)| s.push_indexed(f, i as i64))
            .collect();
        while let Some(e) = s.flush() {
            events.push(e);
        }
        if let (Some(t), Some(out)) = (traced.as_mut(), tried) {
            out.extend(t.take_tried());
        }
        return Ok(events);
    };
    let at_model = Motion::new(
        model.channels.clone(),
        model.frame_time,
        "stream".into(),
        values.to_vec(),
    );
    let sent = retime::resample(&at_model, 1.0 / f);
    let mut r = StreamRetimer::new(&model.channels, 1.0 / f, model.frame_time);
    let mut events = Vec::new();
    // Sender numbering first (what serve reports), then back to model frames.
    let frame_back = |v: &mut i64, r: &StreamRetimer| {
        *v = (r.to_sender(*v) as f64 / r.step()).round() as i64;
    };
    let to_model = |e: &mut Event, r: &StreamRetimer| {
        for v in [&mut e.start_frame, &mut e.end_frame, &mut e.emitted_frame] {
            frame_back(v, r);
        }
    };
    for t in 0..sent.frames() {
        r.push(sent.frame(t), t as i64);
        while let Some((frame, k)) = r.pop() {
            if let Some(mut e) = s.push_indexed(frame, k) {
                to_model(&mut e, &r);
                events.push(e);
            }
        }
    }
    while let Some(mut e) = s.flush() {
        to_model(&mut e, &r);
        events.push(e);
    }
    if let (Some(t), Some(out)) = (traced.as_mut(), tried) {
        out.extend(t.take_tried().into_iter().map(|mut c| {
            for v in [&mut c.start, &mut c.end, &mut c.emitted] {
                frame_back(v, &r);
            }
            c
        }));
    }
    Ok(events)
}

/// `eval --stream`.
pub fn run(args: &super::eval::Args, stream: &StreamArgs, training: &[String]) -> Result<()> {
    let path = args
        .model
        .as_ref()
        .context("--stream needs --model (its settings are retrained per fold)")?;
    let model = Model::load(path)?;
    let how = stream.spot.spotting();
    let clips = load(
        &args.paths,
        &args.labels,
        &args.label_column,
        args.hold_out_column.as_deref(),
        &model,
        &args.resample,
    )?;
    let mut groups: Vec<String> = clips.iter().map(|c| c.group.clone()).collect();
    groups.sort();
    groups.dedup();
    let cfg = super::eval::train_config(&model, training)?;
    let angles = compose::channel_kinds(&model.channels);
    let fps = 1.0 / model.frame_time;
    let frame_ms = model.frame_time as f64 * 1000.0;
    let retrain = args.hold_out_column.is_some();
    let learn_segment = match &how {
        Spotting::Segments(c) => c.clone(),
        Spotting::Windows(_) => motionwarp::segment::SegmentConfig::default(),
    };

    struct FoldOut {
        rows: Vec<Row>,
        idle_events: usize,
        idle_minutes: f64,
        clusters: usize,
        /// What the fold's training learned in its inner folds: the stillness scale, the
        /// threshold and the inner event F1 (no rule: `None`).
        rule: Option<(f32, f32, f32)>,
    }
    let stage = super::progress::Stage::new("eval --stream: folds", "");
    let folds_done = std::sync::atomic::AtomicUsize::new(0);
    let fold_done = || {
        let done = folds_done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
        stage.update(done, groups.len());
    };
    let folds: Vec<FoldOut> = groups
        .par_iter()
        .map(|g| -> Result<FoldOut> {
            let fold_model = if retrain {
                let mut train = Vec::new();
                let mut labels = Vec::new();
                let mut inner = Vec::new();
                for c in clips.iter().filter(|c| &c.group != g) {
                    train.push(c.motion.clone());
                    labels.push(c.label.clone());
                    inner.push(c.group.clone());
                }
                let mut m = train::fit(&train, Some(&labels), &cfg, &|_, _| {})
                    .with_context(|| format!("training without {g}"))?;
                // The learned layers are learned again too, from the training groups
                // alone (inner leave-one-group-out), when the model has them.
                let relearn = !stream.no_relearn;
                let layers = train::Layers {
                    rescore: (relearn && super::eval::layer_asked(&model, "rescore"))
                        .then(Default::default),
                    accept: (relearn
                        && (super::eval::layer_asked(&model, "accept") || stream.learn))
                        .then(|| accept::LearnConfig {
                            segment: learn_segment.clone(),
                            ..Default::default()
                        }),
                };
                train::fit_layers(&mut m, &train, &labels, &inner, &cfg, &layers)
                    .map_err(anyhow::Error::msg)
                    .with_context(|| format!("learning the layers without {g}"))?;
                m
            } else {
                model.clone()
            };
            let mut test: Vec<&RawClip> = clips.iter().filter(|c| &c.group == g).collect();
            let mut rng = rand::rngs::StdRng::seed_from_u64(stream.seed);
            test.shuffle(&mut rng);
            let mut rows = Vec::new();
            for &gap in &stream.gap {
                let mut score = StreamScore::default();
                let mut timeline = Vec::new();
                for p in 0..stream.performers.max(1) {
                    let mine: Vec<Clip> = test
                        .iter()
                        .skip(p)
                        .step_by(stream.performers.max(1))
                        .map(|c| Clip {
                            values: &c.values,
                            label: &c.label,
                        })
                        .collect();
                    if mine.is_empty() {
                        continue;
                    }
                    let composed = compose::compose(
                        &mine,
                        &angles,
                        fps,
                        &ComposeConfig {
                            gap,
                            noise_deg: stream.noise,
                            noise_clips: stream.noise_clips,
                            seed: stream.seed + p as u64,
                            ..ComposeConfig::default()
                        },
                    );
                    let mut tried = Vec::new();
                    let events = spot(
                        &fold_model,
                        &how,
                        &composed.values,
                        stream.input_fps,
                        stream.list.then_some(&mut tried),
                    )?;
                    let spotted: Vec<Spotted> = events.iter().map(Spotted::from).collect();
                    score.merge(&score_stream(&spotted, &composed.truth, stream.tolerance));
                    if stream.list {
                        eprintln!(
                            "{}",
                            listing(
                                g,
                                gap,
                                &composed.truth,
                                &spotted,
                                &tried,
                                &fold_model,
                                stream.tolerance
                            )
                        );
                    }
                    timeline.push((composed.truth, spotted, composed.frames));
                }
                rows.push(Row {
                    group: g.clone(),
                    gap_s: gap,
                    figures: Figures::of(&score, frame_ms),
                    score,
                    timeline,
                });
            }
            let (mut idle_events, mut idle_minutes) = (0, 0.0);
            if stream.idle > 0.0 {
                let w = model.channels.len();
                let poses: Vec<&[f32]> = test
                    .iter()
                    .flat_map(|c| [&c.values[..w], &c.values[c.values.len() - w..]])
                    .collect();
                let v = compose::idle(
                    &poses,
                    &angles,
                    fps,
                    stream.idle,
                    stream.drift,
                    stream.idle_noise,
                    stream.seed,
                );
                let mut tried = Vec::new();
                let events = spot(
                    &fold_model,
                    &how,
                    &v,
                    stream.input_fps,
                    stream.list.then_some(&mut tried),
                )?;
                if stream.list {
                    let spotted: Vec<Spotted> = events.iter().map(Spotted::from).collect();
                    let name = format!("{g} idle");
                    eprintln!(
                        "{}",
                        listing(&name, 0.0, &[], &spotted, &tried, &fold_model, 0)
                    );
                }
                idle_events = events.len();
                idle_minutes = (v.len() / w) as f64 / fps as f64 / 60.0;
            }
            fold_done();
            Ok(FoldOut {
                rows,
                idle_events,
                idle_minutes,
                clusters: fold_model.clusters.len(),
                rule: fold_model
                    .accept
                    .as_ref()
                    .map(|r| (r.rest_scale, r.threshold, r.f1)),
            })
        })
        .collect::<Result<_>>()?;
    stage.finish();

    let mut json_folds = Vec::new();
    let mut pooled: Vec<StreamScore> = vec![StreamScore::default(); stream.gap.len()];
    let (mut idle_events, mut idle_minutes) = (0usize, 0.0f64);
    for (g, f) in groups.iter().zip(&folds) {
        for (i, r) in f.rows.iter().enumerate() {
            pooled[i].merge(&r.score);
        }
        idle_events += f.idle_events;
        idle_minutes += f.idle_minutes;
        json_folds.push(serde_json::json!({
            "group": g,
            "clusters": f.clusters,
            "streams": f.rows,
            "idle_events": f.idle_events,
            "idle_per_minute": per_minute(f.idle_events, f.idle_minutes),
            "rule": f.rule.map(|(scale, threshold, f1)| serde_json::json!({
                "rest_scale": scale,
                "threshold": threshold,
                "inner_f1": f1,
            })),
        }));
    }
    let pooled_rows: Vec<serde_json::Value> = stream
        .gap
        .iter()
        .zip(&pooled)
        .map(|(&gap, s)| {
            let mut v = serde_json::to_value(Figures::of(s, frame_ms)).expect("plain figures");
            v["gap_s"] = gap.into();
            v
        })
        .collect();
    if let Some(p) = &stream.timeline {
        let rows: Vec<&Row> = folds.iter().flat_map(|f| &f.rows).collect();
        super::timeline::plot(
            p,
            &rows
                .iter()
                .map(|r| (format!("{} gap {} s", r.group, r.gap_s), &r.timeline[..]))
                .collect::<Vec<_>>(),
            fps,
        )?;
    }
    if args.json {
        println!(
            "{}",
            serde_json::json!({
                "spotting": spotting_name(&how),
                "performers": stream.performers,
                "folds": json_folds,
                "pooled": pooled_rows,
                "idle_events": idle_events,
                "idle_minutes": idle_minutes,
                "idle_per_minute": per_minute(idle_events, idle_minutes),
            })
        );
        return Ok(());
    }
    println!(
        "spotting {} ({} performer{} per fold), tolerance ±{} frames",
        spotting_name(&how),
        stream.performers,
        if stream.performers == 1 { "" } else { "s" },
        stream.tolerance
    );
    println!(
        "{:<12} {:>6} {:>6} {:>6} {:>5} {:>6} {:>6} {:>6} {:>9} {:>9}",
        "held out", "gap s", "clips", "events", "tp", "P", "R", "F1", "delay p50", "p90 (ms)"
    );
    let line = |name: &str, gap: f32, f: &Figures| {
        let ms = |d: Option<f64>| d.map_or("–".to_string(), |d| format!("{d:.0}"));
        println!(
            "{:<12} {:>6.2} {:>6} {:>6} {:>5} {:>6.2} {:>6.2} {:>6.2} {:>9} {:>9}",
            name,
            gap,
            f.clips,
            f.events,
            f.true_positives,
            f.precision,
            f.recall,
            f.f1,
            ms(f.delay_p50_ms),
            ms(f.delay_p90_ms)
        );
    };
    for f in &folds {
        for r in &f.rows {
            line(&r.group, r.gap_s, &r.figures);
        }
    }
    for (&gap, s) in stream.gap.iter().zip(&pooled) {
        line("pooled", gap, &Figures::of(s, frame_ms));
    }
    for (g, f) in groups.iter().zip(&folds) {
        if let Some((scale, threshold, f1)) = f.rule {
            println!(
                "rule {g}: stillness × {scale}, threshold {threshold:.2} (inner folds' event F1 {f1:.2})"
            );
        }
    }
    if stream.idle > 0.0 {
        for (g, f) in groups.iter().zip(&folds) {
            println!(
                "idle {g}: {} labels in {:.1} min ({:.2} a minute)",
                f.idle_events,
                f.idle_minutes,
                per_minute(f.idle_events, f.idle_minutes)
            );
        }
        println!(
            "idle pooled: {idle_events} labels in {idle_minutes:.1} min ({:.2} a minute)",
            per_minute(idle_events, idle_minutes)
        );
    }
    Ok(())
}

fn per_minute(n: usize, minutes: f64) -> f64 {
    if minutes > 0.0 {
        n as f64 / minutes
    } else {
        0.0
    }
}

fn spotting_name(how: &Spotting) -> &'static str {
    match how {
        Spotting::Windows(_) => "windows",
        Spotting::Segments(_) => "segments",
    }
}

/// One stream's clips, events and the candidates the segmenter rejected (`·`, with the
/// reason), for reading what went wrong.
fn listing(
    group: &str,
    gap: f32,
    truth: &[Truth],
    events: &[Spotted],
    tried: &[Tried],
    model: &Model,
    tolerance: i64,
) -> String {
    let mut out = format!("== {group}, gap {gap} s\n");
    let mut items: Vec<(i64, String)> = truth
        .iter()
        .map(|t| {
            (
                t.start,
                format!("  clip  {:>6}–{:<6} {}", t.start, t.end, t.label),
            )
        })
        .collect();
    for (e, j) in events.iter().zip(judge_stream(events, truth, tolerance)) {
        let within = j.clip.map_or("(rest)", |i| truth[i].label.as_str());
        items.push((
            e.start,
            format!(
                "    {} {:>6}–{:<6} {:<22} at {:<6} in {}",
                if j.right { "✓" } else { "✗" },
                e.start,
                e.end,
                e.label,
                e.emitted,
                within
            ),
        ));
    }
    for t in tried {
        let why = match t.outcome {
            Outcome::Accepted => continue,
            Outcome::Short => "too short".to_string(),
            Outcome::Nothing => "nothing to decide".to_string(),
            Outcome::Gates => "rejected by the gates".to_string(),
            Outcome::Rule(p) => format!("rejected by the learned rule (p {p:.2})"),
        };
        let label = t.cluster.map_or("–", |c| model.clusters[c].label.as_str());
        items.push((
            t.start,
            format!(
                "    · {:>6}–{:<6} {:<22} at {:<6} {why}",
                t.start, t.end, label, t.emitted
            ),
        ));
    }
    items.sort_by_key(|i| i.0);
    for (_, l) in items {
        out.push_str(&l);
        out.push('\n');
    }
    out
}

//! `motionwarp demo`: the daemon on the shipped model, fed over loopback UDP with a generated
//! stream of known gestures separated by rest; labels printed as they arrive, then the score
//! against the truth.

use anyhow::Context;
use motionwarp::daemon::replay::{replay, ReplayConfig, Track};
use motionwarp::daemon::{self, EventRecord, EventsOut, ServeConfig};
use motionwarp::recognizer::score::{score, Spotted, Truth};
use motionwarp::synth::{self, StreamConfig};
use std::path::PathBuf;
use std::sync::atomic::AtomicBool;
use std::time::Instant;

/// Arguments of `motionwarp demo`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Model file.
    #[arg(long, default_value = "models/default.json")]
    pub model: PathBuf,
    /// Gestures in the generated stream.
    #[arg(long, default_value_t = 10)]
    pub gestures: usize,
    /// Seed of the generated stream.
    #[arg(long, default_value_t = 2024)]
    pub seed: u64,
    /// Playback speed (1 = real time).
    #[arg(long, default_value_t = 4.0)]
    pub speed: f64,
    /// Also write the events as JSON lines here.
    #[arg(long)]
    pub events: Option<PathBuf>,
    /// How the stream is cut (the options of `serve`).
    #[command(flatten)]
    pub spot: super::spot_args::SpotArgs,
}

pub fn run(args: Args) -> anyhow::Result<()> {
    super::serve::init_logging_quiet();
    if !args.model.exists() {
        anyhow::bail!(
            "{}: no such model file. Run the demo from the repository root (the shipped model is \
             models/default.json), or pass --model with a file made by `motionwarp train`",
            args.model.display()
        );
    }
    let model = motionwarp::model::Model::load(&args.model)
        .with_context(|| format!("loading {}", args.model.display()))?;
    let fps = 1.0 / model.frame_time;
    let mut classes: Vec<String> = model
        .labels()
        .filter(|l| synth::CLASSES.contains(l))
        .map(String::from)
        .collect();
    classes.sort();
    classes.dedup();
    anyhow::ensure!(
        !classes.is_empty(),
        "{}: none of its classes is a synthetic gesture ({:?}), so the demo cannot generate a \
         stream it knows; use a model trained on `motionwarp synth` data",
        args.model.display(),
        synth::CLASSES
    );
    let cfg = StreamConfig {
        gestures: args.gestures.max(1),
        seed: args.seed,
        fps,
        classes: classes.clone(),
        ..StreamConfig::default()
    };
    let (data, spans) = synth::stream_data(&cfg);
    let truth: Vec<Truth> = spans
        .iter()
        .map(|s| Truth {
            label: s.label.clone(),
            start: s.start_frame as i64,
            end: s.end_frame as i64 - 1,
        })
        .collect();

    let (tap_tx, tap_rx) = crossbeam_channel::unbounded::<EventRecord>();
    let mut sc = ServeConfig::new(
        args.model.clone(),
        daemon::spotting_loader(args.spot.spotting()),
    );
    sc.listen = "127.0.0.1:0".parse().expect("an address");
    sc.events = args.events.clone().map_or(EventsOut::None, EventsOut::File);
    sc.tap = Some(tap_tx);
    sc.stats_every = None;
    let handle = daemon::spawn(sc)?;
    let addr = handle.local_addr();
    println!(
        "motionwarp demo: model {} ({} classes: {}), daemon on udp://{addr}",
        args.model.display(),
        classes.len(),
        classes.join(", ")
    );
    println!(
        "replaying {} gestures with rest between them ({:.0} s of motion at {:.0} fps, {}x speed)\n",
        cfg.gestures,
        data.frames as f32 / fps,
        fps,
        args.speed
    );
    println!(
        "{:>7}  {:<12} {:>13}  {:>7}  truth",
        "at (s)", "label", "frames", "score"
    );

    let track = Track::from_bvh("demo".into(), &data);
    let rc = ReplayConfig {
        speed: Some(args.speed.max(0.01)),
        ..ReplayConfig::new(addr)
    };
    let t0 = Instant::now();
    let sender = std::thread::spawn(move || replay(&[track], &rc, &AtomicBool::new(false)));
    let mut got = Vec::new();
    let print = |r: &EventRecord| {
        let e = &r.event;
        let hit = truth.iter().find(|t| {
            let inter = (t.end.min(e.end_frame) - t.start.max(e.start_frame) + 1).max(0);
            inter * 2 > t.end - t.start
        });
        let verdict = match hit {
            Some(t) if t.label == *e.label => format!("{} ✓", t.label),
            Some(t) => format!("{} ✗", t.label),
            None => "rest ✗".to_string(),
        };
        println!(
            "{:>7.1}  {:<12} {:>6}–{:<6}  {:>7.2}  {verdict}",
            e.emitted_frame as f64 / fps as f64,
            &*e.label,
            e.start_frame,
            e.end_frame,
            e.score
        );
    };
    while !sender.is_finished() {
        if let Ok(r) = tap_rx.recv_timeout(std::time::Duration::from_millis(50)) {
            print(&r);
            got.push(r);
        }
    }
    sender.join().expect("the replay thread")?;
    let stats = handle.shutdown();
    for r in tap_rx.try_iter() {
        print(&r);
        got.push(r);
    }
    let spotted: Vec<Spotted> = got.iter().map(|r| Spotted::from(&r.event)).collect();
    let s = score(&spotted, &truth, 0.5);
    println!(
        "\n{} events for {} gestures: precision {:.2}, recall {:.2}, mean delay {:.0} ms after \
         the gesture's last frame (max {:.0} ms); {} frames in {:.1} s, classification round p50 \
         {} µs, p99 {} µs",
        s.events,
        s.truths,
        s.precision,
        s.recall,
        s.mean_delay_frames * 1000.0 / fps as f64,
        s.max_delay_frames as f64 * 1000.0 / fps as f64,
        stats.frames_taken,
        t0.elapsed().as_secs_f64(),
        stats.round_p50_us,
        stats.round_p99_us
    );
    Ok(())
}

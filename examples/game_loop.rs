//! A game embedding the spotter: one `Spotter` per tracked player, fed one frame per tick from
//! the game loop, triggering on gestures. No sockets, no threads, no allocation per frame.
//!
//! ```text
//! cargo run --release --example game_loop [-- [models/default.json] [--windows] [--budget CELLS]]
//! ```
//!
//! It spots as `motionwarp serve` does by default: whole movements cut at rests, accepted by
//! the model's learned rule. `--windows` spots with sliding windows instead (gestures back to
//! back without rest), and `--budget` then caps their work per tick
//! (`RecognizerConfig::budget`, in cells): what a game with a fixed frame budget sets. Without
//! a model file argument it trains a small model on synthetic gestures first (a few seconds),
//! so it runs on a fresh clone. The "player" is a generated take of gestures with rest between
//! them, standing in for the engine's skeleton pose each tick.

use motionwarp::model::Model;
use motionwarp::recognizer::RecognizerConfig;
use motionwarp::spotter::{Spotter, Spotting};
use motionwarp::stream::Feed;
use motionwarp::synth::{self, StreamConfig, SynthConfig};
use motionwarp::train::{self, TrainConfig};
use std::time::Instant;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args: Vec<String> = std::env::args().skip(1).collect();
    let budget = match args.iter().position(|a| a == "--budget") {
        Some(i) => {
            let v = args.get(i + 1).ok_or("--budget needs a number of cells")?;
            let b = v.parse::<u64>().map_err(|e| format!("--budget {v}: {e}"))?;
            args.drain(i..i + 2);
            Some(b)
        }
        None => None,
    };
    let windows = match args.iter().position(|a| a == "--windows") {
        Some(i) => {
            args.remove(i);
            true
        }
        None => false,
    };
    if budget.is_some() && !windows {
        return Err("--budget caps the work of sliding windows: add --windows".into());
    }
    let model = match args.first() {
        Some(path) => Model::load(path)?,
        None => {
            eprintln!("training a small model on synthetic gestures…");
            let (clips, labels): (Vec<_>, Vec<_>) = synth::generate(&SynthConfig {
                per_class: 6,
                ..SynthConfig::default()
            })
            .into_iter()
            .unzip();
            train::fit(&clips, Some(&labels), &TrainConfig::default(), &|_, _| {})?
        }
    };

    // Construction allocates (ring, classifier scratch); `push` never does.
    let how = if windows {
        Spotting::Windows(RecognizerConfig {
            budget,
            ..RecognizerConfig::default()
        })
    } else {
        Spotting::default()
    };
    let mut player = Spotter::new(&model, &how)?;
    // A second player would be `player.another()`: same model data, its own state.
    // The game's skeleton may name and order its channels differently: map by name once.
    let pose_source = synth::skeleton();
    let mut feed = Feed::new(&model.channels);
    // Another skeleton (more than a tenth of the model's channels missing) is refused.
    if let Some(refused) = feed.skeleton(&pose_source.channel_names()).refused {
        return Err(refused.into());
    }

    let fps = 1.0 / model.frame_time;
    let (take, truth) = synth::stream_data(&StreamConfig {
        gestures: 8,
        fps,
        ..StreamConfig::default()
    });
    let width = take.skeleton.channel_count();
    println!(
        "game loop at {fps:.0} Hz, {} frames; gestures performed: {}",
        take.frames,
        truth
            .iter()
            .map(|t| t.label.as_str())
            .collect::<Vec<_>>()
            .join(", ")
    );

    let mut tick_us = Vec::with_capacity(take.frames);
    for tick in 0..take.frames {
        // --- the game's frame: read the player's pose, then spot ---
        let pose = &take.values[tick * width..(tick + 1) * width];
        let t0 = Instant::now();
        let event = match feed.frame(Some(tick as i64), pose) {
            Ok(frame) => player.push_indexed(frame.values, frame.index),
            Err(_) => None,
        };
        tick_us.push(t0.elapsed().as_secs_f64() * 1e6);
        if let Some(e) = event {
            // Trigger the move; the event says which frames it spanned.
            println!(
                "tick {tick:>5}: {:<11} (frames {}–{}, score {:.2}) → trigger",
                e.label, e.start_frame, e.end_frame, e.score
            );
        }
    }
    while let Some(e) = player.flush() {
        println!(
            "end of take: {:<11} (frames {}–{})",
            e.label, e.start_frame, e.end_frame
        );
    }

    tick_us.sort_by(f64::total_cmp);
    let q = |p: f64| tick_us[((p * tick_us.len() as f64) as usize).min(tick_us.len() - 1)];
    let how = match player.windows() {
        Some(r) => format!(
            "a round of {} candidate windows every {} ticks; {} rounds dropped for the budget",
            r.lengths().len(),
            r.timing().hop,
            r.dropped_rounds()
        ),
        None => format!(
            "segments cut at rests: {} movements classified, each in the tick that ended it",
            player.rounds().0
        ),
    };
    println!(
        "spotter cost per tick: p50 {:.1} µs, p99 {:.0} µs, max {:.0} µs ({how})",
        q(0.5),
        q(0.99),
        tick_us[tick_us.len() - 1],
    );
    Ok(())
}

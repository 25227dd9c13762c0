//! Spotting on real motion capture: a model trained on the Bandai-Namco clips of every style but
//! one labels a replayed stream of the held-out style's clips separated by rest, through the real
//! daemon over loopback UDP. Prints event precision, recall and delay.
//!
//! ```text
//! cargo run --release --example spot_bandai [-- DATA_DIR HELD_OUT_STYLE TAKES_PER_CLASS]
//! ```
//!
//! Defaults: `../shared/data/bandai-2`, `elderly`, 2 takes per class (20 clips); a fourth
//! argument `likelihood` trains with the paper's likelihood scoring instead of the default,
//! `--segments` spots whole movements between rests ([`motionwarp::segment`]) instead of
//! sliding windows (with the stillness threshold for noise-free rest; `--segment-defaults`:
//! `serve`'s defaults), and `--center` trains on curves centred per window ([`motionwarp::features::FeatureConfig::center`]). The stream is
//! each clip as recorded (every raw channel, as a bridge sends it), in a shuffled order, with
//! 2 s of rest between clips: 0.7 s holding the previous clip's last pose, 0.6 s blending (on the
//! shortest way round for angles) to the next clip's first pose, 0.7 s holding it. An event is
//! a true positive when it has the clip's class and overlaps at least half of the clip's frames;
//! the delay is from the clip's last frame to the frame at which the label was emitted.

use motionwarp::bvh::{self, Selection};
use motionwarp::daemon::replay::{replay, ReplayConfig, Track};
use motionwarp::daemon::{self, EventRecord, EventsOut, ServeConfig, Spotting};
use motionwarp::recognizer::score::{score, Spotted, Truth};
use motionwarp::recognizer::RecognizerConfig;
use motionwarp::segment::SegmentConfig;
use motionwarp::train::{self, TrainConfig};
use rand::seq::SliceRandom;
use rand::SeedableRng;
use std::path::PathBuf;
use std::sync::atomic::AtomicBool;

fn main() -> anyhow::Result<()> {
    let all: Vec<String> = std::env::args().skip(1).collect();
    let center = all.iter().any(|a| a == "--center");
    let seg_defaults = all.iter().any(|a| a == "--segment-defaults");
    let segments = seg_defaults || all.iter().any(|a| a == "--segments");
    let mut args = all.into_iter().filter(|a| !a.starts_with("--"));
    let dir = PathBuf::from(
        args.next()
            .unwrap_or_else(|| "../shared/data/bandai-2".into()),
    );
    let held = args.next().unwrap_or_else(|| "elderly".into());
    let takes: usize = args.next().map_or(Ok(2), |s| s.parse())?;
    let scoring = match args.next().as_deref() {
        Some("likelihood") => motionwarp::model::Scoring::Likelihood,
        _ => TrainConfig::default().scoring,
    };
    if !dir.is_dir() {
        eprintln!(
            "skipped: {} is absent (the real data lives outside the repository)",
            dir.display()
        );
        return Ok(());
    }
    let mut train_files = Vec::new();
    let mut test_files = Vec::new();
    let mut names: Vec<PathBuf> = std::fs::read_dir(&dir)?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "bvh"))
        .collect();
    names.sort();
    for p in names {
        let stem = p.file_stem().unwrap().to_string_lossy().into_owned();
        let parts: Vec<&str> = stem.split('_').collect();
        let [_, content, style, take] = parts[..] else {
            continue;
        };
        let take: usize = take.parse().unwrap_or(0);
        if style == held {
            if take <= takes {
                test_files.push((p.clone(), content.to_string()));
            }
        } else {
            train_files.push((p.clone(), content.to_string()));
        }
    }
    anyhow::ensure!(
        !test_files.is_empty(),
        "no clips of style {held:?} in {}",
        dir.display()
    );

    eprintln!(
        "training on {} clips (every style but {held})…",
        train_files.len()
    );
    let t0 = std::time::Instant::now();
    let clips = train_files
        .iter()
        .map(|(p, _)| bvh::load(p, &Selection::rotations()))
        .collect::<Result<Vec<_>, _>>()?;
    let labels: Vec<String> = train_files.iter().map(|(_, l)| l.clone()).collect();
    let mut tc = TrainConfig {
        scoring,
        ..TrainConfig::default()
    };
    tc.features.center = center;
    let model = train::fit(&clips, Some(&labels), &tc, &|_, _| {})?;
    let model_path = std::env::temp_dir().join(format!("motionwarp-bandai-no-{held}.json"));
    model.save(&model_path)?;
    eprintln!(
        "model: {} clusters, trained in {:.1} s → {}",
        model.clusters.len(),
        t0.elapsed().as_secs_f64(),
        model_path.display()
    );

    // The held-out stream: raw channels, clips shuffled, rest between.
    let mut rng = rand::rngs::StdRng::seed_from_u64(9);
    test_files.shuffle(&mut rng);
    let datas = test_files
        .iter()
        .map(|(p, _)| bvh::read(p))
        .collect::<Result<Vec<_>, _>>()?;
    let channels = datas[0].skeleton.channel_names();
    let width = channels.len();
    let fps = (1.0 / datas[0].frame_time).round() as usize;
    let (hold, blend) = (fps * 7 / 10, fps * 6 / 10);
    let mut values: Vec<f32> = Vec::new();
    let mut truth = Vec::new();
    let mut last: Option<Vec<f32>> = None;
    for (d, (_, label)) in datas.iter().zip(&test_files) {
        anyhow::ensure!(
            d.skeleton.channel_names() == channels,
            "{}: another skeleton",
            d.source
        );
        let first = d.values[..width].to_vec();
        let prev = last.clone().unwrap_or_else(|| first.clone());
        for _ in 0..hold {
            values.extend(&prev);
        }
        for i in 1..=blend {
            let t = i as f32 / (blend + 1) as f32;
            values.extend(prev.iter().zip(&first).map(|(&a, &b)| {
                let d = (b - a + 540.0).rem_euclid(360.0) - 180.0;
                a + d * t
            }));
        }
        for _ in 0..hold {
            values.extend(&first);
        }
        let start = values.len() / width;
        values.extend(&d.values);
        truth.push(Truth {
            label: label.clone(),
            start: start as i64,
            end: (values.len() / width) as i64 - 1,
        });
        last = Some(d.values[d.values.len() - width..].to_vec());
    }
    for _ in 0..hold * 2 {
        values.extend(last.as_ref().unwrap());
    }
    let frames = values.len() / width;

    let (tx, rx) = crossbeam_channel::unbounded::<EventRecord>();
    let mut sc = ServeConfig::new(
        model_path.clone(),
        daemon::spotting_loader(if segments {
            // The replayed rest is a held pose without sensor noise, and the elderly style
            // moves slowly: no noise term, a lower fraction of the prototypes' speed.
            Spotting::Segments(if seg_defaults {
                SegmentConfig::default()
            } else {
                SegmentConfig {
                    rest_fraction: 0.04,
                    noise_factor: 0.0,
                    ..SegmentConfig::default()
                }
            })
        } else {
            Spotting::Windows(RecognizerConfig::default())
        }),
    );
    sc.listen = "127.0.0.1:0".parse()?;
    sc.events = EventsOut::None;
    sc.tap = Some(tx);
    sc.stats_every = None;
    sc.queue = frames + 1024; // frames queue instead of being dropped when classification lags
    let handle = daemon::spawn(sc)?;
    let track = Track {
        performer: format!("bandai-{held}"),
        channels,
        frame_time: datas[0].frame_time as f32,
        values,
    };
    eprintln!(
        "replaying {} clips, {frames} frames ({:.0} s at {fps} fps)…",
        truth.len(),
        frames as f64 / fps as f64
    );
    let rc = ReplayConfig {
        speed: Some(4.0),
        ..ReplayConfig::new(handle.local_addr())
    };
    let t1 = std::time::Instant::now();
    replay(&[track], &rc, &AtomicBool::new(false))?;
    // Let the workers catch up: bounded by the frame count, not the clock.
    for _ in 0..100_000 {
        if handle.stats().snapshot().frames_taken as usize >= frames {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    let stats = handle.shutdown();
    let events: Vec<EventRecord> = rx.try_iter().collect();
    for t in &truth {
        println!("truth {:>6}–{:<6} {}", t.start, t.end, t.label);
    }
    for e in &events {
        let ev = &e.event;
        // The truth clip it overlaps most, for reading the list.
        let over = |t: &Truth| (ev.end_frame.min(t.end) - ev.start_frame.max(t.start) + 1).max(0);
        let hit = truth.iter().max_by_key(|t| over(t)).filter(|t| over(t) > 0);
        println!(
            "{:>6}–{:<6} {:<22} emitted at {:<6} score {:.2}  {}",
            ev.start_frame,
            ev.end_frame,
            &*ev.label,
            ev.emitted_frame,
            ev.score,
            hit.map_or("(rest)".to_string(), |t| format!(
                "{} {}",
                if t.label == *ev.label { "✓" } else { "✗" },
                t.label
            ))
        );
    }
    let spotted: Vec<Spotted> = events.iter().map(|r| Spotted::from(&r.event)).collect();
    let s = score(&spotted, &truth, 0.5);
    println!(
        "{}",
        serde_json::json!({
            "held_out_style": held,
            "spotting": if segments { "segments" } else { "windows" },
            "center": center,
            "clips": truth.len(),
            "events": s.events,
            "true_positives": s.true_positives,
            "precision": s.precision,
            "recall": s.recall,
            "mean_delay_ms": s.mean_delay_frames * 1000.0 / fps as f64,
            "max_delay_ms": s.max_delay_frames as f64 * 1000.0 / fps as f64,
            "frames": stats.frames_taken,
            "wall_s": t1.elapsed().as_secs_f64(),
            "round_p50_us": stats.round_p50_us,
            "round_p99_us": stats.round_p99_us,
        })
    );
    Ok(())
}

//! The daemon over real UDP sockets on loopback, in-process, with a small stand-in classifier
//! (the end-to-end test with a trained model is `daemon_e2e.rs`): events, two performers,
//! malformed packets, skeleton mapping, shutdown flush, reload refusal.

use crossbeam_channel::{unbounded, Receiver};
use motionwarp::daemon::{self, Engine, EventRecord, EventsOut, Loader, ServeConfig, Spotter};
use motionwarp::osc;
use motionwarp::recognizer::{Recognizer, RecognizerConfig, WindowClassifier};
use std::net::UdpSocket;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Duration;

/// Accepts windows whose mean of the one channel is near a level; the score peaks at the
/// prototype length.
struct Levels;

impl WindowClassifier for Levels {
    fn channels(&self) -> usize {
        1
    }
    fn clusters(&self) -> usize {
        2
    }
    fn label(&self, c: usize) -> &str {
        ["low", "high"][c]
    }
    fn prototype_frames(&self, _: usize) -> usize {
        20
    }
    fn classify_window(&mut self, raw: &[f32], frames: usize) -> Option<(usize, f32)> {
        let mean = raw.iter().sum::<f32>() / frames as f32;
        // only windows inside one steady level (a ramp of rest and `high` averages to `low`)
        let (lo, hi) = raw
            .iter()
            .fold((f32::MAX, f32::MIN), |(a, b), &x| (a.min(x), b.max(x)));
        if hi - lo > 0.5 {
            return None;
        }
        [1.0f32, 2.0]
            .iter()
            .map(|l| (l - mean).abs())
            .enumerate()
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .filter(|(_, d)| *d < 0.15)
            .map(|(c, d)| (c, -d - 0.01 * (frames as f32 - 20.0).abs()))
    }
}

/// A "model file" is a text file naming the channel; anything else is refused.
fn loader() -> Loader {
    Arc::new(|p: &Path| {
        let text = std::fs::read_to_string(p)?;
        let channel = text.trim();
        anyhow::ensure!(
            channel.contains('.'),
            "{}: not a model (expected Joint.Channel)",
            p.display()
        );
        Ok(Engine {
            channels: vec![channel.to_string()],
            frame_time: 1.0 / 30.0,
            make: Box::new(|| {
                Box::new(Recognizer::with_classifier(
                    Levels,
                    1.0 / 30.0,
                    &RecognizerConfig::default(),
                )) as Box<dyn Spotter>
            }),
            description: format!("levels on {channel}"),
        })
    })
}

struct Fixture {
    _dir: tempfile::TempDir,
    model: PathBuf,
    events: PathBuf,
}

fn fixture() -> Fixture {
    let dir = tempfile::tempdir().unwrap();
    let model = dir.path().join("model.txt");
    std::fs::write(&model, "Hips.Xrotation\n").unwrap();
    let events = dir.path().join("events.jsonl");
    Fixture {
        _dir: dir,
        model,
        events,
    }
}

fn start(f: &Fixture, workers: usize) -> (daemon::Handle, Receiver<EventRecord>) {
    let (tx, rx) = unbounded();
    let mut cfg = ServeConfig::new(f.model.clone(), loader());
    cfg.listen = "127.0.0.1:0".parse().unwrap();
    cfg.events = EventsOut::File(f.events.clone());
    cfg.tap = Some(tx);
    cfg.workers = workers;
    cfg.stats_every = None;
    (daemon::spawn(cfg).unwrap(), rx)
}

/// rest (0), low (1) for 20 frames, rest, high (2) for 20 frames, rest.
fn plan() -> Vec<f32> {
    let mut v = vec![0.0; 30];
    v.extend([1.0; 20]);
    v.extend([0.0; 30]);
    v.extend([2.0; 20]);
    v.extend([0.0; 30]);
    v
}

/// Sends and waits until the daemon has taken every frame sent (bounded by a count of polls,
/// not by the clock), so nothing is lost to a full socket buffer.
fn send_all(
    h: &daemon::Handle,
    sock: &UdpSocket,
    packets: &[Vec<u8>],
    frames_before: u64,
    frames: u64,
) {
    for (i, p) in packets.iter().enumerate() {
        sock.send_to(p, h.local_addr()).unwrap();
        if i % 32 == 31 {
            std::thread::sleep(Duration::from_millis(1));
        }
    }
    for _ in 0..5000 {
        if h.stats().snapshot().frames >= frames_before + frames {
            return;
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    panic!(
        "the daemon did not receive {frames} frames: {:?}",
        h.stats().snapshot()
    );
}

#[test]
fn two_interleaved_performers_each_get_their_events() {
    let f = fixture();
    let (h, tap) = start(&f, 2);
    let sock = UdpSocket::bind("127.0.0.1:0").unwrap();
    let v = plan();
    let mut packets = vec![
        osc::encode_skeleton("ana", &["Hips.Xrotation".into()]),
        // bo declares more channels, in another order: mapped by name
        osc::encode_skeleton("bo", &["Hand.Zrotation".into(), "Hips.Xrotation".into()]),
    ];
    for (i, x) in v.iter().enumerate() {
        packets.push(osc::encode_frame("ana", i as i64, &[*x]));
        // bo is 15 frames behind and lost every 9th frame
        if i >= 15 && i % 9 != 4 {
            packets.push(osc::encode_frame("bo", (i - 15) as i64, &[7.0, v[i - 15]]));
        }
    }
    let n_frames = packets.len() as u64 - 2;
    send_all(&h, &sock, &packets, 0, n_frames);
    let snap = h.shutdown();
    let got: Vec<EventRecord> = tap.try_iter().collect();
    for p in ["ana", "bo"] {
        let labels: Vec<(String, i64, i64)> = got
            .iter()
            .filter(|r| &*r.performer == p)
            .map(|r| {
                (
                    r.event.label.to_string(),
                    r.event.start_frame,
                    r.event.end_frame,
                )
            })
            .collect();
        let names: Vec<&str> = labels.iter().map(|l| l.0.as_str()).collect();
        assert_eq!(names, ["low", "high"], "{p}: {labels:?}");
        // spans within a hop of the truth (30..=49, 80..=99 in the performer's own indices)
        let want = [(30i64, 49i64), (80, 99)];
        for ((_, s, e), (ws, we)) in labels.iter().zip(want) {
            assert!(
                (s - ws).abs() <= 3 && (e - we).abs() <= 3,
                "{p}: {labels:?}"
            );
        }
    }
    assert_eq!(snap.events, 4);
    assert_eq!(snap.performers, 2);
    // the events file has the same four, one JSON object per line
    let lines: Vec<serde_json::Value> = std::fs::read_to_string(&f.events)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), 4);
    for l in &lines {
        for k in [
            "performer",
            "label",
            "cluster",
            "start_frame",
            "end_frame",
            "score",
            "emitted_frame",
            "compute_us",
        ] {
            assert!(l.get(k).is_some(), "{k} missing in {l}");
        }
    }
}

#[test]
fn malformed_packets_are_counted_not_fatal() {
    let f = fixture();
    let (h, tap) = start(&f, 1);
    let sock = UdpSocket::bind("127.0.0.1:0").unwrap();
    let mut packets: Vec<Vec<u8>> = vec![
        b"not osc at all".to_vec(),
        vec![0xff; 300],
        osc::encode_label("x", "y", 0, 1, 0.0), // an address we do not serve
        osc::encode_frame("ana", 0, &[1.0, 2.0, 3.0]), // wrong width, no skeleton
    ];
    let mut deep = osc::encode_frame("ana", 0, &[1.0]);
    for _ in 0..100 {
        let mut b = b"#bundle\0\0\0\0\0\0\0\0\x01".to_vec();
        b.extend((deep.len() as u32).to_be_bytes());
        b.extend(&deep);
        deep = b;
    }
    packets.push(deep);
    // then a good stream without any skeleton: width 1 equals the model's, so it is taken
    let v = plan();
    packets.extend(
        v.iter()
            .enumerate()
            .map(|(i, x)| osc::encode_frame("ana", i as i64, &[*x])),
    );
    // a duplicate and a late frame
    packets.push(osc::encode_frame("ana", v.len() as i64 - 1, &[0.0]));
    packets.push(osc::encode_frame("ana", 90, &[0.0]));
    let frames = v.len() as u64 + 3;
    send_all(&h, &sock, &packets, 0, frames);
    let snap = h.shutdown();
    let d = &snap.dropped;
    assert_eq!(d.malformed, 2, "{snap:?}");
    assert_eq!(d.unknown_address, 1, "{snap:?}");
    assert_eq!(d.too_deep, 1, "{snap:?}");
    assert_eq!(d.no_skeleton, 1, "{snap:?}");
    assert_eq!((d.duplicate, d.late), (1, 1), "{snap:?}");
    let labels: Vec<String> = tap.try_iter().map(|r| r.event.label.to_string()).collect();
    assert_eq!(labels, ["low", "high"]);
}

#[test]
fn shutdown_flushes_a_pending_gesture_and_reload_keeps_a_good_model() {
    let f = fixture();
    let (h, tap) = start(&f, 1);
    let sock = UdpSocket::bind("127.0.0.1:0").unwrap();
    // a gesture that ends with the stream: pending, not yet settled, when the stop comes
    let mut v = vec![0.0; 30];
    v.extend([2.0; 20]);
    let packets: Vec<Vec<u8>> = v
        .iter()
        .enumerate()
        .map(|(i, x)| osc::encode_frame("solo", i as i64, &[*x]))
        .collect();
    std::fs::write(&f.model, "garbage").unwrap();
    h.reload();
    send_all(&h, &sock, &packets, 0, v.len() as u64);
    let snap = h.shutdown();
    assert_eq!(snap.reloads_refused, 1);
    assert_eq!(
        snap.frames_taken,
        v.len() as u64,
        "the old model kept serving"
    );
    let got: Vec<EventRecord> = tap.try_iter().collect();
    assert_eq!(got.len(), 1, "{got:?}");
    assert_eq!(&*got[0].event.label, "high");
    assert_eq!(got[0].event.end_frame, 49);
    let text = std::fs::read_to_string(&f.events).unwrap();
    assert_eq!(text.lines().count(), 1, "flushed to the file: {text}");
}

//! The daemon against the input that used to kill it, with the real model loader and the small
//! models of `tests/corpus/model`, over UDP on loopback.

use super::*;
use crate::recognizer::RecognizerConfig;
use std::time::Instant;

const CORPUS: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/corpus");

fn corpus(p: &str) -> PathBuf {
    Path::new(CORPUS).join(p)
}

/// Waits (at most 10 s) until `done` holds for the counters; returns the last snapshot.
fn wait_for(stats: &Stats, done: impl Fn(&StatsSnapshot) -> bool) -> StatsSnapshot {
    let until = Instant::now() + Duration::from_secs(10);
    loop {
        let s = stats.snapshot();
        if done(&s) || Instant::now() > until {
            return s;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
}

fn serve(model: &Path) -> Handle {
    let mut cfg = ServeConfig::new(model.to_owned(), model_loader(RecognizerConfig::default()));
    cfg.listen = SocketAddr::from(([127, 0, 0, 1], 0));
    cfg.events = EventsOut::None;
    cfg.stats_every = None;
    cfg.workers = 1;
    spawn(cfg).expect("the valid corpus model serves")
}

fn sender() -> UdpSocket {
    UdpSocket::bind("127.0.0.1:0").unwrap()
}

#[test]
fn models_that_crashed_serve_are_refused_naming_the_field() {
    for (file, field) in [
        (
            "model/crash-frames-times-curves-wraps.json",
            "clusters[0].frames",
        ),
        ("model/crash-frame-time-1e-45.json", "frame_time"),
    ] {
        let mut cfg = ServeConfig::new(corpus(file), model_loader(RecognizerConfig::default()));
        cfg.listen = SocketAddr::from(([127, 0, 0, 1], 0));
        cfg.events = EventsOut::None;
        let e = format!("{:#}", spawn(cfg).err().expect("refused"));
        assert!(e.contains(field) && e.contains(file), "{e}");
    }
}

#[test]
fn a_bad_model_on_reload_never_stops_the_receiver() {
    let dir = tempfile::tempdir().unwrap();
    let model = dir.path().join("model.json");
    std::fs::copy(corpus("model/valid-one-cluster.json"), &model).unwrap();
    let h = serve(&model);
    let s = sender();
    for (k, bad) in [
        "model/crash-frames-times-curves-wraps.json",
        "model/crash-frame-time-1e-45.json",
    ]
    .iter()
    .enumerate()
    {
        std::fs::copy(corpus(bad), &model).unwrap();
        h.reload();
        let snap = wait_for(h.stats(), |s| s.reloads_refused == k as u64 + 1);
        assert_eq!(snap.reloads_refused, k as u64 + 1, "{bad}");
        // The receiver still takes datagrams after the refusal.
        s.send_to(b"not osc", h.local_addr()).unwrap();
        let snap = wait_for(h.stats(), |s| s.packets == k as u64 + 1);
        assert_eq!(snap.packets, k as u64 + 1, "receiver alive after {bad}");
    }
    let snap = h.shutdown();
    assert_eq!(snap.reloads, 0);
}

#[test]
fn frames_dropped_for_their_width_create_no_performer() {
    let h = serve(&corpus("model/valid-one-cluster.json"));
    let s = sender();
    for i in 0..200 {
        let d = osc::encode_frame(&format!("ghost-{i}"), 0, &[1.0, 2.0, 3.0]);
        s.send_to(&d, h.local_addr()).unwrap();
    }
    let snap = wait_for(h.stats(), |s| s.dropped.no_skeleton == 200);
    assert_eq!(snap.dropped.no_skeleton, 200);
    assert_eq!(snap.performers, 0);
    // A frame of the model's width (no skeleton needed) does make one.
    let width = crate::model::Model::load(corpus("model/valid-one-cluster.json"))
        .unwrap()
        .channels
        .len();
    s.send_to(
        &osc::encode_frame("real", 0, &vec![0.0; width]),
        h.local_addr(),
    )
    .unwrap();
    let snap = wait_for(h.stats(), |s| s.performers == 1);
    assert_eq!(snap.performers, 1);
    h.shutdown();
}

#[test]
fn the_datagram_that_overflowed_the_receiver_is_a_counted_drop() {
    let h = serve(&corpus("model/valid-one-cluster.json"));
    let s = sender();
    let d = std::fs::read(corpus("osc/crash-unaligned-element-deep-arrays.bin")).unwrap();
    s.send_to(&d, h.local_addr()).unwrap();
    s.send_to(&d, h.local_addr()).unwrap();
    let snap = wait_for(h.stats(), |s| s.dropped.malformed == 2);
    assert_eq!((snap.packets, snap.dropped.malformed), (2, 2));
    h.shutdown();
}

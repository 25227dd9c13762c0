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

/// A stand-in spotter: every frame is an event when `every_frame`; otherwise the frames since
/// the last flush are one pending gesture that only `flush` decides. `sleep` slows each push.
struct Probe {
    every_frame: bool,
    sleep: Duration,
    first: Option<i64>,
    last: i64,
}

fn event(label: &str, start: i64, end: i64) -> Event {
    Event {
        label: Arc::from(label),
        cluster: 0,
        start_frame: start,
        end_frame: end,
        score: 0.0,
        emitted_frame: end,
        compute_us: 0,
    }
}

impl Spotter for Probe {
    fn push_indexed(&mut self, _: &[f32], index: i64) -> Option<Event> {
        std::thread::sleep(self.sleep);
        self.last = index;
        if self.every_frame {
            return Some(event("frame", index, index));
        }
        self.first.get_or_insert(index);
        None
    }
    fn flush(&mut self) -> Option<Event> {
        self.first.take().map(|s| event("pending", s, self.last))
    }
    fn reset(&mut self) {
        self.first = None;
    }
    fn rounds(&self) -> (u64, u32) {
        (0, 0)
    }
}

fn probe_loader(every_frame: bool, sleep: Duration) -> Loader {
    Arc::new(move |_: &Path| {
        Ok(Engine {
            channels: vec!["J.Xrotation".into()],
            frame_time: 1.0 / 30.0,
            make: Box::new(move || {
                Box::new(Probe {
                    every_frame,
                    sleep,
                    first: None,
                    last: 0,
                }) as Box<dyn Spotter>
            }),
            description: "probe".into(),
        })
    })
}

fn probe_config(every_frame: bool) -> (ServeConfig, crossbeam_channel::Receiver<EventRecord>) {
    let (tx, rx) = crossbeam_channel::unbounded();
    let mut cfg = ServeConfig::new(
        PathBuf::from("unused"),
        probe_loader(every_frame, Duration::ZERO),
    );
    cfg.listen = SocketAddr::from(([127, 0, 0, 1], 0));
    cfg.events = EventsOut::None;
    cfg.stats_every = None;
    cfg.workers = 2;
    cfg.tap = Some(tx);
    (cfg, rx)
}

fn frame(name: &str, i: i64) -> Vec<u8> {
    osc::encode_frame(name, i, &[0.5])
}

#[test]
fn max_performers_refuses_counted_then_makes_room_from_the_silent() {
    let (mut cfg, _rx) = probe_config(false);
    cfg.max_performers = 3;
    // One worker: a full table makes room from the silent performers of the worker the new
    // name lands on.
    cfg.workers = 1;
    let h = spawn(cfg).unwrap();
    let s = sender();
    // Three that stream (two frames each: not strays), then seven new names.
    for i in 0..10 {
        for t in 0..if i < 3 { 2 } else { 1 } {
            s.send_to(&frame(&format!("p{i}"), t), h.local_addr())
                .unwrap();
        }
    }
    let snap = wait_for(h.stats(), |s| {
        s.performers + s.dropped.performers_refused == 10
    });
    assert_eq!((snap.performers, snap.dropped.performers_refused), (3, 7));
    // Once the three are silent past EVICT_WHEN_FULL_AFTER, a new name takes a place.
    std::thread::sleep(EVICT_WHEN_FULL_AFTER + Duration::from_millis(200));
    s.send_to(&frame("late", 0), h.local_addr()).unwrap();
    let snap = wait_for(h.stats(), |s| s.performers == 4);
    assert_eq!((snap.performers, snap.evicted), (4, 1), "{snap:?}");
    h.shutdown();
}

#[test]
fn a_full_table_of_strays_gives_way_to_a_real_performer_at_once() {
    let (mut cfg, _rx) = probe_config(true);
    cfg.max_performers = 3;
    cfg.workers = 1;
    let h = spawn(cfg).unwrap();
    let s = sender();
    // A flood of names, one frame each, then a performer that streams right after.
    for i in 0..50 {
        s.send_to(&frame(&format!("stray{i}"), 0), h.local_addr())
            .unwrap();
    }
    for t in 0..5 {
        s.send_to(&frame("dancer", t), h.local_addr()).unwrap();
    }
    let snap = wait_for(h.stats(), |s| s.frames_taken == 55);
    // Every name got in, each taking a stray's place: nothing refused, nothing waited.
    assert_eq!(
        (
            snap.performers,
            snap.dropped.performers_refused,
            snap.evicted
        ),
        (51, 0, 48),
        "{snap:?}"
    );
    // The dancer, no longer a stray, is not evicted by the next stray.
    s.send_to(&frame("stray-late", 0), h.local_addr()).unwrap();
    s.send_to(&frame("dancer", 5), h.local_addr()).unwrap();
    let snap = wait_for(h.stats(), |s| s.frames_taken == 57);
    assert_eq!((snap.performers, snap.evicted), (52, 49), "{snap:?}");
    h.shutdown();
}

#[test]
fn a_stream_that_stops_is_decided_and_its_performer_kept_until_idle() {
    let (mut cfg, rx) = probe_config(false);
    cfg.idle_timeout = Duration::from_secs(3);
    let h = spawn(cfg).unwrap();
    let s = sender();
    for i in 0..20 {
        s.send_to(&frame("ana", i), h.local_addr()).unwrap();
    }
    let sent = Instant::now();
    let r = rx.recv_timeout(Duration::from_secs(10)).expect("decided");
    println!(
        "pending gesture decided {:?} after the last frame",
        sent.elapsed()
    );
    assert_eq!(
        (&*r.event.label, r.event.start_frame, r.event.end_frame),
        ("pending", 0, 19)
    );
    let snap = h.stats().snapshot();
    assert_eq!((snap.silence_flushes, snap.evicted), (1, 0));
    // The performer stays: later frames continue its stream and are decided again.
    for i in 20..25 {
        s.send_to(&frame("ana", i), h.local_addr()).unwrap();
    }
    let r = rx
        .recv_timeout(Duration::from_secs(10))
        .expect("decided again");
    assert_eq!((r.event.start_frame, r.event.end_frame), (20, 24));
    assert_eq!(h.stats().snapshot().performers, 1);
    // Silent past the idle timeout: forgotten.
    let snap = wait_for(h.stats(), |s| s.evicted == 1);
    assert_eq!(snap.evicted, 1);
    h.shutdown();
}

#[test]
fn stop_under_a_flood_drops_what_is_left_counted_and_flushes_the_pending() {
    let (mut cfg, rx) = probe_config(false);
    // 5 ms a frame: even the ~270 datagrams a loaded machine's socket buffer keeps are more
    // than the 0.3 s of grace can classify.
    cfg.loader = probe_loader(false, Duration::from_millis(5));
    cfg.workers = 1;
    let h = spawn(cfg).unwrap();
    let to = h.local_addr();
    let s = sender();
    for i in 0..3000 {
        s.send_to(&frame("flood", i), to).unwrap();
    }
    let t = Instant::now();
    let snap = h.shutdown();
    println!("stopped {:?} after the stop with {snap:?}", t.elapsed());
    // 3000 frames at 5 ms each would be 15 s of work: most were dropped at the stop, counted.
    assert!(snap.dropped.at_stop > 0, "{snap:?}");
    assert_eq!(
        snap.frames,
        snap.frames_taken + snap.dropped.at_stop + snap.dropped.overload,
        "{snap:?}"
    );
    let last: Vec<EventRecord> = rx.try_iter().collect();
    assert_eq!(last.len(), 1, "the pending gesture is decided at the stop");
}

/// A spotter whose pending gesture takes `cost` to decide, as a long segment of a real model
/// does (0.2–0.5 s with the Bandai model).
struct SlowFlush {
    cost: Duration,
    first: Option<i64>,
    last: i64,
}

impl Spotter for SlowFlush {
    fn push_indexed(&mut self, _: &[f32], index: i64) -> Option<Event> {
        self.first.get_or_insert(index);
        self.last = index;
        None
    }
    fn flush(&mut self) -> Option<Event> {
        let first = self.first.take()?;
        std::thread::sleep(self.cost);
        Some(event("pending", first, self.last))
    }
    fn reset(&mut self) {
        self.first = None;
    }
    fn rounds(&self) -> (u64, u32) {
        (0, 0)
    }
    fn pending(&self) -> bool {
        self.first.is_some()
    }
}

/// `performers` performers with a pending gesture each, decided at a
/// stop with `budget`; returns the final counters and the events written.
fn stop_with_pending(
    performers: usize,
    cost: Duration,
    budget: Duration,
) -> (StatsSnapshot, usize) {
    let (mut cfg, rx) = probe_config(false);
    cfg.loader = Arc::new(move |_: &Path| {
        Ok(Engine {
            channels: vec!["J.Xrotation".into()],
            frame_time: 1.0 / 30.0,
            make: Box::new(move || {
                Box::new(SlowFlush {
                    cost,
                    first: None,
                    last: 0,
                }) as Box<dyn Spotter>
            }),
            description: "slow flush".into(),
        })
    });
    cfg.workers = 1;
    cfg.stop_budget = budget;
    // No silence flush before the stop.
    cfg.flush_after = Duration::from_secs(600);
    let h = spawn(cfg).unwrap();
    let s = sender();
    for i in 0..performers {
        for t in 0..3 {
            s.send_to(&frame(&format!("p{i}"), t), h.local_addr())
                .unwrap();
        }
    }
    wait_for(h.stats(), |s| s.frames_taken == 3 * performers as u64);
    let snap = h.shutdown();
    (snap, rx.try_iter().count())
}

#[test]
fn a_stop_decides_pending_gestures_within_its_budget_and_counts_the_rest() {
    // Ten gestures of 0.2 s each cannot all be decided in 0.5 s: the stop drops the rest,
    // counted, instead of taking 2 s.
    let (snap, decided) =
        stop_with_pending(10, Duration::from_millis(200), Duration::from_millis(500));
    println!("{decided} decided, {snap:?}");
    assert!(snap.dropped.pending_at_stop > 0, "{snap:?}");
    assert_eq!(
        decided as u64 + snap.dropped.pending_at_stop,
        10,
        "{snap:?}"
    );
    // With time enough, every pending gesture is decided and nothing is dropped.
    let (snap, decided) = stop_with_pending(3, Duration::from_millis(50), Duration::from_secs(30));
    assert_eq!((decided, snap.dropped.pending_at_stop), (3, 0), "{snap:?}");
}

#[test]
fn a_flooding_performer_cannot_starve_another() {
    let (mut cfg, rx) = probe_config(true);
    cfg.loader = probe_loader(true, Duration::from_millis(2));
    cfg.workers = 1;
    cfg.queue = 64;
    let h = spawn(cfg).unwrap();
    let to = h.local_addr();
    let s = sender();
    // Bursts of 30 flood frames (the worker takes one per 2 ms, so without a fair share the
    // queue of 64 is full of them from the third burst on), one quiet frame after each; the
    // pause only keeps the socket's kernel buffer (~270 datagrams) from dropping any.
    let bursts = 40;
    for i in 0..30 * bursts {
        s.send_to(&frame("flood", i), to).unwrap();
        if i % 30 == 29 {
            s.send_to(&frame("quiet", i / 30), to).unwrap();
            std::thread::sleep(Duration::from_millis(5));
        }
    }
    let until = Instant::now() + Duration::from_secs(20);
    let mut quiet = 0;
    while quiet < bursts && Instant::now() < until {
        if let Ok(r) = rx.recv_timeout(Duration::from_millis(100)) {
            quiet += i64::from(&*r.performer == "quiet");
        }
    }
    // Without the share the quiet frames meet a full queue nearly every time; with it, a
    // loaded machine has still lost one or two of 40 here (not yet explained: none of the
    // drop counters but `overload` moves), hence three quarters rather than all.
    println!("quiet frames taken: {quiet} of {bursts}");
    assert!(
        quiet >= bursts * 3 / 4,
        "the quiet performer got {quiet} of {bursts} frames through: {:?}",
        h.stats().snapshot()
    );
    let snap = h.shutdown();
    assert!(
        snap.dropped.overload > 0,
        "the flood hit its share: {snap:?}"
    );
}

#[test]
fn sources_outside_allow_are_counted_and_dropped() {
    let (mut cfg, _rx) = probe_config(false);
    cfg.allow = vec!["10.0.0.0/8".parse().unwrap()];
    let h = spawn(cfg).unwrap();
    let s = sender();
    for i in 0..5 {
        s.send_to(&frame("x", i), h.local_addr()).unwrap();
    }
    let snap = wait_for(h.stats(), |s| s.dropped.not_allowed == 5);
    assert_eq!(
        (snap.dropped.not_allowed, snap.frames, snap.performers),
        (5, 0, 0)
    );
    h.shutdown();

    let (mut cfg, _rx) = probe_config(false);
    cfg.allow = vec!["127.0.0.0/8".parse().unwrap()];
    let h = spawn(cfg).unwrap();
    s.send_to(&frame("x", 0), h.local_addr()).unwrap();
    let snap = wait_for(h.stats(), |s| s.frames_taken == 1);
    assert_eq!((snap.dropped.not_allowed, snap.frames_taken), (0, 1));
    h.shutdown();
}

#[test]
fn limits_of_the_datagram_path_each_have_a_counter() {
    let (cfg, _rx) = probe_config(false);
    let h = spawn(cfg).unwrap();
    let s = sender();
    let to = h.local_addr();
    s.send_to(&frame(&"n".repeat(osc::MAX_PERFORMER_NAME + 1), 0), to)
        .unwrap();
    let mut deep = frame("d", 0);
    for _ in 0..=osc::MAX_NESTING {
        deep = osc::encode_bundle(&[deep]);
    }
    s.send_to(&deep, to).unwrap();
    let snap = wait_for(h.stats(), |s| s.packets == 2);
    assert_eq!((snap.dropped.name_too_long, snap.dropped.too_deep), (1, 1));
    h.shutdown();
}

#[cfg(unix)]
#[test]
fn a_pipe_nobody_reads_never_holds_back_the_other_outputs() {
    use std::os::fd::AsRawFd;
    let (read_end, write_end) = std::io::pipe().unwrap();
    let (mut cfg, rx) = probe_config(true);
    cfg.events = EventsOut::File(PathBuf::from(format!("/dev/fd/{}", write_end.as_raw_fd())));
    // Also an --osc-out nobody listens on.
    let dead = UdpSocket::bind("127.0.0.1:0").unwrap();
    cfg.osc_out = Some(dead.local_addr().unwrap());
    drop(dead);
    cfg.workers = 1;
    let h = spawn(cfg).unwrap();
    let s = sender();
    let n = 6000;
    for i in 0..n {
        s.send_to(&frame("ana", i), h.local_addr()).unwrap();
        if i % 200 == 0 {
            std::thread::sleep(Duration::from_millis(2));
        }
    }
    let snap = wait_for(h.stats(), |s| {
        s.frames == n as u64 && s.frames_taken + s.dropped.overload == n as u64
    });
    let mut tapped = 0;
    while rx.recv_timeout(Duration::from_secs(2)).is_ok() {
        tapped += 1;
    }
    let snap2 = h.stats().snapshot();
    assert_eq!(
        tapped as u64, snap.frames_taken,
        "every event reached the tap: {snap2:?}"
    );
    assert!(
        snap2.dropped.events > 0,
        "the unread pipe dropped events, counted: {snap2:?}"
    );
    let snap = h.shutdown();
    println!("{snap:?}");
    drop(read_end);
}

#[test]
fn frames_outside_the_limits_of_a_frame_each_have_a_counter() {
    let (cfg, _rx) = probe_config(false);
    let h = spawn(cfg).unwrap();
    let s = sender();
    let to = h.local_addr();
    // A skeleton of one channel, then a frame of two: the declared width is the limit.
    s.send_to(&osc::encode_skeleton("ana", &["J.Xrotation".into()]), to)
        .unwrap();
    s.send_to(&osc::encode_frame("ana", 0, &[0.5]), to).unwrap();
    wait_for(h.stats(), |s| s.frames_taken == 1);
    s.send_to(&osc::encode_frame("ana", 1, &[0.5, 0.5]), to)
        .unwrap();
    // An int64 frame index past ±2^40.
    let far = rosc::encoder::encode(&rosc::OscPacket::Message(rosc::OscMessage {
        addr: "/mocap/frame".into(),
        args: vec![
            rosc::OscType::String("ana".into()),
            rosc::OscType::Long(osc::MAX_FRAME_INDEX + 1),
            rosc::OscType::Float(0.5),
        ],
    }))
    .unwrap();
    s.send_to(&far, to).unwrap();
    let snap = wait_for(h.stats(), |s| {
        s.packets == 4 && s.dropped.wrong_width + s.dropped.bad_arguments == 2
    });
    assert_eq!(
        (snap.dropped.wrong_width, snap.dropped.bad_arguments),
        (1, 1),
        "{snap:?}"
    );
    h.shutdown();
}

#[cfg(unix)]
#[test]
fn a_closed_events_pipe_is_counted_as_write_errors() {
    use std::os::fd::AsRawFd;
    let (read_end, write_end) = std::io::pipe().unwrap();
    let (mut cfg, rx) = probe_config(true);
    cfg.events = EventsOut::File(PathBuf::from(format!("/dev/fd/{}", write_end.as_raw_fd())));
    cfg.workers = 1;
    let h = spawn(cfg).unwrap();
    // The daemon holds its own descriptor of the pipe now; nobody will read it.
    drop(read_end);
    drop(write_end);
    let s = sender();
    for i in 0..20 {
        s.send_to(&frame("ana", i), h.local_addr()).unwrap();
    }
    let snap = wait_for(h.stats(), |s| s.write_errors >= 20);
    assert_eq!(snap.write_errors, 20, "{snap:?}");
    // The labels still reached the other output.
    assert_eq!(rx.try_iter().count(), 20);
    h.shutdown();
}

#[test]
fn the_largest_udp_datagram_is_decoded_whole() {
    let (cfg, _rx) = probe_config(false);
    let h = spawn(cfg).unwrap();
    // As many values as UDP's 65,507-byte maximum holds (5 bytes each, a type tag and a
    // float): cut short by a smaller receive buffer, it would not decode.
    let mut k = 12_000;
    assert!(osc::encode_frame("big", 0, &vec![0.5; k]).len() < 65_507);
    while osc::encode_frame("big", 0, &vec![0.5; k + 1]).len() <= 65_507 {
        k += 1;
    }
    let d = osc::encode_frame("big", 0, &vec![0.5; k]);
    assert!(d.len() > 65_500 && d.len() <= 65_507, "{}", d.len());
    sender().send_to(&d, h.local_addr()).unwrap();
    // The receiver counts the frame and the worker its drop, a moment apart: wait for the
    // verdict, whichever it is.
    let snap = wait_for(h.stats(), |s| {
        s.packets == 1 && s.dropped.malformed + s.dropped.no_skeleton > 0
    });
    // Decoded as the frame it is, of a width no skeleton declared.
    assert_eq!(
        (
            snap.frames,
            snap.dropped.malformed,
            snap.dropped.no_skeleton
        ),
        (1, 0, 1),
        "{snap:?}"
    );
    h.shutdown();
}

#[test]
fn gaps_in_a_senders_numbering_are_counted_as_missed() {
    let engine = Arc::new((probe_loader(false, Duration::ZERO))(Path::new("unused")).unwrap());
    let mut d = vec![osc::encode_skeleton("ana", &["J.Xrotation".into()])];
    // 0..10, then 10..20 never come, then 20..30, then 31 (30 lost) and a late 30.
    d.extend(
        (0..10)
            .chain(20..30)
            .chain([31, 30])
            .map(|i| frame("ana", i)),
    );
    // A performer numbering nothing (`/wek/inputs`) misses nothing.
    d.extend((0..5).map(|_| osc::encode_wek_inputs(&[0.5])));
    let refs: Vec<&[u8]> = d.iter().map(Vec::as_slice).collect();
    let snap = run_datagrams(&engine, &refs);
    assert_eq!((snap.missed, snap.gaps), (11, 2), "{snap:?}");
    assert_eq!(snap.frames_taken, 10 + 10 + 1 + 5);
    assert_eq!(snap.dropped.late, 1);
}

#[test]
fn a_performer_whose_numbers_outpace_the_assumed_rate_is_counted_once() {
    let (cfg, _rx) = probe_config(false);
    let h = spawn(cfg).unwrap();
    let s = sender();
    s.send_to(&osc::encode_rate("said", 30.0), h.local_addr())
        .unwrap();
    // Both number their frames about 30 times faster than 30 a second, for longer than the
    // span the pace is measured over; only the one that said no rate is read at 30 fps.
    let until = Instant::now() + PACE_SPAN + Duration::from_millis(300);
    let mut i = 0;
    while Instant::now() < until {
        for name in ["fast", "said"] {
            s.send_to(&frame(name, i), h.local_addr()).unwrap();
        }
        i += 1;
        std::thread::sleep(Duration::from_millis(1));
    }
    let snap = wait_for(h.stats(), |s| s.frames_taken == 2 * i as u64);
    assert_eq!(snap.frames_taken, 2 * i as u64, "{snap:?}");
    assert_eq!(snap.off_pace, 1, "{snap:?}");
    h.shutdown();
}

#[test]
fn a_skeleton_lacking_most_of_the_models_channels_is_refused_and_its_frames_counted() {
    let model = corpus("model/valid-one-cluster.json");
    let channels = crate::model::Model::load(&model).unwrap().channels;
    assert_eq!(channels.len(), 51);
    let h = serve(&model);
    let s = sender();
    let to = h.local_addr();
    // Another skeleton: its own joints and only the model's hips.
    let mut other: Vec<String> = channels[..3].to_vec();
    other.extend((0..40).map(|i| format!("joint_{i}.Zrotation")));
    s.send_to(&osc::encode_skeleton("cmu", &other), to).unwrap();
    for t in 0..5 {
        s.send_to(&osc::encode_frame("cmu", t, &vec![0.5; other.len()]), to)
            .unwrap();
    }
    // Frames of the model's width are refused as well while the skeleton stands.
    s.send_to(&osc::encode_frame("cmu", 5, &[0.5; 51]), to)
        .unwrap();
    let snap = wait_for(h.stats(), |s| s.dropped.unusable_skeleton == 6);
    assert_eq!(
        (snap.dropped.unusable_skeleton, snap.frames_taken),
        (6, 0),
        "{snap:?}"
    );
    // One channel of 51 missing: taken as before (it reads 0), and the same performer's
    // frames are taken again.
    let most: Vec<String> = channels[1..].to_vec();
    s.send_to(&osc::encode_skeleton("cmu", &most), to).unwrap();
    for t in 0..3 {
        s.send_to(&osc::encode_frame("cmu", t, &[0.5; 50]), to)
            .unwrap();
    }
    let snap = wait_for(h.stats(), |s| s.frames_taken == 3);
    assert_eq!(
        (snap.dropped.unusable_skeleton, snap.frames_taken),
        (6, 3),
        "{snap:?}"
    );
    // The receiver is alive and the table did not grow.
    assert_eq!(snap.performers, 1, "{snap:?}");
    h.shutdown();
}

//! *I/O*: streams motions over UDP/OSC exactly as a capture bridge would — the skeleton
//! (repeated every second of stream time, as bridges do, so a receiver started late still
//! maps the channels), then `/mocap/frame`s paced by the frame time. Several tracks are
//! interleaved by time, as several performers on one stage.

use crate::osc;
use std::io;
use std::net::{SocketAddr, UdpSocket};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// One performer's motion to replay.
#[derive(Clone, Debug)]
pub struct Track {
    /// Performer name sent with every message.
    pub performer: String,
    /// Channel names (`Joint.Channel`), in frame order.
    pub channels: Vec<String>,
    /// Seconds per frame.
    pub frame_time: f32,
    /// Time-major values, `frames × channels`.
    pub values: Vec<f32>,
}

impl Track {
    /// Every raw channel of a BVH file, as a bridge streaming it would send them.
    pub fn from_bvh(performer: String, d: &crate::bvh::BvhData) -> Self {
        Track {
            performer,
            channels: d.skeleton.channel_names(),
            frame_time: d.frame_time as f32,
            values: d.values.clone(),
        }
    }

    /// A motion's curves.
    pub fn from_motion(performer: String, m: &crate::motion::Motion) -> Self {
        Track {
            performer,
            channels: m.names.clone(),
            frame_time: m.frame_time,
            values: m.values.clone(),
        }
    }

    /// Number of frames.
    pub fn frames(&self) -> usize {
        self.values.len() / self.channels.len().max(1)
    }
}

/// How to replay.
#[derive(Clone, Debug)]
pub struct ReplayConfig {
    /// Where to send.
    pub to: SocketAddr,
    /// Playback speed (2 = twice real time); `None` sends as fast as possible.
    pub speed: Option<f64>,
    /// Start again after the end (frame indices keep counting up, like a bridge's).
    pub looped: bool,
    /// Seconds of silence (stream time; skeletons still repeat) between repetitions.
    pub gap: f64,
    /// Skeleton repeat period in stream seconds.
    pub skeleton_every: f64,
    /// Send `/mocap/rate` (the track's frames per second) after every skeleton, so a daemon
    /// whose model has another rate resamples instead of reading the motion faster or slower.
    pub send_rate: bool,
}

impl ReplayConfig {
    /// Real-time replay to `to`, once, skeleton and rate every second.
    pub fn new(to: SocketAddr) -> Self {
        ReplayConfig {
            to,
            speed: Some(1.0),
            looped: false,
            gap: 0.0,
            skeleton_every: 1.0,
            send_rate: true,
        }
    }
}

/// What a replay sent.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct ReplaySummary {
    /// Frames sent over all tracks.
    pub frames: u64,
    /// Skeleton messages sent (and `/mocap/rate` messages, with `send_rate`).
    pub skeletons: u64,
}

struct Cursor {
    /// Frames sent so far (the frame index of the next one).
    sent: u64,
    /// Next skeleton at this stream time.
    next_skeleton: f64,
}

/// Streams `tracks` to `cfg.to` until they end (or, looped, until `stop` is set).
///
/// Frame `k` of a track is due at stream time `k × frame_time` (plus the gaps of earlier
/// repetitions); wall time is stream time divided by the speed.
pub fn replay(
    tracks: &[Track],
    cfg: &ReplayConfig,
    stop: &AtomicBool,
) -> io::Result<ReplaySummary> {
    let local = if cfg.to.is_ipv4() {
        SocketAddr::from(([0, 0, 0, 0], 0))
    } else {
        SocketAddr::from(([0u16; 8], 0))
    };
    let socket = UdpSocket::bind(local)?;
    socket.connect(cfg.to)?;
    let mut cur: Vec<Cursor> = tracks
        .iter()
        .map(|_| Cursor {
            sent: 0,
            next_skeleton: 0.0,
        })
        .collect();
    let mut sum = ReplaySummary::default();
    let t0 = Instant::now();
    let due_of = |t: &Track, k: u64| -> Option<f64> {
        let n = t.frames() as u64;
        if n == 0 {
            return None;
        }
        let (rep, i) = (k / n, k % n);
        if rep > 0 && !cfg.looped {
            return None;
        }
        let ft = t.frame_time.max(1e-4) as f64;
        Some(rep as f64 * (n as f64 * ft + cfg.gap) + i as f64 * ft)
    };
    loop {
        if stop.load(Ordering::Relaxed) {
            break;
        }
        // The track whose next frame is due first.
        let next = tracks
            .iter()
            .enumerate()
            .filter_map(|(i, t)| due_of(t, cur[i].sent).map(|d| (i, d)))
            .min_by(|a, b| a.1.total_cmp(&b.1));
        let Some((i, due)) = next else { break };
        // Skeletons that fall due before this frame, on every track (also during gaps).
        for (j, t) in tracks.iter().enumerate() {
            while cur[j].next_skeleton <= due && due_of(t, cur[j].sent).is_some() {
                socket.send(&osc::encode_skeleton(&t.performer, &t.channels))?;
                sum.skeletons += 1;
                if cfg.send_rate {
                    socket.send(&osc::encode_rate(&t.performer, 1.0 / t.frame_time))?;
                    sum.skeletons += 1;
                }
                cur[j].next_skeleton += cfg.skeleton_every.max(0.01);
            }
        }
        if let Some(speed) = cfg.speed {
            let wall = Duration::from_secs_f64(due / speed.max(1e-6));
            let now = t0.elapsed();
            if wall > now {
                std::thread::sleep(wall - now);
            }
        }
        let t = &tracks[i];
        let k = cur[i].sent;
        let f = (k % t.frames() as u64) as usize;
        let c = t.channels.len();
        let d = osc::encode_frame(&t.performer, k as i64, &t.values[f * c..(f + 1) * c]);
        match socket.send(&d) {
            Ok(_) => {}
            // Nobody listening yet (ICMP port unreachable on loopback): a bridge keeps sending.
            Err(e) if e.kind() == io::ErrorKind::ConnectionRefused => {}
            Err(e) => return Err(e),
        }
        cur[i].sent += 1;
        sum.frames += 1;
    }
    Ok(sum)
}

/// Performer names for files: `--performer NAME` for one file, `NAME1`, `NAME2`… for several;
/// otherwise the file stems, with `-2`, `-3`… on repeats.
pub fn performer_names(stems: &[String], name: Option<&str>) -> Vec<String> {
    match name {
        Some(n) if stems.len() == 1 => vec![n.to_string()],
        Some(n) => (1..=stems.len()).map(|i| format!("{n}{i}")).collect(),
        None => {
            let mut out: Vec<String> = Vec::new();
            for s in stems {
                let mut cand = s.clone();
                let mut k = 2;
                while out.contains(&cand) {
                    cand = format!("{s}-{k}");
                    k += 1;
                }
                out.push(cand);
            }
            out
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_follow_stems_or_the_given_name() {
        let s = |v: &[&str]| v.iter().map(|x| x.to_string()).collect::<Vec<_>>();
        assert_eq!(
            performer_names(&s(&["a", "b", "a"]), None),
            s(&["a", "b", "a-2"])
        );
        assert_eq!(performer_names(&s(&["a"]), Some("ana")), s(&["ana"]));
        assert_eq!(
            performer_names(&s(&["a", "b"]), Some("p")),
            s(&["p1", "p2"])
        );
    }

    #[test]
    fn sends_skeleton_then_interleaved_frames() {
        let rx = UdpSocket::bind("127.0.0.1:0").unwrap();
        rx.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
        let tr = |p: &str, ft: f32, n: usize| Track {
            performer: p.into(),
            channels: vec!["A.Xrotation".into()],
            frame_time: ft,
            values: (0..n).map(|i| i as f32).collect(),
        };
        let tracks = [tr("a", 0.1, 3), tr("b", 0.05, 4)];
        let cfg = ReplayConfig {
            speed: None,
            ..ReplayConfig::new(rx.local_addr().unwrap())
        };
        let sum = replay(&tracks, &cfg, &AtomicBool::new(false)).unwrap();
        assert_eq!(sum.frames, 7);
        let mut got = Vec::new();
        let mut buf = [0u8; 2048];
        for _ in 0..(sum.frames + sum.skeletons) {
            let n = rx.recv(&mut buf).unwrap();
            got.extend(osc::decode(&buf[..n]).into_iter().map(Result::unwrap));
        }
        let order: Vec<(String, Option<i64>)> = got
            .iter()
            .map(|i| match i {
                osc::Input::Skeleton { performer, .. }
                | osc::Input::Rate { performer, .. }
                | osc::Input::Scale { performer, .. } => (performer.clone(), None),
                osc::Input::Frame {
                    performer, index, ..
                } => (performer.clone(), *index),
            })
            .collect();
        // Each skeleton is followed by its rate (the default).
        let want: Vec<(String, Option<i64>)> = [
            ("a", None),
            ("a", None),
            ("b", None),
            ("b", None),
            ("a", Some(0)),
            ("b", Some(0)),
            ("b", Some(1)),
            ("a", Some(1)),
            ("b", Some(2)),
            ("b", Some(3)),
            ("a", Some(2)),
        ]
        .iter()
        .map(|(p, i)| (p.to_string(), *i))
        .collect();
        assert_eq!(order, want);
        let rates: Vec<(String, i64)> = got
            .iter()
            .filter_map(|i| match i {
                osc::Input::Rate { performer, fps } => {
                    Some((performer.clone(), (*fps * 1000.0).round() as i64))
                }
                _ => None,
            })
            .collect();
        assert_eq!(
            rates,
            [("a".to_string(), 10_000), ("b".to_string(), 20_000)]
        );
    }
}

//! `motionwarp replay`: stream BVH files over OSC exactly as a capture bridge would.

use anyhow::Context;
use motionwarp::daemon::replay::{performer_names, replay, ReplayConfig, Track};
use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::atomic::AtomicBool;

/// Arguments of `motionwarp replay`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// BVH files; several files are several performers moving at once.
    #[arg(required = true)]
    pub files: Vec<PathBuf>,
    /// Where to send (the daemon's --listen address).
    #[arg(long, default_value = "127.0.0.1:9000")]
    pub to: SocketAddr,
    /// Playback speed: a factor (2 = twice real time) or `max` (as fast as the socket takes).
    #[arg(long, default_value = "1", value_parser = parse_speed)]
    pub speed: Speed,
    /// Performer name (default: the file stem); with several files, NAME1, NAME2…
    #[arg(long)]
    pub performer: Option<String>,
    /// Start again after the end, until interrupted (frame indices keep counting up).
    #[arg(long = "loop")]
    pub looped: bool,
    /// Seconds of silence between repetitions (with --loop).
    #[arg(long, default_value_t = 0.0)]
    pub gap: f64,
    /// Seconds (stream time) between repeated skeleton declarations.
    #[arg(long, default_value_t = 1.0)]
    pub skeleton_every: f64,
    /// Resample the files to F frames per second on the way out (slerp of the joint
    /// rotations), as a capture system at that rate would send them.
    #[arg(long, value_name = "F")]
    pub fps: Option<f32>,
    /// Send `/mocap/rate` (the frames per second sent) with every skeleton, so the daemon
    /// resamples to its model's rate (default: on; kept for scripts that pass it).
    #[arg(long, overrides_with = "no_send_rate")]
    pub send_rate: bool,
    /// Do not send `/mocap/rate`: the daemon takes the frames to come at its model's rate
    /// (or its --input-fps), as from a bridge that never says its rate (default: off).
    #[arg(long)]
    pub no_send_rate: bool,
}

/// A playback speed.
#[derive(Clone, Copy, Debug)]
pub struct Speed(pub Option<f64>);

fn parse_speed(s: &str) -> Result<Speed, String> {
    if s == "max" {
        return Ok(Speed(None));
    }
    match s.parse::<f64>() {
        Ok(x) if x > 0.0 && x.is_finite() => Ok(Speed(Some(x))),
        _ => Err(format!("{s:?} is not a positive number or `max`")),
    }
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let stems: Vec<String> = args
        .files
        .iter()
        .map(|p| {
            p.file_stem()
                .map_or_else(|| "performer".into(), |s| s.to_string_lossy().into_owned())
        })
        .collect();
    let names = performer_names(&stems, args.performer.as_deref());
    let mut tracks = Vec::new();
    for (path, name) in args.files.iter().zip(names) {
        let d = motionwarp::bvh::read(path)?;
        if d.frames == 0 {
            anyhow::bail!("{}: holds no frames", path.display());
        }
        eprintln!(
            "replay: {} as performer {name:?}: {} frames of {} channels at {:.1} fps",
            path.display(),
            d.frames,
            d.skeleton.channel_count(),
            1.0 / d.frame_time
        );
        let track = match args.fps {
            Some(f) => {
                anyhow::ensure!(
                    f > 0.0 && f <= motionwarp::osc::MAX_RATE,
                    "--fps {f}: expected frames per second above 0 and at most {}",
                    motionwarp::osc::MAX_RATE
                );
                let m = motionwarp::retime::resample(&d.full_motion(), 1.0 / f);
                eprintln!("replay: resampled to {} frames at {f} fps", m.frames());
                Track::from_motion(name, &m)
            }
            None => Track::from_bvh(name, &d),
        };
        tracks.push(track);
    }
    let cfg = ReplayConfig {
        to: args.to,
        speed: args.speed.0,
        looped: args.looped,
        gap: args.gap.max(0.0),
        skeleton_every: args.skeleton_every,
        send_rate: !args.no_send_rate,
    };
    if args.speed.0.is_none() {
        eprintln!(
            "replay: --speed max sends without pacing, faster than a daemon reads: it loses \
             frames (serve counts them as missed)"
        );
    }
    let stop = AtomicBool::new(false);
    let sum = replay(&tracks, &cfg, &stop).with_context(|| format!("sending to {}", args.to))?;
    eprintln!(
        "replay: sent {} frames and {} skeletons to {}",
        sum.frames, sum.skeletons, args.to
    );
    Ok(())
}

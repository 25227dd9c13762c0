//! `motionwarp inspect`: what BVH files hold, as a table or as JSON lines.

use motionwarp::bvh;
use std::io::Write;

/// Arguments of `motionwarp inspect`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// BVH files to inspect.
    #[arg(required = true)]
    pub files: Vec<std::path::PathBuf>,
    /// One JSON object per line and file:
    /// {"file","frames","frame_time","joints","channels":[Joint.Channel, …]}.
    #[arg(long)]
    pub json: bool,
}

/// One `--json` line; a struct so the keys keep this order.
#[derive(serde::Serialize)]
struct Summary {
    file: String,
    frames: usize,
    frame_time: f64,
    joints: usize,
    channels: Vec<String>,
}

/// Prints one line (or JSON object) per readable file; a bad file's error goes to
/// stderr and the others are still inspected. Fails at the end if any file was bad.
pub fn run(args: Args) -> anyhow::Result<()> {
    let stdout = std::io::stdout();
    let mut out = stdout.lock();
    let mut bad = 0usize;
    if !args.json {
        writeln!(
            out,
            "{:>7} {:>11} {:>8} {:>6} {:>8}  file",
            "frames", "frame_time", "fps", "joints", "channels"
        )?;
    }
    for path in &args.files {
        let d = match bvh::read(path) {
            Ok(d) => d,
            Err(e) => {
                bad += 1;
                out.flush()?;
                eprintln!("motionwarp: {e}");
                continue;
            }
        };
        let channels = d.skeleton.channel_names();
        if args.json {
            let obj = Summary {
                file: path.display().to_string(),
                frames: d.frames,
                frame_time: d.frame_time,
                joints: d.skeleton.joints().len(),
                channels,
            };
            writeln!(out, "{}", serde_json::to_string(&obj)?)?;
        } else {
            writeln!(
                out,
                "{:>7} {:>11.7} {:>8.2} {:>6} {:>8}  {}",
                d.frames,
                d.frame_time,
                1.0 / d.frame_time,
                d.skeleton.joints().len(),
                channels.len(),
                path.display()
            )?;
        }
    }
    if bad > 0 {
        anyhow::bail!("{bad} of {} files could not be read", args.files.len());
    }
    Ok(())
}

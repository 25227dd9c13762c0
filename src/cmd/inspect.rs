//! `motionwarp inspect`: what BVH files hold, as a table or as JSON lines.

use motionwarp::bvh;
use std::io::Write;

/// Arguments of `motionwarp inspect`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// BVH files to inspect; a folder means every `*.bvh` under it (recursively).
    #[arg(required = true)]
    pub files: Vec<std::path::PathBuf>,
    /// Also print each file's joint tree: parent, offset, channels (Euler order).
    #[arg(long, conflicts_with = "json")]
    pub tree: bool,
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
    match inspect(args) {
        // `inspect … | head` closes the pipe early: that is not an error.
        Err(e)
            if e.downcast_ref::<std::io::Error>()
                .is_some_and(|e| e.kind() == std::io::ErrorKind::BrokenPipe) =>
        {
            Ok(())
        }
        r => r,
    }
}

fn inspect(args: Args) -> anyhow::Result<()> {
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
    let mut files = Vec::new();
    for arg in &args.files {
        if arg.is_dir() {
            match bvh::find_files(std::slice::from_ref(arg)) {
                Ok(found) => files.extend(found),
                Err(e) => {
                    bad += 1;
                    eprintln!("motionwarp: {e}");
                }
            }
        } else {
            files.push(arg.clone());
        }
    }
    for path in &files {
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
            if args.tree {
                print_tree(&mut out, &d.skeleton)?;
            }
        }
    }
    if bad > 0 {
        anyhow::bail!("{bad} of {} files could not be read", files.len());
    }
    Ok(())
}

/// The joint tree, indented by depth: name, offset, channels, end site.
fn print_tree(out: &mut impl Write, sk: &bvh::Skeleton) -> std::io::Result<()> {
    let mut depth = vec![0usize; sk.joints().len()];
    for (i, j) in sk.joints().iter().enumerate() {
        depth[i] = j.parent.map_or(0, |p| depth[p] + 1);
        let names: Vec<&str> = j.channels.iter().map(|c| c.name()).collect();
        let [x, y, z] = j.offset;
        write!(
            out,
            "        {}{}  offset ({x}, {y}, {z})  {}",
            "  ".repeat(depth[i]),
            j.name,
            names.join(" ")
        )?;
        if let Some([x, y, z]) = j.end_site {
            write!(out, "  end site ({x}, {y}, {z})")?;
        }
        writeln!(out)?;
    }
    Ok(())
}

//! Writes BVH files at another frame rate (every raw channel, slerp of the joint rotations,
//! positions linear: [`motionwarp::retime::resample`]), to try `classify`, `eval` and `replay`
//! on clips that are not at the model's rate.
//!
//! ```text
//! cargo run --release --example resample_bvh -- FPS OUT_DIR [--skip N] FILE...
//! ```
//!
//! Each `FILE` goes to `OUT_DIR` under its own name at `FPS` frames a second. `--skip N` drops
//! the first N output frames, so the new samples fall between the old ones (a 30 fps clip at
//! 120 fps with `--skip 1` starts 1/120 s in, and bringing it back to 30 fps interpolates every
//! frame instead of finding the original samples again).

use std::path::{Path, PathBuf};

fn main() -> anyhow::Result<()> {
    let mut args = std::env::args().skip(1);
    let usage = "usage: resample_bvh FPS OUT_DIR [--skip N] FILE...";
    let fps: f32 = args.next().ok_or_else(|| anyhow::anyhow!(usage))?.parse()?;
    anyhow::ensure!(fps > 0.0 && fps.is_finite(), "FPS must be positive");
    let out = PathBuf::from(args.next().ok_or_else(|| anyhow::anyhow!(usage))?);
    let mut skip = 0usize;
    let mut files = Vec::new();
    while let Some(a) = args.next() {
        if a == "--skip" {
            skip = args.next().ok_or_else(|| anyhow::anyhow!(usage))?.parse()?;
        } else {
            files.push(PathBuf::from(a));
        }
    }
    std::fs::create_dir_all(&out)?;
    for f in &files {
        let d = motionwarp::bvh::read(f)?;
        let m = motionwarp::retime::resample(&d.full_motion(), 1.0 / fps);
        anyhow::ensure!(
            m.frames() > skip,
            "{}: too short to skip {skip}",
            f.display()
        );
        let m = m.slice(skip, m.frames());
        let name = f.file_name().unwrap_or(f.as_os_str());
        motionwarp::bvh::write_file(&Path::new(&out).join(name), &d.skeleton, &m)?;
    }
    eprintln!("{} files at {fps} fps in {}", files.len(), out.display());
    Ok(())
}

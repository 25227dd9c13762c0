//! `motionwarp synth`: labelled synthetic BVH gestures and demo streams.

use anyhow::Context;
use motionwarp::synth::{self, StreamConfig, SynthConfig, CLASSES};
use std::path::PathBuf;

/// Arguments of `motionwarp synth`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Directory for the clips (`{label}_{NNN}.bvh`) and `labels.csv`
    /// (`file,label,performer`).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Takes per class.
    #[arg(long, default_value_t = 10)]
    pub per_class: usize,
    /// Random seed; the same seed writes the same files.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Frames per second.
    #[arg(long, default_value_t = 30.0)]
    pub fps: f32,
    /// Classes to generate, comma-separated (default: all of
    /// wave, raise-hand, punch, kick, squat, bow, clap).
    #[arg(long, value_delimiter = ',')]
    pub classes: Vec<String>,
    /// Also write one long take of gestures separated by rest to this BVH file, with
    /// its truth (`label,start_frame,end_frame`, end exclusive) in `FILE.truth.csv`
    /// (the extension replaced).
    #[arg(long)]
    pub stream: Option<PathBuf>,
    /// Gestures in the stream.
    #[arg(long, default_value_t = 20)]
    pub gestures: usize,
    /// Synthetic performers (the `performer` column of labels.csv, a group to hold out).
    #[arg(long, default_value_t = 3)]
    pub performers: usize,
    /// Standard deviation of the per-sample noise, degrees.
    #[arg(long, default_value_t = 0.4)]
    pub noise: f32,
    /// Strength of the random time warping, 0 (none) to 1 (the most).
    #[arg(long, default_value_t = 1.0)]
    pub warp: f32,
}

/// Writes the data set and/or the stream.
pub fn run(args: Args) -> anyhow::Result<()> {
    if args.out.is_none() && args.stream.is_none() {
        anyhow::bail!("nothing to do: give --out DIR and/or --stream FILE");
    }
    if !(args.fps.is_finite() && args.fps > 0.0) {
        anyhow::bail!("--fps must be a positive number, not {}", args.fps);
    }
    if !(args.noise.is_finite() && args.noise >= 0.0) {
        anyhow::bail!("--noise must be a number ≥ 0, not {}", args.noise);
    }
    if !(0.0..=1.0).contains(&args.warp) {
        anyhow::bail!("--warp must be between 0 and 1, not {}", args.warp);
    }
    for c in &args.classes {
        if !CLASSES.contains(&c.as_str()) {
            anyhow::bail!("unknown class {c:?}; known classes: {}", CLASSES.join(", "));
        }
    }
    if let Some(dir) = &args.out {
        let cfg = SynthConfig {
            per_class: args.per_class,
            seed: args.seed,
            fps: args.fps,
            classes: args.classes.clone(),
            noise_deg: args.noise,
            warp: args.warp,
            performers: args.performers,
        };
        let paths = synth::write_dataset(dir, &cfg)
            .with_context(|| format!("writing the data set to {}", dir.display()))?;
        println!(
            "wrote {} clips ({} per class) and {}",
            paths.len(),
            args.per_class,
            dir.join("labels.csv").display()
        );
    }
    if let Some(file) = &args.stream {
        let cfg = StreamConfig {
            gestures: args.gestures,
            seed: args.seed,
            fps: args.fps,
            classes: args.classes.clone(),
            noise_deg: args.noise,
            warp: args.warp,
            ..StreamConfig::default()
        };
        let spans = synth::write_stream(file, &cfg)
            .with_context(|| format!("writing the stream to {}", file.display()))?;
        let frames = spans.last().map_or(0, |s| s.end_frame);
        println!(
            "wrote {} ({} gestures, last ends at frame {frames}) and {}",
            file.display(),
            spans.len(),
            synth::truth_path(file).display()
        );
    }
    Ok(())
}

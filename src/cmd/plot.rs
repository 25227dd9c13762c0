//! `motionwarp plot`: pictures as SVG. `plot align` draws how one motion warps onto
//! another; the clustering dendrogram is drawn by `train --dendrogram` (the model file
//! keeps the merge distances, not which groups merged).

use super::args::WarpArgs;
use anyhow::Context;
use motionwarp::bvh::{self, RootPosition, Selection};
use motionwarp::motion::Motion;
use motionwarp::warp::{Sequence, Warper};
use std::path::{Path, PathBuf};

/// Arguments of `motionwarp plot`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// What to draw.
    #[command(subcommand)]
    pub what: What,
}

/// The pictures `plot` draws.
#[derive(clap::Subcommand, Debug)]
pub enum What {
    /// The alignment of two motions along one curve (the paper's Fig. 2): both curves
    /// with the frames the warping path matches joined, the path in the band, and B
    /// warped onto A's frames.
    Align(AlignArgs),
}

/// Arguments of `motionwarp plot align`.
#[derive(clap::Args, Debug)]
pub struct AlignArgs {
    /// Motion A (BVH): the one B is warped onto.
    pub a: PathBuf,
    /// Motion B (BVH).
    pub b: PathBuf,
    /// The curve to warp and draw, `Joint.Channel` (e.g. `RightForeArm.Zrotation`, or
    /// `Hips.Yposition`), in the file's units (degrees, or its length unit).
    #[arg(long)]
    pub curve: String,
    /// Measure and band (one curve: every mode warps it alike).
    #[command(flatten)]
    pub warp: WarpArgs,
    /// Where to write the SVG.
    #[arg(long)]
    pub out: PathBuf,
}

/// Runs `motionwarp plot`.
pub fn run(args: Args) -> anyhow::Result<()> {
    match args.what {
        What::Align(a) => align(a),
    }
}

/// The values of channel `curve` in the BVH file `path`, one per frame.
fn load_curve(path: &Path, curve: &str) -> anyhow::Result<Vec<f32>> {
    // Position channels are loaded only when asked for.
    let sel = if curve.ends_with("position") {
        Selection {
            root_position: RootPosition::Joint(Motion::joint_of(curve).to_string()),
            joints: None,
        }
    } else {
        Selection::rotations()
    };
    let m = bvh::load(path, &sel)?;
    let k = m.index_of(curve).with_context(|| {
        let some: Vec<&str> = m.names.iter().take(6).map(String::as_str).collect();
        format!(
            "{}: has no channel `{curve}` (it has {} channels: {}, …)",
            path.display(),
            m.names.len(),
            some.join(", ")
        )
    })?;
    Ok(m.curve(k))
}

/// `motionwarp plot align`.
fn align(args: AlignArgs) -> anyhow::Result<()> {
    let a = load_curve(&args.a, &args.curve)?;
    let b = load_curve(&args.b, &args.curve)?;
    let cfg = args.warp.config();
    let mut w = Warper::for_names(cfg, std::slice::from_ref(&args.curve));
    let out = w.warp(&Sequence::from_values(&a, 1), &Sequence::from_values(&b, 1));
    let name = |p: &Path| {
        p.file_stem()
            .map_or_else(|| p.display().to_string(), |s| s.to_string_lossy().into())
    };
    let (a_name, b_name) = (name(&args.a), name(&args.b));
    let measure = cfg.measure.to_string();
    crate::plot::align::draw(
        &crate::plot::align::Alignment {
            curve: &args.curve,
            a_name: &a_name,
            b_name: &b_name,
            a: &a,
            b: &b,
            path: &out.paths[0],
            warped: &out.warped,
            radius: cfg.band,
            cost: out.cost,
            measure: &measure,
        },
        &args.out,
    )?;
    println!(
        "wrote {} ({}: {} frames onto {}, path of {} steps, cost {:.4})",
        args.out.display(),
        args.curve,
        b.len(),
        a.len(),
        out.paths[0].len(),
        out.cost
    );
    Ok(())
}

//! Command-line options shared by `train` and `eval --knn`, declared once so that a flag
//! means the same, with the same default, in every subcommand that takes it.

use motionwarp::bvh::{Selection, SelectionArgs};
use motionwarp::features::{FeatureConfig, Heading, Rotation};
use motionwarp::measure::MeasureKind;
use motionwarp::warp::{Mode, WarpConfig};

/// The label column `train` and `eval` read from a labels CSV unless told otherwise
/// (`synth` writes it).
pub const LABEL_COLUMN: &str = "label";

/// How two motions are warped: measure, band and mode (`WarpConfig`).
#[derive(clap::Args, Debug, Clone)]
pub struct WarpArgs {
    /// Element measure.
    #[arg(long, value_enum, default_value_t = WarpConfig::default().measure)]
    pub measure: MeasureKind,
    /// Sakoe-Chiba band radius in frames.
    #[arg(long, default_value_t = WarpConfig::default().band)]
    pub band: usize,
    /// How curves share warping paths.
    #[arg(long, value_enum, default_value_t = WarpConfig::default().mode)]
    pub mode: Mode,
}

impl WarpArgs {
    /// The warp these options describe.
    pub fn config(&self) -> WarpConfig {
        WarpConfig {
            measure: self.measure,
            band: self.band,
            mode: self.mode,
        }
    }
}

/// Which channels are loaded and how they become feature curves (`FeatureConfig`).
#[derive(clap::Args, Debug, Clone)]
pub struct FeatureArgs {
    /// Rotation representation of the features.
    #[arg(long, value_enum, default_value_t = FeatureConfig::default().rotation)]
    pub rotation: Rotation,
    /// Treatment of the facing direction.
    #[arg(long, value_enum, default_value_t = FeatureConfig::default().heading)]
    pub heading: Heading,
    /// Subtract each feature curve's mean over the clip or window (compare how motions
    /// move, not the posture they move from).
    #[arg(long)]
    pub center: bool,
    /// `--root-position auto|JOINT` and `--joints A,B,…`.
    #[command(flatten)]
    pub selection: SelectionArgs,
}

impl FeatureArgs {
    /// The BVH channels to load.
    pub fn selection(&self) -> Selection {
        self.selection.selection()
    }

    /// Whether a root position is asked for.
    pub fn positions(&self) -> bool {
        !matches!(self.selection.root_position.as_deref(), None | Some("none"))
    }

    /// The feature map these options describe (other fields at their defaults).
    pub fn config(&self) -> FeatureConfig {
        let d = FeatureConfig::default();
        FeatureConfig {
            rotation: self.rotation,
            heading: self.heading,
            positions: self.positions(),
            center: self.center || d.center,
            ..d
        }
    }
}

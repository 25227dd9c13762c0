//! Element discrepancy measures: what one cell of the warping matrix costs.
//!
//! Every kernel in [`crate::warp`] is generic over [`Measure`], so each measure gets
//! its own monomorphised, inlined inner loop from one template instead of a hand-made
//! copy per measure (the dtaidistance lesson). [`MeasureKind`] is the run-time name
//! used in model files and on the command line; [`with_measure!`](crate::with_measure)
//! turns it back into a type.
//!
//! With `q`, `c` the values and `Dq`, `Dc` their derivative estimates (eq. 3):
//!
//! | kind | element cost | source |
//! |---|---|---|
//! | `dtw` | `|c − q|` | classic DTW |
//! | `ddtw` | `(Dc − Dq)²` | Keogh & Pazzani's DDTW (their squared difference of derivatives) |
//! | `vddtw` | `sqrt(|c − q|² · (Dc − Dq)²) = |c − q|·|Dc − Dq|` | the paper's printed eq. (4) |
//! | `vddtw-sum` | `sqrt((c − q)² + (Dc − Dq)²)` | the paper's text: value offset *and* derivative term |

use serde::{Deserialize, Serialize};

/// The run-time name of an element measure.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[cfg_attr(feature = "clap", derive(clap::ValueEnum))]
#[serde(rename_all = "kebab-case")]
pub enum MeasureKind {
    /// `|c − q|`.
    Dtw,
    /// `(Dc − Dq)²`.
    Ddtw,
    /// `|c − q| · |Dc − Dq|` (eq. 4 as printed).
    Vddtw,
    /// `sqrt((c − q)² + (Dc − Dq)²)`.
    VddtwSum,
}

impl MeasureKind {
    /// Every measure, in documentation order.
    pub const ALL: [MeasureKind; 4] = [
        MeasureKind::Dtw,
        MeasureKind::Ddtw,
        MeasureKind::Vddtw,
        MeasureKind::VddtwSum,
    ];

    /// The name used on the command line and in model files.
    pub fn name(self) -> &'static str {
        match self {
            MeasureKind::Dtw => "dtw",
            MeasureKind::Ddtw => "ddtw",
            MeasureKind::Vddtw => "vddtw",
            MeasureKind::VddtwSum => "vddtw-sum",
        }
    }
}

impl std::fmt::Display for MeasureKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// One element measure, evaluated on a value and its derivative from each series.
///
/// Implementations must be branch-free and cheap: they run in the innermost loop,
/// once per curve per band cell.
pub trait Measure: Copy + Send + Sync + 'static {
    /// The run-time name of this measure.
    const KIND: MeasureKind;
    /// Cost of matching element (`va`, `da`) of A with (`vb`, `db`) of B.
    fn elem(va: f32, da: f32, vb: f32, db: f32) -> f32;
}

/// Classic DTW: `|c − q|`.
#[derive(Clone, Copy, Debug, Default)]
pub struct Dtw;
/// Derivative DTW: `(Dc − Dq)²`.
#[derive(Clone, Copy, Debug, Default)]
pub struct Ddtw;
/// VDDTW as printed in eq. (4): `|c − q| · |Dc − Dq|`.
#[derive(Clone, Copy, Debug, Default)]
pub struct Vddtw;
/// VDDTW with the two components added: `sqrt((c − q)² + (Dc − Dq)²)`.
#[derive(Clone, Copy, Debug, Default)]
pub struct VddtwSum;

impl Measure for Dtw {
    const KIND: MeasureKind = MeasureKind::Dtw;
    #[inline(always)]
    fn elem(va: f32, _da: f32, vb: f32, _db: f32) -> f32 {
        (va - vb).abs()
    }
}

impl Measure for Ddtw {
    const KIND: MeasureKind = MeasureKind::Ddtw;
    #[inline(always)]
    fn elem(_va: f32, da: f32, _vb: f32, db: f32) -> f32 {
        let d = da - db;
        d * d
    }
}

impl Measure for Vddtw {
    const KIND: MeasureKind = MeasureKind::Vddtw;
    #[inline(always)]
    fn elem(va: f32, da: f32, vb: f32, db: f32) -> f32 {
        // sqrt(x² · y²) = |x|·|y| = |x·y|: no square root needed.
        ((va - vb) * (da - db)).abs()
    }
}

impl Measure for VddtwSum {
    const KIND: MeasureKind = MeasureKind::VddtwSum;
    #[inline(always)]
    fn elem(va: f32, da: f32, vb: f32, db: f32) -> f32 {
        let x = va - vb;
        let y = da - db;
        (x * x + y * y).sqrt()
    }
}

/// Runs `$body` with the type alias `$m` bound to the measure named by `$kind`.
///
/// ```
/// use motionwarp_engine::measure::{Measure, MeasureKind};
/// let kind = MeasureKind::Vddtw;
/// let c = motionwarp_engine::with_measure!(kind, M => M::elem(1.0, 0.5, 3.0, 1.5));
/// assert_eq!(c, 2.0);
/// ```
#[macro_export]
macro_rules! with_measure {
    ($kind:expr, $m:ident => $body:expr) => {
        match $kind {
            $crate::measure::MeasureKind::Dtw => {
                type $m = $crate::measure::Dtw;
                $body
            }
            $crate::measure::MeasureKind::Ddtw => {
                type $m = $crate::measure::Ddtw;
                $body
            }
            $crate::measure::MeasureKind::Vddtw => {
                type $m = $crate::measure::Vddtw;
                $body
            }
            $crate::measure::MeasureKind::VddtwSum => {
                type $m = $crate::measure::VddtwSum;
                $body
            }
        }
    };
}

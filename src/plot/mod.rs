//! SVG pictures for people who would rather look than read: the alignment of two motions
//! ([`align`]) the clustering dendrogram with its `D_max` cut ([`dendrogram`]) and generated takes over
//! their cluster's mean ± 2σ ([`generated`]).
//!
//! Drawing lives here, behind the command line, so the engine stays free of it: the
//! functions take what the library computed (a [`motionwarp::warp::Warp`], a
//! [`motionwarp::train::GroupTree`]) and only draw.

pub mod align;
pub mod dendrogram;
pub mod generated;

use plotters::coord::types::RangedCoordf32;
use plotters::prelude::*;
use std::path::Path;

/// A drawing error as an `anyhow` error naming the file.
fn failed<E: std::fmt::Display>(path: &Path) -> impl Fn(E) -> anyhow::Error + '_ {
    move |e| anyhow::anyhow!("{}: drawing the picture: {e}", path.display())
}

/// A chart with an `f32` axis across and up: every picture's.
type Plane<'a, DB> = ChartContext<'a, DB, Cartesian2d<RangedCoordf32, RangedCoordf32>>;

/// The smallest and largest of `values` (+∞ and −∞ when there are none).
fn extent(values: impl IntoIterator<Item = f32>) -> (f32, f32) {
    values
        .into_iter()
        .fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), v| {
            (lo.min(v), hi.max(v))
        })
}

/// Draws the curve through `points` in `colour`, two pixels wide, named `label` in the
/// legend (see [`legend`]).
fn curve<'a, DB: DrawingBackend + 'a>(
    chart: &mut Plane<'a, DB>,
    points: impl IntoIterator<Item = (f32, f32)>,
    colour: RGBColor,
    label: impl Into<String>,
    path: &Path,
) -> anyhow::Result<()> {
    chart
        .draw_series(LineSeries::new(points, colour.stroke_width(2)))
        .map_err(failed(path))?
        .label(label)
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], colour));
    Ok(())
}

/// Draws the legend of the named series at `at`, in the one style of every picture.
fn legend<'a, DB: DrawingBackend + 'a>(
    chart: &mut Plane<'a, DB>,
    at: SeriesLabelPosition,
    path: &Path,
) -> anyhow::Result<()> {
    chart
        .configure_series_labels()
        .position(at)
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(failed(path))
}

/// Colour of motion A in every picture.
const A_COLOUR: RGBColor = RGBColor(31, 119, 180);
/// Colour of motion B (and of B warped onto A).
const B_COLOUR: RGBColor = RGBColor(214, 39, 40);

/// Ten distinguishable colours, for clusters.
const PALETTE: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];

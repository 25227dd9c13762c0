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

use plotters::prelude::*;
use std::path::Path;

/// A drawing error as an `anyhow` error naming the file.
fn failed<E: std::fmt::Display>(path: &Path) -> impl Fn(E) -> anyhow::Error + '_ {
    move |e| anyhow::anyhow!("{}: drawing the picture: {e}", path.display())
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

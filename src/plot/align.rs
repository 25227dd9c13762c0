//! The alignment of two motions along one curve, as in Fig. 2 of the paper: both curves
//! with the frames the warping path matches joined by lines, the path itself inside the
//! Sakoe-Chiba band, and B warped onto A's time axis over A.

use super::{curve, extent, failed, legend, A_COLOUR, B_COLOUR};
use motionwarp::warp::Band;
use plotters::prelude::*;
use std::path::Path;

/// What [`draw`] shows: one curve of A and of B, and their warp.
pub struct Alignment<'a> {
    /// The curve's name (`Joint.Channel`).
    pub curve: &'a str,
    /// Where A and B came from (for the legend).
    pub a_name: &'a str,
    /// See `a_name`.
    pub b_name: &'a str,
    /// The curve's values in A, one per frame.
    pub a: &'a [f32],
    /// The curve's values in B, one per frame.
    pub b: &'a [f32],
    /// The warping path, (A frame, B frame) from (0, 0) to (n − 1, m − 1).
    pub path: &'a [(u32, u32)],
    /// B warped onto A's length (one value per frame of A).
    pub warped: &'a [f32],
    /// Band radius in frames.
    pub radius: usize,
    /// The warping cost.
    pub cost: f32,
    /// The measure's name, for the title.
    pub measure: &'a str,
}

/// Picture width and height in pixels.
const SIZE: (u32, u32) = (960, 780);

/// `values` against their frame numbers.
fn along(values: &[f32]) -> impl Iterator<Item = (f32, f32)> + '_ {
    values.iter().enumerate().map(|(t, &v)| (t as f32, v))
}

/// Draws `al` into the SVG file `path`.
pub fn draw(al: &Alignment, path: &Path) -> anyhow::Result<()> {
    let err = failed(path);
    let (n, m) = (al.a.len(), al.b.len());
    anyhow::ensure!(n > 0 && m > 0, "nothing to draw: a motion has no frames");
    let root = SVGBackend::new(path, SIZE).into_drawing_area();
    root.fill(&WHITE).map_err(&err)?;
    let root = root
        .titled(
            &format!(
                "{}: {} warped onto {} ({}, band {}, cost {:.3})",
                al.curve, al.b_name, al.a_name, al.measure, al.radius, al.cost
            ),
            ("sans-serif", 18),
        )
        .map_err(&err)?;
    let (top, bottom) = root.split_vertically(360);
    let (grid, over) = bottom.split_horizontally(400);

    // Both curves, B shifted down, and a line per matched pair of frames.
    let (lo, hi) = extent(al.a.iter().chain(al.b).copied());
    let span = (hi - lo).max(1e-3);
    let shift = 1.2 * span;
    let mut chart = ChartBuilder::on(&top)
        .caption("matched frames", ("sans-serif", 14))
        .margin(10)
        .x_label_area_size(28)
        .y_label_area_size(50)
        .build_cartesian_2d(
            0f32..n.max(m) as f32,
            (lo - shift - 0.05 * span)..(hi + 0.05 * span),
        )
        .map_err(&err)?;
    chart
        .configure_mesh()
        .x_desc("frame")
        .disable_y_mesh()
        .draw()
        .map_err(&err)?;
    chart
        .draw_series(al.path.iter().map(|&(i, j)| {
            PathElement::new(
                vec![
                    (i as f32, al.a[i as usize]),
                    (j as f32, al.b[j as usize] - shift),
                ],
                RGBColor(190, 190, 190),
            )
        }))
        .map_err(&err)?;
    let a_label = format!("A: {}", al.a_name);
    curve(&mut chart, along(al.a), A_COLOUR, a_label, path)?;
    let b_label = format!("B: {} (shifted down)", al.b_name);
    let b_shifted = along(al.b).map(|(t, v)| (t, v - shift));
    curve(&mut chart, b_shifted, B_COLOUR, b_label, path)?;
    legend(&mut chart, SeriesLabelPosition::MiddleRight, path)?;

    // The warping path inside the band: B's frames across, A's up.
    let mut band = Band::new();
    band.compute(n, m, al.radius);
    let mut chart = ChartBuilder::on(&grid)
        .caption("warping path in the band", ("sans-serif", 14))
        .margin(10)
        .x_label_area_size(28)
        .y_label_area_size(40)
        .build_cartesian_2d(-0.5f32..m as f32 - 0.5, -0.5f32..n as f32 - 0.5)
        .map_err(&err)?;
    chart
        .configure_mesh()
        .x_desc("frame of B")
        .y_desc("frame of A")
        .disable_mesh()
        .draw()
        .map_err(&err)?;
    // The band's outline: its low edge up the rows, its high edge back down.
    let mut outline: Vec<(f32, f32)> = (0..n)
        .map(|i| (band.lo[i] as f32 - 0.5, i as f32))
        .collect();
    outline.extend((0..n).rev().map(|i| (band.hi[i] as f32 + 0.5, i as f32)));
    chart
        .draw_series(std::iter::once(Polygon::new(
            outline,
            RGBColor(255, 236, 179).filled(),
        )))
        .map_err(&err)?;
    chart
        .draw_series(LineSeries::new(
            al.path.iter().map(|&(i, j)| (j as f32, i as f32)),
            BLACK.stroke_width(2),
        ))
        .map_err(&err)?;

    // A and B warped onto A's frames.
    let (wlo, whi) = extent(al.a.iter().chain(al.warped).copied());
    let wpad = 0.05 * (whi - wlo).max(1e-3);
    let mut chart = ChartBuilder::on(&over)
        .caption("B warped onto A's frames", ("sans-serif", 14))
        .margin(10)
        .x_label_area_size(28)
        .y_label_area_size(50)
        .build_cartesian_2d(0f32..n as f32, (wlo - wpad)..(whi + wpad))
        .map_err(&err)?;
    chart
        .configure_mesh()
        .x_desc("frame of A")
        .disable_y_mesh()
        .draw()
        .map_err(&err)?;
    curve(&mut chart, along(al.a), A_COLOUR, "A", path)?;
    curve(&mut chart, along(al.warped), B_COLOUR, "B warped", path)?;
    legend(&mut chart, SeriesLabelPosition::MiddleRight, path)?;
    root.present().map_err(&err)?;
    Ok(())
}

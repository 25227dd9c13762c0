//! Generated takes of one cluster along one feature curve, over the cluster's mean ± 2σ:
//! the picture that shows a generator gives motion (smooth curves inside the band), not
//! the mean (one line) nor noise (jagged curves).

use super::{extent, failed, legend, A_COLOUR, PALETTE};
use motionwarp::generate::Generated;
use motionwarp::model::Model;
use plotters::prelude::*;
use std::path::Path;

/// Picture width and height in pixels.
const SIZE: (u32, u32) = (960, 480);

/// The curve that varies most in `cluster` (largest summed variance).
fn liveliest(model: &Model, cluster: usize) -> usize {
    let g = &model.clusters[cluster];
    let c = model.curves();
    let variance = g.draw_variance();
    (0..c)
        .map(|k| (k, (0..g.frames).map(|t| variance[t * c + k]).sum::<f32>()))
        .max_by(|a, b| a.1.total_cmp(&b.1))
        .map_or(0, |(k, _)| k)
}

/// Draws `takes` (of `cluster`, on its time axis) along `curve` (a feature name; default
/// the liveliest) over the mean ± 2σ band into the SVG file `path`.
pub fn draw(
    model: &Model,
    cluster: usize,
    takes: &[Generated],
    curve: Option<&str>,
    path: &Path,
) -> anyhow::Result<()> {
    let err = failed(path);
    let k = match curve {
        Some(name) => model
            .feature_names
            .iter()
            .position(|n| n == name)
            .ok_or_else(|| {
                anyhow::anyhow!(
                    "--plot-curve {name}: the model has no such feature curve (curves look like `{}`)",
                    model.feature_names[0]
                )
            })?,
        None => liveliest(model, cluster),
    };
    let g = &model.clusters[cluster];
    let c = model.curves();
    let n = g.frames;
    let at = |v: &[f32], t: usize| v[t * c + k];
    let (mean, variance) = (g.draw_mean(), g.draw_variance());
    let sd = |t: usize| at(&variance, t).sqrt();
    let lo_band: Vec<f32> = (0..n).map(|t| at(&mean, t) - 2.0 * sd(t)).collect();
    let hi_band: Vec<f32> = (0..n).map(|t| at(&mean, t) + 2.0 * sd(t)).collect();
    let values = takes.iter().flat_map(|s| (0..n).map(|t| at(&s.aligned, t)));
    let (lo, hi) = extent(
        values
            .chain(lo_band.iter().copied())
            .chain(hi_band.iter().copied()),
    );
    let pad = 0.05 * (hi - lo).max(1e-3);
    let root = SVGBackend::new(path, SIZE).into_drawing_area();
    root.fill(&WHITE).map_err(&err)?;
    let mut chart = ChartBuilder::on(&root)
        .caption(
            format!(
                "{}: {} generated takes of cluster {cluster} ({}) over mean ± 2σ",
                model.feature_names[k],
                takes.len(),
                g.label
            ),
            ("sans-serif", 18),
        )
        .margin(10)
        .x_label_area_size(30)
        .y_label_area_size(50)
        .build_cartesian_2d(0f32..(n.max(2) - 1) as f32, (lo - pad)..(hi + pad))
        .map_err(&err)?;
    chart
        .configure_mesh()
        .x_desc("frame of the prototype")
        .y_desc(model.feature_names[k].as_str())
        .draw()
        .map_err(&err)?;
    let mut band: Vec<(f32, f32)> = (0..n).map(|t| (t as f32, lo_band[t])).collect();
    band.extend((0..n).rev().map(|t| (t as f32, hi_band[t])));
    chart
        .draw_series(std::iter::once(Polygon::new(band, A_COLOUR.mix(0.15))))
        .map_err(&err)?
        .label("mean ± 2σ")
        .legend(|(x, y)| {
            Rectangle::new([(x, y - 5), (x + 16, y + 5)], A_COLOUR.mix(0.15).filled())
        });
    let mean = (0..n).map(|t| (t as f32, at(&mean, t)));
    super::curve(&mut chart, mean, A_COLOUR, "mean", path)?;
    for (i, s) in takes.iter().enumerate() {
        let colour = PALETTE[(i + 1) % PALETTE.len()];
        chart
            .draw_series(LineSeries::new(
                (0..n).map(|t| (t as f32, at(&s.aligned, t))),
                colour.stroke_width(1),
            ))
            .map_err(&err)?;
    }
    legend(&mut chart, SeriesLabelPosition::MiddleRight, path)?;
    root.present().map_err(&err)?;
    Ok(())
}

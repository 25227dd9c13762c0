//! The timeline picture of `eval --stream`: per fold and gap, the clips (truth) above and the
//! spotted events below on one time axis, coloured by class, so pieces, duplicates and labels
//! in rests show at a glance.

use anyhow::Result;
use motionwarp::score::{Spotted, Truth};
use plotters::prelude::*;
use std::path::Path;

/// One stream of a row: its clips, its events and its length in frames.
pub type Stream = (Vec<Truth>, Vec<Spotted>, usize);

fn colour(label: &str, classes: &[String]) -> RGBColor {
    let i = classes.iter().position(|c| c == label).unwrap_or(0);
    let (r, g, b) = Palette99::pick(i).rgb();
    RGBColor(r, g, b)
}

/// Writes `rows` (a title and the streams of one fold and gap, drawn one under another) as
/// an SVG timeline; time in seconds at `fps`.
pub fn plot(path: &Path, rows: &[(String, &[Stream])], fps: f32) -> Result<()> {
    let mut classes: Vec<String> = rows
        .iter()
        .flat_map(|(_, s)| {
            s.iter()
                .flat_map(|(t, _, _)| t.iter().map(|t| t.label.clone()))
        })
        .collect();
    classes.sort();
    classes.dedup();
    let lanes: usize = rows.iter().map(|(_, s)| s.len()).sum::<usize>().max(1);
    let longest = rows
        .iter()
        .flat_map(|(_, s)| s.iter().map(|(_, _, n)| *n))
        .max()
        .unwrap_or(1) as f32
        / fps;
    let root = SVGBackend::new(path, (1400, 60 + 60 * lanes as u32)).into_drawing_area();
    root.fill(&WHITE)?;
    let mut chart = ChartBuilder::on(&root)
        .margin(10)
        .x_label_area_size(30)
        .y_label_area_size(160)
        .build_cartesian_2d(0f32..longest, 0f32..lanes as f32)?;
    let titles: Vec<String> = rows
        .iter()
        .flat_map(|(t, s)| (0..s.len()).map(move |p| format!("{t} #{p}")))
        .collect();
    chart
        .configure_mesh()
        .disable_y_mesh()
        .x_desc("stream time (s)")
        .y_label_formatter(&|_| String::new())
        .draw()?;
    // Each lane's title beside it, at the lane's centre (axis labels fall on whole numbers).
    for (i, t) in titles.iter().enumerate() {
        let (_, py) = chart.backend_coord(&(0.0, (lanes - 1 - i) as f32 + 0.5));
        root.draw(&Text::new(t.clone(), (12, py - 6), ("sans-serif", 12)))?;
    }
    let mut lane = lanes;
    for (_, streams) in rows {
        for (truth, events, _) in streams.iter() {
            lane -= 1;
            let y = lane as f32;
            chart.draw_series(truth.iter().map(|t| {
                Rectangle::new(
                    [
                        (t.start as f32 / fps, y + 0.55),
                        ((t.end + 1) as f32 / fps, y + 0.9),
                    ],
                    colour(&t.label, &classes).filled(),
                )
            }))?;
            chart.draw_series(events.iter().map(|e| {
                Rectangle::new(
                    [
                        (e.start as f32 / fps, y + 0.1),
                        ((e.end + 1) as f32 / fps, y + 0.45),
                    ],
                    colour(&e.label, &classes).filled(),
                )
            }))?;
            // Where each label came out: what a user sees live.
            chart.draw_series(events.iter().map(|e| {
                PathElement::new(
                    vec![
                        (e.emitted as f32 / fps, y + 0.05),
                        (e.emitted as f32 / fps, y + 0.5),
                    ],
                    BLACK.stroke_width(2),
                )
            }))?;
        }
    }
    for (i, c) in classes.iter().enumerate() {
        let col = colour(c, &classes);
        chart
            .draw_series(std::iter::once(Rectangle::new(
                [(0.0, -1.0), (0.0, -1.0)],
                col.filled(),
            )))?
            .label(c.clone())
            .legend(move |(x, y)| Rectangle::new([(x, y - 4), (x + 12, y + 4)], col.filled()));
        let _ = i;
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .position(SeriesLabelPosition::UpperRight)
        .draw()?;
    root.present()?;
    Ok(())
}

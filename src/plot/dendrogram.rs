//! The clustering of each trained group as a dendrogram: every merge drawn at its
//! distance, the `D_max` cut as a line across, and the merges below it (the ones the
//! model keeps) in the colour of the cluster they form.

use super::{failed, legend, PALETTE};
use motionwarp::train::GroupTree;
use plotters::prelude::*;
use std::path::Path;

/// Height in pixels of one group's panel.
const PANEL: u32 = 300;

/// A group's tree laid out for drawing.
struct Layout {
    /// Per node (leaves `0..n`, then one per merge): x position and height.
    x: Vec<f32>,
    y: Vec<f32>,
    /// Per merge: the two nodes it joins.
    children: Vec<(usize, usize)>,
    /// Leaves (local clip indices) from left to right.
    order: Vec<usize>,
}

/// Places the leaves so that no two merges cross (depth-first from the last merge) and
/// every merge above the middle of the two nodes it joins.
fn layout(tree: &GroupTree) -> Layout {
    let d = &tree.dendrogram;
    let n = d.n;
    // The node holding each group, found by the group's smallest motion.
    let mut node_of: Vec<usize> = (0..n).collect();
    let mut children = Vec::with_capacity(d.merges.len());
    let mut y = vec![0.0f32; n + d.merges.len()];
    for (k, mg) in d.merges.iter().enumerate() {
        children.push((node_of[mg.a], node_of[mg.b]));
        y[n + k] = mg.distance;
        // The merged group's smallest motion is `a` (`a < b`).
        node_of[mg.a] = n + k;
    }
    let mut order = Vec::with_capacity(n);
    // Roots: nodes no merge took in (the last merge's, when everything merged).
    let mut taken = vec![false; n + d.merges.len()];
    for &(a, b) in &children {
        taken[a] = true;
        taken[b] = true;
    }
    for r in (0..taken.len()).rev().filter(|&v| !taken[v]) {
        let mut stack = vec![r];
        while let Some(v) = stack.pop() {
            if v < n {
                order.push(v);
            } else {
                let (a, b) = children[v - n];
                stack.push(b);
                stack.push(a);
            }
        }
    }
    let mut x = vec![0.0f32; n + d.merges.len()];
    for (pos, &leaf) in order.iter().enumerate() {
        x[leaf] = pos as f32;
    }
    for (k, &(a, b)) in children.iter().enumerate() {
        x[n + k] = 0.5 * (x[a] + x[b]);
    }
    Layout {
        x,
        y,
        children,
        order,
    }
}

/// Draws one panel per group of `trees` into the SVG file `path`; `names` names every
/// training clip (the trees' members index it).
pub fn draw(trees: &[GroupTree], names: &[String], path: &Path) -> anyhow::Result<()> {
    let err = failed(path);
    anyhow::ensure!(!trees.is_empty(), "nothing to draw: no clustered group");
    let widest = trees.iter().map(|t| t.dendrogram.n).max().unwrap_or(1);
    let width = (16 * widest as u32 + 120).max(640);
    let root = SVGBackend::new(path, (width, PANEL * trees.len() as u32)).into_drawing_area();
    root.fill(&WHITE).map_err(&err)?;
    let panels = root.split_evenly((trees.len(), 1));
    for (tree, area) in trees.iter().zip(&panels) {
        let lay = layout(tree);
        let n = tree.dendrogram.n;
        let merges = &tree.dendrogram.merges;
        // Merges applied by the cut: up to the first above D_max.
        let kept = merges
            .iter()
            .position(|m| m.distance > tree.dmax)
            .unwrap_or(merges.len());
        let assign = tree.dendrogram.cut(tree.dmax);
        let clusters = assign.iter().max().map_or(0, |c| c + 1);
        let top = merges.iter().map(|m| m.distance).fold(0.0f32, f32::max);
        let top = if tree.dmax.is_finite() {
            top.max(tree.dmax)
        } else {
            top
        };
        let top = if top > 0.0 { 1.08 * top } else { 1.0 };
        let title = format!(
            "{}: {} clips, clusters: {}, D_max {:.4}{}",
            tree.label.as_deref().unwrap_or("all clips"),
            n,
            clusters,
            tree.dmax,
            if tree.auto { " (automatic)" } else { "" }
        );
        let mut chart = ChartBuilder::on(area)
            .caption(title, ("sans-serif", 15))
            .margin(8)
            .x_label_area_size(90)
            .y_label_area_size(60)
            .build_cartesian_2d(-0.5f32..n as f32 - 0.5, 0f32..top)
            .map_err(&err)?;
        chart
            .configure_mesh()
            .disable_x_mesh()
            .disable_x_axis()
            .y_desc("merge distance (δ)")
            .draw()
            .map_err(&err)?;
        for (k, &(a, b)) in lay.children.iter().enumerate() {
            let colour = if k < kept {
                PALETTE[assign[merges[k].a] % PALETTE.len()]
            } else {
                RGBColor(80, 80, 80)
            };
            let h = lay.y[n + k];
            chart
                .draw_series(std::iter::once(PathElement::new(
                    vec![
                        (lay.x[a], lay.y[a]),
                        (lay.x[a], h),
                        (lay.x[b], h),
                        (lay.x[b], lay.y[b]),
                    ],
                    colour.stroke_width(2),
                )))
                .map_err(&err)?;
        }
        if tree.dmax.is_finite() {
            chart
                .draw_series(std::iter::once(PathElement::new(
                    vec![(-0.5, tree.dmax), (n as f32 - 0.5, tree.dmax)],
                    RED.stroke_width(1),
                )))
                .map_err(&err)?
                .label(format!("D_max = {:.4}", tree.dmax))
                .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], RED));
            legend(&mut chart, SeriesLabelPosition::UpperLeft, path)?;
        }
        // Leaf names under the axis, in the colour of their cluster.
        for (pos, &leaf) in lay.order.iter().enumerate() {
            let (px, py) = chart.backend_coord(&(pos as f32, 0.0));
            let name = &names[tree.members[leaf]];
            let colour = PALETTE[assign[leaf] % PALETTE.len()];
            root.draw(&Text::new(
                name.clone(),
                (px - 5, py + 6),
                ("sans-serif", 11)
                    .into_font()
                    .transform(FontTransform::Rotate90)
                    .color(&colour),
            ))
            .map_err(&err)?;
        }
    }
    root.present().map_err(&err)?;
    Ok(())
}

//! Step 2: the δ matrix, every within-group pair warped both ways on all cores.

use super::{normalised_cost, FitStats, TrainConfig};
use crate::warp::{Layout, Sequence, Warper};
use rayon::prelude::*;
use std::sync::atomic::{AtomicUsize, Ordering};

/// The δ triangle of every group (row-major upper triangles, normalised costs), with
/// the pairs, warps and bytes it took recorded in `stats`.
///
/// Every within-group pair, warped both ways, on all cores. Each group's triangle is
/// allocated once and its rows are filled in place, one row per task (the row's A is
/// reused across its pairs): no list of pairs, so the δ floats are all the memory
/// that grows with the pairs. Every exact cost is needed (clustering averages them),
/// so no lower bound can skip a pair here.
pub(super) fn triangles(
    groups: &[(Option<String>, Vec<usize>)],
    seqs: &[Sequence],
    cfg: &TrainConfig,
    layout: &Layout,
    progress: &(dyn Fn(usize, usize) + Sync),
    stats: &mut FitStats,
) -> Vec<Vec<f32>> {
    let mut triangles: Vec<Vec<f32>> = groups
        .iter()
        .map(|(_, m)| vec![0.0f32; m.len() * m.len().saturating_sub(1) / 2])
        .collect();
    let total: usize = triangles.iter().map(Vec::len).sum();
    let mut rows: Vec<(&[usize], usize, &mut [f32])> = Vec::with_capacity(seqs.len());
    for ((_, m), t) in groups.iter().zip(&mut triangles) {
        let mut left = &mut t[..];
        for i in 0..m.len() {
            let (row, tail) = std::mem::take(&mut left).split_at_mut(m.len() - 1 - i);
            rows.push((m, i, row));
            left = tail;
        }
    }
    let done = AtomicUsize::new(0);
    // Pairs of unequal lengths, which need the warp back too.
    let back = AtomicUsize::new(0);
    progress(0, total);
    rows.into_par_iter().for_each_init(
        || Warper::new(cfg.warp, layout.clone()),
        |w, (m, i, row)| {
            let sa = &seqs[m[i]];
            for (v, &j) in row.iter_mut().zip(&m[i + 1..]) {
                let sb = &seqs[j];
                let ab = w.cost(sa, sb);
                // For equal lengths the band is symmetric and every element cost and step
                // of the dynamic program is symmetric in A and B, so the warp back costs
                // the same bit for bit (`tests::equal_lengths_warp_symmetrically` checks
                // this on the kernel in use): one warp instead of two.
                let ba = if sa.frames() == sb.frames() {
                    ab
                } else {
                    back.fetch_add(1, Ordering::Relaxed);
                    w.cost(sb, sa)
                };
                *v = normalised_cost(0.5 * (ab + ba), sa.frames(), sb.frames());
                progress(done.fetch_add(1, Ordering::Relaxed) + 1, total);
            }
        },
    );
    stats.pairs = total;
    stats.warps = total + back.into_inner();
    stats.delta_bytes = total * std::mem::size_of::<f32>();
    stats.cluster_bytes = triangles
        .iter()
        .map(|t| t.len() * std::mem::size_of::<f32>())
        .max()
        .unwrap_or(0);
    triangles
}

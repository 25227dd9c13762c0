//! All-pairs warping costs: training's discrepancy matrix δ.
//!
//! The one place in the engine that uses threads (rayon): each worker owns one
//! [`Warper`], so nothing is shared but the read-only inputs and the output rows.

use super::{Layout, Sequence, WarpConfig, Warper};
use rayon::prelude::*;

/// The `N × N` matrix of warp costs of `seqs`, row-major: entry `i·N + j` is the cost
/// of warping `seqs[j]` onto `seqs[i]` ([`Warper::cost`] with A = `seqs[i]`,
/// B = `seqs[j]`), both directions computed (`N² − N` warps; the diagonal is 0).
///
/// The two directions agree for equal lengths but can differ slightly for unequal
/// ones, where the band of (B, A) is not exactly the transpose of the band of (A, B)
/// (the band rounds its edges row-wise); symmetrise as the method needs, or use
/// [`pairwise_mirrored`] for half the work.
///
/// `threads` workers (0: one per core). Memory: the `N²` floats of the result and one
/// warper per worker.
pub fn pairwise(seqs: &[Sequence], cfg: WarpConfig, layout: &Layout, threads: usize) -> Vec<f32> {
    pairwise_with_progress(seqs, cfg, layout, threads, false, &|| {})
}

/// Like [`pairwise`], but only `i < j` is warped and the lower triangle is its mirror
/// image: half the warps, an exactly symmetric matrix whose entry `(i, j)` and
/// `(j, i)` both hold `cost(A = seqs[min], B = seqs[max])`.
pub fn pairwise_mirrored(
    seqs: &[Sequence],
    cfg: WarpConfig,
    layout: &Layout,
    threads: usize,
) -> Vec<f32> {
    pairwise_with_progress(seqs, cfg, layout, threads, true, &|| {})
}

/// [`pairwise`] (`mirror == false`) or [`pairwise_mirrored`] (`mirror == true`),
/// calling `row_done` (from any worker) once per finished row, `N` times in all: for
/// a progress bar.
pub fn pairwise_with_progress(
    seqs: &[Sequence],
    cfg: WarpConfig,
    layout: &Layout,
    threads: usize,
    mirror: bool,
    row_done: &(dyn Fn() + Sync),
) -> Vec<f32> {
    let n = seqs.len();
    let mut out = vec![0.0f32; n * n];
    if n == 0 {
        return out;
    }
    let fill = |out: &mut [f32]| {
        out.par_chunks_mut(n).enumerate().for_each_init(
            || Warper::new(cfg, layout.clone()),
            |w, (i, row)| {
                let from = if mirror { i + 1 } else { 0 };
                for j in from..n {
                    if j != i {
                        row[j] = w.cost(&seqs[i], &seqs[j]);
                    }
                }
                row_done();
            },
        );
    };
    match rayon::ThreadPoolBuilder::new().num_threads(threads).build() {
        Ok(pool) => pool.install(|| fill(&mut out)),
        // No new threads available: use the global pool rather than fail.
        Err(_) => fill(&mut out),
    }
    if mirror {
        for i in 0..n {
            for j in 0..i {
                out[i * n + j] = out[j * n + i];
            }
        }
    }
    out
}

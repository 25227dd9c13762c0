//! The banded dynamic program, written once and generic over the element measure.
//!
//! Curves are grouped (see [`Layout`]): every group owns one warping path, and the
//! cost of a cell for a group is the weighted sum of the element costs of its curves.
//! Independent warping is one group per curve, `per-joint` one group per joint and
//! `dependent` a single group, so the three modes share this one kernel. The group
//! lanes of a cell are contiguous, which lets the compiler vectorise the `min` and
//! the additions across groups (many same-size dynamic programs side by side).

use super::band::Band;
use super::{Layout, Sequence};
use crate::measure::Measure;

/// Buffers reused across calls, so a warmed-up [`super::Warper`] never allocates.
#[derive(Default, Debug)]
pub(crate) struct Scratch {
    pub band: Band,
    /// Weighted element cost per curve for the current cell.
    elem: Vec<f32>,
    /// Accumulated cost, `rows × band.width × groups`; two rows when not tracing.
    pub dp: Vec<f32>,
    /// `groups` infinities, the stand-in for neighbours outside the band.
    inf: Vec<f32>,
    /// Whether `dp` holds every row (needed for backtracking).
    pub traced: bool,
}

#[inline(always)]
fn min2(a: f32, b: f32) -> f32 {
    // Plain compare instead of f32::min: maps to one `minps` lane op.
    if a < b {
        a
    } else {
        b
    }
}

/// Fills the element costs of cell (`ia`, `jb`) into `cell` (one value per group).
#[inline(always)]
fn cell_cost<M: Measure>(
    a: &Sequence,
    b: &Sequence,
    ia: usize,
    jb: usize,
    layout: &Layout,
    elem: &mut [f32],
    cell: &mut [f32],
) {
    let c = a.curves;
    let va = &a.values[ia * c..(ia + 1) * c];
    let da = &a.derivs[ia * c..(ia + 1) * c];
    let vb = &b.values[jb * c..(jb + 1) * c];
    let db = &b.derivs[jb * c..(jb + 1) * c];
    if layout.identity_groups() {
        for k in 0..c {
            cell[k] = layout.weights[k] * M::elem(va[k], da[k], vb[k], db[k]);
        }
    } else {
        for k in 0..c {
            elem[k] = layout.weights[k] * M::elem(va[k], da[k], vb[k], db[k]);
        }
        for (g, r) in layout.ranges.iter().enumerate() {
            cell[g] = elem[r.0 as usize..r.1 as usize].iter().sum();
        }
    }
}

/// Runs the banded DP of B (columns) onto A (rows).
///
/// Returns the summed cost over groups, or `None` as soon as the cheapest partial
/// path of every group together already exceeds `abandon_above` (each group's final
/// cost is at least its row minimum, because element costs are non-negative).
/// With `trace`, every row is kept in `scratch.dp` for [`backtrack`].
pub(crate) fn run<M: Measure>(
    a: &Sequence,
    b: &Sequence,
    layout: &Layout,
    radius: usize,
    scratch: &mut Scratch,
    trace: bool,
    abandon_above: f32,
) -> Option<f32> {
    let (n, m) = (a.frames(), b.frames());
    let g = layout.groups();
    scratch.band.compute(n, m, radius);
    if n == 0 || m == 0 {
        return Some(if n == m { 0.0 } else { f32::INFINITY });
    }
    let w = scratch.band.width;
    let rows = if trace { n } else { 2 };
    scratch.traced = trace;
    scratch.dp.clear();
    scratch.dp.resize(rows * w * g, f32::INFINITY);
    scratch.elem.resize(a.curves, 0.0);
    scratch.inf.clear();
    scratch.inf.resize(g, f32::INFINITY);
    let stride = w * g;
    let check = abandon_above.is_finite();
    let Scratch {
        band,
        elem,
        dp,
        inf,
        ..
    } = scratch;
    let inf: &[f32] = inf;

    for i in 0..n {
        let (lo, hi) = (band.lo[i] as usize, band.hi[i] as usize);
        let cur_off = (i % rows) * stride;
        let prev = if i > 0 {
            Some((
                ((i - 1) % rows) * stride,
                band.lo[i - 1] as usize,
                band.hi[i - 1] as usize,
            ))
        } else {
            None
        };
        // Split so the previous row can be read while the current row is written.
        let (prev_row, cur_row): (&[f32], &mut [f32]) = match prev {
            Some((po, _, _)) if po < cur_off => {
                let (x, y) = dp.split_at_mut(cur_off);
                (&x[po..po + stride], &mut y[..stride])
            }
            Some((po, _, _)) => {
                let (x, y) = dp.split_at_mut(po);
                (&y[..stride], &mut x[cur_off..cur_off + stride])
            }
            None => {
                let (_, y) = dp.split_at_mut(cur_off);
                (&[][..], &mut y[..stride])
            }
        };
        for j in lo..=hi {
            let slot = (j - lo) * g;
            let (left_part, here_part) = cur_row.split_at_mut(slot);
            let here = &mut here_part[..g];
            cell_cost::<M>(a, b, i, j, layout, elem, here);
            let left: &[f32] = if j > lo {
                &left_part[slot - g..slot]
            } else {
                inf
            };
            let (up, diag): (&[f32], &[f32]) = match prev {
                Some((_, plo, phi)) => {
                    let up = if j >= plo && j <= phi {
                        &prev_row[(j - plo) * g..(j - plo + 1) * g]
                    } else {
                        inf
                    };
                    let diag = if j > plo && j - 1 <= phi {
                        &prev_row[(j - 1 - plo) * g..(j - plo) * g]
                    } else {
                        inf
                    };
                    (up, diag)
                }
                None => (inf, inf),
            };
            if i == 0 && j == 0 {
                continue;
            }
            for k in 0..g {
                here[k] += min2(min2(left[k], up[k]), diag[k]);
            }
        }
        if check {
            let width = hi - lo + 1;
            let mut bound = 0.0f32;
            for k in 0..g {
                let mut best = f32::INFINITY;
                for s in 0..width {
                    best = min2(best, cur_row[s * g + k]);
                }
                bound += best;
            }
            if bound > abandon_above {
                return None;
            }
        }
    }
    let last = ((n - 1) % rows) * stride + (m - 1 - band.lo[n - 1] as usize) * g;
    Some(dp[last..last + g].iter().sum())
}

/// Per-group final costs of the last [`run`] (which must have traced).
pub(crate) fn group_costs(scratch: &Scratch, n: usize, m: usize, g: usize, out: &mut Vec<f32>) {
    out.clear();
    if n == 0 || m == 0 {
        return;
    }
    let stride = scratch.band.width * g;
    let rows = if scratch.traced { n } else { 2 };
    let last = ((n - 1) % rows) * stride + (m - 1 - scratch.band.lo[n - 1] as usize) * g;
    out.extend_from_slice(&scratch.dp[last..last + g]);
}

/// Follows the cheapest predecessors of group `k` from (n−1, m−1) back to (0, 0) and
/// writes the path, start first, into `path` as (A index, B index) pairs.
pub(crate) fn backtrack(scratch: &Scratch, g: usize, k: usize, path: &mut Vec<(u32, u32)>) {
    path.clear();
    let band = &scratch.band;
    let n = band.rows();
    if n == 0 {
        return;
    }
    debug_assert!(scratch.traced, "backtrack needs a traced run");
    let stride = band.width * g;
    let at = |i: usize, j: usize| -> f32 {
        let (lo, hi) = (band.lo[i] as usize, band.hi[i] as usize);
        if j < lo || j > hi {
            f32::INFINITY
        } else {
            scratch.dp[i * stride + (j - lo) * g + k]
        }
    };
    let (mut i, mut j) = (n - 1, band.hi[n - 1] as usize);
    path.push((i as u32, j as u32));
    while i > 0 || j > 0 {
        let diag = if i > 0 && j > 0 {
            at(i - 1, j - 1)
        } else {
            f32::INFINITY
        };
        let up = if i > 0 { at(i - 1, j) } else { f32::INFINITY };
        let left = if j > 0 { at(i, j - 1) } else { f32::INFINITY };
        // Prefer the diagonal on ties: the shortest path among equals.
        if diag <= up && diag <= left {
            i -= 1;
            j -= 1;
        } else if up <= left {
            i -= 1;
        } else {
            j -= 1;
        }
        path.push((i as u32, j as u32));
    }
    path.reverse();
}

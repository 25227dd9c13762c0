//! Reading a traced run: the per-group final costs and the warping paths.

use super::dp::final_slot;
use super::{Scratch, INF};

/// Per-group final costs of the last [`run`] (which must have traced).
pub(crate) fn group_costs(scratch: &Scratch, n: usize, m: usize, g: usize, out: &mut Vec<f32>) {
    out.clear();
    if n == 0 || m == 0 {
        return;
    }
    let last = final_slot(
        &scratch.band,
        scratch.slots,
        scratch.lanes,
        scratch.traced,
        m - 1,
    );
    out.extend_from_slice(&scratch.dp[last..last + g]);
}

/// Follows the cheapest predecessors of group `k` from (n−1, m−1) back to (0, 0) and
/// writes the path, start first, into `path` as (A index, B index) pairs.
pub(crate) fn backtrack(scratch: &Scratch, _g: usize, k: usize, path: &mut Vec<(u32, u32)>) {
    path.clear();
    let band = &scratch.band;
    let n = band.rows();
    if n == 0 {
        return;
    }
    debug_assert!(scratch.traced, "backtrack needs a traced run");
    let (slots, lanes) = (scratch.slots, scratch.lanes);
    let at = |i: usize, j: usize| -> f32 {
        let (lo, hi) = (band.lo[i] as usize, band.hi[i] as usize);
        if j < lo || j > hi {
            INF
        } else {
            scratch.dp[(i * slots + j - lo + 1) * lanes + k]
        }
    };
    let (mut i, mut j) = (n - 1, band.hi[n - 1] as usize);
    path.push((i as u32, j as u32));
    while i > 0 || j > 0 {
        let diag = if i > 0 && j > 0 {
            at(i - 1, j - 1)
        } else {
            INF
        };
        let up = if i > 0 { at(i - 1, j) } else { INF };
        let left = if j > 0 { at(i, j - 1) } else { INF };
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

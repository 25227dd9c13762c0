//! What a run lays out before its rows: the schedule (see the kernel's module docs), the
//! inputs packed for `Lanes` or B transposed for `Columns`, and the DP rows.
//!
//! # Storage
//!
//! A stored row `i` has `slots` slots of `lanes` floats; slot `s` holds column
//! `lo_i − 1 + s`. Slot 0 and every slot right of the row's last column are kept at
//! +∞, so the next row reads its `up` and `diag` neighbours without any bounds test.
//! A virtual row −1 (`init`) is 0 at column −1 and +∞ elsewhere, which makes cell
//! (0,0) an ordinary cell. Cost-only runs keep two rows, traced runs keep all rows.

use super::super::transpose::transpose;
use super::{BSeen, Schedule, Scratch, INF};
use crate::measure::{Measure, MeasureKind};
use crate::warp::{Layout, Sequence};

fn round_up(x: usize, w: usize) -> usize {
    x.div_ceil(w) * w
}

/// Copies time-major `src` (`c` wide) into `dst` with frame stride `f`, curve `k` at `idx[k]`.
fn pack(src: &[f32], c: usize, idx: &[u32], f: usize, dst: &mut Vec<f32>) {
    let frames = src.len() / c;
    dst.clear();
    dst.resize(frames * f, 0.0);
    if idx.iter().enumerate().all(|(k, &p)| p as usize == k) {
        // Independent and dependent layouts only pad each frame.
        for (s, d) in src.chunks_exact(c).zip(dst.chunks_exact_mut(f)) {
            d[..c].copy_from_slice(s);
        }
        return;
    }
    for (s, d) in src.chunks_exact(c).zip(dst.chunks_exact_mut(f)) {
        for (&x, &p) in s.iter().zip(idx) {
            d[p as usize] = x;
        }
    }
}

/// Whether measure `M` reads (values, derivatives).
pub(in crate::warp) fn uses<M: Measure>() -> (bool, bool) {
    match M::KIND {
        MeasureKind::Dtw => (true, false),
        MeasureKind::Ddtw => (false, true),
        MeasureKind::Vddtw | MeasureKind::VddtwSum => (true, true),
    }
}

pub(super) fn pick<'a>(uses: (bool, bool), v: &'a [f32], d: &'a [f32]) -> (&'a [f32], &'a [f32]) {
    match uses {
        (true, false) => (v, v),
        (false, true) => (d, d),
        _ => (v, d),
    }
}

/// Lays out the band, the packed inputs and the DP rows for vector width `width`.
pub(super) fn prepare(
    a: &Sequence,
    b: &Sequence,
    layout: &Layout,
    s: &mut Scratch,
    trace: bool,
    width: usize,
    uses: (bool, bool),
) {
    let (n, c, g) = (a.frames(), a.curves, layout.groups());
    debug_assert_eq!(s.band.rows(), n);
    let sizes = || layout.ranges.iter().map(|r| (r.1 - r.0) as usize);
    let parts = if layout.identity_groups() {
        1
    } else {
        sizes().max().unwrap_or(1).max(1)
    };
    // Vector operations per cell of each schedule; `Columns` wastes part of its
    // last vector per row and pays a scalar DP step per group.
    let lanes_ops = parts * g.div_ceil(width);
    let columns_ops = (c * 4 / 3).div_ceil(width) + g;
    s.schedule = if lanes_ops <= columns_ops {
        Schedule::Lanes
    } else {
        Schedule::Columns
    };
    s.spans.clear();
    match s.schedule {
        Schedule::Lanes => {
            // `bv`/`bd` get B packed, not transposed.
            s.b_seen = BSeen::default();
            s.idx.clear();
            s.idx.resize(c, 0);
            s.lanes = round_up(g, width);
            s.parts = parts;
            s.frame = parts * s.lanes;
            for (grp, r) in layout.ranges.iter().enumerate() {
                for k in r.0..r.1 {
                    s.idx[k as usize] = ((k - r.0) as usize * s.lanes + grp) as u32;
                }
            }
            let f = s.frame;
            if uses.0 {
                pack(&a.values, c, &s.idx, f, &mut s.av);
                pack(&b.values, c, &s.idx, f, &mut s.bv);
            }
            if uses.1 {
                pack(&a.derivs, c, &s.idx, f, &mut s.ad);
                pack(&b.derivs, c, &s.idx, f, &mut s.bd);
            }
            pack(&layout.weights, c, &s.idx, f, &mut s.w);
        }
        Schedule::Columns => {
            s.lanes = g;
            s.parts = 1;
            s.frame = c;
            s.spans.extend_from_slice(&layout.ranges);
            let m = b.frames();
            s.colstride = m + width;
            // A is read in place (`dp` gets it); B is transposed unless it still is.
            if !s.same_b(b, (c, s.colstride, uses)) {
                if uses.0 {
                    transpose(&b.values, c, s.colstride, &mut s.bv);
                }
                if uses.1 {
                    transpose(&b.derivs, c, s.colstride, &mut s.bd);
                }
            }
            s.w.clear();
            s.w.extend_from_slice(&layout.weights);
            s.cost_stride = round_up(s.band.width, width) + width;
            s.cost.resize(2 * g * s.cost_stride, 0.0);
        }
    }

    let band = &s.band;
    let mut slots = band.hi[0] as usize + 2;
    for i in 1..n {
        slots = slots.max((band.hi[i] - band.lo[i - 1]) as usize + 2);
    }
    s.slots = slots;
    let row = slots * s.lanes;
    let rows = if trace { n } else { 2 };
    s.traced = trace;
    // Every slot of a used row is written before it is read, so stale contents may stay.
    s.dp.resize(rows * row, INF);
    s.init.clear();
    s.init.resize(row, INF);
    s.init[..s.lanes].fill(0.0);
}

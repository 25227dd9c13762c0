//! One row of the `Columns` schedule (few large groups: dependent): the element costs of
//! a band row summed over each group's curves with the columns as SIMD lanes, then the
//! scalar DP recurrence along the row — for a single group interleaved with the next
//! row's element costs.

use super::dp::Row;
use super::simd::{ldu, madd, min2, stu};
use super::INF;
use crate::measure::Measure;

/// The `Columns` schedule's inputs besides A's row.
pub(super) struct Cols<'a> {
    /// Transposed B values and derivatives, `colstride` floats per curve.
    pub(super) bv: &'a [f32],
    pub(super) bd: &'a [f32],
    /// Weight per curve.
    pub(super) w: &'a [f32],
    pub(super) colstride: usize,
    pub(super) cost_stride: usize,
}

/// Element costs of the row with columns `lo..=hi` and A frame (`av`, `ad`) for every
/// group, into `cost[k · cost_stride + j − lo]`, calling `tick` once per step of the curve loop.
#[allow(clippy::too_many_arguments)] // one row's inputs and the interleaved work
#[inline(always)]
pub(super) fn row_costs<M: Measure, const W: usize, const F: bool, const FUSED: bool, T: Tick>(
    lo: usize,
    hi: usize,
    av: &[f32],
    ad: &[f32],
    cols: &Cols<'_>,
    spans: &[(u32, u32)],
    cost: &mut [f32],
    tick: &mut T,
) {
    let blocks = (hi - lo + 1).div_ceil(W);
    for (k, &(s, e)) in spans.iter().enumerate() {
        let (s, e) = (s as usize, e as usize);
        let cg = &mut cost[k * cols.cost_stride..(k + 1) * cols.cost_stride];
        // Passes of at most three column vectors, each with two accumulators (even and
        // odd curves): six independent FMA chains stay in registers and hide the add
        // latency, which a single chain per vector over 54–84 curves did not (with four
        // vectors in one pass LLVM kept the sums in memory: measured 3× slower).
        let mut b0 = 0;
        while b0 < blocks {
            let nb = match blocks - b0 {
                4 => 2,
                r => r.min(3),
            };
            let nb = if FUSED { nb.min(2) } else { nb };
            match nb {
                1 => column_costs::<M, W, 1, F, T>(lo, av, ad, s, e, b0, cols, cg, tick),
                2 => column_costs::<M, W, 2, F, T>(lo, av, ad, s, e, b0, cols, cg, tick),
                _ => column_costs::<M, W, 3, F, T>(lo, av, ad, s, e, b0, cols, cg, tick),
            }
            b0 += nb;
        }
    }
}

/// The scalar DP recurrence of one row of a single group, a cell at a time.
pub(super) struct Rec<'a> {
    prev: &'a [f32],
    cost: &'a [f32],
    cur: &'a mut [f32],
    plo: usize,
    lo: usize,
    hi: usize,
    /// Next column to compute.
    j: usize,
    left: f32,
}

impl<'a> Rec<'a> {
    pub(super) fn new(row: &Row<'a>, cost: &'a [f32], cur: &'a mut [f32]) -> Self {
        let (prev, plo, lo, hi) = (row.prev, row.plo, row.lo, row.hi);
        // Every unchecked access of `step` stays inside these bounds.
        assert!(lo >= plo && prev.len() >= hi - plo + 2);
        assert!(cur.len() >= hi - lo + 2 && cost.len() > hi - lo);
        Rec {
            prev,
            cost,
            cur,
            plo,
            lo,
            hi,
            j: lo,
            left: INF,
        }
    }

    /// Computes the next cell, if any is left.
    #[inline(always)]
    fn step(&mut self) {
        let j = self.j;
        if j > self.hi {
            return;
        }
        let su = j - self.plo + 1;
        // SAFETY: `su ≤ hi − plo + 1` and `j − lo + 1 ≤ hi − lo + 1`, asserted in `new`.
        unsafe {
            let up = *self.prev.get_unchecked(su);
            let dg = *self.prev.get_unchecked(su - 1);
            let v = *self.cost.get_unchecked(j - self.lo) + min2(self.left, min2(up, dg));
            *self.cur.get_unchecked_mut(j - self.lo + 1) = v;
            self.left = v;
        }
        self.j = j + 1;
    }

    /// Computes the cells still left.
    #[inline(always)]
    pub(super) fn finish(&mut self) {
        while self.j <= self.hi {
            self.step();
        }
    }
}

/// The scalar DP recurrence of one row for every group, from the row's element costs.
#[inline(always)]
pub(super) fn columns_dp(
    row: &Row<'_>,
    g: usize,
    cost_stride: usize,
    cost: &[f32],
    cur: &mut [f32],
) {
    let (prev, plo, lo, hi) = (row.prev, row.plo, row.lo, row.hi);
    assert!(lo >= plo && prev.len() >= (hi - plo + 2) * g);
    assert!(cur.len() >= (hi - lo + 2) * g && cost.len() >= g * cost_stride);
    assert!(cost_stride > hi - lo);
    for k in 0..g {
        let mut left = INF;
        let ck = k * cost_stride;
        for j in lo..=hi {
            let su = j - plo + 1;
            // SAFETY: `su ≤ hi − plo + 1`, `j − lo + 1 ≤ hi − lo + 1` and
            // `j − lo < cost_stride`, all asserted above.
            unsafe {
                let up = *prev.get_unchecked(su * g + k);
                let dg = *prev.get_unchecked((su - 1) * g + k);
                let v = *cost.get_unchecked(ck + j - lo) + min2(left, min2(up, dg));
                *cur.get_unchecked_mut((j - lo + 1) * g + k) = v;
                left = v;
            }
        }
    }
}

/// Adds curve `ch`'s terms for the `NB` column vectors starting at column `lo` into `acc`.
///
/// A function rather than a closure so that it is always inlined into the caller's
/// `#[target_feature]` context (a closure that was not called `fmaf` from libm).
///
/// # Safety
/// `ch < av.len(), ad.len(), cols.w.len()` and `(ch + 1) · colstride ≤ cols.bv.len(), cols.bd.len()`
/// with `lo + NB · W ≤ colstride`.
#[inline(always)]
unsafe fn curve_terms<M: Measure, const W: usize, const NB: usize, const F: bool>(
    acc: &mut [[f32; W]; NB],
    av: &[f32],
    ad: &[f32],
    cols: &Cols<'_>,
    ch: usize,
    lo: usize,
) {
    let (va, da) = (*av.get_unchecked(ch), *ad.get_unchecked(ch));
    let wk = *cols.w.get_unchecked(ch);
    let base = ch * cols.colstride + lo;
    for (blk, acc) in acc.iter_mut().enumerate() {
        let vb = ldu::<W>(cols.bv, base + blk * W);
        let db = ldu::<W>(cols.bd, base + blk * W);
        for l in 0..W {
            acc[l] = madd::<F>(acc[l], wk, M::elem(va, da, vb[l], db[l]));
        }
    }
}

/// Work interleaved with the element-cost loop, one step per pair of curves.
pub(super) trait Tick {
    fn tick(&mut self);
}

/// No interleaved work.
pub(super) struct Idle;

impl Tick for Idle {
    #[inline(always)]
    fn tick(&mut self) {}
}

impl Tick for Rec<'_> {
    #[inline(always)]
    fn tick(&mut self) {
        self.step()
    }
}

/// Element costs of the curves `s..e` for the `NB` column vectors of the row starting
/// at vector `b0`, into `out[j − lo]`; `tick` runs once per pair of curves.
#[inline(always)]
#[allow(clippy::too_many_arguments)] // one row's inputs and the interleaved work
fn column_costs<M: Measure, const W: usize, const NB: usize, const F: bool, T: Tick>(
    lo: usize,
    av: &[f32],
    ad: &[f32],
    s: usize,
    e: usize,
    b0: usize,
    cols: &Cols<'_>,
    out: &mut [f32],
    tick: &mut T,
) {
    let lo = lo + b0 * W;
    let stride = cols.colstride;
    assert!(e <= av.len() && e <= ad.len() && e <= cols.w.len());
    assert!(cols.bv.len() >= e * stride && cols.bd.len() >= e * stride);
    // The last vector ends before the curve's padding does.
    assert!(lo + NB * W <= stride && out.len() >= (b0 + NB) * W);
    let mut even = [[0.0f32; W]; NB];
    let mut odd = [[0.0f32; W]; NB];
    let mut ch = s;
    // SAFETY (`curve_terms`): `ch < e`, and the asserts above bound every offset.
    while ch + 2 <= e {
        unsafe {
            curve_terms::<M, W, NB, F>(&mut even, av, ad, cols, ch, lo);
            curve_terms::<M, W, NB, F>(&mut odd, av, ad, cols, ch + 1, lo);
        }
        tick.tick();
        ch += 2;
    }
    if ch < e {
        unsafe { curve_terms::<M, W, NB, F>(&mut even, av, ad, cols, ch, lo) };
    }
    for blk in 0..NB {
        let mut v = [0.0f32; W];
        for l in 0..W {
            v[l] = even[blk][l] + odd[blk][l];
        }
        // SAFETY: `(b0 + NB)·W ≤ out.len()`, asserted above.
        unsafe { stu::<W>(out, (b0 + blk) * W, v) };
    }
}

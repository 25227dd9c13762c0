//! The DP template: every row of A against its band of B, each row computed by its
//! schedule (`lanes.rs`, `columns.rs`), with the +∞ frame kept around the row and the
//! early-abandoning tests after it. Written once; `base.rs` and `x86.rs` instantiate it.

use super::columns::{columns_dp, row_costs, Cols, Idle, Rec};
use super::lanes::lanes_row;
use super::prepare::{pick, uses};
use super::simd::min2;
use super::{Band, Job, Rows, Schedule, Scratch, INF};
use crate::measure::Measure;

/// One row's read-only inputs.
pub(super) struct Row<'a> {
    pub(super) prev: &'a [f32],
    /// First column of the previous row (0 for the virtual row −1).
    pub(super) plo: usize,
    pub(super) lo: usize,
    pub(super) hi: usize,
    /// Packed A frame of this row.
    pub(super) av: &'a [f32],
    pub(super) ad: &'a [f32],
}

/// The DP body shared by every instruction set: `W` floats per vector, blocks of up to `B`
/// vectors, `F` when FMA is available.
#[inline(always)]
pub(super) fn dp<M: Measure, const W: usize, const B: usize, const F: bool>(
    job: &Job<'_>,
    s: &mut Scratch,
) -> Rows {
    let (a, trace, limit, rest) = (job.a, job.trace, job.limit, job.rest);
    let (g, rows) = (job.layout.groups(), job.rows.clone());
    let Scratch {
        band,
        schedule,
        slots,
        lanes,
        frame,
        parts,
        dp,
        init,
        av,
        ad,
        bv,
        bd,
        w,
        spans,
        colstride,
        cost,
        cost_stride,
        ..
    } = s;
    let (slots, lanes, frame, parts) = (*slots, *lanes, *frame, *parts);
    // A measure that ignores values (or derivatives) gets the other array in their
    // place: its loads are dead code, and nothing was packed for them.
    // `Columns` reads A's time-major frames in place.
    let (av, ad) = match schedule {
        Schedule::Lanes => (&av[..], &ad[..]),
        Schedule::Columns => (&a.values[..], &a.derivs[..]),
    };
    let (av, ad) = pick(uses::<M>(), av, ad);
    let (bv, bd) = pick(uses::<M>(), bv, bd);
    let (colstride, cost_stride) = (*colstride, *cost_stride);
    let n = band.rows();
    let row_len = slots * lanes;
    let check = limit.is_finite();
    let rest = if rest.len() == n { rest } else { &[] };
    // The row sums below are f32 additions of non-negative costs: the path's final sum
    // is at least (partial + rest)·(1 − u)^(n+g), so compare against a limit raised by that.
    let raised = limit as f64 / (1.0 - 2.0 * (n + g + 2) as f64 * f32::EPSILON as f64);
    for i in rows.start..rows.end.min(n) {
        let cur_idx = if trace { i } else { i & 1 };
        let (prev, cur): (&[f32], &mut [f32]) = if i == 0 {
            (
                &init[..],
                &mut dp[cur_idx * row_len..(cur_idx + 1) * row_len],
            )
        } else {
            let prev_idx = if trace { i - 1 } else { (i - 1) & 1 };
            if prev_idx < cur_idx {
                let (x, y) = dp.split_at_mut(cur_idx * row_len);
                (&x[prev_idx * row_len..][..row_len], &mut y[..row_len])
            } else {
                let (x, y) = dp.split_at_mut(prev_idx * row_len);
                (&y[..row_len], &mut x[cur_idx * row_len..][..row_len])
            }
        };
        let (lo, hi) = (band.lo[i] as usize, band.hi[i] as usize);
        let row = Row {
            prev,
            plo: if i == 0 { 0 } else { band.lo[i - 1] as usize },
            lo,
            hi,
            av: &av[i * frame..(i + 1) * frame],
            ad: &ad[i * frame..(i + 1) * frame],
        };
        match schedule {
            Schedule::Lanes => match parts {
                1 => lanes_row::<M, W, B, 1>(&row, lanes, parts, frame, bv, bd, w, cur),
                2 => lanes_row::<M, W, B, 2>(&row, lanes, parts, frame, bv, bd, w, cur),
                3 => lanes_row::<M, W, B, 3>(&row, lanes, parts, frame, bv, bd, w, cur),
                _ => lanes_row::<M, W, B, 0>(&row, lanes, parts, frame, bv, bd, w, cur),
            },
            Schedule::Columns => {
                let cols = Cols {
                    bv,
                    bd,
                    w,
                    colstride,
                    cost_stride,
                };
                let half = g * cost_stride;
                let (c0, c1) = cost.split_at_mut(half);
                let (here, next) = if i & 1 == 0 { (c0, c1) } else { (c1, c0) };
                if i == 0 {
                    row_costs::<M, W, F, false, _>(
                        lo, hi, row.av, row.ad, &cols, spans, here, &mut Idle,
                    );
                }
                let after = (i + 1 < n).then(|| {
                    let (l, h) = (band.lo[i + 1] as usize, band.hi[i + 1] as usize);
                    (
                        l,
                        h,
                        &av[(i + 1) * frame..(i + 2) * frame],
                        &ad[(i + 1) * frame..(i + 2) * frame],
                    )
                });
                if g == 1 {
                    // The next row's element costs do not depend on this row's DP: one
                    // cell of the (latency-bound) scalar recurrence per step of their
                    // (throughput-bound) curve loop keeps both busy. Same arithmetic,
                    // same order per cell, so the result is unchanged.
                    let mut rec = Rec::new(&row, here, cur);
                    if let Some((l, h, nav, nad)) = after {
                        row_costs::<M, W, F, true, _>(l, h, nav, nad, &cols, spans, next, &mut rec);
                    }
                    rec.finish();
                } else {
                    if let Some((l, h, nav, nad)) = after {
                        row_costs::<M, W, F, false, _>(
                            l, h, nav, nad, &cols, spans, next, &mut Idle,
                        );
                    }
                    columns_dp(&row, g, cost_stride, here, cur);
                }
            }
        }
        // Keep the +∞ frame around the row's columns (see the module docs).
        cur[..lanes].fill(INF);
        cur[(hi - lo + 2) * lanes..].fill(INF);
        if check {
            let partial = row_bound(cur, g, lanes, hi - lo + 1);
            if partial > limit {
                return Rows::Done(None);
            }
            if let Some(&r) = rest.get(i) {
                if partial as f64 + r as f64 > raised {
                    return Rows::Done(None);
                }
            }
        }
    }
    if rows.end < n {
        return Rows::Paused;
    }
    let last = final_slot(band, slots, lanes, trace, band.hi[n - 1] as usize);
    Rows::Done(Some(dp[last..last + g].iter().sum()))
}

/// Σ over groups of the row's cheapest cell: a lower bound of the final cost.
#[inline(always)]
fn row_bound(cur: &[f32], g: usize, lanes: usize, width: usize) -> f32 {
    let mut bound = 0.0f32;
    for k in 0..g {
        let mut best = INF;
        for s in 1..=width {
            best = min2(best, cur[s * lanes + k]);
        }
        bound += best;
    }
    bound
}

/// Offset of cell (n−1, `j`) in `dp`.
pub(super) fn final_slot(band: &Band, slots: usize, lanes: usize, trace: bool, j: usize) -> usize {
    let n = band.rows();
    let r = if trace { n - 1 } else { (n - 1) & 1 };
    (r * slots + j - band.lo[n - 1] as usize + 1) * lanes
}

//! One row of the `Lanes` schedule (many groups: independent, per-joint): the groups are
//! SIMD lanes, and blocks of up to four vectors stay in registers along the row.

use super::dp::Row;
use super::simd::{ldu, min2, stu};
use super::INF;
use crate::measure::Measure;

/// One row of the `Lanes` schedule: blocks of `B` vectors, then the remainder.
#[allow(clippy::too_many_arguments)] // the flat slices of one hot loop
#[inline(always)]
pub(super) fn lanes_row<M: Measure, const W: usize, const B: usize, const P: usize>(
    row: &Row<'_>,
    lanes: usize,
    parts: usize,
    frame: usize,
    bv: &[f32],
    bd: &[f32],
    w: &[f32],
    cur: &mut [f32],
) {
    let q = lanes / W;
    let mut q0 = 0;
    while q0 + B <= q {
        lanes_block::<M, W, B, P>(row, q0, lanes, parts, frame, bv, bd, w, cur);
        q0 += B;
    }
    match q - q0 {
        0 => {}
        1 => lanes_block::<M, W, 1, P>(row, q0, lanes, parts, frame, bv, bd, w, cur),
        2 => lanes_block::<M, W, 2, P>(row, q0, lanes, parts, frame, bv, bd, w, cur),
        3 => lanes_block::<M, W, 3, P>(row, q0, lanes, parts, frame, bv, bd, w, cur),
        _ => unreachable!("blocks hold at most four vectors"),
    }
}

/// One row of the `Lanes` schedule for the `B` vectors of lanes starting at vector `q0`.
///
/// `P` is the number of curves per group when known at compile time (1: independent
/// warping, where A's vectors stay in registers along the row), 0 for `parts`.
#[allow(clippy::too_many_arguments)] // the flat slices of one hot loop
#[inline(always)]
fn lanes_block<M: Measure, const W: usize, const B: usize, const P: usize>(
    row: &Row<'_>,
    q0: usize,
    lanes: usize,
    parts: usize,
    frame: usize,
    bv: &[f32],
    bd: &[f32],
    w: &[f32],
    cur: &mut [f32],
) {
    let (prev, plo, lo, hi) = (row.prev, row.plo, row.lo, row.hi);
    let parts = if P == 0 { parts } else { P };
    // Every unchecked access below stays inside these bounds.
    assert!((q0 + B) * W <= lanes && parts * lanes <= frame);
    assert!(row.av.len() >= frame && row.ad.len() >= frame && w.len() >= frame);
    assert!(bv.len() >= (hi + 1) * frame && bd.len() >= (hi + 1) * frame);
    assert!(lo >= plo && prev.len() >= (hi - plo + 2) * lanes);
    assert!(cur.len() >= (hi - lo + 2) * lanes);
    let off = |b: usize| (q0 + b) * W;
    let mut left = [[INF; W]; B];
    let mut diag = [[0.0f32; W]; B];
    // With `P` known, A's frame and the weights stay in registers along the row
    // (index `b * 3 + p`; `P` is at most 3 here).
    let mut va = [[0.0f32; W]; 12];
    let mut da = [[0.0f32; W]; 12];
    let mut wk = [[0.0f32; W]; 12];
    // SAFETY (all unchecked accesses): offsets are below the asserted lengths.
    unsafe {
        for b in 0..B {
            diag[b] = ldu::<W>(prev, (lo - plo) * lanes + off(b));
            for p in 0..P {
                let o = p * lanes + off(b);
                va[b * 3 + p] = ldu::<W>(row.av, o);
                da[b * 3 + p] = ldu::<W>(row.ad, o);
                wk[b * 3 + p] = ldu::<W>(w, o);
            }
        }
        let mut su = (lo - plo + 1) * lanes;
        let mut bj = lo * frame;
        let mut dst = lanes;
        for _ in lo..=hi {
            for b in 0..B {
                let up = ldu::<W>(prev, su + off(b));
                let mut c = [0.0f32; W];
                if P > 0 {
                    for p in 0..P {
                        let o = p * lanes + off(b);
                        let (vb, db) = (ldu::<W>(bv, bj + o), ldu::<W>(bd, bj + o));
                        let (x, y, z) = (&va[b * 3 + p], &da[b * 3 + p], &wk[b * 3 + p]);
                        for l in 0..W {
                            c[l] += z[l] * M::elem(x[l], y[l], vb[l], db[l]);
                        }
                    }
                } else {
                    for p in 0..parts {
                        let o = p * lanes + off(b);
                        let (a0, a1, wp) =
                            (ldu::<W>(row.av, o), ldu::<W>(row.ad, o), ldu::<W>(w, o));
                        let (vb, db) = (ldu::<W>(bv, bj + o), ldu::<W>(bd, bj + o));
                        for l in 0..W {
                            c[l] += wp[l] * M::elem(a0[l], a1[l], vb[l], db[l]);
                        }
                    }
                }
                let mut here = [0.0f32; W];
                for l in 0..W {
                    here[l] = c[l] + min2(left[b][l], min2(up[l], diag[b][l]));
                }
                stu::<W>(cur, dst + off(b), here);
                left[b] = here;
                diag[b] = up;
            }
            su += lanes;
            bj += frame;
            dst += lanes;
        }
    }
}

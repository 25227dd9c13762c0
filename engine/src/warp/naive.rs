//! A textbook scalar banded DTW: the in-run baseline of the benchmarks and an
//! independent reference for tests.
//!
//! One group at a time, one cell at a time, two full-length rows, no SIMD and no
//! repacking: what a straightforward port of the paper's recurrence looks like. It
//! uses the same [`Band`] and element measures as [`super::Warper`], so the costs
//! agree up to f32 summation order.

use super::{Band, Layout, Sequence};
use crate::measure::{Measure, MeasureKind};

/// Reusable buffers of [`cost`].
#[derive(Debug, Default)]
pub struct NaiveScratch {
    band: Band,
    prev: Vec<f32>,
    cur: Vec<f32>,
}

/// Cost of warping B onto A with `layout`'s groups and weights, radius `radius`, measure `kind`.
pub fn cost(
    a: &Sequence,
    b: &Sequence,
    layout: &Layout,
    radius: usize,
    kind: MeasureKind,
    scratch: &mut NaiveScratch,
) -> f32 {
    crate::with_measure!(kind, M => cost_m::<M>(a, b, layout, radius, scratch))
}

fn cost_m<M: Measure>(
    a: &Sequence,
    b: &Sequence,
    layout: &Layout,
    radius: usize,
    s: &mut NaiveScratch,
) -> f32 {
    let (n, m, c) = (a.frames(), b.frames(), a.curves);
    if n == 0 || m == 0 {
        return if n == m { 0.0 } else { f32::INFINITY };
    }
    s.band.compute(n, m, radius);
    let mut total = 0.0f32;
    for &(g0, g1) in &layout.ranges {
        s.prev.clear();
        s.prev.resize(m, f32::INFINITY);
        s.cur.clear();
        s.cur.resize(m, f32::INFINITY);
        for i in 0..n {
            let (lo, hi) = (s.band.lo[i] as usize, s.band.hi[i] as usize);
            s.cur.fill(f32::INFINITY);
            for j in lo..=hi {
                let mut e = 0.0f32;
                for k in g0 as usize..g1 as usize {
                    e += layout.weights[k]
                        * M::elem(
                            a.values[i * c + k],
                            a.derivs[i * c + k],
                            b.values[j * c + k],
                            b.derivs[j * c + k],
                        );
                }
                let best = if i == 0 && j == 0 {
                    0.0
                } else {
                    let mut x = f32::INFINITY;
                    if i > 0 {
                        x = x.min(s.prev[j]);
                        if j > 0 {
                            x = x.min(s.prev[j - 1]);
                        }
                    }
                    if j > 0 {
                        x = x.min(s.cur[j - 1]);
                    }
                    x
                };
                s.cur[j] = e + best;
            }
            std::mem::swap(&mut s.prev, &mut s.cur);
        }
        total += s.prev[m - 1];
    }
    total
}

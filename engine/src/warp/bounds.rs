//! Lower bounds of the banded warping cost: LB_Kim and LB_Keogh.
//!
//! A lower bound is a cheap number that never exceeds [`Warper::cost`](super::Warper::cost)
//! for the same [`WarpConfig`](super::WarpConfig), lengths and [`Layout`]. The
//! classifier uses them under the project's decision rule (docs/method.md, *Scores*:
//! the winner is the nearest prototype over all clusters, its gates are checked after),
//! visiting the clusters nearest bound first with `best` the lowest cost found so far:
//!
//! - `lb > best` ⇒ `cost ≥ lb > best` ⇒ the cluster cannot win: skip it without
//!   warping. The test must be **strict**: a cluster whose cost equals `best` exactly
//!   may still win the tie (the lower index wins), and a bound may equal its cost.
//! - Otherwise warp with [`Warper::cost_below`](super::Warper::cost_below)`(…, best)`,
//!   which abandons as soon as the cost is certain to exceed `best`.
//!
//! Neither step can change a label or a score: they only skip work whose result
//! would have been discarded (the winner's gates are then checked on its exact cost).
//! Check the cheap bound first: [`lb_kim`] costs a few cells, [`lb_keogh`] one pass over
//! the candidate, the warp a band of cells.
//!
//! # Geometry
//!
//! The prototype A is the row series (`n` frames), the candidate B the column series
//! (`m` frames), exactly as in [`Warper`](super::Warper)`::cost(a, b)`. A warping path
//! visits every column `j` of B at least once, in a row of the band's column range
//! `R(j) = { i : lo_i ≤ j ≤ hi_i }` (an interval, from [`Band`]). The [`Envelope`]
//! holds, per column and curve, the minimum and maximum of A's values and of A's
//! derivatives over `R(j)`. With `δv` the distance of B's value to the value envelope
//! and `δd` that of B's derivative to the derivative envelope, every cell of column
//! `j` costs at least `M::elem` evaluated at gaps `(δv, δd)`:
//!
//! | measure | bound per column and curve |
//! |---|---|
//! | `dtw` | `δv` |
//! | `ddtw` | `δd²` |
//! | `vddtw` | `δv · δd` |
//! | `vddtw-sum` | `sqrt(δv² + δd²)` |
//!
//! (Every measure's element cost depends only on `|Δv|` and `|Δd|` and grows with
//! each, which is all the bound needs.) Summed over columns and over curves with the
//! layout's weights this bounds the independent cost (each curve's cheapest path),
//! which in turn is `≤` the per-joint cost `≤` the dependent cost, since sharing a
//! path only constrains the choice. So [`lb_keogh`] is valid for every mode.
//!
//! [`lb_kim`] uses the cells every path must visit: (0, 0) and (n−1, m−1), and, when
//! the path has at least four cells, the cheapest of the second cells {(1,0), (0,1),
//! (1,1)} and of the second-to-last ones, per group of the layout (so it is tighter
//! for coupled modes).
//!
//! # Rounding
//!
//! The bounds are summed in f64 and then lowered by a relative margin of
//! `2·(n + m + curves)·2⁻²⁴`, which covers the rounding of the kernel's own f32
//! sums; the returned f32 never exceeds the cost the kernel returns.

use super::band::Band;
pub use super::candidate::{
    lb_keogh_blocks_below, lb_keogh_rows, lb_keogh_rows_below, CandidateEnvelope, RowBlocks, BLOCK,
};
use super::{Layout, Sequence};
use crate::measure::{Measure, MeasureKind};

/// Value and derivative envelopes of a prototype A for candidates of one length and band.
///
/// Build once per prototype, candidate length and radius (a live window has a fixed
/// length, so a classifier builds one per prototype); [`Envelope::recompute`] reuses
/// the storage.
#[derive(Clone, Debug, Default)]
pub struct Envelope {
    n_a: usize,
    n_b: usize,
    radius: usize,
    curves: usize,
    band: Band,
    /// Row range `R(j)` of every column of B.
    rows: Vec<(u32, u32)>,
    /// Time-major `n_b × curves`: min and max of A's values over `R(j)`.
    lower: Vec<f32>,
    upper: Vec<f32>,
    /// The same for A's derivatives.
    dlower: Vec<f32>,
    dupper: Vec<f32>,
    /// A's frames 0, 1, n−2, n−1 (values, then derivatives) for LB_Kim.
    kim_v: Vec<f32>,
    kim_d: Vec<f32>,
    /// Monotone deques of the sliding min/max.
    qmin: Vec<u32>,
    qmax: Vec<u32>,
}

impl Envelope {
    /// Row range of every column of B and the value envelope's lower and upper curves, for
    /// the engine's tests in `tests/it/engine/`.
    #[doc(hidden)]
    pub fn rows_and_bounds(&self) -> (&[(u32, u32)], &[f32], &[f32]) {
        (&self.rows, &self.lower, &self.upper)
    }

    /// The envelope of prototype `a` for candidates of `n_b` frames with Sakoe-Chiba radius `band`.
    pub fn new(a: &Sequence, n_b: usize, band: usize) -> Self {
        let mut e = Envelope::default();
        e.recompute(a, n_b, band);
        e
    }

    /// Recomputes for another prototype, length or radius, reusing the storage
    /// (no allocation once the buffers are large enough). O((n + n_b) · curves).
    pub fn recompute(&mut self, a: &Sequence, n_b: usize, band: usize) {
        let (n, c) = (a.frames(), a.curves);
        self.n_a = n;
        self.n_b = n_b;
        self.radius = band;
        self.curves = c;
        self.band.compute(n, n_b, band);
        self.rows.clear();
        for buf in [
            &mut self.lower,
            &mut self.upper,
            &mut self.dlower,
            &mut self.dupper,
        ] {
            buf.clear();
            buf.resize(n_b * c, 0.0);
        }
        self.kim_v.clear();
        self.kim_d.clear();
        if n == 0 || n_b == 0 {
            return;
        }
        // R(j) = [first row whose hi reaches j, last row whose lo is ≤ j]; rows connect,
        // so the first such row also has lo ≤ j. Both ends grow with j.
        let (mut first, mut last) = (0usize, 0usize);
        for j in 0..n_b {
            while (self.band.hi[first] as usize) < j {
                first += 1;
            }
            while last + 1 < n && self.band.lo[last + 1] as usize <= j {
                last += 1;
            }
            self.rows.push((first as u32, last as u32));
        }
        let rows = &self.rows;
        for k in 0..c {
            sliding(
                &a.values,
                c,
                k,
                rows,
                &mut self.qmin,
                &mut self.qmax,
                &mut self.lower,
                &mut self.upper,
            );
            sliding(
                &a.derivs,
                c,
                k,
                rows,
                &mut self.qmin,
                &mut self.qmax,
                &mut self.dlower,
                &mut self.dupper,
            );
        }
        for i in [0, 1.min(n - 1), n.saturating_sub(2), n - 1] {
            self.kim_v.extend_from_slice(&a.values[i * c..(i + 1) * c]);
            self.kim_d.extend_from_slice(&a.derivs[i * c..(i + 1) * c]);
        }
    }

    /// Frames of the prototype.
    pub fn prototype_len(&self) -> usize {
        self.n_a
    }

    /// Frames of the candidates this envelope is for.
    pub fn candidate_len(&self) -> usize {
        self.n_b
    }

    /// The Sakoe-Chiba radius this envelope is for.
    pub fn radius(&self) -> usize {
        self.radius
    }

    /// Lower and upper value envelope at column `j`, curve `k`.
    pub fn values_at(&self, j: usize, k: usize) -> (f32, f32) {
        let at = j * self.curves + k;
        (self.lower[at], self.upper[at])
    }

    /// Lower and upper derivative envelope at column `j`, curve `k`.
    pub fn derivs_at(&self, j: usize, k: usize) -> (f32, f32) {
        let at = j * self.curves + k;
        (self.dlower[at], self.dupper[at])
    }

    fn check(&self, b: &Sequence, layout: &Layout) {
        assert_eq!(
            b.frames(),
            self.n_b,
            "the envelope was built for another candidate length"
        );
        assert_eq!(b.curves, self.curves, "B has the wrong number of curves");
        assert_eq!(
            layout.curves(),
            self.curves,
            "the layout has the wrong number of curves"
        );
    }

    /// Lowers an f64 bound by the rounding margin of the kernel's f32 sums.
    fn lower_bound(&self, lb: f64) -> f32 {
        lower_by_margin(lb, self.n_a, self.n_b, self.curves)
    }
}

/// Lowers an f64 bound of an `n × m` warp of `curves` curves by the rounding margin of
/// the kernel's f32 sums, so that the f32 result never exceeds the kernel's cost.
pub(super) fn lower_by_margin(lb: f64, n: usize, m: usize, curves: usize) -> f32 {
    let u = f32::EPSILON as f64 / 2.0;
    let margin = 2.0 * (n + m + curves + 4) as f64 * u;
    let x = lb * (1.0 - margin);
    let f = x as f32;
    // `as` rounds to nearest; step down when that went up.
    if f as f64 > x {
        next_down(f)
    } else {
        f
    }
}

/// The largest f32 below a finite positive or zero `f` (`f32::next_down` needs Rust 1.86).
fn next_down(f: f32) -> f32 {
    if f == 0.0 {
        -f32::from_bits(1)
    } else if f > 0.0 {
        f32::from_bits(f.to_bits() - 1)
    } else {
        f32::from_bits(f.to_bits() + 1)
    }
}

/// Sliding min and max of curve `k` of `src` (time-major, `c` wide) over the row windows `rows`.
#[allow(clippy::too_many_arguments)] // two deques and two outputs of one pass
fn sliding(
    src: &[f32],
    c: usize,
    k: usize,
    rows: &[(u32, u32)],
    qmin: &mut Vec<u32>,
    qmax: &mut Vec<u32>,
    lower: &mut [f32],
    upper: &mut [f32],
) {
    let x = |i: u32| src[i as usize * c + k];
    qmin.clear();
    qmax.clear();
    let (mut hmin, mut hmax) = (0usize, 0usize);
    let mut next = 0u32;
    for (j, &(first, last)) in rows.iter().enumerate() {
        while next <= last {
            let v = x(next);
            while qmin.len() > hmin && x(*qmin.last().unwrap()) >= v {
                qmin.pop();
            }
            qmin.push(next);
            while qmax.len() > hmax && x(*qmax.last().unwrap()) <= v {
                qmax.pop();
            }
            qmax.push(next);
            next += 1;
        }
        while qmin[hmin] < first {
            hmin += 1;
        }
        while qmax[hmax] < first {
            hmax += 1;
        }
        lower[j * c + k] = x(qmin[hmin]);
        upper[j * c + k] = x(qmax[hmax]);
    }
}

/// Distance of `x` to the interval `[lo, hi]`.
#[inline(always)]
fn gap(x: f32, lo: f32, hi: f32) -> f32 {
    if x > hi {
        x - hi
    } else if x < lo {
        lo - x
    } else {
        0.0
    }
}

/// LB_Keogh of warping candidate `b` onto the prototype of `env` (see the module docs):
/// never above [`Warper::cost`](super::Warper::cost) for any mode with `layout`'s weights.
///
/// # Panics
/// When `b` does not have the envelope's candidate length or curve count.
pub fn lb_keogh(env: &Envelope, b: &Sequence, layout: &Layout, measure: MeasureKind) -> f32 {
    env.check(b, layout);
    if env.n_a == 0 || env.n_b == 0 {
        return 0.0;
    }
    crate::with_measure!(measure, M => keogh::<M>(env, b, layout))
}

fn keogh<M: Measure>(env: &Envelope, b: &Sequence, layout: &Layout) -> f32 {
    let c = env.curves;
    let mut total = 0.0f64;
    for j in 0..env.n_b {
        let at = j * c;
        let mut col = 0.0f32;
        for k in 0..c {
            let dv = gap(b.values[at + k], env.lower[at + k], env.upper[at + k]);
            let dd = gap(b.derivs[at + k], env.dlower[at + k], env.dupper[at + k]);
            // The measure at a pair whose gaps are exactly (δv, δd).
            col += layout.weights[k] * M::elem(0.0, 0.0, dv, dd);
        }
        total += col as f64;
    }
    env.lower_bound(total)
}

/// LB_Kim of warping candidate `b` onto the prototype of `env`: the cells every path
/// visits (see the module docs), per group of `layout`, so it bounds the cost of the
/// mode `layout` was built for.
///
/// # Panics
/// When `b` does not have the envelope's candidate length or curve count.
pub fn lb_kim(env: &Envelope, b: &Sequence, layout: &Layout, measure: MeasureKind) -> f32 {
    env.check(b, layout);
    if env.n_a == 0 || env.n_b == 0 {
        return 0.0;
    }
    crate::with_measure!(measure, M => kim::<M>(env, b, layout))
}

fn kim<M: Measure>(env: &Envelope, b: &Sequence, layout: &Layout) -> f32 {
    let (n, m, c) = (env.n_a, env.n_b, env.curves);
    // Rows 0, 1, n−2, n−1 of A are kept in slots 0..4 of `kim_v`/`kim_d`.
    let cell = |slot: usize, j: usize, r: (u32, u32)| -> f64 {
        let mut s = 0.0f64;
        for k in r.0 as usize..r.1 as usize {
            let e = M::elem(
                env.kim_v[slot * c + k],
                env.kim_d[slot * c + k],
                b.values[j * c + k],
                b.derivs[j * c + k],
            );
            s += (layout.weights[k] * e) as f64;
        }
        s
    };
    let mut total = 0.0f64;
    for &r in &layout.ranges {
        total += cell(0, 0, r);
        if n + m > 2 {
            total += cell(3, m - 1, r);
        }
        if n.max(m) >= 4 {
            // Second cell: (1,0), (0,1) or (1,1); second-to-last: (n−2,m−1), (n−1,m−2), (n−2,m−2).
            let mut second = f64::INFINITY;
            let mut penult = f64::INFINITY;
            if n >= 2 {
                second = second.min(cell(1, 0, r));
                penult = penult.min(cell(2, m - 1, r));
            }
            if m >= 2 {
                second = second.min(cell(0, 1, r));
                penult = penult.min(cell(3, m - 2, r));
            }
            if n >= 2 && m >= 2 {
                second = second.min(cell(1, 1, r));
                penult = penult.min(cell(2, m - 2, r));
            }
            total += second + penult;
        }
    }
    env.lower_bound(total)
}

//! The loop both bounds share: per item (a row, or a block of rows) and curve, the
//! measure at the gaps of the prototype's interval to B's envelope, weighted and summed,
//! stopping once the total exceeds the limit.

use super::{greater, CandidateEnvelope};
use crate::measure::{Measure, MeasureKind};
use crate::warp::kernel::{isa, uses, Isa};
use crate::warp::{Layout, Sequence};

#[cfg(target_arch = "x86_64")]
use super::avx2::{row_avx2, sum_avx2};

/// Sums `side` against B's envelope table of radius `r` (built first if missing) at the
/// centres the geometry `key` keeps for rows or for `blocks`, in `order`, stopping above
/// `abandon_above`; the per-item sums go to `env.rest` and the count to `env.summed`.
#[allow(clippy::too_many_arguments)] // one bound's inputs
pub(super) fn summed<M: Measure>(
    env: &mut CandidateEnvelope,
    b: &Sequence,
    key: (usize, usize, usize),
    r: usize,
    blocks: bool,
    side: Side,
    layout: &Layout,
    abandon_above: f32,
    order: &[u32],
) -> f64 {
    env.built = 0;
    let s = env.slot::<M>(b, r, blocks);
    let (m, c) = (env.m, env.curves);
    // Where `geometry()` made or found it (fields, not a method: `env`'s buffers are
    // borrowed mutably below while `g` is).
    let g = if env.one == Some(key) {
        &env.one_geometry
    } else {
        match env.shared.get(&key) {
            Some(g) => g,
            None => &env.geometry[&key],
        }
    };
    let centre = if blocks { &g.block_centre } else { &g.centre };
    let tab = &env.tables[s * 4 * m * c..(s + 1) * 4 * m * c];
    let job = Job {
        tab,
        m,
        c,
        side,
        centre,
        w: &layout.weights,
        abandon_above: abandon_above as f64,
        order,
    };
    let (elems, rest) = (&mut env.elems, &mut env.rest);
    let (total, n) = match isa() {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: `isa()` returns Avx2/Avx512 only when the CPU has AVX2 and FMA.
        Isa::Avx2 | Isa::Avx512 => unsafe { sum_avx2::<M>(&job, elems, rest) },
        _ => sum::<M, false>(&job, elems, rest),
    };
    env.summed = n;
    total
}

/// A prototype's side of a bound: per item (a row, or a block of rows) and curve, the
/// interval its values and derivatives lie in, item-major in the order the bound sums
/// them; `count` rows per item (`None`: one).
#[derive(Clone, Copy)]
pub(super) struct Side<'a> {
    pub(super) vlo: &'a [f32],
    pub(super) vhi: &'a [f32],
    pub(super) dlo: &'a [f32],
    pub(super) dhi: &'a [f32],
    pub(super) count: Option<&'a [f32]>,
}

/// One bound's sum (see [`sum`]): B's envelope table, `m` frames of `c` curves (the value
/// minima, maxima, then the same for the derivatives), A's `side`, the envelope centre of
/// every item, the curve weights, the limit and the order the items are summed in.
#[derive(Clone, Copy)]
pub(super) struct Job<'a> {
    tab: &'a [f32],
    m: usize,
    c: usize,
    side: Side<'a>,
    centre: &'a [u32],
    w: &'a [f32],
    abandon_above: f64,
    order: &'a [u32],
}

/// Distance of the interval `[alo, ahi]` to `[lo, hi]` (0 where they meet), branch-free.
#[inline(always)]
pub(super) fn gap(alo: f32, ahi: f32, lo: f32, hi: f32) -> f32 {
    greater(greater(alo - hi, lo - ahi), 0.0)
}

pub(super) const LANES: usize = 8;

/// A lower bound of `M` at gaps `dv`, `dd`: the measure itself, except that VDDTW-sum's
/// `sqrt(dv² + dd²)` is bounded by the octagon `max(dv, dd, (dv + dd)/√2)` (at least
/// 0.92 of it, no square root: a bound runs a square root per curve per row, the one
/// slow instruction of its loop).
#[inline(always)]
pub(super) fn gap_elem<M: Measure>(dv: f32, dd: f32) -> f32 {
    match M::KIND {
        MeasureKind::VddtwSum => {
            greater(greater(dv, dd), (dv + dd) * std::f32::consts::FRAC_1_SQRT_2)
        }
        _ => M::elem(0.0, 0.0, dv, dd),
    }
}

/// Σ over items `r` of A (rows, or blocks of rows: `job.side`) and curves `k` of
/// `count · w_k · M(gaps of A's interval to B's envelope at centre[order[r]])`: each item
/// summed in f32 across 8 lanes (stored at its index `order[r]` in `rows`, which is left
/// shorter than `centre` when stopped early), then in f64 in `order` (empty: first to
/// last), until the total exceeds `abandon_above`; with the items summed.
#[inline(always)]
pub(super) fn sum<M: Measure, const AVX: bool>(
    job: &Job<'_>,
    e: &mut Vec<f32>,
    rows: &mut Vec<f32>,
) -> (f64, usize) {
    let Job {
        tab,
        m,
        c,
        side: a,
        centre,
        w,
        abandon_above,
        order,
    } = *job;
    let (uv, ud) = uses::<M>();
    let mc = m * c;
    let (vlo, rest) = tab.split_at(mc);
    let (vhi, rest) = rest.split_at(mc);
    let (dlo, dhi) = rest.split_at(mc);
    // Fewer curves than a lane: element bounds go through a buffer padded to a lane.
    let padded = c.div_ceil(LANES) * LANES;
    e.clear();
    e.resize(padded, 0.0);
    let w = &w[..c];
    let whole = c / LANES * LANES;
    // Weights of the last lane `[c − LANES, c)`: zero where it overlaps whole lanes.
    let mut tail_w = [0.0f32; LANES];
    if c >= LANES {
        let overlap = LANES - (c - whole);
        tail_w[overlap..].copy_from_slice(&w[whole..]);
    }
    let mut total = 0.0f64;
    let n = centre.len();
    rows.clear();
    rows.resize(n, 0.0);
    for r in 0..n {
        let i = if order.is_empty() {
            r
        } else {
            order[r] as usize
        };
        let t = centre[i];
        let (at, ai) = (t as usize * c, r * c);
        let (alo, ahi) = (&a.vlo[ai..ai + c], &a.vhi[ai..ai + c]);
        let (blo, bhi) = (&a.dlo[ai..ai + c], &a.dhi[ai..ai + c]);
        let (vl, vh) = (&vlo[at..at + c], &vhi[at..at + c]);
        let (dl, dh) = (&dlo[at..at + c], &dhi[at..at + c]);
        let x = [alo, ahi, vl, vh, blo, bhi, dl, dh];
        #[cfg(target_arch = "x86_64")]
        let avx = AVX && c >= LANES;
        #[cfg(not(target_arch = "x86_64"))]
        let avx = false;
        let mut row = if avx {
            #[cfg(target_arch = "x86_64")]
            // SAFETY: `AVX` is set only by `sum_avx2`, called once AVX2 and FMA are known.
            unsafe {
                row_avx2::<M>(&x, c, w, &tail_w)
            }
            #[cfg(not(target_arch = "x86_64"))]
            unreachable!()
        } else if c >= LANES {
            // Whole lanes of fixed width (so they vectorise), then one lane ending at `c`
            // that overlaps the last whole one, with the overlap's weights zeroed.
            let mut acc = [0.0f32; LANES];
            for k0 in (0..whole).step_by(LANES) {
                lane_add::<M>(&mut acc, &x, k0, w[k0..k0 + LANES].try_into().unwrap());
            }
            if whole < c {
                lane_add::<M>(&mut acc, &x, c - LANES, &tail_w);
            }
            acc.iter().sum()
        } else {
            let e = &mut e[..c];
            for (k, e) in e.iter_mut().enumerate() {
                let dv = if uv {
                    gap(alo[k], ahi[k], vl[k], vh[k])
                } else {
                    0.0
                };
                let dd = if ud {
                    gap(blo[k], bhi[k], dl[k], dh[k])
                } else {
                    0.0
                };
                *e = w[k] * gap_elem::<M>(dv, dd);
            }
            lanes_sum(e)
        };
        if let Some(count) = a.count {
            row *= count[r];
        }
        rows[i] = row;
        total += row as f64;
        if total > abandon_above {
            // Shorter than `centre`: the caller sees it stopped.
            rows.truncate(r.min(n - 1));
            return (total, r + 1);
        }
    }
    (total, n)
}

/// `acc[l] += w[l] · M(gaps of A to B's envelope)` at curve `k0 + l`; `x` holds, from
/// curve 0, A's value interval, the value envelope's min and max, then the same for
/// the derivatives. A function of its own, not a closure: a closure is not inlined into
/// the caller's `target_feature` and then runs without AVX (measured 8× slower).
#[inline(always)]
fn lane_add<M: Measure>(acc: &mut [f32; LANES], x: &[&[f32]; 8], k0: usize, w: &[f32; LANES]) {
    let (uv, ud) = uses::<M>();
    let lane = |i: usize| -> &[f32; LANES] { x[i][k0..k0 + LANES].try_into().unwrap() };
    let (alo, ahi, vl, vh) = (lane(0), lane(1), lane(2), lane(3));
    let (blo, bhi, dl, dh) = (lane(4), lane(5), lane(6), lane(7));
    let (mut dv, mut dd) = ([0.0f32; LANES], [0.0f32; LANES]);
    if uv {
        for l in 0..LANES {
            dv[l] = gap(alo[l], ahi[l], vl[l], vh[l]);
        }
    }
    if ud {
        for l in 0..LANES {
            dd[l] = gap(blo[l], bhi[l], dl[l], dh[l]);
        }
    }
    for l in 0..LANES {
        acc[l] += w[l] * gap_elem::<M>(dv[l], dd[l]);
    }
}

/// Sum of `x` in 8 lanes, the padding past `x.len()` to a whole lane being zero.
#[inline(always)]
fn lanes_sum(x: &[f32]) -> f32 {
    let mut acc = [0.0f32; LANES];
    let mut chunks = x.chunks_exact(LANES);
    for ch in &mut chunks {
        for (s, &v) in acc.iter_mut().zip(ch) {
            *s += v;
        }
    }
    for (s, &v) in acc.iter_mut().zip(chunks.remainder()) {
        *s += v;
    }
    acc.iter().sum()
}

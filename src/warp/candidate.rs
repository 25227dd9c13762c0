//! LB_Keogh from the candidate's side: one set of envelopes of the candidate B serves
//! the bounds of B against every prototype.
//!
//! [`lb_keogh`](super::bounds::lb_keogh) envelopes the prototype A per candidate length,
//! which a classifier must rebuild (or store) for every prototype and every window
//! length a recogniser tries. This bound swaps the roles: every warping path visits
//! every row `i` of A at least once, in a column of the band's row range
//! `[lo_i, hi_i]`, so the row costs at least the measure at the gaps of A's frame `i`
//! to B's envelope over those columns. Summed over rows (and over curves with the
//! layout's weights) this bounds the independent cost, hence every mode, exactly like
//! the column form.
//!
//! B's envelope is kept as sliding windows of a fixed radius `r` (van Herk / Gil-Werman:
//! three passes over B, vectorised across curves, independent of any prototype). Each
//! row's range is covered by one window `[t − r, t + r]` (clipped to B), a superset of
//! `[lo_i, hi_i]` of at most one extra column either side in the band's interior, so
//! the bound stays valid and nearly as tight. A classifier builds the few radii its
//! prototypes need once per candidate ([`CandidateEnvelope::reset`]), then each bound is
//! one pass over the prototype's frames.

use super::band::Band;
use super::bounds::lower_by_margin;
use super::kernel::{isa, uses, Isa};
use super::{Layout, Sequence};
use crate::measure::{Measure, MeasureKind};

/// Radii kept at once; a model's prototypes of very different lengths may need more,
/// which then evict the oldest.
const SLOTS: usize = 8;

/// Band geometries kept: a recogniser needs (window lengths × prototypes) of them, 600 for
/// 60 prototypes; more than this (offline runs over clips of many lengths) starts over.
const GEOMETRIES: usize = 16384;

/// Sliding-window envelopes of one candidate B, built on demand per radius. Reuses its
/// storage: no allocation once warmed up on the longest candidate.
#[derive(Clone, Debug, Default)]
pub struct CandidateEnvelope {
    m: usize,
    curves: usize,
    /// Radius of each slot's table for the current candidate (`usize::MAX`: none).
    radii: Vec<usize>,
    /// Per slot: value min, value max, derivative min, derivative max, each
    /// `m × curves` time-major.
    /// `SLOTS` tables side by side, each `4 × m × curves`: one buffer, grown only when
    /// a longer candidate arrives, so nothing allocates after the longest.
    tables: Vec<f32>,
    /// The slot to overwrite next when all are taken.
    victim: usize,
    /// The least radius of a table for the current candidate ([`CandidateEnvelope::cover`]),
    /// for rows and for blocks of rows.
    floor: usize,
    block_floor: usize,
    /// Van Herk / Gil-Werman block prefix and suffix scratch.
    g: Vec<f32>,
    h: Vec<f32>,
    band: Band,
    /// Per (prototype frames, candidate frames, band radius): the covering radius and
    /// the window centre of every row. Kept across candidates: a recogniser's few
    /// window lengths meet the same prototypes every round.
    /// (FxHash: the std SipHash of these three integers cost ~3 % of a recogniser's time,
    /// a few lookups per prototype per window.)
    geometry: rustc_hash::FxHashMap<(usize, usize, usize), Geometry>,
    /// One row's element bounds.
    elems: Vec<f32>,
    /// Rows (or blocks) the last bound summed before it stopped.
    summed: usize,
    /// Cells of table building the last bound did.
    built: u64,
    /// Per row of the last prototype: its bound, then (in place) the bound of the rows
    /// after it.
    rest: Vec<f32>,
}

impl CandidateEnvelope {
    /// An empty envelope; [`CandidateEnvelope::reset`] binds it to a candidate.
    pub fn new() -> Self {
        CandidateEnvelope::default()
    }

    /// Binds to candidate `b`, dropping the tables of the previous one. Call it whenever
    /// the candidate changes: [`lb_keogh_rows`] must then be given this same `b`.
    pub fn reset(&mut self, b: &Sequence) {
        self.m = b.frames();
        self.curves = b.curves;
        self.radii.resize(SLOTS, usize::MAX);
        // Grown, never shrunk: every cell a bound reads is written by `slot` first.
        let need = SLOTS * 4 * self.m * self.curves;
        if self.tables.len() < need {
            self.tables.resize(need, 0.0);
        }
        self.radii.fill(usize::MAX);
        self.victim = 0;
        self.floor = 0;
        self.block_floor = 0;
    }

    /// Makes every later bound against this candidate use an envelope at least as wide as
    /// prototypes of `n` frames need with band radius `radius`. A bound's envelope may be
    /// wider than its rows need (each row's window still covers its band range, so it still
    /// bounds, a little looser), and a classifier that covers all its prototypes first
    /// builds one envelope table per candidate instead of one per distinct radius.
    pub fn cover(&mut self, n: usize, radius: usize) {
        let g = self.geometry(n, radius);
        let (r, block_r) = (g.r, g.block_r);
        self.floor = self.floor.max(r);
        self.block_floor = self.block_floor.max(block_r);
    }
    /// Where prototypes of `n` frames meet the current candidate (kept in `geometry`).
    fn geometry(&mut self, n: usize, radius: usize) -> &Geometry {
        let m = self.m;
        if self.geometry.len() >= GEOMETRIES && !self.geometry.contains_key(&(n, m, radius)) {
            // Offline use meets many lengths: start over rather than grow without bound.
            self.geometry.clear();
        }
        let band = &mut self.band;
        self.geometry.entry((n, m, radius)).or_insert_with(|| {
            band.compute(n, m, radius);
            let ranges: Vec<(usize, usize)> = band
                .lo
                .iter()
                .zip(&band.hi)
                .map(|(&lo, &hi)| (lo as usize, hi as usize))
                .collect();
            let (r, centre) = covering(&ranges, m);
            // A block's range is the union of its rows' (they are monotone in the row).
            let blocks: Vec<(usize, usize)> = ranges
                .chunks(BLOCK)
                .map(|b| (b[0].0, b[b.len() - 1].1))
                .collect();
            let (block_r, block_centre) = covering(&blocks, m);
            Geometry {
                r,
                centre,
                block_r,
                block_centre,
            }
        })
    }

    /// Per row `i` of the prototype of the last [`lb_keogh_rows`] call, a lower bound of
    /// what rows `i+1..n` add to the cost of any path: for
    /// [`Warper::cost_below_rest`](super::Warper::cost_below_rest).
    pub fn rest(&self) -> &[f32] {
        &self.rest
    }

    /// How many rows of the prototype the last [`lb_keogh_rows_below`] summed (all of
    /// them unless it stopped early), or blocks [`lb_keogh_blocks_below`] summed.
    pub fn rows_summed(&self) -> usize {
        self.summed
    }

    /// The work of the last bound in cells of a dynamic program (one curve of one band
    /// cell, ≈ 0.33 ns with AVX2; see `classify::Cells`): two per curve of each row or
    /// block it summed (measured 0.6–0.75 ns), plus the envelope table it built first when
    /// it was the first bound to need that radius for this candidate, five per candidate
    /// value (measured 1.6 ns: four sliding passes). A table costs as much as a few whole
    /// bounds, so a caller keeping a budget must count it.
    pub fn work(&self) -> u64 {
        2 * (self.summed * self.curves) as u64 + self.built
    }

    /// The slot holding B's table of radius `r`, built when missing.
    fn slot<M: Measure>(&mut self, b: &Sequence, r: usize) -> usize {
        if let Some(s) = self.radii.iter().position(|&x| x == r) {
            return s;
        }
        let s = match self.radii.iter().position(|&x| x == usize::MAX) {
            Some(s) => s,
            None => {
                let s = self.victim;
                self.victim = (s + 1) % SLOTS;
                s
            }
        };
        let (m, c) = (self.m, self.curves);
        self.built += 5 * (m * c) as u64;
        let (uv, ud) = uses::<M>();
        let tab = &mut self.tables[s * 4 * m * c..(s + 1) * 4 * m * c];
        let (v, d) = tab.split_at_mut(2 * m * c);
        if uv {
            envelope(&b.values, m, c, r, &mut self.g, &mut self.h, v);
        }
        if ud {
            envelope(&b.derivs, m, c, r, &mut self.g, &mut self.h, d);
        }
        self.radii[s] = r;
        s
    }
}

/// Rows of a prototype summarised together by [`RowBlocks`].
pub const BLOCK: usize = 8;

/// Where one prototype length meets the current candidate length.
#[derive(Clone, Debug)]
struct Geometry {
    /// The least radius whose window covers every row's band range.
    r: usize,
    /// Each row's window centre.
    centre: Vec<u32>,
    /// The same for blocks of [`BLOCK`] rows (the union of their ranges).
    block_r: usize,
    block_centre: Vec<u32>,
}

/// The smallest radius whose window covers each of `ranges` (column ranges of a candidate
/// of `m` frames), and each range's window centre.
fn covering(ranges: &[(usize, usize)], m: usize) -> (usize, Vec<u32>) {
    let r = ranges
        .iter()
        .map(|&(lo, hi)| (hi - lo).div_ceil(2))
        .max()
        .unwrap_or(0);
    let centre = ranges
        .iter()
        .map(|&(lo, hi)| {
            // Against the left edge the window clips to [0, hi]; elsewhere it starts
            // at lo. A wider window around the same centre covers the range too.
            let t = if lo == 0 {
                hi.saturating_sub(r)
            } else {
                (lo + r).min(m - 1)
            };
            t as u32
        })
        .collect();
    (r, centre)
}

#[inline(always)]
fn lesser(a: f32, b: f32) -> f32 {
    if a < b {
        a
    } else {
        b
    }
}

#[inline(always)]
fn greater(a: f32, b: f32) -> f32 {
    if a > b {
        a
    } else {
        b
    }
}

/// `out[..m·c]` = min and `out[m·c..]` = max of `x` over columns `[t − r, t + r] ∩ [0, m)`
/// for every `t`, per curve. Exact (no wider than the clipped window).
fn envelope(
    x: &[f32],
    m: usize,
    c: usize,
    r: usize,
    g: &mut Vec<f32>,
    h: &mut Vec<f32>,
    out: &mut [f32],
) {
    let (lo, hi) = out.split_at_mut(m * c);
    match isa() {
        #[cfg(target_arch = "x86_64")]
        Isa::Avx2 | Isa::Avx512 => {
            // SAFETY: `isa()` returns Avx2/Avx512 only when the CPU has AVX2 and FMA.
            unsafe {
                sweep_avx2::<false>(x, m, c, r, g, h, lo);
                sweep_avx2::<true>(x, m, c, r, g, h, hi);
            }
        }
        _ => {
            sweep::<false>(x, m, c, r, g, h, lo);
            sweep::<true>(x, m, c, r, g, h, hi);
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn sweep_avx2<const MAX: bool>(
    x: &[f32],
    m: usize,
    c: usize,
    r: usize,
    g: &mut Vec<f32>,
    h: &mut Vec<f32>,
    out: &mut [f32],
) {
    sweep::<MAX>(x, m, c, r, g, h, out)
}

/// One van Herk / Gil-Werman sliding min (or max) over blocks of `w = 2r + 1` columns.
#[inline(always)]
fn sweep<const MAX: bool>(
    x: &[f32],
    m: usize,
    c: usize,
    r: usize,
    g: &mut Vec<f32>,
    h: &mut Vec<f32>,
    out: &mut [f32],
) {
    let op = |a: f32, b: f32| if MAX { greater(a, b) } else { lesser(a, b) };
    let w = 2 * r + 1;
    // Every cell below is written before it is read: grow only.
    for buf in [&mut *g, &mut *h] {
        if buf.len() < m * c {
            buf.resize(m * c, 0.0);
        }
    }
    // g: running extreme from each block's start; h: from each block's end.
    for t in 0..m {
        let row = &x[t * c..(t + 1) * c];
        if t % w == 0 {
            g[t * c..(t + 1) * c].copy_from_slice(row);
        } else {
            let (before, here) = g.split_at_mut(t * c);
            let prev = &before[(t - 1) * c..];
            for ((o, &p), &v) in here[..c].iter_mut().zip(prev).zip(row) {
                *o = op(p, v);
            }
        }
    }
    for t in (0..m).rev() {
        let row = &x[t * c..(t + 1) * c];
        if t % w == w - 1 || t == m - 1 {
            h[t * c..(t + 1) * c].copy_from_slice(row);
        } else {
            let (here, after) = h.split_at_mut((t + 1) * c);
            let next = &after[..c];
            for ((o, &n), &v) in here[t * c..].iter_mut().zip(next).zip(row) {
                *o = op(n, v);
            }
        }
    }
    let last_block = (m - 1) / w;
    for t in 0..m {
        let a = t.saturating_sub(r);
        let b = (t + r).min(m - 1);
        let o = &mut out[t * c..(t + 1) * c];
        if a == 0 {
            // b ≤ 2r: the window lies in block 0.
            o.copy_from_slice(&g[b * c..(b + 1) * c]);
        } else if a / w == last_block {
            o.copy_from_slice(&h[a * c..(a + 1) * c]);
        } else {
            // [a, b] spans two neighbouring blocks (b = m − 1 or b − a = w − 1).
            let (ha, gb) = (&h[a * c..(a + 1) * c], &g[b * c..(b + 1) * c]);
            for ((o, &p), &q) in o.iter_mut().zip(ha).zip(gb) {
                *o = op(p, q);
            }
        }
    }
}

/// LB_Keogh of warping candidate `b` onto prototype `a` with Sakoe-Chiba radius `radius`,
/// from `env`'s envelopes of `b` (see the module docs): never above
/// [`Warper::cost`](super::Warper::cost) for any mode with `layout`'s weights and the
/// same radius and measure. One pass over `a`'s frames; B's envelope for the radius
/// `a`'s band needs is built on first use after [`CandidateEnvelope::reset`].
///
/// # Panics
/// When `b` is not the shape `env` was reset with, or curves disagree.
pub fn lb_keogh_rows(
    env: &mut CandidateEnvelope,
    a: &Sequence,
    b: &Sequence,
    layout: &Layout,
    radius: usize,
    measure: MeasureKind,
) -> f32 {
    lb_keogh_rows_below(env, a, b, layout, radius, measure, f32::INFINITY, &[])
}

/// [`lb_keogh_rows`], stopping early once the rows summed so far exceed `abandon_above`:
/// the partial sum is still a lower bound (every row's term is non-negative), and it is
/// then above `abandon_above` up to the rounding margin, which is all a caller that
/// discards such prototypes needs. After stopping early [`CandidateEnvelope::rest`] is
/// empty.
///
/// Rows are summed in `order`, a permutation of the prototype's rows (empty: first to
/// last), and `a` holds them in that order: its row `r` is the prototype's row `order[r]`
/// (derivatives included), so the pass reads `a` front to back. The bound is the same in
/// any order, but stopping early comes sooner when the rows likely to cost most come
/// first (for a prototype, its rows far from rest). [`CandidateEnvelope::rest`] is
/// indexed by the prototype's rows.
///
/// # Panics
/// As [`lb_keogh_rows`], or when `order` is neither empty nor one index per row of `a`.
#[allow(clippy::too_many_arguments)] // the bound's inputs, its limit and its order
pub fn lb_keogh_rows_below(
    env: &mut CandidateEnvelope,
    a: &Sequence,
    b: &Sequence,
    layout: &Layout,
    radius: usize,
    measure: MeasureKind,
    abandon_above: f32,
    order: &[u32],
) -> f32 {
    assert!(
        b.frames() == env.m && b.curves == env.curves,
        "the candidate envelope was reset with another candidate"
    );
    assert_eq!(a.curves, env.curves, "A has the wrong number of curves");
    assert_eq!(
        layout.curves(),
        env.curves,
        "the layout has the wrong number of curves"
    );
    let (n, m) = (a.frames(), env.m);
    if n == 0 || m == 0 {
        (env.summed, env.built) = (0, 0);
        return 0.0;
    }
    assert!(
        order.is_empty() || order.len() == n,
        "the row order is not one index per row"
    );
    crate::with_measure!(measure, M => rows::<M>(env, a, b, layout, radius, n, m, abandon_above, order))
}

/// A prototype summarised in blocks of [`BLOCK`] consecutive rows: per block and curve the
/// range of its values and derivatives, the blocks in the order a bound sums them. A
/// block bound ([`lb_keogh_blocks_below`]) costs one row's work for [`BLOCK`] rows, and
/// frames of motion sampled at 120 fps change little over a block, so it is nearly as
/// tight: a cheap first test before the row bound.
#[derive(Clone, Debug, Default)]
pub struct RowBlocks {
    frames: usize,
    curves: usize,
    /// Block indices in summing order.
    order: Vec<u32>,
    vlo: Vec<f32>,
    vhi: Vec<f32>,
    dlo: Vec<f32>,
    dhi: Vec<f32>,
    /// Rows in each block, in summing order (the last block may be short).
    count: Vec<f32>,
}

impl RowBlocks {
    /// The blocks of `a`, summed in the order of the largest `rank` first, `rank` being
    /// given per row of `a` (e.g. how far the row is from rest) and added up per block.
    ///
    /// # Panics
    /// When `rank` is not one number per row of `a`.
    pub fn new(a: &Sequence, rank: &[f32]) -> Self {
        let (n, c) = (a.frames(), a.curves);
        assert_eq!(rank.len(), n, "one rank per row");
        let blocks = n.div_ceil(BLOCK);
        let key: Vec<f32> = rank.chunks(BLOCK).map(|r| r.iter().sum()).collect();
        let mut order: Vec<u32> = (0..blocks as u32).collect();
        order.sort_by(|&x, &y| key[y as usize].total_cmp(&key[x as usize]).then(x.cmp(&y)));
        let mut out = RowBlocks {
            frames: n,
            curves: c,
            order,
            ..RowBlocks::default()
        };
        for &b in &out.order {
            let rows = b as usize * BLOCK..((b as usize + 1) * BLOCK).min(n);
            out.count.push(rows.len() as f32);
            for (x, lo, hi) in [
                (&a.values, &mut out.vlo, &mut out.vhi),
                (&a.derivs, &mut out.dlo, &mut out.dhi),
            ] {
                let at = lo.len();
                lo.extend_from_slice(&x[rows.start * c..(rows.start + 1) * c]);
                hi.extend_from_slice(&x[rows.start * c..(rows.start + 1) * c]);
                for i in rows.clone().skip(1) {
                    for k in 0..c {
                        let v = x[i * c + k];
                        lo[at + k] = lesser(lo[at + k], v);
                        hi[at + k] = greater(hi[at + k], v);
                    }
                }
            }
        }
        out
    }

    /// Frames of the prototype.
    pub fn frames(&self) -> usize {
        self.frames
    }
}

/// A lower bound of the same costs as [`lb_keogh_rows_below`] from the blocks of the
/// prototype, one row's work per block: every row of a block lies in the block's ranges
/// and its band range in the union of the block's, so the gap of the block's range to
/// B's envelope over that union, times the block's rows, bounds the block's rows. Stops
/// once the sum exceeds `abandon_above`, like the row bound; leaves
/// [`CandidateEnvelope::rest`] empty. [`CandidateEnvelope::rows_summed`] then tells the
/// blocks summed.
///
/// # Panics
/// As [`lb_keogh_rows`].
pub fn lb_keogh_blocks_below(
    env: &mut CandidateEnvelope,
    a: &RowBlocks,
    b: &Sequence,
    layout: &Layout,
    radius: usize,
    measure: MeasureKind,
    abandon_above: f32,
) -> f32 {
    assert!(
        b.frames() == env.m && b.curves == env.curves,
        "the candidate envelope was reset with another candidate"
    );
    assert_eq!(a.curves, env.curves, "A has the wrong number of curves");
    assert_eq!(
        layout.curves(),
        env.curves,
        "the layout has the wrong number of curves"
    );
    let (n, m) = (a.frames, env.m);
    if n == 0 || m == 0 {
        (env.summed, env.built) = (0, 0);
        return 0.0;
    }
    crate::with_measure!(measure, M => blocks::<M>(env, a, b, layout, radius, abandon_above))
}

fn blocks<M: Measure>(
    env: &mut CandidateEnvelope,
    a: &RowBlocks,
    b: &Sequence,
    layout: &Layout,
    radius: usize,
    abandon_above: f32,
) -> f32 {
    let (n, m, c) = (a.frames, env.m, env.curves);
    let r = env.geometry(n, radius).block_r;
    let side = Side {
        vlo: &a.vlo,
        vhi: &a.vhi,
        dlo: &a.dlo,
        dhi: &a.dhi,
        count: Some(&a.count),
    };
    let r = r.max(env.block_floor);
    let total = summed::<M>(
        env,
        b,
        (n, m, radius),
        r,
        true,
        side,
        layout,
        abandon_above,
        &a.order,
    );
    // Per-block sums are of no use later (`rest`'s storage held them meanwhile).
    env.rest.clear();
    lower_by_margin(total, n, m, c)
}

/// Sums `side` against B's envelope table of radius `r` (built first if missing) at the
/// centres the geometry `key` keeps for rows or for `blocks`, in `order`, stopping above
/// `abandon_above`; the per-item sums go to `env.rest` and the count to `env.summed`.
#[allow(clippy::too_many_arguments)] // one bound's inputs
fn summed<M: Measure>(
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
    let s = env.slot::<M>(b, r);
    let (m, c) = (env.m, env.curves);
    let g = &env.geometry[&key];
    let centre = if blocks { &g.block_centre } else { &g.centre };
    let tab = &env.tables[s * 4 * m * c..(s + 1) * 4 * m * c];
    let (total, n) = dispatch::<M>(
        tab,
        m,
        c,
        side,
        centre,
        &layout.weights,
        &mut env.elems,
        &mut env.rest,
        abandon_above as f64,
        order,
    );
    env.summed = n;
    total
}

#[allow(clippy::too_many_arguments)]
fn rows<M: Measure>(
    env: &mut CandidateEnvelope,
    a: &Sequence,
    b: &Sequence,
    layout: &Layout,
    radius: usize,
    n: usize,
    m: usize,
    abandon_above: f32,
    order: &[u32],
) -> f32 {
    let r = env.geometry(n, radius).r.max(env.floor);
    let c = env.curves;
    // A row is a block of one frame: its value is both ends of its interval.
    let side = Side {
        vlo: &a.values,
        vhi: &a.values,
        dlo: &a.derivs,
        dhi: &a.derivs,
        count: None,
    };
    let total = summed::<M>(
        env,
        b,
        (n, m, radius),
        r,
        false,
        side,
        layout,
        abandon_above,
        order,
    );
    if env.rest.len() < n {
        // Stopped early: no bound for the rows after each row.
        env.rest.clear();
    }
    // Suffix sums, shifted by one row: rest[i] bounds rows i+1..n.
    let mut after = 0.0f64;
    for x in env.rest.iter_mut().rev() {
        let row = *x as f64;
        *x = lower_by_margin(after, n, m, c);
        after += row;
    }
    lower_by_margin(total, n, m, c)
}

/// A prototype's side of a bound: per item (a row, or a block of rows) and curve, the
/// interval its values and derivatives lie in, item-major in the order the bound sums
/// them; `count` rows per item (`None`: one).
#[derive(Clone, Copy)]
struct Side<'a> {
    vlo: &'a [f32],
    vhi: &'a [f32],
    dlo: &'a [f32],
    dhi: &'a [f32],
    count: Option<&'a [f32]>,
}

/// [`sum`] on the best instruction set this CPU has.
#[allow(clippy::too_many_arguments)] // the flat inputs of one hot loop
fn dispatch<M: Measure>(
    tab: &[f32],
    m: usize,
    c: usize,
    a: Side,
    centre: &[u32],
    w: &[f32],
    e: &mut Vec<f32>,
    rows: &mut Vec<f32>,
    abandon_above: f64,
    order: &[u32],
) -> (f64, usize) {
    match isa() {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: `isa()` returns Avx2/Avx512 only when the CPU has AVX2 and FMA.
        Isa::Avx2 | Isa::Avx512 => unsafe {
            sum_avx2::<M>(tab, m, c, a, centre, w, e, rows, abandon_above, order)
        },
        _ => sum::<M, false>(tab, m, c, a, centre, w, e, rows, abandon_above, order),
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[allow(clippy::too_many_arguments)] // the flat inputs of one hot loop
unsafe fn sum_avx2<M: Measure>(
    tab: &[f32],
    m: usize,
    c: usize,
    a: Side,
    centre: &[u32],
    w: &[f32],
    e: &mut Vec<f32>,
    rows: &mut Vec<f32>,
    abandon_above: f64,
    order: &[u32],
) -> (f64, usize) {
    sum::<M, true>(tab, m, c, a, centre, w, e, rows, abandon_above, order)
}

/// Distance of the interval `[alo, ahi]` to `[lo, hi]` (0 where they meet), branch-free.
#[inline(always)]
fn gap(alo: f32, ahi: f32, lo: f32, hi: f32) -> f32 {
    greater(greater(alo - hi, lo - ahi), 0.0)
}

const LANES: usize = 8;

/// A lower bound of `M` at gaps `dv`, `dd`: the measure itself, except that VDDTW-sum's
/// `sqrt(dv² + dd²)` is bounded by the octagon `max(dv, dd, (dv + dd)/√2)` (at least
/// 0.92 of it, no square root: a bound runs a square root per curve per row, the one
/// slow instruction of its loop).
#[inline(always)]
fn gap_elem<M: Measure>(dv: f32, dd: f32) -> f32 {
    match M::KIND {
        MeasureKind::VddtwSum => {
            greater(greater(dv, dd), (dv + dd) * std::f32::consts::FRAC_1_SQRT_2)
        }
        _ => M::elem(0.0, 0.0, dv, dd),
    }
}

/// Σ over items `r` of A (rows, or blocks of rows: `a`) and curves `k` of
/// `count · w_k · M(gaps of A's interval to B's envelope at centre[order[r]])`: each item
/// summed in f32 across 8 lanes (stored at its index `order[r]` in `rows`, which is left
/// shorter than `centre` when stopped early), then in f64 in `order` (empty: first to
/// last), until the total exceeds `abandon_above`; with the items summed.
#[inline(always)]
#[allow(clippy::too_many_arguments)] // the flat inputs of one hot loop
fn sum<M: Measure, const AVX: bool>(
    tab: &[f32],
    m: usize,
    c: usize,
    a: Side,
    centre: &[u32],
    w: &[f32],
    e: &mut Vec<f32>,
    rows: &mut Vec<f32>,
    abandon_above: f64,
    order: &[u32],
) -> (f64, usize) {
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

/// One item's sum (see [`sum`]) in AVX2 registers, `c ≥ LANES` curves: whole lanes,
/// then the lane ending at `c` with `tail_w` (zero on the overlap). The portable
/// [`lane_add`] computes the same; LLVM vectorises it for six inputs but not for the
/// eight of an interval (measured 1.5× slower), so this instruction set has it spelled out.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn row_avx2<M: Measure>(x: &[&[f32]; 8], c: usize, w: &[f32], tail_w: &[f32; LANES]) -> f32 {
    use std::arch::x86_64::*;
    let (uv, ud) = uses::<M>();
    let whole = c / LANES * LANES;
    let zero = _mm256_setzero_ps();
    let mut acc = zero;
    let mut k0 = 0;
    loop {
        let (at, wv) = if k0 < whole {
            (k0, _mm256_loadu_ps(w.as_ptr().add(k0)))
        } else if k0 == whole && whole < c {
            (c - LANES, _mm256_loadu_ps(tail_w.as_ptr()))
        } else {
            break;
        };
        // SAFETY (loads): every slice of `x` holds `c` floats and `at + LANES ≤ c`.
        let ld = |i: usize| _mm256_loadu_ps(x[i].as_ptr().add(at));
        let gap = |alo: __m256, ahi: __m256, lo: __m256, hi: __m256| {
            _mm256_max_ps(
                _mm256_max_ps(_mm256_sub_ps(alo, hi), _mm256_sub_ps(lo, ahi)),
                zero,
            )
        };
        let dv = if uv {
            gap(ld(0), ld(1), ld(2), ld(3))
        } else {
            zero
        };
        let dd = if ud {
            gap(ld(4), ld(5), ld(6), ld(7))
        } else {
            zero
        };
        // `gap_elem` lane-wise.
        let e = match M::KIND {
            MeasureKind::Dtw => dv,
            MeasureKind::Ddtw => _mm256_mul_ps(dd, dd),
            MeasureKind::Vddtw => _mm256_mul_ps(dv, dd),
            MeasureKind::VddtwSum => _mm256_max_ps(
                _mm256_max_ps(dv, dd),
                _mm256_mul_ps(
                    _mm256_add_ps(dv, dd),
                    _mm256_set1_ps(std::f32::consts::FRAC_1_SQRT_2),
                ),
            ),
        };
        acc = _mm256_add_ps(acc, _mm256_mul_ps(wv, e));
        k0 += LANES;
    }
    let mut out = [0.0f32; LANES];
    _mm256_storeu_ps(out.as_mut_ptr(), acc);
    out.iter().sum()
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::warp::{Mode, WarpConfig, Warper};
    use proptest::prelude::*;

    fn names(c: usize) -> Vec<String> {
        (0..c).map(|k| format!("J{}.C{}", k / 3, k % 3)).collect()
    }

    fn seq(frames: usize, c: usize, v: &[f32]) -> Sequence {
        Sequence::from_values(&v[..frames * c], c)
    }

    fn values(max_len: usize, c: usize) -> impl Strategy<Value = (usize, Vec<f32>)> {
        (1..max_len).prop_flat_map(move |n| (Just(n), prop::collection::vec(-10.0f32..10.0, n * c)))
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(300))]

        /// The sliding tables equal the brute-force min and max over the clipped window.
        #[test]
        fn envelope_is_the_window_min_and_max((m, v) in values(40, 3), r in 0usize..25) {
            let c = 3;
            let mut out = vec![0.0; 2 * m * c];
            envelope(&v, m, c, r, &mut Vec::new(), &mut Vec::new(), &mut out);
            for t in 0..m {
                for k in 0..c {
                    let win = t.saturating_sub(r)..=(t + r).min(m - 1);
                    let lo = win.clone().map(|j| v[j * c + k]).fold(f32::INFINITY, f32::min);
                    let hi = win.map(|j| v[j * c + k]).fold(f32::NEG_INFINITY, f32::max);
                    prop_assert_eq!((out[t * c + k], out[m * c + t * c + k]), (lo, hi), "t={} k={}", t, k);
                }
            }
        }

        /// Never above the kernel's cost, for every measure and mode, unequal lengths and
        /// curve counts that are not a multiple of the lane count (the remainder path).
        #[test]
        fn never_exceeds_the_cost((n, va) in values(40, 11), (m, vb) in values(40, 11),
                                  k in 0usize..30,
                                  kind in prop::sample::select(MeasureKind::ALL.to_vec()),
                                  w in prop::collection::vec(0.05f32..3.0, 11),
                                  rank in prop::collection::vec(0.0f32..1.0, 40),
                                  shift in -30.0f32..30.0) {
            let c = 11;
            let a = seq(n, c, &va);
            let vb: Vec<f32> = vb.iter().map(|x| x * 0.3 + shift).collect();
            let b = seq(m, c, &vb);
            let mut env = CandidateEnvelope::new();
            env.reset(&b);
            for mode in Mode::ALL {
                let layout = Layout::new(&names(c), mode, Some(&w));
                let cfg = WarpConfig { measure: kind, band: k, mode };
                let cost = Warper::new(cfg, layout.clone()).cost(&a, &b);
                let lb = lb_keogh_rows(&mut env, &a, &b, &layout, k, kind);
                prop_assert!(lb <= cost, "{} {}: lb {} > cost {}", kind, mode, lb, cost);
                prop_assert!(lb >= 0.0);
                // An envelope widened for longer prototypes bounds too, no tighter.
                let mut wide = CandidateEnvelope::new();
                wide.reset(&b);
                wide.cover(3 * n + 7, k + 2);
                let loose = lb_keogh_rows(&mut wide, &a, &b, &layout, k, kind);
                prop_assert!(loose <= lb, "{} {}: widened {} > {}", kind, mode, loose, lb);
                // Blocks of rows bound the cost too, no tighter than the rows (up to the
                // f32 sums' rounding), in any order.
                let blocks = RowBlocks::new(&a, &rank[..n]);
                let coarse = lb_keogh_blocks_below(&mut env, &blocks, &b, &layout, k, kind, f32::INFINITY);
                prop_assert!(coarse <= cost, "{} {}: blocks {} > cost {}", kind, mode, coarse, cost);
                prop_assert!(coarse <= lb * (1.0 + 1e-5), "{} {}: blocks {} > rows {}", kind, mode, coarse, lb);
                prop_assert_eq!(env.rows_summed(), n.div_ceil(BLOCK));
            }
        }

        /// The block bound with fewer curves than a lane (the padded path).
        #[test]
        fn blocks_bound_few_curves((n, va) in values(40, 3), (m, vb) in values(40, 3),
                                   k in 0usize..30,
                                   kind in prop::sample::select(MeasureKind::ALL.to_vec()),
                                   rank in prop::collection::vec(0.0f32..1.0, 40)) {
            let c = 3;
            let (a, b) = (seq(n, c, &va), seq(m, c, &vb));
            let mut env = CandidateEnvelope::new();
            env.reset(&b);
            let layout = Layout::new(&names(c), Mode::Independent, None);
            let cfg = WarpConfig { measure: kind, band: k, mode: Mode::Independent };
            let cost = Warper::new(cfg, layout.clone()).cost(&a, &b);
            let blocks = RowBlocks::new(&a, &rank[..n]);
            let coarse = lb_keogh_blocks_below(&mut env, &blocks, &b, &layout, k, kind, f32::INFINITY);
            prop_assert!(coarse <= cost && coarse >= 0.0, "{}: blocks {} > cost {}", kind, coarse, cost);
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(200))]

        /// Abandoning with the rows' bound gives exactly `cost_below`'s answer, at limits
        /// just below, at and above the cost.
        #[test]
        fn rest_abandons_exactly((n, va) in values(30, 5), (m, vb) in values(30, 5),
                                 k in 0usize..12,
                                 kind in prop::sample::select(MeasureKind::ALL.to_vec()),
                                 shift in -5.0f32..5.0, f in 0.5f32..1.5) {
            let c = 5;
            let a = seq(n, c, &va);
            let vb: Vec<f32> = vb.iter().map(|x| x * 0.5 + shift).collect();
            let b = seq(m, c, &vb);
            let mut env = CandidateEnvelope::new();
            env.reset(&b);
            for mode in Mode::ALL {
                let layout = Layout::new(&names(c), mode, None);
                let cfg = WarpConfig { measure: kind, band: k, mode };
                let mut w = Warper::new(cfg, layout.clone());
                let cost = w.cost(&a, &b);
                lb_keogh_rows(&mut env, &a, &b, &layout, k, kind);
                let rest = env.rest().to_vec();
                prop_assert_eq!(rest.len(), n);
                for limit in [cost * f, cost, cost * (1.0 - 1e-6), cost * (1.0 + 1e-6)] {
                    let plain = w.cost_below(&a, &b, limit).map(f32::to_bits);
                    let early = w.cost_below_rest(&a, &b, limit, &rest).map(f32::to_bits);
                    prop_assert_eq!(plain, early, "{} {} limit {} cost {}", kind, mode, limit, cost);
                }
            }
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(200))]

        /// Stopping early returns either the full bound (bit for bit) or a smaller one that
        /// is past the limit, with no rows' bound left behind.
        #[test]
        fn stopping_early_stays_a_bound((n, va) in values(30, 9), (m, vb) in values(30, 9),
                                        k in 0usize..10, f in 0.0f32..1.2,
                                        kind in prop::sample::select(MeasureKind::ALL.to_vec())) {
            let c = 9;
            let (a, b) = (seq(n, c, &va), seq(m, c, &vb));
            let layout = Layout::new(&names(c), Mode::Dependent, None);
            let mut env = CandidateEnvelope::new();
            env.reset(&b);
            let full = lb_keogh_rows(&mut env, &a, &b, &layout, k, kind);
            let limit = full * f;
            let part = lb_keogh_rows_below(&mut env, &a, &b, &layout, k, kind, limit, &[]);
            if part.to_bits() != full.to_bits() {
                prop_assert!(part <= full && env.rest().is_empty(), "{} {}", part, full);
                prop_assert!(part as f64 >= limit as f64 * (1.0 - 1e-4), "{} {}", part, limit);
            } else {
                prop_assert!(env.rest().len() == n || part > limit);
            }
        }

        #[test]
        fn any_row_order_gives_the_same_bound((n, va) in values(30, 9), (m, vb) in values(30, 9),
                                              k in 0usize..10, f in 0.0f32..1.2, seed in 0u64..1000,
                                              kind in prop::sample::select(MeasureKind::ALL.to_vec())) {
            let c = 9;
            let (a, b) = (seq(n, c, &va), seq(m, c, &vb));
            let layout = Layout::new(&names(c), Mode::Dependent, None);
            let mut env = CandidateEnvelope::new();
            env.reset(&b);
            let full = lb_keogh_rows(&mut env, &a, &b, &layout, k, kind);
            let rest = env.rest().to_vec();
            // A permutation of the rows from the seed, and A's rows stored in that order.
            let mut order: Vec<u32> = (0..n as u32).collect();
            let mut x = seed.wrapping_mul(6364136223846793005).wrapping_add(1);
            for i in (1..n).rev() {
                x = x.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                order.swap(i, (x >> 33) as usize % (i + 1));
            }
            let rows = |v: &[f32]| -> Vec<f32> {
                order.iter().flat_map(|&i| v[i as usize * c..(i as usize + 1) * c].to_vec()).collect()
            };
            let a = Sequence { curves: c, values: rows(&a.values), derivs: rows(&a.derivs) };
            let all = lb_keogh_rows_below(&mut env, &a, &b, &layout, k, kind, f32::INFINITY, &order);
            prop_assert!((all as f64 - full as f64).abs() <= 1e-5 * (full as f64).max(1.0), "{} {}", all, full);
            prop_assert_eq!(env.rest(), &rest[..]);
            let limit = full * f;
            let part = lb_keogh_rows_below(&mut env, &a, &b, &layout, k, kind, limit, &order);
            prop_assert!(part <= all.max(full));
            if env.rest().is_empty() && n > 0 {
                prop_assert!(part as f64 >= limit as f64 * (1.0 - 1e-4), "{} {}", part, limit);
            }
        }
    }

    /// Constant curves 10 apart: every row costs 10 per curve, and the bound says so.
    #[test]
    fn tight_for_constant_offsets() {
        let a = Sequence::from_values(&[0.0; 8], 1);
        let b = Sequence::from_values(&[10.0; 12], 1);
        let layout = Layout::new(&names(1), Mode::Dependent, None);
        let mut env = CandidateEnvelope::new();
        env.reset(&b);
        let lb = lb_keogh_rows(&mut env, &a, &b, &layout, 2, MeasureKind::Dtw);
        assert!((lb - 80.0).abs() < 1e-3, "{lb}");
    }

    /// Reusing one envelope across prototypes of several lengths (several radii, more
    /// than the slots) gives the same bounds as a fresh one each time.
    #[test]
    fn slots_are_reused_correctly() {
        let c = 4;
        let v: Vec<f32> = (0..400).map(|i| ((i * 37) % 17) as f32 * 0.5).collect();
        let b = seq(50, c, &v);
        let layout = Layout::new(&names(c), Mode::Independent, None);
        let mut shared = CandidateEnvelope::new();
        shared.reset(&b);
        for round in 0..2 {
            for n in (5..100).step_by(7) {
                let a = seq(n, c, &v.iter().rev().copied().collect::<Vec<_>>());
                let mut fresh = CandidateEnvelope::new();
                fresh.reset(&b);
                let x = lb_keogh_rows(&mut shared, &a, &b, &layout, 3, MeasureKind::VddtwSum);
                let y = lb_keogh_rows(&mut fresh, &a, &b, &layout, 3, MeasureKind::VddtwSum);
                assert_eq!(x.to_bits(), y.to_bits(), "round {round} n {n}");
            }
        }
    }
}

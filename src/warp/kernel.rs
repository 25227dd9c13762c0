//! The banded dynamic program, written once and generic over the element measure.
//!
//! Curves are grouped (see [`Layout`]): every group owns one warping path, and the
//! cost of a cell for a group is the weighted sum of the element costs of its curves.
//! Independent warping is one group per curve, `per-joint` one group per joint and
//! `dependent` a single group, so the three modes share these kernels.
//!
//! # Two schedules, one template each
//!
//! - **Lanes** (many groups: independent, per-joint): the inputs are repacked so that
//!   the groups are SIMD lanes, `frame[part · L + group]` with `L` the group count
//!   rounded up to the vector width and `part` the position of a curve inside its
//!   group (padding lanes carry weight 0 and value 0, so they cost nothing). Every
//!   cell then is a handful of full-width vector operations, and the whole DP (cost,
//!   `min` of the three neighbours, add) runs side by side over the group lanes.
//!   Blocks of up to four vectors stay in registers along a row, so the
//!   left-neighbour dependency is register-to-register and four independent chains
//!   hide its latency.
//! - **Columns** (few large groups: dependent): B is transposed to curve-major
//!   order, and the element costs of a whole band row are summed over the group's
//!   curves with the columns as SIMD lanes (A's value is broadcast); no horizontal
//!   sums are needed. Only then the scalar DP recurrence runs along the row.
//!
//! The schedule is chosen per layout by counting vector operations per cell.
//!
//! # Storage
//!
//! A stored row `i` has `slots` slots of `lanes` floats; slot `s` holds column
//! `lo_i − 1 + s`. Slot 0 and every slot right of the row's last column are kept at
//! +∞, so the next row reads its `up` and `diag` neighbours without any bounds test.
//! A virtual row −1 (`init`) is 0 at column −1 and +∞ elsewhere, which makes cell
//! (0,0) an ordinary cell. Cost-only runs keep two rows, traced runs keep all rows.
//!
//! # Instruction sets
//!
//! The loops are written over fixed-size `[f32; W]` arrays, which LLVM turns into
//! vector instructions. The same generic body is compiled three times on x86-64 —
//! inside `#[target_feature]` wrappers for AVX-512 (W = 16) and AVX2+FMA (W = 8),
//! and for the baseline SSE2 target (W = 8) — and the best one the CPU supports is
//! picked once at run time: AVX2 by default (see `detect`), `MOTIONWARP_ISA=avx512`
//! opts in to AVX-512 and `MOTIONWARP_ISA=base` forces the portable body.

use super::band::Band;
use super::transpose::transpose;
use super::{Layout, Sequence};
use crate::measure::{Measure, MeasureKind};
use std::ops::Range;
use std::sync::atomic::{AtomicU8, Ordering};

const INF: f32 = f32::INFINITY;

/// How a run walks the matrix (see the module docs).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
enum Schedule {
    /// Groups are SIMD lanes.
    #[default]
    Lanes,
    /// Columns are SIMD lanes of the element costs, scalar DP.
    Columns,
}

/// Buffers reused across calls, so a warmed-up [`super::Warper`] never allocates.
#[derive(Default, Debug)]
pub(crate) struct Scratch {
    pub band: Band,
    /// Whether `dp` holds every row (needed for backtracking).
    pub traced: bool,
    schedule: Schedule,
    /// Slots per stored row (slot `s` is column `lo_i − 1 + s`).
    slots: usize,
    /// Floats per slot: the group count, rounded up to the vector width for `Lanes`.
    lanes: usize,
    /// Floats per packed frame.
    frame: usize,
    /// Curves per group slot in the `Lanes` packing (the largest group).
    parts: usize,
    /// Accumulated costs, `rows × slots × lanes`.
    dp: Vec<f32>,
    /// The virtual row −1.
    init: Vec<f32>,
    /// Packed values and derivatives of A and B, and packed weights.
    av: Vec<f32>,
    ad: Vec<f32>,
    bv: Vec<f32>,
    bd: Vec<f32>,
    w: Vec<f32>,
    /// Packed position of every curve.
    idx: Vec<u32>,
    /// `Columns`: curve range of every group.
    spans: Vec<(u32, u32)>,
    /// `Columns`: floats per curve of transposed B (`m` plus a vector of padding).
    colstride: usize,
    /// `Columns`: element costs of two rows (the one in the DP and the next),
    /// `2 × groups × cost_stride`.
    cost: Vec<f32>,
    /// `Columns`: floats per group in `cost`.
    cost_stride: usize,
    /// (n, m, radius) of `band`, which is only recomputed when they change.
    band_key: Option<(usize, usize, usize)>,
    /// `Columns`: the B that `bv`/`bd` hold transposed, so the same window warped
    /// against many prototypes is transposed once (see [`Scratch::same_b`]).
    b_seen: BSeen,
}

/// What `Columns` knows about the B it transposed last.
#[derive(Default, Debug)]
struct BSeen {
    /// Address of the last B's values: a hint only, the contents decide.
    addr: usize,
    /// Copies of the B held transposed (empty: none kept).
    values: Vec<f32>,
    derivs: Vec<f32>,
    /// Curves, column stride and the measure's inputs of that transposition.
    key: (usize, usize, (bool, bool)),
}

/// The bytes of `x`, for a bitwise comparison by `memcmp`.
fn bytes(x: &[f32]) -> &[u8] {
    // SAFETY: f32 has no padding and any byte is a valid u8; same memory, same lifetime.
    unsafe { std::slice::from_raw_parts(x.as_ptr() as *const u8, std::mem::size_of_val(x)) }
}

impl Scratch {
    /// Whether `bv`/`bd` already hold `b` transposed for `key`; records `b` otherwise.
    ///
    /// A B seen at a new address is not copied (a stream of different B pays nothing);
    /// the second call at the same address keeps a copy, and later calls compare the
    /// contents bit for bit against it.
    fn same_b(&mut self, b: &Sequence, key: (usize, usize, (bool, bool))) -> bool {
        let seen = &mut self.b_seen;
        let addr = b.values.as_ptr() as usize;
        let kept = !seen.values.is_empty() || !seen.derivs.is_empty() || b.values.is_empty();
        if addr == seen.addr
            && kept
            && seen.key == key
            && bytes(&seen.values) == bytes(&b.values)
            && bytes(&seen.derivs) == bytes(&b.derivs)
        {
            return true;
        }
        seen.values.clear();
        seen.derivs.clear();
        if addr == seen.addr {
            seen.values.extend_from_slice(&b.values);
            seen.derivs.extend_from_slice(&b.derivs);
        }
        seen.addr = addr;
        seen.key = key;
        false
    }
}

#[inline(always)]
fn min2(a: f32, b: f32) -> f32 {
    // Plain compare instead of f32::min (which must handle NaN): one `minps` lane op.
    if a < b {
        a
    } else {
        b
    }
}

#[derive(Clone, Copy, PartialEq, Eq, Debug)]
pub(super) enum Isa {
    Base,
    #[cfg(target_arch = "x86_64")]
    Avx2,
    #[cfg(target_arch = "x86_64")]
    Avx512,
}

/// The best instruction set this CPU runs (capped by `MOTIONWARP_ISA`), detected once.
pub(super) fn isa() -> Isa {
    static CACHE: AtomicU8 = AtomicU8::new(0);
    let code = match CACHE.load(Ordering::Relaxed) {
        0 => {
            let c = detect();
            CACHE.store(c, Ordering::Relaxed);
            c
        }
        c => c,
    };
    match code {
        #[cfg(target_arch = "x86_64")]
        3 => Isa::Avx512,
        #[cfg(target_arch = "x86_64")]
        2 => Isa::Avx2,
        _ => Isa::Base,
    }
}

fn detect() -> u8 {
    // AVX2 is the default even where AVX-512 exists: measured on a Xeon, 512-bit
    // square roots made vddtw-sum (the default measure) 15–35 % slower and dtw gained
    // nothing clear. `MOTIONWARP_ISA=avx512` opts in.
    let cap = match std::env::var("MOTIONWARP_ISA").as_deref() {
        Ok("base") => 1,
        Ok("avx512") => 3,
        _ => 2,
    };
    #[cfg(target_arch = "x86_64")]
    // Each kernel is compiled with every feature it names: test each one, not one
    // taken to imply the others (a VM may pass AVX-512F through and mask FMA).
    let best = if std::arch::is_x86_feature_detected!("avx512f")
        && std::arch::is_x86_feature_detected!("avx2")
        && std::arch::is_x86_feature_detected!("fma")
    {
        3
    } else if std::arch::is_x86_feature_detected!("avx2")
        && std::arch::is_x86_feature_detected!("fma")
    {
        2
    } else {
        1
    };
    #[cfg(not(target_arch = "x86_64"))]
    let best = 1;
    best.min(cap)
}

/// The instruction set the warping kernels run with on this CPU: `"avx512"`,
/// `"avx2"` or `"base"` (portable), after the `MOTIONWARP_ISA` cap. For benchmark reports.
pub fn isa_name() -> &'static str {
    match isa() {
        Isa::Base => "base",
        #[cfg(target_arch = "x86_64")]
        Isa::Avx2 => "avx2",
        #[cfg(target_arch = "x86_64")]
        Isa::Avx512 => "avx512",
    }
}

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
pub(super) fn uses<M: Measure>() -> (bool, bool) {
    match M::KIND {
        MeasureKind::Dtw => (true, false),
        MeasureKind::Ddtw => (false, true),
        MeasureKind::Vddtw | MeasureKind::VddtwSum => (true, true),
    }
}

fn pick<'a>(uses: (bool, bool), v: &'a [f32], d: &'a [f32]) -> (&'a [f32], &'a [f32]) {
    match uses {
        (true, false) => (v, v),
        (false, true) => (d, d),
        _ => (v, d),
    }
}

/// Lays out the band, the packed inputs and the DP rows for vector width `width`.
fn prepare(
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

/// Runs the banded DP of B (columns) onto A (rows).
///
/// Returns the summed cost over groups, or `None` as soon as the cheapest partial
/// path of every group together already exceeds `abandon_above` (each group's final
/// cost is at least its row minimum, because element costs are non-negative).
/// `rest`, when not empty, holds per row `i` a lower bound of the cost the rows after
/// `i` add to any path ([`super::bounds::lb_keogh_rows`] keeps one): the partial cost
/// plus that bound abandons earlier, exactly as safely.
/// With `trace`, every row is kept for [`backtrack`].
#[allow(clippy::too_many_arguments)] // inputs, scratch and the two abandoning limits
pub(crate) fn run<M: Measure>(
    a: &Sequence,
    b: &Sequence,
    layout: &Layout,
    radius: usize,
    scratch: &mut Scratch,
    trace: bool,
    abandon_above: f32,
    rest: &[f32],
) -> Option<f32> {
    match run_rows::<M>(
        a,
        b,
        layout,
        radius,
        scratch,
        trace,
        abandon_above,
        rest,
        0..usize::MAX,
    ) {
        Rows::Done(c) => c,
        Rows::Paused => unreachable!("every row was run"),
    }
}

/// Where a dynamic program run a few rows at a time ([`run_rows`]) stands.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum Rows {
    /// Rows up to the range's end are done; the next call goes on from there.
    Paused,
    /// Finished: [`run`]'s result.
    Done(Option<f32>),
}

/// [`run`] over the rows `rows` of A only, so a caller with a time budget can spread one
/// dynamic program over several calls: the first range must start at row 0 (which packs
/// the inputs), each next one where the last ended, with the same inputs and nothing else
/// run on `scratch` in between. The rows' arithmetic is [`run`]'s, so the result is too.
#[allow(clippy::too_many_arguments)] // run's arguments plus the row range
pub(crate) fn run_rows<M: Measure>(
    a: &Sequence,
    b: &Sequence,
    layout: &Layout,
    radius: usize,
    scratch: &mut Scratch,
    trace: bool,
    abandon_above: f32,
    rest: &[f32],
    rows: Range<usize>,
) -> Rows {
    let (n, m) = (a.frames(), b.frames());
    let g = layout.groups();
    if rows.start == 0 {
        if scratch.band_key != Some((n, m, radius)) {
            scratch.band.compute(n, m, radius);
            scratch.band_key = Some((n, m, radius));
        }
        scratch.traced = trace;
        if n == 0 || m == 0 {
            return Rows::Done(Some(if n == m { 0.0 } else { INF }));
        }
        match isa() {
            #[cfg(target_arch = "x86_64")]
            Isa::Avx512 => prepare(a, b, layout, scratch, trace, 16, uses::<M>()),
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2 => prepare(a, b, layout, scratch, trace, 8, uses::<M>()),
            Isa::Base => prepare(a, b, layout, scratch, trace, 8, uses::<M>()),
        }
    }
    match isa() {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: `isa()` saw AVX-512F on this CPU.
        Isa::Avx512 => unsafe { dp_avx512::<M>(a, scratch, g, trace, abandon_above, rest, rows) },
        #[cfg(target_arch = "x86_64")]
        // SAFETY: `isa()` saw AVX2 and FMA on this CPU.
        Isa::Avx2 => unsafe { dp_avx2::<M>(a, scratch, g, trace, abandon_above, rest, rows) },
        Isa::Base => dp::<M, 8, 4, false>(a, scratch, g, trace, abandon_above, rest, rows),
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx2,fma")]
unsafe fn dp_avx512<M: Measure>(
    a: &Sequence,
    s: &mut Scratch,
    g: usize,
    trace: bool,
    limit: f32,
    rest: &[f32],
    rows: Range<usize>,
) -> Rows {
    dp::<M, 16, 4, true>(a, s, g, trace, limit, rest, rows)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn dp_avx2<M: Measure>(
    a: &Sequence,
    s: &mut Scratch,
    g: usize,
    trace: bool,
    limit: f32,
    rest: &[f32],
    rows: Range<usize>,
) -> Rows {
    dp::<M, 8, 3, true>(a, s, g, trace, limit, rest, rows)
}

/// One row's read-only inputs.
struct Row<'a> {
    prev: &'a [f32],
    /// First column of the previous row (0 for the virtual row −1).
    plo: usize,
    lo: usize,
    hi: usize,
    /// Packed A frame of this row.
    av: &'a [f32],
    ad: &'a [f32],
}

/// The DP body shared by every instruction set: `W` floats per vector, blocks of up to `B`
/// vectors, `F` when FMA is available.
#[inline(always)]
fn dp<M: Measure, const W: usize, const B: usize, const F: bool>(
    a: &Sequence,
    s: &mut Scratch,
    g: usize,
    trace: bool,
    limit: f32,
    rest: &[f32],
    rows: Range<usize>,
) -> Rows {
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
fn final_slot(band: &Band, slots: usize, lanes: usize, trace: bool, j: usize) -> usize {
    let n = band.rows();
    let r = if trace { n - 1 } else { (n - 1) & 1 };
    (r * slots + j - band.lo[n - 1] as usize + 1) * lanes
}

/// One row of the `Lanes` schedule: blocks of `B` vectors, then the remainder.
#[allow(clippy::too_many_arguments)] // the flat slices of one hot loop
#[inline(always)]
fn lanes_row<M: Measure, const W: usize, const B: usize, const P: usize>(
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

/// Loads `W` floats at `at` without a bounds test.
///
/// # Safety
/// `at + W <= s.len()`.
#[inline(always)]
unsafe fn ldu<const W: usize>(s: &[f32], at: usize) -> [f32; W] {
    debug_assert!(at + W <= s.len());
    std::ptr::read_unaligned(s.as_ptr().add(at) as *const [f32; W])
}

/// Stores `W` floats at `at` without a bounds test.
///
/// # Safety
/// `at + W <= s.len()`.
#[inline(always)]
unsafe fn stu<const W: usize>(s: &mut [f32], at: usize, v: [f32; W]) {
    debug_assert!(at + W <= s.len());
    std::ptr::write_unaligned(s.as_mut_ptr().add(at) as *mut [f32; W], v)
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

/// The `Columns` schedule's inputs besides A's row.
struct Cols<'a> {
    /// Transposed B values and derivatives, `colstride` floats per curve.
    bv: &'a [f32],
    bd: &'a [f32],
    /// Weight per curve.
    w: &'a [f32],
    colstride: usize,
    cost_stride: usize,
}

/// `acc + w·e`, fused into one FMA where the instruction set has it (`F`).
#[inline(always)]
fn madd<const F: bool>(acc: f32, w: f32, e: f32) -> f32 {
    if F {
        w.mul_add(e, acc)
    } else {
        acc + w * e
    }
}

/// Element costs of the row with columns `lo..=hi` and A frame (`av`, `ad`) for every
/// group, into `cost[k · cost_stride + j − lo]`, calling `tick` once per step of the curve loop.
#[allow(clippy::too_many_arguments)] // one row's inputs and the interleaved work
#[inline(always)]
fn row_costs<M: Measure, const W: usize, const F: bool, const FUSED: bool, T: Tick>(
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
struct Rec<'a> {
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
    fn new(row: &Row<'a>, cost: &'a [f32], cur: &'a mut [f32]) -> Self {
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
    fn finish(&mut self) {
        while self.j <= self.hi {
            self.step();
        }
    }
}

/// The scalar DP recurrence of one row for every group, from the row's element costs.
#[inline(always)]
fn columns_dp(row: &Row<'_>, g: usize, cost_stride: usize, cost: &[f32], cur: &mut [f32]) {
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
trait Tick {
    fn tick(&mut self);
}

/// No interleaved work.
struct Idle;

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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::measure::MeasureKind;
    use crate::warp::{Mode, WarpConfig, Warper};

    fn walk(frames: usize, c: usize, seed: u64) -> Sequence {
        // A deterministic pseudo-random walk (an LCG: no shrinking needed here).
        let mut x = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        let mut v = vec![0.0f32; frames * c];
        for k in 0..c {
            let mut y = 0.0f32;
            for t in 0..frames {
                x = x
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                y += ((x >> 40) as f32 / (1u64 << 24) as f32 - 0.5) * 4.0;
                v[t * c + k] = y;
            }
        }
        Sequence::from_values(&v, c)
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(120))]

        /// Wide motions: many vectors, remainder blocks, uneven groups, long rows.
        #[test]
        fn wide_motions_match_the_scalar_kernel(c in 1usize..40, n in 1usize..70, m in 1usize..70,
                                                 k in 0usize..20, gs in 1usize..6, seed in 0u64..1000,
                                                 kind in proptest::sample::select(MeasureKind::ALL.to_vec())) {
            let names: Vec<String> = (0..c).map(|x| format!("J{}.C{}", x / gs, x % gs)).collect();
            let (a, b) = (walk(n, c, seed), walk(m, c, seed + 7));
            let w: Vec<f32> = (0..c).map(|x| 0.5 + (x % 3) as f32).collect();
            for mode in Mode::ALL {
                let layout = Layout::new(&names, mode, Some(&w));
                let cfg = WarpConfig { measure: kind, band: k, mode };
                let mut wp = Warper::new(cfg, layout.clone());
                let got = wp.cost(&a, &b);
                let want = crate::warp::naive::cost(&a, &b, &layout, k, kind, &mut Default::default());
                proptest::prop_assert!((got - want).abs() <= 1e-4 * want.max(1.0), "{} {}: {} vs {}", kind, mode, got, want);
                let full = wp.warp(&a, &b);
                proptest::prop_assert!((full.cost - got).abs() <= 1e-4 * got.max(1.0));
                let sum: f32 = full.group_costs.iter().sum();
                proptest::prop_assert!((sum - got).abs() <= 1e-4 * got.max(1.0));
                // Early abandoning is exact: the same value at or above the cost, nothing below.
                for f in [0.3f32, 0.9, 0.999, 1.0, 1.001, 2.0] {
                    let below = wp.cost_below(&a, &b, got * f);
                    if got * f >= got {
                        proptest::prop_assert_eq!(below, Some(got));
                    } else {
                        proptest::prop_assert_eq!(below, None);
                    }
                }
            }
        }
    }

    /// The transposed B is reused only while B's contents are unchanged, even when the
    /// caller refills the same buffers in place (same address, new values).
    #[test]
    fn reused_b_follows_its_contents() {
        let c = 30;
        let names: Vec<String> = (0..c).map(|k| format!("J{k}.X")).collect();
        for kind in MeasureKind::ALL {
            let cfg = WarpConfig {
                measure: kind,
                band: 5,
                mode: Mode::Dependent,
            };
            let a = walk(40, c, 1);
            let mut b = walk(37, c, 2);
            let mut w = Warper::for_names(cfg, &names);
            let first = w.cost(&a, &b);
            for _ in 0..3 {
                assert_eq!(w.cost(&a, &b).to_bits(), first.to_bits(), "{kind}");
            }
            let other = walk(37, c, 3);
            let addr = b.values.as_ptr();
            b.set_values(&other.values, c);
            assert_eq!(b.values.as_ptr(), addr, "the refill must reuse the buffer");
            let want = Warper::for_names(cfg, &names).cost(&a, &b);
            assert_eq!(w.cost(&a, &b).to_bits(), want.to_bits(), "{kind}");
            assert_ne!(want, first, "{kind}");
            // Another A against the kept B.
            let a2 = walk(44, c, 4);
            let want2 = Warper::for_names(cfg, &names).cost(&a2, &b);
            assert_eq!(w.cost(&a2, &b).to_bits(), want2.to_bits(), "{kind}");
        }
    }

    /// Every instruction set computes the same costs (the dispatch is process-wide,
    /// so the portable body is called directly here).
    #[test]
    fn portable_body_matches_dispatched() {
        let c = 11;
        let names: Vec<String> = (0..c).map(|k| format!("J{}.C{}", k / 3, k % 3)).collect();
        let mk = |len: usize, ph: f32| {
            let v: Vec<f32> = (0..len * c)
                .map(|x| ((x as f32) * 0.37 + ph).sin() * 3.0)
                .collect();
            Sequence::from_values(&v, c)
        };
        let (a, b) = (mk(37, 0.0), mk(45, 1.3));
        for kind in MeasureKind::ALL {
            for mode in Mode::ALL {
                let cfg = WarpConfig {
                    measure: kind,
                    band: 6,
                    mode,
                };
                let mut wp = Warper::for_names(cfg, &names);
                let want = wp.cost(&a, &b);
                let layout = Layout::new(&names, mode, None);
                let mut s = Scratch::default();
                s.band.compute(a.frames(), b.frames(), 6);
                prepare(&a, &b, &layout, &mut s, false, 8, (true, true));
                let got = crate::with_measure!(kind, M => dp::<M, 8, 4, false>(&a, &mut s, layout.groups(), false, INF, &[], 0..usize::MAX));
                let Rows::Done(Some(got)) = got else {
                    panic!("{kind} {mode}: {got:?}")
                };
                assert!(
                    (got - want).abs() <= 1e-4 * want.max(1.0),
                    "{kind} {mode}: {got} vs {want}"
                );
            }
        }
    }

    /// A dynamic program run a few rows at a time gives `run`'s answer bit for bit, with and
    /// without abandoning, for every measure and mode, and abandons at the same point.
    #[test]
    fn rows_in_pieces_are_the_whole_run() {
        let c = 13;
        let names: Vec<String> = (0..c)
            .map(|k| format!("J{}.{}", k / 3, ["qw", "qx", "qy"][k % 3]))
            .collect();
        let mk = |frames: usize, ph: f32| {
            let v: Vec<f32> = (0..frames * c)
                .map(|x| ((x as f32) * 0.29 + ph).sin() * 2.0)
                .collect();
            Sequence::from_values(&v, c)
        };
        let (a, b) = (mk(41, 0.0), mk(33, 0.7));
        let mut pieces_abandoned = 0;
        for kind in MeasureKind::ALL {
            for mode in Mode::ALL {
                let layout = Layout::new(&names, mode, None);
                let mut whole = Scratch::default();
                let full = crate::with_measure!(kind, M => run::<M>(&a, &b, &layout, 5, &mut whole, false, INF, &[]))
                    .expect("no limit");
                for limit in [INF, full * 1.01, full * 0.6, full * 0.2] {
                    let want = crate::with_measure!(kind, M => run::<M>(&a, &b, &layout, 5, &mut whole, false, limit, &[]));
                    for step in [1, 3, 8, 40] {
                        let mut s = Scratch::default();
                        let mut row = 0;
                        let got = loop {
                            let r = crate::with_measure!(kind, M => run_rows::<M>(&a, &b, &layout, 5, &mut s, false, limit, &[], row..row + step));
                            match r {
                                Rows::Paused => row += step,
                                Rows::Done(c) => break c,
                            }
                        };
                        assert_eq!(
                            got.map(f32::to_bits),
                            want.map(f32::to_bits),
                            "{kind} {mode} limit {limit} step {step}"
                        );
                        pieces_abandoned += got.is_none() as usize;
                    }
                }
            }
        }
        assert!(pieces_abandoned > 0, "no limit was tight enough to abandon");
    }
}

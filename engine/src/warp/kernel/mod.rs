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
//! How rows are stored (a +∞ frame around each row's columns) is told in `prepare.rs`.
//!
//! # Instruction sets
//!
//! The loops are written over fixed-size `[f32; W]` arrays, which LLVM turns into
//! vector instructions. The same generic body is compiled three times on x86-64 —
//! inside `#[target_feature]` for AVX-512 (W = 16) and AVX2+FMA (W = 8), and for
//! the baseline SSE2 target (W = 8), one [`isa::Kernel`] each — and the best one the CPU supports is
//! picked once at run time: AVX2 by default (see `isa.rs`), `MOTIONWARP_ISA=avx512`
//! opts in to AVX-512 and `MOTIONWARP_ISA=base` forces the portable body.
//!
//! # Files
//!
//! - this file: the entry points ([`run`], [`run_rows`]) and the [`Scratch`] a
//!   [`super::Warper`] keeps between runs;
//! - `prepare.rs`: the schedule's choice and the packed (or transposed) inputs and rows;
//! - `dp.rs`: the DP template, row by row, with early abandoning;
//! - `lanes.rs` and `columns.rs`: one row of each schedule;
//! - `simd.rs`: the unchecked vector loads and stores and the branch-free `min` they share;
//! - `isa.rs`: CPU detection and the [`isa::Kernel`] trait, one implementation per
//!   instruction set in `base.rs` and `x86.rs`;
//! - `trace.rs`: reading a traced run (group costs, backtracking);
//! - its tests, `tests/it/engine/kernel.rs`: the kernel against [`super::naive`] and against itself.

// Hidden from the docs (public for the engine's tests only): its links name private items
// for readers of the source.
#![allow(rustdoc::private_intra_doc_links)]

mod base;
mod columns;
mod dp;
mod isa;
mod lanes;
mod prepare;
mod simd;
mod trace;
#[cfg(target_arch = "x86_64")]
mod x86;

pub use isa::isa_name;
pub(super) use isa::{isa, Isa};
pub(super) use prepare::uses;
pub(crate) use trace::{backtrack, group_costs};

use super::band::Band;
use super::Layout;
use super::Sequence;
use crate::measure::{Measure, MeasureKind};
use isa::Kernel;
use std::ops::Range;

/// The cost of a cell no path reaches.
pub const INF: f32 = f32::INFINITY;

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
pub struct Scratch {
    pub(crate) band: Band,
    /// Whether `dp` holds every row (needed for backtracking).
    pub(crate) traced: bool,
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
    /// Bytes the buffers hold room for.
    pub fn bytes(&self) -> usize {
        let f = [
            &self.dp,
            &self.init,
            &self.av,
            &self.ad,
            &self.bv,
            &self.bd,
            &self.w,
            &self.cost,
            &self.b_seen.values,
            &self.b_seen.derivs,
        ];
        let floats: usize = f.iter().map(|v| v.capacity()).sum();
        (floats + self.idx.capacity() + self.band.lo.capacity() + self.band.hi.capacity()) * 4
            + self.spans.capacity() * 8
    }

    /// Buffers as large as these, holding nothing (no band, no B seen): what
    /// [`super::Warper::sized_like`] gives another owner.
    pub fn sized_like(&self) -> Scratch {
        use super::sized_like as like;
        Scratch {
            band: self.band.sized_like(),
            traced: false,
            schedule: self.schedule,
            slots: self.slots,
            lanes: self.lanes,
            frame: self.frame,
            parts: self.parts,
            dp: like(&self.dp),
            init: like(&self.init),
            av: like(&self.av),
            ad: like(&self.ad),
            bv: like(&self.bv),
            bd: like(&self.bd),
            w: like(&self.w),
            idx: like(&self.idx),
            spans: like(&self.spans),
            colstride: self.colstride,
            cost: like(&self.cost),
            cost_stride: self.cost_stride,
            band_key: None,
            b_seen: BSeen {
                addr: 0,
                values: Vec::with_capacity(self.b_seen.values.capacity()),
                derivs: Vec::with_capacity(self.b_seen.derivs.capacity()),
                key: Default::default(),
            },
        }
    }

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

/// [`run_rows`], untraced and with no bound of the rows to come, for the measure named at run
/// time: the engine's tests call the kernel through this (and [`portable_rows`]) so that their
/// crate does not compile it again.
#[doc(hidden)]
pub fn untraced_rows(
    kind: MeasureKind,
    (a, b, layout): (&Sequence, &Sequence, &Layout),
    radius: usize,
    scratch: &mut Scratch,
    abandon_above: f32,
    rows: Range<usize>,
) -> Rows {
    crate::with_measure!(kind, M => run_rows::<M>(a, b, layout, radius, scratch, false, abandon_above, &[], rows))
}

/// The portable kernel ([`base::Base`]) on every row, whatever instruction set [`isa`] chose
/// for this process, with values and derivatives packed: the tests compare it with the
/// dispatched kernel.
#[doc(hidden)]
pub fn portable_rows(
    kind: MeasureKind,
    a: &Sequence,
    b: &Sequence,
    layout: &Layout,
    radius: usize,
) -> Rows {
    let mut s = Scratch::default();
    s.band.compute(a.frames(), b.frames(), radius);
    prepare::prepare(a, b, layout, &mut s, false, 8, (true, true));
    let job = Job {
        a,
        b,
        layout,
        radius,
        trace: false,
        limit: INF,
        rest: &[],
        rows: 0..usize::MAX,
    };
    // SAFETY: the baseline kernel runs on every CPU of its target.
    crate::with_measure!(kind, M => unsafe { <base::Base as Kernel>::dp::<M>(&job, &mut s) })
}

/// Where a dynamic program run a few rows at a time ([`run_rows`]) stands.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Rows {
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
    let job = Job {
        a,
        b,
        layout,
        radius,
        trace,
        limit: abandon_above,
        rest,
        rows,
    };
    match isa() {
        #[cfg(target_arch = "x86_64")]
        Isa::Avx512 => rows_on::<x86::Avx512, M>(&job, scratch),
        #[cfg(target_arch = "x86_64")]
        Isa::Avx2 => rows_on::<x86::Avx2, M>(&job, scratch),
        Isa::Base => rows_on::<base::Base, M>(&job, scratch),
    }
}

/// One dynamic program's inputs, as [`run_rows`] takes them: passed down as one value
/// through the instruction-set dispatch to the DP template, so the list is written once.
struct Job<'a> {
    a: &'a Sequence,
    b: &'a Sequence,
    layout: &'a Layout,
    radius: usize,
    /// Keep every row (for [`backtrack`]).
    trace: bool,
    /// `abandon_above`.
    limit: f32,
    /// Per row, a lower bound of what the later rows add (empty: none).
    rest: &'a [f32],
    rows: Range<usize>,
}

/// [`run_rows`] with kernel `K`, which [`isa`] must have seen this CPU run.
#[inline(always)]
fn rows_on<K: Kernel, M: Measure>(job: &Job<'_>, scratch: &mut Scratch) -> Rows {
    let (a, b) = (job.a, job.b);
    let (n, m, radius) = (a.frames(), b.frames(), job.radius);
    if job.rows.start == 0 {
        if scratch.band_key != Some((n, m, radius)) {
            scratch.band.compute(n, m, radius);
            scratch.band_key = Some((n, m, radius));
        }
        scratch.traced = job.trace;
        if n == 0 || m == 0 {
            return Rows::Done(Some(if n == m { 0.0 } else { INF }));
        }
        let (layout, trace) = (job.layout, job.trace);
        prepare::prepare(a, b, layout, scratch, trace, K::WIDTH, uses::<M>());
    }
    // SAFETY: `K` is the kernel of the instruction set `isa()` detected on this CPU.
    unsafe { K::dp::<M>(job, scratch) }
}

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
//!
//! # Files
//!
//! - this file: [`CandidateEnvelope`], the candidate's envelope tables and band geometries,
//!   kept across prototypes and built on demand;
//! - `geometry.rs`: where a prototype length meets the candidate length (each row's
//!   covering window);
//! - `sliding.rs`: the van Herk / Gil-Werman sliding min and max that build a table;
//! - `rows.rs`: the row bound ([`lb_keogh_rows`], [`lb_keogh_rows_below`]) and the bound
//!   of the rows after each row;
//! - `blocks.rs`: the block bound ([`RowBlocks`], [`lb_keogh_blocks_below`]);
//! - `sum.rs`: the summing loop both bounds share, portable; `avx2.rs`: its AVX2 form;
//! - its tests, `tests/it/engine/candidate.rs`: the bounds against the warping cost and against brute force.

#[cfg(target_arch = "x86_64")]
mod avx2;
mod blocks;
mod geometry;
mod rows;
mod sliding;
mod sum;

pub use blocks::{lb_keogh_blocks_below, RowBlocks};
pub use rows::{lb_keogh_rows, lb_keogh_rows_below};

use super::band::Band;
use super::kernel::uses;
use super::Sequence;
use crate::measure::Measure;
use geometry::{covering, covering_into, Geometry};
pub use sliding::envelope;

/// Tables kept at once: one for the row bound and one for the block bound. A table is
/// `4 × m × curves` values (1 MiB for a 700-frame candidate of 91 curves), and a daemon keeps
/// one envelope per performer, so a caller that needs several radii for one candidate
/// visits its prototypes in the order of their radius ([`CandidateEnvelope::row_radius`])
/// and builds each table once, or covers them all with one ([`CandidateEnvelope::cover`]).
const SLOTS: usize = 2;

/// Band geometries kept: a recogniser needs (window lengths × prototypes) of them, 600 for
/// 60 prototypes; more than this (offline runs over clips of many lengths) starts over.
const GEOMETRIES: usize = 16384;

/// Band geometries by (prototype frames, candidate frames, band radius).
type Geometries = rustc_hash::FxHashMap<(usize, usize, usize), Geometry>;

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
    /// a longer candidate arrives, so nothing allocates after the longest. Slot 0 takes
    /// the row bound's radius, slot 1 the block bound's (either uses the other's table
    /// when its radius is there): the pages of the block slot are never touched by a
    /// caller that bounds rows only.
    tables: Vec<f32>,
    /// Tables built since [`CandidateEnvelope::new`] (for tests of the visiting order).
    tables_built: u64,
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
    geometry: Geometries,
    /// Geometries shared read-only with the envelopes made from this one
    /// ([`CandidateEnvelope::sized_like`]): a recogniser's template computes them while
    /// warming up, and every other performer's looks them up here instead of computing
    /// (and keeping) its own.
    shared: std::sync::Arc<Geometries>,
    /// Off: geometries are not kept but computed again into `one` whenever asked for
    /// ([`CandidateEnvelope::keep_geometries`]).
    uncached: bool,
    /// The geometry computed last when uncached, its key, and the row and block ranges
    /// it was computed from (reused buffers).
    one: Option<(usize, usize, usize)>,
    one_geometry: Geometry,
    ranges: Vec<(usize, usize)>,
    block_ranges: Vec<(usize, usize)>,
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
    /// The panics both bounds document: `b` is the candidate `self` was reset with, and A
    /// (`a_curves` curves) and `layout` have its curves.
    fn check(&self, a_curves: usize, b: &Sequence, layout: &super::Layout) {
        assert!(
            b.frames() == self.m && b.curves == self.curves,
            "the candidate envelope was reset with another candidate"
        );
        assert_eq!(a_curves, self.curves, "A has the wrong number of curves");
        assert_eq!(
            layout.curves(),
            self.curves,
            "the layout has the wrong number of curves"
        );
    }

    /// An empty envelope; [`CandidateEnvelope::reset`] binds it to a candidate.
    pub fn new() -> Self {
        CandidateEnvelope::default()
    }

    /// An envelope for another owner: buffers as large as this one's (see
    /// [`crate::warp::Warper::sized_like`]), bound to no candidate, sharing this one's
    /// geometries ([`CandidateEnvelope::share_geometries`] first moves its own there).
    pub fn sized_like(&self) -> Self {
        use crate::warp::sized_like as like;
        CandidateEnvelope {
            m: 0,
            curves: 0,
            radii: like(&self.radii),
            tables: like(&self.tables),
            tables_built: 0,
            floor: 0,
            block_floor: 0,
            g: like(&self.g),
            h: like(&self.h),
            band: self.band.sized_like(),
            geometry: Geometries::default(),
            shared: std::sync::Arc::clone(&self.shared),
            uncached: self.uncached,
            one: None,
            one_geometry: Geometry {
                r: 0,
                centre: like(&self.one_geometry.centre),
                block_r: 0,
                block_centre: like(&self.one_geometry.block_centre),
            },
            ranges: like(&self.ranges),
            block_ranges: like(&self.block_ranges),
            elems: like(&self.elems),
            summed: 0,
            built: 0,
            rest: like(&self.rest),
        }
    }

    /// Keep the band geometry of every (prototype length, candidate length, radius) met
    /// (on, the default: a recogniser's few window lengths meet the same prototypes every
    /// round), or compute it again each time into reused buffers (off: for candidates of
    /// any length, such as whole movements, where a cache would grow with every new length
    /// and allocate on the way; a geometry costs about 1/curves of the bound that uses it).
    pub fn keep_geometries(&mut self, on: bool) {
        self.uncached = !on;
        self.one = None;
    }

    /// Moves the geometries computed so far to the read-only store that the envelopes
    /// [`CandidateEnvelope::sized_like`] makes share.
    pub fn share_geometries(&mut self) {
        if self.geometry.is_empty() {
            return;
        }
        let mut all = (*self.shared).clone();
        all.extend(self.geometry.drain());
        self.shared = std::sync::Arc::new(all);
    }

    /// Exchanges the storage of the envelope tables and of the sliding min/max that builds
    /// them with `[tables, g, h]` (a thread's buffers, lent for one classification:
    /// `motionwarp`'s `scratch` module) and forgets the candidate: the tables are built again after the
    /// next [`CandidateEnvelope::reset`], whatever the buffers hold.
    #[doc(hidden)] // for the rest of the library, not API
    pub fn swap_buffers(&mut self, [tables, g, h]: [&mut Vec<f32>; 3]) {
        std::mem::swap(&mut self.tables, tables);
        std::mem::swap(&mut self.g, g);
        std::mem::swap(&mut self.h, h);
        self.radii.fill(usize::MAX);
        self.m = 0;
    }

    /// Floats the buffers of [`CandidateEnvelope::swap_buffers`] hold room for.
    #[doc(hidden)] // for the rest of the library, not API
    pub fn buffer_capacities(&self) -> [usize; 3] {
        [self.tables.capacity(), self.g.capacity(), self.h.capacity()]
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
        self.one = None;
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
    /// The radius of the table the row bound of a prototype of `n` frames with band
    /// radius `radius` reads for the current candidate: a caller bounding many prototypes
    /// visits them in this order so that each table is built once (two slots only).
    pub fn row_radius(&mut self, n: usize, radius: usize) -> usize {
        self.geometry(n, radius).r.max(self.floor)
    }

    /// How many envelope tables this envelope has built (each `5 × m × curves` cells of
    /// work): the cost a visiting order should keep low.
    pub fn tables_built(&self) -> u64 {
        self.tables_built
    }

    /// Where prototypes of `n` frames meet the current candidate (kept in `geometry`).
    fn geometry(&mut self, n: usize, radius: usize) -> &Geometry {
        let m = self.m;
        if let Some(g) = self.shared.get(&(n, m, radius)) {
            return g;
        }
        if self.uncached {
            if self.one != Some((n, m, radius)) {
                let band = &mut self.band;
                band.compute(n, m, radius);
                self.ranges.clear();
                self.ranges.extend(
                    band.lo
                        .iter()
                        .zip(&band.hi)
                        .map(|(&lo, &hi)| (lo as usize, hi as usize)),
                );
                self.block_ranges.clear();
                self.block_ranges.extend(
                    self.ranges
                        .chunks(BLOCK)
                        .map(|b| (b[0].0, b[b.len() - 1].1)),
                );
                let g = &mut self.one_geometry;
                g.r = covering_into(&self.ranges, m, &mut g.centre);
                g.block_r = covering_into(&self.block_ranges, m, &mut g.block_centre);
                self.one = Some((n, m, radius));
            }
            return &self.one_geometry;
        }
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

    /// The slot holding B's table of radius `r`, built when missing: into slot 1 for
    /// the block bound (`blocks`), else slot 0.
    fn slot<M: Measure>(&mut self, b: &Sequence, r: usize, blocks: bool) -> usize {
        if let Some(s) = self.radii.iter().position(|&x| x == r) {
            return s;
        }
        let s = usize::from(blocks);
        let (m, c) = (self.m, self.curves);
        self.built += 5 * (m * c) as u64;
        self.tables_built += 1;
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

#[inline(always)]
pub(super) fn lesser(a: f32, b: f32) -> f32 {
    if a < b {
        a
    } else {
        b
    }
}

#[inline(always)]
pub(super) fn greater(a: f32, b: f32) -> f32 {
    if a > b {
        a
    } else {
        b
    }
}

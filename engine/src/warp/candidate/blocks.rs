//! The block bound: a prototype summarised in blocks of [`BLOCK`] rows, one row's work per
//! block, a cheap first test before the row bound.

use super::sum::{summed, Side};
use super::{greater, lesser, CandidateEnvelope, BLOCK};
use crate::measure::{Measure, MeasureKind};
use crate::warp::bounds::lower_by_margin;
use crate::warp::{Layout, Sequence};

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

/// A lower bound of the same costs as [`lb_keogh_rows_below`](super::lb_keogh_rows_below) from the blocks of the
/// prototype, one row's work per block: every row of a block lies in the block's ranges
/// and its band range in the union of the block's, so the gap of the block's range to
/// B's envelope over that union, times the block's rows, bounds the block's rows. Stops
/// once the sum exceeds `abandon_above`, like the row bound; leaves
/// [`CandidateEnvelope::rest`] empty. [`CandidateEnvelope::rows_summed`] then tells the
/// blocks summed.
///
/// # Panics
/// As [`lb_keogh_rows`](super::lb_keogh_rows).
pub fn lb_keogh_blocks_below(
    env: &mut CandidateEnvelope,
    a: &RowBlocks,
    b: &Sequence,
    layout: &Layout,
    radius: usize,
    measure: MeasureKind,
    abandon_above: f32,
) -> f32 {
    env.check(a.curves, b, layout);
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

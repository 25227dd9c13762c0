//! The row bound: each row of the prototype against B's envelope over the row's band
//! range, and from it the bound of the rows after each row (for early abandoning).

use super::sum::{summed, Side};
use super::CandidateEnvelope;
use crate::measure::{Measure, MeasureKind};
use crate::warp::bounds::lower_by_margin;
use crate::warp::{Layout, Sequence};

/// LB_Keogh of warping candidate `b` onto prototype `a` with Sakoe-Chiba radius `radius`,
/// from `env`'s envelopes of `b` (see the module docs): never above
/// [`Warper::cost`](crate::warp::Warper::cost) for any mode with `layout`'s weights and the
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
    env.check(a.curves, b, layout);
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

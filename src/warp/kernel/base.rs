//! The portable kernel: the template for the baseline target (SSE2 on x86-64), 8-float
//! vectors in blocks of four, no FMA.

use super::dp::dp;
use super::isa::Kernel;
use super::{Rows, Scratch};
use crate::measure::Measure;
use crate::warp::Sequence;
use std::ops::Range;

/// The baseline instruction set.
pub(super) struct Base;

impl Kernel for Base {
    const WIDTH: usize = 8;

    unsafe fn dp<M: Measure>(
        a: &Sequence,
        s: &mut Scratch,
        g: usize,
        trace: bool,
        limit: f32,
        rest: &[f32],
        rows: Range<usize>,
    ) -> Rows {
        dp::<M, 8, 4, false>(a, s, g, trace, limit, rest, rows)
    }
}

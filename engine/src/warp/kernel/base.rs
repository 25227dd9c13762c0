//! The portable kernel: the template for the baseline target (SSE2 on x86-64), 8-float
//! vectors in blocks of four, no FMA.

use super::dp::dp;
use super::isa::Kernel;
use super::{Job, Rows, Scratch};
use crate::measure::Measure;

/// The baseline instruction set.
pub(super) struct Base;

impl Kernel for Base {
    const WIDTH: usize = 8;

    unsafe fn dp<M: Measure>(job: &Job<'_>, s: &mut Scratch) -> Rows {
        dp::<M, 8, 4, false>(job, s)
    }
}

//! The x86-64 kernels: the template compiled inside `#[target_feature]` for AVX2 + FMA
//! (8-float vectors in blocks of three) and for AVX-512 (16-float vectors in blocks of four).

use super::dp::dp;
use super::isa::Kernel;
use super::{Job, Rows, Scratch};
use crate::measure::Measure;

/// AVX2 with FMA.
pub(super) struct Avx2;

impl Kernel for Avx2 {
    const WIDTH: usize = 8;

    #[target_feature(enable = "avx2,fma")]
    unsafe fn dp<M: Measure>(job: &Job<'_>, s: &mut Scratch) -> Rows {
        dp::<M, 8, 3, true>(job, s)
    }
}

/// AVX-512F (with AVX2 and FMA).
pub(super) struct Avx512;

impl Kernel for Avx512 {
    const WIDTH: usize = 16;

    #[target_feature(enable = "avx512f,avx2,fma")]
    unsafe fn dp<M: Measure>(job: &Job<'_>, s: &mut Scratch) -> Rows {
        dp::<M, 16, 4, true>(job, s)
    }
}

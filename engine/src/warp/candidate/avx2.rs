//! The summing loop of the bounds in AVX2 registers (LLVM does not vectorise the portable
//! form for the eight inputs of an interval).

use super::sum::{sum, Job, LANES};
use crate::measure::{Measure, MeasureKind};
use crate::warp::kernel::uses;

/// [`sum`] compiled for AVX2 and FMA, its rows summed by [`row_avx2`].
///
/// # Safety
/// The CPU has AVX2 and FMA.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
pub(super) unsafe fn sum_avx2<M: Measure>(
    job: &Job<'_>,
    e: &mut Vec<f32>,
    rows: &mut Vec<f32>,
) -> (f64, usize) {
    sum::<M, true>(job, e, rows)
}

/// One item's sum (see [`sum`]) in AVX2 registers, `c ≥ LANES` curves: whole lanes,
/// then the lane ending at `c` with `tail_w` (zero on the overlap). The portable
/// [`lane_add`] computes the same; LLVM vectorises it for six inputs but not for the
/// eight of an interval (measured 1.5× slower), so this instruction set has it spelled out.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
pub(super) unsafe fn row_avx2<M: Measure>(
    x: &[&[f32]; 8],
    c: usize,
    w: &[f32],
    tail_w: &[f32; LANES],
) -> f32 {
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

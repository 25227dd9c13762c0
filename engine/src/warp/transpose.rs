//! Time-major to curve-major transposition for the `Columns` schedule.
//!
//! The `Columns` kernel reads B curve by curve, so B is transposed once per warp
//! (or once per window, when the same B is warped against many prototypes). A
//! scalar strided copy cost 15–18 % of a dependent 54-curve 120 × 120 warp; on
//! x86-64 with AVX the copy goes through 8 × 8 register tiles instead.

/// Writes time-major `src` (`c` wide) curve-major into `dst`, `stride` floats per curve
/// (the padding is zero).
pub fn transpose(src: &[f32], c: usize, stride: usize, dst: &mut Vec<f32>) {
    let frames = src.len() / c;
    assert!(frames <= stride && src.len() == frames * c);
    dst.clear();
    dst.resize(c * stride, 0.0);
    let mut done = 0;
    #[cfg(target_arch = "x86_64")]
    if super::kernel::isa() != super::kernel::Isa::Base {
        // SAFETY: every ISA above `Base` was detected with AVX2, which implies AVX.
        unsafe { tiles_avx(src, c, frames, stride, dst) };
        done = frames / 8 * 8;
    }
    scalar(src, c, done, frames, stride, dst);
    if done > 0 {
        // The curves right of the last whole tile, for the tiled frames.
        let k0 = c / 8 * 8;
        for k in k0..c {
            for t in 0..done {
                dst[k * stride + t] = src[t * c + k];
            }
        }
    }
}

/// Frames `t0..t1` of every curve, one element at a time.
fn scalar(src: &[f32], c: usize, t0: usize, t1: usize, stride: usize, dst: &mut [f32]) {
    // Curve by curve: the strided reads stay in L1 and the writes are contiguous.
    for (k, d) in dst.chunks_exact_mut(stride).enumerate() {
        for (t, x) in d[t0..t1].iter_mut().enumerate() {
            *x = src[(t0 + t) * c + k];
        }
    }
}

/// The whole 8 × 8 tiles (8 frames × 8 curves) of the transposition.
///
/// # Safety
/// The CPU must support AVX; `src.len() == frames · c`, `dst.len() == c · stride`,
/// `frames ≤ stride`.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
unsafe fn tiles_avx(src: &[f32], c: usize, frames: usize, stride: usize, dst: &mut [f32]) {
    use std::arch::x86_64::*;
    assert!(src.len() == frames * c && dst.len() == c * stride && frames <= stride);
    let (s, d) = (src.as_ptr(), dst.as_mut_ptr());
    for t0 in (0..frames / 8 * 8).step_by(8) {
        for k0 in (0..c / 8 * 8).step_by(8) {
            // SAFETY: rows t0..t0+8 < frames and curves k0..k0+8 ≤ c are inside `src`;
            // curves k0..k0+8 < c and frames t0..t0+8 ≤ stride are inside `dst`.
            let r = |i: usize| _mm256_loadu_ps(s.add((t0 + i) * c + k0));
            let (r0, r1, r2, r3) = (r(0), r(1), r(2), r(3));
            let (r4, r5, r6, r7) = (r(4), r(5), r(6), r(7));
            let (a0, a1) = (_mm256_unpacklo_ps(r0, r1), _mm256_unpackhi_ps(r0, r1));
            let (a2, a3) = (_mm256_unpacklo_ps(r2, r3), _mm256_unpackhi_ps(r2, r3));
            let (a4, a5) = (_mm256_unpacklo_ps(r4, r5), _mm256_unpackhi_ps(r4, r5));
            let (a6, a7) = (_mm256_unpacklo_ps(r6, r7), _mm256_unpackhi_ps(r6, r7));
            let b0 = _mm256_shuffle_ps::<0x44>(a0, a2);
            let b1 = _mm256_shuffle_ps::<0xEE>(a0, a2);
            let b2 = _mm256_shuffle_ps::<0x44>(a1, a3);
            let b3 = _mm256_shuffle_ps::<0xEE>(a1, a3);
            let b4 = _mm256_shuffle_ps::<0x44>(a4, a6);
            let b5 = _mm256_shuffle_ps::<0xEE>(a4, a6);
            let b6 = _mm256_shuffle_ps::<0x44>(a5, a7);
            let b7 = _mm256_shuffle_ps::<0xEE>(a5, a7);
            let w = |k: usize, v: __m256| _mm256_storeu_ps(d.add((k0 + k) * stride + t0), v);
            w(0, _mm256_permute2f128_ps::<0x20>(b0, b4));
            w(1, _mm256_permute2f128_ps::<0x20>(b1, b5));
            w(2, _mm256_permute2f128_ps::<0x20>(b2, b6));
            w(3, _mm256_permute2f128_ps::<0x20>(b3, b7));
            w(4, _mm256_permute2f128_ps::<0x31>(b0, b4));
            w(5, _mm256_permute2f128_ps::<0x31>(b1, b5));
            w(6, _mm256_permute2f128_ps::<0x31>(b2, b6));
            w(7, _mm256_permute2f128_ps::<0x31>(b3, b7));
        }
    }
}

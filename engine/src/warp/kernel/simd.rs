//! The few vector primitives the schedules share: unchecked loads and stores of `W`
//! floats, the branch-free `min` and the optional FMA.

#[inline(always)]
pub(super) fn min2(a: f32, b: f32) -> f32 {
    // Plain compare instead of f32::min (which must handle NaN): one `minps` lane op.
    if a < b {
        a
    } else {
        b
    }
}

/// Loads `W` floats at `at` without a bounds test.
///
/// # Safety
/// `at + W <= s.len()`.
#[inline(always)]
pub(super) unsafe fn ldu<const W: usize>(s: &[f32], at: usize) -> [f32; W] {
    debug_assert!(at + W <= s.len());
    std::ptr::read_unaligned(s.as_ptr().add(at) as *const [f32; W])
}

/// Stores `W` floats at `at` without a bounds test.
///
/// # Safety
/// `at + W <= s.len()`.
#[inline(always)]
pub(super) unsafe fn stu<const W: usize>(s: &mut [f32], at: usize, v: [f32; W]) {
    debug_assert!(at + W <= s.len());
    std::ptr::write_unaligned(s.as_mut_ptr().add(at) as *mut [f32; W], v)
}

/// `acc + w·e`, fused into one FMA where the instruction set has it (`F`).
#[inline(always)]
pub(super) fn madd<const F: bool>(acc: f32, w: f32, e: f32) -> f32 {
    if F {
        w.mul_add(e, acc)
    } else {
        acc + w * e
    }
}

//! Which instruction set the kernels run with, and the trait every instruction set's
//! kernel implements (`base.rs`, `x86.rs`).

use super::{Job, Rows, Scratch};
use crate::measure::Measure;
use std::sync::atomic::{AtomicU8, Ordering};

/// One instruction set's build of the DP template ([`super::dp::dp`]).
pub(super) trait Kernel {
    /// Floats per vector: the lane width the inputs are packed for.
    const WIDTH: usize;

    /// The DP template compiled for this instruction set.
    ///
    /// # Safety
    /// The CPU runs this instruction set ([`isa`] detected it), and `s` was prepared
    /// for [`Kernel::WIDTH`].
    unsafe fn dp<M: Measure>(job: &Job<'_>, s: &mut Scratch) -> Rows;
}

#[derive(Clone, Copy, PartialEq, Eq, Debug)]
pub(in crate::warp) enum Isa {
    Base,
    #[cfg(target_arch = "x86_64")]
    Avx2,
    #[cfg(target_arch = "x86_64")]
    Avx512,
}

/// The best instruction set this CPU runs (capped by `MOTIONWARP_ISA`), detected once.
pub(in crate::warp) fn isa() -> Isa {
    static CACHE: AtomicU8 = AtomicU8::new(0);
    let code = match CACHE.load(Ordering::Relaxed) {
        0 => {
            let c = detect();
            CACHE.store(c, Ordering::Relaxed);
            c
        }
        c => c,
    };
    match code {
        #[cfg(target_arch = "x86_64")]
        3 => Isa::Avx512,
        #[cfg(target_arch = "x86_64")]
        2 => Isa::Avx2,
        _ => Isa::Base,
    }
}

fn detect() -> u8 {
    // AVX2 is the default even where AVX-512 exists: measured on a Xeon, 512-bit
    // square roots made vddtw-sum (the default measure) 15–35 % slower and dtw gained
    // nothing clear. `MOTIONWARP_ISA=avx512` opts in.
    let cap = match std::env::var("MOTIONWARP_ISA").as_deref() {
        Ok("base") => 1,
        Ok("avx512") => 3,
        _ => 2,
    };
    #[cfg(target_arch = "x86_64")]
    // Each kernel is compiled with every feature it names: test each one, not one
    // taken to imply the others (a VM may pass AVX-512F through and mask FMA).
    let best = if std::arch::is_x86_feature_detected!("avx512f")
        && std::arch::is_x86_feature_detected!("avx2")
        && std::arch::is_x86_feature_detected!("fma")
    {
        3
    } else if std::arch::is_x86_feature_detected!("avx2")
        && std::arch::is_x86_feature_detected!("fma")
    {
        2
    } else {
        1
    };
    #[cfg(not(target_arch = "x86_64"))]
    let best = 1;
    best.min(cap)
}

/// The instruction set the warping kernels run with on this CPU: `"avx512"`,
/// `"avx2"` or `"base"` (portable), after the `MOTIONWARP_ISA` cap. For benchmark reports.
pub fn isa_name() -> &'static str {
    match isa() {
        Isa::Base => "base",
        #[cfg(target_arch = "x86_64")]
        Isa::Avx2 => "avx2",
        #[cfg(target_arch = "x86_64")]
        Isa::Avx512 => "avx512",
    }
}

//! CPU time for the bench commands: on a shared machine the time a process was given the
//! core, not the wall clock, tells what the work cost.

/// CPU time of `clock` in nanoseconds, if the system has it.
fn clock_ns(clock: libc::clockid_t) -> Option<u64> {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid, writable timespec and `clock` a constant clock id.
    (unsafe { libc::clock_gettime(clock, &mut ts) } == 0)
        .then(|| ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64)
}

/// CPU time of the calling thread in nanoseconds (`CLOCK_THREAD_CPUTIME_ID`: one system
/// call, well under a microsecond, fine-grained enough to time one push), 0 where
/// unavailable.
pub fn thread_cpu_ns() -> u64 {
    clock_ns(libc::CLOCK_THREAD_CPUTIME_ID).unwrap_or(0)
}

/// CPU seconds of the calling thread, if the system has a thread clock.
pub fn thread_cpu_seconds() -> Option<f64> {
    clock_ns(libc::CLOCK_THREAD_CPUTIME_ID).map(|ns| ns as f64 * 1e-9)
}

/// CPU seconds of the whole process, every thread (`CLOCK_PROCESS_CPUTIME_ID`).
pub fn process_cpu_seconds() -> Option<f64> {
    clock_ns(libc::CLOCK_PROCESS_CPUTIME_ID).map(|ns| ns as f64 * 1e-9)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The clocks advance with work done on them.
    #[test]
    fn clocks_count_work() {
        let (t0, p0) = (thread_cpu_ns(), process_cpu_seconds().unwrap());
        let mut x = 0u64;
        for i in 0..20_000_000u64 {
            x = x.wrapping_mul(6364136223846793005).wrapping_add(i);
        }
        std::hint::black_box(x);
        assert!(thread_cpu_ns() > t0);
        assert!(process_cpu_seconds().unwrap() > p0);
        assert!(thread_cpu_seconds().unwrap() > 0.0);
    }
}

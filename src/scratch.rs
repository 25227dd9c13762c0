//! Buffers a thread lends, one call at a time, to the classifiers it runs.
//!
//! Classifying a whole segment fills large buffers — the candidate's envelope tables, its
//! features, values and derivatives, the dynamic program's rows and transposed inputs:
//! about 1.5 MiB per performer with a real model — that nothing reads once the
//! classification returns. A daemon's worker runs its performers one after another, so one
//! set per thread serves them all: a classifier made with
//! [`crate::classify::Classifier::share_lent`] keeps none of its own and borrows this
//! thread's for the length of each [`crate::classify::Classifier::decide`] or
//! [`crate::classify::Classifier::evidence`].
//!
//! The buffers are storage that every classification lays out again before reading it
//! (what the kernel reuses, a band or a transposed candidate, it checks against its
//! inputs first), so classifiers of different models may share a thread; they only grow.
//! [`reserve`] sizes them when a performer is made (on the thread that will run it), so a
//! push never allocates; a classifier running on another thread grows that thread's
//! buffers at its first classification. Lock-free: a thread-local [`RefCell`].

use crate::warp::KernelScratch;
use std::cell::RefCell;

/// The storage one classification fills and no later one reads.
#[derive(Debug, Default)]
pub(crate) struct Buffers {
    /// The candidate's envelope tables and the sliding min/max's scratch
    /// ([`crate::warp::candidate::CandidateEnvelope`]).
    pub tables: Vec<f32>,
    pub g: Vec<f32>,
    pub h: Vec<f32>,
    /// The candidate's features, then its values and derivatives as a sequence.
    pub features: Vec<f32>,
    pub values: Vec<f32>,
    pub derivs: Vec<f32>,
    /// The warper's dynamic-program buffers.
    pub kernel: KernelScratch,
}

/// How large a lent classifier's buffers must be: what [`reserve`] grows a thread's to.
#[derive(Debug)]
pub(crate) struct Sizes {
    /// Floats of `tables`, `g`, `h`, `features`, `values`, `derivs`.
    pub floats: [usize; 6],
    /// Kernel buffers of the size needed, holding nothing (zeroed, never touched).
    pub kernel: KernelScratch,
}

impl Buffers {
    fn floats(&mut self) -> [&mut Vec<f32>; 6] {
        [
            &mut self.tables,
            &mut self.g,
            &mut self.h,
            &mut self.features,
            &mut self.values,
            &mut self.derivs,
        ]
    }
}

thread_local! {
    // `const` and `None` until first used: nothing is allocated to make it.
    static BUFFERS: RefCell<Option<Buffers>> = const { RefCell::new(None) };
}

/// Runs `f` with this thread's buffers, or returns `None` without running it when they
/// are in use (a classification inside a classification, which nothing does today) or
/// the thread is exiting: the caller then uses buffers of its own.
pub(crate) fn with<R>(f: impl FnOnce(&mut Buffers) -> R) -> Option<R> {
    BUFFERS
        .try_with(|b| {
            b.try_borrow_mut()
                .ok()
                .map(|mut b| f(b.get_or_insert_with(Buffers::default)))
        })
        .ok()
        .flatten()
}

/// Grows this thread's buffers to at least `sizes`. The new storage is zeroed by the
/// allocator and stays out of the resident set until a classification writes it.
pub(crate) fn reserve(sizes: &Sizes) {
    with(|b| {
        for (v, &n) in b.floats().into_iter().zip(&sizes.floats) {
            if v.capacity() < n {
                *v = vec![0.0; n];
            }
        }
        if b.kernel.bytes() < sizes.kernel.bytes() {
            b.kernel = sizes.kernel.sized_like();
        }
    });
}

/// Bytes this thread's buffers hold room for (for tests).
#[cfg(test)]
pub(crate) fn bytes() -> usize {
    with(|b| b.floats().iter().map(|v| v.capacity() * 4).sum::<usize>() + b.kernel.bytes())
        .unwrap_or_default()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reserve_grows_only_and_with_refuses_a_nested_borrow() {
        let sizes = |floats| Sizes {
            floats,
            kernel: KernelScratch::default(),
        };
        reserve(&sizes([10, 0, 0, 0, 5, 0]));
        let first = bytes();
        reserve(&sizes([4, 0, 0, 3, 0, 0]));
        assert!(first >= 60 && bytes() >= first + 12, "{first} {}", bytes());
        let nested = with(|_| with(|_| ()));
        assert_eq!(nested, Some(None), "the buffers are lent once at a time");
        // Another thread has buffers of its own.
        assert_eq!(std::thread::spawn(bytes).join().unwrap(), 0);
    }
}

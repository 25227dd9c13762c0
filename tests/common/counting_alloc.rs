//! A global allocator that counts the allocations of the thread that armed it, shared by
//! the allocation tests (each test binary installs it with `#[global_allocator]`). Only
//! the armed thread counts: the test harness's own threads allocate at times of their
//! choosing (a fresh-clone CI run once counted one of theirs during a test).

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicUsize, Ordering};

/// Counts `alloc` and `realloc` calls on threads that called [`arm`]`(true)`.
pub struct Counting;
/// Allocations counted so far.
pub static ALLOCS: AtomicUsize = AtomicUsize::new(0);

thread_local! {
    // `const`: reading it never allocates, so the allocator may read it.
    static ARMED: Cell<bool> = const { Cell::new(false) };
}

/// Starts (or stops) counting this thread's allocations.
pub fn arm(on: bool) {
    ARMED.with(|a| a.set(on));
}

fn armed() -> bool {
    ARMED.try_with(|a| a.get()).unwrap_or(false)
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        if armed() {
            ALLOCS.fetch_add(1, Ordering::Relaxed);
        }
        System.alloc(l)
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        System.dealloc(p, l)
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, n: usize) -> *mut u8 {
        if armed() {
            ALLOCS.fetch_add(1, Ordering::Relaxed);
        }
        System.realloc(p, l, n)
    }
}

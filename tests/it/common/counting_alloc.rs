//! The `it` binary's global allocator: it counts the allocations of each thread that armed
//! it, on that thread alone, for the allocation tests. All integration tests share this one
//! binary and run in parallel, so both the switch and the count are per thread: another
//! test's allocations (or the harness's own, which once landed inside a count on a
//! fresh-clone CI run) can never enter a count.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

/// Counts `alloc` and `realloc` calls (and live bytes) on threads that called [`arm`]`(true)`.
pub struct Counting;

#[global_allocator]
static GLOBAL: Counting = Counting;

thread_local! {
    // `const`: reading them never allocates, so the allocator may touch them.
    static ARMED: Cell<bool> = const { Cell::new(false) };
    static ALLOCS: Cell<usize> = const { Cell::new(0) };
    static LIVE: Cell<isize> = const { Cell::new(0) };
}

/// Starts (or stops) counting this thread's allocations.
pub fn arm(on: bool) {
    ARMED.with(|a| a.set(on));
}

/// Allocations counted on this thread so far.
pub fn allocs() -> usize {
    ALLOCS.with(Cell::get)
}

/// Bytes allocated minus bytes freed on this thread while armed: what the armed code
/// still holds (its own frees of memory allocated before arming count against it).
#[allow(dead_code)] // capi's tests include this file and count calls only
pub fn live_bytes() -> isize {
    LIVE.with(Cell::get)
}

fn armed() -> bool {
    // `try_with`: during thread teardown the locals may be gone; such allocations are not
    // the armed code's.
    ARMED.try_with(Cell::get).unwrap_or(false)
}

fn count(grown: isize) {
    if armed() {
        let _ = ALLOCS.try_with(|n| n.set(n.get() + 1));
        let _ = LIVE.try_with(|n| n.set(n.get() + grown));
    }
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        count(l.size() as isize);
        System.alloc(l)
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        if armed() {
            let _ = LIVE.try_with(|n| n.set(n.get() - l.size() as isize));
        }
        System.dealloc(p, l)
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, n: usize) -> *mut u8 {
        count(n as isize - l.size() as isize);
        System.realloc(p, l, n)
    }
}

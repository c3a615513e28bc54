//! A global allocator that counts heap allocations (alloc and realloc) per thread, for the
//! allocation-free tests of the real-time path (issue 12): `tests/allocation_free.rs` and
//! `gateway/tests/allocation_free.rs` include this file and declare
//! `#[global_allocator] static GLOBAL: Counting = Counting;`.
#![allow(dead_code)]

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

pub struct Counting;

thread_local! {
    /// Allocations made by this thread (the test harness allocates on its own threads).
    static MINE: std::cell::Cell<usize> = const { std::cell::Cell::new(0) };
    /// This thread's allocations also go to TAGGED (see [`tag_this_thread`]).
    static IS_TAGGED: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

/// Allocations made by tagged threads, readable from any thread.
static TAGGED: AtomicUsize = AtomicUsize::new(0);

fn note() {
    let _ = MINE.try_with(|c| c.set(c.get() + 1));
    if IS_TAGGED.try_with(|r| r.get()).unwrap_or(false) {
        TAGGED.fetch_add(1, Ordering::Relaxed);
    }
}

// SAFETY: forwards to the system allocator; only counts.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        note();
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        note();
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

/// Heap allocations made by `f` on this thread.
pub fn count(f: impl FnOnce()) -> usize {
    let before = MINE.with(|c| c.get());
    f();
    MINE.with(|c| c.get()) - before
}

/// From now on this thread's allocations are also counted in [`tagged`] (a thread
/// counted from another, such as the gateway's runner).
pub fn tag_this_thread() {
    IS_TAGGED.with(|r| r.set(true));
}

/// Allocations made so far by tagged threads.
pub fn tagged() -> usize {
    TAGGED.load(Ordering::Relaxed)
}

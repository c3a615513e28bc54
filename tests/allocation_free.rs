//! The fast RFTCA solver makes no heap allocation per call in the steady state
//! (issue 5): counted by a global allocator over many different requests.

mod common;

use rftca::airframe::Airframe;
use rftca::allocation::rftca_fast::RftcaFast;
use rftca::allocation::{Allocation, Allocator, Bounds, Status};
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

struct Counting;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

// SAFETY: forwards to the system allocator; only counts.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn solve_into_allocates_nothing_per_call() {
    let af = Airframe::admire();
    let mut rng = common::rng(99);
    let requests: Vec<_> = (0..500).map(|_| common::random_request(&af, &mut rng)).collect();
    let mut solver = RftcaFast::new(&af);
    let mut bounds = Bounds::new(&af, &requests[0]);
    let mut out = solver.allocate(&af, &requests[0]).unwrap();
    // Expected answers, computed through the ordinary trait path.
    let expected: Vec<Allocation> = requests.iter().map(|r| solver.allocate(&af, r).unwrap()).collect();
    let before = ALLOCATIONS.load(Ordering::Relaxed);
    let mut solved = 0;
    for (req, exp) in requests.iter().zip(&expected) {
        bounds.update(&af, req);
        if bounds.all_lost() || exp.status == Status::Fallback {
            continue;
        }
        solver.solve_into(req, &bounds, &mut out);
        assert_eq!(out.u, exp.u);
        assert_eq!(out.lambda, exp.lambda);
        solved += 1;
    }
    let during = ALLOCATIONS.load(Ordering::Relaxed) - before;
    assert!(solved > 400, "only {solved} requests exercised the Newton path");
    assert_eq!(during, 0, "{during} heap allocations over {solved} calls");
}

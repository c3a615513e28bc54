//! `cargo bench --bench allocation`: divan timing of each allocation method on
//! the benchmark problem set of `rftca bench` (the CLI adds p99), and the peer crate
//! `wls-alloc` on the same problems (`benches/peer.rs`: per class, p99, answers compared).

use rftca::airframe::Airframe;
use rftca::allocation::{Method, Request};

fn main() {
    divan::main();
}

fn problems() -> (Airframe, Vec<Request>) {
    let af = Airframe::admire();
    let p = rftca::bench::problems(&af, 200, 7);
    (af, p)
}

#[divan::bench(args = Method::ALL)]
fn allocate(bencher: divan::Bencher, method: Method) {
    let (af, probs) = problems();
    let mut alloc = method.build(&af);
    let mut k = 0;
    bencher.bench_local(|| {
        k = (k + 1) % probs.len();
        divan::black_box(alloc.allocate(&af, &probs[k]).ok())
    });
}

/// The peer crate `wls-alloc` 0.4 (f32, stack only) on the same problems, posed as the
/// project's `wls` poses them: A = [√γ BW; I], b = [√γ d_des; u_h], γ = 1e6, surfaces that
/// are not free pinned by umin = umax = u_h (`benches/peer.rs` checks that the answers agree).
#[divan::bench]
fn wls_alloc_peer(bencher: divan::Bencher) {
    use rftca::allocation::Bounds;
    use wls_alloc::{MatA, VecN};
    let (af, probs) = problems();
    let g = rftca::allocation::wls::DEFAULT_GAMMA.sqrt();
    let mut bounds = Bounds::new(&af, &probs[0]);
    let mut k = 0;
    bencher.bench_local(|| {
        k = (k + 1) % probs.len();
        let req = &probs[k];
        bounds.update(&af, req);
        let mut a = MatA::<10, 7>::zeros();
        let mut b = VecN::<10>::zeros();
        for r in 0..3 {
            for i in 0..7 {
                a[(r, i)] = (g * af.b[(r, i)] * req.eff[i]) as f32;
            }
            b[r] = (g * req.d_des[r]) as f32;
        }
        for i in 0..7 {
            a[(3 + i, i)] = 1.0;
            b[3 + i] = bounds.hold[i] as f32;
        }
        let pin = |i: usize, v: f64| if bounds.free[i] { v } else { bounds.hold[i] } as f32;
        let umin = VecN::<7>::from_fn(|i, _| pin(i, bounds.lo[i]));
        let umax = VecN::<7>::from_fn(|i, _| pin(i, bounds.hi[i]));
        let mut us = VecN::<7>::from_fn(|i, _| bounds.hold[i] as f32);
        let mut ws = [0i8; 7];
        divan::black_box(wls_alloc::raw::solve_cls::<7, 10>(&a, &b, &umin, &umax, &mut us, &mut ws, 100));
        divan::black_box(us)
    });
}

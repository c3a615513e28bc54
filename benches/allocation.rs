//! `cargo bench --bench allocation`: divan timing of each allocation method on
//! the benchmark problem set of `rftca bench` (the CLI adds p99).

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

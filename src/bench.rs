//! The project's allocation benchmark: a fixed, seeded set of problems
//! (demands inside and outside the attainable set, random losses and partial
//! damage), each method timed per call; median and p99 reported.

use crate::airframe::Airframe;
use crate::allocation::{Method, Request};
use nalgebra::DVector;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

/// `count` random requests, reproducible from `seed`.
pub fn problems(af: &Airframe, count: usize, seed: u64) -> Vec<Request> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let m = af.n_surfaces();
    (0..count)
        .map(|_| {
            // Demands up to about twice what the healthy aircraft can produce.
            let scale = [40.0, 25.0, 12.0];
            let d_des = DVector::from_fn(3, |i, _| rng.random_range(-1.0..1.0) * scale[i]);
            let mut eff = DVector::from_element(m, 1.0);
            match rng.random_range(0..4) {
                0 => {}
                1 => eff[rng.random_range(0..m)] = 0.0,
                2 => {
                    eff[rng.random_range(0..m)] = 0.0;
                    let j = rng.random_range(0..m);
                    eff[j] *= rng.random_range(0.3..1.0);
                }
                _ => eff.iter_mut().for_each(|e| *e = rng.random_range(0.5..1.0)),
            }
            Request { d_des, eff, rho: rng.random_range(0.01..0.3), u_prev: None }
        })
        .collect()
}

#[derive(Debug, Clone, Serialize)]
pub struct Timing {
    pub method: Method,
    pub problems: usize,
    pub median_us: f64,
    pub p99_us: f64,
    pub mean_us: f64,
}

/// Time every method on the same problems (one warm-up pass, then `repeats`).
pub fn run(af: &Airframe, methods: &[Method], problems: &[Request], repeats: usize) -> Vec<Timing> {
    methods
        .iter()
        .map(|&method| {
            let mut alloc = method.build(af);
            for req in problems.iter().take(20) {
                let _ = alloc.allocate(af, req);
            }
            let mut times = Vec::with_capacity(problems.len() * repeats);
            for _ in 0..repeats {
                for req in problems {
                    let t0 = std::time::Instant::now();
                    let out = alloc.allocate(af, req);
                    times.push(t0.elapsed().as_secs_f64() * 1e6);
                    std::hint::black_box(out.ok());
                }
            }
            times.sort_by(f64::total_cmp);
            let pct = |p: f64| times[((times.len() - 1) as f64 * p).round() as usize];
            Timing {
                method,
                problems: problems.len(),
                median_us: pct(0.5),
                p99_us: pct(0.99),
                mean_us: times.iter().sum::<f64>() / times.len() as f64,
            }
        })
        .collect()
}

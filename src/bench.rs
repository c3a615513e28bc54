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

/// One benchmark problem as solved (SPEC §3): the data a second implementation
/// needs to pose the identical SDP (bounds already intersected, lost surfaces held).
#[derive(Debug, Clone, Serialize)]
pub struct ExportedProblem {
    pub d_des: Vec<f64>,
    pub eff: Vec<f64>,
    pub rho: f64,
    pub lo: Vec<f64>,
    pub hi: Vec<f64>,
    pub hold: Vec<f64>,
    pub free: Vec<bool>,
    /// λ of the default (fast) RFTCA solver, for a cross-check.
    pub lambda: f64,
}

/// The benchmark set with the airframe's B, Bⱼ, u₀ and the SDP's ε.
#[derive(Debug, Clone, Serialize)]
pub struct Export {
    pub b: Vec<Vec<f64>>,
    pub b_unc: Vec<Vec<Vec<f64>>>,
    pub u_neutral: Vec<f64>,
    pub epsilon: f64,
    pub problems: Vec<ExportedProblem>,
}

/// Export `problems` for an external solver (the CVXPY comparison of `scripts/bench-allocation`).
pub fn export(af: &Airframe, problems: &[Request]) -> Export {
    let rows = |m: &nalgebra::DMatrix<f64>| (0..m.nrows()).map(|r| m.row(r).iter().copied().collect()).collect();
    let mut alloc = Method::Rftca.build(af);
    Export {
        b: rows(&af.b),
        b_unc: af.b_unc.iter().map(rows).collect(),
        u_neutral: af.u_neutral().iter().copied().collect(),
        epsilon: crate::allocation::rftca::DEFAULT_EPSILON,
        problems: problems
            .iter()
            .map(|req| {
                let b = crate::allocation::Bounds::new(af, req);
                let v = |x: &DVector<f64>| x.iter().copied().collect::<Vec<f64>>();
                ExportedProblem {
                    d_des: v(&req.d_des),
                    eff: v(&req.eff),
                    rho: req.rho,
                    lo: v(&b.lo),
                    hi: v(&b.hi),
                    hold: v(&b.hold),
                    free: b.free.clone(),
                    lambda: alloc.allocate(af, req).map_or(f64::NAN, |a| a.lambda),
                }
            })
            .collect(),
    }
}

//! The project's allocation benchmark (issue 9): a fixed, seeded set of problems in
//! four classes of what a control loop meets, with random losses and partial
//! damage, each method timed per call; median and p99 reported per class.
//!
//! The classes are set by the LP scale of the attainable moment set (Durham 1993,
//! [`crate::allocation::attainable`]): along a random demand direction (weighted
//! like the loop's demands, ±40 / ±25 / ±12), t* is the largest multiple attainable
//! within the position limits, and the demand is t·t*·direction with
//! - [`Class::Inside`]: t ∈ [0.05, 0.8], well inside the AMS;
//! - [`Class::Saturating`]: t ∈ [0.9, 1], attainable but within 10 % of the AMS
//!   boundary along its direction, where the surfaces run at or near their limits;
//! - [`Class::Unattainable`]: t ∈ [1.5, 10], outside, far outside at the top;
//! - [`Class::RateLimited`]: u_prev given and t ∈ [0.3, 1] attainable within the
//!   position limits, but not within the rate window u_prev ± rate·Ts (its scale s
//!   with the window is below 1, or the segment misses the windowed set).
//!
//! [`classify`] recomputes the class of any request from its scales.

use crate::airframe::Airframe;
use crate::allocation::attainable;
use crate::allocation::{Bounds, Method, Request};
use nalgebra::{DVector, Vector3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

/// The problem classes of the benchmark (module documentation).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Class {
    Inside,
    Saturating,
    Unattainable,
    RateLimited,
    /// Every problem (the summary row).
    All,
}

impl Class {
    pub const PROBLEMS: [Class; 4] = [Class::Inside, Class::Saturating, Class::Unattainable, Class::RateLimited];

    pub fn name(self) -> &'static str {
        match self {
            Class::Inside => "inside",
            Class::Saturating => "saturating",
            Class::Unattainable => "unattainable",
            Class::RateLimited => "rate-limited",
            Class::All => "all",
        }
    }
}

/// The largest t ≥ 0 with t·d attainable within `bounds` (∞ capped at 1e12), or None when no
/// t ≥ 0 has it (the windowed set excludes the whole half-line).
pub fn max_scale(af: &Airframe, req: &Request, bounds: &Bounds, d: &Vector3<f64>) -> Option<f64> {
    let mut gens = Vec::with_capacity(af.n_surfaces());
    let h = attainable::generators(&af.b, &req.eff, bounds, &mut gens);
    attainable::ray_interval(&gens, &h, d, 1e12).0.map(|(_, t)| t)
}

/// The class of a request from its LP scales: with the rate window (if any) and with the
/// position limits alone.
pub fn classify(af: &Airframe, req: &Request) -> Class {
    let d = Vector3::new(req.d_des[0], req.d_des[1], req.d_des[2]);
    let positional = Request { u_prev: None, ..req.clone() };
    let t_pos = max_scale(af, &positional, &Bounds::new(af, &positional), &d).unwrap_or(0.0);
    if req.u_prev.is_some() && t_pos >= 1.0 {
        let t_win = max_scale(af, req, &Bounds::new(af, req), &d);
        if t_win.is_none_or(|t| t < 1.0) {
            return Class::RateLimited;
        }
    }
    match 1.0 / t_pos {
        t if t <= 0.8 => Class::Inside,
        t if t <= 1.0 => Class::Saturating,
        _ => Class::Unattainable,
    }
}

fn random_faults(rng: &mut ChaCha8Rng, m: usize) -> DVector<f64> {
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
    eff
}

/// `count` random requests, a quarter of each class, reproducible from `seed`.
pub fn classified_problems(af: &Airframe, count: usize, seed: u64) -> Vec<(Class, Request)> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let m = af.n_surfaces();
    let mut out = Vec::with_capacity(count);
    while out.len() < count {
        let class = Class::PROBLEMS[out.len() % 4];
        let eff = random_faults(&mut rng, m);
        let scale = [40.0, 25.0, 12.0];
        let dir = Vector3::from_fn(|i, _| rng.random_range(-1.0..1.0) * scale[i]);
        let rho = rng.random_range(0.01..0.3);
        let mut req = Request { d_des: DVector::zeros(3), eff, rho, u_prev: None };
        let Some(t_star) = max_scale(af, &req, &Bounds::new(af, &req), &dir).filter(|t| *t > 0.0) else {
            continue;
        };
        let t = match class {
            Class::Inside => rng.random_range(0.05..0.8),
            Class::Saturating => rng.random_range(0.9..1.0),
            Class::Unattainable => rng.random_range(1.5..10.0),
            _ => rng.random_range(0.3..1.0),
        };
        req.d_des = DVector::from_column_slice((dir * (t * t_star)).as_slice());
        if class == Class::RateLimited {
            req.u_prev = Some(DVector::from_fn(m, |i, _| rng.random_range(af.surfaces[i].min..af.surfaces[i].max)));
        }
        // Keep it only if its scales put it in the class drawn (a random u_prev need not
        // make the window bind; t at the edges of the ranges is reclassified by the LP).
        if classify(af, &req) == class {
            out.push((class, req));
        }
    }
    out
}

/// `count` random requests of all classes (see [`classified_problems`]).
pub fn problems(af: &Airframe, count: usize, seed: u64) -> Vec<Request> {
    classified_problems(af, count, seed).into_iter().map(|(_, r)| r).collect()
}

#[derive(Debug, Clone, Serialize)]
pub struct Timing {
    pub method: Method,
    pub class: Class,
    pub problems: usize,
    pub median_us: f64,
    pub p99_us: f64,
    pub mean_us: f64,
}

fn timing(method: Method, class: Class, problems: usize, mut times: Vec<f64>) -> Timing {
    times.sort_by(f64::total_cmp);
    let pct = |p: f64| times[((times.len() - 1) as f64 * p).round() as usize];
    Timing {
        method,
        class,
        problems,
        median_us: pct(0.5),
        p99_us: pct(0.99),
        mean_us: times.iter().sum::<f64>() / times.len() as f64,
    }
}

/// Time every method on the same problems (one warm-up pass, then `repeats`), per class and
/// over all problems.
pub fn run(af: &Airframe, methods: &[Method], problems: &[(Class, Request)], repeats: usize) -> Vec<Timing> {
    let mut out = Vec::new();
    for &method in methods {
        let mut alloc = method.build(af);
        for (_, req) in problems.iter().take(20) {
            let _ = alloc.allocate(af, req);
        }
        let mut times: Vec<(Class, f64)> = Vec::with_capacity(problems.len() * repeats);
        for _ in 0..repeats {
            for (class, req) in problems {
                let t0 = std::time::Instant::now();
                let out = alloc.allocate(af, req);
                times.push((*class, t0.elapsed().as_secs_f64() * 1e6));
                std::hint::black_box(out.ok());
            }
        }
        for class in Class::PROBLEMS {
            let t: Vec<f64> = times.iter().filter(|(c, _)| *c == class).map(|(_, t)| *t).collect();
            if !t.is_empty() {
                let n = problems.iter().filter(|(c, _)| *c == class).count();
                out.push(timing(method, class, n, t));
            }
        }
        out.push(timing(method, Class::All, problems.len(), times.iter().map(|(_, t)| *t).collect()));
    }
    out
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
    pub class: Class,
    /// The demand RFTCA allocates for: d_des scaled into the attainable set.
    pub d_alloc: Vec<f64>,
    /// εᵢ(ρ) = wᵢ (ε + κρ²) of the speed-weighted term, per surface.
    pub epsilon: Vec<f64>,
    /// The worst case r²(u; d_alloc) of the default (fast) RFTCA solver's u: the λ an
    /// external solver of the same SDP for d_alloc reaches, for a cross-check.
    pub lambda: f64,
}

/// The benchmark set with the airframe's B, Bⱼ and u₀.
#[derive(Debug, Clone, Serialize)]
pub struct Export {
    pub b: Vec<Vec<f64>>,
    pub b_unc: Vec<Vec<Vec<f64>>>,
    pub u_neutral: Vec<f64>,
    pub problems: Vec<ExportedProblem>,
}

/// Export `problems` for an external solver (the CVXPY comparison of `scripts/bench-allocation`).
pub fn export(af: &Airframe, problems: &[(Class, Request)]) -> Export {
    use crate::allocation::rftca::{DEFAULT_EPSILON, DEFAULT_SPEED_WEIGHT, epsilon_weights, scaled_demand};
    let rows = |m: &nalgebra::DMatrix<f64>| (0..m.nrows()).map(|r| m.row(r).iter().copied().collect()).collect();
    let mut alloc = Method::Rftca.build(af);
    let mut gens = Vec::new();
    Export {
        b: rows(&af.b),
        b_unc: af.b_unc.iter().map(rows).collect(),
        u_neutral: af.u_neutral().iter().copied().collect(),
        problems: problems
            .iter()
            .map(|(class, req)| {
                let b = Bounds::new(af, req);
                let v = |x: &DVector<f64>| x.iter().copied().collect::<Vec<f64>>();
                let d = DVector::from_column_slice(
                    scaled_demand(&af.b, (&af.u_min(), &af.u_max()), req, &b, &mut gens).d.as_slice(),
                );
                let lambda = alloc.allocate(af, req).map_or(f64::NAN, |a| {
                    crate::allocation::worst_case::squared_residual(af, &req.eff, req.rho, &a.u, &d)
                });
                ExportedProblem {
                    d_des: v(&req.d_des),
                    eff: v(&req.eff),
                    rho: req.rho,
                    lo: v(&b.lo),
                    hi: v(&b.hi),
                    hold: v(&b.hold),
                    free: b.free.clone(),
                    class: *class,
                    d_alloc: v(&d),
                    epsilon: v(&epsilon_weights(af, DEFAULT_EPSILON, DEFAULT_SPEED_WEIGHT, req.rho)),
                    lambda,
                }
            })
            .collect(),
    }
}

/// The requests of the gateway bench's step loop (`gateway/benches/turnaround.rs`), replayed in
/// order: `FlightControl` with RFTCA against the ADMIRE plant with physical actuators (w variance
/// 0.3, seed 1, θ = 0), references α 4°/0, p ±3°/s square waves switching every 200 samples, the
/// commands sent as the gateway sends them (u / full scale in f32), the estimator on (`fdi`, the
/// gateway's default: d_des less the declared surfaces' offset, eff = the estimate, u(k−1) with
/// the excitation) or off. Steps whose Newton method falls back from the warm start cluster at
/// the references' edges (README "Gateway", session 8). All 3,200 samples (the bench's 200 warm-up ones included); the only
/// difference from the gateway is the state's MAVLink round trip (f32 attitude and rates).
pub fn step_loop(af: &Airframe, fdi: bool) -> Vec<Request> {
    use crate::controller::VirtualController;
    use crate::fdi::FdiConfig;
    use crate::flight_control::FlightControl;
    use crate::simulation::plant::Plant;
    let ctrl = VirtualController::from_airframe(af).expect("the airframe's controller");
    let mut fc = FlightControl::new(af, ctrl, Method::Rftca);
    if fdi {
        fc.enable_fdi(FdiConfig::for_airframe(af));
    }
    let mut plant = Plant::new(af, &vec![0.0; af.b_unc.len()], 0.3, 1).expect("the bench plant");
    let scale: Vec<f64> = af.surfaces.iter().map(|x| x.min.abs().max(x.max.abs())).collect();
    let ones = DVector::from_element(af.n_surfaces(), 1.0);
    let none = vec![None; af.n_surfaces()];
    let mut reqs = Vec::with_capacity(3200);
    for k in 0..3200 {
        let on = (k / 200) % 2 == 0;
        let r = DVector::from_vec(vec![if on { 4.0 } else { 0.0 }, 0.0, if on { 3.0 } else { -3.0 }]);
        let u = fc.step_fdi_command(&plant.x, &r, &none, None).expect("a valid step").allocation.u.clone();
        reqs.push(fc.request().clone());
        // As the gateway: the command sent is told to the estimator, then its bank runs.
        fc.commanded(&u);
        fc.finish_fdi();
        let sent = DVector::from_fn(af.n_surfaces(), |i, _| f64::from((u[i] / scale[i]) as f32) * scale[i]);
        plant.step(&sent, &ones);
    }
    reqs
}

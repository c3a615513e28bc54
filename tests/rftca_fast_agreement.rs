//! The fast RFTCA solver against the clarabel SDP reference (issue 5, SPEC §3):
//! on 10,000 random requests (demands inside and outside the attainable set,
//! random losses and partial damage, ρ ∈ [0.01, 0.3], with and without rate
//! windows) λ_fast = λ_sdp to 1e-6 relative or 1e-9 absolute, u inside the
//! bounds, and the worst case r²(u) of the returned u, computed independently by
//! the trust-region route of `worst_case.rs`, agrees with λ_fast. Also ρ = 0,
//! degenerate demands, explicit Bᵢ structures and the iteration bound. Demands
//! outside the attainable set are scaled into it identically by both routes
//! (issue 9): there the optimised objective is compared, and λ against d_des
//! checked against the independent worst case of each route's u.

mod common;

use nalgebra::{DMatrix, DVector};
use rand::RngExt;
use rftca::airframe::{Airframe, Structure};
use rftca::allocation::pinv::Pinv;
use rftca::allocation::rftca::{DEFAULT_EPSILON, DEFAULT_SPEED_WEIGHT, RftcaSdp, epsilon_weights, scaled_demand};
use rftca::allocation::rftca_fast::RftcaFast;
use rftca::allocation::worst_case::Effectiveness;
use rftca::allocation::{Allocator, Bounds, Request, Status};

/// λ agreement: 1e-6 relative or 1e-9 absolute. The fast solver stops within 1e-9·λ;
/// the SDP (at 1e-10) within 1e-10·(σ² + λ), where σ² ≥ λ* is the clipped
/// pseudo-inverse's worst case that scales it. 1e-6 relative covers σ²/λ* up to 1e4, and
/// the absolute floor the near-attainable demands where λ* → 0.
fn agree(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-9_f64.max(1e-6 * a.abs().max(b.abs()))
}

#[derive(Default, Debug)]
struct Tally {
    cases: usize,
    sdp_not_optimal: usize,
    max_rel_gap: f64,
}

/// Check `count` requests from `make(index)` on both solvers; panics with the case on disagreement.
fn check_cases(af: &Airframe, range: std::ops::Range<u64>, make: &dyn Fn(&Airframe, u64) -> Request) -> Tally {
    let e = Effectiveness::of(af);
    let mut fast = RftcaFast::new(af);
    let mut sdp = RftcaSdp::new(af).with_tolerance(1e-10);
    let mut tally = Tally::default();
    let mut gens = Vec::new();
    let u0 = af.u_neutral();
    for case in range {
        let req = make(af, case);
        let bounds = Bounds::new(af, &req);
        let f = fast.allocate(af, &req).unwrap();
        let s = sdp.allocate(af, &req).unwrap();
        tally.cases += 1;
        assert!(bounds.contains(&f.u, 0.0), "case {case}: u outside the bounds: {:?}", f.u);
        if bounds.all_lost() {
            assert_eq!(f.status, Status::Fallback);
            continue;
        }
        assert_eq!(f.status, Status::Optimal, "case {case}: fast solver {:?} after {} steps", f.status, f.iterations);
        // Independent worst case of the returned u: λ is an upper bound, tight.
        let r2 = e.squared_residual(&req.eff, req.rho, &f.u, &req.d_des);
        assert!(agree(f.lambda, r2), "case {case}: λ_fast = {} but r²(u) = {r2}", f.lambda);
        assert!(r2 <= f.lambda + 1e-12 * (1.0 + r2), "case {case}: λ_fast = {} below r²(u) = {r2}", f.lambda);
        // Both routes pose the same problem: min J(u) = r²(u; d) + Σ εᵢ(uᵢ − u₀ᵢ)² for the
        // demand d scaled into the attainable set (`allocation::attainable`; d = d_des when
        // attainable). J is what both solvers converge in; λ alone (and λ against d_des when
        // d ≠ d_des) has a non-zero gradient at the optimum, so it differs to first order in
        // the solvers' stopping points. J is computed for both u by the trust-region route.
        let d = scaled_demand(&af.b, (&af.u_min(), &af.u_max()), &req, &bounds, &mut gens).d;
        let d = DVector::from_column_slice(d.as_slice());
        let eps = epsilon_weights(af, DEFAULT_EPSILON, DEFAULT_SPEED_WEIGHT, req.rho);
        let j = |u: &DVector<f64>| {
            e.squared_residual(&req.eff, req.rho, u, &d)
                + (0..u.len()).map(|i| eps[i] * (u[i] - u0[i]).powi(2)).sum::<f64>()
        };
        if s.status != Status::Optimal {
            // The reference stopped early: its u still bounds the optimum of J from above.
            tally.sdp_not_optimal += 1;
            let (a, b) = (j(&f.u), j(&s.u));
            assert!(a <= b + 1e-9_f64.max(1e-6 * b), "case {case}: J(u_fast) = {a} > J(u_sdp) = {b}");
            continue;
        }
        let (a, b) = (j(&f.u), j(&s.u));
        // The SDP stops within 1e-10·(σ² + J) of its optimum, σ² the clipped pseudo-inverse's
        // worst case for d. When d is scaled onto the attainable boundary at small ρ, J* is
        // only the tiny ε term while σ² stays large: the SDP may then be worse than the fast
        // solver by that much (never better by more than `agree`).
        let sigma2 = Pinv::new(af).allocate(af, &Request { d_des: d.clone(), ..req.clone() }).unwrap().lambda;
        let sdp_excess = 1e-10 * (sigma2.max(1.0) + b);
        assert!(
            agree(a, b) || (a < b && b - a <= sdp_excess),
            "case {case}: fast {a} vs SDP {b} (λ {} vs {}; {req:?})",
            f.lambda,
            s.lambda
        );
        let rel = (a - b).abs() / b.abs().max(1e-3);
        tally.max_rel_gap = tally.max_rel_gap.max(rel);
    }
    tally
}

/// Split `count` cases over the machine's cores.
fn parallel(af: &Airframe, count: u64, make: fn(&Airframe, u64) -> Request) -> Tally {
    let threads = std::thread::available_parallelism().map_or(2, |n| n.get()).clamp(1, 8) as u64;
    let chunk = count.div_ceil(threads);
    let handles: Vec<_> = (0..threads)
        .map(|t| {
            let af = af.clone();
            std::thread::spawn(move || check_cases(&af, t * chunk..((t + 1) * chunk).min(count), &make))
        })
        .collect();
    let mut total = Tally::default();
    for h in handles {
        let t = h.join().unwrap();
        total.cases += t.cases;
        total.sdp_not_optimal += t.sdp_not_optimal;
        total.max_rel_gap = total.max_rel_gap.max(t.max_rel_gap);
    }
    total
}

fn random_case(af: &Airframe, case: u64) -> Request {
    common::random_request(af, &mut common::rng(0x5eed_0000 + case))
}

#[test]
fn fast_solver_agrees_with_the_sdp_on_10000_random_cases() {
    let af = Airframe::admire();
    let t = parallel(&af, 10_000, random_case);
    eprintln!("{t:?}");
    assert_eq!(t.cases, 10_000);
    assert!(t.sdp_not_optimal <= 100, "{} reference solves not optimal", t.sdp_not_optimal);
}

#[test]
fn rho_zero_is_the_nominal_least_squares_problem() {
    let af = Airframe::admire();
    let t = parallel(&af, 500, |af, case| Request { rho: 0.0, ..random_case(af, 1_000_000 + case) });
    assert_eq!(t.cases, 500);
}

#[test]
fn degenerate_demands_and_faults() {
    let af = Airframe::admire();
    let m = af.n_surfaces();
    let mut fast = RftcaFast::new(&af);
    // d_des = 0, healthy: u = u₀ = neutral, λ = 0 (N = 0, M = 0 there).
    let req = Request::healthy(&af, DVector::zeros(3));
    let out = fast.allocate(&af, &req).unwrap();
    assert!(out.lambda.abs() <= 1e-9, "λ = {}", out.lambda);
    assert!((&out.u - af.u_neutral()).amax() <= 1e-6, "u = {:?}", out.u);
    // All but one surface lost, with and without ρ.
    for rho in [0.0, 0.1] {
        let mut eff = DVector::zeros(m);
        eff[2] = 0.7;
        let req = Request { d_des: DVector::from_vec(vec![3.0, -1.0, 0.5]), eff, rho, u_prev: None };
        let t = check_cases(&af, 0..1, &|_, _| req.clone());
        assert_eq!(t.cases, 1);
    }
}

/// An airframe with explicit, dense random Bᵢ (q = 4) instead of the per-surface structure.
fn explicit_airframe(seed: u64) -> Airframe {
    let mut af = Airframe::admire();
    let mut rng = common::rng(seed);
    let scale = af.b.amax();
    af.b_unc =
        (0..4).map(|_| DMatrix::from_fn(3, af.n_surfaces(), |_, _| rng.random_range(-0.5..0.5) * scale)).collect();
    af.structure = Structure::Explicit(
        af.b_unc.iter().map(|bi| (0..3).map(|r| bi.row(r).iter().copied().collect()).collect()).collect(),
    );
    af
}

#[test]
fn explicit_uncertainty_structures_agree_too() {
    let af = explicit_airframe(11);
    let t = parallel(&af, 1_000, random_case);
    assert_eq!(t.cases, 1_000);
}

#[test]
fn the_iteration_bound_gives_a_defined_answer() {
    let af = Airframe::admire();
    let e = Effectiveness::of(&af);
    // The barrier's bound (the warm path's Newton steps come on top of it).
    let mut fast = RftcaFast::new(&af).with_max_iter(3).with_warm_start(false);
    for case in 0..200 {
        let req = random_case(&af, 2_000_000 + case);
        let bounds = Bounds::new(&af, &req);
        let out = fast.allocate(&af, &req).unwrap();
        assert!(bounds.contains(&out.u, 0.0), "case {case}: u outside the bounds");
        assert!(out.iterations <= 3);
        if out.status != Status::Fallback {
            // Still a certificate: λ bounds the worst case of the u returned.
            let r2 = e.squared_residual(&req.eff, req.rho, &out.u, &req.d_des);
            assert!(r2 <= out.lambda * (1.0 + 1e-12) + 1e-12, "case {case}: λ = {} < r²(u) = {r2}", out.lambda);
        }
    }
}

//! SPEC §3 reference values of the RFTCA SDP (ADMIRE B, per-surface structure,
//! ρ = 0.1, no ε term, d_des = [10, 5, −2]).

use nalgebra::DVector;
use rftca::airframe::Airframe;
use rftca::allocation::rftca::RftcaSdp;
use rftca::allocation::rftca_fast::RftcaFast;
use rftca::allocation::{Allocator, Bounds, Request, Status, worst_case};

/// Both RFTCA solvers as the paper poses the problem: no ε term, no speed weighting and no
/// scaling of d_des (which is attainable here, so the scaling would not change it anyway).
fn solvers(af: &Airframe) -> [Box<dyn Allocator>; 2] {
    [Box::new(RftcaSdp::paper(af)), Box::new(RftcaFast::paper(af))]
}

fn solve(eff: &[f64]) -> Vec<(DVector<f64>, f64)> {
    let af = Airframe::admire();
    solvers(&af).into_iter().map(|a| solve_with(&af, a, eff)).collect()
}

fn solve_with(af: &Airframe, mut alloc: Box<dyn Allocator>, eff: &[f64]) -> (DVector<f64>, f64) {
    let req = Request {
        d_des: DVector::from_vec(vec![10.0, 5.0, -2.0]),
        eff: DVector::from_vec(eff.to_vec()),
        rho: 0.1,
        u_prev: None,
    };
    let out = alloc.allocate(af, &req).unwrap();
    assert_eq!(out.status, Status::Optimal);
    let bounds = Bounds::new(af, &req);
    assert!(bounds.contains(&out.u, 1e-9), "u = {} outside the limits", out.u);
    // The certificate λ must equal the worst case of u computed by the trust-region route
    // (secular equation solved to ~1e-12): the solvers' λ is an upper bound on r²(u) within
    // their gap tolerance (≤ 1e-8·(1 + λ) ≈ 1.3e-8 here), far inside 1e-6.
    let r2 = worst_case::squared_residual(af, &req.eff, req.rho, &out.u, &req.d_des);
    assert!((r2 - out.lambda).abs() < 1e-6, "λ = {} but r²(u) = {r2}", out.lambda);
    (out.u, out.lambda)
}

/// SPEC §3 prints λ* to 6 decimals (rounding ≤ 5e-7); clarabel stops within
/// 1e-8·(1 + λ) and the fast solver within 1e-9·λ of it. 1e-6 holds both with margin,
/// and a solver 1e-4 relative off (3e-5 in λ) fails it.
const REFERENCE_TOL: f64 = 1e-6;

#[test]
fn healthy_reference_lambda() {
    for (_, lambda) in solve(&[1.0; 7]) {
        assert!((lambda - 0.299106).abs() < REFERENCE_TOL, "λ = {lambda}");
    }
}

#[test]
fn case1_reference_lambda() {
    for (u, lambda) in solve(&[1.0, 1.0, 1.0, 0.0, 1.0, 1.0, 0.8]) {
        assert!((lambda - 0.347602).abs() < REFERENCE_TOL, "λ = {lambda}");
        assert_eq!(u[3], 0.0, "the lost surface is held at neutral");
    }
}

//! RFTCA (the default solver, `Method::Rftca`) checked independently on random
//! demands and fault patterns (issue 2): u inside the bounds; its certificate λ
//! equals the worst case of the returned u computed by the trust-region route
//! and by ascent over θ; no feasible point nearby does better; and no other
//! method's worst case beats it — the baselines, and the clarabel SDP route.

mod common;

use nalgebra::{DMatrix, DVector};
use rand::RngExt;
use rftca::airframe::Airframe;
use rftca::allocation::worst_case::{Effectiveness, max_over_ball};
use rftca::allocation::{Bounds, Method, Status};

/// max ‖n + Pθ‖² over ‖θ‖ ≤ 1 by ascent from random starts: θ ← g/‖g‖ with
/// g = Pᵀ(n + Pθ) maximises the linearisation over the ball, so each step
/// increases the convex objective. Shares no code with the secular-equation route.
fn ascent_max(p: &DMatrix<f64>, n: &DVector<f64>, rng: &mut impl rand::Rng) -> f64 {
    let q = p.ncols();
    let f = |th: &DVector<f64>| (n + p * th).norm_squared();
    let mut best = f(&DVector::zeros(q));
    for _ in 0..8 {
        let mut th = DVector::from_fn(q, |_, _| rng.random_range(-1.0..1.0));
        th /= th.norm();
        for _ in 0..2000 {
            let g = p.transpose() * (n + p * &th);
            if g.norm() == 0.0 {
                break;
            }
            th = &g / g.norm();
        }
        best = best.max(f(&th));
    }
    best
}

/// The worst case of u for a request, by [`ascent_max`] on θ = ρθ̃.
fn ascent_worst_case(
    e: &Effectiveness,
    req: &rftca::allocation::Request,
    u: &DVector<f64>,
    rng: &mut impl rand::Rng,
) -> f64 {
    let p = e.m_matrix(&req.eff, u) * req.rho;
    let n = e.n_vector(&req.eff, u, &req.d_des);
    ascent_max(&p, &n, rng)
}

#[test]
fn rftca_is_certified_and_never_beaten() {
    let af = Airframe::admire();
    let e = Effectiveness::of(&af);
    let mut rng = common::rng(2026);
    let mut allocators: Vec<_> = Method::ALL.iter().map(|m| m.build(&af)).collect();
    let mut inaccurate = 0;
    for case in 0..300 {
        let req = common::random_request(&af, &mut rng);
        let bounds = Bounds::new(&af, &req);
        let outs: Vec<_> = allocators.iter_mut().map(|a| a.allocate(&af, &req).unwrap()).collect();
        let rftca = &outs[0];
        assert!(bounds.contains(&rftca.u, 1e-9), "case {case}: u outside the bounds");
        assert_ne!(rftca.status, Status::Fallback, "case {case}: the RFTCA solver failed");
        if rftca.status == Status::Inaccurate {
            inaccurate += 1;
        }
        let r2 = e.squared_residual(&req.eff, req.rho, &rftca.u, &req.d_des);
        // The fast solver's λ is within 1e-9·λ + 1e-11 of the optimum, the secular route
        // and the ascent are exact to ~1e-12, and the SDP baselines (rftca-sdp, rlsca) stop
        // at clarabel's 1e-8·(1 + λ): 1e-6·(1 + r²) holds them all, 100× above the loosest.
        let tol = 1e-6 * (1.0 + r2);
        assert!((r2 - rftca.lambda).abs() <= tol, "case {case}: λ = {} but r²(u) = {r2}", rftca.lambda);
        let ascent = ascent_worst_case(&e, &req, &rftca.u, &mut rng);
        assert!((ascent - r2).abs() <= tol, "case {case}: ascent over θ gives {ascent}, secular route {r2}");
        for (m, out) in Method::ALL.iter().zip(&outs).skip(1) {
            assert!(bounds.contains(&out.u, 1e-9), "case {case}: {m} left the bounds");
            let rb = e.squared_residual(&req.eff, req.rho, &out.u, &req.d_des);
            assert!(rb >= r2 - tol, "case {case}: {m} has worst case {rb} < RFTCA's {r2}");
        }
        // Local optimality: feasible perturbations never improve on u.
        for _ in 0..30 {
            let mut v = &rftca.u + DVector::from_fn(af.n_surfaces(), |_, _| rng.random_range(-0.5..0.5));
            bounds.clamp(&mut v);
            let rv = e.squared_residual(&req.eff, req.rho, &v, &req.d_des);
            assert!(rv >= r2 - tol, "case {case}: a nearby feasible u has {rv} < {r2}");
        }
    }
    assert!(inaccurate <= 3, "{inaccurate} of 300 solves were only inaccurate");
}

#[test]
fn trust_region_route_matches_ascent() {
    let mut rng = common::rng(5);
    for _ in 0..50 {
        let p = nalgebra::DMatrix::from_fn(3, 7, |_, _| rng.random_range(-1.0..1.0));
        let n = nalgebra::Vector3::from_fn(|_, _| rng.random_range(-2.0..2.0));
        let exact = max_over_ball(&p, &n);
        let nd = DVector::from_column_slice(n.as_slice());
        let ascent = ascent_max(&p, &nd, &mut rng);
        assert!((ascent - exact).abs() <= 1e-9 * (1.0 + exact), "ascent {ascent} vs secular {exact}");
    }
}

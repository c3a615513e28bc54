//! RFTCA (the default solver, `Method::Rftca`) checked independently on random
//! demands and fault patterns (issue 2): u inside the bounds; its certificate λ
//! equals the worst case of the returned u computed by the trust-region route
//! and by ascent over θ. Issue 9 changed what the default optimises: it
//! minimises J(u) = r²(u; d) + Σ εᵢ(uᵢ − u₀ᵢ)² for d = s·d_des, the demand scaled into
//! the attainable set, with speed weights εᵢ. So: no feasible point nearby and no
//! other method's u has a lower J; and the paper's problem (`RftcaFast::paper`: ε = 0,
//! no scaling) has a worst case against d_des that no other method beats — the
//! baselines, and the clarabel SDP route. (The default's own λ against d_des can be
//! beaten by a baseline: by up to the few percent the speed weighting costs, and by
//! more for unattainable demands, where keeping the direction costs moment.)

mod common;

use nalgebra::{DMatrix, DVector};
use rand::RngExt;
use rftca::airframe::Airframe;
use rftca::allocation::rftca::{DEFAULT_EPSILON, DEFAULT_SPEED_WEIGHT, epsilon_weights, scaled_demand};
use rftca::allocation::rftca_fast::RftcaFast;
use rftca::allocation::worst_case::{Effectiveness, max_over_ball};
use rftca::allocation::{Allocator, Bounds, Method, Status};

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
    let mut paper = RftcaFast::paper(&af);
    let mut gens = Vec::new();
    let u0 = af.u_neutral();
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
        // The default's objective J, for the demand it allocates for.
        let d = DVector::from_column_slice(
            scaled_demand(&af.b, (&af.u_min(), &af.u_max()), &req, &bounds, &mut gens).d.as_slice(),
        );
        let eps = epsilon_weights(&af, DEFAULT_EPSILON, DEFAULT_SPEED_WEIGHT, req.rho);
        let j = |u: &DVector<f64>| {
            e.squared_residual(&req.eff, req.rho, u, &d)
                + (0..u.len()).map(|i| eps[i] * (u[i] - u0[i]).powi(2)).sum::<f64>()
        };
        let j_rftca = j(&rftca.u);
        let tol_j = 1e-6 * (1.0 + j_rftca);
        // The paper's problem: its λ is the least worst case against d_des.
        let p = paper.allocate(&af, &req).unwrap();
        assert!(bounds.contains(&p.u, 1e-9), "case {case}: paper-mode u outside the bounds");
        let r2p = e.squared_residual(&req.eff, req.rho, &p.u, &req.d_des);
        let tol_p = 1e-6 * (1.0 + r2p);
        assert!((r2p - p.lambda).abs() <= tol_p, "case {case}: paper λ = {} but r²(u) = {r2p}", p.lambda);
        assert!(r2 >= r2p - tol_p, "case {case}: the default's worst case {r2} < the paper optimum {r2p}");
        for (m, out) in Method::ALL.iter().zip(&outs).skip(1) {
            assert!(bounds.contains(&out.u, 1e-9), "case {case}: {m} left the bounds");
            let rb = e.squared_residual(&req.eff, req.rho, &out.u, &req.d_des);
            assert!(rb >= r2p - tol_p, "case {case}: {m} has worst case {rb} < the paper optimum {r2p}");
            let jb = j(&out.u);
            assert!(jb >= j_rftca - tol_j, "case {case}: {m} has J = {jb} < RFTCA's {j_rftca}");
        }
        // Local optimality: feasible perturbations never improve on J at u, nor on the
        // paper's worst case at its u.
        for _ in 0..30 {
            let delta = DVector::from_fn(af.n_surfaces(), |_, _| rng.random_range(-0.5..0.5));
            let mut v = &rftca.u + &delta;
            bounds.clamp(&mut v);
            let jv = j(&v);
            assert!(jv >= j_rftca - tol_j, "case {case}: a nearby feasible u has J = {jv} < {j_rftca}");
            let mut v = &p.u + &delta;
            bounds.clamp(&mut v);
            let rv = e.squared_residual(&req.eff, req.rho, &v, &req.d_des);
            assert!(rv >= r2p - tol_p, "case {case}: a nearby feasible u has {rv} < the paper's {r2p}");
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

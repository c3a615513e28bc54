//! The baseline allocators against closed forms and optimality conditions.

mod common;

use nalgebra::{DMatrix, DVector};
use rand::RngExt;
use rftca::airframe::Airframe;
use rftca::allocation::cgi::Cgi;
use rftca::allocation::pinv::Pinv;
use rftca::allocation::rlsca::Rlsca;
use rftca::allocation::wls::{DEFAULT_GAMMA, Wls};
use rftca::allocation::{Allocator, Bounds, Method, Request, Status};

fn bw(af: &Airframe, eff: &DVector<f64>) -> DMatrix<f64> {
    let mut m = af.b.clone();
    for (i, f) in eff.iter().enumerate() {
        m.column_mut(i).scale_mut(*f);
    }
    m
}

/// Small demands with healthy or partly damaged surfaces (none lost): the
/// minimum-norm exact solution u = Bwᵀ(Bw Bwᵀ)⁻¹ d stays inside the limits.
fn unsaturated_request(af: &Airframe, rng: &mut impl rand::Rng) -> Request {
    let d = DVector::from_fn(3, |_, _| rng.random_range(-3.0..3.0));
    let eff = DVector::from_fn(af.n_surfaces(), |_, _| rng.random_range(0.5..1.0));
    Request { d_des: d, eff, rho: 0.1, u_prev: None }
}

#[test]
fn pinv_and_cgi_equal_the_normal_equations_when_unsaturated() {
    let af = Airframe::admire();
    let mut rng = common::rng(11);
    let (mut pinv, mut cgi) = (Pinv::new(&af), Cgi::new(&af));
    for _ in 0..200 {
        let req = unsaturated_request(&af, &mut rng);
        let b = bw(&af, &req.eff);
        let closed = b.transpose() * (&b * b.transpose()).try_inverse().unwrap() * &req.d_des;
        assert!(Bounds::new(&af, &req).contains(&closed, 0.0), "test demand must be unsaturated");
        for out in [pinv.allocate(&af, &req).unwrap(), cgi.allocate(&af, &req).unwrap()] {
            assert!((&out.u - &closed).amax() < 1e-9, "u = {} vs closed form {closed}", out.u);
            assert!((&b * &out.u - &req.d_des).amax() < 1e-9, "moment not exact");
        }
    }
}

#[test]
fn cgi_last_stage_is_least_squares_over_the_unsaturated_surfaces() {
    let af = Airframe::admire();
    let mut rng = common::rng(12);
    let mut cgi = Cgi::new(&af);
    let mut optimal = 0;
    for _ in 0..300 {
        let req = common::random_request(&af, &mut rng);
        let bounds = Bounds::new(&af, &req);
        let out = cgi.allocate(&af, &req).unwrap();
        assert!(bounds.contains(&out.u, 1e-12));
        let b = bw(&af, &req.eff);
        let free: Vec<usize> = (0..af.n_surfaces())
            .filter(|&i| bounds.free[i] && out.u[i] > bounds.lo[i] + 1e-9 && out.u[i] < bounds.hi[i] - 1e-9)
            .collect();
        // Normal equations of the final stage: B_Fᵀ (d − B u) = 0.
        let r = &req.d_des - &b * &out.u;
        for &i in &free {
            let g = b.column(i).dot(&r);
            assert!(g.abs() < 1e-8 * (1.0 + req.d_des.norm()), "surface {i}: gradient {g}");
        }
        // Optimal exactly when the demand is produced; a redistribution that ran out
        // of surfaces is only inaccurate.
        let met = r.norm() <= 1e-9 * (1.0 + req.d_des.norm());
        assert_eq!(out.status == Status::Optimal, met, "status {:?}, residual {}", out.status, r.norm());
        if met {
            optimal += 1;
        }
    }
    // The sample holds both kinds, so both branches of the status were checked.
    assert!(optimal > 0 && optimal < 300, "{optimal} of 300 met the demand");
}

#[test]
fn wls_satisfies_the_kkt_conditions_of_the_box_qp() {
    let af = Airframe::admire();
    let mut rng = common::rng(13);
    let mut wls = Wls::new(&af);
    for case in 0..300 {
        let req = common::random_request(&af, &mut rng);
        let bounds = Bounds::new(&af, &req);
        let out = wls.allocate(&af, &req).unwrap();
        assert!(bounds.contains(&out.u, 1e-12));
        // J(u) = ‖u − u_d‖² + γ‖BWu − d‖², u_d = neutral clamped into the window;
        // ∇J = 2(u − u_d) + 2γ(BW)ᵀ(BWu − d).
        let b = bw(&af, &req.eff);
        let res = &b * &out.u - &req.d_des;
        let u_d = DVector::from_fn(af.n_surfaces(), |i, _| af.surfaces[i].neutral.clamp(bounds.lo[i], bounds.hi[i]));
        let grad = (&out.u - u_d) * 2.0 + b.transpose() * &res * (2.0 * DEFAULT_GAMMA);
        let scale = 1e-6 * (1.0 + 2.0 * DEFAULT_GAMMA * b.amax() * req.d_des.amax());
        for i in (0..af.n_surfaces()).filter(|&i| bounds.free[i]) {
            let g = grad[i];
            let at_lo = out.u[i] <= bounds.lo[i] + 1e-9;
            let at_hi = out.u[i] >= bounds.hi[i] - 1e-9;
            let ok = if at_lo {
                g >= -scale
            } else if at_hi {
                g <= scale
            } else {
                g.abs() <= scale
            };
            assert!(ok, "case {case}, surface {i}: ∇J = {g} (lo {at_lo}, hi {at_hi}), u = {}", out.u);
        }
    }
}

#[test]
fn rlsca_minimises_its_objective() {
    let af = Airframe::admire();
    let mut rng = common::rng(14);
    let mut rlsca = Rlsca::new(&af);
    let mut others: Vec<_> =
        [Method::Pinv, Method::Cgi, Method::Wls, Method::Rftca].iter().map(|m| m.build(&af)).collect();
    for case in 0..200 {
        let req = common::random_request(&af, &mut rng);
        let bounds = Bounds::new(&af, &req);
        let b = bw(&af, &req.eff);
        let f = |u: &DVector<f64>| (&b * u - &req.d_des).norm() + req.rho * req.eff.component_mul(u).norm();
        let out = rlsca.allocate(&af, &req).unwrap();
        assert!(bounds.contains(&out.u, 1e-12));
        let fu = f(&out.u);
        let tol = 1e-6 * (1.0 + fu);
        for o in &mut others {
            let v = o.allocate(&af, &req).unwrap().u;
            assert!(f(&v) >= fu - tol, "case {case}: {} beats RLSCA on its own objective", o.method());
        }
        for _ in 0..30 {
            let mut v = &out.u + DVector::from_fn(af.n_surfaces(), |_, _| rng.random_range(-0.3..0.3));
            bounds.clamp(&mut v);
            assert!(f(&v) >= fu - tol, "case {case}: a nearby feasible u does better");
        }
    }
}

//! `rftca synthesize` default design (issue 2): poles inside the disk, exact
//! steady-state tracking, the H2/H∞ figures checked by second methods, and the
//! shipped gains reproduced by the command.

use nalgebra::{DMatrix, DVector};
use rftca::airframe::Airframe;
use rftca::controller::{VirtualController, spectral_radius};
use rftca::synthesis::{Design, h2_norm, hinf_norm, synthesize};

/// Clarabel's default gap tolerance on the synthesis SDP.
const SDP_GAP_TOL: f64 = 1e-8;

/// How far two solves of the same LMIs may put K apart. An interior-point method
/// stopped at a duality gap ε is within O(ε) of the optimum in the cost, but its
/// primal point only within O(√ε) when strict complementarity may fail (Sturm,
/// "Error bounds for linear matrix inequalities", SIAM J. Optim. 10, 2000: first-order
/// singularity degree). √1e-8 = 1e-4 relative to ‖K‖. Machines with other
/// BLAS kernels land anywhere in that ball (1.5e-6 was seen against the shipped K).
const K_REPRODUCTION_TOL: f64 = 1e-4;

#[test]
fn shipped_gains_meet_the_design() {
    // What matters about the shipped K, checked on K itself with second methods:
    // the poles, the exact H2 and H∞ figures, against the design's own bounds.
    let af = Airframe::admire();
    let design = Design::default();
    assert_eq!(af.design, design.describe(), "the shipped gains name the default design");
    let shipped = VirtualController::from_airframe(&af).expect("shipped gains");
    let acl = shipped.closed_loop(&af);
    let rho = spectral_radius(&acl);
    assert!(rho < design.r_p, "shipped closed loop has spectral radius {rho} ≥ r_p = {}", design.r_p);
    let hinf = hinf_norm(&acl, &af.bd, &af.c);
    assert!(hinf <= design.gamma.unwrap(), "shipped H∞ {hinf} above γ");
    // The exact H2 of the shipped K stays below the LMI's guaranteed cost (re-solved
    // here), up to the cost's own accuracy: the gap tolerance, relative.
    let res = synthesize(&af, &design).expect("the default design is feasible");
    let mut cz = DMatrix::zeros(6, 5);
    cz.rows_mut(0, 3).copy_from(&(&af.c * design.w_y));
    cz.rows_mut(3, 3).copy_from(&(&shipped.k * design.w_u));
    let h2 = h2_norm(&acl, &af.bd, &cz);
    assert!(h2 <= res.h2_bound * (1.0 + SDP_GAP_TOL.sqrt()), "shipped H2 {h2} above the bound {}", res.h2_bound);
}

#[test]
fn synthesize_reproduces_the_shipped_gains() {
    let af = Airframe::admire();
    let design = Design::default();
    let res = synthesize(&af, &design).expect("the default design is feasible");
    for &(re, im) in &res.poles {
        assert!((re * re + im * im).sqrt() < design.r_p, "pole {re}+{im}i outside r_p");
    }
    // Closed-loop eigenvalues recomputed from K itself.
    let ctrl = VirtualController::with_feedforward(&af, res.k.clone()).unwrap();
    assert!(spectral_radius(&ctrl.closed_loop(&af)) < design.r_p);
    assert!(res.hinf <= design.gamma.unwrap() + 1e-9, "H∞ {} above γ", res.hinf);
    assert!(res.h2 <= res.h2_bound * (1.0 + 1e-6), "H2 {} above its bound {}", res.h2, res.h2_bound);
    let shipped = VirtualController::from_airframe(&af).expect("shipped gains");
    let rel = (&shipped.k - &res.k).amax() / res.k.amax();
    eprintln!("shipped K vs `rftca synthesize`: relative difference {rel:e}");
    assert!(rel < K_REPRODUCTION_TOL, "shipped K differs from `rftca synthesize` by {rel:e}");
}

#[test]
fn h2_norm_matches_the_impulse_response_energy() {
    let af = Airframe::admire();
    let ctrl = VirtualController::from_airframe(&af).unwrap();
    let acl = ctrl.closed_loop(&af);
    let d = Design::default();
    let mut cz = DMatrix::zeros(6, 5);
    cz.rows_mut(0, 3).copy_from(&(&af.c * d.w_y));
    cz.rows_mut(3, 3).copy_from(&(&ctrl.k * d.w_u));
    // Σ_k ‖Cz A^k Bd‖²: the impulse-response definition of the H2 norm.
    let mut x = af.bd.clone();
    let mut energy = 0.0;
    for _ in 0..20_000 {
        energy += (&cz * &x).norm_squared();
        x = &acl * x;
    }
    let h2 = h2_norm(&acl, &af.bd, &cz);
    assert!((energy.sqrt() - h2).abs() < 1e-9 * h2, "impulse {} vs Lyapunov {h2}", energy.sqrt());
}

#[test]
fn hinf_norm_is_the_peak_gain_on_the_unit_circle() {
    // A first-order system has the closed form ‖c/(z − a)‖∞ = |c| / (1 − |a|) at z = sign(a).
    for a in [0.5, -0.8, 0.95] {
        let h = hinf_norm(
            &DMatrix::from_element(1, 1, a),
            &DMatrix::from_element(1, 1, 1.0),
            &DMatrix::from_element(1, 1, 2.0),
        );
        let exact = 2.0 / (1.0 - f64::abs(a));
        assert!((h - exact).abs() < 1e-6 * exact, "a = {a}: {h} vs {exact}");
    }
}

#[test]
fn noise_free_step_references_are_tracked_exactly() {
    let af = Airframe::admire();
    let ctrl = VirtualController::from_airframe(&af).unwrap();
    for r in [[2.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, 3.0], [4.0, -1.0, 2.0]] {
        let r = DVector::from_row_slice(&r);
        let mut x = DVector::zeros(5);
        for _ in 0..3000 {
            let d = ctrl.d_des(&x, &r);
            x = &af.a * &x + &af.bv * d;
        }
        let err = (&af.c * &x - &r).amax();
        assert!(err < 1e-6, "steady-state error {err:e} for r = {r}");
    }
}

#[test]
fn infeasible_or_invalid_designs_are_refused() {
    let af = Airframe::admire();
    for bad in [
        Design { r_p: 1.5, ..Design::default() },
        Design { r_p: 0.0, ..Design::default() },
        Design { w_u: f64::NAN, ..Design::default() },
        Design { gamma: Some(-1.0), ..Design::default() },
    ] {
        assert!(synthesize(&af, &bad).is_err(), "{bad:?} accepted");
    }
    // A disk far too small for the surfaces' authority and an impossible H∞ bound.
    let tight = Design { gamma: Some(1e-6), ..Design::default() };
    assert!(synthesize(&af, &tight).is_err(), "γ = 1e-6 cannot hold: the open-loop disturbance gain is far larger");
}

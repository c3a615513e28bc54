//! `rftca synthesize` default design (issue 2): poles inside the disk, exact
//! steady-state tracking, the H2/H∞ figures checked by second methods, and the
//! shipped gains reproduced by the command.

use nalgebra::{DMatrix, DVector};
use rftca::airframe::Airframe;
use rftca::controller::{VirtualController, spectral_radius};
use rftca::synthesis::{Design, h2_norm, hinf_norm, synthesize};

/// Clarabel's default gap tolerance on the synthesis SDP.
const SDP_GAP_TOL: f64 = 1e-8;

/// How far two solves of the same LMIs may put K apart. With the design noise
/// w_n > 0 the optimum is unique (with Bd alone K was free along four directions of
/// X and moved by 1e-3 between BLAS kernels), and an interior-point method stopped
/// at a relative gap ε is then within O(κ ε) of it, κ the conditioning of the
/// optimality conditions. ε = 1e-8; across four OpenBLAS kernels (Sandybridge,
/// Haswell, SkylakeX, Nehalem) K agreed to 2e-8, so κ ε ≲ 1e-7: 1e-6 leaves a factor
/// 10 and still fails a K off by 1e-4 (see the last test).
const K_REPRODUCTION_TOL: f64 = 1e-6;

#[test]
fn shipped_gains_meet_the_design() {
    // What matters about the shipped K, checked on K itself with second methods:
    // the poles in the design disk, the exact H2 figure against the design's
    // guaranteed cost (re-solved here), the H∞ figure against the bound if one is imposed.
    let af = Airframe::admire();
    let design = Design::default();
    assert_eq!(af.design, design.describe(), "the shipped gains name the default design");
    let shipped = VirtualController::from_airframe(&af).expect("shipped gains");
    let acl = shipped.closed_loop(&af);
    for z in acl.complex_eigenvalues().iter() {
        let dist = (z - nalgebra::Complex::new(design.center, 0.0)).norm();
        assert!(dist < design.r_p, "shipped pole {z} outside |z − {}| < {}", design.center, design.r_p);
    }
    assert!(spectral_radius(&acl) < 1.0);
    let hinf = hinf_norm(&acl, &af.bd, &af.c);
    if let Some(g) = design.gamma {
        assert!(hinf <= g, "shipped H∞ {hinf} above γ");
    }
    let res = synthesize(&af, &design).expect("the default design is feasible");
    let h2 = h2_norm(&acl, &design.h2_input(&af), &effort_output(&af, &design, &shipped.k));
    // The exact H2 of any K the LMIs admit is below their cost; the re-solved cost is
    // accurate to its gap tolerance, relative.
    assert!(h2 <= res.h2_bound * (1.0 + SDP_GAP_TOL), "shipped H2 {h2} above the bound {}", res.h2_bound);
}

/// z = [W_y C x; w_u K x]: the H2 design's output.
fn effort_output(af: &Airframe, design: &Design, k: &DMatrix<f64>) -> DMatrix<f64> {
    let mut cz = DMatrix::zeros(6, 5);
    cz.rows_mut(0, 3).copy_from(&(&af.c * design.w_y));
    cz.rows_mut(3, 3).copy_from(&(k * design.w_u));
    cz
}

/// The first thing wrong with `k` as a reproduction of the design `res`, if any.
fn reproduction_error(res: &rftca::synthesis::SynthesisResult, k: &DMatrix<f64>) -> Option<String> {
    let rel = (k - &res.k).amax() / res.k.amax();
    (rel >= K_REPRODUCTION_TOL).then(|| format!("K differs from `rftca synthesize` by {rel:e}"))
}

#[test]
fn synthesize_reproduces_the_shipped_gains() {
    let af = Airframe::admire();
    let design = Design::default();
    let res = synthesize(&af, &design).expect("the default design is feasible");
    for &(re, im) in &res.poles {
        let dist = ((re - design.center).powi(2) + im * im).sqrt();
        assert!(dist < design.r_p, "pole {re}+{im}i outside the disk");
    }
    // Closed-loop eigenvalues recomputed from K itself.
    let ctrl = VirtualController::with_feedforward(&af, res.k.clone()).unwrap();
    assert!(spectral_radius(&ctrl.closed_loop(&af)) < design.center + design.r_p);
    assert!(res.h2 <= res.h2_bound * (1.0 + 1e-6), "H2 {} above its bound {}", res.h2, res.h2_bound);
    let shipped = VirtualController::from_airframe(&af).expect("shipped gains");
    let rel = (&shipped.k - &res.k).amax() / res.k.amax();
    eprintln!("shipped K vs `rftca synthesize`: relative difference {rel:e}");
    if let Some(e) = reproduction_error(&res, &shipped.k) {
        panic!("shipped {e}");
    }
    // The check has teeth: K off by 1e-4 relative is refused.
    assert!(reproduction_error(&res, &(&shipped.k * (1.0 + 1e-4))).is_some());
}

#[test]
fn shipped_poles_stay_inside_the_servo_bandwidth() {
    // The design disk keeps every closed-loop mode slower than half ADMIRE's 20 rad/s
    // servo (SPEC §1): decay rate −ln|z|/Ts ≤ 10 rad/s. And with the servo in the
    // loop (moment m⁺ = a m + (1 − a) K x, a = e^{−20 Ts}, exact for unsaturated
    // surfaces since all servos are alike) the linear loop stays stable.
    let af = Airframe::admire();
    let ctrl = VirtualController::from_airframe(&af).unwrap();
    let acl = ctrl.closed_loop(&af);
    for z in acl.complex_eigenvalues().iter() {
        let decay = -z.norm().ln() / af.ts;
        assert!(decay <= 10.0, "mode {z} decays at {decay} rad/s, faster than the servo can follow");
    }
    let a = (-20.0 * af.ts).exp();
    let mut aug = DMatrix::zeros(8, 8);
    aug.view_mut((0, 0), (5, 5)).copy_from(&(&af.a + &af.bv * &ctrl.k * (1.0 - a)));
    aug.view_mut((0, 5), (5, 3)).copy_from(&(&af.bv * a));
    aug.view_mut((5, 0), (3, 5)).copy_from(&(&ctrl.k * (1.0 - a)));
    aug.view_mut((5, 5), (3, 3)).fill_diagonal(a);
    let rho = spectral_radius(&aug);
    assert!(rho < 0.99, "with the servo the loop's spectral radius is {rho}");
}

#[test]
fn h2_norm_matches_the_impulse_response_energy() {
    let af = Airframe::admire();
    let ctrl = VirtualController::from_airframe(&af).unwrap();
    let acl = ctrl.closed_loop(&af);
    let cz = effort_output(&af, &Design::default(), &ctrl.k);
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
        Design { center: 0.96, r_p: 0.05, ..Design::default() },
        Design { w_n: -1.0, ..Design::default() },
    ] {
        assert!(synthesize(&af, &bad).is_err(), "{bad:?} accepted");
    }
    // A disk far too small for the surfaces' authority and an impossible H∞ bound.
    let tight = Design { gamma: Some(1e-6), r_p: 0.98, center: 0.0, ..Design::default() };
    assert!(synthesize(&af, &tight).is_err(), "γ = 1e-6 cannot hold: the open-loop disturbance gain is far larger");
}

#[test]
fn prefilter_is_the_first_order_lag_of_its_closed_form() {
    // τ ṙ_f = r − r_f from r_f = 0 under a held step r: r_f(t) = r (1 − e^{−t/τ}), sampled
    // after each update at t = (k + 1) Ts.
    let af = Airframe::admire();
    let ctrl = VirtualController::from_airframe(&af).unwrap();
    assert_eq!(ctrl.prefilter_tau.len(), 3, "the shipped controller has a prefilter per output");
    let mut pf = ctrl.prefilter(af.ts);
    let r = DVector::from_row_slice(&[4.0, -1.5, 20.0]);
    for k in 0..200 {
        let rf = pf.update(&r).clone();
        for i in 0..3 {
            let exact = r[i] * (1.0 - (-((k + 1) as f64) * af.ts / ctrl.prefilter_tau[i]).exp());
            assert!((rf[i] - exact).abs() <= 1e-12 * r[i].abs(), "k = {k}, output {i}: {} vs {exact}", rf[i]);
        }
    }
    pf.reset();
    assert_eq!(pf.update(&DVector::zeros(3)).amax(), 0.0);
}

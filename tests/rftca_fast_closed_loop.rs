//! The fault-case closed loops (SPEC §4 `rftca simulate`, cases 1 and 2, native
//! loop of `simulation::closed_loop`) give the same state trajectories with the
//! fast RFTCA solver and with the clarabel SDP reference (issue 5), within a
//! tolerance derived from what the two solvers guarantee (issue 8):
//!
//! - each solver stops within its gap tolerance of the optimal λ, so their nominal
//!   moments differ by at most δ = [`common::solver_moment_error`] at every sample;
//! - the closed loop carries a moment error δ into state i by at most gᵢ δ,
//!   gᵢ = [`common::moment_error_gain`] of A + Bv K;
//! - the allocation's moment gain is within 1 ± ρ of identity (ρ = 0.1), which
//!   changes gᵢ by far less than the factor 2 allowed for it.
//!
//! So |x_fast,i − x_sdp,i| ≤ 2 gᵢ δ. The last test shows that the check has teeth:
//! a u off by 1e-4 relative (a solver error well above either tolerance) fails it.
//! The runs are in the paper's mode (ideal actuators, `SimConfig::paper_ideal`).

mod common;

use nalgebra::DVector;
use rftca::airframe::Airframe;
use rftca::allocation::Method;
use rftca::controller::VirtualController;
use rftca::flight_control::FlightControl;
use rftca::simulation::actuators::ActuatorModel;
use rftca::simulation::closed_loop::{SimConfig, Trajectory, run};
use rftca::simulation::faults::FaultCase;
use rftca::simulation::plant::Plant;
use rftca::simulation::scenario::paper_reference;

/// Per-state tolerance 2 gᵢ δ for trajectories whose largest λ is `lambda_max`.
fn tolerance(af: &Airframe, ctrl: &VirtualController, lambda_max: f64) -> Vec<f64> {
    let delta = common::solver_moment_error(lambda_max, af.rho);
    common::moment_error_gain(af, &ctrl.k).iter().map(|g| 2.0 * g * delta).collect()
}

/// The first violation of the tolerance, if any, and the largest difference per state.
fn compare(af: &Airframe, ctrl: &VirtualController, a: &Trajectory, b: &Trajectory) -> (Option<String>, Vec<f64>) {
    assert_eq!(a.samples.len(), b.samples.len());
    let lambda_max = a.samples.iter().chain(&b.samples).map(|s| s.lambda).fold(0.0, f64::max);
    let tol = tolerance(af, ctrl, lambda_max);
    eprintln!("tolerance per state (λ_max = {lambda_max:.3}) = {}", sci(&tol));
    let mut worst = vec![0.0f64; af.n_states()];
    let mut first = None;
    for (sa, sb) in a.samples.iter().zip(&b.samples) {
        for (i, (xa, xb)) in sa.x.iter().zip(&sb.x).enumerate() {
            let err = (xa - xb).abs();
            worst[i] = worst[i].max(err);
            if err > tol[i] && first.is_none() {
                first = Some(format!("t = {:.2} s: state {i} differs by {err:e} > {:e}", sa.t, tol[i]));
            }
        }
    }
    (first, worst)
}

fn sci(v: &[f64]) -> String {
    v.iter().map(|x| format!("{x:.2e}")).collect::<Vec<_>>().join(", ")
}

fn trajectories(case: FaultCase) {
    let af = Airframe::admire();
    let ctrl = VirtualController::from_airframe(&af).unwrap();
    let [fast, sdp] = [Method::Rftca, Method::RftcaSdp].map(|m| {
        let (af, ctrl) = (af.clone(), ctrl.clone());
        std::thread::spawn(move || run(&af, &ctrl, &SimConfig::paper_ideal(&af, case, m)).unwrap())
    });
    let (fast, sdp) = (fast.join().unwrap(), sdp.join().unwrap());
    let (violation, worst) = compare(&af, &ctrl, &fast, &sdp);
    eprintln!("{case:?}: max |x_fast − x_sdp| per state = {}", sci(&worst));
    if let Some(v) = violation {
        panic!("{case:?}, {v}");
    }
}

#[test]
fn case_1_fast_and_sdp_trajectories_coincide() {
    trajectories(FaultCase::Case1);
}

#[test]
fn case_2_fast_and_sdp_trajectories_coincide() {
    trajectories(FaultCase::Case2);
}

/// The same loop as `closed_loop::run`, with every command scaled by 1 + `rel`.
fn perturbed_run(af: &Airframe, ctrl: &VirtualController, case: FaultCase, rel: f64) -> Trajectory {
    let cfg = SimConfig::paper_ideal(af, case, Method::Rftca);
    let mut reference = run(af, ctrl, &cfg).unwrap();
    let mut plant = Plant::with_actuators(af, &cfg.theta, cfg.w_variance, cfg.seed, ActuatorModel::IDEAL).unwrap();
    let mut fc = FlightControl::new(af, ctrl.clone(), Method::Rftca);
    fc.rate_limits = false;
    for (k, s) in reference.samples.iter_mut().enumerate() {
        s.x = plant.x.iter().copied().collect();
        let eff = DVector::from_vec(case.effectiveness(k as u64, af.ts, af.n_surfaces()));
        let r = DVector::from_row_slice(&paper_reference(s.t));
        let out = fc.step(&plant.x, &r, &eff).unwrap();
        plant.step(&(&out.allocation.u * (1.0 + rel)), &eff);
    }
    reference
}

#[test]
fn a_solver_error_of_1e_4_relative_fails_the_check() {
    let af = Airframe::admire();
    let ctrl = VirtualController::from_airframe(&af).unwrap();
    let fast = run(&af, &ctrl, &SimConfig::paper_ideal(&af, FaultCase::Case1, Method::Rftca)).unwrap();
    // The harness itself reproduces the loop exactly when nothing is perturbed …
    let same = perturbed_run(&af, &ctrl, FaultCase::Case1, 0.0);
    assert!(compare(&af, &ctrl, &fast, &same).1.iter().all(|&e| e == 0.0));
    // … and a u off by 1e-4 relative is caught.
    let off = perturbed_run(&af, &ctrl, FaultCase::Case1, 1e-4);
    let (violation, worst) = compare(&af, &ctrl, &fast, &off);
    eprintln!("u off by 1e-4: max |Δx| per state = {}", sci(&worst));
    assert!(violation.is_some(), "u off by 1e-4 went unnoticed: max |Δx| = {}", sci(&worst));
}

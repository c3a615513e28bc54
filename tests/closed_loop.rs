//! `rftca simulate` acceptance (issue 2): the plant equation, the tracking of
//! RFTCA with reconfiguration in both fault cases against the fault-free run,
//! the pseudo-inverse without reconfiguration measurably worse, and the
//! fault-free paper scenario inside the surface limits. All in the paper's
//! reproduction mode (ideal actuators, no rate window: `SimConfig::paper_ideal`);
//! the physical actuators are tested in tests/actuators.rs.

use nalgebra::{DMatrix, DVector};
use rftca::airframe::Airframe;
use rftca::allocation::Method;
use rftca::controller::VirtualController;
use rftca::simulation::closed_loop::{SimConfig, Trajectory, run};
use rftca::simulation::faults::FaultCase;
use std::sync::OnceLock;

fn setup() -> (Airframe, VirtualController) {
    let af = Airframe::admire();
    let ctrl = VirtualController::from_airframe(&af).unwrap();
    (af, ctrl)
}

fn sim(case: FaultCase, method: Method, reconfigure: bool) -> Trajectory {
    let (af, ctrl) = setup();
    let mut cfg = SimConfig::paper_ideal(&af, case, method);
    cfg.reconfigure = reconfigure;
    run(&af, &ctrl, &cfg).unwrap()
}

fn rftca_runs() -> &'static [Trajectory; 3] {
    static RUNS: OnceLock<[Trajectory; 3]> = OnceLock::new();
    RUNS.get_or_init(|| {
        let h = [FaultCase::None, FaultCase::Case1, FaultCase::Case2]
            .map(|c| std::thread::spawn(move || sim(c, Method::Rftca, true)));
        h.map(|t| t.join().unwrap())
    })
}

#[test]
fn plant_follows_its_difference_equation() {
    let (af, ctrl) = setup();
    let mut cfg = SimConfig::paper_ideal(&af, FaultCase::Case1, Method::Wls);
    cfg.w_variance = 0.0;
    cfg.theta = vec![0.05, -0.03, 0.0, 0.02, 0.0, 0.0, 0.04];
    cfg.duration = 10.0;
    let tr = run(&af, &ctrl, &cfg).unwrap();
    // B(Θ) rebuilt column by column from the per-surface definition Bᵢ = B ξᵢ ξᵢᵀ.
    let bt = DMatrix::from_fn(3, 7, |i, j| af.b[(i, j)] * (1.0 + cfg.theta[j]));
    for w in tr.samples.windows(2) {
        let x = DVector::from_row_slice(&w[0].x);
        let u = DVector::from_row_slice(&w[0].u);
        let eff = DVector::from_row_slice(&w[0].eff);
        let next = &af.a * x + &af.bv * (&bt * eff.component_mul(&u));
        let err = (next - DVector::from_row_slice(&w[1].x)).amax();
        assert!(err < 1e-12, "t = {}: x(k+1) off by {err:e}", w[0].t);
    }
    // The fault switches after 6.5 s exactly.
    let at = |t: f64| tr.samples.iter().find(|s| (s.t - t).abs() < 1e-9).unwrap();
    assert_eq!(at(6.5).eff[3], 1.0);
    assert_eq!(at(6.51).eff[3], 0.0);
    assert_eq!(at(6.51).eff[6], 0.8);
}

#[test]
fn rftca_with_reconfiguration_tracks_as_well_as_fault_free() {
    let (af, _) = setup();
    let runs = rftca_runs();
    let free = runs[0].summary(&af, "fault free");
    for tr in &runs[1..] {
        let s = tr.summary(&af, "faulty");
        for j in 0..3 {
            let ratio = s.rms[j] / free.rms[j];
            assert!(ratio <= 1.25, "{:?}: RMS ratio of output {j} is {ratio}", tr.config.case);
        }
        assert_eq!(s.fallbacks, 0);
    }
}

#[test]
fn pinv_without_reconfiguration_is_measurably_worse() {
    // "Measurably": the worst-axis RMS ratio of the pseudo-inverse that is not told
    // about the fault exceeds RFTCA's by more than 0.1, thirty times the spread of
    // these ratios over disturbance seeds (±0.003 over seeds 1–4).
    let (af, _) = setup();
    let worst_ratio = |method, reconfig| {
        let free = sim(FaultCase::None, method, reconfig).summary(&af, "");
        [FaultCase::Case1, FaultCase::Case2].map(|case| {
            let s = sim(case, method, reconfig).summary(&af, "");
            (0..3).map(|j| s.rms[j] / free.rms[j]).fold(0.0, f64::max)
        })
    };
    let pinv = worst_ratio(Method::Pinv, false);
    let rftca = worst_ratio(Method::Rftca, true);
    for (k, (p, r)) in pinv.iter().zip(&rftca).enumerate() {
        assert!(p > &(r + 0.1), "case {}: pinv without reconfiguration {p}× vs RFTCA {r}×", k + 1);
    }
}

#[test]
fn fault_free_paper_scenario_needs_no_saturation() {
    let (af, _) = setup();
    let tr = &rftca_runs()[0];
    let pinv = af.b.clone().pseudo_inverse(1e-12).unwrap();
    for s in &tr.samples {
        // The unconstrained minimum-norm allocation of d_des is inside the limits...
        let u = &pinv * DVector::from_row_slice(&s.d_des);
        // ...and so is RFTCA's answer, with a margin.
        for (i, surf) in af.surfaces.iter().enumerate() {
            assert!(u[i] > surf.min && u[i] < surf.max, "t = {}: B⁺d_des[{i}] = {}", s.t, u[i]);
            assert!(s.u[i] > surf.min + 1.0 && s.u[i] < surf.max - 1.0, "t = {}: u[{i}] = {}", s.t, s.u[i]);
        }
    }
}

#[test]
fn uncertain_effectiveness_keeps_the_tracking_and_the_smaller_worst_case() {
    // True θ of norm ρ: every surface 3.8 % less effective than the model says.
    let (af, ctrl) = setup();
    let theta = vec![-af.rho / 7f64.sqrt(); 7];
    let run_with = |case, method| {
        let mut cfg = SimConfig::paper_ideal(&af, case, method);
        cfg.theta = theta.clone();
        run(&af, &ctrl, &cfg).unwrap().summary(&af, "")
    };
    let free = run_with(FaultCase::None, Method::Rftca);
    let faulty = run_with(FaultCase::Case1, Method::Rftca);
    for j in 0..3 {
        assert!(faulty.rms[j] / free.rms[j] <= 1.25, "output {j}: ratio {}", faulty.rms[j] / free.rms[j]);
    }
    // The certified worst case along the run is smaller than the pseudo-inverse's
    // (whose λ is computed independently by the trust-region route).
    let pinv = run_with(FaultCase::Case1, Method::Pinv);
    assert!(faulty.worst_lambda < 0.5 * pinv.worst_lambda, "{} vs {}", faulty.worst_lambda, pinv.worst_lambda);
}

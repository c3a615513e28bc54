//! Physical actuators (issue 9): in the native closed loop, at every sample, the
//! command moves at most rate·Ts (the allocator's rate window, u(−1) = neutral)
//! and the plant's surfaces follow ADMIRE's servo with rate and position limits,
//! recomputed here from the numbers of SPEC §1 (not from the airframe code).
//! The ideal mode gives δ(k+1) = u(k) and today's plant equation exactly.
//!
//! The runs are short (the shipped gains are tuned for ideal actuators): they
//! check the bounds, not the tracking.

use nalgebra::{DMatrix, DVector};
use rftca::airframe::Airframe;
use rftca::allocation::Method;
use rftca::controller::VirtualController;
use rftca::simulation::actuators::ActuatorModel;
use rftca::simulation::closed_loop::{SimConfig, Trajectory, run};
use rftca::simulation::faults::FaultCase;
use rftca::simulation::scenario::Scenario;

/// SPEC §1: rate·Ts (deg per 0.01 s sample), limits, servo pole a = exp(−20·0.01).
const STEP: [f64; 7] = [0.5, 0.5, 1.5, 1.5, 1.5, 1.5, 1.0];
const MIN: [f64; 7] = [-55.0, -55.0, -30.0, -30.0, -30.0, -30.0, -30.0];
const MAX: [f64; 7] = [25.0, 25.0, 30.0, 30.0, 30.0, 30.0, 30.0];

fn servo_pole() -> f64 {
    (-20.0f64 * 0.01).exp()
}

fn sim(case: FaultCase, method: Method, duration: f64, actuators: ActuatorModel, w_variance: f64) -> Trajectory {
    let af = Airframe::admire();
    let ctrl = VirtualController::from_airframe(&af).unwrap();
    let mut cfg = SimConfig::paper_with(&af, case, method, actuators);
    cfg.duration = duration;
    cfg.w_variance = w_variance;
    // Raw steps (α +4 deg at 1 s): the demand the rate window has to hold back.
    cfg.scenario = Scenario::Steps;
    run(&af, &ctrl, &cfg).unwrap()
}

/// Every sample: |u(k) − u(k−1)| ≤ rate·Ts + 1e-9, u(−1) = 0 (neutral); δ(k)
/// equals the servo recomputed from SPEC §1 and moves at most rate·Ts. Returns
/// the largest |Δu| / (rate·Ts) over the run.
fn check_rates(tr: &Trajectory, label: &str) -> f64 {
    let a = servo_pole();
    let mut u_prev = [0.0; 7];
    let mut delta = [0.0; 7];
    let mut worst = 0.0f64;
    for s in &tr.samples {
        for i in 0..7 {
            let du = (s.u[i] - u_prev[i]).abs();
            assert!(du <= STEP[i] + 1e-9, "{label}, t = {:.2}: u[{}] moved {du} > {}", s.t, i + 1, STEP[i]);
            worst = worst.max(du / STEP[i]);
            assert!(s.u[i] >= MIN[i] && s.u[i] <= MAX[i], "{label}, t = {:.2}: u[{}] = {}", s.t, i + 1, s.u[i]);
            // The plant's surface: the one recomputed here, within its rate.
            let err = (s.delta[i] - delta[i]).abs();
            assert!(err <= 1e-9, "{label}, t = {:.2}: δ[{}] = {} vs {} recomputed", s.t, i + 1, s.delta[i], delta[i]);
        }
        for i in 0..7 {
            let lagged = a * delta[i] + (1.0 - a) * s.u[i];
            let next = lagged.clamp(delta[i] - STEP[i], delta[i] + STEP[i]).clamp(MIN[i], MAX[i]);
            assert!((next - delta[i]).abs() <= STEP[i] + 1e-12);
            delta[i] = next;
        }
        u_prev.copy_from_slice(&s.u);
    }
    worst
}

#[test]
fn physical_by_default() {
    let af = Airframe::admire();
    let cfg = SimConfig::paper(&af, FaultCase::None, Method::Rftca);
    assert_eq!(cfg.actuators, ActuatorModel { lag: true, rate_limits: true });
    assert_eq!(ActuatorModel::default(), ActuatorModel::PHYSICAL);
    assert!(SimConfig::paper_ideal(&af, FaultCase::None, Method::Rftca).actuators.is_ideal());
    assert!(af.surfaces.iter().all(|s| s.bandwidth == 20.0));
}

#[test]
fn every_method_commands_within_the_rates_at_every_sample() {
    let handles: Vec<_> = [Method::Rftca, Method::RftcaSdp, Method::Pinv, Method::Cgi, Method::Wls, Method::Rlsca]
        .into_iter()
        .map(|m| std::thread::spawn(move || (m, sim(FaultCase::None, m, 3.0, ActuatorModel::PHYSICAL, 0.3))))
        .collect();
    for h in handles {
        let (m, tr) = h.join().unwrap();
        let worst = check_rates(&tr, &format!("{m}"));
        eprintln!("{m}: largest |Δu| = {worst:.3} rate·Ts");
        // The window does bind: the α step asks for more than rate·Ts.
        // (1e-6: the SOCP and SDP routes stop at a bound to their solver tolerance.)
        assert!(worst > 1.0 - 1e-6, "{m}: the rate window never bound ({worst})");
    }
}

#[test]
fn fault_cases_command_within_the_rates_at_every_sample() {
    // Through the fault switch (6.5 s, 8.5 s) and a little beyond.
    let handles: Vec<_> = [(FaultCase::Case1, 7.5), (FaultCase::Case2, 9.5)]
        .into_iter()
        .map(|(c, d)| std::thread::spawn(move || (c, sim(c, Method::Rftca, d, ActuatorModel::PHYSICAL, 0.3))))
        .collect();
    for h in handles {
        let (c, tr) = h.join().unwrap();
        check_rates(&tr, &format!("{c:?}"));
    }
}

#[test]
fn only_the_lag_or_only_the_rates() {
    // The plant's model with one part off, recomputed the same way: lag without
    // rate limits must still keep δ within the limits; rate limits without lag
    // make δ(k+1) = u(k) when the allocator's window already holds u.
    let lag_only = sim(FaultCase::None, Method::Rftca, 2.0, ActuatorModel { lag: true, rate_limits: false }, 0.3);
    let a = servo_pole();
    let mut delta = [0.0; 7];
    for s in &lag_only.samples {
        for i in 0..7 {
            assert!((s.delta[i] - delta[i]).abs() <= 1e-9, "t = {:.2}", s.t);
            delta[i] = (a * delta[i] + (1.0 - a) * s.u[i]).clamp(MIN[i], MAX[i]);
        }
    }
    let rates_only = sim(FaultCase::None, Method::Rftca, 2.0, ActuatorModel { lag: false, rate_limits: true }, 0.3);
    for w in rates_only.samples.windows(2) {
        for i in 0..7 {
            assert_eq!(w[1].delta[i], w[0].u[i], "t = {:.2}", w[0].t);
        }
    }
    check_rates_without_lag(&rates_only);
}

fn check_rates_without_lag(tr: &Trajectory) {
    let mut prev = [0.0; 7];
    for s in &tr.samples {
        for i in 0..7 {
            assert!((s.u[i] - prev[i]).abs() <= STEP[i] + 1e-9, "t = {:.2}", s.t);
        }
        prev.copy_from_slice(&s.u);
    }
}

#[test]
fn ideal_mode_is_the_papers_plant() {
    // δ(k+1) = u(k), and x(k+1) = A x + Bv B W u(k) to the last bit (w = 0, θ = 0),
    // with A, Bv, B typed in from SPEC §1.
    let tr = sim(FaultCase::Case1, Method::Wls, 8.0, ActuatorModel::IDEAL, 0.0);
    let a = DMatrix::from_row_slice(
        5,
        5,
        &[
            0.9947, 1.364e-4, 1.51e-7, 0.009727, -6.591e-7, 0.0, 0.9987, 2.207e-3, 0.0, -9.638e-3, 0.0, -0.1045, 0.99,
            0.0, 0.006644, 0.02609, -2.812e-5, -3.177e-8, 0.9951, 1.387e-7, 0.0, 7.112e-3, -9.255e-4, 0.0, 0.9978,
        ],
    );
    let bv = DMatrix::from_row_slice(
        5,
        3,
        &[
            5.039e-10, 4.872e-5, -2.199e-9, 1.105e-5, 0.0, -4.823e-5, 9.95e-3, 0.0, 3.244e-5, -1.071e-10, 9.975e-3,
            4.675e-10, -4.65e-6, 0.0, 9.989e-3,
        ],
    );
    let b = DMatrix::from_row_slice(
        3,
        7,
        &[
            0.6031, -0.6031, -2.2849, -1.9574, 1.9574, 2.2849, 1.4871, 0.8266, 0.8266, -0.4628, -0.8107, -0.8107,
            -0.4628, 0.0024, -0.2615, 0.2615, -0.0944, -0.1861, 0.1861, 0.0944, -0.8823,
        ],
    );
    assert!(tr.samples[0].delta.iter().all(|&d| d == 0.0));
    for w in tr.samples.windows(2) {
        assert_eq!(w[1].delta, w[0].u, "t = {:.2}", w[0].t);
        let x = DVector::from_row_slice(&w[0].x);
        let u = DVector::from_row_slice(&w[0].u);
        let eff = DVector::from_row_slice(&w[0].eff);
        let next = &a * x + &bv * (&b * eff.component_mul(&u));
        assert_eq!(next.as_slice(), w[1].x.as_slice(), "t = {:.2}", w[0].t);
    }
    // The ideal command jumps by more than rate·Ts somewhere: the bound above is not trivial.
    let jumps = tr.samples.windows(2).any(|w| (0..7).any(|i| (w[1].u[i] - w[0].u[i]).abs() > STEP[i]));
    let first = (0..7).any(|i| tr.samples[0].u[i].abs() > STEP[i]);
    assert!(jumps || first, "the ideal run never moves faster than the rate limits");
}

#[test]
fn airframe_bandwidth_defaults_and_is_checked() {
    let text = rftca::airframe::ADMIRE_JSON.replace(",\"bandwidth\":20.0", "");
    assert!(!text.contains("bandwidth"));
    let af = Airframe::from_json(&text, "old.json").unwrap();
    assert!(af.surfaces.iter().all(|s| s.bandwidth == 20.0));
    for bad in ["0.0", "-3.0", "1e999"] {
        let text = rftca::airframe::ADMIRE_JSON.replacen("\"bandwidth\":20.0", &format!("\"bandwidth\":{bad}"), 1);
        let err = Airframe::from_json(&text, "bad.json").map(|_| ()).unwrap_err().to_string();
        assert!(err.contains("bandwidth") || err.contains("not a valid"), "{bad}: {err}");
    }
}

//! Issue 9, acceptance: the shipped controller and RFTCA fly the physical
//! actuators (20 rad/s servo, rate and position limits; SPEC §1) with the true
//! effectiveness uncertain anywhere on ‖θ‖ = ρ:
//!
//! - the paper's fault cases: faulty / fault-free RMS ratio ≤ 1.1 on α, β, p;
//! - the step scenario: stable, every surface out of rate saturation within 2 s of
//!   each step and of the fault onset, ratio ≤ 1.25, and the pseudo-inverse that is
//!   not told about the fault measurably worse.
//!
//! The fault-free run of each comparison has the same θ, seed and allocator.

mod common;

use rand::RngExt;
use rftca::airframe::Airframe;
use rftca::allocation::Method;
use rftca::controller::VirtualController;
use rftca::simulation::closed_loop::{SimConfig, Trajectory, run};
use rftca::simulation::faults::FaultCase;
use rftca::simulation::scenario::Scenario;

/// θ on the sphere ‖θ‖ = ρ: every surface weaker alike, and seeded random directions.
fn thetas(af: &Airframe) -> Vec<Vec<f64>> {
    let q = af.b_unc.len();
    let mut out = vec![vec![-af.rho / (q as f64).sqrt(); q]];
    let mut rng = common::rng(9);
    for _ in 0..3 {
        let v: Vec<f64> = (0..q).map(|_| rng.random_range(-1.0..1.0)).collect();
        let n = v.iter().map(|x| x * x).sum::<f64>().sqrt();
        out.push(v.iter().map(|x| x * af.rho / n).collect());
    }
    out
}

fn sim(scenario: Scenario, case: FaultCase, method: Method, reconfigure: bool, theta: &[f64]) -> Trajectory {
    let af = Airframe::admire();
    let ctrl = VirtualController::from_airframe(&af).unwrap();
    let mut cfg = SimConfig::paper(&af, case, method);
    assert!(!cfg.actuators.is_ideal() && cfg.actuators.lag && cfg.actuators.rate_limits);
    cfg.scenario = scenario;
    cfg.reconfigure = reconfigure;
    cfg.theta = theta.to_vec();
    run(&af, &ctrl, &cfg).unwrap()
}

/// Faulty / fault-free RMS ratio of α, β, p for each case, one θ.
fn ratios(scenario: Scenario, method: Method, reconfigure: bool, theta: &[f64]) -> [[f64; 3]; 2] {
    let af = Airframe::admire();
    let free = sim(scenario, FaultCase::None, method, reconfigure, theta).summary(&af, "");
    [FaultCase::Case1, FaultCase::Case2].map(|case| {
        let s = sim(scenario, case, method, reconfigure, theta).summary(&af, "");
        [0, 1, 2].map(|j| s.rms[j] / free.rms[j])
    })
}

/// Run `f` for every θ on its own thread.
fn for_each_theta<T: Send + 'static>(f: fn(Vec<f64>) -> T) -> Vec<(Vec<f64>, T)> {
    let af = Airframe::admire();
    let handles: Vec<_> = thetas(&af).into_iter().map(|th| std::thread::spawn(move || (th.clone(), f(th)))).collect();
    handles.into_iter().map(|h| h.join().unwrap()).collect()
}

#[test]
fn paper_fault_cases_track_within_ten_percent() {
    for (theta, r) in for_each_theta(|th| ratios(Scenario::Paper, Method::Rftca, true, &th)) {
        eprintln!("θ = {theta:.3?}: ratios {r:.3?}");
        for (c, case) in r.iter().enumerate() {
            for (j, v) in case.iter().enumerate() {
                assert!(*v <= 1.1, "case {}, output {j}, θ = {theta:.3?}: ratio {v}", c + 1);
            }
        }
    }
}

#[test]
fn step_scenario_tracks_within_25_percent_and_pinv_untold_is_worse() {
    let out = for_each_theta(|th| {
        (ratios(Scenario::Steps, Method::Rftca, true, &th), ratios(Scenario::Steps, Method::Pinv, false, &th))
    });
    for (theta, (rftca, pinv)) in out {
        eprintln!("θ = {theta:.3?}: RFTCA {rftca:.3?}, pinv not told {pinv:.3?}");
        for c in 0..2 {
            let worst = |r: &[f64; 3]| r.iter().copied().fold(0.0, f64::max);
            for (j, v) in rftca[c].iter().enumerate() {
                assert!(*v <= 1.25, "case {}, output {j}, θ = {theta:.3?}: ratio {v}", c + 1);
            }
            // "Measurably": by more than 0.02, several times the spread of these
            // ratios over disturbance seeds (about 0.003).
            assert!(
                worst(&pinv[c]) > worst(&rftca[c]) + 0.02,
                "case {}: pinv not told {:.3} vs RFTCA {:.3}",
                c + 1,
                worst(&pinv[c]),
                worst(&rftca[c])
            );
        }
    }
}

#[test]
fn step_scenario_is_stable_and_leaves_rate_saturation_within_two_seconds() {
    let af = Airframe::admire();
    let step = af.rate() * af.ts;
    let out = for_each_theta(|th| {
        [FaultCase::None, FaultCase::Case1, FaultCase::Case2]
            .map(|c| (c, sim(Scenario::Steps, c, Method::Rftca, true, &th)))
    });
    for (theta, runs) in out {
        for (case, tr) in runs {
            let mut events: Vec<f64> = Scenario::Steps.step_times().to_vec();
            events.extend(case.fault().map(|(t, _)| t));
            events.sort_by(f64::total_cmp);
            let saturated = |k: usize| {
                (0..af.n_surfaces())
                    .any(|i| (tr.samples[k].u[i] - tr.samples[k - 1].u[i]).abs() >= step[i] * (1.0 - 1e-6))
            };
            let mut worst: f64 = 0.0;
            for (e, &t0) in events.iter().enumerate() {
                let t1 = events.get(e + 1).copied().unwrap_or(tr.samples.last().unwrap().t);
                let last = (1..tr.samples.len())
                    .filter(|&k| tr.samples[k].t >= t0 && tr.samples[k].t < t1 && saturated(k))
                    .map(|k| tr.samples[k].t - t0)
                    .fold(0.0, f64::max);
                worst = worst.max(last);
                assert!(
                    last <= 2.0,
                    "{case:?}, θ = {theta:.3?}: still rate-saturated {last:.2} s after the event at {t0} s"
                );
            }
            // Stable: the states stay of the size of the references and settle at the end.
            let peak = tr.samples.iter().flat_map(|s| s.x.iter().map(|v| v.abs())).fold(0.0, f64::max);
            let end = tr.samples.last().unwrap().x.iter().map(|v| v.abs()).fold(0.0, f64::max);
            assert!(peak < 40.0 && end < 2.0, "{case:?}, θ = {theta:.3?}: peak |x| {peak}, final |x| {end}");
            eprintln!(
                "{case:?}, θ = {theta:.3?}: rate saturation over ≤ {worst:.2} s after each event, peak |x| {peak:.1}"
            );
        }
    }
}

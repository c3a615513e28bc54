//! Issue 11 acceptance: on-board fault detection with the physical actuators,
//! w ~ N(0, 0.3), true uncertainty θ on ‖θ‖ = ρ, the allocator told nothing.
//! Every check is against the plant's truth (the fault schedule, the surface
//! positions the plant applied) or the RMS computed here from the samples.

mod common;
use common::theta_on_sphere;
use rftca::airframe::Airframe;
use rftca::allocation::Method;
use rftca::controller::VirtualController;
use rftca::fdi::FdiConfig;
use rftca::simulation::closed_loop::{SimConfig, Trajectory, run};
use rftca::simulation::faults::{FaultCase, SurfaceFault};

fn setup() -> (Airframe, VirtualController) {
    let af = Airframe::admire();
    let ctrl = VirtualController::from_airframe(&af).unwrap();
    (af, ctrl)
}

fn rms(tr: &Trajectory, af: &Airframe) -> [f64; 3] {
    let mut acc = [0.0; 3];
    for s in &tr.samples {
        let y = &af.c * nalgebra::DVector::from_row_slice(&s.x);
        for j in 0..3 {
            acc[j] += (y[j] - s.r[j]).powi(2);
        }
    }
    acc.map(|v| (v / tr.samples.len() as f64).sqrt())
}

/// First time (s) at which surface i is flagged.
fn flagged_at(tr: &Trajectory, i: usize) -> Option<f64> {
    tr.samples.iter().find(|s| s.fault_flags & (1 << i) != 0).map(|s| s.t)
}

fn cfg(af: &Airframe, case: FaultCase, seed: u64, theta: Vec<f64>, fdi: bool) -> SimConfig {
    let mut c = SimConfig::paper(af, case, Method::Rftca);
    c.seed = seed;
    c.theta = theta;
    if fdi {
        c.fdi = Some(FdiConfig::for_airframe(af));
    } else {
        c.reconfigure = false;
    }
    c
}

#[test]
fn paper_cases_isolated_within_two_seconds_and_rms_ratio_at_most_1_3() {
    let (af, ctrl) = setup();
    let m = af.n_surfaces();
    for (case, lost) in [(FaultCase::Case1, 3usize), (FaultCase::Case2, 5usize)] {
        let onset = case.fault().unwrap().0;
        for (seed, tseed) in [(1u64, 11u64), (2, 12), (3, 13)] {
            let theta = theta_on_sphere(af.rho, tseed, m);
            let free = run(&af, &ctrl, &cfg(&af, FaultCase::None, seed, theta.clone(), false)).unwrap();
            let faulty = run(&af, &ctrl, &cfg(&af, case, seed, theta.clone(), true)).unwrap();
            let untold = run(&af, &ctrl, &cfg(&af, case, seed, theta.clone(), false)).unwrap();
            let t = flagged_at(&faulty, lost).unwrap_or_else(|| panic!("{case:?} seed {seed}: never isolated"));
            let delay = t - onset;
            let (r0, r1, r2) = (rms(&free, &af), rms(&faulty, &af), rms(&untold, &af));
            let ratio: Vec<f64> = (0..3).map(|j| r1[j] / r0[j]).collect();
            let ratio_untold: Vec<f64> = (0..3).map(|j| r2[j] / r0[j]).collect();
            println!(
                "{case:?} seed {seed}: surface {} isolated {delay:.2} s after onset; RMS ratio with FDI {ratio:.3?}, \
                 not told {ratio_untold:.3?}",
                lost + 1
            );
            assert!(delay > 0.0 && delay <= 2.0, "{case:?} seed {seed}: delay {delay}");
            // Nothing flagged before the onset.
            assert!(faulty.samples.iter().filter(|s| s.t <= onset).all(|s| s.fault_flags == 0));
            // The lost surface's estimate ends near its truth 0, within the gate.
            let last = faulty.samples.last().unwrap();
            assert!(last.eff_hat[lost] < 0.15, "eff_hat {}", last.eff_hat[lost]);
            assert!(ratio.iter().all(|&r| r <= 1.3), "{case:?} seed {seed}: ratio {ratio:?}");
        }
    }
}

#[test]
fn stuck_surface_detected_and_its_position_estimated_within_one_degree() {
    let (af, ctrl) = setup();
    let m = af.n_surfaces();
    // Every surface stuck at +5 deg in turn, each with its own seed, θ and onset (in
    // the return roll, 6.5 s, or half a second later), the near-parallel pairs
    // (δroe/δrie, δlie/δloe, 13° apart) included.
    for surface in 0..m {
        let seed = 1 + surface as u64;
        let onset = if surface % 2 == 0 { 6.5 } else { 7.0 };
        let mut c = cfg(&af, FaultCase::None, seed, theta_on_sphere(af.rho, seed + 40, m), true);
        c.surface_fault = Some(SurfaceFault { surface, onset, eff: 1.0, stuck_at: Some(5.0) });
        let s = stuck_run(&af, &ctrl, &c);
        let t = s.flagged.unwrap_or_else(|| panic!("stuck surface {} never flagged", surface + 1));
        println!(
            "stuck surface {} at +5 deg (seed {seed}, onset {onset} s): flagged {:.2} s after onset, position \
             estimate {:.3} deg, eff_hat {:.3}, declared at the end {:07b}",
            surface + 1,
            t - onset,
            s.position,
            s.eff,
            s.flags
        );
        // The plant's truth: the surface position it applied.
        assert_eq!(s.delta_true, 5.0);
        assert!(t > onset && t - onset <= 2.0, "surface {}: flagged at {t}", surface + 1);
        assert!((s.position - 5.0).abs() < 1.0, "surface {}: position estimate {}", surface + 1, s.position);
        // Only the stuck surface is declared at the end.
        assert_eq!(s.flags, 1 << surface, "surface {}: declared {:07b}", surface + 1, s.flags);
    }
}

/// What [`stuck_run`] measured.
struct Stuck {
    /// First time (s) the stuck surface is declared.
    flagged: Option<f64>,
    /// The estimator's position estimate and eff_hat of it at the end.
    position: f64,
    eff: f64,
    /// The fault flags at the end.
    flags: u32,
    /// The plant's position of the surface at the end.
    delta_true: f64,
}

/// Run the loop by hand to read the estimator's position estimate at the end.
fn stuck_run(af: &Airframe, ctrl: &VirtualController, c: &SimConfig) -> Stuck {
    use nalgebra::DVector;
    use rftca::flight_control::FlightControl;
    use rftca::simulation::plant::Plant;
    let sf = c.surface_fault.unwrap();
    let mut plant = Plant::with_actuators(af, &c.theta, c.w_variance, c.seed, c.actuators).unwrap();
    let mut fc = FlightControl::new(af, ctrl.clone(), c.method);
    fc.enable_fdi(c.fdi.clone().unwrap());
    let none = vec![None; af.n_surfaces()];
    let steps = (c.duration / af.ts).round() as u64;
    let mut flagged = None;
    for k in 0..=steps {
        let t = k as f64 * af.ts;
        if sf.active(k, af.ts) {
            plant.actuators.set_stuck(sf.surface, sf.stuck_at);
        }
        let r = DVector::from_row_slice(&c.scenario.reference(t));
        let u = fc.step_fdi(&plant.x, &r, &none, None).unwrap().allocation.u.clone();
        if flagged.is_none() && fc.fdi().unwrap().declared()[sf.surface] {
            flagged = Some(t);
        }
        plant.step(&u, &DVector::from_element(af.n_surfaces(), 1.0));
    }
    let f = fc.fdi().unwrap();
    Stuck {
        flagged,
        position: f.position_estimate(sf.surface).unwrap_or(f64::NAN),
        eff: f.eff_hat()[sf.surface],
        flags: f.fault_flags(),
        delta_true: plant.actuators.position()[sf.surface],
    }
}

#[test]
fn no_false_alarm_in_100_fault_free_runs_of_50_s() {
    let (af, ctrl) = setup();
    let m = af.n_surfaces();
    let threads = 2;
    let alarms: Vec<(u64, u32)> = std::thread::scope(|s| {
        let hs: Vec<_> = (0..threads)
            .map(|t| {
                let (af, ctrl) = (&af, &ctrl);
                s.spawn(move || {
                    let mut out = vec![];
                    for seed in (100 + t as u64..200).step_by(threads) {
                        let c = cfg(af, FaultCase::None, seed, theta_on_sphere(af.rho, seed, m), true);
                        let tr = run(af, ctrl, &c).unwrap();
                        let flags = tr.samples.iter().fold(0, |f, s| f | s.fault_flags);
                        out.push((seed, flags));
                    }
                    out
                })
            })
            .collect();
        hs.into_iter().flat_map(|h| h.join().unwrap()).collect()
    });
    assert_eq!(alarms.len(), 100);
    let bad: Vec<_> = alarms.iter().filter(|a| a.1 != 0).collect();
    println!("false alarms: {} of 100 runs of 50 s (θ on ‖θ‖ = ρ)", bad.len());
    assert!(bad.is_empty(), "false alarms: {bad:?}");
}

#[test]
fn smallest_reliably_detected_loss() {
    // Partial losses of the right inner elevon at 6.5 s: detected within 2 s in every
    // seed down to a 70 % loss (eff 0.3); a 50 % loss in every seed, but only within
    // 4 s (the gate, eff + 3σ < 0.6, needs σ < 0.03 of an unbiased estimate of about
    // 0.5 (1 + θᵢ)). README "Fault detection on board".
    let (af, ctrl) = setup();
    let m = af.n_surfaces();
    for (eff, bound) in [(0.0, 2.0), (0.3, 2.0), (0.5, 4.0)] {
        let mut delays = vec![];
        for seed in 1..=4u64 {
            let mut c = cfg(&af, FaultCase::None, seed, theta_on_sphere(af.rho, seed + 70, m), true);
            c.surface_fault = Some(SurfaceFault { surface: 3, onset: 6.5, eff, stuck_at: None });
            let tr = run(&af, &ctrl, &c).unwrap();
            let t = flagged_at(&tr, 3).unwrap_or_else(|| panic!("eff {eff} seed {seed}: not detected"));
            delays.push(t - 6.5);
        }
        println!("loss to eff {eff}: delays {delays:.2?} s");
        assert!(delays.iter().all(|&d| d > 0.0 && d <= bound), "{delays:?}");
    }
}

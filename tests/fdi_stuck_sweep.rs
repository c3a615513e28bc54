//! Issue 11, the stuck-surface sweep (ignored: it is a measurement, run by hand with
//! `cargo test --release --test fdi_stuck_sweep -- --ignored --nocapture`): every
//! surface stuck at +5 deg in turn, several seeds (each with its own θ on ‖θ‖ = ρ)
//! and onsets. It prints one row per run (first flag of the stuck surface, final
//! declared set, position estimate against the plant's truth 5 deg) and the tally.

mod common;
use common::theta_on_sphere;
use nalgebra::DVector;
use rftca::airframe::Airframe;
use rftca::allocation::Method;
use rftca::controller::VirtualController;
use rftca::fdi::FdiConfig;
use rftca::flight_control::FlightControl;
use rftca::simulation::closed_loop::SimConfig;
use rftca::simulation::faults::{FaultCase, SurfaceFault};
use rftca::simulation::plant::Plant;

/// One run: (first flag delay of the stuck surface, final fault flags, position estimate).
fn fly(
    af: &Airframe,
    ctrl: &VirtualController,
    surface: usize,
    seed: u64,
    onset: f64,
    duration: f64,
) -> (Option<f64>, u32, f64) {
    let m = af.n_surfaces();
    let mut c = SimConfig::paper(af, FaultCase::None, Method::Rftca);
    c.seed = seed;
    c.theta = theta_on_sphere(af.rho, seed + 40, m);
    let sf = SurfaceFault { surface, onset, eff: 1.0, stuck_at: Some(5.0) };
    let mut plant = Plant::with_actuators(af, &c.theta, c.w_variance, c.seed, c.actuators).unwrap();
    let mut fc = FlightControl::new(af, ctrl.clone(), c.method);
    fc.enable_fdi(FdiConfig::for_airframe(af));
    let none = vec![None; m];
    let steps = (duration / af.ts).round() as u64;
    let mut first = None;
    for k in 0..=steps {
        let t = k as f64 * af.ts;
        if sf.active(k, af.ts) {
            plant.actuators.set_stuck(surface, Some(5.0));
        }
        let r = DVector::from_row_slice(&c.scenario.reference(t));
        let u = fc.step_fdi(&plant.x, &r, &none, None).unwrap().allocation.u.clone();
        if first.is_none() && fc.fdi().unwrap().declared()[surface] {
            first = Some(t - onset);
        }
        plant.step(&u, &DVector::from_element(m, 1.0));
    }
    let f = fc.fdi().unwrap();
    if std::env::var("SWEEP_VERBOSE").is_ok() {
        for d in &f.detections {
            println!(
                "  surface {} seed {seed} onset {onset}: declared {} at {:.2} s, eff {:.2}, offset {:.2}, glr {:.0}",
                surface + 1,
                d.surface + 1,
                d.sample as f64 * af.ts,
                d.eff,
                d.offset,
                d.glr
            );
        }
    }
    (first, f.fault_flags(), f.position_estimate(surface).unwrap_or(f64::NAN))
}

#[test]
#[ignore]
fn sweep_every_surface_stuck_at_plus_5_deg() {
    let af = Airframe::admire();
    let ctrl = VirtualController::from_airframe(&af).unwrap();
    let seeds: Vec<u64> = std::env::var("SWEEP_SEEDS")
        .map(|s| s.split(',').map(|v| v.parse().unwrap()).collect())
        .unwrap_or_else(|_| vec![1, 2, 3]);
    let onsets = [6.5, 7.0];
    let duration: f64 = std::env::var("SWEEP_DURATION").map(|s| s.parse().unwrap()).unwrap_or(30.0);
    let mut jobs = vec![];
    for surface in 0..af.n_surfaces() {
        for &seed in &seeds {
            for &onset in &onsets {
                jobs.push((surface, seed, onset));
            }
        }
    }
    let threads = 2;
    let mut rows: Vec<_> = std::thread::scope(|s| {
        let hs: Vec<_> = (0..threads)
            .map(|t| {
                let (af, ctrl, jobs) = (&af, &ctrl, &jobs);
                s.spawn(move || {
                    jobs.iter()
                        .skip(t)
                        .step_by(threads)
                        .map(|&(i, seed, onset)| {
                            ((i, seed, (onset * 100.0) as u64), fly(af, ctrl, i, seed, onset, duration))
                        })
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        hs.into_iter().flat_map(|h| h.join().unwrap()).collect()
    });
    rows.sort_by_key(|r| r.0);
    let (mut wrong, mut late, mut off) = (0, 0, 0);
    for ((i, seed, onset), (first, flags, pos)) in &rows {
        let ok_set = *flags == 1 << i;
        let ok_t = first.is_some_and(|d| d <= 2.0);
        let ok_p = (pos - 5.0).abs() < 1.0;
        wrong += usize::from(!ok_set);
        late += usize::from(!ok_t);
        off += usize::from(!ok_p);
        println!(
            "surface {} seed {seed} onset {:.2}: first flag {} s, final flags {flags:07b}{}, position {pos:.2} deg{}",
            i + 1,
            *onset as f64 / 100.0,
            first.map_or("never".into(), |d| format!("{d:.2}")),
            if ok_set { "" } else { " WRONG SET" },
            if ok_p { "" } else { " OFF" }
        );
    }
    println!(
        "{} runs: wrong final set {wrong}, not flagged within 2 s {late}, position off by ≥ 1 deg {off}",
        rows.len()
    );
}

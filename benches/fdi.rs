//! The on-board estimator's cost per sample (issue 12 with FDI on): `Fdi` alone, replayed on
//! the measurements and commands of a recorded closed loop.
//!
//! ```sh
//! cargo bench --bench fdi                        # µs per sample: median, p99, mean
//! target/release/deps/fdi-… steps N              # N samples, for callgrind: (I_N − I_0)/N
//! target/release/deps/fdi-… dump FILE            # eff_hat and flags of whole runs, full precision
//! target/release/deps/fdi-… split                # µs of `measure` (on the gateway's state → command
//!                                                # path) and of `finish` (the bank, after the send)
//! ```
//!
//! The recording: the paper's loop with the estimator on (fault case 1, physical actuators,
//! pinv so that recording is quick), 50 s. A sample of the replay is what `step_fdi` asks of
//! the estimator: `observe(x)`, `eff_hat`, the excitation, `commanded(u)`. The replay must
//! reproduce the recorded eff_hat and flags (checked: it is the same estimator on the same
//! inputs), so the timed work is the loop's. `dump` writes several whole runs (cases 1 and 2,
//! a stuck surface, no fault, each twice, with other seeds and another surface) for a
//! before/after comparison of a change that must not alter the results.

use nalgebra::DVector;
use rftca::airframe::Airframe;
use rftca::allocation::Method;
use rftca::controller::VirtualController;
use rftca::fdi::{Fdi, FdiConfig};
use rftca::simulation::closed_loop::{SimConfig, Trajectory, run};
use rftca::simulation::faults::{FaultCase, SurfaceFault};
use std::hint::black_box;
use std::io::Write;
use std::time::Instant;

fn config(af: &Airframe, case: FaultCase, method: Method, seed: u64) -> SimConfig {
    let mut c = SimConfig::paper(af, case, method);
    c.seed = seed;
    // A fixed θ of norm ρ (the uncertainty the estimator must not call a fault).
    let m = af.b_unc.len();
    c.theta = (0..m).map(|i| af.rho * if i % 2 == 0 { 1.0 } else { -1.0 } / (m as f64).sqrt()).collect();
    c.fdi = Some(FdiConfig::for_airframe(af));
    c
}

fn record(af: &Airframe, ctrl: &VirtualController) -> Trajectory {
    run(af, ctrl, &config(af, FaultCase::Case1, Method::Pinv, 1)).expect("recording run")
}

/// Replay the recording's first `n` samples through a fresh estimator; `each` sees it after
/// every sample.
fn replay(af: &Airframe, tr: &Trajectory, n: usize, mut each: impl FnMut(usize, &Fdi)) {
    let mut cfg = FdiConfig::for_airframe(af);
    cfg.actuators = tr.config.actuators;
    let mut fdi = Fdi::new(af, cfg);
    let mut x = DVector::zeros(af.n_states());
    let mut u = DVector::zeros(af.n_surfaces());
    let (mut eff, mut e) = (DVector::zeros(af.n_surfaces()), DVector::zeros(af.n_surfaces()));
    for (k, s) in tr.samples.iter().take(n).enumerate() {
        x.copy_from_slice(&s.x);
        u.copy_from_slice(&s.u);
        fdi.observe(&x);
        for (v, h) in eff.iter_mut().zip(fdi.eff_hat_iter()) {
            *v = h;
        }
        fdi.excitation_into(&eff, &mut e);
        black_box(&e);
        fdi.commanded(&u);
        each(k, &fdi);
    }
}

fn percentile(sorted: &[f64], q: f64) -> f64 {
    sorted[(((sorted.len() - 1) as f64) * q).round() as usize]
}

fn bench(af: &Airframe, tr: &Trajectory) {
    // The replay is the loop's estimator: same eff_hat and flags at every sample.
    let mut mismatches = 0;
    replay(af, tr, tr.samples.len(), |k, f| {
        let s = &tr.samples[k];
        mismatches += usize::from(f.eff_hat().as_slice() != s.eff_hat.as_slice() || f.fault_flags() != s.fault_flags);
    });
    assert_eq!(mismatches, 0, "the replay differs from the recorded loop at {mismatches} samples");
    let n = tr.samples.len();
    let mut times = Vec::with_capacity(5 * n);
    for _ in 0..5 {
        let mut last = Instant::now();
        replay(af, tr, n, |_, _| {
            let now = Instant::now();
            times.push((now - last).as_secs_f64() * 1e6);
            last = now;
        });
    }
    let mean = times.iter().sum::<f64>() / times.len() as f64;
    times.sort_by(f64::total_cmp);
    let load = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    println!(
        "Fdi per sample (observe, eff_hat, excitation, commanded), {n} samples of fault case 1 × 5; load {}",
        load.split_whitespace().take(3).collect::<Vec<_>>().join(" ")
    );
    println!(
        "median {:.2} µs, p99 {:.2} µs, mean {mean:.2} µs, max {:.1} µs",
        percentile(&times, 0.5),
        percentile(&times, 0.99),
        times[times.len() - 1]
    );
}

fn dump(af: &Airframe, ctrl: &VirtualController, path: &str) -> std::io::Result<()> {
    let mut out = std::io::BufWriter::new(std::fs::File::create(path)?);
    let mut stuck = config(af, FaultCase::None, Method::Rftca, 1);
    stuck.surface_fault = Some(SurfaceFault { surface: 3, onset: 6.5, eff: 1.0, stuck_at: Some(5.0) });
    let mut stuck1 = config(af, FaultCase::None, Method::Rftca, 6);
    stuck1.surface_fault = Some(SurfaceFault { surface: 1, onset: 4.0, eff: 1.0, stuck_at: Some(-4.0) });
    let runs = [
        ("case1", config(af, FaultCase::Case1, Method::Rftca, 1)),
        ("case2", config(af, FaultCase::Case2, Method::Rftca, 2)),
        ("stuck3", stuck),
        ("none", config(af, FaultCase::None, Method::Rftca, 3)),
        ("case1s4", config(af, FaultCase::Case1, Method::Rftca, 4)),
        ("case2s5", config(af, FaultCase::Case2, Method::Rftca, 5)),
        ("stuck1", stuck1),
        ("nones8", config(af, FaultCase::None, Method::Rftca, 8)),
    ];
    for (name, c) in runs {
        let tr = run(af, ctrl, &c).map_err(std::io::Error::other)?;
        for s in &tr.samples {
            write!(out, "{name} {:.2} {}", s.t, s.fault_flags)?;
            for v in s.eff_hat.iter().chain(&s.u) {
                write!(out, " {v:e}")?;
            }
            writeln!(out)?;
        }
    }
    Ok(())
}

fn main() {
    let af = Airframe::admire();
    let ctrl = VirtualController::from_airframe(&af).expect("controller");
    let args: Vec<String> = std::env::args().collect();
    match args.get(1).map(String::as_str) {
        Some("split") => {
            // The two halves of a sample apart (issue 12, the gateway's critical path).
            let tr = record(&af, &ctrl);
            let mut cfg = FdiConfig::for_airframe(&af);
            cfg.actuators = tr.config.actuators;
            let (mut tm, mut tf) = (Vec::new(), Vec::new());
            for _ in 0..5 {
                let mut fdi = Fdi::new(&af, cfg.clone());
                let mut x = DVector::zeros(af.n_states());
                let mut u = DVector::zeros(af.n_surfaces());
                for s in &tr.samples {
                    x.copy_from_slice(&s.x);
                    u.copy_from_slice(&s.u);
                    let t0 = Instant::now();
                    fdi.measure(&x);
                    let t1 = Instant::now();
                    fdi.finish();
                    let t2 = Instant::now();
                    tm.push((t1 - t0).as_secs_f64() * 1e6);
                    tf.push((t2 - t1).as_secs_f64() * 1e6);
                    fdi.commanded(&u);
                }
            }
            tm.sort_by(f64::total_cmp);
            tf.sort_by(f64::total_cmp);
            println!(
                "measure median {:.2} p99 {:.2}; finish median {:.2} p99 {:.2}",
                percentile(&tm, 0.5),
                percentile(&tm, 0.99),
                percentile(&tf, 0.5),
                percentile(&tf, 0.99)
            );
        }
        Some("steps") => {
            let tr = record(&af, &ctrl);
            let n: usize = args.get(2).and_then(|v| v.parse().ok()).unwrap_or(1000);
            let mut flags = 0;
            replay(&af, &tr, n.min(tr.samples.len()), |_, f| flags |= f.fault_flags());
            println!("{n} samples, flags {flags:#x}");
        }
        Some("dump") => {
            let path = args.get(2).map_or("fdi_dump.txt", String::as_str);
            dump(&af, &ctrl, path).expect("dump");
            println!("wrote {path}");
        }
        _ => bench(&af, &record(&af, &ctrl)), // cargo bench passes --bench
    }
}

//! `rftca paper`: the paper's fault cases end to end — fault-free, case 1 and
//! case 2 with RFTCA and reconfiguration, and the nominal pseudo-inverse
//! without reconfiguration for comparison — with CSV, figures and `summary.md`.

use rftca::airframe::Airframe;
use rftca::allocation::Method;
use rftca::controller::VirtualController;
use rftca::report::{figures, summary_table};
use rftca::simulation::actuators::ActuatorModel;
use rftca::simulation::closed_loop::{SimConfig, Trajectory, run as run_loop};
use rftca::simulation::faults::FaultCase;
use rftca::simulation::scenario::Scenario;
use std::fmt::Write;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    /// Output folder.
    #[arg(long, default_value = "out/paper")]
    out: PathBuf,
    /// Disturbance seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// The paper's ideal actuators (δ = u, no rate window): reproduces the
    /// paper. Default: physical actuators (servo lag, rate and position limits).
    #[arg(long)]
    ideal_actuators: bool,
    /// References: paper (the ramped pulses) or steps (raw steps and a ±20 deg/s roll).
    #[arg(long, default_value = "paper")]
    scenario: Scenario,
}

struct Run {
    case: FaultCase,
    method: Method,
    reconfigure: bool,
}

impl Run {
    fn tag(&self) -> String {
        let case = match self.case {
            FaultCase::None => "none".to_string(),
            c => format!("case{}", c as u8),
        };
        format!("{case}_{}{}", self.method, if self.reconfigure { "" } else { "_noreconfig" })
    }
    fn label(&self) -> String {
        format!("{}, {}{}", self.case.label(), self.method, if self.reconfigure { "" } else { ", no reconfig" })
    }
}

pub fn run(af: &Airframe, a: Args) -> Result<(), String> {
    let ctrl = VirtualController::from_airframe(af).map_err(|e| e.to_string())?;
    std::fs::create_dir_all(&a.out).map_err(|e| format!("{}: {e}", a.out.display()))?;
    let actuators = if a.ideal_actuators { ActuatorModel::IDEAL } else { ActuatorModel::PHYSICAL };
    let mut plan = Vec::new();
    for (method, reconfigure) in [(Method::Rftca, true), (Method::Pinv, false)] {
        for case in [FaultCase::None, FaultCase::Case1, FaultCase::Case2] {
            plan.push(Run { case, method, reconfigure });
        }
    }
    // The runs are independent: spread them over the cores, one run per core
    // so that the recorded solve times are not inflated by contention.
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let mut results: Vec<Result<Trajectory, String>> = Vec::new();
    for chunk in plan.chunks(cores) {
        std::thread::scope(|s| {
            let handles: Vec<_> = chunk
                .iter()
                .map(|r| {
                    let mut cfg = SimConfig::paper_with(af, r.case, r.method, actuators);
                    cfg.reconfigure = r.reconfigure;
                    cfg.seed = a.seed;
                    cfg.scenario = a.scenario;
                    let ctrl = &ctrl;
                    s.spawn(move || run_loop(af, ctrl, &cfg))
                })
                .collect();
            for h in handles {
                results.push(h.join().unwrap_or_else(|_| Err("a simulation thread panicked".into())));
            }
        });
    }
    let mut trajs = Vec::new();
    for (r, t) in plan.iter().zip(results) {
        let t = t?;
        let file = a.out.join(format!("{}.csv", r.tag()));
        std::fs::write(&file, t.to_csv(af)).map_err(|e| format!("{}: {e}", file.display()))?;
        trajs.push(t);
    }
    let summaries: Vec<_> = plan.iter().zip(&trajs).map(|(r, t)| t.summary(af, &r.label())).collect();
    let mut md = format!(
        "# RFTCA — the paper's fault cases, {} scenario, {} actuators\n\n",
        a.scenario.name(),
        if a.ideal_actuators { "ideal" } else { "physical" }
    );
    let _ = writeln!(
        md,
        "Airframe: {}. Controller: `{}`, reference prefilter τ = {:?} s. Seed {}. Actuators: {}.\n",
        af.name,
        af.design,
        af.prefilter_tau,
        a.seed,
        if a.ideal_actuators {
            "ideal (the paper's: δ = u)"
        } else {
            "physical (20 rad/s servo, rate and position limits, rate-limited allocation)"
        }
    );
    md.push_str(&summary_table(af, &summaries));
    md.push_str("\nRMS ratio, faulty / fault-free, same allocator (α, β, p):\n\n");
    for (k, r) in plan.iter().enumerate().filter(|(_, r)| r.case != FaultCase::None) {
        let base = &summaries[k - r.case as usize];
        let ratios: Vec<String> = (0..3).map(|j| format!("{:.3}", summaries[k].rms[j] / base.rms[j])).collect();
        let _ = writeln!(md, "- {}: {}", r.label(), ratios.join(", "));
    }
    md.push_str("\nFigures:\n\n");
    for group in [0, 3] {
        for case in [1, 2] {
            let faulty = &plan[group + case];
            let title = format!(
                "{}, allocator {}{}",
                faulty.case.label(),
                faulty.method,
                if faulty.reconfigure { "" } else { ", no reconfiguration" }
            );
            let runs = [("Fault free", &trajs[group]), ("Fault", &trajs[group + case])];
            for f in figures(af, &a.out, &faulty.tag(), &title, &runs)? {
                let name = std::path::Path::new(&f).file_name().map(|n| n.to_string_lossy().to_string()).unwrap_or(f);
                let _ = writeln!(md, "- ![{name}]({name})");
            }
        }
    }
    let file = a.out.join("summary.md");
    std::fs::write(&file, &md).map_err(|e| format!("{}: {e}", file.display()))?;
    let json = a.out.join("summary.json");
    std::fs::write(&json, serde_json::to_string_pretty(&summaries).map_err(|e| e.to_string())?)
        .map_err(|e| format!("{}: {e}", json.display()))?;
    println!("{md}");
    eprintln!("wrote {} and the CSV files and figures beside it", file.display());
    Ok(())
}

use rftca::airframe::Airframe;
use rftca::allocation::Method;
use rftca::controller::VirtualController;
use rftca::fdi::FdiConfig;
use rftca::report::{eff_hat_figure, fdi_report};
use rftca::report::{figures, summary_table};
use rftca::simulation::actuators::ActuatorModel;
use rftca::simulation::closed_loop::{SimConfig, run as run_loop};
use rftca::simulation::faults::{FaultCase, SurfaceFault};
use rftca::simulation::scenario::Scenario;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    /// Fault case: none, 1 or 2.
    #[arg(long, default_value = "none")]
    case: FaultCase,
    /// Allocation method: rftca (fast exact), rftca-sdp (clarabel), pinv, cgi, wls, rlsca.
    #[arg(long, default_value = "rftca")]
    allocator: Method,
    /// Keep the allocator on W = I while the plant is faulty.
    #[arg(long)]
    no_reconfig: bool,
    /// Disturbance seed.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Duration, s.
    #[arg(long, default_value_t = 50.0)]
    duration: f64,
    /// References: paper (the ramped pulses), steps (raw steps and a ±20 deg/s
    /// roll) or manoeuvres (doublets, a coordinated turn, a roll reversal).
    #[arg(long, default_value = "paper")]
    scenario: Scenario,
    /// The paper's ideal actuators (δ = u, no servo lag, no rate limits in the
    /// plant or the allocator). Default: physical actuators (20 rad/s servo,
    /// rate and position limits, rate-limited allocation).
    #[arg(long)]
    ideal_actuators: bool,
    /// Uncertainty bound ρ for the allocator (default: the airframe's).
    #[arg(long)]
    rho: Option<f64>,
    /// True uncertainty θ, comma separated (default: zeros).
    #[arg(long, value_delimiter = ',')]
    theta: Option<Vec<f64>>,
    /// Disturbance variance.
    #[arg(long, default_value_t = 0.3)]
    w_variance: f64,
    /// On-board fault detection and effectiveness estimation (issue 11): the
    /// allocator is told nothing, it gets the estimator's eff_hat.
    #[arg(long)]
    fdi: bool,
    /// An extra stuck surface: SURFACE,DEG,ONSET (surface 1..7; it ignores its
    /// command and stays at DEG from ONSET s on).
    #[arg(long, value_delimiter = ',')]
    stuck: Option<Vec<f64>>,
    /// Surfaces lost (effectiveness 0) from --onset on, comma separated (1..7).
    #[arg(long, value_delimiter = ',')]
    loss: Option<Vec<usize>>,
    /// A damaged surface: SURFACE,EFF (effectiveness EFF from --onset on).
    #[arg(long, value_delimiter = ',')]
    damage: Option<Vec<f64>>,
    /// Onset of --loss and --damage, s.
    #[arg(long, default_value_t = 6.5)]
    onset: f64,
    /// Output folder.
    #[arg(long, default_value = "out/simulate")]
    out: PathBuf,
}

pub fn run(af: &Airframe, a: Args) -> Result<(), String> {
    let ctrl = VirtualController::from_airframe(af).map_err(|e| e.to_string())?;
    std::fs::create_dir_all(&a.out).map_err(|e| format!("{}: {e}", a.out.display()))?;
    let actuators = if a.ideal_actuators { ActuatorModel::IDEAL } else { ActuatorModel::PHYSICAL };
    let mut cfg = SimConfig::paper_with(af, a.case, a.allocator, actuators);
    cfg.reconfigure = !a.no_reconfig;
    cfg.seed = a.seed;
    cfg.duration = a.duration;
    cfg.scenario = a.scenario;
    cfg.w_variance = a.w_variance;
    if let Some(rho) = a.rho {
        cfg.rho = rho;
    }
    if let Some(theta) = a.theta {
        cfg.theta = theta;
    }
    if a.fdi {
        cfg.fdi = Some(FdiConfig::for_airframe(af));
    }
    if let Some(s) = &a.stuck {
        if s.len() != 3 {
            return Err("--stuck takes SURFACE,DEG,ONSET".into());
        }
        let i = s[0].round() as usize;
        if !(1..=af.n_surfaces()).contains(&i) {
            return Err(format!("--stuck: surface {} is not in 1..{}", s[0], af.n_surfaces()));
        }
        cfg.surface_fault = Some(SurfaceFault { surface: i - 1, onset: s[2], eff: 1.0, stuck_at: Some(s[1]) });
    }
    let surface = |i: usize, flag: &str| {
        if (1..=af.n_surfaces()).contains(&i) {
            Ok(i - 1)
        } else {
            Err(format!("{flag}: surface {i} is not in 1..{}", af.n_surfaces()))
        }
    };
    for &i in a.loss.iter().flatten() {
        cfg.extra_faults.push(SurfaceFault {
            surface: surface(i, "--loss")?,
            onset: a.onset,
            eff: 0.0,
            stuck_at: None,
        });
    }
    if let Some(d) = &a.damage {
        let [i, eff] = d[..] else {
            return Err("--damage takes SURFACE,EFF".into());
        };
        if !(0.0..=1.0).contains(&eff) {
            return Err(format!("--damage: effectiveness {eff} is not in [0, 1]"));
        }
        let i = surface(i.round() as usize, "--damage")?;
        cfg.extra_faults.push(SurfaceFault { surface: i, onset: a.onset, eff, stuck_at: None });
    }
    let faulty = a.case != FaultCase::None || cfg.surface_fault.is_some() || !cfg.extra_faults.is_empty();
    // The fault-free run with the same settings is the comparison line of the figures.
    let mut runs = vec![];
    if faulty {
        let mut free = cfg.clone();
        free.case = FaultCase::None;
        free.surface_fault = None;
        free.extra_faults.clear();
        runs.push(("Fault free".to_string(), run_loop(af, &ctrl, &free)?));
    }
    let tag = format!(
        "{}_{}{}",
        match a.case {
            FaultCase::None => "none".to_string(),
            c => format!("case{}", c as u8),
        },
        a.allocator,
        if a.fdi {
            "_fdi"
        } else if a.no_reconfig {
            "_noreconfig"
        } else {
            ""
        }
    );
    let tag = if a.stuck.is_some() { format!("{tag}_stuck") } else { tag };
    let tag = if cfg.extra_faults.is_empty() { tag } else { format!("{tag}_surfaces") };
    let label = if faulty { format!("Fault ({})", a.case.label()) } else { "Fault free".to_string() };
    runs.push((label, run_loop(af, &ctrl, &cfg)?));
    let mut summaries = Vec::new();
    for (label, tr) in &runs {
        let file = a.out.join(format!("{tag}{}.csv", if label == "Fault free" && faulty { "_faultfree" } else { "" }));
        std::fs::write(&file, tr.to_csv(af)).map_err(|e| format!("{}: {e}", file.display()))?;
        eprintln!("wrote {}", file.display());
        summaries.push(
            tr.summary(af, &format!("{label}, {}{}", a.allocator, if a.no_reconfig { ", no reconfig" } else { "" })),
        );
    }
    let refs: Vec<(&str, &_)> = runs.iter().map(|(l, t)| (l.as_str(), t)).collect();
    let title = format!(
        "{}, allocator {}{}",
        a.case.label(),
        a.allocator,
        if a.no_reconfig { ", no reconfiguration" } else { "" }
    );
    for f in figures(af, &a.out, &tag, &title, &refs)? {
        eprintln!("wrote {f}");
    }
    if a.fdi
        && let Some((_, tr)) = runs.last()
    {
        print!("{}", fdi_report(af, &cfg, tr));
        let file = a.out.join(format!("{tag}_eff_hat.png"));
        eff_hat_figure(af, &file, &format!("{title}: eff_hat (solid) against the truth (dashed)"), tr)?;
        eprintln!("wrote {}", file.display());
    }
    let table = summary_table(af, &summaries);
    if summaries.len() == 2 {
        let (f, c) = (&summaries[0], &summaries[1]);
        let ratio: Vec<String> = (0..3).map(|j| format!("{:.3}", c.rms[j] / f.rms[j])).collect();
        println!("{table}\nRMS ratio faulty / fault-free (α, β, p): {}", ratio.join(", "));
    } else {
        println!("{table}");
    }
    let file = a.out.join(format!("summary_{tag}.json"));
    std::fs::write(&file, serde_json::to_string_pretty(&summaries).map_err(|e| e.to_string())?)
        .map_err(|e| format!("{}: {e}", file.display()))?;
    Ok(())
}

//! `gateway`: RFTCA against a PX4-style flight simulator over MAVLink 2.

use clap::Parser;
use gateway::connection::Endpoint;
use gateway::core::{Config, Gateway};
use gateway::mapping::{RefScales, StateLimits};
use gateway::params::Params;
use gateway::runner::{RtOptions, Runner};
use rftca::airframe::Airframe;
use rftca::allocation::Method;
use rftca::controller::VirtualController;
use rftca::flight_control::FlightControl;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;
use std::time::Duration;

/// Plays the autopilot's side of the PX4 simulator interface: every
/// HIL_STATE_QUATERNION is answered with one HIL_ACTUATOR_CONTROLS from the
/// robust virtual controller and the control allocator (lockstep).
#[derive(Parser, Debug)]
#[command(name = "gateway", version)]
struct Cli {
    /// Simulator connection: tcpout:HOST:PORT (simulator listens), udpin:HOST:PORT, udpout:HOST:PORT
    #[arg(long, default_value = "tcpout:127.0.0.1:4560")]
    sim: Endpoint,
    /// Ground-station link (QGroundControl, MAVProxy): udpout:HOST:PORT (the ground
    /// station listens, e.g. udpout:127.0.0.1:14550) or udpin:HOST:PORT. None by default
    #[arg(long)]
    gcs: Option<Endpoint>,
    /// Ground-station telemetry rate (ATTITUDE, VFR_HUD, SERVO_OUTPUT_RAW,
    /// ACTUATOR_OUTPUT_STATUS), Hz of simulated time
    #[arg(long, default_value_t = 20.0)]
    gcs_rate: f64,
    /// Airframe file (default: the built-in ADMIRE airframe)
    #[arg(long)]
    airframe: Option<PathBuf>,
    /// Allocation method at start (parameter CA_METHOD): rftca, pinv, cgi, wls, rlsca, rftca-sdp
    #[arg(long, default_value = "rftca")]
    method: Method,
    /// Uncertainty bound ρ at start (parameter RFTCA_RHO; default: the airframe's)
    #[arg(long)]
    rho: Option<f64>,
    /// Full-scale α reference for MANUAL_CONTROL x = ±1000, deg (REF_ALPHA_MAX)
    #[arg(long, default_value_t = 10.0)]
    ref_alpha_max: f64,
    /// Full-scale roll-rate reference for MANUAL_CONTROL y = ±1000, deg/s (REF_P_MAX)
    #[arg(long, default_value_t = 30.0)]
    ref_p_max: f64,
    /// Full-scale β reference for MANUAL_CONTROL r = ±1000, deg (REF_BETA_MAX)
    #[arg(long, default_value_t = 5.0)]
    ref_beta_max: f64,
    /// Trim angle of attack subtracted from the measured α, deg
    #[arg(long, default_value_t = 0.0)]
    trim_alpha: f64,
    /// No state for longer than this (seconds): surfaces to neutral
    #[arg(long, default_value_t = 0.5)]
    state_timeout: f64,
    /// The paper's ideal actuators: no rate window in the allocation. Default:
    /// rate-limited allocation, no surface commanded more than rate·Ts per sample
    #[arg(long)]
    ideal_actuators: bool,
    /// Turn the on-board fault detection off (parameter FDI = 0); it is on by
    /// default (issue 11; README, "Fault detection on board")
    #[arg(long)]
    no_fdi: bool,
    /// After each input from the simulator, poll its socket without sleeping for
    /// up to N µs (at most 1,000,000) before sleeping in the read: no wake-up
    /// latency for a state that comes within N µs, at the price of a busy CPU
    /// meanwhile. 0 (the default): always sleep, for hosts whose cores the
    /// simulator shares. A core dedicated to the loop: N ≥ the state period
    /// (README, "Turnaround")
    #[arg(long, default_value_t = 0)]
    busy_poll_us: u64,
    /// Lock the gateway's memory (mlockall); a warning if not permitted
    #[arg(long)]
    mlockall: bool,
    /// Run the loop under SCHED_FIFO at this priority (1-99); a warning if not permitted
    #[arg(long)]
    rt_priority: Option<i32>,
    /// Pin the loop to this CPU; a warning if not possible
    #[arg(long)]
    cpu: Option<usize>,
    /// Write every lockstep state's timestamps (read, encoded, sent; CSV,
    /// CLOCK_MONOTONIC ns) to FILE whenever a simulator connection ends
    #[arg(long, value_name = "FILE")]
    latency_trace: Option<PathBuf>,
    /// MAVLink system id of the gateway
    #[arg(long, default_value_t = 1)]
    system_id: u8,
    /// MAVLink component id of the gateway
    #[arg(long, default_value_t = 1)]
    component_id: u8,
    /// Log level: error, warn, info, debug, trace (or a tracing filter)
    #[arg(long, default_value = "info")]
    log_level: String,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let filter = tracing_subscriber::EnvFilter::try_new(&cli.log_level);
    let filter = match filter {
        Ok(f) => f,
        Err(e) => {
            eprintln!("gateway: bad --log-level {:?}: {e}", cli.log_level);
            return ExitCode::from(2);
        }
    };
    let ansi = std::io::IsTerminal::is_terminal(&std::io::stderr());
    tracing_subscriber::fmt().with_env_filter(filter).with_ansi(ansi).with_writer(std::io::stderr).init();
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("gateway: {e}");
            ExitCode::from(2)
        }
    }
}

fn run(cli: Cli) -> Result<(), String> {
    let af = Airframe::load_or_default(cli.airframe.as_deref()).map_err(|e| e.to_string())?;
    if af.n_surfaces() != gateway::mapping::N_SURFACES || af.c.nrows() != 3 || af.n_states() != 5 {
        return Err(format!(
            "the gateway drives 5 states, 3 outputs and 7 surfaces; {} has {}, {}, {}",
            af.name,
            af.n_states(),
            af.c.nrows(),
            af.n_surfaces()
        ));
    }
    let ctrl = VirtualController::from_airframe(&af).map_err(|e| e.to_string())?;
    let mut params = Params::new(af.rho, cli.method, RefScales::default());
    let sets = [
        ("RFTCA_RHO", cli.rho.unwrap_or(af.rho)),
        ("REF_ALPHA_MAX", cli.ref_alpha_max),
        ("REF_P_MAX", cli.ref_p_max),
        ("REF_BETA_MAX", cli.ref_beta_max),
    ];
    for (name, v) in sets {
        params.set(name, v).map_err(|e| e.to_string())?;
    }
    params.fdi = !cli.no_fdi;
    if !(cli.state_timeout.is_finite() && cli.state_timeout > 0.0 && cli.state_timeout <= 3600.0) {
        return Err(format!("--state-timeout {} must be in (0, 3600] s", cli.state_timeout));
    }
    if !(cli.trim_alpha.is_finite() && cli.trim_alpha.abs() <= 45.0) {
        return Err(format!("--trim-alpha {} must be within ±45 deg", cli.trim_alpha));
    }
    if !(cli.gcs_rate.is_finite() && cli.gcs_rate >= 0.1 && cli.gcs_rate <= 1000.0) {
        return Err(format!("--gcs-rate {} must be in [0.1, 1000] Hz", cli.gcs_rate));
    }
    let rt = RtOptions {
        busy_poll: Duration::from_micros(cli.busy_poll_us),
        mlockall: cli.mlockall,
        fifo_priority: cli.rt_priority,
        cpu: cli.cpu,
    };
    rt.validate()?;
    let mut fc = FlightControl::new(&af, ctrl, cli.method);
    fc.rate_limits = !cli.ideal_actuators;
    let cfg = Config {
        system_id: cli.system_id,
        component_id: cli.component_id,
        trim_alpha: cli.trim_alpha,
        state_timeout: Duration::from_secs_f64(cli.state_timeout),
        limits: StateLimits::default(),
        telemetry_period_us: (1e6 / cli.gcs_rate).round() as u64,
    };
    tracing::info!(
        "gateway {} (sys {}, comp {}), allocator {}, ρ = {}, {} actuators, airframe {}",
        cli.sim,
        cli.system_id,
        cli.component_id,
        params.method,
        params.rho,
        if cli.ideal_actuators { "ideal" } else { "rate-limited" },
        af.name
    );
    let mut gw = Gateway::new(&af, fc, params, cfg);
    let stop = Arc::new(AtomicBool::new(false));
    let mut runner = Runner::new(cli.sim, cli.system_id, cli.component_id).with_rt(rt);
    if let Some(path) = cli.latency_trace {
        runner = runner.with_latency_trace(path);
    }
    if let Some(ep) = &cli.gcs {
        runner = runner.with_gcs(ep).map_err(|e| format!("ground-station link {ep}: {e}"))?;
    }
    runner.run(&mut gw, &stop);
    Ok(())
}

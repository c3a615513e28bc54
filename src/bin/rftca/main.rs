//! `rftca`: the command line of SPEC §4.

mod allocate;
mod bench;
mod campaign;
mod pack;
mod paper;
mod plot;
mod simulate;
mod synthesize;

use clap::{Parser, Subcommand};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(name = "rftca", version, about = "Robust fault-tolerant control allocation for over-actuated aircraft")]
struct Cli {
    /// Airframe file (JSON); default: the shipped ADMIRE model.
    #[arg(long, global = true, value_name = "FILE")]
    airframe: Option<PathBuf>,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Pack the FMUs: DIR/rftca_controller.fmu and DIR/admire_plant.fmu.
    Pack(pack::Args),
    /// Native closed loop of a fault case: CSV, PNG figures, summary table.
    Simulate(simulate::Args),
    /// The paper's fault cases end to end: CSV, figures, summary.md.
    Paper(paper::Args),
    /// Figures and summary from CSV files of closed-loop runs.
    Plot(plot::Args),
    /// Allocate from JSON lines on stdin, one JSON line out per line in.
    Allocate(allocate::Args),
    /// LMI design of the robust virtual controller (SPEC §2).
    Synthesize(synthesize::Args),
    /// Allocation timing per method (median, p99).
    Bench(bench::Args),
    /// Robustness campaign of a SPEC: faults × θ × seeds × scenarios × allocators (issue 14).
    Campaign(campaign::Args),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let af = match rftca::airframe::Airframe::load_or_default(cli.airframe.as_deref()) {
        Ok(af) => af,
        Err(e) => {
            eprintln!("rftca: {e}");
            return ExitCode::from(2);
        }
    };
    let result = match cli.command {
        Command::Pack(a) => pack::run(a),
        Command::Simulate(a) => simulate::run(&af, a),
        Command::Paper(a) => paper::run(&af, a),
        Command::Plot(a) => plot::run(&af, a),
        Command::Allocate(a) => allocate::run(&af, a),
        Command::Synthesize(a) => synthesize::run(&af, cli.airframe.as_deref(), a),
        Command::Bench(a) => bench::run(&af, a),
        Command::Campaign(a) => campaign::run(&af, a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("rftca: {e}");
            ExitCode::FAILURE
        }
    }
}

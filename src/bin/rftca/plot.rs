//! `rftca plot`: figures and the summary table from CSV files of closed-loop
//! runs (native or through the FMUs), drawn as `rftca simulate` draws them.

use rftca::airframe::Airframe;
use rftca::allocation::Method;
use rftca::report::{figures, summary_table};
use rftca::simulation::closed_loop::{SimConfig, Trajectory};
use rftca::simulation::faults::FaultCase;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    /// A run to draw, as LABEL=FILE.csv; the first is the comparison line.
    #[arg(long = "run", required = true, value_name = "LABEL=FILE")]
    runs: Vec<String>,
    /// Output folder.
    #[arg(long, default_value = "out/plot")]
    out: PathBuf,
    /// File name tag: states_<tag>.png, surfaces_<tag>.png.
    #[arg(long, default_value = "plot")]
    tag: String,
    /// Figure title.
    #[arg(long, default_value = "")]
    title: String,
}

pub fn run(af: &Airframe, a: Args) -> Result<(), String> {
    let mut trajs = Vec::new();
    for spec in &a.runs {
        let (label, file) = spec.split_once('=').ok_or(format!("--run {spec:?}: expected LABEL=FILE.csv"))?;
        let text = std::fs::read_to_string(file).map_err(|e| format!("{file}: {e}"))?;
        let cfg = SimConfig::paper(af, FaultCase::None, Method::Rftca);
        trajs.push((label.to_string(), Trajectory::from_csv(af, cfg, &text).map_err(|e| format!("{file}: {e}"))?));
    }
    std::fs::create_dir_all(&a.out).map_err(|e| format!("{}: {e}", a.out.display()))?;
    let runs: Vec<(&str, &Trajectory)> = trajs.iter().map(|(l, t)| (l.as_str(), t)).collect();
    for f in figures(af, &a.out, &a.tag, &a.title, &runs)? {
        eprintln!("wrote {f}");
    }
    let summaries: Vec<_> = trajs.iter().map(|(l, t)| t.summary(af, l)).collect();
    println!("{}", summary_table(af, &summaries));
    Ok(())
}

use rftca::airframe::Airframe;
use rftca::allocation::Method;

#[derive(clap::Args)]
pub struct Args {
    /// Number of random problems (a quarter each inside, saturating, unattainable, rate-limited).
    #[arg(long, default_value_t = 1000)]
    problems: usize,
    /// Passes over the problem set.
    #[arg(long, default_value_t = 3)]
    repeats: usize,
    /// Problem seed.
    #[arg(long, default_value_t = 7)]
    seed: u64,
    /// Methods to time (default: all).
    #[arg(long, value_delimiter = ',')]
    methods: Option<Vec<Method>>,
    /// Print JSON instead of a table.
    #[arg(long)]
    json: bool,
    /// Also write the problem set (B, Bⱼ, bounds, d_des, W, ρ, ε) as JSON to this file.
    #[arg(long)]
    export: Option<std::path::PathBuf>,
}

pub fn run(af: &Airframe, a: Args) -> Result<(), String> {
    if a.problems == 0 || a.repeats == 0 {
        return Err("--problems and --repeats must be at least 1".into());
    }
    let methods = a.methods.unwrap_or_else(|| Method::ALL.to_vec());
    let problems = rftca::bench::classified_problems(af, a.problems, a.seed);
    if let Some(path) = &a.export {
        let json = serde_json::to_string(&rftca::bench::export(af, &problems)).map_err(|e| e.to_string())?;
        std::fs::write(path, json).map_err(|e| format!("{}: {e}", path.display()))?;
    }
    let timings = rftca::bench::run(af, &methods, &problems, a.repeats);
    if a.json {
        println!("{}", serde_json::to_string_pretty(&timings).map_err(|e| e.to_string())?);
        return Ok(());
    }
    println!("| method | class | problems × repeats | median (µs) | p99 (µs) | mean (µs) |");
    println!("|---|---|---:|---:|---:|---:|");
    for t in &timings {
        println!(
            "| {} | {} | {} × {} | {:.1} | {:.1} | {:.1} |",
            t.method,
            t.class.name(),
            t.problems,
            a.repeats,
            t.median_us,
            t.p99_us,
            t.mean_us
        );
    }
    Ok(())
}

use rftca::airframe::Airframe;
use rftca::campaign::{self, Shard, spec::Spec, store, summary};
use rftca::controller::VirtualController;
use std::io::IsTerminal;
use std::path::PathBuf;

#[derive(clap::Args)]
pub struct Args {
    /// The campaign SPEC (.toml or .json).
    spec: PathBuf,
    /// Output folder (default out/campaign/NAME): rows.csv, summary.md, heatmap.png, histogram.png.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Run only shard I of N (cases with index ≡ I mod N) and write no summary.
    #[arg(long)]
    shard: Option<Shard>,
    /// Worker threads (default: all cores).
    #[arg(long)]
    jobs: Option<usize>,
    /// Gather: replace OUT/rows.csv by the rows of these tables (shards), then summarise.
    #[arg(long, num_args = 1.., value_name = "CSV")]
    gather: Vec<PathBuf>,
    /// Run no case: summarise the rows already in OUT/rows.csv, even if some
    /// cases have none yet (the summary says how many).
    #[arg(long)]
    summary_only: bool,
}

pub fn run(af: &Airframe, a: Args) -> Result<(), String> {
    let spec = Spec::load(&a.spec, af)?;
    let ctrl = VirtualController::from_airframe(af).map_err(|e| e.to_string())?;
    let out = a.out.clone().unwrap_or_else(|| PathBuf::from("out/campaign").join(&spec.name));
    std::fs::create_dir_all(&out).map_err(|e| format!("{}: {e}", out.display()))?;
    // A table is only resumed by the SPEC that started it.
    let stamp = out.join("spec.json");
    let canon = serde_json::to_string_pretty(&spec).map_err(|e| e.to_string())?;
    match std::fs::read_to_string(&stamp) {
        Ok(old) if old != canon => {
            return Err(format!("{} was written by another SPEC; use another --out", out.display()));
        }
        Ok(_) => {}
        Err(_) => std::fs::write(&stamp, &canon).map_err(|e| format!("{}: {e}", stamp.display()))?,
    }
    let table = out.join("rows.csv");
    if !a.gather.is_empty() {
        let mut rows = Vec::new();
        for t in &a.gather {
            rows.extend(store::read_rows(t)?.into_values());
        }
        rows.sort_by_key(|r| r.index);
        store::write_all(&table, &rows)?;
    }
    if a.summary_only {
        let rows = campaign::present_rows(&spec, af, &table)?;
        let md = summary::write(af, &spec, &rows, &out, None)?;
        println!("{md}");
        return Ok(());
    }
    let pool = rayon::ThreadPoolBuilder::new().num_threads(a.jobs.unwrap_or(0)).build().map_err(|e| e.to_string())?;
    let rep = pool.install(|| campaign::run(af, &ctrl, &spec, &table, a.shard, std::io::stderr().is_terminal()))?;
    let rate = (rep.ran > 0).then(|| rep.ran as f64 / rep.seconds);
    eprintln!(
        "campaign {}: {} cases, {} already done, {} run in {:.1} s{} on {} threads",
        spec.name,
        rep.total,
        rep.skipped,
        rep.ran,
        rep.seconds,
        rate.map(|r| format!(" ({r:.2} cases/s)")).unwrap_or_default(),
        pool.current_num_threads()
    );
    if a.shard.is_some() {
        return Ok(());
    }
    let rows = campaign::complete_rows(&spec, af, &table)?;
    let md = summary::write(af, &spec, &rows, &out, rate)?;
    println!("{md}");
    eprintln!("wrote {}/{{rows.csv, summary.md, heatmap.png, histogram.png}}", out.display());
    Ok(())
}

use rftca::airframe::Airframe;
use rftca::synthesis::{Design, synthesize};
use std::path::{Path, PathBuf};

#[derive(clap::Args)]
pub struct Args {
    /// Pole-disk radius r_p: all closed-loop |eigenvalues| < r_p.
    #[arg(long = "rp", default_value_t = Design::default().r_p)]
    r_p: f64,
    /// Pole-disk centre c: all closed-loop eigenvalues z have |z − c| < r_p.
    #[arg(long, default_value_t = Design::default().center, allow_negative_numbers = true)]
    center: f64,
    /// Weight on the tracked outputs in the H2 cost.
    #[arg(long = "wy", default_value_t = Design::default().w_y)]
    w_y: f64,
    /// Control-effort weight on d in the H2 cost.
    #[arg(long = "wu", default_value_t = Design::default().w_u)]
    w_u: f64,
    /// Design noise on every state in the H2 cost (makes K unique).
    #[arg(long = "wn", default_value_t = Design::default().w_n)]
    w_n: f64,
    /// H∞ bound γ from w to [α, β, p] (default: none imposed, the H∞ norm is reported).
    #[arg(long, conflicts_with = "no_hinf")]
    gamma: Option<f64>,
    /// Impose no H∞ constraint (the default; kept for explicit scripts).
    #[arg(long)]
    no_hinf: bool,
    /// Write K and Kref into this airframe file (the loaded airframe otherwise unchanged).
    #[arg(long, value_name = "FILE")]
    write: Option<PathBuf>,
    /// Print the result as JSON.
    #[arg(long)]
    json: bool,
}

pub fn run(af: &Airframe, _source: Option<&Path>, a: Args) -> Result<(), String> {
    let design = Design {
        r_p: a.r_p,
        center: a.center,
        w_y: a.w_y,
        w_u: a.w_u,
        w_n: a.w_n,
        gamma: if a.no_hinf { None } else { a.gamma.or(Design::default().gamma) },
        ..Design::default()
    };
    let res = synthesize(af, &design).map_err(|e| e.to_string())?;
    if a.json {
        println!("{}", serde_json::to_string_pretty(&res).map_err(|e| e.to_string())?);
    } else {
        println!("design: {}", design.describe());
        println!("solver: {}", res.solver_status);
        println!("K ={:.6}", res.k);
        println!("Kref ={:.6}", res.kref);
        println!("closed-loop eigenvalues (|z − {}| < r_p = {}):", design.center, design.r_p);
        for (re, im) in &res.poles {
            let s = nalgebra::Complex::new(*re, *im).ln() / af.ts;
            println!(
                "  {re:+.6} {im:+.6}i   |z| = {:.6}   s = {:+.3} {:+.3}i rad/s",
                (re * re + im * im).sqrt(),
                s.re,
                s.im
            );
        }
        println!("spectral radius     {:.6}", res.spectral_radius);
        println!("H2  w→z: bound {:.6}, exact {:.6}", res.h2_bound, res.h2);
        match res.hinf_bound {
            Some(g) => println!("H∞  w→y: bound {g:.6}, exact {:.6}", res.hinf),
            None => println!("H∞  w→y: exact {:.6} (no bound imposed)", res.hinf),
        }
    }
    if let Some(path) = a.write {
        let mut out = af.clone();
        out.k = Some(res.k.clone());
        out.kref = Some(res.kref.clone());
        out.design = design.describe();
        std::fs::write(&path, out.to_file().to_json()).map_err(|e| format!("{}: {e}", path.display()))?;
        eprintln!("wrote K and Kref to {}", path.display());
    }
    Ok(())
}

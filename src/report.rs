//! Reports of closed-loop runs: the summary table, CSV files and the figures
//! (shared by `rftca simulate` and the FMU co-simulation job).

use crate::airframe::Airframe;
use crate::plots::{Series, panels, state_names, surface_names};
use crate::simulation::closed_loop::{Summary, Trajectory};
use std::fmt::Write;
use std::path::Path;

/// A Markdown table: RMS tracking error per output, the largest commanded rate
/// per surface beside its limit, worst λ, median solve time, fallbacks; then a
/// second table with max |u| per surface.
pub fn summary_table(af: &Airframe, rows: &[Summary]) -> String {
    let mut s = String::new();
    let _ = write!(s, "| run | RMS α (deg) | RMS β (deg) | RMS p (deg/s) |");
    for surf in &af.surfaces {
        let _ = write!(s, " max rate δ{} / limit (deg/s) |", surf.name);
    }
    let _ = writeln!(s, " worst λ | median solve (µs) | fallbacks |");
    let _ = write!(s, "|---|---:|---:|---:|");
    for _ in &af.surfaces {
        s.push_str("---:|");
    }
    s.push_str("---:|---:|---:|\n");
    for r in rows {
        let _ = write!(s, "| {} | {:.4} | {:.4} | {:.4} |", r.label, r.rms[0], r.rms[1], r.rms[2]);
        for (rate, surf) in r.max_rate.iter().zip(&af.surfaces) {
            let over = if *rate > surf.rate * (1.0 + 1e-9) { " ⚠" } else { "" };
            let _ = write!(s, " {rate:.0} / {:.0}{over} |", surf.rate);
        }
        let _ = writeln!(s, " {:.4} | {:.0} | {} |", r.worst_lambda, r.median_solve_us, r.fallbacks);
    }
    s.push_str("\nLargest deflection per surface, max |u| (deg):\n\n");
    let _ = write!(s, "| run |");
    for surf in &af.surfaces {
        let _ = write!(s, " max\\|δ{}\\| |", surf.name);
    }
    s.push('\n');
    let _ = write!(s, "|---|");
    for _ in &af.surfaces {
        s.push_str("---:|");
    }
    s.push('\n');
    for r in rows {
        let _ = write!(s, "| {} |", r.label);
        for u in &r.max_abs_u {
            let _ = write!(s, " {u:.2} |");
        }
        s.push('\n');
    }
    s
}

fn series<'a>(
    label: &'a str,
    tr: &Trajectory,
    pick: impl Fn(&crate::simulation::closed_loop::Sample) -> &[f64],
) -> Series<'a> {
    let width = tr.samples.first().map_or(0, |s| pick(s).len());
    Series {
        label,
        t: tr.samples.iter().map(|s| s.t).collect(),
        channels: (0..width).map(|c| tr.samples.iter().map(|s| pick(s)[c]).collect()).collect(),
    }
}

/// Figures like the paper's: `states_<tag>.png` (states with the references)
/// and `surfaces_<tag>.png` (surfaces with their bounds), one line per run.
pub fn figures(
    af: &Airframe,
    dir: &Path,
    tag: &str,
    title: &str,
    runs: &[(&str, &Trajectory)],
) -> Result<Vec<String>, String> {
    let Some((_, first)) = runs.first() else {
        return Ok(Vec::new());
    };
    let states: Vec<Series> = runs.iter().map(|(l, t)| series(l, t, |s| &s.x)).collect();
    // References on the tracked states only (an empty channel draws nothing).
    let mut refs = series("Ref", first, |s| &s.r);
    let n = af.n_states();
    let mut ref_channels = vec![Vec::new(); n];
    for (o, name) in af.outputs.iter().enumerate() {
        if let Some(i) = af.states.iter().position(|s| s == name) {
            ref_channels[i] = std::mem::take(&mut refs.channels[o]);
        }
    }
    refs.channels = ref_channels;
    let p1 = dir.join(format!("states_{tag}.png"));
    panels(&p1, &format!("States — {title}"), &state_names(af), &states, Some(&refs), None, 2)?;
    let surfaces: Vec<Series> = runs.iter().map(|(l, t)| series(l, t, |s| &s.u)).collect();
    let bounds: Vec<(f64, f64)> = af.surfaces.iter().map(|s| (s.min, s.max)).collect();
    let p2 = dir.join(format!("surfaces_{tag}.png"));
    panels(&p2, &format!("Control surfaces — {title}"), &surface_names(af), &surfaces, None, Some(&bounds), 2)?;
    Ok(vec![p1.display().to_string(), p2.display().to_string()])
}

/// The estimator's declarations in a run: time, delay after the fault onset
/// (the paper case's or the extra surface fault's), surface, estimate.
pub fn fdi_report(af: &Airframe, cfg: &crate::simulation::closed_loop::SimConfig, tr: &Trajectory) -> String {
    let onset = cfg.surface_fault.map(|f| f.onset).or(cfg.case.fault().map(|f| f.0));
    let mut out = String::new();
    let mut flags = 0u32;
    for s in &tr.samples {
        let new = s.fault_flags & !flags;
        for i in (0..af.n_surfaces()).filter(|i| new & (1 << i) != 0) {
            let delay = onset.map(|o| format!(", {:.2} s after the onset", s.t - o)).unwrap_or_default();
            out.push_str(&format!(
                "FDI: {} declared faulty at t = {:.2} s{delay}, eff_hat {:.3}\n",
                af.surfaces[i].name, s.t, s.eff_hat[i]
            ));
        }
        flags = s.fault_flags;
    }
    if out.is_empty() {
        out.push_str("FDI: no surface declared faulty\n");
    }
    if let Some(last) = tr.samples.last() {
        let e: Vec<String> = last.eff_hat.iter().map(|v| format!("{v:.3}")).collect();
        out.push_str(&format!("FDI: eff_hat at t = {:.2} s: [{}]\n", last.t, e.join(", ")));
    }
    out
}

/// eff_hat per surface against the true effectiveness.
pub fn eff_hat_figure(af: &Airframe, path: &std::path::Path, title: &str, tr: &Trajectory) -> Result<(), String> {
    let m = af.n_surfaces();
    let t: Vec<f64> = tr.samples.iter().map(|s| s.t).collect();
    let est = crate::plots::Series {
        label: "eff_hat",
        t: t.clone(),
        channels: (0..m)
            .map(|i| tr.samples.iter().map(|s| s.eff_hat.get(i).copied().unwrap_or(f64::NAN)).collect())
            .collect(),
    };
    let truth = crate::plots::Series {
        label: "true",
        t,
        channels: (0..m).map(|i| tr.samples.iter().map(|s| s.eff[i]).collect()).collect(),
    };
    let names: Vec<String> = af.surfaces.iter().map(|s| format!("eff {}", s.name)).collect();
    crate::plots::panels(path, title, &names, &[est], Some(&truth), None, 2)
}

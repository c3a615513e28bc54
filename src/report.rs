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

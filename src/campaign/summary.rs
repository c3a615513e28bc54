//! The campaign summary: the verdict table (which fault sets each allocator
//! survives), the heat map of surface-loss pair × allocator → worst RMS ratio,
//! and the histogram of RMS ratios over θ.

use super::case::Row;
use super::spec::Spec;
use crate::airframe::Airframe;
use plotters::prelude::*;
use std::fmt::Write;
use std::path::Path;

/// Aggregate of the rows of one fault set and one allocator.
#[derive(Debug, Clone, PartialEq)]
pub struct Cell {
    pub cases: usize,
    pub passed: usize,
    pub departed: usize,
    /// Largest RMS ratio (NaN if a run failed).
    pub worst_ratio: f64,
    /// Largest time with d_des outside the attainable moment set, s.
    pub ams_outside_s: f64,
}

impl Cell {
    pub fn survives(&self) -> bool {
        self.passed == self.cases
    }
}

/// A fault label with surface names: `loss:4+6` → `loss rie+loe`.
pub fn fault_name(af: &Airframe, label: &str) -> String {
    let name = |i: &str| i.parse::<usize>().ok().and_then(|i| af.surfaces.get(i - 1)).map(|s| s.name.clone());
    let (kind, rest) = label.split_once(':').unwrap_or((label, ""));
    let (surfs, tail) = rest.split_once('@').map_or((rest, None), |(a, b)| (a, Some(b)));
    let names: Vec<String> = surfs.split('+').map(|i| name(i).unwrap_or_else(|| i.to_string())).collect();
    match (kind, tail) {
        ("damage", Some(e)) => format!("damage {} eff {e}", names.join("+")),
        ("stuck", Some(d)) => format!("stuck {} at {d} deg", names.join("+")),
        _ => format!("{kind} {}", names.join("+")),
    }
}

/// The fault labels and allocators in SPEC order, and the cell of each pair.
pub fn verdict(rows: &[Row]) -> (Vec<String>, Vec<String>, Vec<Vec<Cell>>) {
    let mut faults: Vec<String> = Vec::new();
    let mut allocs: Vec<String> = Vec::new();
    for r in rows {
        if !faults.contains(&r.fault) {
            faults.push(r.fault.clone());
        }
        if !allocs.contains(&r.allocator) {
            allocs.push(r.allocator.clone());
        }
    }
    let mut cells =
        vec![
            vec![Cell { cases: 0, passed: 0, departed: 0, worst_ratio: 0.0, ams_outside_s: 0.0 }; allocs.len()];
            faults.len()
        ];
    for r in rows {
        let f = faults.iter().position(|x| *x == r.fault).unwrap_or(0);
        let a = allocs.iter().position(|x| *x == r.allocator).unwrap_or(0);
        let c = &mut cells[f][a];
        c.cases += 1;
        c.passed += r.pass as usize;
        c.departed += r.departed as usize;
        c.worst_ratio =
            if r.rms_ratio.is_nan() || c.worst_ratio.is_nan() { f64::NAN } else { c.worst_ratio.max(r.rms_ratio) };
        c.ams_outside_s = c.ams_outside_s.max(r.ams_outside_s);
    }
    (faults, allocs, cells)
}

/// The verdict as Markdown: one line per fault set, one column per allocator.
pub fn verdict_table(af: &Airframe, rows: &[Row]) -> String {
    let (faults, allocs, cells) = verdict(rows);
    let mut s = String::from("| fault set |");
    for a in &allocs {
        let _ = write!(s, " {a} |");
    }
    s.push_str(" max time d_des outside AMS (s) |\n|---|");
    for _ in &allocs {
        s.push_str("---|");
    }
    s.push_str("---:|\n");
    for (f, row) in faults.iter().zip(&cells) {
        let _ = write!(s, "| {} |", fault_name(af, f));
        for c in row {
            let mark = if c.survives() { "survives" } else { "FAILS" };
            let _ = write!(s, " {mark} {}/{} (worst ratio {:.2}) |", c.passed, c.cases, c.worst_ratio);
        }
        let ams = row.iter().map(|c| c.ams_outside_s).fold(0.0, f64::max);
        let _ = writeln!(s, " {ams:.2} |");
    }
    s
}

/// The fault sets that no allocator survives.
pub fn unsurvived(rows: &[Row]) -> Vec<(String, f64)> {
    let (faults, _, cells) = verdict(rows);
    faults
        .into_iter()
        .zip(&cells)
        .filter(|(_, row)| row.iter().all(|c| !c.survives()))
        .map(|(f, row)| (f, row.iter().map(|c| c.ams_outside_s).fold(0.0, f64::max)))
        .collect()
}

/// summary.md, heatmap.png, histogram.png in `dir`; returns the Markdown.
pub fn write(af: &Airframe, spec: &Spec, rows: &[Row], dir: &Path, cases_per_s: Option<f64>) -> Result<String, String> {
    let passed = rows.iter().filter(|r| r.pass).count();
    let total = super::case::cases(spec, af).len();
    let mut md = format!("# Campaign `{}`\n\n{} cases, {passed} pass.", spec.name, rows.len());
    if rows.len() < total {
        let _ = write!(md, " **Partial: {} of the SPEC's {total} cases have a row.**", rows.len());
    }
    if let Some(r) = cases_per_s {
        let _ = write!(md, " This run: {r:.2} cases/s.");
    }
    let c = &spec.criteria;
    let _ = write!(
        md,
        "\n\nA case passes when the largest RMS ratio (faulty / fault-free, α β p) ≤ {}, |α| ≤ {} deg, |β| ≤ {} deg, \
         saturation ≤ {} s{}.\n\n## Verdict\n\n{}",
        c.max_rms_ratio,
        c.alpha_bound,
        c.beta_bound,
        c.max_saturation_s,
        c.max_lambda.map(|l| format!(", worst λ ≤ {l}")).unwrap_or_default(),
        verdict_table(af, rows)
    );
    let none = unsurvived(rows);
    md.push_str("\n## Fault sets no allocator survives\n\n");
    if none.is_empty() {
        md.push_str("None.\n");
    }
    for (f, ams) in &none {
        let _ = writeln!(md, "- {}: d_des outside the attainable moment set for up to {ams:.2} s", fault_name(af, f));
    }
    let errors = rows.iter().filter(|r| !r.error.is_empty()).count();
    if errors > 0 {
        let _ = writeln!(md, "\n{errors} cases could not complete (see the `error` column).");
    }
    heatmap(af, rows, &dir.join("heatmap.png"), spec.criteria.max_rms_ratio)?;
    histogram(rows, &dir.join("histogram.png"), spec.criteria.max_rms_ratio)?;
    md.push_str(
        "\nFigures: heatmap.png (loss pair × allocator → worst RMS ratio), histogram.png (RMS ratios over θ).\n",
    );
    let file = dir.join("summary.md");
    std::fs::write(&file, &md).map_err(|e| format!("{}: {e}", file.display()))?;
    Ok(md)
}

/// Green (ratio 1) to red (10× and beyond), on log10 of the ratio.
fn color(ratio: f64) -> RGBColor {
    if !ratio.is_finite() {
        return RGBColor(60, 60, 60);
    }
    let x = (ratio.max(1.0).log10()).clamp(0.0, 1.0);
    let lerp = |a: f64, b: f64| (a + (b - a) * x) as u8;
    RGBColor(lerp(80.0, 215.0), lerp(180.0, 40.0), lerp(90.0, 40.0))
}

/// Heat map: every surface-loss pair (rows) × allocator (columns) → worst RMS ratio.
pub fn heatmap(af: &Airframe, rows: &[Row], path: &Path, limit: f64) -> Result<(), String> {
    crate::plots::ensure_font()?;
    let (faults, allocs, cells) = verdict(rows);
    let pairs: Vec<usize> =
        (0..faults.len()).filter(|&i| faults[i].starts_with("loss:") && faults[i].contains('+')).collect();
    if pairs.is_empty() || allocs.is_empty() {
        return Ok(());
    }
    let (cw, ch, left, top) = (120i32, 26i32, 150i32, 70i32);
    let size = ((left + cw * allocs.len() as i32 + 20) as u32, (top + ch * pairs.len() as i32 + 40) as u32);
    let root = BitMapBackend::new(path, size).into_drawing_area();
    let e = |e: DrawingAreaErrorKind<_>| format!("{}: {e}", path.display());
    root.fill(&WHITE).map_err(e)?;
    let font = ("sans-serif", 16).into_font();
    root.draw_text("Worst RMS ratio, loss pair × allocator", &("sans-serif", 20).into_font().color(&BLACK), (10, 10))
        .map_err(e)?;
    for (j, a) in allocs.iter().enumerate() {
        root.draw_text(a, &font.color(&BLACK), (left + cw * j as i32 + 30, top - 24)).map_err(e)?;
    }
    for (r, &f) in pairs.iter().enumerate() {
        let y = top + ch * r as i32;
        root.draw_text(&fault_name(af, &faults[f]).replace("loss ", ""), &font.color(&BLACK), (10, y + 5))
            .map_err(e)?;
        for (j, c) in cells[f].iter().enumerate() {
            let x = left + cw * j as i32;
            root.draw(&Rectangle::new([(x, y), (x + cw - 2, y + ch - 2)], color(c.worst_ratio).filled())).map_err(e)?;
            let txt = if c.worst_ratio > limit || !c.survives() {
                format!("{:.2} ✘", c.worst_ratio)
            } else {
                format!("{:.2}", c.worst_ratio)
            };
            root.draw_text(&txt, &font.color(&WHITE), (x + 30, y + 5)).map_err(e)?;
        }
    }
    root.draw_text(
        &format!("✘: some case fails its criteria (ratio limit {limit})"),
        &font.color(&BLACK),
        (10, top + ch * pairs.len() as i32 + 12),
    )
    .map_err(e)?;
    root.present().map_err(e)
}

/// Histogram of log10(RMS ratio) over all θ samples, one panel per allocator.
pub fn histogram(rows: &[Row], path: &Path, limit: f64) -> Result<(), String> {
    crate::plots::ensure_font()?;
    let (_, allocs, _) = verdict(rows);
    if allocs.is_empty() {
        return Ok(());
    }
    let logs = |a: &str| -> Vec<f64> {
        rows.iter()
            .filter(|r| r.allocator == a && r.rms_ratio.is_finite() && r.rms_ratio > 0.0)
            .map(|r| r.rms_ratio.log10())
            .collect()
    };
    let all: Vec<f64> = allocs.iter().flat_map(|a| logs(a)).collect();
    let lo = all.iter().copied().fold(f64::INFINITY, f64::min).min(0.0);
    let hi = all.iter().copied().fold(f64::NEG_INFINITY, f64::max).max(limit.log10()) + 1e-9;
    let bins = 40usize;
    let width = (hi - lo) / bins as f64;
    let root = BitMapBackend::new(path, (420 * allocs.len() as u32, 360)).into_drawing_area();
    let e = |e: DrawingAreaErrorKind<_>| format!("{}: {e}", path.display());
    root.fill(&WHITE).map_err(e)?;
    for (a, area) in allocs.iter().zip(root.split_evenly((1, allocs.len()))) {
        let mut counts = vec![0usize; bins];
        for v in logs(a) {
            counts[(((v - lo) / width) as usize).min(bins - 1)] += 1;
        }
        let top = counts.iter().copied().max().unwrap_or(1).max(1);
        let mut chart = ChartBuilder::on(&area)
            .caption(format!("{a}: log10 RMS ratio over θ"), ("sans-serif", 16))
            .margin(10)
            .x_label_area_size(30)
            .y_label_area_size(40)
            // Log counts: the failing tail is a few cases beside thousands near ratio 1.
            .build_cartesian_2d(lo..hi, (0.5..(top as f64) * 2.0).log_scale())
            .map_err(e)?;
        chart
            .configure_mesh()
            .x_desc("log10 RMS ratio (red: the pass limit)")
            .y_desc("cases (log scale)")
            .draw()
            .map_err(e)?;
        chart
            .draw_series(counts.iter().enumerate().filter(|(_, n)| **n > 0).map(|(b, &n)| {
                let x0 = lo + b as f64 * width;
                Rectangle::new([(x0, 0.5), (x0 + width, n as f64)], RGBColor(31, 119, 180).filled())
            }))
            .map_err(e)?;
        let l = limit.log10();
        chart.draw_series(LineSeries::new([(l, 0.5), (l, top as f64 * 2.0)], RED.stroke_width(2))).map_err(e)?;
    }
    root.present().map_err(e)
}

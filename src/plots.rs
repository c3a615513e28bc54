//! PNG figures like the paper's Figs. 2–5: the states with their references and
//! the seven surfaces with their bounds, fault-free against faulty.

use crate::airframe::Airframe;
use plotters::prelude::*;
use std::path::Path;

/// One run to draw: its label and its samples (t, values per channel).
pub struct Series<'a> {
    pub label: &'a str,
    pub t: Vec<f64>,
    pub channels: Vec<Vec<f64>>,
}

const FONT_PATHS: [&str; 2] =
    ["/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf", "/usr/share/fonts/dejavu/DejaVuSans.ttf"];

/// Register a sans-serif font for the labels (plotters draws text with ab_glyph).
pub(crate) fn ensure_font() -> Result<(), String> {
    static FONT: std::sync::OnceLock<Result<(), String>> = std::sync::OnceLock::new();
    FONT.get_or_init(|| {
        let path = FONT_PATHS
            .iter()
            .find(|p| Path::new(p).exists())
            .ok_or("no DejaVuSans.ttf: install Debian's fonts-dejavu-core (scripts/setup does)")?;
        let bytes = std::fs::read(path).map_err(|e| format!("{path}: {e}"))?;
        let bytes: &'static [u8] = Box::leak(bytes.into_boxed_slice());
        plotters::style::register_font("sans-serif", FontStyle::Normal, bytes)
            .map_err(|_| format!("{path}: not a usable font"))
    })
    .clone()
}

const COLORS: [RGBColor; 3] = [RGBColor(31, 119, 180), RGBColor(214, 39, 40), RGBColor(44, 160, 44)];

/// A grid of panels, one per channel; `refs` adds a dashed reference per panel,
/// `bounds` horizontal limit lines.
#[allow(clippy::too_many_arguments)]
pub fn panels(
    path: &Path,
    title: &str,
    names: &[String],
    runs: &[Series],
    refs: Option<&Series>,
    bounds: Option<&[(f64, f64)]>,
    cols: usize,
) -> Result<(), String> {
    ensure_font()?;
    let rows = names.len().div_ceil(cols);
    let root = BitMapBackend::new(path, (560 * cols as u32, 300 * rows as u32 + 40)).into_drawing_area();
    let e = |e: DrawingAreaErrorKind<_>| format!("{}: {e}", path.display());
    root.fill(&WHITE).map_err(e)?;
    let (top, body) = root.split_vertically(40);
    top.titled(title, ("sans-serif", 22)).map_err(e)?;
    let areas = body.split_evenly((rows, cols));
    for (c, name) in names.iter().enumerate() {
        let area = &areas[c];
        let mut lo = f64::INFINITY;
        let mut hi = f64::NEG_INFINITY;
        let all = runs.iter().chain(refs);
        for s in all {
            for &v in &s.channels[c] {
                lo = lo.min(v);
                hi = hi.max(v);
            }
        }
        if let Some(b) = bounds {
            lo = lo.min(b[c].0);
            hi = hi.max(b[c].1);
        }
        if !(lo.is_finite() && hi.is_finite()) {
            continue;
        }
        let pad = ((hi - lo) * 0.08).max(1e-3);
        let t_end = runs.first().and_then(|s| s.t.last().copied()).unwrap_or(1.0);
        let mut chart = ChartBuilder::on(area)
            .margin(8)
            .x_label_area_size(30)
            .y_label_area_size(55)
            .caption(name, ("sans-serif", 18))
            .build_cartesian_2d(0.0..t_end, (lo - pad)..(hi + pad))
            .map_err(e)?;
        chart
            .configure_mesh()
            .x_desc("Time (s)")
            .label_style(("sans-serif", 13))
            .light_line_style(WHITE.mix(0.0))
            .draw()
            .map_err(e)?;
        for (k, s) in runs.iter().enumerate() {
            let color = COLORS[k % COLORS.len()];
            chart
                .draw_series(LineSeries::new(
                    s.t.iter().copied().zip(s.channels[c].iter().copied()),
                    color.stroke_width(2),
                ))
                .map_err(e)?
                .label(s.label)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], color.stroke_width(2)));
        }
        if let Some(r) = refs.filter(|r| !r.channels[c].is_empty()) {
            chart
                .draw_series(DashedLineSeries::new(
                    r.t.iter().copied().zip(r.channels[c].iter().copied()),
                    6,
                    4,
                    BLACK.stroke_width(1),
                ))
                .map_err(e)?
                .label(r.label)
                .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], BLACK));
        }
        if let Some(b) = bounds {
            let grey = RGBColor(90, 90, 90);
            for (k, v) in [b[c].0, b[c].1].into_iter().enumerate() {
                let line = chart
                    .draw_series(DashedLineSeries::new([(0.0, v), (t_end, v)], 8, 4, grey.stroke_width(1)))
                    .map_err(e)?;
                if k == 0 {
                    line.label("Bound").legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], grey));
                }
            }
        }
        chart
            .configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .label_font(("sans-serif", 13))
            .position(SeriesLabelPosition::UpperRight)
            .draw()
            .map_err(e)?;
    }
    root.present().map_err(e)?;
    Ok(())
}

/// Names of the state panels with units.
pub fn state_names(af: &Airframe) -> Vec<String> {
    let units = |s: &str| if matches!(s, "alpha" | "beta") { "deg" } else { "deg/s" };
    af.states.iter().map(|s| format!("{s} ({})", units(s))).collect()
}

/// Names of the surface panels.
pub fn surface_names(af: &Airframe) -> Vec<String> {
    af.surfaces.iter().map(|s| format!("δ{} — {} (deg)", s.name, s.description)).collect()
}

//! Robustness campaigns (issue 14): every fault set × θ × seed × scenario ×
//! allocator × actuators × FDI of a [`spec::Spec`], run in parallel with rayon,
//! one resumable CSV row per case ([`store`]), then a summary with a heat map,
//! a histogram and a verdict table ([`summary`]).

pub mod case;
pub mod spec;
pub mod store;
pub mod summary;

use crate::airframe::Airframe;
use crate::controller::VirtualController;
use case::{Case, Context, Row};
use indicatif::{ProgressBar, ProgressStyle};
use rayon::prelude::*;
use spec::Spec;
use std::path::Path;
use std::time::Instant;

/// Shard `i` of `n`: the cases whose index ≡ i (mod n).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Shard {
    pub i: usize,
    pub n: usize,
}

impl std::str::FromStr for Shard {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let bad = || format!("--shard `{s}`: expected I/N with 0 ≤ I < N");
        let (i, n) = s.split_once('/').ok_or_else(bad)?;
        let (i, n) = (i.trim().parse().map_err(|_| bad())?, n.trim().parse().map_err(|_| bad())?);
        if n == 0 || i >= n {
            return Err(bad());
        }
        Ok(Self { i, n })
    }
}

/// What a run did.
#[derive(Debug, Clone)]
pub struct RunReport {
    /// Cases of the SPEC (of the shard).
    pub total: usize,
    /// Cases found already done in the table.
    pub skipped: usize,
    /// Cases run now.
    pub ran: usize,
    pub seconds: f64,
}

/// The cases of `spec` in `shard`.
pub fn shard_cases(spec: &Spec, af: &Airframe, shard: Option<Shard>) -> Vec<Case> {
    let all = case::cases(spec, af);
    match shard {
        Some(s) => all.into_iter().filter(|c| c.index % s.n == s.i).collect(),
        None => all,
    }
}

/// Run every case of the shard not yet in `table` and append its row.
pub fn run(
    af: &Airframe,
    ctrl: &VirtualController,
    spec: &Spec,
    table: &Path,
    shard: Option<Shard>,
    progress: bool,
) -> Result<RunReport, String> {
    let todo_all = shard_cases(spec, af, shard);
    let done = store::read_rows(table)?;
    let total = todo_all.len();
    let todo: Vec<Case> = todo_all.into_iter().filter(|c| !done.contains_key(&c.id())).collect();
    let skipped = total - todo.len();
    let out = store::Appender::open(table)?;
    let bar = if progress { ProgressBar::new(total as u64) } else { ProgressBar::hidden() };
    bar.set_style(
        ProgressStyle::with_template("{bar:40} {pos}/{len} cases, {per_sec}, ETA {eta} {msg}")
            .map_err(|e| e.to_string())?,
    );
    bar.set_position(skipped as u64);
    bar.reset_eta();
    let ctx = Context::new(af, ctrl, spec);
    let t0 = Instant::now();
    todo.par_iter().try_for_each(|c| {
        let row = ctx.run(c);
        out.append(&row)?;
        bar.inc(1);
        Ok::<(), String>(())
    })?;
    bar.finish_and_clear();
    Ok(RunReport { total, skipped, ran: todo.len(), seconds: t0.elapsed().as_secs_f64() })
}

/// The rows of every case of `spec` (all shards) from `table`, sorted by index;
/// an error names the first case missing.
pub fn complete_rows(spec: &Spec, af: &Airframe, table: &Path) -> Result<Vec<Row>, String> {
    let mut done = store::read_rows(table)?;
    let mut rows = Vec::new();
    for c in case::cases(spec, af) {
        let id = c.id();
        let row = done.remove(&id).ok_or_else(|| format!("{}: case {id} has no row yet", table.display()))?;
        rows.push(row);
    }
    Ok(rows)
}

/// The rows present in `table` of the cases of `spec`, sorted by index (a campaign still running or stopped).
pub fn present_rows(spec: &Spec, af: &Airframe, table: &Path) -> Result<Vec<Row>, String> {
    let mut done = store::peek_rows(table)?;
    Ok(case::cases(spec, af).into_iter().filter_map(|c| done.remove(&c.id())).collect())
}

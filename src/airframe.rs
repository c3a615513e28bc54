//! The airframe: plant matrices, surfaces, uncertainty structure and controller
//! gains (SPEC §1–§2), loaded from a JSON file and checked field by field.
//!
//! The file format is [`AirframeFile`]; [`Airframe`] is the validated, typed form
//! that the rest of the crate uses. The ADMIRE model of the paper ships in
//! `airframes/admire.json` and is compiled in as [`Airframe::admire`].

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The ADMIRE airframe file shipped with the crate.
pub const ADMIRE_JSON: &str = include_str!("../airframes/admire.json");

/// Why an airframe file was refused: which file, which field, what was expected.
#[derive(Debug, thiserror::Error)]
pub enum AirframeError {
    #[error("{file}: cannot read: {source}")]
    Io { file: String, source: std::io::Error },
    #[error("{file}: not a valid airframe file: {source}")]
    Parse { file: String, source: serde_json::Error },
    #[error("{file}: field `{field}`: {msg}")]
    Field { file: String, field: String, msg: String },
}

/// One control surface (SPEC §1: order, position and rate limits).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Surface {
    pub name: String,
    #[serde(default)]
    pub description: String,
    /// Lower position limit, deg.
    pub min: f64,
    /// Upper position limit, deg.
    pub max: f64,
    /// Rate limit, deg/s.
    pub rate: f64,
    /// Position a lost surface is held at, deg.
    #[serde(default)]
    pub neutral: f64,
    /// Servo bandwidth ω, rad/s: first-order lag δ̇ = ω (δ_cmd − δ) (SPEC §1;
    /// ADMIRE: 20 rad/s, the default when a file leaves it out).
    #[serde(default = "default_bandwidth")]
    pub bandwidth: f64,
}

/// ADMIRE's servo bandwidth, rad/s (SPEC §1).
pub const DEFAULT_BANDWIDTH: f64 = 20.0;

fn default_bandwidth() -> f64 {
    DEFAULT_BANDWIDTH
}

/// Structure of the effectiveness uncertainty B(Θ) = B + Σ θᵢ Bᵢ (SPEC §1).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(rename_all = "snake_case")]
pub enum Structure {
    /// Bᵢ = B ξᵢ ξᵢᵀ: each surface's column is uncertain on its own (q = m).
    PerSurface,
    /// Explicit list of Bᵢ, each of the shape of B.
    Explicit(Vec<Vec<Vec<f64>>>),
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct UncertaintyFile {
    /// Bound ρ on ‖θ‖₂.
    pub rho: f64,
    pub structure: Structure,
}

/// Controller gains and, for the record, the design that produced them.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct ControllerFile {
    /// State feedback K (3×n): d_des = K x + Kref r.
    pub k: Vec<Vec<f64>>,
    /// Feed-forward Kref (3×p).
    pub kref: Vec<Vec<f64>>,
    /// The `rftca synthesize` arguments that produced K, free text.
    #[serde(default)]
    pub design: String,
    /// Time constant τ (s) of the first-order reference prefilter r_f of each
    /// tracked output (0 or absent: references pass raw). See `controller`.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub prefilter_tau: Vec<f64>,
}

/// The airframe file as written on disk (JSON; matrices as lists of rows).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct AirframeFile {
    pub name: String,
    /// Sample time, s.
    pub ts: f64,
    pub states: Vec<String>,
    pub outputs: Vec<String>,
    pub a: Vec<Vec<f64>>,
    pub bd: Vec<Vec<f64>>,
    pub bv: Vec<Vec<f64>>,
    pub b: Vec<Vec<f64>>,
    pub c: Vec<Vec<f64>>,
    pub surfaces: Vec<Surface>,
    pub uncertainty: UncertaintyFile,
    pub controller: Option<ControllerFile>,
}

/// Validated airframe. Dimensions: n states, m surfaces, 3 moments, p outputs,
/// q uncertainty directions.
#[derive(Debug, Clone)]
pub struct Airframe {
    pub name: String,
    pub ts: f64,
    pub states: Vec<String>,
    pub outputs: Vec<String>,
    /// State matrix A (n×n).
    pub a: DMatrix<f64>,
    /// Disturbance input Bd (n×nw).
    pub bd: DMatrix<f64>,
    /// Virtual-moment input Bv (n×3), the paper's B_ddes.
    pub bv: DMatrix<f64>,
    /// Control effectiveness B (3×m).
    pub b: DMatrix<f64>,
    /// Tracked outputs y = C x (p×n).
    pub c: DMatrix<f64>,
    pub surfaces: Vec<Surface>,
    /// Uncertainty bound ρ.
    pub rho: f64,
    /// Uncertainty directions Bᵢ (each 3×m).
    pub b_unc: Vec<DMatrix<f64>>,
    pub structure: Structure,
    /// Controller gains, if the file carries them.
    pub k: Option<DMatrix<f64>>,
    pub kref: Option<DMatrix<f64>>,
    pub design: String,
    /// Reference prefilter time constants τ (s), one per tracked output (empty: none).
    pub prefilter_tau: Vec<f64>,
}

struct Checker<'a> {
    file: &'a str,
}

impl Checker<'_> {
    fn err(&self, field: &str, msg: impl Into<String>) -> AirframeError {
        AirframeError::Field { file: self.file.to_string(), field: field.to_string(), msg: msg.into() }
    }

    fn matrix(
        &self,
        field: &str,
        rows: &[Vec<f64>],
        nr: usize,
        nc: Option<usize>,
    ) -> Result<DMatrix<f64>, AirframeError> {
        if rows.len() != nr {
            return Err(self.err(field, format!("expected {nr} rows, found {}", rows.len())));
        }
        let nc = nc.unwrap_or_else(|| rows.first().map_or(0, Vec::len));
        if nc == 0 {
            return Err(self.err(field, "has no columns"));
        }
        for (i, r) in rows.iter().enumerate() {
            if r.len() != nc {
                return Err(
                    self.err(field, format!("row {} has {} entries, expected {nc} (shape {nr}×{nc})", i + 1, r.len()))
                );
            }
            if let Some(j) = r.iter().position(|v| !v.is_finite()) {
                return Err(self.err(field, format!("entry ({}, {}) is not finite", i + 1, j + 1)));
            }
        }
        Ok(DMatrix::from_fn(nr, nc, |i, j| rows[i][j]))
    }
}

impl Airframe {
    /// The ADMIRE airframe shipped with the crate.
    pub fn admire() -> Self {
        Self::from_json(ADMIRE_JSON, "airframes/admire.json")
            .expect("the shipped airframe file is valid (checked by the tests)")
    }

    /// Load and check an airframe file.
    pub fn load(path: &Path) -> Result<Self, AirframeError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|source| AirframeError::Io { file: file.clone(), source })?;
        Self::from_json(&text, &file)
    }

    /// The shipped default when `path` is `None`.
    pub fn load_or_default(path: Option<&Path>) -> Result<Self, AirframeError> {
        path.map_or_else(|| Ok(Self::admire()), Self::load)
    }

    /// Parse and check; `file` names the source in error messages.
    pub fn from_json(text: &str, file: &str) -> Result<Self, AirframeError> {
        let raw: AirframeFile =
            serde_json::from_str(text).map_err(|source| AirframeError::Parse { file: file.to_string(), source })?;
        Self::from_file(raw, file)
    }

    /// Check every dimension and value of a parsed file.
    pub fn from_file(raw: AirframeFile, file: &str) -> Result<Self, AirframeError> {
        let ck = Checker { file };
        if !(raw.ts.is_finite() && raw.ts > 0.0) {
            return Err(ck.err("ts", format!("must be a positive number of seconds, found {}", raw.ts)));
        }
        let n = raw.states.len();
        if n == 0 {
            return Err(ck.err("states", "must name at least one state"));
        }
        let p = raw.outputs.len();
        let m = raw.surfaces.len();
        if m == 0 {
            return Err(ck.err("surfaces", "must list at least one surface"));
        }
        let a = ck.matrix("a", &raw.a, n, Some(n))?;
        let bd = ck.matrix("bd", &raw.bd, n, None)?;
        let bv = ck.matrix("bv", &raw.bv, n, Some(3))?;
        let b = ck.matrix("b", &raw.b, 3, Some(m))?;
        let c = ck.matrix("c", &raw.c, p, Some(n))?;
        if p != 3 {
            return Err(ck.err("outputs", format!("expected 3 tracked outputs (one per moment), found {p}")));
        }
        for (i, s) in raw.surfaces.iter().enumerate() {
            let f = format!("surfaces[{i}] ({})", s.name);
            let vals = [s.min, s.max, s.rate, s.neutral];
            if vals.iter().any(|v| !v.is_finite()) {
                return Err(ck.err(&f, "min, max, rate and neutral must be finite numbers"));
            }
            if s.min >= s.max {
                return Err(ck.err(&f, format!("min {} must be below max {}", s.min, s.max)));
            }
            if s.rate <= 0.0 {
                return Err(ck.err(&f, format!("rate {} must be positive", s.rate)));
            }
            if s.neutral < s.min || s.neutral > s.max {
                return Err(ck.err(&f, format!("neutral {} lies outside [{}, {}]", s.neutral, s.min, s.max)));
            }
            if !(s.bandwidth.is_finite() && s.bandwidth > 0.0) {
                return Err(ck.err(&f, format!("bandwidth {} must be a finite number of rad/s > 0", s.bandwidth)));
            }
        }
        let rho = raw.uncertainty.rho;
        // Bounded as every request's ρ is (allocation::MAX_MAGNITUDE), so the default ρ is one they accept.
        if !(rho.is_finite() && (0.0..=crate::allocation::MAX_MAGNITUDE).contains(&rho)) {
            let max = crate::allocation::MAX_MAGNITUDE;
            return Err(ck.err("uncertainty.rho", format!("must be a finite number in [0, {max:e}], found {rho}")));
        }
        let b_unc = match &raw.uncertainty.structure {
            Structure::PerSurface => per_surface_directions(&b),
            Structure::Explicit(list) => {
                if list.is_empty() {
                    return Err(ck.err("uncertainty.structure.explicit", "must list at least one Bᵢ"));
                }
                list.iter()
                    .enumerate()
                    .map(|(i, bi)| ck.matrix(&format!("uncertainty.structure.explicit[{i}]"), bi, 3, Some(m)))
                    .collect::<Result<Vec<_>, _>>()?
            }
        };
        let (k, kref, design, prefilter_tau) = match &raw.controller {
            None => (None, None, String::new(), Vec::new()),
            Some(cf) => {
                if !(cf.prefilter_tau.is_empty() || cf.prefilter_tau.len() == p) {
                    return Err(ck.err(
                        "controller.prefilter_tau",
                        format!("has {} entries, expected {p} (one per tracked output)", cf.prefilter_tau.len()),
                    ));
                }
                if let Some(t) = cf.prefilter_tau.iter().find(|t| !(t.is_finite() && **t >= 0.0)) {
                    return Err(ck.err("controller.prefilter_tau", format!("{t} must be a finite time ≥ 0 s")));
                }
                (
                    Some(ck.matrix("controller.k", &cf.k, 3, Some(n))?),
                    Some(ck.matrix("controller.kref", &cf.kref, 3, Some(p))?),
                    cf.design.clone(),
                    cf.prefilter_tau.clone(),
                )
            }
        };
        Ok(Self {
            name: raw.name,
            ts: raw.ts,
            states: raw.states,
            outputs: raw.outputs,
            a,
            bd,
            bv,
            b,
            c,
            surfaces: raw.surfaces,
            rho,
            b_unc,
            structure: raw.uncertainty.structure,
            k,
            kref,
            design,
            prefilter_tau,
        })
    }

    /// Back to the file form (used to write synthesized gains).
    pub fn to_file(&self) -> AirframeFile {
        let rows = |m: &DMatrix<f64>| -> Vec<Vec<f64>> {
            (0..m.nrows()).map(|i| m.row(i).iter().copied().collect()).collect()
        };
        AirframeFile {
            name: self.name.clone(),
            ts: self.ts,
            states: self.states.clone(),
            outputs: self.outputs.clone(),
            a: rows(&self.a),
            bd: rows(&self.bd),
            bv: rows(&self.bv),
            b: rows(&self.b),
            c: rows(&self.c),
            surfaces: self.surfaces.clone(),
            uncertainty: UncertaintyFile { rho: self.rho, structure: self.structure.clone() },
            controller: match (&self.k, &self.kref) {
                (Some(k), Some(kref)) => Some(ControllerFile {
                    k: rows(k),
                    kref: rows(kref),
                    design: self.design.clone(),
                    prefilter_tau: self.prefilter_tau.clone(),
                }),
                _ => None,
            },
        }
    }

    /// Number of states n.
    pub fn n_states(&self) -> usize {
        self.a.nrows()
    }

    /// Number of surfaces m.
    pub fn n_surfaces(&self) -> usize {
        self.b.ncols()
    }

    pub fn u_min(&self) -> DVector<f64> {
        DVector::from_iterator(self.n_surfaces(), self.surfaces.iter().map(|s| s.min))
    }

    pub fn u_max(&self) -> DVector<f64> {
        DVector::from_iterator(self.n_surfaces(), self.surfaces.iter().map(|s| s.max))
    }

    pub fn u_neutral(&self) -> DVector<f64> {
        DVector::from_iterator(self.n_surfaces(), self.surfaces.iter().map(|s| s.neutral))
    }

    pub fn rate(&self) -> DVector<f64> {
        DVector::from_iterator(self.n_surfaces(), self.surfaces.iter().map(|s| s.rate))
    }

    /// Servo bandwidths ω (rad/s).
    pub fn bandwidth(&self) -> DVector<f64> {
        DVector::from_iterator(self.n_surfaces(), self.surfaces.iter().map(|s| s.bandwidth))
    }

    /// Full input matrix B̄ = Bv·B (n×m).
    pub fn b_bar(&self) -> DMatrix<f64> {
        &self.bv * &self.b
    }

    /// B(Θ) = B + Σ θᵢ Bᵢ (SPEC §1).
    pub fn b_theta(&self, theta: &[f64]) -> DMatrix<f64> {
        let mut bt = self.b.clone();
        for (bi, &t) in self.b_unc.iter().zip(theta) {
            bt += bi * t;
        }
        bt
    }
}

/// Bᵢ = B ξᵢ ξᵢᵀ: column i of B alone.
pub fn per_surface_directions(b: &DMatrix<f64>) -> Vec<DMatrix<f64>> {
    (0..b.ncols())
        .map(|i| {
            let mut bi = DMatrix::zeros(b.nrows(), b.ncols());
            bi.set_column(i, &b.column(i));
            bi
        })
        .collect()
}

impl AirframeFile {
    /// JSON with each matrix row on one line, as the shipped file is written.
    pub fn to_json(&self) -> String {
        let v = serde_json::to_value(self).expect("an airframe file is plain data");
        let mut out = String::new();
        write_compact(&v, 0, &mut out);
        out.push('\n');
        out
    }
}

/// Pretty-print JSON, keeping arrays of scalars and objects of scalars on one line.
fn write_compact(v: &serde_json::Value, indent: usize, out: &mut String) {
    use serde_json::Value;
    let flat = |v: &Value| match v {
        Value::Array(a) => a.iter().all(|x| !x.is_array() && !x.is_object()),
        Value::Object(o) => o.values().all(|x| !x.is_array() && !x.is_object()),
        _ => true,
    };
    let pad = "  ".repeat(indent + 1);
    match v {
        _ if flat(v) => out.push_str(&serde_json::to_string(v).unwrap_or_default()),
        Value::Array(a) => {
            out.push_str("[\n");
            for (i, x) in a.iter().enumerate() {
                out.push_str(&pad);
                write_compact(x, indent + 1, out);
                out.push_str(if i + 1 < a.len() { ",\n" } else { "\n" });
            }
            out.push_str(&"  ".repeat(indent));
            out.push(']');
        }
        Value::Object(o) => {
            out.push_str("{\n");
            for (i, (k, x)) in o.iter().enumerate() {
                out.push_str(&pad);
                out.push_str(&serde_json::to_string(k).unwrap_or_default());
                out.push_str(": ");
                write_compact(x, indent + 1, out);
                out.push_str(if i + 1 < o.len() { ",\n" } else { "\n" });
            }
            out.push_str(&"  ".repeat(indent));
            out.push('}');
        }
        _ => unreachable!("scalars are flat"),
    }
}

//! The campaign SPEC (issue 14): a TOML or JSON file naming the fault sets, the
//! θ samples, the seeds, scenarios, allocators, actuators, FDI on/off and the
//! pass criteria. Unknown fields are refused by serde (`deny_unknown_fields`);
//! [`Spec::validate`] refuses values out of range, naming the field.

use crate::airframe::Airframe;
use crate::allocation::Method;
use crate::simulation::scenario::Scenario;
use serde::{Deserialize, Serialize};
use std::path::Path;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Spec {
    /// Campaign name (the default output folder is out/campaign/NAME).
    pub name: String,
    /// Duration of each run, s.
    #[serde(default = "default_duration")]
    pub duration: f64,
    /// ρ: radius of the θ sphere and the allocator's bound (default: the airframe's).
    #[serde(default)]
    pub rho: Option<f64>,
    /// Disturbance variance.
    #[serde(default = "default_w_variance")]
    pub w_variance: f64,
    /// Disturbance seeds.
    pub seeds: Vec<u64>,
    pub scenarios: Vec<Scenario>,
    pub allocators: Vec<Method>,
    #[serde(default = "default_actuators")]
    pub actuators: Vec<Actuators>,
    /// FDI off (false: the allocator is told the truth) and/or on (issue 11's estimator).
    #[serde(default = "default_fdi")]
    pub fdi: Vec<bool>,
    pub faults: FaultSpec,
    pub theta: ThetaSpec,
    pub criteria: Criteria,
}

/// Physical (servo lag, rate limits) or the paper's ideal actuators.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Actuators {
    Physical,
    Ideal,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FaultSpec {
    /// Onset times, s (every fault set is run at each).
    #[serde(default = "default_onsets")]
    pub onsets: Vec<f64>,
    /// Every surface lost alone.
    #[serde(default)]
    pub single_losses: bool,
    /// Every pair of surfaces lost together.
    #[serde(default)]
    pub pairs: bool,
    /// Partial damage: a surface keeps effectiveness `eff` (each level one fault set).
    #[serde(default)]
    pub damage: Vec<Damage>,
    /// A surface stuck at `deg`.
    #[serde(default)]
    pub stuck: Vec<Stuck>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Damage {
    /// Surface, 1-based (as `rftca simulate --stuck`).
    pub surface: usize,
    pub eff: Vec<f64>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Stuck {
    /// Surface, 1-based.
    pub surface: usize,
    pub deg: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ThetaSpec {
    /// θ = 0.
    #[serde(default = "yes")]
    pub nominal: bool,
    /// Samples uniform on the sphere ‖θ‖ = ρ.
    #[serde(default)]
    pub sphere: usize,
    /// Samples uniform inside the ball ‖θ‖ ≤ ρ.
    #[serde(default)]
    pub inside: usize,
    /// The worst-case θ named by the allocator's certificate (per case).
    #[serde(default)]
    pub worst: bool,
    /// Seed of the θ samples.
    #[serde(default)]
    pub seed: u64,
}

/// Pass criteria: a case passes when every one holds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Criteria {
    /// Largest RMS tracking error ratio faulty / fault-free over α, β, p.
    pub max_rms_ratio: f64,
    /// Departure: |α| (deg) beyond this bound at any sample.
    pub alpha_bound: f64,
    /// Departure: |β| (deg) beyond this bound at any sample.
    pub beta_bound: f64,
    /// Largest time (s) with any working surface at a position limit.
    pub max_saturation_s: f64,
    /// Largest worst-case λ (optional).
    #[serde(default)]
    pub max_lambda: Option<f64>,
}

fn default_duration() -> f64 {
    50.0
}
fn default_w_variance() -> f64 {
    0.3
}
fn default_actuators() -> Vec<Actuators> {
    vec![Actuators::Physical]
}
fn default_fdi() -> Vec<bool> {
    vec![false]
}
fn default_onsets() -> Vec<f64> {
    vec![6.5]
}
fn yes() -> bool {
    true
}

impl Spec {
    /// Read a SPEC from a `.toml` or `.json` file and validate it against the airframe.
    pub fn load(path: &Path, af: &Airframe) -> Result<Self, String> {
        let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
        let json = path.extension().is_some_and(|e| e.eq_ignore_ascii_case("json"));
        let spec = Self::parse(&text, json).map_err(|e| format!("{}: {e}", path.display()))?;
        spec.validate(af).map_err(|e| format!("{}: {e}", path.display()))?;
        Ok(spec)
    }

    /// Parse TOML (or JSON when `json`); serde's messages name the field.
    pub fn parse(text: &str, json: bool) -> Result<Self, String> {
        if json {
            serde_json::from_str(text).map_err(|e| e.to_string())
        } else {
            toml::from_str(text).map_err(|e| e.to_string())
        }
    }

    /// ρ of the campaign.
    pub fn rho(&self, af: &Airframe) -> f64 {
        self.rho.unwrap_or(af.rho)
    }

    /// Range checks, each message naming its field.
    pub fn validate(&self, af: &Airframe) -> Result<(), String> {
        let m = af.n_surfaces();
        let positive = |field: &str, v: f64| {
            if v.is_finite() && v > 0.0 { Ok(()) } else { Err(format!("`{field}` = {v} must be a positive number")) }
        };
        let nonempty = |field: &str, n: usize| if n > 0 { Ok(()) } else { Err(format!("`{field}` must not be empty")) };
        let surface = |field: String, i: usize| {
            if (1..=m).contains(&i) { Ok(()) } else { Err(format!("`{field}` = {i} is not a surface (1..{m})")) }
        };
        positive("duration", self.duration)?;
        if let Some(rho) = self.rho {
            positive("rho", rho)?;
        }
        if !(self.w_variance.is_finite() && self.w_variance >= 0.0) {
            return Err(format!("`w_variance` = {} must be ≥ 0", self.w_variance));
        }
        nonempty("seeds", self.seeds.len())?;
        nonempty("scenarios", self.scenarios.len())?;
        nonempty("allocators", self.allocators.len())?;
        nonempty("actuators", self.actuators.len())?;
        nonempty("fdi", self.fdi.len())?;
        nonempty("faults.onsets", self.faults.onsets.len())?;
        for (k, &t) in self.faults.onsets.iter().enumerate() {
            if !(t.is_finite() && t >= 0.0 && t < self.duration) {
                return Err(format!("`faults.onsets[{k}]` = {t} must be in [0, duration = {})", self.duration));
            }
        }
        for (k, d) in self.faults.damage.iter().enumerate() {
            surface(format!("faults.damage[{k}].surface"), d.surface)?;
            nonempty(&format!("faults.damage[{k}].eff"), d.eff.len())?;
            for (j, &e) in d.eff.iter().enumerate() {
                if !(0.0..=1.0).contains(&e) {
                    return Err(format!("`faults.damage[{k}].eff[{j}]` = {e} must be in [0, 1]"));
                }
            }
        }
        for (k, s) in self.faults.stuck.iter().enumerate() {
            surface(format!("faults.stuck[{k}].surface"), s.surface)?;
            let sf = &af.surfaces[s.surface - 1];
            if !(s.deg >= sf.min && s.deg <= sf.max) {
                return Err(format!(
                    "`faults.stuck[{k}].deg` = {} is outside surface {}'s limits [{}, {}]",
                    s.deg, sf.name, sf.min, sf.max
                ));
            }
        }
        let f = &self.faults;
        if !f.single_losses && !f.pairs && f.damage.is_empty() && f.stuck.is_empty() {
            return Err("`faults` names no fault set (single_losses, pairs, damage or stuck)".into());
        }
        let t = &self.theta;
        if !t.nominal && t.sphere == 0 && t.inside == 0 && !t.worst {
            return Err("`theta` names no sample (nominal, sphere, inside or worst)".into());
        }
        let c = &self.criteria;
        positive("criteria.max_rms_ratio", c.max_rms_ratio)?;
        positive("criteria.alpha_bound", c.alpha_bound)?;
        positive("criteria.beta_bound", c.beta_bound)?;
        if !(c.max_saturation_s.is_finite() && c.max_saturation_s >= 0.0) {
            return Err(format!("`criteria.max_saturation_s` = {} must be ≥ 0", c.max_saturation_s));
        }
        if let Some(l) = c.max_lambda {
            positive("criteria.max_lambda", l)?;
        }
        Ok(())
    }
}

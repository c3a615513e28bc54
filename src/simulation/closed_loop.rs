//! The closed loop of SPEC §4 `rftca simulate`: at each sample k the plant
//! gives x(k) and the true effectiveness, the controller computes
//! d_des(k) = K x(k) + Kref r(k), the allocator gives u(k), and the plant moves
//! to x(k+1) = A x(k) + Bv B(Θ) W(k) δ(k+1) + Bd w(k), δ the surface positions
//! after the actuators ([`super::actuators`]) have followed u(k) for a sample.
//! Physical actuators (servo lag, rate and position limits, and the allocator's
//! rate window) by default; [`SimConfig::paper_ideal`] is the paper's mode.

use super::actuators::ActuatorModel;
use super::faults::{FaultCase, SurfaceFault};
use super::plant::Plant;
use super::scenario::Scenario;
use crate::airframe::Airframe;
use crate::allocation::{Method, Status};
use crate::controller::VirtualController;
use crate::fdi::FdiConfig;
use crate::flight_control::FlightControl;
use nalgebra::DVector;
use serde::Serialize;

#[derive(Debug, Clone, Serialize)]
pub struct SimConfig {
    pub case: FaultCase,
    pub method: Method,
    /// Give the allocator the true effectiveness (an ideal fault detector);
    /// false: the allocator keeps assuming W = I.
    pub reconfigure: bool,
    pub seed: u64,
    pub duration: f64,
    /// The references followed.
    pub scenario: Scenario,
    /// The actuators: servo lag and rate limits in the plant (position limits
    /// always); `rate_limits` also gives the allocator the window u_prev ± rate·Ts.
    pub actuators: ActuatorModel,
    /// True uncertainty θ (q entries).
    pub theta: Vec<f64>,
    pub w_variance: f64,
    /// ρ given to the allocator.
    pub rho: f64,
    /// On-board fault detection (issue 11): the allocator gets the estimate,
    /// not the truth (`reconfigure` is then ignored).
    pub fdi: Option<FdiConfig>,
    /// An extra single-surface fault (partial loss or stuck), on top of `case`.
    pub surface_fault: Option<SurfaceFault>,
    /// More surface faults on other surfaces (issue 14's loss pairs and damage
    /// levels), applied after `surface_fault` by the same rules.
    pub extra_faults: Vec<SurfaceFault>,
}

impl SimConfig {
    /// The "paper" scenario with physical actuators ([`ActuatorModel::PHYSICAL`]).
    pub fn paper(af: &Airframe, case: FaultCase, method: Method) -> Self {
        Self::paper_with(af, case, method, ActuatorModel::PHYSICAL)
    }

    /// The paper's reproduction mode: ideal actuators (δ = u), no rate window.
    pub fn paper_ideal(af: &Airframe, case: FaultCase, method: Method) -> Self {
        Self::paper_with(af, case, method, ActuatorModel::IDEAL)
    }

    pub fn paper_with(af: &Airframe, case: FaultCase, method: Method, actuators: ActuatorModel) -> Self {
        Self {
            case,
            method,
            reconfigure: true,
            seed: 1,
            duration: 50.0,
            scenario: Scenario::Paper,
            actuators,
            theta: vec![0.0; af.b_unc.len()],
            w_variance: 0.3,
            rho: af.rho,
            fdi: None,
            surface_fault: None,
            extra_faults: Vec::new(),
        }
    }
}

/// Every signal at one sample.
#[derive(Debug, Clone, Serialize)]
pub struct Sample {
    pub t: f64,
    pub x: Vec<f64>,
    pub r: Vec<f64>,
    pub d_des: Vec<f64>,
    /// Command u(k).
    pub u: Vec<f64>,
    /// Surface positions δ(k) at t_k (neutral at k = 0; δ(k+1) follows u(k)).
    /// Empty when read from a CSV without the `delta_*` columns.
    pub delta: Vec<f64>,
    pub eff: Vec<f64>,
    /// The estimator's effectiveness per surface (empty without FDI).
    pub eff_hat: Vec<f64>,
    /// Bit i: surface i declared faulty (0 without FDI).
    pub fault_flags: u32,
    pub lambda: f64,
    pub status: Status,
    pub iterations: u32,
    pub solve_us: f64,
}

#[derive(Debug, Clone)]
pub struct Trajectory {
    pub config: SimConfig,
    pub samples: Vec<Sample>,
}

/// Summary figures of one run.
#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    pub label: String,
    /// RMS of y − r for α, β, p.
    pub rms: [f64; 3],
    /// max |uᵢ| per surface.
    pub max_abs_u: Vec<f64>,
    /// Largest commanded rate per surface, max |u(k) − u(k−1)| / Ts (deg/s), from
    /// u(−1) = neutral.
    pub max_rate: Vec<f64>,
    pub worst_lambda: f64,
    pub median_solve_us: f64,
    pub fallbacks: usize,
}

pub fn run(af: &Airframe, ctrl: &VirtualController, cfg: &SimConfig) -> Result<Trajectory, String> {
    if !(cfg.duration.is_finite() && cfg.duration > 0.0) {
        return Err(format!("duration {} must be a positive number of seconds", cfg.duration));
    }
    let mut plant = Plant::with_actuators(af, &cfg.theta, cfg.w_variance, cfg.seed, cfg.actuators)?;
    let mut fc = FlightControl::new(af, ctrl.clone(), cfg.method);
    fc.rho = cfg.rho;
    fc.rate_limits = cfg.actuators.rate_limits;
    if let Some(f) = &cfg.fdi {
        let mut f = f.clone();
        f.actuators = cfg.actuators;
        fc.enable_fdi(f);
    }
    let none: Vec<Option<f64>> = vec![None; af.n_surfaces()];
    let m = af.n_surfaces();
    let steps = (cfg.duration / af.ts).round() as u64;
    if let Some(f) = cfg.surface_fault.iter().chain(&cfg.extra_faults).find(|f| f.surface >= m) {
        return Err(format!("surface fault on surface index {} (0-based): the airframe has {m}", f.surface));
    }
    let faults = || cfg.surface_fault.iter().chain(&cfg.extra_faults).copied();
    let mut samples = Vec::with_capacity(steps as usize + 1);
    for k in 0..=steps {
        let t = k as f64 * af.ts;
        let mut eff_true = DVector::from_vec(cfg.case.effectiveness(k, af.ts, m));
        let mut stuck_offset: Option<DVector<f64>> = None;
        for sf in faults().filter(|f| f.active(k, af.ts)) {
            eff_true[sf.surface] = sf.eff;
            if let Some(at) = sf.stuck_at {
                plant.actuators.set_stuck(sf.surface, Some(at));
                // Told (reconfigure): the stuck surface's moment is known.
                eff_true[sf.surface] = 0.0;
                let off = af.b.column(sf.surface) * (sf.eff * at);
                stuck_offset = Some(match stuck_offset {
                    Some(o) => o + off,
                    None => off,
                });
            }
        }
        let r = DVector::from_row_slice(&cfg.scenario.reference(t));
        let out = if cfg.fdi.is_some() {
            fc.step_fdi(&plant.x, &r, &none, None)
        } else {
            let eff_used = if cfg.reconfigure { eff_true.clone() } else { DVector::from_element(m, 1.0) };
            let off = if cfg.reconfigure { stuck_offset.as_ref() } else { None };
            fc.step_with_offset(&plant.x, &r, &eff_used, off)
        }
        .cloned() // the recorder keeps it; fc's buffer is reused next step
        .map_err(|e| format!("t = {t:.2} s: {e}"))?;
        let a = &out.allocation;
        samples.push(Sample {
            t,
            x: plant.x.iter().copied().collect(),
            r: r.iter().copied().collect(),
            d_des: out.d_des.iter().copied().collect(),
            u: a.u.iter().copied().collect(),
            delta: plant.delta().iter().copied().collect(),
            eff: eff_true.iter().copied().collect(),
            eff_hat: fc.fdi().map(|f| f.eff_hat().iter().copied().collect()).unwrap_or_default(),
            fault_flags: fc.fdi().map(|f| f.fault_flags()).unwrap_or(0),
            lambda: a.lambda,
            status: a.status,
            iterations: a.iterations,
            solve_us: a.solve_us,
        });
        if k < steps {
            // A stuck surface's effectiveness is its own (the plant applies
            // eff · δ with δ held).
            let mut eff_plant = eff_true.clone();
            for sf in faults().filter(|f| f.active(k, af.ts) && f.stuck_at.is_some()) {
                eff_plant[sf.surface] = sf.eff;
            }
            plant.step(&a.u, &eff_plant);
        }
    }
    Ok(Trajectory { config: cfg.clone(), samples })
}

impl Trajectory {
    /// Tracked outputs y = C x at each sample.
    pub fn outputs(&self, af: &Airframe) -> Vec<[f64; 3]> {
        self.samples
            .iter()
            .map(|s| {
                let y = &af.c * DVector::from_row_slice(&s.x);
                [y[0], y[1], y[2]]
            })
            .collect()
    }

    pub fn summary(&self, af: &Airframe, label: &str) -> Summary {
        let ys = self.outputs(af);
        let n = self.samples.len().max(1) as f64;
        let mut rms = [0.0; 3];
        for (s, y) in self.samples.iter().zip(&ys) {
            for j in 0..3 {
                rms[j] += (y[j] - s.r[j]).powi(2);
            }
        }
        rms.iter_mut().for_each(|v| *v = (*v / n).sqrt());
        let m = af.n_surfaces();
        let max_abs_u = (0..m).map(|i| self.samples.iter().map(|s| s.u[i].abs()).fold(0.0, f64::max)).collect();
        let mut times: Vec<f64> = self.samples.iter().map(|s| s.solve_us).collect();
        times.sort_by(f64::total_cmp);
        Summary {
            label: label.to_string(),
            rms,
            max_abs_u,
            max_rate: (0..m)
                .map(|i| {
                    let mut prev = af.surfaces[i].neutral;
                    self.samples.iter().fold(0.0, |acc: f64, s| {
                        let r = (s.u[i] - prev).abs() / af.ts;
                        prev = s.u[i];
                        acc.max(r)
                    })
                })
                .collect(),
            worst_lambda: self.samples.iter().map(|s| s.lambda).fold(0.0, f64::max),
            median_solve_us: times.get(times.len() / 2).copied().unwrap_or(0.0),
            fallbacks: self.samples.iter().filter(|s| s.status == Status::Fallback).count(),
        }
    }

    /// Read back a CSV written by [`Trajectory::to_csv`] (or by any tool that
    /// writes the same columns, such as the FMU co-simulation script).
    pub fn from_csv(af: &Airframe, config: SimConfig, text: &str) -> Result<Self, String> {
        let mut lines = text.lines();
        let head: Vec<&str> = lines.next().ok_or("empty CSV")?.split(',').collect();
        let col = |name: &str| head.iter().position(|h| *h == name).ok_or(format!("CSV lacks the column `{name}`"));
        let cols = |names: Vec<String>| names.iter().map(|n| col(n)).collect::<Result<Vec<_>, _>>();
        let t = col("t")?;
        let x = cols(af.states.clone())?;
        let r = cols(af.outputs.iter().map(|o| format!("{o}_ref")).collect())?;
        let d = cols((1..=3).map(|i| format!("d_des{i}")).collect())?;
        let u = cols(af.surfaces.iter().map(|s| format!("u_{}", s.name)).collect())?;
        let eff = cols(af.surfaces.iter().map(|s| format!("eff_{}", s.name)).collect())?;
        let delta = cols(af.surfaces.iter().map(|s| format!("delta_{}", s.name)).collect()).unwrap_or_default();
        let eff_hat = cols(af.surfaces.iter().map(|s| format!("eff_hat_{}", s.name)).collect()).unwrap_or_default();
        let flags = col("fault_flags").ok();
        let (lam, st, it, us) = (col("lambda")?, col("alloc_status")?, col("iterations")?, col("solve_us")?);
        let mut samples = Vec::new();
        for (n, line) in lines.enumerate() {
            let f: Vec<f64> = line
                .split(',')
                .map(|v| v.trim().parse::<f64>())
                .collect::<Result<_, _>>()
                .map_err(|e| format!("CSV line {}: {e}", n + 2))?;
            if f.len() != head.len() {
                return Err(format!("CSV line {}: {} fields, expected {}", n + 2, f.len(), head.len()));
            }
            let pick = |c: &[usize]| c.iter().map(|&i| f[i]).collect::<Vec<f64>>();
            samples.push(Sample {
                t: f[t],
                x: pick(&x),
                r: pick(&r),
                d_des: pick(&d),
                u: pick(&u),
                delta: pick(&delta),
                eff: pick(&eff),
                eff_hat: pick(&eff_hat),
                fault_flags: flags.map(|c| f[c] as u32).unwrap_or(0),
                lambda: f[lam],
                status: match f[st] as i64 {
                    0 => Status::Optimal,
                    1 => Status::Inaccurate,
                    _ => Status::Fallback,
                },
                iterations: f[it] as u32,
                solve_us: f[us],
            });
        }
        Ok(Self { config, samples })
    }

    /// CSV of every signal, one row per sample.
    pub fn to_csv(&self, af: &Airframe) -> String {
        let mut head = vec!["t".to_string()];
        head.extend(af.states.iter().cloned());
        head.extend(af.outputs.iter().map(|o| format!("{o}_ref")));
        head.extend((1..=3).map(|i| format!("d_des{i}")));
        head.extend(af.surfaces.iter().map(|s| format!("u_{}", s.name)));
        head.extend(af.surfaces.iter().map(|s| format!("eff_{}", s.name)));
        // Surface positions, when every sample has them (not so for a CSV read without them).
        let with_delta = self.samples.iter().all(|s| s.delta.len() == af.n_surfaces());
        if with_delta {
            head.extend(af.surfaces.iter().map(|s| format!("delta_{}", s.name)));
        }
        let with_fdi = !self.samples.is_empty() && self.samples.iter().all(|s| s.eff_hat.len() == af.n_surfaces());
        if with_fdi {
            head.extend(af.surfaces.iter().map(|s| format!("eff_hat_{}", s.name)));
            head.push("fault_flags".into());
        }
        head.extend(["lambda", "alloc_status", "iterations", "solve_us"].map(String::from));
        let mut out = head.join(",");
        out.push('\n');
        for s in &self.samples {
            let mut row: Vec<String> = vec![format!("{:.2}", s.t)];
            for v in s.x.iter().chain(&s.r).chain(&s.d_des).chain(&s.u).chain(&s.eff) {
                row.push(format!("{v:.17e}"));
            }
            for v in s.delta.iter().filter(|_| with_delta) {
                row.push(format!("{v:.17e}"));
            }
            if with_fdi {
                row.extend(s.eff_hat.iter().map(|v| format!("{v:.17e}")));
                row.push(s.fault_flags.to_string());
            }
            row.push(format!("{:.17e}", s.lambda));
            row.push(s.status.code().to_string());
            row.push(s.iterations.to_string());
            row.push(format!("{:.1}", s.solve_us));
            out.push_str(&row.join(","));
            out.push('\n');
        }
        out
    }
}

//! The cases of a campaign and the run of one case. A case is a pure function
//! of its parameters: the same row, bit for bit, on any thread, shard or
//! machine, and the same figures as `rftca simulate` with the matching flags.

use super::spec::{Actuators, Spec};
use crate::airframe::Airframe;
use crate::allocation::Method;
use crate::allocation::attainable::{position_generators, ray_scale};
use crate::allocation::bounds::LOST;
use crate::allocation::worst_case::{Effectiveness, squared_residual};
use crate::allocation::worst_theta::worst_theta;
use crate::controller::VirtualController;
use crate::fdi::FdiConfig;
use crate::simulation::actuators::ActuatorModel;
use crate::simulation::closed_loop::{SimConfig, Trajectory, run as run_loop};
use crate::simulation::faults::{FaultCase, SurfaceFault};
use crate::simulation::scenario::Scenario;
use nalgebra::{DVector, Vector3};
use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};
use std::collections::HashMap;
use std::sync::Mutex;

/// A set of surface faults (surfaces 1-based).
#[derive(Debug, Clone, PartialEq)]
pub enum FaultSet {
    /// The surfaces lost (effectiveness 0).
    Loss(Vec<usize>),
    /// One surface keeps effectiveness `eff`.
    Damage { surface: usize, eff: f64 },
    /// One surface stuck at `deg`.
    Stuck { surface: usize, deg: f64 },
}

impl FaultSet {
    /// The label used in ids and tables: `loss:4+6`, `damage:7@0.8`, `stuck:4@5`.
    pub fn label(&self) -> String {
        match self {
            FaultSet::Loss(s) => format!("loss:{}", s.iter().map(|i| i.to_string()).collect::<Vec<_>>().join("+")),
            FaultSet::Damage { surface, eff } => format!("damage:{surface}@{eff}"),
            FaultSet::Stuck { surface, deg } => format!("stuck:{surface}@{deg}"),
        }
    }

    /// The same faults as `rftca simulate --loss/--damage/--stuck` applies them.
    pub fn apply(&self, cfg: &mut SimConfig, onset: f64) {
        match self {
            FaultSet::Loss(s) => cfg.extra_faults.extend(s.iter().map(|&i| SurfaceFault {
                surface: i - 1,
                onset,
                eff: 0.0,
                stuck_at: None,
            })),
            FaultSet::Damage { surface, eff } => {
                cfg.extra_faults.push(SurfaceFault { surface: surface - 1, onset, eff: *eff, stuck_at: None })
            }
            FaultSet::Stuck { surface, deg } => {
                cfg.surface_fault = Some(SurfaceFault { surface: surface - 1, onset, eff: 1.0, stuck_at: Some(*deg) })
            }
        }
    }
}

/// Which θ a case uses.
#[derive(Debug, Clone, PartialEq)]
pub enum ThetaKind {
    Nominal,
    /// The k-th sample on the sphere ‖θ‖ = ρ.
    Sphere(usize, Vec<f64>),
    /// The k-th sample inside the ball.
    Inside(usize, Vec<f64>),
    /// The allocator's certified worst case (found per case).
    Worst,
}

impl ThetaKind {
    pub fn label(&self) -> String {
        match self {
            ThetaKind::Nominal => "nominal".into(),
            ThetaKind::Sphere(k, _) => format!("sphere{k:02}"),
            ThetaKind::Inside(k, _) => format!("inside{k:02}"),
            ThetaKind::Worst => "worst".into(),
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct Case {
    /// Position in the enumeration ([`cases`]): the shard key and the sort key of the table.
    pub index: usize,
    pub fault: FaultSet,
    pub onset: f64,
    pub scenario: Scenario,
    pub method: Method,
    pub actuators: Actuators,
    pub fdi: bool,
    pub seed: u64,
    pub theta: ThetaKind,
}

impl Case {
    /// A stable, readable id naming every parameter.
    pub fn id(&self) -> String {
        format!(
            "{}|t{}|{}|{}|{}|{}|s{}|{}",
            self.fault.label(),
            self.onset,
            self.scenario.name(),
            self.method,
            actuators_name(self.actuators),
            if self.fdi { "fdi" } else { "told" },
            self.seed,
            self.theta.label()
        )
    }
}

fn actuators_name(a: Actuators) -> &'static str {
    match a {
        Actuators::Physical => "physical",
        Actuators::Ideal => "ideal",
    }
}

/// The fault sets of a SPEC, in order: singles, pairs, damage levels, stuck.
pub fn fault_sets(spec: &Spec, m: usize) -> Vec<FaultSet> {
    let f = &spec.faults;
    let mut out = Vec::new();
    if f.single_losses {
        out.extend((1..=m).map(|i| FaultSet::Loss(vec![i])));
    }
    if f.pairs {
        for i in 1..=m {
            out.extend((i + 1..=m).map(|j| FaultSet::Loss(vec![i, j])));
        }
    }
    for d in &f.damage {
        out.extend(d.eff.iter().map(|&eff| FaultSet::Damage { surface: d.surface, eff }));
    }
    out.extend(f.stuck.iter().map(|s| FaultSet::Stuck { surface: s.surface, deg: s.deg }));
    out
}

/// θ samples: `sphere` on ‖θ‖ = ρ then `inside` in the ball, from a ChaCha8
/// stream seeded by `theta.seed` (Gaussian directions, Muller 1959; radius
/// ρ·U^{1/q} inside, which is uniform in the ball).
pub fn theta_kinds(spec: &Spec, af: &Airframe) -> Vec<ThetaKind> {
    let q = af.b_unc.len();
    let rho = spec.rho(af);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(spec.theta.seed);
    let direction = |rng: &mut rand_chacha::ChaCha8Rng| {
        let g: Vec<f64> = (0..q).map(|_| StandardNormal.sample(rng)).collect();
        let n = g.iter().map(|v| v * v).sum::<f64>().sqrt();
        g.into_iter().map(|v| v / n).collect::<Vec<f64>>()
    };
    let mut out = Vec::new();
    if spec.theta.nominal {
        out.push(ThetaKind::Nominal);
    }
    for k in 0..spec.theta.sphere {
        out.push(ThetaKind::Sphere(k, direction(&mut rng).into_iter().map(|v| v * rho).collect()));
    }
    for k in 0..spec.theta.inside {
        let dir = direction(&mut rng);
        let u: f64 = rand::RngExt::random(&mut rng);
        let r = rho * u.powf(1.0 / q as f64);
        out.push(ThetaKind::Inside(k, dir.into_iter().map(|v| v * r).collect()));
    }
    if spec.theta.worst {
        out.push(ThetaKind::Worst);
    }
    out
}

/// Every case of a SPEC; the fault set varies fastest.
pub fn cases(spec: &Spec, af: &Airframe) -> Vec<Case> {
    let faults = fault_sets(spec, af.n_surfaces());
    let thetas = theta_kinds(spec, af);
    let mut out = Vec::new();
    for &scenario in &spec.scenarios {
        for &method in &spec.allocators {
            for &actuators in &spec.actuators {
                for &fdi in &spec.fdi {
                    for &seed in &spec.seeds {
                        for theta in &thetas {
                            for &onset in &spec.faults.onsets {
                                for fault in &faults {
                                    out.push(Case {
                                        index: out.len(),
                                        fault: fault.clone(),
                                        onset,
                                        scenario,
                                        method,
                                        actuators,
                                        fdi,
                                        seed,
                                        theta: theta.clone(),
                                    });
                                }
                            }
                        }
                    }
                }
            }
        }
    }
    out
}

/// One row of the campaign table.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Row {
    pub index: usize,
    pub id: String,
    pub fault: String,
    pub onset: f64,
    pub scenario: String,
    pub allocator: String,
    pub actuators: String,
    pub fdi: bool,
    pub seed: u64,
    pub theta_kind: String,
    /// θ used, `;`-separated, shortest round-trip decimals.
    pub theta: String,
    pub rms_alpha: f64,
    pub rms_beta: f64,
    pub rms_p: f64,
    pub free_rms_alpha: f64,
    pub free_rms_beta: f64,
    pub free_rms_p: f64,
    /// max over α, β, p of RMS faulty / RMS fault-free (same θ, seed, scenario, allocator).
    pub rms_ratio: f64,
    pub max_abs_alpha: f64,
    pub max_abs_beta: f64,
    pub departed: bool,
    /// Time (s) with any working surface at a position limit.
    pub saturation_s: f64,
    pub worst_lambda: f64,
    pub fallbacks: usize,
    /// Time (s) with d_des outside the attainable moment set of the working surfaces.
    pub ams_outside_s: f64,
    pub pass: bool,
    /// Why the run could not complete (empty when it did).
    pub error: String,
}

/// What a fault-free run depends on: scenario, allocator, actuators, FDI, seed, θ (bits).
type FreeKey = (Scenario, Method, Actuators, bool, u64, Vec<u64>);

/// Shared by all cases: the airframe, its controller, the SPEC, and the RMS of
/// the fault-free runs already done (a fault-free run is a pure function of
/// its `FreeKey`, so sharing it between the fault sets changes no bit).
pub struct Context<'a> {
    pub af: &'a Airframe,
    pub ctrl: &'a VirtualController,
    pub spec: &'a Spec,
    free: Mutex<HashMap<FreeKey, [f64; 3]>>,
}

impl<'a> Context<'a> {
    pub fn new(af: &'a Airframe, ctrl: &'a VirtualController, spec: &'a Spec) -> Self {
        Self { af, ctrl, spec, free: Mutex::new(HashMap::new()) }
    }

    /// RMS of the fault-free run of `case` with θ = `theta`.
    fn free_rms(&self, case: &Case, theta: &[f64]) -> Result<[f64; 3], String> {
        let key = (
            case.scenario,
            case.method,
            case.actuators,
            case.fdi,
            case.seed,
            theta.iter().map(|v| v.to_bits()).collect(),
        );
        if let Some(r) = self.free.lock().ok().and_then(|m| m.get(&key).copied()) {
            return Ok(r);
        }
        let tr = run_loop(self.af, self.ctrl, &self.config(case, theta.to_vec(), false))?;
        let rms = tr.summary(self.af, "").rms;
        if let Ok(mut m) = self.free.lock() {
            m.insert(key, rms);
        }
        Ok(rms)
    }

    /// The closed-loop settings of a case with θ = `theta`, with or without its faults.
    pub fn config(&self, case: &Case, theta: Vec<f64>, faulty: bool) -> SimConfig {
        let act = match case.actuators {
            Actuators::Physical => ActuatorModel::PHYSICAL,
            Actuators::Ideal => ActuatorModel::IDEAL,
        };
        let mut cfg = SimConfig::paper_with(self.af, FaultCase::None, case.method, act);
        cfg.seed = case.seed;
        cfg.duration = self.spec.duration;
        cfg.scenario = case.scenario;
        cfg.w_variance = self.spec.w_variance;
        cfg.rho = self.spec.rho(self.af);
        cfg.theta = theta;
        if case.fdi {
            cfg.fdi = Some(FdiConfig::for_airframe(self.af));
        }
        if faulty {
            case.fault.apply(&mut cfg, case.onset);
        }
        cfg
    }

    /// θ of a case: the worst case is the maximiser of the certificate r²(u) at the
    /// sample of the θ = 0 run where r² is largest.
    pub fn theta_of(&self, case: &Case) -> Result<Vec<f64>, String> {
        let q = self.af.b_unc.len();
        match &case.theta {
            ThetaKind::Nominal => Ok(vec![0.0; q]),
            ThetaKind::Sphere(_, t) | ThetaKind::Inside(_, t) => Ok(t.clone()),
            ThetaKind::Worst => {
                let cfg = self.config(case, vec![0.0; q], true);
                let tr = run_loop(self.af, self.ctrl, &cfg)?;
                let e = Effectiveness::of(self.af);
                let mut best = (f64::NEG_INFINITY, vec![0.0; q]);
                for (k, s) in tr.samples.iter().enumerate() {
                    let (eff, u, d) = certified(self.af, &cfg, k, s);
                    let r2 = squared_residual(self.af, &eff, cfg.rho, &u, &d);
                    if r2 > best.0 {
                        best = (r2, worst_theta(&e, &eff, cfg.rho, &u, &d).iter().copied().collect());
                    }
                }
                Ok(best.1)
            }
        }
    }

    /// Run one case: the faulty run and its fault-free comparison with the same θ.
    pub fn run(&self, case: &Case) -> Row {
        let mut row = Row {
            index: case.index,
            id: case.id(),
            fault: case.fault.label(),
            onset: case.onset,
            scenario: case.scenario.name().into(),
            allocator: case.method.name().into(),
            actuators: actuators_name(case.actuators).into(),
            fdi: case.fdi,
            seed: case.seed,
            theta_kind: case.theta.label(),
            theta: String::new(),
            rms_alpha: f64::NAN,
            rms_beta: f64::NAN,
            rms_p: f64::NAN,
            free_rms_alpha: f64::NAN,
            free_rms_beta: f64::NAN,
            free_rms_p: f64::NAN,
            rms_ratio: f64::NAN,
            max_abs_alpha: f64::NAN,
            max_abs_beta: f64::NAN,
            departed: true,
            saturation_s: f64::NAN,
            worst_lambda: f64::NAN,
            fallbacks: 0,
            ams_outside_s: f64::NAN,
            pass: false,
            error: String::new(),
        };
        if let Err(e) = self.fill(case, &mut row) {
            row.error = e;
        }
        row
    }

    fn fill(&self, case: &Case, row: &mut Row) -> Result<(), String> {
        let theta = self.theta_of(case)?;
        row.theta = theta.iter().map(|v| v.to_string()).collect::<Vec<_>>().join(";");
        let free = self.free_rms(case, &theta)?;
        let cfg = self.config(case, theta, true);
        let tr = run_loop(self.af, self.ctrl, &cfg)?;
        let s = tr.summary(self.af, "");
        [row.rms_alpha, row.rms_beta, row.rms_p] = s.rms;
        [row.free_rms_alpha, row.free_rms_beta, row.free_rms_p] = free;
        // The same division as `rftca simulate`'s printed ratio; NaN (a non-finite run) counts as a failure.
        row.rms_ratio = (0..3)
            .map(|j| s.rms[j] / free[j])
            .fold(f64::NEG_INFINITY, |a, r| if r.is_nan() { f64::NAN } else { a.max(r) });
        let ys = tr.outputs(self.af);
        row.max_abs_alpha = ys.iter().map(|y| y[0].abs()).fold(0.0, f64::max);
        row.max_abs_beta = ys.iter().map(|y| y[1].abs()).fold(0.0, f64::max);
        let finite = ys.iter().all(|y| y.iter().all(|v| v.is_finite()));
        let c = &self.spec.criteria;
        row.departed = !finite || row.max_abs_alpha > c.alpha_bound || row.max_abs_beta > c.beta_bound;
        row.saturation_s = saturation_time(self.af, &tr);
        row.worst_lambda = s.worst_lambda;
        row.fallbacks = s.fallbacks;
        row.ams_outside_s = ams_outside_time(self.af, &cfg, &tr);
        row.pass = row.rms_ratio <= c.max_rms_ratio
            && !row.departed
            && row.saturation_s <= c.max_saturation_s
            && c.max_lambda.is_none_or(|l| row.worst_lambda <= l);
        Ok(())
    }
}

/// The effectiveness, command and demand the allocator answered at sample k:
/// the eff it used (eff_hat with FDI), u(k), and d_des(k) less the moment of a
/// stuck surface it was told of.
fn certified(
    af: &Airframe,
    cfg: &SimConfig,
    k: usize,
    s: &crate::simulation::closed_loop::Sample,
) -> (DVector<f64>, DVector<f64>, DVector<f64>) {
    let eff = DVector::from_row_slice(if s.eff_hat.len() == s.eff.len() { &s.eff_hat } else { &s.eff });
    let mut d = DVector::from_row_slice(&s.d_des);
    if cfg.fdi.is_none() {
        for sf in cfg.surface_fault.iter().chain(&cfg.extra_faults).filter(|f| f.active(k as u64, af.ts)) {
            if let Some(at) = sf.stuck_at {
                d -= af.b.column(sf.surface) * (sf.eff * at);
            }
        }
    }
    (eff, DVector::from_row_slice(&s.u), d)
}

/// Seconds during which some working surface (eff > 0) is commanded to a position limit.
fn saturation_time(af: &Airframe, tr: &Trajectory) -> f64 {
    let at_limit = |s: &crate::simulation::closed_loop::Sample| {
        af.surfaces.iter().enumerate().any(|(i, sf)| {
            let tol = 1e-6 * (sf.max - sf.min);
            s.eff[i] > LOST && (s.u[i] >= sf.max - tol || s.u[i] <= sf.min + tol)
        })
    };
    tr.samples.iter().filter(|s| at_limit(s)).count() as f64 * af.ts
}

/// Seconds during which d_des (less a told stuck surface's moment) lies outside
/// the attainable moment set of the working surfaces' position limits
/// ([`crate::allocation::attainable`], Durham 1993): no allocator can then
/// produce the demanded moment.
fn ams_outside_time(af: &Airframe, cfg: &SimConfig, tr: &Trajectory) -> f64 {
    let mut gens = Vec::with_capacity(af.n_surfaces());
    let (lo, hi, hold) = (af.u_min(), af.u_max(), af.u_neutral());
    let mut n = 0usize;
    let mut told = cfg.clone();
    told.fdi = None;
    for (k, s) in tr.samples.iter().enumerate() {
        let eff = DVector::from_row_slice(&s.eff);
        let h = position_generators(&af.b, &eff, &lo, &hi, &hold, &mut gens);
        let (_, _, d) = certified(af, &told, k, s);
        let d = Vector3::new(d[0], d[1], d[2]);
        if d.norm() > 0.0 && ray_scale(&gens, &h, &d).0.is_none_or(|sc| sc < 1.0 - 1e-9) {
            n += 1;
        }
    }
    n as f64 * af.ts
}

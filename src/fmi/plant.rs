//! The ADMIRE plant FMU `admire_plant` (SPEC §1, §4): outputs x(k) and the true
//! effectiveness at t_k and the surface positions δ(k); `doStep(t_k, Ts)` moves
//! the actuators after u(k) (servo lag, rate and position limits: parameters
//! `actuator_lag`, `rate_limits`, both true by default) and x to x(k+1).

use super::vars::admire_plant as v;
use super::{Check, Model, ModelInfo, Notes, Store, model_info};
use crate::airframe::Airframe;
use crate::simulation::actuators::ActuatorModel;
use crate::simulation::faults::FaultCase;
use crate::simulation::plant::Plant;
use nalgebra::DVector;

pub static INFO: ModelInfo = model_info!(super::vars::admire_plant);

const STATE: [u32; 5] = [v::ALPHA, v::BETA, v::P, v::Q, v::R];

pub struct PlantModel {
    af: Airframe,
    plant: Option<Plant>,
    case: FaultCase,
    /// Sample index k of the current state.
    k: u64,
}

impl Default for PlantModel {
    fn default() -> Self {
        Self::new()
    }
}

impl PlantModel {
    pub fn new() -> Self {
        Self { af: Airframe::admire(), plant: None, case: FaultCase::None, k: 0 }
    }

    fn write_outputs(&self, store: &mut Store) {
        if let Some(p) = &self.plant {
            store.set_reals(&STATE, p.x.as_slice());
            store.set_reals(&v::DELTA, p.delta().as_slice());
        }
        let eff = self.case.effectiveness(self.k, self.af.ts, self.af.n_surfaces());
        store.set_reals(&v::EFF, &eff);
    }
}

impl Model for PlantModel {
    fn info(&self) -> &'static ModelInfo {
        &INFO
    }

    fn check_real(&self, vr: u32, value: f64) -> Check<f64> {
        if !value.is_finite() {
            return Check::Reject(format!("{value} is not a finite number: the plant cannot integrate it"));
        }
        if vr == v::W_VARIANCE && value < 0.0 {
            return Check::Reject(format!("w_variance = {value} must be ≥ 0"));
        }
        Check::Accept
    }

    fn check_integer(&self, vr: u32, value: i32) -> Check<i32> {
        if vr == v::FAULT_CASE && FaultCase::from_code(value.into()).is_none() {
            return Check::Reject(format!("fault_case = {value} (expected 0 none, 1 or 2)"));
        }
        if vr == v::SEED && value < 0 {
            return Check::Reject(format!("seed = {value} must be ≥ 0"));
        }
        Check::Accept
    }

    fn initialize(&mut self, store: &mut Store) -> Result<Notes, String> {
        let theta: Vec<f64> = v::THETA.iter().map(|&vr| store.real(vr)).collect();
        let seed = u64::try_from(store.integers[v::SEED as usize]).map_err(|_| "seed must be ≥ 0")?;
        let actuators = ActuatorModel {
            lag: store.booleans[v::ACTUATOR_LAG as usize],
            rate_limits: store.booleans[v::RATE_LIMITS as usize],
        };
        let plant = Plant::with_actuators(&self.af, &theta, store.real(v::W_VARIANCE), seed, actuators)?;
        self.case =
            FaultCase::from_code(store.integers[v::FAULT_CASE as usize].into()).ok_or("fault_case out of range")?;
        self.plant = Some(plant);
        self.k = 0;
        self.write_outputs(store);
        Ok(Notes::new())
    }

    fn do_step(&mut self, store: &mut Store, _t: f64, n: u64) -> Result<Notes, String> {
        let u = store.reals_at(&v::U);
        let m = self.af.n_surfaces();
        for _ in 0..n {
            let eff = DVector::from_vec(self.case.effectiveness(self.k, self.af.ts, m));
            self.plant.as_mut().ok_or("not initialised")?.step(&u, &eff);
            self.k += 1;
        }
        self.write_outputs(store);
        Ok(Notes::new())
    }

    fn sample_time(&self, _store: &Store) -> f64 {
        self.af.ts
    }
}

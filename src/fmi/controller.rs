//! The controller + allocator FMU `rftca_controller` (SPEC §4): at each sample
//! d_des = K x + Kref r, then the allocator; `doStep(t_k, Ts)` computes u(k)
//! from the inputs set before it, so a Gauss–Seidel master reproduces the
//! native `rftca simulate` loop exactly. With `rate_limits` (default true) the
//! allocator keeps u(k) within u(k−1) ± rate·Ts, u(−1) = neutral.

use super::vars::rftca_controller as v;
use super::{Check, Model, ModelInfo, Notes, Store, model_info};
use crate::airframe::Airframe;
use crate::allocation::{MAX_MAGNITUDE, Method, Status};
use crate::controller::VirtualController;
use crate::fdi::FdiConfig;
use crate::flight_control::FlightControl;
use nalgebra::DVector;

pub static INFO: ModelInfo = model_info!(super::vars::rftca_controller);

const STATE: [u32; 5] = [v::ALPHA, v::BETA, v::P, v::Q, v::R];
const REF: [u32; 3] = [v::ALPHA_REF, v::BETA_REF, v::P_REF];

pub struct ControllerModel {
    af: Airframe,
    fc: Option<FlightControl>,
    /// The last good command, held when an input is not finite.
    u_last: DVector<f64>,
    /// x, r and eff read from the store at each step, into reused buffers (issue
    /// 12: `fmi2DoStep` makes no heap allocation; tests/python/test_fmu_allocations.py).
    x: DVector<f64>,
    r: DVector<f64>,
    eff: DVector<f64>,
}

impl Default for ControllerModel {
    fn default() -> Self {
        Self::new()
    }
}

impl ControllerModel {
    pub fn new() -> Self {
        let af = Airframe::admire();
        Self {
            u_last: af.u_neutral(),
            x: DVector::zeros(STATE.len()),
            r: DVector::zeros(REF.len()),
            eff: DVector::zeros(v::EFF.len()),
            af,
            fc: None,
        }
    }

    fn write_outputs(store: &mut Store, u: &DVector<f64>, d_des: &DVector<f64>, lambda: f64, status: Status) {
        store.set_reals(&v::U, u.as_slice());
        store.set_reals(&v::D_DES, d_des.as_slice());
        store.reals[v::LAMBDA as usize] = lambda;
        store.integers[v::ALLOC_STATUS as usize] = status.code();
    }

    /// eff_hat and fault_flags: the estimator's, or 1 and 0 with fdi off.
    fn write_fdi(store: &mut Store, fc: &FlightControl) {
        match fc.fdi() {
            Some(f) => {
                for (&vr, e) in v::EFF_HAT.iter().zip(f.eff_hat_iter()) {
                    store.reals[vr as usize] = e;
                }
                store.integers[v::FAULT_FLAGS as usize] = f.fault_flags() as i32;
            }
            None => {
                store.set_reals(&v::EFF_HAT, &[1.0; 7]);
                store.integers[v::FAULT_FLAGS as usize] = 0;
            }
        }
    }
}

impl Model for ControllerModel {
    fn info(&self) -> &'static ModelInfo {
        &INFO
    }

    fn check_real(&self, vr: u32, value: f64) -> Check<f64> {
        if v::EFF.contains(&vr) {
            if value.is_nan() {
                return Check::Reject(format!("effectiveness {value} is not a number"));
            }
            if !(0.0..=1.0).contains(&value) {
                let c = value.clamp(0.0, 1.0);
                return Check::Adjust(c, format!("effectiveness {value} lies outside [0, 1]: clamped to {c}"));
            }
        } else if vr == v::RHO && !(value.is_finite() && (0.0..=MAX_MAGNITUDE).contains(&value)) {
            // The allocator's own bound on ρ (allocation::MAX_MAGNITUDE): λ stays finite.
            return Check::Reject(format!("rho = {value} must be a finite number in [0, {MAX_MAGNITUDE:e}]"));
        } else if vr == v::TS && (value - self.af.ts).abs() > 1e-12 {
            return Check::Reject(format!(
                "Ts = {value}: the discrete-time model and the gains are designed for Ts = {} s",
                self.af.ts
            ));
        } else if !value.is_finite() && (STATE.contains(&vr) || REF.contains(&vr)) {
            return Check::Adjust(
                value,
                format!("input = {value} is not finite: the next step holds the last command (alloc_status 2)"),
            );
        }
        Check::Accept
    }

    fn check_integer(&self, vr: u32, value: i32) -> Check<i32> {
        if vr == v::ALLOCATOR && Method::from_code(value.into()).is_none() {
            return Check::Reject(format!(
                "allocator = {value} is not a method (0 rftca, 1 pinv, 2 cgi, 3 wls, 4 rlsca, 5 rftca-sdp)"
            ));
        }
        Check::Accept
    }

    fn initialize(&mut self, store: &mut Store) -> Result<Notes, String> {
        let ctrl = VirtualController::from_airframe(&self.af).map_err(|e| e.to_string())?;
        let method = Method::from_code(store.integers[v::ALLOCATOR as usize].into())
            .ok_or("allocator parameter out of range")?;
        let mut fc = FlightControl::new(&self.af, ctrl, method);
        fc.rho = store.real(v::RHO);
        fc.rate_limits = store.booleans[v::RATE_LIMITS as usize];
        if store.booleans[v::FDI as usize] {
            let mut cfg = FdiConfig::for_airframe(&self.af);
            if !fc.rate_limits {
                cfg.actuators = crate::simulation::actuators::ActuatorModel::IDEAL;
            }
            fc.enable_fdi(cfg);
        }
        Self::write_fdi(store, &fc);
        self.fc = Some(fc);
        self.u_last = self.af.u_neutral();
        Self::write_outputs(store, &self.u_last, &DVector::zeros(3), 0.0, Status::Optimal);
        Ok(Notes::new())
    }

    fn do_step(&mut self, store: &mut Store, _t: f64, n: u64) -> Result<Notes, String> {
        let fc = self.fc.as_mut().ok_or("not initialised")?;
        // Tunable parameters take effect at the next step.
        let method = Method::from_code(store.integers[v::ALLOCATOR as usize].into())
            .ok_or("allocator parameter out of range")?;
        fc.set_method(method);
        fc.rho = store.real(v::RHO);
        store.reals_into(&STATE, &mut self.x);
        store.reals_into(&REF, &mut self.r);
        store.reals_into(&v::EFF, &mut self.eff);
        let (x, r, eff) = (&self.x, &self.r, &self.eff);
        let mut notes = Notes::new();
        let mut note = |text: String| {
            // One line per kind of note per step, however many samples the step runs.
            if !notes.contains(&text) {
                notes.push(text);
            }
        };
        let none = [None; 7];
        for _ in 0..n {
            let res = if fc.fdi().is_some() { fc.step_fdi(x, r, &none, None) } else { fc.step(x, r, eff) };
            match res {
                Ok(out) => {
                    let a = &out.allocation;
                    if a.status == Status::Fallback {
                        note("allocation fell back to the bounded pseudo-inverse".into());
                    }
                    self.u_last.copy_from(&a.u);
                    Self::write_outputs(store, &a.u, &out.d_des, a.lambda, a.status);
                }
                Err(e) => {
                    note(format!("{e}: holding the last command"));
                    let d = store.reals_at(&v::D_DES);
                    let lambda = store.real(v::LAMBDA);
                    Self::write_outputs(store, &self.u_last, &d, lambda, Status::Fallback);
                }
            }
            Self::write_fdi(store, fc);
        }
        Ok(notes)
    }

    fn sample_time(&self, store: &Store) -> f64 {
        store.real(v::TS)
    }
}

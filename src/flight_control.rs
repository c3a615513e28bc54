//! The controller and the allocator as one unit: what the native simulation,
//! the FMU and the gateway each call once per sample (SPEC §2–§4).

use crate::airframe::Airframe;
use crate::allocation::{Allocation, Allocator, Method, Request, RequestError, check_vector};
use crate::controller::{Prefilter, VirtualController};
use nalgebra::DVector;

/// One control update's outputs.
#[derive(Debug, Clone)]
pub struct ControlOutput {
    /// Desired moments d_des (3).
    pub d_des: DVector<f64>,
    /// The prefiltered reference r_f that d_des tracks.
    pub r_filtered: DVector<f64>,
    pub allocation: Allocation,
}

pub struct FlightControl {
    af: Airframe,
    ctrl: VirtualController,
    prefilter: Prefilter,
    allocator: Box<dyn Allocator + Send>,
    /// Uncertainty bound ρ given to the allocator.
    pub rho: f64,
    /// Pass the previous command so that the allocator respects rate limits:
    /// u(k) within u(k−1) ± rate·Ts, u(−1) = neutral (where the surfaces start).
    /// On by default; off is the paper's ideal-actuator mode.
    pub rate_limits: bool,
    u_prev: Option<DVector<f64>>,
}

impl FlightControl {
    pub fn new(af: &Airframe, ctrl: VirtualController, method: Method) -> Self {
        Self {
            allocator: method.build(af),
            rho: af.rho,
            af: af.clone(),
            prefilter: ctrl.prefilter(af.ts),
            ctrl,
            rate_limits: true,
            u_prev: Some(af.u_neutral()),
        }
    }

    pub fn airframe(&self) -> &Airframe {
        &self.af
    }

    pub fn method(&self) -> Method {
        self.allocator.method()
    }

    /// Switch the allocation method (keeps the controller and ρ).
    pub fn set_method(&mut self, method: Method) {
        if method != self.allocator.method() {
            self.allocator = method.build(&self.af);
        }
    }

    /// Forget the previous command (the rate window restarts from neutral, as
    /// when the surfaces have been sent there) and return the reference
    /// prefilter to the trim.
    pub fn reset(&mut self) {
        self.u_prev = Some(self.af.u_neutral());
        self.prefilter.reset();
    }

    /// d_des = K x + Kref r_f (r_f: r after the prefilter), then allocate with
    /// effectiveness estimate `eff`.
    pub fn step(
        &mut self,
        x: &DVector<f64>,
        r: &DVector<f64>,
        eff: &DVector<f64>,
    ) -> Result<ControlOutput, RequestError> {
        self.step_with_offset(x, r, eff, None)
    }

    /// As [`step`](Self::step), with a moment already produced elsewhere (a
    /// stuck surface, say) subtracted from d_des before allocation.
    pub fn step_with_offset(
        &mut self,
        x: &DVector<f64>,
        r: &DVector<f64>,
        eff: &DVector<f64>,
        offset: Option<&DVector<f64>>,
    ) -> Result<ControlOutput, RequestError> {
        check_vector("x", x, self.af.n_states())?;
        check_vector("r", r, self.af.c.nrows())?;
        let r_filtered = self.prefilter.update(r).clone();
        let d_des = self.ctrl.d_des(x, &r_filtered);
        let target = match offset {
            Some(o) => &d_des - o,
            None => d_des.clone(),
        };
        let req = Request {
            d_des: target,
            eff: eff.clone(),
            rho: self.rho,
            u_prev: if self.rate_limits { self.u_prev.clone() } else { None },
        };
        let allocation = self.allocator.allocate(&self.af, &req)?;
        self.u_prev = Some(allocation.u.clone());
        Ok(ControlOutput { d_des, r_filtered, allocation })
    }
}

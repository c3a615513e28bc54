//! The controller and the allocator as one unit: what the native simulation,
//! the FMU and the gateway each call once per sample (SPEC §2–§4).

use crate::airframe::Airframe;
use crate::allocation::{Allocation, Allocator, Method, Request, RequestError, check_vector};
use crate::controller::{Prefilter, VirtualController};
use crate::fdi::{Fdi, FdiConfig};
use nalgebra::DVector;

/// One control update's outputs.
#[derive(Debug, Clone)]
pub struct ControlOutput {
    /// Desired moments d_des (3).
    pub d_des: DVector<f64>,
    /// The prefiltered reference r_f that d_des tracks.
    pub r_filtered: DVector<f64>,
    /// The effectiveness the allocator was given (told or estimated).
    pub eff: DVector<f64>,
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
    /// On-board fault detection and effectiveness estimation (issue 11), off
    /// unless [`enable_fdi`](Self::enable_fdi).
    fdi: Option<Fdi>,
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
            fdi: None,
        }
    }

    /// Turn on the on-board estimator: from now on [`step_fdi`](Self::step_fdi)
    /// allocates with its estimates.
    pub fn enable_fdi(&mut self, cfg: FdiConfig) {
        self.fdi = Some(Fdi::new(&self.af, cfg));
    }

    pub fn disable_fdi(&mut self) {
        self.fdi = None;
    }

    pub fn fdi(&self) -> Option<&Fdi> {
        self.fdi.as_ref()
    }

    pub fn fdi_mut(&mut self) -> Option<&mut Fdi> {
        self.fdi.as_mut()
    }

    /// Tell the estimator the command actually sent at this sample, when
    /// something downstream changed the allocator's (failure emulation,
    /// clamping). Without this call it assumes the returned u was sent.
    pub fn commanded(&mut self, u: &DVector<f64>) {
        if let Some(f) = self.fdi.as_mut() {
            f.commanded(u);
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
        if let Some(f) = self.fdi.as_mut() {
            f.reset_link();
        }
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
        Ok(ControlOutput { d_des, r_filtered, eff: eff.clone(), allocation })
    }

    /// With the estimator on: measure x, then allocate with the estimated
    /// effectiveness and the declared surfaces' offset moment, except where
    /// `overrides[i]` is Some (a value told by the operator, which wins for
    /// that surface); `told_offset` is a moment the caller knows is produced
    /// elsewhere. The estimator's excitation is added to u (bounded by the
    /// rate window and the limits). Without the estimator: as
    /// [`step_with_offset`](Self::step_with_offset) with the overrides (1 where
    /// None).
    pub fn step_fdi(
        &mut self,
        x: &DVector<f64>,
        r: &DVector<f64>,
        overrides: &[Option<f64>],
        told_offset: Option<&DVector<f64>>,
    ) -> Result<ControlOutput, RequestError> {
        let m = self.af.n_surfaces();
        let told = |i: usize| overrides.get(i).copied().flatten();
        let Some(fdi) = self.fdi.as_mut() else {
            let eff = DVector::from_fn(m, |i, _| told(i).unwrap_or(1.0));
            return self.step_with_offset(x, r, &eff, told_offset);
        };
        check_vector("x", x, self.af.n_states())?;
        fdi.observe(x);
        let est = fdi.eff_hat();
        let eff = DVector::from_fn(m, |i, _| told(i).unwrap_or(est[i]));
        let mut offset = told_offset.cloned().unwrap_or_else(|| DVector::zeros(3));
        for i in (0..m).filter(|&i| told(i).is_none() && fdi.declared()[i]) {
            offset += self.af.b.column(i) * fdi.offset(i);
        }
        let u_prev = self.u_prev.clone();
        let mut out = self.step_with_offset(x, r, &eff, Some(&offset))?;
        if let Some(fdi) = self.fdi.as_mut() {
            let window = if self.rate_limits { u_prev.as_ref() } else { None };
            fdi.excite(&mut out.allocation.u, &eff, window);
            fdi.commanded(&out.allocation.u);
        }
        self.u_prev = Some(out.allocation.u.clone());
        Ok(out)
    }
}

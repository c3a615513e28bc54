//! The controller and the allocator as one unit: what the native simulation,
//! the FMU and the gateway each call once per sample (SPEC §2–§4).

use crate::airframe::Airframe;
use crate::allocation::{Allocation, Allocator, Bounds, Method, Request, RequestError, check_vector};
use crate::controller::{Prefilter, VirtualController};
use crate::fdi::{Detection, Fdi, FdiConfig};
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

/// Copy `src` into `dst`, reusing its buffer when the lengths agree (a wrong
/// length is then refused by [`Request::validate`], not by a panic here).
fn assign(dst: &mut DVector<f64>, src: &DVector<f64>) {
    if dst.len() == src.len() {
        dst.copy_from(src);
    } else {
        *dst = src.clone();
    }
}

/// Once built, a control step reuses the buffers below: with an allocator that
/// overrides [`Allocator::solve_into`] (rftca, pinv, wls) and the estimator off,
/// it makes no heap allocation (issue 12; `tests/allocation_free.rs` counts).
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
    /// The previous command u(k−1).
    u_prev: DVector<f64>,
    /// On-board fault detection and effectiveness estimation (issue 11), off
    /// unless [`enable_fdi`](Self::enable_fdi).
    fdi: Option<Fdi>,
    /// The request, bounds and answer of the last step, updated in place.
    req: Request,
    bounds: Bounds,
    out: ControlOutput,
    /// Scratch for [`step_fdi`](Self::step_fdi): the effectiveness, the offset
    /// moment and u(k−1) before the step (the excitation's rate window).
    eff_buf: DVector<f64>,
    offset_buf: DVector<f64>,
    window: DVector<f64>,
}

impl FlightControl {
    pub fn new(af: &Airframe, ctrl: VirtualController, method: Method) -> Self {
        let m = af.n_surfaces();
        let req = Request {
            d_des: DVector::zeros(3),
            eff: DVector::from_element(m, 1.0),
            rho: af.rho,
            u_prev: Some(af.u_neutral()),
        };
        let out = ControlOutput {
            d_des: DVector::zeros(3),
            r_filtered: DVector::zeros(ctrl.kref.ncols()),
            eff: req.eff.clone(),
            allocation: Allocation::neutral(af),
        };
        Self {
            allocator: method.build(af),
            rho: af.rho,
            prefilter: ctrl.prefilter(af.ts),
            ctrl,
            rate_limits: true,
            u_prev: af.u_neutral(),
            fdi: None,
            bounds: Bounds::new(af, &req),
            req,
            out,
            eff_buf: DVector::from_element(m, 1.0),
            offset_buf: DVector::zeros(3),
            window: af.u_neutral(),
            af: af.clone(),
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

    /// The allocation request of the last step (d_des less the offset moment, the effectiveness
    /// given, u(k−1)): what the allocator was asked (the `peer` bench driver replays them).
    pub fn request(&self) -> &Request {
        &self.req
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
        for (u, s) in self.u_prev.iter_mut().zip(&self.af.surfaces) {
            *u = s.neutral;
        }
        self.prefilter.reset();
        if let Some(f) = self.fdi.as_mut() {
            f.reset_link();
        }
    }

    /// d_des = K x + Kref r_f (r_f: r after the prefilter), then allocate with
    /// effectiveness estimate `eff`. The answer lives in the controller's own
    /// buffer until the next step (clone it to keep it).
    pub fn step(
        &mut self,
        x: &DVector<f64>,
        r: &DVector<f64>,
        eff: &DVector<f64>,
    ) -> Result<&ControlOutput, RequestError> {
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
    ) -> Result<&ControlOutput, RequestError> {
        self.control(x, r, eff, offset)?;
        Ok(&self.out)
    }

    /// One update into `self.out`: d_des, the request, the allocation; u(k−1) ← u.
    fn control(
        &mut self,
        x: &DVector<f64>,
        r: &DVector<f64>,
        eff: &DVector<f64>,
        offset: Option<&DVector<f64>>,
    ) -> Result<(), RequestError> {
        check_vector("x", x, self.af.n_states())?;
        check_vector("r", r, self.af.c.nrows())?;
        if let Some(o) = offset {
            check_vector("offset", o, 3)?;
        }
        let out = &mut self.out;
        out.r_filtered.copy_from(self.prefilter.update(r));
        self.ctrl.d_des_into(x, &out.r_filtered, &mut out.d_des);
        let req = &mut self.req;
        req.d_des.copy_from(&out.d_des);
        if let Some(o) = offset {
            req.d_des -= o;
        }
        assign(&mut req.eff, eff);
        assign(&mut out.eff, eff);
        req.rho = self.rho;
        match (&mut req.u_prev, self.rate_limits) {
            (Some(up), true) => up.copy_from(&self.u_prev),
            (up, true) => *up = Some(self.u_prev.clone()),
            (up, false) => *up = None,
        }
        self.allocator.allocate_into(&self.af, req, &mut self.bounds, &mut out.allocation)?;
        self.u_prev.copy_from(&out.allocation.u);
        Ok(())
    }

    /// With the estimator on: measure x, then allocate with the estimated
    /// effectiveness and the declared surfaces' offset moment, except where
    /// `overrides[i]` is Some (a value told by the operator, which wins for
    /// that surface); `told_offset` is a moment the caller knows is produced
    /// elsewhere. The estimator's excitation is added to u (bounded by the
    /// rate window and the limits). Without the estimator: as
    /// [`step_with_offset`](Self::step_with_offset) with the overrides (1 where
    /// None), and as free of heap allocations.
    ///
    /// It is [`step_fdi_command`](Self::step_fdi_command) then
    /// [`finish_fdi`](Self::finish_fdi): the one sequence that every front end runs (the
    /// closed loop and the FMU here; the gateway sends the command in between).
    pub fn step_fdi(
        &mut self,
        x: &DVector<f64>,
        r: &DVector<f64>,
        overrides: &[Option<f64>],
        told_offset: Option<&DVector<f64>>,
    ) -> Result<&ControlOutput, RequestError> {
        // The bank update runs even when the allocation was refused, as it did before the split.
        let result = self.step_fdi_command(x, r, overrides, told_offset).map(|_| ());
        self.finish_fdi();
        result?;
        Ok(&self.out)
    }

    /// The command part of [`step_fdi`](Self::step_fdi) (issue 12): the estimator's
    /// filter update with x ([`Fdi::measure`]), then the allocation with its estimates.
    /// The GLR bank's update for x is left pending for [`finish_fdi`](Self::finish_fdi),
    /// to run once the command is out (Åström & Wittenmark, *Computer-Controlled
    /// Systems*, §2.5: the computational delay is what lies between measurement and
    /// output); its declarations take effect at the next sample. If `finish_fdi` is not
    /// called, the next step runs it first.
    pub fn step_fdi_command(
        &mut self,
        x: &DVector<f64>,
        r: &DVector<f64>,
        overrides: &[Option<f64>],
        told_offset: Option<&DVector<f64>>,
    ) -> Result<&ControlOutput, RequestError> {
        let told = |i: usize| overrides.get(i).copied().flatten();
        // The scratch buffer leaves `self` for the call (an empty DVector: no allocation).
        let mut eff = std::mem::replace(&mut self.eff_buf, DVector::zeros(0));
        let result = self.step_fdi_with(x, r, &told, told_offset, &mut eff);
        self.eff_buf = eff;
        result?;
        Ok(&self.out)
    }

    /// The estimator's pending GLR bank update ([`Fdi::finish`]), if any: after the
    /// command of [`step_fdi_command`](Self::step_fdi_command) has been sent. Returns a
    /// declaration made, if any.
    pub fn finish_fdi(&mut self) -> Option<Detection> {
        self.fdi.as_mut().and_then(Fdi::finish)
    }

    fn step_fdi_with(
        &mut self,
        x: &DVector<f64>,
        r: &DVector<f64>,
        told: &impl Fn(usize) -> Option<f64>,
        told_offset: Option<&DVector<f64>>,
        eff: &mut DVector<f64>,
    ) -> Result<(), RequestError> {
        let Some(fdi) = self.fdi.as_mut() else {
            for (i, e) in eff.iter_mut().enumerate() {
                *e = told(i).unwrap_or(1.0);
            }
            return self.control(x, r, eff, told_offset);
        };
        check_vector("x", x, self.af.n_states())?;
        if let Some(o) = told_offset {
            check_vector("told_offset", o, 3)?;
        }
        fdi.measure(x);
        for (i, (e, est)) in eff.iter_mut().zip(fdi.eff_hat_iter()).enumerate() {
            *e = told(i).unwrap_or(est);
        }
        let mut offset = std::mem::replace(&mut self.offset_buf, DVector::zeros(0));
        match told_offset {
            Some(o) => offset.copy_from(o),
            None => offset.fill(0.0),
        }
        for i in (0..eff.len()).filter(|&i| told(i).is_none() && fdi.declared()[i]) {
            offset.axpy(fdi.offset(i), &self.af.b.column(i), 1.0);
        }
        self.window.copy_from(&self.u_prev);
        let result = self.control(x, r, eff, Some(&offset));
        self.offset_buf = offset;
        result?;
        if let Some(fdi) = self.fdi.as_mut() {
            let window = if self.rate_limits { Some(&self.window) } else { None };
            fdi.excite(&mut self.out.allocation.u, eff, window);
            fdi.commanded(&self.out.allocation.u);
        }
        self.u_prev.copy_from(&self.out.allocation.u);
        Ok(())
    }
}

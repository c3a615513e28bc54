//! Per-step bounds on u (SPEC §3): position limits, intersected with the rate
//! window u_prev ± rate·Ts when a previous command is known; lost surfaces
//! (fᵢ = 0) are held at their neutral position (clamped into the window).

use super::Request;
use crate::airframe::Airframe;
use nalgebra::DVector;

/// Effectiveness at or below which a surface counts as lost.
pub const LOST: f64 = 1e-9;

#[derive(Debug, Clone)]
pub struct Bounds {
    pub lo: DVector<f64>,
    pub hi: DVector<f64>,
    /// Value of each surface that is not free (lost, or pinned by lo = hi).
    pub hold: DVector<f64>,
    /// Surfaces the allocator may move.
    pub free: Vec<bool>,
}

impl Bounds {
    pub fn new(af: &Airframe, req: &Request) -> Self {
        let m = af.n_surfaces();
        let mut b = Self { lo: DVector::zeros(m), hi: DVector::zeros(m), hold: DVector::zeros(m), free: vec![true; m] };
        b.update(af, req);
        b
    }

    /// Recompute in place for a new request (no allocation when the sizes match).
    pub fn update(&mut self, af: &Airframe, req: &Request) {
        let m = af.n_surfaces();
        if self.lo.len() != m {
            *self = Self::new(af, req);
            return;
        }
        // Exact-length slices: the loop indexes them without checks (issue 12, a control step's
        // set-up; README "The cold path, sixth round").
        let (eff, up) = (&req.eff.as_slice()[..m], req.u_prev.as_ref().map(|u| &u.as_slice()[..m]));
        let (lo_out, hi_out) = (&mut self.lo.as_mut_slice()[..m], &mut self.hi.as_mut_slice()[..m]);
        let (hold_out, free_out) = (&mut self.hold.as_mut_slice()[..m], &mut self.free[..m]);
        for (i, s) in af.surfaces.iter().enumerate().take(m) {
            let (mut lo, mut hi) = (s.min, s.max);
            if let Some(up) = up {
                let step = s.rate * af.ts;
                // A previous command outside the limits still gets a non-empty window.
                lo = lo.max(up[i] - step).min(hi);
                hi = hi.min(up[i] + step).max(lo);
            }
            let mut hold = s.neutral.clamp(lo, hi);
            if eff[i] <= LOST {
                lo = hold;
                hi = hold;
            }
            let free = hi - lo > 1e-12;
            if !free {
                hold = lo;
            }
            (lo_out[i], hi_out[i], hold_out[i], free_out[i]) = (lo, hi, hold, free);
        }
    }

    /// No surface can move a moment.
    pub fn all_lost(&self) -> bool {
        !self.free.iter().any(|&f| f)
    }

    pub fn clamp(&self, u: &mut DVector<f64>) {
        let n = u.len();
        let (free, lo, hi, hold) =
            (&self.free[..n], &self.lo.as_slice()[..n], &self.hi.as_slice()[..n], &self.hold.as_slice()[..n]);
        for (i, ui) in u.as_mut_slice().iter_mut().enumerate() {
            *ui = if free[i] { ui.clamp(lo[i], hi[i]) } else { hold[i] };
        }
    }

    pub fn contains(&self, u: &DVector<f64>, tol: f64) -> bool {
        (0..u.len()).all(|i| u[i] >= self.lo[i] - tol && u[i] <= self.hi[i] + tol)
    }
}

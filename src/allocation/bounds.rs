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
        let mut lo = af.u_min();
        let mut hi = af.u_max();
        if let Some(up) = &req.u_prev {
            for i in 0..m {
                let step = af.surfaces[i].rate * af.ts;
                // A previous command outside the limits still gets a non-empty window.
                let (a, b) = (up[i] - step, up[i] + step);
                lo[i] = lo[i].max(a).min(hi[i]);
                hi[i] = hi[i].min(b).max(lo[i]);
            }
        }
        let mut hold = af.u_neutral();
        let mut free = vec![true; m];
        for i in 0..m {
            hold[i] = hold[i].clamp(lo[i], hi[i]);
            if req.eff[i] <= LOST {
                lo[i] = hold[i];
                hi[i] = hold[i];
            }
            if hi[i] - lo[i] <= 1e-12 {
                free[i] = false;
                hold[i] = lo[i];
            }
        }
        Self { lo, hi, hold, free }
    }

    /// No surface can move a moment.
    pub fn all_lost(&self) -> bool {
        !self.free.iter().any(|&f| f)
    }

    pub fn clamp(&self, u: &mut DVector<f64>) {
        for i in 0..u.len() {
            u[i] = if self.free[i] { u[i].clamp(self.lo[i], self.hi[i]) } else { self.hold[i] };
        }
    }

    pub fn contains(&self, u: &DVector<f64>, tol: f64) -> bool {
        (0..u.len()).all(|i| u[i] >= self.lo[i] - tol && u[i] <= self.hi[i] + tol)
    }
}

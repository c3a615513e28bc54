//! Nominal pseudo-inverse with clipping: u = clip(u_h + (BW)⁺(d − BWu_h)),
//! the minimum-norm exact solution whenever it lies inside the bounds.

use super::worst_case::Effectiveness;
use super::{Allocation, Allocator, Bounds, Method, Request, Status};
use crate::airframe::Airframe;
use nalgebra::{DMatrix, DVector};

pub struct Pinv {
    eff_model: Effectiveness,
}

impl Pinv {
    pub fn new(af: &Airframe) -> Self {
        Self { eff_model: Effectiveness::of(af) }
    }
}

/// Least-norm solve of B W u_S = r over the surfaces in `set` (others at `base`).
/// Returns u with the set's entries replaced by base + δ, δ = (BW)_S⁺ r.
pub(crate) fn pinv_on_set(
    b: &DMatrix<f64>,
    eff: &DVector<f64>,
    set: &[usize],
    base: &DVector<f64>,
    r: &DVector<f64>,
) -> DVector<f64> {
    let mut u = base.clone();
    if set.is_empty() {
        return u;
    }
    let bs = DMatrix::from_fn(b.nrows(), set.len(), |i, k| b[(i, set[k])] * eff[set[k]]);
    let delta = bs.pseudo_inverse(1e-10).map(|p| p * r).unwrap_or_else(|_| DVector::zeros(set.len()));
    for (k, &i) in set.iter().enumerate() {
        u[i] += delta[k];
    }
    u
}

impl Allocator for Pinv {
    fn method(&self) -> Method {
        Method::Pinv
    }

    fn solve(&mut self, req: &Request, bounds: &Bounds) -> Allocation {
        let b = &self.eff_model.b;
        let set: Vec<usize> = (0..b.ncols()).filter(|&i| bounds.free[i]).collect();
        let base = bounds.hold.clone();
        let r = &req.d_des - b * req.eff.component_mul(&base);
        let mut u = pinv_on_set(b, &req.eff, &set, &base, &r);
        bounds.clamp(&mut u);
        Allocation {
            lambda: self.eff_model.squared_residual(&req.eff, req.rho, &u, &req.d_des),
            u,
            status: Status::Optimal,
            iterations: 0,
            solve_us: 0.0,
        }
    }
}

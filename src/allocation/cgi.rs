//! Cascaded generalized inverse (redistributed pseudo-inverse, Bordignon 1996):
//! solve by pseudo-inverse, pin every surface that exceeds a limit at that
//! limit, and re-solve the remaining demand over the surfaces still free,
//! until none saturates or none is left.
//!
//! Status: [`Status::Optimal`] when the answer produces d_des (the moment
//! residual ‖B diag(eff) u − d_des‖ within 1e-9 relative), else
//! [`Status::Inaccurate`]: the demand was redistributed until surfaces ran out,
//! which is a least-squares answer of no known optimality, as the clipped
//! pseudo-inverse is.

use super::pinv::pinv_on_set;
use super::worst_case::Effectiveness;
use super::{Allocation, Allocator, Bounds, Method, Request, Status};
use crate::airframe::Airframe;

/// Relative moment residual under which the demand counts as met.
const MET: f64 = 1e-9;

pub struct Cgi {
    eff_model: Effectiveness,
}

impl Cgi {
    pub fn new(af: &Airframe) -> Self {
        Self { eff_model: Effectiveness::of(af) }
    }
}

impl Allocator for Cgi {
    fn method(&self) -> Method {
        Method::Cgi
    }

    fn solve(&mut self, req: &Request, bounds: &Bounds) -> Allocation {
        let b = &self.eff_model.b;
        let mut u = bounds.hold.clone();
        let mut set: Vec<usize> = (0..b.ncols()).filter(|&i| bounds.free[i]).collect();
        let mut iterations = 0;
        loop {
            iterations += 1;
            let r = &req.d_des - b * req.eff.component_mul(&u);
            let cand = pinv_on_set(b, &req.eff, &set, &u, &r);
            let saturated: Vec<usize> = set
                .iter()
                .copied()
                .filter(|&i| cand[i] < bounds.lo[i] - 1e-12 || cand[i] > bounds.hi[i] + 1e-12)
                .collect();
            if saturated.is_empty() {
                u = cand;
                break;
            }
            for &i in &saturated {
                u[i] = cand[i].clamp(bounds.lo[i], bounds.hi[i]);
            }
            set.retain(|i| !saturated.contains(i));
            if set.is_empty() {
                break;
            }
        }
        bounds.clamp(&mut u);
        let residual = (&req.d_des - b * req.eff.component_mul(&u)).norm();
        let status = if residual <= MET * (1.0 + req.d_des.norm()) { Status::Optimal } else { Status::Inaccurate };
        Allocation {
            lambda: self.eff_model.squared_residual(&req.eff, req.rho, &u, &req.d_des),
            u,
            status,
            iterations,
            solve_us: 0.0,
        }
    }
}

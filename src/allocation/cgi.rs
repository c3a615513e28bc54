//! Cascaded generalized inverse (redistributed pseudo-inverse, Bordignon 1996):
//! solve by pseudo-inverse, pin every surface that exceeds a limit at that
//! limit, and re-solve the remaining demand over the surfaces still free,
//! until none saturates or none is left.

use super::pinv::pinv_on_set;
use super::worst_case::Effectiveness;
use super::{Allocation, Allocator, Bounds, Method, Request, Status};
use crate::airframe::Airframe;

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
        Allocation {
            lambda: self.eff_model.squared_residual(&req.eff, req.rho, &u, &req.d_des),
            u,
            status: Status::Optimal,
            iterations,
            solve_us: 0.0,
        }
    }
}

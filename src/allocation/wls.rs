//! Weighted least squares by active set, with the semantics of QCAT's
//! `wls_alloc` (Härkegård 2002):
//!
//! min ‖W_u(u − u_d)‖² + γ‖W_v(BWu − v)‖²  s.t. lo ≤ u ≤ hi,
//!
//! written as min ‖A u − b‖² with A = [√γ W_v BW; W_u], b = [√γ W_v v; W_u u_d].
//! Here W_u = I, W_v = I, u_d = the neutral (held) position and γ = 1e6.

use super::worst_case::Effectiveness;
use super::{Allocation, Allocator, Bounds, Method, Request, Status};
use crate::airframe::Airframe;
use nalgebra::{DMatrix, DVector};

/// Default weight γ on the moment error.
pub const DEFAULT_GAMMA: f64 = 1e6;
/// Iteration bound of the active-set loop.
pub const MAX_ITER: u32 = 100;

pub struct Wls {
    eff_model: Effectiveness,
    gamma: f64,
}

impl Wls {
    pub fn new(af: &Airframe) -> Self {
        Self { eff_model: Effectiveness::of(af), gamma: DEFAULT_GAMMA }
    }

    pub fn with_gamma(mut self, gamma: f64) -> Self {
        self.gamma = gamma;
        self
    }

    /// The least-squares data (A, b) over the free surfaces, with the fixed
    /// ones folded into b. Public for the KKT check in the tests.
    pub fn least_squares(&self, req: &Request, bounds: &Bounds) -> (DMatrix<f64>, DVector<f64>, Vec<usize>) {
        let b = &self.eff_model.b;
        let set: Vec<usize> = (0..b.ncols()).filter(|&i| bounds.free[i]).collect();
        let k = set.len();
        let g = self.gamma.sqrt();
        let mut fixed = req.eff.component_mul(&bounds.hold);
        for &i in &set {
            fixed[i] = 0.0;
        }
        let fixed_moment = b * fixed;
        let mut a = DMatrix::zeros(3 + k, k);
        let mut rhs = DVector::zeros(3 + k);
        for r in 0..3 {
            for (c, &i) in set.iter().enumerate() {
                a[(r, c)] = g * b[(r, i)] * req.eff[i];
            }
            rhs[r] = g * (req.d_des[r] - fixed_moment[r]);
        }
        for (c, &i) in set.iter().enumerate() {
            a[(3 + c, c)] = 1.0;
            rhs[3 + c] = bounds.hold[i];
        }
        (a, rhs, set)
    }
}

impl Allocator for Wls {
    fn method(&self) -> Method {
        Method::Wls
    }

    fn solve(&mut self, req: &Request, bounds: &Bounds) -> Allocation {
        let (a, rhs, set) = self.least_squares(req, bounds);
        let k = set.len();
        let lo = DVector::from_iterator(k, set.iter().map(|&i| bounds.lo[i]));
        let hi = DVector::from_iterator(k, set.iter().map(|&i| bounds.hi[i]));
        // Start from the held position, all constraints inactive.
        let mut x = DVector::from_iterator(k, set.iter().map(|&i| bounds.hold[i]));
        let mut working = vec![0i8; k]; // −1 at lo, +1 at hi, 0 free
        let mut d = &rhs - &a * &x;
        let mut iterations = 0;
        let mut converged = false;
        while iterations < MAX_ITER {
            iterations += 1;
            let fr: Vec<usize> = (0..k).filter(|&c| working[c] == 0).collect();
            let af = a.select_columns(&fr);
            let p_free = if fr.is_empty() {
                DVector::zeros(0)
            } else {
                af.clone().svd(true, true).solve(&d, 1e-12).unwrap_or_else(|_| DVector::zeros(fr.len()))
            };
            let mut p = DVector::zeros(k);
            for (j, &c) in fr.iter().enumerate() {
                p[c] = p_free[j];
            }
            let x_opt = &x + &p;
            let infeasible = fr.iter().any(|&c| x_opt[c] < lo[c] - 1e-12 || x_opt[c] > hi[c] + 1e-12);
            if !infeasible {
                x = x_opt;
                d -= &af * &p_free;
                // Multipliers of the active bounds: λ = W ∘ (Aᵀ d) ≥ 0 at the optimum.
                let g = a.transpose() * &d;
                let worst = (0..k)
                    .filter(|&c| working[c] != 0)
                    .map(|c| (c, f64::from(working[c]) * g[c]))
                    .min_by(|l, r| l.1.total_cmp(&r.1));
                match worst {
                    Some((c, l)) if l < -1e-10 * (1.0 + g.amax()) => working[c] = 0,
                    _ => {
                        converged = true;
                        break;
                    }
                }
            } else {
                // Step to the first bound hit and add it to the working set.
                let mut alpha = 1.0;
                let mut hit = None;
                for &c in &fr {
                    let dist = if p[c] < 0.0 {
                        (lo[c] - x[c]) / p[c]
                    } else if p[c] > 0.0 {
                        (hi[c] - x[c]) / p[c]
                    } else {
                        continue;
                    };
                    if dist < alpha {
                        alpha = dist.max(0.0);
                        hit = Some(c);
                    }
                }
                x += &p * alpha;
                d -= &af * (&p_free * alpha);
                if let Some(c) = hit {
                    working[c] = if p[c] > 0.0 { 1 } else { -1 };
                    x[c] = if p[c] > 0.0 { hi[c] } else { lo[c] };
                    d = &rhs - &a * &x;
                }
            }
        }
        let mut u = bounds.hold.clone();
        for (c, &i) in set.iter().enumerate() {
            u[i] = x[c];
        }
        bounds.clamp(&mut u);
        Allocation {
            lambda: self.eff_model.squared_residual(&req.eff, req.rho, &u, &req.d_des),
            u,
            status: if converged { Status::Optimal } else { Status::Inaccurate },
            iterations,
            solve_us: 0.0,
        }
    }
}

//! Weighted least squares by active set, with the semantics of QCAT's
//! `wls_alloc` (Härkegård 2002):
//!
//! min ‖W_u(u − u_d)‖² + γ‖W_v(BWu − v)‖²  s.t. lo ≤ u ≤ hi,
//!
//! written as min ‖A u − b‖² with A = [√γ W_v BW; W_u], b = [√γ W_v v; W_u u_d].
//! Here W_u = I, W_v = I, u_d = the neutral (held) position and γ = 1e6.
//! Each active-set subproblem is a 3×3 solve ([`Wls::solve_into`]); no heap allocation.

use super::worst_case::Effectiveness;
use super::{Allocation, Allocator, Bounds, Method, Request, Status};
use crate::airframe::Airframe;
use nalgebra::{DMatrix, DVector, Matrix3, Vector3};

/// Default weight γ on the moment error.
pub const DEFAULT_GAMMA: f64 = 1e6;
/// Iteration bound of the active-set loop.
pub const MAX_ITER: u32 = 100;

pub struct Wls {
    eff_model: Effectiveness,
    gamma: f64,
    work: Work,
}

impl Wls {
    pub fn new(af: &Airframe) -> Self {
        Self { eff_model: Effectiveness::of(af), gamma: DEFAULT_GAMMA, work: Work::new(af.n_surfaces()) }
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

/// Work arrays of the active-set loop, sized for m surfaces at construction.
#[derive(Debug, Clone)]
struct Work {
    /// Indices of the free surfaces, their columns cₖ = B W ξₖ, bounds, start and u_d.
    set: Vec<usize>,
    c: Vec<Vector3<f64>>,
    lo: Vec<f64>,
    hi: Vec<f64>,
    x: Vec<f64>,
    ud: Vec<f64>,
    /// Step and working set (−1 at lo, +1 at hi, 0 free).
    p: Vec<f64>,
    working: Vec<i8>,
    /// Gradient Aᵀ(b − A x) of the residual.
    g: Vec<f64>,
}

impl Work {
    fn new(m: usize) -> Self {
        Self {
            set: Vec::with_capacity(m),
            c: Vec::with_capacity(m),
            lo: Vec::with_capacity(m),
            hi: Vec::with_capacity(m),
            x: Vec::with_capacity(m),
            ud: Vec::with_capacity(m),
            p: Vec::with_capacity(m),
            working: Vec::with_capacity(m),
            g: Vec::with_capacity(m),
        }
    }
}

impl Wls {
    /// Solve into a caller-owned answer: with `out.u` of the right length, no heap allocation.
    ///
    /// The active-set iteration of Härkegård (2002) on min ‖A u − b‖², A = [√γ C; I]
    /// (C = BW on the free surfaces). Each subproblem over the free working set F,
    /// min γ‖C_F p − e_v‖² + ‖p − e_u‖² (e = b − A x split into its moment and surface
    /// parts), is solved in closed form by the Sherman–Morrison–Woodbury identity:
    /// p = e_u + C_Fᵀ z, (C_F C_Fᵀ + I/γ) z = e_v − C_F e_u, a 3×3 Cholesky solve
    /// instead of an SVD of the (3 + k)×|F| matrix.
    pub fn solve_into(&mut self, req: &Request, bounds: &Bounds, out: &mut Allocation) {
        let b = &self.eff_model.b;
        let m = b.ncols();
        let w = &mut self.work;
        let col = |i: usize| Vector3::new(b[(0, i)], b[(1, i)], b[(2, i)]) * req.eff[i];
        // v = d − (moment of the held surfaces).
        let mut v = Vector3::new(req.d_des[0], req.d_des[1], req.d_des[2]);
        w.set.clear();
        w.c.clear();
        w.lo.clear();
        w.hi.clear();
        w.x.clear();
        w.ud.clear();
        for i in 0..m {
            if bounds.free[i] {
                w.set.push(i);
                w.c.push(col(i));
                w.lo.push(bounds.lo[i]);
                w.hi.push(bounds.hi[i]);
                w.x.push(bounds.hold[i]);
                w.ud.push(bounds.hold[i]);
            } else {
                v -= col(i) * bounds.hold[i];
            }
        }
        let k = w.set.len();
        w.p.clear();
        w.p.resize(k, 0.0);
        w.g.clear();
        w.g.resize(k, 0.0);
        w.working.clear();
        w.working.resize(k, 0);
        let gamma = self.gamma;
        let inv_gamma = 1.0 / gamma;
        let mut iterations = 0;
        let mut converged = false;
        while iterations < MAX_ITER {
            iterations += 1;
            // e_v = v − C x.
            let mut ev = v;
            for j in 0..k {
                ev -= w.c[j] * w.x[j];
            }
            let mut gram = Matrix3::identity() * inv_gamma;
            let mut rhs = ev;
            for j in (0..k).filter(|&j| w.working[j] == 0) {
                gram += w.c[j] * w.c[j].transpose();
                rhs -= w.c[j] * (w.ud[j] - w.x[j]);
            }
            let z = gram.cholesky().map_or(Vector3::zeros(), |ch| ch.solve(&rhs));
            let mut infeasible = false;
            for j in 0..k {
                w.p[j] = if w.working[j] == 0 { (w.ud[j] - w.x[j]) + w.c[j].dot(&z) } else { 0.0 };
                let xo = w.x[j] + w.p[j];
                infeasible |= w.working[j] == 0 && (xo < w.lo[j] - 1e-12 || xo > w.hi[j] + 1e-12);
            }
            if !infeasible {
                for j in 0..k {
                    w.x[j] += w.p[j];
                }
                // Multipliers of the active bounds: Aᵀ(b − A x) = γ Cᵀ e_v + e_u, signed ≥ 0 at the optimum.
                let mut ev = v;
                for j in 0..k {
                    ev -= w.c[j] * w.x[j];
                }
                let mut gmax: f64 = 0.0;
                for j in 0..k {
                    w.g[j] = gamma * w.c[j].dot(&ev) + (w.ud[j] - w.x[j]);
                    gmax = gmax.max(w.g[j].abs());
                }
                let worst = (0..k)
                    .filter(|&j| w.working[j] != 0)
                    .map(|j| (j, f64::from(w.working[j]) * w.g[j]))
                    .min_by(|l, r| l.1.total_cmp(&r.1));
                match worst {
                    Some((j, l)) if l < -1e-10 * (1.0 + gmax) => w.working[j] = 0,
                    _ => {
                        converged = true;
                        break;
                    }
                }
            } else {
                // Step to the first bound hit and add it to the working set.
                let mut alpha = 1.0;
                let mut hit = None;
                for j in (0..k).filter(|&j| w.working[j] == 0) {
                    let dist = if w.p[j] < 0.0 {
                        (w.lo[j] - w.x[j]) / w.p[j]
                    } else if w.p[j] > 0.0 {
                        (w.hi[j] - w.x[j]) / w.p[j]
                    } else {
                        continue;
                    };
                    if dist < alpha {
                        alpha = dist.max(0.0);
                        hit = Some(j);
                    }
                }
                for j in 0..k {
                    w.x[j] += alpha * w.p[j];
                }
                if let Some(j) = hit {
                    w.working[j] = if w.p[j] > 0.0 { 1 } else { -1 };
                    w.x[j] = if w.p[j] > 0.0 { w.hi[j] } else { w.lo[j] };
                }
            }
        }
        if out.u.len() != m {
            out.u = bounds.hold.clone();
        }
        out.u.copy_from(&bounds.hold);
        for (j, &i) in w.set.iter().enumerate() {
            out.u[i] = w.x[j];
        }
        bounds.clamp(&mut out.u);
        out.lambda = self.eff_model.squared_residual(&req.eff, req.rho, &out.u, &req.d_des);
        out.status = if converged { Status::Optimal } else { Status::Inaccurate };
        out.iterations = iterations;
        out.solve_us = 0.0;
    }
}

impl Allocator for Wls {
    fn method(&self) -> Method {
        Method::Wls
    }

    fn solve(&mut self, req: &Request, bounds: &Bounds) -> Allocation {
        let mut out =
            Allocation { u: bounds.hold.clone(), lambda: 0.0, status: Status::Optimal, iterations: 0, solve_us: 0.0 };
        self.solve_into(req, bounds, &mut out);
        out
    }

    /// The allocation-free inherent [`Wls::solve_into`].
    fn solve_into(&mut self, req: &Request, bounds: &Bounds, out: &mut Allocation) {
        Wls::solve_into(self, req, bounds, out);
    }
}

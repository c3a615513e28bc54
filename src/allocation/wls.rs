//! Weighted least squares by active set, with the semantics of QCAT's
//! `wls_alloc` (Härkegård 2002):
//!
//! min ‖W_u(u − u_d)‖² + γ‖W_v(BWu − v)‖²  s.t. lo ≤ u ≤ hi,
//!
//! written as min ‖A u − b‖² with A = [√γ W_v BW; W_u], b = [√γ W_v v; W_u u_d].
//! Here W_u = I, W_v = I, u_d = the neutral (held) position and γ = 1e6.
//! Each active-set subproblem is a 3×3 LDLᵀ solve ([`Wls::solve_into`]); no heap
//! allocation. For the 3×7 airframe the work data are nalgebra static matrices (issue 12);
//! other airframe files run the same code on dynamic ones, sized at construction.

use super::worst_case::{Effectiveness, FIXED_M, FixedEffectiveness, Ldl3};
use super::{Allocation, Allocator, Bounds, Method, Request, Status};
use crate::airframe::Airframe;
use nalgebra::allocator::Allocator as NaAllocator;
use nalgebra::{
    Const, DMatrix, DVector, DefaultAllocator, Dim, Dyn, Matrix3, OMatrix, OVector, SVector, U1, U3, Vector3,
};

/// Default weight γ on the moment error.
pub const DEFAULT_GAMMA: f64 = 1e6;
/// Iteration bound of the active-set loop.
pub const MAX_ITER: u32 = 100;

pub struct Wls {
    eff_model: Effectiveness,
    gamma: f64,
    kernel: Kernel,
}

/// Work data of the 3×7 airframe (static matrices, with the fixed-size λ data), or of any
/// other airframe (dynamic, sized at construction).
enum Kernel {
    Fixed(Box<(Work<Const<FIXED_M>>, FixedEffectiveness<FIXED_M>)>),
    Dynamic(Box<Work<Dyn>>),
}

impl Wls {
    pub fn new(af: &Airframe) -> Self {
        let eff_model = Effectiveness::of(af);
        let m = af.n_surfaces();
        let kernel = match eff_model.fixed() {
            Some(f) => Kernel::Fixed(Box::new((Work::new(&af.b, Const::<FIXED_M>), f.clone()))),
            None => Kernel::Dynamic(Box::new(Work::new(&af.b, Dyn(m)))),
        };
        Self { eff_model, gamma: DEFAULT_GAMMA, kernel }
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

/// Working-set mark of a surface that is not free (lost or pinned): never released.
const PINNED: i8 = 2;

/// Work data of the active-set loop over all m surfaces (D = m, static or dynamic); the
/// surfaces that are not free stay [`PINNED`] at their held value.
#[derive(Debug, Clone)]
struct Work<D: Dim>
where
    DefaultAllocator: NaAllocator<D> + NaAllocator<U3, D>,
{
    /// Nominal B, and the columns cᵢ = B W eᵢ of this request.
    b: OMatrix<f64, U3, D>,
    c: OMatrix<f64, U3, D>,
    lo: OVector<f64, D>,
    hi: OVector<f64, D>,
    x: OVector<f64, D>,
    ud: OVector<f64, D>,
    /// Step and working set (−1 at lo, +1 at hi, 0 free, [`PINNED`]).
    p: OVector<f64, D>,
    working: OVector<i8, D>,
}

impl<D: Dim> Work<D>
where
    DefaultAllocator: NaAllocator<D> + NaAllocator<U3, D>,
{
    fn new(b: &DMatrix<f64>, d: D) -> Self {
        let z = || OVector::<f64, D>::zeros_generic(d, U1);
        Self {
            b: OMatrix::<f64, U3, D>::from_fn_generic(U3, d, |r, c| b[(r, c)]),
            c: OMatrix::<f64, U3, D>::zeros_generic(U3, d),
            lo: z(),
            hi: z(),
            x: z(),
            ud: z(),
            p: z(),
            working: OVector::<i8, D>::from_element_generic(d, U1, 0),
        }
    }

    /// Pose the request: cᵢ, bounds, start x = u_d = u_h, nothing active.
    fn pose(&mut self, req: &Request, bounds: &Bounds) {
        for i in 0..self.x.len() {
            self.c.set_column(i, &(self.b.column(i) * req.eff[i]));
            let h = bounds.hold[i];
            (self.x[i], self.ud[i]) = (h, h);
            if bounds.free[i] {
                (self.lo[i], self.hi[i], self.working[i]) = (bounds.lo[i], bounds.hi[i], 0);
            } else {
                (self.lo[i], self.hi[i], self.working[i]) = (h, h, PINNED);
            }
        }
    }

    /// e_v = d − C x.
    fn moment_error(&self, d: &Vector3<f64>) -> Vector3<f64> {
        d - &self.c * &self.x
    }

    /// The active-set iteration of Härkegård (2002) on min ‖A u − b‖², A = [√γ C; I]: the
    /// iterations made and whether the multipliers certified the optimum.
    ///
    /// Each subproblem over the free working set F, min γ‖C_F p − e_v‖² + ‖p − e_u‖²
    /// (e = b − A x split into its moment and surface parts), is solved in closed form by the
    /// Sherman–Morrison–Woodbury identity: p = e_u + C_Fᵀ z, (C_F C_Fᵀ + I/γ) z = e_v − C_F e_u,
    /// a 3×3 LDLᵀ solve of a matrix that is positive definite by construction (≥ I/γ).
    fn active_set(&mut self, d: &Vector3<f64>, gamma: f64) -> (u32, bool) {
        let m = self.x.len();
        let inv_gamma = 1.0 / gamma;
        let mut iterations = 0;
        while iterations < MAX_ITER {
            iterations += 1;
            let ev = self.moment_error(d);
            let mut gram = Matrix3::identity() * inv_gamma;
            let mut rhs = ev;
            for j in (0..m).filter(|&j| self.working[j] == 0) {
                let cj = self.c.column(j);
                gram += cj * cj.transpose();
                rhs -= cj * (self.ud[j] - self.x[j]);
            }
            let z = Ldl3::new(&gram).map_or(Vector3::zeros(), |l| l.solve(&rhs));
            let mut infeasible = false;
            for j in 0..m {
                let free = self.working[j] == 0;
                self.p[j] = if free { (self.ud[j] - self.x[j]) + self.c.column(j).dot(&z) } else { 0.0 };
                let xo = self.x[j] + self.p[j];
                infeasible |= free && (xo < self.lo[j] - 1e-12 || xo > self.hi[j] + 1e-12);
            }
            if !infeasible {
                self.x += &self.p;
                // Multipliers of the active bounds: Aᵀ(b − A x) = γ Cᵀ e_v + e_u, signed ≥ 0 at the optimum.
                let ev = self.moment_error(d);
                let mut gmax: f64 = 0.0;
                let mut worst: Option<(usize, f64)> = None;
                for j in 0..m {
                    let g = gamma * self.c.column(j).dot(&ev) + (self.ud[j] - self.x[j]);
                    if self.working[j] == PINNED {
                        continue;
                    }
                    gmax = gmax.max(g.abs());
                    if self.working[j] != 0 {
                        let l = f64::from(self.working[j]) * g;
                        if worst.is_none_or(|(_, w)| l < w) {
                            worst = Some((j, l));
                        }
                    }
                }
                match worst {
                    Some((j, l)) if l < -1e-10 * (1.0 + gmax) => self.working[j] = 0,
                    _ => return (iterations, true),
                }
            } else {
                // Step to the first bound hit and add it to the working set.
                let mut alpha = 1.0;
                let mut hit = None;
                for j in (0..m).filter(|&j| self.working[j] == 0) {
                    let dist = if self.p[j] < 0.0 {
                        (self.lo[j] - self.x[j]) / self.p[j]
                    } else if self.p[j] > 0.0 {
                        (self.hi[j] - self.x[j]) / self.p[j]
                    } else {
                        continue;
                    };
                    if dist < alpha {
                        alpha = dist.max(0.0);
                        hit = Some(j);
                    }
                }
                self.x.axpy(alpha, &self.p, 1.0);
                if let Some(j) = hit {
                    self.working[j] = if self.p[j] > 0.0 { 1 } else { -1 };
                    self.x[j] = if self.p[j] > 0.0 { self.hi[j] } else { self.lo[j] };
                }
            }
        }
        (iterations, false)
    }

    /// The answer x, clamped into the bounds (pinned surfaces exactly at their hold).
    fn write(&self, bounds: &Bounds, u: &mut DVector<f64>) {
        for i in 0..self.x.len() {
            u[i] = if bounds.free[i] { self.x[i].clamp(bounds.lo[i], bounds.hi[i]) } else { bounds.hold[i] };
        }
    }
}

impl Wls {
    /// Solve into a caller-owned answer: with `out.u` of the right length, no heap allocation
    /// (see `Work::active_set` for the method).
    pub fn solve_into(&mut self, req: &Request, bounds: &Bounds, out: &mut Allocation) {
        let m = self.eff_model.b.ncols();
        if out.u.len() != m {
            out.u = bounds.hold.clone();
        }
        let d = Vector3::new(req.d_des[0], req.d_des[1], req.d_des[2]);
        let (iterations, converged) = match &mut self.kernel {
            Kernel::Fixed(k) => {
                let (w, f) = &mut **k;
                w.pose(req, bounds);
                let r = w.active_set(&d, self.gamma);
                w.write(bounds, &mut out.u);
                let wu = SVector::<f64, FIXED_M>::from_fn(|i, _| req.eff[i] * out.u[i]);
                out.lambda = f.squared_residual_wu(&wu, req.rho, &d);
                r
            }
            Kernel::Dynamic(w) => {
                w.pose(req, bounds);
                let r = w.active_set(&d, self.gamma);
                w.write(bounds, &mut out.u);
                out.lambda = self.eff_model.squared_residual(&req.eff, req.rho, &out.u, &req.d_des);
                r
            }
        };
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

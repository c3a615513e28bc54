//! Nominal pseudo-inverse with clipping: u = clip(u_h + (BW)⁺(d − BWu_h)),
//! the minimum-norm exact solution whenever it lies inside the bounds.
//!
//! (BW)_S⁺ r = (BW)_Sᵀ G⁺ r with the 3×3 Gram matrix G = (BW)_S (BW)_Sᵀ (Penrose 1955:
//! A⁺ = Aᵀ(AAᵀ)⁺), G⁺ from its closed-form eigendecomposition ([`super::sym3`]): no SVD
//! of the 3×m matrix and, in [`Pinv::solve_into`], no heap allocation.

use super::sym3::sym_eigen3;
use super::worst_case::Effectiveness;
use super::{Allocation, Allocator, Bounds, Method, Request, Status};
use crate::airframe::Airframe;
use nalgebra::{DMatrix, DVector, Matrix3, Vector3};

/// Singular values of (BW)_S at or below this (absolute) count as zero, as in
/// nalgebra's `pseudo_inverse(1e-10)` before.
const SV_EPS: f64 = 1e-10;
/// Eigenvalues of G below this fraction of the largest are roundoff of a zero one.
const GRAM_REL: f64 = 1e-12;

pub struct Pinv {
    eff_model: Effectiveness,
}

impl Pinv {
    pub fn new(af: &Airframe) -> Self {
        Self { eff_model: Effectiveness::of(af) }
    }
}

/// y = G⁺ r for the symmetric positive semi-definite 3×3 G.
fn gram_pinv_apply(g: &Matrix3<f64>, r: &Vector3<f64>) -> Vector3<f64> {
    let (l, v) = sym_eigen3(g);
    let cut = (SV_EPS * SV_EPS).max(GRAM_REL * l[2]);
    let rv = v.transpose() * r;
    let w = Vector3::from_fn(|j, _| if l[j] > cut { rv[j] / l[j] } else { 0.0 });
    v * w
}

/// δ = (BW)_S⁺ r added to `u` on the surfaces in `set` (no heap allocation).
fn add_pinv_on_set(
    b: &DMatrix<f64>,
    eff: &DVector<f64>,
    set: impl Iterator<Item = usize> + Clone,
    r: &Vector3<f64>,
    u: &mut DVector<f64>,
) {
    let col = |i: usize| Vector3::new(b[(0, i)], b[(1, i)], b[(2, i)]) * eff[i];
    let mut g = Matrix3::zeros();
    for i in set.clone() {
        let c = col(i);
        g += c * c.transpose();
    }
    let y = gram_pinv_apply(&g, r);
    for i in set {
        u[i] += col(i).dot(&y);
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
    if !set.is_empty() {
        add_pinv_on_set(b, eff, set.iter().copied(), &Vector3::new(r[0], r[1], r[2]), &mut u);
    }
    u
}

impl Pinv {
    /// Solve into a caller-owned answer: with `out.u` of the right length, no heap allocation.
    pub fn solve_into(&mut self, req: &Request, bounds: &Bounds, out: &mut Allocation) {
        let b = &self.eff_model.b;
        let m = b.ncols();
        if out.u.len() != m {
            out.u = bounds.hold.clone();
        }
        out.u.copy_from(&bounds.hold);
        let mut r = Vector3::new(req.d_des[0], req.d_des[1], req.d_des[2]);
        for i in 0..m {
            r -= Vector3::new(b[(0, i)], b[(1, i)], b[(2, i)]) * (req.eff[i] * bounds.hold[i]);
        }
        add_pinv_on_set(b, &req.eff, (0..m).filter(|&i| bounds.free[i]), &r, &mut out.u);
        bounds.clamp(&mut out.u);
        out.lambda = self.eff_model.squared_residual(&req.eff, req.rho, &out.u, &req.d_des);
        out.status = Status::Optimal;
        out.iterations = 0;
        out.solve_us = 0.0;
    }
}

impl Allocator for Pinv {
    fn method(&self) -> Method {
        Method::Pinv
    }

    fn solve(&mut self, req: &Request, bounds: &Bounds) -> Allocation {
        let mut out =
            Allocation { u: bounds.hold.clone(), lambda: 0.0, status: Status::Optimal, iterations: 0, solve_us: 0.0 };
        self.solve_into(req, bounds, &mut out);
        out
    }

    /// The allocation-free inherent [`Pinv::solve_into`].
    fn solve_into(&mut self, req: &Request, bounds: &Bounds, out: &mut Allocation) {
        Pinv::solve_into(self, req, bounds, out);
    }
}

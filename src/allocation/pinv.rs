//! Nominal pseudo-inverse with clipping: u = clip(u_h + (BW)⁺(d − BWu_h)),
//! the minimum-norm exact solution whenever it lies inside the bounds.
//!
//! (BW)_S⁺ r = (BW)_Sᵀ G⁺ r with the 3×3 Gram matrix G = (BW)_S (BW)_Sᵀ (Penrose 1955:
//! A⁺ = Aᵀ(AAᵀ)⁺). G⁺r is a 3×3 LDLᵀ solve when G is well conditioned, and otherwise from
//! G's closed-form eigendecomposition ([`super::sym3`]) with the rank cut of an SVD. For the
//! 3×7 airframe the data are fixed-size, and the healthy case (every fᵢ = 1, every surface
//! free) uses B⁺ precomputed at construction (issue 12). No heap allocation in
//! [`Pinv::solve_into`].
//!
//! Status: [`Status::Optimal`] when no entry had to be clipped (by more than [`CLIP_TOL`]),
//! so u is the minimum-norm exact solution; [`Status::Inaccurate`] when clipping changed u,
//! which is then inside the bounds but neither exact nor the bounded least-squares optimum.

use super::sym3::sym_eigen3;
use super::worst_case::{Effectiveness, FIXED_M, FixedEffectiveness, Ldl3};
use super::{Allocation, Allocator, Bounds, Method, Request, Status};
use crate::airframe::Airframe;
use nalgebra::{DMatrix, DVector, Matrix3, SMatrix, SVector, Vector3};

/// Singular values of (BW)_S at or below this (absolute) count as zero, as in
/// nalgebra's `pseudo_inverse(1e-10)` before.
const SV_EPS: f64 = 1e-10;
/// Eigenvalues of G below this fraction of the largest are roundoff of a zero one.
const GRAM_REL: f64 = 1e-12;
/// A surface clipped by more than this (deg) makes the answer [`Status::Inaccurate`].
pub const CLIP_TOL: f64 = 1e-9;

pub struct Pinv {
    eff_model: Effectiveness,
    /// B⁺ = Bᵀ(BBᵀ)⁻¹ of the healthy 3×7 airframe, when B has full rank.
    healthy: Option<SMatrix<f64, FIXED_M, 3>>,
}

impl Pinv {
    pub fn new(af: &Airframe) -> Self {
        let eff_model = Effectiveness::of(af);
        let healthy = eff_model.fixed().and_then(|f| {
            let g = f.b * f.b.transpose();
            full_rank_solver(&g).map(|ldl| {
                let mut p = SMatrix::<f64, FIXED_M, 3>::zeros();
                for k in 0..3 {
                    let y = ldl.solve(&Vector3::ith(k, 1.0));
                    p.set_column(k, &(f.b.transpose() * y));
                }
                p
            })
        });
        Self { eff_model, healthy }
    }
}

/// The LDLᵀ factors of the symmetric positive semi-definite G when G⁻¹ equals the rank-cut
/// G⁺ of [`gram_pinv_apply`]: λ_min(G) ≥ d₀d₁d₂/tr(G)² (the pivots' product is det G and
/// λ_mid λ_max ≤ tr(G)²), so the test below keeps λ_min above both cuts.
fn full_rank_solver(g: &Matrix3<f64>) -> Option<Ldl3> {
    let ldl = Ldl3::new(g)?;
    let tr = g.trace();
    let [d0, d1, d2] = ldl.pivots();
    let lmin_bound = d0 * d1 * d2 / (tr * tr);
    (lmin_bound > SV_EPS * SV_EPS && lmin_bound > GRAM_REL * tr).then_some(ldl)
}

/// y = G⁺ r for the symmetric positive semi-definite 3×3 G: an LDLᵀ solve when G is well
/// conditioned, else through the eigendecomposition with the rank cut.
fn gram_pinv_apply(g: &Matrix3<f64>, r: &Vector3<f64>) -> Vector3<f64> {
    if let Some(ldl) = full_rank_solver(g) {
        return ldl.solve(r);
    }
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

/// Clip `u` into the bounds; true when some free surface moved by more than [`CLIP_TOL`].
fn clip(bounds: &Bounds, u: &mut DVector<f64>) -> bool {
    let mut clipped = false;
    for i in 0..u.len() {
        if bounds.free[i] {
            let c = u[i].clamp(bounds.lo[i], bounds.hi[i]);
            clipped |= (c - u[i]).abs() > CLIP_TOL;
            u[i] = c;
        } else {
            u[i] = bounds.hold[i];
        }
    }
    clipped
}

impl Pinv {
    /// Solve into a caller-owned answer: with `out.u` of the right length, no heap allocation.
    pub fn solve_into(&mut self, req: &Request, bounds: &Bounds, out: &mut Allocation) {
        let b = &self.eff_model.b;
        let m = b.ncols();
        if out.u.len() != m {
            out.u = bounds.hold.clone();
        }
        let clipped = match self.eff_model.fixed() {
            Some(f) => self.solve_fixed(f, req, bounds, &mut out.u),
            None => {
                out.u.copy_from(&bounds.hold);
                let mut r = Vector3::new(req.d_des[0], req.d_des[1], req.d_des[2]);
                for i in 0..m {
                    r -= Vector3::new(b[(0, i)], b[(1, i)], b[(2, i)]) * (req.eff[i] * bounds.hold[i]);
                }
                add_pinv_on_set(b, &req.eff, (0..m).filter(|&i| bounds.free[i]), &r, &mut out.u);
                clip(bounds, &mut out.u)
            }
        };
        out.lambda = self.eff_model.squared_residual(&req.eff, req.rho, &out.u, &req.d_des);
        out.status = if clipped { Status::Inaccurate } else { Status::Optimal };
        out.iterations = 0;
        out.solve_us = 0.0;
    }

    /// The 3×7 path: u = u_h + (BW)_Sᵀ G⁺ r in static matrices (B⁺ r when healthy), clipped.
    fn solve_fixed(
        &self,
        f: &FixedEffectiveness<FIXED_M>,
        req: &Request,
        bounds: &Bounds,
        u: &mut DVector<f64>,
    ) -> bool {
        let hold = SVector::<f64, FIXED_M>::from_fn(|i, _| bounds.hold[i]);
        // (BW)_S: the columns of the surfaces that are not free are zero.
        let bw = SMatrix::<f64, 3, FIXED_M>::from_fn(|r, c| f.b[(r, c)] * req.eff[c]);
        let r = Vector3::new(req.d_des[0], req.d_des[1], req.d_des[2]) - bw * hold;
        let healthy = bounds.free.iter().all(|&x| x) && req.eff.iter().all(|&e| e == 1.0);
        let delta = match &self.healthy {
            Some(p) if healthy => p * r,
            _ => {
                let bws = SMatrix::<f64, 3, FIXED_M>::from_fn(|r, c| if bounds.free[c] { bw[(r, c)] } else { 0.0 });
                bws.transpose() * gram_pinv_apply(&(bws * bws.transpose()), &r)
            }
        };
        for i in 0..FIXED_M {
            u[i] = hold[i] + delta[i];
        }
        clip(bounds, u)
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

//! The squared worst-case residual r²(u) = max_{‖θ‖₂≤ρ} ‖B(Θ)Wu − d‖²
//! (the paper's Eq. 10), computed directly as a trust-region maximisation —
//! a route independent of the SDP, which only bounds it from above.
//!
//! With N = BWu − d and M = [B₁Wu … B_qWu], r² = max_{‖θ‖≤1} ‖N + ρMθ‖².
//! The image of the unit ball under ρM is the ellipsoid {V S z : ‖z‖ ≤ 1}
//! where ρ²MMᵀ = V S² Vᵀ, so the maximisation is over z ∈ ℝ³ only. A convex
//! function is maximised on the sphere; stationarity gives
//! zⱼ = sⱼnⱼ/(μ − sⱼ²) with μ ≥ max sⱼ², n = VᵀN, and μ solves the secular
//! equation Σ zⱼ² = 1 (or the hard case μ = max sⱼ²).

use super::sym3::sym_eigen3;
use crate::airframe::Airframe;
use nalgebra::{DMatrix, DVector, Matrix3, Vector3};

/// The nominal effectiveness B and the uncertainty directions Bⱼ.
#[derive(Debug, Clone)]
pub struct Effectiveness {
    pub b: DMatrix<f64>,
    pub b_unc: Vec<DMatrix<f64>>,
}

impl Effectiveness {
    pub fn of(af: &Airframe) -> Self {
        Self { b: af.b.clone(), b_unc: af.b_unc.clone() }
    }

    /// M(u) = [B₁Wu, …, B_qWu] (3×q), the paper's Eq. 8a.
    pub fn m_matrix(&self, eff: &DVector<f64>, u: &DVector<f64>) -> DMatrix<f64> {
        let wu = eff.component_mul(u);
        let mut m = DMatrix::zeros(3, self.b_unc.len());
        for (j, bj) in self.b_unc.iter().enumerate() {
            m.set_column(j, &(bj * &wu));
        }
        m
    }

    /// N(u) = BWu − d (3), the paper's Eq. 8b.
    pub fn n_vector(&self, eff: &DVector<f64>, u: &DVector<f64>, d: &DVector<f64>) -> DVector<f64> {
        &self.b * eff.component_mul(u) - d
    }

    /// r²(u) = max_{‖θ‖≤ρ} ‖B(Θ)Wu − d‖² (no heap allocation).
    pub fn squared_residual(&self, eff: &DVector<f64>, rho: f64, u: &DVector<f64>, d: &DVector<f64>) -> f64 {
        squared_residual_of(&self.b, &self.b_unc, eff, rho, u, d)
    }
}

/// r²(u) for explicit B and Bⱼ: N = BWu − d and G = ρ² Σⱼ (BⱼWu)(BⱼWu)ᵀ accumulated
/// column by column in fixed-size 3-vectors, then [`max_over_gram`]: no heap allocation.
pub fn squared_residual_of(
    b: &DMatrix<f64>,
    b_unc: &[DMatrix<f64>],
    eff: &DVector<f64>,
    rho: f64,
    u: &DVector<f64>,
    d: &DVector<f64>,
) -> f64 {
    let col = |m: &DMatrix<f64>, i: usize| Vector3::new(m[(0, i)], m[(1, i)], m[(2, i)]);
    let mut n = -Vector3::new(d[0], d[1], d[2]);
    for i in 0..b.ncols() {
        n += col(b, i) * (eff[i] * u[i]);
    }
    let mut g = Matrix3::zeros();
    for bj in b_unc {
        let mut mj = Vector3::zeros();
        for i in 0..bj.ncols() {
            let wu = eff[i] * u[i];
            if wu != 0.0 {
                mj += col(bj, i) * wu;
            }
        }
        g += mj * mj.transpose();
    }
    max_over_gram(&(g * (rho * rho)), &n)
}

/// r²(u) for the airframe's uncertainty structure (no heap allocation).
pub fn squared_residual(af: &Airframe, eff: &DVector<f64>, rho: f64, u: &DVector<f64>, d: &DVector<f64>) -> f64 {
    squared_residual_of(&af.b, &af.b_unc, eff, rho, u, d)
}

/// max_{‖θ‖≤1} ‖n + Pθ‖² for P (3×q).
pub fn max_over_ball(p: &DMatrix<f64>, n: &Vector3<f64>) -> f64 {
    let g: DMatrix<f64> = p * p.transpose();
    max_over_gram(&Matrix3::from_fn(|i, j| g[(i, j)]), n)
}

/// max_{‖θ‖≤1} ‖n + Pθ‖² given only the Gram matrix G = P Pᵀ (3×3): no heap allocation.
///
/// G = V diag(s²) Vᵀ by the closed-form [`sym_eigen3`]; the secular equation
/// ‖z(μ)‖ = 1 is solved by Newton's method on ψ(μ) = 1/‖z(μ)‖ − 1, which is nearly
/// linear in μ (Reinsch 1971; Moré & Sorensen, "Computing a trust region step",
/// SIAM J. Sci. Stat. Comput. 4, 1983), safeguarded by bisection on the bracket.
pub fn max_over_gram(g: &Matrix3<f64>, n: &Vector3<f64>) -> f64 {
    let (values, vectors) = sym_eigen3(g);
    let s2: Vector3<f64> = values.map(|v| v.max(0.0));
    let nv: Vector3<f64> = vectors.transpose() * n;
    let smax2 = s2.max();
    let scale = smax2.max(n.norm_squared()).max(1e-300);
    // G negligible: the cross term 2‖Pᵀn‖ ≤ 2 s_max ‖n‖ must be below rounding too, so the
    // bound is on s_max/‖n‖ (1e-16), not on s_max²/‖n‖² (1e-15 left λ up to 6e-8 short of
    // the worst case: found by the fuzz target allocate_lines, issue 13).
    if smax2 <= 1e-32 * scale {
        return n.norm_squared();
    }
    let value = |z: &Vector3<f64>| (0..3).map(|j| (nv[j] + s2[j].sqrt() * z[j]).powi(2)).sum::<f64>();
    let z_of = |mu: f64| Vector3::from_fn(|j, _| s2[j].sqrt() * nv[j] / (mu - s2[j]));
    // Hard case: no weight on the top direction(s); z there fills the sphere.
    let top = |j: usize| s2[j] >= smax2 * (1.0 - 1e-12);
    let phi_at_top: f64 = (0..3).filter(|&j| !top(j)).map(|j| s2[j] * nv[j].powi(2) / (smax2 - s2[j]).powi(2)).sum();
    let top_weight: f64 = (0..3).filter(|&j| top(j)).map(|j| nv[j].powi(2)).sum();
    let mut best = f64::NEG_INFINITY;
    if top_weight <= 1e-24 * scale && phi_at_top <= 1.0 {
        let mut z = Vector3::zeros();
        for j in (0..3).filter(|&j| !top(j)) {
            z[j] = s2[j].sqrt() * nv[j] / (smax2 - s2[j]);
        }
        let jt = (0..3).find(|&j| top(j)).unwrap_or(0);
        z[jt] = (1.0 - phi_at_top).max(0.0).sqrt();
        best = value(&z);
    }
    // Regular case: φ(μ) = ‖z(μ)‖² decreases from +∞ (or φ_at_top) to 0 on (smax², ∞).
    let phi = |mu: f64| -> (f64, f64) {
        let (mut p, mut dp) = (0.0, 0.0);
        for j in 0..3 {
            let w = 1.0 / (mu - s2[j]);
            let a = s2[j] * nv[j] * nv[j] * w * w;
            p += a;
            dp -= 2.0 * a * w;
        }
        (p, dp)
    };
    let mut lo = smax2;
    let mut hi = smax2 + s2.iter().sum::<f64>().sqrt() * nv.norm() + smax2 + 1e-300;
    while phi(hi).0 > 1.0 {
        hi = smax2 + 2.0 * (hi - smax2);
    }
    let mut mu = hi;
    for _ in 0..100 {
        let (p, dp) = phi(mu);
        if !(p > 0.0 && p.is_finite()) {
            break;
        }
        if p > 1.0 {
            lo = mu;
        } else {
            hi = mu;
        }
        // ψ = φ^{-1/2} − 1, ψ' = −½ φ^{-3/2} φ'.
        let r = 1.0 / p.sqrt();
        let psi = r - 1.0;
        let dpsi = -0.5 * r * r * r * dp;
        let mut next = mu - psi / dpsi;
        if !(next > lo && next < hi) {
            next = 0.5 * (lo + hi);
        }
        if (next - mu).abs() <= 4.0 * f64::EPSILON * mu || hi - lo <= 4.0 * f64::EPSILON * hi {
            mu = next;
            break;
        }
        mu = next;
    }
    if phi(mu).0.is_finite() {
        let z = z_of(mu);
        let nz = z.norm();
        if nz > 0.0 {
            best = best.max(value(&(z / nz)));
        }
    }
    // The top eigen-direction alone, both signs: covers degenerate numerics.
    let jt = s2.imax();
    for sgn in [1.0, -1.0] {
        let mut z = Vector3::zeros();
        z[jt] = sgn;
        best = best.max(value(&z));
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Brute force over a fine grid of the sphere in the q = 2 case.
    #[test]
    fn matches_brute_force_on_circle() {
        let p = DMatrix::from_row_slice(3, 2, &[0.3, -0.1, 0.2, 0.5, 0.0, 0.1]);
        for n in [Vector3::new(1.0, -2.0, 0.5), Vector3::zeros(), Vector3::new(0.0, 0.0, 1e-3)] {
            let exact = max_over_ball(&p, &n);
            let brute = (0..200_000)
                .map(|k| {
                    let t = k as f64 * std::f64::consts::TAU / 200_000.0;
                    {
                        let pt = &p * DVector::from_vec(vec![t.cos(), t.sin()]);
                        (n + Vector3::new(pt[0], pt[1], pt[2])).norm_squared()
                    }
                })
                .fold(f64::NEG_INFINITY, f64::max);
            assert!((exact - brute).abs() <= 1e-8 * (1.0 + brute), "{exact} vs {brute}");
        }
    }
}

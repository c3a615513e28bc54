//! The squared worst-case residual r²(u) = max_{‖θ‖₂≤ρ} ‖B(Θ)Wu − d‖²
//! (the paper's Eq. 10), computed directly as a trust-region maximisation —
//! a route independent of the SDP, which only bounds it from above.
//!
//! With N = BWu − d and M = [B₁Wu … B_qWu], r² = max_{‖θ‖≤1} ‖N + ρMθ‖², which depends on
//! M only through the 3×3 Gram matrix G = ρ²MMᵀ. [`max_over_gram`] solves it through its
//! exact one-dimensional dual (a secular equation in μ ≥ λ_max(G), Newton's method with
//! 3×3 LDLᵀ solves, no eigenvectors); [`max_over_gram_eigen`] is the eigenbasis route kept
//! for the rare degenerate cases. For the 3×7 airframe B and the Bⱼ are held in fixed-size
//! matrices ([`FixedEffectiveness`]), and the `per_surface` structure builds G from the seven
//! columns directly (issue 12). No heap allocation on any of these paths.

use super::sym3::sym_eigen3;
use crate::airframe::Airframe;
use nalgebra::{DMatrix, DVector, Matrix3, SMatrix, SVector, Vector3};

/// Surfaces of the airframe whose problem data the hot paths hold in fixed-size matrices
/// (ADMIRE: 3 moments × 7 surfaces); other airframe files take the dynamic path.
pub const FIXED_M: usize = 7;

/// The nominal effectiveness B and the uncertainty directions Bⱼ.
#[derive(Debug, Clone)]
pub struct Effectiveness {
    pub b: DMatrix<f64>,
    pub b_unc: Vec<DMatrix<f64>>,
    /// The same data in fixed-size form when m = [`FIXED_M`].
    fixed: Option<FixedEffectiveness<FIXED_M>>,
}

impl Effectiveness {
    pub fn of(af: &Airframe) -> Self {
        Self::new(af.b.clone(), af.b_unc.clone())
    }

    pub fn new(b: DMatrix<f64>, b_unc: Vec<DMatrix<f64>>) -> Self {
        let fixed = FixedEffectiveness::new(&b, &b_unc);
        Self { b, b_unc, fixed }
    }

    /// The fixed-size form, when the airframe has [`FIXED_M`] surfaces.
    pub fn fixed(&self) -> Option<&FixedEffectiveness<FIXED_M>> {
        self.fixed.as_ref()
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
        match &self.fixed {
            Some(f) if u.len() == FIXED_M && eff.len() == FIXED_M => {
                let wu = SVector::<f64, FIXED_M>::from_fn(|i, _| eff[i] * u[i]);
                f.squared_residual_wu(&wu, rho, &Vector3::new(d[0], d[1], d[2]))
            }
            _ => squared_residual_of(&self.b, &self.b_unc, eff, rho, u, d),
        }
    }
}

/// B and the Bⱼ of an airframe with M surfaces in fixed-size matrices (issue 12).
#[derive(Debug, Clone)]
pub struct FixedEffectiveness<const M: usize> {
    pub b: SMatrix<f64, 3, M>,
    unc: FixedUncertainty<M>,
}

#[derive(Debug, Clone)]
enum FixedUncertainty<const M: usize> {
    /// Bⱼ = cⱼ eⱼᵀ, j = 1…M (the `per_surface` structure, SPEC §1): column j holds cⱼ, and
    /// G = Σⱼ (cⱼ wⱼuⱼ)(cⱼ wⱼuⱼ)ᵀ.
    PerSurface(SMatrix<f64, 3, M>),
    /// Any other list of Bⱼ.
    Explicit(Vec<SMatrix<f64, 3, M>>),
}

impl<const M: usize> FixedEffectiveness<M> {
    /// None unless B is 3×M.
    pub fn new(b: &DMatrix<f64>, b_unc: &[DMatrix<f64>]) -> Option<Self> {
        if b.nrows() != 3 || b.ncols() != M || b_unc.iter().any(|bj| bj.shape() != (3, M)) {
            return None;
        }
        let fixed = |m: &DMatrix<f64>| SMatrix::<f64, 3, M>::from_fn(|r, c| m[(r, c)]);
        let per_surface = b_unc.len() == M
            && b_unc.iter().enumerate().all(|(j, bj)| (0..M).all(|c| c == j || bj.column(c).iter().all(|&x| x == 0.0)));
        let unc = if per_surface {
            FixedUncertainty::PerSurface(SMatrix::from_fn(|r, c| b_unc[c][(r, c)]))
        } else {
            FixedUncertainty::Explicit(b_unc.iter().map(fixed).collect())
        };
        Some(Self { b: fixed(b), unc })
    }

    /// r²(u) from wu = W u: N = B wu − d, G = ρ² Σⱼ (Bⱼ wu)(Bⱼ wu)ᵀ, then [`max_over_gram`].
    pub fn squared_residual_wu(&self, wu: &SVector<f64, M>, rho: f64, d: &Vector3<f64>) -> f64 {
        let n = self.b * wu - d;
        let mut g = Matrix3::zeros();
        match &self.unc {
            FixedUncertainty::PerSurface(c) => {
                for j in 0..M {
                    let mj = c.column(j) * wu[j];
                    g += mj * mj.transpose();
                }
            }
            FixedUncertainty::Explicit(list) => {
                for bj in list {
                    let mj = bj * wu;
                    g += mj * mj.transpose();
                }
            }
        }
        max_over_gram(&(g * (rho * rho)), &n)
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

/// max_{‖θ‖≤1} ‖n + Pθ‖² given only the Gram matrix G = P Pᵀ (3×3): no heap allocation,
/// no eigendecomposition on the usual path.
///
/// By the S-lemma the maximisation has no duality gap (Boyd & Vandenberghe, *Convex
/// Optimization*, App. B.1), and its dual is the one-dimensional convex problem
///
/// r² = min_{μ ≥ λ_max(G)} f(μ),  f(μ) = μ (1 + nᵀ(μI − G)⁻¹ n),
///
/// with f′(μ) = 1 − φ(μ), φ(μ) = yᵀG y = ‖θ(μ)‖², y = (μI − G)⁻¹ n: every μ > λ_max gives an
/// upper bound, and the minimiser solves the secular equation φ(μ) = 1. Newton's method on
/// ψ(μ) = 1/√φ(μ) − 1, concave and increasing on (λ_max, ∞) (Moré & Sorensen, "Computing a
/// trust region step", SIAM J. Sci. Stat. Comput. 4, 1983), started just above λ_max, rises
/// monotonically to the root; each step is one 3×3 LDLᵀ factorisation of μI − G and two
/// solves. λ_max comes from the trigonometric solution of the characteristic cubic (Smith
/// 1961), with no eigenvectors. When ψ ≥ 0 already at the start (the hard case, e.g. n = 0),
/// the minimiser is λ_max itself and f there is exact to the start's offset from λ_max
/// (about 1e-13 relative); only when the top eigenvalue is nearly repeated there, or a
/// factorisation fails, does it take [`max_over_gram_eigen`].
pub fn max_over_gram(g: &Matrix3<f64>, n: &Vector3<f64>) -> f64 {
    let scale = g.amax();
    if scale == 0.0 {
        return n.norm_squared();
    }
    if !scale.is_finite() {
        return max_over_gram_eigen(g, n);
    }
    let (l_max, l_mid) = top_eigenvalues(&(g / scale));
    let (l_max, l_mid) = (l_max * scale, l_mid * scale);
    // The start: above λ_max by more than the closed form's roundoff.
    let mut mu = l_max + 1e-13 * scale;
    let Some(mut at) = Secular::at(g, n, mu) else {
        return max_over_gram_eigen(g, n);
    };
    if at.phi <= 1.0 {
        // Hard case: f′ ≥ 0 on the whole half-line, the minimum is at λ_max. The start's offset
        // bounds the error only when λ_max itself is accurate, i.e. well separated.
        if l_max - l_mid <= 1e-6 * l_max {
            return max_over_gram_eigen(g, n);
        }
        return at.f;
    }
    for _ in 0..MAX_SECULAR_STEPS {
        // Newton on ψ = φ^{-1/2} − 1: μ ← μ − ψ/ψ′ = μ + 2φ(1 − √φ)/φ′.
        let step = 2.0 * at.phi * (1.0 - at.phi.sqrt()) / at.dphi;
        if !(step.is_finite() && step >= 0.0) {
            break;
        }
        let next = mu + step;
        match Secular::at(g, n, next) {
            Some(s) => {
                (mu, at) = (next, s);
            }
            None => return max_over_gram_eigen(g, n),
        }
        // |φ − 1| ≤ 1e-9 leaves f within ½(φ − 1)²/|φ′| ≈ 1e-18·μ of its minimum.
        if step <= 1e-15 * mu || at.phi <= 1.0 + 1e-9 {
            return at.f;
        }
    }
    if (at.phi - 1.0).abs() <= 1e-6 { at.f } else { max_over_gram_eigen(g, n) }
}

/// Newton steps of [`max_over_gram`] before it hands over to the eigenbasis route.
const MAX_SECULAR_STEPS: usize = 40;

/// The dual function of [`max_over_gram`] at one μ: f(μ), φ(μ) = ‖θ(μ)‖² and φ′(μ).
#[derive(Debug, Clone, Copy)]
struct Secular {
    f: f64,
    phi: f64,
    dphi: f64,
}

impl Secular {
    /// None when μI − G is not positive definite (μ ≤ λ_max up to roundoff).
    fn at(g: &Matrix3<f64>, n: &Vector3<f64>, mu: f64) -> Option<Self> {
        let a = Matrix3::identity() * mu - g;
        let ldl = Ldl3::new(&a)?;
        let y = ldl.solve(n);
        // φ = yᵀGy and φ′ = −2 wᵀGy with w = (μI − G)⁻¹y: G y directly, no cancellation.
        let gy = g * y;
        let w = ldl.solve(&y);
        Some(Self { f: mu * (1.0 + n.dot(&y)), phi: y.dot(&gy), dphi: -2.0 * w.dot(&gy) })
    }
}

/// LDLᵀ factorisation of a symmetric positive definite 3×3 matrix (only its lower triangle
/// is read; Golub & Van Loan, *Matrix Computations*, §4.1): unrolled, no square roots.
#[derive(Debug, Clone, Copy)]
pub struct Ldl3 {
    d: [f64; 3],
    l10: f64,
    l20: f64,
    l21: f64,
}

impl Ldl3 {
    /// None unless every pivot is positive (and finite).
    pub fn new(a: &Matrix3<f64>) -> Option<Self> {
        // `d > 0` is false for NaN too: written as a guard.
        let d0 = a[(0, 0)];
        if d0.is_nan() || d0 <= 0.0 {
            return None;
        }
        let (l10, l20) = (a[(1, 0)] / d0, a[(2, 0)] / d0);
        let d1 = a[(1, 1)] - l10 * l10 * d0;
        if d1.is_nan() || d1 <= 0.0 {
            return None;
        }
        let l21 = (a[(2, 1)] - l20 * l10 * d0) / d1;
        let d2 = a[(2, 2)] - l20 * l20 * d0 - l21 * l21 * d1;
        if !(d2 > 0.0 && d2.is_finite()) {
            return None;
        }
        Some(Self { d: [d0, d1, d2], l10, l20, l21 })
    }

    /// The pivots D of A = L D Lᵀ.
    pub fn pivots(&self) -> [f64; 3] {
        self.d
    }

    /// x = A⁻¹ r.
    pub fn solve(&self, r: &Vector3<f64>) -> Vector3<f64> {
        let z0 = r[0];
        let z1 = r[1] - self.l10 * z0;
        let z2 = r[2] - self.l20 * z0 - self.l21 * z1;
        let x2 = z2 / self.d[2];
        let x1 = z1 / self.d[1] - self.l21 * x2;
        let x0 = z0 / self.d[0] - self.l10 * x1 - self.l20 * x2;
        Vector3::new(x0, x1, x2)
    }
}

/// The two largest eigenvalues (λ_max, λ_mid) of the symmetric `s` (lower triangle read,
/// entries of order 1) by the trigonometric solution of its characteristic cubic (Smith,
/// "Eigenvalues of a symmetric 3 × 3 matrix", Comm. ACM 4(4), 1961): with q = tr S/3,
/// p² = ‖S − qI‖²_F/6 and r = det((S − qI)/p)/2, φ = acos(r)/3, λ_max = q + 2p cos φ and
/// λ_min = q + 2p cos(φ + 2π/3). No eigenvectors.
fn top_eigenvalues(s: &Matrix3<f64>) -> (f64, f64) {
    let (a00, a10, a20, a11, a21, a22) = (s[(0, 0)], s[(1, 0)], s[(2, 0)], s[(1, 1)], s[(2, 1)], s[(2, 2)]);
    let q = (a00 + a11 + a22) / 3.0;
    let (b00, b11, b22) = (a00 - q, a11 - q, a22 - q);
    let p2 = (b00 * b00 + b11 * b11 + b22 * b22 + 2.0 * (a10 * a10 + a20 * a20 + a21 * a21)) / 6.0;
    if p2 <= 0.0 {
        return (q, q);
    }
    let p = p2.sqrt();
    let det = b00 * (b11 * b22 - a21 * a21) - a10 * (a10 * b22 - a21 * a20) + a20 * (a10 * a21 - b11 * a20);
    let r = (det / (2.0 * p2 * p)).clamp(-1.0, 1.0);
    let phi = r.acos() / 3.0;
    let l_max = q + 2.0 * p * phi.cos();
    let l_min = q + 2.0 * p * (phi + 2.0 * std::f64::consts::FRAC_PI_3).cos();
    (l_max, 3.0 * q - l_max - l_min)
}

/// max_{‖θ‖≤1} ‖n + Pθ‖² given only G = P Pᵀ, in the eigenbasis of G: the robust route that
/// [`max_over_gram`] takes in the rare cases its fast route does not cover (a nearly repeated
/// top eigenvalue in the hard case, or a failed bracket). No heap allocation.
///
/// G = V diag(s²) Vᵀ by the closed-form [`sym_eigen3`]; the secular equation
/// ‖z(μ)‖ = 1 is solved by Newton's method on ψ(μ) = 1/‖z(μ)‖ − 1, which is nearly
/// linear in μ (Reinsch 1971; Moré & Sorensen, "Computing a trust region step",
/// SIAM J. Sci. Stat. Comput. 4, 1983), safeguarded by bisection on the bracket.
pub fn max_over_gram_eigen(g: &Matrix3<f64>, n: &Vector3<f64>) -> f64 {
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

//! Closed-form eigendecomposition of a real symmetric 3×3 matrix (issue 12), in place
//! of nalgebra's general iterative [`nalgebra::SymmetricEigen`] on the solvers' hot paths.
//!
//! # The method
//!
//! 1. **Eigenvalues** by the trigonometric solution of the characteristic cubic
//!    (Smith, "Eigenvalues of a symmetric 3 × 3 matrix", Comm. ACM 4(4), 1961; in the
//!    form of Kopp, "Efficient numerical diagonalization of hermitian 3×3 matrices",
//!    Int. J. Mod. Phys. C 19, 2008): with q = tr A/3, p² = ‖A − qI‖²_F/6 and
//!    r = det((A − qI)/p)/2 ∈ [−1, 1], φ = acos(r)/3, the eigenvalues are
//!    q + p xₖ, xₖ = 2cos(φ + 2πk/3), k = 0, 1, 2, the roots of x³ − 3x = 2r. They are
//!    computed without acos and cos: the root of larger |x| by Newton on the cubic (a simple
//!    root in [√3, 2] up to sign), the other two from the deflated quadratic (`cubic_roots`).
//! 2. **Eigenvectors** by Eberly's robust construction ("A Robust Eigensolver for 3 × 3
//!    Symmetric Matrices", Geometric Tools, 2014): the eigenvector of the eigenvalue
//!    that is best separated from the other two is the largest cross product of two
//!    rows of A − λI; the second one is found inside the plane orthogonal to it from a
//!    2×2 problem (well posed also for a repeated pair), the third is their cross product.
//!    The basis is orthonormal by construction, also for repeated eigenvalues.
//! 3. **Refinement**: one cyclic Jacobi sweep (Jacobi 1846; Golub & Van Loan, Matrix
//!    Computations §8.5) on VᵀAV, whose off-diagonal is at roundoff level after step 2;
//!    the eigenvalues returned are the diagonal after the sweep, so that they are
//!    consistent with the vectors to working precision.
//!
//! The matrix is scaled by its largest entry first, so no intermediate over- or
//! underflows. No heap allocation; about 300 flops, on plain arrays, and compiled also for
//! AVX2 (`avx2_twin!`, no FMA: the same bits).

use nalgebra::{Matrix3, Vector3};

/// A 3-vector as the kernels below use it (plain arrays: no generic matrix machinery on
/// the hot path, README "The cold path, sixth round").
type V3 = [f64; 3];

#[inline(always)]
fn dot(a: V3, b: V3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

#[inline(always)]
fn cross(a: V3, b: V3) -> V3 {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}

#[inline(always)]
fn axpby(a: f64, x: V3, b: f64, y: V3) -> V3 {
    [a * x[0] + b * y[0], a * x[1] + b * y[1], a * x[2] + b * y[2]]
}

/// A symmetric 3×3 matrix by its lower triangle: (0,0), (1,0), (2,0), (1,1), (2,1), (2,2).
#[derive(Clone, Copy)]
struct Sym([f64; 6]);

impl Sym {
    #[inline(always)]
    fn mul(&self, v: V3) -> V3 {
        let [a00, a10, a20, a11, a21, a22] = self.0;
        [
            a00 * v[0] + a10 * v[1] + a20 * v[2],
            a10 * v[0] + a11 * v[1] + a21 * v[2],
            a20 * v[0] + a21 * v[1] + a22 * v[2],
        ]
    }
}

avx2_twin! {
    /// Eigenvalues (ascending) and orthonormal eigenvectors (the columns, in the same order)
    /// of the symmetric `a` (only its lower triangle is read): a = V diag(λ) Vᵀ. Dispatched to
    /// an AVX2 build when the CPU has it (no FMA: the same answers to the bit).
    pub fn sym_eigen3 / sym_eigen3_avx2 => sym_eigen3_body(a: &Matrix3<f64>) -> (Vector3<f64>, Matrix3<f64>);
}

#[inline(always)]
fn sym_eigen3_body(a: &Matrix3<f64>) -> (Vector3<f64>, Matrix3<f64>) {
    let e = [a[(0, 0)], a[(1, 0)], a[(2, 0)], a[(1, 1)], a[(2, 1)], a[(2, 2)]];
    let scale = e.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    if scale == 0.0 || !scale.is_finite() {
        return (Vector3::new(e[0], e[3], e[5]), Matrix3::identity());
    }
    let inv = 1.0 / scale;
    let s = Sym(e.map(|x| x * inv));
    // Columns of V.
    let mut v = eberly_vectors(&s);
    // One Jacobi sweep on D = VᵀSV (its off-diagonal at roundoff level after Eberly's basis).
    let sv = [s.mul(v[0]), s.mul(v[1]), s.mul(v[2])];
    // All nine entries, (VᵀS)V as the product associates (the two triangles differ at roundoff).
    let mut d = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            d[i][j] = dot(sv[i], v[j]);
        }
    }
    for (p, q) in [(0, 1), (0, 2), (1, 2)] {
        let apq = d[p][q];
        if apq == 0.0 {
            continue;
        }
        let theta = (d[q][q] - d[p][p]) / (2.0 * apq);
        let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
        let c = 1.0 / (t * t + 1.0).sqrt();
        let sn = t * c;
        // D ← JᵀDJ and V ← VJ for the rotation J (c at (p,p), (q,q); s at (p,q), −s at (q,p)),
        // written out (Golub & Van Loan, Alg. 8.5.2): only rows/columns p and q change.
        let r = 3 - p - q;
        let (drp, drq) = (d[r][p], d[r][q]);
        d[p][p] -= t * apq;
        d[q][q] += t * apq;
        d[p][q] = 0.0;
        d[q][p] = 0.0;
        d[r][p] = c * drp - sn * drq;
        d[p][r] = d[r][p];
        d[r][q] = sn * drp + c * drq;
        d[q][r] = d[r][q];
        let (vp, vq) = (v[p], v[q]);
        v[p] = axpby(c, vp, -sn, vq);
        v[q] = axpby(sn, vp, c, vq);
    }
    // Sort ascending (three compare-exchanges).
    let mut idx = [0usize, 1, 2];
    for (i, j) in [(0, 1), (1, 2), (0, 1)] {
        if d[idx[j]][idx[j]].total_cmp(&d[idx[i]][idx[i]]).is_lt() {
            idx.swap(i, j);
        }
    }
    let values = Vector3::new(d[idx[0]][idx[0]] * scale, d[idx[1]][idx[1]] * scale, d[idx[2]][idx[2]] * scale);
    let [c0, c1, c2] = idx.map(|k| v[k]);
    let vectors = Matrix3::new(c0[0], c1[0], c2[0], c0[1], c1[1], c2[1], c0[2], c1[2], c2[2]);
    (values, vectors)
}

/// The largest eigenvalue of the symmetric `a` (see [`sym_eigen3`]).
pub fn sym_max_eigenvalue3(a: &Matrix3<f64>) -> f64 {
    sym_eigen3(a).0[2]
}

/// Trigonometric eigenvalues (descending) of the scaled symmetric `s` (max |entry| = 1).
#[inline(always)]
fn trig_values(s: &Sym) -> [f64; 3] {
    let [s00, s10, s20, s11, s21, s22] = s.0;
    let q = (s00 + s11 + s22) / 3.0;
    let (b00, b11, b22) = (s00 - q, s11 - q, s22 - q);
    let p2 = (b00 * b00 + b11 * b11 + b22 * b22 + 2.0 * (s10 * s10 + s20 * s20 + s21 * s21)) / 6.0;
    if p2 <= 0.0 {
        return [q, q, q];
    }
    let p = p2.sqrt();
    // det((S − qI)/p)/2, cofactors along the first row.
    let ip = 1.0 / p;
    let (c00, c10, c20, c11, c21, c22) = (b00 * ip, s10 * ip, s20 * ip, b11 * ip, s21 * ip, b22 * ip);
    let det = c00 * (c11 * c22 - c21 * c21) - c10 * (c10 * c22 - c20 * c21) + c20 * (c10 * c21 - c20 * c11);
    let r = (det / 2.0).clamp(-1.0, 1.0);
    let (x_max, x_min) = cubic_roots(r);
    let l_max = q + p * x_max;
    let l_min = q + p * x_min;
    [l_max, 3.0 * q - l_max - l_min, l_min]
}

/// The largest and smallest of the roots xₖ = 2cos(φ + 2πk/3), φ = acos(r)/3, of x³ − 3x = 2r
/// (r ∈ [−1, 1]) without acos and cos (README "The cold path, sixth round"): the root of larger
/// |x|, ±y with y the largest root of y³ − 3y = 2|r|, lies in [√3, 2], where the cubic is convex
/// and increasing with slope ≥ 6 (a simple root for every r), so Newton converges from any start
/// there, monotonically after its first step; the other two are the roots of the deflated
/// x² + x₀x + x₀² − 3 = 0. Newton stops after a step below 1e-8 (its error then about
/// 0.9·step², below roundoff).
#[inline(always)]
fn cubic_roots(r: f64) -> (f64, f64) {
    const SQRT3: f64 = 1.732_050_807_568_877_2;
    let ra = r.abs();
    // y(|r|) interpolated at |r| = 0, 1/2, 1 (√3, 2cos(π/9), 2): within 3e-3 of it.
    let mut y = SQRT3 + ra * (0.321_387 - 0.053_438 * ra);
    for _ in 0..8 {
        let y2 = y * y;
        let step = (y * (y2 - 3.0) - 2.0 * ra) / (3.0 * (y2 - 1.0));
        y -= step;
        if step.abs() <= 1e-8 {
            break;
        }
    }
    let disc = (12.0 - 3.0 * y * y).max(0.0).sqrt();
    if r >= 0.0 { (y, -0.5 * (y + disc)) } else { (0.5 * (y + disc), -y) }
}

/// Eberly's orthonormal eigenvector basis of the scaled symmetric `s`, as columns.
#[inline(always)]
fn eberly_vectors(s: &Sym) -> [V3; 3] {
    let [l_max, l_mid, l_min] = trig_values(s);
    if l_max - l_min <= 0.0 {
        return [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    }
    // The best separated eigenvalue first: the largest when the gap below it is the larger.
    let (l0, l1) = if l_max - l_mid >= l_mid - l_min { (l_max, l_mid) } else { (l_min, l_mid) };
    let v0 = vector_for(s, l0);
    // Orthonormal U, W spanning v0⊥.
    let u = if v0[0].abs() > v0[1].abs() {
        let n = (v0[0] * v0[0] + v0[2] * v0[2]).sqrt();
        [-v0[2] / n, 0.0, v0[0] / n]
    } else {
        let n = (v0[1] * v0[1] + v0[2] * v0[2]).sqrt();
        [0.0, v0[2] / n, -v0[1] / n]
    };
    let w = cross(v0, u);
    let (su, sw) = (s.mul(u), s.mul(w));
    let mut m00 = dot(u, su) - l1;
    let mut m01 = dot(u, sw);
    let mut m11 = dot(w, sw) - l1;
    let v1 = if m00.abs() >= m11.abs() {
        let max = m00.abs().max(m01.abs());
        if max > 0.0 {
            if m00.abs() >= m01.abs() {
                m01 /= m00;
                m00 = 1.0 / (1.0 + m01 * m01).sqrt();
                m01 *= m00;
            } else {
                m00 /= m01;
                m01 = 1.0 / (1.0 + m00 * m00).sqrt();
                m00 *= m01;
            }
            axpby(m01, u, -m00, w)
        } else {
            u
        }
    } else {
        let max = m11.abs().max(m01.abs());
        if max > 0.0 {
            if m11.abs() >= m01.abs() {
                m01 /= m11;
                m11 = 1.0 / (1.0 + m01 * m01).sqrt();
                m01 *= m11;
            } else {
                m11 /= m01;
                m01 = 1.0 / (1.0 + m11 * m11).sqrt();
                m11 *= m01;
            }
            axpby(m11, u, -m01, w)
        } else {
            u
        }
    };
    let v2 = cross(v0, v1);
    [v0, v1, v2]
}

/// Unit eigenvector of the simple eigenvalue `l` of `s`: the largest cross product of
/// two rows of s − lI.
#[inline(always)]
fn vector_for(s: &Sym, l: f64) -> V3 {
    let [s00, s10, s20, s11, s21, s22] = s.0;
    let (r0, r1, r2) = ([s00 - l, s10, s20], [s10, s11 - l, s21], [s20, s21, s22 - l]);
    let c = [cross(r0, r1), cross(r0, r2), cross(r1, r2)];
    let n = [dot(c[0], c[0]), dot(c[1], c[1]), dot(c[2], c[2])];
    let k = if n[0] >= n[1] && n[0] >= n[2] {
        0
    } else if n[1] >= n[2] {
        1
    } else {
        2
    };
    if n[k] > 0.0 {
        let nk = n[k].sqrt();
        c[k].map(|x| x / nk)
    } else {
        [1.0, 0.0, 0.0]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn diagonal_and_zero() {
        let (l, v) = sym_eigen3(&Matrix3::from_diagonal(&Vector3::new(3.0, -1.0, 2.0)));
        assert_eq!(l, Vector3::new(-1.0, 2.0, 3.0));
        assert!((v.transpose() * v - Matrix3::identity()).amax() < 1e-15);
        let (l, _) = sym_eigen3(&Matrix3::zeros());
        assert_eq!(l, Vector3::zeros());
    }

    /// [`cubic_roots`] against the trigonometric closed form 2cos(φ + 2πk/3), φ = acos(r)/3: the
    /// simple root of larger |x| to a few ulps, the deflated one to roundoff amplified by the
    /// conditioning of a near-double root (≈ √(ε/(1 − |r|)), which the closed form shares;
    /// measured: 6.7e-16 and 3.8e-14 at worst on this grid).
    #[test]
    fn cubic_roots_match_the_trigonometric_form() {
        for i in 0..=200_000 {
            let r = -1.0 + 2.0 * i as f64 / 200_000.0;
            let phi = r.acos() / 3.0;
            let (t_max, t_min) = (2.0 * phi.cos(), 2.0 * (phi + 2.0 * std::f64::consts::FRAC_PI_3).cos());
            let (x_max, x_min) = cubic_roots(r);
            for x in [x_max, x_min] {
                assert!(x * x * x - 3.0 * x - 2.0 * r <= 1e-14 * (1.0 + x.abs()), "r = {r}: x = {x}");
            }
            let (simple, other) =
                if r >= 0.0 { ((x_max, t_max), (x_min, t_min)) } else { ((x_min, t_min), (x_max, t_max)) };
            assert!((simple.0 - simple.1).abs() <= 1e-15, "r = {r}: {simple:?}");
            let bound = 1e-14 + 4e-8 * (f64::EPSILON / (1.0 - r.abs()).max(f64::EPSILON)).sqrt();
            assert!((other.0 - other.1).abs() <= bound, "r = {r}: {other:?}");
        }
    }

    /// The dispatched (AVX2 where the CPU has it) and the baseline build give the same bits:
    /// no FMA in either, the same operations in the same order.
    #[test]
    fn avx2_twin_agrees_to_the_bit() {
        let mut x = 0.5f64;
        let mut next = || {
            // A logistic-map sequence in (−1, 1): deterministic, no RNG crate in the lib tests.
            x = 3.99 * x * (1.0 - x);
            2.0 * x - 1.0
        };
        for k in 0..20_000 {
            let c = [Vector3::new(next(), next(), next()), Vector3::new(next(), next(), next())];
            // Gram matrices of rank 1 and 2 (near-double and double eigenvalues) and general ones.
            let a = match k % 3 {
                0 => c[0] * c[0].transpose(),
                1 => c[0] * c[0].transpose() + c[1] * c[1].transpose(),
                _ => Matrix3::new(next(), 0.0, 0.0, next(), next(), 0.0, next(), next(), next()),
            };
            let (l, v) = sym_eigen3(&a);
            let (lb, vb) = sym_eigen3_body(&a);
            assert!(l.iter().zip(&lb).all(|(p, q)| p.to_bits() == q.to_bits()), "{a}");
            assert!(v.iter().zip(&vb).all(|(p, q)| p.to_bits() == q.to_bits()), "{a}");
        }
    }
}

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
//!    q + 2p cos(φ + 2πk/3), k = 0, 1, 2.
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
//! underflows. No heap allocation; about 300 flops.

use nalgebra::{Matrix3, Vector3};

/// Eigenvalues (ascending) and orthonormal eigenvectors (the columns, in the same order)
/// of the symmetric `a` (only its lower triangle is read): a = V diag(λ) Vᵀ.
pub fn sym_eigen3(a: &Matrix3<f64>) -> (Vector3<f64>, Matrix3<f64>) {
    let a =
        Matrix3::new(a[(0, 0)], a[(1, 0)], a[(2, 0)], a[(1, 0)], a[(1, 1)], a[(2, 1)], a[(2, 0)], a[(2, 1)], a[(2, 2)]);
    let scale = a.amax();
    if scale == 0.0 || !scale.is_finite() {
        return (a.diagonal(), Matrix3::identity());
    }
    let s = a * (1.0 / scale);
    let mut v = eberly_vectors(&s);
    // One Jacobi sweep on D = VᵀSV.
    let mut d = v.transpose() * s * v;
    for (p, q) in [(0, 1), (0, 2), (1, 2)] {
        let apq = d[(p, q)];
        if apq == 0.0 {
            continue;
        }
        let theta = (d[(q, q)] - d[(p, p)]) / (2.0 * apq);
        let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
        let c = 1.0 / (t * t + 1.0).sqrt();
        let sn = t * c;
        // D ← JᵀDJ and V ← VJ for the rotation J (c at (p,p), (q,q); s at (p,q), −s at (q,p)),
        // written out (Golub & Van Loan, Alg. 8.5.2): only rows/columns p and q change.
        let r = 3 - p - q;
        let (drp, drq) = (d[(r, p)], d[(r, q)]);
        d[(p, p)] -= t * apq;
        d[(q, q)] += t * apq;
        d[(p, q)] = 0.0;
        d[(q, p)] = 0.0;
        d[(r, p)] = c * drp - sn * drq;
        d[(p, r)] = d[(r, p)];
        d[(r, q)] = sn * drp + c * drq;
        d[(q, r)] = d[(r, q)];
        for i in 0..3 {
            let (vp, vq) = (v[(i, p)], v[(i, q)]);
            v[(i, p)] = c * vp - sn * vq;
            v[(i, q)] = sn * vp + c * vq;
        }
    }
    // Sort ascending (three compare-exchanges).
    let mut idx = [0usize, 1, 2];
    for (i, j) in [(0, 1), (1, 2), (0, 1)] {
        if d[(idx[j], idx[j])].total_cmp(&d[(idx[i], idx[i])]).is_lt() {
            idx.swap(i, j);
        }
    }
    let values = Vector3::new(d[(idx[0], idx[0])], d[(idx[1], idx[1])], d[(idx[2], idx[2])]) * scale;
    let vectors = Matrix3::from_columns(&[
        v.column(idx[0]).into_owned(),
        v.column(idx[1]).into_owned(),
        v.column(idx[2]).into_owned(),
    ]);
    (values, vectors)
}

/// The largest eigenvalue of the symmetric `a` (see [`sym_eigen3`]).
pub fn sym_max_eigenvalue3(a: &Matrix3<f64>) -> f64 {
    sym_eigen3(a).0[2]
}

/// Trigonometric eigenvalues (descending) of the scaled symmetric `s` (max |entry| = 1).
fn trig_values(s: &Matrix3<f64>) -> [f64; 3] {
    let q = s.trace() / 3.0;
    let b = s - Matrix3::identity() * q;
    let p2 = (b[(0, 0)].powi(2)
        + b[(1, 1)].powi(2)
        + b[(2, 2)].powi(2)
        + 2.0 * (b[(1, 0)].powi(2) + b[(2, 0)].powi(2) + b[(2, 1)].powi(2)))
        / 6.0;
    if p2 <= 0.0 {
        return [q, q, q];
    }
    let p = p2.sqrt();
    let r = ((b * (1.0 / p)).determinant() / 2.0).clamp(-1.0, 1.0);
    let phi = r.acos() / 3.0;
    let l_max = q + 2.0 * p * phi.cos();
    let l_min = q + 2.0 * p * (phi + 2.0 * std::f64::consts::FRAC_PI_3).cos();
    [l_max, 3.0 * q - l_max - l_min, l_min]
}

/// Eberly's orthonormal eigenvector basis of the scaled symmetric `s`.
fn eberly_vectors(s: &Matrix3<f64>) -> Matrix3<f64> {
    let [l_max, l_mid, l_min] = trig_values(s);
    if l_max - l_min <= 0.0 {
        return Matrix3::identity();
    }
    // The best separated eigenvalue first: the largest when the gap below it is the larger.
    let (l0, l1) = if l_max - l_mid >= l_mid - l_min { (l_max, l_mid) } else { (l_min, l_mid) };
    let v0 = vector_for(s, l0);
    // Orthonormal U, W spanning v0⊥.
    let u = if v0.x.abs() > v0.y.abs() {
        Vector3::new(-v0.z, 0.0, v0.x) / (v0.x * v0.x + v0.z * v0.z).sqrt()
    } else {
        Vector3::new(0.0, v0.z, -v0.y) / (v0.y * v0.y + v0.z * v0.z).sqrt()
    };
    let w = v0.cross(&u);
    let (su, sw) = (s * u, s * w);
    let mut m00 = u.dot(&su) - l1;
    let mut m01 = u.dot(&sw);
    let mut m11 = w.dot(&sw) - l1;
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
            u * m01 - w * m00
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
            u * m11 - w * m01
        } else {
            u
        }
    };
    let v2 = v0.cross(&v1);
    Matrix3::from_columns(&[v0, v1, v2])
}

/// Unit eigenvector of the simple eigenvalue `l` of `s`: the largest cross product of
/// two rows of s − lI.
fn vector_for(s: &Matrix3<f64>, l: f64) -> Vector3<f64> {
    let m = s - Matrix3::identity() * l;
    let (r0, r1, r2) = (m.row(0).transpose(), m.row(1).transpose(), m.row(2).transpose());
    let c = [r0.cross(&r1), r0.cross(&r2), r1.cross(&r2)];
    let n = [c[0].norm_squared(), c[1].norm_squared(), c[2].norm_squared()];
    let k = if n[0] >= n[1] && n[0] >= n[2] {
        0
    } else if n[1] >= n[2] {
        1
    } else {
        2
    };
    if n[k] > 0.0 { c[k] / n[k].sqrt() } else { Vector3::x() }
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
}

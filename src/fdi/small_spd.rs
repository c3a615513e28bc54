//! The GLR fits' normal equations (issue 12, a cheaper bank): N θ = g with N the
//! 2 × 2 (one surface) or 4 × 4 (two) information matrix Σ ρᵀ S⁻¹ ρ of a
//! hypothesis, some coefficients fixed at a bound. Solved on the free block only,
//! by Cholesky (Golub & Van Loan, *Matrix Computations*, 4th ed., Alg. 4.2.1; N is
//! symmetric positive definite once regularised; one surface's 2 × 2 in closed form),
//! instead of a 4 × 4 inverse of a
//! matrix padded with unit diagonals: the same answer to rounding, a few dozen
//! flops for one surface instead of a cofactor inverse.

use nalgebra::{Matrix4, Vector4};

/// θ and the variances diag(N⁻¹) of the regularised system
/// (N + (1e-9 tr N + 1e-12) I) θ = g over the first `dim` coordinates, with the
/// coordinates of `fixed` held at their values (variance 0): the free block solves
/// N_FF θ_F = g_F − N_{F,fixed} θ_fixed. Coordinates from `dim` on are 0. None when
/// the free block is not positive definite (then no fit: as a singular inverse). The
/// variances are left 0 unless `with_var` (the same θ either way).
pub(super) fn solve_fixed(
    n: &Matrix4<f64>,
    g: &Vector4<f64>,
    dim: usize,
    fixed: &[(usize, f64)],
    with_var: bool,
) -> Option<(Vector4<f64>, Vector4<f64>)> {
    let mut theta = Vector4::zeros();
    let mut var = Vector4::zeros();
    let tr = (0..dim).map(|k| n[(k, k)]).sum::<f64>();
    let reg = 1e-9 * tr + 1e-12;
    if dim == 2 {
        // One surface: the 2 × 2 in closed form, or 1 × 1 with its effectiveness fixed.
        let (a, b, d) = (n[(0, 0)] + reg, n[(1, 0)], n[(1, 1)] + reg);
        match fixed {
            [] => {
                let det = a * d - b * b;
                if !(det > 0.0 && a > 0.0 && det.is_finite()) {
                    return None;
                }
                theta[0] = (d * g[0] - b * g[1]) / det;
                theta[1] = (a * g[1] - b * g[0]) / det;
                if with_var {
                    var[0] = d / det;
                    var[1] = a / det;
                }
                return Some((theta, var));
            }
            [(0, a0)] => {
                if !(d.is_finite() && d > 0.0) {
                    return None;
                }
                theta[0] = *a0;
                theta[1] = (g[1] - b * a0) / d;
                if with_var {
                    var[1] = 1.0 / d;
                }
                return Some((theta, var));
            }
            _ => {}
        }
    }
    // The free coordinates, in order.
    let mut free = [0usize; 4];
    let mut nf = 0;
    for k in 0..dim {
        match fixed.iter().find(|f| f.0 == k) {
            Some(&(_, a)) => theta[k] = a,
            None => {
                free[nf] = k;
                nf += 1;
            }
        }
    }
    let free = &free[..nf];
    // The free block's right-hand side, less the fixed coordinates' coupling.
    let mut rhs = [0.0; 4];
    for (r, &kr) in free.iter().enumerate() {
        rhs[r] = g[kr] - fixed.iter().map(|&(k, a)| n[(kr, k)] * a).sum::<f64>();
    }
    // Cholesky N_FF = L Lᵀ (lower triangle of N used).
    let mut l = [[0.0f64; 4]; 4];
    for c in 0..nf {
        let d = n[(free[c], free[c])] + reg - l[c][..c].iter().map(|v| v * v).sum::<f64>();
        if !(d.is_finite() && d > 0.0) {
            return None;
        }
        let dc = d.sqrt();
        l[c][c] = dc;
        for r in c + 1..nf {
            let v = n[(free[r], free[c])] - l[r][..c].iter().zip(&l[c][..c]).map(|(a, b)| a * b).sum::<f64>();
            l[r][c] = v / dc;
        }
    }
    // L z = rhs, Lᵀ θ_F = z.
    let mut z = [0.0; 4];
    for r in 0..nf {
        let mut v = rhs[r];
        for j in 0..r {
            v -= l[r][j] * z[j];
        }
        z[r] = v / l[r][r];
    }
    for r in (0..nf).rev() {
        let mut v = z[r];
        for j in r + 1..nf {
            v -= l[j][r] * theta[free[j]];
        }
        theta[free[r]] = v / l[r][r];
    }
    if !with_var {
        return Some((theta, var));
    }
    // diag(N_FF⁻¹) = column sums of squares of L⁻¹ (N⁻¹ = L⁻ᵀ L⁻¹).
    let mut li = [[0.0f64; 4]; 4];
    for c in 0..nf {
        li[c][c] = 1.0 / l[c][c];
        for r in c + 1..nf {
            let mut v = 0.0;
            for j in c..r {
                v -= l[r][j] * li[j][c];
            }
            li[r][c] = v / l[r][r];
        }
    }
    for c in 0..nf {
        var[free[c]] = (c..nf).map(|r| li[r][c] * li[r][c]).sum();
    }
    Some((theta, var))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Against the definition, by nalgebra's general inverse: the regularised system with the
    /// fixed rows replaced by θₖ = a (the bordered form the bank used before).
    fn by_inverse(
        n: &Matrix4<f64>,
        g: &Vector4<f64>,
        dim: usize,
        fixed: &[(usize, f64)],
    ) -> (Vector4<f64>, Vector4<f64>) {
        let tr = (0..dim).map(|k| n[(k, k)]).sum::<f64>();
        let mut nc = *n;
        let mut gc = *g;
        for k in 0..4 {
            nc[(k, k)] += if k < dim { 1e-9 * tr + 1e-12 } else { 1.0 };
        }
        for k in dim..4 {
            gc[k] = 0.0;
            for j in 0..4 {
                if j != k {
                    nc[(k, j)] = 0.0;
                    nc[(j, k)] = 0.0;
                }
            }
        }
        for &(k, a) in fixed {
            for j in 0..4 {
                gc[j] -= n[(j, k)] * a;
            }
        }
        for &(k, a) in fixed {
            for j in 0..4 {
                nc[(k, j)] = 0.0;
                nc[(j, k)] = 0.0;
            }
            nc[(k, k)] = 1.0;
            gc[k] = a;
        }
        let inv = nc.try_inverse().unwrap();
        let mut var = inv.diagonal();
        for &(k, _) in fixed {
            var[k] = 0.0;
        }
        for k in dim..4 {
            var[k] = 0.0;
        }
        (inv * gc, var)
    }

    #[test]
    fn agrees_with_the_bordered_inverse() {
        // A fixed SPD 4 × 4 (ρᵀρ of a 6 × 4 ρ) and g.
        let rho =
            nalgebra::Matrix6x4::from_fn(|r, c| ((r * 7 + c * 3) % 5) as f64 - 1.7 + 0.3 * (r as f64) * (c as f64));
        let n = rho.transpose() * rho;
        let g = Vector4::new(1.5, -2.0, 0.7, 3.1);
        let cases: [(usize, &[(usize, f64)]); 6] =
            [(2, &[]), (2, &[(0, -0.4)]), (4, &[]), (4, &[(0, 0.2)]), (4, &[(2, -1.0)]), (4, &[(0, 0.1), (2, -0.3)])];
        for (dim, fixed) in cases {
            // As the bank passes it: zero outside the hypothesis's block.
            let n = Matrix4::from_fn(|r, c| if r < dim && c < dim { n[(r, c)] } else { 0.0 });
            let (t, v) = solve_fixed(&n, &g, dim, fixed, true).unwrap();
            let (t1, v1) = solve_fixed(&n, &g, dim, fixed, false).unwrap();
            assert_eq!((t1, v1), (t, Vector4::zeros()));
            let (t0, v0) = by_inverse(&n, &g, dim, fixed);
            assert!((t - t0).amax() < 1e-9 * t0.amax().max(1.0), "dim {dim} fixed {fixed:?}: {t} vs {t0}");
            assert!((v - v0).amax() < 1e-9 * v0.amax().max(1.0), "dim {dim} fixed {fixed:?}: {v} vs {v0}");
            for &(k, a) in fixed {
                assert_eq!((t[k], v[k]), (a, 0.0));
            }
        }
        // Not positive definite: no fit.
        assert!(solve_fixed(&Matrix4::from_diagonal(&Vector4::new(-1.0, 1.0, 1.0, 1.0)), &g, 2, &[], true).is_none());
    }
}

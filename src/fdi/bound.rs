//! A bound that rules pair hypotheses out without fitting them (issue 12, a bank 3×
//! cheaper).
//!
//! At a candidate τ the GLR of any hypothesis is 2θᵀg − θᵀNθ for some θ (its fit), with N
//! and g the hypothesis's block of Σ ρᵀS⁻¹ρ and Σ ρᵀS⁻¹e. A pair's block is a principal
//! block of the block N_F, g_F of all the free surfaces' columns F, and a pair's θ is a θ
//! on F that is zero off the pair, so for every pair and every θ (completing the square,
//! N_F ≻ 0)
//!
//!   2θᵀg − θᵀNθ = g_Fᵀ N_F⁻¹ g_F − (θ − N_F⁻¹g_F)ᵀ N_F (θ − N_F⁻¹g_F) ≤ g_Fᵀ N_F⁻¹ g_F,
//!
//! the sum of squares explained by all of F's signatures at once (the regularisation and
//! the bounds of the fits change θ only, so the bound holds for the fitted GLRs too). A pair
//! is declared only when it explains `pair_margin` more than the best single hypothesis, so
//! at a candidate whose bound is below that no pair can be chosen and none is fitted there.
//!
//! g_Fᵀ N_F⁻¹ g_F = ‖z‖², L z = g_F, N_F = L Lᵀ (Cholesky, Golub & Van Loan, *Matrix
//! Computations*, 4th ed., Alg. 4.2.1), for all candidates at once (the candidate is the
//! innermost index, as in [`Signatures`]). Its rounding error: the computed L and z are
//! exact for N_F + ΔN with |ΔN| ≤ 3(f + 1)u |L||Lᵀ| (Higham, *Accuracy and Stability of
//! Numerical Algorithms*, 2nd ed., Thm. 10.3 and 8.5; f = |F|, u the unit roundoff), so to
//! first order ‖z‖² is off by at most 3(f + 1)u ‖|Lᵀ||θ̂|‖², θ̂ = L⁻ᵀz; the bound adds four
//! times that and 1e-9 relative, and is +∞ where that is not small against ‖z‖² or a pivot
//! is not positive (then every pair is fitted there, as before).

use super::signature::Signatures;

/// The bound per candidate and the buffers of its computation, sized at construction.
pub(super) struct PairBound {
    ns: usize,
    /// L (f × f, lower: (r, c, s) at (r·2m + c)·ns + s), z and θ̂ ((c, s) at c·ns + s).
    l: Vec<f64>,
    z: Vec<f64>,
    t: Vec<f64>,
    /// Two rows of per-candidate scratch and the failure flags.
    v: Vec<f64>,
    row: Vec<f64>,
    bad: Vec<bool>,
    m2: usize,
    /// The bound per candidate (+∞: none).
    pub ub: Vec<f64>,
}

impl PairBound {
    /// For `m` surfaces and `ns` candidates.
    pub fn new(m: usize, ns: usize) -> Self {
        let m2 = 2 * m;
        Self {
            ns,
            l: vec![0.0; m2 * m2 * ns],
            z: vec![0.0; m2 * ns],
            t: vec![0.0; m2 * ns],
            v: vec![0.0; ns],
            row: vec![0.0; ns],
            bad: vec![false; ns],
            m2,
            ub: vec![f64::INFINITY; ns],
        }
    }

    /// [`ub`](Self::ub) for the columns `cols` (ascending) of every candidate's sums.
    pub fn compute(&mut self, sig: &Signatures, cols: &[usize]) {
        let (ns, m2, f) = (self.ns, self.m2, cols.len());
        let (gram, rhs) = sig.sums();
        let nf = |a: usize, b: usize| {
            let (r, c) = (cols[a].min(cols[b]), cols[a].max(cols[b]));
            &gram[(r * m2 + c) * ns..(r * m2 + c + 1) * ns]
        };
        let at = |r: usize, c: usize| (r * m2 + c) * ns..(r * m2 + c + 1) * ns;
        self.bad.fill(false);
        // N_F = L Lᵀ, column by column.
        for c in 0..f {
            self.v.copy_from_slice(nf(c, c));
            for k in 0..c {
                for (v, l) in self.v.iter_mut().zip(&self.l[at(c, k)]) {
                    *v -= l * l;
                }
            }
            for (s, v) in self.v.iter_mut().enumerate() {
                if !(*v > 0.0 && v.is_finite()) {
                    self.bad[s] = true;
                    *v = 1.0;
                }
                *v = v.sqrt();
            }
            self.l[at(c, c)].copy_from_slice(&self.v);
            for r in c + 1..f {
                self.v.copy_from_slice(nf(r, c));
                for k in 0..c {
                    let (lr, lc) = (&self.l[at(r, k)], &self.l[at(c, k)]);
                    for ((v, a), b) in self.v.iter_mut().zip(lr).zip(lc) {
                        *v -= a * b;
                    }
                }
                let (head, tail) = self.l.split_at_mut(at(r, c).start);
                let d = &head[at(c, c)];
                for ((o, v), d) in tail[..ns].iter_mut().zip(&self.v).zip(d) {
                    *o = v / d;
                }
            }
        }
        // L z = g_F, ‖z‖².
        self.ub.fill(0.0);
        for c in 0..f {
            self.v.copy_from_slice(&rhs[cols[c] * ns..(cols[c] + 1) * ns]);
            for k in 0..c {
                for ((v, l), z) in self.v.iter_mut().zip(&self.l[at(c, k)]).zip(&self.z[k * ns..(k + 1) * ns]) {
                    *v -= l * z;
                }
            }
            let zc = &mut self.z[c * ns..(c + 1) * ns];
            for (((z, v), d), u) in zc.iter_mut().zip(&self.v).zip(&self.l[at(c, c)]).zip(self.ub.iter_mut()) {
                *z = v / d;
                *u += *z * *z;
            }
        }
        // Lᵀ θ̂ = z, then the first-order error ‖|Lᵀ||θ̂|‖² (into v).
        for c in (0..f).rev() {
            let (head, tail) = self.t.split_at_mut((c + 1) * ns);
            let tc = &mut head[c * ns..];
            tc.copy_from_slice(&self.z[c * ns..(c + 1) * ns]);
            for r in c + 1..f {
                for ((t, l), tr) in tc.iter_mut().zip(&self.l[at(r, c)]).zip(&tail[(r - c - 1) * ns..(r - c) * ns]) {
                    *t -= l * tr;
                }
            }
            for (t, d) in tc.iter_mut().zip(&self.l[at(c, c)]) {
                *t /= d;
            }
        }
        self.v.fill(0.0);
        for c in 0..f {
            self.row.fill(0.0);
            for r in c..f {
                for ((x, l), t) in self.row.iter_mut().zip(&self.l[at(r, c)]).zip(&self.t[r * ns..(r + 1) * ns]) {
                    *x += l.abs() * t.abs();
                }
            }
            for (v, x) in self.v.iter_mut().zip(&self.row) {
                *v += x * x;
            }
        }
        let gamma = 3.0 * (f as f64 + 1.0) * f64::EPSILON / 2.0;
        for ((u, e), bad) in self.ub.iter_mut().zip(&self.v).zip(&self.bad) {
            let err = 4.0 * gamma * e;
            *u = if *bad || !u.is_finite() || !(err <= 1e-6 * (*u + 1.0)) {
                f64::INFINITY
            } else {
                *u + err + 1e-9 * (*u + 1.0)
            };
        }
    }
}

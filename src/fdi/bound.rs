//! A bound that rules pair hypotheses out without fitting them (issue 12, a bank 3×
//! cheaper).
//!
//! At a candidate τ the GLR of any hypothesis is 2θᵀg − θᵀNθ for some θ (its fit), with N
//! and g the hypothesis's block of Σ ρᵀS⁻¹ρ and Σ ρᵀS⁻¹e. A pair's signature columns are
//! linear combinations of the columns F = (the free surfaces' effectiveness columns, the
//! three q columns of a unit moment offset; `signature.rs`: ρ e_cᵢ = ρ_q bᵢ): ρ_pair θ =
//! ρ_F T θ, so the pair's 2θᵀg − θᵀNθ is F's at Tθ, and for every pair and every θ
//! (completing the square, N_F ≻ 0)
//!
//!   2θᵀg − θᵀNθ = g_Fᵀ N_F⁻¹ g_F − (Tθ − N_F⁻¹g_F)ᵀ N_F (Tθ − N_F⁻¹g_F) ≤ g_Fᵀ N_F⁻¹ g_F,
//!
//! the sum of squares explained by all of F's signatures at once (the regularisation and
//! the bounds of the fits change θ only, so the bound holds for the fitted GLRs too). A pair
//! is declared only when it explains `pair_margin` more than the best single hypothesis, so
//! at a candidate whose bound is below that no pair can be chosen and none is fitted there.
//!
//! g_Fᵀ N_F⁻¹ g_F ≤ ‖z‖², L z = g_F, L Lᵀ = N_F − σI (Cholesky, Golub & Van Loan, *Matrix
//! Computations*, 4th ed., Alg. 4.2.1), for all candidates at once (the candidate is the
//! innermost index, as in [`Signatures`]). The shift σ makes the computed ‖z‖² an upper
//! bound despite rounding: the computed L and z are exact for N_F − σI + ΔN with
//! ‖ΔN‖₂ ≤ 3(f + 1)u ‖L‖²_F ≈ 3(f + 1)u tr N_F (Higham, *Accuracy and Stability of Numerical
//! Algorithms*, 2nd ed., Thm. 10.3 and 8.5; f = |F|, u the unit roundoff), so with
//! σ = 6(f + 1)u tr N_F that matrix is ⪯ N_F and its quadratic form in g_F is ≥ g_Fᵀ N_F⁻¹
//! g_F. Where a pivot is not positive (N_F singular to within σ) the bound is +∞ and every
//! pair is fitted there, as before.

use super::signature::Signatures;

/// The bound per candidate and the buffers of its computation, sized at construction.
pub(super) struct PairBound {
    ns: usize,
    /// The sums' column count (stride of L's rows).
    nb: usize,
    /// L (f × f, lower: (r, c, s) at (r·nb + c)·ns + s) and z ((c, s) at c·ns + s).
    l: Vec<f64>,
    z: Vec<f64>,
    /// Per-candidate scratch: a row, σ, and the failure flags.
    v: Vec<f64>,
    sigma: Vec<f64>,
    bad: Vec<bool>,
    /// The bound per candidate (+∞: none).
    pub ub: Vec<f64>,
}

impl PairBound {
    /// For sums over `nb` columns and `ns` candidates.
    pub fn new(nb: usize, ns: usize) -> Self {
        Self {
            ns,
            nb,
            l: vec![0.0; nb * nb * ns],
            z: vec![0.0; nb * ns],
            v: vec![0.0; ns],
            sigma: vec![0.0; ns],
            bad: vec![false; ns],
            ub: vec![f64::INFINITY; ns],
        }
    }

    avx2_twin! {
        /// [`ub`](Self::ub) for the followed columns `cols` (ascending; see
        /// [`Signatures::sums`]) of every candidate (4 per instruction in the AVX2 build).
        pub fn compute / compute_avx2 => compute_body(&mut self, sig: &Signatures, cols: &[usize]);
    }

    /// [`compute`](Self::compute)'s body (the baseline build; for the tests too).
    #[inline(always)]
    pub(super) fn compute_body(&mut self, sig: &Signatures, cols: &[usize]) {
        let (ns, f) = (self.ns, cols.len());
        let (gram, rhs, nb) = sig.sums();
        debug_assert_eq!(nb, self.nb);
        let nf = |a: usize, b: usize| {
            let (r, c) = (cols[a].min(cols[b]), cols[a].max(cols[b]));
            &gram[(r * nb + c) * ns..(r * nb + c + 1) * ns]
        };
        let at = |r: usize, c: usize| (r * nb + c) * ns..(r * nb + c + 1) * ns;
        self.bad.fill(false);
        // σ = 6(f + 1)u tr N_F.
        self.sigma.fill(0.0);
        for c in 0..f {
            for (t, d) in self.sigma.iter_mut().zip(nf(c, c)) {
                *t += d;
            }
        }
        let gamma = 6.0 * (f as f64 + 1.0) * f64::EPSILON / 2.0;
        for t in self.sigma.iter_mut() {
            *t = gamma * t.abs();
        }
        // N_F − σI = L Lᵀ, column by column.
        for c in 0..f {
            for ((v, d), t) in self.v.iter_mut().zip(nf(c, c)).zip(&self.sigma) {
                *v = d - t;
            }
            sub_products(&mut self.v, c, |k| &self.l[at(c, k)], |k| &self.l[at(c, k)]);
            for (v, bad) in self.v.iter_mut().zip(self.bad.iter_mut()) {
                if !(*v > 0.0 && v.is_finite()) {
                    *bad = true;
                    *v = 1.0;
                }
                *v = v.sqrt();
            }
            self.l[at(c, c)].copy_from_slice(&self.v);
            for r in c + 1..f {
                self.v.copy_from_slice(nf(r, c));
                sub_products(&mut self.v, c, |k| &self.l[at(r, k)], |k| &self.l[at(c, k)]);
                let (head, tail) = self.l.split_at_mut(at(r, c).start);
                for ((o, v), d) in tail[..ns].iter_mut().zip(&self.v).zip(&head[at(c, c)]) {
                    *o = v / d;
                }
            }
        }
        // L z = g_F, ‖z‖².
        self.ub.fill(0.0);
        for c in 0..f {
            self.v.copy_from_slice(&rhs[cols[c] * ns..(cols[c] + 1) * ns]);
            sub_products(&mut self.v, c, |k| &self.l[at(c, k)], |k| &self.z[k * ns..(k + 1) * ns]);
            let zc = &mut self.z[c * ns..(c + 1) * ns];
            for (((z, v), d), u) in zc.iter_mut().zip(&self.v).zip(&self.l[at(c, c)]).zip(self.ub.iter_mut()) {
                *z = v / d;
                *u += *z * *z;
            }
        }
        // The sum's own rounding (f terms): 1e-9 relative, far above f·u.
        for (u, bad) in self.ub.iter_mut().zip(&self.bad) {
            *u = if *bad || !u.is_finite() { f64::INFINITY } else { *u * (1.0 + 1e-9) };
        }
    }
}

/// v −= Σ_{k < c} a(k) ∘ b(k), per candidate in the order of k (the same numbers as one k at
/// a time), four k per pass over the candidates so that v is loaded and stored once for them.
#[inline(always)]
fn sub_products<'a>(v: &mut [f64], c: usize, a: impl Fn(usize) -> &'a [f64], b: impl Fn(usize) -> &'a [f64]) {
    let mut k = 0;
    while k + 4 <= c {
        sub_rows::<4>(v, std::array::from_fn(|q| a(k + q)), std::array::from_fn(|q| b(k + q)));
        k += 4;
    }
    while k < c {
        sub_rows::<1>(v, [a(k)], [b(k)]);
        k += 1;
    }
}

/// v −= Σ_q a_q ∘ b_q over `J` pairs of rows, in the order given.
#[inline(always)]
fn sub_rows<const J: usize>(v: &mut [f64], a: [&[f64]; J], b: [&[f64]; J]) {
    let ns = v.len();
    let (a, b) = (a.map(|x| &x[..ns]), b.map(|x| &x[..ns]));
    for s in 0..ns {
        let mut x = v[s];
        for q in 0..J {
            x -= a[q][s] * b[q][s];
        }
        v[s] = x;
    }
}

//! The one-surface GLR fits of every onset candidate at once (issue 12: the bank runs on the
//! gateway's path when the simulator answers at once).
//!
//! For surface i at candidate τ the fit is the box-constrained maximum of 2θᵀg − θᵀNθ over
//! θ = (a, c), with N the 2 × 2 block of Σ ρᵀS⁻¹ρ at (aᵢ, cᵢ), g that of Σ ρᵀS⁻¹e, and the
//! effectiveness φᵢ⁰ + a in [0, 1 + ρ] (`Fdi::fit_constrained`, `small_spd::solve_fixed`):
//! the free 2 × 2 solve of the regularised N, then, when φᵢ⁰ + a is outside its range, a
//! fixed at the bound and c from the 1 × 1 rest. Here the same expressions, in the same
//! order, run over all candidates in one loop (the candidate innermost, as in
//! [`Signatures`]), with the branch taken per lane as a select, so that the AVX2 build does
//! four candidates per instruction. The GLR of each candidate is then the same number to
//! the bit as the scalar fit's (`single_fits_equal_the_scalar_fit_to_the_bit`); the
//! detector picks the best and refits it with its variances by the scalar path.
//!
//! Every sum here has at most two nonzero terms, so it is the same number whatever the
//! order of the scalar path's 4-vector products (their padding is exactly zero).

use super::signature::Signatures;

/// The GLR per candidate of one surface's fit, and where the fit exists.
pub(super) struct SingleFits {
    /// The GLR statistic per candidate; read only where `ok`.
    pub glr: Vec<f64>,
    /// The candidate is followed with at least the minimum length and its normal equations
    /// are positive definite (the scalar fit is `Some` exactly there).
    pub ok: Vec<bool>,
    /// The normal equations are positive definite (1) or not (0), per candidate.
    valid: Vec<f64>,
}

impl SingleFits {
    /// For `ns` candidates.
    pub fn new(ns: usize) -> Self {
        Self { glr: vec![0.0; ns], ok: vec![false; ns], valid: vec![0.0; ns] }
    }

    avx2_twin! {
        /// [`glr`](Self::glr) and [`ok`](Self::ok) of surface `i` at every candidate with at
        /// least `min_len` samples, the effectiveness bounded by [0, `phi_max`].
        pub fn compute / compute_avx2 => compute_body(
            &mut self,
            sig: &Signatures,
            i: usize,
            min_len: usize,
            phi_max: f64,
        );
    }

    /// [`compute`](Self::compute)'s body (the baseline build; for the tests too).
    #[inline(always)]
    pub(super) fn compute_body(&mut self, sig: &Signatures, i: usize, min_len: usize, phi_max: f64) {
        let (gram, rhs, nb) = sig.sums();
        let ns = sig.slots();
        let m = nb - 3;
        let row = |r: usize, c: usize| &gram[(r * nb + c) * ns..(r * nb + c + 1) * ns];
        // N(aᵢ, aᵢ), N(aᵢ, q_r), N(q_r, q_c) and g(aᵢ), g(q_r), per candidate.
        let n_aa = row(i, i);
        let (n_a0, n_a1, n_a2) = (row(i, m), row(i, m + 1), row(i, m + 2));
        let (q00, q01, q02) = (row(m, m), row(m, m + 1), row(m, m + 2));
        let (q11, q12, q22) = (row(m + 1, m + 1), row(m + 1, m + 2), row(m + 2, m + 2));
        let g_a = &rhs[i * ns..(i + 1) * ns];
        let (g_q0, g_q1, g_q2) =
            (&rhs[m * ns..(m + 1) * ns], &rhs[(m + 1) * ns..(m + 2) * ns], &rhs[(m + 2) * ns..(m + 3) * ns]);
        let phi0 = sig.phi0_row(i);
        let (active, len) = sig.followed();
        let (active, len) = (&active[..ns], &len[..ns]);
        let (glr, valid) = (&mut self.glr[..ns], &mut self.valid[..ns]);
        let b = sig.b_col(i);
        let (b0, b1, b2) = (b[0], b[1], b[2]);
        // Arithmetic only (selects, no branches), so that the loop is vectorised.
        for s in 0..ns {
            // The hypothesis's N and g (`Signatures::gram`, `Signatures::rhs`).
            let n00 = n_aa[s];
            let n01 = n_a0[s] * b0 + n_a1[s] * b1 + n_a2[s] * b2;
            let w0 = q00[s] * b0 + q01[s] * b1 + q02[s] * b2;
            let w1 = q01[s] * b0 + q11[s] * b1 + q12[s] * b2;
            let w2 = q02[s] * b0 + q12[s] * b1 + q22[s] * b2;
            let n11 = b0 * w0 + b1 * w1 + b2 * w2;
            let (g0, g1) = (g_a[s], g_q0[s] * b0 + g_q1[s] * b1 + g_q2[s] * b2);
            // The free solve of the regularised 2 × 2 (`small_spd::solve_fixed`).
            let reg = 1e-9 * (n00 + n11) + 1e-12;
            let (a, d) = (n00 + reg, n11 + reg);
            let det = a * d - n01 * n01;
            let free_ok = det > 0.0 && a > 0.0 && det.abs() < f64::INFINITY;
            let t0 = (d * g0 - n01 * g1) / det;
            let t1 = (a * g1 - n01 * g0) / det;
            // The effectiveness at its bound when outside (`Fdi::fit_constrained`; f64::clamp
            // written out, NaN passing through as there).
            let eff = phi0[s] + t0;
            let lim = if eff < 0.0 {
                0.0
            } else if eff > phi_max {
                phi_max
            } else {
                eff
            };
            let fix = lim != eff;
            let a0 = lim - phi0[s];
            let fixed_ok = d > 0.0 && d < f64::INFINITY;
            let f1 = (g1 - n01 * a0) / d;
            let (t0, t1) = if fix { (a0, f1) } else { (t0, t1) };
            // 2θᵀg − θᵀNθ with the unregularised N.
            let r0 = t0 * n00 + t1 * n01;
            let r1 = t0 * n01 + t1 * n11;
            glr[s] = 2.0 * (t0 * g0 + t1 * g1) - (r0 * t0 + r1 * t1);
            valid[s] = if free_ok && (!fix || fixed_ok) { 1.0 } else { 0.0 };
        }
        for (((ok, &v), &a), &l) in self.ok[..ns].iter_mut().zip(&*valid).zip(active).zip(len) {
            *ok = a && l >= min_len && v != 0.0;
        }
    }

    /// The first candidate of the largest GLR among those where the fit exists (the scalar
    /// scan's choice: a later candidate replaces it only when strictly larger).
    pub fn best(&self) -> Option<usize> {
        let mut best: Option<usize> = None;
        for (s, (&g, &ok)) in self.glr.iter().zip(&self.ok).enumerate() {
            if ok && best.is_none_or(|b| g > self.glr[b]) {
                best = Some(s);
            }
        }
        best
    }
}

//! The maximiser of the worst-case residual (the paper's Eq. 10): the θ with
//! ‖θ‖₂ ≤ ρ at which ‖B(Θ)Wu − d‖² = r²(u), i.e. the uncertainty realisation
//! that the allocator's own certificate names as its worst (issue 14's
//! "worst-case θ"). [`super::worst_case`] computes the value; this returns the
//! argument, by its own route (an SVD of M and a bisection on the secular
//! equation), so each checks the other.
//!
//! With N = BWu − d, M = [B₁Wu … B_qWu] and ρM = U S Vᵀ (thin SVD),
//! max_{‖θ'‖≤1} ‖N + ρMθ'‖² is reached at θ' = V z on the sphere, with
//! zⱼ = sⱼnⱼ/(μ − sⱼ²), n = UᵀN, μ ≥ max sⱼ² the root of Σ zⱼ² = 1
//! (Moré & Sorensen 1983); in the hard case (‖z(max sⱼ²)‖ < 1) the top
//! direction takes the rest of the unit length.

use super::worst_case::Effectiveness;
use nalgebra::DVector;

/// The θ (q entries, ‖θ‖ = ρ unless M = 0) maximising ‖B(Θ)Wu − d‖² over ‖θ‖ ≤ ρ.
pub fn worst_theta(
    e: &Effectiveness,
    eff: &DVector<f64>,
    rho: f64,
    u: &DVector<f64>,
    d: &DVector<f64>,
) -> DVector<f64> {
    let q = e.b_unc.len();
    let m = e.m_matrix(eff, u) * rho;
    let n_vec = e.n_vector(eff, u, d);
    let svd = m.clone().svd(true, true);
    let (Some(uu), Some(vt)) = (svd.u, svd.v_t) else {
        return DVector::zeros(q);
    };
    let s = svd.singular_values;
    let smax = s.max();
    if smax.is_nan() || smax <= 0.0 {
        // No direction of θ moves the residual: any θ is a maximiser; name θ = 0.
        return DVector::zeros(q);
    }
    let nv = uu.transpose() * &n_vec;
    let s2 = s.map(|v| v * v);
    let smax2 = smax * smax;
    let z_of = |mu: f64| DVector::from_fn(s.len(), |j, _| if mu > s2[j] { s[j] * nv[j] / (mu - s2[j]) } else { 0.0 });
    let top = |j: usize| s2[j] >= smax2 * (1.0 - 1e-12);
    // ‖z(μ)‖ at μ → max s² from above, over the non-top directions (the hard-case test).
    let z_edge: f64 = (0..s.len()).filter(|&j| !top(j)).map(|j| (s[j] * nv[j] / (smax2 - s2[j])).powi(2)).sum();
    let top_weight: f64 = (0..s.len()).filter(|&j| top(j)).map(|j| nv[j].powi(2)).sum();
    let z = if top_weight <= 1e-24 * (smax2 + n_vec.norm_squared()) && z_edge <= 1.0 {
        // Hard case: the non-top part of z(max s²), the top direction fills the sphere.
        let mut z = DVector::from_fn(s.len(), |j, _| if top(j) { 0.0 } else { s[j] * nv[j] / (smax2 - s2[j]) });
        let j = (0..s.len()).find(|&j| top(j)).unwrap_or(0);
        z[j] = (1.0 - z_edge).max(0.0).sqrt();
        z
    } else {
        // ‖z(μ)‖ decreases from > 1 to ≤ 1 on (max s², max s² + max s·‖n‖].
        let (mut lo, mut hi) = (smax2, smax2 + smax * nv.norm());
        for _ in 0..200 {
            let mid = 0.5 * (lo + hi);
            if mid <= lo || mid >= hi {
                break;
            }
            if z_of(mid).norm_squared() > 1.0 { lo = mid } else { hi = mid }
        }
        let z = z_of(hi);
        let norm = z.norm();
        if norm > 0.0 { z / norm } else { z }
    };
    vt.transpose() * z * rho
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::airframe::Airframe;
    use crate::allocation::worst_case::squared_residual;
    use rand::{RngExt, SeedableRng};

    /// The residual at the returned θ equals r²(u) of worst_case.rs (a second
    /// method), ‖θ‖ = ρ, and no random θ in the ball does better.
    #[test]
    fn attains_the_certified_worst_case() {
        let af = Airframe::admire();
        let e = Effectiveness::of(&af);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        for trial in 0..50 {
            let u = DVector::from_fn(7, |_, _| rng.random_range(-20.0..20.0));
            let d = DVector::from_fn(3, |_, _| rng.random_range(-5.0..5.0));
            let mut eff = DVector::from_element(7, 1.0);
            if trial % 3 == 0 {
                eff[trial % 7] = 0.0;
            }
            let rho = af.rho;
            let th = worst_theta(&e, &eff, rho, &u, &d);
            let at = |t: &DVector<f64>| (e.n_vector(&eff, &u, &d) + e.m_matrix(&eff, &u) * t).norm_squared();
            let r2 = squared_residual(&af, &eff, rho, &u, &d);
            assert!((th.norm() - rho).abs() < 1e-9 * rho, "‖θ‖ = {}", th.norm());
            assert!((at(&th) - r2).abs() <= 1e-8 * r2.max(1.0), "trial {trial}: {} vs {r2}", at(&th));
            for _ in 0..200 {
                let t = DVector::from_fn(th.len(), |_, _| rng.random_range(-1.0..1.0));
                let t = &t * (rho / t.norm());
                assert!(at(&t) <= at(&th) * (1.0 + 1e-12) + 1e-12);
            }
        }
    }
}

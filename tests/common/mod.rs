//! Helpers shared by the integration tests.
#![allow(dead_code)]

use nalgebra::DVector;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rftca::airframe::Airframe;
use rftca::allocation::Request;

pub fn rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}

/// Random faults: up to two surfaces lost and up to two damaged to 20–100 %.
pub fn random_faults(af: &Airframe, rng: &mut impl rand::Rng) -> DVector<f64> {
    let m = af.n_surfaces();
    let mut eff = DVector::from_element(m, 1.0);
    for _ in 0..rng.random_range(0..3) {
        eff[rng.random_range(0..m)] = 0.0;
    }
    for _ in 0..rng.random_range(0..3) {
        let j = rng.random_range(0..m);
        eff[j] *= rng.random_range(0.2..1.0);
    }
    eff
}

/// A random request: demands inside and outside the attainable set, random
/// losses and partial damage, ρ in [0.01, 0.3], sometimes a rate window.
pub fn random_request(af: &Airframe, rng: &mut ChaCha8Rng) -> Request {
    let m = af.n_surfaces();
    // Now and then a demand far outside the attainable set (as a saturated loop asks).
    let far = if rng.random_bool(0.1) { rng.random_range(5.0..50.0) } else { 1.0 };
    let scale =
        [rng.random_range(1.0..60.0) * far, rng.random_range(1.0..40.0) * far, rng.random_range(1.0..20.0) * far];
    let d_des = DVector::from_fn(3, |i, _| rng.random_range(-1.0..1.0) * scale[i]);
    let eff = random_faults(af, rng);
    let u_prev = rng
        .random_bool(0.3)
        .then(|| DVector::from_fn(m, |i, _| rng.random_range(af.surfaces[i].min..af.surfaces[i].max)));
    Request { d_des, eff, rho: rng.random_range(0.01..0.3), u_prev }
}

/// Gain from a moment error to each state of the closed loop x⁺ = (A + Bv K) x + Bv δd:
/// for ‖δd(k)‖₂ ≤ δ at every k, |xᵢ(k)| ≤ gᵢ δ with gᵢ = Σⱼ ‖eᵢᵀ (A + Bv K)ʲ Bv‖₂
/// (the ℓ∞-induced norm, by Cauchy–Schwarz term by term).
pub fn moment_error_gain(af: &Airframe, k: &nalgebra::DMatrix<f64>) -> Vec<f64> {
    let acl = &af.a + &af.bv * k;
    let mut p = af.bv.clone();
    let mut g = vec![0.0; af.n_states()];
    for _ in 0..20_000 {
        for (i, gi) in g.iter_mut().enumerate() {
            *gi += p.row(i).norm();
        }
        p = &acl * p;
    }
    g
}

/// Clarabel's default stopping rule (tol_gap_abs = tol_gap_rel = 1e-8 on the
/// scaled problem) bounds the SDP's excess in λ by 1e-8·(1 + λ); the fast
/// solver stops at 1e-9 relative + 1e-11. Near the optimum λ(u) − λ* grows as
/// ‖δv‖² in a change δv of the nominal moment (the robust residual is a
/// quadratic in the moment whose curvature along δv is at least (1 − ρ)²: each
/// per-surface Bᵢ scales column i of B by 1 + θᵢ, |θᵢ| ≤ ρ), so the two solvers'
/// moments can differ by at most √(excess₁ + excess₂)/(1 − ρ).
pub fn solver_moment_error(lambda_max: f64, rho: f64) -> f64 {
    let excess_sdp = 1e-8 * (1.0 + lambda_max);
    let excess_fast = 1e-9 * lambda_max + 1e-11;
    (excess_sdp + excess_fast).sqrt() / (1.0 - rho)
}

/// Independent upper bound: the dual f(μ) = μ(1 + nᵀ(μI − G)⁻¹n) minimised by golden
/// section on [λ_max, λ_max + √λ_max ‖n‖] (φ ≤ 1 beyond), (μI − G)⁻¹ in the eigenbasis of
/// nalgebra's iterative SymmetricEigen.
pub fn dual_upper_bound(g: &nalgebra::Matrix3<f64>, n: &nalgebra::Vector3<f64>) -> f64 {
    let eig = g.symmetric_eigen();
    let l_max = eig.eigenvalues.max();
    let nv = eig.eigenvectors.transpose() * n;
    let f = |mu: f64| mu * (1.0 + (0..3).map(|j| nv[j] * nv[j] / (mu - eig.eigenvalues[j])).sum::<f64>());
    let (mut a, mut b) = (l_max * (1.0 + 1e-14), l_max + l_max.sqrt() * n.norm() + 1e-12 * l_max);
    let r = (5f64.sqrt() - 1.0) / 2.0;
    for _ in 0..300 {
        let (c, d) = (b - r * (b - a), a + r * (b - a));
        if f(c) < f(d) {
            b = d;
        } else {
            a = c;
        }
    }
    f(a).min(f(b))
}

/// A θ on the sphere ‖θ‖ = ρ, from a seed (independent of the plant's noise).
pub fn theta_on_sphere(rho: f64, seed: u64, m: usize) -> Vec<f64> {
    // xorshift + Box-Muller: directions uniform on the sphere.
    let mut s = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
    let mut uni = || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        ((s >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    };
    let v: Vec<f64> = (0..m).map(|_| (-2.0 * uni().ln()).sqrt() * (std::f64::consts::TAU * uni()).cos()).collect();
    let n = v.iter().map(|x| x * x).sum::<f64>().sqrt();
    v.iter().map(|x| rho * x / n).collect()
}

/// The requests the paper loop made (physical actuators, 20 s), replayed from its trajectory
/// (u_prev = the previous command, u(−1) = neutral, as `FlightControl` does with rate limits
/// on), and the Newton steps the loop's own solver took for each.
pub fn paper_requests(af: &Airframe, case: rftca::simulation::faults::FaultCase) -> (Vec<Request>, Vec<u32>) {
    use rftca::simulation::closed_loop::{SimConfig, run};
    let ctrl = rftca::controller::VirtualController::from_airframe(af).unwrap();
    let mut cfg = SimConfig::paper_with(
        af,
        case,
        rftca::allocation::Method::Rftca,
        rftca::simulation::actuators::ActuatorModel::PHYSICAL,
    );
    cfg.duration = 20.0;
    let traj = run(af, &ctrl, &cfg).unwrap();
    let mut prev = af.u_neutral();
    let mut out = Vec::new();
    for s in &traj.samples {
        out.push(Request {
            d_des: DVector::from_vec(s.d_des.clone()),
            eff: DVector::from_vec(s.eff.clone()),
            rho: cfg.rho,
            u_prev: Some(prev.clone()),
        });
        prev = DVector::from_vec(s.u.clone());
    }
    (out, traj.samples.iter().map(|s| s.iterations).collect())
}

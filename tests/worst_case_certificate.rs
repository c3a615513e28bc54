//! The worst-case λ certificate (issue 12): the dual/secular route of
//! [`max_over_gram`] against closed forms, against an independent primal lower bound and
//! dual upper bound computed with nalgebra's general routines, and against the eigenbasis
//! route; the fixed-size 3×7 data against the dynamic path.

mod common;

use common::dual_upper_bound;
use nalgebra::{DMatrix, DVector, Matrix3, SVector, Vector3};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rftca::airframe::Airframe;
use rftca::allocation::worst_case::{
    Effectiveness, FIXED_M, FixedEffectiveness, max_over_gram, max_over_gram_eigen, squared_residual_of,
};

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(1e-300)
}

/// A random orthogonal 3×3 matrix (QR of a Gaussian-like matrix).
fn orthogonal(rng: &mut ChaCha8Rng) -> Matrix3<f64> {
    let a = Matrix3::from_fn(|_, _| rng.random_range(-1.0..1.0));
    a.qr().q()
}

/// Independent lower bound: the best ‖n + Pθ‖² over random unit θ, each refined by
/// projected gradient ascent on the sphere.
fn primal_lower_bound(p: &Matrix3<f64>, n: &Vector3<f64>, rng: &mut ChaCha8Rng) -> f64 {
    let value = |t: &Vector3<f64>| (n + p * t).norm_squared();
    let mut best = f64::NEG_INFINITY;
    let step = 0.5 / (p.transpose() * p).norm().max(1e-300);
    for _ in 0..20 {
        let mut t = Vector3::from_fn(|_, _| rng.random_range(-1.0..1.0)).normalize();
        for _ in 0..2000 {
            let grad = p.transpose() * (n + p * t);
            t = (t + grad * step).normalize();
        }
        best = best.max(value(&t));
    }
    best
}

#[test]
fn closed_forms_isotropic_rank_one_and_hard_case() {
    let mut rng = ChaCha8Rng::seed_from_u64(12);
    for _ in 0..500 {
        let n = Vector3::from_fn(|_, _| rng.random_range(-2.0..2.0));
        let s: f64 = rng.random_range(0.01..3.0);
        // G = s²I: r² = (‖n‖ + s)².
        let iso = max_over_gram(&(Matrix3::identity() * (s * s)), &n);
        assert!(rel(iso, (n.norm() + s).powi(2)) <= 1e-12, "isotropic {iso}");
        // G = s² v vᵀ: r² = ‖n‖² + 2s|nᵀv| + s².
        let v = Vector3::from_fn(|_, _| rng.random_range(-1.0..1.0)).normalize();
        let one = max_over_gram(&(v * v.transpose() * (s * s)), &n);
        assert!(rel(one, n.norm_squared() + 2.0 * s * n.dot(&v).abs() + s * s) <= 1e-12, "rank one {one}");
        // Hard case: n ⟂ the top eigenvector, small enough that ‖z‖ < 1 at μ = λ_max:
        // r² = Σⱼ λ²nⱼ²/(λ − sⱼ²)² + λ(1 − Σⱼ sⱼ²nⱼ²/(λ − sⱼ²)²) over the other directions.
        let q = orthogonal(&mut rng);
        let l = [rng.random_range(0.0..0.5), rng.random_range(0.0..0.5), rng.random_range(1.0..2.0)];
        let g = q * Matrix3::from_diagonal(&Vector3::new(l[0], l[1], l[2])) * q.transpose();
        let c = [rng.random_range(-0.2..0.2), rng.random_range(-0.2..0.2)];
        let n = q.column(0) * c[0] + q.column(1) * c[1];
        let (mut value, mut z2) = (0.0, 0.0);
        for j in 0..2 {
            value += (l[2] * c[j] / (l[2] - l[j])).powi(2);
            z2 += l[j] * c[j] * c[j] / (l[2] - l[j]).powi(2);
        }
        assert!(z2 < 1.0);
        let exact = value + l[2] * (1.0 - z2);
        let hard = max_over_gram(&g, &n);
        assert!(rel(hard, exact) <= 1e-11, "hard case {hard} vs {exact}");
        // n = 0: r² = λ_max.
        assert!(rel(max_over_gram(&g, &Vector3::zeros()), l[2]) <= 1e-11);
    }
    assert_eq!(max_over_gram(&Matrix3::zeros(), &Vector3::new(1.0, 2.0, 2.0)), 9.0);
}

#[test]
fn agrees_with_primal_and_dual_bounds_and_the_eigenbasis_route() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut worst = (0.0f64, 0.0f64);
    for case in 0..400 {
        // P of rank 3, 2 or 1 with spread singular values; n of varied size.
        let rank = 1 + case % 3;
        let mut p = Matrix3::from_fn(|_, _| rng.random_range(-1.0..1.0));
        for c in rank..3 {
            p.column_mut(c).fill(0.0);
        }
        p *= 10f64.powf(rng.random_range(-3.0..1.0));
        let n = Vector3::from_fn(|_, _| rng.random_range(-1.0..1.0)) * 10f64.powf(rng.random_range(-4.0..2.0));
        let g = p * p.transpose();
        let fast = max_over_gram(&g, &n);
        let eigen = max_over_gram_eigen(&g, &n);
        let upper = dual_upper_bound(&g, &n);
        let lower = primal_lower_bound(&p, &n, &mut rng);
        assert!(fast >= lower * (1.0 - 1e-12), "case {case}: {fast} below a feasible value {lower}");
        assert!(fast <= upper * (1.0 + 1e-12), "case {case}: {fast} above a dual bound {upper}");
        assert!(rel(fast, upper) <= 1e-9, "case {case}: {fast} vs dual minimum {upper}");
        assert!(rel(fast, eigen) <= 1e-11, "case {case}: {fast} vs eigenbasis route {eigen}");
        worst = (worst.0.max(rel(fast, upper)), worst.1.max(rel(fast, eigen)));
    }
    eprintln!("max relative gap: dual golden section {:.1e}, eigenbasis route {:.1e}", worst.0, worst.1);
}

#[test]
fn nearly_repeated_top_eigenvalue() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    for k in 0..300 {
        let q = orthogonal(&mut rng);
        let top = rng.random_range(0.5..2.0);
        let split = 10f64.powf(-(k % 16) as f64);
        let l = Vector3::new(rng.random_range(0.0..0.4), top * (1.0 - split), top);
        let g = q * Matrix3::from_diagonal(&l) * q.transpose();
        // n in the lower eigenvectors (hard or nearly hard) or anywhere.
        let n = if k % 2 == 0 {
            q.column(0) * rng.random_range(-0.1..0.1) + q.column(1) * 1e-9 * rng.random_range(-1.0..1.0)
        } else {
            Vector3::from_fn(|_, _| rng.random_range(-1.0..1.0))
        };
        let fast = max_over_gram(&g, &n);
        let upper = dual_upper_bound(&g, &n);
        let eigen = max_over_gram_eigen(&g, &n);
        assert!(
            rel(fast, upper) <= 1e-9,
            "case {k}: {fast} vs {upper}, eigen {eigen}, l {l:?} n {:?}",
            q.transpose() * n
        );
    }
}

#[test]
fn fixed_size_data_agree_with_the_dynamic_path() {
    let af = Airframe::admire();
    assert_eq!(af.n_surfaces(), FIXED_M);
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let per_surface = Effectiveness::of(&af);
    assert!(per_surface.fixed().is_some());
    // An explicit structure of four dense directions takes the general fixed-size branch.
    let explicit: Vec<DMatrix<f64>> =
        (0..4).map(|_| DMatrix::from_fn(3, FIXED_M, |_, _| rng.random_range(-0.5..0.5))).collect();
    let dense = Effectiveness::new(af.b.clone(), explicit);
    for _ in 0..500 {
        let eff = DVector::from_fn(FIXED_M, |_, _| if rng.random_bool(0.2) { 0.0 } else { rng.random_range(0.1..1.0) });
        let u = DVector::from_fn(FIXED_M, |_, _| rng.random_range(-30.0..30.0));
        let d = DVector::from_fn(3, |_, _| rng.random_range(-20.0..20.0));
        let rho = rng.random_range(0.0..0.5);
        for e in [&per_surface, &dense] {
            let fixed = e.squared_residual(&eff, rho, &u, &d);
            let dynamic = squared_residual_of(&e.b, &e.b_unc, &eff, rho, &u, &d);
            assert!(rel(fixed, dynamic) <= 1e-12, "{fixed} vs {dynamic}");
        }
    }
    // Another size has no fixed-size form.
    assert!(FixedEffectiveness::<FIXED_M>::new(&DMatrix::zeros(3, 5), &[]).is_none());
    let _: SVector<f64, FIXED_M> = SVector::zeros();
}

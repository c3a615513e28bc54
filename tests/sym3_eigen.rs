//! The closed-form 3×3 symmetric eigensolver (`allocation::sym3`, issue 12) against
//! nalgebra's iterative `SymmetricEigen`: eigenvalues to 1e-12·‖M‖, and V diag(λ) Vᵀ = M,
//! VᵀV = I to the same accuracy, on random matrices and on degenerate ones (repeated
//! eigenvalues, rank-deficient Gram matrices, multiples of I, tiny and huge scales).

mod common;

use nalgebra::{Matrix3, SymmetricEigen, Vector3};
use rand::RngExt;
use rftca::allocation::sym3::sym_eigen3;

fn check(m: &Matrix3<f64>) {
    let norm = m.norm().max(f64::MIN_POSITIVE);
    let (l, v) = sym_eigen3(m);
    let mut reference: Vec<f64> = SymmetricEigen::new(*m).eigenvalues.iter().copied().collect();
    reference.sort_by(f64::total_cmp);
    for k in 0..3 {
        assert!((l[k] - reference[k]).abs() <= 1e-12 * norm, "λ{k} {} vs {} for {m}", l[k], reference[k]);
    }
    assert!(l[0] <= l[1] && l[1] <= l[2]);
    let recon = v * Matrix3::from_diagonal(&l) * v.transpose();
    assert!((recon - m).norm() <= 1e-12 * norm, "V Λ Vᵀ − M = {} for {m}", (recon - m).norm());
    assert!((v.transpose() * v - Matrix3::identity()).norm() <= 1e-12, "VᵀV ≠ I for {m}");
}

fn rotation(rng: &mut impl rand::Rng) -> Matrix3<f64> {
    let a = Matrix3::from_fn(|_, _| rng.random_range(-1.0..1.0));
    a.qr().q()
}

#[test]
fn random_symmetric_matrices() {
    let mut rng = common::rng(31);
    for _ in 0..100_000 {
        let a = Matrix3::from_fn(|_, _| rng.random_range(-1.0..1.0));
        let scale = 10f64.powi(rng.random_range(-30..30));
        check(&((a + a.transpose()) * scale));
    }
}

#[test]
fn degenerate_matrices() {
    let mut rng = common::rng(32);
    check(&Matrix3::zeros());
    check(&Matrix3::identity());
    check(&(Matrix3::identity() * -3.5e7));
    for _ in 0..20_000 {
        let q = rotation(&mut rng);
        let a = rng.random_range(-2.0..2.0);
        let b = rng.random_range(-2.0..2.0);
        let tiny = 10f64.powi(rng.random_range(-16..-6));
        for d in [
            Vector3::new(a, a, b),
            Vector3::new(a, b, b),
            Vector3::new(a, a, a),
            Vector3::new(a, a + tiny, b),
            Vector3::new(a, a, a + tiny),
            Vector3::new(0.0, 0.0, b),
            Vector3::new(0.0, 0.0, 0.0),
        ] {
            check(&(q * Matrix3::from_diagonal(&d) * q.transpose()));
        }
        // Rank-1 and rank-2 Gram matrices as the allocators build them.
        let c1 = Vector3::from_fn(|_, _| rng.random_range(-1.0..1.0));
        let c2 = Vector3::from_fn(|_, _| rng.random_range(-1.0..1.0));
        check(&(c1 * c1.transpose()));
        check(&(c1 * c1.transpose() + c2 * c2.transpose()));
    }
}

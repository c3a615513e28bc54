//! The filter update's dense products (issue 12: the state → command path with FDI on), on
//! the column-major slices of `DMatrix`, with nalgebra's answers to the bit.
//!
//! `DMatrix::mul_to` with a factor of at most 5 rows or columns (every product of the filter
//! has one of 3) is nalgebra's column gemv (`blas_uninit.rs`: `gemm_uninit` → `gemv_uninit`):
//! out[:, j] = a[:, 0] b[0, j], then out[:, j] = a[:, k] b[k, j] + out[:, j] for k = 1, 2, …
//! in turn. The same expressions in the same order here, over contiguous columns, which the
//! compiler vectorises (4-wide in the AVX2 build of `Fdi::update`); nalgebra's loops walk
//! strides through generic storage and are not. No FMA, so every build gives the same bits
//! (`tests::products_equal_nalgebras_to_the_bit`).

use nalgebra::DMatrix;

/// out = a b for a (ar × ac) and b (ac × bc), column-major slices: the bits of nalgebra's
/// `a.mul_to(b, out)`.
#[inline(always)]
pub(super) fn mul_to(a: &[f64], ar: usize, ac: usize, b: &[f64], bc: usize, out: &mut [f64]) {
    assert!(a.len() == ar * ac && b.len() == ac * bc && out.len() == ar * bc, "mul_to: shapes");
    if ac == 0 {
        out.fill(0.0);
        return;
    }
    for (o, bj) in out.chunks_exact_mut(ar.max(1)).zip(b.chunks_exact(ac)) {
        for (y, &x) in o.iter_mut().zip(&a[..ar]) {
            *y = x * bj[0];
        }
        for (ak, &v) in a[ar..].chunks_exact(ar.max(1)).zip(&bj[1..]) {
            for (y, &x) in o.iter_mut().zip(ak) {
                *y += x * v; // = x v + y, nalgebra's operands (addition commutes exactly)
            }
        }
    }
}

/// c −= k phᵀ, for n × 3 factors k and ph: the bits of `k.mul_to(&phᵀ, t); c -= t` (each
/// entry of t summed over the three columns in turn, then subtracted), without t.
#[inline(always)]
pub(super) fn sub_mul_tr(c: &mut DMatrix<f64>, k: &DMatrix<f64>, ph: &DMatrix<f64>) {
    let n = c.nrows();
    assert!(c.ncols() == n && k.shape() == (n, 3) && ph.shape() == (n, 3), "sub_mul_tr: shapes");
    let (k, ph) = (k.as_slice(), ph.as_slice());
    let (k0, k1, k2) = (&k[..n], &k[n..2 * n], &k[2 * n..]);
    for (j, cj) in c.as_mut_slice().chunks_exact_mut(n).enumerate() {
        let (p0, p1, p2) = (ph[j], ph[n + j], ph[2 * n + j]);
        for i in 0..n {
            let t = k0[i] * p0;
            let t = k1[i] * p1 + t;
            let t = k2[i] * p2 + t;
            cj[i] -= t;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};
    use rand_chacha::ChaCha8Rng as StdRng;

    fn random(rng: &mut StdRng, r: usize, c: usize) -> DMatrix<f64> {
        // Magnitudes over several decades and both signs, some exact zeros (H's empty
        // columns), so that rounding and signed zeros would show a different order.
        DMatrix::from_fn(r, c, |_, _| {
            if rng.random_bool(0.15) {
                if rng.random_bool(0.5) { 0.0 } else { -0.0 }
            } else {
                rng.random_range(-1.0..1.0) * 10f64.powi(rng.random_range(-6..4))
            }
        })
    }

    #[test]
    fn products_equal_nalgebras_to_the_bit() {
        let mut rng = StdRng::seed_from_u64(12);
        let bits = |m: &DMatrix<f64>| m.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
        // The filter's shapes (n = 16 and others, 3 moments) and a few more.
        for &(r, inner, c) in
            &[(16, 16, 3), (3, 16, 3), (16, 3, 3), (16, 3, 16), (3, 16, 1), (16, 3, 1), (5, 2, 7), (1, 1, 1), (4, 0, 2)]
        {
            for _ in 0..200 {
                let (a, b) = (random(&mut rng, r, inner), random(&mut rng, inner, c));
                let mut want = DMatrix::from_element(r, c, f64::NAN);
                a.mul_to(&b, &mut want);
                let mut got = DMatrix::from_element(r, c, f64::NAN);
                mul_to(a.as_slice(), r, inner, b.as_slice(), c, got.as_mut_slice());
                assert_eq!(bits(&got), bits(&want), "{r}×{inner} · {inner}×{c}");
            }
        }
        for n in [16, 9, 1] {
            for _ in 0..200 {
                let (k, ph, c0) = (random(&mut rng, n, 3), random(&mut rng, n, 3), random(&mut rng, n, n));
                let mut t = DMatrix::zeros(n, n);
                k.mul_to(&ph.transpose(), &mut t);
                let want = &c0 - &t;
                let mut got = c0.clone();
                sub_mul_tr(&mut got, &k, &ph);
                assert_eq!(bits(&got), bits(&want), "n = {n}");
            }
        }
    }
}

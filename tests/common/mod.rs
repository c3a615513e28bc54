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

/// A random request: demands inside and outside the attainable set, random
/// losses and partial damage, ρ in [0.01, 0.3], sometimes a rate window.
pub fn random_request(af: &Airframe, rng: &mut ChaCha8Rng) -> Request {
    let m = af.n_surfaces();
    // Now and then a demand far outside the attainable set (as a saturated loop asks).
    let far = if rng.random_bool(0.1) { rng.random_range(5.0..50.0) } else { 1.0 };
    let scale =
        [rng.random_range(1.0..60.0) * far, rng.random_range(1.0..40.0) * far, rng.random_range(1.0..20.0) * far];
    let d_des = DVector::from_fn(3, |i, _| rng.random_range(-1.0..1.0) * scale[i]);
    let mut eff = DVector::from_element(m, 1.0);
    for _ in 0..rng.random_range(0..3) {
        eff[rng.random_range(0..m)] = 0.0;
    }
    for _ in 0..rng.random_range(0..3) {
        let j = rng.random_range(0..m);
        eff[j] *= rng.random_range(0.2..1.0);
    }
    let u_prev = rng
        .random_bool(0.3)
        .then(|| DVector::from_fn(m, |i, _| rng.random_range(af.surfaces[i].min..af.surfaces[i].max)));
    Request { d_des, eff, rho: rng.random_range(0.01..0.3), u_prev }
}

//! The cached facet normals of the attainable moment set (`attainable::FacetNormals`, issue 12)
//! against the uncached construction (`rftca::scaled_demand`, the normals ±cᵢ × cⱼ formed from
//! the effective generators on every call): the same scaled demand, scale, rank and
//! preservation flag on random requests, from healthy to five surfaces lost, demands inside and
//! far outside the set.

mod common;

use nalgebra::Vector3;
use rand::RngExt;
use rftca::airframe::Airframe;
use rftca::allocation::Bounds;
use rftca::allocation::attainable::FacetNormals;
use rftca::allocation::rftca::scaled_demand;

#[test]
fn cached_normals_give_the_uncached_scaled_demand() {
    let af = Airframe::admire();
    let m = af.n_surfaces();
    let normals = FacetNormals::new(&af.b);
    let (u_min, u_max) = (af.u_min(), af.u_max());
    let mut rng = common::rng(0xa175);
    let (mut gens, mut gens2) = (Vec::new(), Vec::new());
    let (mut scaled, mut flat) = (0, 0);
    for case in 0..20_000 {
        let mut req = common::random_request(&af, &mut rng);
        // Beyond random_request's two losses: up to five, so that flat and lower-rank sets occur.
        if case % 4 == 0 {
            for _ in 0..rng.random_range(0..6) {
                req.eff[rng.random_range(0..m)] = 0.0;
            }
        }
        if case % 10 == 0 {
            req.d_des *= rng.random_range(10.0..100.0);
        }
        let bounds = Bounds::new(&af, &req);
        let want = scaled_demand(&af.b, (&u_min, &u_max), &req, &bounds, &mut gens);
        let d = Vector3::new(req.d_des[0], req.d_des[1], req.d_des[2]);
        let got = normals.scale_demand(&af.b, &req.eff, (&u_min, &u_max), &bounds.hold, &d, &mut gens2);
        assert_eq!((got.rank, got.preserved), (want.rank, want.preserved), "case {case}: {got:?} vs {want:?}");
        assert!((got.s - want.s).abs() <= 1e-12, "case {case}: s {} vs {}", got.s, want.s);
        assert!((got.d - want.d).norm() <= 1e-12 * (1.0 + d.norm()), "case {case}: {got:?} vs {want:?}");
        scaled += usize::from(want.s < 1.0);
        flat += usize::from(want.rank < 3);
    }
    // Both branches exercised: scaled demands, and the lower-rank sets the cache hands on.
    assert!(scaled > 2_000 && flat > 100, "scaled {scaled}, lower rank {flat}");
}

/// The support cache (`attainable::SupportCache`, session 7) against the fresh cached-normal
/// computation, bit for bit: a loop-like sequence in which the effectiveness and the held
/// positions stay for stretches while d_des moves (the cache's hits), with changes of the
/// effectiveness, of a present surface's hold (which Z does not depend on) and of an absent
/// one's (which it does), flat sets and zero demands among them; the paper loop's requests too.
#[test]
fn support_cache_gives_the_fresh_scaled_demand_to_the_bit() {
    use rftca::allocation::attainable::SupportCache;
    let af = Airframe::admire();
    let m = af.n_surfaces();
    let normals = FacetNormals::new(&af.b);
    let mut cache = SupportCache::new(&normals);
    let (u_min, u_max) = (af.u_min(), af.u_max());
    let mut rng = common::rng(0x5c7);
    let (mut gens, mut gens2) = (Vec::new(), Vec::new());
    let mut req = common::random_request(&af, &mut rng);
    let mut bounds = Bounds::new(&af, &req);
    let (mut scaled, mut flat, mut zero) = (0, 0, 0);
    let mut check = |req: &rftca::allocation::Request, bounds: &Bounds, scaled: &mut usize, flat: &mut usize| {
        let d = Vector3::new(req.d_des[0], req.d_des[1], req.d_des[2]);
        let want = normals.scale_demand(&af.b, &req.eff, (&u_min, &u_max), &bounds.hold, &d, &mut gens);
        let got = cache.scale_demand(&normals, &af.b, &req.eff, (&u_min, &u_max), &bounds.hold, &d, &mut gens2);
        assert_eq!(got, want, "d_des {d:?}, eff {:?}", req.eff.as_slice());
        *scaled += usize::from(want.s < 1.0);
        *flat += usize::from(want.rank < 3);
    };
    for step in 0..40_000 {
        match rng.random_range(0..100) {
            // A new Z: other faults, up to five surfaces lost now and then.
            0..=2 => {
                req = common::random_request(&af, &mut rng);
                if rng.random_bool(0.3) {
                    for _ in 0..rng.random_range(0..6) {
                        // Lost: 0, or a trace below LOST (then its hold moves Z, a little).
                        req.eff[rng.random_range(0..m)] = if rng.random_bool(0.5) { 0.0 } else { 1e-10 };
                    }
                }
            }
            // One surface's effectiveness nudged (by one ulp at times).
            3..=4 => {
                let i = rng.random_range(0..m);
                req.eff[i] =
                    if rng.random_bool(0.5) { f64::from_bits(req.eff[i].to_bits() + 1) } else { req.eff[i] * 0.9 };
            }
            _ => {}
        }
        bounds.update(&af, &req);
        // The held positions move: a present surface's (Z unchanged) or an absent one's (Z moves).
        if rng.random_bool(0.2) {
            let i = rng.random_range(0..m);
            bounds.hold[i] = rng.random_range(af.surfaces[i].min..af.surfaces[i].max);
            if let Some(j) = (0..m).find(|&j| req.eff[j] > 0.0 && req.eff[j] <= 1e-9) {
                bounds.hold[j] = rng.random_range(af.surfaces[j].min..af.surfaces[j].max);
            }
        }
        let far = if rng.random_bool(0.2) { rng.random_range(5.0..50.0) } else { 1.0 };
        for (k, s) in [60.0, 40.0, 20.0].into_iter().enumerate() {
            req.d_des[k] = if step % 500 == 0 { 0.0 } else { rng.random_range(-1.0..1.0) * s * far };
        }
        zero += usize::from(step % 500 == 0);
        check(&req, &bounds, &mut scaled, &mut flat);
    }
    let (paper, _) = common::paper_requests(&af, rftca::simulation::faults::FaultCase::Case1);
    for req in &paper {
        bounds.update(&af, req);
        check(req, &bounds, &mut scaled, &mut flat);
    }
    // Both branches exercised: scaled demands, lower-rank sets (the uncached route) and zeros.
    assert!(scaled > 4_000 && flat > 100 && zero > 50, "scaled {scaled}, lower rank {flat}, zero {zero}");
}

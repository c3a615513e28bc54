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

//! `wls` and `pinv` on the fixed-size 3×7 path and on the dynamic path (issue 12), against
//! references computed another way: an exhaustive enumeration of the faces of the box for
//! the WLS quadratic programme, nalgebra's SVD pseudo-inverse for `pinv`, and `pinv`'s
//! status against whether that reference had to be clipped.

mod common;

use nalgebra::{DMatrix, DVector};
use rftca::airframe::{Airframe, per_surface_directions};
use rftca::allocation::pinv::{CLIP_TOL, Pinv};
use rftca::allocation::wls::{DEFAULT_GAMMA, Wls};
use rftca::allocation::{Allocator, Bounds, Request, Status};

/// ADMIRE without its first surface (the right canard): 6 surfaces, so the dynamic path.
fn six_surfaces() -> Airframe {
    let mut af = Airframe::admire();
    af.b = af.b.columns(1, 6).into_owned();
    af.surfaces.remove(0);
    af.b_unc = per_surface_directions(&af.b);
    af
}

fn bw(af: &Airframe, eff: &DVector<f64>) -> DMatrix<f64> {
    let mut m = af.b.clone();
    for (i, f) in eff.iter().enumerate() {
        m.column_mut(i).scale_mut(*f);
    }
    m
}

/// The WLS optimum by enumeration: J(u) = γ‖BWu − d‖² + ‖u − u_h‖² is strictly convex, so
/// its minimiser over the box is the minimiser over the face (each free surface at lo, at
/// hi or unconstrained) that lies in the box with the least J. Every face is solved by
/// nalgebra's Cholesky of its normal equations.
fn wls_by_enumeration(af: &Airframe, req: &Request, bounds: &Bounds) -> DVector<f64> {
    let m = af.n_surfaces();
    let b = bw(af, &req.eff);
    let free: Vec<usize> = (0..m).filter(|&i| bounds.free[i]).collect();
    let cost =
        |u: &DVector<f64>| DEFAULT_GAMMA * (&b * u - &req.d_des).norm_squared() + (u - &bounds.hold).norm_squared();
    let mut best: Option<(f64, DVector<f64>)> = None;
    for code in 0..3usize.pow(free.len() as u32) {
        let mut u = bounds.hold.clone();
        let (mut c, mut open) = (code, Vec::new());
        for &i in &free {
            match c % 3 {
                0 => open.push(i),
                1 => u[i] = bounds.lo[i],
                _ => u[i] = bounds.hi[i],
            }
            c /= 3;
        }
        if !open.is_empty() {
            // (γ C_Fᵀ C_F + I) u_F = γ C_Fᵀ (d − C_rest u_rest) + u_h,F.
            let cf = DMatrix::from_fn(3, open.len(), |r, k| b[(r, open[k])]);
            let mut rest = u.clone();
            for &i in &open {
                rest[i] = 0.0;
            }
            let rhs = cf.transpose() * (&req.d_des - &b * &rest) * DEFAULT_GAMMA
                + DVector::from_fn(open.len(), |k, _| bounds.hold[open[k]]);
            let h = cf.transpose() * &cf * DEFAULT_GAMMA + DMatrix::identity(open.len(), open.len());
            let x = h.cholesky().expect("positive definite").solve(&rhs);
            for (k, &i) in open.iter().enumerate() {
                u[i] = x[k];
            }
        }
        if !bounds.contains(&u, 1e-12) {
            continue;
        }
        let j = cost(&u);
        if best.as_ref().is_none_or(|(bj, _)| j < *bj) {
            best = Some((j, u));
        }
    }
    best.expect("the face of the held point is feasible").1
}

#[test]
fn wls_equals_the_enumerated_optimum_on_both_paths() {
    for (af, seed) in [(Airframe::admire(), 21), (six_surfaces(), 22)] {
        let mut rng = common::rng(seed);
        let mut wls = Wls::new(&af);
        let mut worst: f64 = 0.0;
        for case in 0..150 {
            let req = common::random_request(&af, &mut rng);
            let bounds = Bounds::new(&af, &req);
            if bounds.all_lost() {
                continue;
            }
            let out = wls.allocate(&af, &req).unwrap();
            assert_eq!(out.status, Status::Optimal, "m = {}, case {case}", af.n_surfaces());
            let reference = wls_by_enumeration(&af, &req, &bounds);
            let du = (&out.u - &reference).amax();
            let b = bw(&af, &req.eff);
            let cost = |u: &DVector<f64>| {
                DEFAULT_GAMMA * (&b * u - &req.d_des).norm_squared() + (u - &bounds.hold).norm_squared()
            };
            // u to 1e-6 deg (unattainable demands make J ~ 1e12, flat to roundoff over that),
            // and J no worse than the enumerated optimum beyond the roundoff of J itself.
            let (j, j_ref) = (cost(&out.u), cost(&reference));
            assert!(
                j <= j_ref * (1.0 + 1e-14) + 1e-12,
                "m = {}, case {case}: J = {j:e} > J_ref = {j_ref:e}",
                af.n_surfaces()
            );
            assert!(
                du <= 1e-6,
                "m = {}, case {case}: |u − u_ref| = {du:e}, J − J_ref = {:e} (J_ref = {:e})\n{}\n{}",
                af.n_surfaces(),
                cost(&out.u) - cost(&reference),
                cost(&reference),
                out.u,
                reference
            );
            worst = worst.max(du);
        }
        eprintln!("m = {}: max |u − u_enumerated| = {worst:.1e} deg", af.n_surfaces());
    }
}

#[test]
fn pinv_equals_the_clipped_svd_pseudo_inverse_and_says_when_it_clipped() {
    for (af, seed) in [(Airframe::admire(), 31), (six_surfaces(), 32)] {
        let m = af.n_surfaces();
        let mut rng = common::rng(seed);
        let mut pinv = Pinv::new(&af);
        let (mut clipped, mut exact) = (0, 0);
        for case in 0..400 {
            let mut req = common::random_request(&af, &mut rng);
            if case % 3 == 0 {
                // Small demands, often healthy: the unclipped branch and the precomputed B⁺.
                req.d_des *= 0.05;
                if case % 2 == 0 {
                    req.eff.fill(1.0);
                    req.u_prev = None;
                }
            }
            let bounds = Bounds::new(&af, &req);
            if bounds.all_lost() {
                continue;
            }
            // u* = u_h + (BW)_S⁺ (d − BW u_h) by nalgebra's SVD, S the free surfaces.
            let b = bw(&af, &req.eff);
            let bs = DMatrix::from_fn(3, m, |r, c| if bounds.free[c] { b[(r, c)] } else { 0.0 });
            let r = &req.d_des - &b * &bounds.hold;
            let raw = &bounds.hold + bs.clone().pseudo_inverse(1e-10).unwrap() * r;
            let mut reference = raw.clone();
            bounds.clamp(&mut reference);
            let clip = (&reference - &raw).amax();
            let out = pinv.allocate(&af, &req).unwrap();
            assert!((&out.u - &reference).amax() <= 1e-9, "m = {m}, case {case}: {} vs {reference}", out.u);
            // Away from the tolerance itself, the status says whether clipping changed u.
            if clip > 10.0 * CLIP_TOL {
                assert_eq!(out.status, Status::Inaccurate, "m = {m}, case {case}: clipped by {clip:e}");
                clipped += 1;
            } else if clip < 0.1 * CLIP_TOL {
                assert_eq!(out.status, Status::Optimal, "m = {m}, case {case}");
                assert!((&b * &out.u - &req.d_des).amax() <= 1e-9 * (1.0 + req.d_des.amax()) || bs.rank(1e-10) < 3);
                exact += 1;
            }
        }
        eprintln!("m = {m}: {clipped} clipped (inaccurate), {exact} exact (optimal)");
        assert!(clipped > 50 && exact > 50, "both branches exercised: {clipped} / {exact}");
    }
}

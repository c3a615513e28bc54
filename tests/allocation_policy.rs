//! Issue 9, part 4: RFTCA uses the fast surfaces and never reverses an axis.
//!
//! (a) Direction preservation (Durham 1993, `allocation::attainable`): for demands
//!     far outside the attainable moment set, healthy and with faults, the scale s
//!     agrees with an independent LP (microlp's simplex on max s s.t. BWu = s·d,
//!     lo ≤ u ≤ hi), the allocation equals the robust allocation of s·d_des computed
//!     by the other route (clarabel SDP), its λ is the worst case against the
//!     ORIGINAL d_des (secular-equation route), and the achieved nominal moment BWu
//!     has the sign of d_des on every significant axis.
//! (b) Speed weighting: for roll/yaw demands that the elevons and rudder can produce
//!     alone (checked by LP), the canards carry less than in the paper's unweighted
//!     allocation, and λ stays within the measured few percent of the unweighted
//!     optimum, computed by the SDP with ε = 0.

mod common;

use microlp::{ComparisonOp, OptimizationDirection, Problem};
use nalgebra::{DMatrix, DVector, Vector3};
use rand::RngExt;
use rftca::airframe::Airframe;
use rftca::allocation::rftca::{DEFAULT_EPSILON, DEFAULT_SPEED_WEIGHT, RftcaSdp, epsilon_weights};
use rftca::allocation::rftca_fast::RftcaFast;
use rftca::allocation::worst_case::Effectiveness;
use rftca::allocation::{Allocator, Bounds, Request};

/// max s ∈ [0, 1] with B W u = s·d, lo ≤ u ≤ hi (held surfaces at their value), by
/// microlp's simplex method: shares nothing with the support-function route.
/// None when infeasible.
fn lp_scale(af: &Airframe, req: &Request, d: &DVector<f64>, fixed: &[usize]) -> Option<f64> {
    let bounds = Bounds::new(af, req);
    let mut lp = Problem::new(OptimizationDirection::Maximize);
    let u: Vec<_> = (0..af.n_surfaces())
        .map(|i| {
            let (lo, hi) = if bounds.free[i] && !fixed.contains(&i) {
                (bounds.lo[i], bounds.hi[i])
            } else if fixed.contains(&i) {
                (0.0, 0.0)
            } else {
                (bounds.hold[i], bounds.hold[i])
            };
            lp.add_var(0.0, (lo, hi))
        })
        .collect();
    let s = lp.add_var(1.0, (0.0, 1.0));
    for r in 0..3 {
        let mut row: Vec<_> = (0..af.n_surfaces()).map(|i| (u[i], af.b[(r, i)] * req.eff[i])).collect();
        row.push((s, -d[r]));
        lp.add_constraint(row.as_slice(), ComparisonOp::Eq, 0.0);
    }
    match lp.solve() {
        Ok(microlp::SolveOutcome::Solution(sol)) => Some(sol.objective()),
        _ => None,
    }
}

/// A demand far outside the attainable set: a random direction, ‖d‖ ∈ [300, 3000].
fn far_demand(rng: &mut impl rand::Rng) -> DVector<f64> {
    let dir = DVector::from_fn(3, |_, _| rng.random_range(-1.0..1.0));
    &dir / dir.norm() * rng.random_range(300.0..3000.0)
}

/// Axes whose demand is significant: |d_j| ≥ 0.1·max|d|. Below that the axis is at
/// the level of the robust residual of a boundary demand: the robust optimum shrinks
/// each surface's share by up to ρ ≤ 0.3 relative, and the cross-axis part of that
/// shrinkage is a few percent of the largest moment, which can exceed a tiny demand.
const SIGNIFICANT: f64 = 0.1;

#[test]
fn unattainable_demands_keep_their_sign_and_are_scaled_exactly() {
    let af = Airframe::admire();
    let e = Effectiveness::of(&af);
    let mut rng = common::rng(9_4);
    let mut fast = RftcaFast::new(&af);
    let mut sdp = RftcaSdp::new(&af).with_direction_preservation(false).with_tolerance(1e-10);
    let mut checked_axes = 0;
    for case in 0..300 {
        let eff = if case % 3 == 0 { DVector::from_element(7, 1.0) } else { common::random_faults(&af, &mut rng) };
        let req = Request { d_des: far_demand(&mut rng), eff, rho: rng.random_range(0.01..0.3), u_prev: None };
        let bounds = Bounds::new(&af, &req);
        if bounds.all_lost() {
            continue;
        }
        let s = lp_scale(&af, &req, &req.d_des, &[]).expect("0 is attainable without rate windows");
        // The code's scale, by the support function, against the simplex.
        let mut gens = Vec::new();
        let h = rftca::allocation::attainable::generators(&af.b, &req.eff, &bounds, &mut gens);
        let d3 = Vector3::new(req.d_des[0], req.d_des[1], req.d_des[2]);
        let (s_code, rank) = rftca::allocation::attainable::ray_scale(&gens, &h, &d3);
        if rank < 3 {
            continue; // the projection policy, tested below
        }
        let s_code = s_code.unwrap();
        assert!((s - s_code).abs() <= 1e-7 * (1.0 + s), "case {case}: LP s = {s}, support function {s_code}");
        assert!(s < 1.0, "case {case}: a far demand is attainable?");

        let out = fast.allocate(&af, &req).unwrap();
        // The robust allocation of s·d_des by the other route.
        let scaled = Request { d_des: &req.d_des * s, ..req.clone() };
        let reference = sdp.allocate(&af, &scaled).unwrap();
        // Both minimise J(u) = r²(u; s·d_des) + Σ εᵢ(uᵢ − u₀ᵢ)²: compare J (trust-region route).
        let eps = epsilon_weights(&af, DEFAULT_EPSILON, DEFAULT_SPEED_WEIGHT, req.rho);
        let u0 = af.u_neutral();
        let j = |u: &DVector<f64>| {
            e.squared_residual(&req.eff, req.rho, u, &scaled.d_des)
                + (0..7).map(|i| eps[i] * (u[i] - u0[i]).powi(2)).sum::<f64>()
        };
        let (j_fast, j_ref) = (j(&out.u), j(&reference.u));
        assert!((j_fast - j_ref).abs() <= 1e-6 * j_ref.max(1.0), "case {case}: J fast {j_fast}, SDP {j_ref}");
        let r2s_fast = e.squared_residual(&req.eff, req.rho, &out.u, &scaled.d_des);
        // λ is the certificate against the original demand.
        let r2 = e.squared_residual(&req.eff, req.rho, &out.u, &req.d_des);
        assert!((out.lambda - r2).abs() <= 1e-9 * r2, "case {case}: λ = {} but r²(u; d_des) = {r2}", out.lambda);
        // Nominally s·d_des up to the robust residual (θ = 0 is in the ball).
        let m = &af.b * req.eff.component_mul(&out.u);
        assert!((&m - &scaled.d_des).norm_squared() <= r2s_fast * (1.0 + 1e-9));
        let dmax = req.d_des.amax();
        for j in 0..3 {
            if req.d_des[j].abs() >= SIGNIFICANT * dmax {
                checked_axes += 1;
                assert!(
                    m[j] * req.d_des[j] > 0.0,
                    "case {case}: axis {j} reversed: d = {:?}, achieved {:?}",
                    req.d_des.as_slice(),
                    m.as_slice()
                );
            }
        }
    }
    assert!(checked_axes > 500, "only {checked_axes} axes checked");
}

/// The issue's example: the paper's allocation reverses yaw, the default does not.
#[test]
fn the_issue_example_no_longer_reverses_yaw() {
    let af = Airframe::admire();
    let req = Request::healthy(&af, DVector::from_vec(vec![5.0, -300.0, 2.0]));
    let moment = |a: &mut dyn Allocator| &af.b * a.allocate(&af, &req).unwrap().u;
    let paper = moment(&mut RftcaFast::paper(&af));
    assert!(paper[2] < 0.0, "the paper's method reversed yaw before: {paper:?}");
    for m in [moment(&mut RftcaFast::new(&af)), moment(&mut RftcaSdp::new(&af))] {
        assert!(m[0] > 0.0 && m[1] < 0.0 && m[2] > 0.0, "achieved {:?}", m.as_slice());
    }
}

/// Rank-deficient BW (only the two right elevons left, both along one plane in moment
/// space): the direction kept is that of the orthogonal projection of d_des onto
/// range(BW), computed here by the pseudo-inverse, scaled by the LP's s.
#[test]
fn rank_deficient_faults_preserve_the_projected_direction() {
    let af = Airframe::admire();
    let mut eff = DVector::zeros(7);
    eff[2] = 1.0;
    eff[3] = 0.8;
    let c = DMatrix::from_fn(3, 2, |r, k| af.b[(r, 2 + k)] * eff[2 + k]);
    let proj = &c * c.clone().pseudo_inverse(1e-12).unwrap();
    let mut rng = common::rng(17);
    for case in 0..50 {
        let req = Request { d_des: far_demand(&mut rng), eff: eff.clone(), rho: 0.1, u_prev: None };
        let pd = &proj * &req.d_des;
        let s = lp_scale(&af, &req, &pd, &[]).unwrap();
        let out = RftcaFast::new(&af).allocate(&af, &req).unwrap();
        let m = &af.b * req.eff.component_mul(&out.u);
        // The achieved moment lies in the plane, in the half-line direction of s·P d up to the
        // robust residual for s·P d.
        let target = &pd * s;
        let r2 = Effectiveness::of(&af).squared_residual(&req.eff, req.rho, &out.u, &target);
        assert!((&m - &target).norm_squared() <= r2 * (1.0 + 1e-9) + 1e-12, "case {case}");
        assert!(m.dot(&pd) > 0.0, "case {case}: achieved {m:?} against P d = {pd:?}");
    }
}

/// Share of the canards (surfaces 1, 2) in Σᵢ ‖B ξᵢ‖·|uᵢ|, the moment magnitudes.
fn canard_share(af: &Airframe, u: &DVector<f64>) -> f64 {
    let part = |i: usize| af.b.column(i).norm() * u[i].abs();
    (part(0) + part(1)) / (0..7).map(part).sum::<f64>().max(1e-300)
}

/// Measured on 1,000 healthy demands (roll/yaw, and mixed within ±40/±25/±12), ρ ∈ [0.01, 0.3]:
/// with κ = 0.03 the speed weighting raises λ over the unweighted optimum by 1.0 % at the
/// median, 5.2 % at p95, 5.4 % at most (module documentation of `allocation::rftca`).
const LAMBDA_COST: f64 = 0.06;

#[test]
fn roll_yaw_demands_move_load_off_the_canards() {
    let af = Airframe::admire();
    let mut rng = common::rng(41);
    let mut fast = RftcaFast::new(&af);
    let mut unweighted = RftcaSdp::paper(&af).with_tolerance(1e-10);
    let (mut cases, mut share, mut share0, mut canard_deg, mut canard_deg0) = (0, 0.0, 0.0, 0.0, 0.0);
    while cases < 150 {
        let d = DVector::from_vec(vec![rng.random_range(-40.0..40.0), 0.0, rng.random_range(-12.0..12.0)]);
        let req = Request { rho: rng.random_range(0.01..0.3), ..Request::healthy(&af, d) };
        // Elevons and rudder alone (canards at 0) can produce it: LP with s = 1.
        if lp_scale(&af, &req, &req.d_des, &[0, 1]).is_none_or(|s| s < 1.0 - 1e-9) {
            continue;
        }
        cases += 1;
        let out = fast.allocate(&af, &req).unwrap();
        let paper = unweighted.allocate(&af, &req).unwrap();
        assert!(
            out.lambda >= paper.lambda - 1e-6 * (1.0 + paper.lambda),
            "λ {} below the optimum {}",
            out.lambda,
            paper.lambda
        );
        assert!(
            out.lambda <= paper.lambda * (1.0 + LAMBDA_COST) + 1e-9,
            "λ {} more than {LAMBDA_COST} above the optimum {}",
            out.lambda,
            paper.lambda
        );
        // (Per case the canard deflection need not fall: a weighted quadratic term moves load
        // in aggregate, not surface by surface, so the checks below are on the totals.)
        canard_deg += out.u[0].abs() + out.u[1].abs();
        canard_deg0 += paper.u[0].abs() + paper.u[1].abs();
        share += canard_share(&af, &out.u);
        share0 += canard_share(&af, &paper.u);
    }
    let (share, share0) = (share / cases as f64, share0 / cases as f64);
    eprintln!("canard share {share:.3}, unweighted {share0:.3}; canard |u| {canard_deg:.1} vs {canard_deg0:.1}");
    // The weight 9 on the canards against 1 on the elevons at κ = 0.03 must cut their share
    // by a tenth at least (the measurement gives about an eighth: 0.337 → 0.296).
    assert!(share <= 0.9 * share0, "canard share {share} vs unweighted {share0}");
    assert!(canard_deg <= 0.9 * canard_deg0, "canard deflections {canard_deg} vs unweighted {canard_deg0}");
}

/// The measurement behind [`LAMBDA_COST`] and `DEFAULT_SPEED_WEIGHT` (run with `--ignored
/// --nocapture`): λ of the speed-weighted allocation over the paper's unweighted optimum, and
/// the canards' share, on 1,000 healthy demands, for several κ.
#[test]
#[ignore]
fn measure_speed_weight_cost() {
    let af = Airframe::admire();
    let mut rng = common::rng(1);
    let reqs: Vec<Request> = (0..1000)
        .map(|k| {
            let pitch = if k % 2 == 0 { 0.0 } else { rng.random_range(-25.0..25.0) };
            let d = DVector::from_vec(vec![rng.random_range(-40.0..40.0), pitch, rng.random_range(-12.0..12.0)]);
            Request { rho: rng.random_range(0.01..0.3), ..Request::healthy(&af, d) }
        })
        .collect();
    let mut paper = RftcaFast::paper(&af);
    let base: Vec<_> = reqs.iter().map(|r| paper.allocate(&af, r).unwrap()).collect();
    for kappa in [0.01, 0.02, 0.03, 0.05] {
        let mut s = RftcaFast::new(&af).with_speed_weight(kappa);
        let (mut rel, mut sh, mut sh0) = (vec![], 0.0, 0.0);
        for (r, b) in reqs.iter().zip(&base) {
            let o = s.allocate(&af, r).unwrap();
            rel.push(o.lambda / b.lambda - 1.0);
            sh += canard_share(&af, &o.u);
            sh0 += canard_share(&af, &b.u);
        }
        rel.sort_by(f64::total_cmp);
        eprintln!(
            "κ = {kappa}: λ cost median {:.4}, p95 {:.4}, max {:.4}; canard share {:.3} (unweighted {:.3})",
            rel[500],
            rel[950],
            rel[999],
            sh / 1000.0,
            sh0 / 1000.0
        );
    }
}

/// The bench's classes (issue 9, item 6) recomputed by microlp's simplex: inside ⇔ d/0.8
/// attainable within the position limits; saturating ⇔ d attainable, d/0.8 not;
/// unattainable ⇔ d not; rate-limited ⇔ u_prev given, d attainable within the position
/// limits but not within the rate window.
#[test]
fn bench_classes_match_an_independent_lp() {
    use rftca::bench::{Class, classified_problems};
    let af = Airframe::admire();
    let attainable = |req: &Request, d: &DVector<f64>| lp_scale(&af, req, d, &[]).is_some_and(|s| s >= 1.0 - 1e-9);
    let mut seen = std::collections::HashMap::new();
    for (k, (class, req)) in classified_problems(&af, 200, 3).into_iter().enumerate() {
        *seen.entry(class).or_insert(0) += 1;
        let positional = Request { u_prev: None, ..req.clone() };
        let pos = attainable(&positional, &req.d_des);
        let inside = attainable(&positional, &(&req.d_des / 0.8));
        let expected = if req.u_prev.is_some() {
            assert!(pos && !attainable(&req, &req.d_des), "problem {k}: not rate-limited");
            Class::RateLimited
        } else if inside {
            Class::Inside
        } else if pos {
            Class::Saturating
        } else {
            Class::Unattainable
        };
        assert_eq!(class, expected, "problem {k}: {req:?}");
    }
    assert!(Class::PROBLEMS.iter().all(|c| seen.get(c) == Some(&50)), "{seen:?}");
}

#[test]
fn a_rate_window_does_not_shrink_an_attainable_demand() {
    // Direction preservation scales against the AMS of the position limits only: a
    // demand inside it but beyond this step's rate window is allocated as asked
    // (robust least squares inside the window), not scaled down on every axis.
    let af = Airframe::admire();
    let mut rng = common::rng(9_5);
    let mut with = RftcaFast::new(&af);
    let mut without = RftcaFast::new(&af).with_direction_preservation(false);
    let mut windowed = 0;
    for case in 0..200 {
        let d_des = DVector::from_fn(3, |i, _| rng.random_range(-1.0..1.0) * [60.0, 40.0, 20.0][i]);
        let u_prev = DVector::from_fn(7, |i, _| rng.random_range(af.surfaces[i].min..af.surfaces[i].max) * 0.5);
        let req = Request { d_des, eff: DVector::from_element(7, 1.0), rho: 0.1, u_prev: Some(u_prev) };
        let positional = Request { u_prev: None, ..req.clone() };
        let Some(s_pos) = lp_scale(&af, &positional, &req.d_des, &[]) else { continue };
        if s_pos < 1.0 - 1e-9 {
            continue; // beyond the AMS: scaled, tested above
        }
        if lp_scale(&af, &req, &req.d_des, &[]).is_none_or(|s| s < 1.0 - 1e-9) {
            windowed += 1; // not attainable within this step's window
        }
        let a = with.allocate(&af, &req).unwrap();
        let b = without.allocate(&af, &req).unwrap();
        assert!((&a.u - &b.u).amax() <= 1e-12, "case {case}: the demand was rescaled");
    }
    assert!(windowed >= 20, "only {windowed} demands beyond their rate window: a weak test");
}

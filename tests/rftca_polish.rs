//! The exact warm path of the fast RFTCA solver (`rftca_polish`, issue 12).
//!
//! - Its certificate against an independent computation: wherever the polish answers, the
//!   clarabel SDP of Theorem 3 (run to 1e-10) lies between its bounds — the objective J at
//!   the SDP's u, recomputed by the trust-region route of `worst_case`, is ≥ the lower bound
//!   (a feasible point cannot beat a valid lower bound), and the polished u is no worse than
//!   the SDP's beyond the certificate's width.
//! - Warm answers equal cold ones (the barrier alone) to the cold path's tolerance on the
//!   paper's closed loop (fault cases none, 1, 2: 6,003 solves in order), with the warm path's
//!   acceptance rate and Newton steps reported, the double-λ_max steps (the moment system of
//!   `rftca_double`) among them; and on the gateway bench's step loop (square-wave
//!   references, estimator on and off: 6,400 solves), whose reference edges send the warm path
//!   to the cold solve with its early crossover.

mod common;
use common::paper_requests;

use nalgebra::{DVector, Matrix3, Vector3};
use rftca::airframe::Airframe;
use rftca::allocation::rftca::{DEFAULT_EPSILON, DEFAULT_SPEED_WEIGHT, RftcaSdp, epsilon_weights, scaled_demand};
use rftca::allocation::rftca_fast::RftcaFast;
use rftca::allocation::worst_case::Effectiveness;
use rftca::allocation::{Allocation, Allocator, Bounds, Request, Status};
use rftca::simulation::faults::FaultCase;

/// J(u) = r²(u; d) + Σ εᵢ(uᵢ − u₀ᵢ)² over the free surfaces (the held ones add a constant the
/// solvers leave out), for the demand d the solvers allocate for, independent of both solvers:
/// r² by the S-lemma dual (see [`dual_r2`]).
fn objective(af: &Airframe, req: &Request) -> impl Fn(&DVector<f64>) -> f64 {
    let e = Effectiveness::of(af);
    let bounds = Bounds::new(af, req);
    let d = scaled_demand(&af.b, (&af.u_min(), &af.u_max()), req, &bounds, &mut Vec::new()).d;
    let d = DVector::from_column_slice(d.as_slice());
    let eps = epsilon_weights(af, DEFAULT_EPSILON, DEFAULT_SPEED_WEIGHT, req.rho);
    let u0 = af.u_neutral();
    let (eff, rho, free) = (req.eff.clone(), req.rho, bounds.free.clone());
    move |u: &DVector<f64>| {
        let m = e.m_matrix(&eff, u);
        let g = &m * m.transpose() * (rho * rho);
        let n = e.n_vector(&eff, u, &d);
        dual_r2(&Matrix3::from_fn(|i, j| g[(i, j)]), &Vector3::new(n[0], n[1], n[2]))
            + (0..u.len()).filter(|&i| free[i]).map(|i| eps[i] * (u[i] - u0[i]).powi(2)).sum::<f64>()
    }
}

/// r² = max_{‖φ‖≤1} ‖N + ρMφ‖² = min_{τ>λ_max} τ(1 + Nᵀ(τI − G)⁻¹N) (S-lemma, no gap; Boyd &
/// Vandenberghe App. B.1), in nalgebra's eigenbasis of G, by golden-section search on
/// ln(τ − λ_max) (f is convex in τ, so unimodal there) to the resolution of f64: the dual is
/// second-order accurate in τ. Not `worst_case`: its primal route is first-order sensitive to
/// the secular root where λ_max(G) is nearly double and N nearly orthogonal to its plane, which
/// is where the polish's double case lives (measured: 4e-11 relative short of this value on a
/// random problem whose SDP optimum has λ₁ − λ₂ = 9e-11·λ₁).
fn dual_r2(g: &Matrix3<f64>, n: &Vector3<f64>) -> f64 {
    let eig = g.symmetric_eigen();
    let lmax = eig.eigenvalues.max();
    if lmax <= 0.0 {
        return n.norm_squared();
    }
    let nk = eig.eigenvectors.transpose() * n;
    let gap = eig.eigenvalues.map(|p| lmax - p);
    let f = |t: f64| {
        let dl = t.exp();
        (lmax + dl) * (1.0 + (0..3).map(|j| nk[j] * nk[j] / (dl + gap[j])).sum::<f64>())
    };
    let (mut a, mut b) = ((1e-18 * lmax).ln(), (10.0 * lmax + 10.0 * n.norm_squared()).ln());
    let r = 0.5 * (5f64.sqrt() - 1.0);
    let (mut x1, mut x2) = (b - r * (b - a), a + r * (b - a));
    let (mut f1, mut f2) = (f(x1), f(x2));
    for _ in 0..200 {
        if f1 <= f2 {
            (b, x2, f2) = (x2, x1, f1);
            x1 = b - r * (b - a);
            f1 = f(x1);
        } else {
            (a, x1, f1) = (x1, x2, f2);
            x2 = a + r * (b - a);
            f2 = f(x2);
        }
    }
    f1.min(f2).min(f(a))
}

/// Check one polished answer against the SDP; true if the polish answered it and the SDP, the
/// reference, reached its own tolerance (else `sdp_unsure` counts it: no reference to check).
fn check_against_sdp(
    af: &Airframe,
    sdp: &mut RftcaSdp,
    s: &RftcaFast,
    req: &Request,
    a: &Allocation,
    sdp_unsure: &mut usize,
) -> bool {
    let Some(c) = s.last_certificate() else {
        return false;
    };
    let j = objective(af, req);
    let sd = sdp.allocate(af, req).unwrap();
    if sd.status != Status::Optimal {
        *sdp_unsure += 1;
        return false;
    }
    let (j_sdp, j_pol) = (j(&sd.u), j(&a.u));
    let tol = 1e-11 + 1e-9 * c.upper.abs();
    assert!(c.upper - c.lower <= tol * (1.0 + 1e-9), "width {} ({req:?})", c.upper - c.lower);
    // A feasible point is never below a valid lower bound (roundoff of J: 1e-13 relative).
    assert!(j_sdp >= c.lower - 1e-13 * j_sdp.abs(), "J(u_sdp) = {j_sdp} below the lower bound {} ({req:?})", c.lower);
    // The polished u's own J is within its upper bound, hence within the width of the SDP's.
    assert!(j_pol <= c.upper + 1e-13 * j_pol.abs(), "J(u) = {j_pol} above the upper bound {}", c.upper);
    assert!(j_pol <= j_sdp + tol, "J(u) = {j_pol} vs J(u_sdp) = {j_sdp}");
    let b = Bounds::new(af, req);
    assert!(b.contains(&a.u, 0.0));
    true
}

#[test]
fn certificate_brackets_the_sdp_optimum() {
    let af = Airframe::admire();
    let mut sdp = RftcaSdp::new(&af).with_tolerance(1e-10);
    // Unrelated random problems: each one is a cold solve polished by the crossover.
    let mut rng = common::rng(77);
    let mut s = RftcaFast::new(&af).with_warm_start(true);
    let (mut polished, mut sdp_unsure, mut double) = (0, 0, 0);
    let is_double = |s: &RftcaFast| s.last_certificate().is_some_and(|c| c.double);
    for _ in 0..300 {
        let req = common::random_request(&af, &mut rng);
        s.reset_warm_start();
        let a = s.allocate(&af, &req).unwrap();
        if a.status == Status::Optimal && check_against_sdp(&af, &mut sdp, &s, &req, &a, &mut sdp_unsure) {
            polished += 1;
            double += usize::from(is_double(&s));
        }
    }
    // The paper loop: warm answers (and crossovers), every 10th step.
    let reqs = paper_requests(&af, FaultCase::Case1).0;
    let mut s = RftcaFast::new(&af).with_warm_start(true);
    let (mut warm, mut warm_double) = (0, 0);
    for (k, req) in reqs.iter().enumerate() {
        let before = s.polish_stats().accepted;
        let a = s.allocate(&af, req).unwrap();
        if k % 10 == 0
            && check_against_sdp(&af, &mut sdp, &s, req, &a, &mut sdp_unsure)
            && s.polish_stats().accepted > before
        {
            warm += 1;
            warm_double += usize::from(is_double(&s));
        }
    }
    eprintln!(
        "certificate vs SDP: {polished} of 300 random problems polished ({double} with a double λ_max), {warm} warm \
         paper-loop answers checked ({warm_double} with a double λ_max), {sdp_unsure} where clarabel stopped short \
         of its tolerance"
    );
    assert!(polished >= 100 && warm >= 30, "{polished} {warm}");
    // The double case is most of the paper loop's warm answers (fault case 1, about 6 to 13 s).
    assert!(warm_double >= 30, "{warm_double} double-case warm answers checked");
    // The reference itself must be there almost always.
    assert!(sdp_unsure <= 5, "clarabel inaccurate on {sdp_unsure} problems");
}

#[test]
fn warm_equals_cold_on_the_paper_loop() {
    let af = Airframe::admire();
    for case in [FaultCase::None, FaultCase::Case1, FaultCase::Case2] {
        let reqs = paper_requests(&af, case).0;
        let mut warm = RftcaFast::new(&af).with_warm_start(true);
        let mut cold = RftcaFast::new(&af).with_warm_start(false);
        let e = Effectiveness::of(&af);
        let (mut steps_accepted, mut accepted, mut max_dj, mut max_du) = (0u64, 0u64, 0.0f64, 0.0f64);
        for req in &reqs {
            let before = warm.polish_stats();
            let w = warm.allocate(&af, req).unwrap();
            let c = cold.allocate(&af, req).unwrap();
            assert_eq!(w.status, Status::Optimal);
            assert_eq!(c.status, Status::Optimal);
            if warm.polish_stats().accepted > before.accepted {
                accepted += 1;
                steps_accepted += u64::from(w.iterations);
            }
            let j = objective(&af, req);
            let (jw, jc) = (j(&w.u), j(&c.u));
            // Both within 1e-9 relative + 1e-11 of the optimum (the cold path's gap bound; the
            // cold solve measured up to ~4e-9 above it where its line search stalls, see
            // tests/rftca_warm_start.rs): agreement to 1e-8 relative.
            let tol = 4e-11 + 1e-8 * jc.abs();
            assert!((jw - jc).abs() <= tol, "J warm {jw} vs cold {jc} ({req:?})");
            max_dj = max_dj.max((jw - jc).abs() / jc.abs().max(1e-300));
            max_du = max_du.max((&w.u - &c.u).amax());
            // λ: an upper bound on the independent r²(u) against d_des, tight.
            let r2 = e.squared_residual(&req.eff, req.rho, &w.u, &req.d_des);
            assert!(
                r2 <= w.lambda + 1e-12 * (1.0 + r2) && w.lambda - r2 <= 1e-9 * (1.0 + r2),
                "λ {} vs {r2}",
                w.lambda
            );
        }
        let st = warm.polish_stats();
        eprintln!(
            "paper loop {case:?}: {} solves, warm path accepted {accepted} ({:.1} %), {:.2} Newton steps per accepted \
             solve, {} fallbacks to the cold solve; crossovers certified {} of {}; max |ΔJ|/J {max_dj:.2e}, \
             max |u_warm − u_cold| {max_du:.2e} deg; double λ_max: {} warm answers, crossovers certified {} of {}",
            reqs.len(),
            100.0 * accepted as f64 / reqs.len() as f64,
            steps_accepted as f64 / accepted.max(1) as f64,
            st.attempts - st.accepted,
            st.crossovers_certified,
            st.crossovers,
            st.double_accepted,
            st.double_crossovers_certified,
            st.double_crossovers
        );
        assert!(accepted as f64 >= 0.8 * reqs.len() as f64, "warm path accepted only {accepted}");
        // The double λ_max steps (about 6 to 13 s of each loop) are among them, each one checked above.
        assert!(
            st.double_accepted as f64 >= 0.4 * reqs.len() as f64,
            "{} double-case warm answers",
            st.double_accepted
        );
    }
}

/// Warm = cold on the gateway bench's step loop (`rftca::bench::step_loop`, estimator on and
/// off): at its reference edges the warm path fails and the cold solve answers with its early
/// crossover after the failed homotopy (`RftcaFast::run`), so this is where that path is checked.
#[test]
fn warm_equals_cold_on_the_step_loop() {
    let af = Airframe::admire();
    let e = Effectiveness::of(&af);
    for fdi in [true, false] {
        let reqs = rftca::bench::step_loop(&af, fdi);
        let mut warm = RftcaFast::new(&af).with_warm_start(true);
        let mut cold = RftcaFast::new(&af).with_warm_start(false);
        let (mut fallbacks, mut max_dj) = (0u64, 0.0f64);
        for req in &reqs {
            let before = warm.polish_stats();
            let w = warm.allocate(&af, req).unwrap();
            let c = cold.allocate(&af, req).unwrap();
            assert_eq!(w.status, Status::Optimal);
            assert_eq!(c.status, Status::Optimal);
            let after = warm.polish_stats();
            fallbacks += (after.attempts - before.attempts) - (after.accepted - before.accepted);
            let j = objective(&af, req);
            let (jw, jc) = (j(&w.u), j(&c.u));
            // As on the paper loop: both within the cold path's gap bound of the optimum.
            let tol = 4e-11 + 1e-8 * jc.abs();
            assert!((jw - jc).abs() <= tol, "J warm {jw} vs cold {jc} ({req:?})");
            max_dj = max_dj.max((jw - jc).abs() / jc.abs().max(1e-300));
            let r2 = e.squared_residual(&req.eff, req.rho, &w.u, &req.d_des);
            assert!(
                r2 <= w.lambda + 1e-12 * (1.0 + r2) && w.lambda - r2 <= 1e-9 * (1.0 + r2),
                "λ {} vs {r2}",
                w.lambda
            );
        }
        eprintln!("step loop (FDI {fdi}): {} solves, {fallbacks} warm fallbacks, max |ΔJ|/J {max_dj:.2e}", reqs.len());
        // The 15 reference edges at least (k mod 200 = 0) fall back: the path is exercised.
        assert!(fallbacks >= 15, "{fallbacks} fallbacks");
    }
}

/// How far the crossover reaches: the barrier stopped after K Newton steps, then polished.
#[test]
#[ignore = "measurement: cargo test --release --test rftca_polish -- --ignored --nocapture"]
fn measure_crossover_from_coarse_barrier_iterates() {
    let af = Airframe::admire();
    let mut rng = common::rng(5);
    let reqs: Vec<Request> = (0..1000).map(|_| common::random_request(&af, &mut rng)).collect();
    let loop_reqs = paper_requests(&af, FaultCase::Case1).0;
    for k in [4u32, 6, 8, 10, 12, 14, 16, 150] {
        let count = |set: &[Request]| {
            let (mut certified, mut total) = (0, 0);
            for req in set {
                let mut s = RftcaFast::new(&af).with_max_iter(k).with_warm_start(true).with_early_crossover(None);
                let a = s.allocate(&af, req).unwrap();
                if Bounds::new(&af, req).all_lost() || a.status == Status::Fallback {
                    continue;
                }
                total += 1;
                certified += usize::from(s.last_certificate().is_some());
            }
            (certified, total)
        };
        let (c1, t1) = count(&reqs);
        let (c2, t2) = count(&loop_reqs);
        eprintln!(
            "barrier stopped after {k} steps: polish certified {c1} of {t1} random problems, {c2} of {t2} paper-loop ones"
        );
    }
}

/// Wall time of the warm path in the paper loop (fault case 1, 5 passes), split into the
/// solves it answered (by structure: the double top eigenvalue, the k ≤ 2 points) and the
/// fallbacks, with the Newton steps of each; reported, not asserted.
#[test]
#[ignore = "measurement: cargo test --release --test rftca_polish -- --ignored --nocapture"]
fn measure_warm_path_time_in_the_paper_loop() {
    let af = Airframe::admire();
    let reqs = paper_requests(&af, FaultCase::Case1).0;
    let pct = |v: &mut Vec<(f64, u32)>, p: f64| {
        v.sort_by(|a, b| a.0.total_cmp(&b.0));
        if v.is_empty() { f64::NAN } else { v[((v.len() - 1) as f64 * p).round() as usize].0 }
    };
    let mean_steps = |v: &[(f64, u32)]| v.iter().map(|x| f64::from(x.1)).sum::<f64>() / v.len().max(1) as f64;
    for warm_on in [false, true] {
        let mut s = RftcaFast::new(&af).with_warm_start(warm_on);
        let mut out = Allocation::neutral(&af);
        let mut bounds = Bounds::new(&af, &reqs[0]);
        let (mut all, mut dbl, mut pts, mut rest) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        for _ in 0..5 {
            s.reset_warm_start();
            for req in &reqs {
                let before = s.polish_stats();
                let t0 = std::time::Instant::now();
                bounds.update(&af, req);
                s.solve_into(req, &bounds, &mut out);
                let dt = (t0.elapsed().as_secs_f64() * 1e6, out.iterations);
                all.push(dt);
                let after = s.polish_stats();
                if after.double_accepted > before.double_accepted {
                    dbl.push(dt)
                } else if after.accepted > before.accepted {
                    pts.push(dt)
                } else {
                    rest.push(dt)
                }
            }
        }
        let n = all.len() as f64;
        eprintln!(
            "warm start {warm_on}: all {} solves median {:.2} / p99 {:.2} µs",
            all.len(),
            pct(&mut all, 0.5),
            pct(&mut all, 0.99)
        );
        for (name, v) in
            [("warm, double λ_max", &mut dbl), ("warm, k ≤ 2 points", &mut pts), ("the others (cold)", &mut rest)]
        {
            eprintln!(
                "  {name}: {} ({:.1} %), median {:.2} / p10 {:.2} / p90 {:.2} / p99 {:.2} µs, {:.2} Newton steps",
                v.len(),
                100.0 * v.len() as f64 / n,
                pct(v, 0.5),
                pct(v, 0.1),
                pct(v, 0.9),
                pct(v, 0.99),
                mean_steps(v)
            );
        }
    }
}

/// Why the warm path's fallbacks fall back (issue 12, the loop's p99): in each paper loop, every
/// solve the warm path did not answer, by [`WarmFailure`], with the structure it started from
/// and the one the cold solve's crossover ended in (double λ_max / k maximisers, how many bounds
/// entered or left the active set), and the Newton steps per solve (mean, p99, max); reported,
/// not asserted.
#[test]
#[ignore = "measurement: cargo test --release --test rftca_polish classify -- --ignored --nocapture"]
fn classify_warm_failures_in_the_paper_loop() {
    use std::collections::BTreeMap;
    let af = Airframe::admire();
    for case in [FaultCase::None, FaultCase::Case1, FaultCase::Case2] {
        let reqs = paper_requests(&af, case).0;
        let mut s = RftcaFast::new(&af);
        let mut out = Allocation::neutral(&af);
        let mut bounds = Bounds::new(&af, &reqs[0]);
        let mut classes: BTreeMap<String, usize> = BTreeMap::new();
        let mut steps = Vec::new();
        let (mut fails, mut homotopy) = (Vec::new(), Vec::new());
        for (t, req) in reqs.iter().enumerate() {
            let prev = s.warm_structure();
            let before = s.polish_stats();
            bounds.update(&af, req);
            s.solve_into(req, &bounds, &mut out);
            steps.push(out.iterations);
            let after = s.polish_stats();
            if after.homotopies_certified > before.homotopies_certified {
                homotopy.push((t, out.iterations));
            }
            if after.accepted > before.accepted {
                continue;
            }
            let why = s.last_warm_failure();
            let now = s.warm_structure();
            let shape = |x: Option<(bool, usize, u32, u32)>| match x {
                None => "none".to_string(),
                Some((true, _, _, _)) => "double".to_string(),
                Some((false, k, _, _)) => format!("k={k}"),
            };
            let moved = match (prev, now) {
                (Some(a), Some(b)) => ((a.2 ^ b.2) | (a.3 ^ b.3)).count_ones().to_string(),
                _ => "?".to_string(),
            };
            let key = format!("{why:?}: {} -> {}, {moved} bounds changed", shape(prev), shape(now));
            *classes.entry(key).or_default() += 1;
            fails.push((t, out.iterations));
        }
        let n = steps.len();
        let mean = steps.iter().map(|&x| f64::from(x)).sum::<f64>() / n as f64;
        let mut sorted = steps.clone();
        sorted.sort_unstable();
        let st = s.polish_stats();
        eprintln!(
            "paper loop {case:?}: {} of {n} not answered warm; Newton steps per solve mean {mean:.2}, p99 {}, max {}; \
             homotopies certified {} of {}",
            fails.len(),
            sorted[(n - 1) * 99 / 100],
            sorted[n - 1],
            st.homotopies_certified,
            st.homotopies
        );
        for (k, v) in &classes {
            eprintln!("  {v:4}  {k}");
        }
        eprintln!("  at steps (step: Newton steps): {fails:?}");
        eprintln!("  answered by the homotopy (step: Newton steps): {homotopy:?}");
    }
}

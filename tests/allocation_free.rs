//! The fast RFTCA solver makes no heap allocation per call in the steady state
//! (issue 5), cold and warm-started, and neither do `Wls`, `Pinv` and the λ certificate
//! (issue 12): counted by a global allocator over many different requests. Nor does a
//! whole control step, `FlightControl::step` (issue 12, the real-time path), with the
//! on-board estimator off and on (through a fault's declaration).

mod common;

use nalgebra::DVector;
use rftca::airframe::Airframe;
use rftca::allocation::pinv::Pinv;
use rftca::allocation::rftca_fast::RftcaFast;
use rftca::allocation::wls::Wls;
use rftca::allocation::worst_case::{Effectiveness, squared_residual};
use rftca::allocation::{Allocation, Allocator, Bounds, Method, Request, Status};
use rftca::controller::VirtualController;
use rftca::fdi::{Fdi, FdiConfig};
use rftca::flight_control::FlightControl;
use rftca::simulation::actuators::ActuatorModel;
use rftca::simulation::faults::FaultCase;
use rftca::simulation::plant::Plant;
use rftca::simulation::scenario::Scenario;

#[path = "support/counting_alloc.rs"]
mod counting_alloc;
use counting_alloc::{Counting, count};

#[global_allocator]
static GLOBAL: Counting = Counting;

/// The tests take turns, so that one test's set-up cannot overlap another's counted calls.
static TURN: std::sync::Mutex<()> = std::sync::Mutex::new(());

#[test]
fn solve_into_allocates_nothing_per_call() {
    let _turn = TURN.lock().unwrap_or_else(|e| e.into_inner());
    let af = Airframe::admire();
    let mut rng = common::rng(99);
    let requests: Vec<_> = (0..500).map(|_| common::random_request(&af, &mut rng)).collect();
    // Cold solves, so that the answers are reproducible call by call.
    let mut solver = RftcaFast::new(&af).with_warm_start(false);
    let mut bounds = Bounds::new(&af, &requests[0]);
    let mut out = solver.allocate(&af, &requests[0]).unwrap();
    // Expected answers, computed through the ordinary trait path.
    let expected: Vec<Allocation> = requests.iter().map(|r| solver.allocate(&af, r).unwrap()).collect();
    let mut solved = 0;
    let during = count(|| {
        for (req, exp) in requests.iter().zip(&expected) {
            bounds.update(&af, req);
            if bounds.all_lost() || exp.status == Status::Fallback {
                continue;
            }
            solver.solve_into(req, &bounds, &mut out);
            assert_eq!(out.u, exp.u);
            assert_eq!(out.lambda, exp.lambda);
            solved += 1;
        }
    });
    assert!(solved > 400, "only {solved} requests exercised the Newton path");
    assert_eq!(during, 0, "{during} heap allocations over {solved} calls");
}

/// The warm-started solver in a loop of nearby requests, the rate window
/// following the last answer: no heap allocation either.
#[test]
fn warm_started_solve_into_allocates_nothing() {
    let _turn = TURN.lock().unwrap_or_else(|e| e.into_inner());
    let af = Airframe::admire();
    let mut solver = RftcaFast::new(&af).with_warm_start(true);
    let mut req = Request::healthy(&af, DVector::from_vec(vec![1.0, -2.0, 0.5]));
    req.u_prev = Some(af.u_neutral());
    let mut bounds = Bounds::new(&af, &req);
    let mut out = solver.allocate(&af, &req).unwrap();
    let mut warm_steps = 0;
    let during = count(|| {
        for k in 0..1000 {
            let t = k as f64 * 0.01;
            req.d_des[0] = 20.0 * (0.7 * t).sin();
            req.d_des[1] = -8.0 * (1.3 * t).cos();
            req.d_des[2] = 3.0 * (0.4 * t).sin();
            if let Some(up) = req.u_prev.as_mut() {
                up.copy_from(&out.u);
            }
            bounds.update(&af, &req);
            solver.solve_into(&req, &bounds, &mut out);
            assert_eq!(out.status, Status::Optimal);
            warm_steps += out.iterations;
        }
    });
    assert!(warm_steps > 0);
    assert_eq!(during, 0, "{during} heap allocations over 1000 warm-started calls");
}

/// `Wls::solve_into`, `Pinv::solve_into` and the λ certificate make no heap allocation;
/// their answers equal the trait path's.
#[test]
fn wls_pinv_and_worst_case_allocate_nothing() {
    let _turn = TURN.lock().unwrap_or_else(|e| e.into_inner());
    let af = Airframe::admire();
    let mut rng = common::rng(98);
    let requests: Vec<_> = (0..500).map(|_| common::random_request(&af, &mut rng)).collect();
    let (mut wls, mut pinv) = (Wls::new(&af), Pinv::new(&af));
    let exp_w: Vec<Allocation> = requests.iter().map(|r| wls.allocate(&af, r).unwrap()).collect();
    let exp_p: Vec<Allocation> = requests.iter().map(|r| pinv.allocate(&af, r).unwrap()).collect();
    let e = Effectiveness::of(&af);
    let mut bounds = Bounds::new(&af, &requests[0]);
    let (mut out_w, mut out_p) = (exp_w[0].clone(), exp_p[0].clone());
    let mut lambdas = 0.0;
    let mut solved = 0;
    let during = count(|| {
        for ((req, ew), ep) in requests.iter().zip(&exp_w).zip(&exp_p) {
            bounds.update(&af, req);
            if bounds.all_lost() {
                continue;
            }
            wls.solve_into(req, &bounds, &mut out_w);
            pinv.solve_into(req, &bounds, &mut out_p);
            assert_eq!(out_w.u, ew.u);
            assert_eq!(out_p.u, ep.u);
            lambdas += e.squared_residual(&req.eff, req.rho, &out_w.u, &req.d_des);
            lambdas += squared_residual(&af, &req.eff, req.rho, &out_p.u, &req.d_des);
            solved += 1;
        }
    });
    assert!(solved > 400 && lambdas.is_finite());
    assert_eq!(during, 0, "{during} heap allocations over {solved} calls of each");
}

/// `FlightControl::step_with_offset` (and `step_fdi` with the estimator off) in the
/// paper's closed loop, rate window on, surfaces failing at 3 s, demands that
/// saturate (the rate window, mostly): no heap allocation in any step for rftca, pinv and wls. Each answer is
/// checked against the allocating route: d_des = K x + Kref r_f with the prefilter
/// r_f(k) = a r_f(k−1) + (1 − a) r(k) computed here, and u and λ equal to a fresh
/// allocator's `allocate` on a freshly built request (fresh bounds and answer).
#[test]
fn flight_control_step_allocates_nothing() {
    let _turn = TURN.lock().unwrap_or_else(|e| e.into_inner());
    let af = Airframe::admire();
    let ctrl = VirtualController::from_airframe(&af).unwrap();
    let a: Vec<f64> =
        ctrl.prefilter_tau.iter().map(|&tau| if tau > 0.0 { (-af.ts / tau).exp() } else { 0.0 }).collect();
    let faulty = DVector::from_vec(vec![1.0, 1.0, 0.3, 1.0, 0.0, 1.0, 0.6]);
    for method in [Method::Rftca, Method::Pinv, Method::Wls] {
        let mut fc = FlightControl::new(&af, ctrl.clone(), method);
        let mut fresh = method.build(&af);
        let mut plant = Plant::new(&af, &vec![0.0; af.b_unc.len()], 0.3, 7).unwrap();
        let (mut r_f, mut u_prev) = (DVector::zeros(3), af.u_neutral());
        let (mut u, mut d_des, mut lambda) = (af.u_neutral(), DVector::zeros(3), 0.0);
        let offset = DVector::from_vec(vec![0.3, -0.2, 0.05]);
        let (mut allocations, mut saturated) = (0, 0);
        for k in 0..1200 {
            let t = k as f64 * af.ts;
            // α and p square waves, large enough that the surfaces saturate.
            let alpha = if (k / 200) % 2 == 0 { 12.0 } else { -6.0 };
            let p = if (k / 150) % 2 == 0 { 90.0 } else { -90.0 };
            let r = DVector::from_vec(vec![alpha, 0.0, p]);
            let eff = if t < 3.0 { DVector::from_element(7, 1.0) } else { faulty.clone() };
            let overrides: Vec<Option<f64>> = eff.iter().map(|&e| (e != 1.0).then_some(e)).collect();
            let with_offset = k % 3 == 0;
            let x = plant.x.clone();
            allocations += count(|| {
                let out = if k % 4 == 1 {
                    fc.step_fdi(&x, &r, &overrides, with_offset.then_some(&offset))
                } else {
                    fc.step_with_offset(&x, &r, &eff, with_offset.then_some(&offset))
                }
                .unwrap();
                u.copy_from(&out.allocation.u);
                d_des.copy_from(&out.d_des);
                lambda = out.allocation.lambda;
            });
            for i in 0..3 {
                r_f[i] = a.get(i).copied().unwrap_or(0.0) * r_f[i] + (1.0 - a.get(i).copied().unwrap_or(0.0)) * r[i];
            }
            let d_exp = &ctrl.k * &x + &ctrl.kref * &r_f;
            assert!((&d_des - &d_exp).amax() <= 1e-9 * (1.0 + d_exp.amax()), "{method} k = {k}: d_des");
            // The allocation from that d_des (wls's γ = 1e6 turns d_des's roundoff into 1e-8 deg).
            let target = if with_offset { &d_des - &offset } else { d_des.clone() };
            let req = Request { d_des: target, eff: eff.clone(), rho: af.rho, u_prev: Some(u_prev.clone()) };
            let exp = fresh.allocate(&af, &req).unwrap();
            assert_ne!(exp.status, Status::Fallback, "{method} k = {k}");
            assert_eq!(u, exp.u, "{method} k = {k}");
            assert_eq!(lambda, exp.lambda, "{method} k = {k}");
            // At a bound of this step's box: a position limit or the rate window.
            let at_bound = af.surfaces.iter().zip(u.iter().zip(u_prev.iter())).any(|(s, (&v, &up))| {
                let (lo, hi) = (s.min.max(up - s.rate * af.ts), s.max.min(up + s.rate * af.ts));
                v <= lo + 1e-9 || v >= hi - 1e-9
            });
            saturated += usize::from(at_bound);
            u_prev.copy_from(&u);
            plant.step(&u, &eff);
        }
        assert!(saturated > 50, "{method}: only {saturated} steps reached a bound");
        assert_eq!(allocations, 0, "{method}: {allocations} heap allocations over 1200 control steps");
    }
}

/// `FlightControl::step_fdi` with the estimator on (the gateway's default), in the paper's
/// closed loop with physical actuators and fault case 1 (δrie lost, δr at 80 % from 6.5 s),
/// the estimator told nothing: after a warm-up (the GLR window filling) no step allocates,
/// through the estimator's declaration of the lost surface, its covariance reset and the
/// frozen-bias (Joseph) updates before it. What the loop ran is checked against the plant's
/// truth (a declaration after the onset; the lost surface declared at the end) and against a second
/// estimator fed the same measurements and sent commands through the allocating accessors
/// (`eff_hat()`, a fresh `excitation()` on a third one): the same estimates at every step, and
/// every command is the allocator's answer plus that excitation, within the rate window and
/// the limits.
#[test]
fn flight_control_step_fdi_allocates_nothing_through_a_declaration() {
    let _turn = TURN.lock().unwrap_or_else(|e| e.into_inner());
    let af = Airframe::admire();
    let ctrl = VirtualController::from_airframe(&af).unwrap();
    let case = FaultCase::Case1;
    let lost = 3;
    let onset = case.fault().unwrap().0;
    for method in [Method::Rftca, Method::Pinv] {
        let cfg = FdiConfig::for_airframe(&af);
        let mut fc = FlightControl::new(&af, ctrl.clone(), method);
        fc.enable_fdi(cfg.clone());
        let (mut shadow, mut exciter) = (Fdi::new(&af, cfg.clone()), Fdi::new(&af, cfg.clone()));
        let mut fresh = method.build(&af);
        let mut d_des = DVector::zeros(3);
        let mut plant =
            Plant::with_actuators(&af, &vec![0.0; af.b_unc.len()], 0.3, 4, ActuatorModel::PHYSICAL).unwrap();
        let none = [None; 7];
        const WARMUP: usize = 100;
        let (mut allocations, mut u, mut declared_at) = (0, af.u_neutral(), None);
        let mut u_prev = af.u_neutral();
        for k in 0..900u64 {
            let t = k as f64 * af.ts;
            let r = DVector::from_row_slice(&Scenario::Paper.reference(t));
            let x = plant.x.clone();
            let n = count(|| {
                let out = fc.step_fdi(&x, &r, &none, None).unwrap();
                u.copy_from(&out.allocation.u);
                d_des.copy_from(&out.d_des);
            });
            if k as usize >= WARMUP {
                allocations += n;
            }
            // The same estimator through the allocating API, on the same inputs: its filter
            // update with x (the GLR bank's update follows the command, as in step_fdi).
            shadow.measure(&x);
            // The allocator's answer for the estimates (d_des less the declared offsets'
            // moment), plus the excitation, within the rate window and the limits.
            let eff = shadow.eff_hat();
            let req = Request {
                d_des: &d_des - shadow.offset_moment(),
                eff: eff.clone(),
                rho: af.rho,
                u_prev: Some(u_prev.clone()),
            };
            let alloc = fresh.allocate(&af, &req).unwrap();
            let e = exciter.excitation(&eff);
            for (i, s) in af.surfaces.iter().enumerate() {
                let step = s.rate * af.ts;
                let want = (alloc.u[i] + e[i]).clamp(u_prev[i] - step, u_prev[i] + step).clamp(s.min, s.max);
                assert_eq!(u[i], want, "{method} k = {k} surface {i}");
            }
            shadow.commanded(&u);
            shadow.finish();
            let est = fc.fdi().unwrap();
            assert_eq!(est.eff_hat(), shadow.eff_hat(), "{method} k = {k}");
            assert_eq!(est.fault_flags(), shadow.fault_flags(), "{method} k = {k}");
            if est.fault_flags() != 0 && declared_at.is_none() {
                declared_at = Some((k, t, est.fault_flags()));
            }
            u_prev.copy_from(&u);
            plant.step(&u, &DVector::from_vec(case.effectiveness(k, af.ts, 7)));
        }
        let (k, t, flags) = declared_at.unwrap_or_else(|| panic!("{method}: nothing declared"));
        let last = fc.fdi().unwrap().fault_flags();
        println!("{method}: first flags {flags:#b} at t = {t:.2} s (onset {onset} s), at the end {last:#b}");
        assert!(last & (1 << lost) != 0, "{method}: the lost surface is declared at the end ({last:#b})");
        assert!(t > onset && k as usize > WARMUP, "{method}: declared at {t} s, within the counted steps");
        assert_eq!(allocations, 0, "{method}: {allocations} heap allocations over {} FDI-on steps", 900 - WARMUP);
    }
}

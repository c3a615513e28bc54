//! The fault-case closed loops (SPEC §4 `rftca simulate`, cases 1 and 2, native
//! loop of `simulation::closed_loop`) give the same state trajectories with the
//! fast RFTCA solver and with the clarabel SDP reference, to 1e-6 relative to
//! each state's peak max(1, maxₖ|xᵢ(k)|) over the run (issue 5). The floor is the reference's accuracy in u (clarabel's
//! default 1e-8 gap): along the paper runs the fast solver's u has the lower
//! r²(u) + ε‖u − u₀‖² of the two; the largest absolute difference is ≈ 1e-6.

use rftca::airframe::Airframe;
use rftca::allocation::Method;
use rftca::controller::VirtualController;
use rftca::simulation::closed_loop::{SimConfig, run};
use rftca::simulation::faults::FaultCase;

fn trajectories(case: FaultCase) {
    let af = Airframe::admire();
    let ctrl = VirtualController::from_airframe(&af).unwrap();
    let [fast, sdp] = [Method::Rftca, Method::RftcaSdp].map(|m| {
        let (af, ctrl) = (af.clone(), ctrl.clone());
        std::thread::spawn(move || run(&af, &ctrl, &SimConfig::paper(&af, case, m)).unwrap())
    });
    let (fast, sdp) = (fast.join().unwrap(), sdp.join().unwrap());
    assert_eq!(fast.samples.len(), sdp.samples.len());
    let peak: Vec<f64> =
        (0..af.n_states()).map(|i| sdp.samples.iter().map(|s| s.x[i].abs()).fold(1.0, f64::max)).collect();
    let mut worst: f64 = 0.0;
    for (a, b) in fast.samples.iter().zip(&sdp.samples) {
        for (i, (xa, xb)) in a.x.iter().zip(&b.x).enumerate() {
            let err = (xa - xb).abs();
            worst = worst.max(err);
            assert!(err <= 1e-6 * peak[i], "{case:?}, t = {:.2} s: state {i} differs by {err:e}", a.t);
        }
    }
    eprintln!("{case:?}: max |x_fast − x_sdp| = {worst:e} over {} samples", fast.samples.len());
}

#[test]
fn case_1_fast_and_sdp_trajectories_coincide() {
    trajectories(FaultCase::Case1);
}

#[test]
fn case_2_fast_and_sdp_trajectories_coincide() {
    trajectories(FaultCase::Case2);
}

use rftca::airframe::Airframe;
use rftca::synthesis::*;
use rftca::controller::VirtualController;
use rftca::simulation::{closed_loop::*, faults::FaultCase};
use rftca::allocation::Method;
fn main() {
    let args: Vec<f64> = std::env::args().skip(1).map(|s| s.parse().unwrap()).collect();
    let af = Airframe::admire();
    let d = Design { r_p: args[0], w_y: args[1], w_u: args[2], gamma: if args[3] > 0.0 { Some(args[3]) } else { None }, margin: 1e-9 };
    let r = synthesize(&af, &d).unwrap();
    println!("rho={:.5} h2={:.4} hinf={:.4}", r.spectral_radius, r.h2, r.hinf);
    let ctrl = VirtualController { k: r.k, kref: r.kref };
    for (case, method, reconf) in [(FaultCase::None, Method::Rftca, true), (FaultCase::Case1, Method::Rftca, true), (FaultCase::Case2, Method::Rftca, true),(FaultCase::None, Method::Pinv, false),(FaultCase::Case1, Method::Pinv, false),(FaultCase::Case2, Method::Pinv, false)] {
        let mut cfg = SimConfig::paper(&af, case, method);
        cfg.reconfigure = reconf;
        let t0 = std::time::Instant::now();
        let tr = run(&af, &ctrl, &cfg).unwrap();
        let s = tr.summary(&af, "");
        println!("{:?} {} rms={:.4?} maxu={:.2?} wl={:.3} med={:.0}us fb={} ({:.1}s)", case, method, s.rms, s.max_abs_u, s.worst_lambda, s.median_solve_us, s.fallbacks, t0.elapsed().as_secs_f64());
    }
}

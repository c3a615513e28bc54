//! The allocation benchmark against the peer crate `wls-alloc` 0.4 (issue 12), in one run
//! on identical problems, and the fixed-count driver of `scripts/bench-callgrind`.
//!
//! ```sh
//! cargo bench --bench peer                                 # table: median / p99 per class
//! target/release/deps/peer-… solve wls 2000               # 2000 solves of one method (scripts/bench-callgrind)
//! RFTCA_LOOP=/tmp/loop.txt RFTCA_DUMP=/tmp/u.txt …/peer-… solve loop-warm 2001   # the loop's requests
//!                                                          # recorded once, replayed; every u written
//! STEP_TRACE=1 target/release/deps/peer-… solve loop-step 3200  # one line per solve: k, steps, warm failure
//! ```
//!
//! Problems: the bench classes of `rftca::bench` (inside, saturating, unattainable,
//! rate-limited), and for the in-loop RFTCA rows the requests of the paper's closed loop
//! (fault case 1, physical actuators, rate windows), solved in order cold and warm, and of the
//! gateway bench's step loop (`rftca::bench::step_loop`: square-wave references; `loop-step`
//! with the estimator on as the gateway runs by default, `loop-step-nofdi` without, and their
//! `-cold` variants).
//!
//! The peer is posed as the project's `wls` poses its problem: min ‖A u − b‖², A = [√γ BW; I],
//! b = [√γ d_des; u_h] with γ = 1e6 and u_h the held position, over all 7 surfaces with
//! umin = umax = u_h for those that are not free (lost or pinned). `wls-alloc` works in f32.
//! Its answer is checked against the project's: the same active set, and u within f32 accuracy.

use nalgebra::DVector;
use rftca::airframe::Airframe;
use rftca::allocation::pinv::Pinv;
use rftca::allocation::rftca_fast::{EarlyCrossover, RftcaFast};
use rftca::allocation::wls::{DEFAULT_GAMMA, Wls};
use rftca::allocation::{Allocation, Allocator, Bounds, Method, Request};
use rftca::bench::Class;
use std::hint::black_box;
use std::time::Instant;
use wls_alloc::{MatA, VecN};

const NU: usize = 7;
const NC: usize = 10;

/// The peer's problem data for one request.
struct Peer {
    a: MatA<NC, NU>,
    b: VecN<NC>,
    umin: VecN<NU>,
    umax: VecN<NU>,
    us: VecN<NU>,
    ws: [i8; NU],
}

fn pose_peer(af: &Airframe, req: &Request, bounds: &Bounds) -> Peer {
    let g = DEFAULT_GAMMA.sqrt();
    let mut a = MatA::<NC, NU>::zeros();
    let mut b = VecN::<NC>::zeros();
    for r in 0..3 {
        for i in 0..NU {
            a[(r, i)] = (g * af.b[(r, i)] * req.eff[i]) as f32;
        }
        b[r] = (g * req.d_des[r]) as f32;
    }
    for i in 0..NU {
        a[(3 + i, i)] = 1.0;
        b[3 + i] = bounds.hold[i] as f32;
    }
    let umin = VecN::<NU>::from_fn(|i, _| if bounds.free[i] { bounds.lo[i] } else { bounds.hold[i] } as f32);
    let umax = VecN::<NU>::from_fn(|i, _| if bounds.free[i] { bounds.hi[i] } else { bounds.hold[i] } as f32);
    let us = VecN::<NU>::from_fn(|i, _| bounds.hold[i] as f32);
    Peer { a, b, umin, umax, us, ws: [0; NU] }
}

/// One peer solve from the same start as the project's `wls` (u = u_h, nothing active).
fn solve_peer(af: &Airframe, req: &Request, bounds: &Bounds) -> Peer {
    let mut p = pose_peer(af, req, bounds);
    let stats = wls_alloc::raw::solve_cls::<NU, NC>(&p.a, &p.b, &p.umin, &p.umax, &mut p.us, &mut p.ws, 100);
    black_box(stats);
    p
}

fn pct(v: &mut [f64], p: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * p).round() as usize]
}

/// The requests of the paper loop (fault case 1, physical actuators), replayed in order.
fn paper_loop(af: &Airframe) -> Vec<Request> {
    use rftca::controller::VirtualController;
    use rftca::simulation::actuators::ActuatorModel;
    use rftca::simulation::closed_loop::{SimConfig, run};
    use rftca::simulation::faults::FaultCase;
    let ctrl = VirtualController::from_airframe(af).expect("controller");
    let mut cfg = SimConfig::paper_with(af, FaultCase::Case1, Method::Rftca, ActuatorModel::PHYSICAL);
    cfg.duration = 20.0;
    let traj = run(af, &ctrl, &cfg).expect("paper loop");
    let mut prev = af.u_neutral();
    traj.samples
        .iter()
        .map(|s| {
            let r = Request {
                d_des: DVector::from_vec(s.d_des.clone()),
                eff: DVector::from_vec(s.eff.clone()),
                rho: cfg.rho,
                u_prev: Some(prev.clone()),
            };
            prev = DVector::from_vec(s.u.clone());
            r
        })
        .collect()
}

/// The paper loop's requests, through the file `RFTCA_LOOP` when set (see `main`): one request
/// a line, d_des, eff, ρ and u_prev written with `{:?}` (exact round trip).
fn loop_requests(af: &Airframe) -> Vec<Request> {
    let Ok(path) = std::env::var("RFTCA_LOOP") else {
        return paper_loop(af);
    };
    let vec = |v: &DVector<f64>| v.iter().map(|x| format!("{x:?}")).collect::<Vec<_>>().join(",");
    if let Ok(text) = std::fs::read_to_string(&path) {
        let parse = |s: &str| DVector::from_vec(s.split(',').map(|x| x.parse().expect("RFTCA_LOOP")).collect());
        return text
            .lines()
            .map(|l| {
                let f: Vec<&str> = l.split(' ').collect();
                Request {
                    d_des: parse(f[0]),
                    eff: parse(f[1]),
                    rho: f[2].parse().expect("RFTCA_LOOP"),
                    u_prev: (f[3] != "-").then(|| parse(f[3])),
                }
            })
            .collect();
    }
    let lp = paper_loop(af);
    let text: String = lp
        .iter()
        .map(|r| {
            let prev = r.u_prev.as_ref().map_or_else(|| "-".to_string(), vec);
            format!("{} {} {:?} {}\n", vec(&r.d_des), vec(&r.eff), r.rho, prev)
        })
        .collect();
    std::fs::write(&path, text).expect("RFTCA_LOOP");
    lp
}

/// Newton steps per solve: mean, p99, max and a histogram (bins of 5 steps), as the driver prints them.
fn step_summary(steps: &[u32]) -> String {
    let mut v: Vec<f64> = steps.iter().map(|&s| f64::from(s)).collect();
    let mean = v.iter().sum::<f64>() / v.len().max(1) as f64;
    let (p99, max) = (pct(&mut v, 0.99), v.last().copied().unwrap_or(0.0));
    let mut bins = [0usize; 12];
    for &s in steps {
        bins[(s as usize / 5).min(11)] += 1;
    }
    let hist: Vec<String> = bins
        .iter()
        .enumerate()
        .filter(|(_, n)| **n > 0)
        .map(|(b, n)| if b == 11 { format!("55+: {n}") } else { format!("{}-{}: {n}", 5 * b, 5 * b + 4) })
        .collect();
    format!("mean {mean:.2}, p99 {p99}, max {max}; histogram {}", hist.join(", "))
}

/// RFTCA on a loop's requests in order, `repeats` times from a fresh warm start: every solve's
/// wall time (µs, bounds update included) and the first repeat's Newton steps per solve.
fn time_loop(
    af: &Airframe,
    reqs: &[Request],
    warm: bool,
    repeats: usize,
    bounds: &mut Bounds,
    out: &mut Allocation,
) -> (Vec<f64>, Vec<f64>) {
    let mut s = RftcaFast::new(af).with_warm_start(warm);
    let (mut t, mut steps) = (Vec::new(), Vec::new());
    for rep in 0..repeats {
        s.reset_warm_start();
        for req in reqs {
            let t0 = Instant::now();
            bounds.update(af, req);
            s.solve_into(req, bounds, out);
            t.push(t0.elapsed().as_secs_f64() * 1e6);
            if rep == 0 {
                steps.push(f64::from(out.iterations));
            }
        }
    }
    (t, steps)
}

fn main() {
    let af = Airframe::admire();
    let args: Vec<String> = std::env::args().skip(1).collect();
    // Measurement: RFTCA_BENCH_SEED (default 7) draws another set of bench problems.
    let seed = std::env::var("RFTCA_BENCH_SEED").ok().and_then(|s| s.parse().ok()).unwrap_or(7);
    let problems = rftca::bench::classified_problems(&af, 400, seed);
    if args.first().map(String::as_str) == Some("solve") {
        // Fixed-count driver for callgrind: `solve <method> <count>`.
        let method = args.get(1).map_or("rftca", String::as_str);
        let count: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(1000);
        let class = args.get(3).cloned();
        let set: Vec<&Request> =
            problems.iter().filter(|(c, _)| class.as_deref().is_none_or(|n| n == c.name())).map(|(_, r)| r).collect();
        // RFTCA_LOOP=FILE: the paper loop's requests read from FILE, or recorded there when it
        // does not exist (so two builds answer the same requests: the recording itself runs the
        // warm allocator, whose roundoff moves the later d_des); RFTCA_DUMP=FILE: every solve's u.
        let lp = if method.starts_with("loop-step") {
            rftca::bench::step_loop(&af, !method.contains("nofdi"))
        } else if method.starts_with("loop") {
            loop_requests(&af)
        } else {
            Vec::new()
        };
        let mut dump = std::env::var("RFTCA_DUMP").ok().map(|f| std::fs::File::create(f).expect("RFTCA_DUMP"));
        let mut out = Allocation::neutral(&af);
        let mut bounds = Bounds::new(&af, set[0]);
        let (mut cold, mut warm) =
            (RftcaFast::new(&af).with_warm_start(false), RftcaFast::new(&af).with_warm_start(true));
        let mut barrier = RftcaFast::new(&af).with_warm_start(false).with_early_crossover(None);
        // Measurement: RFTCA_EARLY="stages,active,hard,double,give_up,extrapolate,retry,active_set,first_active,first_near_double"
        // (0: off; the last two default to EarlyCrossover::DEFAULT's).
        if let Ok(e) = std::env::var("RFTCA_EARLY") {
            let v: Vec<f64> = e.split(',').map(|x| x.parse().expect("RFTCA_EARLY: numbers")).collect();
            let early = (v[0] != 0.0).then(|| EarlyCrossover {
                stages: v[0] as u32,
                active: v[1],
                hard: v[2],
                double: v[3],
                give_up: v[4] as u32,
                extrapolate: v[5] != 0.0,
                retry: v.get(6).is_none_or(|&r| r != 0.0),
                active_set: v.get(7).is_none_or(|&r| r != 0.0),
                first_active: v.get(8).copied().unwrap_or(EarlyCrossover::DEFAULT.first_active),
                first_near_double: v.get(9).copied().unwrap_or(EarlyCrossover::DEFAULT.first_near_double),
            });
            cold = cold.with_early_crossover(early);
            warm = warm.with_early_crossover(early);
        }
        let (mut wls, mut pinv) = (Wls::new(&af), Pinv::new(&af));
        // `lambda`: the λ certificate alone, on the wls answers (computed whatever the count).
        let certificate = rftca::allocation::worst_case::Effectiveness::of(&af);
        let wls_u: Vec<DVector<f64>> = if method == "lambda" {
            set.iter().map(|r| wls.allocate(&af, r).map_or_else(|_| af.u_neutral(), |a| a.u)).collect()
        } else {
            Vec::new()
        };
        let mut steps = 0u64;
        let mut per_solve = Vec::with_capacity(count);
        // `STEP_TRACE=1`: one line per loop solve (k, Newton steps, warm failure, |d_des|, |Δd_des|).
        let trace = std::env::var_os("STEP_TRACE").is_some() && !lp.is_empty();
        let mut warm_steps_before = 0u64;
        for k in 0..count {
            let req = if lp.is_empty() { set[k % set.len()] } else { &lp[k % lp.len()] };
            bounds.update(&af, req);
            match method {
                "rftca" | "loop-cold" | "loop-step-cold" | "loop-step-nofdi-cold" => {
                    cold.solve_into(req, &bounds, &mut out)
                }
                "rftca-barrier" => barrier.solve_into(req, &bounds, &mut out),
                "loop-warm" | "loop-step" | "loop-step-nofdi" => warm.solve_into(req, &bounds, &mut out),
                "wls" => wls.solve_into(req, &bounds, &mut out),
                "pinv" => pinv.solve_into(req, &bounds, &mut out),
                "lambda" => {
                    out.lambda = certificate.squared_residual(&req.eff, req.rho, &wls_u[k % set.len()], &req.d_des)
                }
                "wls-alloc" => {
                    black_box(solve_peer(&af, req, &bounds).us);
                }
                other => panic!("unknown method {other}"),
            }
            black_box(&out);
            if let Some(f) = dump.as_mut() {
                use std::io::Write;
                let u: Vec<String> = out.u.iter().map(|x| format!("{x:?}")).collect();
                writeln!(f, "{} {}", out.iterations, u.join(" ")).expect("RFTCA_DUMP");
            }
            steps += out.iterations as u64;
            per_solve.push(out.iterations);
            if trace {
                let j = k % lp.len();
                let dd = if j > 0 { (&req.d_des - &lp[j - 1].d_des).norm() } else { 0.0 };
                let s = if method.ends_with("cold") { &cold } else { &warm };
                let ws_now = s.polish_stats().steps;
                let warm_steps = ws_now - warm_steps_before;
                warm_steps_before = ws_now;
                eprintln!(
                    "trace {j} {} {:?} {:.3} {:.3} {:?} warm {warm_steps} {:?}",
                    out.iterations,
                    s.last_warm_failure(),
                    req.d_des.norm(),
                    dd,
                    out.status,
                    s.warm_structure().map(|w| (w.0, w.1))
                );
            }
        }
        if count > 0 {
            eprintln!("iterations per solve: {:.2}", steps as f64 / count as f64);
            eprintln!("Newton steps per solve: {}", step_summary(&per_solve));
            eprintln!("polish: {:?}", cold.polish_stats());
            eprintln!("warm polish: {:?}", warm.polish_stats());
        }
        return;
    }
    let repeats = 5;
    // `rftca-barrier`: the cold barrier to its end, without the early crossover (the cold path
    // before it), interleaved with the rest for a same-run comparison.
    let names = ["rftca", "rftca-barrier", "wls", "pinv", "wls-alloc"];
    let mut times: Vec<Vec<(Class, f64)>> = vec![Vec::new(); names.len()];
    let mut out = Allocation::neutral(&af);
    let mut rftca = RftcaFast::new(&af).with_warm_start(false);
    let mut barrier = RftcaFast::new(&af).with_warm_start(false).with_early_crossover(None);
    let (mut wls, mut pinv) = (Wls::new(&af), Pinv::new(&af));
    let mut bounds = Bounds::new(&af, &problems[0].1);
    let (mut max_du, mut same_set, mut total) = (0.0f64, 0usize, 0usize);
    for rep in 0..repeats + 1 {
        for (class, req) in &problems {
            // Methods interleaved per problem; the first pass warms the caches and is not kept.
            for (m, name) in names.iter().enumerate() {
                let t0 = Instant::now();
                bounds.update(&af, req);
                match *name {
                    "rftca" => rftca.solve_into(req, &bounds, &mut out),
                    "rftca-barrier" => barrier.solve_into(req, &bounds, &mut out),
                    "wls" => wls.solve_into(req, &bounds, &mut out),
                    "pinv" => pinv.solve_into(req, &bounds, &mut out),
                    _ => {
                        black_box(solve_peer(&af, req, &bounds).us);
                    }
                }
                let dt = t0.elapsed().as_secs_f64() * 1e6;
                black_box(&out);
                if rep > 0 {
                    times[m].push((*class, dt));
                }
            }
            if rep == 0 {
                bounds.update(&af, req);
                if bounds.all_lost() {
                    continue;
                }
                let ours = wls.allocate(&af, req).expect("wls");
                let peer = solve_peer(&af, req, &bounds);
                let du = (0..NU).map(|i| (ours.u[i] - peer.us[i] as f64).abs()).fold(0.0, f64::max);
                max_du = max_du.max(du);
                let active = |u: f64, i: usize| {
                    let tol = 1e-4 * (1.0 + bounds.hi[i] - bounds.lo[i]);
                    if !bounds.free[i] {
                        0
                    } else if u <= bounds.lo[i] + tol {
                        -1
                    } else if u >= bounds.hi[i] - tol {
                        1
                    } else {
                        0
                    }
                };
                same_set += (0..NU).all(|i| active(ours.u[i], i) == active(peer.us[i] as f64, i)) as usize;
                total += 1;
            }
        }
    }
    // In-loop RFTCA: the paper loop's requests in order, cold and warm.
    let lp = paper_loop(&af);
    let mut loop_rows = Vec::new();
    for warm in [false, true] {
        let (mut t, steps) = time_loop(&af, &lp, warm, repeats, &mut bounds, &mut out);
        let mean_steps = steps.iter().sum::<f64>() / steps.len() as f64;
        let max_steps = steps.iter().copied().fold(0.0, f64::max);
        loop_rows.push((warm, pct(&mut t, 0.5), pct(&mut t, 0.99), mean_steps, max_steps));
    }
    // The gateway bench's step loop (square-wave references), warm with the estimator on and
    // off, and cold: median / p99 / max µs and the Newton steps' mean / p99 / max.
    let mut step_rows = Vec::new();
    for (name, fdi, warm) in
        [("warm, FDI on", true, true), ("warm, FDI off", false, true), ("cold, FDI on", true, false)]
    {
        let reqs = rftca::bench::step_loop(&af, fdi);
        let (mut t, mut steps) = time_loop(&af, &reqs, warm, repeats, &mut bounds, &mut out);
        let mean_steps = steps.iter().sum::<f64>() / steps.len() as f64;
        let (med, p99, max) = (pct(&mut t, 0.5), pct(&mut t, 0.99), t[t.len() - 1]);
        let (sp99, smax) = (pct(&mut steps, 0.99), steps[steps.len() - 1]);
        step_rows.push((name, reqs.len(), med, p99, max, mean_steps, sp99, smax));
    }
    println!("| method | inside | saturating | unattainable | rate-limited | all (median / p99 µs) |");
    println!("|---|---:|---:|---:|---:|---:|");
    for (m, name) in names.iter().enumerate() {
        let mut row = format!("| {name} |");
        for class in Class::PROBLEMS {
            let mut v: Vec<f64> = times[m].iter().filter(|(c, _)| *c == class).map(|(_, t)| *t).collect();
            row += &format!(" {:.2} / {:.2} |", pct(&mut v, 0.5), pct(&mut v, 0.99));
        }
        let mut v: Vec<f64> = times[m].iter().map(|(_, t)| *t).collect();
        row += &format!(" {:.2} / {:.2} |", pct(&mut v, 0.5), pct(&mut v, 0.99));
        println!("{row}");
    }
    println!();
    println!("| RFTCA in the paper loop ({} requests) | median µs | p99 µs | Newton steps mean | max |", lp.len());
    println!("|---|---:|---:|---:|---:|");
    for (warm, med, p99, ms, xs) in loop_rows {
        println!("| {} | {med:.2} | {p99:.2} | {ms:.2} | {xs} |", if warm { "warm" } else { "cold" });
    }
    println!();
    println!(
        "| RFTCA in the gateway's step loop | requests | median µs | p99 µs | max µs | Newton steps mean | p99 | max |"
    );
    println!("|---|---:|---:|---:|---:|---:|---:|---:|");
    for (name, n, med, p99, max, ms, sp99, smax) in step_rows {
        println!("| {name} | {n} | {med:.2} | {p99:.2} | {max:.2} | {ms:.2} | {sp99} | {smax} |");
    }
    println!();
    println!(
        "wls vs wls-alloc on {total} problems: same active set on {same_set}, max |u − u_peer| = {max_du:.2e} deg (peer in f32)"
    );
}

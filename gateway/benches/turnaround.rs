//! Gateway turnaround on loopback: HIL_STATE_QUATERNION written → its
//! HIL_ACTUATOR_CONTROLS decoded, measured by a peer that plays the simulator
//! (TCP server, as PX4's port 4560) and flies the ADMIRE plant in lockstep.
//!
//!     cargo bench -p gateway --bench turnaround [-- --steps N --methods rftca,pinv]
//!
//! Each method runs twice: with the gateway's defaults (on-board FDI on) and with `--no-fdi`.

use gateway::MavMessage;
use gateway::framing::{Framer, encode_v2};
use mavlink::MavHeader;
use mavlink::dialects::common::MANUAL_CONTROL_DATA;
use nalgebra::DVector;
use rftca::airframe::Airframe;
use rftca::simulation::plant::Plant;
use std::io::{Read, Write};
use std::net::TcpListener;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

#[path = "../tests/support/mod.rs"]
mod support;
use support::state;

const WARMUP: usize = 200;

fn percentile(sorted: &[f64], q: f64) -> f64 {
    let i = ((sorted.len() as f64 - 1.0) * q).round() as usize;
    sorted[i.min(sorted.len() - 1)]
}

fn run(method: &str, fdi: bool, steps: usize) -> Result<Vec<f64>, String> {
    let listener = TcpListener::bind("127.0.0.1:0").map_err(|e| e.to_string())?;
    let port = listener.local_addr().map_err(|e| e.to_string())?.port();
    let mut child = Command::new(env!("CARGO_BIN_EXE_gateway"))
        .args(["--sim", &format!("tcpout:127.0.0.1:{port}"), "--method", method, "--log-level", "error"])
        .args(["--state-timeout", "60"])
        .args(if fdi { &[][..] } else { &["--no-fdi"][..] })
        .stdout(Stdio::null())
        .stderr(Stdio::inherit())
        .spawn()
        .map_err(|e| e.to_string())?;
    let result = (|| {
        let (mut s, _) = listener.accept().map_err(|e| e.to_string())?;
        s.set_nodelay(true).map_err(|e| e.to_string())?;
        s.set_read_timeout(Some(Duration::from_secs(5))).map_err(|e| e.to_string())?;
        let af = Airframe::admire();
        let scale: Vec<f64> = af.surfaces.iter().map(|x| x.min.abs().max(x.max.abs())).collect();
        let mut plant = Plant::new(&af, &vec![0.0; af.b_unc.len()], 0.3, 1)?;
        let eff = DVector::from_element(7, 1.0);
        let mut framer = Framer::new();
        let mut buf = vec![0u8; 65536];
        let mut bytes = Vec::new();
        let mut times = Vec::with_capacity(steps);
        let h = MavHeader { system_id: 200, component_id: 1, sequence: 0 };
        for k in 0..steps + WARMUP {
            // References: α 4°, p ±3°/s square waves (2 s period), so the allocator works.
            let on = (k / 200) % 2 == 0;
            let mc = MANUAL_CONTROL_DATA {
                x: if on { 400 } else { 0 },
                y: if on { 100 } else { -100 },
                target: 1,
                ..Default::default()
            };
            bytes.clear();
            encode_v2(&mut bytes, h, &MavMessage::MANUAL_CONTROL(mc));
            s.write_all(&bytes).map_err(|e| e.to_string())?;
            bytes.clear();
            let t = 1 + k as u64 * 10_000;
            encode_v2(&mut bytes, h, &state(t, &plant.x));
            let t0 = Instant::now();
            s.write_all(&bytes).map_err(|e| e.to_string())?;
            let controls = 'wait: loop {
                while let Some(item) = framer.next_frame() {
                    if let Ok(f) = item
                        && let MavMessage::HIL_ACTUATOR_CONTROLS(c) = f.msg
                    {
                        if c.time_usec != t {
                            return Err(format!("lockstep broken: {} for {t}", c.time_usec));
                        }
                        break 'wait c.controls;
                    }
                }
                let n = s.read(&mut buf).map_err(|e| e.to_string())?;
                if n == 0 {
                    return Err("gateway closed the connection".into());
                }
                framer.push(&buf[..n]);
            };
            let dt = t0.elapsed().as_secs_f64() * 1e6;
            if k >= WARMUP {
                times.push(dt);
            }
            let u = DVector::from_fn(7, |i, _| f64::from(controls[i]) * scale[i]);
            plant.step(&u, &eff);
        }
        Ok(times)
    })();
    let _ = child.kill();
    let _ = child.wait();
    result
}

fn main() {
    let mut steps = 3000usize;
    let mut methods = vec!["rftca".to_string(), "pinv".to_string()];
    let args: Vec<String> = std::env::args().collect();
    let mut i = 1;
    while i < args.len() {
        match args[i].as_str() {
            "--steps" if i + 1 < args.len() => {
                steps = args[i + 1].parse().unwrap_or(steps);
                i += 1;
            }
            "--methods" if i + 1 < args.len() => {
                methods = args[i + 1].split(',').map(String::from).collect();
                i += 1;
            }
            _ => {} // cargo bench passes --bench
        }
        i += 1;
    }
    println!(
        "gateway turnaround, loopback TCP, state written → actuator controls decoded, {steps} steps after {WARMUP} warm-up"
    );
    let load = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    let cpus = std::thread::available_parallelism().map_or(0, |n| n.get());
    println!(
        "{cpus} CPUs, load average (1, 5, 15 min) {}",
        load.split_whitespace().take(3).collect::<Vec<_>>().join(" ")
    );
    println!("| allocator | FDI | median (µs) | p99 (µs) | max (µs) |");
    println!("|---|---|---:|---:|---:|");
    for (m, fdi) in methods.iter().flat_map(|m| [(m, true), (m, false)]) {
        match run(m, fdi, steps) {
            Ok(mut t) => {
                t.sort_by(f64::total_cmp);
                let on = if fdi { "on (default)" } else { "off" };
                println!(
                    "| {m} | {on} | {:.1} | {:.1} | {:.1} |",
                    percentile(&t, 0.5),
                    percentile(&t, 0.99),
                    t[t.len() - 1]
                );
            }
            Err(e) => {
                eprintln!("{m}: {e}");
                std::process::exit(1);
            }
        }
    }
}

//! The gateway's state → command path makes no heap allocation (issue 12, the
//! real-time path): bytes of MANUAL_CONTROL and HIL_STATE_QUATERNION frames through
//! the framer, the core's handling and timed duties, and the answers encoded as
//! MAVLink 2, counted by a global allocator over a closed-loop stream of states,
//! for rftca, pinv and wls, with a servo stuck half-way (FDI off), and with the on-board
//! estimator on (the default) through its declaration of a surface lost in the simulator;
//! and the runner's I/O loop serving a simulator over loopback TCP (defaults, FDI on).

use gateway::MavMessage;
use gateway::connection::Endpoint;
use gateway::core::{Config, Gateway};
use gateway::faults::Servo;
use gateway::framing::{Framer, encode_v2};
use gateway::mapping::{self, RefScales, StateLimits};
use gateway::params::Params;
use gateway::runner::Runner;
use mavlink::MavHeader;
use mavlink::dialects::common::MANUAL_CONTROL_DATA;
use nalgebra::DVector;
use rftca::airframe::Airframe;
use rftca::allocation::Method;
use rftca::controller::VirtualController;
use rftca::flight_control::FlightControl;
use rftca::simulation::plant::Plant;
use std::io::{Read, Write};
use std::net::TcpListener;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

#[path = "../../tests/support/counting_alloc.rs"]
mod counting_alloc;
mod support;
use counting_alloc::{Counting, count};
use support::state;

#[global_allocator]
static GLOBAL: Counting = Counting;

/// The pilot's input at step k: α 6° and p ±40°/s square waves (2 s and 3 s periods).
fn references(k: usize) -> MANUAL_CONTROL_DATA {
    MANUAL_CONTROL_DATA {
        x: if (k / 100).is_multiple_of(2) { 600 } else { 0 },
        y: if (k / 150).is_multiple_of(2) { 1000 } else { -1000 },
        target: 1,
        ..Default::default()
    }
}

#[test]
fn state_to_command_allocates_nothing() {
    let af = Airframe::admire();
    let ctrl = VirtualController::from_airframe(&af).unwrap();
    let scale: Vec<f64> = af.surfaces.iter().map(|s| s.min.abs().max(s.max.abs())).collect();
    let h = MavHeader { system_id: 200, component_id: 1, sequence: 0 };
    const STEPS: usize = 800;
    const STUCK_AT: usize = 400;
    for method in [Method::Rftca, Method::Pinv, Method::Wls] {
        let fc = FlightControl::new(&af, ctrl.clone(), method);
        // The FDI-off path (the gateway's `--no-fdi`); FDI on: the test below.
        let mut params = Params::new(af.rho, method, RefScales::default());
        params.fdi = false;
        let mut gw = Gateway::new(&af, fc, params, Config::default());
        // The same controller, fed what the gateway decodes: the command it must send.
        let mut reference = FlightControl::new(&af, ctrl.clone(), method);
        let mut plant = Plant::new(&af, &vec![0.0; af.b_unc.len()], 0.3, 3).unwrap();
        let eff = DVector::from_element(7, 1.0);
        let (mut framer, mut out, mut tx, mut rx) = (Framer::new(), Vec::with_capacity(64), Vec::new(), Vec::new());
        tx.reserve(4096);
        let t0 = Instant::now();
        gw.connected(t0);
        let mut allocations = 0;
        for k in 0..STEPS {
            if k == STUCK_AT {
                gw.faults.servo[4] = Servo::Stuck(gw.last_command()[4]);
            }
            let mc = references(k);
            let t = 1 + k as u64 * 10_000;
            let msg = state(t, &plant.x);
            rx.clear();
            encode_v2(&mut rx, h, &MavMessage::MANUAL_CONTROL(mc.clone()));
            encode_v2(&mut rx, h, &msg);
            let now = t0 + Duration::from_millis(10 * k as u64);
            let mut controls = None;
            let mut n_controls = 0;
            allocations += count(|| {
                framer.push(&rx);
                while let Some(Ok(frame)) = framer.next_frame() {
                    gw.handle(&frame, now, &mut out);
                }
                gw.tick(now, &mut out);
                tx.clear();
                for o in &out {
                    encode_v2(&mut tx, h, &o.msg);
                    if let MavMessage::HIL_ACTUATOR_CONTROLS(c) = &o.msg {
                        n_controls += 1;
                        controls = Some((c.time_usec, c.controls));
                    }
                }
                out.clear();
            });
            assert_eq!(n_controls, 1, "{method} k = {k}: lockstep");
            let (time_usec, controls) = controls.unwrap();
            assert_eq!(time_usec, t, "{method} k = {k}");
            let MavMessage::HIL_STATE_QUATERNION(m) = &msg else { unreachable!() };
            let x = mapping::state_from_hil(m, 0.0, &StateLimits::default()).unwrap();
            let r = mapping::refs_from_manual(&mc, &RefScales::default());
            let stuck = k >= STUCK_AT;
            let (eff_used, offset) = gw.faults.allocation_inputs(&[1.0; 7], &af.b);
            let o = reference
                .step_with_offset(
                    &DVector::from_row_slice(&x),
                    &DVector::from_row_slice(&r),
                    &eff_used,
                    offset.as_ref(),
                )
                .unwrap();
            for (i, (s, servo)) in af.surfaces.iter().zip(&gw.faults.servo).enumerate() {
                let want = match *servo {
                    Servo::Stuck(at) => at,
                    _ => o.allocation.u[i],
                };
                let want = mapping::normalize(want, s.min, s.max);
                assert_eq!(controls[i], want, "{method} k = {k} surface {i} (stuck: {stuck})");
            }
            let u = DVector::from_fn(7, |i, _| f64::from(controls[i]) * scale[i]);
            plant.step(&u, &eff);
        }
        assert_eq!(allocations, 0, "{method}: {allocations} heap allocations over {STEPS} states");
        assert_eq!(gw.stats.states, STEPS as u64);
    }
}

/// The runner (gateway/src/runner.rs) serving a simulator on loopback TCP, one thread
/// doing it all: after a warm-up, its thread makes no heap allocation over 600 more
/// lockstep states (the count is read after each command arrives; the 1 Hz heartbeat runs
/// meanwhile).
#[test]
fn the_runner_serves_states_without_allocating() {
    let af = Airframe::admire();
    let ctrl = VirtualController::from_airframe(&af).unwrap();
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let port = listener.local_addr().unwrap().port();
    let stop = Arc::new(AtomicBool::new(false));
    let runner = {
        let (af, stop) = (af.clone(), stop.clone());
        std::thread::spawn(move || {
            let fc = FlightControl::new(&af, ctrl, Method::Rftca);
            // The gateway's defaults: the on-board estimator on.
            let params = Params::new(af.rho, Method::Rftca, RefScales::default());
            let cfg = Config { state_timeout: Duration::from_secs(60), ..Config::default() };
            let mut gw = Gateway::new(&af, fc, params, cfg);
            let mut runner = Runner::new(Endpoint::TcpOut(format!("127.0.0.1:{port}")), 1, 1);
            counting_alloc::tag_this_thread();
            runner.run(&mut gw, &stop);
        })
    };
    let (mut s, _) = listener.accept().unwrap();
    s.set_nodelay(true).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
    let mut plant = Plant::new(&af, &vec![0.0; af.b_unc.len()], 0.3, 5).unwrap();
    let scale: Vec<f64> = af.surfaces.iter().map(|s| s.min.abs().max(s.max.abs())).collect();
    let eff = DVector::from_element(7, 1.0);
    let h = MavHeader { system_id: 200, component_id: 1, sequence: 0 };
    let (mut framer, mut buf, mut bytes) = (Framer::new(), vec![0u8; 65536], Vec::new());
    const WARMUP: usize = 100;
    let mut at_warmup = 0;
    for k in 0..WARMUP + 600 {
        let mc = MANUAL_CONTROL_DATA {
            x: 500,
            y: if (k / 100) % 2 == 0 { 800 } else { -800 },
            target: 1,
            ..Default::default()
        };
        let t = 1 + k as u64 * 10_000;
        bytes.clear();
        encode_v2(&mut bytes, h, &MavMessage::MANUAL_CONTROL(mc));
        encode_v2(&mut bytes, h, &state(t, &plant.x));
        s.write_all(&bytes).unwrap();
        let controls = 'wait: loop {
            while let Some(item) = framer.next_frame() {
                if let Ok(f) = item
                    && let MavMessage::HIL_ACTUATOR_CONTROLS(c) = f.msg
                {
                    assert_eq!(c.time_usec, t, "lockstep");
                    break 'wait c.controls;
                }
            }
            let n = s.read(&mut buf).unwrap();
            assert!(n > 0, "the gateway closed the connection");
            framer.push(&buf[..n]);
        };
        if k + 1 == WARMUP {
            at_warmup = counting_alloc::tagged();
        }
        let u = DVector::from_fn(7, |i, _| f64::from(controls[i]) * scale[i]);
        plant.step(&u, &eff);
    }
    let after = counting_alloc::tagged();
    stop.store(true, Ordering::Relaxed);
    drop(s);
    runner.join().unwrap();
    assert!(at_warmup > 0, "the runner's allocations at start were not counted");
    assert_eq!(after - at_warmup, 0, "{} heap allocations in the runner over 600 states", after - at_warmup);
}

/// The gateway's default, the on-board estimator on (FDI = 1), with a surface lost in the
/// simulator that nobody tells the gateway: no state → command allocates, through the
/// estimator's declaration and its STATUSTEXT (formatted on the stack). Each command equals
/// a separate `FlightControl`'s with the estimator on, fed what the gateway decodes; a
/// declaration comes after the loss, and the lost surface is declared at the end.
#[test]
fn state_to_command_with_fdi_on_allocates_nothing_through_a_declaration() {
    use mavlink::dialects::common::MavSeverity;
    use rftca::fdi::FdiConfig;
    let af = Airframe::admire();
    let ctrl = VirtualController::from_airframe(&af).unwrap();
    let scale: Vec<f64> = af.surfaces.iter().map(|s| s.min.abs().max(s.max.abs())).collect();
    let h = MavHeader { system_id: 200, component_id: 1, sequence: 0 };
    const STEPS: usize = 900;
    const LOST_AT: usize = 400;
    const LOST: usize = 3;
    for method in [Method::Rftca, Method::Pinv] {
        let fc = FlightControl::new(&af, ctrl.clone(), method);
        let params = Params::new(af.rho, method, RefScales::default());
        assert!(params.fdi, "FDI on by default");
        let mut gw = Gateway::new(&af, fc, params, Config::default());
        let mut reference = FlightControl::new(&af, ctrl.clone(), method);
        reference.enable_fdi(FdiConfig::for_airframe(&af));
        let mut plant = Plant::new(&af, &vec![0.0; af.b_unc.len()], 0.3, 3).unwrap();
        let (mut framer, mut out, mut tx, mut rx) = (Framer::new(), Vec::with_capacity(64), Vec::new(), Vec::new());
        tx.reserve(4096);
        let t0 = Instant::now();
        gw.connected(t0);
        let (mut allocations, mut notices, mut declared_at) = (0, 0, None);
        for k in 0..STEPS {
            let mc = references(k);
            let t = 1 + k as u64 * 10_000;
            let msg = state(t, &plant.x);
            rx.clear();
            encode_v2(&mut rx, h, &MavMessage::MANUAL_CONTROL(mc.clone()));
            encode_v2(&mut rx, h, &msg);
            let now = t0 + Duration::from_millis(10 * k as u64);
            let mut controls = None;
            allocations += count(|| {
                framer.push(&rx);
                while let Some(Ok(frame)) = framer.next_frame() {
                    gw.handle(&frame, now, &mut out);
                }
                gw.tick(now, &mut out);
                tx.clear();
                for o in &out {
                    encode_v2(&mut tx, h, &o.msg);
                    match &o.msg {
                        MavMessage::HIL_ACTUATOR_CONTROLS(c) => controls = Some(c.controls),
                        MavMessage::STATUSTEXT(s) if s.severity == MavSeverity::MAV_SEVERITY_CRITICAL => notices += 1,
                        _ => {}
                    }
                }
                out.clear();
            });
            let controls = controls.unwrap_or_else(|| panic!("{method} k = {k}: no command"));
            let MavMessage::HIL_STATE_QUATERNION(m) = &msg else { unreachable!() };
            let x = mapping::state_from_hil(m, 0.0, &StateLimits::default()).unwrap();
            let r = mapping::refs_from_manual(&mc, &RefScales::default());
            let o = reference
                .step_fdi(&DVector::from_row_slice(&x), &DVector::from_row_slice(&r), &[None; 7], None)
                .unwrap();
            for (i, s) in af.surfaces.iter().enumerate() {
                let want = mapping::normalize(o.allocation.u[i], s.min, s.max);
                assert_eq!(controls[i], want, "{method} k = {k} surface {i}");
            }
            let flags = reference.fdi().unwrap().fault_flags();
            if flags != 0 && declared_at.is_none() {
                declared_at = Some((k, flags));
            }
            let u = DVector::from_fn(7, |i, _| f64::from(controls[i]) * scale[i]);
            let mut eff = DVector::from_element(7, 1.0);
            if k >= LOST_AT {
                eff[LOST] = 0.0;
            }
            plant.step(&u, &eff);
        }
        let (k, flags) = declared_at.unwrap_or_else(|| panic!("{method}: nothing declared"));
        let last = reference.fdi().unwrap().fault_flags();
        println!(
            "{method}: first flags {flags:#b} at state {k} (lost at {LOST_AT}), at the end {last:#b}, {notices} FDI notices"
        );
        assert!(last & (1 << LOST) != 0, "{method}: the lost surface is declared at the end ({last:#b})");
        assert!(k > LOST_AT && notices >= 1, "{method}: declared at {k}, {notices} notices");
        assert_eq!(allocations, 0, "{method}: {allocations} heap allocations over {STEPS} states");
    }
}

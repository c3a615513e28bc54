//! The gateway binary with its real-time options (issue 12; gateway/src/rt.rs):
//! busy-polling keeps the lockstep and the state timeout of SPEC §4 (neutral
//! surfaces and a STATUSTEXT on a silent simulator, served again after); the
//! latency trace is causal against the peer's own clock readings; SCHED_FIFO,
//! affinity and mlockall are applied or refused with a warning, never fatal;
//! out-of-range options are refused at start; and the runner's thread, spinning
//! and tracing, makes no heap allocation per state (issue 12, the real-time path).

use gateway::MavMessage;
use gateway::framing::{Framer, encode_v2};
use gateway::rt::monotonic_ns;
use mavlink::MavHeader;
use mavlink::dialects::common::{HIL_ACTUATOR_CONTROLS_DATA, HIL_STATE_QUATERNION_DATA, MANUAL_CONTROL_DATA};
use std::io::{Read, Write};
use std::net::{TcpListener, TcpStream};
use std::process::{Child, Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// Counts the allocations of the thread that runs the runner (tagged below).
#[path = "../../tests/support/counting_alloc.rs"]
mod counting_alloc;
use counting_alloc::Counting;

#[global_allocator]
static GLOBAL: Counting = Counting;

const H: MavHeader = MavHeader { system_id: 200, component_id: 1, sequence: 0 };

fn state(t: u64) -> MavMessage {
    // α ≈ 3°, 300 m/s, rolling at 5°/s: a command away from neutral.
    MavMessage::HIL_STATE_QUATERNION(HIL_STATE_QUATERNION_DATA {
        time_usec: t,
        attitude_quaternion: [1.0, 0.0, 0.0, 0.0],
        rollspeed: 5f32.to_radians(),
        vx: 29959,
        vz: 1570,
        ..Default::default()
    })
}

struct Peer {
    s: TcpStream,
    framer: Framer,
    buf: Vec<u8>,
}

impl Peer {
    /// The next message satisfying `pred`, others skipped; None after `within`.
    fn wait(&mut self, within: Duration, pred: impl Fn(&MavMessage) -> bool) -> Option<MavMessage> {
        let end = Instant::now() + within;
        loop {
            while let Some(item) = self.framer.next_frame() {
                if let Ok(f) = item
                    && pred(&f.msg)
                {
                    return Some(f.msg);
                }
            }
            let left = end.checked_duration_since(Instant::now())?;
            self.s.set_read_timeout(Some(left.max(Duration::from_millis(1)))).unwrap();
            match self.s.read(&mut self.buf) {
                Ok(0) => panic!("the gateway closed the connection"),
                Ok(n) => self.framer.push(&self.buf[..n]),
                Err(_) => {}
            }
        }
    }

    fn controls(&mut self, within: Duration) -> Option<HIL_ACTUATOR_CONTROLS_DATA> {
        match self.wait(within, |m| matches!(m, MavMessage::HIL_ACTUATOR_CONTROLS(_)))? {
            MavMessage::HIL_ACTUATOR_CONTROLS(c) => Some(c),
            _ => None,
        }
    }

    /// Send a state; its answer and (written, decoded) CLOCK_MONOTONIC ns.
    fn step(&mut self, t: u64) -> (HIL_ACTUATOR_CONTROLS_DATA, u64, u64) {
        let mut bytes = Vec::new();
        let mc = MANUAL_CONTROL_DATA { x: 300, target: 1, ..Default::default() };
        encode_v2(&mut bytes, H, &MavMessage::MANUAL_CONTROL(mc));
        encode_v2(&mut bytes, H, &state(t));
        let w = monotonic_ns();
        self.s.write_all(&bytes).unwrap();
        let c = self.controls(Duration::from_secs(10)).expect("no answer to a state");
        (c, w, monotonic_ns())
    }
}

fn start(args: &[&str]) -> (Child, Peer) {
    start_under(&[], args)
}

/// The gateway started through `wrapper` (a command and its arguments that exec the rest).
fn start_under(wrapper: &[&str], args: &[&str]) -> (Child, Peer) {
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let port = listener.local_addr().unwrap().port();
    let gateway = env!("CARGO_BIN_EXE_gateway");
    let mut cmd = match wrapper.split_first() {
        Some((first, rest)) => {
            let mut c = Command::new(first);
            c.args(rest).arg(gateway);
            c
        }
        None => Command::new(gateway),
    };
    let child = cmd
        .args(["--sim", &format!("tcpout:127.0.0.1:{port}"), "--no-fdi"])
        .args(args)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start the gateway");
    let (s, _) = listener.accept().unwrap();
    s.set_nodelay(true).unwrap();
    (child, Peer { s, framer: Framer::new(), buf: vec![0u8; 65536] })
}

fn stop(mut child: Child) -> String {
    let _ = child.kill();
    let out = child.wait_with_output().unwrap();
    String::from_utf8_lossy(&out.stderr).into_owned()
}

#[test]
fn busy_polling_keeps_the_lockstep_the_state_timeout_and_a_causal_trace() {
    let trace = std::env::temp_dir().join(format!("busy-poll-trace-{}.csv", std::process::id()));
    let _ = std::fs::remove_file(&trace);
    let trace_arg = trace.to_str().unwrap().to_string();
    let (child, mut peer) = start(&["--busy-poll-us", "2000", "--state-timeout", "0.3", "--latency-trace", &trace_arg]);
    let mut times = Vec::new();
    for k in 0..50u64 {
        let t = 1 + k * 10_000;
        let (c, w, d) = peer.step(t);
        assert_eq!(c.time_usec, t, "lockstep");
        assert!(c.controls[..7].iter().any(|v| *v != 0.0));
        times.push((t, w, d));
    }
    // Silent simulator: neutral surfaces and a STATUSTEXT (SPEC §4), while spinning.
    // The neutral command comes first, then the STATUSTEXT (core.rs, `tick`).
    let neutral = peer.controls(Duration::from_secs(5)).expect("no neutral command on a silent simulator");
    assert!(neutral.controls.iter().all(|v| *v == 0.0), "{:?}", neutral.controls);
    let txt = peer.wait(
        Duration::from_secs(2),
        |m| matches!(m, MavMessage::STATUSTEXT(s) if String::from_utf8_lossy(&s.text.to_vec()).contains("no state")),
    );
    assert!(txt.is_some(), "no STATUSTEXT on a silent simulator");
    // Spoken to again: served again.
    let t = 1 + 60 * 10_000;
    let (c, w, d) = peer.step(t);
    assert_eq!(c.time_usec, t);
    assert!(c.controls[..7].iter().any(|v| *v != 0.0));
    times.push((t, w, d));
    // The connection ends: the trace is written; each state read after it was
    // written, encoded after it was read and before the peer decoded the answer.
    drop(peer);
    let end = Instant::now() + Duration::from_secs(10);
    let text = loop {
        if let Ok(text) = std::fs::read_to_string(&trace) {
            break text;
        }
        assert!(Instant::now() < end, "no latency trace written");
        std::thread::sleep(Duration::from_millis(20));
    };
    let log = stop(child);
    let _ = std::fs::remove_file(&trace);
    let rows: Vec<Vec<u64>> =
        text.lines().skip(1).map(|l| l.split(',').map(|x| x.parse().unwrap()).collect()).collect();
    assert_eq!(rows.len(), times.len(), "one row per state: {text}");
    for (r, (t, w, d)) in rows.iter().zip(&times) {
        let (tu, rx, enc, sent) = (r[0], r[1], r[2], r[3]);
        assert_eq!(tu, *t);
        assert!(*w <= rx && rx <= enc && enc <= sent && enc <= *d, "{r:?} against written {w}, decoded {d}");
    }
    assert!(log.contains("busy-polling the simulator link for up to 2000 µs"), "{log}");
}

#[test]
fn real_time_options_are_applied_or_refused_softly() {
    // Root with CAP_SYS_NICE / CAP_IPC_LOCK: applied; otherwise a warning. Either way, served.
    let (child, mut peer) = start(&["--mlockall", "--rt-priority", "10", "--cpu", "0", "--log-level", "info"]);
    for k in 0..5u64 {
        let (c, _, _) = peer.step(1 + k * 10_000);
        assert_eq!(c.time_usec, 1 + k * 10_000);
    }
    drop(peer);
    let log = stop(child);
    for (applied, refused) in [
        ("mlockall", "mlockall failed"),
        ("SCHED_FIFO priority 10", "cannot switch to SCHED_FIFO"),
        ("pinned to CPU 0", "cannot pin"),
    ] {
        assert!(log.contains(applied) || log.contains(refused), "neither `{applied}` nor `{refused}`:\n{log}");
    }
}

/// Spinning under SCHED_FIFO: the gateway says what the kernel's RT bandwidth will do to
/// the loop, as read here from /proc and the root cgroup independently of it.
#[test]
fn spinning_under_fifo_is_told_about_the_rt_throttling() {
    let read = |p: &str| std::fs::read_to_string(p).ok().and_then(|t| t.trim().parse::<i64>().ok());
    let (child, mut peer) = start(&["--busy-poll-us", "2000", "--rt-priority", "10", "--log-level", "info"]);
    for k in 0..5u64 {
        let (c, _, _) = peer.step(1 + k * 10_000);
        assert_eq!(c.time_usec, 1 + k * 10_000);
    }
    drop(peer);
    let log = stop(child);
    if !log.contains("SCHED_FIFO priority 10") {
        // Not permitted here: nothing spins under FIFO, nothing to tell.
        assert!(!log.contains("spinning under SCHED_FIFO"), "{log}");
        return;
    }
    let Some(global) = read("/proc/sys/kernel/sched_rt_runtime_us") else { return };
    let group = read("/sys/fs/cgroup/cpu/cpu.rt_runtime_us");
    let throttled = global >= 0 || group.is_some_and(|g| g >= 0);
    assert_eq!(log.contains("RT throttling on"), throttled, "{log}");
    assert_eq!(log.contains("RT throttling off"), !throttled, "{log}");
}

/// Without the privileges (no CAP_SYS_NICE / CAP_IPC_LOCK when root, no RT priority and no
/// locked memory allowed by the limits) and with a CPU that does not exist, each option is
/// refused with a warning and the states are still answered.
#[test]
fn real_time_options_without_the_privileges_fail_soft() {
    // SAFETY: geteuid has no preconditions.
    let root = unsafe { libc::geteuid() } == 0;
    let mut wrapper = vec!["prlimit", "--memlock=0:0", "--rtprio=0:0"];
    if root {
        // Root keeps its capabilities through the limits: drop them (util-linux's setpriv).
        wrapper.splice(0..0, ["setpriv", "--bounding-set", "-sys_nice,-ipc_lock", "--inh-caps", "-sys_nice,-ipc_lock"]);
    }
    let (child, mut peer) =
        start_under(&wrapper, &["--mlockall", "--rt-priority", "10", "--cpu", "1000", "--log-level", "info"]);
    for k in 0..5u64 {
        let (c, _, _) = peer.step(1 + k * 10_000);
        assert_eq!(c.time_usec, 1 + k * 10_000);
    }
    drop(peer);
    let log = stop(child);
    for refused in ["mlockall failed", "cannot switch to SCHED_FIFO 10", "cannot pin the loop to CPU 1000"] {
        assert!(log.contains(refused), "no `{refused}`:\n{log}");
    }
    assert!(!log.contains("real-time:"), "nothing was applied:\n{log}");
}

#[test]
fn out_of_range_real_time_options_are_refused_at_start() {
    for args in [&["--busy-poll-us", "2000000"][..], &["--rt-priority", "0"], &["--rt-priority", "100"]] {
        let out = Command::new(env!("CARGO_BIN_EXE_gateway"))
            .args(["--sim", "tcpout:127.0.0.1:9"])
            .args(args)
            .output()
            .expect("run the gateway");
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(args[0]), "{args:?}: {err}");
    }
}

/// The runner in this process, busy-polling and tracing: after a warm-up its
/// thread allocates nothing over 600 more lockstep states; the trace it writes
/// at the end holds every state.
#[test]
fn the_busy_polling_traced_runner_does_not_allocate_per_state() {
    use gateway::connection::Endpoint;
    use gateway::core::{Config, Gateway};
    use gateway::mapping::RefScales;
    use gateway::params::Params;
    use gateway::runner::{RtOptions, Runner};
    use rftca::airframe::Airframe;
    use rftca::allocation::Method;
    use rftca::controller::VirtualController;
    use rftca::flight_control::FlightControl;

    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let port = listener.local_addr().unwrap().port();
    let trace = std::env::temp_dir().join(format!("busy-poll-runner-{}.csv", std::process::id()));
    let _ = std::fs::remove_file(&trace);
    let stop = Arc::new(AtomicBool::new(false));
    let runner = {
        let (stop, trace) = (stop.clone(), trace.clone());
        std::thread::spawn(move || {
            let af = Airframe::admire();
            let fc = FlightControl::new(&af, VirtualController::from_airframe(&af).unwrap(), Method::Rftca);
            let mut params = Params::new(af.rho, Method::Rftca, RefScales::default());
            params.fdi = false;
            let cfg = Config { state_timeout: Duration::from_secs(60), ..Config::default() };
            let mut gw = Gateway::new(&af, fc, params, cfg);
            let rt = RtOptions { busy_poll: Duration::from_millis(2), ..Default::default() };
            let mut runner =
                Runner::new(Endpoint::TcpOut(format!("127.0.0.1:{port}")), 1, 1).with_rt(rt).with_latency_trace(trace);
            counting_alloc::tag_this_thread();
            runner.run(&mut gw, &stop);
        })
    };
    let (s, _) = listener.accept().unwrap();
    s.set_nodelay(true).unwrap();
    let mut peer = Peer { s, framer: Framer::new(), buf: vec![0u8; 65536] };
    const WARMUP: u64 = 100;
    let mut at_warmup = 0;
    for k in 0..WARMUP + 600 {
        let t = 1 + k * 10_000;
        let (c, _, _) = peer.step(t);
        assert_eq!(c.time_usec, t, "lockstep");
        if k + 1 == WARMUP {
            at_warmup = counting_alloc::tagged();
        }
    }
    let after = counting_alloc::tagged();
    stop.store(true, Ordering::Relaxed);
    drop(peer);
    runner.join().unwrap();
    assert!(at_warmup > 0, "the runner's allocations at start were not counted");
    assert_eq!(after - at_warmup, 0, "{} heap allocations in the runner over 600 states", after - at_warmup);
    let text = std::fs::read_to_string(&trace).expect("the trace is written when the connection ends");
    let _ = std::fs::remove_file(&trace);
    assert_eq!(text.lines().count(), 1 + (WARMUP + 600) as usize);
}

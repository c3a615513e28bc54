//! Gateway turnaround on loopback: MANUAL_CONTROL + HIL_STATE_QUATERNION written
//! → its HIL_ACTUATOR_CONTROLS decoded, measured by a peer that plays the
//! simulator (TCP server, as PX4's port 4560) and flies the ADMIRE plant in lockstep.
//!
//!     cargo bench -p gateway --bench turnaround [-- --steps N --methods rftca,pinv
//!         --busy-poll-us 1000 --loads idle,busy --waits block,spin
//!         --gateway-args "--rt-priority 50 --cpu 1" --peer-rt-priority 50 --peer-cpu 0
//!         --peer-wait block|spin --period-us N --peer-sleep-us M --dump DIR --rt-unthrottle]
//!
//! Every method runs with the gateway's defaults (on-board FDI on) and with
//! `--no-fdi`; each of them with both ends sleeping in their reads ("block") and
//! with both busy-polling ("spin": the gateway's `--busy-poll-us`, the peer
//! spinning on `poll(2)` with a zero timeout); each of those on the machine as it
//! is ("idle") and with a thread of this bench holding one CPU in a busy loop
//! ("busy"), all in one run.
//!
//! The decomposition joins the peer's timestamps with the gateway's
//! `--latency-trace` (CLOCK_MONOTONIC, one clock for both processes):
//! in = written → the gateway's read returned (loopback and the gateway's
//! wake-up), compute = read → answer encoded (framing, controller, allocation,
//! FDI), send = the gateway's write, out = written → decoded by the peer (loopback
//! and the peer's wake-up). "gateway" = in + compute + send, the turnaround
//! without the peer's own wake-up; "transport" = total − compute.
//!
//! `--rt-unthrottle` sets `kernel.sched_rt_runtime_us` and, with RT group scheduling,
//! the root cgroup's `cpu.rt_runtime_us` to -1 for the bench's run
//! ([`gateway::rt::RtUnthrottled`]) and writes the previous values back when it ends, on
//! an error, a panic, SIGINT, SIGTERM or SIGHUP; it refuses to run when a setting cannot
//! be written (not root). Without
//! it, two SCHED_FIFO ends that spin are stopped by the kernel for 50 ms of every second
//! once they have run 950 ms (the default 950,000 of 1,000,000 µs; README, "Gateway",
//! session 7), which the bench warns about.

use gateway::MavMessage;
use gateway::framing::{Framer, encode_v2};
use gateway::rt::{monotonic_ns, readable_now};
use mavlink::MavHeader;
use mavlink::dialects::common::MANUAL_CONTROL_DATA;
use nalgebra::DVector;
use rftca::airframe::Airframe;
use rftca::simulation::plant::Plant;
use std::collections::HashMap;
use std::io::{Read, Write};
use std::net::{TcpListener, TcpStream};
use std::os::fd::AsRawFd;
use std::process::{Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicI32, AtomicI64, Ordering};
use std::time::{Duration, Instant};

#[path = "../tests/support/mod.rs"]
mod support;
use support::state;

const WARMUP: usize = 200;

fn percentile(sorted: &[f64], q: f64) -> f64 {
    let i = ((sorted.len() as f64 - 1.0) * q).round() as usize;
    sorted[i.min(sorted.len() - 1)]
}

/// How both ends wait for input.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Wait {
    Block,
    Spin,
}

/// One step, µs: the whole turnaround and its parts (see the module's doc).
#[derive(Clone, Copy, Default)]
struct Sample {
    time_usec: u64,
    /// When the peer wrote the state, µs since the run's first measured write (`--dump`:
    /// where the slow samples sit in time, e.g. bunched in the kernel's RT throttling).
    written: f64,
    total: f64,
    /// total − compute: what the transport and the wake-ups add.
    transport: f64,
    gateway: f64,
    inbound: f64,
    compute: f64,
    send: f64,
    outbound: f64,
}

/// Read once: sleeping (Block) or spinning on a zero-timeout poll (Spin), at most 5 s.
fn read_once(s: &mut TcpStream, buf: &mut [u8], wait: Wait) -> Result<usize, String> {
    if wait == Wait::Spin {
        let t = Instant::now();
        let mut k = 0u32;
        while !readable_now(s.as_raw_fd()) {
            std::hint::spin_loop();
            k = k.wrapping_add(1);
            if k.is_multiple_of(4096) && t.elapsed() > Duration::from_secs(5) {
                return Err("no answer within 5 s".into());
            }
        }
    }
    let n = s.read(buf).map_err(|e| e.to_string())?;
    if n == 0 {
        return Err("gateway closed the connection".into());
    }
    Ok(n)
}

/// The peer's scheduling: SCHED_FIFO at `priority` and pinned to `cpu` while it
/// serves a run (the gateway, forked before, keeps the normal scheduler unless
/// told otherwise), back to SCHED_OTHER on all CPUs after it (and in the hog).
fn peer_sched(priority: Option<i32>, cpu: Option<usize>) {
    if priority.is_some() || cpu.is_some() {
        gateway::rt::RtOptions { fifo_priority: priority, cpu, ..Default::default() }.apply_to_this_thread();
    }
}

fn normal_sched() {
    // SAFETY: plain syscalls on the calling thread with valid arguments.
    unsafe {
        let p = libc::sched_param { sched_priority: 0 };
        libc::sched_setscheduler(0, libc::SCHED_OTHER, &p);
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        for c in 0..std::thread::available_parallelism().map_or(1, |n| n.get()) {
            libc::CPU_SET(c, &mut set);
        }
        libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set);
    }
}

/// How the peer runs.
#[derive(Clone, Copy, Default)]
struct Peer {
    priority: Option<i32>,
    cpu: Option<usize>,
    /// The peer's wait whatever the gateway's (`--peer-wait`; default: the same).
    wait: Option<Wait>,
    /// `--period-us N`: state k is written N µs after state k − 1 was (at the earliest; the
    /// peer spins until then), as a simulator running at a fixed rate; 0: as soon as the
    /// last command is decoded (lockstep as fast as possible). With a period the gateway's
    /// work after its answer (the estimator's GLR bank, issue 12) is out of the next
    /// state's way, as at the 10 ms sample; without it, the next state waits for it.
    period_us: u64,
    /// `--peer-sleep-us M`: with a period, sleep until M µs before each write instead of
    /// spinning the whole period, so that a SCHED_FIFO peer leaves its CPU to other work
    /// for part of every period (the kernel's RT throttling and fair server; README,
    /// "Gateway", session 7).
    sleep_margin_us: Option<u64>,
}

/// The gateway's trace: time_usec → (rx, encoded, sent) ns.
fn read_trace(path: &std::path::Path) -> Result<HashMap<u64, [u64; 3]>, String> {
    let t = Instant::now();
    let text = loop {
        if let Ok(text) = std::fs::read_to_string(path) {
            break text;
        }
        if t.elapsed() > Duration::from_secs(10) {
            return Err(format!("no latency trace at {}", path.display()));
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let _ = std::fs::remove_file(path);
    let mut m = HashMap::new();
    for line in text.lines().skip(1) {
        let v: Vec<u64> = line
            .split(',')
            .map(|x| x.parse().map_err(|_| format!("bad trace line {line}")))
            .collect::<Result<_, _>>()?;
        if v.len() != 4 {
            return Err(format!("bad trace line {line}"));
        }
        m.insert(v[0], [v[1], v[2], v[3]]);
    }
    Ok(m)
}

fn run(
    method: &str,
    fdi: bool,
    wait: Wait,
    busy_poll_us: u64,
    extra: &[String],
    peer_sched_opts: Peer,
    steps: usize,
) -> Result<Vec<Sample>, String> {
    let listener = TcpListener::bind("127.0.0.1:0").map_err(|e| e.to_string())?;
    let port = listener.local_addr().map_err(|e| e.to_string())?.port();
    let trace = std::env::temp_dir().join(format!("turnaround-{}-{port}.csv", std::process::id()));
    let spin = if wait == Wait::Spin { busy_poll_us } else { 0 };
    let mut child = Command::new(env!("CARGO_BIN_EXE_gateway"))
        .args(["--sim", &format!("tcpout:127.0.0.1:{port}"), "--method", method, "--log-level", "error"])
        .args(["--state-timeout", "60", "--busy-poll-us", &spin.to_string()])
        .arg("--latency-trace")
        .arg(&trace)
        .args(if fdi { &[][..] } else { &["--no-fdi"][..] })
        .args(extra)
        .stdout(Stdio::null())
        .stderr(Stdio::inherit())
        .spawn()
        .map_err(|e| e.to_string())?;
    GATEWAY_PID.store(child.id() as i32, Ordering::SeqCst);
    let result = (|| {
        // Wait for the gateway's connection, but not for a gateway that has exited (a bad
        // argument): the run must end, and `--rt-unthrottle`'s guard with it.
        listener.set_nonblocking(true).map_err(|e| e.to_string())?;
        let started = Instant::now();
        let mut s = loop {
            match listener.accept() {
                Ok((s, _)) => break s,
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => {
                    if let Ok(Some(status)) = child.try_wait() {
                        return Err(format!("the gateway exited before connecting ({status})"));
                    }
                    if started.elapsed() > Duration::from_secs(30) {
                        return Err("the gateway did not connect within 30 s".into());
                    }
                    std::thread::sleep(Duration::from_millis(1));
                }
                Err(e) => return Err(e.to_string()),
            }
        };
        s.set_nonblocking(false).map_err(|e| e.to_string())?;
        s.set_nodelay(true).map_err(|e| e.to_string())?;
        if !s.nodelay().map_err(|e| e.to_string())? {
            return Err("TCP_NODELAY not set on the peer's socket".into());
        }
        s.set_read_timeout(Some(Duration::from_secs(5))).map_err(|e| e.to_string())?;
        peer_sched(peer_sched_opts.priority, peer_sched_opts.cpu);
        let af = Airframe::admire();
        let scale: Vec<f64> = af.surfaces.iter().map(|x| x.min.abs().max(x.max.abs())).collect();
        let mut plant = Plant::new(&af, &vec![0.0; af.b_unc.len()], 0.3, 1)?;
        let eff = DVector::from_element(7, 1.0);
        let mut framer = Framer::new();
        let mut buf = vec![0u8; 65536];
        let mut bytes = Vec::new();
        // (time_usec, written, decoded) ns per measured step.
        let mut peer = Vec::with_capacity(steps);
        let h = MavHeader { system_id: 200, component_id: 1, sequence: 0 };
        let mut last_write = 0u64;
        for k in 0..steps + WARMUP {
            // References: α 4°, p ±3°/s square waves (2 s period), so the allocator works.
            let on = (k / 200) % 2 == 0;
            let mc = MANUAL_CONTROL_DATA {
                x: if on { 400 } else { 0 },
                y: if on { 100 } else { -100 },
                target: 1,
                ..Default::default()
            };
            let t = 1 + k as u64 * 10_000;
            bytes.clear();
            encode_v2(&mut bytes, h, &MavMessage::MANUAL_CONTROL(mc));
            encode_v2(&mut bytes, h, &state(t, &plant.x));
            if peer_sched_opts.period_us > 0 {
                let due = last_write + peer_sched_opts.period_us * 1000;
                if let Some(margin) = peer_sched_opts.sleep_margin_us {
                    // Asleep until `margin` before the write, spinning only for the rest.
                    let wake = due.saturating_sub(margin * 1000);
                    let now = monotonic_ns();
                    if wake > now {
                        std::thread::sleep(Duration::from_nanos(wake - now));
                    }
                }
                while monotonic_ns() < due {
                    std::hint::spin_loop();
                }
            }
            let t0 = monotonic_ns();
            last_write = t0;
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
                let n = read_once(&mut s, &mut buf, peer_sched_opts.wait.unwrap_or(wait))?;
                framer.push(&buf[..n]);
            };
            let t1 = monotonic_ns();
            if k >= WARMUP {
                peer.push((t, t0, t1));
            }
            let u = DVector::from_fn(7, |i, _| f64::from(controls[i]) * scale[i]);
            plant.step(&u, &eff);
        }
        // End the connection: the gateway writes its trace.
        normal_sched();
        drop(s);
        let gw = read_trace(&trace)?;
        let us = |a: u64, b: u64| (b as f64 - a as f64) * 1e-3;
        let first = peer.first().map_or(0, |p| p.1);
        peer.iter()
            .map(|&(t, w, d)| {
                let [rx, enc, sent] = *gw.get(&t).ok_or(format!("state {t} missing from the trace"))?;
                Ok(Sample {
                    time_usec: t,
                    written: us(first, w),
                    total: us(w, d),
                    transport: us(w, d) - us(rx, enc),
                    gateway: us(w, sent),
                    inbound: us(w, rx),
                    compute: us(rx, enc),
                    send: us(enc, sent),
                    outbound: us(sent, d),
                })
            })
            .collect()
    })();
    normal_sched();
    let _ = child.kill();
    let _ = child.wait();
    GATEWAY_PID.store(0, Ordering::SeqCst);
    let _ = std::fs::remove_file(&trace);
    result
}

/// `--dump DIR`: every sample of a run, µs, as DIR/NAME.csv.
fn write_samples(dir: &std::path::Path, name: &str, samples: &[Sample]) {
    use std::fmt::Write as _;
    let mut text = String::from("time_usec,written,total,in,compute,send,out\n");
    for s in samples {
        let _ = writeln!(
            text,
            "{},{:.3},{:.3},{:.3},{:.3},{:.3},{:.3}",
            s.time_usec, s.written, s.total, s.inbound, s.compute, s.send, s.outbound
        );
    }
    let path = dir.join(format!("{name}.csv"));
    if let Err(e) = std::fs::create_dir_all(dir).and_then(|_| std::fs::write(&path, text)) {
        eprintln!("cannot write {}: {e}", path.display());
    }
}

/// The values `--rt-unthrottle` found in `sched_rt_runtime_us` and the root cgroup's
/// `cpu.rt_runtime_us` (i64::MIN: none held), for the signal handler, which cannot reach
/// the guard.
static RT_RUNTIME_BEFORE: AtomicI64 = AtomicI64::new(i64::MIN);
static GROUP_RT_RUNTIME_BEFORE: AtomicI64 = AtomicI64::new(i64::MIN);
/// The gateway of the run under way (0: none), which the signal handler ends first: it
/// may be spinning under SCHED_FIFO.
static GATEWAY_PID: AtomicI32 = AtomicI32::new(0);

/// Write `v` in decimal to `path` with async-signal-safe calls only, no allocation.
fn write_setting_from_signal(path: &std::ffi::CStr, v: i64) {
    if v == i64::MIN {
        return;
    }
    let mut digits = [0u8; 24];
    let mut i = digits.len();
    let mut m = v.unsigned_abs();
    loop {
        i -= 1;
        digits[i] = b'0' + (m % 10) as u8;
        m /= 10;
        if m == 0 {
            break;
        }
    }
    if v < 0 {
        i -= 1;
        digits[i] = b'-';
    }
    // SAFETY: a NUL-terminated path; the buffer outlives the write.
    unsafe {
        let fd = libc::open(path.as_ptr(), libc::O_WRONLY);
        if fd >= 0 {
            libc::write(fd, digits[i..].as_ptr().cast(), digits.len() - i);
            libc::close(fd);
        }
    }
}

/// SIGINT, SIGTERM, SIGHUP while `--rt-unthrottle` holds the settings: end the gateway,
/// write the previous values back (the group's first, as `RtUnthrottled`'s drop does),
/// then die of the signal as the default action would.
extern "C" fn restore_rt_runtime_and_die(sig: libc::c_int) {
    let pid = GATEWAY_PID.load(Ordering::SeqCst);
    if pid > 0 {
        // SAFETY: kill is async-signal-safe; the pid is our child's, not yet reaped.
        unsafe { libc::kill(pid, libc::SIGKILL) };
    }
    write_setting_from_signal(c"/sys/fs/cgroup/cpu/cpu.rt_runtime_us", GROUP_RT_RUNTIME_BEFORE.load(Ordering::SeqCst));
    write_setting_from_signal(c"/proc/sys/kernel/sched_rt_runtime_us", RT_RUNTIME_BEFORE.load(Ordering::SeqCst));
    // SAFETY: the default action for the signal, then the signal itself.
    unsafe {
        libc::signal(sig, libc::SIG_DFL);
        libc::raise(sig);
    }
}

/// `--rt-unthrottle`: the RT throttling lifted while the guard lives (and written back on
/// the signals above until the process ends).
fn unthrottle() -> Result<gateway::rt::RtUnthrottled, String> {
    let guard = gateway::rt::RtUnthrottled::lift()?;
    let (global, group) = guard.previous();
    RT_RUNTIME_BEFORE.store(global, Ordering::SeqCst);
    GROUP_RT_RUNTIME_BEFORE.store(group.unwrap_or(i64::MIN), Ordering::SeqCst);
    let handler = restore_rt_runtime_and_die as extern "C" fn(libc::c_int) as libc::sighandler_t;
    for sig in [libc::SIGINT, libc::SIGTERM, libc::SIGHUP] {
        // SAFETY: installing a handler that only makes async-signal-safe calls.
        unsafe { libc::signal(sig, handler) };
    }
    Ok(guard)
}

/// The virtual machine's steal time so far, ms, summed over its CPUs (/proc/stat, in
/// USER_HZ ticks): time the host ran something else while a CPU here had work.
fn steal_ms() -> f64 {
    let stat = std::fs::read_to_string("/proc/stat").unwrap_or_default();
    let ticks: f64 = stat
        .lines()
        .find(|l| l.starts_with("cpu "))
        .and_then(|l| l.split_whitespace().nth(8))
        .and_then(|v| v.parse().ok())
        .unwrap_or(0.0);
    // SAFETY: sysconf has no preconditions.
    let hz = unsafe { libc::sysconf(libc::_SC_CLK_TCK) }.max(1) as f64;
    ticks * 1000.0 / hz
}

fn loadavg() -> String {
    let load = std::fs::read_to_string("/proc/loadavg").unwrap_or_default();
    load.split_whitespace().take(3).collect::<Vec<_>>().join(" ")
}

fn main() -> std::process::ExitCode {
    match bench() {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("{e}");
            std::process::ExitCode::FAILURE
        }
    }
}

fn bench() -> Result<(), String> {
    let mut steps = 3000usize;
    let mut methods = vec!["rftca".to_string(), "pinv".to_string()];
    let mut busy_poll_us = 1000u64;
    let mut loads = vec!["idle".to_string(), "busy".to_string()];
    let mut waits = vec!["block".to_string(), "spin".to_string()];
    let mut extra: Vec<String> = Vec::new();
    let mut peer = Peer::default();
    let mut dump: Option<std::path::PathBuf> = None;
    let mut rt_unthrottle = false;
    let args: Vec<String> = std::env::args().collect();
    let mut i = 1;
    while i < args.len() {
        let value = args.get(i + 1).cloned();
        if args[i] == "--rt-unthrottle" {
            rt_unthrottle = true;
            i += 1;
            continue;
        }
        match (args[i].as_str(), value) {
            ("--steps", Some(v)) => steps = v.parse().unwrap_or(steps),
            ("--methods", Some(v)) => methods = v.split(',').map(String::from).collect(),
            ("--busy-poll-us", Some(v)) => busy_poll_us = v.parse().unwrap_or(busy_poll_us),
            ("--loads", Some(v)) => loads = v.split(',').map(String::from).collect(),
            ("--waits", Some(v)) => waits = v.split(',').map(String::from).collect(),
            ("--gateway-args", Some(v)) => extra = v.split_whitespace().map(String::from).collect(),
            ("--peer-rt-priority", Some(v)) => peer.priority = v.parse().ok(),
            ("--peer-cpu", Some(v)) => peer.cpu = v.parse().ok(),
            ("--period-us", Some(v)) => peer.period_us = v.parse().unwrap_or(0),
            ("--peer-sleep-us", Some(v)) => peer.sleep_margin_us = v.parse().ok(),
            ("--dump", Some(v)) => dump = Some(v.into()),
            ("--peer-wait", Some(v)) => peer.wait = Some(if v == "spin" { Wait::Spin } else { Wait::Block }),
            _ => {
                i += 1; // cargo bench passes --bench
                continue;
            }
        }
        i += 2;
    }
    // Held to the end of this function: every return, and unwinding, restores the settings.
    let _unthrottled = if rt_unthrottle { Some(unthrottle()?) } else { None };
    println!(
        "gateway turnaround, loopback TCP, state written → actuator controls decoded, {steps} steps after {WARMUP} warm-up"
    );
    let cpus = std::thread::available_parallelism().map_or(0, |n| n.get());
    println!(
        "{cpus} CPUs, load average at start {}; spin = --busy-poll-us {busy_poll_us} and a spinning peer; gateway args {extra:?}; peer SCHED_FIFO {:?}, CPU {:?}, period {} µs{}, wait {}",
        loadavg(),
        peer.priority,
        peer.cpu,
        peer.period_us,
        peer.sleep_margin_us.map_or(String::new(), |m| format!(" (asleep until {m} µs before each write)")),
        match peer.wait {
            None => "as the gateway's",
            Some(Wait::Spin) => "spin",
            Some(Wait::Block) => "block",
        }
    );
    match gateway::rt::rt_bandwidth() {
        Some((runtime, period)) => {
            let spinning_fifo = waits.iter().any(|w| w == "spin")
                && (peer.priority.is_some() || extra.iter().any(|a| a == "--rt-priority"));
            println!(
                "kernel RT throttling: runtime {runtime} of period {period} µs (sched_rt_runtime_us and the root cgroup's cpu.rt_runtime_us){}",
                match _unthrottled.as_ref().map(|g| g.previous()) {
                    Some((global, group)) => format!(
                        " (--rt-unthrottle: {global}{} restored at the end)",
                        group.map_or(String::new(), |g| format!(" and {g}"))
                    ),
                    None => String::new(),
                }
            );
            if spinning_fifo && runtime >= 0 {
                println!(
                    "warning: SCHED_FIFO ends that spin are stopped for {} ms of every {} ms once they have run {} ms \
                     (long delays bunched in those stalls); --rt-unthrottle lifts it for the run",
                    (period - runtime) / 1000,
                    period / 1000,
                    runtime / 1000
                );
            }
        }
        None => println!("kernel RT throttling: unknown (no {})", gateway::rt::SCHED_RT_RUNTIME),
    }
    println!("total = written → decoded; gateway = written → the gateway's write returned; parts as median / p99");
    println!();
    println!(
        "| load | wait | allocator | FDI | median | p99 | p99.9 | max | > 1 ms | steal ms | gateway p99 | transport | in | compute | send | out |"
    );
    println!("|---|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|");
    for load in &loads {
        let stop = Arc::new(AtomicBool::new(false));
        let hog = (load == "busy").then(|| {
            let stop = stop.clone();
            std::thread::spawn(move || {
                normal_sched();
                while !stop.load(Ordering::Relaxed) {
                    std::hint::spin_loop();
                }
            })
        });
        for w in &waits {
            let wait = if w == "spin" { Wait::Spin } else { Wait::Block };
            for (m, fdi) in methods.iter().flat_map(|m| [(m, true), (m, false)]) {
                let steal_before = steal_ms();
                let result = run(m, fdi, wait, busy_poll_us, &extra, peer, steps);
                let steal = steal_ms() - steal_before;
                match result {
                    Ok(samples) => {
                        if let Some(dir) = &dump {
                            write_samples(
                                dir,
                                &format!("{load}-{w}-{m}-fdi-{}", if fdi { "on" } else { "off" }),
                                &samples,
                            );
                        }
                        let col = |f: fn(&Sample) -> f64| {
                            let mut v: Vec<f64> = samples.iter().map(f).collect();
                            v.sort_by(f64::total_cmp);
                            v
                        };
                        let mp = |v: &[f64]| format!("{:.1} / {:.1}", percentile(v, 0.5), percentile(v, 0.99));
                        let t = col(|s| s.total);
                        println!(
                            "| {load} | {w} | {m} | {} | {:.1} | {:.1} | {:.1} | {:.1} | {} | {steal:.0} | {:.1} | {} | {} | {} | {} | {} |",
                            if fdi { "on" } else { "off" },
                            percentile(&t, 0.5),
                            percentile(&t, 0.99),
                            percentile(&t, 0.999),
                            t[t.len() - 1],
                            t.iter().filter(|&&x| x > 1000.0).count(),
                            percentile(&col(|s| s.gateway), 0.99),
                            mp(&col(|s| s.transport)),
                            mp(&col(|s| s.inbound)),
                            mp(&col(|s| s.compute)),
                            mp(&col(|s| s.send)),
                            mp(&col(|s| s.outbound)),
                        );
                    }
                    Err(e) => {
                        stop.store(true, Ordering::Relaxed);
                        if let Some(h) = hog {
                            let _ = h.join();
                        }
                        return Err(format!("{m}: {e}"));
                    }
                }
            }
        }
        stop.store(true, Ordering::Relaxed);
        if let Some(h) = hog {
            let _ = h.join();
        }
        println!("|  | ({load}: load average now {}) |  |  |  |  |  |  |  |  |  |  |  |  |  |  |", loadavg());
    }
    Ok(())
}

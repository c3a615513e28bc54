//! Real-time options of the gateway's loop (issue 12, "gateway turnaround p99 ≤ 100 µs"):
//! a bounded busy-poll of the simulator socket, `SO_BUSY_POLL`, `mlockall`,
//! SCHED_FIFO and CPU affinity. Everything privileged fails soft: a warning and
//! the loop runs as it would without the option.
//!
//! Why: with both ends blocking in `read`, an idle virtual CPU takes tens of µs
//! to wake up for every message (README, "Turnaround"), more than the solver.
//! A loop that spins on its socket for a short, bounded time after each answer
//! does not sleep between lockstep states; SCHED_FIFO and a pinned core keep
//! other work from preempting it; `mlockall` keeps page faults out of the step.

use std::os::fd::RawFd;
use std::time::Duration;
use tracing::{info, warn};

/// Largest busy-poll bound accepted (`--busy-poll-us`): one second. The loop
/// still serves its timed duties and the ground station at least every
/// [`crate::connection::POLL`] while it spins.
pub const MAX_BUSY_POLL: Duration = Duration::from_secs(1);

/// The real-time options of the process and of the simulator link.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RtOptions {
    /// After input from the simulator, poll its socket without sleeping for up
    /// to this long, waiting for the next input; zero: always sleep in `read`.
    pub busy_poll: Duration,
    /// `mlockall(MCL_CURRENT | MCL_FUTURE)`.
    pub mlockall: bool,
    /// SCHED_FIFO at this priority (1–99).
    pub fifo_priority: Option<i32>,
    /// Pin the loop's thread to this CPU.
    pub cpu: Option<usize>,
}

impl RtOptions {
    /// Check the values (bad input is an error at start, not a surprise later).
    pub fn validate(&self) -> Result<(), String> {
        if self.busy_poll > MAX_BUSY_POLL {
            return Err(format!(
                "--busy-poll-us {} exceeds {} µs",
                self.busy_poll.as_micros(),
                MAX_BUSY_POLL.as_micros()
            ));
        }
        if let Some(p) = self.fifo_priority
            && !(1..=99).contains(&p)
        {
            return Err(format!("--rt-priority {p} must be in 1..=99 (SCHED_FIFO)"));
        }
        if let Some(c) = self.cpu
            && c >= libc::CPU_SETSIZE as usize
        {
            return Err(format!("--cpu {c} is out of range"));
        }
        Ok(())
    }

    /// Apply the process-wide options to the calling thread (the loop's: the
    /// gateway has one thread). Returns what took effect, for the log.
    pub fn apply_to_this_thread(&self) -> Vec<String> {
        let mut applied = Vec::new();
        if self.mlockall {
            match mlockall() {
                Ok(()) => applied.push("mlockall".to_string()),
                Err(e) => warn!("mlockall failed ({e}); continuing with pageable memory"),
            }
        }
        if let Some(c) = self.cpu {
            match pin_to_cpu(c) {
                Ok(()) => applied.push(format!("pinned to CPU {c}")),
                Err(e) => warn!("cannot pin the loop to CPU {c} ({e}); continuing unpinned"),
            }
        }
        if let Some(p) = self.fifo_priority {
            match set_fifo(p) {
                Ok(()) => applied.push(format!("SCHED_FIFO priority {p}")),
                Err(e) => warn!("cannot switch to SCHED_FIFO {p} ({e}); continuing with the normal scheduler"),
            }
        }
        if !applied.is_empty() {
            info!("real-time: {}", applied.join(", "));
        }
        if applied.iter().any(|a| a.starts_with("SCHED_FIFO"))
            && !self.busy_poll.is_zero()
            && let Some((runtime, period)) = rt_bandwidth()
        {
            if runtime >= 0 {
                // A SCHED_FIFO loop that spins uses its CPU whole; past `runtime` µs of every
                // `period` the kernel stops it until the period ends (README, "Gateway").
                warn!(
                    "spinning under SCHED_FIFO with the kernel's RT throttling on (runtime {runtime} of \
                     {period} µs, {SCHED_RT_RUNTIME} and {CGROUP_RT_RUNTIME}): the loop is stopped for {} ms \
                     of every {} ms in which it never sleeps; a dedicated core needs both at -1, or a \
                     --busy-poll-us bound that leaves it asleep for more than that share of each state period",
                    (period - runtime) / 1000,
                    period / 1000
                );
            } else {
                info!(
                    "spinning under SCHED_FIFO, RT throttling off: since Linux 6.12 the fair server still \
                     gives SCHED_OTHER tasks waiting on this CPU 50 ms of every second (README, \"Gateway\")"
                );
            }
        }
        applied
    }
}

/// The kernel's real-time bandwidth per CPU, µs: SCHED_FIFO and SCHED_RR threads may
/// run for `sched_rt_runtime_us` of every `sched_rt_period_us` (-1: no limit).
pub const SCHED_RT_RUNTIME: &str = "/proc/sys/kernel/sched_rt_runtime_us";
const SCHED_RT_PERIOD: &str = "/proc/sys/kernel/sched_rt_period_us";
/// With RT group scheduling (`CONFIG_RT_GROUP_SCHED`, cgroup v1's `cpu` controller) the
/// root group has a bandwidth of its own, set from the sysctl at boot and not changed by
/// it afterwards: a thread in the root group is throttled by this one (README, "Gateway",
/// session 7: the sysctl at -1 alone left the 50 ms stall in place).
pub const CGROUP_RT_RUNTIME: &str = "/sys/fs/cgroup/cpu/cpu.rt_runtime_us";

fn read_i64(path: &std::path::Path) -> std::io::Result<i64> {
    let text = std::fs::read_to_string(path)?;
    text.trim()
        .parse()
        .map_err(|_| std::io::Error::new(std::io::ErrorKind::InvalidData, format!("{}: {text:?}", path.display())))
}

/// (runtime, period) µs of the RT bandwidth in force for the root group, when this
/// kernel has the settings: the smaller of `sched_rt_runtime_us` and the root cgroup's
/// `cpu.rt_runtime_us` where that exists (-1: no limit), and `sched_rt_period_us`.
pub fn rt_bandwidth() -> Option<(i64, i64)> {
    let global = read_i64(SCHED_RT_RUNTIME.as_ref()).ok()?;
    let period = read_i64(SCHED_RT_PERIOD.as_ref()).ok()?;
    let runtime = match read_i64(CGROUP_RT_RUNTIME.as_ref()) {
        Ok(group) if group >= 0 && (global < 0 || group < global) => group,
        _ => global,
    };
    Some((runtime, period))
}

/// The kernel's RT throttling lifted while this lives: `sched_rt_runtime_us` = -1 and,
/// where RT group scheduling has one, the root cgroup's `cpu.rt_runtime_us` = -1 (which
/// the kernel accepts only once the global limit is lifted). Dropped, the group's value
/// is written back first, then the global one (the reverse order: a group may not have
/// more than the global limit). The turnaround bench's `--rt-unthrottle`.
#[derive(Debug)]
pub struct RtUnthrottled {
    // Fields drop in declaration order: the group before the global setting.
    group: Option<SettingGuard>,
    global: SettingGuard,
}

impl RtUnthrottled {
    /// Lift both limits; an error naming the file when either cannot be written, with
    /// whatever was changed already written back.
    pub fn lift() -> Result<RtUnthrottled, String> {
        let global = SettingGuard::set(SCHED_RT_RUNTIME, -1)?;
        let group = if std::path::Path::new(CGROUP_RT_RUNTIME).exists() {
            Some(SettingGuard::set(CGROUP_RT_RUNTIME, -1)?)
        } else {
            None
        };
        Ok(RtUnthrottled { group, global })
    }

    /// The values written back on drop: (global, root group's if any).
    pub fn previous(&self) -> (i64, Option<i64>) {
        (self.global.previous(), self.group.as_ref().map(SettingGuard::previous))
    }
}

/// A value written to a kernel setting (a `/proc/sys` file) for as long as the guard
/// lives: the previous value is written back when it is dropped, on unwinding too.
/// The turnaround bench's `--rt-unthrottle` holds one on [`SCHED_RT_RUNTIME`] = -1, so
/// that two spinning SCHED_FIFO ends are not stopped for 50 ms of every second (the
/// kernel's default 950,000 of 1,000,000 µs; README, "Gateway", session 7).
#[derive(Debug)]
pub struct SettingGuard {
    path: std::path::PathBuf,
    previous: i64,
}

impl SettingGuard {
    /// Write `value` to `path`, keeping what was there. An error, naming the file and
    /// what to do, when it cannot be read or written (not root, a read-only /proc).
    pub fn set(path: impl Into<std::path::PathBuf>, value: i64) -> Result<SettingGuard, String> {
        let path = path.into();
        let previous = read_i64(&path).map_err(|e| format!("cannot read {}: {e}", path.display()))?;
        std::fs::write(&path, value.to_string()).map_err(|e| {
            format!(
                "cannot write {value} to {} ({e}): this needs root (CAP_SYS_ADMIN) and a writable /proc/sys",
                path.display()
            )
        })?;
        Ok(SettingGuard { path, previous })
    }

    /// The value that was there before, written back on drop.
    pub fn previous(&self) -> i64 {
        self.previous
    }
}

impl Drop for SettingGuard {
    fn drop(&mut self) {
        if let Err(e) = std::fs::write(&self.path, self.previous.to_string()) {
            // Nothing else can be done from a destructor: say so loudly.
            eprintln!("could not restore {} to {} ({e}): restore it by hand", self.path.display(), self.previous);
        }
    }
}

fn check(r: libc::c_int) -> std::io::Result<()> {
    if r == 0 { Ok(()) } else { Err(std::io::Error::last_os_error()) }
}

fn mlockall() -> std::io::Result<()> {
    // SAFETY: plain syscall with flag arguments.
    check(unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) })
}

fn pin_to_cpu(cpu: usize) -> std::io::Result<()> {
    // SAFETY: cpu_set_t is plain data; CPU_SET is given an index below
    // CPU_SETSIZE (validated); pid 0 is the calling thread.
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        libc::CPU_SET(cpu, &mut set);
        check(libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set))
    }
}

fn set_fifo(priority: i32) -> std::io::Result<()> {
    let param = libc::sched_param { sched_priority: priority };
    // SAFETY: pid 0 is the calling thread; param outlives the call.
    check(unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) })
}

/// `SO_BUSY_POLL` (µs) on a socket: the kernel polls the device queue in a
/// blocking read instead of sleeping on the interrupt. It acts on NIC drivers
/// with NAPI (a simulator on another machine), not on loopback; above
/// `net.core.busy_read` it needs CAP_NET_ADMIN.
pub fn set_so_busy_poll(fd: RawFd, busy_poll: Duration) -> std::io::Result<()> {
    let us: libc::c_int = busy_poll.as_micros().min(i32::MAX as u128) as libc::c_int;
    // SAFETY: fd is an open socket owned by the caller; the option value is an int.
    check(unsafe {
        libc::setsockopt(
            fd,
            libc::SOL_SOCKET,
            libc::SO_BUSY_POLL,
            (&us as *const libc::c_int).cast(),
            std::mem::size_of::<libc::c_int>() as libc::socklen_t,
        )
    })
}

/// Whether a read on `fd` would return at once (data, end of stream or an
/// error): `poll(2)` with a zero timeout, the busy-poll's probe. The socket
/// itself stays blocking, so writes and the blocking fallback are unchanged.
pub fn readable_now(fd: RawFd) -> bool {
    let mut p = libc::pollfd { fd, events: libc::POLLIN, revents: 0 };
    // SAFETY: one valid pollfd, zero timeout.
    let r = unsafe { libc::poll(&mut p, 1, 0) };
    r > 0 && (p.revents & (libc::POLLIN | libc::POLLHUP | libc::POLLERR)) != 0
}

/// CLOCK_MONOTONIC in ns: the same clock in every process of the machine, so
/// the gateway's latency trace and the bench's peer can be joined.
pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: ts is a valid timespec; CLOCK_MONOTONIC always exists on Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Write;
    use std::os::fd::AsRawFd;

    #[test]
    fn bad_options_are_refused() {
        let ok = RtOptions { busy_poll: Duration::from_micros(500), ..Default::default() };
        assert!(ok.validate().is_ok());
        assert!(RtOptions { busy_poll: Duration::from_secs(2), ..ok }.validate().is_err());
        assert!(RtOptions { fifo_priority: Some(0), ..ok }.validate().is_err());
        assert!(RtOptions { fifo_priority: Some(100), ..ok }.validate().is_err());
        assert!(RtOptions { cpu: Some(1 << 20), ..ok }.validate().is_err());
    }

    #[test]
    fn readable_now_sees_data_and_end_of_stream() {
        let l = std::net::TcpListener::bind("127.0.0.1:0").unwrap();
        let mut a = std::net::TcpStream::connect(l.local_addr().unwrap()).unwrap();
        let (b, _) = l.accept().unwrap();
        assert!(!readable_now(b.as_raw_fd()));
        a.write_all(b"x").unwrap();
        let t = std::time::Instant::now();
        while !readable_now(b.as_raw_fd()) {
            assert!(t.elapsed() < Duration::from_secs(10), "the byte never arrived");
        }
        let mut c = [0u8; 1];
        std::io::Read::read_exact(&mut &b, &mut c).unwrap();
        assert!(!readable_now(b.as_raw_fd()));
        drop(a);
        let t = std::time::Instant::now();
        while !readable_now(b.as_raw_fd()) {
            assert!(t.elapsed() < Duration::from_secs(10), "end of stream never seen");
        }
    }

    #[test]
    fn a_setting_guard_restores_the_previous_value_on_drop_and_on_unwinding() {
        let dir = std::env::temp_dir().join(format!("rt-guard-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let f = dir.join("sched_rt_runtime_us");
        std::fs::write(&f, "950000\n").unwrap();
        {
            let g = SettingGuard::set(&f, -1).unwrap();
            assert_eq!(g.previous(), 950000);
            assert_eq!(std::fs::read_to_string(&f).unwrap(), "-1");
        }
        assert_eq!(std::fs::read_to_string(&f).unwrap(), "950000");
        let r = std::panic::catch_unwind(|| {
            let _g = SettingGuard::set(&f, -1).unwrap();
            assert_eq!(std::fs::read_to_string(&f).unwrap(), "-1");
            panic!("the run failed");
        });
        assert!(r.is_err());
        assert_eq!(std::fs::read_to_string(&f).unwrap(), "950000");
        // Not there, or not a number: refused, and nothing written.
        let e = SettingGuard::set(dir.join("missing"), -1).unwrap_err();
        assert!(e.contains("cannot read"), "{e}");
        assert!(!dir.join("missing").exists());
        std::fs::write(&f, "x").unwrap();
        assert!(SettingGuard::set(&f, -1).is_err());
        assert_eq!(std::fs::read_to_string(&f).unwrap(), "x");
        let _ = std::fs::remove_dir_all(&dir);
        // Readable but not writable, even for root: a read-only kernel setting.
        let ro = std::path::Path::new("/proc/sys/kernel/cap_last_cap");
        if let Ok(before) = std::fs::read_to_string(ro) {
            let e = SettingGuard::set(ro, 1).unwrap_err();
            assert!(e.contains("cannot write 1"), "{e}");
            assert_eq!(std::fs::read_to_string(ro).unwrap(), before);
        }
    }

    #[test]
    fn the_clock_advances_with_a_sleep() {
        // A sleep lasts at least its duration, on any clock that counts time.
        let a = monotonic_ns();
        std::thread::sleep(Duration::from_millis(20));
        let b = monotonic_ns();
        assert!(b - a >= 20_000_000, "{} ns for a 20 ms sleep", b - a);
    }
}

//! The I/O loop: keep a link to the simulator (reconnecting whenever it goes),
//! feed its bytes through the framer into the gateway, and send what the
//! gateway answers as MAVLink 2; optionally a ground-station link beside it.
//!
//! One thread does it all, in this order on every pass: read the simulator
//! (waiting at most [`POLL`]), handle its frames and send their answers, the
//! estimator's bank update for the state just answered (issue 12), then
//! the ground station's pending datagrams for at most [`GCS_BUDGET`], then the
//! timed duties. The ground-station socket is non-blocking both ways: nothing
//! waits for it, a datagram that cannot go out is dropped and counted, and a
//! flood of input is read through a slice at a time (the kernel drops what its
//! socket buffer cannot hold), with a pause after every pass that used up its
//! budget. So a lockstep state waits for at most one budget of ground-station
//! work plus the frame being handled; see [`GCS_BUDGET`] and [`GCS_BACKOFF`].
//!
//! Real time ([`RtOptions`], issue 12): the simulator's read can busy-poll for
//! a bounded time after each input, and the thread can be locked in memory,
//! pinned and run under SCHED_FIFO. A latency trace (the turnaround bench)
//! records when each lockstep state was read, its answer encoded and sent.

use crate::connection::{Endpoint, Link, POLL};
use crate::core::{Gateway, Out, Route};
use crate::framing::{self, Frame, Framer};
pub use crate::rt::RtOptions;
use crate::rt::monotonic_ns;
use mavlink::MavHeader;
use mavlink::Message;
use mavlink::dialects::common::MavMessage;
use std::io;
use std::net::SocketAddr;
use std::panic::AssertUnwindSafe;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};
use tracing::{debug, error, info, warn};

const RETRY: Duration = Duration::from_millis(200);

/// Ground-station work per pass of the loop. After it, back to the simulator:
/// a state that arrives meanwhile waits for the rest of the budget plus the
/// frame in hand (its handling and answers, a few tens of µs at most: the
/// largest answer is the 12 PARAM_VALUE of a PARAM_REQUEST_LIST).
pub const GCS_BUDGET: Duration = Duration::from_micros(300);

/// After a pass that used up its budget, the ground station waits this long:
/// a flood gets at most GCS_BUDGET / (GCS_BUDGET + GCS_BACKOFF) ≈ 23 % of a
/// core, and the rest of the time the loop sleeps in the simulator's read,
/// leaving the CPU to the simulator.
pub const GCS_BACKOFF: Duration = Duration::from_millis(1);

/// Largest datagram sent to the ground station; frames are never split.
const GCS_DATAGRAM: usize = 1200;

/// Counters of the ground-station link.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct GcsStats {
    pub frames_in: u64,
    pub messages_out: u64,
    pub datagrams_out: u64,
    /// Datagrams not sent: no peer yet (udpin), a full socket buffer, an ICMP error.
    pub datagrams_dropped: u64,
    /// Passes that ended with ground-station input still waiting.
    pub budget_exhausted: u64,
}

struct Gcs {
    endpoint: Endpoint,
    link: Link,
    framer: Framer,
    buf: Vec<u8>,
    bytes: Vec<u8>,
    sequence: u8,
    stats: GcsStats,
    peer: Option<SocketAddr>,
    /// No polling before this (set after a pass that used up its budget).
    next_poll: Option<Instant>,
}

impl Gcs {
    fn open(endpoint: &Endpoint) -> io::Result<Gcs> {
        if matches!(endpoint, Endpoint::TcpOut(_)) {
            return Err(io::Error::new(
                io::ErrorKind::InvalidInput,
                format!("--gcs {endpoint}: the ground-station link is udpin:HOST:PORT or udpout:HOST:PORT"),
            ));
        }
        let link = Link::open(endpoint)?;
        link.set_nonblocking()?;
        Ok(Gcs {
            endpoint: endpoint.clone(),
            link,
            framer: Framer::new(),
            buf: vec![0u8; 64 * 1024],
            bytes: Vec::with_capacity(2 * GCS_DATAGRAM),
            sequence: 0,
            stats: GcsStats::default(),
            peer: None,
            next_poll: None,
        })
    }

    fn send(&mut self, upto: usize) {
        if upto == 0 {
            return;
        }
        match self.link.send_datagram(&self.bytes[..upto]) {
            Ok(true) => self.stats.datagrams_out += 1,
            _ => self.stats.datagrams_dropped += 1,
        }
        self.bytes.drain(..upto);
    }

    fn queue(&mut self, header: MavHeader, msg: &MavMessage) {
        let start = self.bytes.len();
        framing::encode_v2(&mut self.bytes, header, msg);
        self.sequence = self.sequence.wrapping_add(1);
        self.stats.messages_out += 1;
        if self.bytes.len() > GCS_DATAGRAM {
            // What was there before this frame goes out; this frame starts the next datagram.
            self.send(start);
        }
    }

    fn flush(&mut self) {
        self.send(self.bytes.len());
    }

    /// Log the peer when it appears or changes (udpin: whoever sent last).
    fn note_peer(&mut self) {
        let p = self.link.peer();
        if p.is_some() && p != self.peer {
            info!("ground station at {} ({})", p.map(|a| a.to_string()).unwrap_or_default(), self.endpoint);
            self.peer = p;
        }
    }
}

/// Where the message being answered came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Source {
    Sim,
    Gcs,
    Timer,
}

/// (to the simulator, to the ground station) for a route and a source.
fn destinations(route: Route, source: Source) -> (bool, bool) {
    match (route, source) {
        (Route::Reply | Route::Notice, Source::Gcs) => (false, true),
        (Route::Reply, _) => (true, false),
        (Route::Notice, _) => (true, true),
        (Route::Gcs, _) => (false, true),
        (Route::Sim, _) => (true, false),
        (Route::All, _) => (true, true),
    }
}

/// Handle one frame; a panic (a bug) drops the message but keeps the lockstep.
fn handle_guarded(gw: &mut Gateway, frame: &Frame, now: Instant, out: &mut Vec<Out>) {
    // Last line of defence: no input may take the gateway down.
    let r = std::panic::catch_unwind(AssertUnwindSafe(|| gw.handle(frame, now, out)));
    if r.is_err() {
        error!("internal error while handling {}; message dropped", frame.msg.message_name());
        if let MavMessage::HIL_STATE_QUATERNION(m) = &frame.msg {
            gw.last_command_reply(m.time_usec, out);
        }
    }
}

/// [`Gateway::finish_state`] under the same guard: the estimator's bank update after the
/// command has gone out.
fn finish_guarded(gw: &mut Gateway, out: &mut Vec<Out>) {
    if std::panic::catch_unwind(AssertUnwindSafe(|| gw.finish_state(out))).is_err() {
        error!("internal error in the estimator's bank update; it is skipped");
    }
}

/// When one lockstep state went through the loop, CLOCK_MONOTONIC ns
/// ([`monotonic_ns`], comparable across processes): its read returned, its
/// answer was encoded (the write starts), the write returned.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StateTiming {
    pub time_usec: u64,
    pub rx_ns: u64,
    pub encoded_ns: u64,
    pub sent_ns: u64,
}

/// The latency trace: preallocated, so recording does not allocate; states
/// beyond its capacity are not recorded.
struct Trace {
    path: PathBuf,
    entries: Vec<StateTiming>,
}

/// States a latency trace holds per connection.
pub const TRACE_CAPACITY: usize = 200_000;

impl Trace {
    /// Write `time_usec,rx_ns,encoded_ns,sent_ns` lines (through a temporary
    /// file, renamed: a reader never sees half a trace), then start afresh.
    fn write(&mut self) {
        use std::fmt::Write as _;
        let mut text = String::from("time_usec,rx_ns,encoded_ns,sent_ns\n");
        for e in &self.entries {
            let _ = writeln!(text, "{},{},{},{}", e.time_usec, e.rx_ns, e.encoded_ns, e.sent_ns);
        }
        let tmp = self.path.with_extension("partial");
        let r = std::fs::write(&tmp, text).and_then(|_| std::fs::rename(&tmp, &self.path));
        match r {
            Ok(()) => info!("latency trace of {} states written to {}", self.entries.len(), self.path.display()),
            Err(e) => error!("cannot write the latency trace {}: {e}", self.path.display()),
        }
        self.entries.clear();
    }
}

pub struct Runner {
    pub endpoint: Endpoint,
    pub system_id: u8,
    pub component_id: u8,
    sequence: u8,
    sim_bytes: Vec<u8>,
    gcs: Option<Gcs>,
    rt: RtOptions,
    trace: Option<Trace>,
    /// When the last write to the simulator started (traced runs only).
    encoded_ns: u64,
}

impl Runner {
    pub fn new(endpoint: Endpoint, system_id: u8, component_id: u8) -> Self {
        Self {
            endpoint,
            system_id,
            component_id,
            sequence: 0,
            sim_bytes: Vec::with_capacity(4096),
            gcs: None,
            rt: RtOptions::default(),
            trace: None,
            encoded_ns: 0,
        }
    }

    /// Real-time options: the busy-poll bound of the simulator's read, and
    /// mlockall / SCHED_FIFO / affinity applied when [`Runner::run`] starts.
    pub fn with_rt(mut self, rt: RtOptions) -> Self {
        self.rt = rt;
        self
    }

    /// Record every lockstep state's [`StateTiming`]; written to `path` as CSV
    /// whenever a simulator connection ends.
    pub fn with_latency_trace(mut self, path: PathBuf) -> Self {
        self.trace = Some(Trace { path, entries: Vec::with_capacity(TRACE_CAPACITY) });
        self
    }

    /// Add the ground-station link (`udpin:` or `udpout:`), opened now: a port
    /// that cannot be bound is an error at start, not later.
    pub fn with_gcs(mut self, endpoint: &Endpoint) -> io::Result<Self> {
        self.gcs = Some(Gcs::open(endpoint)?);
        Ok(self)
    }

    pub fn gcs_stats(&self) -> Option<GcsStats> {
        self.gcs.as_ref().map(|g| g.stats)
    }

    fn header(system_id: u8, component_id: u8, sequence: u8) -> MavHeader {
        MavHeader { system_id: u32::from(system_id), component_id, sequence }
    }

    /// Send `out` (drained) where each message's route and `source` say: the
    /// simulator's share first, in one write, then the ground station's.
    fn dispatch(&mut self, sim: Option<&mut Link>, source: Source, out: &mut Vec<Out>) -> io::Result<()> {
        if out.is_empty() {
            return Ok(());
        }
        if let Some(link) = sim {
            self.sim_bytes.clear();
            for o in out.iter() {
                if destinations(o.route, source).0 {
                    let h = Self::header(self.system_id, self.component_id, self.sequence);
                    self.sequence = self.sequence.wrapping_add(1);
                    framing::encode_v2(&mut self.sim_bytes, h, &o.msg);
                }
            }
            if !self.sim_bytes.is_empty() {
                if self.trace.is_some() {
                    self.encoded_ns = monotonic_ns();
                }
                link.send(&self.sim_bytes)?;
            }
        }
        if let Some(g) = self.gcs.as_mut() {
            for o in out.iter() {
                if destinations(o.route, source).1 {
                    let h = Self::header(self.system_id, self.component_id, g.sequence);
                    g.queue(h, &o.msg);
                }
            }
            g.flush();
        }
        out.clear();
        Ok(())
    }

    /// The ground station's pending input, for at most [`GCS_BUDGET`].
    fn poll_gcs(&mut self, gw: &mut Gateway, mut sim: Option<&mut Link>, out: &mut Vec<Out>) -> io::Result<()> {
        let start = Instant::now();
        match self.gcs.as_ref() {
            None => return Ok(()),
            Some(g) if g.next_poll.is_some_and(|t| start < t) => return Ok(()),
            Some(_) => {}
        }
        loop {
            let Some(g) = self.gcs.as_mut() else { return Ok(()) };
            match g.framer.next_frame() {
                Some(Ok(frame)) => {
                    g.stats.frames_in += 1;
                    handle_guarded(gw, &frame, Instant::now(), out);
                    if out.len() >= 32 {
                        self.dispatch(sim.as_deref_mut(), Source::Gcs, out)?;
                    }
                }
                Some(Err(d)) => debug!("dropped ground-station input: {d:?}"),
                None => {
                    let n = g.link.recv(&mut g.buf).unwrap_or(0);
                    if n == 0 {
                        break;
                    }
                    g.framer.push(&g.buf[..n]);
                    g.note_peer();
                }
            }
            if start.elapsed() >= GCS_BUDGET {
                if let Some(g) = self.gcs.as_mut() {
                    g.stats.budget_exhausted += 1;
                    g.next_poll = Some(Instant::now() + GCS_BACKOFF);
                }
                break;
            }
        }
        self.dispatch(sim, Source::Gcs, out)
    }

    /// Wait `dur` without a simulator, serving the ground station meanwhile.
    fn idle(&mut self, gw: &mut Gateway, dur: Duration) {
        let end = Instant::now() + dur;
        if self.gcs.is_none() {
            std::thread::sleep(dur);
            return;
        }
        let mut out: Vec<Out> = Vec::with_capacity(64);
        loop {
            let _ = self.poll_gcs(gw, None, &mut out);
            gw.tick(Instant::now(), &mut out);
            let _ = self.dispatch(None, Source::Timer, &mut out);
            let now = Instant::now();
            if now >= end {
                return;
            }
            std::thread::sleep(POLL.min(end - now));
        }
    }

    /// Run until `stop` is set (never, for the binary).
    pub fn run(&mut self, gw: &mut Gateway, stop: &Arc<AtomicBool>) {
        let mut waiting_logged = false;
        let mut sessions = 0u64;
        if let Some(g) = &self.gcs {
            info!("ground-station link {}", g.endpoint);
        }
        self.rt.apply_to_this_thread();
        if !self.rt.busy_poll.is_zero() {
            info!("busy-polling the simulator link for up to {} µs after each input", self.rt.busy_poll.as_micros());
        }
        while !stop.load(Ordering::Relaxed) {
            let mut link = match Link::open(&self.endpoint) {
                Ok(l) => l,
                Err(e) => {
                    if !waiting_logged {
                        info!("waiting for the simulator at {} ({e})", self.endpoint);
                        waiting_logged = true;
                    }
                    self.idle(gw, RETRY);
                    continue;
                }
            };
            waiting_logged = false;
            sessions += 1;
            if sessions == 1 {
                info!("connected to the simulator at {}", self.endpoint);
            } else {
                info!("reconnected to the simulator at {} (connection {sessions})", self.endpoint);
            }
            gw.connected(Instant::now());
            link.set_busy_poll(self.rt.busy_poll);
            let reason = self.serve(&mut link, gw, stop);
            if let Some(t) = self.trace.as_mut() {
                t.write();
            }
            if !self.rt.busy_poll.is_zero() {
                debug!("busy-poll: {} reads found input spinning, {} bounds ran out", link.spin_hits, link.spin_misses);
            }
            let s = gw.stats;
            info!(
                "connection {sessions} ended ({reason}); states {} ignored {} timeouts {} commands {}",
                s.states, s.ignored_states, s.timeouts, s.commands
            );
            if let Some(g) = self.gcs_stats() {
                info!(
                    "ground station so far: {} frames in, {} messages in {} datagrams out, {} datagrams dropped",
                    g.frames_in, g.messages_out, g.datagrams_out, g.datagrams_dropped
                );
            }
            if !stop.load(Ordering::Relaxed) {
                warn!("simulator connection lost: {reason}; reconnecting");
                self.idle(gw, RETRY);
            }
        }
    }

    fn serve(&mut self, link: &mut Link, gw: &mut Gateway, stop: &Arc<AtomicBool>) -> String {
        let mut framer = Framer::new();
        let mut buf = vec![0u8; 16 * 1024];
        let mut out: Vec<Out> = Vec::with_capacity(64);
        let mut last_report = framer.stats;
        while !stop.load(Ordering::Relaxed) {
            match link.recv(&mut buf) {
                Ok(n) => framer.push(&buf[..n]),
                Err(e) => return e.to_string(),
            }
            let rx_ns = if self.trace.is_some() { monotonic_ns() } else { 0 };
            self.encoded_ns = 0;
            let mut lockstep = None;
            let now = Instant::now();
            while let Some(item) = framer.next_frame() {
                match item {
                    Ok(frame) => {
                        if let MavMessage::HIL_STATE_QUATERNION(m) = &frame.msg {
                            lockstep = Some(m.time_usec);
                        }
                        handle_guarded(gw, &frame, now, &mut out)
                    }
                    Err(d) => debug!("dropped input: {d:?}"),
                }
                if out.len() >= 32 {
                    // A burst of requests: send as we go, memory stays bounded.
                    if let Err(e) = self.dispatch(Some(&mut *link), Source::Sim, &mut out) {
                        return e.to_string();
                    }
                }
            }
            // The lockstep answers go out before anything else is looked at.
            if let Err(e) = self.dispatch(Some(&mut *link), Source::Sim, &mut out) {
                return e.to_string();
            }
            // A state whose answer went out in this pass (encoded_ns set by dispatch).
            if let (Some(t), Some(time_usec)) = (self.trace.as_mut(), lockstep)
                && self.encoded_ns != 0
                && t.entries.len() < t.entries.capacity()
            {
                let (encoded_ns, sent_ns) = (self.encoded_ns, monotonic_ns());
                t.entries.push(StateTiming { time_usec, rx_ns, encoded_ns, sent_ns });
            }
            // The command is out: now the estimator's bank update for that state (issue 12),
            // and any declaration's announcements.
            if lockstep.is_some() {
                finish_guarded(gw, &mut out);
                if let Err(e) = self.dispatch(Some(&mut *link), Source::Sim, &mut out) {
                    return e.to_string();
                }
            }
            if let Err(e) = self.poll_gcs(gw, Some(&mut *link), &mut out) {
                return e.to_string();
            }
            gw.tick(Instant::now(), &mut out);
            if let Err(e) = self.dispatch(Some(&mut *link), Source::Timer, &mut out) {
                return e.to_string();
            }
            let st = framer.stats;
            let rejected = |s: &framing::FramerStats| s.bad_crc + s.unknown_id + s.parse_errors + s.incompatible;
            if rejected(&st) >= rejected(&last_report) + 100 || (st.garbage_bytes >= last_report.garbage_bytes + 10_000)
            {
                warn!(
                    "input rejected so far: {} bad CRC, {} unknown ids, {} undecodable, {} garbage bytes",
                    st.bad_crc, st.unknown_id, st.parse_errors, st.garbage_bytes
                );
                last_report = st;
            }
        }
        "stopped".to_string()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn routes_map_onto_links_by_source() {
        use Route::*;
        // Answers go back where the request came from; notices also reach the ground station once.
        assert_eq!(destinations(Reply, Source::Sim), (true, false));
        assert_eq!(destinations(Reply, Source::Gcs), (false, true));
        assert_eq!(destinations(Notice, Source::Sim), (true, true));
        assert_eq!(destinations(Notice, Source::Gcs), (false, true));
        assert_eq!(destinations(Gcs, Source::Sim), (false, true));
        assert_eq!(destinations(Sim, Source::Timer), (true, false));
        assert_eq!(destinations(All, Source::Timer), (true, true));
    }

    #[test]
    fn the_gcs_link_is_udp_only() {
        assert!(Gcs::open(&"tcpout:127.0.0.1:5760".parse().unwrap()).is_err());
        let g = Gcs::open(&"udpin:127.0.0.1:0".parse().unwrap()).unwrap();
        assert!(g.link.peer().is_none());
    }
}

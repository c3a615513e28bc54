//! The I/O loop: keep a link to the simulator (reconnecting whenever it goes),
//! feed its bytes through the framer into the gateway, and send what the
//! gateway answers as MAVLink 2.

use crate::connection::{Endpoint, Link};
use crate::core::Gateway;
use crate::framing::{self, Framer};
use mavlink::MavHeader;
use mavlink::Message;
use mavlink::dialects::common::MavMessage;
use std::panic::AssertUnwindSafe;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};
use tracing::{debug, error, info, warn};

const RETRY: Duration = Duration::from_millis(200);

pub struct Runner {
    pub endpoint: Endpoint,
    pub system_id: u8,
    pub component_id: u8,
    sequence: u8,
}

impl Runner {
    pub fn new(endpoint: Endpoint, system_id: u8, component_id: u8) -> Self {
        Self { endpoint, system_id, component_id, sequence: 0 }
    }

    fn encode(&mut self, msgs: &[MavMessage], bytes: &mut Vec<u8>) {
        for m in msgs {
            let h = MavHeader {
                system_id: u32::from(self.system_id),
                component_id: self.component_id,
                sequence: self.sequence,
            };
            self.sequence = self.sequence.wrapping_add(1);
            framing::encode_v2(bytes, h, m);
        }
    }

    /// Run until `stop` is set (never, for the binary).
    pub fn run(&mut self, gw: &mut Gateway, stop: &Arc<AtomicBool>) {
        let mut waiting_logged = false;
        let mut sessions = 0u64;
        while !stop.load(Ordering::Relaxed) {
            let mut link = match Link::open(&self.endpoint) {
                Ok(l) => l,
                Err(e) => {
                    if !waiting_logged {
                        info!("waiting for the simulator at {} ({e})", self.endpoint);
                        waiting_logged = true;
                    }
                    std::thread::sleep(RETRY);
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
            let reason = self.serve(&mut link, gw, stop);
            let s = gw.stats;
            info!(
                "connection {sessions} ended ({reason}); states {} ignored {} timeouts {} commands {}",
                s.states, s.ignored_states, s.timeouts, s.commands
            );
            if !stop.load(Ordering::Relaxed) {
                warn!("simulator connection lost: {reason}; reconnecting");
                std::thread::sleep(RETRY);
            }
        }
    }

    fn serve(&mut self, link: &mut Link, gw: &mut Gateway, stop: &Arc<AtomicBool>) -> String {
        let mut framer = Framer::new();
        let mut buf = vec![0u8; 16 * 1024];
        let mut out: Vec<MavMessage> = Vec::with_capacity(64);
        let mut bytes: Vec<u8> = Vec::with_capacity(4096);
        let mut last_report = framer.stats;
        while !stop.load(Ordering::Relaxed) {
            match link.recv(&mut buf) {
                Ok(n) => framer.push(&buf[..n]),
                Err(e) => return e.to_string(),
            }
            let now = Instant::now();
            while let Some(item) = framer.next_frame() {
                match item {
                    Ok(frame) => {
                        // Last line of defence: no input may take the gateway down.
                        let r = std::panic::catch_unwind(AssertUnwindSafe(|| gw.handle(&frame, now, &mut out)));
                        if r.is_err() {
                            error!("internal error while handling {}; message dropped", frame.msg.message_name());
                            if let MavMessage::HIL_STATE_QUATERNION(m) = &frame.msg {
                                gw.last_command_reply(m.time_usec, &mut out);
                            }
                        }
                    }
                    Err(d) => debug!("dropped input: {d:?}"),
                }
                if out.len() >= 32 {
                    // A burst of requests: send as we go, memory stays bounded.
                    bytes.clear();
                    self.encode(&out, &mut bytes);
                    out.clear();
                    if let Err(e) = link.send(&bytes) {
                        return e.to_string();
                    }
                }
            }
            gw.tick(Instant::now(), &mut out);
            if !out.is_empty() {
                bytes.clear();
                self.encode(&out, &mut bytes);
                out.clear();
                if let Err(e) = link.send(&bytes) {
                    return e.to_string();
                }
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

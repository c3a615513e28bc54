//! Byte stream → MAVLink frames. Accepts MAVLink 1 and 2 (unsigned or signed;
//! signatures are not checked), checks the CRC with the message's CRC_EXTRA,
//! and resynchronises after garbage by skipping one byte at a time. The buffer
//! never holds more than one maximal frame plus one read, so memory stays
//! bounded whatever arrives.

use mavlink::dialects::common::MavMessage;
use mavlink::error::ParserError;
use mavlink::{MavHeader, MavlinkVersion, Message};

const STX_V1: u8 = 0xFE;
const STX_V2: u8 = 0xFD;
/// MAVLink 2 incompatibility flag: the frame carries a 13-byte signature.
const IFLAG_SIGNED: u8 = 0x01;
/// Largest frame: v2 header 10 + payload 255 + CRC 2 + signature 13.
pub const MAX_FRAME: usize = 280;
/// Upper bound on buffered bytes (a partial frame plus what one push adds).
pub const MAX_BUFFER: usize = 64 * 1024;

/// A decoded frame.
#[derive(Debug, Clone)]
pub struct Frame {
    pub header: MavHeader,
    pub version: MavlinkVersion,
    pub msg: MavMessage,
}

/// Why bytes were dropped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Dropped {
    /// A start byte whose frame failed its CRC (a known message id).
    BadCrc,
    /// A frame whose message id is not in the common dialect (or a CRC failure
    /// on such an id: without its CRC_EXTRA the two cannot be told apart).
    UnknownId(u32),
    /// CRC good, payload not decodable (an invalid enum value, too long).
    Parse(u32),
    /// MAVLink 2 incompatibility flags this implementation does not know.
    Incompatible,
}

/// Counters of what the framer has seen.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct FramerStats {
    pub frames: u64,
    pub garbage_bytes: u64,
    pub bad_crc: u64,
    pub unknown_id: u64,
    pub parse_errors: u64,
    pub incompatible: u64,
}

#[derive(Debug, Default)]
pub struct Framer {
    buf: Vec<u8>,
    /// Bytes before `pos` are consumed; compacted on the next push.
    pos: usize,
    pub stats: FramerStats,
}

impl Framer {
    pub fn new() -> Self {
        Self { buf: Vec::with_capacity(4096), pos: 0, stats: FramerStats::default() }
    }

    /// Bytes currently buffered (a partial frame at most, between calls to
    /// [`next_frame`](Self::next_frame) that returned `None`).
    pub fn buffered(&self) -> usize {
        self.buf.len() - self.pos
    }

    /// Forget buffered bytes (after a reconnect).
    pub fn clear(&mut self) {
        self.buf.clear();
        self.pos = 0;
    }

    /// Append received bytes. Callers drain with `next_frame` until `None`
    /// after each push; if they do not, the oldest bytes are discarded so the
    /// buffer stays within [`MAX_BUFFER`].
    pub fn push(&mut self, data: &[u8]) {
        self.buf.drain(..self.pos);
        self.pos = 0;
        let data = if data.len() > MAX_BUFFER { &data[data.len() - MAX_BUFFER..] } else { data };
        let excess = (self.buf.len() + data.len()).saturating_sub(MAX_BUFFER);
        if excess > 0 {
            self.buf.drain(..excess.min(self.buf.len()));
            self.stats.garbage_bytes += excess as u64;
        }
        self.buf.extend_from_slice(data);
    }

    /// Consume n bytes (O(1): no shifting until the next push).
    fn skip(&mut self, n: usize) {
        self.pos = (self.pos + n).min(self.buf.len());
    }

    /// The next complete item: `Some(Ok(frame))`, `Some(Err(dropped))` for a
    /// rejected frame (call again), or `None` when more bytes are needed.
    pub fn next_frame(&mut self) -> Option<Result<Frame, Dropped>> {
        loop {
            let b = &self.buf[self.pos..];
            match b.iter().position(|&c| c == STX_V1 || c == STX_V2) {
                None => {
                    self.stats.garbage_bytes += b.len() as u64;
                    self.clear();
                    return None;
                }
                Some(i) if i > 0 => {
                    self.stats.garbage_bytes += i as u64;
                    self.skip(i);
                    continue;
                }
                Some(_) => {}
            }
            if b.len() < 2 {
                return None;
            }
            let len = b[1] as usize;
            let (version, header_len, total) = if b[0] == STX_V1 {
                (MavlinkVersion::V1, 6, len + 8)
            } else {
                if b.len() < 3 {
                    return None;
                }
                let incompat = b[2];
                if incompat & !IFLAG_SIGNED != 0 {
                    self.stats.incompatible += 1;
                    self.skip(1);
                    return Some(Err(Dropped::Incompatible));
                }
                let sig = if incompat & IFLAG_SIGNED != 0 { 13 } else { 0 };
                (MavlinkVersion::V2, 10, len + 12 + sig)
            };
            if b.len() < total {
                // A false start byte announcing a long frame must not hold back a
                // complete frame behind it (a lockstep peer would wait forever).
                match (1..b.len()).find(|&j| complete_valid_frame(&b[j..])) {
                    Some(j) => {
                        self.stats.garbage_bytes += j as u64;
                        self.skip(j);
                        continue;
                    }
                    None => return None,
                }
            }
            let f = &b[..total];
            let (msgid, header) = match version {
                MavlinkVersion::V1 => {
                    (f[5] as u32, MavHeader { sequence: f[2], system_id: f[3] as u32, component_id: f[4] })
                }
                MavlinkVersion::V2 => (
                    u32::from_le_bytes([f[7], f[8], f[9], 0]),
                    MavHeader { sequence: f[4], system_id: f[5] as u32, component_id: f[6] },
                ),
            };
            let crc_at = header_len + len;
            let crc = u16::from_le_bytes([f[crc_at], f[crc_at + 1]]);
            let computed = mavlink::calculate_crc(&f[1..crc_at], MavMessage::extra_crc(msgid));
            if crc != computed {
                // Maybe not a frame at all: resynchronise one byte further on.
                self.skip(1);
                return Some(Err(if MavMessage::default_message_from_id(msgid).is_some() {
                    self.stats.bad_crc += 1;
                    Dropped::BadCrc
                } else {
                    self.stats.unknown_id += 1;
                    Dropped::UnknownId(msgid)
                }));
            }
            let parsed = MavMessage::parse(version, msgid, &f[header_len..crc_at]);
            self.skip(total);
            return Some(match parsed {
                Ok(msg) => {
                    self.stats.frames += 1;
                    Ok(Frame { header, version, msg })
                }
                Err(ParserError::UnknownMessage { id }) => {
                    self.stats.unknown_id += 1;
                    Err(Dropped::UnknownId(id))
                }
                Err(_) => {
                    self.stats.parse_errors += 1;
                    Err(Dropped::Parse(msgid))
                }
            });
        }
    }
}

/// Whether `b` starts with a complete MAVLink frame whose CRC checks.
fn complete_valid_frame(b: &[u8]) -> bool {
    if b.len() < 3 || (b[0] != STX_V1 && b[0] != STX_V2) {
        return false;
    }
    let len = b[1] as usize;
    let (header_len, total, msgid) = if b[0] == STX_V1 {
        (6, len + 8, if b.len() > 5 { u32::from(b[5]) } else { return false })
    } else {
        if b[2] & !IFLAG_SIGNED != 0 || b.len() < 10 {
            return false;
        }
        let sig = if b[2] & IFLAG_SIGNED != 0 { 13 } else { 0 };
        (10, len + 12 + sig, u32::from_le_bytes([b[7], b[8], b[9], 0]))
    };
    if b.len() < total {
        return false;
    }
    let crc_at = header_len + len;
    u16::from_le_bytes([b[crc_at], b[crc_at + 1]])
        == mavlink::calculate_crc(&b[1..crc_at], MavMessage::extra_crc(msgid))
}

/// Serialise a message as a MAVLink 2 frame, appended to `out`.
pub fn encode_v2(out: &mut Vec<u8>, header: MavHeader, msg: &MavMessage) {
    // Writing into a Vec cannot fail.
    let _ = mavlink::write_v2_msg(out, header, msg);
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::common::{HEARTBEAT_DATA, MANUAL_CONTROL_DATA};

    fn hdr() -> MavHeader {
        MavHeader { system_id: 7, component_id: 9, sequence: 3 }
    }

    fn manual(x: i16) -> MavMessage {
        MavMessage::MANUAL_CONTROL(MANUAL_CONTROL_DATA { x, y: -5, z: 0, r: 12, target: 1, ..Default::default() })
    }

    fn v1(msg: &MavMessage) -> Vec<u8> {
        let mut v = Vec::new();
        mavlink::write_v1_msg(&mut v, hdr(), msg).unwrap();
        v
    }

    fn v2(msg: &MavMessage) -> Vec<u8> {
        let mut v = Vec::new();
        encode_v2(&mut v, hdr(), msg);
        v
    }

    fn drain(f: &mut Framer) -> (Vec<Frame>, Vec<Dropped>) {
        let (mut ok, mut bad) = (vec![], vec![]);
        while let Some(item) = f.next_frame() {
            match item {
                Ok(fr) => ok.push(fr),
                Err(d) => bad.push(d),
            }
        }
        (ok, bad)
    }

    fn x_of(fr: &Frame) -> i16 {
        match &fr.msg {
            MavMessage::MANUAL_CONTROL(m) => m.x,
            other => panic!("unexpected {other:?}"),
        }
    }

    #[test]
    fn decodes_v1_and_v2_with_headers() {
        let mut f = Framer::new();
        f.push(&v1(&manual(100)));
        f.push(&v2(&manual(-200)));
        let (ok, bad) = drain(&mut f);
        assert!(bad.is_empty());
        assert_eq!(ok.len(), 2);
        assert_eq!(ok[0].version, MavlinkVersion::V1);
        assert_eq!(ok[1].version, MavlinkVersion::V2);
        assert_eq!((x_of(&ok[0]), x_of(&ok[1])), (100, -200));
        assert_eq!(ok[1].header, hdr());
    }

    #[test]
    fn byte_by_byte_delivery_gives_the_same_frames() {
        let mut bytes = v2(&manual(1));
        bytes.extend(v1(&manual(2)));
        bytes.extend(v2(&manual(3)));
        let mut f = Framer::new();
        let mut got = vec![];
        for b in bytes {
            f.push(&[b]);
            let (ok, bad) = drain(&mut f);
            assert!(bad.is_empty());
            got.extend(ok.iter().map(x_of));
        }
        assert_eq!(got, vec![1, 2, 3]);
        assert_eq!(f.buffered(), 0);
    }

    #[test]
    fn garbage_and_bad_crc_are_skipped_and_the_next_frame_found() {
        let mut bytes = vec![0x00, 0x13, 0x42];
        let mut corrupt = v2(&manual(5));
        let n = corrupt.len();
        corrupt[n - 1] ^= 0x55;
        bytes.extend(corrupt);
        bytes.extend(v2(&manual(6)));
        let mut f = Framer::new();
        f.push(&bytes);
        let (ok, bad) = drain(&mut f);
        assert_eq!(ok.iter().map(x_of).collect::<Vec<_>>(), vec![6]);
        assert!(bad.contains(&Dropped::BadCrc));
        assert!(f.stats.garbage_bytes > 0);
    }

    #[test]
    fn a_false_start_byte_does_not_hold_back_a_complete_frame() {
        // 0xFE then 0xFD reads as a v1 frame of 253 bytes; the real frame follows at once.
        let mut bytes = vec![STX_V1, STX_V2, 0x02, 0xFF];
        bytes.extend(v2(&manual(8)));
        let mut f = Framer::new();
        f.push(&bytes);
        let (ok, _) = drain(&mut f);
        assert_eq!(ok.iter().map(x_of).collect::<Vec<_>>(), vec![8]);
        assert_eq!(f.buffered(), 0);
    }

    #[test]
    fn unknown_message_id_is_dropped() {
        // A valid-looking v2 frame with message id 0xABCDE (not in common).
        let mut frame = vec![STX_V2, 2, 0, 0, 1, 1, 1, 0xDE, 0xBC, 0x0A, 0x11, 0x22];
        let crc = mavlink::calculate_crc(&frame[1..], 0);
        frame.extend(crc.to_le_bytes());
        frame.extend(v2(&manual(9)));
        let mut f = Framer::new();
        f.push(&frame);
        let (ok, bad) = drain(&mut f);
        assert!(bad.contains(&Dropped::UnknownId(0xABCDE)));
        assert_eq!(ok.iter().map(x_of).collect::<Vec<_>>(), vec![9]);
    }

    #[test]
    fn unknown_incompatibility_flags_are_refused() {
        let mut frame = v2(&manual(4));
        frame[2] = 0x80;
        let mut f = Framer::new();
        f.push(&frame);
        let (ok, bad) = drain(&mut f);
        assert!(ok.is_empty());
        assert_eq!(bad[0], Dropped::Incompatible);
    }

    #[test]
    fn memory_stays_bounded_under_a_flood_of_partial_frames() {
        let mut f = Framer::new();
        // A start byte announcing a long frame, then never completing it, among random bytes.
        let mut seed = 0x1234_5678u32;
        for _ in 0..2000 {
            let chunk: Vec<u8> = (0..257)
                .map(|_| {
                    seed = seed.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
                    (seed >> 24) as u8
                })
                .collect();
            f.push(&chunk);
            let _ = drain(&mut f);
            assert!(f.buffered() <= MAX_FRAME, "buffered {}", f.buffered());
        }
        // Without draining, push still caps the buffer.
        let mut g = Framer::new();
        for _ in 0..100 {
            g.push(&[STX_V2; 4096]);
        }
        assert!(g.buffered() <= MAX_BUFFER);
        // And a real frame still decodes afterwards.
        f.push(&v2(&MavMessage::HEARTBEAT(HEARTBEAT_DATA::default())));
        f.push(&v2(&manual(77)));
        let (ok, _) = drain(&mut f);
        assert!(ok.iter().any(|fr| matches!(fr.msg, MavMessage::MANUAL_CONTROL(ref m) if m.x == 77)));
    }
}

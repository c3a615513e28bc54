//! The gateway's MAVLink input (issue 13): random bytes, and structured random
//! message sequences (states, MANUAL_CONTROL, PARAM_*, COMMAND_LONG, in any
//! order, MAVLink 1 or 2, with corrupted bytes and garbage between them),
//! through the framer (gateway/src/framing.rs) and the core state machine
//! (gateway/src/core.rs) with a simulated clock.
//!
//! Asserts: the framer's buffer stays within MAX_BUFFER and, once drained,
//! within one frame; every HIL_STATE_QUATERNION gets exactly one
//! HIL_ACTUATOR_CONTROLS reply (lockstep is kept whatever happens) and no other
//! message gets one; the output per message is bounded; the command sent is
//! always finite and within the surface limits.

#![no_main]

use arbitrary::{Arbitrary, Unstructured};
use gateway::MavMessage;
use gateway::core::{Config, Gateway, Out, Route};
use gateway::framing::{Framer, MAX_BUFFER, MAX_FRAME, encode_v2};
use gateway::mapping::RefScales;
use gateway::params::{NAMES, Params};
use libfuzzer_sys::fuzz_target;
use mavlink::dialects::common::*;
use mavlink::types::CharArray;
use mavlink::{MavHeader, Message};
use rftca::airframe::Airframe;
use rftca::allocation::Method;
use rftca::controller::VirtualController;
use rftca::flight_control::FlightControl;
use std::sync::OnceLock;
use std::time::{Duration, Instant};

#[derive(Arbitrary, Debug)]
struct State {
    dt_usec: u16,
    q: [i8; 4],
    rates: [i16; 3],
    v: [i16; 3],
    /// Non-finite or huge rates (a simulator gone wrong).
    bad: Option<(u8, f32)>,
}

#[derive(Arbitrary, Debug)]
enum Cmd {
    InjectFailure { unit: u8, kind: u8, instance: i8 },
    RequestMessage(f32),
    Capabilities,
    Other(u8),
}

#[derive(Arbitrary, Debug)]
enum Op {
    State(State),
    Manual {
        x: i16,
        y: i16,
        r: i16,
        target: u8,
    },
    ParamSet {
        name: u8,
        raw_name: Option<[u8; 16]>,
        value: f32,
        kind: u8,
        target: (u8, u8),
    },
    ParamRead {
        index: i16,
        name: u8,
    },
    ParamList {
        target: (u8, u8),
    },
    Command {
        cmd: Cmd,
        target: (u8, u8),
        extra: f32,
    },
    Heartbeat,
    MissionList,
    /// Advance the clock (ms): heartbeats, state timeouts.
    Tick(u16),
    Reconnect,
    Garbage(Vec<u8>),
    /// Flip a byte of the next message's frame.
    Corrupt(u8, u8),
    /// Send the next message as MAVLink 1 (dropped where it does not fit).
    V1,
}

const PARAM_TYPES: [MavParamType; 6] = [
    MavParamType::MAV_PARAM_TYPE_REAL32,
    MavParamType::MAV_PARAM_TYPE_INT32,
    MavParamType::MAV_PARAM_TYPE_UINT8,
    MavParamType::MAV_PARAM_TYPE_INT8,
    MavParamType::MAV_PARAM_TYPE_REAL64,
    MavParamType::MAV_PARAM_TYPE_UINT32,
];

fn name(i: u8) -> CharArray<16> {
    NAMES[i as usize % NAMES.len()].into()
}

fn message(op: &Op, time_usec: &mut u64) -> Option<MavMessage> {
    Some(match op {
        Op::State(s) => {
            *time_usec += u64::from(s.dt_usec);
            let mut rates = s.rates.map(|r| f32::from(r) / 1000.0);
            if let Some((i, x)) = s.bad {
                rates[i as usize % 3] = x;
            }
            let q = s.q.map(|c| f32::from(c) / 127.0);
            let q = if s.q == [0; 4] { [1.0, 0.0, 0.0, 0.0] } else { q };
            MavMessage::HIL_STATE_QUATERNION(HIL_STATE_QUATERNION_DATA {
                time_usec: *time_usec,
                attitude_quaternion: q,
                rollspeed: rates[0],
                pitchspeed: rates[1],
                yawspeed: rates[2],
                vx: s.v[0],
                vy: s.v[1],
                vz: s.v[2],
                ..Default::default()
            })
        }
        Op::Manual { x, y, r, target } => MavMessage::MANUAL_CONTROL(MANUAL_CONTROL_DATA {
            x: *x,
            y: *y,
            r: *r,
            target: *target % 3,
            ..Default::default()
        }),
        Op::ParamSet { name: n, raw_name, value, kind, target } => MavMessage::PARAM_SET(PARAM_SET_DATA {
            target_system: target.0 % 3,
            target_component: target.1 % 3,
            param_id: raw_name.map_or_else(|| name(*n), CharArray::new),
            param_value: *value,
            param_type: PARAM_TYPES[*kind as usize % PARAM_TYPES.len()],
        }),
        Op::ParamRead { index, name: n } => MavMessage::PARAM_REQUEST_READ(PARAM_REQUEST_READ_DATA {
            param_index: *index % 32,
            param_id: name(*n),
            ..Default::default()
        }),
        Op::ParamList { target } => MavMessage::PARAM_REQUEST_LIST(PARAM_REQUEST_LIST_DATA {
            target_system: target.0 % 3,
            target_component: target.1 % 3,
        }),
        Op::Command { cmd, target, extra } => {
            let (command, p1, p2, p3) = match cmd {
                Cmd::InjectFailure { unit, kind, instance } => (
                    MavCmd::MAV_CMD_INJECT_FAILURE,
                    if unit % 4 == 0 { f32::from(*unit) } else { 102.0 },
                    f32::from(*kind % 12),
                    f32::from(*instance),
                ),
                Cmd::RequestMessage(id) => (MavCmd::MAV_CMD_REQUEST_MESSAGE, *id, *extra, 0.0),
                #[allow(deprecated)]
                Cmd::Capabilities => (MavCmd::MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, 1.0, 0.0, 0.0),
                Cmd::Other(k) => {
                    let others = [
                        MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
                        MavCmd::MAV_CMD_NAV_TAKEOFF,
                        MavCmd::MAV_CMD_DO_SET_MODE,
                        MavCmd::MAV_CMD_PREFLIGHT_CALIBRATION,
                    ];
                    (others[*k as usize % others.len()], *extra, 0.0, 0.0)
                }
            };
            MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
                target_system: target.0 % 3,
                target_component: target.1 % 3,
                command,
                param1: p1,
                param2: p2,
                param3: p3,
                ..Default::default()
            })
        }
        Op::Heartbeat => MavMessage::HEARTBEAT(HEARTBEAT_DATA::default()),
        Op::MissionList => MavMessage::MISSION_REQUEST_LIST(MISSION_REQUEST_LIST_DATA::default()),
        _ => return None,
    })
}

fn airframe() -> &'static Airframe {
    static AF: OnceLock<Airframe> = OnceLock::new();
    AF.get_or_init(Airframe::admire)
}

fn gateway(method: Method) -> Gateway {
    let af = airframe();
    let ctrl = VirtualController::from_airframe(af).expect("the ADMIRE gains");
    let fc = FlightControl::new(af, ctrl, method);
    Gateway::new(af, fc, Params::new(af.rho, method, RefScales::default()), Config::default())
}

fn controls(out: &[Out]) -> usize {
    out.iter().filter(|o| matches!(o.msg, MavMessage::HIL_ACTUATOR_CONTROLS(_)) && o.route == Route::Reply).count()
}

/// Push bytes, drain the framer, hand every frame to the gateway; check each answer.
fn feed(fr: &mut Framer, gw: &mut Gateway, bytes: &[u8], now: Instant) {
    fr.push(bytes);
    assert!(fr.buffered() <= MAX_BUFFER, "framer holds {} bytes", fr.buffered());
    while let Some(item) = fr.next_frame() {
        let Ok(frame) = item else { continue };
        let mut out = Vec::new();
        gw.handle(&frame, now, &mut out);
        let is_state = matches!(frame.msg, MavMessage::HIL_STATE_QUATERNION(_));
        assert_eq!(controls(&out), usize::from(is_state), "replies to {:?}", frame.msg.message_name());
        // The longest answer is PARAM_REQUEST_LIST's 20 values.
        assert!(out.len() <= 2 * NAMES.len(), "{} messages out for one in", out.len());
        check_command(gw);
    }
    assert!(fr.buffered() <= MAX_FRAME, "a drained framer holds {} bytes", fr.buffered());
}

fn check_command(gw: &Gateway) {
    for (u, s) in gw.last_command().iter().zip(&airframe().surfaces) {
        assert!(
            u.is_finite() && s.min - 1e-9 <= *u && *u <= s.max + 1e-9,
            "command {u} outside [{}, {}]",
            s.min,
            s.max
        );
    }
}

fuzz_target!(|data: &[u8]| {
    let Some((&mode, rest)) = data.split_first() else { return };
    let t0 = Instant::now();
    let method = [Method::Rftca, Method::Pinv, Method::Wls][(mode / 2 % 3) as usize];
    let mut gw = gateway(method);
    let mut fr = Framer::new();
    gw.connected(t0);
    if mode % 2 == 0 {
        // Raw bytes, in chunks as reads deliver them.
        for chunk in rest.chunks(97) {
            feed(&mut fr, &mut gw, chunk, t0);
        }
        return;
    }
    let mut u = Unstructured::new(rest);
    let Ok(ops) = Vec::<Op>::arbitrary(&mut u) else { return };
    let (mut now, mut time_usec, mut seq) = (t0, 0u64, 0u8);
    let (mut corrupt, mut v1) = (None, false);
    for op in ops.iter().take(200) {
        match op {
            Op::Tick(ms) => {
                now += Duration::from_millis(u64::from(*ms));
                let mut out = Vec::new();
                gw.tick(now, &mut out);
                assert!(controls(&out) == 0, "tick answers no state");
                check_command(&gw);
            }
            Op::Reconnect => {
                fr.clear();
                gw.connected(now);
            }
            Op::Garbage(g) => feed(&mut fr, &mut gw, g, now),
            Op::Corrupt(at, x) => corrupt = Some((*at, *x)),
            Op::V1 => v1 = true,
            _ => {
                let Some(msg) = message(op, &mut time_usec) else { continue };
                seq = seq.wrapping_add(1);
                let header = MavHeader { system_id: 255, component_id: 190, sequence: seq };
                let mut bytes = Vec::new();
                if std::mem::take(&mut v1) {
                    let _ = mavlink::write_v1_msg(&mut bytes, header, &msg);
                } else {
                    encode_v2(&mut bytes, header, &msg);
                }
                if let Some((at, x)) = corrupt.take()
                    && !bytes.is_empty()
                {
                    let n = bytes.len();
                    bytes[at as usize % n] ^= x;
                }
                feed(&mut fr, &mut gw, &bytes, now);
            }
        }
    }
});

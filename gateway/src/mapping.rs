//! Pure protocol mapping between MAVLink messages and the core's signals
//! (SPEC §4). No I/O, no state: everything here is unit-tested.

use mavlink::dialects::common::*;

const DEG: f64 = 180.0 / std::f64::consts::PI;

/// Surfaces the gateway drives (`u[1]..u[7]` on `controls[0..7]`).
pub const N_SURFACES: usize = 7;

/// Bounds a state message must respect to be used.
#[derive(Debug, Clone, Copy)]
pub struct StateLimits {
    /// Largest accepted |p|, |q|, |r| (rad/s).
    pub max_rate: f64,
    /// Smallest airspeed at which α and β are defined (m/s).
    pub min_airspeed: f64,
    /// Largest accepted |α − trim|, |β| (deg).
    pub max_angle: f64,
}

impl Default for StateLimits {
    fn default() -> Self {
        Self { max_rate: 10.0, min_airspeed: 1.0, max_angle: 60.0 }
    }
}

/// Why a state message was not used.
#[derive(Debug, Clone, PartialEq)]
pub enum StateError {
    NotFinite(&'static str),
    Quaternion(f64),
    Airspeed(f64),
    OutOfRange(&'static str, f64),
}

impl std::fmt::Display for StateError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            StateError::NotFinite(field) => write!(f, "{field} is not finite"),
            StateError::Quaternion(n) => write!(f, "attitude quaternion has norm {n}, expected 1"),
            StateError::Airspeed(v) => write!(f, "airspeed {v} m/s is too low for α and β"),
            StateError::OutOfRange(field, v) => write!(f, "{field} = {v} is out of range"),
        }
    }
}

/// Rotate a NED vector into the body frame of attitude q = [w, x, y, z]
/// (q rotates body → NED; the body vector is Rᵀ v). q need not be unit.
pub fn ned_to_body(q: [f64; 4], v: [f64; 3]) -> [f64; 3] {
    let n = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
    let [w, x, y, z] = q.map(|c| c / n);
    let r = [
        [1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - w * z), 2.0 * (x * z + w * y)],
        [2.0 * (x * y + w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - w * x)],
        [2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y)],
    ];
    [0, 1, 2].map(|i| r[0][i] * v[0] + r[1][i] * v[1] + r[2][i] * v[2])
}

/// HIL_STATE_QUATERNION → x = [α − α_trim, β, p, q, r] (deg, deg/s).
pub fn state_from_hil(
    m: &HIL_STATE_QUATERNION_DATA,
    trim_alpha: f64,
    lim: &StateLimits,
) -> Result<[f64; 5], StateError> {
    let q = m.attitude_quaternion.map(f64::from);
    if q.iter().any(|c| !c.is_finite()) {
        return Err(StateError::NotFinite("attitude_quaternion"));
    }
    let norm = q.iter().map(|c| c * c).sum::<f64>().sqrt();
    if !(0.9..=1.1).contains(&norm) {
        return Err(StateError::Quaternion(norm));
    }
    let rates = [("rollspeed", m.rollspeed), ("pitchspeed", m.pitchspeed), ("yawspeed", m.yawspeed)];
    for (name, w) in rates {
        if !w.is_finite() {
            return Err(StateError::NotFinite(name));
        }
        if f64::from(w).abs() > lim.max_rate {
            return Err(StateError::OutOfRange(name, f64::from(w)));
        }
    }
    let v_ned = [m.vx, m.vy, m.vz].map(|c| f64::from(c) / 100.0);
    let [u, v, w] = ned_to_body(q, v_ned);
    let speed = (u * u + v * v + w * w).sqrt();
    if speed < lim.min_airspeed {
        return Err(StateError::Airspeed(speed));
    }
    let alpha = w.atan2(u) * DEG - trim_alpha;
    let beta = (v / speed).clamp(-1.0, 1.0).asin() * DEG;
    if alpha.is_nan() || alpha.abs() > lim.max_angle {
        return Err(StateError::OutOfRange("alpha", alpha));
    }
    if beta.is_nan() || beta.abs() > lim.max_angle {
        return Err(StateError::OutOfRange("beta", beta));
    }
    Ok([alpha, beta, f64::from(m.rollspeed) * DEG, f64::from(m.pitchspeed) * DEG, f64::from(m.yawspeed) * DEG])
}

/// Reference full scales (REF_ALPHA_MAX deg, REF_P_MAX deg/s, REF_BETA_MAX deg).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RefScales {
    pub alpha: f64,
    pub p: f64,
    pub beta: f64,
}

impl Default for RefScales {
    fn default() -> Self {
        Self { alpha: 10.0, p: 30.0, beta: 5.0 }
    }
}

/// One MANUAL_CONTROL axis in [-1, 1]. INT16_MAX means "axis not used"
/// (MAVLink convention) and maps to 0; values beyond ±1000 are clamped.
pub fn axis(v: i16) -> f64 {
    if v == i16::MAX { 0.0 } else { f64::from(v.clamp(-1000, 1000)) / 1000.0 }
}

/// MANUAL_CONTROL → r = [α_ref, β_ref, p_ref] (the order of y = C x):
/// pitch x → α_ref, yaw r → β_ref, roll y → p_ref.
pub fn refs_from_manual(m: &MANUAL_CONTROL_DATA, s: &RefScales) -> [f64; 3] {
    [axis(m.x) * s.alpha, axis(m.r) * s.beta, axis(m.y) * s.p]
}

/// Surface angle (deg) → normalised control u / max(|u_min|, |u_max|), in [-1, 1].
pub fn normalize(u: f64, min: f64, max: f64) -> f32 {
    let scale = min.abs().max(max.abs());
    if scale.is_nan() || scale <= 0.0 || !u.is_finite() {
        return 0.0;
    }
    (u / scale).clamp(-1.0, 1.0) as f32
}

pub fn actuator_controls(time_usec: u64, controls: &[f32]) -> MavMessage {
    let mut c = [0f32; 16];
    for (dst, src) in c.iter_mut().zip(controls) {
        *dst = *src;
    }
    MavMessage::HIL_ACTUATOR_CONTROLS(HIL_ACTUATOR_CONTROLS_DATA {
        time_usec,
        controls: c,
        // Every flag explicit: rust-mavlink's Default is the first flag, not empty.
        mode: MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED | MavModeFlag::MAV_MODE_FLAG_HIL_ENABLED,
        flags: HilActuatorControlsFlags::HIL_ACTUATOR_CONTROLS_FLAGS_LOCKSTEP,
    })
}

pub fn actuator_output_status(time_usec: u64, u_deg: &[f64]) -> MavMessage {
    let mut a = [0f32; 32];
    for (dst, src) in a.iter_mut().zip(u_deg) {
        *dst = *src as f32;
    }
    let n = u_deg.len().min(32);
    let active = if n == 32 { u32::MAX } else { (1u32 << n) - 1 };
    MavMessage::ACTUATOR_OUTPUT_STATUS(ACTUATOR_OUTPUT_STATUS_DATA { time_usec, active, actuator: a })
}

pub fn heartbeat(degraded: bool) -> MavMessage {
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: MavType::MAV_TYPE_FIXED_WING,
        autopilot: MavAutopilot::MAV_AUTOPILOT_GENERIC,
        base_mode: MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED
            | MavModeFlag::MAV_MODE_FLAG_HIL_ENABLED
            | MavModeFlag::MAV_MODE_FLAG_STABILIZE_ENABLED
            | MavModeFlag::MAV_MODE_FLAG_MANUAL_INPUT_ENABLED,
        system_status: if degraded { MavState::MAV_STATE_CRITICAL } else { MavState::MAV_STATE_ACTIVE },
        mavlink_version: 3,
    })
}

/// STATUSTEXT, cut at 50 bytes on a character boundary.
pub fn statustext(severity: MavSeverity, text: &str) -> MavMessage {
    let mut end = text.len().min(50);
    while !text.is_char_boundary(end) {
        end -= 1;
    }
    MavMessage::STATUSTEXT(STATUSTEXT_DATA { severity, text: text[..end].into(), ..Default::default() })
}

pub fn command_ack(
    command: MavCmd,
    result: MavResult,
    reason: i32,
    target_system: u8,
    target_component: u8,
) -> MavMessage {
    MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
        command,
        result,
        progress: 0,
        result_param2: reason,
        target_system,
        target_component,
    })
}

/// A parameter name from its 16-byte field (NUL-terminated or full).
pub fn param_name(id: &[u8]) -> String {
    let end = id.iter().position(|&b| b == 0).unwrap_or(id.len());
    String::from_utf8_lossy(&id[..end]).into_owned()
}

pub fn param_value(name: &str, value: f32, index: u16, count: u16) -> MavMessage {
    MavMessage::PARAM_VALUE(PARAM_VALUE_DATA {
        param_value: value,
        param_count: count,
        param_index: index,
        param_id: name.into(),
        param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
    })
}

/// Roll, pitch, yaw (rad, ZYX) of the body → NED quaternion q = [w, x, y, z].
pub fn euler_from_quaternion(q: [f64; 4]) -> [f64; 3] {
    let n = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
    if !(n.is_finite() && n > 0.0) {
        return [0.0; 3];
    }
    let [w, x, y, z] = q.map(|c| c / n);
    let roll = (2.0 * (w * x + y * z)).atan2(1.0 - 2.0 * (x * x + y * y));
    let pitch = (2.0 * (w * y - z * x)).clamp(-1.0, 1.0).asin();
    let yaw = (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z));
    [roll, pitch, yaw]
}

/// A finite f64 as f32, 0 otherwise (telemetry never carries NaN from a bad field).
fn finite32(v: f64) -> f32 {
    if v.is_finite() { v as f32 } else { 0.0 }
}

/// ATTITUDE from a state; `time_boot_ms` is the simulated time.
pub fn attitude(m: &HIL_STATE_QUATERNION_DATA) -> MavMessage {
    let [roll, pitch, yaw] = euler_from_quaternion(m.attitude_quaternion.map(f64::from));
    MavMessage::ATTITUDE(ATTITUDE_DATA {
        time_boot_ms: (m.time_usec / 1000) as u32,
        roll: finite32(roll),
        pitch: finite32(pitch),
        yaw: finite32(yaw),
        rollspeed: finite32(f64::from(m.rollspeed)),
        pitchspeed: finite32(f64::from(m.pitchspeed)),
        yawspeed: finite32(f64::from(m.yawspeed)),
    })
}

/// VFR_HUD from a state: airspeed |v| (no wind: the same velocity α and β come
/// from), ground speed √(vN² + vE²), alt (m), climb −vD, heading the yaw in
/// degrees 0..359, throttle 0 (the gateway drives no engine).
pub fn vfr_hud(m: &HIL_STATE_QUATERNION_DATA) -> MavMessage {
    let [vn, ve, vd] = [m.vx, m.vy, m.vz].map(|c| f64::from(c) / 100.0);
    let [_, _, yaw] = euler_from_quaternion(m.attitude_quaternion.map(f64::from));
    let heading = yaw.to_degrees().rem_euclid(360.0);
    let heading = if heading.is_finite() { (heading.round() as i16).rem_euclid(360) } else { 0 };
    MavMessage::VFR_HUD(VFR_HUD_DATA {
        airspeed: finite32((vn * vn + ve * ve + vd * vd).sqrt()),
        groundspeed: finite32((vn * vn + ve * ve).sqrt()),
        alt: m.alt as f32 / 1000.0,
        climb: finite32(-vd),
        heading,
        throttle: 0,
    })
}

/// SERVO_OUTPUT_RAW: normalised controls c ∈ [−1, 1] as PWM 1500 + 500·c µs; channels
/// beyond `controls` 0 (not driven).
pub fn servo_output_raw(time_usec: u64, controls: &[f32]) -> MavMessage {
    let mut pwm = [0u16; 16];
    for (dst, c) in pwm.iter_mut().zip(controls) {
        let c = if c.is_finite() { c.clamp(-1.0, 1.0) } else { 0.0 };
        *dst = (1500.0 + 500.0 * c).round() as u16;
    }
    MavMessage::SERVO_OUTPUT_RAW(SERVO_OUTPUT_RAW_DATA {
        time_usec: time_usec as u32,
        servo1_raw: pwm[0],
        servo2_raw: pwm[1],
        servo3_raw: pwm[2],
        servo4_raw: pwm[3],
        servo5_raw: pwm[4],
        servo6_raw: pwm[5],
        servo7_raw: pwm[6],
        servo8_raw: pwm[7],
        port: 0,
        servo9_raw: pwm[8],
        servo10_raw: pwm[9],
        servo11_raw: pwm[10],
        servo12_raw: pwm[11],
        servo13_raw: pwm[12],
        servo14_raw: pwm[13],
        servo15_raw: pwm[14],
        servo16_raw: pwm[15],
    })
}

pub fn named_float(time_boot_ms: u32, name: &str, value: f32) -> MavMessage {
    MavMessage::NAMED_VALUE_FLOAT(NAMED_VALUE_FLOAT_DATA { time_boot_ms, value, name: name.into() })
}

pub fn named_int(time_boot_ms: u32, name: &str, value: i32) -> MavMessage {
    MavMessage::NAMED_VALUE_INT(NAMED_VALUE_INT_DATA { time_boot_ms, value, name: name.into() })
}

/// AUTOPILOT_VERSION: MAVLink 2, parameters as C-cast floats (QGroundControl asks for it first).
pub fn autopilot_version(system_id: u8) -> MavMessage {
    let version = env!("CARGO_PKG_VERSION").split('.').map(|p| p.parse::<u32>().unwrap_or(0)).collect::<Vec<_>>();
    let v = |i: usize| version.get(i).copied().unwrap_or(0).min(255);
    MavMessage::AUTOPILOT_VERSION(AUTOPILOT_VERSION_DATA {
        // Every flag explicit: rust-mavlink's Default is the first flag, not empty.
        capabilities: MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
            | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MAVLINK2,
        // Release type 0xFF (official) in the low byte, as PX4 encodes it.
        flight_sw_version: (v(0) << 24) | (v(1) << 16) | (v(2) << 8) | 0xFF,
        uid: u64::from(system_id),
        ..Default::default()
    })
}

/// MAVLink FTP opcodes of the answers (a request never has them).
const FTP_ACK: u8 = 128;
const FTP_NAK: u8 = 129;
/// MAVLink FTP error: the gateway has no file system.
pub const FTP_ERR_UNKNOWN_COMMAND: u8 = 7;

/// The answer to a MAVLink FTP request: NAK, "unknown command" (the gateway
/// serves no files; ground stations then fall back to the parameter protocol
/// at once instead of after their FTP timeout). None for an answer (no loops).
pub fn ftp_nak(req: &FILE_TRANSFER_PROTOCOL_DATA, target_system: u8, target_component: u8) -> Option<MavMessage> {
    // Payload: seq u16, session, opcode, size, req_opcode, burst_complete, padding, offset u32, data.
    let p = &req.payload;
    let opcode = p[3];
    if opcode == FTP_ACK || opcode == FTP_NAK {
        return None;
    }
    let seq = u16::from_le_bytes([p[0], p[1]]).wrapping_add(1);
    let mut payload = [0u8; 251];
    payload[..2].copy_from_slice(&seq.to_le_bytes());
    payload[2] = p[2];
    payload[3] = FTP_NAK;
    payload[4] = 1;
    payload[5] = opcode;
    payload[12] = FTP_ERR_UNKNOWN_COMMAND;
    Some(MavMessage::FILE_TRANSFER_PROTOCOL(FILE_TRANSFER_PROTOCOL_DATA {
        target_network: 0,
        target_system,
        target_component,
        payload,
    }))
}

/// MISSION_COUNT 0: the gateway holds no mission (ground stations ask at connect).
pub fn mission_count_empty(target_system: u8, target_component: u8, mission_type: MavMissionType) -> MavMessage {
    MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
        count: 0,
        target_system,
        target_component,
        mission_type,
        opaque_id: 0,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Quaternion of yaw ψ, pitch θ, roll φ (ZYX), body → NED.
    fn euler(roll: f64, pitch: f64, yaw: f64) -> [f64; 4] {
        let (cr, sr) = ((roll / 2.0).cos(), (roll / 2.0).sin());
        let (cp, sp) = ((pitch / 2.0).cos(), (pitch / 2.0).sin());
        let (cy, sy) = ((yaw / 2.0).cos(), (yaw / 2.0).sin());
        [
            cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
        ]
    }

    fn body_to_ned(q: [f64; 4], v: [f64; 3]) -> [f64; 3] {
        // The inverse rotation: conjugate quaternion.
        ned_to_body([q[0], -q[1], -q[2], -q[3]], v)
    }

    fn hil(q: [f64; 4], v_ned: [f64; 3], rates: [f32; 3]) -> HIL_STATE_QUATERNION_DATA {
        HIL_STATE_QUATERNION_DATA {
            time_usec: 1,
            attitude_quaternion: q.map(|c| c as f32),
            rollspeed: rates[0],
            pitchspeed: rates[1],
            yawspeed: rates[2],
            vx: (v_ned[0] * 100.0).round() as i16,
            vy: (v_ned[1] * 100.0).round() as i16,
            vz: (v_ned[2] * 100.0).round() as i16,
            ..Default::default()
        }
    }

    #[test]
    fn identity_attitude_level_flight() {
        let m = hil([1.0, 0.0, 0.0, 0.0], [200.0, 0.0, 0.0], [0.1, -0.2, 0.05]);
        let x = state_from_hil(&m, 0.0, &StateLimits::default()).unwrap();
        assert!(x[0].abs() < 1e-9 && x[1].abs() < 1e-9);
        assert!((x[2] - 0.1f32 as f64 * DEG).abs() < 1e-9);
        assert!((x[3] + 0.2f32 as f64 * DEG).abs() < 1e-9);
        assert!((x[4] - 0.05f32 as f64 * DEG).abs() < 1e-9);
    }

    #[test]
    fn alpha_beta_recovered_under_an_arbitrary_attitude() {
        // Body velocity with α = 4°, β = −2° at 250 m/s, seen under a rolled, pitched, yawed attitude.
        let (a, b, vt) = (4f64.to_radians(), (-2f64).to_radians(), 250.0);
        let v_body = [vt * a.cos() * b.cos(), vt * b.sin(), vt * a.sin() * b.cos()];
        for (roll, pitch, yaw) in [(0.3, 0.1, 2.0), (-1.0, 0.5, -2.5), (0.0, 0.0, 0.0)] {
            let q = euler(roll, pitch, yaw);
            let m = hil(q, body_to_ned(q, v_body), [0.0; 3]);
            let x = state_from_hil(&m, 1.5, &StateLimits::default()).unwrap();
            // cm/s quantisation and f32 quaternion: a few thousandths of a degree.
            assert!((x[0] - (4.0 - 1.5)).abs() < 0.01, "alpha {} at {roll},{pitch},{yaw}", x[0]);
            assert!((x[1] + 2.0).abs() < 0.01, "beta {}", x[1]);
        }
    }

    #[test]
    fn ned_to_body_matches_a_pure_yaw() {
        let q = euler(0.0, 0.0, std::f64::consts::FRAC_PI_2);
        let v = ned_to_body(q, [0.0, 10.0, 0.0]); // flying east with heading east
        assert!((v[0] - 10.0).abs() < 1e-9 && v[1].abs() < 1e-9 && v[2].abs() < 1e-9);
    }

    #[test]
    fn bad_states_are_refused() {
        let lim = StateLimits::default();
        let good = hil([1.0, 0.0, 0.0, 0.0], [200.0, 0.0, 10.0], [0.0; 3]);
        assert!(state_from_hil(&good, 0.0, &lim).is_ok());
        let mut m = good.clone();
        m.rollspeed = f32::NAN;
        assert_eq!(state_from_hil(&m, 0.0, &lim), Err(StateError::NotFinite("rollspeed")));
        let mut m = good.clone();
        m.attitude_quaternion[2] = f32::INFINITY;
        assert!(matches!(state_from_hil(&m, 0.0, &lim), Err(StateError::NotFinite(_))));
        let mut m = good.clone();
        m.attitude_quaternion = [0.0; 4];
        assert!(matches!(state_from_hil(&m, 0.0, &lim), Err(StateError::Quaternion(_))));
        let mut m = good.clone();
        m.yawspeed = 100.0;
        assert!(matches!(state_from_hil(&m, 0.0, &lim), Err(StateError::OutOfRange("yawspeed", _))));
        let m = hil([1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0; 3]);
        assert!(matches!(state_from_hil(&m, 0.0, &lim), Err(StateError::Airspeed(_))));
        let m = hil([1.0, 0.0, 0.0, 0.0], [-200.0, 0.0, 0.0], [0.0; 3]); // flying backwards: α = 180°
        assert!(matches!(state_from_hil(&m, 0.0, &lim), Err(StateError::OutOfRange("alpha", _))));
    }

    #[test]
    fn manual_control_maps_to_references() {
        let s = RefScales::default();
        let m = MANUAL_CONTROL_DATA { x: 400, y: -1000, r: 500, ..Default::default() };
        let r = refs_from_manual(&m, &s);
        assert!((r[0] - 4.0).abs() < 1e-12 && (r[1] - 2.5).abs() < 1e-12 && (r[2] + 30.0).abs() < 1e-12);
        let m = MANUAL_CONTROL_DATA { x: 30000, y: i16::MAX, r: i16::MIN, ..Default::default() };
        let r = refs_from_manual(&m, &s);
        assert_eq!(r, [10.0, -5.0, 0.0]);
    }

    #[test]
    fn normalisation_uses_the_larger_limit() {
        assert_eq!(normalize(-55.0, -55.0, 25.0), -1.0);
        assert!((normalize(25.0, -55.0, 25.0) - 25.0 / 55.0).abs() < 1e-7);
        assert_eq!(normalize(15.0, -30.0, 30.0), 0.5);
        assert_eq!(normalize(f64::NAN, -30.0, 30.0), 0.0);
        assert_eq!(normalize(99.0, -30.0, 30.0), 1.0);
        assert_eq!(normalize(1.0, 0.0, 0.0), 0.0);
    }

    #[test]
    fn outgoing_messages_set_flags_explicitly() {
        match actuator_controls(42, &[0.5; 7]) {
            MavMessage::HIL_ACTUATOR_CONTROLS(m) => {
                assert_eq!(m.time_usec, 42);
                assert_eq!(m.flags.bits(), 1);
                assert_eq!(m.mode.bits(), 128 | 32);
                assert_eq!(&m.controls[..8], &[0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5, 0.0]);
            }
            _ => unreachable!(),
        }
        match heartbeat(false) {
            MavMessage::HEARTBEAT(h) => {
                assert_eq!(h.mavtype, MavType::MAV_TYPE_FIXED_WING);
                assert_eq!(h.base_mode.bits(), 128 | 64 | 32 | 16);
            }
            _ => unreachable!(),
        }
        match actuator_output_status(1, &[1.0, 2.0]) {
            MavMessage::ACTUATOR_OUTPUT_STATUS(a) => assert_eq!((a.active, a.actuator[1]), (3, 2.0)),
            _ => unreachable!(),
        }
        match statustext(MavSeverity::MAV_SEVERITY_INFO, &"é".repeat(40)) {
            MavMessage::STATUSTEXT(t) => assert!(t.text.to_str().is_ok()),
            _ => unreachable!(),
        }
    }

    #[test]
    fn param_names_are_read_up_to_nul() {
        assert_eq!(param_name(b"EFF_1\0\0\0\0\0\0\0\0\0\0\0"), "EFF_1");
        assert_eq!(param_name(b"ABCDEFGHIJKLMNOP"), "ABCDEFGHIJKLMNOP");
    }

    #[test]
    fn telemetry_from_a_state() {
        let (roll, pitch, yaw) = (0.3, -0.2, 2.5);
        let q = euler(roll, pitch, yaw);
        let e = euler_from_quaternion(q);
        assert!((e[0] - roll).abs() < 1e-12 && (e[1] - pitch).abs() < 1e-12 && (e[2] - yaw).abs() < 1e-12);
        let mut m = hil(q, [100.0, -50.0, 20.0], [0.1, 0.2, 0.3]);
        m.alt = 3_000_500;
        match vfr_hud(&m) {
            MavMessage::VFR_HUD(v) => {
                assert!((v.airspeed - (100f32 * 100.0 + 2500.0 + 400.0).sqrt()).abs() < 1e-3);
                assert!((v.groundspeed - 12500f32.sqrt()).abs() < 1e-3);
                assert_eq!((v.alt, v.climb, v.heading), (3000.5, -20.0, 143));
            }
            _ => unreachable!(),
        }
        m.attitude_quaternion = [f32::NAN; 4];
        match attitude(&m) {
            MavMessage::ATTITUDE(a) => assert!(a.roll == 0.0 && a.yaw == 0.0 && a.rollspeed == 0.1),
            _ => unreachable!(),
        }
        match servo_output_raw(7, &[1.0, -1.0, 0.5, f32::NAN]) {
            MavMessage::SERVO_OUTPUT_RAW(s) => {
                assert_eq!([s.servo1_raw, s.servo2_raw, s.servo3_raw, s.servo4_raw], [2000, 1000, 1750, 1500]);
                assert_eq!(s.servo5_raw, 0, "channels the gateway does not drive: 0");
            }
            _ => unreachable!(),
        }
    }
}

//! What the gateway's tests and benches send as the simulator.
#![allow(dead_code)]

use gateway::MavMessage;
use mavlink::dialects::common::HIL_STATE_QUATERNION_DATA;
use nalgebra::DVector;

/// The state a simulator sends for x = [α, β, p, q, r] (deg, deg/s) at 300 m/s, level
/// (the inverse of `mapping::state_from_hil` with no trim).
pub fn state(t: u64, x: &DVector<f64>) -> MavMessage {
    let (a, b) = (x[0].to_radians(), x[1].to_radians());
    let v = 300.0;
    MavMessage::HIL_STATE_QUATERNION(HIL_STATE_QUATERNION_DATA {
        time_usec: t,
        attitude_quaternion: [1.0, 0.0, 0.0, 0.0],
        rollspeed: x[2].to_radians() as f32,
        pitchspeed: x[3].to_radians() as f32,
        yawspeed: x[4].to_radians() as f32,
        vx: (v * a.cos() * b.cos() * 100.0).round() as i16,
        vy: (v * b.sin() * 100.0).round() as i16,
        vz: (v * a.sin() * b.cos() * 100.0).round() as i16,
        ..Default::default()
    })
}

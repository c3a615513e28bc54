//! The RFTCA MAVLink gateway: plays the autopilot's side of the PX4 simulator
//! interface (SPEC §4) and runs the core controller + allocator in lockstep.
//!
//! - [`framing`]: bytes → MAVLink frames (v1 and v2), bounded, resynchronising;
//! - [`mapping`]: pure protocol mapping (state → x, MANUAL_CONTROL → r, u → controls, messages out);
//! - [`params`]: the parameter table (EFF_i, RFTCA_RHO, CA_METHOD, REF_*);
//! - [`faults`]: MAV_CMD_INJECT_FAILURE for servos (OK, OFF, STUCK);
//! - [`core`]: the gateway's state machine, message in → routed messages out, no I/O;
//! - [`connection`]: tcpout/udpin/udpout links (the simulator's; the ground station's, non-blocking UDP);
//! - [`runner`]: the I/O loop that ties them together, lockstep first, then the ground station;
//! - [`rt`]: real-time options (bounded busy-poll, SO_BUSY_POLL, mlockall, SCHED_FIFO, affinity).

pub mod connection;
pub mod core;
pub mod faults;
pub mod framing;
pub mod mapping;
pub mod params;
pub mod rt;
pub mod runner;

pub use mavlink::dialects::common::MavMessage;

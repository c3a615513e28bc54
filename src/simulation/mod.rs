//! The native closed loop (SPEC §1, §4 `rftca simulate`): the ADMIRE plant
//! with fault injection, the paper scenario's references, and the loop that
//! ties them to the [`crate::flight_control::FlightControl`].

pub mod actuators;
pub mod closed_loop;
pub mod faults;
pub mod plant;
pub mod scenario;

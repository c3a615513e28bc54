//! RFTCA: robust fault-tolerant control allocation for over-actuated aircraft,
//! after Cui, Yang & Liu, J. Aerospace Eng. 2015 (DOI 10.1061/(ASCE)AS.1943-5525.0000528).
//!
//! Layout, following the maths:
//! - [`airframe`]: the plant matrices, surfaces, uncertainty structure (SPEC §1);
//! - [`controller`]: the virtual control law d_des = K x + Kref r (SPEC §2);
//! - [`synthesis`]: the LMI design of K (the paper's Theorem 1);
//! - [`allocation`]: one [`allocation::Allocator`] trait and one file per method (SPEC §3);
//! - [`simulation`]: the ADMIRE plant with faults, the paper's scenario, the closed loop;
//! - [`sdp`]: the thin modelling layer over clarabel used by the above.

// `macro_use`: the SIMD dispatch `avx2_twin!` in every module declared after it.
#[macro_use]
mod simd;

pub mod airframe;
pub mod allocation;
pub mod bench;
pub mod campaign;
pub mod controller;
pub mod fdi;
pub mod flight_control;
pub mod fmi;
pub mod plots;
pub mod report;
pub mod sdp;
pub mod simulation;
pub mod synthesis;

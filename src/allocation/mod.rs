//! Control allocation: one [`Allocator`] trait, one file per method (SPEC §3).
//!
//! Every allocator answers the same [`Request`] — desired moments d_des, the
//! effectiveness estimate W = diag(eff), ρ and optionally the previous command
//! for rate limits — with an [`Allocation`] whose `lambda` is always the squared
//! worst-case residual max_{‖θ‖≤ρ} ‖B(Θ)Wu − d_des‖² of the returned u, so that
//! the methods can be compared on the RFTCA criterion.

pub mod attainable;
pub mod bounds;
pub mod cgi;
pub mod lines;
pub mod pinv;
pub mod rftca;
pub mod rftca_fast;
pub mod rlsca;
pub mod sym3;
pub mod wls;
pub mod worst_case;
pub mod worst_theta;

use crate::airframe::Airframe;
use nalgebra::DVector;
use serde::{Deserialize, Serialize};
use std::fmt;
use std::str::FromStr;

pub use bounds::Bounds;

/// Outcome of one allocation (SPEC §4 `alloc_status`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Status {
    /// Solved to full accuracy.
    Optimal = 0,
    /// The solver stopped at reduced accuracy; u is inside the bounds. For `pinv`: the
    /// pseudo-inverse answer had to be clipped, so u is inside the bounds but not its
    /// method's exact or least-squares answer.
    Inaccurate = 1,
    /// The method could not answer: u is the bounded pseudo-inverse, or neutral
    /// when every surface is lost.
    Fallback = 2,
}

impl Status {
    pub fn code(self) -> i32 {
        self as i32
    }
}

/// The allocation methods (SPEC §4 numbering, used by the FMU's `allocator`;
/// codes 0–4 as in SPEC §4, the clarabel SDP route added as 5).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Method {
    /// Robust fault-tolerant CA (the paper's Theorem 3, SPEC §3), by the fast
    /// exact barrier Newton solver [`rftca_fast::RftcaFast`]: the default.
    #[default]
    Rftca = 0,
    /// Clipped pseudo-inverse.
    Pinv = 1,
    /// Cascaded generalized inverse (redistributed pseudo-inverse).
    Cgi = 2,
    /// Weighted least squares by active set (QCAT `wls_alloc`).
    Wls = 3,
    /// Robust least squares for unstructured uncertainty (SOCP).
    Rlsca = 4,
    /// RFTCA by the clarabel SDP of Theorem 3 ([`rftca::RftcaSdp`]): the reference
    /// the fast solver is certified against (CLI name `rftca-sdp`).
    #[serde(rename = "rftca-sdp")]
    RftcaSdp = 5,
}

impl Method {
    pub const ALL: [Method; 6] =
        [Method::Rftca, Method::Pinv, Method::Cgi, Method::Wls, Method::Rlsca, Method::RftcaSdp];

    pub fn name(self) -> &'static str {
        match self {
            Method::Rftca => "rftca",
            Method::Pinv => "pinv",
            Method::Cgi => "cgi",
            Method::Wls => "wls",
            Method::Rlsca => "rlsca",
            Method::RftcaSdp => "rftca-sdp",
        }
    }

    pub fn from_code(code: i64) -> Option<Self> {
        Self::ALL.into_iter().find(|m| *m as i64 == code)
    }

    /// A fresh allocator of this method for `airframe`.
    pub fn build(self, airframe: &Airframe) -> Box<dyn Allocator + Send> {
        match self {
            Method::Rftca => Box::new(rftca_fast::RftcaFast::new(airframe)),
            Method::RftcaSdp => Box::new(rftca::RftcaSdp::new(airframe)),
            Method::Pinv => Box::new(pinv::Pinv::new(airframe)),
            Method::Cgi => Box::new(cgi::Cgi::new(airframe)),
            Method::Wls => Box::new(wls::Wls::new(airframe)),
            Method::Rlsca => Box::new(rlsca::Rlsca::new(airframe)),
        }
    }
}

impl fmt::Display for Method {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Method {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        Self::ALL
            .into_iter()
            .find(|m| m.name() == s)
            .ok_or_else(|| format!("unknown method `{s}` (expected one of rftca, pinv, cgi, wls, rlsca, rftca-sdp)"))
    }
}

/// One allocation request.
#[derive(Debug, Clone)]
pub struct Request {
    /// Desired moments d_des (3).
    pub d_des: DVector<f64>,
    /// Effectiveness estimate fᵢ ∈ [0, 1] (m); W = diag(eff).
    pub eff: DVector<f64>,
    /// Uncertainty bound ρ ≥ 0.
    pub rho: f64,
    /// Previous command: when given, rate limits u_prev ± rate·Ts apply.
    pub u_prev: Option<DVector<f64>>,
}

/// Why a request was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RequestError {
    #[error("{field} has {found} entries, expected {expected}")]
    Length { field: &'static str, expected: usize, found: usize },
    #[error("{field}[{index}] = {value} is not a finite number")]
    NotFinite { field: &'static str, index: usize, value: f64 },
    #[error("eff[{index}] = {value} lies outside [0, 1]")]
    Effectiveness { index: usize, value: f64 },
    #[error("rho = {0} must be a finite number in [0, {MAX_MAGNITUDE:e}]")]
    Rho(f64),
    #[error(
        "{field}[{index}] = {value:e} is beyond ±{MAX_MAGNITUDE:e}: its squared residual would not be representable"
    )]
    Magnitude { field: &'static str, index: usize, value: f64 },
}

/// Largest |d_des| component (and |u_prev| entry, and ρ) accepted: far beyond any
/// moment the surfaces produce, and small enough that λ ≈ ‖d_des‖² + ρ²‖BⱼWu‖²
/// stays a finite f64 (beyond it ρ² overflowed and λ came out as the nominal
/// residual: found by the fuzz target allocate_lines, issue 13).
pub const MAX_MAGNITUDE: f64 = 1e100;

impl Request {
    /// Healthy request with the airframe's ρ.
    pub fn healthy(airframe: &Airframe, d_des: DVector<f64>) -> Self {
        Self { d_des, eff: DVector::from_element(airframe.n_surfaces(), 1.0), rho: airframe.rho, u_prev: None }
    }

    /// Check lengths and values against the airframe.
    pub fn validate(&self, airframe: &Airframe) -> Result<(), RequestError> {
        let m = airframe.n_surfaces();
        check_vector("d_des", &self.d_des, 3)?;
        check_vector("eff", &self.eff, m)?;
        if let Some(up) = &self.u_prev {
            check_vector("u_prev", up, m)?;
        }
        let huge = |field: &'static str, v: &DVector<f64>| match v.iter().position(|x| x.abs() > MAX_MAGNITUDE) {
            Some(index) => Err(RequestError::Magnitude { field, index, value: v[index] }),
            None => Ok(()),
        };
        huge("d_des", &self.d_des)?;
        if let Some(up) = &self.u_prev {
            huge("u_prev", up)?;
        }
        if let Some((index, &value)) = self.eff.iter().enumerate().find(|(_, f)| !(0.0..=1.0).contains(*f)) {
            return Err(RequestError::Effectiveness { index, value });
        }
        if !(self.rho.is_finite() && (0.0..=MAX_MAGNITUDE).contains(&self.rho)) {
            return Err(RequestError::Rho(self.rho));
        }
        Ok(())
    }
}

/// `v` has `expected` entries, all finite; otherwise the error naming `field`.
pub fn check_vector(field: &'static str, v: &DVector<f64>, expected: usize) -> Result<(), RequestError> {
    if v.len() != expected {
        return Err(RequestError::Length { field, expected, found: v.len() });
    }
    match v.iter().enumerate().find(|(_, x)| !x.is_finite()) {
        Some((index, &value)) => Err(RequestError::NotFinite { field, index, value }),
        None => Ok(()),
    }
}

/// The answer to a [`Request`].
#[derive(Debug, Clone, Serialize)]
pub struct Allocation {
    /// Surface command u (m), deg, inside the bounds.
    pub u: DVector<f64>,
    /// Squared worst-case residual max_{‖θ‖≤ρ} ‖B(Θ)Wu − d_des‖² of u.
    pub lambda: f64,
    pub status: Status,
    /// Solver iterations (0 for closed-form methods).
    pub iterations: u32,
    /// Wall time of the allocation, µs.
    pub solve_us: f64,
}

impl Allocation {
    /// The surfaces at neutral, λ = 0: a buffer for [`Allocator::allocate_into`].
    pub fn neutral(airframe: &Airframe) -> Self {
        Self { u: airframe.u_neutral(), lambda: 0.0, status: Status::Optimal, iterations: 0, solve_us: 0.0 }
    }
}

/// A control allocation method (PX4's `ControlAllocation` in spirit).
pub trait Allocator {
    fn method(&self) -> Method;

    /// Allocate for a request already checked with [`Request::validate`]:
    /// implementors may assume finite values of the right lengths.
    fn solve(&mut self, req: &Request, bounds: &Bounds) -> Allocation;

    /// As [`solve`](Self::solve), into a caller-owned answer whose buffers are
    /// reused (issue 12: the real-time path). Methods that can answer without a
    /// heap allocation override it; the default allocates a fresh answer.
    fn solve_into(&mut self, req: &Request, bounds: &Bounds, out: &mut Allocation) {
        *out = self.solve(req, bounds);
    }

    /// Validate, bound, allocate, time. Never panics on bad input.
    fn allocate(&mut self, airframe: &Airframe, req: &Request) -> Result<Allocation, RequestError> {
        req.validate(airframe)?; // before the bounds index eff and u_prev
        let mut bounds = Bounds::new(airframe, req);
        let mut out = Allocation::neutral(airframe);
        self.allocate_into(airframe, req, &mut bounds, &mut out)?;
        Ok(out)
    }

    /// As [`allocate`](Self::allocate) with the bounds and the answer updated in
    /// place: with buffers of the airframe's sizes and a method that overrides
    /// [`solve_into`](Self::solve_into), no heap allocation (`tests/allocation_free.rs`).
    fn allocate_into(
        &mut self,
        airframe: &Airframe,
        req: &Request,
        bounds: &mut Bounds,
        out: &mut Allocation,
    ) -> Result<(), RequestError> {
        req.validate(airframe)?;
        let t0 = std::time::Instant::now();
        bounds.update(airframe, req);
        if bounds.all_lost() {
            // Nothing can produce a moment: a defined degraded answer.
            if out.u.len() == bounds.hold.len() {
                out.u.copy_from(&bounds.hold);
            } else {
                out.u = bounds.hold.clone();
            }
            out.lambda = worst_case::squared_residual(airframe, &req.eff, req.rho, &out.u, &req.d_des);
            out.status = Status::Fallback;
            out.iterations = 0;
        } else {
            self.solve_into(req, bounds, out);
        }
        out.solve_us = t0.elapsed().as_secs_f64() * 1e6;
        Ok(())
    }
}

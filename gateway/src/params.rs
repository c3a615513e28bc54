//! The gateway's parameters (SPEC §4): EFF_1..EFF_7 (effectiveness estimate),
//! RFTCA_RHO, CA_METHOD (the FMU's `allocator` numbering) and the reference
//! scales REF_ALPHA_MAX, REF_P_MAX, REF_BETA_MAX. All are reported as REAL32;
//! CA_METHOD holds an integral value. Out-of-range values are refused and the
//! old value kept. Issue 11: FDI (1 on-board fault detection, the default; 0
//! off) and the read-only estimates EFF_HAT_1..EFF_HAT_7. An EFF_i that has
//! been set is "told" and overrides the estimate for that surface.

use crate::mapping::{N_SURFACES, RefScales};
use rftca::allocation::Method;

pub const NAMES: [&str; 20] = [
    "EFF_1",
    "EFF_2",
    "EFF_3",
    "EFF_4",
    "EFF_5",
    "EFF_6",
    "EFF_7",
    "RFTCA_RHO",
    "CA_METHOD",
    "REF_ALPHA_MAX",
    "REF_P_MAX",
    "REF_BETA_MAX",
    "FDI",
    "EFF_HAT_1",
    "EFF_HAT_2",
    "EFF_HAT_3",
    "EFF_HAT_4",
    "EFF_HAT_5",
    "EFF_HAT_6",
    "EFF_HAT_7",
];

/// Index of EFF_HAT_1.
pub const EFF_HAT_0: usize = 13;

/// Accepted ranges (inclusive).
pub const RHO_MAX: f64 = 1.0;
pub const REF_ALPHA_RANGE: (f64, f64) = (0.1, 30.0);
pub const REF_P_RANGE: (f64, f64) = (0.1, 200.0);
pub const REF_BETA_RANGE: (f64, f64) = (0.1, 20.0);

#[derive(Debug, Clone, PartialEq)]
pub struct Params {
    pub eff: [f64; N_SURFACES],
    pub rho: f64,
    pub method: Method,
    pub scales: RefScales,
    /// EFF_i was set (by PARAM_SET): the told value overrides the estimate.
    pub told: [bool; N_SURFACES],
    /// On-board fault detection on (FDI = 1).
    pub fdi: bool,
    /// The estimates, mirrored from the estimator each state (read-only).
    pub eff_hat: [f64; N_SURFACES],
}

#[derive(Debug, Clone, PartialEq)]
pub enum ParamError {
    Unknown(String),
    OutOfRange { name: &'static str, value: f64, range: String },
}

impl std::fmt::Display for ParamError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ParamError::Unknown(n) => write!(f, "unknown parameter {n:?}"),
            ParamError::OutOfRange { name, value, range } => write!(f, "{name}={value} refused, range {range}"),
        }
    }
}

/// A PARAM_SET value as sent: the float and the declared type. Integer types
/// may arrive cast (2.0) or byte-wise (the bits of 2i32, as PX4's ground
/// stations send them); both are understood.
pub fn decode_value(value: f32, int_type: bool) -> f64 {
    if int_type && value.fract() != 0.0 {
        let bits = value.to_bits() as i32;
        if (-1_000_000..=1_000_000).contains(&bits) {
            return f64::from(bits);
        }
    }
    f64::from(value)
}

impl Params {
    pub fn new(rho: f64, method: Method, scales: RefScales) -> Self {
        Self {
            eff: [1.0; N_SURFACES],
            rho,
            method,
            scales,
            told: [false; N_SURFACES],
            fdi: true,
            eff_hat: [1.0; N_SURFACES],
        }
    }

    pub fn count(&self) -> usize {
        NAMES.len()
    }

    pub fn index_of(name: &str) -> Option<usize> {
        NAMES.iter().position(|n| *n == name)
    }

    /// Value of parameter `index` (None past the end).
    pub fn get(&self, index: usize) -> Option<f64> {
        Some(match index {
            0..=6 => self.eff[index],
            7 => self.rho,
            8 => self.method as i64 as f64,
            9 => self.scales.alpha,
            10 => self.scales.p,
            11 => self.scales.beta,
            12 => f64::from(u8::from(self.fdi)),
            13..=19 => self.eff_hat[index - EFF_HAT_0],
            _ => return None,
        })
    }

    /// Set parameter `name` to `value`; returns its index. On error nothing changes.
    pub fn set(&mut self, name: &str, value: f64) -> Result<usize, ParamError> {
        let index = Self::index_of(name).ok_or_else(|| ParamError::Unknown(name.to_string()))?;
        let pname = NAMES[index];
        let refuse = |range: &str| ParamError::OutOfRange { name: pname, value, range: range.to_string() };
        let within = |(lo, hi): (f64, f64)| value.is_finite() && value >= lo && value <= hi;
        match index {
            0..=6 => {
                if !within((0.0, 1.0)) {
                    return Err(refuse("[0, 1]"));
                }
                self.eff[index] = value;
                self.told[index] = true;
            }
            7 => {
                if !within((0.0, RHO_MAX)) {
                    return Err(refuse("[0, 1]"));
                }
                self.rho = value;
            }
            8 => {
                let m = (value.is_finite() && value.fract() == 0.0).then(|| Method::from_code(value as i64)).flatten();
                match m {
                    Some(m) => self.method = m,
                    None => return Err(refuse("0 rftca, 1 pinv, 2 cgi, 3 wls, 4 rlsca, 5 rftca-sdp")),
                }
            }
            9 => {
                if !within(REF_ALPHA_RANGE) {
                    return Err(refuse("[0.1, 30] deg"));
                }
                self.scales.alpha = value;
            }
            10 => {
                if !within(REF_P_RANGE) {
                    return Err(refuse("[0.1, 200] deg/s"));
                }
                self.scales.p = value;
            }
            11 => {
                if !within(REF_BETA_RANGE) {
                    return Err(refuse("[0.1, 20] deg"));
                }
                self.scales.beta = value;
            }
            12 => {
                if value != 0.0 && value != 1.0 {
                    return Err(refuse("0 off, 1 on"));
                }
                self.fdi = value == 1.0;
            }
            _ => return Err(refuse("read-only (the on-board estimate)")),
        }
        Ok(index)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p() -> Params {
        Params::new(0.1, Method::Rftca, RefScales::default())
    }

    #[test]
    fn every_name_reads_back_what_was_set() {
        let mut ps = p();
        let values = [0.5, 0.0, 1.0, 0.25, 0.75, 0.1, 0.8, 0.2, 3.0, 12.0, 45.0, 4.0];
        for (name, v) in NAMES.iter().zip(values) {
            let i = ps.set(name, v).unwrap();
            assert_eq!(ps.get(i), Some(v), "{name}");
        }
        assert_eq!(ps.method, Method::Wls);
        assert_eq!(ps.get(NAMES.len()), None);
    }

    #[test]
    fn out_of_range_is_refused_and_the_old_value_kept() {
        let mut ps = p();
        let before = ps.clone();
        for (name, v) in [
            ("EFF_3", 1.5),
            ("EFF_3", -0.1),
            ("EFF_1", f64::NAN),
            ("RFTCA_RHO", -0.01),
            ("RFTCA_RHO", f64::INFINITY),
            ("CA_METHOD", 6.0),
            ("CA_METHOD", 1.5),
            ("CA_METHOD", -1.0),
            ("REF_ALPHA_MAX", 0.0),
            ("REF_P_MAX", 1e6),
            ("REF_BETA_MAX", -5.0),
        ] {
            assert!(matches!(ps.set(name, v), Err(ParamError::OutOfRange { .. })), "{name}={v}");
        }
        assert!(matches!(ps.set("NO_SUCH", 1.0), Err(ParamError::Unknown(_))));
        assert_eq!(ps, before);
    }

    #[test]
    fn integer_values_cast_or_bytewise() {
        assert_eq!(decode_value(2.0, true), 2.0);
        assert_eq!(decode_value(f32::from_bits(3), true), 3.0);
        assert_eq!(decode_value(0.5, false), 0.5);
        // 0.5's bit pattern is far outside any integer parameter: taken as the float.
        assert_eq!(decode_value(0.5, true), 0.5);
    }
}

//! The paper's fault cases (SPEC §1): the true effectiveness fᵢ over time.

use serde::Serialize;
use std::str::FromStr;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Default)]
pub enum FaultCase {
    #[default]
    None = 0,
    /// t > 6.5 s: δrie lost (f4 = 0), δr 20 % damaged (f7 = 0.8).
    Case1 = 1,
    /// t > 8.5 s: δloe lost (f6 = 0), δr 30 % damaged (f7 = 0.7).
    Case2 = 2,
}

impl FaultCase {
    pub fn from_code(c: i64) -> Option<Self> {
        match c {
            0 => Some(Self::None),
            1 => Some(Self::Case1),
            2 => Some(Self::Case2),
            _ => None,
        }
    }

    pub fn label(self) -> &'static str {
        match self {
            Self::None => "fault-free",
            Self::Case1 => "case 1",
            Self::Case2 => "case 2",
        }
    }

    /// Onset time (s) and the effectiveness after it; `None` for the fault-free case.
    pub fn fault(self) -> Option<(f64, [f64; 7])> {
        match self {
            Self::None => None,
            Self::Case1 => Some((6.5, [1.0, 1.0, 1.0, 0.0, 1.0, 1.0, 0.8])),
            Self::Case2 => Some((8.5, [1.0, 1.0, 1.0, 1.0, 1.0, 0.0, 0.7])),
        }
    }

    /// True effectiveness at sample k (sample time ts): healthy for k·ts ≤ onset,
    /// faulty after, decided on the integer sample index so that every
    /// implementation switches at the same step.
    pub fn effectiveness(self, k: u64, ts: f64, m: usize) -> Vec<f64> {
        let mut eff = vec![1.0; m];
        if let Some((onset, f)) = self.fault()
            && k > (onset / ts).round() as u64
        {
            for (e, v) in eff.iter_mut().zip(f) {
                *e = v;
            }
        }
        eff
    }
}

/// A single-surface fault beyond the paper's cases (issue 11's acceptance
/// tests): from sample `onset / ts` on (the same rule as
/// [`FaultCase::effectiveness`]), surface `surface` (0-based) has
/// effectiveness `eff`, and, if `stuck_at` is given, ignores its command and
/// stays at that angle (deg).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SurfaceFault {
    pub surface: usize,
    pub onset: f64,
    pub eff: f64,
    pub stuck_at: Option<f64>,
}

impl SurfaceFault {
    /// Whether the fault is active at sample k.
    pub fn active(&self, k: u64, ts: f64) -> bool {
        k > (self.onset / ts).round() as u64
    }
}

impl FromStr for FaultCase {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "none" | "0" => Ok(Self::None),
            "1" => Ok(Self::Case1),
            "2" => Ok(Self::Case2),
            _ => Err(format!("unknown fault case `{s}` (expected none, 1 or 2)")),
        }
    }
}

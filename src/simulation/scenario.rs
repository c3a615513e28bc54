//! The reference scenarios, 50 s each, the same for the fault-free run and both
//! fault cases and active across both fault onsets (6.5 s, 8.5 s):
//!
//! - **paper**: the paper does not print its references; these are trapezoidal
//!   pulses (ramps of 1 s for α and β, 0.5 s for p) of the sizes its Figs. 2–3 show;
//! - **steps** (issue 9): raw steps of α ±4 deg, β ±1.5 deg, p ±3 deg/s, and a roll
//!   manoeuvre +20 deg/s for 2 s then −20 deg/s for 2 s: what a pilot's stick gives,
//!   for the actuators' rate limits to meet;
//! - **manoeuvres** (issue 14): a sequence a pilot flies: an α doublet (±3 deg,
//!   ramps of 0.5 s), a coordinated turn (roll in at 15 deg/s for 2 s, hold,
//!   roll out at −15 deg/s for 2 s, β held at 0), a β doublet (±1.5 deg) and a
//!   roll reversal (±10 deg/s) with α held at 2 deg.

use serde::{Deserialize, Serialize};
use std::str::FromStr;

/// Which references a closed-loop run follows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Scenario {
    #[default]
    Paper,
    Steps,
    Manoeuvres,
}

impl Scenario {
    /// References [α_ref (deg), β_ref (deg), p_ref (deg/s)] at time t.
    pub fn reference(self, t: f64) -> [f64; 3] {
        match self {
            Scenario::Paper => paper_reference(t),
            Scenario::Steps => step_reference(t),
            Scenario::Manoeuvres => manoeuvre_reference(t),
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Scenario::Paper => "paper",
            Scenario::Steps => "steps",
            Scenario::Manoeuvres => "manoeuvres",
        }
    }

    /// The times at which a reference jumps (empty for the ramped paper scenario).
    pub fn step_times(self) -> &'static [f64] {
        match self {
            Scenario::Paper | Scenario::Manoeuvres => &[],
            Scenario::Steps => &STEP_TIMES,
        }
    }
}

impl FromStr for Scenario {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "paper" => Ok(Self::Paper),
            "steps" => Ok(Self::Steps),
            "manoeuvres" => Ok(Self::Manoeuvres),
            _ => Err(format!("unknown scenario `{s}` (expected paper, steps or manoeuvres)")),
        }
    }
}

/// Every jump of [`step_reference`], s.
const STEP_TIMES: [f64; 15] = [1.0, 3.0, 7.0, 9.0, 11.0, 12.0, 14.0, 20.0, 24.0, 30.0, 32.0, 38.0, 40.0, 42.0, 44.0];

/// The "steps" scenario: raw steps, [α_ref, β_ref, p_ref] at time t.
pub fn step_reference(t: f64) -> [f64; 3] {
    let on = |t0: f64, t1: f64| if t >= t0 && t < t1 { 1.0 } else { 0.0 };
    let alpha = 4.0 * on(1.0, 12.0) - 4.0 * on(24.0, 30.0);
    let beta = 1.5 * on(14.0, 20.0) - 1.5 * on(32.0, 38.0);
    let p = 3.0 * on(3.0, 7.0) - 3.0 * on(9.0, 11.0) + 20.0 * on(40.0, 42.0) - 20.0 * on(42.0, 44.0);
    [alpha, beta, p]
}

/// One trapezoidal pulse: height `h` from `t0` to `t1`, ramps of `ramp` inside.
fn pulse(t: f64, t0: f64, t1: f64, h: f64, ramp: f64) -> f64 {
    let up = (t - t0) / ramp;
    let down = (t1 - t) / ramp;
    h * up.min(down).clamp(0.0, 1.0)
}

/// References [α_ref (deg), β_ref (deg), p_ref (deg/s)] at time t.
pub fn paper_reference(t: f64) -> [f64; 3] {
    let alpha = pulse(t, 1.0, 21.0, 4.0, 1.0) + pulse(t, 30.0, 40.0, -2.0, 1.0);
    let beta = pulse(t, 12.0, 25.0, -1.0, 1.0) + pulse(t, 35.0, 45.0, 0.5, 1.0);
    let p = pulse(t, 4.0, 10.0, 3.0, 0.5) + pulse(t, 26.0, 31.0, -3.0, 0.5) + pulse(t, 42.0, 46.0, 2.0, 0.5);
    [alpha, beta, p]
}

/// The "manoeuvres" scenario: [α_ref, β_ref, p_ref] at time t (module documentation).
pub fn manoeuvre_reference(t: f64) -> [f64; 3] {
    let alpha = pulse(t, 1.0, 4.0, 3.0, 0.5) - pulse(t, 4.0, 7.0, 3.0, 0.5) + pulse(t, 34.0, 46.0, 2.0, 1.0);
    let beta = pulse(t, 24.0, 27.0, 1.5, 0.5) - pulse(t, 27.0, 30.0, 1.5, 0.5);
    let p = pulse(t, 9.0, 11.0, 15.0, 0.5) - pulse(t, 17.0, 19.0, 15.0, 0.5) + pulse(t, 36.0, 38.0, 10.0, 0.5)
        - pulse(t, 39.0, 41.0, 10.0, 0.5);
    [alpha, beta, p]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pulses_have_their_documented_shape() {
        assert_eq!(paper_reference(0.0), [0.0, 0.0, 0.0]);
        assert_eq!(paper_reference(10.0)[0], 4.0);
        assert_eq!(paper_reference(1.5)[0], 2.0);
        assert_eq!(paper_reference(7.0)[2], 3.0);
        assert_eq!(paper_reference(20.0)[1], -1.0);
        assert_eq!(paper_reference(50.0), [0.0, 0.0, 0.0]);
    }

    #[test]
    fn manoeuvres_have_their_documented_shape() {
        let r = |t: f64| Scenario::Manoeuvres.reference(t);
        assert_eq!(r(0.0), [0.0, 0.0, 0.0]);
        assert_eq!(r(2.5), [3.0, 0.0, 0.0]);
        assert_eq!(r(5.5), [-3.0, 0.0, 0.0]);
        assert_eq!(r(10.0), [0.0, 0.0, 15.0]);
        assert_eq!(r(14.0), [0.0, 0.0, 0.0]);
        assert_eq!(r(18.0), [0.0, 0.0, -15.0]);
        assert_eq!(r(25.5), [0.0, 1.5, 0.0]);
        assert_eq!(r(28.5), [0.0, -1.5, 0.0]);
        assert_eq!(r(37.0), [2.0, 0.0, 10.0]);
        assert_eq!(r(40.0), [2.0, 0.0, -10.0]);
        assert_eq!(r(50.0), [0.0, 0.0, 0.0]);
    }

    #[test]
    fn steps_jump_exactly_at_their_listed_times() {
        let r = |t: f64| Scenario::Steps.reference(t);
        assert_eq!(r(0.5), [0.0, 0.0, 0.0]);
        assert_eq!(r(5.0), [4.0, 0.0, 3.0]);
        assert_eq!(r(41.0)[2], 20.0);
        assert_eq!(r(43.0)[2], -20.0);
        assert_eq!(r(27.0)[0], -4.0);
        assert_eq!(r(35.0)[1], -1.5);
        // Every jump is listed, and nothing else moves .
        for k in 1..5000 {
            let (t0, t1) = ((k - 1) as f64 * 0.01, k as f64 * 0.01);
            let jumped = r(t0) != r(t1);
            let listed = STEP_TIMES.iter().any(|&s| s > t0 && s <= t1 + 1e-12);
            assert_eq!(jumped, listed, "t = {t1}");
        }
    }
}

//! The actuator model (SPEC §1, issue 9): ADMIRE's first-order servos with
//! rate and position limits, or the paper's ideal actuators.
//!
//! Servo state δ (one entry per surface, starting at neutral). At each sample,
//! given the command u(k):
//!
//! 1. lag: δ⁺ = a δ + (1 − a) u(k), a = exp(−ω Ts) per surface (ω the
//!    airframe's `bandwidth`, 20 rad/s for ADMIRE); without lag δ⁺ = u(k);
//! 2. rate limits: δ⁺ clamped to δ ± rate·Ts;
//! 3. position limits (always): δ⁺ clamped to [min, max].
//!
//! The plant then applies δ⁺: x(k+1) = A x(k) + Bv B(Θ) W δ⁺ + Bd w(k). With lag
//! and rate limits off, δ⁺ = clamp(u(k), min, max), the paper's ideal mode.

use crate::airframe::Airframe;
use nalgebra::DVector;
use serde::{Deserialize, Serialize};

/// Which parts of the actuator model are on. Position limits always apply.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct ActuatorModel {
    /// First-order servo lag at the airframe's bandwidth.
    pub lag: bool,
    /// Rate limits: in the plant, |δ(k+1) − δ(k)| ≤ rate·Ts; in the allocator,
    /// the window u_prev ± rate·Ts.
    pub rate_limits: bool,
}

impl ActuatorModel {
    /// A real aircraft's actuators: lag, rate and position limits (the default).
    pub const PHYSICAL: Self = Self { lag: true, rate_limits: true };
    /// The paper's ideal actuators: δ = u (position limits only).
    pub const IDEAL: Self = Self { lag: false, rate_limits: false };

    pub fn physical() -> Self {
        Self::PHYSICAL
    }

    pub fn ideal() -> Self {
        Self::IDEAL
    }

    pub fn is_ideal(&self) -> bool {
        *self == Self::IDEAL
    }
}

impl Default for ActuatorModel {
    fn default() -> Self {
        Self::PHYSICAL
    }
}

/// The servos of every surface: state δ and the per-sample update.
#[derive(Debug, Clone)]
pub struct Actuators {
    model: ActuatorModel,
    /// a = exp(−ω Ts) per surface.
    decay: DVector<f64>,
    /// rate·Ts per surface, deg.
    rate_step: DVector<f64>,
    u_min: DVector<f64>,
    u_max: DVector<f64>,
    neutral: DVector<f64>,
    delta: DVector<f64>,
    /// Surfaces that ignore their command and stay at this angle (a stuck
    /// servo, issue 11); empty: none.
    stuck: Vec<Option<f64>>,
}

impl Actuators {
    /// Servos at neutral.
    pub fn new(af: &Airframe, model: ActuatorModel) -> Self {
        let neutral = af.u_neutral();
        Self {
            model,
            decay: af.bandwidth().map(|w| (-w * af.ts).exp()),
            rate_step: af.rate() * af.ts,
            u_min: af.u_min(),
            u_max: af.u_max(),
            delta: neutral.clone(),
            neutral,
            stuck: Vec::new(),
        }
    }

    /// Stick surface `i` at `at` deg (within its limits) from the next step on,
    /// or free it (None).
    pub fn set_stuck(&mut self, i: usize, at: Option<f64>) {
        if i < self.delta.len() {
            self.stuck.resize(self.delta.len(), None);
            self.stuck[i] = at.map(|v| v.clamp(self.u_min[i], self.u_max[i]));
        }
    }

    pub fn model(&self) -> ActuatorModel {
        self.model
    }

    /// Surface positions δ now, deg.
    pub fn position(&self) -> &DVector<f64> {
        &self.delta
    }

    /// a = exp(−ω Ts) per surface.
    pub fn decay(&self) -> &DVector<f64> {
        &self.decay
    }

    /// Largest move per sample, rate·Ts per surface, deg.
    pub fn rate_step(&self) -> &DVector<f64> {
        &self.rate_step
    }

    /// Back to neutral.
    pub fn reset(&mut self) {
        self.delta.copy_from(&self.neutral);
    }

    /// One sample with command `u`: δ ← δ⁺ (module docs); returns δ⁺.
    pub fn step(&mut self, u: &DVector<f64>) -> &DVector<f64> {
        for i in 0..self.delta.len() {
            let prev = self.delta[i];
            let mut d = if self.model.lag {
                let a = self.decay[i];
                a * prev + (1.0 - a) * u[i]
            } else {
                u[i]
            };
            if self.model.rate_limits {
                d = d.clamp(prev - self.rate_step[i], prev + self.rate_step[i]);
            }
            self.delta[i] = d.clamp(self.u_min[i], self.u_max[i]);
            if let Some(Some(at)) = self.stuck.get(i) {
                self.delta[i] = *at;
            }
        }
        &self.delta
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn af() -> Airframe {
        Airframe::admire()
    }

    #[test]
    fn ideal_mode_is_the_clamped_command() {
        let af = af();
        let mut act = Actuators::new(&af, ActuatorModel::IDEAL);
        let u = DVector::from_vec(vec![10.0, -60.0, 29.0, -31.0, 0.5, 30.0, -12.25]);
        let d = act.step(&u).clone();
        assert_eq!(d.as_slice(), &[10.0, -55.0, 29.0, -30.0, 0.5, 30.0, -12.25]);
        let u2 = DVector::from_vec(vec![-10.0, 20.0, -29.0, 3.0, 0.0, -30.0, 12.0]);
        assert_eq!(act.step(&u2), &u2);
    }

    #[test]
    fn lag_alone_follows_the_closed_form() {
        // Constant command c from δ(0) = 0: δ(k) = c (1 − e^{−ω k Ts}).
        let af = af();
        let mut act = Actuators::new(&af, ActuatorModel { lag: true, rate_limits: false });
        let c = 0.3;
        let u = DVector::from_element(7, c);
        for k in 1..=200 {
            let d = act.step(&u).clone();
            let expect = c * (1.0 - (-20.0 * 0.01 * k as f64).exp());
            for v in d.iter() {
                assert!((v - expect).abs() < 1e-14, "k = {k}: {v} vs {expect}");
            }
        }
    }

    #[test]
    fn rate_clamp_engages_and_then_the_lag_takes_over() {
        // Rudder (rate 100 deg/s → 1 deg per sample), lag on, command 10 deg:
        // the unlimited lag step g·(10 − δ), g = 1 − e^{−0.2} = 0.18127, exceeds
        // 1 deg while 10 − δ > 1/g = 5.52 deg, so δ = 1, 2, 3, 4, 5 (the clamp),
        // then δ(6) = 5 + 5g = 5.9063 (clamp inactive) and the lag onwards.
        let af = af();
        let mut act = Actuators::new(&af, ActuatorModel::PHYSICAL);
        let mut u = DVector::zeros(7);
        u[6] = 10.0;
        let g = 1.0 - (-0.2f64).exp();
        let mut expect = vec![1.0, 2.0, 3.0, 4.0, 5.0];
        let mut d = 5.0;
        for _ in 0..6 {
            d += g * (10.0 - d);
            expect.push(d);
        }
        assert!((expect[5] - 5.906_346_2).abs() < 1e-6);
        for (k, e) in expect.iter().enumerate() {
            let got = act.step(&u)[6];
            assert!((got - e).abs() < 1e-12, "k = {}: {got} vs {e}", k + 1);
        }
        // Rate limits without lag: a canard (50 deg/s → 0.5 deg per sample)
        // commanded to −3 deg moves −0.5 per sample for 6 samples, then stays.
        let mut act = Actuators::new(&af, ActuatorModel { lag: false, rate_limits: true });
        let mut u = DVector::zeros(7);
        u[0] = -3.0;
        for k in 1..=8 {
            let got = act.step(&u)[0];
            let e = (-0.5 * k as f64).max(-3.0);
            assert!((got - e).abs() < 1e-12, "k = {k}: {got} vs {e}");
        }
    }

    #[test]
    fn position_clamp_applies_after_the_lag() {
        // Elevon (±30 deg, 1.5 deg per sample), no rate limits, command 300 deg:
        // δ(1) = 0.18127·300 = 54.4 → 30; then stays at 30.
        let af = af();
        let mut act = Actuators::new(&af, ActuatorModel { lag: true, rate_limits: false });
        let mut u = DVector::zeros(7);
        u[2] = 300.0;
        u[0] = -1000.0;
        assert_eq!(act.step(&u)[2], 30.0);
        assert_eq!(act.position()[0], -55.0);
        assert_eq!(act.step(&u)[2], 30.0);
        act.reset();
        assert_eq!(act.position(), &DVector::zeros(7));
    }

    #[test]
    fn bandwidth_and_rate_come_from_the_airframe() {
        let af = af();
        let act = Actuators::new(&af, ActuatorModel::default());
        assert_eq!(act.model(), ActuatorModel::PHYSICAL);
        assert!(act.decay().iter().all(|&a| (a - 0.818_730_753_077_981_9).abs() < 1e-15));
        assert_eq!(act.rate_step().as_slice(), &[0.5, 0.5, 1.5, 1.5, 1.5, 1.5, 1.0]);
    }
}

//! The discrete-time ADMIRE plant (SPEC §1):
//! x(k+1) = A x(k) + Bv B(Θ) W δ(k+1) + Bd w(k), w ~ N(0, σ²) seeded, where
//! δ(k+1) is the surface position after the actuators of
//! [`super::actuators`] have followed the command u(k) for one sample
//! (physical by default; ideal: δ(k+1) = u(k) within the position limits).

use super::actuators::{ActuatorModel, Actuators};
use crate::airframe::Airframe;
use nalgebra::{DMatrix, DVector};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

pub struct Plant {
    a: DMatrix<f64>,
    bv: DMatrix<f64>,
    bd: DMatrix<f64>,
    /// B(Θ) for the true θ.
    b_true: DMatrix<f64>,
    /// State x (deg, deg/s).
    pub x: DVector<f64>,
    /// The servos: surface positions δ, applied in the last step (neutral at start).
    pub actuators: Actuators,
    noise: Normal<f64>,
    rng: ChaCha8Rng,
}

impl Plant {
    /// Plant at x = 0 with true uncertainty θ, disturbance variance σ² and seed,
    /// and physical actuators ([`ActuatorModel::PHYSICAL`]).
    pub fn new(af: &Airframe, theta: &[f64], w_variance: f64, seed: u64) -> Result<Self, String> {
        Self::with_actuators(af, theta, w_variance, seed, ActuatorModel::PHYSICAL)
    }

    /// As [`new`](Self::new), with the given actuator model.
    pub fn with_actuators(
        af: &Airframe,
        theta: &[f64],
        w_variance: f64,
        seed: u64,
        actuators: ActuatorModel,
    ) -> Result<Self, String> {
        if theta.len() != af.b_unc.len() {
            return Err(format!("theta has {} entries, expected {}", theta.len(), af.b_unc.len()));
        }
        if !(w_variance.is_finite() && w_variance >= 0.0) {
            return Err(format!("w_variance = {w_variance} must be finite and ≥ 0"));
        }
        Ok(Self {
            a: af.a.clone(),
            bv: af.bv.clone(),
            bd: af.bd.clone(),
            b_true: af.b_theta(theta),
            x: DVector::zeros(af.n_states()),
            actuators: Actuators::new(af, actuators),
            noise: Normal::new(0.0, w_variance.sqrt()).map_err(|e| e.to_string())?,
            rng: ChaCha8Rng::seed_from_u64(seed),
        })
    }

    /// Surface positions δ now (deg).
    pub fn delta(&self) -> &DVector<f64> {
        self.actuators.position()
    }

    /// Advance one sample with command `u` and true effectiveness `eff`.
    pub fn step(&mut self, u: &DVector<f64>, eff: &DVector<f64>) {
        let delta = self.actuators.step(u);
        let w = DVector::from_fn(self.bd.ncols(), |_, _| self.noise.sample(&mut self.rng));
        self.x = &self.a * &self.x + &self.bv * (&self.b_true * eff.component_mul(delta)) + &self.bd * w;
    }
}

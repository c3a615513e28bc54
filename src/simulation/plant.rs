//! The discrete-time ADMIRE plant (SPEC §1):
//! x(k+1) = A x(k) + Bv B(Θ) W u(k) + Bd w(k), w ~ N(0, σ²) seeded,
//! with optional actuator position and rate limits on the applied u.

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
    u_min: DVector<f64>,
    u_max: DVector<f64>,
    rate_step: DVector<f64>,
    /// State x (deg, deg/s).
    pub x: DVector<f64>,
    /// Surface positions actually applied at the last step.
    pub u_applied: Option<DVector<f64>>,
    pub rate_limits: bool,
    noise: Normal<f64>,
    rng: ChaCha8Rng,
}

impl Plant {
    /// Plant at x = 0 with true uncertainty θ, disturbance variance σ² and seed.
    pub fn new(af: &Airframe, theta: &[f64], w_variance: f64, seed: u64) -> Result<Self, String> {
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
            u_min: af.u_min(),
            u_max: af.u_max(),
            rate_step: af.rate() * af.ts,
            x: DVector::zeros(af.n_states()),
            u_applied: None,
            rate_limits: false,
            noise: Normal::new(0.0, w_variance.sqrt()).map_err(|e| e.to_string())?,
            rng: ChaCha8Rng::seed_from_u64(seed),
        })
    }

    /// Advance one sample with command `u` and true effectiveness `eff`.
    pub fn step(&mut self, u: &DVector<f64>, eff: &DVector<f64>) {
        let mut ua = u.clone();
        for i in 0..ua.len() {
            let mut v = ua[i];
            if self.rate_limits
                && let Some(prev) = &self.u_applied
            {
                v = v.clamp(prev[i] - self.rate_step[i], prev[i] + self.rate_step[i]);
            }
            ua[i] = v.clamp(self.u_min[i], self.u_max[i]);
        }
        let w = DVector::from_fn(self.bd.ncols(), |_, _| self.noise.sample(&mut self.rng));
        self.x = &self.a * &self.x + &self.bv * (&self.b_true * eff.component_mul(&ua)) + &self.bd * w;
        self.u_applied = Some(ua);
    }
}

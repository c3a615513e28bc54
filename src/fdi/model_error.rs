//! Nuisance regressors for the model error of SPEC §1's linear model against a
//! rigid aircraft (issue 11): what a 6-DoF airframe adds to the moment residual
//! m̂(k) = Bv⁺ (x(k) − A x(k−1)) that is not a surface.
//!
//! The residual is extended to
//!
//!   m̂(k) = B diag(φ) δ̂(k) + B c + b(k) + Γ(ω(k−1)) ψ + v(k),
//!
//! with two nuisance parameters estimated in the same Kalman filter as [φ; c]
//! (augmented-state estimation of unknown inputs, Gustafsson 2000 §8.2; Friedland,
//! "Treatment of bias in recursive filtering", IEEE TAC 14, 1969):
//!
//! - **ψ, the gyroscopic coefficients.** Euler's equations of a rigid body,
//!   J ω̇ = M − ω × J ω (Stevens & Lewis, *Aircraft Control and Simulation*,
//!   2nd ed., eq. 1.7-7), add −J⁻¹(ω × J ω) to the angular acceleration, which a
//!   model linearised at ω = 0 does not have. With J = [[Ixx, 0, −Ixz], [0, Iyy,
//!   0], [−Ixz, 0, Izz]] (a plane of symmetry) the term is, per row, a combination
//!   of ṗ: p q, q r; q̇: p r, r² − p²; ṙ: p q, q r (Stevens & Lewis eq. 1.7-10).
//!   The six coefficients are inertia ratios such as (Iyy − Izz)/Ixx; the
//!   triangle inequality of the principal moments bounds each ratio by 1, so the
//!   prior is ψ ~ N(0, `p0_gyro` I) with p0_gyro = 1 and no random walk (inertia
//!   is constant). J itself is not needed: the loop's own rolling identifies ψ,
//!   and against SPEC's linear plant ψ converges to 0.
//! - **b, a slowly varying moment bias** (random walk, `q_bias` per sample):
//!   what remains, e.g. the dynamic pressure moving off the trim (every
//!   aerodynamic moment scales with q̄/q̄0), trim and discretisation error. It is
//!   the 3-dimensional part B c of the surface offsets that is observable, so the
//!   healthy surfaces' offsets stay pinned at 0.
//!
//! A third term is not a state: every aerodynamic moment scales with the dynamic
//! pressure q̄/q̄0, which drifts off the trim, so the nominal moment
//! m₀ = Bv⁺ (A − I) x + B δ̂ is known to a relative σₘ only (`scale_noise`, 5 %);
//! S gets σₘ² m₀ m₀ᵀ (multiplicative noise; m₀ ≈ 0 in steady flight, where the
//! surfaces balance the aircraft's own moments).
//!
//! Neither state can take a fault: b is slow against the GLR window (it follows with a
//! time constant of about Ts·√(R/q_bias) ≈ 1.5 s), and Γ ψ depends on the rates
//! quadratically, not on δ̂.

use crate::airframe::Airframe;
use nalgebra::{DMatrix, Vector3};

/// Number of nuisance parameters: b (3) and ψ (6).
pub const N_NUISANCE: usize = 9;

/// The regressor Γ(ω) of the gyroscopic coefficients, in moment units.
pub struct Gyroscopic {
    /// Columns of Bv⁺ for the p, q, r rows, times Ts and the rad → deg factor.
    cols: Option<[(usize, Vector3<f64>); 3]>,
}

impl Gyroscopic {
    /// Finds p, q, r among the airframe's states (deg/s); without them Γ = 0.
    pub fn new(af: &Airframe, bv_pinv: &DMatrix<f64>) -> Self {
        let idx = |n: &str| af.states.iter().position(|s| s == n);
        let cols = match (idx("p"), idx("q"), idx("r")) {
            (Some(p), Some(q), Some(r)) if bv_pinv.nrows() == 3 => {
                let k = af.ts * 180.0 / std::f64::consts::PI;
                let c = |j: usize| (j, Vector3::new(bv_pinv[(0, j)], bv_pinv[(1, j)], bv_pinv[(2, j)]) * k);
                Some([c(p), c(q), c(r)])
            }
            _ => None,
        };
        Self { cols }
    }

    /// Γ(ω) for the state x (deg, deg/s): six columns, in the order of ψ above.
    pub fn columns(&self, x: &[f64]) -> [Vector3<f64>; 6] {
        let Some([(ip, cp), (iq, cq), (ir, cr)]) = &self.cols else { return [Vector3::zeros(); 6] };
        let rad = std::f64::consts::PI / 180.0;
        let (p, q, r) = (x[*ip] * rad, x[*iq] * rad, x[*ir] * rad);
        [cp * (p * q), cp * (q * r), cq * (p * r), cq * (r * r - p * p), cr * (p * q), cr * (q * r)]
    }
}

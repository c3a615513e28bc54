//! The robust virtual controller (SPEC §2): d_des(k) = K x(k) + Kref r_f(k), with
//! the feed-forward Kref = [C (I − A − Bv K)⁻¹ Bv]⁻¹ of the paper's Eq. 6–7 so
//! that the tracked outputs y = C x follow constant references.
//!
//! r_f is the reference after a first-order prefilter (issue 9): a step in r
//! would otherwise reach the surfaces as a step Kref·Δr in the moment demand,
//! which no rate-limited surface can follow. With time constant τ the demand rises
//! at |Kref Δr|/τ at most; τ = 0 (or no prefilter) passes r unchanged.

use crate::airframe::Airframe;
use nalgebra::{DMatrix, DVector};

#[derive(Debug, Clone)]
pub struct VirtualController {
    /// State feedback K (3×n).
    pub k: DMatrix<f64>,
    /// Feed-forward Kref (3×p).
    pub kref: DMatrix<f64>,
    /// Prefilter time constants τ (s), one per tracked output; empty: none.
    pub prefilter_tau: Vec<f64>,
}

/// The first-order reference prefilter of each tracked output,
/// r_f(k) = a r_f(k−1) + (1 − a) r(k), a = exp(−Ts/τ) (the exact discretisation
/// of τ ṙ_f = r − r_f for r held over a sample), starting from r_f = 0: the trim.
#[derive(Debug, Clone)]
pub struct Prefilter {
    a: DVector<f64>,
    r_f: DVector<f64>,
}

impl Prefilter {
    /// Prefilter for `p` outputs with time constants `tau` (empty: pass-through).
    pub fn new(tau: &[f64], p: usize, ts: f64) -> Self {
        let a = DVector::from_fn(p, |i, _| match tau.get(i) {
            Some(&t) if t > 0.0 => (-ts / t).exp(),
            _ => 0.0,
        });
        Self { a, r_f: DVector::zeros(p) }
    }

    /// Advance one sample with reference `r`; returns r_f(k).
    pub fn update(&mut self, r: &DVector<f64>) -> &DVector<f64> {
        for i in 0..self.r_f.len() {
            self.r_f[i] = self.a[i] * self.r_f[i] + (1.0 - self.a[i]) * r[i];
        }
        &self.r_f
    }

    /// Back to the trim (r_f = 0).
    pub fn reset(&mut self) {
        self.r_f.fill(0.0);
    }
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ControllerError {
    #[error("the airframe file has no controller gains: run `rftca synthesize --write FILE` first")]
    Missing,
    #[error("K has shape {0}×{1}, expected 3×{2}")]
    Shape(usize, usize, usize),
    #[error("I − A − Bv K is singular: the closed loop has a pole at 1, so no Kref exists")]
    Singular,
    #[error("C (I − A − Bv K)⁻¹ Bv is singular: the outputs cannot all be tracked")]
    NotTrackable,
}

impl VirtualController {
    /// The controller stored in the airframe file.
    pub fn from_airframe(af: &Airframe) -> Result<Self, ControllerError> {
        match (&af.k, &af.kref) {
            (Some(k), Some(kref)) => {
                Ok(Self { k: k.clone(), kref: kref.clone(), prefilter_tau: af.prefilter_tau.clone() })
            }
            _ => Err(ControllerError::Missing),
        }
    }

    /// K with the feed-forward recomputed from the closed form (no prefilter).
    pub fn with_feedforward(af: &Airframe, k: DMatrix<f64>) -> Result<Self, ControllerError> {
        let kref = feedforward(af, &k)?;
        Ok(Self { k, kref, prefilter_tau: Vec::new() })
    }

    /// The prefilter state machine for this controller's τ at sample time `ts`.
    pub fn prefilter(&self, ts: f64) -> Prefilter {
        Prefilter::new(&self.prefilter_tau, self.kref.ncols(), ts)
    }

    /// d_des = K x + Kref r (r already filtered: see [`Prefilter`]).
    pub fn d_des(&self, x: &DVector<f64>, r: &DVector<f64>) -> DVector<f64> {
        &self.k * x + &self.kref * r
    }

    /// As [`d_des`](Self::d_des), into `out` (3): no heap allocation.
    pub fn d_des_into(&self, x: &DVector<f64>, r: &DVector<f64>, out: &mut DVector<f64>) {
        out.gemv(1.0, &self.k, x, 0.0); // β = 0: out is not read
        out.gemv(1.0, &self.kref, r, 1.0);
    }

    /// Closed-loop state matrix A + Bv K.
    pub fn closed_loop(&self, af: &Airframe) -> DMatrix<f64> {
        &af.a + &af.bv * &self.k
    }
}

/// Kref = [C (I − A − Bv K)⁻¹ Bv]⁻¹ (SPEC §2).
pub fn feedforward(af: &Airframe, k: &DMatrix<f64>) -> Result<DMatrix<f64>, ControllerError> {
    let n = af.n_states();
    if k.nrows() != 3 || k.ncols() != n {
        return Err(ControllerError::Shape(k.nrows(), k.ncols(), n));
    }
    let m = DMatrix::identity(n, n) - &af.a - &af.bv * k;
    let inv = m.try_inverse().ok_or(ControllerError::Singular)?;
    let dc = &af.c * inv * &af.bv;
    dc.try_inverse().ok_or(ControllerError::NotTrackable)
}

/// Spectral radius: the largest |eigenvalue| of a square matrix.
pub fn spectral_radius(a: &DMatrix<f64>) -> f64 {
    eigenvalues(a).iter().map(|z| z.norm()).fold(0.0, f64::max)
}

/// Eigenvalues of a real square matrix.
pub fn eigenvalues(a: &DMatrix<f64>) -> Vec<nalgebra::Complex<f64>> {
    a.complex_eigenvalues().iter().copied().collect()
}

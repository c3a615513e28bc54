//! On-board fault detection, isolation and effectiveness estimation (issue 11).
//!
//! What the flight computer has at sample k: the measured state x(k), its own
//! commands u(k−1) and the servo model, from which it predicts the surface
//! positions δ̂(k) exactly ([`Actuators`], the same code as the plant's servos;
//! the rate-limited allocation keeps the physical rate clamp idle). The model
//!
//!   x(k) − A x(k−1) = Bv B diag(φ) δ(k) + Bv B c + Bd w(k−1)
//!
//! gives the achieved moment m̂(k) = Bv⁺ (x(k) − A x(k−1)) (Bv has full column
//! rank 3) with noise g·w, g = Bv⁺ Bd, and the regression
//!
//!   m̂(k) = [B diag(δ̂(k))  B] [φ; c] + v(k),   R = σ² g gᵀ + r₀ I,
//!
//! φ the effectiveness per surface (relative to the nominal B, so it also
//! absorbs the true uncertainty 1 + θᵢ) and c a position offset per surface
//! (deg): a stuck surface is φᵢ = 0, cᵢ = its position; a lost one φᵢ = 0, cᵢ = 0.
//! r₀ is a floor for model error (the disturbance of this model enters through
//! one column only, so σ² g gᵀ alone would be singular and trust the other two
//! moment directions exactly).
//!
//! Three parts, the "adaptive filter + change detector + reset" scheme of
//! Gustafsson, *Adaptive Filtering and Change Detection* (Wiley 2000), ch. 5
//! and 9 (the filter, its innovations as residuals, a stopping rule on them and
//! a covariance reset on alarm):
//!
//! 1. **A Kalman filter on the parameters** [φ; c] with a random-walk model
//!    (Gustafsson §5.2; the random walk rather than exponential forgetting
//!    (Ljung & Söderström 1983, §5.4) so that the covariance does not wind up
//!    where the data carry no information: it grows by q per sample only). It
//!    tracks slowly (q small): it absorbs the uncertainty θ but not a fault.
//!    Offsets of healthy surfaces are pinned at 0: only their moment sum B c
//!    is observable (3 equations for 7 offsets). φ is kept in [0, 1 + ρ]
//!    (the physical range of the true effectiveness); the allocator gets it
//!    clipped to [0, 1].
//! 2. **A bank of GLR tests** (Willsky & Jones 1976; Basseville & Nikiforov,
//!    *Detection of Abrupt Changes*, 1993, §2.4 and §7.2), one per surface, on
//!    the filter's innovations e(k) (covariance S(k) = H P Hᵀ + R): hypothesis
//!    (i, τ) is "surface i changed at τ": e(k) = ρᵢ(k, τ) [a; c] + v with unknown
//!    (a, c), ρ the filter's own failure signature (`signature.rs`: at τ it is
//!    bᵢ (δ̂ᵢ(k), 1), afterwards less what the filter absorbs), τ any sample of
//!    a sliding window of N samples. The generalised likelihood ratio is
//!    the weighted LS fit's explained sum of squares, χ²(2) under no change:
//!    P(GLR > h) = exp(−h/2) in closed form. GLR and not CUSUM because the size
//!    of the change is unknown (a partial loss, a loss, a surface stuck
//!    anywhere): CUSUM needs the post-change parameter, GLR maximises over it.
//!    Isolation is the largest GLR (equal dimensions, so maximum likelihood).
//! 3. **A gate against the uncertainty**: a change is only declared a fault
//!    when the fitted effectiveness φ̂ᵢ + a, plus z of its standard deviations,
//!    is below `fault_eff` (< 1 − ρ): a 10 % effectiveness error (‖θ‖ ≤ ρ) is
//!    not a fault, however significant. On declaration the filter is reset for
//!    that surface (its φ and c freed, started at the GLR fit), and tracks it
//!    faster from then on; the allocator gets φ̂ᵢ and the moment B cᵢ of its
//!    offset (a stuck surface's moment, subtracted from d_des).
//!
//! Identifiability. One sample gives 3 equations for 7 gains, so φ is only
//! identifiable over time, with δ̂ varying in enough directions. The allocation
//! is a function of the 3 desired moments, so a closed loop that moves slowly
//! uses the surfaces in nearly fixed ratios (the symmetric pairs move
//! together): then only B diag(δ̂) φ, 3 combinations, is determined. The
//! filter then keeps its prior (healthy) in the undetermined directions: its
//! covariance says so, and the gate (which uses it) cannot declare a fault
//! there. To make every surface identifiable the [`Fdi::excitation`] adds a
//! small multisine projected on the null space of B diag(φ̂) (no moment under
//! the estimate; the servos are identical and linear, so δ keeps it), bounded
//! by the rate window. A surface's offset is never identifiable separately
//! from the others' unless it is declared (then it is the only free offset).

mod bound;
mod dense;
mod model_error;
mod signature;
#[cfg(test)]
mod signature_reference;
mod single;
mod small_spd;

use crate::airframe::Airframe;
use crate::simulation::actuators::{ActuatorModel, Actuators};
use bound::PairBound;
use model_error::{Gyroscopic, N_NUISANCE};
use nalgebra::{DMatrix, DVector, Matrix3, Matrix4, Vector3, Vector4};
use signature::Signatures;
use single::SingleFits;

/// A hypothesis's fit: the GLR statistic, the coefficients (a, c per surface)
/// and their variances.
struct Fit {
    glr: f64,
    /// The onset candidate (a slot of [`Signatures`]) the fit is for.
    slot: usize,
    coef: Vector4<f64>,
    var: Vector4<f64>,
    /// The unconstrained fit's coefficients and variances, for the gate.
    coef_free: Vector4<f64>,
    var_free: Vector4<f64>,
}

/// Tuning of the estimator and detector.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct FdiConfig {
    /// Disturbance variance σ² assumed (SPEC: 0.3).
    pub w_variance: f64,
    /// Model-error floor r₀ on the moment noise covariance (moment units²).
    pub r_floor: f64,
    /// Prior variance of each φ (the uncertainty: ρ²).
    pub p0_eff: f64,
    /// Random-walk variance of φ per sample, healthy surfaces.
    pub q_eff: f64,
    /// Random-walk variance of φ and c (deg²) per sample, declared surfaces.
    pub q_eff_faulty: f64,
    pub q_offset_faulty: f64,
    /// GLR window, samples.
    pub window: usize,
    /// GLR threshold h (χ²(2): false alarm probability exp(−h/2) per test).
    pub glr_threshold: f64,
    /// Declare a fault when the fitted effectiveness (+ z σ) is below this.
    pub fault_eff: f64,
    /// A pair of changes must explain this much more than the best single one.
    pub pair_margin: f64,
    /// z of the gate.
    pub gate_z: f64,
    /// The best hypothesis must pass for this many consecutive samples.
    pub confirm: usize,
    /// Excitation amplitude (deg per surface before projection); 0: none.
    pub excitation: f64,
    /// Random-walk variance per sample of the moment bias b (see `model_error.rs`);
    /// 0 with `p0_bias` 0: no bias state.
    pub q_bias: f64,
    /// Prior variance of each component of b.
    pub p0_bias: f64,
    /// Prior variance of each gyroscopic coefficient ψ (see `model_error.rs`);
    /// 0: not estimated.
    pub p0_gyro: f64,
    /// Variance σₘ² of the relative error of the nominal aerodynamic moment,
    /// taken as white noise (see `model_error.rs`); 0: none.
    pub scale_noise: f64,
    /// The servo model used to predict δ from the commands.
    pub actuators: ActuatorModel,
}

impl FdiConfig {
    pub fn for_airframe(af: &Airframe) -> Self {
        Self {
            w_variance: 0.3,
            r_floor: 0.02,
            p0_eff: af.rho.max(0.05).powi(2),
            q_eff: 1e-7,
            q_eff_faulty: 1e-5,
            q_offset_faulty: 1e-4,
            window: 50,
            glr_threshold: 40.0,
            fault_eff: 0.6,
            pair_margin: 30.0,
            gate_z: 3.0,
            confirm: 10,
            excitation: 0.5,
            q_bias: 1e-5,
            p0_bias: 1.0,
            p0_gyro: 1.0,
            scale_noise: 0.05 * 0.05,
            actuators: ActuatorModel::PHYSICAL,
        }
    }
}

/// A fault declaration.
#[derive(Debug, Clone, PartialEq)]
pub struct Detection {
    /// Surface index (0-based).
    pub surface: usize,
    /// Sample index of the measurement that decided it.
    pub sample: u64,
    /// Fitted effectiveness and offset (deg) at declaration.
    pub eff: f64,
    pub offset: f64,
    /// The GLR statistic.
    pub glr: f64,
}

/// The estimator and detector state. One per loop; no global state.
pub struct Fdi {
    pub cfg: FdiConfig,
    m: usize,
    b: DMatrix<f64>,
    bv_pinv: DMatrix<f64>,
    a: DMatrix<f64>,
    r: Matrix3<f64>,
    rho: f64,
    neutral: DVector<f64>,
    u_min: DVector<f64>,
    u_max: DVector<f64>,
    rate_step: DVector<f64>,
    /// Predicted servo positions.
    servo: Actuators,
    /// Position δ̂ that moved the state into the last measurement.
    delta_hat: DVector<f64>,
    /// x(k−1), valid when `has_prev`.
    x_prev: DVector<f64>,
    has_prev: bool,
    u_last: DVector<f64>,
    /// Gyroscopic regressor and its columns for the last measurement.
    gyro: Gyroscopic,
    gyro_cols: [Vector3<f64>; 6],
    scale_col: Vector3<f64>,
    /// Parameters [φ; c; b; ψ] and their covariance.
    p: DVector<f64>,
    cov: DMatrix<f64>,
    declared: Vec<bool>,
    /// The filter's failure signatures per onset candidate (the GLR bank's data).
    sig: Signatures,
    /// The bound per candidate that rules the pair hypotheses out (`bound.rs`).
    pair_bound: PairBound,
    /// The one-surface fits of every candidate, computed together (`single.rs`).
    single: SingleFits,
    /// The candidates the pair hypotheses are fitted at, this sample (capacity: all slots).
    pair_slots: Vec<usize>,
    /// A candidate's G for the correction on a declaration (`Signatures::g_of`), n × (m + 3).
    g_buf: Vec<f64>,
    /// Fit every pair at every candidate (the bound unused): for the tests' comparison.
    #[cfg(test)]
    fit_every_pair: bool,
    /// The hypothesis that passed at the last samples and for how many in a row.
    best: Option<(Set, usize)>,
    /// The best hypothesis's GLR exceeded the threshold at the last sample (gate or not).
    testing: bool,
    /// Measurements processed.
    pub samples: u64,
    /// Every declaration so far, in order.
    pub detections: Vec<Detection>,
    /// The last GLR statistic per surface.
    pub glr: Vec<f64>,
    excite_k: u64,
    /// The bank update of the last measurement is still to run ([`Fdi::finish`]).
    pending: bool,
    /// φ̂ before the last measurement's filter update, S⁻¹ and the innovation e at it:
    /// with the workspace's H and K, the bank's data for [`Fdi::finish`].
    phi_before: DVector<f64>,
    s_inv: Matrix3<f64>,
    e: Vector3<f64>,
    /// Buffers of the per-sample work, sized at construction (issue 12: no heap
    /// allocation per sample).
    ws: Workspace,
}

/// One or two surfaces: a GLR hypothesis, or the surfaces of a declaration.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Set {
    idx: [usize; 2],
    len: usize,
}

impl Set {
    fn of(idx: &[usize]) -> Self {
        let mut s = Self { idx: [0; 2], len: idx.len().min(2) };
        s.idx[..s.len].copy_from_slice(&idx[..s.len]);
        s
    }

    fn as_slice(&self) -> &[usize] {
        &self.idx[..self.len]
    }
}

/// The dynamic matrices of one sample's filter update and excitation, reused (the
/// products go through nalgebra's `mul_to`, the routine behind `*`, so the answers are
/// those of the expressions they replace). n = 2m + 9 parameters, m surfaces, ns states.
struct Workspace {
    /// A x(k−1), Bv⁺(·) (3), B δ̂ (3), x(k) − A x(k−1).
    ax: DVector<f64>,
    mk: DVector<f64>,
    b_delta: DVector<f64>,
    dx: DVector<f64>,
    y: DVector<f64>,
    /// H (3 × n), Hᵀ, H p (3), P Hᵀ (n × 3), H P Hᵀ (3 × 3).
    h: DMatrix<f64>,
    ht: DMatrix<f64>,
    pred: DVector<f64>,
    ph: DMatrix<f64>,
    hph: DMatrix<f64>,
    /// S⁻¹, the gain K (n × 3), e, K e (n), (P Hᵀ)ᵀ (3 × n).
    s_inv: DMatrix<f64>,
    k: DMatrix<f64>,
    e: DVector<f64>,
    ke: DVector<f64>,
    pht: DMatrix<f64>,
    /// Joseph's form: K S (n × 3), Kᵀ (3 × n), two n × n products.
    kr: DMatrix<f64>,
    kt: DMatrix<f64>,
    nn_a: DMatrix<f64>,
    nn_b: DMatrix<f64>,
    /// The bias's process noise projector I − Bd (BdᵀBd)⁻¹ Bdᵀ over the declared
    /// surfaces' columns Bd, and the declared set it was computed for.
    q_bias: Matrix3<f64>,
    q_for: Option<u64>,
    /// The excitation: the multisine s (m), B diag(eff) (3 × m), its transpose, M Mᵀ and
    /// its inverse (3 × 3), M s, (M Mᵀ)⁻¹ M s (3), the projection Mᵀ(…) (m), the result.
    s: DVector<f64>,
    bw: DMatrix<f64>,
    bwt: DMatrix<f64>,
    mmt: DMatrix<f64>,
    mmt_inv: DMatrix<f64>,
    bws: DVector<f64>,
    inv_bws: DVector<f64>,
    proj: DVector<f64>,
    excitation: DVector<f64>,
}

impl Workspace {
    /// The regression has 3 rows (the moments); `empty` has none.
    fn new(m: usize, ns: usize, n: usize, nm: usize) -> Self {
        Self::sized(m, ns, n, nm, 3)
    }

    /// A placeholder while the workspace is out of `Fdi` for a call: allocates nothing.
    fn empty() -> Self {
        Self::sized(0, 0, 0, 0, 0)
    }

    fn sized(m: usize, ns: usize, n: usize, nm: usize, ny: usize) -> Self {
        let z = DMatrix::zeros;
        let v = DVector::zeros;
        Self {
            ax: v(ns),
            mk: v(nm),
            b_delta: v(nm),
            dx: v(ns),
            y: v(nm),
            h: z(ny, n),
            ht: z(n, ny),
            pred: v(ny),
            ph: z(n, ny),
            hph: z(ny, ny),
            s_inv: z(ny, ny),
            k: z(n, ny),
            e: v(ny),
            ke: v(n),
            pht: z(ny, n),
            kr: z(n, ny),
            kt: z(ny, n),
            nn_a: z(n, n),
            nn_b: z(n, n),
            q_bias: Matrix3::identity(),
            q_for: None,
            s: v(m),
            bw: z(nm, m),
            bwt: z(m, nm),
            mmt: z(nm, nm),
            mmt_inv: z(nm, nm),
            bws: v(nm),
            inv_bws: v(nm),
            proj: v(m),
            excitation: v(m),
        }
    }
}

/// Tolerance on a fitted or estimated offset beyond the surface's limits, deg.
const OFFSET_MARGIN: f64 = 2.0;
/// At most this many surfaces declared at once (see `detect`).
const MAX_DECLARED: usize = 2;
/// Room for this many declarations in [`Fdi::detections`] before it grows (a push within
/// it allocates nothing; a run declares a handful).
const DETECTIONS_RESERVED: usize = 64;

/// Onset candidates of the GLR are started every this many samples: every
/// sample. A strong change (a stuck surface's GLR is 2e4) fitted from a τ even a
/// few samples off leaves a misfit larger than the gap between two near-parallel
/// hypotheses: with a candidate every 5 samples the sweep of every surface stuck
/// (tests/fdi_stuck_sweep.rs) ended with a wrong set in 12 of 42 runs, with one
/// every sample in none of 56.
const ONSET_STEP: usize = 1;

const EXCITE_HZ: [f64; 7] = [0.71, 0.93, 1.17, 1.39, 1.61, 1.87, 2.11];

impl Fdi {
    pub fn new(af: &Airframe, cfg: FdiConfig) -> Self {
        let m = af.n_surfaces();
        let bv = &af.bv;
        let bv_pinv = (bv.transpose() * bv).try_inverse().map(|i| i * bv.transpose()).unwrap_or_else(|| {
            bv.clone().pseudo_inverse(1e-15).unwrap_or_else(|_| DMatrix::zeros(bv.ncols(), bv.nrows()))
        });
        let g = &bv_pinv * &af.bd;
        let mut r = Matrix3::identity() * cfg.r_floor;
        for j in 0..g.ncols() {
            let gj = Vector3::new(g[(0, j)], g[(1, j)], g[(2, j)]);
            r += gj * gj.transpose() * cfg.w_variance;
        }
        let sig = Signatures::new(2 * m + N_NUISANCE, &af.b, cfg.window, ONSET_STEP);
        let mut s = Self {
            m,
            bv_pinv: bv_pinv.clone(),
            b: af.b.clone(),
            a: af.a.clone(),
            r,
            rho: af.rho,
            neutral: af.u_neutral(),
            u_min: af.u_min(),
            u_max: af.u_max(),
            rate_step: af.rate() * af.ts,
            servo: Actuators::new(af, cfg.actuators),
            delta_hat: af.u_neutral(),
            x_prev: DVector::zeros(af.a.nrows()),
            has_prev: false,
            u_last: af.u_neutral(),
            gyro: Gyroscopic::new(af, &bv_pinv),
            gyro_cols: [Vector3::zeros(); 6],
            scale_col: Vector3::zeros(),
            p: DVector::zeros(2 * m + N_NUISANCE),
            cov: DMatrix::zeros(2 * m + N_NUISANCE, 2 * m + N_NUISANCE),
            declared: vec![false; m],
            pair_bound: PairBound::new(m + 3, sig.slots()),
            single: SingleFits::new(sig.slots()),
            pair_slots: Vec::with_capacity(sig.slots()),
            g_buf: vec![0.0; sig.g_len()],
            sig,
            #[cfg(test)]
            fit_every_pair: false,
            best: None,
            testing: false,
            samples: 0,
            detections: Vec::with_capacity(DETECTIONS_RESERVED),
            glr: vec![0.0; m],
            excite_k: 0,
            pending: false,
            phi_before: DVector::zeros(m),
            s_inv: Matrix3::zeros(),
            e: Vector3::zeros(),
            ws: Workspace::new(m, af.a.nrows(), 2 * m + N_NUISANCE, af.b.nrows()),
            cfg,
        };
        s.restart();
        s
    }

    /// Back to the prior: every surface healthy, nothing measured.
    pub fn restart(&mut self) {
        let m = self.m;
        self.p.fill(0.0);
        self.p.rows_mut(0, m).fill(1.0);
        self.cov.fill(0.0);
        for i in 0..m {
            self.cov[(i, i)] = self.cfg.p0_eff;
        }
        for j in 0..N_NUISANCE {
            let v = if j < 3 { self.cfg.p0_bias } else { self.cfg.p0_gyro };
            self.cov[(2 * m + j, 2 * m + j)] = v;
        }
        self.declared.iter_mut().for_each(|d| *d = false);
        self.detections.clear();
        self.glr.iter_mut().for_each(|g| *g = 0.0);
        self.sig.reset();
        self.best = None;
        self.testing = false;
        self.samples = 0;
        self.pending = false;
        self.reset_link();
    }

    /// The surfaces were sent to neutral and the measurement chain restarts
    /// (the estimates are kept).
    pub fn reset_link(&mut self) {
        self.servo.reset();
        self.delta_hat.copy_from(&self.neutral);
        self.u_last.copy_from(&self.neutral);
        self.has_prev = false;
    }

    pub fn n_surfaces(&self) -> usize {
        self.m
    }

    /// The command actually sent at this sample (after any excitation,
    /// failure emulation or clamping downstream).
    pub fn commanded(&mut self, u: &DVector<f64>) {
        if u.len() == self.m && u.iter().all(|v| v.is_finite()) {
            self.u_last.copy_from(u);
        }
    }

    /// Effectiveness estimate per surface, clipped to [0, 1] (a new vector: see
    /// [`eff_hat_iter`](Self::eff_hat_iter) for the allocation-free read).
    pub fn eff_hat(&self) -> DVector<f64> {
        DVector::from_iterator(self.m, self.eff_hat_iter())
    }

    /// The values of [`eff_hat`](Self::eff_hat), surface by surface.
    pub fn eff_hat_iter(&self) -> impl ExactSizeIterator<Item = f64> + '_ {
        self.p.as_slice()[..self.m].iter().map(|v| v.clamp(0.0, 1.0))
    }

    /// The raw estimate φ̂ (in [0, 1 + ρ]).
    pub fn eff_raw(&self) -> DVector<f64> {
        self.p.rows(0, self.m).into_owned()
    }

    /// Standard deviation of φ̂ per surface (from the filter's covariance).
    pub fn eff_sigma(&self) -> DVector<f64> {
        DVector::from_fn(self.m, |i, _| self.cov[(i, i)].max(0.0).sqrt())
    }

    /// Bit i set when surface i (0-based) is declared faulty.
    pub fn fault_flags(&self) -> u32 {
        self.declared.iter().enumerate().filter(|(_, d)| **d).fold(0, |f, (i, _)| f | (1 << i))
    }

    pub fn declared(&self) -> &[bool] {
        &self.declared
    }

    /// Estimated position (deg) of a declared surface: φ̂ δ̂ + ĉ, its position
    /// in nominal-effectiveness degrees (a stuck surface's angle; ≈ 0 for a
    /// lost one, which produces no moment). None while it is healthy.
    pub fn position_estimate(&self, i: usize) -> Option<f64> {
        (i < self.m && self.declared[i]).then(|| self.p[i] * self.delta_hat[i] + self.p[self.m + i])
    }

    /// Offset ĉ (deg) per surface (0 for undeclared surfaces).
    pub fn offset(&self, i: usize) -> f64 {
        if i < self.m { self.p[self.m + i] } else { 0.0 }
    }

    /// The moment B ĉ of the declared surfaces' offsets (3).
    pub fn offset_moment(&self) -> DVector<f64> {
        let c = self.p.rows(self.m, self.m).into_owned();
        &self.b * c
    }

    /// One measurement x(k), whole: [`measure`](Self::measure) then
    /// [`finish`](Self::finish). Returns a declaration made at this sample, if any.
    pub fn observe(&mut self, x: &DVector<f64>) -> Option<Detection> {
        self.measure(x);
        self.finish()
    }

    /// The part of sample k the command needs (issue 12; Åström & Wittenmark,
    /// *Computer-Controlled Systems*, 3rd ed., §2.5, computational delay: between the
    /// measurement and the output only what the output needs): the filter's update with
    /// y(k), so that [`eff_hat_iter`](Self::eff_hat_iter) and [`offset`](Self::offset)
    /// hold the estimates after x(k) under the declarations made so far. The GLR bank's
    /// update for x(k) waits for [`finish`](Self::finish), its declarations take effect
    /// at the next sample; a bank update still pending from the last sample runs first,
    /// so nothing is lost when `finish` is not called. Uses x(k−1) and the last command.
    /// True when a bank update is now pending.
    pub fn measure(&mut self, x: &DVector<f64>) -> bool {
        self.finish();
        if x.len() != self.a.nrows() || !x.iter().all(|v| v.is_finite()) {
            // A refused measurement breaks the chain of differences.
            self.has_prev = false;
            return false;
        }
        // δ̂(k): the servo after u(k−1).
        self.delta_hat.copy_from(self.servo.step(&self.u_last));
        if !std::mem::replace(&mut self.has_prev, true) {
            self.x_prev.copy_from(x);
            return false;
        }
        let (xp, w) = (&self.x_prev, &mut self.ws);
        self.gyro_cols = self.gyro.columns(xp.as_slice());
        // The nominal aerodynamic moment m₀ = Bv⁺ (A − I) x(k−1) + B δ̂(k).
        self.a.mul_to(xp, &mut w.ax);
        w.dx.copy_from(x);
        w.dx -= &w.ax; // x(k) − A x(k−1)
        w.ax -= xp; // (A − I) x(k−1)
        self.bv_pinv.mul_to(&w.ax, &mut w.mk);
        self.b.mul_to(&self.delta_hat, &mut w.b_delta);
        w.mk += &w.b_delta;
        self.scale_col = Vector3::new(w.mk[0], w.mk[1], w.mk[2]);
        self.bv_pinv.mul_to(&w.dx, &mut w.y);
        let y = Vector3::new(w.y[0], w.y[1], w.y[2]);
        self.x_prev.copy_from(x);
        self.samples += 1;
        self.pending = self.update(&y).is_some();
        self.pending
    }

    /// The GLR bank's update for the last [`measure`](Self::measure)d sample: the
    /// signatures of its filter update, the GLR statistics, the declarations (with the
    /// correction Δp = G θ̂ and the covariance reset), which the next measurement's
    /// filter update starts from. Nothing when none is pending. Returns a declaration
    /// made, if any.
    pub fn finish(&mut self) -> Option<Detection> {
        if !std::mem::replace(&mut self.pending, false) {
            return None;
        }
        self.sig.push(&self.ws.h, &self.ws.k, &self.s_inv, &self.e, &self.phi_before);
        self.detect()
    }

    /// A bank update is pending: [`measure`](Self::measure) ran, [`finish`](Self::finish)
    /// not yet.
    pub fn pending(&self) -> bool {
        self.pending
    }

    /// The regressor H (3 × n) of [φ; c; b; ψ], into `h`.
    fn regressor(&self, h: &mut DMatrix<f64>) {
        let m = self.m;
        h.fill(0.0);
        for i in 0..m {
            for r in 0..3 {
                h[(r, i)] = self.b[(r, i)] * self.delta_hat[i];
                if self.declared[i] {
                    h[(r, m + i)] = self.b[(r, i)];
                }
            }
        }
        // The nuisance parameters (model_error): the bias b, then Γ(ω) ψ.
        for r in 0..3 {
            h[(r, 2 * m + r)] = 1.0;
            for (j, c) in self.gyro_cols.iter().enumerate() {
                h[(r, 2 * m + 3 + j)] = c[r];
            }
        }
    }

    /// The bias's process noise shape I − Bd (BdᵀBd)⁻¹ Bdᵀ, Bd the declared surfaces'
    /// columns of B (at most [`MAX_DECLARED`]), recomputed when the declared set changes.
    fn bias_noise_shape(&mut self) -> Matrix3<f64> {
        let key = self.declared_mask();
        if key.is_none() || self.ws.q_for != key {
            let col = |i: usize| Vector3::new(self.b[(0, i)], self.b[(1, i)], self.b[(2, i)]);
            let mut cols = [Vector3::zeros(); 3];
            let mut k = 0;
            for i in (0..self.m).filter(|&i| self.declared[i]) {
                if k < 3 {
                    cols[k] = col(i);
                }
                k += 1;
            }
            let mut q = Matrix3::identity();
            match k {
                0 => {}
                1 => {
                    let bm = nalgebra::Matrix3x1::from_columns(&cols[..1]);
                    if let Some(gi) = (bm.transpose() * bm).try_inverse() {
                        q -= bm * gi * bm.transpose();
                    }
                }
                2 => {
                    let bm = nalgebra::Matrix3x2::from_columns(&cols[..2]);
                    if let Some(gi) = (bm.transpose() * bm).try_inverse() {
                        q -= bm * gi * bm.transpose();
                    }
                }
                3 => {
                    let bm = Matrix3::from_columns(&cols);
                    if let Some(gi) = (bm.transpose() * bm).try_inverse() {
                        q -= bm * gi * bm.transpose();
                    }
                }
                // More columns than moments: BdᵀBd is singular (and `detect` never
                // declares more than MAX_DECLARED).
                _ => {}
            }
            self.ws.q_bias = q;
            self.ws.q_for = key;
        }
        self.ws.q_bias
    }

    /// The declared set as a bit mask; None past 64 surfaces (then nothing is cached).
    fn declared_mask(&self) -> Option<u64> {
        (self.m <= 64).then(|| self.declared.iter().enumerate().filter(|(_, d)| **d).fold(0, |f, (i, _)| f | (1 << i)))
    }

    avx2_twin! {
        /// The filter's prediction and measurement update with y (and the clamps after it);
        /// None when S is singular (then no bank update either). On the state → command
        /// path with FDI on: an AVX2 build for the dense products (`dense.rs`), the same bits.
        fn update / update_avx2 => update_body(&mut self, y: &Vector3<f64>) -> Option<()>;
    }

    /// [`update`](Self::update)'s body.
    #[inline(always)]
    fn update_body(&mut self, y: &Vector3<f64>) -> Option<()> {
        let m = self.m;
        let n = self.p.len();
        // While a change is under test (the best hypothesis passed the threshold at
        // the last sample, gate or not) the bias is frozen, so that it does not absorb
        // the change being tested: a constant moment is what separates c from b only
        // while b does not follow it.
        let frozen = self.best.is_some() || self.testing;
        if !frozen {
            // A declared surface's free offset cᵢ and b are not separately observable
            // along bᵢ: no random walk of b there (process noise in an unobservable
            // direction would let the split drift), so cᵢ keeps the fault's moment.
            let q = self.bias_noise_shape();
            for r in 0..3 {
                for c in 0..3 {
                    self.cov[(2 * m + r, 2 * m + c)] += self.cfg.q_bias * q[(r, c)];
                }
            }
        }

        // Predict: random walk.
        for i in 0..m {
            if self.declared[i] {
                self.cov[(i, i)] += self.cfg.q_eff_faulty;
                self.cov[(m + i, m + i)] += self.cfg.q_offset_faulty;
            } else {
                self.cov[(i, i)] += self.cfg.q_eff;
            }

            // Covariance bound: never more uncertain than the prior range.
            let cap = if self.declared[i] { 1.0 } else { self.cfg.p0_eff };
            if self.cov[(i, i)] > cap {
                let s = (cap / self.cov[(i, i)]).sqrt();
                for j in 0..n {
                    self.cov[(i, j)] *= s;
                    self.cov[(j, i)] *= s;
                }
            }
        }
        let mut w = std::mem::replace(&mut self.ws, Workspace::empty());
        let s_inv = self.filter_update(&mut w, y, frozen);
        self.ws = w;
        s_inv?;
        for i in 0..m {
            self.p[i] = self.p[i].clamp(0.0, 1.0 + self.rho);
            // Plausibility: a surface's offset (its stuck position) lies within its limits.
            self.p[m + i] = self.p[m + i].clamp(self.u_min[i] - OFFSET_MARGIN, self.u_max[i] + OFFSET_MARGIN);
            // A declared surface that the data show healthy again (a wrong
            // isolation, or a recovery) is undeclared: its offset pinned at 0.
            if self.declared[i]
                && self.p[i] >= 1.0 - self.rho
                && self.p[m + i].abs() < 1.0
                && self.cov[(i, i)].sqrt() < self.rho / 2.0
            {
                self.declared[i] = false;
                self.p[i] = self.p[i].min(1.0);
                self.cov[(i, i)] = self.cov[(i, i)].min(self.cfg.p0_eff);
            }
            if !self.declared[i] {
                self.p[m + i] = 0.0;
                // Row and column m + i of P (column-major: the column is contiguous).
                let c = self.cov.as_mut_slice();
                c[(m + i) * n..(m + i + 1) * n].fill(0.0);
                c.iter_mut().skip(m + i).step_by(n).for_each(|v| *v = 0.0);
            }
        }
        Some(())
    }

    /// The Kalman filter's measurement update with y, in the workspace `w` (taken out of
    /// `self` for the call): the innovation e, S = H P Hᵀ + R + σₘ² m₀ m₀ᵀ, then P
    /// (Joseph's form with the bias gain zeroed while `frozen`) and p; S⁻¹, e and φ̂
    /// before the update are kept for the bank ([`Fdi::finish`], with H and K left in
    /// `w`). None, and nothing updated, when S is singular.
    #[inline(always)]
    fn filter_update(&mut self, w: &mut Workspace, y: &Vector3<f64>, frozen: bool) -> Option<()> {
        let m = self.m;
        let n = self.cov.nrows();
        self.regressor(&mut w.h);
        dense::mul_to(w.h.as_slice(), 3, n, self.p.as_slice(), 1, w.pred.as_mut_slice());
        let e = y - Vector3::new(w.pred[0], w.pred[1], w.pred[2]);
        w.h.transpose_to(&mut w.ht);
        dense::mul_to(self.cov.as_slice(), n, n, w.ht.as_slice(), 3, w.ph.as_mut_slice()); // P Hᵀ, n × 3
        dense::mul_to(w.h.as_slice(), 3, n, w.ph.as_slice(), 3, w.hph.as_mut_slice());
        let hph = Matrix3::from_fn(|r, c| w.hph[(r, c)]);
        // Multiplicative model error (model_error): m₀ is known to a relative σₘ only.
        let s = hph + self.r + self.scale_col * self.scale_col.transpose() * self.cfg.scale_noise;
        let s_inv = s.try_inverse()?;
        // Update.
        w.s_inv.copy_from(&s_inv);
        dense::mul_to(w.ph.as_slice(), n, 3, w.s_inv.as_slice(), 3, w.k.as_mut_slice()); // K, n × 3
        w.e.copy_from(&e);
        if frozen {
            // A suboptimal gain: no bias update.
            w.k.rows_mut(2 * m, 3).fill(0.0);
            // Joseph's form keeps P the covariance of a suboptimal gain:
            // P ← (I − KH) P (I − KH)ᵀ + K R Kᵀ = P − K H P − P Hᵀ Kᵀ + K S Kᵀ
            // (S = H P Hᵀ + R, P symmetric): rank-3 products, no n × n × n one.
            w.ph.transpose_to(&mut w.pht);
            dense::mul_to(w.k.as_slice(), n, 3, w.pht.as_slice(), n, w.nn_a.as_mut_slice()); // K H P
            self.cov -= &w.nn_a;
            w.nn_a.transpose_to(&mut w.nn_b);
            self.cov -= &w.nn_b;
            w.s_inv.copy_from(&s); // S, into the 3 × 3 buffer
            dense::mul_to(w.k.as_slice(), n, 3, w.s_inv.as_slice(), 3, w.kr.as_mut_slice());
            w.k.transpose_to(&mut w.kt);
            dense::mul_to(w.kr.as_slice(), n, 3, w.kt.as_slice(), n, w.nn_a.as_mut_slice());
            self.cov += &w.nn_a;
        } else {
            // P ← P − K H P, with K H P = K (P Hᵀ)ᵀ formed entry by entry.
            dense::sub_mul_tr(&mut self.cov, &w.k, &w.ph);
        }
        // The GLR bank's data for this sample (the signatures under the gain used), for
        // `finish`: H and K stay in `w` until the next update.
        self.phi_before.copy_from(&self.p.rows(0, m));
        self.s_inv = s_inv;
        self.e = e;
        dense::mul_to(w.k.as_slice(), n, 3, w.e.as_slice(), 1, w.ke.as_mut_slice());
        self.p += &w.ke;
        // Symmetric again: (P + Pᵀ)/2, in place (column-major: (r, c) at r + c n).
        let p = self.cov.as_mut_slice();
        for c in 0..n {
            for r in 0..c {
                let v = (p[r + c * n] + p[c + r * n]) * 0.5;
                p[r + c * n] = v;
                p[c + r * n] = v;
            }
        }
        Some(())
    }

    /// The GLR fit of the hypothesis "the surfaces in `set` (one or two)
    /// changed at τ": e(k) = Σᵢ ρᵢ(k, τ) [aᵢ; cᵢ] + v(k), with ρ the filter's own
    /// failure signature ([`signature`]), maximised over the onset candidates τ
    /// of the window that have at least N/5 samples (Willsky & Jones's
    /// GLR: samples before τ are H0 under both hypotheses, so fits of different τ
    /// compare), with (a, c) constrained to the physical range (see
    /// `fit_constrained`). χ²(2·|set|) under no change. Only the candidates in `slots`
    /// (ascending, each followed with at least N/5 samples: the callers filter them) are
    /// fitted (the pairs' bound leaves some out, `bound.rs`).
    fn fit(&self, set: &[usize], slots: impl Iterator<Item = usize>) -> Option<Fit> {
        let dim = 2 * set.len();
        if dim == 0 || dim > 4 {
            return None;
        }
        // The best candidate's fit, with its N, g and φ⁰ for the variances.
        type Best = (Fit, Matrix4<f64>, Vector4<f64>, [f64; 2]);
        let mut best: Option<Best> = None;
        for slot in slots {
            debug_assert!(self.sig.has(slot, self.min_len()), "candidate {slot} not to be fitted");
            let (phi0, n, g) = self.normal_equations(set, slot);
            if let Some(f) = self.fit_constrained(set, &phi0, &n, &g, false)
                && best.as_ref().is_none_or(|b| f.glr > b.0.glr)
            {
                best = Some((Fit { slot, ..f }, n, g, phi0));
            }
        }
        // The best fit again, with its variances.
        let (f, n, g, phi0) = best?;
        self.fit_constrained(set, &phi0, &n, &g, true).map(|v| Fit { slot: f.slot, ..v })
    }

    /// [`fit`](Self::fit) of the one surface `i` (no candidate skipped), the candidates'
    /// GLRs computed together (`single.rs`; the same numbers and the same choice), the best
    /// refitted with its variances as `fit` does.
    fn fit_single(&mut self, i: usize) -> Option<Fit> {
        let min_len = self.min_len();
        self.single.compute(&self.sig, i, min_len, 1.0 + self.rho);
        let slot = self.single.best()?;
        let (phi0, n, g) = self.normal_equations(&[i], slot);
        self.fit_constrained(&[i], &phi0, &n, &g, true).map(|v| Fit { slot, ..v })
    }

    /// The fewest samples since τ a candidate is fitted with: N/5.
    fn min_len(&self) -> usize {
        (self.cfg.window / 5).max(1)
    }

    /// φ⁰, N and g of the hypothesis `set` (one or two surfaces, columns (aᵢ, cᵢ) of the
    /// k-th at 2k, 2k + 1) at candidate `slot`; zero beyond 2·|set|.
    fn normal_equations(&self, set: &[usize], slot: usize) -> ([f64; 2], Matrix4<f64>, Vector4<f64>) {
        let mut cols = [0usize; 4];
        let mut phi0 = [0.0; 2];
        for (k, &i) in set.iter().enumerate() {
            cols[2 * k] = 2 * i;
            cols[2 * k + 1] = 2 * i + 1;
            phi0[k] = self.sig.phi0(slot, i);
        }
        let cols = &cols[..2 * set.len()];
        let mut n: Matrix4<f64> = Matrix4::zeros();
        let mut g: Vector4<f64> = Vector4::zeros();
        for (r, &cr) in cols.iter().enumerate() {
            g[r] = self.sig.rhs(slot, cr);
            // Symmetric (the same number either way): the upper triangle, mirrored.
            for (c, &cc) in cols.iter().enumerate().skip(r) {
                n[(r, c)] = self.sig.gram(slot, cr, cc);
                n[(c, r)] = n[(r, c)];
            }
        }
        (phi0, n, g)
    }

    /// The constrained maximum of the log likelihood ratio 2 θᵀg − θᵀNθ: the
    /// effectiveness φᵢ⁰ + aᵢ (φ⁰ = φ̂ at the onset, per surface of the set) lies in its physical range [0, 1 + ρ]. A quadratic's
    /// maximum over that box, when the free one is outside, lies on its boundary:
    /// an active set fixes those a there and maximises over the rest (at most
    /// |set| rounds). Without it a change confounded with a ramp of δ̂ (a and c
    /// nearly collinear in a short window) fitted, against JSBSim, as eff −1.6
    /// with a stuck position of 12 deg for a lost surface.
    /// The variances are computed only `with_var` (the gate needs them for the best fit
    /// alone; θ is the same either way).
    fn fit_constrained(
        &self,
        set: &[usize],
        phi0: &[f64; 2],
        n: &Matrix4<f64>,
        g: &Vector4<f64>,
        with_var: bool,
    ) -> Option<Fit> {
        let dim = 2 * set.len();
        // The coefficients fixed at a bound: at most one per surface of the set.
        let mut fixed = [(0usize, 0.0f64); 2];
        let mut n_fixed = 0;
        let solve = |fixed: &[(usize, f64)]| small_spd::solve_fixed(n, g, dim, fixed, with_var);
        let (mut theta, mut var) = solve(&fixed[..0])?;
        let (coef_free, var_free) = (theta, var);
        for _ in 0..set.len() {
            let before = n_fixed;
            for (k, _) in set.iter().enumerate().take(2) {
                if fixed[..before].iter().any(|f| f.0 == 2 * k) {
                    continue;
                }
                let eff = phi0[k] + theta[2 * k];
                let lim = eff.clamp(0.0, 1.0 + self.rho);
                if lim != eff {
                    fixed[n_fixed] = (2 * k, lim - phi0[k]);
                    n_fixed += 1;
                }
            }
            if n_fixed == before {
                break;
            }
            (theta, var) = solve(&fixed[..n_fixed])?;
        }
        let glr = 2.0 * theta.dot(g) - (theta.transpose() * n * theta)[0];
        Some(Fit { glr, slot: 0, coef: theta, var, coef_free, var_free })
    }

    fn detect(&mut self) -> Option<Detection> {
        let m = self.m;
        let n = self.p.len();
        if self.sig.count() < self.cfg.window.max(1) {
            return None;
        }
        let mut single: Option<(Set, Fit)> = None;
        for i in 0..m {
            if self.declared[i] {
                continue;
            }
            let Some(f) = self.fit_single(i) else { continue };
            self.glr[i] = f.glr;
            if single.as_ref().is_none_or(|b| f.glr > b.1.glr) {
                single = Some((Set::of(&[i]), f));
            }
        }
        let free = |i: usize| !self.declared[i];
        let (mut set, mut fit) = single?;
        // Two simultaneous changes (a loss and a damaged rudder, say) only when
        // they explain clearly more than the best single one: more than t (the best
        // fit's GLR only grows below), which no pair reaches at a candidate whose bound
        // is at most t (`bound.rs`).
        let t = fit.glr + self.cfg.pair_margin;
        let n_free = (0..m).filter(|&i| free(i)).count();
        let bounded = (2..=61).contains(&n_free);
        if bounded {
            // The free surfaces' effectiveness columns and the three q columns.
            let mut cols = [0usize; 64];
            let mut nc = 0;
            for i in (0..m).filter(|&i| free(i)) {
                cols[nc] = i;
                nc += 1;
            }
            for q in 0..3 {
                cols[nc] = m + q;
                nc += 1;
            }
            self.pair_bound.compute(&self.sig, &cols[..nc]);
        }
        #[cfg(test)]
        let every = self.fit_every_pair;
        #[cfg(not(test))]
        let every = false;
        let skip = |s: usize| !every && bounded && self.pair_bound.ub[s] <= t;
        // The candidates left to the pairs, found once for all of them (none: no pair fitted).
        let min_len = self.min_len();
        self.pair_slots.clear();
        self.pair_slots.extend((0..self.sig.slots()).filter(|&s| self.sig.has(s, min_len) && !skip(s)));
        for i in (0..m).filter(|&i| free(i) && !self.pair_slots.is_empty()) {
            for j in (i + 1..m).filter(|&j| free(j)) {
                if let Some(f) = self.fit(&[i, j], self.pair_slots.iter().copied())
                    && f.glr > fit.glr + self.cfg.pair_margin
                    && (set.len == 1 || f.glr > fit.glr)
                {
                    set = Set::of(&[i, j]);
                    fit = f;
                }
            }
        }
        self.testing = fit.glr > self.cfg.glr_threshold;
        // The surfaces of the set that pass the gate: (i, eff, c, var a, var c).
        // The gate is on the unconstrained fit: an effectiveness fixed on its bound 0
        // has variance 0, and so a weak hypothesis (GLR 59, fitted below 0) passed
        // the gate on the linear model, declaring a healthy rudder 30 s after
        // another surface stuck. The free fit's upper bound is the tail of the
        // posterior that the bound truncates.
        let mut pass = [(0usize, 0.0f64, 0.0f64, 0.0f64, 0.0f64); 2];
        let mut n_pass = 0;
        for (k, &i) in set.as_slice().iter().enumerate() {
            let phi0 = self.sig.phi0(fit.slot, i);
            let cand = (i, phi0 + fit.coef[2 * k], fit.coef[2 * k + 1], fit.var[2 * k], fit.var[2 * k + 1]);
            let (_, _, c, _, _) = cand;
            let (eff_free, va_free) = (phi0 + fit.coef_free[2 * k], fit.var_free[2 * k]);
            // Plausibility: a fitted position outside the surface's limits is model error.
            if eff_free + self.cfg.gate_z * va_free.max(0.0).sqrt() < self.cfg.fault_eff
                && c >= self.u_min[i] - OFFSET_MARGIN
                && c <= self.u_max[i] + OFFSET_MARGIN
            {
                pass[n_pass] = cand;
                n_pass += 1;
            }
        }
        let pass = &pass[..n_pass];
        // Plausibility: more than MAX_DECLARED surfaces failed at once is far likelier
        // to be model error (an unmodelled coupling) than a real multiple failure, and
        // declaring them would cascade: the allocation would drop healthy surfaces.
        let already = self.declared.iter().filter(|&&d| d).count();
        if already + pass.len() > MAX_DECLARED {
            self.best = None;
            return None;
        }
        if fit.glr <= self.cfg.glr_threshold || pass.is_empty() {
            self.best = None;
            return None;
        }
        let mut key = Set { idx: [0; 2], len: pass.len() };
        for (k, p) in pass.iter().enumerate() {
            key.idx[k] = p.0;
        }
        let count = match &self.best {
            Some((k, n)) if *k == key => n + 1,
            _ => 1,
        };
        self.best = Some((key, count));
        if count < self.cfg.confirm.max(1) {
            return None;
        }
        // The other states (φⱼ, the bias b, ψ) have been absorbing the change since
        // τ: correct them by its estimated effect Δp = G θ̂ (Willsky & Jones's state
        // correction on detection, eq. 3.13), so that the declared surfaces'
        // parameters take the fault.
        self.sig.g_of(fit.slot, &mut self.g_buf);
        for (k, &i) in set.as_slice().iter().enumerate() {
            for (col, th) in [(2 * i, fit.coef[2 * k]), (2 * i + 1, fit.coef[2 * k + 1])] {
                for j in 0..n {
                    self.p[j] += th * self.sig.g_entry(&self.g_buf, j, col);
                }
            }
        }
        let mut first = None;
        for &(i, eff, c, va, vc) in pass {
            // Declare: reset surface i's parameters to the fit.
            self.declared[i] = true;
            for j in 0..n {
                for idx in [i, m + i] {
                    self.cov[(idx, j)] = 0.0;
                    self.cov[(j, idx)] = 0.0;
                }
            }
            self.p[i] = eff.clamp(0.0, 1.0 + self.rho);
            self.p[m + i] = c;
            self.cov[(i, i)] = va.clamp(1e-4, 1.0);
            self.cov[(m + i, m + i)] = vc.clamp(1e-2, 25.0);
            let det = Detection { surface: i, sample: self.samples, eff, offset: c, glr: fit.glr };
            self.detections.push(det.clone());
            first.get_or_insert(det);
        }
        self.sig.reset();
        self.best = None;
        self.testing = false;
        first
    }

    /// The excitation to add to the command at sample `k`: a multisine
    /// projected on the null space of B diag(eff) (zero moment under `eff`).
    /// Zero when off or when B diag(eff) has lost rank. A new vector: see
    /// [`excitation_into`](Self::excitation_into).
    pub fn excitation(&mut self, eff: &DVector<f64>) -> DVector<f64> {
        let mut out = DVector::zeros(self.m);
        self.excitation_into(eff, &mut out);
        out
    }

    /// [`excitation`](Self::excitation) into `out` (resized to m if needed).
    pub fn excitation_into(&mut self, eff: &DVector<f64>, out: &mut DVector<f64>) {
        let k = self.excite_k;
        self.excite_k += 1;
        let m = self.m;
        if out.len() != m {
            *out = DVector::zeros(m);
        }
        out.fill(0.0);
        if self.cfg.excitation <= 0.0 || eff.len() != m {
            return;
        }
        let t = k as f64 * 0.01;
        let w = &mut self.ws;
        for (i, s) in w.s.iter_mut().enumerate() {
            let f = EXCITE_HZ[i % EXCITE_HZ.len()] * (1.0 + 0.1 * (i / EXCITE_HZ.len()) as f64);
            *s = self.cfg.excitation * (std::f64::consts::TAU * f * t + i as f64).sin();
        }
        w.bw.copy_from(&self.b);
        for i in 0..m {
            w.bw.column_mut(i).scale_mut(eff[i]);
        }
        w.bw.transpose_to(&mut w.bwt);
        w.bw.mul_to(&w.bwt, &mut w.mmt);
        // The closed-form determinant of a 3 × 3 (nalgebra's LU for larger ones allocates).
        if w.mmt.determinant().abs() < 1e-6 {
            return;
        }
        w.mmt_inv.copy_from(&w.mmt);
        if !w.mmt_inv.try_inverse_mut() {
            return;
        }
        w.bw.mul_to(&w.s, &mut w.bws);
        w.mmt_inv.mul_to(&w.bws, &mut w.inv_bws);
        w.bwt.mul_to(&w.inv_bws, &mut w.proj);
        out.copy_from(&w.s);
        *out -= &w.proj;
    }

    /// Add the excitation to an allocated command, then clamp to the rate
    /// window around `u_prev` (when given) and the position limits.
    pub fn excite(&mut self, u: &mut DVector<f64>, eff: &DVector<f64>, u_prev: Option<&DVector<f64>>) {
        let mut e = std::mem::replace(&mut self.ws.excitation, DVector::zeros(0)); // empty: no allocation
        self.excitation_into(eff, &mut e);
        for i in 0..self.m.min(u.len()) {
            let mut v = u[i] + e[i];
            if let Some(p) = u_prev {
                v = v.clamp(p[i] - self.rate_step[i], p[i] + self.rate_step[i]);
            }
            u[i] = v.clamp(self.u_min[i], self.u_max[i]);
        }
        self.ws.excitation = e;
    }
}

#[cfg(test)]
mod tests;

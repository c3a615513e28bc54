//! The adaptive filter's own failure signatures, for the GLR bank (issue 11).
//!
//! Willsky & Jones, "A generalized likelihood ratio approach to the detection
//! and estimation of jumps in linear systems", IEEE TAC 21 (1976), §III: a
//! change that enters a Kalman filter's measurements at sample τ does not stay
//! in its innovations as the raw change, because the filter adapts to it. The
//! innovations are e(k) = ρ(k, τ) θ + ẽ(k), with ẽ the no-change innovations
//! and ρ the *signature*, computed by running the filter's error recursion on
//! the change alone. Here the change of surface i is (a, c): its effectiveness
//! jumps by a and it gains an offset c (deg), which the filter of `mod.rs` does
//! not estimate for an undeclared surface (cᵢ is pinned at 0). With Δp(k) the
//! part of the parameter error p − p̂(k) due to the change, Δp(k) = G(k) [a; c]:
//!
//!   ρ(k) = H(k) G(k) + [0  bᵢ],          (the innovation's response)
//!   G(k+1) = G(k) − K(k) ρ(k),           (the filter's update, K its gain)
//!   G(τ) = [e_φᵢ  0].
//!
//! At the onset ρ = [bᵢ δ̂ᵢ  bᵢ], the raw hypothesis; afterwards ρ shrinks along
//! what the filter's other states (φⱼ, the bias b, ψ) have absorbed. The GLR of
//! (i, τ) is then the weighted LS fit of e on ρ over k ≥ τ (Willsky & Jones
//! eq. 3.6–3.10), and on a declaration the states are corrected by Δp = G θ̂
//! (their eq. 3.13). The filter's clamps (φ in its range) are ignored here: the
//! recursion is that of the linear filter.
//!
//! Onset candidates τ are started every `step` samples and each is followed for
//! `window` samples, so that the change time is estimated to within `step`.

use nalgebra::{DMatrix, DVector, Matrix3, Vector3};

/// One onset candidate τ.
pub(super) struct Slot {
    /// Followed (started less than `window` samples ago).
    pub active: bool,
    /// Samples since τ, τ's included.
    pub len: usize,
    /// φ̂ at τ, the effectiveness the change is measured from.
    pub phi0: DVector<f64>,
    /// G: n × 2m, columns (aᵢ, cᵢ) of surface i at 2i, 2i + 1.
    pub g: DMatrix<f64>,
    /// Σ ρᵀ S⁻¹ ρ (2m × 2m) and Σ ρᵀ S⁻¹ e (2m) since τ.
    pub gram: DMatrix<f64>,
    pub rhs: DVector<f64>,
}

/// The onset candidates of the last `window` samples.
pub(super) struct Signatures {
    pub slots: Vec<Slot>,
    m: usize,
    step: usize,
    window: usize,
    /// Samples pushed since the last reset.
    count: usize,
    next: usize,
    /// Buffers of `push`, sized at construction (issue 12: no heap allocation per sample).
    ws: Work,
}

/// ρ (3 × 2m), S⁻¹ρ, their transposes, ρᵀS⁻¹ρ (2m × 2m), (S⁻¹ρ)ᵀe (2m), Kρ (n × 2m),
/// S⁻¹ and e as dynamic matrices. The products go through `mul_to`, the routine behind
/// `*`: the sums are those of the expressions they replace, bit for bit.
struct Work {
    rho: DMatrix<f64>,
    w: DMatrix<f64>,
    rho_t: DMatrix<f64>,
    w_t: DMatrix<f64>,
    gram: DMatrix<f64>,
    rhs: DVector<f64>,
    k_rho: DMatrix<f64>,
    s_inv: DMatrix<f64>,
    e: DVector<f64>,
}

impl Signatures {
    /// `n` filter states, `m` surfaces; a new onset every `step` samples,
    /// each followed for `window` samples.
    pub fn new(n: usize, m: usize, window: usize, step: usize) -> Self {
        let step = step.max(1);
        let window = window.max(1);
        let slot = || Slot {
            active: false,
            len: 0,
            phi0: DVector::zeros(m),
            g: DMatrix::zeros(n, 2 * m),
            gram: DMatrix::zeros(2 * m, 2 * m),
            rhs: DVector::zeros(2 * m),
        };
        let ws = Work {
            rho: DMatrix::zeros(3, 2 * m),
            w: DMatrix::zeros(3, 2 * m),
            rho_t: DMatrix::zeros(2 * m, 3),
            w_t: DMatrix::zeros(2 * m, 3),
            gram: DMatrix::zeros(2 * m, 2 * m),
            rhs: DVector::zeros(2 * m),
            k_rho: DMatrix::zeros(n, 2 * m),
            s_inv: DMatrix::zeros(3, 3),
            e: DVector::zeros(3),
        };
        let slots = (0..window.div_ceil(step) + 1).map(|_| slot()).collect();
        Self { slots, m, step, window, count: 0, next: 0, ws }
    }

    /// Forget every candidate (after a declaration or a restart).
    pub fn reset(&mut self) {
        self.slots.iter_mut().for_each(|s| s.active = false);
        self.count = 0;
        self.next = 0;
    }

    /// One sample: `h` (3 × n), the gain `k` (n × 3) the filter uses at it,
    /// S⁻¹, the innovation `e`, the nominal B (3 × m) and φ̂ before the update.
    pub fn push(
        &mut self,
        h: &DMatrix<f64>,
        k: &DMatrix<f64>,
        s_inv: &Matrix3<f64>,
        e: &Vector3<f64>,
        b: &DMatrix<f64>,
        phi: &DVector<f64>,
    ) {
        let m = self.m;
        if self.count.is_multiple_of(self.step) {
            let n_slots = self.slots.len();
            let s = &mut self.slots[self.next];
            self.next = (self.next + 1) % n_slots;
            s.active = true;
            s.len = 0;
            s.phi0.copy_from(&phi.rows(0, m));
            s.g.fill(0.0);
            for i in 0..m {
                s.g[(i, 2 * i)] = 1.0;
            }
            s.gram.fill(0.0);
            s.rhs.fill(0.0);
        }
        self.count += 1;
        let ws = &mut self.ws;
        ws.s_inv.copy_from(s_inv);
        ws.e.copy_from(e);
        for s in &mut self.slots {
            if s.active && s.len >= self.window {
                s.active = false;
            }
            if !s.active {
                continue;
            }
            h.mul_to(&s.g, &mut ws.rho);
            for i in 0..m {
                for r in 0..3 {
                    ws.rho[(r, 2 * i + 1)] += b[(r, i)];
                }
            }
            ws.s_inv.mul_to(&ws.rho, &mut ws.w);
            ws.rho.transpose_to(&mut ws.rho_t);
            ws.rho_t.mul_to(&ws.w, &mut ws.gram);
            s.gram += &ws.gram;
            ws.w.transpose_to(&mut ws.w_t);
            ws.w_t.mul_to(&ws.e, &mut ws.rhs);
            s.rhs += &ws.rhs;
            k.mul_to(&ws.rho, &mut ws.k_rho);
            s.g -= &ws.k_rho;
            s.len += 1;
        }
    }

    /// Samples pushed since the last reset.
    pub fn count(&self) -> usize {
        self.count
    }
}

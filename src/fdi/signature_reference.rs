//! The bank before issue 12's candidate-innermost rewrite (`signature.rs`), one candidate
//! at a time over all 2m columns, kept as the tests' reference (`tests.rs`: the new bank
//! must give its numbers). Its documentation as it was:
//!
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
//! The products are written out (issue 12, a cheaper bank): ρ's entries as dot products
//! of contiguous slices, ρᵀS⁻¹ρ symmetric (its upper triangle, mirrored), K ρ fused
//! into G's update.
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

/// ρ (3 × 2m) and S⁻¹ρ, column-major, and H's rows (3 × n, row-major).
struct Work {
    rho: Vec<f64>,
    w: Vec<f64>,
    ht: Vec<f64>,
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
        let ws = Work { rho: vec![0.0; 6 * m], w: vec![0.0; 6 * m], ht: vec![0.0; 3 * n] };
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
        // H's rows, contiguous (ρ's entries are then dot products of contiguous slices).
        let ws = &mut self.ws;
        let n = h.ncols();
        for r in 0..3 {
            for j in 0..n {
                ws.ht[r * n + j] = h[(r, j)];
            }
        }
        let (h0, h1, h2) = (&ws.ht[..n], &ws.ht[n..2 * n], &ws.ht[2 * n..3 * n]);
        let ks = k.as_slice(); // n × 3, column-major
        let (k0, k1, k2) = (&ks[..n], &ks[n..2 * n], &ks[2 * n..3 * n]);
        let bs = b.as_slice();
        let dot = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| x * y).sum::<f64>();
        let m2 = 2 * m;
        for s in &mut self.slots {
            if s.active && s.len >= self.window {
                s.active = false;
            }
            if !s.active {
                continue;
            }
            let gs = s.g.as_mut_slice(); // n × 2m
            // ρ = H G + [0 bᵢ], column by column; W = S⁻¹ ρ.
            for c in 0..m2 {
                let gc = &gs[c * n..(c + 1) * n];
                let mut v = [dot(h0, gc), dot(h1, gc), dot(h2, gc)];
                if c % 2 == 1 {
                    for (r, vr) in v.iter_mut().enumerate() {
                        *vr += bs[3 * (c / 2) + r];
                    }
                }
                ws.rho[3 * c..3 * c + 3].copy_from_slice(&v);
                for r in 0..3 {
                    ws.w[3 * c + r] = s_inv[(r, 0)] * v[0] + s_inv[(r, 1)] * v[1] + s_inv[(r, 2)] * v[2];
                }
            }
            // Σ ρᵀ S⁻¹ ρ (symmetric: the upper triangle, mirrored) and Σ ρᵀ S⁻¹ e.
            let gram = s.gram.as_mut_slice(); // 2m × 2m
            for c in 0..m2 {
                let wc = &ws.w[3 * c..3 * c + 3];
                for r in 0..=c {
                    let rr = &ws.rho[3 * r..3 * r + 3];
                    let v = rr[0] * wc[0] + rr[1] * wc[1] + rr[2] * wc[2];
                    gram[c * m2 + r] += v;
                    if r != c {
                        gram[r * m2 + c] += v;
                    }
                }
                s.rhs[c] += wc[0] * e[0] + wc[1] * e[1] + wc[2] * e[2];
            }
            // G ← G − K ρ.
            for c in 0..m2 {
                let (r0, r1, r2) = (ws.rho[3 * c], ws.rho[3 * c + 1], ws.rho[3 * c + 2]);
                let gc = &mut gs[c * n..(c + 1) * n];
                for (((g, a), b), d) in gc.iter_mut().zip(k0).zip(k1).zip(k2) {
                    *g -= a * r0 + b * r1 + d * r2;
                }
            }
            s.len += 1;
        }
    }

    /// Samples pushed since the last reset.
    pub fn count(&self) -> usize {
        self.count
    }
}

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
//!
//! The offsets' signatures are images of three (issue 12, a bank 3× cheaper). The
//! recursion of an offset column is linear in its forcing bᵢ and starts from 0, so with
//! G_q the signature of a unit moment offset (forcing I₃, three columns q₀, q₁, q₂),
//!
//!   G(k) e_cᵢ = G_q(k) bᵢ,   ρ(k) e_cᵢ = ρ_q(k) bᵢ,
//!
//! exactly (induction over k). The bank follows the m effectiveness columns and the three
//! q columns, m + 3 = 10 instead of 2m = 14, and forms the offsets' entries of Σ ρᵀS⁻¹ρ,
//! Σ ρᵀS⁻¹e and G from them when read: N(aᵢ, cⱼ) = N(aᵢ, q) bⱼ, N(cᵢ, cⱼ) = bᵢᵀ N(q, q) bⱼ,
//! g(cᵢ) = bᵢᵀ g(q), G e_cⱼ = G_q bⱼ (the same numbers to rounding).
//!
//! The layout (issue 12): the candidates are the innermost index of the sums' arrays (entry
//! (r, c) of Σ ρᵀS⁻¹ρ of all candidates is one contiguous run), so that accumulating them
//! is a loop over the candidates with the same coefficients (S⁻¹, e), which the compiler
//! vectorises. The slots are padded to a multiple of [`PAD`] (no scalar remainder); AVX2
//! builds through `avx2_twin!`.
//!
//! **ρ of every candidate by one backward sweep (session 11).** Every column of every
//! candidate goes through the same maps: with Φ(k, τ) = (I − K(k−1)H(k−1)) ⋯ (I − K(τ)H(τ)),
//! G's a columns are Φ(k, τ) e_φ and its q columns −Σ_{j=τ}^{k−1} Φ(k, j+1) K(j), so
//!
//!   ρ(k, τ) = [L_τ e_φ   I₃ − Σ_{j=τ}^{k−1} L_{j+1} K(j)],   L_τ = H(k) Φ(k, τ),
//!
//! and L obeys L_k = H(k), L_τ = L_{τ+1} − (L_{τ+1} K(τ)) H(τ): one 3 × n row block swept
//! back over the window, 2 · 9n multiply-adds per step (the product L K of each step is the
//! term of the q columns' sum), instead of following G (n × (m + 3) per candidate) forward,
//! 2 · 3n(m + 3) per candidate. The sweep reads H and K of the last `window` samples (the
//! history); the same products associated the other way, so the sums agree with the
//! forward recursion to rounding (`tests::signature_bank_equals_the_one_candidate_at_a_time_reference`:
//! within 2.2e-14 relative). G itself is needed only on a declaration, for the correction
//! Δp = G θ̂: [`Signatures::g_of`] replays the forward recursion for that one candidate
//! from the history, with the expressions of `signature_reference.rs` (its numbers to the
//! bit). The sweep's two kernels ([`l_times_k`], [`l_minus_mh`]) use AVX2 intrinsics where
//! the CPU has them: lane by lane the scalar form's operations (no FMA), the same bits.

use nalgebra::{DMatrix, DVector, Matrix3, Vector3};

/// The slots' count is a multiple of this, so that the loops over them have no scalar
/// remainder (the compiler's vector loop does 4 × 4 in the AVX2 build).
const PAD: usize = 8;

/// The onset candidates of the last `window` samples, candidate-innermost (see above).
pub(super) struct Signatures {
    m: usize,
    /// The columns followed: m effectiveness columns, then the three q columns.
    nb: usize,
    /// The nominal B (3 × m, column-major): bⱼ maps the q columns to cⱼ's.
    b: Vec<f64>,
    /// Filter states (G's rows).
    n: usize,
    /// Slots, the innermost stride of every array: the ring's, padded to a multiple of
    /// [`PAD`] (the padding slots are never started, so never followed).
    ns: usize,
    /// The ring's slots: one per onset within the window, and the one starting now.
    ring: usize,
    step: usize,
    window: usize,
    /// Samples pushed since the last reset.
    count: usize,
    next: usize,
    /// Per candidate: followed (started less than `window` samples ago), and its samples
    /// since τ (τ's included).
    active: Vec<bool>,
    len: Vec<usize>,
    /// φ̂ at τ, the effectiveness the change is measured from: (i, s) at i·ns + s.
    phi0: Vec<f64>,
    /// n padded to a multiple of 4 (the backward sweep's rows, 4 lanes).
    np: usize,
    /// The filter data of the last `window` samples, sample t at t mod window: H's rows
    /// and K's columns (3 × np each, zero-padded), for the backward sweep and for
    /// [`g_of`](Self::g_of)'s forward replay.
    hist_h: Vec<f64>,
    hist_k: Vec<f64>,
    /// Σ ρᵀ S⁻¹ ρ (nb × nb, symmetric: the upper triangle r ≤ c kept, (r, c, s) at
    /// (r·nb + c)·ns + s) and Σ ρᵀ S⁻¹ e (nb: (c, s) at c·ns + s) since τ, of those columns.
    gram: Vec<f64>,
    rhs: Vec<f64>,
    /// Buffers of `push`, sized at construction (issue 12: no heap allocation per sample).
    ws: Work,
}

/// ρ (3 × nb) and S⁻¹ρ per candidate, (r, c, s) at (r·nb + c)·ns + s; H's rows (3 × n,
/// row-major); the rows of G that H reads and that K changes.
struct Work {
    rho: Vec<f64>,
    w: Vec<f64>,
    /// The sweep's L = H(k) Φ(k, k − d) (3 × np) and the candidate at each depth d.
    l: Vec<f64>,
    at_depth: Vec<usize>,
}

impl Signatures {
    /// `n` filter states, `m` surfaces of nominal effectiveness `b` (3 × m); a new onset
    /// every `step` samples, each followed for `window` samples.
    pub fn new(n: usize, b: &DMatrix<f64>, window: usize, step: usize) -> Self {
        let m = b.ncols();
        let step = step.max(1);
        let window = window.max(1);
        let ring = window.div_ceil(step) + 1;
        let ns = ring.div_ceil(PAD) * PAD;
        let nb = m + 3;
        let np = n.div_ceil(4) * 4;
        let ws = Work {
            rho: vec![0.0; 3 * nb * ns],
            w: vec![0.0; 3 * nb * ns],
            l: vec![0.0; 3 * np],
            at_depth: vec![NONE; window],
        };
        Self {
            m,
            nb,
            b: b.as_slice().to_vec(),
            n,
            ns,
            ring,
            step,
            window,
            count: 0,
            next: 0,
            active: vec![false; ns],
            len: vec![0; ns],
            phi0: vec![0.0; m * ns],
            np,
            hist_h: vec![0.0; window * 3 * np],
            hist_k: vec![0.0; window * 3 * np],
            gram: vec![0.0; nb * nb * ns],
            rhs: vec![0.0; nb * ns],
            ws,
        }
    }

    /// Forget every candidate (after a declaration or a restart).
    pub fn reset(&mut self) {
        self.active.iter_mut().for_each(|a| *a = false);
        self.count = 0;
        self.next = 0;
    }

    /// The number of candidates (slots), active or not.
    pub fn slots(&self) -> usize {
        self.ns
    }

    /// Candidate `s` is followed and has at least `min_len` samples.
    #[inline]
    pub fn has(&self, s: usize, min_len: usize) -> bool {
        self.active[s] && self.len[s] >= min_len
    }

    /// φ̂ᵢ at candidate `s`'s onset.
    #[inline]
    pub fn phi0(&self, s: usize, i: usize) -> f64 {
        self.phi0[i * self.ns + s]
    }

    /// Entry (r, c) of candidate `s`'s Σ ρᵀ S⁻¹ ρ over the hypotheses' columns (aᵢ, cᵢ)
    /// of surface i at 2i, 2i + 1 (symmetric: the same number for (c, r)).
    #[inline]
    pub fn gram(&self, s: usize, r: usize, c: usize) -> f64 {
        let (r, c) = if r <= c { (r, c) } else { (c, r) };
        let (m, nb, ns) = (self.m, self.nb, self.ns);
        let at = |r: usize, c: usize| self.gram[(r * nb + c) * ns + s];
        let bj = |j: usize| &self.b[3 * j..3 * j + 3];
        match (r % 2, c % 2) {
            (0, 0) => at(r / 2, c / 2),
            (1, 1) => {
                // bᵢᵀ (N(q, q) bⱼ).
                let (bi, bj) = (bj(r / 2), bj(c / 2));
                let (q00, q01, q02) = (at(m, m), at(m, m + 1), at(m, m + 2));
                let (q11, q12, q22) = (at(m + 1, m + 1), at(m + 1, m + 2), at(m + 2, m + 2));
                let w0 = q00 * bj[0] + q01 * bj[1] + q02 * bj[2];
                let w1 = q01 * bj[0] + q11 * bj[1] + q12 * bj[2];
                let w2 = q02 * bj[0] + q12 * bj[1] + q22 * bj[2];
                bi[0] * w0 + bi[1] * w1 + bi[2] * w2
            }
            _ => {
                // N(aᵢ, q) bⱼ.
                let (i, j) = if r % 2 == 0 { (r / 2, c / 2) } else { (c / 2, r / 2) };
                let bj = bj(j);
                at(i, m) * bj[0] + at(i, m + 1) * bj[1] + at(i, m + 2) * bj[2]
            }
        }
    }

    /// Entry c of candidate `s`'s Σ ρᵀ S⁻¹ e (columns as [`gram`](Self::gram)).
    #[inline]
    pub fn rhs(&self, s: usize, c: usize) -> f64 {
        let (m, ns) = (self.m, self.ns);
        if c.is_multiple_of(2) {
            self.rhs[c / 2 * ns + s]
        } else {
            let bj = &self.b[3 * (c / 2)..3 * (c / 2) + 3];
            self.rhs[m * ns + s] * bj[0] + self.rhs[(m + 1) * ns + s] * bj[1] + self.rhs[(m + 2) * ns + s] * bj[2]
        }
    }

    /// Candidate `s`'s G = ∂Δp/∂[a; q] (n × (m + 3), (j, c) at j·nb + c; read it with
    /// [`g_entry`](Self::g_entry)), for the correction on a declaration (Willsky & Jones
    /// eq. 3.13): the forward recursion G ← G − K (H G + [0 I₃]) from G(τ) = [e_φ 0] over
    /// the candidate's samples, replayed from the history (the rows of G that H reads and K
    /// changes, in order, as one candidate at a time: `signature_reference.rs`'s numbers to the
    /// bit). The start G(τ) for a candidate not followed.
    pub fn g_of(&self, s: usize, out: &mut [f64]) {
        let (m, n, nb, np) = (self.m, self.n, self.nb, self.np);
        assert_eq!(out.len(), self.g_len(), "g_of: an n × (m + 3) buffer");
        for (j, row) in out.chunks_exact_mut(nb).enumerate() {
            for (c, v) in row.iter_mut().enumerate() {
                *v = if j == c && c < m { 1.0 } else { 0.0 };
            }
        }
        if !self.active[s] {
            return;
        }
        for t in self.count - self.len[s]..self.count {
            let at = (t % self.window) * 3 * np;
            let (h, kt) = (&self.hist_h[at..at + 3 * np], &self.hist_k[at..at + 3 * np]);
            for c in 0..nb {
                let (mut a, mut b, mut d) = (0.0, 0.0, 0.0);
                for j in (0..n).filter(|&j| h[j] != 0.0 || h[np + j] != 0.0 || h[2 * np + j] != 0.0) {
                    let g = out[j * nb + c];
                    a += h[j] * g;
                    b += h[np + j] * g;
                    d += h[2 * np + j] * g;
                }
                match c.checked_sub(m) {
                    Some(0) => a += 1.0,
                    Some(1) => b += 1.0,
                    Some(_) => d += 1.0,
                    None => {}
                }
                for j in (0..n).filter(|&j| kt[j] != 0.0 || kt[np + j] != 0.0 || kt[2 * np + j] != 0.0) {
                    out[j * nb + c] -= kt[j] * a + kt[np + j] * b + kt[2 * np + j] * d;
                }
            }
        }
    }

    /// The length of [`g_of`](Self::g_of)'s buffer: n × (m + 3).
    pub fn g_len(&self) -> usize {
        self.n * self.nb
    }

    /// Entry (j, c) of a G from [`g_of`](Self::g_of) (columns as [`gram`](Self::gram)).
    #[inline]
    pub fn g_entry(&self, g: &[f64], j: usize, c: usize) -> f64 {
        let at = |c: usize| g[j * self.nb + c];
        if c.is_multiple_of(2) {
            at(c / 2)
        } else {
            let bj = &self.b[3 * (c / 2)..3 * (c / 2) + 3];
            at(self.m) * bj[0] + at(self.m + 1) * bj[1] + at(self.m + 2) * bj[2]
        }
    }

    /// Per candidate: followed, and its samples since τ (see [`has`](Self::has)).
    pub fn followed(&self) -> (&[bool], &[usize]) {
        (&self.active, &self.len)
    }

    /// φ̂ᵢ at every candidate's onset (see [`phi0`](Self::phi0)).
    pub fn phi0_row(&self, i: usize) -> &[f64] {
        &self.phi0[i * self.ns..(i + 1) * self.ns]
    }

    /// bᵢ, surface i's column of the nominal B.
    pub fn b_col(&self, i: usize) -> &[f64] {
        &self.b[3 * i..3 * i + 3]
    }

    /// The upper triangle of Σ ρᵀ S⁻¹ ρ and Σ ρᵀ S⁻¹ e of the followed columns (aᵢ at i,
    /// q_r at m + r) of every candidate, laid out as described at the fields (for loops
    /// over all candidates at once), and their number m + 3.
    pub fn sums(&self) -> (&[f64], &[f64], usize) {
        (&self.gram, &self.rhs, self.nb)
    }

    avx2_twin! {
        /// One sample: `h` (3 × n), the gain `k` (n × 3) the filter uses at it,
        /// S⁻¹, the innovation `e` and φ̂ before the update: ρ of every candidate by the
        /// backward sweep, then the sums, whose loops run over the candidates (the AVX2
        /// build does 4 of them per instruction; the same bits in both builds).
        pub fn push / push_avx2 => push_body(
            &mut self,
            h: &DMatrix<f64>,
            k: &DMatrix<f64>,
            s_inv: &Matrix3<f64>,
            e: &Vector3<f64>,
            phi: &DVector<f64>,
        );
    }

    /// [`push`](Self::push)'s body (the baseline build; for the tests too).
    #[inline(always)]
    pub(super) fn push_body(
        &mut self,
        h: &DMatrix<f64>,
        k: &DMatrix<f64>,
        s_inv: &Matrix3<f64>,
        e: &Vector3<f64>,
        phi: &DVector<f64>,
    ) {
        let (m, n, ns, np) = (self.m, self.n, self.ns, self.np);
        let nb = self.nb;
        if self.count.is_multiple_of(self.step) {
            // A new candidate τ at this sample: G(τ) = [e_φᵢ 0] (q columns 0), empty sums.
            let s = self.next;
            self.next = (self.next + 1) % self.ring;
            self.active[s] = true;
            self.len[s] = 0;
            for i in 0..m {
                self.phi0[i * ns + s] = phi[i];
            }
            for rc in 0..nb * nb {
                self.gram[rc * ns + s] = 0.0;
            }
            for c in 0..nb {
                self.rhs[c * ns + s] = 0.0;
            }
        }
        // This sample's H (rows) and K (columns) into the history, zero-padded to np.
        let t = self.count;
        let at = (t % self.window) * 3 * np;
        for r in 0..3 {
            for j in 0..n {
                self.hist_h[at + r * np + j] = h[(r, j)];
                self.hist_k[at + r * np + j] = k[(j, r)];
            }
        }
        self.count += 1;
        for s in 0..ns {
            if self.active[s] && self.len[s] >= self.window {
                self.active[s] = false;
            }
        }
        let ws = &mut self.ws;
        // The candidate at each depth d = k − τ (its samples before this one).
        ws.at_depth.fill(NONE);
        let mut depth = 0;
        for s in (0..ns).filter(|&s| self.active[s]) {
            ws.at_depth[self.len[s]] = s;
            depth = depth.max(self.len[s]);
        }
        let cm = nb * ns;
        let (rho0, rest) = ws.rho.split_at_mut(cm);
        let (rho1, rho2) = rest.split_at_mut(cm);
        let mut rho = [rho0, rho1, rho2];
        // The ring's candidates not followed get ρ = 0 (their sums are not read; the
        // padding slots' ρ stays 0 from the start).
        for s in (0..self.ring).filter(|&s| !self.active[s]) {
            for rr in rho.iter_mut() {
                for c in 0..nb {
                    rr[c * ns + s] = 0.0;
                }
            }
        }
        // ρ(k, τ) of every candidate by one backward sweep (see the module's doc):
        // L = H(k) Φ(k, τ), Σq = Σ_{j=τ}^{k−1} L_{j+1} K(j); ρ's a columns are L's φ columns,
        // its q columns I − Σq.
        let l = &mut ws.l;
        l.copy_from_slice(&self.hist_h[at..at + 3 * np]);
        let mut sq = [[0.0f64; 3]; 3];
        for d in 0..=depth {
            if d > 0 {
                let aj = ((t - d) % self.window) * 3 * np;
                let (hj, kj) = (&self.hist_h[aj..aj + 3 * np], &self.hist_k[aj..aj + 3 * np]);
                // M = L K(j) (3 × 3), then L ← L − M H(j).
                let mm = l_times_k(l, kj, np);
                for (sr, mr) in sq.iter_mut().zip(&mm) {
                    for c in 0..3 {
                        sr[c] += mr[c];
                    }
                }
                l_minus_mh(l, hj, &mm, np);
            }
            let s = ws.at_depth[d];
            if s == NONE {
                continue;
            }
            for (r, rr) in rho.iter_mut().enumerate() {
                for c in 0..m {
                    rr[c * ns + s] = l[r * np + c];
                }
                for q in 0..3 {
                    rr[(m + q) * ns + s] = if q == r { 1.0 - sq[r][q] } else { -sq[r][q] };
                }
            }
        }
        let [rho0, rho1, rho2] = rho;
        let (w0, rest) = ws.w.split_at_mut(cm);
        let (w1, w2) = rest.split_at_mut(cm);
        for c in 0..nb {
            let col = c * ns..(c + 1) * ns;
            let (r0, r1, r2) = (&rho0[col.clone()], &rho1[col.clone()], &rho2[col.clone()]);
            // W = S⁻¹ ρ.
            let (x0, x1, x2) = (&mut w0[col.clone()], &mut w1[col.clone()], &mut w2[col]);
            for (((((a, b), d), p), q), t) in
                x0.iter_mut().zip(x1.iter_mut()).zip(x2.iter_mut()).zip(r0).zip(r1).zip(r2)
            {
                *a = s_inv[(0, 0)] * p + s_inv[(0, 1)] * q + s_inv[(0, 2)] * t;
                *b = s_inv[(1, 0)] * p + s_inv[(1, 1)] * q + s_inv[(1, 2)] * t;
                *d = s_inv[(2, 0)] * p + s_inv[(2, 1)] * q + s_inv[(2, 2)] * t;
            }
        }
        // Σ ρᵀ S⁻¹ ρ (its upper triangle: ρ_rᵀ W_c, r ≤ c) and Σ ρᵀ S⁻¹ e.
        for c in 0..nb {
            let col = c * ns..(c + 1) * ns;
            let (x0, x1, x2) = (&w0[col.clone()], &w1[col.clone()], &w2[col.clone()]);
            for r in 0..=c {
                let row = r * ns..(r + 1) * ns;
                let (p, q, t) = (&rho0[row.clone()], &rho1[row.clone()], &rho2[row]);
                let acc = &mut self.gram[(r * nb + c) * ns..(r * nb + c + 1) * ns];
                let (x0, x1, x2) = (&x0[..ns], &x1[..ns], &x2[..ns]);
                let (p, q, t) = (&p[..ns], &q[..ns], &t[..ns]);
                for s in 0..ns {
                    acc[s] += p[s] * x0[s] + q[s] * x1[s] + t[s] * x2[s];
                }
            }
            for (((v, a), b), d) in self.rhs[col].iter_mut().zip(x0).zip(x1).zip(x2) {
                *v += a * e[0] + b * e[1] + d * e[2];
            }
        }
        for s in 0..ns {
            if self.active[s] {
                self.len[s] += 1;
            }
        }
    }

    /// Samples pushed since the last reset.
    pub fn count(&self) -> usize {
        self.count
    }
}

/// No candidate at a depth of the sweep.
const NONE: usize = usize::MAX;

/// M = L K(j) for L (3 rows) and K(j) (3 columns), each of `np` (a multiple of 4) entries:
/// M_rc in four lanes (lane q sums the entries 4p + q in order), then (l₀ + l₁) + (l₂ + l₃).
/// With AVX2 the lanes are one vector register per sum (`_mm256_mul_pd`, `_mm256_add_pd`:
/// lane by lane the same IEEE operations as the scalar loop, so the same bits); the
/// compiler does not vectorise the scalar form itself.
#[inline(always)]
fn l_times_k(l: &[f64], kj: &[f64], np: usize) -> [[f64; 3]; 3] {
    assert!(np.is_multiple_of(4) && l.len() >= 3 * np && kj.len() >= 3 * np);
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2 (checked just above); the lengths are checked above.
        return unsafe { simd4::l_times_k(l, kj, np) };
    }
    l_times_k_scalar(l, kj, np)
}

/// [`l_times_k`] without AVX2 (and the reference its intrinsics are tested against).
#[inline(always)]
fn l_times_k_scalar(l: &[f64], kj: &[f64], np: usize) -> [[f64; 3]; 3] {
    let mut mm = [[0.0f64; 3]; 3];
    for (r, mr) in mm.iter_mut().enumerate() {
        for (c, v) in mr.iter_mut().enumerate() {
            let mut acc = [0.0f64; 4];
            for p in (0..np / 4).map(|p| 4 * p) {
                for (q, a) in acc.iter_mut().enumerate() {
                    *a += l[r * np + p + q] * kj[c * np + p + q];
                }
            }
            *v = (acc[0] + acc[1]) + (acc[2] + acc[3]);
        }
    }
    mm
}

/// L_r ← L_r − (M_r0 H₀ + M_r1 H₁ + M_r2 H₂) over the `np` entries (a multiple of 4) of
/// L's rows and H(j)'s (AVX2 as in [`l_times_k`], the same bits).
#[inline(always)]
fn l_minus_mh(l: &mut [f64], hj: &[f64], mm: &[[f64; 3]; 3], np: usize) {
    assert!(np.is_multiple_of(4) && l.len() >= 3 * np && hj.len() >= 3 * np);
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2 (checked just above); the lengths are checked above.
        return unsafe { simd4::l_minus_mh(l, hj, mm, np) };
    }
    l_minus_mh_scalar(l, hj, mm, np);
}

/// [`l_minus_mh`] without AVX2 (and the reference its intrinsics are tested against).
#[inline(always)]
fn l_minus_mh_scalar(l: &mut [f64], hj: &[f64], mm: &[[f64; 3]; 3], np: usize) {
    for (r, mr) in mm.iter().enumerate() {
        for i in 0..np {
            l[r * np + i] -= mr[0] * hj[i] + mr[1] * hj[np + i] + mr[2] * hj[2 * np + i];
        }
    }
}

/// The sweep's two kernels with AVX2 intrinsics: each lane does what the scalar form does
/// to its entry, in the same order (no FMA).
#[cfg(target_arch = "x86_64")]
mod simd4 {
    use std::arch::x86_64::*;

    /// # Safety
    /// The CPU must have AVX2; `l` and `kj` hold at least 3 × `np` entries, `np` a multiple of 4.
    #[target_feature(enable = "avx2")]
    pub(super) unsafe fn l_times_k(l: &[f64], kj: &[f64], np: usize) -> [[f64; 3]; 3] {
        let (lp, kp) = (l.as_ptr(), kj.as_ptr());
        let mut acc = [[_mm256_setzero_pd(); 3]; 3];
        for p in (0..np / 4).map(|p| 4 * p) {
            // SAFETY: p + 3 < np and the rows lie within the slices (the caller's contract).
            unsafe {
                let x =
                    [_mm256_loadu_pd(lp.add(p)), _mm256_loadu_pd(lp.add(np + p)), _mm256_loadu_pd(lp.add(2 * np + p))];
                let y =
                    [_mm256_loadu_pd(kp.add(p)), _mm256_loadu_pd(kp.add(np + p)), _mm256_loadu_pd(kp.add(2 * np + p))];
                for r in 0..3 {
                    for c in 0..3 {
                        acc[r][c] = _mm256_add_pd(acc[r][c], _mm256_mul_pd(x[r], y[c]));
                    }
                }
            }
        }
        let mut mm = [[0.0f64; 3]; 3];
        for r in 0..3 {
            for c in 0..3 {
                let mut v = [0.0f64; 4];
                // SAFETY: v holds four f64.
                unsafe { _mm256_storeu_pd(v.as_mut_ptr(), acc[r][c]) };
                mm[r][c] = (v[0] + v[1]) + (v[2] + v[3]);
            }
        }
        mm
    }

    /// # Safety
    /// As [`l_times_k`], with `hj` for `kj`.
    #[target_feature(enable = "avx2")]
    pub(super) unsafe fn l_minus_mh(l: &mut [f64], hj: &[f64], mm: &[[f64; 3]; 3], np: usize) {
        let (lp, hp) = (l.as_mut_ptr(), hj.as_ptr());
        for (r, mr) in mm.iter().enumerate() {
            let (m0, m1, m2) = (_mm256_set1_pd(mr[0]), _mm256_set1_pd(mr[1]), _mm256_set1_pd(mr[2]));
            for p in (0..np / 4).map(|p| 4 * p) {
                // SAFETY: as in l_times_k.
                unsafe {
                    let (a, b, c) = (
                        _mm256_loadu_pd(hp.add(p)),
                        _mm256_loadu_pd(hp.add(np + p)),
                        _mm256_loadu_pd(hp.add(2 * np + p)),
                    );
                    // mr0 a + mr1 b + mr2 c, left to right, then subtracted: as the scalar form.
                    let t =
                        _mm256_add_pd(_mm256_add_pd(_mm256_mul_pd(m0, a), _mm256_mul_pd(m1, b)), _mm256_mul_pd(m2, c));
                    let v = lp.add(r * np + p);
                    _mm256_storeu_pd(v, _mm256_sub_pd(_mm256_loadu_pd(v), t));
                }
            }
        }
    }
}

#[cfg(all(test, target_arch = "x86_64"))]
mod tests {
    use super::*;
    use rand::{RngExt, SeedableRng};

    /// The sweep's AVX2 kernels against their scalar forms, bit for bit, on data over ten
    /// decades with both signs (the bank test's two builds both dispatch to the intrinsics
    /// on an AVX2 machine, so this is where the scalar forms are compared).
    #[test]
    fn sweep_kernels_agree_to_the_bit() {
        if !std::arch::is_x86_feature_detected!("avx2") {
            return;
        }
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let mut v = |len: usize| -> Vec<f64> {
            (0..len).map(|_| rng.random_range(-1.0..1.0) * 10f64.powi(rng.random_range(-6..4))).collect()
        };
        for np in [4, 8, 24] {
            for _ in 0..500 {
                let (l, k, h) = (v(3 * np), v(3 * np), v(3 * np));
                // SAFETY: the CPU has AVX2 (checked above); the slices hold 3 × np entries.
                let mm = unsafe { simd4::l_times_k(&l, &k, np) };
                let want = l_times_k_scalar(&l, &k, np);
                assert!(mm.iter().flatten().zip(want.iter().flatten()).all(|(a, b)| a.to_bits() == b.to_bits()));
                let (mut a, mut b) = (l.clone(), l.clone());
                // SAFETY: as above.
                unsafe { simd4::l_minus_mh(&mut a, &h, &mm, np) };
                l_minus_mh_scalar(&mut b, &h, &mm, np);
                assert!(a.iter().zip(&b).all(|(x, y)| x.to_bits() == y.to_bits()));
            }
        }
    }
}

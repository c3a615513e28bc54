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
//! The layout (issue 12): every candidate obeys the same recursion with
//! the same H, K and S⁻¹, so the candidates are the innermost index of every array (G's
//! entry (j, c) of all candidates is one contiguous run): each product above is a loop
//! over the candidates with the same coefficient, which the compiler vectorises. Each
//! entry is still computed by the same expression in the same order as one candidate at a
//! time (`signature_reference.rs`, kept for the tests). Rows
//! j of G whose H column is zero (the offsets cⱼ of undeclared surfaces) add nothing to ρ,
//! and rows whose K row is zero (the same) do not change: both are skipped, exactly.
//! (Session 10.) The slots are padded to a multiple of [`PAD`] so that those loops have no
//! scalar remainder, and ρ = H G and G ← G − K ρ take [`ROWS`] rows of G per pass over the
//! candidates ([`rho_rows`], [`g_rows`]), ρ held in registers between them; AVX2 builds
//! through `avx2_twin!`. Every entry still by the same expression in the same order.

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
    /// G: n × (m + 3) per candidate, columns aᵢ at i, q_r at m + r: (j, c, s) at
    /// (j·nb + c)·ns + s.
    g: Vec<f64>,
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
    ht: Vec<f64>,
    rows_h: Vec<usize>,
    rows_k: Vec<usize>,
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
        let ws = Work {
            rho: vec![0.0; 3 * nb * ns],
            w: vec![0.0; 3 * nb * ns],
            ht: vec![0.0; 3 * n],
            rows_h: Vec::with_capacity(n),
            rows_k: Vec::with_capacity(n),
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
            g: vec![0.0; n * nb * ns],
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

    /// Entry (j, c) of candidate `s`'s G (columns as [`gram`](Self::gram)).
    #[inline]
    pub fn g(&self, s: usize, j: usize, c: usize) -> f64 {
        let at = |c: usize| self.g[(j * self.nb + c) * self.ns + s];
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
        /// S⁻¹, the innovation `e` and φ̂ before the update. Every loop runs over the
        /// candidates, so the AVX2 build does 4 of them per instruction (the same bits).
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
        let (m, n, ns) = (self.m, self.n, self.ns);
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
            for j in 0..n {
                for c in 0..nb {
                    self.g[(j * nb + c) * ns + s] = if j == c && c < m { 1.0 } else { 0.0 };
                }
            }
            for rc in 0..nb * nb {
                self.gram[rc * ns + s] = 0.0;
            }
            for c in 0..nb {
                self.rhs[c * ns + s] = 0.0;
            }
        }
        self.count += 1;
        for s in 0..ns {
            if self.active[s] && self.len[s] >= self.window {
                self.active[s] = false;
            }
        }
        let ws = &mut self.ws;
        // H's rows, contiguous, and the rows of G that matter (see the module's doc).
        for r in 0..3 {
            for j in 0..n {
                ws.ht[r * n + j] = h[(r, j)];
            }
        }
        ws.rows_h.clear();
        ws.rows_h.extend((0..n).filter(|&j| (0..3).any(|r| h[(r, j)] != 0.0)));
        ws.rows_k.clear();
        ws.rows_k.extend((0..n).filter(|&j| (0..3).any(|r| k[(j, r)] != 0.0)));
        let ks = k.as_slice(); // n × 3, column-major
        // The inactive candidates are carried along (their numbers are not read; a new
        // candidate starts from G(τ)), so that every loop runs over all of them.
        let cm = nb * ns;
        let (rho0, rest) = ws.rho.split_at_mut(cm);
        let (rho1, rho2) = rest.split_at_mut(cm);
        let (w0, rest) = ws.w.split_at_mut(cm);
        let (w1, w2) = rest.split_at_mut(cm);
        // ρ = H G + [0 I₃], column by column: Σⱼ over the rows in order (as a dot product).
        for c in 0..nb {
            let col = c * ns..(c + 1) * ns;
            let (r0, r1, r2) = (&mut rho0[col.clone()], &mut rho1[col.clone()], &mut rho2[col.clone()]);
            r0.fill(0.0);
            r1.fill(0.0);
            r2.fill(0.0);
            // Four rows of G per pass over the candidates: ρ stays in registers between them.
            for js in ws.rows_h.chunks(ROWS) {
                let row = |q: usize| {
                    let j = js[q];
                    (&self.g[(j * nb + c) * ns..(j * nb + c + 1) * ns], [ws.ht[j], ws.ht[n + j], ws.ht[2 * n + j]])
                };
                match js.len() {
                    4 => rho_rows::<4>(r0, r1, r2, [row(0), row(1), row(2), row(3)]),
                    3 => rho_rows::<3>(r0, r1, r2, [row(0), row(1), row(2)]),
                    2 => rho_rows::<2>(r0, r1, r2, [row(0), row(1)]),
                    _ => rho_rows::<1>(r0, r1, r2, [row(0)]),
                }
            }
            if c >= m {
                let r = match c - m {
                    0 => &mut *r0,
                    1 => &mut *r1,
                    _ => &mut *r2,
                };
                r.iter_mut().for_each(|v| *v += 1.0);
            }
            // W = S⁻¹ ρ.
            let (x0, x1, x2) = (&mut w0[col.clone()], &mut w1[col.clone()], &mut w2[col]);
            for (((((a, b), d), p), q), t) in
                x0.iter_mut().zip(x1.iter_mut()).zip(x2.iter_mut()).zip(&*r0).zip(&*r1).zip(&*r2)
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
        // G ← G − K ρ.
        for c in 0..nb {
            let col = c * ns..(c + 1) * ns;
            let (p, q, t) = (&rho0[col.clone()], &rho1[col.clone()], &rho2[col]);
            // Four rows per pass, ρ loaded once for them.
            for js in ws.rows_k.chunks(ROWS) {
                let at = |q: usize| {
                    let j = js[q];
                    ((j * nb + c) * ns..(j * nb + c + 1) * ns, [ks[j], ks[n + j], ks[2 * n + j]])
                };
                let g = &mut self.g;
                match js.len() {
                    4 => g_rows::<4>(g, [at(0), at(1), at(2), at(3)], p, q, t),
                    3 => g_rows::<3>(g, [at(0), at(1), at(2)], p, q, t),
                    2 => g_rows::<2>(g, [at(0), at(1)], p, q, t),
                    _ => g_rows::<1>(g, [at(0)], p, q, t),
                }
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

/// Rows of G per pass of [`rho_rows`].
const ROWS: usize = 4;

/// ρ += Σ_q h_q G_q over `J` rows of G (each with its H column h_q), in the order given: for
/// every candidate the same sums in the same order as one row at a time, with ρ loaded and
/// stored once for all `J`.
#[inline(always)]
fn rho_rows<const J: usize>(r0: &mut [f64], r1: &mut [f64], r2: &mut [f64], rows: [(&[f64], [f64; 3]); J]) {
    let ns = r0.len();
    let (r1, r2) = (&mut r1[..ns], &mut r2[..ns]);
    let g: [&[f64]; J] = std::array::from_fn(|q| &rows[q].0[..ns]);
    for s in 0..ns {
        let (mut a, mut b, mut d) = (r0[s], r1[s], r2[s]);
        for q in 0..J {
            let [h0, h1, h2] = rows[q].1;
            a += h0 * g[q][s];
            b += h1 * g[q][s];
            d += h2 * g[q][s];
        }
        r0[s] = a;
        r1[s] = b;
        r2[s] = d;
    }
}

/// G_q −= K_q ρ for `J` rows of G (their ranges in `g`, disjoint, and K's rows), ρ = (p, q, t)
/// loaded once for all: each entry by the same expression as one row at a time.
#[inline(always)]
fn g_rows<const J: usize>(
    g: &mut [f64],
    rows: [(std::ops::Range<usize>, [f64; 3]); J],
    p: &[f64],
    q: &[f64],
    t: &[f64],
) {
    let ns = p.len();
    let (q, t) = (&q[..ns], &t[..ns]);
    let k: [[f64; 3]; J] = std::array::from_fn(|r| rows[r].1);
    let gs = g.get_disjoint_mut(rows.map(|r| r.0)).expect("distinct rows of G");
    let gs: [&mut [f64]; J] = gs.map(|r| &mut r[..ns]);
    for s in 0..ns {
        let (a, b, d) = (p[s], q[s], t[s]);
        for r in 0..J {
            let [k0, k1, k2] = k[r];
            gs[r][s] -= k0 * a + k1 * b + k2 * d;
        }
    }
}

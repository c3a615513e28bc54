//! The polish where λ_max(G) is double (issue 12): the worst residuals form a circle, and
//! Danskin's subdifferential is parametrised by the moments of a measure on it (Overton 1988,
//! "On minimizing the maximum eigenvalue of a symmetric matrix"; Overton & Womersley 1993).
//!
//! # The optimality system
//!
//! Let G = ρ²M Mᵀ have the eigenvalues p₁ < τ, τ (τ double) with eigenvector v of p₁ and the
//! plane P = v^⊥ of τ, and N ⊥ P (N = n₁v). The inner maximisers (hard case at τ = λ_max) are the
//! circle r = αv + z, z ∈ P, ‖z‖ = s, with α = τn₁/(τ − p₁) (from (τI − G)r = τN) and
//! τs² = τ² − α²p₁ (from rᵀGr = τ², ‖φ‖ = 1). ½∂g_φ/∂uₖ at fixed φ = ρMᵀr/τ is
//! hₖ(r) = cₖᵀr + (ρ²/τ)Σⱼ(A_{k,j}ᵀr)(Mⱼᵀr), quadratic in r, so by Danskin's theorem the
//! subdifferential of F is {E_μ h(r) : μ a probability measure on the circle}, which depends
//! on μ only through its moments r̄ = E r ∈ ℝ³ and R = E rrᵀ ∈ Sym₃:
//! Dₖ = cₖᵀr̄ + (ρ²/τ) Σⱼ A_{k,j}ᵀ R Mⱼ + εₖ(uₖ − u₀ₖ).
//! A (r̄, R) is the moment pair of some μ on the circle iff vᵀr̄ = α, Rv = αr̄, tr R = α² + s²
//! and X = [1 r̄ᵀ; r̄ R] ⪰ 0: the constraints are those of the support; for the converse,
//! in a basis (v, E) the 3×3 block [1 mᵀ; m Z] (m = Eᵀr̄, Z = EᵀRE, tr Z = s²) is the
//! moment matrix of the SDP relaxation of a quadratic over the circle ‖z‖ = s, which is
//! exact (the S-lemma with one equality), so its feasible set is the convex hull of
//! {(z, zzᵀ)}. The realisation by at most 3 atoms is [`Polish::circle_atoms`].
//!
//! The optimality conditions, as a polynomial system in (u_I, α, τ, p₁, v, n₁, r̄, R):
//!
//! ```text
//! D_I = 0                                          (QP stationarity, ni)
//! α(τ − p₁) − τn₁ = 0                              (the circle's centre)
//! ‖v‖² = 1,  G(u) − τI − (p₁ − τ)vvᵀ = 0           (λ₁ = λ₂ = τ, v ⊥ their plane: 7)
//! N(u) − n₁v = 0                                   (N ⊥ the plane: 3)
//! vᵀr̄ − α = 0,  Rv − αr̄ = 0                        (μ on the plane vᵀr = α: 4)
//! τ tr R − τα² − τ² + α²p₁ = 0                     (μ on ‖r − αv‖ = s)
//! ```
//!
//! The 10 equations in (τ, p₁, v, n₁) leave 4 conditions on u, the codimension of "a double
//! eigenvalue (2) with N orthogonal to its plane (2)"; the 6 moment equations leave the 4
//! degrees of freedom of a measure's (m, Z) on the circle, fixed by D_I.
//!
//! # The reduced system Newton solves
//!
//! The inner quantities are taken from the eigendecomposition of G(u) at each iterate ([`Inner`]:
//! p₁ = λ₁ and v its eigenvector, τ = (λ₂ + λ₃)/2, n₁ = vᵀN, α = τn₁/(τ − p₁),
//! s² = τ − α²p₁/τ, a basis (e₁, e₂) of v^⊥ that is a smooth function of v), and the moments
//! are parametrised so that the 6 moment equations hold identically: r̄ = αv + m,
//! R = α²vvᵀ + α(vmᵀ + mvᵀ) + Σ Z_ab e_a e_bᵀ with m = y₁e₁ + y₂e₂, Z = ½[s² + y₃, 2y₄; 2y₄, s² − y₃]
//! ([`Inner::moments`]). What is left is square in (u_I, y), ni + 4 unknowns: D_I = 0 and the
//! 4 conditions on u, H₁₁ = H₂₂, H₁₂ = 0 for H = EᵀGE (λ₂ = λ₃) and EᵀN = 0 (N ⊥ the plane);
//! at a solution the polynomial system above holds. p₁ is a simple eigenvalue (τ − p₁ > 0), so
//! v and everything built on it are smooth in u, and the Jacobian is exact by first-order
//! perturbation of p₁ alone ([`Polish::reduced_system`], checked against central differences in
//! the unit test); the double pair enters only through its mean τ = (tr G − p₁)/2, which is
//! smooth too. The system is solved by a dense LU (ni + 4 ≤ 11 for the 7 surfaces). Measured
//! (callgrind, `loop-warm`, this Newton's inclusive instructions averaged over the 2,001 solves):
//! 44.3k for the 16-unknown polynomial system through its 14×14 Schur complement, 36.5k for this
//! one as first written, 31.0k with its assembly on symmetric 6-vectors; the same answers, and
//! 2.67 Newton steps per double warm answer (2.82 before). The certificate is unchanged in kind: the atoms of
//! [`Polish::circle_atoms`] are worst residuals whose convex combination of g_φ is a convex
//! under-estimator of F, so the Frank–Wolfe bound of [`Polish::certify_points`] holds for them.

use super::{DIVERGING_STEP, MAX_CHANGES, MAX_STEPS, Polish, Problem, WarmFailure, lu_fixed, lu_solve};
use crate::allocation::sym3::sym_eigen3;
use nalgebra::{Matrix3, Vector3};

/// Unknowns beyond the inactive u: the free moments y.
pub(super) const EXTRA: usize = 4;

/// The inner state of the double structure (module documentation).
#[derive(Debug, Clone, Copy)]
pub(super) struct Double {
    pub tau: f64,
    pub p1: f64,
    pub v: Vector3<f64>,
    pub n1: f64,
    pub alpha: f64,
    pub rbar: Vector3<f64>,
    pub rr: Matrix3<f64>,
}

impl Default for Double {
    fn default() -> Self {
        Self { tau: 0.0, p1: 0.0, v: Vector3::x(), n1: 0.0, alpha: 0.0, rbar: Vector3::zeros(), rr: Matrix3::zeros() }
    }
}

/// An orthonormal basis (e₁, e₂) of v^⊥ (v of unit length).
fn plane_basis(v: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
    let e = plane_basis_on(v, v.iamin());
    (e.0, e.1)
}

/// The basis of [`plane_basis`] built on the coordinate axis `axis`: e₁ = v × a/‖v × a‖,
/// e₂ = v × e₁ (a smooth function of v while the axis is kept, which the reduced system's
/// Jacobian differentiates), and ‖v × a‖.
fn plane_basis_on(v: &Vector3<f64>, axis: usize) -> (Vector3<f64>, Vector3<f64>, f64) {
    let w = v.cross(&Vector3::ith(axis, 1.0));
    let nw = w.norm();
    let e1 = w / nw;
    (e1, v.cross(&e1), nw)
}

/// The inner quantities of the double structure at the current u, from the eigendecomposition
/// of G(u) (module documentation): its eigenvalues λ (ascending) and vectors W, p₁ = λ₁ and v
/// its eigenvector (sign kept along a run), τ = (λ₂ + λ₃)/2, n₁ = vᵀN, α = τn₁/(τ − p₁),
/// s² = τ − α²p₁/τ, and the basis (e₁, e₂) of v^⊥ on the run's axis.
struct Inner {
    n: Vector3<f64>,
    g: Matrix3<f64>,
    lam: Vector3<f64>,
    w: Matrix3<f64>,
    v: Vector3<f64>,
    tau: f64,
    p1: f64,
    n1: f64,
    alpha: f64,
    s2: f64,
    e: [Vector3<f64>; 2],
    nw: f64,
    axis: usize,
}

impl Inner {
    /// The moments r̄ = αv + m, R = α²vvᵀ + α(vmᵀ + mvᵀ) + Σ Z_ab e_a e_bᵀ of the free moments
    /// y = (m₁, m₂, Z₁₁ − Z₂₂, Z₁₂) in the basis (v, e₁, e₂), tr Z = s²; and m, Z.
    fn moments(&self, y: &[f64; 4]) -> (Vector3<f64>, Matrix3<f64>, Vector3<f64>, [[f64; 2]; 2]) {
        circle_moments(&self.v, &self.e, self.alpha, self.s2, y)
    }

    /// y of the moments (r̄, R) in this basis (the inverse of [`Self::moments`] on the moment
    /// equations' solution set).
    fn free_moments(&self, rbar: &Vector3<f64>, rr: &Matrix3<f64>) -> [f64; 4] {
        let [e1, e2] = self.e;
        let (z11, z22, z12) = (e1.dot(&(rr * e1)), e2.dot(&(rr * e2)), e1.dot(&(rr * e2)));
        [e1.dot(rbar), e2.dot(rbar), z11 - z22, z12]
    }
}

/// The moments (r̄, R) of a measure on the circle αv + z, z ∈ span(e₁, e₂), ‖z‖² = s², from its
/// free moments y = (m₁, m₂, Z₁₁ − Z₂₂, Z₁₂) ([`Inner::moments`]); also m and Z.
fn circle_moments(
    v: &Vector3<f64>,
    e: &[Vector3<f64>; 2],
    alpha: f64,
    s2: f64,
    y: &[f64; 4],
) -> (Vector3<f64>, Matrix3<f64>, Vector3<f64>, [[f64; 2]; 2]) {
    let m = e[0] * y[0] + e[1] * y[1];
    let z = [[0.5 * (s2 + y[2]), y[3]], [y[3], 0.5 * (s2 - y[2])]];
    let mut rr = v * v.transpose() * (alpha * alpha) + (v * m.transpose() + m * v.transpose()) * alpha;
    for x in 0..2 {
        for w in 0..2 {
            rr += e[x] * e[w].transpose() * z[x][w];
        }
    }
    (v * alpha + m, rr, m, z)
}

/// x xᵀ as the 6-vector (x₀², x₁², x₂², x₀x₁, x₀x₂, x₁x₂) of a symmetric matrix's entries.
fn outer6(x: &Vector3<f64>) -> [f64; 6] {
    [x[0] * x[0], x[1] * x[1], x[2] * x[2], x[0] * x[1], x[0] * x[2], x[1] * x[2]]
}

/// x yᵀ + y xᵀ as the 6-vector of [`outer6`].
fn sym6(x: &Vector3<f64>, y: &Vector3<f64>) -> [f64; 6] {
    [
        2.0 * x[0] * y[0],
        2.0 * x[1] * y[1],
        2.0 * x[2] * y[2],
        x[0] * y[1] + x[1] * y[0],
        x[0] * y[2] + x[2] * y[0],
        x[1] * y[2] + x[2] * y[1],
    ]
}

/// x·y over 5 entries.
fn dot5(x: &[f64; 5], y: &[f64; 5]) -> f64 {
    x[0] * y[0] + x[1] * y[1] + x[2] * y[2] + x[3] * y[3] + x[4] * y[4]
}

/// ⟨X, T⟩ = Σ X_ab T_ab for X symmetric as in [`outer6`] and T as (T₀₀, T₁₁, T₂₂, T₀₁ + T₁₀,
/// T₀₂ + T₂₀, T₁₂ + T₂₁).
fn dot6(x: &[f64; 6], t: &[f64; 6]) -> f64 {
    x.iter().zip(t).map(|(a, b)| a * b).sum()
}

impl Polish {
    /// Dₖ = cₖᵀr̄ + (ρ²/τ)Σⱼ A_{k,j}ᵀ R Mⱼ + εₖ(uₖ − u₀ₖ) at the current M (in `mcol`), and
    /// its part s = Σⱼ A_{k,j}ᵀ R Mⱼ.
    fn double_d(&self, p: &Problem, k: usize, rbar: &Vector3<f64>, rr: &Matrix3<f64>, tau: f64) -> (f64, f64) {
        let mut s = 0.0;
        for &j in p.js(k) {
            s += p.a[k * p.q + j].dot(&(rr * self.mcol[j]));
        }
        (p.c[k].dot(rbar) + p.rho * p.rho / tau * s + p.eps[k] * (self.u[k] - p.u0[k]), s)
    }

    /// The double structure afresh at the current u for the crossover: τ the mean of the top
    /// two eigenvalues of G(u), p₁ and v the third eigenpair, n₁ = vᵀN, α from its equation, and
    /// the moments fitted to D_I = 0 by least squares over the measures' 4 degrees of freedom
    /// (a warm solve keeps the previous answer's). False if G has no separated top pair, or no
    /// circle (s² ≤ 0), or too few free surfaces to fix 4 moments.
    pub(super) fn double_init(&mut self, p: &Problem) -> bool {
        let (n, g) = self.eval(p);
        let (a, vecs) = sym_eigen3(&g);
        let tau = 0.5 * (a[1] + a[2]);
        let p1 = a[0];
        if !(tau > 0.0 && tau - p1 > 1e-9 * tau) {
            return false;
        }
        let v: Vector3<f64> = vecs.column(0).into_owned();
        let n1 = v.dot(&n);
        let alpha = tau * n1 / (tau - p1);
        let s2 = tau - alpha * alpha * p1 / tau;
        if s2.is_nan() || s2 <= 0.0 {
            return false;
        }
        let d = &mut self.dbl;
        (d.tau, d.p1, d.v, d.n1, d.alpha) = (tau, p1, v, n1, alpha);
        self.inact.clear();
        self.inact.extend((0..p.nf()).filter(|&k| self.act[k] == 0));
        if self.inact.len() < 4 {
            return false;
        }
        // Moments of y = (m₁, m₂, Z₁₁ − Z₂₂, Z₁₂) in the basis (v, e₁, e₂); D_I is affine in y.
        let (e1, e2) = plane_basis(&v);
        let moments = |y: [f64; 4]| {
            let (rbar, rr, _, _) = circle_moments(&v, &[e1, e2], alpha, s2, &y);
            (rbar, rr)
        };
        let (rb0, rr0) = moments([0.0; 4]);
        let mut ata = [0.0; 16];
        let mut atb = [0.0; 4];
        let cols: [(Vector3<f64>, Matrix3<f64>); 4] = std::array::from_fn(|c| {
            let mut y = [0.0; 4];
            y[c] = 1.0;
            let (rb, rr) = moments(y);
            (rb - rb0, rr - rr0)
        });
        for &k in &self.inact {
            let b = self.double_d(p, k, &rb0, &rr0, tau).0;
            let row: [f64; 4] = std::array::from_fn(|c| {
                let (rb, rr) = &cols[c];
                // D is affine in (r̄, R): its change without the constant ε-term.
                self.double_d(p, k, rb, rr, tau).0 - p.eps[k] * (self.u[k] - p.u0[k])
            });
            for x in 0..4 {
                atb[x] -= row[x] * b;
                for w in 0..4 {
                    ata[x * 4 + w] += row[x] * row[w];
                }
            }
        }
        if !lu_solve(&mut ata, &mut atb, 4) {
            return false;
        }
        (self.dbl.rbar, self.dbl.rr) = moments(atb);
        true
    }

    /// The inner quantities ([`Inner`]) at the current u, v's sign kept from `self.dbl.v` (the
    /// previous iterate's) and stored there; None if G has no separated simple p₁ below a top pair.
    fn double_inner(&mut self, p: &Problem, axis: usize) -> Option<Inner> {
        let (n, g) = self.eval(p);
        let (lam, w) = sym_eigen3(&g);
        let p1 = lam[0];
        let tau = 0.5 * (lam[1] + lam[2]);
        if !(tau > 0.0 && tau - p1 > 1e-9 * tau) {
            return None;
        }
        let mut v: Vector3<f64> = w.column(0).into_owned();
        if v.dot(&self.dbl.v) < 0.0 {
            v = -v;
        }
        self.dbl.v = v;
        let n1 = v.dot(&n);
        let alpha = tau * n1 / (tau - p1);
        let s2 = tau - alpha * alpha * p1 / tau;
        let (e1, e2, nw) = plane_basis_on(&v, axis);
        (nw > 1e-3).then_some(Inner { n, g, lam, w, v, tau, p1, n1, alpha, s2, e: [e1, e2], nw, axis })
    }

    avx2_twin! {
        /// Fill the reduced Newton system J Δ = −F in (u_I, y) at the current u (`inn` from
        /// [`Self::double_inner`] there); returns its size ni + 4. Equations: D_I = 0 with the
        /// moments of [`Inner::moments`], and the 4 conditions on u, H₁₁ − H₂₂ = 0, H₁₂ = 0
        /// (H = EᵀGE: λ₂ = λ₃) and EᵀN = 0 (N ⊥ the plane). The Jacobian is exact: with
        /// G_l = ∂G/∂u_l = ρ²(T_l + T_lᵀ), T_l = Σⱼ A_{l,j}Mⱼᵀ, first-order perturbation of the
        /// simple p₁ gives dp₁ = vᵀG_lv, dv = −Σ_{i=2,3} wᵢwᵢᵀG_lv/(λᵢ − p₁), and then
        /// dτ = (tr G_l − dp₁)/2, dn₁ = dvᵀN + vᵀc_l, dα, ds², de₁ = (I − e₁e₁ᵀ)(dv × a)/‖v × a‖,
        /// de₂ = dv × e₁ + v × de₁, dr̄ and dR by the product rule on [`Inner::moments`];
        /// ∂D_k/∂u_l = c_kᵀdr̄ + (ρ²/τ)(⟨dR, T_k⟩ + Σⱼ A_{k,j}ᵀRA_{l,j}) − (ρ²/τ²)dτ⟨R, T_k⟩ + ε_kδ_kl,
        /// dH_ab = de_aᵀGe_b + e_aᵀG_le_b + e_aᵀG de_b, d(e_aᵀN) = de_aᵀN + e_aᵀc_l
        /// (checked against central differences in the unit test).
        fn reduced_system / reduced_system_avx2 => reduced_system_flat(&mut self, p: &Problem, inn: &Inner, y: &[f64; 4]) -> usize;
    }

    avx2_twin! {
        /// The Newton step of [`Self::reduced_system`] solved at the fixed order M ≥ ni + 4: the
        /// system assembled straight into an M×M array on the stack (row stride M, padded with the
        /// identity as [`super::lu_padded`] pads it) and solved there by [`lu_fixed`], without the
        /// copy into and out of `jac`; the same operations on the same values, so the same bits
        /// as `reduced_system` + [`lu_solve`] (`double_step_matches_the_dense_system`). The step
        /// −J⁻¹F is left in `rhs`; returns ni + 4, or None if a pivot is zero or not finite.
        fn double_step<const M: usize> / double_step_avx2 => double_step_body(&mut self, p: &Problem, inn: &Inner, y: &[f64; 4]) -> Option<usize>;
    }

    #[inline(always)]
    fn double_step_body<const M: usize>(&mut self, p: &Problem, inn: &Inner, y: &[f64; 4]) -> Option<usize> {
        // Rows of 12 (M ≤ 12): whole 4-wide vectors in the row updates; the columns past M
        // hold zeros and stay zero, the other entries see the same operations.
        let mut a = [[0.0; 12]; M];
        let mut b = [0.0; M];
        let dim = self.reduced_system_body::<12>(p, inn, y, a.as_flattened_mut(), &mut b);
        for (r, row) in a.iter_mut().enumerate().skip(dim) {
            row[r] = 1.0;
        }
        if !lu_fixed(&mut a, &mut b) {
            return None;
        }
        self.rhs[..dim].copy_from_slice(&b[..dim]);
        Some(dim)
    }

    /// [`Self::reduced_system`] into `jac` and `rhs` (row stride ni + 4).
    #[inline(always)]
    fn reduced_system_flat(&mut self, p: &Problem, inn: &Inner, y: &[f64; 4]) -> usize {
        // Taken out of `self` for the body's borrow and put back (no allocation).
        let (mut jac, mut rhs) = (std::mem::take(&mut self.jac), std::mem::take(&mut self.rhs));
        let dim = self.reduced_system_body::<0>(p, inn, y, &mut jac, &mut rhs);
        (self.jac, self.rhs) = (jac, rhs);
        dim
    }

    /// The reduced system written into `jac` (row-major, row stride S, or ni + 4 when S = 0;
    /// with S > 0 `jac` must hold zeros, the 4 conditions' y-block is not written, and
    /// 4 ≤ ni ≤ 8) and `rhs`.
    #[inline(always)]
    fn reduced_system_body<const S: usize>(
        &mut self,
        p: &Problem,
        inn: &Inner,
        y: &[f64; 4],
        jac: &mut [f64],
        rhs: &mut [f64],
    ) -> usize {
        let ni = self.inact.len();
        let dim = ni + EXTRA;
        let st = if S == 0 { dim } else { S };
        // The u-block's rows are written 8 wide when S > 0 (4 ≤ ni ≤ 8, as `newton_double` has).
        assert!(S == 0 || (4..=8).contains(&ni) && S >= dim);
        let r2 = p.rho * p.rho;
        let (tau, p1, v, n1, alpha) = (inn.tau, inn.p1, inn.v, inn.n1, inn.alpha);
        let c = r2 / tau;
        let [e1, e2] = inn.e;
        let (rbar, rr, m, z) = inn.moments(y);
        // With S > 0 (S ≥ 12, ni ≤ 8): the y-columns of the D_I rows and σ_l by column, zero
        // past ni, for the u-block written row by row (below).
        let mut jy = [[0.0; EXTRA]; 8];
        let mut sig = [[0.0; 8]; 5];
        // T_k as the 6-vector t with ⟨X, T_k⟩ = Σ_q X_q t_q for a symmetric X ([`sym6`]).
        for &k in &self.inact {
            let t = if p.single {
                p.ak[k] * self.mcol[p.jk[k]].transpose()
            } else {
                let mut t = Matrix3::zeros();
                for &j in p.js(k) {
                    t += p.a[k * p.q + j] * self.mcol[j].transpose();
                }
                t
            };
            self.tk[k] =
                [t[(0, 0)], t[(1, 1)], t[(2, 2)], t[(0, 1)] + t[(1, 0)], t[(0, 2)] + t[(2, 0)], t[(1, 2)] + t[(2, 1)]];
        }
        let r6 = [rr[(0, 0)], rr[(1, 1)], rr[(2, 2)], rr[(0, 1)], rr[(0, 2)], rr[(1, 2)]];
        // ∂R/∂y (m = y₁e₁ + y₂e₂, Z₁₁ − Z₂₂ = y₃, Z₁₂ = y₄).
        let (e11, e22) = (outer6(&e1), outer6(&e2));
        let dy = [
            sym6(&(v * alpha), &e1),
            sym6(&(v * alpha), &e2),
            std::array::from_fn(|q| 0.5 * (e11[q] - e22[q])),
            sym6(&e1, &e2),
        ];
        // D_I and ∂D_I/∂y; ⟨R, T_k⟩ kept in `beta`.
        for (row, &k) in self.inact.iter().enumerate() {
            let t = &self.tk[k];
            let s = dot6(&r6, t);
            self.beta[k] = s;
            if p.single {
                // ∂Dₖ/∂uₖ's terms off the rank-10 product below: (ρ²/τ)a_kᵀRa_k + εₖ.
                self.diag[row] = c * p.ak[k].dot(&(rr * p.ak[k])) + p.eps[k];
            }
            rhs[row] = -(p.c[k].dot(&rbar) + c * s + p.eps[k] * (self.u[k] - p.u0[k]));
            let jr = [
                p.c[k].dot(&e1) + c * dot6(&dy[0], t),
                p.c[k].dot(&e2) + c * dot6(&dy[1], t),
                c * dot6(&dy[2], t),
                c * dot6(&dy[3], t),
            ];
            if S == 0 {
                jac[row * st + ni..row * st + dim].copy_from_slice(&jr);
            } else {
                // Written after the u-block's rows (below), which are written 8 wide.
                jy[row] = jr;
            }
        }
        let ge = [inn.g * e1, inn.g * e2];
        rhs[ni] = -(e1.dot(&ge[0]) - e2.dot(&ge[1]));
        rhs[ni + 1] = -e1.dot(&ge[1]);
        rhs[ni + 2] = -e1.dot(&inn.n);
        rhs[ni + 3] = -e2.dot(&inn.n);
        if S == 0 {
            for row in ni..dim {
                // The 4 conditions do not depend on y (a constant length: no memset call).
                jac[row * st + ni..row * st + ni + EXTRA].copy_from_slice(&[0.0; EXTRA]);
            }
        }
        let ax = Vector3::ith(inn.axis, 1.0);
        let tp = tau - p1;
        let w = [inn.w.column(1).into_owned(), inn.w.column(2).into_owned()];
        // Every column l is linear in G_l and c_l through five scalars σ = (dα, ds², δ₁, δ₂, dτ),
        // dv = δ₁w₂ + δ₂w₃ (δᵢ = −wᵢᵀG_lv/(λᵢ − p₁)): the vectors that multiply them are formed
        // once here. de₁ = Σᵢ δᵢ E₁ᵢ with E₁ᵢ = (I − e₁e₁ᵀ)(wᵢ × a)/‖v × a‖, de₂ = Σᵢ δᵢ E₂ᵢ with
        // E₂ᵢ = wᵢ × e₁ + v × E₁ᵢ, dm = Σᵢ δᵢ Mᵢ with Mᵢ = y₁E₁ᵢ + y₂E₂ᵢ, dr̄ = dα v + Σᵢ δᵢ(αwᵢ + Mᵢ),
        // and R = α²vvᵀ + α·sym(v, m) + Σ Z_ab e_a e_bᵀ gives dR = dα(2α vvᵀ + sym(v, m))
        // + ½ds²(e₁e₁ᵀ + e₂e₂ᵀ) + Σᵢ δᵢ Sᵢ, Sᵢ = sym(wᵢ, α²v + αm) + sym(Mᵢ, αv) + Σ_a sym(E_aᵢ, Σ_b Z_ab e_b),
        // sym(x, y) = xyᵀ + yxᵀ.
        let (vv, vm) = (outer6(&v), sym6(&v, &m));
        let ee: [f64; 6] = std::array::from_fn(|q| e11[q] + e22[q]);
        let (a1, av) = (v * (alpha * alpha) + m * alpha, v * alpha);
        let ze = [e1 * z[0][0] + e2 * z[0][1], e1 * z[1][0] + e2 * z[1][1]];
        let e1i: [Vector3<f64>; 2] = std::array::from_fn(|i| {
            let dxa = w[i].cross(&ax);
            (dxa - e1 * e1.dot(&dxa)) / inn.nw
        });
        let e2i: [Vector3<f64>; 2] = std::array::from_fn(|i| w[i].cross(&e1) + v.cross(&e1i[i]));
        let mi: [Vector3<f64>; 2] = std::array::from_fn(|i| e1i[i] * y[0] + e2i[i] * y[1]);
        let rbi: [Vector3<f64>; 2] = std::array::from_fn(|i| w[i] * alpha + mi[i]);
        let si: [[f64; 6]; 2] = std::array::from_fn(|i| {
            let parts = [sym6(&w[i], &a1), sym6(&mi[i], &av), sym6(&e1i[i], &ze[0]), sym6(&e2i[i], &ze[1])];
            std::array::from_fn(|q| parts[0][q] + parts[1][q] + parts[2][q] + parts[3][q])
        });
        let ra: [f64; 6] = std::array::from_fn(|q| vv[q] * (2.0 * alpha) + vm[q]);
        let rs: [f64; 6] = std::array::from_fn(|q| ee[q] * 0.5);
        // Row k of ∂D/∂u_l = c_kᵀdr̄ + (ρ²/τ)(⟨dR, T_k⟩ + Σⱼ A_{k,j}ᵀRA_{l,j}) − (ρ²/τ²)dτ⟨R, T_k⟩
        // + ε_kδ_kl is π_k·σ_l plus the direct and ε terms.
        for (row, &k) in self.inact.iter().enumerate() {
            let (ck, t) = (p.c[k], self.tk[k]);
            self.pi[row] = [
                ck.dot(&v) + c * dot6(&ra, &t),
                c * dot6(&rs, &t),
                ck.dot(&rbi[0]) + c * dot6(&si[0], &t),
                ck.dot(&rbi[1]) + c * dot6(&si[1], &t),
                -c / tau * self.beta[k],
            ];
        }
        // The 4 conditions' rows: dH_ab = de_aᵀGe_b + e_aᵀG_le_b + e_aᵀG de_b, d(e_aᵀN) = de_aᵀN + e_aᵀc_l,
        // their coefficients on δ₁, δ₂.
        let hi: [[f64; 4]; 2] = std::array::from_fn(|i| {
            let dh = |a: &Vector3<f64>, b: &Vector3<f64>, ga: &Vector3<f64>, gb: &Vector3<f64>| a.dot(gb) + ga.dot(b);
            [
                dh(&e1i[i], &e1i[i], &ge[0], &ge[0]) - dh(&e2i[i], &e2i[i], &ge[1], &ge[1]),
                dh(&e1i[i], &e2i[i], &ge[0], &ge[1]),
                e1i[i].dot(&inn.n),
                e2i[i].dot(&inn.n),
            ]
        });
        let (wn, gap) = ([w[0].dot(&inn.n), w[1].dot(&inn.n)], [inn.lam[1] - p1, inn.lam[2] - p1]);
        if S > 0 && p.single {
            // The columns below 8 wide, by lane l (surface inact[l], zeros past ni): a_l, M_{j_l}
            // and c_l by component, then σ_l and the 4 conditions' entries with the same
            // operations as the loop below (x·y = x₀y₀ + x₁y₁ + x₂y₂, as nalgebra's dot).
            let mut g = [[0.0; 8]; 9];
            for (col, &l) in self.inact.iter().enumerate() {
                let (a, mj, cl) = (p.ak[l], self.mcol[p.jk[l]], p.c[l]);
                for i in 0..3 {
                    (g[i][col], g[3 + i][col], g[6 + i][col]) = (a[i], mj[i], cl[i]);
                }
            }
            let mut hr = [[0.0; 8]; EXTRA];
            let d3 = |x: [f64; 3], y: &Vector3<f64>| x[0] * y[0] + x[1] * y[1] + x[2] * y[2];
            for l in 0..8 {
                let (a, mj, cl) =
                    ([g[0][l], g[1][l], g[2][l]], [g[3][l], g[4][l], g[5][l]], [g[6][l], g[7][l], g[8][l]]);
                let (a_v, m_v) = (d3(a, &v), d3(mj, &v));
                let (aw, mw) = ([d3(a, &w[0]), d3(a, &w[1])], [d3(mj, &w[0]), d3(mj, &w[1])]);
                let (ae, me) = ([d3(a, &e1), d3(a, &e2)], [d3(mj, &e1), d3(mj, &e2)]);
                let eg = |x: usize, y: usize| r2 * (ae[x] * me[y] + me[x] * ae[y]);
                let wgv = [r2 * (aw[0] * m_v + mw[0] * a_v), r2 * (aw[1] * m_v + mw[1] * a_v)];
                let dp1 = 2.0 * r2 * (a_v * m_v);
                let tr = 2.0 * r2 * (a[0] * mj[0] + a[1] * mj[1] + a[2] * mj[2]);
                let dtau = 0.5 * (tr - dp1);
                let delta = [-wgv[0] / gap[0], -wgv[1] / gap[1]];
                let dn1 = delta[0] * wn[0] + delta[1] * wn[1] + d3(cl, &v);
                let dalpha = ((dtau * n1 + tau * dn1) * tp - tau * n1 * (dtau - dp1)) / (tp * tp);
                let ds2 = dtau - (2.0 * alpha * dalpha * p1 + alpha * alpha * dp1) / tau
                    + alpha * alpha * p1 * dtau / (tau * tau);
                (sig[0][l], sig[1][l], sig[2][l], sig[3][l], sig[4][l]) = (dalpha, ds2, delta[0], delta[1], dtau);
                let h = |q: usize| delta[0] * hi[0][q] + delta[1] * hi[1][q];
                hr[0][l] = h(0) + eg(0, 0) - eg(1, 1);
                hr[1][l] = h(1) + eg(0, 1);
                hr[2][l] = h(2) + d3(cl, &e1);
                hr[3][l] = h(3) + d3(cl, &e2);
            }
            for (q, h) in hr.iter().enumerate() {
                // Columns 0..8 ⊂ 0..ni + 4; the y-block of these rows stays zero.
                let row = (ni + q) * st;
                jac[row..row + 8].copy_from_slice(h);
                jac[row + ni..row + dim].copy_from_slice(&[0.0; EXTRA]);
            }
        }
        for (col, &l) in self.inact.iter().enumerate() {
            if S > 0 && p.single {
                break;
            }
            let cl = p.c[l];
            // vᵀG_lv, wᵢᵀG_lv, tr G_l and e_aᵀG_le_b (H₁₁, H₂₂, H₁₂).
            let (dp1, wgv, tr, eg) = if p.single {
                // T_l = a_l M_{j_l}ᵀ has rank one: xᵀG_l y = ρ²((xᵀa)(Mᵀy) + (xᵀM)(aᵀy)).
                let (a, mj) = (p.ak[l], self.mcol[p.jk[l]]);
                let (a_v, m_v) = (a.dot(&v), mj.dot(&v));
                let (aw, mw) = ([a.dot(&w[0]), a.dot(&w[1])], [mj.dot(&w[0]), mj.dot(&w[1])]);
                let (ae, me) = ([a.dot(&e1), a.dot(&e2)], [mj.dot(&e1), mj.dot(&e2)]);
                let eg = |x: usize, y: usize| r2 * (ae[x] * me[y] + me[x] * ae[y]);
                let wgv = [r2 * (aw[0] * m_v + mw[0] * a_v), r2 * (aw[1] * m_v + mw[1] * a_v)];
                (2.0 * r2 * (a_v * m_v), wgv, 2.0 * r2 * a.dot(&mj), [eg(0, 0), eg(1, 1), eg(0, 1)])
            } else {
                let t = self.tk[l];
                let gl = Matrix3::new(2.0 * t[0], t[3], t[4], t[3], 2.0 * t[1], t[5], t[4], t[5], 2.0 * t[2]) * r2;
                let gv = gl * v;
                let eg = |x: usize, y: usize| inn.e[x].dot(&(gl * inn.e[y]));
                (v.dot(&gv), [w[0].dot(&gv), w[1].dot(&gv)], gl.trace(), [eg(0, 0), eg(1, 1), eg(0, 1)])
            };
            let dtau = 0.5 * (tr - dp1);
            let delta = [-wgv[0] / gap[0], -wgv[1] / gap[1]];
            let dn1 = delta[0] * wn[0] + delta[1] * wn[1] + v.dot(&cl);
            let dalpha = ((dtau * n1 + tau * dn1) * tp - tau * n1 * (dtau - dp1)) / (tp * tp);
            let ds2 = dtau - (2.0 * alpha * dalpha * p1 + alpha * alpha * dp1) / tau
                + alpha * alpha * p1 * dtau / (tau * tau);
            let sigma = [dalpha, ds2, delta[0], delta[1], dtau];
            if S == 0 {
                for (row, pi) in self.pi[..ni].iter().enumerate() {
                    jac[row * st + col] = dot5(pi, &sigma);
                }
                self.direct_terms(p, &rr, c, jac, st, col);
            } else {
                for (q, &x) in sigma.iter().enumerate() {
                    sig[q][col] = x;
                }
            }
            let h = |q: usize| delta[0] * hi[0][q] + delta[1] * hi[1][q];
            jac[ni * st + col] = h(0) + eg[0] - eg[1];
            jac[(ni + 1) * st + col] = h(1) + eg[2];
            jac[(ni + 2) * st + col] = h(2) + e1.dot(&cl);
            jac[(ni + 3) * st + col] = h(3) + e2.dot(&cl);
        }
        if S > 0 {
            // Row k of the u-block: π_k·σ_l for all l at once (the same sums as dot5), 8 wide
            // over the row's columns 0..8 ⊂ 0..ni + 4, then its y-columns over the tail.
            for (row, pi) in self.pi[..ni].iter().enumerate() {
                let r: [f64; 8] = std::array::from_fn(|l| {
                    pi[0] * sig[0][l] + pi[1] * sig[1][l] + pi[2] * sig[2][l] + pi[3] * sig[3][l] + pi[4] * sig[4][l]
                });
                jac[row * st..row * st + 8].copy_from_slice(&r);
                jac[row * st + ni..row * st + dim].copy_from_slice(&jy[row]);
            }
            for col in 0..ni {
                self.direct_terms(p, &rr, c, jac, st, col);
            }
        }
        dim
    }

    /// Add to column `col` (surface l) of the u-block its terms off π·σ: (ρ²/τ)Σⱼ A_{k,j}ᵀRA_{l,j}
    /// + ε_kδ_kl (`c` = ρ²/τ, row stride `st`).
    #[inline(always)]
    fn direct_terms(&self, p: &Problem, rr: &Matrix3<f64>, c: f64, jac: &mut [f64], st: usize, col: usize) {
        if p.single {
            // Σⱼ A_{k,j}ᵀRA_{l,j} and ε have their one term at l = k (`diag`).
            jac[col * st + col] += self.diag[col];
        } else {
            let l = self.inact[col];
            for (row, &k) in self.inact.iter().enumerate() {
                let mut direct = 0.0;
                for &j in p.js(k) {
                    if p.a_nz[l * p.q + j] {
                        direct += p.a[k * p.q + j].dot(&(rr * p.a[l * p.q + j]));
                    }
                }
                jac[row * st + col] += c * direct + if row == col { p.eps[k] } else { 0.0 };
            }
        }
    }

    /// The state of [`Double`] at the current u from `inn` and the free moments y (for
    /// [`Self::circle_atoms`] and the next warm start).
    fn set_double(&mut self, inn: &Inner, y: &[f64; 4]) {
        let (rbar, rr, _, _) = inn.moments(y);
        self.dbl = Double { tau: inn.tau, p1: inn.p1, v: inn.v, n1: inn.n1, alpha: inn.alpha, rbar, rr };
    }

    /// A measure of at most 3 atoms on the circle with the moments (r̄, R): the worst residuals
    /// rᵢ = αv + E zᵢ and weights wᵢ. In the basis (v, E), X = [1 mᵀ; m Z] ⪰ 0 with tr(QX) = 0,
    /// Q = diag(−s², 1, 1), s² = tr Z; from X = Σ pᵢpᵢᵀ (eigenvectors), two plane rotations of
    /// pairs with pᵢᵀQpᵢ of opposite signs give xᵢ with xᵢᵀQxᵢ = 0 (Sturm & Zhang 2003, Prop. 3),
    /// i.e. atoms zᵢ = xᵢ₁..₂ / xᵢ₀ on ‖z‖ = s with weights xᵢ₀². None when X is not
    /// positive semidefinite (the moment point outside the moment set).
    pub(super) fn circle_atoms(&self) -> Option<([Vector3<f64>; 3], [f64; 3], usize)> {
        let d = &self.dbl;
        let v = d.v.normalize();
        let (e1, e2) = plane_basis(&v);
        let e = [e1, e2];
        let m = [e1.dot(&d.rbar), e2.dot(&d.rbar)];
        let z = |a: usize, b: usize| e[a].dot(&(d.rr * e[b]));
        let (z11, z12, z22) = (z(0, 0), z(0, 1), z(1, 1));
        let s2 = z11 + z22;
        let x = Matrix3::new(1.0, m[0], m[1], m[0], z11, z12, m[1], z12, z22);
        let (lam, vecs) = sym_eigen3(&x);
        if lam[0].is_nan() || lam[0] < -1e-9 * lam[2].abs().max(1.0) {
            return None;
        }
        let mut pv: [Vector3<f64>; 3] = std::array::from_fn(|i| vecs.column(i) * lam[i].max(0.0).sqrt());
        let qf = |x: &Vector3<f64>, y: &Vector3<f64>| -s2 * x[0] * y[0] + x[1] * y[1] + x[2] * y[2];
        let tol = 1e-15 * (1.0 + s2);
        let mut done = [false; 3];
        for _ in 0..2 {
            let sig: [f64; 3] = std::array::from_fn(|i| qf(&pv[i], &pv[i]));
            let free = || (0..3).filter(|&i| !done[i]);
            let i = free().max_by(|&a, &b| sig[a].total_cmp(&sig[b]))?;
            let j = free().min_by(|&a, &b| sig[a].total_cmp(&sig[b]))?;
            if sig[i] <= tol || sig[j] >= -tol {
                break;
            }
            let b = qf(&pv[i], &pv[j]);
            // σⱼγ² + 2bγ + σᵢ = 0 has real roots since σᵢσⱼ < 0: γ = σᵢ/q, q = −(b ± √(b² − σᵢσⱼ))
            // with the sign of b (no cancellation).
            let q = -(b + b.signum() * (b * b - sig[i] * sig[j]).sqrt());
            let gamma = sig[i] / q;
            let c = (1.0 + gamma * gamma).sqrt();
            let (pi, pj) = (pv[i], pv[j]);
            pv[i] = (pi + pj * gamma) / c;
            pv[j] = (pj - pi * gamma) / c;
            done[i] = true;
        }
        let mut atoms = [Vector3::zeros(); 3];
        let mut w = [0.0; 3];
        let mut na = 0;
        for x in &pv {
            let x0 = x[0];
            if x0 * x0 > 1e-14 {
                atoms[na] = v * d.alpha + (e1 * x[1] + e2 * x[2]) / x0;
                w[na] = x0 * x0;
                na += 1;
            }
        }
        // Σ x₀² = X₀₀ = 1 up to roundoff; exactly 1 keeps Σ wᵢ g_{φᵢ} a convex combination (below F).
        let sum: f64 = w[..na].iter().sum();
        if sum.is_nan() || sum <= 0.0 {
            return None;
        }
        w[..na].iter_mut().for_each(|x| *x /= sum);
        Some((atoms, w, na))
    }

    /// Newton on the double structure's reduced system ([`Self::reduced_system`]) from its
    /// current state (u and the moments of `dbl`), with the active-set changes of the k-point
    /// method, until the certificate with the atoms of [`Self::circle_atoms`] holds.
    pub(super) fn newton_double(&mut self, p: &Problem, steps: &mut u32) -> Option<f64> {
        let nf = p.nf();
        let axis = self.dbl.v.iamin();
        let Some(mut inn) = self.double_inner(p, axis) else {
            return self.failed(WarmFailure::NoCircle);
        };
        if inn.s2.is_nan() || inn.s2 <= 0.0 {
            // No circle at the start (the warm path's new u): the cold solve.
            return self.failed(WarmFailure::NoCircle);
        }
        let mut y = inn.free_moments(&self.dbl.rbar, &self.dbl.rr);
        let mut changes = 0u32;
        loop {
            self.inact.clear();
            self.inact.extend((0..nf).filter(|&k| self.act[k] == 0));
            if self.inact.len() < 4 {
                return self.failed(WarmFailure::TooFewInactive);
            }
            if *steps >= MAX_STEPS {
                return self.failed(WarmFailure::Budget);
            }
            // At its own order (ni ≤ 7 in the paper's problems), as lu_solve would pad it.
            let solved = match self.inact.len() + EXTRA {
                ..=9 => self.double_step::<9>(p, &inn, &y),
                10 => self.double_step::<10>(p, &inn, &y),
                11 => self.double_step::<11>(p, &inn, &y),
                _ => {
                    let dim = self.reduced_system(p, &inn, &y);
                    lu_solve(&mut self.jac[..dim * dim], &mut self.rhs[..dim], dim).then_some(dim)
                }
            };
            let Some(dim) = solved else {
                return self.failed(WarmFailure::Singular);
            };
            let ni = self.inact.len();
            *steps += 1;
            // Apply the step; its size relative to the point (u to its box, y to s and s²).
            let x = &self.rhs[..dim];
            let s2 = inn.s2.abs().max(1e-300);
            let mut rel: f64 = 0.0;
            for (row, &k) in self.inact.iter().enumerate() {
                rel = rel.max(x[row].abs() / (p.hi[k] - p.lo[k]));
                self.u[k] += x[row];
            }
            for q in 0..4 {
                rel = rel.max(x[ni + q].abs() / if q < 2 { s2.sqrt() } else { s2 });
                y[q] += x[ni + q];
            }
            if !rel.is_finite() {
                return self.failed(WarmFailure::Singular);
            }
            if rel > self.step_check() {
                if *steps >= self.give_up && rel > DIVERGING_STEP {
                    return self.failed(WarmFailure::Diverging);
                }
                let Some(next) = self.double_inner(p, axis) else {
                    return self.failed(WarmFailure::NoCircle);
                };
                inn = next;
                continue;
            }
            let mut out = false;
            for &k in &self.inact {
                if self.u[k] < p.lo[k] {
                    (self.u[k], self.act[k], out) = (p.lo[k], -1, true);
                } else if self.u[k] > p.hi[k] {
                    (self.u[k], self.act[k], out) = (p.hi[k], 1, true);
                }
            }
            let Some(next) = self.double_inner(p, axis) else {
                return self.failed(WarmFailure::NoCircle);
            };
            inn = next;
            if out {
                changes += 1;
                if changes > MAX_CHANGES {
                    return self.failed(WarmFailure::Changes);
                }
                continue;
            }
            self.set_double(&inn, &y);
            if self.stage {
                // An intermediate homotopy stage (see [`Polish::homotopy`]).
                return Some(f64::NAN);
            }
            // The moment point outside the moment set: not this structure (the cold solve).
            let Some((atoms, w, na)) = self.circle_atoms() else {
                return self.failed(WarmFailure::MomentSet);
            };
            let tau = [self.dbl.tau; 3];
            // G, N and the eigendecomposition at this u are the iterate's (`mcol` too).
            let eig = (inn.lam, inn.w);
            if let Some(lambda) = self.certify_at(p, &inn.n, &inn.g, &eig, &atoms[..na], &tau[..na], &w[..na]) {
                return Some(lambda);
            }
            if rel > 1e-12 {
                continue;
            }
            changes += 1;
            if changes > MAX_CHANGES {
                return self.failed(WarmFailure::Changes);
            }
            if !self.release_worst_bound(p) {
                return self.failed(WarmFailure::NotCertified);
            }
            let Some(next) = self.double_inner(p, axis) else {
                return self.failed(WarmFailure::NoCircle);
            };
            inn = next;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::tests::{RHO, arbitrary_start, assert_jacobian, solver_for_jacobian_tests};
    use super::super::{Polish, problem};
    use super::*;
    use nalgebra::DVector;

    /// The reduced system's Jacobian against central differences of its residual, at an
    /// arbitrary point (not a solution), one bound active.
    #[test]
    fn double_jacobian_matches_finite_differences() {
        let mut eff = DVector::from_element(7, 1.0);
        eff[1] = 0.4;
        let s = solver_for_jacobian_tests(eff);
        let p = problem(&s.ws, s.b_unc.len(), RHO);
        let mut pol = Polish::new(7, 7);
        arbitrary_start(&mut pol, &p);
        let y0 = [0.3, -0.7, 0.45, 0.2];
        let inn = pol.double_inner(&p, 0).expect("a simple p₁");
        assert!(inn.s2.abs() > 1e-3 && inn.lam[2] - inn.lam[1] > 1e-3 * inn.lam[2], "a generic point");
        let y = std::cell::Cell::new(y0);
        let residual = |pol: &mut Polish| -> (Vec<f64>, Vec<f64>) {
            let inn = pol.double_inner(&p, 0).expect("a simple p₁");
            let dim = pol.reduced_system(&p, &inn, &y.get());
            (pol.jac[..dim * dim].to_vec(), pol.rhs[..dim].iter().map(|x| -x).collect())
        };
        let (jac, _) = residual(&mut pol);
        let ni = pol.inact.len();
        let shift = |pol: &mut Polish, c: usize, h: f64| {
            if c < ni {
                pol.u[pol.inact[c]] += h;
            } else {
                let mut v = y.get();
                v[c - ni] += h;
                y.set(v);
            }
        };
        assert_jacobian(&mut pol, &jac, ni + EXTRA, residual, shift, "double");
    }

    /// The fused step ([`Polish::double_step`], assembled into an M×M array) against the dense
    /// system in `jac` solved by [`lu_solve`], to the bit, at orders ni + 4 = 11, 10, 9 and 8 with
    /// M the order itself and padded (M = 11, 12); a copy of J with one entry changed gives
    /// another step (the comparison can fail); the baseline build of the body agrees with the
    /// AVX2 twin. The problem has one surface per A_{k,j}: its
    /// columns 8 wide (`single`), and again through the general path with `single` cleared.
    #[test]
    fn double_step_matches_the_dense_system() {
        let mut eff = DVector::from_element(7, 1.0);
        eff[1] = 0.4;
        let s = solver_for_jacobian_tests(eff);
        let single = problem(&s.ws, s.b_unc.len(), RHO);
        assert!(single.single, "the 8-wide columns are exercised");
        let mut general = problem(&s.ws, s.b_unc.len(), RHO);
        general.single = false;
        let mut pol = Polish::new(7, 7);
        for (p, active) in [&single, &general].into_iter().flat_map(|p| (0..4).map(move |a| (p, a))) {
            arbitrary_start(&mut pol, p);
            let y = [0.3, -0.7, 0.45, 0.2];
            for k in 0..7 {
                pol.act[k] = if k < active { 1 } else { 0 };
            }
            pol.inact.clear();
            pol.inact.extend((0..7).filter(|&k| pol.act[k] == 0));
            let inn = pol.double_inner(p, 0).expect("a simple p₁");
            let dim = pol.reduced_system(p, &inn, &y);
            assert_eq!(dim, 11 - active);
            let (mut jac, mut dense) = (pol.jac[..dim * dim].to_vec(), pol.rhs[..dim].to_vec());
            let rhs0 = dense.clone();
            assert!(lu_solve(&mut jac.clone(), &mut dense, dim));
            let bits = |x: &[f64]| x.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
            let fused: Vec<Vec<f64>> = (0..3)
                .map(|variant| {
                    pol.rhs.fill(f64::NAN);
                    let d = match (variant, dim) {
                        (0, _) => pol.double_step::<11>(p, &inn, &y),
                        (1, _) => pol.double_step::<12>(p, &inn, &y),
                        (_, ..=9) => pol.double_step::<9>(p, &inn, &y),
                        (_, 10) => pol.double_step::<10>(p, &inn, &y),
                        _ => pol.double_step::<11>(p, &inn, &y),
                    };
                    assert_eq!(d, Some(dim));
                    pol.rhs[..dim].to_vec()
                })
                .collect();
            for (i, x) in fused.iter().enumerate() {
                assert_eq!(bits(x), bits(&dense), "order {dim}, variant {i}");
            }
            // The baseline build of the body against the dispatched one (AVX2 where the CPU has it).
            pol.rhs.fill(f64::NAN);
            assert_eq!(pol.double_step_body::<12>(p, &inn, &y), Some(dim));
            assert_eq!(bits(&pol.rhs[..dim]), bits(&dense), "baseline build, order {dim}");
            jac[dim + 1] *= 1.0 + 1e-9;
            let mut other = rhs0;
            assert!(lu_solve(&mut jac, &mut other, dim));
            assert_ne!(bits(&other), bits(&fused[2]), "a changed J gives another step");
        }
    }

    /// At a point of the double structure (moments from a measure on the circle), the reduced
    /// system's moments satisfy the moment equations: vᵀr̄ = α, Rv = αr̄, tr R = α² + s², and y
    /// round-trips through [`Inner::free_moments`].
    #[test]
    fn reduced_moments_lie_on_the_circle() {
        let mut eff = DVector::from_element(7, 1.0);
        eff[1] = 0.4;
        let s = solver_for_jacobian_tests(eff);
        let p = problem(&s.ws, s.b_unc.len(), RHO);
        let mut pol = Polish::new(7, 7);
        arbitrary_start(&mut pol, &p);
        let inn = pol.double_inner(&p, 1).expect("a simple p₁");
        let y = [0.3, -0.7, 0.45, 0.2];
        let (rbar, rr, _, _) = inn.moments(&y);
        let (v, a) = (inn.v, inn.alpha);
        assert!((v.dot(&rbar) - a).abs() < 1e-12 * (1.0 + a.abs()));
        assert!((rr * v - rbar * a).amax() < 1e-12 * (1.0 + rr.amax()));
        assert!((rr.trace() - a * a - inn.s2).abs() < 1e-12 * (1.0 + rr.amax()));
        let y2 = inn.free_moments(&rbar, &rr);
        assert!((0..4).all(|q| (y2[q] - y[q]).abs() < 1e-12), "{y2:?} {y:?}");
    }

    /// The atoms reproduce the moments they came from, and lie on the circle.
    #[test]
    fn circle_atoms_reproduce_the_moments() {
        let mut pol = Polish::new(7, 7);
        let v = Vector3::new(0.3, -0.8, 0.5).normalize();
        let (e1, e2) = plane_basis(&v);
        let (alpha, s) = (0.7, 1.9);
        // A measure of four atoms on the circle (weights, angles), its moments, then atoms back.
        let mu = [(0.1, 0.3), (0.4, 1.9), (0.2, 3.0), (0.3, 4.4)];
        let on = |t: f64| v * alpha + (e1 * t.cos() + e2 * t.sin()) * s;
        let rbar: Vector3<f64> = mu.iter().map(|&(w, t)| on(t) * w).sum();
        let rr: Matrix3<f64> = mu.iter().map(|&(w, t)| on(t) * on(t).transpose() * w).sum();
        pol.dbl = Double { alpha, v, rbar, rr, ..Double::default() };
        let (atoms, w, na) = pol.circle_atoms().expect("inside the moment set");
        assert!(na <= 3);
        let rb2: Vector3<f64> = (0..na).map(|i| atoms[i] * w[i]).sum();
        let rr2: Matrix3<f64> = (0..na).map(|i| atoms[i] * atoms[i].transpose() * w[i]).sum();
        assert!((rb2 - rbar).amax() < 1e-12 && (rr2 - rr).amax() < 1e-12, "{rb2} {rbar} {rr2} {rr}");
        for r in &atoms[..na] {
            assert!((v.dot(r) - alpha).abs() < 1e-12 && ((r - v * alpha).norm() - s).abs() < 1e-12);
        }
        // A second moment the circle cannot carry (Z ⋡ m mᵀ): no atoms.
        pol.dbl.rr = rbar * rbar.transpose() - (e1 * e1.transpose() - e2 * e2.transpose()) * 0.5;
        assert!(pol.circle_atoms().is_none());
    }
}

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
//! Unknowns (16 + the inactive u): u_I, α, v_c, τ, p₁, the other v (2), n₁, r̄ (3), R (6). Equations:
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
//! degrees of freedom of a measure's (m, Z) on the circle, fixed by D_I. Square and
//! polynomial; the Jacobian is exact ([`Polish::double_system`], checked against central
//! differences in the unit test); it is solved through the Schur complement of a diagonal
//! block — ∂D/∂u (per-surface structure), α in the centre equation and v's largest component
//! in the norm equation — a 14×14 system. The smaller system of the inner quantities from
//! the eigendecomposition (u_I and 4 moments) would cut more, but its Jacobian needs the
//! second-order perturbation of a double eigenvalue; this keeps the polynomial system and its
//! exact Jacobian and only orders it for the elimination. The certificate is unchanged in kind: the atoms of
//! [`Polish::circle_atoms`] are worst residuals whose convex combination of g_φ is a convex
//! under-estimator of F, so the Frank–Wolfe bound of [`Polish::certify_points`] holds for them.

use super::{DIVERGING_STEP, MAX_CHANGES, MAX_STEPS, Polish, Problem, STEP_CHECK, lu_solve, schur_solve};
use crate::allocation::sym3::sym_eigen3;
use nalgebra::{Matrix3, Vector3};

/// The symmetric 3×3 entries in the order the system stores R and the equation G − … = 0.
const SYM: [(usize, usize); 6] = [(0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2)];

/// Unknowns beyond the inactive u.
pub(super) const EXTRA: usize = 16;

/// Offsets after u_I of the unknowns [α, v_c, τ, p₁, the other two v, n₁, r̄, R] (c the
/// largest |v| component, [`v_cols`]) and of the equations [centre, ‖v‖, G (6), N (3), vᵀr̄,
/// Rv (3), trace]. α, v_c and their equations come first: the centre row α(τ − p₁) − τn₁ and
/// the row ‖v‖² − 1 (sign-scaled so its pivot 2|v_c| is positive) have no entry in u_I or in
/// each other's unknown, and no D_I row has an α or v entry, so both join the diagonal block
/// of the Schur complement, which is then 14×14 rather than 16×16 (measured).
const IA: usize = 0;
const IT: usize = 2;
const IP: usize = 3;
const IN1: usize = 6;
const IRB: usize = 7;
const IRR: usize = 10;
const EV: usize = 1;
const EG: usize = 2;
const EN: usize = 8;
const ER: usize = 11;
const ERV: usize = 12;
const ETR: usize = 15;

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

/// The columns (after u_I) of v's three components: the largest in magnitude at 1, the
/// others at 4 and 5; and that component's index.
fn v_cols(v: &Vector3<f64>) -> ([usize; 3], usize) {
    let c = v.iamax();
    let mut cols = [1; 3];
    let mut other = 4;
    for (x, col) in cols.iter_mut().enumerate() {
        if x != c {
            (*col, other) = (other, other + 1);
        }
    }
    (cols, c)
}

/// An orthonormal basis (e₁, e₂) of v^⊥ (v of unit length).
fn plane_basis(v: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
    let i = v.iamin();
    let mut ax = Vector3::zeros();
    ax[i] = 1.0;
    let e1 = v.cross(&ax).normalize();
    (e1, v.cross(&e1))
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

    /// The double structure afresh at the current u: τ the mean of the top two eigenvalues of
    /// G(u), p₁ and v the third eigenpair (v's sign kept from the previous state), n₁ = vᵀN,
    /// α from its equation; the moments kept (`keep`, the warm path) or fitted to D_I = 0 by
    /// least squares over the measures' 4 degrees of freedom (the crossover). False if G has no
    /// separated top pair, or no circle (s² ≤ 0), or too few free surfaces to fix 4 moments.
    pub(super) fn double_init(&mut self, p: &Problem, keep: bool) -> bool {
        let (n, g) = self.eval(p);
        let (a, vecs) = sym_eigen3(&g);
        let tau = 0.5 * (a[1] + a[2]);
        let p1 = a[0];
        if !(tau > 0.0 && tau - p1 > 1e-9 * tau) {
            return false;
        }
        let mut v: Vector3<f64> = vecs.column(0).into_owned();
        if keep && v.dot(&self.dbl.v) < 0.0 {
            v = -v;
        }
        let n1 = v.dot(&n);
        let alpha = tau * n1 / (tau - p1);
        let s2 = tau - alpha * alpha * p1 / tau;
        if s2.is_nan() || s2 <= 0.0 {
            return false;
        }
        let d = &mut self.dbl;
        (d.tau, d.p1, d.v, d.n1, d.alpha) = (tau, p1, v, n1, alpha);
        if keep {
            return true;
        }
        self.inact.clear();
        self.inact.extend((0..p.nf()).filter(|&k| self.act[k] == 0));
        if self.inact.len() < 4 {
            return false;
        }
        // Moments of y = (m₁, m₂, Z₁₁ − Z₂₂, Z₁₂) in the basis (v, e₁, e₂); D_I is affine in y.
        let (e1, e2) = plane_basis(&v);
        let moments = |y: [f64; 4]| {
            let em = e1 * y[0] + e2 * y[1];
            let z = [[0.5 * (s2 + y[2]), y[3]], [y[3], 0.5 * (s2 - y[2])]];
            let e = [e1, e2];
            let mut rr = v * v.transpose() * (alpha * alpha) + (v * em.transpose() + em * v.transpose()) * alpha;
            for x in 0..2 {
                for w in 0..2 {
                    rr += e[x] * e[w].transpose() * z[x][w];
                }
            }
            (v * alpha + em, rr)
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

    /// Fill the Newton system J Δ = −F of the double structure at the current point
    /// (unknowns [u_I, α, v_c, τ, p₁, v_others, n₁, r̄, R], equations in the order of the module
    /// documentation); returns its size. With ∂G/∂u_l = ρ²Σⱼ(A_{l,j}Mⱼᵀ + MⱼA_{l,j}ᵀ):
    /// ∂Dₖ/∂u_l = (ρ²/τ)Σⱼ A_{k,j}ᵀRA_{l,j} + εₖδₖₗ, ∂Dₖ/∂τ = −(ρ²/τ²)Σⱼ A_{k,j}ᵀRMⱼ,
    /// ∂Dₖ/∂r̄ = cₖᵀ, ∂Dₖ/∂R_ab = (ρ²/τ)Σⱼ(A_{k,j,a}M_{j,b} + [a ≠ b] A_{k,j,b}M_{j,a});
    /// the other rows are polynomials of degree ≤ 3 whose derivatives are written out below.
    pub(super) fn double_system(&mut self, p: &Problem, n: &Vector3<f64>, g: &Matrix3<f64>) -> usize {
        let ni = self.inact.len();
        let dim = ni + EXTRA;
        let Double { tau, p1, v, n1, alpha, rbar, rr } = self.dbl;
        let (vc, lead) = v_cols(&v);
        let vcol = vc.map(|x| ni + x);
        // Every entry written below is written at every call (the pattern depends on dim and
        // v's leading component only).
        let layout = dim * 3 + lead + 1;
        if self.jac_double != layout {
            self.jac[..dim * dim].iter_mut().for_each(|x| *x = 0.0);
            self.jac_double = layout;
        }
        let r2 = p.rho * p.rho;
        let (it, ip, in1, ia, irb, irr) = (ni + IT, ni + IP, ni + IN1, ni + IA, ni + IRB, ni + IRR);
        for (row, &k) in self.inact.iter().enumerate() {
            let (d, s) = self.double_d(p, k, &rbar, &rr, tau);
            self.rhs[row] = -d;
            let jr = &mut self.jac[row * dim..(row + 1) * dim];
            for (col, &l) in self.inact.iter().enumerate() {
                let mut t = 0.0;
                for &j in p.js(k) {
                    if p.a_nz[l * p.q + j] {
                        t += p.a[k * p.q + j].dot(&(rr * p.a[l * p.q + j]));
                    }
                }
                jr[col] = r2 / tau * t;
            }
            jr[row] += p.eps[k];
            jr[it] = -r2 / (tau * tau) * s;
            for x in 0..3 {
                jr[irb + x] = p.c[k][x];
            }
            for (q, &(a, b)) in SYM.iter().enumerate() {
                let mut t = 0.0;
                for &j in p.js(k) {
                    let (ak, mj) = (p.a[k * p.q + j], self.mcol[j]);
                    t += ak[a] * mj[b];
                    if a != b {
                        t += ak[b] * mj[a];
                    }
                }
                jr[irr + q] = r2 / tau * t;
            }
        }
        for (q, &(a, b)) in SYM.iter().enumerate() {
            let row = ni + EG + q;
            let dab = f64::from(u8::from(a == b));
            self.rhs[row] = -(g[(a, b)] - tau * dab - (p1 - tau) * v[a] * v[b]);
            let jr = &mut self.jac[row * dim..(row + 1) * dim];
            for (col, &l) in self.inact.iter().enumerate() {
                let mut t = 0.0;
                for &j in p.js(l) {
                    let (al, mj) = (p.a[l * p.q + j], self.mcol[j]);
                    t += al[a] * mj[b] + mj[a] * al[b];
                }
                jr[col] = r2 * t;
            }
            jr[it] = -dab + v[a] * v[b];
            jr[ip] = -v[a] * v[b];
            for c in 0..3 {
                let dv = if a == c { v[b] } else { 0.0 } + if b == c { v[a] } else { 0.0 };
                jr[vcol[c]] = -(p1 - tau) * dv;
            }
        }
        let row = ni + EV;
        let sg = v[lead].signum();
        self.rhs[row] = -sg * (v.norm_squared() - 1.0);
        for c in 0..3 {
            self.jac[row * dim + vcol[c]] = sg * 2.0 * v[c];
        }
        for a in 0..3 {
            let row = ni + EN + a;
            self.rhs[row] = -(n[a] - n1 * v[a]);
            let jr = &mut self.jac[row * dim..(row + 1) * dim];
            for (col, &l) in self.inact.iter().enumerate() {
                jr[col] = p.c[l][a];
            }
            jr[in1] = -v[a];
            jr[vcol[a]] = -n1;
        }
        let row = ni;
        self.rhs[row] = -(alpha * (tau - p1) - tau * n1);
        let jr = &mut self.jac[row * dim..(row + 1) * dim];
        (jr[it], jr[ip], jr[in1], jr[ia]) = (alpha - n1, -alpha, -tau, tau - p1);
        let row = ni + ER;
        self.rhs[row] = -(v.dot(&rbar) - alpha);
        let jr = &mut self.jac[row * dim..(row + 1) * dim];
        for c in 0..3 {
            jr[vcol[c]] = rbar[c];
            jr[irb + c] = v[c];
        }
        jr[ia] = -1.0;
        let rv = rr * v;
        for a in 0..3 {
            let row = ni + ERV + a;
            self.rhs[row] = -(rv[a] - alpha * rbar[a]);
            let jr = &mut self.jac[row * dim..(row + 1) * dim];
            for c in 0..3 {
                jr[vcol[c]] = rr[(a, c)];
            }
            jr[ia] = -rbar[a];
            jr[irb + a] = -alpha;
            for (q, &(b, c)) in SYM.iter().enumerate() {
                // (Rv)_a = Σ_b R_ab v_b, with R_bc = R_cb one unknown.
                jr[irr + q] = if a == b { v[c] } else { 0.0 } + if a == c && b != c { v[b] } else { 0.0 };
            }
        }
        let row = ni + ETR;
        let tr = rr.trace();
        self.rhs[row] = -(tau * tr - tau * alpha * alpha - tau * tau + alpha * alpha * p1);
        let jr = &mut self.jac[row * dim..(row + 1) * dim];
        (jr[it], jr[ip], jr[ia]) = (tr - alpha * alpha - 2.0 * tau, alpha * alpha, 2.0 * alpha * (p1 - tau));
        for q in 0..3 {
            jr[irr + q] = tau;
        }
        dim
    }

    /// Apply the solved step (in `rhs`); returns its size relative to the point.
    fn double_apply(&mut self, p: &Problem) -> f64 {
        let ni = self.inact.len();
        let x = &self.rhs[..ni + EXTRA];
        let mut rel: f64 = 0.0;
        for (row, &k) in self.inact.iter().enumerate() {
            rel = rel.max(x[row].abs() / (p.hi[k] - p.lo[k]));
            self.u[k] += x[row];
        }
        let d = &mut self.dbl;
        let rs = d.rr.trace().abs().sqrt().max(1e-300);
        let vc = v_cols(&d.v).0;
        let dv = Vector3::new(x[ni + vc[0]], x[ni + vc[1]], x[ni + vc[2]]);
        let drb = Vector3::new(x[ni + IRB], x[ni + IRB + 1], x[ni + IRB + 2]);
        let mut drr = Matrix3::zeros();
        for (q, &(a, b)) in SYM.iter().enumerate() {
            drr[(a, b)] = x[ni + IRR + q];
            drr[(b, a)] = x[ni + IRR + q];
        }
        let ts = d.tau.abs().max(1e-300);
        rel = rel.max(x[ni + IT].abs() / ts).max(x[ni + IP].abs() / ts).max(dv.norm());
        rel =
            rel.max(x[ni + IN1].abs() / rs).max(x[ni + IA].abs() / rs).max(drb.norm() / rs).max(drr.amax() / (rs * rs));
        d.tau += x[ni + IT];
        d.p1 += x[ni + IP];
        d.v += dv;
        d.n1 += x[ni + IN1];
        d.alpha += x[ni + IA];
        d.rbar += drb;
        d.rr += drr;
        rel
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

    /// Newton on the double structure from its current state, with the active-set changes of
    /// the k-point method, until the certificate with the atoms of [`Self::circle_atoms`] holds.
    pub(super) fn newton_double(&mut self, p: &Problem, steps: &mut u32) -> Option<f64> {
        let nf = p.nf();
        let mut changes = 0u32;
        loop {
            self.inact.clear();
            self.inact.extend((0..nf).filter(|&k| self.act[k] == 0));
            if self.inact.len() < 4 || *steps >= MAX_STEPS {
                return None;
            }
            let (n, g) = self.eval(p);
            let dim = self.double_system(p, &n, &g);
            // Through the Schur complement of the diagonal ∂D/∂u block (per-surface structure).
            let (jac, rhs) = (&mut self.jac[..dim * dim], &mut self.rhs[..dim]);
            let ni = self.inact.len();
            let solved = match schur_solve(jac, rhs, dim, ni + 2, &mut self.schur) {
                Some(ok) => ok,
                None => {
                    // The dense fallback may overwrite the matrix (n > 24).
                    self.jac_double = 0;
                    lu_solve(jac, rhs, dim)
                }
            };
            if !solved {
                return None;
            }
            *steps += 1;
            let rel = self.double_apply(p);
            if !rel.is_finite() {
                return None;
            }
            if rel > STEP_CHECK {
                if *steps >= self.give_up && rel > DIVERGING_STEP {
                    return None;
                }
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
            if out {
                changes += 1;
                if changes > MAX_CHANGES {
                    return None;
                }
                continue;
            }
            // The moment point outside the moment set: not this structure (the cold solve).
            let (atoms, w, na) = self.circle_atoms()?;
            let tau = [self.dbl.tau; 3];
            if let Some(lambda) = self.certify_points(p, &atoms[..na], &tau[..na], &w[..na]) {
                return Some(lambda);
            }
            if rel > 1e-12 {
                continue;
            }
            changes += 1;
            if changes > MAX_CHANGES || !self.release_worst_bound(p) {
                return None;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::tests::{RHO, arbitrary_start, assert_jacobian, solver_for_jacobian_tests};
    use super::super::{Polish, problem};
    use super::*;
    use nalgebra::DVector;

    /// The double system's Jacobian against central differences of its residual, at an
    /// arbitrary point (not a solution), one bound active.
    #[test]
    fn double_jacobian_matches_finite_differences() {
        let mut eff = DVector::from_element(7, 1.0);
        eff[1] = 0.4;
        let s = solver_for_jacobian_tests(eff);
        let p = problem(&s.ws, s.b_unc.len(), RHO);
        let mut pol = Polish::new(7, 7);
        arbitrary_start(&mut pol, &p);
        pol.dbl = Double {
            tau: 2.3,
            p1: 0.7,
            v: Vector3::new(0.3, -0.8, 0.5),
            n1: -0.4,
            alpha: 1.1,
            rbar: Vector3::new(0.2, 0.9, -0.6),
            rr: Matrix3::new(1.3, 0.2, -0.1, 0.2, 0.8, 0.35, -0.1, 0.35, 1.7),
        };
        let residual = |pol: &mut Polish| -> (Vec<f64>, Vec<f64>) {
            let (n, g) = pol.eval(&p);
            let dim = pol.double_system(&p, &n, &g);
            (pol.jac[..dim * dim].to_vec(), pol.rhs[..dim].iter().map(|x| -x).collect())
        };
        let (jac, _) = residual(&mut pol);
        let ni = pol.inact.len();
        let dim = ni + EXTRA;
        let vc = v_cols(&pol.dbl.v).0;
        let shift = |pol: &mut Polish, c: usize, h: f64| {
            let d = &mut pol.dbl;
            match c {
                c if c < ni => pol.u[pol.inact[c]] += h,
                c if c == ni + IA => d.alpha += h,
                c if c == ni + IT => d.tau += h,
                c if c == ni + IP => d.p1 += h,
                c if c < ni + IN1 => d.v[vc.iter().position(|&x| x == c - ni).unwrap()] += h,
                c if c == ni + IN1 => d.n1 += h,
                c if c < ni + IRR => d.rbar[c - ni - IRB] += h,
                c => {
                    let (a, b) = SYM[c - ni - IRR];
                    d.rr[(a, b)] += h;
                    if a != b {
                        d.rr[(b, a)] += h;
                    }
                }
            }
        };
        assert_jacobian(&mut pol, &jac, dim, residual, shift, "double");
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

//! The exact warm start and polish of [`RftcaFast`] (issue 12): Newton's method on the
//! optimality system of the minimax form of RFTCA, accepted only under an exact certificate.
//!
//! # The minimax form (SPEC §3, the paper's Eq. 10)
//!
//! With N(u) = BWu − d and M(u) = [B₁Wu … B_qWu] (σ-scaled as in [`RftcaFast`], M = M₀ +
//! Σₖ uₖAₖ linear in u), RFTCA is min over the box of
//! F(u) = max_{‖φ‖≤1} g_φ(u) + Σ εₖ(uₖ − u₀ₖ)², g_φ(u) = ‖N(u) + ρM(u)φ‖².
//! Each g_φ is a convex quadratic in u. The worst φ lies in the range of Mᵀ: φ = ρMᵀr/τ
//! for the worst residual r = N + ρMφ ∈ ℝ³ and the multiplier τ of ‖φ‖ ≤ 1, so with
//! G = ρ²M Mᵀ a maximiser is a solution (r, τ) of
//!
//! ```text
//! (τI − G) r = τN,   rᵀG r = τ²          (inner stationarity and ‖φ‖ = 1),
//! ```
//!
//! the global one when τ ≥ λ_max(G). At the optimum the inner problem is almost always in
//! the trust-region *hard case* τ = λ_max(G), N ⊥ v_max (measured: 4,000 of 4,002 solves of
//! the paper loop), where it has two maximisers r± = r₀ ± s v_max and F has a kink.
//! Danskin's theorem: u* is optimal iff, for the maximisers r₁ … r_k at u* (k ≤ 2 for a
//! simple λ_max) and convex weights w, u* minimises the convex QP
//! Σᵢ wᵢ g_{φᵢ}(u) + Σ εₖ(uₖ − u₀ₖ)² over the box. Where λ_max is double (N ⊥ its plane) the
//! maximisers form a circle and the weights a measure on it: the moment system of
//! `rftca_double.rs` ([`double`]), same certificate with the measure's ≤ 3 atoms.
//!
//! # Newton on a smooth square system
//!
//! With the active bounds fixed, the unknowns are the inactive uₖ, (rᵢ, τᵢ) for each of the
//! k maximisers and, for k = 2, the weight w (w₁ = w, w₂ = 1 − w); the equations are the
//! inner stationarity of each maximiser (4 each), equal values ‖r₁‖² = ‖r₂‖² (k = 2), and
//! the QP's stationarity on the inactive set,
//! Dₖ = Σᵢ wᵢ [cₖᵀrᵢ + (ρ²/τᵢ) Σⱼ (A_{k,j}ᵀrᵢ)(Mⱼᵀrᵢ)] + εₖ(uₖ − u₀ₖ) = 0 (½∂g/∂uₖ at fixed φᵢ).
//! All of it is polynomial in the unknowns, the Jacobian exact (formulas at
//! [`Polish::newton_system`]); at a strict hard-case optimum (s > 0, 0 < w < 1) it is
//! nonsingular, so Newton converges quadratically from the previous control step's answer.
//! Between Newton runs the active set and the structure change as a primal active-set
//! method would: an inactive uₖ that leaves its box is fixed at the bound, an active one
//! whose multiplier has the wrong sign is released, w outside [0, 1] drops to the one
//! maximiser of larger weight (k = 1), and a k = 1 point whose τ < λ_max(G) (a maximiser
//! that is not the global one) goes over to the hard case (k = 2).
//!
//! # The certificate (what makes an answer exact)
//!
//! For any φᵢ with ‖φᵢ‖ ≤ 1, w ∈ [0, 1] and u in the box, q(v) = Σᵢ wᵢ g_{φᵢ}(v) + ε-term
//! is convex and below F(v) everywhere (a max is at least any convex combination), so
//! L = q(u) + Σₖ min(∂ₖq(u)(loₖ − uₖ), ∂ₖq(u)(hiₖ − uₖ)) ≤ min_box q ≤ F* (the linearisation
//! of a convex function bounds it below; the Frank–Wolfe gap). An upper bound is
//! U = F(u), with r²(u) from the S-lemma dual of [`max_over_gram`] (an upper bound on the
//! worst case, tight at its minimiser). The answer is accepted only when U − L ≤ 1e-11 +
//! 1e-9·|U|, the cold barrier's own stopping tolerance on its gap bound νμ
//! ([`super::GAP_ABS`], [`super::GAP_REL`]), so a warm answer is as exact as a cold one;
//! the λ reported is that dual upper bound on r²(u). Otherwise the cold solve answers.

use super::{GAP_ABS, GAP_REL, RftcaFast, Status, Workspace};
use crate::allocation::sym3::sym_eigen3;
use nalgebra::{Matrix3, Vector3};

#[path = "rftca_double.rs"]
mod double;
use double::Double;

/// Newton steps of one warm solve (all active-set and structure changes included).
pub(super) const MAX_STEPS: u32 = 10;
/// Steps after which a Newton run still making relative steps above [`DIVERGING_STEP`] is given up.
const DIVERGING: u32 = 4;
/// See [`DIVERGING`]. Measured in the paper loops (`tests/rftca_polish.rs`, callgrind's
/// `loop-warm`): 1.0 rather than 1e-2 lets 38–57 more steps per loop be answered warm (the
/// certificate decides, so no less exact) at 123,504 instructions per solve against 130,006;
/// no limit (MAX_STEPS alone) answers 3 more but costs 130,556.
const DIVERGING_STEP: f64 = 1.0;
/// The warm solve's data homotopy ([`Polish::homotopy`]): its Newton steps in all (the first
/// run's included), and the smallest step in s.
const HOMOTOPY_STEPS: u32 = 20;
const HOMOTOPY_MIN_STEP: f64 = 1.0 / 8.0;
/// Failed stages (the first run's included) after which the homotopy is left for the cold solve
/// with its early crossover. Measured on the gateway's step loop (`peer` driver `loop-step`,
/// estimator on; README "Gateway", session 8): where the homotopy fails, its stages stall at a
/// structure or active-set change (a canard's rate bound, λ_max turning double) and halving the
/// step in s does not pass it, while a cold solve there takes 8–20 steps; the homotopies that
/// answer mostly need one failed stage. A first run that fails by spending its step budget
/// (oscillating, measured: a canard crossing its rate bound and back at each step, where the
/// optimum's λ_max is double) leaves at once: halving the step in s gives the same oscillation
/// (`loop-step`: solves of 40 Newton steps or more 17 → 8, 73,334 → 72,499 instructions per
/// solve; paper loop warm 58,221 → 58,421).
const HOMOTOPY_FAILS: u32 = 2;
/// A first run that fails where N₀ moved by more than this fraction of Σₖ ‖cₖ‖ (hiₖ − loₖ), the
/// reach of the whole box in moment space ([`demand_jump`]), leaves the homotopy at once: the
/// answer's active set is then far from the previous one (at the gateway's reference steps,
/// |Δd_des| ≈ 3.3 against a reach of about 32 in the rate window, most surfaces move to other
/// rate bounds), the stages stall at the changes and the cold solve takes 6–11 Newton steps.
/// Measured on the step loop (`peer` driver, README "Gateway", session 9): its reference edges
/// are at about 10 % of the reach, its other changes at most 3.5 %; 0.05 (thresholds of 4.6 % and
/// 6.2 % alike; 1.5 % makes the step loop's p99 worse, 21) takes the Newton steps' p99 from 19 to
/// 9 without the estimator and 20 to 19 with it, the paper loop's steps unchanged (mean 3.14,
/// p99 13).
const JUMP_FRAC: f64 = 0.05;
/// The [`DIVERGING`] count of the homotopy's first run (Newton from the previous answer on p): 2
/// rather than 4 hands a run still making relative steps above 1 to the homotopy sooner
/// (measured in the paper loops: p99 of the Newton steps per solve 16 → 14–15, `loop-warm`
/// 73,821 → 73,694 instructions per solve, the same fallbacks).
const FIRST_GIVE_UP: u32 = 2;
/// An intermediate stage of the homotopy is solved to this relative step (its solution only
/// starts the next stage; the last one is solved to the certificate).
const STAGE_STEP: f64 = 1e-1;
/// Active-set and structure changes of one warm solve.
const MAX_CHANGES: u32 = 6;
/// Newton steps and changes of an early crossover's polish with the primal active-set steps
/// ([`Guess::active_set`]). Measured on the 400 bench problems from the point after μ stage 1
/// (README "The cold path, fourth round"): 10 steps and 6 changes certify 311 (55 runs out of
/// steps; before the re-centring), 20 and 6 certify 367 (2 out of steps, 19 out of changes), 20
/// and 10 certify 385 (2 and 1).
pub(super) const ACTIVE_SET_STEPS: u32 = 20;
const ACTIVE_SET_CHANGES: u32 = 10;
/// A Newton step that would carry a free surface more than this fraction of its box width out
/// of the box is not taken: the surface joins the active set first ([`Polish::join_blocking`]).
/// A smaller overshoot is taken and clipped ([`Polish::clip_to_box`]). (0.1, 1e-12 and 1: 311,
/// 311 and 310 of 400 certified from μ stage 1, before the re-centring.)
const JOIN_FRAC: f64 = 0.1;
/// A step this small (relative) leaves an error of about its square in u and its fourth power in
/// J near the optimum: time to check the certificate (measured in the paper loops: from 1e-3
/// rather than 1e-5, 0.1 fewer Newton steps per warm answer, the same answers; 1e-4 rather
/// than 1e-3: in `loop-warm` the certificate after a step in [1e-4, 1e-3) failed 415 of 415
/// times for k ≤ 2 points and 491 of 496 for the double structure, each a wasted evaluation).
const STEP_CHECK: f64 = 1e-4;
/// A barrier point counts as hard case when (τ − λ_max)/τ is below this.
const HARD_GAP: f64 = 1e-4;
/// λ_max(G) counts as double when the second eigenvalue is within this fraction of it. Measured
/// in the paper loop (fault case 1, about 6 to 13 s): λ_max is double at the optimum to 1e-10
/// relative, N ⊥ its eigenspace, and the maximisers form a circle; the k ≤ 2 point system here
/// is singular there, so the crossover takes the moment system of [`double`] instead, and a warm
/// solve keeps the structure of the point it starts from.
const DOUBLE_GAP: f64 = 1e-6;
/// A free surface within this fraction of its box width of a bound counts as active.
const ACTIVE_FRAC: f64 = 1e-7;

/// Thresholds for reading a structure off a barrier point (the crossover): a surface within
/// `active` (a fraction of its box width) of a bound is put on it; the hard case is taken when
/// τ − λ_max(G) ≤ `hard`, a double λ_max when λ₁ − λ₂ ≤ `double` (each at least the converged
/// point's [`ACTIVE_FRAC`], [`HARD_GAP`]·τ, [`DOUBLE_GAP`]·λ₁).
#[derive(Debug, Clone, Copy)]
pub(super) struct Guess {
    pub active: f64,
    pub hard: f64,
    pub double: f64,
    /// Steps after which a run still making relative steps above [`DIVERGING_STEP`] is given up.
    pub give_up: u32,
    /// A guessed double λ_max that fails is retried as k ≤ 2 points.
    pub retry: bool,
    /// The k ≤ 2 point Newton as a primal active-set method from a coarse point: surfaces a
    /// step would carry out of the box join the active set before it is taken, a single
    /// maximiser is re-centred at the new u, and the budget is [`ACTIVE_SET_STEPS`] steps and
    /// [`ACTIVE_SET_CHANGES`] changes.
    pub active_set: bool,
}

impl Guess {
    /// At the barrier's converged answer.
    pub const CONVERGED: Guess =
        Guess { active: ACTIVE_FRAC, hard: 0.0, double: 0.0, give_up: DIVERGING, retry: false, active_set: false };
}

/// Counters of the warm path since construction (for measurement).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct PolishStats {
    /// Warm solves tried (a previous answer with the same free set existed).
    pub attempts: u64,
    /// Warm solves whose certificate held (the others fell back to the cold solve).
    pub accepted: u64,
    /// Newton steps of the warm path, accepted or not.
    pub steps: u64,
    /// Polishes of a cold answer tried, and certified.
    pub crossovers: u64,
    pub crossovers_certified: u64,
    /// Of those: warm answers and certified crossovers with a double λ_max(G) (`rftca_double.rs`).
    pub double_accepted: u64,
    pub double_crossovers: u64,
    pub double_crossovers_certified: u64,
    /// Newton steps of the crossovers, certified or not.
    pub crossover_steps: u64,
    /// Warm solves whose first Newton run (from the previous answer on the new problem) failed,
    /// so that the data homotopy went on (`Polish::homotopy`), and those it answered (counted
    /// in `accepted` too).
    pub homotopies: u64,
    pub homotopies_certified: u64,
}

/// Why the last warm solve did not answer (measurement: `RftcaFast::last_warm_failure`, the
/// classification of the paper loops' fallbacks in `tests/rftca_polish.rs`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WarmFailure {
    /// No certified previous answer to start from (first solve, or the last cold one's polish
    /// was not certified).
    NoPrevious,
    /// The free set changed (a surface lost or recovered, or pinned by lo = hi).
    FreeSet,
    /// The demand's scale σ changed.
    Scale,
    /// Still making relative steps above 1 after the give-up count (2 in the first run, 4 after).
    Diverging,
    /// The step budget of one Newton run (10) spent.
    Budget,
    /// More than 6 active-set or structure changes in one Newton run.
    Changes,
    /// The Newton system singular or not finite.
    Singular,
    /// Double structure: G has no separated simple p₁ below a top pair, or no circle (s² ≤ 0).
    NoCircle,
    /// Double structure: the moments outside the moment set (no atoms on the circle).
    MomentSet,
    /// Too few inactive surfaces for the structure (k = 2: none; double: fewer than 4).
    TooFewInactive,
    /// Converged, not certified, and no bound or structure change left to try.
    NotCertified,
}

/// The certificate of a polished answer, in the units of λ, for the demand d the solver
/// allocated for (d_des scaled into the attainable set): lower ≤ min_box F ≤ F(u) ≤ upper,
/// F(u) = r²(u; d) + Σ εₖ(uₖ − u₀ₖ)².
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Certificate {
    pub lower: f64,
    pub upper: f64,
    /// Certified with a double λ_max(G) (the circle's atoms, `rftca_double.rs`) rather than k ≤ 2 points.
    pub double: bool,
}

/// The problem data of one solve (the σ-scaled workspace of [`RftcaFast`], free surfaces only).
pub(super) struct Problem<'a> {
    pub rho: f64,
    pub q: usize,
    pub c: &'a [Vector3<f64>],
    /// A_{k,j}, flat [k·q + j], with its sparsity.
    pub a: &'a [Vector3<f64>],
    pub a_nz: &'a [bool],
    pub nz: &'a [usize],
    pub nz_off: &'a [usize],
    /// The per-surface structure (exactly one j = j_k per free surface, no two the same):
    /// then a_k = A_{k,j_k} and j_k per free surface, contiguous, and ∂Dₖ/∂u_l = 0 for k ≠ l;
    /// the assembly loops use these instead of the sparsity lists (same sums, one term each).
    pub single: bool,
    pub ak: &'a [Vector3<f64>],
    pub jk: &'a [usize],
    pub m0: &'a [Vector3<f64>],
    pub n0: Vector3<f64>,
    pub lo: &'a [f64],
    pub hi: &'a [f64],
    pub u0: &'a [f64],
    pub eps: &'a [f64],
}

impl Problem<'_> {
    fn nf(&self) -> usize {
        self.lo.len()
    }

    fn js(&self, k: usize) -> &[usize] {
        &self.nz[self.nz_off[k]..self.nz_off[k + 1]]
    }
}

/// State and work arrays of the warm path.
pub(super) struct Polish {
    /// A previous certified point exists for the free set `free` and scale σ (an uncertified
    /// barrier point is kept too, for the record, but not started from: measured, Newton from
    /// it mostly fails where the crossover did).
    valid: bool,
    free: Vec<usize>,
    sigma: f64,
    /// The point: u (free surfaces), where each sat in its box, and the active bounds
    /// (−1 lower, +1 upper, 0 inactive).
    u: Vec<f64>,
    frac: Vec<f64>,
    act: Vec<i8>,
    /// Number of maximisers k, their (rᵢ, τᵢ), and the weight w of the first.
    k: usize,
    r: [Vector3<f64>; 2],
    tau: [f64; 2],
    w: f64,
    /// The double structure instead of the k points (λ_max(G) double, [`double`]), its state.
    double: bool,
    dbl: Double,
    // Work arrays.
    mcol: Vec<Vector3<f64>>,
    inact: Vec<usize>,
    /// Per maximiser i and free surface k, flat [i·m + k]: βᵢₖ = ρ²Σⱼ(A_{k,j}ᵀrᵢ)(Mⱼᵀrᵢ),
    /// gᵢₖ = ∂(Grᵢ)/∂uₖ = ρ²Σⱼ(A_{k,j}Mⱼᵀrᵢ + MⱼA_{k,j}ᵀrᵢ), hᵢₖ = cₖᵀrᵢ + βᵢₖ/τᵢ
    /// ([`Self::per_surface`], for the dense system only: `schur_step_single` forms its own).
    beta: Vec<f64>,
    gk: Vec<Vector3<f64>>,
    h: Vec<f64>,
    /// Gradient of the certificate's QP at u (free surfaces).
    grad: Vec<f64>,
    jac: Vec<f64>,
    /// The double structure's reduced system (`rftca_double.rs`): T_k = Σⱼ A_{k,j}Mⱼᵀ per free
    /// surface as the 6-vector of its `dot6`; per inactive row the diagonal's own terms of ∂D/∂u
    /// (per-surface structure), and the row's coefficients on the 5 scalars each column of
    /// ∂D/∂u is linear in.
    tk: Vec<[f64; 6]>,
    diag: Vec<f64>,
    pi: Vec<[f64; 5]>,
    rhs: Vec<f64>,
    /// D⁻¹B and D⁻¹b₁ of the Schur complement onto the unknowns after u_I ((r, τ, w);
    /// [`schur_solve`]).
    schur: Vec<f64>,
    m: usize,
    /// [`DIVERGING`], or the crossover's [`Guess::give_up`].
    give_up: u32,
    /// The crossover's [`Guess::active_set`] (false on the warm path and at the barrier's end).
    active_set: bool,
    pub(super) stats: PolishStats,
    /// The certificate of the last solve, when the polish answered it (σ-scaled).
    pub(super) last: Option<Certificate>,
    /// Why the last Newton run gave up (set where it returns None).
    pub(super) fail: WarmFailure,
    /// Why the last warm solve did not answer (None: it answered, or no warm solve yet).
    pub(super) warm_fail: Option<WarmFailure>,
    /// The homotopy's data ([`Homotopy`]).
    hom: Homotopy,
    /// Solving an intermediate homotopy stage: converged at a relative step of [`STAGE_STEP`],
    /// structure checked, no certificate.
    stage: bool,
}

/// The data homotopy of a warm solve whose Newton run from the previous answer fails
/// ([`Polish::homotopy`]): the previous solve's N₀ and box, the state it was solved in, and the
/// stage box (work arrays; taken out of the struct while a stage's [`Problem`] borrows them).
#[derive(Default)]
struct Homotopy {
    /// N₀ and the box of the problem of the kept point (the previous answer).
    n0: Vector3<f64>,
    lo: Vec<f64>,
    hi: Vec<f64>,
    /// The kept point's u and active set, and the stage box.
    u: Vec<f64>,
    act: Vec<i8>,
    stage_lo: Vec<f64>,
    stage_hi: Vec<f64>,
}

/// The inner state of a point (k maximisers or the double structure), saved across a homotopy stage.
#[derive(Clone, Copy)]
struct Inner {
    k: usize,
    r: [Vector3<f64>; 2],
    tau: [f64; 2],
    w: f64,
    double: bool,
    dbl: Double,
}

impl Polish {
    pub(super) fn new(m: usize, q: usize) -> Self {
        let n = m + SCHUR_MAX;
        Self {
            valid: false,
            free: Vec::with_capacity(m),
            sigma: 1.0,
            u: vec![0.0; m],
            frac: vec![0.0; m],
            act: vec![0; m],
            k: 1,
            r: [Vector3::zeros(); 2],
            tau: [0.0; 2],
            w: 1.0,
            double: false,
            dbl: Double::default(),
            mcol: vec![Vector3::zeros(); q],
            inact: Vec::with_capacity(m),
            beta: vec![0.0; 2 * m],
            gk: vec![Vector3::zeros(); 2 * m],
            h: vec![0.0; 2 * m],
            grad: vec![0.0; m],
            jac: vec![0.0; n * n],
            tk: vec![[0.0; 6]; m],
            diag: vec![0.0; m],
            pi: vec![[0.0; 5]; m],
            rhs: vec![0.0; n],
            schur: vec![0.0; m * (SCHUR_MAX + 1)],
            m,
            give_up: DIVERGING,
            active_set: false,
            stats: PolishStats::default(),
            last: None,
            fail: WarmFailure::NoPrevious,
            warm_fail: None,
            hom: Homotopy {
                n0: Vector3::zeros(),
                lo: vec![0.0; m],
                hi: vec![0.0; m],
                u: vec![0.0; m],
                act: vec![0; m],
                stage_lo: vec![0.0; m],
                stage_hi: vec![0.0; m],
            },
            stage: false,
        }
    }

    pub(super) fn invalidate(&mut self) {
        self.valid = false;
    }

    avx2_twin! {
        /// N(u) and G(u) = ρ²M Mᵀ at the current u, with the columns of M in `mcol`.
        fn eval / eval_avx2 => eval_body(&mut self, p: &Problem) -> (Vector3<f64>, Matrix3<f64>);
    }

    #[inline(always)]
    fn eval_body(&mut self, p: &Problem) -> (Vector3<f64>, Matrix3<f64>) {
        let mut n = p.n0;
        self.mcol.copy_from_slice(p.m0);
        if p.single {
            for (k, (&j, a)) in p.jk.iter().zip(p.ak).enumerate() {
                let u = self.u[k];
                n += p.c[k] * u;
                self.mcol[j] += a * u;
            }
        } else {
            for k in 0..p.nf() {
                let u = self.u[k];
                n += p.c[k] * u;
                for &j in p.js(k) {
                    self.mcol[j] += p.a[k * p.q + j] * u;
                }
            }
        }
        // G = ρ²Σⱼ MⱼMⱼᵀ by its upper triangle (00, 01, 02, 11, 12, 22; xy = yx to the bit).
        let mut s = [0.0; 6];
        for mj in &self.mcol {
            let [x, y, z] = [mj[0], mj[1], mj[2]];
            s[0] += x * x;
            s[1] += x * y;
            s[2] += x * z;
            s[3] += y * y;
            s[4] += y * z;
            s[5] += z * z;
        }
        let g = Matrix3::new(s[0], s[1], s[2], s[1], s[3], s[4], s[2], s[4], s[5]);
        (n, g * (p.rho * p.rho))
    }

    avx2_twin! {
        /// β, g and h of every (maximiser, free surface) at the current M (see the fields).
        fn per_surface / per_surface_avx2 => per_surface_body(&mut self, p: &Problem);
    }

    #[inline(always)]
    fn per_surface_body(&mut self, p: &Problem) {
        let r2 = p.rho * p.rho;
        if p.single {
            // One term per surface: a = a_k, M_j = M_{j_k}.
            for i in 0..self.k {
                let (r, ti) = (self.r[i], self.tau[i]);
                for (k, (&j, a)) in p.jk.iter().zip(p.ak).enumerate() {
                    let mj = self.mcol[j];
                    let (ar, mr) = (a.dot(&r), mj.dot(&r));
                    let o = i * self.m + k;
                    self.beta[o] = r2 * (ar * mr);
                    self.gk[o] = (a * mr + mj * ar) * r2;
                    self.h[o] = p.c[k].dot(&r) + r2 * (ar * mr) / ti;
                }
            }
            return;
        }
        for i in 0..self.k {
            let r = self.r[i];
            for k in 0..p.nf() {
                let (mut beta, mut gk) = (0.0, Vector3::zeros());
                for &j in p.js(k) {
                    let a = p.a[k * p.q + j];
                    let (ar, mr) = (a.dot(&r), self.mcol[j].dot(&r));
                    beta += ar * mr;
                    gk += a * mr + self.mcol[j] * ar;
                }
                let o = i * self.m + k;
                self.beta[o] = r2 * beta;
                self.gk[o] = gk * r2;
                self.h[o] = p.c[k].dot(&r) + r2 * beta / self.tau[i];
            }
        }
    }

    fn weight(&self, i: usize) -> f64 {
        match (self.k, i) {
            (1, _) => 1.0,
            (_, 0) => self.w,
            _ => 1.0 - self.w,
        }
    }

    avx2_twin! {
        /// Fill the Newton system J Δ = −F at the current point (unknowns [u_I, r₁, τ₁, (r₂, τ₂,
        /// w)], equations [D_I, E₁, e₁, (E₂, e₂, V)]); returns its size.
        ///
        /// Eᵢ = τᵢrᵢ − Grᵢ − τᵢN, eᵢ = rᵢᵀGrᵢ − τᵢ², V = ‖r₁‖² − ‖r₂‖², Dₖ as in the module
        /// documentation. Derivatives, with βᵢₖ, gᵢₖ, hᵢₖ as in [`Polish`]:
        /// ∂Dₖ/∂u_l = Σᵢ wᵢ(ρ²/τᵢ)Σⱼ(A_{k,j}ᵀrᵢ)(A_{l,j}ᵀrᵢ) + εₖδₖₗ, ∂Dₖ/∂rᵢ = wᵢ(cₖ + gᵢₖ/τᵢ),
        /// ∂Dₖ/∂τᵢ = −wᵢβᵢₖ/τᵢ², ∂Dₖ/∂w = h₁ₖ − h₂ₖ; ∂Eᵢ/∂u_l = −gᵢₗ − τᵢc_l, ∂Eᵢ/∂rᵢ = τᵢI − G,
        /// ∂Eᵢ/∂τᵢ = rᵢ − N; ∂eᵢ/∂u_l = 2βᵢₗ, ∂eᵢ/∂rᵢ = 2(Grᵢ)ᵀ, ∂eᵢ/∂τᵢ = −2τᵢ;
        /// ∂V/∂r₁ = 2r₁ᵀ, ∂V/∂r₂ = −2r₂ᵀ.
        fn newton_system / newton_system_avx2 => newton_system_body(&mut self, p: &Problem, n: &Vector3<f64>, g: &Matrix3<f64>) -> usize;
    }

    #[inline(always)]
    fn newton_system_body(&mut self, p: &Problem, n: &Vector3<f64>, g: &Matrix3<f64>) -> usize {
        let ni = self.inact.len();
        let dim = ni + 4 * self.k + usize::from(self.k == 2);
        self.jac[..dim * dim].iter_mut().for_each(|x| *x = 0.0);
        let r2 = p.rho * p.rho;
        let m = self.m;
        // Per maximiser, hoisted out of the rows: wᵢ, τᵢ, wᵢρ² and τᵢ² (the entries' arithmetic
        // as the formulas write it, so the answers are those of the per-entry form to the bit).
        let mut per = [(0.0, 0.0, 0.0, 0.0); 2];
        for (i, x) in per.iter_mut().enumerate().take(self.k) {
            let (wi, ti) = (self.weight(i), self.tau[i]);
            *x = (wi, ti, wi * r2, ti * ti);
        }
        for (row, &k) in self.inact.iter().enumerate() {
            let mut d = p.eps[k] * (self.u[k] - p.u0[k]);
            let jr = &mut self.jac[row * dim..(row + 1) * dim];
            for (i, &(wi, ti, wr, tt)) in per.iter().enumerate().take(self.k) {
                let ri = self.r[i];
                let o = i * m + k;
                d += wi * self.h[o];
                if p.single {
                    // ∂Dₖ/∂u_l = 0 for l ≠ k: the diagonal's one term.
                    let ar = p.ak[k].dot(&ri);
                    jr[row] += wr * (ar * ar) / ti;
                } else {
                    for (col, &l) in self.inact.iter().enumerate() {
                        let mut s = 0.0;
                        for &j in p.js(k) {
                            if p.a_nz[l * p.q + j] {
                                s += p.a[k * p.q + j].dot(&ri) * p.a[l * p.q + j].dot(&ri);
                            }
                        }
                        jr[col] += wr * s / ti;
                    }
                }
                let dr = (p.c[k] + self.gk[o] / ti) * wi;
                let c0 = ni + 4 * i;
                jr[c0..c0 + 3].copy_from_slice(dr.as_slice());
                jr[c0 + 3] = -wi * self.beta[o] / tt;
            }
            jr[row] += p.eps[k];
            if self.k == 2 {
                jr[dim - 1] = self.h[k] - self.h[m + k];
            }
            self.rhs[row] = -d;
        }
        for i in 0..self.k {
            let (ri, ti) = (self.r[i], self.tau[i]);
            let gr = g * ri;
            let e = ri * ti - gr - n * ti;
            let c0 = ni + 4 * i;
            // ∂Eᵢ/∂u_l column by column: gᵢₗ and c_l read once for the three rows.
            let (e_rows, _) = self.jac[c0 * dim..].split_at_mut(3 * dim);
            let (e0, rest) = e_rows.split_at_mut(dim);
            let (e1, e2) = rest.split_at_mut(dim);
            for (col, &l) in self.inact.iter().enumerate() {
                let d = -self.gk[i * m + l] - p.c[l] * ti;
                (e0[col], e1[col], e2[col]) = (d[0], d[1], d[2]);
            }
            for x in 0..3 {
                let row = c0 + x;
                for y in 0..3 {
                    self.jac[row * dim + c0 + y] = if x == y { ti } else { 0.0 } - g[(x, y)];
                }
                self.jac[row * dim + c0 + 3] = ri[x] - n[x];
                self.rhs[row] = -e[x];
            }
            let row = c0 + 3;
            for (col, &l) in self.inact.iter().enumerate() {
                self.jac[row * dim + col] = 2.0 * self.beta[i * m + l];
            }
            for y in 0..3 {
                self.jac[row * dim + c0 + y] = 2.0 * gr[y];
            }
            self.jac[row * dim + c0 + 3] = -2.0 * ti;
            self.rhs[row] = -(ri.dot(&gr) - ti * ti);
        }
        if self.k == 2 {
            let row = dim - 1;
            for y in 0..3 {
                self.jac[row * dim + ni + y] = 2.0 * self.r[0][y];
                self.jac[row * dim + ni + 4 + y] = -2.0 * self.r[1][y];
            }
            self.rhs[row] = -(self.r[0].norm_squared() - self.r[1].norm_squared());
        }
        dim
    }

    /// The Newton step at the current point in `rhs` (layout of [`Self::newton_system`]):
    /// Some(finite) when solved through a Schur complement ([`Self::schur_step_single`] for the
    /// per-surface structure, else [`schur_solve`] on the dense system), None when the dense
    /// system J Δ = −F is left in `jac`/`rhs` for [`lu_solve`].
    fn newton_step(&mut self, p: &Problem, n: &Vector3<f64>, g: &Matrix3<f64>) -> Option<bool> {
        if p.single {
            let step = if self.k == 1 { self.schur_step_k1(p, n, g) } else { self.schur_step_k2(p, n, g) };
            if step.is_some() {
                return step;
            }
            // Not positive or S singular: the dense system (schur_solve would fail the same way).
            self.per_surface(p);
            self.newton_system(p, n, g);
            return None;
        }
        self.per_surface(p);
        let dim = self.newton_system(p, n, g);
        schur_solve(&self.jac[..dim * dim], &mut self.rhs[..dim], dim, self.inact.len(), &mut self.schur)
    }

    avx2_twin! {
        /// The Newton step of one maximiser (k = 1, 4 trailing unknowns) for the per-surface
        /// structure, by [`Self::schur_step_single`] at M = 4.
        fn schur_step_k1 / schur_step_k1_avx2 => schur_step_k1_body(&mut self, p: &Problem, n: &Vector3<f64>, g: &Matrix3<f64>) -> Option<bool>;
    }

    avx2_twin! {
        /// The Newton step of two maximisers (k = 2, 9 trailing unknowns) for the per-surface
        /// structure, by [`Self::schur_step_single`] at M = 9.
        fn schur_step_k2 / schur_step_k2_avx2 => schur_step_k2_body(&mut self, p: &Problem, n: &Vector3<f64>, g: &Matrix3<f64>) -> Option<bool>;
    }

    #[inline(always)]
    fn schur_step_k1_body(&mut self, p: &Problem, n: &Vector3<f64>, g: &Matrix3<f64>) -> Option<bool> {
        self.schur_step_single::<4>(p, n, g)
    }

    #[inline(always)]
    fn schur_step_k2_body(&mut self, p: &Problem, n: &Vector3<f64>, g: &Matrix3<f64>) -> Option<bool> {
        self.schur_step_single::<SCHUR_MAX>(p, n, g)
    }

    /// The Newton step of [`Self::newton_system`] for the per-surface structure (`p.single`),
    /// assembled straight into the Schur complement of [`schur_solve`] instead of the dense J:
    /// the leading block ∂D/∂u is then diagonal, so each inactive surface's row of B and column
    /// of C (the entries of `newton_system`, the same formulas) enter S = E − C D⁻¹B and
    /// g = b₂ − C D⁻¹b₁ as one rank-one term, in the order `schur_fixed` takes them; M = 4k + [k = 2]
    /// trailing unknowns exactly (no padding). The same IEEE operations in the same order as
    /// `newton_system` + `schur_fixed`, so the same step to the bit
    /// (`schur_step_matches_the_dense_system`); it never writes the dim² entries of J, and it
    /// forms βᵢₖ, gᵢₖ, hᵢₖ of [`Self::per_surface`] itself for the inactive surfaces only
    /// (the active ones' are not needed).
    /// The step in `rhs` (layout of `newton_system`) and Some(finite), or None (nothing
    /// solved) when a diagonal entry is not positive or S is singular: the caller then solves
    /// the dense system, as after `schur_solve`'s None.
    #[inline(always)]
    fn schur_step_single<const M: usize>(&mut self, p: &Problem, n: &Vector3<f64>, g: &Matrix3<f64>) -> Option<bool> {
        // k from M, a constant: the per-maximiser loops unroll.
        let k = if M == 4 { 1 } else { 2 };
        debug_assert!(p.single && k == self.k && M == 4 * k + usize::from(k == 2));
        let ni = self.inact.len();
        if self.schur.len() < ni * (M + 1) {
            return None;
        }
        let r2 = p.rho * p.rho;
        // E (the trailing block) and b₂: rows (Eᵢ, eᵢ) per maximiser, then V.
        let mut s = [[0.0; M]; M];
        let mut gv = [0.0; M];
        let mut per = [(0.0, 0.0, 0.0, 0.0); 2];
        for i in 0..k {
            let (ri, ti) = (self.r[i], self.tau[i]);
            let wi = self.weight(i);
            per[i] = (wi, ti, wi * r2, ti * ti);
            let gr = g * ri;
            let e = ri * ti - gr - n * ti;
            let c0 = 4 * i;
            for x in 0..3 {
                for y in 0..3 {
                    s[c0 + x][c0 + y] = if x == y { ti } else { 0.0 } - g[(x, y)];
                }
                s[c0 + x][c0 + 3] = ri[x] - n[x];
                gv[c0 + x] = -e[x];
            }
            for y in 0..3 {
                s[c0 + 3][c0 + y] = 2.0 * gr[y];
            }
            s[c0 + 3][c0 + 3] = -2.0 * ti;
            gv[c0 + 3] = -(ri.dot(&gr) - ti * ti);
        }
        if k == 2 {
            for y in 0..3 {
                s[8][y] = 2.0 * self.r[0][y];
                s[8][4 + y] = -2.0 * self.r[1][y];
            }
            gv[8] = -(self.r[0].norm_squared() - self.r[1].norm_squared());
        }
        let (bi, bd) = self.schur.split_at_mut(ni * M);
        let (bi, _) = bi.as_chunks_mut::<M>();
        for (row, &kk) in self.inact.iter().enumerate() {
            // Row kk of D (its diagonal and b₁) and of B, as `newton_system` writes them.
            let mut d = p.eps[kk] * (self.u[kk] - p.u0[kk]);
            let mut diag = 0.0;
            let mut brow = [0.0; M];
            let mut ccol = [0.0; M];
            let mut hk = [0.0; 2];
            let (a, mj) = (p.ak[kk], self.mcol[p.jk[kk]]);
            for (i, &(wi, ti, wr, tt)) in per.iter().enumerate().take(k) {
                let ri = self.r[i];
                // βᵢₖ, gᵢₖ and hᵢₖ of `per_surface` (its formulas; only the inactive ones are needed).
                let (ar, mr) = (a.dot(&ri), mj.dot(&ri));
                let beta = r2 * (ar * mr);
                let gk = (a * mr + mj * ar) * r2;
                hk[i] = p.c[kk].dot(&ri) + r2 * (ar * mr) / ti;
                d += wi * hk[i];
                diag += wr * (ar * ar) / ti;
                let dr = (p.c[kk] + gk / ti) * wi;
                let c0 = 4 * i;
                brow[c0..c0 + 3].copy_from_slice(dr.as_slice());
                brow[c0 + 3] = -wi * beta / tt;
                // Column kk of C: ∂Eᵢ/∂u_kk and ∂eᵢ/∂u_kk (∂V/∂u = 0).
                let dc = -gk - p.c[kk] * ti;
                ccol[c0..c0 + 3].copy_from_slice(dc.as_slice());
                ccol[c0 + 3] = 2.0 * beta;
            }
            diag += p.eps[kk];
            if k == 2 {
                brow[8] = hk[0] - hk[1];
            }
            if !(diag > 0.0 && diag.is_finite()) {
                return None;
            }
            let out = &mut bi[row];
            for x in 0..M {
                out[x] = brow[x] / diag;
            }
            let bdk = -d / diag;
            bd[row] = bdk;
            // A copy of the row of D⁻¹B, as in `schur_fixed` (it vectorises the update).
            let bk = *out;
            for (r, &ck) in ccol.iter().enumerate() {
                if ck != 0.0 {
                    gv[r] -= ck * bdk;
                    for (x, v) in s[r].iter_mut().zip(&bk) {
                        *x -= ck * v;
                    }
                }
            }
        }
        if !lu_fixed(&mut s, &mut gv) {
            return None;
        }
        for (row, bk) in bi.iter().enumerate().take(ni) {
            let mut v = bd[row];
            for x in 0..M {
                v -= bk[x] * gv[x];
            }
            self.rhs[row] = v;
        }
        self.rhs[ni..ni + M].copy_from_slice(&gv);
        Some(self.rhs[..ni + M].iter().all(|x| x.is_finite()))
    }

    /// The certificate at the current point (module documentation): Some(λ) when
    /// U − L ≤ the cold path's tolerance, λ = the dual upper bound on r²(u). Leaves the QP's
    /// gradient in `grad` (for the active-set decisions).
    fn certify(&mut self, p: &Problem) -> Option<f64> {
        let (r, tau) = (self.r, self.tau);
        let w = [self.weight(0), self.weight(1)];
        self.certify_points(p, &r[..self.k], &tau[..self.k], &w[..self.k])
    }

    /// The certificate for the worst residuals rᵢ (multipliers τᵢ) with weights wᵢ at the
    /// current u: the Frank–Wolfe lower bound of q = Σ wᵢ g_{φᵢ} + ε-term, φᵢ = ρMᵀrᵢ/τᵢ scaled
    /// into the unit ball, against the S-lemma dual upper bound (module documentation).
    fn certify_points(&mut self, p: &Problem, r: &[Vector3<f64>], tau: &[f64], w: &[f64]) -> Option<f64> {
        let (n, g) = self.eval(p);
        let eig = sym_eigen3(&g);
        self.certify_at(p, &n, &g, &eig, r, tau, w)
    }

    avx2_twin! {
        /// [`Self::certify_points`] with N, G (M in `mcol`) and G's eigendecomposition at the
        /// current u given (the double structure has them from its iterate).
        #[allow(clippy::too_many_arguments)]
        pub(super) fn certify_at / certify_at_avx2 => certify_at_body(&mut self, p: &Problem, n: &Vector3<f64>, g: &Matrix3<f64>, eig: &(Vector3<f64>, Matrix3<f64>), r: &[Vector3<f64>], tau: &[f64], w: &[f64]) -> Option<f64>;
    }

    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn certify_at_body(
        &mut self,
        p: &Problem,
        n: &Vector3<f64>,
        g: &Matrix3<f64>,
        eig: &(Vector3<f64>, Matrix3<f64>),
        r: &[Vector3<f64>],
        tau: &[f64],
        w: &[f64],
    ) -> Option<f64> {
        let nf = p.nf();
        let (n, g) = (*n, *g);
        let r2 = dual_bound(&g, &n, eig)?;
        let mut reg = 0.0;
        for k in 0..nf {
            let du = self.u[k] - p.u0[k];
            reg += p.eps[k] * du * du;
            self.grad[k] = 2.0 * p.eps[k] * du;
        }
        let upper = r2 + reg;
        let mut lower = reg;
        let rho2 = p.rho * p.rho;
        for ((&ri, &ti), &wi) in r.iter().zip(tau).zip(w) {
            let wi = wi.clamp(0.0, 1.0);
            if !(ti > 0.0 && ti.is_finite()) {
                return None;
            }
            let gr = g * ri;
            // ρMφᵢ = Grᵢ/τᵢ for φᵢ = ρMᵀrᵢ/τᵢ, scaled into the unit ball.
            let scale = 1.0 / (ti * (ri.dot(&gr).max(0.0).sqrt() / ti).max(1.0));
            let res = n + gr * scale;
            lower += wi * res.norm_squared();
            if p.single {
                for (k, (&j, a)) in p.jk.iter().zip(p.ak).enumerate() {
                    let col = p.c[k] + a * (rho2 * self.mcol[j].dot(&ri) * scale);
                    self.grad[k] += 2.0 * wi * col.dot(&res);
                }
            } else {
                for k in 0..nf {
                    let mut col = p.c[k];
                    for &j in p.js(k) {
                        col += p.a[k * p.q + j] * (rho2 * self.mcol[j].dot(&ri) * scale);
                    }
                    self.grad[k] += 2.0 * wi * col.dot(&res);
                }
            }
        }
        for k in 0..nf {
            let gk = self.grad[k];
            lower += (gk * (p.lo[k] - self.u[k])).min(gk * (p.hi[k] - self.u[k]));
        }
        let ok = upper.is_finite() && lower.is_finite() && upper - lower <= GAP_ABS + GAP_REL * upper.abs();
        self.last = ok.then_some(Certificate { lower, upper, double: self.double });
        ok.then_some(r2)
    }

    /// Maximisers of the inner problem at `u` from a barrier point's τ: the hard case's two
    /// (r₀ ± s v_max, w from the barrier's worst residual) when τ − λ_max ≤ `hard`
    /// ([`HARD_GAP`]·τ at a converged barrier point), else the one r = τ(τI − G)⁻¹N. `eig` is
    /// [`sym_eigen3`] of G, which every caller has already (not computed twice).
    fn structure_from(&mut self, n: &Vector3<f64>, eig: &(Vector3<f64>, Matrix3<f64>), tau_b: f64, hard: f64) {
        let (p, v) = *eig;
        let nk = v.transpose() * n;
        let pmax = p[2];
        let t = tau_b - pmax;
        if t <= hard && pmax > 0.0 {
            let tau = pmax;
            let (r0, phi2) = hard_case_centre(tau, &p, &nk, &v);
            let s = tau * ((1.0 - phi2).max(0.0) / pmax).sqrt();
            if s > 1e-8 * (r0.norm() + tau.sqrt()) {
                let vt: Vector3<f64> = v.column(2).into_owned();
                let alpha = if t > 0.0 { tau_b * nk[2] / t } else { 0.0 };
                self.k = 2;
                self.r = [r0 + vt * s, r0 - vt * s];
                self.tau = [tau, tau];
                self.w = (0.5 * (1.0 + alpha / s)).clamp(0.02, 0.98);
                return;
            }
            self.k = 1;
            self.r[0] = r0;
            self.tau[0] = tau;
            self.w = 1.0;
            return;
        }
        let mut r = Vector3::zeros();
        for j in 0..3 {
            r += v.column(j) * (tau_b * nk[j] / (tau_b - p[j]));
        }
        self.k = 1;
        self.r[0] = r;
        self.tau[0] = tau_b;
        self.w = 1.0;
    }

    /// The maximisers at the start of a warm solve. A hard case (k = 2) keeps the previous
    /// answer's (r₁, τ₁, r₂, τ₂, w): the previous solution of the system, so the first Newton
    /// step is the first-order (tangent) predictor for the new data. (Recomputing r₀ ± s v_max
    /// at τ = λ_max(G(u)) instead, as before, put τI − G singular at the start, and the first
    /// step changed r and τ by their own size in 2 of 3 warm solves of the paper loop: 4.45
    /// against 3.28 Newton steps per solve, `loop-warm`.) A single maximiser is recomputed at
    /// τ*(u) = argmin f(u, τ), by the secular equation.
    fn reinit_inner(&mut self, p: &Problem) {
        if self.k == 2 {
            return;
        }
        let (n, g) = self.eval(p);
        let eig = sym_eigen3(&g);
        let (a, v) = eig;
        let nk = v.transpose() * n;
        let a_max = a[2];
        let d = a.map(|ak| a_max - ak);
        let t = super::centre_tau(&a, &d, &nk.component_mul(&nk), 0.0, self.tau[0] - a_max);
        self.structure_from(&n, &eig, a_max + t, HARD_GAP * (a_max + t));
    }

    /// The point `x` of a barrier solve, its surfaces within `active` (a fraction of the box
    /// width; [`ACTIVE_FRAC`] at a converged point) of a bound put on it and made active.
    fn classify(&mut self, p: &Problem, x: &[f64], active: f64) {
        for k in 0..p.nf() {
            let (lo, hi, u) = (p.lo[k], p.hi[k], x[k]);
            let frac = (u - lo) / (hi - lo);
            (self.u[k], self.act[k]) = if frac < active {
                (lo, -1)
            } else if frac > 1.0 - active {
                (hi, 1)
            } else {
                (u, 0)
            };
        }
    }

    /// Keep the point as the start of the next warm solve, with its problem's N₀ and box (the
    /// start of a [`Polish::homotopy`]).
    fn keep(&mut self, p: &Problem, free: &[usize], sigma: f64) {
        self.free.clear();
        self.free.extend_from_slice(free);
        self.sigma = sigma;
        let nf = p.nf();
        for k in 0..nf {
            self.frac[k] = (self.u[k] - p.lo[k]) / (p.hi[k] - p.lo[k]);
        }
        self.hom.n0 = p.n0;
        self.hom.lo[..nf].copy_from_slice(p.lo);
        self.hom.hi[..nf].copy_from_slice(p.hi);
        self.valid = true;
    }

    /// The k ≤ 2 points of a hard case from the double structure's state: its two heaviest atoms
    /// on the circle ([`Polish::circle_atoms`]) at τ, weights renormalised; else (no atoms, or
    /// one) k = 1, recomputed by [`Polish::reinit_inner`].
    fn points_from_atoms(&mut self) {
        self.k = 1;
        let Some((atoms, w, na)) = self.circle_atoms() else {
            return;
        };
        if na < 2 {
            return;
        }
        let mut idx = [0, 1, 2];
        idx[..na].sort_by(|&a, &b| w[b].total_cmp(&w[a]));
        let (i, j) = (idx[0], idx[1]);
        if w[i] + w[j] <= 0.0 || (w[i] + w[j]).is_nan() {
            return;
        }
        self.k = 2;
        self.r = [atoms[i], atoms[j]];
        self.tau = [self.dbl.tau; 2];
        self.w = w[i] / (w[i] + w[j]);
    }

    /// The relative step below which a Newton run checks its structure (and the certificate).
    pub(super) fn step_check(&self) -> f64 {
        if self.stage { STAGE_STEP } else { STEP_CHECK }
    }

    fn inner_state(&self) -> Inner {
        Inner { k: self.k, r: self.r, tau: self.tau, w: self.w, double: self.double, dbl: self.dbl }
    }

    fn set_inner_state(&mut self, s: &Inner) {
        (self.k, self.r, self.tau, self.w, self.double, self.dbl) = (s.k, s.r, s.tau, s.w, s.double, s.dbl);
    }

    /// Newton in the structure of the current state (the double one or k ≤ 2 points) from it.
    fn newton_structure(&mut self, p: &Problem, steps: &mut u32) -> Option<f64> {
        if self.double {
            self.newton_double(p, steps)
        } else {
            self.reinit_inner(p);
            self.newton_counted(p, steps)
        }
    }

    /// The warm solve of the new problem p from the kept point (`hom.u`, `hom.act`, `inner`), a
    /// solution of the previous problem: Newton from it on p first; where that fails, a
    /// homotopy in the data. N₀ and the box (the data that move between control steps) go along
    /// the segment (1 − s)·previous + s·p, the rest of the data is p's; each stage is solved by
    /// the same Newton run (with its certificate for that stage's problem as the convergence
    /// test) from the last stage's solution, placed in the stage's box as [`Polish::keep`]'s
    /// fractions say. A stage that fails in a way that says its structure is wrong
    /// ([`structural`]) is tried once more in the other one (k ≤ 2 points ↔ the double
    /// λ_max); otherwise the step in s is halved, down to [`HOMOTOPY_MIN_STEP`], within
    /// [`HOMOTOPY_STEPS`] Newton steps and [`HOMOTOPY_FAILS`] failed stages in all. Only the
    /// last stage, s = 1, answers, with p's own certificate: the homotopy only finds the start.
    /// `self.fail` is left at the first run's failure (for [`WarmFailure`]).
    fn homotopy(&mut self, p: &Problem, inner: &Inner, steps: &mut u32) -> Option<f64> {
        let nf = p.nf();
        let mut lo_s = std::mem::take(&mut self.hom.stage_lo);
        let mut hi_s = std::mem::take(&mut self.hom.stage_hi);
        // The stage box starts as the previous one, its state as the kept point.
        lo_s[..nf].copy_from_slice(&self.hom.lo[..nf]);
        hi_s[..nf].copy_from_slice(&self.hom.hi[..nf]);
        self.u[..nf].copy_from_slice(&self.hom.u[..nf]);
        self.act[..nf].copy_from_slice(&self.hom.act[..nf]);
        self.set_inner_state(inner);
        let mut saved = *inner;
        let (mut s, mut h) = (0.0f64, 1.0f64);
        let (mut out, mut first, mut switched, mut init_double) = (None, None, false, false);
        let mut fails = 0u32;
        while *steps < HOMOTOPY_STEPS {
            let t = (s + h).min(1.0);
            // The state's place in its stage box, the same fraction in the next stage's box: an
            // active bound stays active, and in a rate window u_prev ± rate·Ts centred on the
            // last answer an inactive surface moves on by its last step.
            for k in 0..nf {
                self.frac[k] = (self.u[k] - lo_s[k]) / (hi_s[k] - lo_s[k]);
            }
            // The last stage is p itself, not the segment's end point (equal but for rounding).
            let n0 = if t < 1.0 { self.hom.n0 + (p.n0 - self.hom.n0) * t } else { p.n0 };
            for k in 0..nf {
                (lo_s[k], hi_s[k]) = if t < 1.0 {
                    (self.hom.lo[k] + (p.lo[k] - self.hom.lo[k]) * t, self.hom.hi[k] + (p.hi[k] - self.hom.hi[k]) * t)
                } else {
                    (p.lo[k], p.hi[k])
                };
                let (lo, hi) = (lo_s[k], hi_s[k]);
                self.u[k] = match self.act[k] {
                    -1 => lo,
                    1 => hi,
                    _ => lo + self.frac[k].clamp(1e-6, 1.0 - 1e-6) * (hi - lo),
                };
            }
            let ps = Problem { n0, lo: &lo_s[..nf], hi: &hi_s[..nf], ..*p };
            let mut st = 0;
            self.stage = t < 1.0;
            self.give_up = if h == 1.0 { FIRST_GIVE_UP } else { DIVERGING };
            let stage = if init_double && !self.double_init(&ps) {
                self.failed(WarmFailure::NoCircle)
            } else {
                self.newton_structure(&ps, &mut st)
            };
            *steps += st;
            self.stage = false;
            self.give_up = DIVERGING;
            if stage.is_none() && first.is_none() {
                first = Some(self.fail);
                self.stats.homotopies += 1;
            }
            if stage.is_some() {
                if t == 1.0 {
                    out = stage;
                    self.stats.homotopies_certified += u64::from(first.is_some());
                    break;
                }
                // The stage's solution is the next start.
                (s, switched, init_double) = (t, false, false);
                saved = self.inner_state();
                self.hom.u[..nf].copy_from_slice(&self.u[..nf]);
                self.hom.act[..nf].copy_from_slice(&self.act[..nf]);
                continue;
            }
            fails += 1;
            if fails >= HOMOTOPY_FAILS
                || (fails == 1 && (self.fail == WarmFailure::Budget || demand_jump(p, &self.hom)))
            {
                // Left for the cold solve ([`HOMOTOPY_FAILS`], [`JUMP_FRAC`]).
                break;
            }
            // Back to the last stage's solution: in the other structure, or with half the step.
            if structural(self.fail) && !switched {
                switched = true;
            } else {
                (h, switched) = (h * 0.5, false);
                if h < HOMOTOPY_MIN_STEP {
                    break;
                }
            }
            for k in 0..nf {
                lo_s[k] = self.hom.lo[k] + (p.lo[k] - self.hom.lo[k]) * s;
                hi_s[k] = self.hom.hi[k] + (p.hi[k] - self.hom.hi[k]) * s;
            }
            self.u[..nf].copy_from_slice(&self.hom.u[..nf]);
            self.act[..nf].copy_from_slice(&self.hom.act[..nf]);
            self.set_inner_state(&saved);
            init_double = false;
            if switched {
                // The double structure from moments fitted at the stage's start
                // ([`Polish::double_init`]); k ≤ 2 points from the double's two heaviest atoms.
                self.double = !self.double;
                init_double = self.double;
                if !self.double {
                    self.points_from_atoms();
                }
            }
        }
        self.hom.stage_lo = lo_s;
        self.hom.stage_hi = hi_s;
        if let Some(f) = first {
            self.fail = f;
        }
        out
    }

    /// Release the active bound whose multiplier (from the certificate's gradient in `grad`)
    /// has the most wrong sign, just inside its box; false if there is none.
    fn release_worst_bound(&mut self, p: &Problem) -> bool {
        let mut worst = None;
        let mut worst_val = 0.0;
        for k in 0..p.nf() {
            let v = -f64::from(self.act[k]) * self.grad[k];
            if v < worst_val {
                (worst, worst_val) = (Some(k), v);
            }
        }
        let Some(k) = worst else {
            return false;
        };
        self.act[k] = 0;
        let frac = (self.u[k] - p.lo[k]) / (p.hi[k] - p.lo[k]);
        self.u[k] = p.lo[k] + frac.clamp(1e-6, 1.0 - 1e-6) * (p.hi[k] - p.lo[k]);
        true
    }

    /// Fix at its bound every free surface that the Newton step in `rhs` (u_I first) would carry
    /// more than [`JOIN_FRAC`] of its box width out of its box, and make it active; true if
    /// there was one (the step is then to be recomputed from the same point). From a coarse
    /// point the k = 1 system's u-Hessian is nearly singular off the 3 moment directions (only
    /// ε and the box hold u), so its first step may cross the box many times over (measured
    /// after μ stage 1: relative steps of 26–134); taken and clipped, it leaves r and τ to
    /// follow a u that is not there.
    fn join_blocking(&mut self, p: &Problem) -> bool {
        let mut any = false;
        for (row, &k) in self.inact.iter().enumerate() {
            let (u, tol) = (self.u[k] + self.rhs[row], JOIN_FRAC * (p.hi[k] - p.lo[k]));
            if u < p.lo[k] - tol {
                (self.u[k], self.act[k], any) = (p.lo[k], -1, true);
            } else if u > p.hi[k] + tol {
                (self.u[k], self.act[k], any) = (p.hi[k], 1, true);
            }
        }
        any
    }

    /// Clip the free surfaces that left their box to the bound, made active; whether any did.
    fn clip_to_box(&mut self, p: &Problem) -> bool {
        let mut any = false;
        for &k in &self.inact {
            if self.u[k] < p.lo[k] {
                (self.u[k], self.act[k], any) = (p.lo[k], -1, true);
            } else if self.u[k] > p.hi[k] {
                (self.u[k], self.act[k], any) = (p.hi[k], 1, true);
            }
        }
        any
    }

    /// Newton with active-set and structure changes from the current state until the
    /// certificate holds (Some(λ)) or the step budget is spent (None); the steps taken are
    /// added to `steps`.
    fn newton_counted(&mut self, p: &Problem, steps: &mut u32) -> Option<f64> {
        let nf = p.nf();
        let mut changes = 0u32;
        let (max_steps, max_changes) =
            if self.active_set { (ACTIVE_SET_STEPS, ACTIVE_SET_CHANGES) } else { (MAX_STEPS, MAX_CHANGES) };
        loop {
            self.inact.clear();
            self.inact.extend((0..nf).filter(|&k| self.act[k] == 0));
            if self.k == 2 && self.inact.is_empty() {
                // No free direction along which the weight is determined: the cold solve.
                return self.failed(WarmFailure::TooFewInactive);
            }
            if *steps >= max_steps {
                return self.failed(WarmFailure::Budget);
            }
            let (n, g) = self.eval(p);
            let ni = self.inact.len();
            let dim = ni + 4 * self.k + usize::from(self.k == 2);
            let solved = match self.newton_step(p, &n, &g) {
                Some(ok) => ok,
                None => lu_solve(&mut self.jac[..dim * dim], &mut self.rhs[..dim], dim),
            };
            if !solved {
                return self.failed(WarmFailure::Singular);
            }
            *steps += 1;
            if self.active_set && self.join_blocking(p) {
                // The step again with those surfaces on their bounds; a single maximiser
                // re-centred at the new u (the secular equation), which may make it the hard
                // case's two (measured after μ stage 1: 353 → 367 certified of 400).
                if self.k == 1 {
                    self.reinit_inner(p);
                }
                changes += 1;
                if changes > max_changes {
                    return self.failed(WarmFailure::Changes);
                }
                continue;
            }
            // Apply the step; its size relative to the point decides when to check.
            let mut rel: f64 = 0.0;
            for (row, &k) in self.inact.iter().enumerate() {
                let du = self.rhs[row];
                rel = rel.max(du.abs() / (p.hi[k] - p.lo[k]));
                self.u[k] += du;
            }
            for i in 0..self.k {
                let c0 = ni + 4 * i;
                let dr = Vector3::new(self.rhs[c0], self.rhs[c0 + 1], self.rhs[c0 + 2]);
                rel = rel.max(dr.norm() / self.r[i].norm().max(1e-300));
                self.r[i] += dr;
                rel = rel.max(self.rhs[c0 + 3].abs() / self.tau[i].abs().max(1e-300));
                self.tau[i] += self.rhs[c0 + 3];
            }
            if self.k == 2 {
                rel = rel.max(self.rhs[dim - 1].abs());
                self.w += self.rhs[dim - 1];
            }
            if !rel.is_finite() {
                return self.failed(WarmFailure::Singular);
            }
            if self.active_set {
                self.clip_to_box(p);
            }
            if rel > self.step_check() {
                if *steps >= self.give_up && rel > DIVERGING_STEP {
                    // Not in Newton's region of fast convergence: the cold solve is cheaper.
                    return self.failed(WarmFailure::Diverging);
                }
                continue;
            }
            // Near a solution of this system: structure first, then the certificate.
            let mut out = self.clip_to_box(p);
            if self.k == 2 && !(0.0..=1.0).contains(&self.w) {
                // One maximiser carries the optimum: keep it alone.
                if self.w < 0.0 {
                    self.r[0] = self.r[1];
                    self.tau[0] = self.tau[1];
                }
                (self.k, self.w) = (1, 1.0);
                out = true;
            }
            if out {
                changes += 1;
                if changes > max_changes {
                    return self.failed(WarmFailure::Changes);
                }
                continue;
            }
            if self.stage {
                // An intermediate homotopy stage: close enough to start the next one from.
                return Some(f64::NAN);
            }
            if let Some(lambda) = self.certify(p) {
                return Some(lambda);
            }
            if rel > 1e-12 {
                // Not yet at the precision the certificate needs.
                continue;
            }
            changes += 1;
            if changes > max_changes {
                return self.failed(WarmFailure::Changes);
            }
            // Converged but not certified: a bound whose multiplier has the wrong sign, or a
            // single maximiser that is not the global one.
            if self.release_worst_bound(p) {
                continue;
            }
            if self.k == 1 {
                let eig = sym_eigen3(&g);
                let p_max = eig.0[2];
                if self.tau[0] < p_max {
                    self.structure_from(&n, &eig, p_max, 0.0);
                    continue;
                }
            }
            return self.failed(WarmFailure::NotCertified);
        }
    }

    /// Record why a Newton run gave up ([`WarmFailure`]); None.
    pub(super) fn failed(&mut self, why: WarmFailure) -> Option<f64> {
        self.fail = why;
        None
    }
}

/// Whether the homotopy's data jump, from the kept point's problem `hom` to p, is larger than
/// [`JUMP_FRAC`] of the reach of p's box: ‖ΔN₀‖ > JUMP_FRAC · Σₖ ‖cₖ‖ (hiₖ − loₖ).
fn demand_jump(p: &Problem, hom: &Homotopy) -> bool {
    let reach: f64 = (0..p.nf()).map(|k| p.c[k].norm() * (p.hi[k] - p.lo[k])).sum();
    (p.n0 - hom.n0).norm() > JUMP_FRAC * reach
}

/// A failure that says the structure is wrong rather than the start too far: converged without
/// a certificate, the moments outside the moment set, no circle, too few inactive surfaces.
fn structural(f: WarmFailure) -> bool {
    matches!(
        f,
        WarmFailure::NotCertified | WarmFailure::MomentSet | WarmFailure::NoCircle | WarmFailure::TooFewInactive
    )
}

/// The free-surface view of the workspace `ws` of [`RftcaFast`] (q uncertainty directions).
fn problem(ws: &Workspace, q: usize, rho: f64) -> Problem<'_> {
    let nf = ws.free.len();
    Problem {
        rho,
        q,
        c: &ws.c[..nf],
        a: &ws.a[..nf * q],
        a_nz: &ws.a_nz[..nf * q],
        nz: &ws.nz,
        nz_off: &ws.nz_off[..nf + 1],
        single: ws.single,
        ak: &ws.ak[..nf],
        jk: &ws.jk[..nf],
        m0: &ws.m0,
        n0: ws.n0,
        lo: &ws.lo[..nf],
        hi: &ws.hi[..nf],
        u0: &ws.u0[..nf],
        eps: &ws.eps[..nf],
    }
}

impl RftcaFast {
    /// The certificate of the last solve when the polish (warm path or crossover) answered it.
    pub fn last_certificate(&self) -> Option<Certificate> {
        let s2 = self.polish.sigma * self.polish.sigma;
        self.polish.last.map(|c| Certificate { lower: c.lower * s2, upper: c.upper * s2, ..c })
    }

    /// Why the last solve's warm path did not answer ([`WarmFailure`]; None when it answered).
    pub fn last_warm_failure(&self) -> Option<WarmFailure> {
        self.polish.warm_fail
    }

    /// The structure the next warm solve starts from, if any: (double λ_max, number of
    /// maximisers k, surfaces at their lower bound, at their upper bound, as bit masks over the
    /// free surfaces).
    pub fn warm_structure(&self) -> Option<(bool, usize, u32, u32)> {
        let pol = &self.polish;
        let mask = |side: i8| (0..pol.free.len()).filter(|&k| pol.act[k] == side).fold(0u32, |m, k| m | 1 << k);
        pol.valid.then(|| (pol.double, pol.k, mask(-1), mask(1)))
    }

    /// The warm path of [`RftcaFast::run`]: from the previous answer (same free set and scale),
    /// Newton on the minimax optimality system; Some((λ, Optimal, steps)) with u in `ws.x`
    /// when the certificate holds; else None, the previous point forgotten, and the steps spent.
    #[inline(never)]
    pub(super) fn polish_warm(&mut self, rho: f64) -> Result<(f64, Status, u32), u32> {
        let nf = self.ws.free.len();
        let pol = &mut self.polish;
        pol.last = None;
        pol.warm_fail = if !pol.valid || rho == 0.0 {
            Some(WarmFailure::NoPrevious)
        } else if pol.free.as_slice() != self.ws.free.as_slice() {
            Some(WarmFailure::FreeSet)
        } else if pol.sigma != self.ws.sigma {
            Some(WarmFailure::Scale)
        } else {
            None
        };
        if pol.warm_fail.is_some() {
            pol.valid = false;
            return Err(0);
        }
        pol.stats.attempts += 1;
        let p = problem(&self.ws, self.b_unc.len(), rho);
        // The kept point, the start of the homotopy (first Newton from it on the new problem).
        pol.hom.u[..nf].copy_from_slice(&pol.u[..nf]);
        pol.hom.act[..nf].copy_from_slice(&pol.act[..nf]);
        let inner = pol.inner_state();
        let mut steps = 0;
        let out = pol.homotopy(&p, &inner, &mut steps);
        pol.stats.steps += u64::from(steps);
        let Some(lambda) = out else {
            pol.valid = false;
            pol.last = None;
            pol.warm_fail = Some(pol.fail);
            return Err(steps);
        };
        pol.stats.accepted += 1;
        pol.stats.double_accepted += u64::from(pol.double);
        pol.keep(&p, &self.ws.free, self.ws.sigma);
        self.ws.x[..nf].copy_from_slice(&self.polish.u[..nf]);
        Ok((lambda, Status::Optimal, steps))
    }

    /// After an optimal cold solve (u, τ in `ws.x`): the structure from the barrier point,
    /// then Newton on the same problem (the crossover). When certified, the polished u
    /// replaces the barrier's in `ws.x` and Some(λ) is returned; either way the point is kept
    /// for the next warm solve.
    #[inline(never)]
    pub(super) fn polish_cold(&mut self, rho: f64) -> Option<f64> {
        self.crossover(rho, Guess::CONVERGED).0
    }

    /// The crossover from the barrier point (u, τ) in `ws.x`, its structure read off with the
    /// thresholds `guess`: Some(λ) when certified (the polished u then in `ws.x`, the point
    /// kept for the next warm solve), and the polish's Newton steps; `ws.x` is untouched when
    /// it is not certified, so the barrier can go on from it.
    pub(super) fn crossover(&mut self, rho: f64, guess: Guess) -> (Option<f64>, u32) {
        let nf = self.ws.free.len();
        let pol = &mut self.polish;
        pol.valid = false;
        pol.last = None;
        if rho == 0.0 || nf == 0 {
            return (None, 0);
        }
        let p = problem(&self.ws, self.b_unc.len(), rho);
        let tau_b = self.ws.x[nf];
        pol.classify(&p, &self.ws.x[..nf], guess.active.max(ACTIVE_FRAC));
        pol.give_up = guess.give_up;
        pol.active_set = guess.active_set;
        let (n, g) = pol.eval(&p);
        let eig = sym_eigen3(&g);
        let a = eig.0;
        pol.double = a[2] - a[1] <= (DOUBLE_GAP * a[2]).max(guess.double);
        pol.stats.crossovers += 1;
        let mut steps = 0;
        let mut out = None;
        if pol.double {
            // A double λ_max(G): the maximisers form a circle, the moment system of [`double`].
            pol.stats.double_crossovers += 1;
            out = if pol.double_init(&p) { pol.newton_double(&p, &mut steps) } else { None };
            if out.is_none() && guess.double > 0.0 && guess.retry {
                // Guessed double from a coarse point: the k ≤ 2 points from the same start.
                pol.classify(&p, &self.ws.x[..nf], guess.active.max(ACTIVE_FRAC));
                pol.double = false;
            }
        }
        if !pol.double {
            pol.structure_from(&n, &eig, tau_b, (HARD_GAP * tau_b).max(guess.hard));
            out = pol.newton_counted(&p, &mut steps);
        }
        pol.stats.crossover_steps += u64::from(steps);
        pol.give_up = DIVERGING;
        pol.active_set = false;
        if out.is_some() {
            pol.stats.crossovers_certified += 1;
            pol.stats.double_crossovers_certified += u64::from(pol.double);
            pol.keep(&p, &self.ws.free, self.ws.sigma);
            self.ws.x[..nf].copy_from_slice(&self.polish.u[..nf]);
            return (out, steps);
        }
        pol.last = None;
        // Not certified: the next solve starts cold.
        pol.valid = false;
        (None, steps)
    }
}

/// min over τ > λ_max(G) of the S-lemma dual f(τ) = τ(1 + Nᵀ(τI − G)⁻¹N) ≥ r² (the λ of the
/// cold path's certificate at μ = 0), in the eigenbasis of G as [`RftcaFast`] evaluates it:
/// an upper bound on the worst case for any τ, so also where the minimiser is only
/// approximate. None if it is not finite. `eig` is [`sym_eigen3`] of `g`.
fn dual_bound(g: &Matrix3<f64>, n: &Vector3<f64>, eig: &(Vector3<f64>, Matrix3<f64>)) -> Option<f64> {
    if g.amax() == 0.0 {
        return Some(n.norm_squared());
    }
    let (a, v) = eig;
    let nk = v.transpose() * n;
    let a_max = a[2];
    let d = a.map(|ak| a_max - ak);
    let n2 = nk.component_mul(&nk);
    let t = super::centre_tau(a, &d, &n2, 0.0, f64::NAN);
    let f = (a_max + t) * (1.0 + (0..3).map(|k| n2[k] / (t + d[k])).sum::<f64>());
    (t > 0.0 && f.is_finite()).then_some(f)
}

/// Unknowns beyond u_I of the largest polish system, and the most trailing unknowns
/// [`schur_solve`] takes: the k = 2 point system's (r₁, τ₁, r₂, τ₂, w).
const SCHUR_MAX: usize = 9;
const _: () = assert!(double::EXTRA <= SCHUR_MAX);

/// Solve A x = b (A n×n row-major, b overwritten by x) through the Schur complement of its
/// leading ni×ni block when that block is diagonal with positive entries, as ∂D/∂u is for the
/// per-surface structure (∂Dₖ/∂u_l = 0 for k ≠ l): S = E − C D⁻¹B (at most [`SCHUR_MAX`]², on the
/// stack, with partial pivoting) for the trailing unknowns, then the leading ones by D⁻¹ (`s`
/// holds D⁻¹B and D⁻¹b₁). None (b unchanged) when the block is not of that form or S is
/// singular: the caller then solves densely; Some(false) if the solution is not finite.
/// Dispatched to a fixed size M ≥ n − ni (5 or 9: the k-point systems) so every inner
/// loop has a constant trip count the compiler unrolls and vectorises (measured with
/// callgrind; the padding's unknowns are 0).
fn schur_solve(a: &[f64], b: &mut [f64], n: usize, ni: usize, s: &mut [f64]) -> Option<bool> {
    match n - ni {
        m if m <= 5 => schur_fixed::<5>(a, b, n, ni, s),
        m if m <= SCHUR_MAX => schur_fixed::<SCHUR_MAX>(a, b, n, ni, s),
        _ => None,
    }
}

avx2_twin! {
    /// [`schur_solve`] with the trailing block padded to M×M by the identity.
    fn schur_fixed<const M: usize> / schur_fixed_avx2 => schur_fixed_body(a: &[f64], b: &mut [f64], n: usize, ni: usize, buf: &mut [f64]) -> Option<bool>;
}

#[inline(always)]
fn schur_fixed_body<const M: usize>(a: &[f64], b: &mut [f64], n: usize, ni: usize, buf: &mut [f64]) -> Option<bool> {
    let m = n - ni;
    if buf.len() < ni * (M + 1) {
        return None;
    }
    for k in 0..ni {
        let d = a[k * n + k];
        // d ≠ 0 is one of the row's nonzeros: the others are zero iff it is the only one (a
        // branch-free count over the row, cheaper than a test per entry).
        let nonzero = a[k * n..k * n + ni].iter().map(|&x| usize::from(x != 0.0)).sum::<usize>();
        if !(d > 0.0 && d.is_finite()) || nonzero != 1 {
            return None;
        }
    }
    // D⁻¹B row by row (zero-padded to M columns), and D⁻¹b₁.
    let (bi, bd) = buf.split_at_mut(ni * M);
    let (bi, _) = bi.as_chunks_mut::<M>();
    for k in 0..ni {
        let dk = a[k * n + k];
        let row = &a[k * n + ni..(k + 1) * n];
        let out = &mut bi[k];
        for x in 0..M {
            out[x] = if x < m { row[x] / dk } else { 0.0 };
        }
        bd[k] = b[k] / dk;
    }
    // S = E − C·D⁻¹B, g = b₂ − C·D⁻¹b₁.
    let mut s = [[0.0; M]; M];
    let mut g = [0.0; M];
    for r in 0..M {
        if r >= m {
            s[r][r] = 1.0;
            continue;
        }
        let row = &a[(ni + r) * n..(ni + r + 1) * n];
        let sr = &mut s[r];
        sr[..m].copy_from_slice(&row[ni..]);
        let mut gr = b[ni + r];
        for (k, &ck) in row[..ni].iter().enumerate() {
            if ck != 0.0 {
                gr -= ck * bd[k];
                // A copy of the row of D⁻¹B: with it the update vectorises whatever the
                // surrounding code (measured: it did not, after an unrelated change elsewhere).
                let bk = bi[k];
                for (x, v) in sr.iter_mut().zip(&bk) {
                    *x -= ck * v;
                }
            }
        }
        g[r] = gr;
    }
    if !lu_fixed(&mut s, &mut g) {
        return None;
    }
    for k in 0..ni {
        let bk = &bi[k];
        let mut v = bd[k];
        for x in 0..M {
            v -= bk[x] * g[x];
        }
        b[k] = v;
    }
    b[ni..n].copy_from_slice(&g[..m]);
    Some(b.iter().all(|x| x.is_finite()))
}

/// Solve a x = b in place on a fixed M×M array (rows of W ≥ M, the columns past M zero) by
/// Gaussian elimination with partial pivoting (Golub & Van Loan, Alg. 3.4.1), b overwritten by
/// x; false if a pivot is zero or not finite.
/// The row updates run over whole rows (the entries left of the pivot column are dead): a
/// constant trip count, unrolled and vectorised, fewer instructions than the shrinking range.
/// The column loop is written out for each size the polish uses ([`lu_column`] with a constant
/// c), so the pivot search and the rows below the pivot have constant trip counts too.
#[inline(always)]
fn lu_fixed<const M: usize, const W: usize>(a: &mut [[f64; W]; M], b: &mut [f64; M]) -> bool {
    macro_rules! columns {
        ($($c:literal)*) => {{
            $(
                if $c < M && !lu_column(a, b, $c) {
                    return false;
                }
            )*
        }};
    }
    match M {
        4 => columns!(0 1 2 3),
        5 => columns!(0 1 2 3 4),
        9 => columns!(0 1 2 3 4 5 6 7 8),
        10 => columns!(0 1 2 3 4 5 6 7 8 9),
        11 => columns!(0 1 2 3 4 5 6 7 8 9 10),
        12 => columns!(0 1 2 3 4 5 6 7 8 9 10 11),
        _ => {
            for c in 0..M {
                if !lu_column(a, b, c) {
                    return false;
                }
            }
        }
    }
    for c in (0..M).rev() {
        let mut s = b[c];
        for x in c + 1..M {
            s -= a[c][x] * b[x];
        }
        b[c] = s / a[c][c];
    }
    b.iter().all(|x| x.is_finite())
}

/// Column c of [`lu_fixed`]'s elimination: the pivot row (largest |a[r][c]|, r ≥ c, the first
/// of equals) swapped into row c, then subtracted from the rows below; false if the pivot is
/// zero or not finite.
#[inline(always)]
fn lu_column<const M: usize, const W: usize>(a: &mut [[f64; W]; M], b: &mut [f64; M], c: usize) -> bool {
    let (mut piv, mut best) = (c, a[c][c].abs());
    for r in c + 1..M {
        let v = a[r][c].abs();
        if v > best {
            (piv, best) = (r, v);
        }
    }
    let d = a[piv][c];
    if d == 0.0 || !d.is_finite() {
        return false;
    }
    if piv != c {
        a.swap(c, piv);
        b.swap(c, piv);
    }
    let inv = 1.0 / d;
    // A copy of the pivot row: with it the update loop vectorises (measured).
    let pivot_row = a[c];
    let bc = b[c];
    for r in c + 1..M {
        let row = &mut a[r];
        let f = row[c] * inv;
        if f != 0.0 {
            for (x, p) in row.iter_mut().zip(&pivot_row) {
                *x -= f * p;
            }
            b[r] -= f * bc;
        }
    }
    true
}

avx2_twin! {
    /// [`lu_fixed`] for the n×n row-major A (n ≤ M; A left unchanged), padded with the identity
    /// (the padding's unknowns are 0 and never pivot into the rest).
    fn lu_padded<const M: usize> / lu_padded_avx2 => lu_padded_body(a_in: &[f64], b_in: &mut [f64], n: usize) -> bool;
}

#[inline(always)]
fn lu_padded_body<const M: usize>(a_in: &[f64], b_in: &mut [f64], n: usize) -> bool {
    let mut a = [[0.0; M]; M];
    let mut b = [0.0; M];
    for r in 0..M {
        if r < n {
            a[r][..n].copy_from_slice(&a_in[r * n..(r + 1) * n]);
            b[r] = b_in[r];
        } else {
            a[r][r] = 1.0;
        }
    }
    let ok = lu_fixed(&mut a, &mut b);
    if ok {
        b_in[..n].copy_from_slice(&b[..n]);
    }
    ok
}

/// Solve A x = b in place (A n×n row-major, overwritten by its LU factors when n > 24; x in `b`) by
/// Gaussian elimination with partial pivoting (Golub & Van Loan, Alg. 3.4.1); false if a
/// pivot is zero or not finite.
fn lu_solve(a: &mut [f64], b: &mut [f64], n: usize) -> bool {
    // The polish's systems (n ≤ 23): at a fixed size on the stack, which vectorises (measured).
    match n {
        n if n <= 5 => return lu_padded::<5>(a, b, n),
        n if n <= 9 => return lu_padded::<9>(a, b, n),
        // The double structure's reduced system (ni + 4, ni ≤ 7 here) at its own size.
        10 => return lu_padded::<10>(a, b, n),
        11 => return lu_padded::<11>(a, b, n),
        n if n <= 12 => return lu_padded::<12>(a, b, n),
        n if n <= 16 => return lu_padded::<16>(a, b, n),
        n if n <= 24 => return lu_padded::<24>(a, b, n),
        _ => {}
    }
    for c in 0..n {
        let mut piv = c;
        for r in c + 1..n {
            if a[r * n + c].abs() > a[piv * n + c].abs() {
                piv = r;
            }
        }
        let d = a[piv * n + c];
        if d == 0.0 || !d.is_finite() {
            return false;
        }
        if piv != c {
            for x in 0..n {
                a.swap(c * n + x, piv * n + x);
            }
            b.swap(c, piv);
        }
        let (top, rest) = a.split_at_mut((c + 1) * n);
        let pivot_row = &top[c * n + c + 1..(c + 1) * n];
        for (i, row) in rest.chunks_exact_mut(n).enumerate() {
            let f = row[c] / d;
            if f != 0.0 {
                for (x, &p) in row[c + 1..].iter_mut().zip(pivot_row) {
                    *x -= f * p;
                }
                b[c + 1 + i] -= f * b[c];
            }
        }
    }
    for c in (0..n).rev() {
        let mut s = b[c];
        for x in c + 1..n {
            s -= a[c * n + x] * b[x];
        }
        b[c] = s / a[c * n + c];
    }
    b.iter().all(|x| x.is_finite())
}

/// The hard case's centre at τ = λ_max, shared by the cold crossover and the warm re-start:
/// r₀ = Σ τ nⱼ/(τ − pⱼ) vⱼ and φ² = Σ pⱼ rⱼ²/τ² over the two lower eigenpairs (pⱼ, vⱼ) of G
/// (eigenvalues ascending, nⱼ = vⱼᵀN); the callers put ±s v_max on r₀ with s² from 1 − φ².
fn hard_case_centre(tau: f64, p: &Vector3<f64>, nk: &Vector3<f64>, v: &Matrix3<f64>) -> (Vector3<f64>, f64) {
    let mut r0 = Vector3::zeros();
    let mut phi2 = 0.0;
    for j in 0..2 {
        if tau - p[j] > 1e-12 * tau {
            let rj = tau * nk[j] / (tau - p[j]);
            r0 += v.column(j) * rj;
            phi2 += p[j].max(0.0) * rj * rj / (tau * tau);
        }
    }
    (r0, phi2)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::airframe::Airframe;
    use crate::allocation::{Bounds, Request};
    use nalgebra::DVector;

    /// ρ of [`solver_for_jacobian_tests`].
    pub(super) const RHO: f64 = 0.2;

    /// The ADMIRE solver set up for one request (d_des = (−2.9, 5.4, −7.2), ρ = [`RHO`], no
    /// rate window) with effectiveness `eff`: the problem of the Jacobian tests.
    pub(super) fn solver_for_jacobian_tests(eff: DVector<f64>) -> RftcaFast {
        let af = Airframe::admire();
        let mut s = RftcaFast::new(&af);
        let req = Request { d_des: DVector::from_vec(vec![-2.9, 5.4, -7.2]), eff, rho: RHO, u_prev: None };
        let bounds = Bounds::new(&af, &req);
        let d = Vector3::new(req.d_des[0], req.d_des[1], req.d_des[2]);
        s.setup(&req, &bounds, &d);
        s
    }

    /// An arbitrary point of the box (not a solution), the third free surface's bound active.
    pub(super) fn arbitrary_start(pol: &mut Polish, p: &Problem) {
        let nf = p.nf();
        for i in 0..nf {
            pol.u[i] = 0.3 * p.lo[i] + 0.7 * p.hi[i] - 0.5 * i as f64;
            pol.act[i] = if i == 2 { 1 } else { 0 };
        }
        pol.inact.clear();
        pol.inact.extend((0..nf).filter(|&i| pol.act[i] == 0));
    }

    /// `jac` (dim × dim, row-major) against central differences (h = 1e-6) of `residual`,
    /// unknown c moved by `shift(pol, c, h)`; `what` names the system in a failure.
    pub(super) fn assert_jacobian(
        pol: &mut Polish,
        jac: &[f64],
        dim: usize,
        residual: impl Fn(&mut Polish) -> (Vec<f64>, Vec<f64>),
        shift: impl Fn(&mut Polish, usize, f64),
        what: &str,
    ) {
        for c in 0..dim {
            let h = 1e-6;
            shift(pol, c, h);
            let (_, fp) = residual(pol);
            shift(pol, c, -2.0 * h);
            let (_, fm) = residual(pol);
            shift(pol, c, h);
            for r in 0..dim {
                let fd = (fp[r] - fm[r]) / (2.0 * h);
                let an = jac[r * dim + c];
                assert!((fd - an).abs() <= 1e-5 * (1.0 + fd.abs()), "{what}: J[{r},{c}] = {an} vs fd {fd}");
            }
        }
    }

    /// The AVX2 builds of the fixed-size kernels give the SSE2 builds' answers to the bit (no FMA:
    /// the same IEEE operations in the same order), on random systems of the polish's sizes, the
    /// Schur path with a positive diagonal leading block. Skipped where the CPU has no AVX2.
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn avx2_kernels_agree_to_the_bit() {
        if !std::arch::is_x86_feature_detected!("avx2") {
            eprintln!("no AVX2: nothing to compare");
            return;
        }
        let mut seed = 0x2545_f491_4f6c_dd1du64;
        let mut rnd = || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        };
        for n in [4, 7, 10, 11, 16] {
            for _ in 0..50 {
                let a: Vec<f64> = (0..n * n).map(|_| rnd()).collect();
                let b: Vec<f64> = (0..n).map(|_| rnd()).collect();
                let (mut x1, mut x2) = (b.clone(), b.clone());
                let ok1 =
                    if n <= 11 { lu_padded_body::<11>(&a, &mut x1, n) } else { lu_padded_body::<16>(&a, &mut x1, n) };
                // SAFETY: AVX2 checked above.
                let ok2 = unsafe {
                    if n <= 11 { lu_padded_avx2::<11>(&a, &mut x2, n) } else { lu_padded_avx2::<16>(&a, &mut x2, n) }
                };
                assert_eq!(ok1, ok2);
                assert!(x1.iter().zip(&x2).all(|(p, q)| p.to_bits() == q.to_bits()), "lu n = {n}");
            }
        }
        for (ni, m) in [(7, 9), (5, 9), (7, 4)] {
            let n = ni + m;
            for _ in 0..50 {
                let mut a: Vec<f64> = (0..n * n).map(|_| rnd()).collect();
                for k in 0..ni {
                    for l in 0..ni {
                        a[k * n + l] = if k == l { 1.0 + rnd().abs() } else { 0.0 };
                    }
                }
                let b: Vec<f64> = (0..n).map(|_| rnd()).collect();
                let (mut x1, mut x2) = (b.clone(), b.clone());
                let (mut s1, mut s2) = (vec![0.0; ni * (SCHUR_MAX + 1)], vec![0.0; ni * (SCHUR_MAX + 1)]);
                let r1 = schur_fixed_body::<SCHUR_MAX>(&a, &mut x1, n, ni, &mut s1);
                // SAFETY: AVX2 checked above.
                let r2 = unsafe { schur_fixed_avx2::<SCHUR_MAX>(&a, &mut x2, n, ni, &mut s2) };
                assert_eq!(r1, r2);
                assert!(r1.is_some());
                assert!(x1.iter().zip(&x2).all(|(p, q)| p.to_bits() == q.to_bits()), "schur {ni} + {m}");
            }
        }
    }

    /// The per-surface structure's Schur step (`schur_step_single`, SSE2 and AVX2 builds)
    /// against the dense system's: to the bit against `newton_system` + `schur_solve` (the same
    /// operations in the same order), to roundoff against `lu_solve` of the dense J (an
    /// independent elimination), for one and two maximisers at arbitrary points.
    #[test]
    fn schur_step_matches_the_dense_system() {
        let s = solver_for_jacobian_tests(DVector::from_element(7, 1.0));
        let p = problem(&s.ws, s.b_unc.len(), RHO);
        assert!(p.single, "ADMIRE has the per-surface structure");
        for k in [1usize, 2] {
            for t in 0..12 {
                let mut pol = Polish::new(7, 7);
                arbitrary_start(&mut pol, &p);
                if t % 3 == 0 {
                    pol.act.iter_mut().for_each(|a| *a = 0);
                    pol.inact.clear();
                    pol.inact.extend(0..p.nf());
                }
                let tf = t as f64;
                for (i, u) in pol.u.iter_mut().enumerate() {
                    *u += 0.01 * tf * (i as f64 - 3.0);
                }
                pol.k = k;
                pol.r = [Vector3::new(0.3 + 0.1 * tf, -1.2, 0.7 - 0.05 * tf), Vector3::new(-0.8, 0.4 + 0.07 * tf, 1.1)];
                pol.tau = [2.5 + 0.1 * tf, 1.7 + 0.2 * tf];
                pol.w = if k == 2 { 0.35 + 0.03 * tf } else { 1.0 };
                let (n, g) = pol.eval(&p);
                pol.per_surface(&p);
                let dim = pol.newton_system(&p, &n, &g);
                let ni = pol.inact.len();
                let (jac, rhs) = (pol.jac[..dim * dim].to_vec(), pol.rhs[..dim].to_vec());
                let mut dense = rhs.clone();
                assert_eq!(schur_solve(&jac, &mut dense, dim, ni, &mut vec![0.0; 7 * (SCHUR_MAX + 1)]), Some(true));
                let (mut j2, mut lu) = (jac.clone(), rhs.clone());
                assert!(lu_solve(&mut j2, &mut lu, dim));
                let scale = lu.iter().fold(0.0f64, |a, x| a.max(x.abs()));
                let fused = |pol: &mut Polish, avx2: bool| -> Vec<f64> {
                    pol.rhs.iter_mut().for_each(|x| *x = f64::NAN);
                    let step = match (k, avx2) {
                        (1, false) => pol.schur_step_k1_body(&p, &n, &g),
                        (_, false) => pol.schur_step_k2_body(&p, &n, &g),
                        #[cfg(target_arch = "x86_64")]
                        // SAFETY: called only when the CPU has AVX2 (checked below).
                        (1, true) => unsafe { pol.schur_step_k1_avx2(&p, &n, &g) },
                        #[cfg(target_arch = "x86_64")]
                        // SAFETY: as above.
                        (_, true) => unsafe { pol.schur_step_k2_avx2(&p, &n, &g) },
                        #[cfg(not(target_arch = "x86_64"))]
                        _ => unreachable!(),
                    };
                    assert_eq!(step, Some(true), "k {k}, t {t}");
                    pol.rhs[..dim].to_vec()
                };
                let mut builds = vec![fused(&mut pol, false)];
                #[cfg(target_arch = "x86_64")]
                if std::arch::is_x86_feature_detected!("avx2") {
                    builds.push(fused(&mut pol, true));
                }
                for x in &builds {
                    assert!(
                        x.iter().zip(&dense).all(|(a, b)| a.to_bits() == b.to_bits()),
                        "k {k}, t {t}: {x:?} vs {dense:?}"
                    );
                    for (a, b) in x.iter().zip(&lu) {
                        assert!((a - b).abs() <= 1e-9 * scale, "k {k}, t {t}: {a} vs lu {b}");
                    }
                }
            }
        }
    }

    /// The Newton system's Jacobian against central differences of its residual, for one and
    /// two maximisers, at an arbitrary point (not a solution).
    #[test]
    fn jacobian_matches_finite_differences() {
        let mut eff = DVector::from_element(7, 1.0);
        eff[1] = 0.4;
        eff[3] = 0.0;
        let s = solver_for_jacobian_tests(eff);
        let p = problem(&s.ws, s.b_unc.len(), RHO);
        for k in [1usize, 2] {
            let mut pol = Polish::new(7, 7);
            arbitrary_start(&mut pol, &p);
            pol.k = k;
            pol.r = [Vector3::new(0.3, -1.2, 0.7), Vector3::new(-0.8, 0.4, 1.1)];
            pol.tau = [2.5, 1.7];
            pol.w = if k == 2 { 0.35 } else { 1.0 };
            let residual = |pol: &mut Polish| -> (Vec<f64>, Vec<f64>) {
                let (n, g) = pol.eval(&p);
                pol.per_surface(&p);
                let dim = pol.newton_system(&p, &n, &g);
                (pol.jac[..dim * dim].to_vec(), pol.rhs[..dim].iter().map(|x| -x).collect())
            };
            let (jac, _) = residual(&mut pol);
            let dim = pol.inact.len() + 4 * k + usize::from(k == 2);
            let ni = pol.inact.len();
            // Unknown c of [u_I, (r_i, τ_i), w] moved by h.
            let shift = |pol: &mut Polish, c: usize, h: f64| {
                if c < ni {
                    pol.u[pol.inact[c]] += h;
                } else if c < ni + 4 * k {
                    let (i, x) = ((c - ni) / 4, (c - ni) % 4);
                    if x < 3 { pol.r[i][x] += h } else { pol.tau[i] += h }
                } else {
                    pol.w += h;
                }
            };
            assert_jacobian(&mut pol, &jac, dim, residual, shift, &format!("k {k}"));
        }
    }
}

//! RFTCA by a structure-exploiting barrier Newton method (issue 5): the same
//! optimum as the SDP of the paper's Theorem 3 ([`super::rftca::RftcaSdp`],
//! SPEC §3), in microseconds, with 3×3 linear algebra only.
//!
//! # The reduced problem
//!
//! With M(u) = [B₁Wu … B_qWu] (3×q), N(u) = BWu − d_des and S(u, τ) = τI₃ − ρ²M Mᵀ,
//! the Schur complement of the τI_q block of the SPEC §3 LMI gives, for τ > 0 and S ≻ 0,
//!
//! ```text
//! LMI ⪰ 0  ⇔  λ ≥ f(u, τ) = τ + Nᵀ(I₃ − (ρ²/τ) M Mᵀ)⁻¹N = τ (1 + Nᵀ S⁻¹ N),
//! ```
//!
//! so the SDP is min f(u, τ) + ε‖u − u₀‖² over lo ≤ u ≤ hi and S ≻ 0. f is jointly
//! convex (the λ-projection of the LMI's feasible set), and min_τ f(u, τ) = r²(u),
//! the squared worst-case residual of the paper's Eq. 10 (S-lemma). For the
//! per-surface structure Bᵢ = B ξᵢ ξᵢᵀ, M Mᵀ = B diag(Wu)² Bᵀ; explicit Bᵢ are handled
//! by the same code, since M(u) = M₀ + Σᵢ uᵢ Aᵢ is linear in u either way
//! (Aᵢ = [B₁Wξᵢ … B_qWξᵢ]). Surfaces that are not free (lost, or pinned by the rate
//! window) contribute their held value to M₀ and N₀, exactly as in the SDP; the
//! speed-weighted term Σ εᵢ(uᵢ − u₀ᵢ)² (u₀ = neutral, εᵢ = ε₀ (rate_max/rateᵢ)²,
//! ε₀ = [`DEFAULT_EPSILON`]) and the scaling of d_des into the attainable moment set
//! (Durham 1993, [`super::attainable`]) are the SDP's ([`super::rftca`] documents
//! both): the solver minimises the worst case for s·d_des, and reports λ, the
//! worst case against the original d_des, by the secular-equation route of
//! [`super::worst_case::max_over_gram`] when s·d_des ≠ d_des.
//!
//! # The method
//!
//! A primal log-barrier path-following method on x = (u_free, τ):
//!
//! ```text
//! min f(u, τ) + ε‖u − u₀‖² − μ [ log det S(u, τ) + Σ log(uᵢ − loᵢ) + Σ log(hiᵢ − uᵢ) ]
//! ```
//!
//! −log det S is convex (S is matrix-concave in (u, τ)) and keeps the iterates in
//! the domain of f, also in the "hard case" where the optimal τ lies on
//! τ = ρ²λ_max(M Mᵀ). Each μ is followed by damped Newton steps with exact
//! gradient and Hessian (formulas at `RftcaFast::derivatives`; for the per-surface
//! structure the rank-2 form of ∂S/∂uₖ, `RftcaFast::derivatives_single`). The box
//! enters primal–dual (Wächter & Biegler 2006): the Hessian's box term is z/s, with bound
//! duals z updated by their own Newton step, instead of the primal μ/s²; the Newton
//! direction is still a descent direction of the barrier function, whose line search is
//! unchanged. The first Newton step after each reduction of μ to μ⁺ is the tangent
//! predictor of the central path: gradient at μ⁺, the S-barrier's Hessian still at the old μ
//! (as the box duals z still are), i.e. dx = −H(μ)⁻¹(∇f + μ⁺∇B) = (μ − μ⁺) dx/dμ at a
//! centred point (Fiacco & McCormick 1968, §5; Nocedal & Wright 2006, §19.3's extrapolation);
//! with the Hessian at μ⁺ the first step overshoots where the barrier's curvature grows as
//! 1/μ (the hard case, τ → ρ²λ_max). μ shrinks until
//! the central-path gap bound ν μ (ν = 3 + 2·#free) is below the tolerance. Every
//! iterate is strictly feasible, so at any stop (also at the iteration bound, status
//! [`Status::Inaccurate`]) u is inside the bounds and λ = f(u, τ) is a valid
//! certificate: an upper bound on r²(u), tight at the optimum.
//!
//! S⁻¹ and log det S come from the closed-form eigendecomposition of ρ²M Mᵀ
//! ([`super::sym3`]: Smith 1961 / Kopp 2008 eigenvalues, Eberly 2014 vectors, one Jacobi
//! sweep), computed once per point (a new μ at the same u reuses it). The line search
//! backtracks by quadratic interpolation (Nocedal & Wright 2006, §3.5); Newton systems of
//! order ≤ 8 are solved in fixed-size arrays. [`RftcaFast::with_warm_start`] (on by default)
//! starts from the previous answer by the exact Newton polish of `rftca_polish.rs`, under a
//! certificate as tight as this method's stopping rule, and falls back to the barrier.
//!
//! The Newton iterations allocate nothing: all work arrays are sized at
//! construction (`Workspace`). [`RftcaFast::solve_into`] with a reused
//! [`Bounds`] and [`Allocation`] makes no heap allocation per call; the trait's
//! `allocate` builds both afresh, and the pseudo-inverse fallback allocates.

// Index loops mirror the maths over several parallel work arrays (xₖ, cₖ, A_{k,j}, lo/hi).
#![allow(clippy::needless_range_loop)]

use super::attainable::{FacetNormals, Generator, SupportCache};
use super::rftca::{DEFAULT_SPEED_WEIGHT, speed_weights};
use super::sym3::sym_eigen3;
use super::{Allocation, Allocator, Bounds, Method, Request, Status};
use crate::airframe::Airframe;
use nalgebra::{DMatrix, DVector, Matrix3, Vector3};

#[path = "rftca_polish.rs"]
mod polish;
pub use polish::{Certificate, PolishStats, WarmFailure};

/// Default uniqueness weight ε, the same as the SDP's.
pub use super::rftca::DEFAULT_EPSILON;

/// Steps (affine and polish) of uncertified early crossovers after which a cold solve tries no
/// more of them: bounds the worst case, where all three attempts of the active-set polish fail
/// after up to 21 steps each (measured in the paper loop, cold: 73 Newton steps at most without
/// the bound, 42 with it, against 49 before the active-set polish; the mean 8.35 → 8.33; over the
/// 400 bench problems 10.02 → 10.05 steps per solve, 136,658 → 136,814 instructions).
const EARLY_SPENT: u32 = 20;

/// The μ stage (counted as [`EarlyCrossover::stages`] counts) from which a fallback whose
/// [`EARLY_SPENT`] budget is gone tries one more crossover, with the k ≤ 2 point Newton of the
/// converged point (10 steps) rather than the active-set polish ([`RftcaFast::late_crossover`]).
/// A failed warm solve leaves its fallback one early attempt; where that fails too (16–20 steps
/// at the gateway's step loop: the active-set polish from stage 1 or 2 spending its budget),
/// the barrier ran on to its end, 5–6 more stages. From stage 3 (νμ/|Φ| ≈ 1e-4) the crossover
/// certifies in 1–8 steps there. Measured on the step loop (`peer` driver, README "Gateway",
/// session 9).
const LATE_STAGE: u32 = 3;

/// Newton steps after which the solver stops with [`Status::Inaccurate`].
pub const DEFAULT_MAX_ITER: u32 = 150;

/// Relative and absolute tolerance on the gap bound ν μ of the final central point.
const GAP_REL: f64 = 1e-9;
const GAP_ABS: f64 = 1e-11;
/// Barrier reduction per outer step.
const MU_FACTOR: f64 = 0.05;
/// Relative step at which the τ re-centring stops: Newton's last step leaves an error of about
/// its square, and Φ's error is second order in τ's (∂Φ/∂τ = 0 at τ*), so this is exact in f64.
const TAU_TOL: f64 = 1e-8;
/// A μ before the last counts as centred when the Newton decrement² is below this multiple of
/// the gap bound ν μ (the last μ is centred to 1e-11 relative, which keeps the certificate).
const CENTRING: f64 = 1.0;

/// Work arrays, sized for m surfaces and q uncertainty directions at construction.
struct Workspace {
    /// Indices of the free surfaces.
    free: Vec<usize>,
    /// cᵢ = B W ξᵢ for each free surface (the column of BW).
    c: Vec<Vector3<f64>>,
    /// A_{i,j} = Bⱼ W ξᵢ, flat [k·q + j] for the k-th free surface.
    a: Vec<Vector3<f64>>,
    /// Sparsity of A: which A_{k,j} ≠ 0, and the j's of each k (nz[nz_off[k]..nz_off[k+1]]);
    /// for the per-surface structure only j = i.
    a_nz: Vec<bool>,
    nz: Vec<usize>,
    nz_off: Vec<usize>,
    /// Exactly one j per free surface, no two the same (the per-surface structure Bᵢ = B ξᵢξᵢᵀ):
    /// [`RftcaFast::derivatives`] then uses the rank-2 form of S_k.
    single: bool,
    /// a_k = A_{k,j_k} and j_k of that case (set up once per solve), m_k = M_{j_k} at the
    /// current point, S⁻¹a_k and S⁻¹m_k: contiguous per free surface, for the Hessian loops.
    ak: Vec<Vector3<f64>>,
    jk: Vec<usize>,
    mk: Vec<Vector3<f64>>,
    pa: Vec<Vector3<f64>>,
    pm: Vec<Vector3<f64>>,
    /// Constant parts M₀ (q columns) and N₀ from the held surfaces and d_des.
    m0: Vec<Vector3<f64>>,
    n0: Vector3<f64>,
    lo: Vec<f64>,
    hi: Vec<f64>,
    u0: Vec<f64>,
    /// εᵢ/σ² of each free surface.
    eps: Vec<f64>,
    /// Dual variables of the lower and upper bound of each free surface and their steps
    /// (primal–dual barrier: the Hessian's box term is z/s instead of the primal μ/s²).
    zl: Vec<f64>,
    zh: Vec<f64>,
    dzl: Vec<f64>,
    dzh: Vec<f64>,
    /// Current point x = (u_free, τ), Newton step, trial point.
    x: Vec<f64>,
    dx: Vec<f64>,
    xt: Vec<f64>,
    grad: Vec<f64>,
    /// ∂h/∂x_k.
    hk: Vec<f64>,
    /// Hessian and its Cholesky factor (n×n, row-major).
    hess: Vec<f64>,
    chol: Vec<f64>,
    /// M columns at the current point.
    m: Vec<Vector3<f64>>,
    /// Per variable k: v_k = N_k − S_k y, S⁻¹v_k, and S⁻¹S_k.
    v: Vec<Vector3<f64>>,
    sv: Vec<Vector3<f64>>,
    t: Vec<Matrix3<f64>>,
    /// A_{i,j}ᵀ y and S⁻¹A_{i,j}, flat like `a`.
    aty: Vec<f64>,
    sa: Vec<Vector3<f64>>,
    p: Vec<f64>,
    /// τ − ρ²λ_max(M Mᵀ) at the current point: the guess for the next centring.
    t_gap: f64,
    /// The eigendecomposition of ρ²M Mᵀ at `x` (valid when `eig_x_valid`) and at the last
    /// trial point: a new μ re-centres τ only, at the same u, so it needs no new one.
    eig_x: (Vector3<f64>, Matrix3<f64>),
    eig_t: (Vector3<f64>, Matrix3<f64>),
    eig_x_valid: bool,
    /// Problem scale σ: B, Bᵢ and d_des enter divided by σ, λ comes out as λ/σ².
    sigma: f64,
    /// What the free set, cᵢ, A_{i,j} and their sparsity were formed from (eff and the free mask,
    /// bit for bit, and σ): a request with the same ones reuses them ([`RftcaFast::setup`]).
    key_eff: Vec<f64>,
    key_free: Vec<bool>,
    key_sigma: f64,
    key_valid: bool,
    /// The final μ of the last solve.
    mu: f64,
}

impl Workspace {
    fn new(m: usize, q: usize) -> Self {
        let n = m + 1;
        Self {
            free: Vec::with_capacity(m),
            c: vec![Vector3::zeros(); m],
            a: vec![Vector3::zeros(); m * q],
            a_nz: vec![false; m * q],
            nz: Vec::with_capacity(m * q),
            nz_off: Vec::with_capacity(m + 1),
            single: false,
            ak: vec![Vector3::zeros(); m],
            jk: vec![0; m],
            mk: vec![Vector3::zeros(); m],
            pa: vec![Vector3::zeros(); m],
            pm: vec![Vector3::zeros(); m],
            m0: vec![Vector3::zeros(); q],
            n0: Vector3::zeros(),
            lo: vec![0.0; m],
            hi: vec![0.0; m],
            u0: vec![0.0; m],
            eps: vec![0.0; m],
            zl: vec![0.0; m],
            zh: vec![0.0; m],
            dzl: vec![0.0; m],
            dzh: vec![0.0; m],
            x: vec![0.0; n],
            dx: vec![0.0; n],
            xt: vec![0.0; n],
            grad: vec![0.0; n],
            hk: vec![0.0; n],
            hess: vec![0.0; n * n],
            chol: vec![0.0; n * n],
            m: vec![Vector3::zeros(); q],
            v: vec![Vector3::zeros(); n],
            sv: vec![Vector3::zeros(); n],
            t: vec![Matrix3::zeros(); n],
            aty: vec![0.0; m * q],
            sa: vec![Vector3::zeros(); m * q],
            sigma: 1.0,
            key_eff: vec![0.0; m],
            key_free: vec![false; m],
            key_sigma: 0.0,
            key_valid: false,
            mu: 0.0,
            p: vec![0.0; q],
            t_gap: 1.0,
            eig_x: (Vector3::zeros(), Matrix3::zeros()),
            eig_t: (Vector3::zeros(), Matrix3::zeros()),
            eig_x_valid: false,
        }
    }
}

/// The quantities of one point that the objective and the derivatives share.
struct Point {
    /// N(u), S(u, τ), S⁻¹, y = S⁻¹N.
    n: Vector3<f64>,
    s_inv: Matrix3<f64>,
    y: Vector3<f64>,
    /// f(u, τ) + ε‖u − u₀‖² and the barrier −log det S − Σ box logs.
    objective: f64,
    barrier: f64,
    /// f(u, τ) alone: the certificate λ.
    f: f64,
    /// τ − ρ²λ_max(M Mᵀ) > 0.
    t: f64,
}

/// Fast exact RFTCA (see the module documentation).
pub struct RftcaFast {
    b: DMatrix<f64>,
    b_unc: Vec<DMatrix<f64>>,
    /// Column i of B and of each Bⱼ, flat [i·(q + 1)] and [i·(q + 1) + 1 + j]: [`Self::setup`]
    /// reads them per surface without the matrices' index checks.
    cols: Vec<Vector3<f64>>,
    /// The j with column i of Bⱼ ≠ 0, surface by surface (col_js[col_js_off[i]..col_js_off[i + 1]],
    /// ascending; only j = i for the per-surface structure), and all j: A_{i,j} = Bⱼ W ξᵢ/σ is 0
    /// for the others whatever the request, so [`Self::setup`] forms only these (README "The
    /// cold path, sixth round").
    col_js: Vec<usize>,
    col_js_off: Vec<usize>,
    all_js: Vec<usize>,
    neutral: DVector<f64>,
    /// Position limits: the AMS of the direction preservation.
    u_min: DVector<f64>,
    u_max: DVector<f64>,
    /// Uniqueness weight ε and speed weight κ: εᵢ(ρ) = wᵢ (ε + κρ²), wᵢ = `speed`ᵢ.
    epsilon: f64,
    kappa: f64,
    speed: DVector<f64>,
    /// Scale unattainable demands into the AMS first (default true).
    preserve: bool,
    gens: Vec<Generator>,
    /// The AMS facet normals of B, for the scaling of d_des (computed once).
    normals: FacetNormals,
    /// The supports of the last AMS seen (bit-exact reuse while eff and the limits stay).
    supports: SupportCache,
    max_iter: u32,
    ws: Workspace,
    /// The bounded pseudo-inverse, answering when the Newton method cannot.
    fallback: super::pinv::Pinv,
    /// Start each solve from the previous answer (default true; see [`RftcaFast::with_warm_start`]).
    warm_start: bool,
    /// The exact warm path and polish ([`polish`]).
    polish: polish::Polish,
    /// The crossover from a centred barrier point before the end (None: at the end only).
    early: Option<EarlyCrossover>,
}

/// When and how the barrier path tries the exact polish of `rftca_polish.rs` before it has
/// converged (the early crossover): at the end of each μ stage s (0 = the first μ) with bit s of
/// `stages` set, and with bit 31 at the start point (u pulled into the box, τ centred at μ₀),
/// from the centred point or (`extrapolate`) the end of the affine step to μ = 0
/// clipped to the box, with the structure read off by the thresholds active = `active`·νμ/|Φ|
/// (fraction of the box width), hard case when τ − λ_max ≤ `hard`·μ, double λ_max when
/// λ₁ − λ₂ ≤ `double`·μ; a run still making relative steps above 1 after `give_up` steps is
/// abandoned. A certified polish answers, with the same certificate as at the barrier's end
/// (U − L within the barrier's own gap tolerance); otherwise the barrier goes on from its
/// centred point, so nothing is lost but the polish's steps.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EarlyCrossover {
    pub stages: u32,
    pub active: f64,
    pub hard: f64,
    pub double: f64,
    pub give_up: u32,
    pub extrapolate: bool,
    /// A guessed double λ_max that fails is retried as the k ≤ 2 point structure.
    pub retry: bool,
    /// The k ≤ 2 point polish as a primal active-set method (surfaces a step would carry out
    /// of the box join the active set first, a single maximiser re-centred; a budget of
    /// 20 steps and 10 changes), which certifies from coarser points (README "The cold path,
    /// fourth round").
    pub active_set: bool,
    /// At the first μ stage (bit 0 of `stages`, and at the start point, bit 31), where
    /// νμ/|Φ| is about 1: the active threshold's factor in place of `active`; no attempt when
    /// λ_max(G) at the centred point is within `first_near_double`·λ_max of the next eigenvalue
    /// (the double structure does not certify from there, and k ≤ 2 points do not fit: the next
    /// stage decides), and otherwise k ≤ 2 points only (no double guess; 3μ is wider than any
    /// eigengap at that μ). README "The cold path, fifth round".
    pub first_active: f64,
    pub first_near_double: f64,
}

impl EarlyCrossover {
    /// The default, measured on the 400 bench problems and the paper loop (README "The cold
    /// path, fourth round" and "fifth round"): from the start point (unless λ_max(G) is near
    /// double there), then after the second, third and fourth μ (νμ/|Φ| = 5e-2, 2.5e-3 and
    /// 1.25e-4), from the affine step's end, with the active-set polish.
    pub const DEFAULT: EarlyCrossover = EarlyCrossover {
        stages: 1 << 31 | 0b1110,
        active: 0.03,
        hard: 10.0,
        double: 3.0,
        give_up: 2,
        extrapolate: true,
        retry: true,
        active_set: true,
        first_active: 0.015,
        first_near_double: 0.7,
    };
}

impl RftcaFast {
    pub fn new(af: &Airframe) -> Self {
        let m = af.n_surfaces();
        let q = af.b_unc.len();
        let normals = FacetNormals::new(&af.b);
        // Surface by surface, the j with column i of Bⱼ ≠ 0 ([`Self::col_js`]).
        let js: Vec<Vec<usize>> =
            (0..m).map(|i| (0..q).filter(|&j| (0..3).any(|r| af.b_unc[j][(r, i)] != 0.0)).collect()).collect();
        Self {
            b: af.b.clone(),
            b_unc: af.b_unc.clone(),
            cols: (0..m)
                .flat_map(|i| {
                    let col = move |mat: &DMatrix<f64>| Vector3::new(mat[(0, i)], mat[(1, i)], mat[(2, i)]);
                    std::iter::once(col(&af.b)).chain(af.b_unc.iter().map(col))
                })
                .collect(),
            col_js: js.concat(),
            col_js_off: std::iter::once(0)
                .chain(js.iter().scan(0, |n, v| {
                    *n += v.len();
                    Some(*n)
                }))
                .collect(),
            all_js: (0..q).collect(),
            neutral: af.u_neutral(),
            u_min: af.u_min(),
            u_max: af.u_max(),
            epsilon: DEFAULT_EPSILON,
            kappa: DEFAULT_SPEED_WEIGHT,
            speed: speed_weights(af),
            preserve: true,
            gens: Vec::with_capacity(m),
            supports: SupportCache::new(&normals),
            normals,
            max_iter: DEFAULT_MAX_ITER,
            ws: Workspace::new(m, q),
            fallback: super::pinv::Pinv::new(af),
            warm_start: true,
            polish: polish::Polish::new(m, q),
            early: Some(EarlyCrossover::DEFAULT),
        }
    }

    /// When to try the crossover before the barrier has converged (default
    /// [`EarlyCrossover::DEFAULT`]; None: the barrier to its end, polished there only with the
    /// warm start on).
    pub fn with_early_crossover(mut self, early: Option<EarlyCrossover>) -> Self {
        self.early = early;
        self
    }

    /// Set the uniqueness weight ε of εᵢ(ρ) = wᵢ (ε + κρ²).
    pub fn with_epsilon(mut self, epsilon: f64) -> Self {
        self.epsilon = epsilon;
        self
    }

    /// Set the speed weight κ of εᵢ(ρ) = wᵢ (ε + κρ²) (0: no speed weighting beyond ε).
    pub fn with_speed_weight(mut self, kappa: f64) -> Self {
        self.kappa = kappa;
        self
    }

    /// Set the per-surface weights wᵢ (default [`speed_weights`]; all 1: uniform).
    pub fn with_weights(mut self, weights: DVector<f64>) -> Self {
        self.speed = weights;
        self
    }

    /// Scale unattainable demands into the attainable set first (default) or not (the paper).
    pub fn with_direction_preservation(mut self, on: bool) -> Self {
        self.preserve = on;
        self
    }

    /// The paper's method exactly: ε = 0 and no scaling of d_des.
    pub fn paper(af: &Airframe) -> Self {
        Self::new(af).with_epsilon(0.0).with_speed_weight(0.0).with_direction_preservation(false)
    }

    /// Warm start across calls (default on; issue 12): from the previous answer, Newton on the
    /// minimax optimality system of `rftca_polish.rs`, accepted only when its certificate holds to the
    /// cold path's gap tolerance; otherwise the cold barrier solve answers, and its answer is
    /// polished the same way (crossover) to start the next call. Off: the barrier alone, as
    /// before (`tests/rftca_polish.rs`, `tests/rftca_warm_start.rs`, `benches/peer.rs`).
    pub fn with_warm_start(mut self, on: bool) -> Self {
        self.warm_start = on;
        self.polish.invalidate();
        self
    }

    /// Forget the previous optimum: the next solve starts cold.
    pub fn reset_warm_start(&mut self) {
        self.polish.invalidate();
    }

    /// Counters of the warm path (attempts, certified answers, Newton steps) since construction.
    pub fn polish_stats(&self) -> PolishStats {
        self.polish.stats
    }

    /// Set the bound on Newton steps.
    pub fn with_max_iter(mut self, max_iter: u32) -> Self {
        self.max_iter = max_iter;
        self
    }

    fn q(&self) -> usize {
        self.b_unc.len()
    }

    avx2_twin! {
        /// Fill the workspace's problem data from the request: free set, cᵢ, A_{i,j}, M₀, N₀.
        ///
        /// Demands beyond any the surfaces can produce (‖d_des‖ > 10³) are scaled:
        /// B, Bᵢ and d_des enter divided by σ = ‖d_des‖/10³, ε by σ², so that f and
        /// log det S cannot overflow; the minimiser is the same and λ = σ²·λ_scaled.
        ///
        /// The free set, cᵢ, A_{i,j} and their sparsity are kept from the previous call when eff,
        /// the free mask and σ are the same bit for bit (a control loop's steady state; the
        /// same values as formed anew); the bounds, u₀, εᵢ, M₀ and N₀ are formed every call.
        fn setup / setup_avx2 => setup_body(&mut self, req: &Request, bounds: &Bounds, d: &Vector3<f64>);
    }

    #[inline(always)]
    fn setup_body(&mut self, req: &Request, bounds: &Bounds, d: &Vector3<f64>) {
        let q = self.q();
        let m = self.b.ncols();
        let ws = &mut self.ws;
        ws.sigma = (d.norm() / 1e3).max(1.0);
        ws.eig_x_valid = false;
        let inv = 1.0 / ws.sigma;
        // The free set, cᵢ, A_{i,j} and their sparsity depend on eff, the free mask and σ only: in a
        // control loop they stay for long stretches while d_des and the rate windows move.
        let same = ws.key_valid
            && ws.key_sigma.to_bits() == ws.sigma.to_bits()
            && req.eff.len() == m
            && bounds.free.len() == m
            && ws.key_eff.iter().zip(req.eff.as_slice()).all(|(a, b)| a.to_bits() == b.to_bits())
            && ws.key_free == bounds.free;
        if !same {
            ws.free.clear();
            ws.free.extend((0..m).filter(|&i| bounds.free[i]));
            ws.nz.clear();
            ws.nz_off.clear();
            ws.nz_off.push(0);
            ws.single = true;
        }
        ws.n0 = -d * inv;
        ws.m0.iter_mut().for_each(|c| *c = Vector3::zeros());
        // Exact-length views of the per-surface inputs (no index checks in the loop).
        let (eff, free) = (&req.eff.as_slice()[..m], &bounds.free[..m]);
        let (lo, hi, hold) = (&bounds.lo.as_slice()[..m], &bounds.hi.as_slice()[..m], &bounds.hold.as_slice()[..m]);
        let (neutral, speed) = (&self.neutral.as_slice()[..m], &self.speed.as_slice()[..m]);
        let eps_rho = self.epsilon + self.kappa * req.rho * req.rho;
        let mut k = 0;
        for (i, cols) in self.cols.chunks_exact(q + 1).enumerate().take(m) {
            let w = eff[i];
            let wi = w * inv;
            // The j of a nonzero column of Bⱼ: the others give A_{k,j} = 0 (finite factors), which
            // is neither stored nor read (A is read only at its nonzeros, nz, or where a_nz says).
            let structural = &self.col_js[self.col_js_off[i]..self.col_js_off[i + 1]];
            if free[i] {
                if !same {
                    ws.c[k] = cols[0] * wi;
                    let a_nz = &mut ws.a_nz[k * q..(k + 1) * q];
                    a_nz.fill(false);
                    for &j in if wi.is_finite() { structural } else { &self.all_js } {
                        let a = cols[1 + j] * wi;
                        if a != Vector3::zeros() {
                            ws.a[k * q + j] = a;
                            a_nz[j] = true;
                            ws.nz.push(j);
                        }
                    }
                    ws.nz_off.push(ws.nz.len());
                    let k0 = ws.nz_off[k];
                    if ws.nz.len() != k0 + 1 || ws.nz[..k0].contains(&ws.nz[k0]) {
                        ws.single = false;
                    } else {
                        ws.jk[k] = ws.nz[k0];
                        ws.ak[k] = ws.a[k * q + ws.nz[k0]];
                    }
                }
                ws.lo[k] = lo[i];
                ws.hi[k] = hi[i];
                ws.u0[k] = neutral[i];
                ws.eps[k] = speed[i] * eps_rho * inv * inv;
                k += 1;
            } else if w != 0.0 {
                let h = hold[i];
                ws.n0 += cols[0] * wi * h;
                // Adding an exact 0 to M₀ changes no bit (M₀ starts at +0).
                for &j in if wi.is_finite() && h.is_finite() { structural } else { &self.all_js } {
                    ws.m0[j] += cols[1 + j] * wi * h;
                }
            }
        }
        if !same {
            ws.key_valid = req.eff.len() == m && bounds.free.len() == m;
            if ws.key_valid {
                ws.key_eff.copy_from_slice(req.eff.as_slice());
                ws.key_free.copy_from_slice(&bounds.free);
                ws.key_sigma = ws.sigma;
            }
        }
    }

    avx2_twin! {
        /// Evaluate objective and barrier at u = `x` (or the trial point), with τ set
        /// to its exact minimiser τ*(u; μ) for `centre = Some(μ)` (see [`centre_tau`]),
        /// or at the τ stored in the point for None; None outside the domain.
        ///
        /// S is handled in the eigenbasis of ρ²M Mᵀ = V diag(a) Vᵀ: S = V diag(τ − aₖ) Vᵀ,
        /// which keeps S⁻¹ and log det S accurate when τ approaches ρ²λ_max(M Mᵀ).
        fn evaluate / evaluate_avx2 =>
            evaluate_body(&mut self, rho: f64, centre: Option<f64>, use_trial: bool) -> Option<Point>;
    }

    #[inline(always)]
    fn evaluate_body(&mut self, rho: f64, centre: Option<f64>, use_trial: bool) -> Option<Point> {
        let q = self.q();
        let ws = &mut self.ws;
        let nf = ws.free.len();
        let t_guess = ws.t_gap;
        let x = if use_trial { &mut ws.xt } else { &mut ws.x };
        let mut barrier = 0.0;
        let mut reg = 0.0;
        let mut n = ws.n0;
        // Σ log sᵢ as log of partial products, one log per few slacks (a log is ~50
        // instructions); a product is flushed before it could leave [1e-150, 1e150].
        let mut prod = 1.0;
        for k in 0..nf {
            let u = x[k];
            let (a, b) = (u - ws.lo[k], ws.hi[k] - u);
            if !(a > 0.0 && b > 0.0) {
                return None;
            }
            let ab = a * b;
            let next = prod * ab;
            if (1e-150..=1e150).contains(&next) && (1e-150..=1e150).contains(&ab) {
                prod = next;
            } else {
                barrier -= prod.ln() + a.ln() + b.ln();
                prod = 1.0;
            }
            reg += ws.eps[k] * (u - ws.u0[k]).powi(2);
            n += ws.c[k] * u;
        }
        barrier -= prod.ln();
        ws.m.copy_from_slice(&ws.m0);
        if ws.single {
            for k in 0..nf {
                ws.m[ws.jk[k]] += ws.ak[k] * x[k];
            }
        } else {
            for k in 0..nf {
                for &j in &ws.nz[ws.nz_off[k]..ws.nz_off[k + 1]] {
                    ws.m[j] += ws.a[k * q + j] * x[k];
                }
            }
        }
        let (a, v) =
            if !use_trial && ws.eig_x_valid { ws.eig_x } else { sym_eigen3(&(gram_lower(&ws.m) * (rho * rho))) };
        if use_trial {
            ws.eig_t = (a, v);
        } else {
            ws.eig_x = (a, v);
            ws.eig_x_valid = true;
        }
        let a_max = a.max();
        let nk = v.transpose() * n;
        let d = a.map(|ak| a_max - ak);
        let t = match centre {
            Some(mu) => centre_tau(&a, &d, &nk.component_mul(&nk), mu, t_guess),
            None => x[nf] - a_max,
        };
        if !(t > 0.0 && t.is_finite()) {
            return None;
        }
        let tau = a_max + t;
        x[nf] = tau;
        let inv = d.map(|dk| 1.0 / (t + dk));
        let s_inv = v * Matrix3::from_diagonal(&inv) * v.transpose();
        let y = v * nk.component_mul(&inv);
        let h: f64 = (0..3).map(|k| nk[k] * nk[k] * inv[k]).sum();
        // log det S = −log Π wₖ: one log, unless the product leaves f64's normal range.
        let w3 = inv[0] * inv[1] * inv[2];
        let logdet: f64 = if (1e-300..=1e300).contains(&w3) { -w3.ln() } else { inv.iter().map(|w| -w.ln()).sum() };
        let f = tau * (1.0 + h);
        if !(f.is_finite() && logdet.is_finite()) {
            return None;
        }
        barrier -= logdet;
        Some(Point { n, s_inv, y, objective: f + reg, barrier, f, t })
    }

    /// Gradient of objective + μ·barrier and its Hessian with the S-barrier's terms at
    /// `mu_h` (μ itself, or the previous μ for the tangent predictor) at the current point.
    ///
    /// With h = NᵀS⁻¹N, y = S⁻¹N, S_k = ∂S/∂x_k, v_k = N_k − S_k y:
    /// h_k = (v_k + N_k)ᵀy, h_kl = 2 v_kᵀS⁻¹v_l − yᵀS_kl y; f = τ(1 + h) gives
    /// f_k = δ_kτ(1 + h) + τh_k, f_kl = δ_kτ h_l + δ_lτ h_k + τh_kl. For log det S:
    /// ∂_k = tr(S⁻¹S_k), ∂_kl = tr(S⁻¹S_kl) − tr(S⁻¹S_k S⁻¹S_l). For uᵢ,
    /// S_k = −ρ²Σⱼ(A_{i,j}Mⱼᵀ + MⱼA_{i,j}ᵀ), S_kl = −ρ²Σⱼ(A_{i,j}A_{l,j}ᵀ + A_{l,j}A_{i,j}ᵀ);
    /// for τ, S_τ = I and N_τ = 0.
    fn derivatives(&mut self, pt: &Point, rho: f64, mu: f64, mu_h: f64) {
        if self.ws.single {
            self.derivatives_single(pt, rho, mu, mu_h);
            return;
        }
        let q = self.q();
        let ws = &mut self.ws;
        let nf = ws.free.len();
        let n = nf + 1;
        let tau = ws.x[nf];
        let r2 = rho * rho;
        let y = pt.y;
        let h = pt.n.dot(&y);
        for j in 0..q {
            ws.p[j] = ws.m[j].dot(&y);
        }
        // First-order pieces per variable.
        for k in 0..nf {
            let mut sky = Vector3::zeros();
            let mut sk = Matrix3::zeros();
            for &j in &ws.nz[ws.nz_off[k]..ws.nz_off[k + 1]] {
                let a = ws.a[k * q + j];
                let aty = a.dot(&y);
                ws.aty[k * q + j] = aty;
                ws.sa[k * q + j] = pt.s_inv * a;
                sky += a * ws.p[j] + ws.m[j] * aty;
                let am = a * ws.m[j].transpose();
                sk += am + am.transpose();
            }
            sky *= -r2;
            sk *= -r2;
            ws.v[k] = ws.c[k] - sky;
            ws.sv[k] = pt.s_inv * ws.v[k];
            ws.t[k] = pt.s_inv * sk;
        }
        ws.v[nf] = -y;
        ws.sv[nf] = pt.s_inv * ws.v[nf];
        ws.t[nf] = pt.s_inv;
        // h_k, then gradient.
        for k in 0..n {
            let nk = if k < nf { ws.c[k] } else { Vector3::zeros() };
            ws.hk[k] = (ws.v[k] + nk).dot(&y);
        }
        for k in 0..n {
            let hkv = ws.hk[k];
            let mut g = tau * hkv - mu * ws.t[k].trace();
            if k == nf {
                g += 1.0 + h;
            } else {
                let u = ws.x[k];
                g += 2.0 * ws.eps[k] * (u - ws.u0[k]) - mu / (u - ws.lo[k]) + mu / (ws.hi[k] - u);
            }
            ws.grad[k] = g;
        }
        // Hessian (lower triangle, mirrored).
        for k in 0..n {
            for l in 0..=k {
                let mut hkl = 2.0 * ws.v[k].dot(&ws.sv[l]);
                let mut tr_skl = 0.0;
                if k < nf && l < nf {
                    let mut ya = 0.0;
                    let mut asa = 0.0;
                    for &j in &ws.nz[ws.nz_off[k]..ws.nz_off[k + 1]] {
                        if ws.a_nz[l * q + j] {
                            ya += ws.aty[k * q + j] * ws.aty[l * q + j];
                            asa += ws.a[l * q + j].dot(&ws.sa[k * q + j]);
                        }
                    }
                    hkl += 2.0 * r2 * ya;
                    tr_skl = -2.0 * r2 * asa;
                }
                let mut fkl = tau * hkl;
                if k == nf {
                    fkl += ws.hk[l];
                }
                if l == nf {
                    fkl += ws.hk[k];
                }
                let tt = ws.t[k].component_mul(&ws.t[l].transpose()).sum();
                let mut val = fkl - mu_h * (tr_skl - tt);
                if k == l && k < nf {
                    let u = ws.x[k];
                    val += 2.0 * ws.eps[k] + ws.zl[k] / (u - ws.lo[k]) + ws.zh[k] / (ws.hi[k] - u);
                }
                ws.hess[k * n + l] = val;
                ws.hess[l * n + k] = val;
            }
        }
    }

    avx2_twin! {
        /// The bound duals after a primal step α·dx from `x` to `xt`: the Newton step of
        /// s z = μ linearised at the old point, dz = μ/s − z − (z/s) ds, to 0.99 of the
        /// boundary, then kept within [μ/(κ s), κ μ/s] of the new slack (κ = 1e10; Wächter &
        /// Biegler 2006, IPOPT Eq. 16), so that the primal–dual Hessian stays near the barrier's.
        fn update_duals / update_duals_avx2 => update_duals_body(&mut self, mu: f64, alpha: f64);
    }

    #[inline(always)]
    fn update_duals_body(&mut self, mu: f64, alpha: f64) {
        const KAPPA: f64 = 1e10;
        let ws = &mut self.ws;
        let nf = ws.free.len();
        let (x, xt, dx, lo, hi) = (&ws.x[..nf], &ws.xt[..nf], &ws.dx[..nf], &ws.lo[..nf], &ws.hi[..nf]);
        let (zl, zh, dzl, dzh) = (&mut ws.zl[..nf], &mut ws.zh[..nf], &mut ws.dzl[..nf], &mut ws.dzh[..nf]);
        let mut alpha_z: f64 = 1.0;
        for k in 0..nf {
            let du = alpha * dx[k];
            let (sl, sh) = (x[k] - lo[k], hi[k] - x[k]);
            dzl[k] = mu / sl - zl[k] - zl[k] / sl * du;
            dzh[k] = mu / sh - zh[k] + zh[k] / sh * du;
            if dzl[k] < 0.0 {
                alpha_z = alpha_z.min(-0.99 * zl[k] / dzl[k]);
            }
            if dzh[k] < 0.0 {
                alpha_z = alpha_z.min(-0.99 * zh[k] / dzh[k]);
            }
        }
        for k in 0..nf {
            let (sl, sh) = (xt[k] - lo[k], hi[k] - xt[k]);
            zl[k] = (zl[k] + alpha_z * dzl[k]).clamp(mu / (KAPPA * sl), KAPPA * mu / sl);
            zh[k] = (zh[k] + alpha_z * dzh[k]).clamp(mu / (KAPPA * sh), KAPPA * mu / sh);
        }
    }

    avx2_twin! {
        /// [`Self::derivatives`] when each free surface k enters M through one column j_k of its
        /// own (the per-surface structure): S_k = −ρ²(a_k m_kᵀ + m_k a_kᵀ) is rank 2
        /// (a_k = A_{k,j_k}, m_k = M_{j_k}), so with P = S⁻¹
        /// tr(S⁻¹S_k) = −2ρ² m_kᵀPa_k, tr(S⁻¹S_k S⁻¹S_l) = 2ρ⁴[(m_kᵀPa_l)(m_lᵀPa_k) + (m_kᵀPm_l)(a_kᵀPa_l)],
        /// tr(S⁻¹S_k S⁻¹) = −2ρ² (Pm_k)ᵀ(Pa_k), and S_kl = 0 for k ≠ l: dot products of
        /// 3-vectors in place of 3×3 matrix products (the same formulas, term by term).
        fn derivatives_single / derivatives_single_avx2 =>
            derivatives_single_body(&mut self, pt: &Point, rho: f64, mu: f64, mu_h: f64);
    }

    #[inline(always)]
    fn derivatives_single_body(&mut self, pt: &Point, rho: f64, mu: f64, mu_h: f64) {
        let ws = &mut self.ws;
        let nf = ws.free.len();
        let n = nf + 1;
        let tau = ws.x[nf];
        let r2 = rho * rho;
        let r4 = r2 * r2;
        let p = &pt.s_inv;
        let y = pt.y;
        let h = pt.n.dot(&y);
        // Exact-length views: the loops below index them without bounds checks.
        let (ak, mk, c) = (&ws.ak[..nf], &mut ws.mk[..nf], &ws.c[..nf]);
        let (v, sv, pa, pm) = (&mut ws.v[..n], &mut ws.sv[..n], &mut ws.pa[..nf], &mut ws.pm[..nf]);
        let (aty, hk, trk) = (&mut ws.aty[..nf], &mut ws.hk[..n], &mut ws.p[..nf]);
        for k in 0..nf {
            let (a, m) = (ak[k], ws.m[ws.jk[k]]);
            mk[k] = m;
            aty[k] = a.dot(&y);
            let sky = (a * m.dot(&y) + m * aty[k]) * -r2;
            v[k] = c[k] - sky;
            sv[k] = p * v[k];
            pa[k] = p * a;
            pm[k] = p * m;
            hk[k] = (v[k] + c[k]).dot(&y);
            // tr(S⁻¹S_k), kept in `p` (the q-vector of the general path, unused here).
            trk[k] = -2.0 * r2 * m.dot(&pa[k]);
        }
        v[nf] = -y;
        sv[nf] = p * v[nf];
        hk[nf] = v[nf].dot(&y);
        let (x, lo, hi, u0, eps) = (&ws.x[..nf], &ws.lo[..nf], &ws.hi[..nf], &ws.u0[..nf], &ws.eps[..nf]);
        let (zl, zh) = (&ws.zl[..nf], &ws.zh[..nf]);
        let grad = &mut ws.grad[..n];
        for k in 0..nf {
            let u = x[k];
            grad[k] = tau * hk[k] + 2.0 * eps[k] * (u - u0[k]) - mu * trk[k] - mu / (u - lo[k]) + mu / (hi[k] - u);
        }
        grad[nf] = tau * hk[nf] + 1.0 + h - mu * p.trace();
        // Hessian, row by row (lower triangle, mirrored afterwards).
        let hess = &mut ws.hess[..n * n];
        for (k, row) in hess.chunks_exact_mut(n).enumerate().take(nf) {
            let (vk, a, m, pak) = (v[k], ak[k], mk[k], pa[k]);
            for l in 0..k {
                // tr(S⁻¹S_k S⁻¹S_l) of the rank-2 S_k, S_l; S_kl = 0 for k ≠ l.
                let tt = 2.0 * r4 * (m.dot(&pa[l]) * mk[l].dot(&pak) + m.dot(&pm[l]) * a.dot(&pa[l]));
                row[l] = tau * 2.0 * vk.dot(&sv[l]) + mu_h * tt;
            }
            let u = x[k];
            let tt = 2.0 * r4 * (m.dot(&pak).powi(2) + m.dot(&pm[k]) * a.dot(&pak));
            let hkk = 2.0 * vk.dot(&sv[k]) + 2.0 * r2 * aty[k] * aty[k];
            let tr_skk = -2.0 * r2 * a.dot(&pak);
            row[k] = tau * hkk - mu_h * (tr_skk - tt) + 2.0 * eps[k] + zl[k] / (u - lo[k]) + zh[k] / (hi[k] - u);
        }
        // The τ row: f_τl = τh_τl + h_l, tr(S⁻¹ S⁻¹S_l) = −2ρ²(Pm_l)ᵀ(Pa_l); f_ττ = τh_ττ + 2h_τ.
        let vt = v[nf];
        let row = &mut hess[nf * n..];
        for l in 0..nf {
            row[l] = tau * 2.0 * vt.dot(&sv[l]) + hk[l] - mu_h * 2.0 * r2 * pm[l].dot(&pa[l]);
        }
        row[nf] = tau * 2.0 * vt.dot(&sv[nf]) + 2.0 * hk[nf] + mu_h * p.norm_squared();
        for k in 0..n {
            for l in 0..k {
                hess[l * n + k] = hess[k * n + l];
            }
        }
    }

    /// Solve H dx = −g by Cholesky (H ≻ 0; a small diagonal shift if roundoff says otherwise).
    fn newton_step(&mut self) -> bool {
        let ws = &mut self.ws;
        let n = ws.free.len() + 1;
        let scale = (0..n).map(|k| ws.hess[k * n + k].abs()).fold(0.0, f64::max).max(1e-300);
        if n <= NMAX {
            // The smallest padded order that holds n (the padding solves to exact zeros, so every
            // order gives the same bits; fewer flops for the rate-pinned and lost surfaces).
            let (h, g, dx) = (&ws.hess[..n * n], &ws.grad[..n], &mut ws.dx[..n]);
            return match n {
                0..=5 => newton_step_fixed::<5>(h, g, scale, dx),
                6 => newton_step_fixed::<6>(h, g, scale, dx),
                7 => newton_step_fixed::<7>(h, g, scale, dx),
                _ => newton_step_fixed::<NMAX>(h, g, scale, dx),
            };
        }
        for shift in [0.0, 1e-12, 1e-8] {
            ws.chol[..n * n].copy_from_slice(&ws.hess[..n * n]);
            for k in 0..n {
                ws.chol[k * n + k] += shift * scale;
            }
            if cholesky_in_place(&mut ws.chol, n) {
                for k in 0..n {
                    ws.dx[k] = -ws.grad[k];
                }
                cholesky_solve(&ws.chol, n, &mut ws.dx);
                return ws.dx[..n].iter().all(|v| v.is_finite());
            }
        }
        false
    }

    /// Solve the reduced problem; leaves u_free in `ws.x` and returns (λ, status, Newton steps).
    ///
    /// With the warm start on, the exact polish from the previous answer first
    /// (`rftca_polish.rs`); if it is not certified, the cold barrier path answers, with its early
    /// crossover (the failed polish's steps are counted too, and against [`EARLY_SPENT`]), and
    /// its answer is polished for the next call. (Session 7 ran the barrier to its end after a
    /// failed polish, from the paper loop, where the early crossover certified 0 of 112 such
    /// solves; at the gateway's reference steps a cold solve with it takes 8–20 Newton steps
    /// where the failed warm solve had spent 18–29: README "Gateway", session 8.)
    fn run(&mut self, req: &Request, bounds: &Bounds, d: &Vector3<f64>) -> (f64, Status, u32) {
        self.setup(req, bounds, d);
        let mut spent = 0;
        if self.warm_start {
            // The exact warm path first ([`polish`]); the cold solve answers if it is not certified.
            match self.polish_warm(req.rho) {
                Ok(out) => return out,
                Err(steps) => spent = steps,
            }
        }
        // A failed warm solve's steps count against the early crossovers' budget, leaving them
        // one attempt at least (`loop-step`: solves of 40 steps or more 17 → 11 with the rest).
        let out = self.centre_path(req.rho, self.early, spent.min(EARLY_SPENT - 1));
        if self.polish.last.is_some() {
            // The early crossover answered (certified).
            return (out.0, out.1, out.2 + spent);
        }
        if self.warm_start && out.1 != Status::Fallback {
            // Polish the barrier's answer (also one stopped at the iteration bound: a certified
            // polish is exact) and keep its structure for the next warm solve.
            if let Some(lambda) = self.polish_cold(req.rho) {
                return (lambda, Status::Optimal, out.2 + spent);
            }
        }
        (out.0, out.1, out.2 + spent)
    }

    /// The early crossover ([`EarlyCrossover`]) from the barrier point `pt` at μ: Some(λ) when
    /// certified (u in `ws.x`); else `ws.x` as it was, so the barrier goes on from it. Tried only
    /// where its steps (the affine one and the polish's) fit in the iteration bound; they are
    /// added to `iters`.
    #[allow(clippy::too_many_arguments)]
    fn early_crossover(
        &mut self,
        pt: &Point,
        rho: f64,
        mu: f64,
        e: &EarlyCrossover,
        stage: u32,
        iters: &mut u32,
        spent: &mut u32,
    ) -> Option<f64> {
        let budget = if e.active_set { polish::ACTIVE_SET_STEPS } else { polish::MAX_STEPS };
        if *iters + 1 + budget > self.max_iter || *spent >= EARLY_SPENT {
            return None;
        }
        let nf = self.ws.free.len();
        let n = nf + 1;
        let nu = (3 + 2 * nf) as f64;
        let gap = nu * mu / pt.objective.abs().max(1e-300);
        let first = stage == 0 || stage == u32::MAX;
        if first {
            // λ_max(G) near double at the first μ (the eigendecomposition at the centred point,
            // ascending): left to the next stage.
            let a = self.ws.eig_x.0;
            if a[2] - a[1] <= e.first_near_double * a[2] {
                return None;
            }
        }
        let guess = polish::Guess {
            active: if first { e.first_active } else { e.active } * gap,
            hard: e.hard * mu,
            double: if first { 0.0 } else { e.double * mu },
            give_up: e.give_up,
            retry: e.retry,
            active_set: e.active_set,
        };
        // The affine step to μ = 0 (gradient without the barrier, Hessian at μ): the structure
        // read off its end, clipped to the box.
        let extrapolated = e.extrapolate && {
            self.derivatives(pt, rho, 0.0, mu);
            self.newton_step()
        };
        if extrapolated {
            *iters += 1;
            let ws = &mut self.ws;
            ws.xt[..n].copy_from_slice(&ws.x[..n]);
            for k in 0..n {
                ws.x[k] += ws.dx[k];
            }
            for k in 0..nf {
                ws.x[k] = ws.x[k].clamp(ws.lo[k], ws.hi[k]);
            }
        }
        let (out, steps) = self.crossover(rho, guess);
        *iters += steps;
        if out.is_some() {
            self.ws.mu = mu;
            return out;
        }
        *spent += steps + u32::from(extrapolated);
        if extrapolated {
            let ws = &mut self.ws;
            ws.x[..n].copy_from_slice(&ws.xt[..n]);
        }
        None
    }

    /// The fallback's late crossover ([`LATE_STAGE`]): [`RftcaFast::early_crossover`] past the
    /// spent budget, with the converged point's Newton in place of the active-set polish.
    fn late_crossover(
        &mut self,
        pt: &Point,
        rho: f64,
        mu: f64,
        e: &EarlyCrossover,
        stage: u32,
        iters: &mut u32,
    ) -> Option<f64> {
        let e = EarlyCrossover { active_set: false, ..*e };
        self.early_crossover(pt, rho, mu, &e, stage, iters, &mut 0)
    }

    avx2_twin! {
        /// Path following from the cold start (the nominal minimum-norm point), with the crossover
        /// tried early as `early` says.
        ///
        /// `spent`: Newton steps of a failed warm solve before it, which count against the early
        /// crossovers' [`EARLY_SPENT`] as their own failed steps do, so that a fallback's
        /// uncertified steps stay bounded (measured on the gateway's step loop, `peer` driver
        /// `loop-step`: the early crossover in the fallbacks takes the Newton steps' p99 from 43 to
        /// 22; without this bound a failed homotopy followed by failed early attempts reached 79
        /// steps, with it 61).
        fn centre_path / centre_path_avx2 =>
            centre_path_body(&mut self, rho: f64, early: Option<EarlyCrossover>, spent: u32) -> (f64, Status, u32);
    }

    #[inline(always)]
    fn centre_path_body(&mut self, rho: f64, early: Option<EarlyCrossover>, spent: u32) -> (f64, Status, u32) {
        let nf = self.ws.free.len();
        let n = nf + 1;
        {
            // Start: the nominal minimum-norm solution u₀ + Cᵀ(CCᵀ)⁻¹(d_des − BWu₀) (C = BW on
            // the free surfaces), pulled into the box interior.
            let ws = &mut self.ws;
            let mut r = -ws.n0;
            let mut cct = Matrix3::zeros();
            for k in 0..nf {
                r -= ws.c[k] * ws.u0[k];
                cct += ws.c[k] * ws.c[k].transpose();
            }
            let ridge = 1e-6 * cct.trace() + 1e-300;
            let z = (cct + Matrix3::identity() * ridge).cholesky().map_or(Vector3::zeros(), |ch| ch.solve(&r));
            for k in 0..nf {
                let (lo, hi) = (ws.lo[k], ws.hi[k]);
                let u = ws.u0[k] + ws.c[k].dot(&z);
                let frac = ((u - lo) / (hi - lo)).clamp(0.1, 0.9);
                ws.x[k] = lo + frac * (hi - lo);
            }
            ws.t_gap = 1.0;
        }
        self.ws.eig_x_valid = false;
        let nu = (3 + 2 * nf) as f64;
        // μ₀ from the objective's scale at the start.
        let Some(pt0) = self.evaluate(rho, Some(1.0), false) else {
            return (f64::NAN, Status::Fallback, 0);
        };
        let mut mu = (pt0.objective.abs() + 1e-6) / nu;
        let mut iters = 0u32;
        // Steps spent in early crossovers that were not certified ([`EARLY_SPENT`]).
        let mut spent = spent;
        let mut floored = false;
        let mut mu_prev = mu;
        let mut stage = 0u32;
        // A fallback (the failed warm solve's steps in `spent`) keeps one late attempt ([`LATE_STAGE`]).
        let mut late = spent > 0;
        {
            let ws = &mut self.ws;
            for k in 0..nf {
                ws.zl[k] = mu / (ws.x[k] - ws.lo[k]);
                ws.zh[k] = mu / (ws.hi[k] - ws.x[k]);
            }
        }
        loop {
            let Some(mut pt) = self.evaluate(rho, Some(mu), false) else {
                return (f64::NAN, Status::Fallback, iters);
            };
            // Bit 31: from the start point itself (the nominal minimum-norm u, τ centred).
            let start = early.filter(|e| iters == 0 && e.stages & (1 << 31) != 0);
            if let Some(lambda) =
                start.and_then(|e| self.early_crossover(&pt, rho, mu, &e, u32::MAX, &mut iters, &mut spent))
            {
                return (lambda, Status::Optimal, iters);
            }
            self.ws.t_gap = pt.t;
            let tol = GAP_ABS + GAP_REL * pt.objective.abs();
            // The last μ: at the gap floor, or floored there by the previous update (the
            // objective, hence the floor, drops as the path converges; a second stage at
            // that same μ would only repeat a centred point).
            let last = floored || nu * mu <= tol * (1.0 + 1e-9);
            // Centre for this μ: Newton on ψ(u) = min_τ Φ(u, τ) (the joint Newton step's
            // u part, since ∂Φ/∂τ = 0 at τ*), line search with τ re-centred.
            let mut centred = false;
            for inner in 0..50 {
                if iters >= self.max_iter {
                    return (pt.f, Status::Inaccurate, iters);
                }
                let mu_h = if inner == 0 { mu_prev } else { mu };
                self.derivatives(&pt, rho, mu, mu_h);
                if !self.newton_step() {
                    return (pt.f, Status::Inaccurate, iters);
                }
                iters += 1;
                let ws = &mut self.ws;
                let dec2: f64 = -(0..n).map(|k| ws.grad[k] * ws.dx[k]).sum::<f64>();
                let inner_tol = if last { 1e-11 * (1.0 + pt.objective.abs()) } else { CENTRING * nu * mu };
                if dec2 <= 1e-3 * inner_tol || nf == 0 {
                    centred = true;
                    break;
                }
                // Fraction to the box boundary.
                let mut alpha: f64 = 1.0;
                for k in 0..nf {
                    let d = ws.dx[k];
                    if d < 0.0 {
                        alpha = alpha.min(0.99 * (ws.x[k] - ws.lo[k]) / -d);
                    } else if d > 0.0 {
                        alpha = alpha.min(0.99 * (ws.hi[k] - ws.x[k]) / d);
                    }
                }
                let phi0 = pt.objective + mu * pt.barrier;
                let mut accepted = None;
                for _ in 0..40 {
                    let ws = &mut self.ws;
                    for k in 0..nf {
                        ws.xt[k] = ws.x[k] + alpha * ws.dx[k];
                    }
                    let mut next = 0.5 * alpha;
                    if let Some(p) = self.evaluate(rho, Some(mu), true) {
                        let phi = p.objective + mu * p.barrier;
                        let slack = 1e-14 * (phi0.abs() + mu);
                        if phi <= phi0 - 0.25 * alpha * dec2 + slack {
                            accepted = Some(p);
                            break;
                        }
                        // Backtrack to the minimiser of the quadratic through φ(0), φ'(0) = −dec2
                        // and φ(α), kept within [α/4, α/2] (Nocedal & Wright 2006, §3.5): one
                        // trial where halving took two or three after a long step.
                        let curv = phi - phi0 + alpha * dec2;
                        if curv > 0.0 {
                            next = (0.5 * dec2 * alpha * alpha / curv).clamp(0.25 * alpha, 0.5 * alpha);
                        }
                    }
                    alpha = next;
                }
                let Some(p) = accepted else {
                    // No decrease at working precision: as centred as it gets.
                    centred = true;
                    break;
                };
                self.update_duals(mu, alpha);
                std::mem::swap(&mut self.ws.x, &mut self.ws.xt);
                self.ws.eig_x = self.ws.eig_t;
                self.ws.eig_x_valid = true;
                self.ws.t_gap = p.t;
                pt = p;
                if dec2 <= inner_tol && alpha == 1.0 {
                    centred = true;
                    break;
                }
            }
            if !centred {
                return (pt.f, Status::Inaccurate, iters);
            }
            if last {
                // ρM = 0 at the answer: the LMI holds with τ → 0, λ = ‖N‖² exactly.
                let no_m = rho == 0.0 || self.ws.m.iter().all(|c| *c == Vector3::zeros());
                let lambda = if no_m { pt.n.norm_squared() } else { pt.f };
                self.ws.mu = mu;
                return (lambda, Status::Optimal, iters);
            }
            let now = early.filter(|e| e.stages & (1 << stage.min(30)) != 0);
            if let Some(lambda) =
                now.and_then(|e| self.early_crossover(&pt, rho, mu, &e, stage, &mut iters, &mut spent))
            {
                return (lambda, Status::Optimal, iters);
            }
            if late && spent >= EARLY_SPENT && stage >= LATE_STAGE {
                late = false;
                if let Some(lambda) = early.and_then(|e| self.late_crossover(&pt, rho, mu, &e, stage, &mut iters)) {
                    return (lambda, Status::Optimal, iters);
                }
            }
            stage += 1;
            floored = mu * MU_FACTOR <= tol / nu;
            mu_prev = mu;
            mu = (mu * MU_FACTOR).max(tol / nu);
        }
    }
}

avx2_twin! {
    /// τ*(u; μ) − ρ²λ_max: the minimiser over τ of f(u, τ) − μ log det S for fixed u.
    ///
    /// In the eigenbasis (aₖ = eigenvalues of ρ²M Mᵀ, nₖ = components of N, t = τ − a_max,
    /// dₖ = a_max − aₖ), ∂/∂τ = φ(t) = 1 − Σ nₖ²aₖ/(t + dₖ)² − μ Σ 1/(t + dₖ): increasing and
    /// concave in t, from −∞ at 0⁺ (μ > 0) to 1. Safeguarded Newton on 1/(1 − φ) from `guess`,
    /// bracketed by the lower bound t ≥ max(|nₖ|√aₖ − dₖ, μ − dₖ).
    fn centre_tau / centre_tau_avx2 =>
        centre_tau_body(a: &Vector3<f64>, d: &Vector3<f64>, n2: &Vector3<f64>, mu: f64, guess: f64) -> f64;
}

#[inline(always)]
fn centre_tau_body(a: &Vector3<f64>, d: &Vector3<f64>, n2: &Vector3<f64>, mu: f64, guess: f64) -> f64 {
    let eval = |t: f64| -> (f64, f64) {
        let mut phi = 1.0;
        let mut dphi = 0.0;
        for k in 0..3 {
            let w = 1.0 / (t + d[k]);
            let ak = a[k].max(0.0);
            phi -= n2[k] * ak * w * w + mu * w;
            dphi += 2.0 * n2[k] * ak * w * w * w + mu * w * w;
        }
        (phi, dphi)
    };
    let mut lo: f64 = 0.0;
    for k in 0..3 {
        lo = lo.max((n2[k] * a[k].max(0.0)).sqrt() - d[k]).max(mu - d[k]);
    }
    let mut hi = f64::INFINITY;
    let mut t = if guess > lo && guess.is_finite() { guess } else { lo.max(1e-300) * 2.0 + 1e-300 };
    for _ in 0..100 {
        let (phi, dphi) = eval(t);
        if phi == 0.0 {
            return t;
        }
        if phi < 0.0 {
            lo = lo.max(t);
        } else {
            hi = hi.min(t);
        }
        // Newton on 1/g(t) = 1, g = 1 − φ = Σ nₖ²aₖ/(t + dₖ)² + μ Σ 1/(t + dₖ): 1/g is nearly
        // linear or convex where g's poles dominate, so from the right the step does not
        // overshoot into the pole region (Newton on φ itself did, half the time, and fell back
        // to bisection). Its step is Newton's on φ times g.
        let mut next = t - (1.0 - phi) * phi / dphi;
        if !(next > lo && next < hi && next.is_finite()) {
            next = if hi.is_finite() { if lo > 0.0 { (lo * hi).sqrt() } else { 0.5 * hi } } else { 2.0 * t };
        }
        if (next - t).abs() <= TAU_TOL * t {
            return next;
        }
        t = next;
    }
    t
}

avx2_twin! {
    /// The demand the solver allocates for ([`SupportCache::scale_demand`], Durham's AMS scaling),
    /// compiled also for AVX2 (no FMA: the same bits).
    #[allow(clippy::too_many_arguments)]
    fn scaled_demand / scaled_demand_avx2 => scaled_demand_body(
        supports: &mut SupportCache,
        normals: &FacetNormals,
        b: &DMatrix<f64>,
        eff: &DVector<f64>,
        limits: (&DVector<f64>, &DVector<f64>),
        hold: &DVector<f64>,
        d_des: &Vector3<f64>,
        gens: &mut Vec<Generator>,
    ) -> super::attainable::Scaled;
}

#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn scaled_demand_body(
    supports: &mut SupportCache,
    normals: &FacetNormals,
    b: &DMatrix<f64>,
    eff: &DVector<f64>,
    limits: (&DVector<f64>, &DVector<f64>),
    hold: &DVector<f64>,
    d_des: &Vector3<f64>,
    gens: &mut Vec<Generator>,
) -> super::attainable::Scaled {
    supports.scale_demand(normals, b, eff, limits, hold, d_des, gens)
}

/// Σᵢ aᵢbᵢ over the common length (slices: no bounds checks in the loop).
fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// Σⱼ MⱼMⱼᵀ of the columns `m`, accumulated on the six distinct entries.
fn gram_lower(m: &[Vector3<f64>]) -> Matrix3<f64> {
    let (mut g00, mut g10, mut g20, mut g11, mut g21, mut g22) = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
    for c in m {
        g00 += c.x * c.x;
        g10 += c.y * c.x;
        g20 += c.z * c.x;
        g11 += c.y * c.y;
        g21 += c.z * c.y;
        g22 += c.z * c.z;
    }
    Matrix3::new(g00, g10, g20, g10, g11, g21, g20, g21, g22)
}

/// In-place Cholesky of the n×n row-major symmetric `a` (lower factor, row-oriented
/// Cholesky–Crout; Golub & Van Loan §4.2); false if not ≻ 0.
fn cholesky_in_place(a: &mut [f64], n: usize) -> bool {
    let a = &mut a[..n * n];
    for j in 0..n {
        let (head, tail) = a.split_at_mut((j + 1) * n);
        let rj = &mut head[j * n..];
        let d = rj[j] - dot(&rj[..j], &rj[..j]);
        if !(d > 0.0 && d.is_finite()) {
            return false;
        }
        let d = d.sqrt();
        rj[j] = d;
        let rj = &rj[..j];
        for ri in tail.chunks_exact_mut(n) {
            ri[j] = (ri[j] - dot(&ri[..j], rj)) / d;
        }
    }
    true
}

/// Newton systems of up to this order (7 surfaces and τ, the ADMIRE airframe) are solved in
/// fixed-size arrays, [`newton_step_fixed`]; larger airframes take the slice routines.
const NMAX: usize = 8;

avx2_twin! {
    /// [`RftcaFast::newton_step`] for n ≤ N ≤ [`NMAX`]: H (n×n, row-major) embedded in an N×N
    /// array with the identity on the padding (which solves to 0), so every loop has a constant
    /// trip count and compiles unrolled; the same Cholesky–Crout and shift sequence as the slice path.
    fn newton_step_fixed<const N: usize> / newton_step_fixed_avx2 =>
        newton_step_fixed_body(hess: &[f64], grad: &[f64], scale: f64, dx: &mut [f64]) -> bool;
}

#[inline(always)]
fn newton_step_fixed_body<const N: usize>(hess: &[f64], grad: &[f64], scale: f64, dx: &mut [f64]) -> bool {
    let n = grad.len();
    let mut h = [[0.0; N]; N];
    for (i, hi) in h.iter_mut().enumerate() {
        if i < n {
            hi[..n].copy_from_slice(&hess[i * n..(i + 1) * n]);
        } else {
            hi[i] = 1.0;
        }
    }
    let mut b = [0.0; N];
    for i in 0..n {
        b[i] = -grad[i];
    }
    for shift in [0.0, 1e-12, 1e-8] {
        let mut l = [[0.0; N]; N];
        let mut ok = true;
        for j in 0..N {
            let mut d = h[j][j] + if j < n { shift * scale } else { 0.0 };
            for k in 0..j {
                d -= l[j][k] * l[j][k];
            }
            if !(d > 0.0 && d.is_finite()) {
                ok = false;
                break;
            }
            let d = d.sqrt();
            l[j][j] = d;
            for i in j + 1..N {
                let mut s = h[i][j];
                for k in 0..j {
                    s -= l[i][k] * l[j][k];
                }
                l[i][j] = s / d;
            }
        }
        if !ok {
            continue;
        }
        let mut x = b;
        for i in 0..N {
            for k in 0..i {
                x[i] -= l[i][k] * x[k];
            }
            x[i] /= l[i][i];
        }
        for i in (0..N).rev() {
            for k in i + 1..N {
                x[i] -= l[k][i] * x[k];
            }
            x[i] /= l[i][i];
        }
        dx.copy_from_slice(&x[..n]);
        return dx.iter().all(|v| v.is_finite());
    }
    false
}

/// Solve L Lᵀ x = b in place with the factor from [`cholesky_in_place`] (both
/// substitutions by rows of L).
fn cholesky_solve(l: &[f64], n: usize, b: &mut [f64]) {
    let (l, b) = (&l[..n * n], &mut b[..n]);
    for (i, row) in l.chunks_exact(n).enumerate() {
        b[i] = (b[i] - dot(&row[..i], &b[..i])) / row[i];
    }
    for (i, row) in l.chunks_exact(n).enumerate().rev() {
        b[i] /= row[i];
        let bi = b[i];
        for (bk, lk) in b[..i].iter_mut().zip(&row[..i]) {
            *bk -= lk * bi;
        }
    }
}

impl RftcaFast {
    /// Solve into a caller-owned answer: with `out.u` of the right length and the
    /// [`Bounds`] refreshed in place ([`Bounds::update`]), a call that the Newton
    /// method answers makes no heap allocation (the steady state of a control loop;
    /// `tests/allocation_free.rs` counts). Validation is the caller's, as for
    /// [`Allocator::solve`].
    pub fn solve_into(&mut self, req: &Request, bounds: &Bounds, out: &mut Allocation) {
        let d_des = Vector3::new(req.d_des[0], req.d_des[1], req.d_des[2]);
        let d = if self.preserve {
            let limits = (&self.u_min, &self.u_max);
            scaled_demand(
                &mut self.supports,
                &self.normals,
                &self.b,
                &req.eff,
                limits,
                &bounds.hold,
                &d_des,
                &mut self.gens,
            )
            .d
        } else {
            d_des
        };
        let (lambda, status, iterations) = self.run(req, bounds, &d);
        let mut lambda = lambda * self.ws.sigma * self.ws.sigma;
        if status == Status::Fallback || !lambda.is_finite() {
            // As the SDP route does: the bounded pseudo-inverse (of the scaled demand) answers,
            // and says so; λ against the original demand.
            let scaled = Request { d_des: DVector::from_column_slice(d.as_slice()), ..req.clone() };
            *out = Allocation { status: Status::Fallback, iterations, ..self.fallback.solve(&scaled, bounds) };
            if d != d_des {
                out.lambda =
                    super::worst_case::squared_residual_of(&self.b, &self.b_unc, &req.eff, req.rho, &out.u, &req.d_des);
            }
            return;
        }
        if d != d_des {
            lambda = self.lambda_against(req.rho, &d, &d_des);
        }
        if out.u.len() != bounds.hold.len() {
            out.u = bounds.hold.clone();
        }
        out.u.copy_from(&bounds.hold);
        for (k, &i) in self.ws.free.iter().enumerate() {
            out.u[i] = self.ws.x[k];
        }
        bounds.clamp(&mut out.u);
        out.lambda = lambda;
        out.status = status;
        out.iterations = iterations;
        out.solve_us = 0.0;
    }
}

impl RftcaFast {
    /// r²(u) of the current point against `d_des` when the solver ran for `d`:
    /// N = σ(N₀ + Σ cₖuₖ) + d − d_des, G = σ²ρ² Σⱼ MⱼMⱼᵀ, by the secular route.
    fn lambda_against(&mut self, rho: f64, d: &Vector3<f64>, d_des: &Vector3<f64>) -> f64 {
        let q = self.q();
        let ws = &mut self.ws;
        let nf = ws.free.len();
        let mut n = ws.n0;
        for k in 0..nf {
            n += ws.c[k] * ws.x[k];
        }
        let n = n * ws.sigma + d - d_des;
        ws.m.copy_from_slice(&ws.m0);
        for k in 0..nf {
            for &j in &ws.nz[ws.nz_off[k]..ws.nz_off[k + 1]] {
                ws.m[j] += ws.a[k * q + j] * ws.x[k];
            }
        }
        let mut g = Matrix3::zeros();
        for mj in &ws.m {
            g += mj * mj.transpose();
        }
        super::worst_case::max_over_gram(&(g * (rho * rho * ws.sigma * ws.sigma)), &n)
    }
}

impl Allocator for RftcaFast {
    fn method(&self) -> Method {
        Method::Rftca
    }

    fn solve(&mut self, req: &Request, bounds: &Bounds) -> Allocation {
        let mut out =
            Allocation { u: bounds.hold.clone(), lambda: 0.0, status: Status::Optimal, iterations: 0, solve_us: 0.0 };
        self.solve_into(req, bounds, &mut out);
        out
    }

    /// The allocation-free inherent [`RftcaFast::solve_into`].
    fn solve_into(&mut self, req: &Request, bounds: &Bounds, out: &mut Allocation) {
        RftcaFast::solve_into(self, req, bounds, out);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::airframe::Airframe;

    /// Both Newton solvers (the fixed-size one of n ≤ 8 and the slice one of larger airframes)
    /// against the residual ‖H dx + g‖ of the system itself, on SPD H = AᵀA + I.
    #[test]
    fn newton_solvers_solve_the_system() {
        for n in [1, 5, 8, 11] {
            let a = DMatrix::from_fn(n, n, |i, j| ((3 * i + 7 * j + 1) as f64).sin());
            let h = a.transpose() * &a + DMatrix::identity(n, n);
            let g = DVector::from_fn(n, |i, _| ((5 * i + 2) as f64).cos());
            let flat: Vec<f64> = (0..n * n).map(|k| h[(k / n, k % n)]).collect();
            let mut chol = flat.clone();
            assert!(cholesky_in_place(&mut chol, n));
            let mut slice_dx: Vec<f64> = g.iter().map(|v| -v).collect();
            cholesky_solve(&chol, n, &mut slice_dx);
            let mut answers = vec![slice_dx];
            if n <= NMAX {
                let mut dx = vec![0.0; n];
                assert!(newton_step_fixed::<NMAX>(&flat, g.as_slice(), 1.0, &mut dx));
                answers.push(dx);
            }
            for dx in answers {
                let r = &h * DVector::from_vec(dx) + &g;
                assert!(r.amax() < 1e-12 * (1.0 + h.amax()), "n = {n}: residual {}", r.amax());
            }
        }
    }

    /// Gradient and Hessian of objective + μ·barrier against central differences of the value:
    /// the per-surface structure (the rank-2 path, [`RftcaFast::derivatives_single`]).
    #[test]
    fn derivatives_match_finite_differences() {
        check_derivatives(&Airframe::admire(), true);
    }

    /// The same for dense explicit Bⱼ (q = 2, every A_{k,j} ≠ 0: the general path).
    #[test]
    fn general_derivatives_match_finite_differences() {
        let mut af = Airframe::admire();
        let m = af.n_surfaces();
        let scale = af.b.amax();
        af.b_unc = (0..2)
            .map(|j| DMatrix::from_fn(3, m, |r, c| scale * (0.3 * ((r * 7 + c * 3 + j * 5) as f64).sin() + 0.05)))
            .collect();
        check_derivatives(&af, false);
    }

    /// The barrier's kernels dispatched through `avx2_twin!` (AVX2 where the CPU has it) and
    /// their baseline bodies give the same bits at the same point: no FMA in either build.
    #[test]
    fn avx2_twins_agree_to_the_bit() {
        let af = Airframe::admire();
        let mut s = RftcaFast::new(&af);
        let mut eff = DVector::from_element(7, 1.0);
        eff[3] = 0.0;
        let req = Request { d_des: DVector::from_vec(vec![-2.9, 5.4, -7.2]), eff, rho: 0.1, u_prev: None };
        let bounds = Bounds::new(&af, &req);
        let d = Vector3::new(req.d_des[0], req.d_des[1], req.d_des[2]);
        s.setup(&req, &bounds, &d);
        let nf = s.ws.free.len();
        let n = nf + 1;
        for (k, lo_hi) in s.ws.lo.iter().zip(&s.ws.hi).take(nf).enumerate() {
            s.ws.x[k] = lo_hi.0 + (0.2 + 0.1 * k as f64) * (lo_hi.1 - lo_hi.0);
        }
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        let (mu, x) = (0.05, s.ws.x.clone());
        let pt = s.evaluate(req.rho, Some(mu), false).unwrap();
        s.ws.x.copy_from_slice(&x);
        s.ws.eig_x_valid = false;
        let pb = s.evaluate_body(req.rho, Some(mu), false).unwrap();
        assert_eq!(bits(&[pt.objective, pt.barrier, pt.f, pt.t]), bits(&[pb.objective, pb.barrier, pb.f, pb.t]));
        assert_eq!(bits(pt.s_inv.as_slice()), bits(pb.s_inv.as_slice()));
        for k in 0..nf {
            s.ws.zl[k] = mu / (s.ws.x[k] - s.ws.lo[k]);
            s.ws.zh[k] = mu / (s.ws.hi[k] - s.ws.x[k]);
        }
        s.derivatives_single(&pt, req.rho, mu, 2.0 * mu);
        let (grad, hess) = (s.ws.grad[..n].to_vec(), s.ws.hess[..n * n].to_vec());
        s.derivatives_single_body(&pt, req.rho, mu, 2.0 * mu);
        assert_eq!(bits(&grad), bits(&s.ws.grad[..n]));
        assert_eq!(bits(&hess), bits(&s.ws.hess[..n * n]));
        let (mut dx, mut dx_body) = (vec![0.0; n], vec![0.0; n]);
        assert_eq!(n, 7);
        assert!(newton_step_fixed::<7>(&hess, &grad, 1.0, &mut dx));
        assert!(newton_step_fixed_body::<7>(&hess, &grad, 1.0, &mut dx_body));
        // A larger padding than needed gives the same bits (the dispatch picks the smallest).
        let mut dx_pad = vec![0.0; n];
        assert!(newton_step_fixed::<NMAX>(&hess, &grad, 1.0, &mut dx_pad));
        assert_eq!(bits(&dx), bits(&dx_pad));
        assert_eq!(bits(&dx), bits(&dx_body));
        let (a, dd, n2) = (Vector3::new(0.1, 0.5, 0.9), Vector3::new(0.8, 0.4, 0.0), Vector3::new(0.3, 0.2, 1e-9));
        assert_eq!(centre_tau(&a, &dd, &n2, 1e-3, 0.5).to_bits(), centre_tau_body(&a, &dd, &n2, 1e-3, 0.5).to_bits());
    }

    fn check_derivatives(af: &Airframe, single: bool) {
        let af = af.clone();
        let mut s = RftcaFast::new(&af);
        let mut eff = DVector::from_element(7, 1.0);
        eff[0] = 0.2;
        eff[3] = 0.0;
        let req = Request { d_des: DVector::from_vec(vec![-2.9, 5.4, -7.2]), eff, rho: 0.2, u_prev: None };
        let bounds = Bounds::new(&af, &req);
        let d = Vector3::new(req.d_des[0], req.d_des[1], req.d_des[2]);
        s.setup(&req, &bounds, &d);
        assert_eq!(s.ws.single, single);
        let nf = s.ws.free.len();
        let n = nf + 1;
        let x0: Vec<f64> = (0..nf).map(|k| 3.0 - k as f64).chain([0.0]).collect();
        s.ws.x[..n].copy_from_slice(&x0);
        // τ comfortably inside the domain.
        s.ws.x[nf] = 2.0;
        let mut x0 = s.ws.x[..n].to_vec();
        let pt = s.evaluate(req.rho, None, false).unwrap();
        x0[nf] = s.ws.x[nf];
        let mu = 0.3;
        // Bound duals on the central path, z = μ/s: the primal–dual Hessian is then the
        // barrier's exact Hessian.
        for k in 0..nf {
            s.ws.zl[k] = mu / (s.ws.x[k] - s.ws.lo[k]);
            s.ws.zh[k] = mu / (s.ws.hi[k] - s.ws.x[k]);
        }
        s.derivatives(&pt, req.rho, mu, mu);
        let grad = s.ws.grad[..n].to_vec();
        let hess = s.ws.hess[..n * n].to_vec();
        let phi = |s: &mut RftcaFast, x: &[f64]| -> f64 {
            s.ws.xt[..n].copy_from_slice(x);
            let p = s.evaluate(req.rho, None, true).unwrap();
            p.objective + mu * p.barrier
        };
        for k in 0..n {
            let h = 1e-5;
            let mut xp = x0.clone();
            let mut xm = x0.clone();
            xp[k] += h;
            xm[k] -= h;
            let fd = (phi(&mut s, &xp) - phi(&mut s, &xm)) / (2.0 * h);
            assert!((fd - grad[k]).abs() <= 1e-6 * (1.0 + fd.abs()), "grad[{k}] {} vs fd {fd}", grad[k]);
            // Second differences: a larger step, roundoff ~ 1e-16·φ/h².
            let h = 2.5e-4;
            for l in 0..n {
                let mut xpp = x0.clone();
                let mut xpm = x0.clone();
                let mut xmp = x0.clone();
                let mut xmm = x0.clone();
                xpp[k] += h;
                xpp[l] += h;
                xpm[k] += h;
                xpm[l] -= h;
                xmp[k] -= h;
                xmp[l] += h;
                xmm[k] -= h;
                xmm[l] -= h;
                let fd =
                    (phi(&mut s, &xpp) - phi(&mut s, &xpm) - phi(&mut s, &xmp) + phi(&mut s, &xmm)) / (4.0 * h * h);
                let an = hess[k * n + l];
                assert!((fd - an).abs() <= 1e-4 * (1.0 + fd.abs()), "hess[{k},{l}] {an} vs fd {fd}");
            }
        }
    }
}

//! RFTCA by the SDP of the paper's Theorem 3 (SPEC §3), solved with clarabel:
//!
//! ```text
//! min λ + ε‖u − u₀‖²   over (u, λ, τ)
//! s.t. [ I₃      ρM(u)   N(u)  ]
//!      [ ρM(u)ᵀ  τI_q    0     ]  ⪰ 0,   lo ≤ u ≤ hi,  τ ≥ 0
//!      [ N(u)ᵀ   0       λ − τ ]
//! ```
//!
//! with M(u) = [B₁Wu … B_qWu], N(u) = BWu − d_des. Surfaces that are not free
//! (lost, or pinned by the rate window) are substituted by their held value.
//!
//! For the interior-point solver the LMI is scaled by the congruence
//! diag(I₃, I_q/σ, 1/σ), where σ² is the worst case of the clipped
//! pseudo-inverse answer (an upper bound on λ*, floored at 1): M and N enter
//! divided by σ and (λ, τ) are solved as (λ/σ², τ/σ²) ≈ O(1), so that far
//! unattainable demands (λ ~ 10⁵) are as well conditioned as small ones and
//! the solver's tolerances stay relative to λ. The optimum is unchanged.
//! # Speed weighting and direction preservation (issue 9)
//!
//! The term ε‖u − u₀‖² is per surface, Σᵢ εᵢ(uᵢ − u₀ᵢ)² with u₀ = neutral and
//! εᵢ(ρ) = wᵢ (ε + κρ²), wᵢ = (rate_max / rateᵢ)² ([`speed_weights`]): for ADMIRE the
//! canards (50 deg/s) weigh 9×, the rudder (100 deg/s) 2.25× the elevons (150 deg/s).
//! The robust term alone favours the surfaces whose column of B points along d_des,
//! whatever their speed, and so loads the slow canards with roll and yaw (yaw 10:
//! canards ±8.4 deg, rudder −4.8). The weight moves that load to the elevons and rudder
//! when they have room. It scales with ρ² because the robust term's curvature does
//! (ρ²‖Bξᵢ‖² per surface): the cost in λ is then independent of ρ. Measured on 1,000
//! healthy demands within ±40/±25/±12, ρ ∈ [0.01, 0.3] (`measure_speed_weight_cost` in
//! `tests/allocation_policy.rs`), κ = [`DEFAULT_SPEED_WEIGHT`] = 0.03 raises λ over the
//! unweighted optimum by 1.0 % at the median, 5.2 % at p95 and 5.4 % at most, and cuts
//! the canards' share of the surface moments from 0.337 to 0.296 (yaw 10 at ρ = 0.1:
//! canards ±6.7 deg instead of ±8.4, rudder −5.8 instead of −4.8). ε =
//! [`DEFAULT_EPSILON`] keeps the minimiser unique at ρ = 0. [`RftcaSdp::paper`]
//! (ε = κ = 0, no scaling) is the paper's problem exactly (SPEC §3 reference values).
//!
//! Before the robust allocation the demand is scaled into the attainable moment set
//! (Durham 1993; [`super::attainable`]): the largest s ∈ (0, 1] with s·d_des
//! nominally attainable within the bounds. The allocation minimises
//! λ_s(u) + Σ εᵢ(uᵢ − u₀ᵢ)², λ_s the worst case against s·d_des, so that the achieved
//! moment keeps the direction of d_des. The λ reported is the paper's certificate
//! against the ORIGINAL d_des, max_{‖θ‖≤ρ}‖B(Θ)Wu − d_des‖², computed for the u
//! returned (equal to the SDP's own when s = 1). [`super::rftca_fast::RftcaFast`]
//! applies the same scaling and the same weights, so both routes solve the same problem.

use super::attainable::{self, Generator};
use super::{Allocation, Allocator, Bounds, Method, Request, Status, pinv, worst_case};
use crate::airframe::Airframe;
use crate::sdp::{Affine, AffineMatrix, ConicProgram, single_threaded_blas};
use clarabel::solver::SolverStatus;
use nalgebra::{DMatrix, DVector};

/// Default uniqueness weight ε of εᵢ(ρ) = wᵢ (ε + κρ²): keeps the minimiser unique at ρ = 0.
pub const DEFAULT_EPSILON: f64 = 1e-8;

/// Default speed weight κ of εᵢ(ρ) = wᵢ (ε + κρ²) (module documentation for the measured cost).
pub const DEFAULT_SPEED_WEIGHT: f64 = 0.03;

/// Speed weights (rate_max / rateᵢ)² of the surfaces (1 for the fastest).
pub fn speed_weights(af: &Airframe) -> DVector<f64> {
    let rate = af.rate();
    let max = rate.max();
    rate.map(|r| if r > 0.0 { (max / r).powi(2) } else { 1.0 })
}

/// The per-surface weights εᵢ(ρ) = wᵢ (ε + κρ²) for the speed weights wᵢ.
pub fn epsilon_weights(af: &Airframe, epsilon: f64, kappa: f64, rho: f64) -> DVector<f64> {
    speed_weights(af) * (epsilon + kappa * rho * rho)
}

/// The scaled demand of [`attainable::scale_demand`] for a request, as both RFTCA
/// routes use it: against the AMS of the position limits `u_min`, `u_max` (not the
/// rate window of `bounds`; see [`attainable`]).
pub fn scaled_demand(
    b: &DMatrix<f64>,
    (u_min, u_max): (&DVector<f64>, &DVector<f64>),
    req: &Request,
    bounds: &Bounds,
    gens: &mut Vec<Generator>,
) -> attainable::Scaled {
    let h = attainable::position_generators(b, &req.eff, u_min, u_max, &bounds.hold, gens);
    let d = nalgebra::Vector3::new(req.d_des[0], req.d_des[1], req.d_des[2]);
    attainable::scale_demand(gens, &h, &d)
}

pub struct RftcaSdp {
    /// B (3×m) and the uncertainty directions Bⱼ (3×m each).
    b: DMatrix<f64>,
    b_unc: Vec<DMatrix<f64>>,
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
    /// clarabel's gap and feasibility tolerances (None: clarabel's defaults, 1e-8).
    tolerance: Option<f64>,
    fallback: pinv::Pinv,
}

impl RftcaSdp {
    pub fn new(af: &Airframe) -> Self {
        Self {
            b: af.b.clone(),
            b_unc: af.b_unc.clone(),
            neutral: af.u_neutral(),
            u_min: af.u_min(),
            u_max: af.u_max(),
            epsilon: DEFAULT_EPSILON,
            kappa: DEFAULT_SPEED_WEIGHT,
            speed: speed_weights(af),
            preserve: true,
            gens: Vec::with_capacity(af.n_surfaces()),
            tolerance: None,
            fallback: pinv::Pinv::new(af),
        }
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

    /// Solve to tighter (or looser) clarabel tolerances `tol` on the absolute and
    /// relative gap and on feasibility; the reference for the fast solver's tests.
    pub fn with_tolerance(mut self, tol: f64) -> Self {
        self.tolerance = Some(tol);
        self
    }

    /// Build the conic program scaled by σ; returns it with the indices of u's
    /// free entries and of λ/σ².
    fn program(&self, req: &Request, bounds: &Bounds, sigma: f64) -> (ConicProgram, Vec<(usize, usize)>, usize) {
        let m = self.b.ncols();
        let q = self.b_unc.len();
        let mut cp = ConicProgram::new();
        let free: Vec<(usize, usize)> = (0..m).filter(|&i| bounds.free[i]).map(|i| (i, cp.var())).collect();
        let lambda = cp.var();
        let tau = cp.var();
        cp.cost(lambda, 1.0);

        // u_i = hold_i (fixed) or x_var (free); the column of W u for surface i.
        let u_expr = |i: usize| -> Affine {
            match free.iter().find(|(s, _)| *s == i) {
                Some(&(_, v)) => Affine::var(v),
                None => Affine::constant(bounds.hold[i]),
            }
        };
        let dim = 3 + q + 1;
        let mut f = AffineMatrix::new(dim);
        for r in 0..3 {
            f.add_const(r, r, 1.0);
        }
        for i in 0..m {
            let wi = req.eff[i];
            if wi == 0.0 {
                continue;
            }
            let ui = u_expr(i);
            for r in 0..3 {
                // N(u)/σ column: (B W u − d)/σ
                f.add(r, 3 + q, &ui.clone().scaled(self.b[(r, i)] * wi / sigma));
                // ρ M(u)/σ block: column j is ρ Bⱼ W u / σ
                for (j, bj) in self.b_unc.iter().enumerate() {
                    let c = req.rho * bj[(r, i)] * wi / sigma;
                    if c != 0.0 {
                        f.add(r, 3 + j, &ui.clone().scaled(c));
                    }
                }
            }
        }
        for r in 0..3 {
            f.add_const(r, 3 + q, -req.d_des[r] / sigma);
        }
        for j in 0..q {
            f.add(3 + j, 3 + j, &Affine::var(tau));
        }
        f.add(3 + q, 3 + q, &Affine::var(lambda).plus(&Affine::var(tau).scaled(-1.0)));
        cp.psd(&f);

        let mut rows = Vec::with_capacity(2 * free.len() + 1);
        for &(i, v) in &free {
            rows.push(Affine::constant(bounds.hi[i]).plus(&Affine::var(v).scaled(-1.0)));
            rows.push(Affine::var(v).plus(&Affine::constant(-bounds.lo[i])));
        }
        rows.push(Affine::var(tau));
        cp.nonneg(&rows);

        for &(i, v) in &free {
            // (εᵢ/σ²)(uᵢ − u₀ᵢ)² = (εᵢ/σ²)(uᵢ² − 2u₀ᵢuᵢ) + const: the objective λ + Σεᵢ(uᵢ − u₀ᵢ)², over σ².
            let e = self.speed[i] * (self.epsilon + self.kappa * req.rho * req.rho) / (sigma * sigma);
            if e > 0.0 {
                cp.quad_cost(v, 2.0 * e);
                cp.cost(v, -2.0 * e * self.neutral[i]);
            }
        }
        (cp, free, lambda)
    }
}

impl Allocator for RftcaSdp {
    fn method(&self) -> Method {
        Method::RftcaSdp
    }

    fn solve(&mut self, req: &Request, bounds: &Bounds) -> Allocation {
        if !self.preserve {
            return self.solve_for(req, bounds);
        }
        let sc = scaled_demand(&self.b, (&self.u_min, &self.u_max), req, bounds, &mut self.gens);
        let d = DVector::from_column_slice(sc.d.as_slice());
        if d == req.d_des {
            return self.solve_for(req, bounds);
        }
        let scaled = Request { d_des: d, ..req.clone() };
        let mut out = self.solve_for(&scaled, bounds);
        // The certificate against the original demand (module documentation).
        out.lambda = worst_case::squared_residual_of(&self.b, &self.b_unc, &req.eff, req.rho, &out.u, &req.d_des);
        out
    }
}

impl RftcaSdp {
    /// The robust allocation for `req.d_des` as given.
    fn solve_for(&mut self, req: &Request, bounds: &Bounds) -> Allocation {
        single_threaded_blas();
        let fallback = self.fallback.solve(req, bounds);
        let sigma = fallback.lambda.sqrt().max(1.0);
        let (cp, free, _) = self.program(req, bounds, sigma);
        let tolerance = self.tolerance;
        let sol = cp.solve(|s| {
            s.max_iter = 100;
            if let Some(t) = tolerance {
                s.tol_gap_abs = t;
                s.tol_gap_rel = t;
                s.tol_feas = t;
            }
        });
        let usable = matches!(&sol, Ok(s) if s.usable());
        if !usable {
            return Allocation { status: Status::Fallback, ..fallback };
        }
        let sol = sol.expect("checked usable");
        let mut u = bounds.hold.clone();
        for &(i, v) in &free {
            u[i] = sol.x[v];
        }
        bounds.clamp(&mut u);
        let status = if sol.status == SolverStatus::Solved { Status::Optimal } else { Status::Inaccurate };
        // λ is r²(u) of the returned u itself (the trait's contract), not the solver's
        // λ variable: that is an upper bound only to the interior-point tolerance (the
        // allocate_lines fuzzer found it 1.8e-8 below r²(u) at ρ = 8, issue 13), and u
        // has been clamped since.
        let lambda = worst_case::squared_residual_of(&self.b, &self.b_unc, &req.eff, req.rho, &u, &req.d_des);
        Allocation { u, lambda, status, iterations: sol.iterations, solve_us: 0.0 }
    }
}

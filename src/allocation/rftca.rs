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
//! The small ε term (u₀ = neutral) makes the minimiser unique where λ alone
//! leaves directions free; ε = 0 gives the paper's problem exactly.

use super::{Allocation, Allocator, Bounds, Method, Request, Status, pinv};
use crate::airframe::Airframe;
use crate::sdp::{Affine, AffineMatrix, ConicProgram, single_threaded_blas};
use clarabel::solver::SolverStatus;
use nalgebra::{DMatrix, DVector};

/// Default uniqueness weight ε.
pub const DEFAULT_EPSILON: f64 = 1e-8;

pub struct RftcaSdp {
    /// B (3×m) and the uncertainty directions Bⱼ (3×m each).
    b: DMatrix<f64>,
    b_unc: Vec<DMatrix<f64>>,
    neutral: DVector<f64>,
    epsilon: f64,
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
            epsilon: DEFAULT_EPSILON,
            tolerance: None,
            fallback: pinv::Pinv::new(af),
        }
    }

    /// Set the uniqueness weight ε (0: the paper's problem exactly).
    pub fn with_epsilon(mut self, epsilon: f64) -> Self {
        self.epsilon = epsilon;
        self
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

        if self.epsilon > 0.0 {
            // (ε/σ²)(u − u₀)² = (ε/σ²)(u² − 2u₀u) + const: the objective λ + ε‖u − u₀‖², divided by σ².
            let e = self.epsilon / (sigma * sigma);
            for &(i, v) in &free {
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
        single_threaded_blas();
        let fallback = self.fallback.solve(req, bounds);
        let sigma = fallback.lambda.sqrt().max(1.0);
        let (cp, free, lambda) = self.program(req, bounds, sigma);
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
        Allocation {
            u,
            // The SDP's own certificate: an upper bound on r²(u), tight at the optimum.
            lambda: sol.x[lambda] * sigma * sigma,
            status,
            iterations: sol.iterations,
            solve_us: 0.0,
        }
    }
}

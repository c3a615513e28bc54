//! Robust least-squares allocation for unstructured uncertainty (RLSCA,
//! Cui & Yang 2011): min_u max_{‖ΔB‖₂≤ρ} ‖(B + ΔB)Wu − d‖ = ‖BWu − d‖ + ρ‖Wu‖
//! (El Ghaoui & Lebret 1997), as the SOCP
//!
//! min t₁ + ρt₂ + ε‖u − u₀‖²  s.t. ‖BWu − d‖ ≤ t₁, ‖Wu‖ ≤ t₂, lo ≤ u ≤ hi,
//!
//! solved with both cones divided by σ = max(1, ‖d‖) (so t₁, t₂ are in units
//! of σ and the ε term is divided by σ), which keeps far unattainable demands
//! well conditioned without moving the optimum.

use super::rftca::DEFAULT_EPSILON;
use super::worst_case::Effectiveness;
use super::{Allocation, Allocator, Bounds, Method, Request, Status, pinv};
use crate::airframe::Airframe;
use crate::sdp::{Affine, ConicProgram, single_threaded_blas};
use clarabel::solver::SolverStatus;

pub struct Rlsca {
    eff_model: Effectiveness,
    neutral: nalgebra::DVector<f64>,
    fallback: pinv::Pinv,
}

impl Rlsca {
    pub fn new(af: &Airframe) -> Self {
        Self { eff_model: Effectiveness::of(af), neutral: af.u_neutral(), fallback: pinv::Pinv::new(af) }
    }
}

impl Allocator for Rlsca {
    fn method(&self) -> Method {
        Method::Rlsca
    }

    fn solve(&mut self, req: &Request, bounds: &Bounds) -> Allocation {
        single_threaded_blas();
        let b = &self.eff_model.b;
        let m = b.ncols();
        let sigma = req.d_des.norm().max(1.0);
        let mut cp = ConicProgram::new();
        let free: Vec<(usize, usize)> = (0..m).filter(|&i| bounds.free[i]).map(|i| (i, cp.var())).collect();
        let t1 = cp.var();
        let t2 = cp.var();
        cp.cost(t1, 1.0);
        cp.cost(t2, req.rho);
        let wu = |i: usize| -> Affine {
            match free.iter().find(|(s, _)| *s == i) {
                Some(&(_, v)) => Affine::var(v).scaled(req.eff[i] / sigma),
                None => Affine::constant(bounds.hold[i] * req.eff[i] / sigma),
            }
        };
        let mut res = vec![Affine::var(t1)];
        for r in 0..3 {
            let mut e = Affine::constant(-req.d_des[r] / sigma);
            for i in 0..m {
                e = e.plus(&wu(i).scaled(b[(r, i)]));
            }
            res.push(e);
        }
        cp.soc(&res);
        let mut norm = vec![Affine::var(t2)];
        norm.extend((0..m).map(wu));
        cp.soc(&norm);
        let mut rows = Vec::new();
        for &(i, v) in &free {
            rows.push(Affine::constant(bounds.hi[i]).plus(&Affine::var(v).scaled(-1.0)));
            rows.push(Affine::var(v).plus(&Affine::constant(-bounds.lo[i])));
            let e = DEFAULT_EPSILON / sigma;
            cp.quad_cost(v, 2.0 * e);
            cp.cost(v, -2.0 * e * self.neutral[i]);
        }
        cp.nonneg(&rows);
        let sol = match cp.solve(|s| s.max_iter = 100) {
            Ok(s) if s.usable() => s,
            _ => {
                let mut out = self.fallback.solve(req, bounds);
                out.status = Status::Fallback;
                return out;
            }
        };
        let mut u = bounds.hold.clone();
        for &(i, v) in &free {
            u[i] = sol.x[v];
        }
        bounds.clamp(&mut u);
        Allocation {
            lambda: self.eff_model.squared_residual(&req.eff, req.rho, &u, &req.d_des),
            u,
            status: if sol.status == SolverStatus::Solved { Status::Optimal } else { Status::Inaccurate },
            iterations: sol.iterations,
            solve_us: 0.0,
        }
    }
}

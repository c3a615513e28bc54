//! LMI design of the robust virtual controller (SPEC §2, the paper's Theorem 1
//! after Yu 2002): state feedback d = K x with K = V X⁻¹, found with clarabel's
//! PSD cones from one common X ≻ 0 for
//!
//! - **disk pole placement**, |eig(A + Bv K)| < r_p:
//!   `[r_p X, Y; Yᵀ, r_p X] ≻ 0` with Y = A X + Bv V;
//! - **H2 guaranteed cost** from w to z = [W_y C x; w_u d] (the control-effort
//!   term keeps the surfaces inside their limits), the paper's
//!   trace(Bdᵀ X⁻¹ Bd) < trace N: `[N, Bdᵀ; Bd, X] ≻ 0` and
//!   `[X, Yᵀ, Zᵀ; Y, X, 0; Z, 0, I] ≻ 0`, Z = [W_y C X; w_u V];
//! - **H∞ bound** γ from w to y = C x (bounded real lemma):
//!   `[X, Y, Bd, 0; Yᵀ, X, 0, XCᵀ; Bdᵀ, 0, I, 0; 0, CX, 0, γ² I] ≻ 0`;
//!
//! minimising trace N. The figures are then checked on the result itself: the
//! closed-loop eigenvalues, the exact H2 norm (discrete Lyapunov equation) and
//! the H∞ norm (frequency sweep).

use crate::airframe::Airframe;
use crate::controller::{VirtualController, eigenvalues, feedforward, spectral_radius};
use crate::sdp::{Affine, AffineMatrix, ConicProgram, single_threaded_blas};
use nalgebra::{Complex, DMatrix};
use serde::Serialize;

/// Design parameters of `rftca synthesize`.
#[derive(Debug, Clone, Serialize)]
pub struct Design {
    /// Pole-disk radius r_p: every closed-loop eigenvalue z has |z − c| < r_p.
    pub r_p: f64,
    /// Pole-disk centre c on the real axis, |c| + r_p < 1 (0: the paper's disk at the origin).
    pub center: f64,
    /// Weight on the tracked outputs in z.
    pub w_y: f64,
    /// Control-effort weight w_u on d in z.
    pub w_u: f64,
    /// Design noise w_n on every state in the H2 cost: the H2 input is [Bd, w_n I].
    /// With the single disturbance column Bd alone, trace(Bdᵀ X⁻¹ Bd) fixes one
    /// direction of X only, and K is left free along the others (it then moves by
    /// 1e-3 between BLAS kernels); w_n > 0 makes the optimum unique and asks for
    /// rejection of model error entering any state.
    pub w_n: f64,
    /// H∞ bound γ on w → y (None: no H∞ constraint).
    pub gamma: Option<f64>,
    /// Margin δ: strict LMIs are imposed as ⪰ δ·I.
    pub margin: f64,
}

impl Default for Design {
    /// The design that produced the shipped gains (README, "The controller"): every
    /// closed-loop pole in the disk |z − 0.951| < 0.044, i.e. decay rates between
    /// 0.5 and 9.8 rad/s, so that the fastest mode stays below half the 20 rad/s servo
    /// bandwidth (SPEC §1); control effort w_u = 0.05; design noise w_n = 1e-3 on every
    /// state; no H∞ constraint imposed (with the common Lyapunov matrix it pushes the
    /// gains up, which the rate limits cannot follow): the H∞ norm is reported.
    fn default() -> Self {
        Self { r_p: 0.044, center: 0.951, w_y: 1.0, w_u: 0.05, w_n: 1e-3, gamma: None, margin: 1e-9 }
    }
}

impl Design {
    /// The H2 design's disturbance input [Bd, w_n I] (Bd alone when w_n = 0).
    pub fn h2_input(&self, af: &Airframe) -> DMatrix<f64> {
        let n = af.n_states();
        if self.w_n == 0.0 {
            return af.bd.clone();
        }
        let mut b = DMatrix::zeros(n, af.bd.ncols() + n);
        b.columns_mut(0, af.bd.ncols()).copy_from(&af.bd);
        b.columns_mut(af.bd.ncols(), n).fill_diagonal(self.w_n);
        b
    }

    pub fn describe(&self) -> String {
        format!(
            "rftca synthesize --rp {}{} --wy {} --wu {}{}{}",
            self.r_p,
            if self.center != 0.0 { format!(" --center {}", self.center) } else { String::new() },
            self.w_y,
            self.w_u,
            if self.w_n != 0.0 { format!(" --wn {}", self.w_n) } else { String::new() },
            self.gamma.map_or(" --no-hinf".to_string(), |g| format!(" --gamma {g}"))
        )
    }
}

/// What the design produced, with the figures checked on K itself.
#[derive(Debug, Clone, Serialize)]
pub struct SynthesisResult {
    pub k: DMatrix<f64>,
    pub kref: DMatrix<f64>,
    /// Closed-loop eigenvalues (re, im).
    pub poles: Vec<(f64, f64)>,
    pub spectral_radius: f64,
    /// √trace N: the LMI's H2 guaranteed cost.
    pub h2_bound: f64,
    /// The exact H2 norm w → z of the closed loop.
    pub h2: f64,
    /// The LMI's H∞ bound γ (if imposed).
    pub hinf_bound: Option<f64>,
    /// The H∞ norm w → y by frequency sweep.
    pub hinf: f64,
    pub solver_status: String,
}

#[derive(Debug, thiserror::Error)]
pub enum SynthesisError {
    #[error("invalid design: {0}")]
    Design(String),
    #[error("the LMIs have no solution (clarabel: {0}): relax r_p, γ or the weights")]
    Infeasible(String),
    #[error(transparent)]
    Controller(#[from] crate::controller::ControllerError),
}

/// Index helper for the symmetric X and the full V.
struct Vars {
    n: usize,
    x: Vec<usize>,
    v: Vec<usize>,
}

impl Vars {
    fn x(&self, i: usize, j: usize) -> Affine {
        let (i, j) = if i <= j { (i, j) } else { (j, i) };
        Affine::var(self.x[j * (j + 1) / 2 + i])
    }
    fn v(&self, i: usize, j: usize) -> Affine {
        Affine::var(self.v[i * self.n + j])
    }
    /// (L X + R V)_{ij} for constant L (r×n), R (r×3).
    fn lx_rv(&self, l: &DMatrix<f64>, r: Option<&DMatrix<f64>>, i: usize, j: usize) -> Affine {
        let mut e = Affine::default();
        for k in 0..self.n {
            if l[(i, k)] != 0.0 {
                e = e.plus(&self.x(k, j).scaled(l[(i, k)]));
            }
        }
        if let Some(r) = r {
            for k in 0..r.ncols() {
                if r[(i, k)] != 0.0 {
                    e = e.plus(&self.v(k, j).scaled(r[(i, k)]));
                }
            }
        }
        e
    }
}

fn add_block(f: &mut AffineMatrix, r0: usize, c0: usize, rows: usize, cols: usize, e: impl Fn(usize, usize) -> Affine) {
    for i in 0..rows {
        for j in 0..cols {
            let (r, c) = (r0 + i, c0 + j);
            // Only the upper triangle is stored; a diagonal block gives each pair once.
            if r <= c {
                f.add(r, c, &e(i, j));
            }
        }
    }
}

fn add_const_block(f: &mut AffineMatrix, r0: usize, c0: usize, m: &DMatrix<f64>) {
    add_block(f, r0, c0, m.nrows(), m.ncols(), |i, j| Affine::constant(m[(i, j)]));
}

fn add_margin(f: &mut AffineMatrix, delta: f64) {
    for i in 0..f.dim() {
        f.add_const(i, i, -delta);
    }
}

/// Solve the LMIs of the module doc for `af`.
pub fn synthesize(af: &Airframe, design: &Design) -> Result<SynthesisResult, SynthesisError> {
    if !(design.r_p > 0.0 && design.center.is_finite() && design.center.abs() + design.r_p < 1.0 + 1e-12) {
        return Err(SynthesisError::Design(format!(
            "the pole disk |z − {}| < {} must lie inside the unit circle",
            design.center, design.r_p
        )));
    }
    if !([design.w_y, design.w_u, design.w_n].iter().all(|w| w.is_finite() && *w >= 0.0)) {
        return Err(SynthesisError::Design("weights must be finite and ≥ 0".into()));
    }
    if let Some(g) = design.gamma
        && !(g > 0.0 && g.is_finite())
    {
        return Err(SynthesisError::Design(format!("γ = {g} must be positive")));
    }
    single_threaded_blas();
    let n = af.n_states();
    let nw = af.bd.ncols();
    let bd_h2 = design.h2_input(af);
    let nh = bd_h2.ncols();
    let p = af.c.nrows();
    let mut cp = ConicProgram::new();
    let vars = Vars { n, x: cp.vars(n * (n + 1) / 2), v: cp.vars(3 * n) };
    let nvar = cp.vars(nh * (nh + 1) / 2);
    let nsym = |i: usize, j: usize| {
        let (i, j) = if i <= j { (i, j) } else { (j, i) };
        Affine::var(nvar[j * (j + 1) / 2 + i])
    };
    for i in 0..nh {
        cp.cost(nvar[i * (i + 1) / 2 + i], 1.0);
    }
    let y = |i: usize, j: usize| vars.lx_rv(&af.a, Some(&af.bv), i, j);
    let x = |i: usize, j: usize| vars.x(i, j);

    // Disk pole placement: [r_p X, Y − cX; (Y − cX)ᵀ, r_p X] ≻ 0 ⇔ |eig(A + Bv K) − c| < r_p.
    let mut f = AffineMatrix::new(2 * n);
    add_block(&mut f, 0, 0, n, n, |i, j| x(i, j).scaled(design.r_p));
    add_block(&mut f, 0, n, n, n, |i, j| y(i, j).plus(&x(i, j).scaled(-design.center)));
    add_block(&mut f, n, n, n, n, |i, j| x(i, j).scaled(design.r_p));
    add_margin(&mut f, design.margin);
    cp.psd(&f);

    // H2: [N, Bdᵀ; Bd, X] ≻ 0.
    let mut f = AffineMatrix::new(nh + n);
    add_block(&mut f, 0, 0, nh, nh, nsym);
    add_const_block(&mut f, 0, nh, &bd_h2.transpose());
    add_block(&mut f, nh, nh, n, n, x);
    add_margin(&mut f, design.margin);
    cp.psd(&f);

    // H2: [X, Yᵀ, Zᵀ; Y, X, 0; Z, 0, I] ≻ 0, Z = [W_y C X; w_u V].
    let nz = p + 3;
    let wc = &af.c * design.w_y;
    let z = |i: usize, j: usize| {
        if i < p { vars.lx_rv(&wc, None, i, j) } else { vars.v(i - p, j).scaled(design.w_u) }
    };
    let mut f = AffineMatrix::new(2 * n + nz);
    add_block(&mut f, 0, 0, n, n, x);
    // (row block 0, col block 1) = Yᵀ: entry (i, j) = Y(j, i)
    add_block(&mut f, 0, n, n, n, |i, j| y(j, i));
    add_block(&mut f, 0, 2 * n, n, nz, |i, j| z(j, i));
    add_block(&mut f, n, n, n, n, x);
    for i in 0..nz {
        f.add_const(2 * n + i, 2 * n + i, 1.0);
    }
    add_margin(&mut f, design.margin);
    cp.psd(&f);

    // H∞: [X, Y, Bd, 0; Yᵀ, X, 0, XCᵀ; Bdᵀ, 0, I, 0; 0, CX, 0, γ²I] ≻ 0.
    if let Some(g) = design.gamma {
        let dim = 2 * n + nw + p;
        let mut f = AffineMatrix::new(dim);
        add_block(&mut f, 0, 0, n, n, x);
        add_block(&mut f, 0, n, n, n, y);
        add_const_block(&mut f, 0, 2 * n, &af.bd);
        add_block(&mut f, n, n, n, n, x);
        // X Cᵀ: entry (i, j) = (C X)(j, i)
        add_block(&mut f, n, 2 * n + nw, n, p, |i, j| vars.lx_rv(&af.c, None, j, i));
        for i in 0..nw {
            f.add_const(2 * n + i, 2 * n + i, 1.0);
        }
        for i in 0..p {
            f.add_const(2 * n + nw + i, 2 * n + nw + i, g * g);
        }
        add_margin(&mut f, design.margin);
        cp.psd(&f);
    }

    let sol = cp
        .solve(|s| {
            s.max_iter = 500;
        })
        .map_err(SynthesisError::Infeasible)?;
    if !sol.usable() {
        return Err(SynthesisError::Infeasible(format!("{:?}", sol.status)));
    }
    let xm = DMatrix::from_fn(n, n, |i, j| {
        let (i, j) = if i <= j { (i, j) } else { (j, i) };
        sol.x[vars.x[j * (j + 1) / 2 + i]]
    });
    let vm = DMatrix::from_fn(3, n, |i, j| sol.x[vars.v[i * n + j]]);
    let xinv = xm.clone().try_inverse().ok_or_else(|| SynthesisError::Infeasible("X is singular".into()))?;
    let k = &vm * xinv;
    let kref = feedforward(af, &k)?;
    let ctrl = VirtualController { k, kref, prefilter_tau: Vec::new() };
    let acl = ctrl.closed_loop(af);
    let trace_n: f64 = (0..nh).map(|i| sol.x[nvar[i * (i + 1) / 2 + i]]).sum();
    let cz = {
        let mut cz = DMatrix::zeros(nz, n);
        cz.rows_mut(0, p).copy_from(&wc);
        cz.rows_mut(p, 3).copy_from(&(&ctrl.k * design.w_u));
        cz
    };
    Ok(SynthesisResult {
        poles: eigenvalues(&acl).iter().map(|z| (z.re, z.im)).collect(),
        spectral_radius: spectral_radius(&acl),
        h2_bound: trace_n.max(0.0).sqrt(),
        h2: h2_norm(&acl, &bd_h2, &cz),
        hinf_bound: design.gamma,
        hinf: hinf_norm(&acl, &af.bd, &af.c),
        solver_status: format!("{:?}", sol.status),
        k: ctrl.k,
        kref: ctrl.kref,
    })
}

/// Exact H2 norm of x⁺ = A x + B w, z = C x: trace(Bᵀ P B) with P = AᵀPA + CᵀC,
/// solved as the Kronecker system (I − Aᵀ⊗Aᵀ) vec P = vec CᵀC.
pub fn h2_norm(a: &DMatrix<f64>, b: &DMatrix<f64>, c: &DMatrix<f64>) -> f64 {
    let n = a.nrows();
    let at = a.transpose();
    let kron = at.kronecker(&at);
    let lhs = DMatrix::identity(n * n, n * n) - kron;
    let q = c.transpose() * c;
    let rhs = nalgebra::DVector::from_column_slice(q.as_slice());
    match lhs.lu().solve(&rhs) {
        Some(v) => {
            let pm = DMatrix::from_column_slice(n, n, v.as_slice());
            (b.transpose() * pm * b).trace().max(0.0).sqrt()
        }
        None => f64::INFINITY,
    }
}

/// H∞ norm of x⁺ = A x + B w, y = C x: max over ω of σ_max(C (e^{jω} I − A)⁻¹ B),
/// by a logarithmic sweep refined around the peak.
pub fn hinf_norm(a: &DMatrix<f64>, b: &DMatrix<f64>, c: &DMatrix<f64>) -> f64 {
    if spectral_radius(a) >= 1.0 {
        return f64::INFINITY;
    }
    let n = a.nrows();
    let ac = a.map(|v| Complex::new(v, 0.0));
    let bc = b.map(|v| Complex::new(v, 0.0));
    let cc = c.map(|v| Complex::new(v, 0.0));
    let gain = |w: f64| -> f64 {
        let z = Complex::new(w.cos(), w.sin());
        let m = DMatrix::<Complex<f64>>::identity(n, n) * z - &ac;
        match m.lu().solve(&bc) {
            Some(x) => (&cc * x).singular_values().max(),
            None => f64::INFINITY,
        }
    };
    let grid: Vec<f64> =
        (0..=2000).map(|k| 1e-6 * (std::f64::consts::PI / 1e-6).powf(k as f64 / 2000.0)).chain([0.0]).collect();
    let (mut best_w, mut best) = (0.0, 0.0);
    for &w in &grid {
        let g = gain(w);
        if g > best {
            best = g;
            best_w = w;
        }
    }
    // Golden-section refinement around the grid peak.
    let (mut lo, mut hi) = ((best_w * 0.98).max(0.0), (best_w * 1.02).min(std::f64::consts::PI));
    for _ in 0..60 {
        let m1 = lo + (hi - lo) * 0.382;
        let m2 = lo + (hi - lo) * 0.618;
        if gain(m1) > gain(m2) {
            hi = m2;
        } else {
            lo = m1;
        }
    }
    best.max(gain(0.5 * (lo + hi)))
}

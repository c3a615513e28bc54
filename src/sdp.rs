//! A small modelling layer over clarabel: scalar variables, affine expressions,
//! linear matrix inequalities F(x) = F₀ + Σ xᵢ Fᵢ ⪰ 0, second-order cones and
//! box constraints. Used by the LMI synthesis (SPEC §2) and by the reference
//! RFTCA SDP and RLSCA SOCP (SPEC §3).
//!
//! clarabel takes constraints as s = b − A x ∈ K; a PSD cone's slack is the
//! upper triangle of the matrix, column by column, with off-diagonal entries
//! scaled by √2 (so that the vector inner product equals the trace product).

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSolver, IPSolver, NonnegativeConeT, PSDTriangleConeT, SecondOrderConeT, SolverStatus,
    SupportedConeT, ZeroConeT,
};
use std::collections::BTreeMap;
use std::sync::Mutex;

/// The serial OpenBLAS that build.rs links (no worker thread, issue 12) keeps its
/// work buffers in unlocked globals: two threads inside it at once corrupt each
/// other's results (seen as wrong SDP answers when the closed loops of
/// tests/rftca_fast_closed_loop.rs ran in parallel). clarabel is the only BLAS and
/// LAPACK caller, so every solve holds this lock: one BLAS user at a time per process.
static BLAS: Mutex<()> = Mutex::new(());

/// Affine expression c + Σ aᵢ xᵢ.
#[derive(Debug, Clone, Default)]
pub struct Affine {
    pub constant: f64,
    pub terms: Vec<(usize, f64)>,
}

impl Affine {
    pub fn constant(c: f64) -> Self {
        Self { constant: c, terms: Vec::new() }
    }

    pub fn var(i: usize) -> Self {
        Self { constant: 0.0, terms: vec![(i, 1.0)] }
    }

    pub fn add_term(&mut self, var: usize, coef: f64) {
        if coef != 0.0 {
            self.terms.push((var, coef));
        }
    }

    pub fn scaled(mut self, s: f64) -> Self {
        self.constant *= s;
        for t in &mut self.terms {
            t.1 *= s;
        }
        self
    }

    pub fn plus(mut self, other: &Affine) -> Self {
        self.constant += other.constant;
        self.terms.extend_from_slice(&other.terms);
        self
    }
}

/// Symmetric n×n matrix of affine expressions; only the upper triangle is stored.
#[derive(Debug, Clone)]
pub struct AffineMatrix {
    n: usize,
    entries: BTreeMap<(usize, usize), Affine>,
}

impl AffineMatrix {
    pub fn new(n: usize) -> Self {
        Self { n, entries: BTreeMap::new() }
    }

    pub fn dim(&self) -> usize {
        self.n
    }

    /// Add `e` to entry (i, j) (and so to its mirror (j, i)).
    pub fn add(&mut self, i: usize, j: usize, e: &Affine) {
        assert!(i < self.n && j < self.n, "LMI entry ({i},{j}) outside {}×{}", self.n, self.n);
        let key = if i <= j { (i, j) } else { (j, i) };
        let slot = self.entries.entry(key).or_default();
        slot.constant += e.constant;
        slot.terms.extend_from_slice(&e.terms);
    }

    pub fn add_const(&mut self, i: usize, j: usize, c: f64) {
        if c != 0.0 {
            self.add(i, j, &Affine::constant(c));
        }
    }
}

/// What the solver returned.
#[derive(Debug, Clone)]
pub struct SdpSolution {
    pub x: Vec<f64>,
    pub status: SolverStatus,
    pub objective: f64,
    pub iterations: u32,
}

impl SdpSolution {
    /// Solved to full accuracy.
    pub fn optimal(&self) -> bool {
        self.status == SolverStatus::Solved
    }

    /// Solved, possibly to reduced accuracy.
    pub fn usable(&self) -> bool {
        matches!(self.status, SolverStatus::Solved | SolverStatus::AlmostSolved) && self.x.iter().all(|v| v.is_finite())
    }
}

/// Builder of a conic program: minimise ½xᵀPx + qᵀx subject to the cones added.
#[derive(Debug, Default)]
pub struct ConicProgram {
    n: usize,
    q: Vec<f64>,
    p: BTreeMap<(usize, usize), f64>,
    /// Constraint rows: (terms of A, b); s = b − A x.
    rows: Vec<(Vec<(usize, f64)>, f64)>,
    cones: Vec<SupportedConeT<f64>>,
}

impl ConicProgram {
    pub fn new() -> Self {
        Self::default()
    }

    /// A new scalar variable; returns its index.
    pub fn var(&mut self) -> usize {
        self.n += 1;
        self.q.push(0.0);
        self.n - 1
    }

    pub fn vars(&mut self, k: usize) -> Vec<usize> {
        (0..k).map(|_| self.var()).collect()
    }

    pub fn n_vars(&self) -> usize {
        self.n
    }

    /// Add c·x_i to the linear cost.
    pub fn cost(&mut self, i: usize, c: f64) {
        self.q[i] += c;
    }

    /// Add ½·w·x_i² to the quadratic cost (the solver's P is upper triangular).
    pub fn quad_cost(&mut self, i: usize, w: f64) {
        *self.p.entry((i, i)).or_default() += w;
    }

    fn push_row(&mut self, e: &Affine) {
        // s = e(x) = c + a·x  ⇒  b = c, A-row = −a
        let terms = e.terms.iter().map(|&(i, a)| (i, -a)).collect();
        self.rows.push((terms, e.constant));
    }

    /// e(x) ≥ 0 for each expression.
    pub fn nonneg(&mut self, es: &[Affine]) {
        for e in es {
            self.push_row(e);
        }
        self.cones.push(NonnegativeConeT(es.len()));
    }

    /// e(x) = 0 for each expression.
    pub fn zero(&mut self, es: &[Affine]) {
        for e in es {
            self.push_row(e);
        }
        self.cones.push(ZeroConeT(es.len()));
    }

    /// t ≥ ‖v‖₂ with `cone = [t, v...]`.
    pub fn soc(&mut self, cone: &[Affine]) {
        for e in cone {
            self.push_row(e);
        }
        self.cones.push(SecondOrderConeT(cone.len()));
    }

    /// F(x) ⪰ 0.
    pub fn psd(&mut self, f: &AffineMatrix) {
        let s2 = std::f64::consts::SQRT_2;
        for col in 0..f.n {
            for row in 0..=col {
                let e = f.entries.get(&(row, col)).cloned().unwrap_or_default();
                if row == col {
                    self.push_row(&e);
                } else {
                    self.push_row(&e.scaled(s2));
                }
            }
        }
        self.cones.push(PSDTriangleConeT(f.n));
    }

    /// Solve with clarabel; `tune` may adjust the settings.
    pub fn solve(&self, tune: impl FnOnce(&mut DefaultSettings<f64>)) -> Result<SdpSolution, String> {
        let n = self.n;
        let m = self.rows.len();
        let mut a_map: BTreeMap<(usize, usize), f64> = BTreeMap::new();
        let mut b = Vec::with_capacity(m);
        for (r, (terms, c)) in self.rows.iter().enumerate() {
            for &(j, v) in terms {
                *a_map.entry((j, r)).or_default() += v;
            }
            b.push(*c);
        }
        let a = csc_from_colmajor(m, n, &a_map);
        let p_map: BTreeMap<(usize, usize), f64> = self.p.iter().map(|(&(i, j), &v)| ((j, i), v)).collect();
        let p = csc_from_colmajor(n, n, &p_map);
        let mut settings = DefaultSettings::<f64> { verbose: false, ..Default::default() };
        tune(&mut settings);
        // A panic elsewhere under the lock leaves OpenBLAS consistent: take the lock anyway.
        let _blas = BLAS.lock().unwrap_or_else(|e| e.into_inner());
        let mut solver =
            DefaultSolver::new(&p, &self.q, &a, &b, &self.cones, settings).map_err(|e| format!("{e:?}"))?;
        solver.solve();
        let sol = &solver.solution;
        Ok(SdpSolution { x: sol.x.clone(), status: sol.status, objective: sol.obj_val, iterations: sol.iterations })
    }
}

/// CSC from a map keyed (column, row).
fn csc_from_colmajor(m: usize, n: usize, map: &BTreeMap<(usize, usize), f64>) -> CscMatrix<f64> {
    let mut colptr = vec![0usize; n + 1];
    let mut rowval = Vec::with_capacity(map.len());
    let mut nzval = Vec::with_capacity(map.len());
    for (&(j, i), &v) in map {
        if v != 0.0 {
            colptr[j + 1] += 1;
            rowval.push(i);
            nzval.push(v);
        }
    }
    for j in 0..n {
        colptr[j + 1] += colptr[j];
    }
    CscMatrix::new(m, n, colptr, rowval, nzval)
}

/// Pin OpenBLAS to one thread: for these tiny matrices threads only cost time
/// (SPEC §5). Idempotent; called before every solve that reaches LAPACK. The serial
/// build that build.rs links has no threads (issue 12), so this only matters if a
/// threaded OpenBLAS is linked instead.
pub fn single_threaded_blas() {
    unsafe extern "C" {
        fn openblas_set_num_threads(n: std::ffi::c_int);
    }
    static ONCE: std::sync::Once = std::sync::Once::new();
    // SAFETY: a plain setter in the statically linked OpenBLAS.
    ONCE.call_once(|| unsafe { openblas_set_num_threads(1) });
}

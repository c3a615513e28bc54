//! Direction preservation on the attainable moment set (AMS), after Durham,
//! "Constrained control allocation", J. Guidance, Control & Dynamics 16(4), 1993.
//!
//! With the position limits (lost surfaces held), the nominally attainable
//! moments form the zonotope
//!
//! ```text
//! Z = { h + Σᵢ cᵢ uᵢ : loᵢ ≤ uᵢ ≤ hiᵢ, i free },   cᵢ = B W ξᵢ,  h = Σ_{held} cᵢ holdᵢ.
//! ```
//!
//! [`ray_scale`] returns the largest s ∈ [0, 1] with s·d ∈ Z: the LP
//! max s s.t. B W u = s d, lo ≤ u ≤ hi (7 boxed variables, 3 equalities), solved
//! exactly through the support function of Z instead of a simplex method. For
//! any direction n, every point x of Z satisfies nᵀx ≤ h_Z(n) = nᵀh + Σᵢ
//! max(nᵀcᵢ loᵢ, nᵀcᵢ hiᵢ), and Z is the intersection of these half-spaces over
//! its facet normals. In ℝ³ every facet of a zonotope is spanned by two
//! generators (Durham's facets), so its normal is ±cᵢ × cⱼ; a flat zonotope
//! (rank 2) also needs the in-plane edge normals ±(cᵢ × cⱼ) × cᵢ, a rank-1 one the
//! normals orthogonal to its line, and a point (rank 0) the axes. All of these
//! are taken (extra normals are valid half-spaces and cut nothing), so
//! s·d ∈ Z ⇔ s nᵀd ≤ h_Z(n) for every candidate n, a 1-D interval in s.
//! For a full-rank Z only the ±cᵢ × cⱼ (and the axes) are needed, 24 normals × 7 generators,
//! both signs from one pass: well under a microsecond, no heap allocation.
//!
//! The policy (SPEC §3, issue 9): RFTCA allocates robustly for s·d_des instead
//! of d_des, with s from the AMS of the position limits (Durham's set), not from
//! the per-step rate window: the window is a transient limit, and scaling against
//! it shrinks every axis whenever one surface slews (in the step scenario of
//! `tests/physical_actuators.rs` that raised case 1's roll RMS ratio from 1.002 to
//! 1.060). Within the window the robust least-squares allocation of s·d_des answers. When s·d_des lies on the AMS boundary the robust optimum keeps the
//! achieved moment close to s·d_des, so no axis with a significant demand gets
//! the wrong sign, which the unscaled least-squares optimum does not guarantee
//! (d_des = [5, −300, 2] gave an achieved yaw of −1.8). Special cases:
//! - d_des = 0: s = 1 (nothing to preserve).
//! - rank(BW) < 3 on the free surfaces (many losses): no multiple of a generic
//!   d_des is attainable, so the direction preserved is that of its orthogonal
//!   projection onto range(BW), the attainable directions.
//! - the segment [0, 1]·d misses Z (only possible when a rate window or a held
//!   surface excludes the zero moment, or Z lies beyond d): no direction-
//!   preserving answer exists this step; s = 1 and the robust least-squares
//!   allocation of d_des itself answers, as the paper's method does.

use super::Bounds;
use nalgebra::{DMatrix, DVector, Vector3};

/// One generator of Z: cᵢ and the interval [loᵢ, hiᵢ] of uᵢ.
pub type Generator = (Vector3<f64>, f64, f64);

/// The demand the robust allocation is asked for, and how it was obtained.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Scaled {
    /// The demand to allocate for: s·d_des, or s·P d_des when BW is rank-deficient.
    pub d: Vector3<f64>,
    /// The scale s ∈ [0, 1] (1 when d_des is attainable or cannot be scaled into Z).
    pub s: f64,
    /// Rank of BW over the free surfaces (0–3).
    pub rank: usize,
    /// The segment [0, 1]·d met Z (false: s = 1 by the fallback rule above).
    pub preserved: bool,
}

/// Generators of the AMS of the position limits `u_min`, `u_max`: every surface
/// that is not lost (eff > [`super::bounds::LOST`]) is free over its limits, a lost
/// one is held at `hold` (its moment is ≈ 0 anyway). Returns the held moment h.
/// `gens` is cleared, so a buffer with capacity m makes this allocation-free.
#[inline(always)]
pub fn position_generators(
    b: &DMatrix<f64>,
    eff: &DVector<f64>,
    u_min: &DVector<f64>,
    u_max: &DVector<f64>,
    hold: &DVector<f64>,
    gens: &mut Vec<Generator>,
) -> Vector3<f64> {
    gens.clear();
    let mut h = Vector3::zeros();
    for i in 0..b.ncols() {
        let c = Vector3::new(b[(0, i)], b[(1, i)], b[(2, i)]) * eff[i];
        if eff[i] > super::bounds::LOST && u_max[i] > u_min[i] {
            gens.push((c, u_min[i], u_max[i]));
        } else {
            h += c * hold[i];
        }
    }
    h
}

/// Fill `gens` with the free surfaces' generators of the per-step `bounds` and
/// return the held moment h.
/// `gens` is cleared, so a buffer with capacity m makes this allocation-free.
pub fn generators(b: &DMatrix<f64>, eff: &DVector<f64>, bounds: &Bounds, gens: &mut Vec<Generator>) -> Vector3<f64> {
    gens.clear();
    let mut h = Vector3::zeros();
    for i in 0..b.ncols() {
        let c = Vector3::new(b[(0, i)], b[(1, i)], b[(2, i)]) * eff[i];
        if bounds.free[i] {
            gens.push((c, bounds.lo[i], bounds.hi[i]));
        } else {
            h += c * bounds.hold[i];
        }
    }
    h
}

/// Support function h_Z(n) of Z in direction n.
pub fn support(gens: &[Generator], h: &Vector3<f64>, n: &Vector3<f64>) -> f64 {
    n.dot(h) + gens.iter().map(|(c, lo, hi)| (n.dot(c) * lo).max(n.dot(c) * hi)).sum::<f64>()
}

/// Calls `f` with every candidate normal n (unit length; −n is a candidate too, which `f`
/// handles: its support comes from the same dot products); returns the rank of the generators.
/// For a full-rank Z the facet normals ±cᵢ × cⱼ already cut it out exactly (a polytope is the
/// intersection of its facets' half-spaces), so the in-plane edge normals of a flat Z are
/// taken only when Z is flat.
fn for_each_normal(gens: &[Generator], mut f: impl FnMut(&Vector3<f64>)) -> usize {
    let mut one = |n: Vector3<f64>| {
        let l = n.norm();
        if l > 0.0 && l.is_finite() {
            f(&(n / l));
        }
    };
    for k in 0..3 {
        one(Vector3::ith(k, 1.0));
    }
    let full = full_rank(gens);
    let mut rank = 0;
    let mut best_c = Vector3::zeros();
    for (i, (ci, _, _)) in gens.iter().enumerate() {
        if ci.norm() > best_c.norm() {
            best_c = *ci;
        }
        for (cj, _, _) in &gens[i + 1..] {
            let n = ci.cross(cj);
            if n.norm() > 1e-9 * ci.norm() * cj.norm() {
                rank = rank.max(2);
                one(n);
                if !full {
                    one(n.cross(ci));
                    one(n.cross(cj));
                }
            }
        }
    }
    if rank == 0 && best_c.norm() > 0.0 {
        rank = 1;
        // A line: its direction and two normals orthogonal to it.
        let a = best_c / best_c.norm();
        let e = Vector3::ith(a.iamin(), 1.0);
        let p1 = a.cross(&e);
        one(a);
        one(p1);
        one(a.cross(&p1));
    }
    if rank == 2 && full {
        rank = 3;
    }
    rank
}

/// Some three generators span ℝ³ (relative determinant above 1e-9).
#[inline(always)]
fn full_rank(gens: &[Generator]) -> bool {
    for i in 0..gens.len() {
        for j in i + 1..gens.len() {
            let x = gens[i].0.cross(&gens[j].0);
            for (ck, _, _) in &gens[j + 1..] {
                if x.dot(ck).abs() > 1e-9 * gens[i].0.norm() * gens[j].0.norm() * ck.norm() {
                    return true;
                }
            }
        }
    }
    false
}

/// The interval {s ≥ 0 : s·d ∈ Z} ∩ [0, s_max] as (s_lo, s_hi), None if empty; with the rank.
pub fn ray_interval(gens: &[Generator], h: &Vector3<f64>, d: &Vector3<f64>, s_max: f64) -> (Option<(f64, f64)>, usize) {
    let scale = gens.iter().map(|(c, lo, hi)| c.norm() * lo.abs().max(hi.abs())).sum::<f64>() + h.norm();
    let mut ray = RayCut::new(scale, d, s_max);
    let rank = for_each_normal(gens, |n| {
        // h_Z(n) and h_Z(−n) = −nᵀh − Σᵢ min(nᵀcᵢ loᵢ, nᵀcᵢ hiᵢ) from the same nᵀcᵢ.
        let (mut up, mut down) = (n.dot(h), -n.dot(h));
        for (c, lo, hi) in gens {
            let (a, b) = (n.dot(c) * lo, n.dot(c) * hi);
            up += a.max(b);
            down -= a.min(b);
        }
        ray.cut_both(up, down, n.dot(d));
    });
    (ray.interval(), rank)
}

/// The ray interval {s ∈ [0, s_max] : s·d ∈ Z} cut down by facet after facet: for a unit
/// normal n with support h_Z(n), s·nᵀd ≤ h_Z(n). One rule for [`ray_interval`] and the cached
/// [`FacetNormals`].
struct RayCut {
    s_lo: f64,
    s_hi: f64,
    ok: bool,
    /// Roundoff in h_Z is ~1e-14·scale: a flat Z's own plane must not count as missed.
    tol: f64,
    /// |nᵀd| at or below this: d is parallel to the facet.
    nd_tol: f64,
}

impl RayCut {
    fn new(scale: f64, d: &Vector3<f64>, s_max: f64) -> Self {
        Self { s_lo: 0.0, s_hi: s_max, ok: true, tol: 1e-12 * scale, nd_tol: 1e-14 * d.norm() }
    }

    /// The half-space s·nd ≤ hz.
    #[inline]
    fn cut(&mut self, hz: f64, nd: f64) {
        if nd.abs() <= self.nd_tol {
            if hz < -self.tol {
                self.ok = false;
            }
        } else if nd > 0.0 {
            self.s_hi = self.s_hi.min((hz + self.tol) / nd);
        } else {
            self.s_lo = self.s_lo.max((hz + self.tol) / nd);
        }
    }

    /// The pair of facets ±n: h_Z(n) = `up`, h_Z(−n) = `down`, nd = nᵀd.
    #[inline]
    fn cut_both(&mut self, up: f64, down: f64, nd: f64) {
        self.cut(up, nd);
        self.cut(down, -nd);
    }

    /// The full-rank answer of the cut ray: s·d_des at the largest s, or d_des itself (s = 1,
    /// not preserved) if the ray misses Z.
    fn scaled(&self, d_des: &Vector3<f64>) -> Scaled {
        match self.interval() {
            Some((_, s)) => Scaled { d: d_des * s, s, rank: 3, preserved: true },
            None => Scaled { d: *d_des, s: 1.0, rank: 3, preserved: false },
        }
    }

    /// (s_lo, s_hi), or None if the ray misses Z within [0, s_max].
    fn interval(&self) -> Option<(f64, f64)> {
        (self.ok && self.s_lo <= self.s_hi).then(|| (self.s_lo, self.s_hi.max(0.0)))
    }
}

/// The facet normals of the position-limit AMS, cached across calls (issue 12).
///
/// The unit normals ±cᵢ × cⱼ/‖cᵢ × cⱼ‖ of a full-rank Z do not depend on the effectiveness
/// (cᵢ = eᵢ bᵢ, eᵢ > 0 scales the cross product, not its direction) nor on the bounds: they
/// are those of the columns bᵢ of B, so nᵀbᵢ for every candidate n and column i is computed
/// once, at construction; a call then only forms h_Z(±n) = ±nᵀh + Σᵢ eᵢ max/min(nᵀbᵢ loᵢ,
/// nᵀbᵢ hiᵢ) for the surfaces present, and the ray interval of [`ray_interval`] from them.
/// Flat and lower-rank Z (many losses) take the uncached [`scale_demand`]. Holds no state
/// besides B's normals, so the same problem gives the same answer whatever came before.
#[derive(Debug, Clone)]
pub struct FacetNormals {
    m: usize,
    /// The axes, then one unit normal per pair i < j with bᵢ × bⱼ ≠ 0 (relative 1e-9).
    normals: Vec<Vector3<f64>>,
    /// The pair (i, j) of each normal (the axes: None).
    pairs: Vec<Option<(usize, usize)>>,
    /// nb[k·m + i] = n_kᵀ bᵢ.
    nb: Vec<f64>,
    /// ‖bᵢ‖.
    b_norm: Vec<f64>,
}

impl FacetNormals {
    /// The candidate normals of the columns of `b` (3×m).
    pub fn new(b: &DMatrix<f64>) -> Self {
        let m = b.ncols();
        let col = |i: usize| Vector3::new(b[(0, i)], b[(1, i)], b[(2, i)]);
        let mut normals: Vec<Vector3<f64>> = (0..3).map(|k| Vector3::ith(k, 1.0)).collect();
        let mut pairs = vec![None; 3];
        for i in 0..m {
            for j in i + 1..m {
                let n = col(i).cross(&col(j));
                if n.norm() > 1e-9 * col(i).norm() * col(j).norm() {
                    normals.push(n / n.norm());
                    pairs.push(Some((i, j)));
                }
            }
        }
        let nb = normals.iter().flat_map(|n| (0..m).map(move |i| n.dot(&col(i)))).collect();
        Self { m, normals, pairs, nb, b_norm: (0..m).map(|i| col(i).norm()).collect() }
    }

    /// [`super::rftca::scaled_demand`]'s answer from the cached normals: the position-limit
    /// AMS of `eff` (a surface is present when eff > [`super::bounds::LOST`] and its limits
    /// differ, as in [`position_generators`]); `gens` is a work buffer (capacity m: no
    /// allocation), filled with the generators as [`position_generators`] fills it.
    pub fn scale_demand(
        &self,
        b: &DMatrix<f64>,
        eff: &DVector<f64>,
        limits: (&DVector<f64>, &DVector<f64>),
        hold: &DVector<f64>,
        d_des: &Vector3<f64>,
        gens: &mut Vec<Generator>,
    ) -> Scaled {
        let h = position_generators(b, eff, limits.0, limits.1, hold, gens);
        if *d_des == Vector3::zeros() || gens.is_empty() || !full_rank(gens) || self.m > 64 {
            // Flat and lower-rank Z, and wider B (the bit mask below: m ≤ 64): uncached.
            return scale_demand(gens, &h, d_des);
        }
        let present = self.present(eff, limits, h);
        let mut ray = RayCut::new(present.scale, d_des, 1.0);
        self.each_support(&present, |n, up, down| ray.cut_both(up, down, n.dot(d_des)));
        ray.scaled(d_des)
    }

    /// The present surfaces of a full-rank Z (m ≤ 64): eᵢloᵢ and eᵢhiᵢ of the present
    /// surfaces, 0 for the others (which then add nothing, so that the loop over normals has no
    /// branch per surface), the mask of the present ones, the held moment h and the roundoff
    /// scale of [`ray_interval`].
    #[inline(always)]
    fn present(&self, eff: &DVector<f64>, (u_min, u_max): (&DVector<f64>, &DVector<f64>), h: Vector3<f64>) -> Present {
        let mut p = Present { lo: [0.0; 64], hi: [0.0; 64], mask: 0, h, scale: h.norm() };
        for i in 0..self.m {
            if eff[i] > super::bounds::LOST && u_max[i] > u_min[i] {
                p.mask |= 1 << i;
                (p.lo[i], p.hi[i]) = (eff[i] * u_min[i], eff[i] * u_max[i]);
                p.scale += eff[i].abs() * self.b_norm[i] * u_min[i].abs().max(u_max[i].abs());
            }
        }
        p
    }

    /// Calls `f(n, h_Z(n), h_Z(−n))` for every candidate normal n of the present surfaces (a
    /// facet normal bᵢ × bⱼ with i or j absent is not one), in the order of `normals`.
    #[inline(always)]
    fn each_support(&self, p: &Present, mut f: impl FnMut(&Vector3<f64>, f64, f64)) {
        let (lo, hi) = (&p.lo[..self.m], &p.hi[..self.m]);
        for ((n, pair), nb) in self.normals.iter().zip(&self.pairs).zip(self.nb.chunks_exact(self.m)) {
            if let Some((i, j)) = *pair
                && (p.mask >> i) & (p.mask >> j) & 1 == 0
            {
                continue;
            }
            let (mut up, mut down) = (n.dot(&p.h), -n.dot(&p.h));
            for ((nbi, l), u) in nb.iter().zip(lo).zip(hi) {
                let (a, b) = (nbi * l, nbi * u);
                up += a.max(b);
                down -= a.min(b);
            }
            f(n, up, down);
        }
    }
}

/// [`FacetNormals::present`]'s answer.
struct Present {
    lo: [f64; 64],
    hi: [f64; 64],
    mask: u64,
    h: Vector3<f64>,
    scale: f64,
}

/// The supports h_Z(±n) of [`FacetNormals`]' candidate normals for the last position-limit
/// AMS seen, kept across calls (issue 12, session 7): Z depends on the effectiveness, the
/// position limits and the held positions of the absent surfaces only, which in a control loop
/// stay the same for long stretches while d_des moves. A call whose Z is the one of the last
/// call (those inputs bit for bit equal) skips the supports (7 surfaces × 24 normals) and only
/// cuts the ray with the stored ones: the same floating-point operations on the same values as
/// [`FacetNormals::scale_demand`], so the same answer to the bit (`tests/attainable.rs`).
#[derive(Debug, Clone)]
pub struct SupportCache {
    /// The inputs Z was formed from: eff, u_min, u_max, and hold (read where a surface is absent).
    eff: Vec<f64>,
    u_min: Vec<f64>,
    u_max: Vec<f64>,
    hold: Vec<f64>,
    /// A Z is stored (and is full-rank with m ≤ 64: otherwise the uncached route answers).
    valid: bool,
    full: bool,
    scale: f64,
    /// (n, h_Z(n), h_Z(−n)) in the order of [`FacetNormals::each_support`].
    supports: Vec<(Vector3<f64>, f64, f64)>,
}

impl SupportCache {
    /// An empty cache for `normals` (its buffers sized once: no allocation in [`Self::scale_demand`]).
    pub fn new(normals: &FacetNormals) -> Self {
        let m = normals.m;
        Self {
            eff: vec![0.0; m],
            u_min: vec![0.0; m],
            u_max: vec![0.0; m],
            hold: vec![0.0; m],
            valid: false,
            full: false,
            scale: 0.0,
            supports: Vec::with_capacity(normals.normals.len()),
        }
    }

    /// Z is the stored one: eff and the limits equal, and hold where a surface is absent.
    #[inline(always)]
    fn hit(&self, eff: &DVector<f64>, (u_min, u_max): (&DVector<f64>, &DVector<f64>), hold: &DVector<f64>) -> bool {
        let n = self.eff.len();
        if !self.valid || eff.len() != n {
            return false;
        }
        // Exact-length slices: a plain loop without index checks (the iterator form with
        // DVector indexing cost ~100 instructions a surface, README "The cold path, sixth round").
        let (e, lo, hi, h) = (eff.as_slice(), &u_min.as_slice()[..n], &u_max.as_slice()[..n], &hold.as_slice()[..n]);
        let (se, slo, shi, sh) = (&self.eff[..n], &self.u_min[..n], &self.u_max[..n], &self.hold[..n]);
        for i in 0..n {
            let present = e[i] > super::bounds::LOST && hi[i] > lo[i];
            if !(e[i] == se[i] && lo[i] == slo[i] && hi[i] == shi[i] && (present || h[i] == sh[i])) {
                return false;
            }
        }
        true
    }

    /// [`FacetNormals::scale_demand`]'s answer (the same bits), from the stored supports when
    /// Z is the last call's. `gens` is filled only when Z is formed anew.
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    pub fn scale_demand(
        &mut self,
        normals: &FacetNormals,
        b: &DMatrix<f64>,
        eff: &DVector<f64>,
        limits: (&DVector<f64>, &DVector<f64>),
        hold: &DVector<f64>,
        d_des: &Vector3<f64>,
        gens: &mut Vec<Generator>,
    ) -> Scaled {
        if !self.hit(eff, limits, hold) {
            // Z anew: the supports stored and the ray cut in the same pass (no dearer than the
            // fresh route for a Z seen once, as in the bench problems).
            self.valid = false;
            let h = position_generators(b, eff, limits.0, limits.1, hold, gens);
            self.full = !gens.is_empty() && full_rank(gens) && normals.m <= 64;
            self.supports.clear();
            let mut ray = None;
            if self.full {
                let present = normals.present(eff, limits, h);
                self.scale = present.scale;
                let cut = ray.insert(RayCut::new(self.scale, d_des, 1.0));
                let supports = &mut self.supports;
                normals.each_support(&present, |n, up, down| {
                    supports.push((*n, up, down));
                    cut.cut_both(up, down, n.dot(d_des));
                });
            }
            if eff.len() == self.eff.len() {
                self.eff.copy_from_slice(eff.as_slice());
                self.u_min.copy_from_slice(limits.0.as_slice());
                self.u_max.copy_from_slice(limits.1.as_slice());
                self.hold.copy_from_slice(hold.as_slice());
                self.valid = true;
            }
            return match ray {
                Some(ray) if *d_des != Vector3::zeros() => ray.scaled(d_des),
                // [`FacetNormals::scale_demand`]'s uncached cases, from the same generators.
                _ => scale_demand(gens, &h, d_des),
            };
        }
        if !self.full || *d_des == Vector3::zeros() {
            return normals.scale_demand(b, eff, limits, hold, d_des, gens);
        }
        let mut ray = RayCut::new(self.scale, d_des, 1.0);
        for (n, up, down) in &self.supports {
            ray.cut_both(*up, *down, n.dot(d_des));
        }
        ray.scaled(d_des)
    }
}

/// The largest s ∈ [0, 1] with s·d ∈ Z, or None if no s ∈ [0, 1] has it; with the rank.
pub fn ray_scale(gens: &[Generator], h: &Vector3<f64>, d: &Vector3<f64>) -> (Option<f64>, usize) {
    let (iv, rank) = ray_interval(gens, h, d, 1.0);
    (iv.map(|(_, s)| s), rank)
}

/// Orthogonal projection of d onto the span of the generators (rank < 3).
fn project(gens: &[Generator], d: &Vector3<f64>, rank: usize) -> Vector3<f64> {
    match rank {
        0 => Vector3::zeros(),
        1 => {
            let c = gens.iter().map(|g| g.0).max_by(|a, b| a.norm().total_cmp(&b.norm())).unwrap_or_default();
            c * (c.dot(d) / c.norm_squared())
        }
        2 => {
            let mut p = Vector3::zeros();
            for (i, (ci, _, _)) in gens.iter().enumerate() {
                for (cj, _, _) in &gens[i + 1..] {
                    let n = ci.cross(cj);
                    if n.norm() / (ci.norm() * cj.norm()) > p.norm() {
                        p = n / (ci.norm() * cj.norm());
                    }
                }
            }
            let p = p / p.norm();
            d - p * p.dot(d)
        }
        _ => *d,
    }
}

/// The demand RFTCA allocates for (module documentation): the same in both RFTCA routes.
pub fn scale_demand(gens: &[Generator], h: &Vector3<f64>, d_des: &Vector3<f64>) -> Scaled {
    if *d_des == Vector3::zeros() || gens.is_empty() {
        return Scaled { d: *d_des, s: 1.0, rank: if gens.is_empty() { 0 } else { 3 }, preserved: true };
    }
    let (s, rank) = ray_scale(gens, h, d_des);
    let (d, s) = if rank < 3 {
        let dp = project(gens, d_des, rank);
        (dp, ray_scale(gens, h, &dp).0)
    } else {
        (*d_des, s)
    };
    match s {
        Some(s) => Scaled { d: d * s, s, rank, preserved: true },
        None => Scaled { d: *d_des, s: 1.0, rank, preserved: false },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A unit cube [-1, 1]³ from the three axes: s is the closed form 1/‖d‖∞ (capped at 1),
    /// up to the 1e-12·scale slack that keeps a flat Z's own plane feasible.
    #[test]
    fn cube_closed_form() {
        let gens: Vec<Generator> = (0..3).map(|k| (Vector3::ith(k, 1.0), -1.0, 1.0)).collect();
        for d in [Vector3::new(3.0, 1.0, -0.5), Vector3::new(0.2, 0.1, 0.0), Vector3::new(0.0, -7.0, 2.0)] {
            let (s, rank) = ray_scale(&gens, &Vector3::zeros(), &d);
            assert_eq!(rank, 3);
            let expect = (1.0 / d.amax()).min(1.0);
            assert!((s.unwrap() - expect).abs() < 1e-10, "{d:?}: {s:?} vs {expect}");
        }
        // Shifted so that 0 ∉ Z: the segment misses.
        let (s, _) = ray_scale(&gens, &Vector3::new(5.0, 0.0, 0.0), &Vector3::new(0.0, 1.0, 0.0));
        assert_eq!(s, None);
    }

    /// A flat Z (two generators): a d off its plane is projected first.
    #[test]
    fn flat_zonotope_preserves_the_projection() {
        let gens: Vec<Generator> =
            vec![(Vector3::new(1.0, 0.0, 0.0), -1.0, 1.0), (Vector3::new(0.0, 1.0, 0.0), -2.0, 2.0)];
        let sc = scale_demand(&gens, &Vector3::zeros(), &Vector3::new(4.0, 4.0, 9.0));
        assert_eq!(sc.rank, 2);
        assert!((sc.s - 0.25).abs() < 1e-10, "{sc:?}");
        assert!((sc.d - Vector3::new(1.0, 1.0, 0.0)).norm() < 1e-10, "{sc:?}");
    }
}

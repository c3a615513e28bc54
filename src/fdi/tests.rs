//! The estimator and the detector against their theory, on open-loop data with
//! a known excitation: the filter against a batch Bayesian least-squares
//! solution computed here, and the GLR's false-alarm rate against the χ²(2)
//! closed form.

use super::*;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

/// The moment noise covariance, recomputed independently: g = (BvᵀBv)⁻¹Bvᵀ Bd by
/// solving the normal equations with a Cholesky factorisation.
fn noise_cov(af: &Airframe, cfg: &FdiConfig) -> Matrix3<f64> {
    let bv = &af.bv;
    let n = (bv.transpose() * bv).cholesky().unwrap();
    let g = n.solve(&(bv.transpose() * &af.bd));
    let g = Vector3::new(g[0], g[1], g[2]);
    g * g.transpose() * cfg.w_variance + Matrix3::identity() * cfg.r_floor
}

/// Drive `fdi` with `n` samples: u uniform in ±3 deg (ideal actuators: δ = u),
/// y = B diag(φ) u + v, v ~ N(0, R). Returns the (H, y) pairs.
fn drive(
    af: &Airframe,
    fdi: &mut Fdi,
    phi: &[f64],
    r: &Matrix3<f64>,
    n: usize,
    rng: &mut ChaCha8Rng,
    mut each: impl FnMut(&Fdi, usize),
) -> Vec<(DMatrix<f64>, Vector3<f64>)> {
    let l = r.cholesky().unwrap().l();
    let unit = Normal::new(0.0, 1.0).unwrap();
    let uni = rand_distr::Uniform::new(-3.0, 3.0).unwrap();
    let mut x = DVector::zeros(5);
    fdi.observe(&x);
    let mut data = vec![];
    for k in 0..n {
        let u = DVector::from_fn(7, |_, _| uni.sample(rng));
        fdi.commanded(&u);
        let h = DMatrix::from_fn(3, 7, |i, j| af.b[(i, j)] * u[j]);
        let clean = &h * DVector::from_column_slice(phi);
        let z = Vector3::new(unit.sample(rng), unit.sample(rng), unit.sample(rng));
        let y = Vector3::new(clean[0], clean[1], clean[2]) + l * z;
        x = &af.a * &x + &af.bv * DVector::from_column_slice(y.as_slice());
        fdi.observe(&x);
        each(fdi, k);
        data.push((h, y));
    }
    data
}

/// The default tuning for the open-loop data of `drive` and `drive_split`: ideal actuators
/// (δ = u) and no excitation (u is random already).
fn open_loop_cfg(af: &Airframe) -> FdiConfig {
    let mut cfg = FdiConfig::for_airframe(af);
    cfg.actuators = ActuatorModel::IDEAL;
    cfg.excitation = 0.0;
    cfg
}

fn quiet_cfg(af: &Airframe) -> FdiConfig {
    let mut cfg = open_loop_cfg(af);
    cfg.q_eff = 0.0;
    cfg.fault_eff = -10.0; // never declare
    // The batch solution below has no nuisance parameters (model_error): none here.
    cfg.p0_bias = 0.0;
    cfg.q_bias = 0.0;
    cfg.p0_gyro = 0.0;
    cfg.scale_noise = 0.0;
    cfg
}

#[test]
fn filter_equals_batch_least_squares_and_errors_lie_within_its_covariance() {
    let af = Airframe::admire();
    let cfg = quiet_cfg(&af);
    let r = noise_cov(&af, &cfg);
    let phi = [0.95, 1.04, 0.9, 1.0, 0.92, 1.03, 0.97];
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let mut fdi = Fdi::new(&af, cfg.clone());
    let data = drive(&af, &mut fdi, &phi, &r, 600, &mut rng, |_, _| {});
    // Batch: P⁻¹ = P0⁻¹ I + Σ Hᵀ R⁻¹ H, φ = P (P0⁻¹ 1 + Σ Hᵀ R⁻¹ y).
    let ri = DMatrix::from_fn(3, 3, |i, j| r.try_inverse().unwrap()[(i, j)]);
    let mut info = DMatrix::identity(7, 7) / cfg.p0_eff;
    let mut rhs = DVector::from_element(7, 1.0 / cfg.p0_eff);
    for (h, y) in &data {
        info += h.transpose() * &ri * h;
        rhs += h.transpose() * &ri * DVector::from_column_slice(y.as_slice());
    }
    let p = info.try_inverse().unwrap();
    let batch = &p * rhs;
    let est = fdi.eff_raw();
    for i in 0..7 {
        let sd = p[(i, i)].sqrt();
        assert!((est[i] - batch[i]).abs() < 1e-6, "surface {i}: filter {} batch {}", est[i], batch[i]);
        assert!((fdi.eff_sigma()[i] - sd).abs() < 1e-6 * sd.max(1e-3) + 1e-9);
        assert!((batch[i] - phi[i]).abs() < 4.0 * sd, "surface {i}: error {} vs σ {sd}", batch[i] - phi[i]);
        assert!(sd < 0.01, "600 excited samples should pin φ to 1 %: σ = {sd}");
    }
}

#[test]
fn glr_false_alarm_rate_matches_the_chi2_closed_form() {
    // No change, S ≈ R (prior variance tiny): each window's fit over a fixed span is
    // χ²(2), P(> h) = exp(−h/2); the maximum over the 5 change times lies between
    // that and 5·exp(−h/2) (Bonferroni).
    let af = Airframe::admire();
    let mut cfg = quiet_cfg(&af);
    cfg.p0_eff = 1e-12;
    let r = noise_cov(&af, &cfg);
    let h = 6.0;
    let (mut hits, mut total) = (0usize, 0usize);
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    for _ in 0..30 {
        let mut fdi = Fdi::new(&af, cfg.clone());
        let win = cfg.window;
        drive(&af, &mut fdi, &[1.0; 7], &r, 600, &mut rng, |f, k| {
            // Non-overlapping windows: every `win` samples once the first is full.
            if k + 1 >= win && (k + 1) % win == 0 {
                for g in &f.glr {
                    total += 1;
                    hits += usize::from(*g > h);
                }
            }
        });
    }
    let rate = hits as f64 / total as f64;
    let (lo, hi) = ((-h / 2.0f64).exp(), 5.0 * (-h / 2.0f64).exp());
    println!("GLR > {h}: {hits}/{total} = {rate:.4}, closed form [{lo:.4}, {hi:.4}]");
    assert!(rate > lo * 0.6 && rate < hi, "rate {rate}");
    // The shipped threshold: exp(−h/2) per test, 5 change times, 7 surfaces + 21
    // pairs (χ²(4) tail (1 + h/2) exp(−h/2)), every sample of 100 runs × 5000.
    let h0 = FdiConfig::for_airframe(&af).glr_threshold;
    let per_sample = 5.0 * (7.0 * (-h0 / 2.0).exp() + 21.0 * (1.0 + h0 / 2.0) * (-h0 / 2.0).exp());
    // Not small enough by itself over 100 × 5000 samples (a loose bound: the sliding
    // windows overlap): the declaration also needs the gate and `confirm` samples.
    println!("shipped threshold {h0}: Bonferroni bound on the alarm rate of the GLR alone {per_sample:.2e} per sample");
    assert!(per_sample < 1e-5);
}

#[test]
fn never_more_than_max_declared_and_offsets_within_the_limits() {
    // Three surfaces lost at once, on open-loop data with a rich excitation: the
    // detector declares some of them (the data are clear), but never more than
    // MAX_DECLARED at once, and every offset estimate stays within its surface's limits
    // (plus the margin): an implausible multiple failure is not allowed to cascade.
    let af = Airframe::admire();
    let cfg = open_loop_cfg(&af);
    let r = noise_cov(&af, &cfg);
    let mut fdi = Fdi::new(&af, cfg);
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let phi = [1.0, 0.0, 1.0, 0.0, 1.0, 0.0, 1.0];
    let mut most = 0;
    drive(&af, &mut fdi, &phi, &r, 3000, &mut rng, |f, _| {
        let n = f.declared().iter().filter(|&&d| d).count();
        most = most.max(n);
        assert!(n <= MAX_DECLARED, "{n} surfaces declared at once");
        for (i, s) in af.surfaces.iter().enumerate() {
            let c = f.offset(i);
            assert!(c >= s.min - OFFSET_MARGIN && c <= s.max + OFFSET_MARGIN, "offset {c} of surface {i}");
        }
    });
    assert!(most >= 1, "nothing declared: a weak test");
}

/// Open-loop data as in `drive` (u uniform in ±3 deg, ideal actuators; the effectiveness
/// 1 until sample `onset`, `phi` from then on: `fault` = (phi, onset)), with every sample's filter update (`measure`) and bank update (`finish`) visible to `each`: it gets
/// the estimator between the two, and again after.
fn drive_split(
    af: &Airframe,
    fdis: &mut [Fdi],
    (phi, onset): (&[f64], usize),
    n: usize,
    seed: u64,
    mut between: impl FnMut(&Fdi, usize),
    mut after: impl FnMut(&[Fdi], usize),
) {
    let r = noise_cov(af, &fdis[0].cfg);
    let l = r.cholesky().unwrap().l();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let unit = Normal::new(0.0, 1.0).unwrap();
    let uni = rand_distr::Uniform::new(-3.0, 3.0).unwrap();
    let mut x = DVector::zeros(5);
    for f in fdis.iter_mut() {
        f.observe(&x);
    }
    for k in 0..n {
        let u = DVector::from_fn(7, |_, _| uni.sample(&mut rng));
        let h = DMatrix::from_fn(3, 7, |i, j| af.b[(i, j)] * u[j]);
        let clean = if k < onset { &h * DVector::from_element(7, 1.0) } else { &h * DVector::from_column_slice(phi) };
        let z = Vector3::new(unit.sample(&mut rng), unit.sample(&mut rng), unit.sample(&mut rng));
        let y = Vector3::new(clean[0], clean[1], clean[2]) + l * z;
        x = &af.a * &x + &af.bv * DVector::from_column_slice(y.as_slice());
        for f in fdis.iter_mut() {
            f.commanded(&u);
            f.measure(&x);
            between(f, k);
            f.finish();
        }
        after(fdis, k);
    }
}

#[test]
fn signature_bank_equals_the_one_candidate_at_a_time_reference() {
    // The bank (signature.rs: ρ of every candidate by one backward sweep, the offsets'
    // signatures formed from the three q columns, G replayed forward on a declaration)
    // against the forward recursion one candidate at a time (signature_reference.rs, all 2m
    // columns, G carried along), fed the same filter data at every sample: G's effectiveness
    // columns bit for bit (the same expressions in the same order), its offsets' to
    // rounding, the sums Σ ρᵀS⁻¹ρ and Σ ρᵀS⁻¹e to rounding (the sweep associates the
    // products Φ(k, τ) the other way). Through declarations (one surface lost at sample
    // 250; two others, one partly).
    let af = Airframe::admire();
    let cfg = open_loop_cfg(&af);
    let m = af.n_surfaces();
    let n = 2 * m + N_NUISANCE;
    let reference = std::cell::RefCell::new(signature_reference::Signatures::new(n, m, cfg.window, ONSET_STEP));
    let mut fdis = [Fdi::new(&af, cfg.clone())];
    let (mut compared, mut worst, mut worst_sums) = (0usize, 0.0f64, 0.0f64);
    let mut declared = 0;
    let mut g = vec![0.0; fdis[0].sig.g_len()];
    for (phi, seed) in [([1.0, 0.0, 1.0, 1.0, 1.0, 1.0, 1.0], 21), ([1.0, 1.0, 1.0, 1.0, 0.3, 1.0, 0.0], 22)] {
        fdis[0].restart();
        reference.borrow_mut().reset();
        drive_split(
            &af,
            &mut fdis,
            (&phi, 250),
            900,
            seed,
            |f, _| {
                if f.pending() {
                    reference.borrow_mut().push(&f.ws.h, &f.ws.k, &f.s_inv, &f.e, &f.b, &f.phi_before);
                }
            },
            |fs, _| {
                let f = &fs[0];
                let mut rf = reference.borrow_mut();
                if f.detections.len() > declared {
                    // A declaration resets the bank (after this sample's push).
                    declared = f.detections.len();
                    rf.reset();
                }
                assert_eq!(f.sig.count(), rf.count());
                for (s, slot) in rf.slots.iter().enumerate() {
                    assert_eq!(f.sig.has(s, 0), slot.active, "candidate {s}");
                    if !slot.active {
                        continue;
                    }
                    assert!(f.sig.has(s, slot.len) && !f.sig.has(s, slot.len + 1), "candidate {s}'s length");
                    let scale = slot.gram.amax().max(1.0);
                    f.sig.g_of(s, &mut g);
                    for r in 0..2 * m {
                        for c in 0..2 * m {
                            let (new, old) = (f.sig.gram(s, r, c), slot.gram[(r, c)]);
                            worst_sums = worst_sums.max((new - old).abs() / scale);
                        }
                        let (new, old) = (f.sig.rhs(s, r), slot.rhs[r]);
                        worst_sums = worst_sums.max((new - old).abs() / slot.rhs.amax().max(1.0));
                        for j in 0..n {
                            let (new, old) = (f.sig.g_entry(&g, j, r), slot.g[(j, r)]);
                            if r % 2 == 0 {
                                assert_eq!(new.to_bits(), old.to_bits(), "G({j}, {r}) at {s}");
                            }
                            worst = worst.max((new - old).abs() / slot.g.amax().max(1.0));
                        }
                    }
                    for i in 0..m {
                        assert_eq!(f.sig.phi0(s, i), slot.phi0[i]);
                    }
                    compared += 1;
                }
            },
        );
    }
    println!(
        "{compared} candidates compared, {declared} declarations; G's offset entries within {worst:.1e} relative, the sums within {worst_sums:.1e}"
    );
    assert!(declared >= 2, "the data should make the estimator declare: {declared}");
    assert!(compared > 50_000);
    assert!(worst < 1e-12, "G's offset entries off by {worst:e} relative");
    // Why 1e-11: both sides are the same products Φ(k, τ) of at most `window` = 50 factors
    // I − KH over n = 23 states, associated the other way; to first order each entry of ρ
    // then differs by about window · n · 2⁻⁵³ ≈ 1.3e-13 of the scale of H Φ (with the
    // filter's gain I − KH = P⁺P⁻¹ has its eigenvalues in (0, 1], so the factors do not
    // amplify it), the sums of products of ρ twice that. 1e-11 is some 40 times that bound; a wrong term (a q column's sum
    // off by 1e-7 relative) is far above it. No BLAS and no FMA on either side, so the
    // figure does not depend on the machine.
    assert!(worst_sums < 1e-11, "the sums off by {worst_sums:e} relative");
}

#[test]
fn pair_bound_holds_and_leaving_pairs_out_changes_nothing() {
    // Two estimators on the same data, one fitting every pair at every candidate (the
    // bank before the bound), one leaving out the candidates the bound rules out
    // (bound.rs): the same estimates bit for bit, GLRs and declarations, at every
    // sample. And at every candidate of the first, every free pair's fit there lies
    // within the bound. Data: one surface lost, two lost (a pair is the right answer),
    // a partial loss of two, and no fault.
    let af = Airframe::admire();
    let cfg = open_loop_cfg(&af);
    let m = af.n_surfaces();
    let min_len = (cfg.window / 5).max(1);
    let (mut checked, mut pruned, mut pairs_declared) = (0usize, 0usize, 0usize);
    let cases: [([f64; 7], u64); 4] = [
        ([1.0, 0.0, 1.0, 1.0, 1.0, 1.0, 1.0], 31),
        ([0.0, 1.0, 1.0, 1.0, 1.0, 0.0, 1.0], 32),
        ([1.0, 1.0, 0.5, 1.0, 1.0, 1.0, 0.4], 33),
        ([1.0; 7], 34),
    ];
    for (phi, seed) in cases {
        let mut every = Fdi::new(&af, cfg.clone());
        every.fit_every_pair = true;
        let mut fdis = [every, Fdi::new(&af, cfg.clone())];
        drive_split(
            &af,
            &mut fdis,
            (&phi, 250),
            700,
            seed,
            |_, _| {},
            |fs, _| {
                let (a, b) = (&fs[0], &fs[1]);
                assert_eq!(a.p.as_slice(), b.p.as_slice());
                assert_eq!(a.cov.as_slice(), b.cov.as_slice());
                assert_eq!(a.glr, b.glr);
                assert_eq!(a.detections, b.detections);
                assert_eq!(a.best, b.best);
                if a.sig.count() < a.cfg.window {
                    return;
                }
                let free: Vec<usize> = (0..m).filter(|&i| !a.declared[i]).collect();
                let t = free.iter().map(|&i| a.glr[i]).fold(f64::NEG_INFINITY, f64::max) + a.cfg.pair_margin;
                for s in (0..a.sig.slots()).filter(|&s| a.sig.has(s, min_len)) {
                    let ub = a.pair_bound.ub[s];
                    pruned += usize::from(ub <= t);
                    for (x, &i) in free.iter().enumerate() {
                        for &j in &free[x + 1..] {
                            if let Some(f) = a.fit(&[i, j], std::iter::once(s)) {
                                assert!(f.glr <= ub, "pair ({i}, {j}) at {s}: GLR {} above the bound {ub}", f.glr);
                                checked += 1;
                            }
                        }
                    }
                }
            },
        );
        pairs_declared += fdis[0].detections.windows(2).filter(|w| w[0].sample == w[1].sample).count();
    }
    println!(
        "{checked} pair fits within their bound; {pruned} candidate-samples without pairs; {pairs_declared} pairs declared"
    );
    assert!(checked > 100_000 && pruned > 10_000);
    assert!(pairs_declared >= 1, "no pair declared: the comparison did not cover one");
}

#[test]
fn single_fits_equal_the_scalar_fit_to_the_bit() {
    // The one-surface fits of all candidates at once (single.rs, baseline and dispatched
    // builds) against the scalar fit, candidate by candidate: the same fits exist and their
    // GLRs are the same to the bit, and the detector's choice is the scalar scan's. The data
    // put the effectiveness on both bounds (a lost surface fitted below 0, a healthy one
    // above 1 + ρ) and declare, so both branches of the box and the declared-surface
    // bookkeeping are covered.
    let af = Airframe::admire();
    let cfg = open_loop_cfg(&af);
    let m = af.n_surfaces();
    let (mut compared, mut at_zero, mut at_top, mut missing, mut declared) = (0usize, 0usize, 0usize, 0usize, 0usize);
    // (effectiveness after the onset, seed, declarations allowed): the undeclared lost surface
    // keeps being fitted around 0.
    let cases: [([f64; 7], u64, bool); 4] = [
        ([1.0, 0.0, 1.0, 1.0, 1.0, 1.0, 1.0], 41, true),
        ([1.0, 1.0, 1.0, 1.0, 0.3, 1.0, 0.0], 42, true),
        ([1.0, 1.0, 0.0, 1.0, 1.0, 1.0, 1.0], 43, false),
        ([1.0; 7], 44, true),
    ];
    for (phi, seed, declare) in cases {
        let mut c = cfg.clone();
        if !declare {
            c.fault_eff = -10.0;
        }
        let mut fdis = [Fdi::new(&af, c)];
        let mut fits = [SingleFits::new(fdis[0].sig.slots()), SingleFits::new(fdis[0].sig.slots())];
        drive_split(
            &af,
            &mut fdis,
            (&phi, 250),
            700,
            seed,
            |_, _| {},
            |fs, _| {
                let f = &fs[0];
                let min_len = f.min_len();
                for i in (0..m).filter(|&i| !f.declared[i]) {
                    fits[0].compute_body(&f.sig, i, min_len, 1.0 + f.rho);
                    fits[1].compute(&f.sig, i, min_len, 1.0 + f.rho);
                    let mut scan: Option<(usize, f64)> = None;
                    for s in 0..f.sig.slots() {
                        let scalar = if f.sig.has(s, min_len) {
                            let (phi0, n, g) = f.normal_equations(&[i], s);
                            f.fit_constrained(&[i], &phi0, &n, &g, false).map(|v| (v, phi0[0]))
                        } else {
                            None
                        };
                        for v in &fits {
                            assert_eq!(v.ok[s], scalar.is_some(), "surface {i}, candidate {s}");
                        }
                        missing += usize::from(f.sig.has(s, min_len) && scalar.is_none());
                        let Some((sf, phi0)) = scalar else { continue };
                        for v in &fits {
                            assert_eq!(v.glr[s].to_bits(), sf.glr.to_bits(), "surface {i}, candidate {s}");
                        }
                        let eff = phi0 + sf.coef[0];
                        at_zero += usize::from(sf.coef[0] != sf.coef_free[0] && eff == 0.0);
                        at_top += usize::from(sf.coef[0] != sf.coef_free[0] && eff == 1.0 + f.rho);
                        if scan.is_none_or(|b| sf.glr > b.1) {
                            scan = Some((s, sf.glr));
                        }
                        compared += 1;
                    }
                    for v in &fits {
                        assert_eq!(v.best(), scan.map(|b| b.0), "surface {i}: the chosen candidate");
                    }
                }
            },
        );
        declared += fdis[0].detections.len();
    }
    println!(
        "{compared} fits compared ({at_zero} at effectiveness 0, {at_top} at 1 + ρ, {missing} without a fit); {declared} declarations"
    );
    assert!(compared > 200_000, "{compared}");
    assert!(at_zero > 1_000 && at_top > 1_000, "both bounds: {at_zero}, {at_top}");
    assert!(declared >= 2, "{declared}");
}

#[test]
fn bank_builds_agree_to_the_bit() {
    // The bank's kernels in the build the CPU dispatches to (AVX2 where it has it) against
    // the baseline build, fed the same filter data at every sample: Σ ρᵀS⁻¹ρ, Σ ρᵀS⁻¹e, G
    // and the pairs' bound bit for bit (no FMA: the same IEEE operations in the same order).
    // The padding slots are never followed. Through declarations (one surface lost).
    let af = Airframe::admire();
    let cfg = open_loop_cfg(&af);
    let m = af.n_surfaces();
    let n = 2 * m + N_NUISANCE;
    let baseline = std::cell::RefCell::new(Signatures::new(n, &af.b, cfg.window, ONSET_STEP));
    let mut fdis = [Fdi::new(&af, cfg.clone())];
    let ns = fdis[0].sig.slots();
    let ring = cfg.window.div_ceil(ONSET_STEP) + 1;
    let (mut bounds, mut bounds_base) = (PairBound::new(m + 3, ns), PairBound::new(m + 3, ns));
    let cols: Vec<usize> = (0..m + 3).collect();
    let (mut compared, mut declared) = (0usize, 0usize);
    let (mut g, mut g_base) = (vec![0.0; fdis[0].sig.g_len()], vec![0.0; baseline.borrow().g_len()]);
    drive_split(
        &af,
        &mut fdis,
        (&[1.0, 1.0, 0.0, 1.0, 1.0, 1.0, 1.0], 250),
        700,
        51,
        |f, _| {
            if f.pending() {
                baseline.borrow_mut().push_body(&f.ws.h, &f.ws.k, &f.s_inv, &f.e, &f.phi_before);
            }
        },
        |fs, _| {
            let f = &fs[0];
            let mut base = baseline.borrow_mut();
            if f.detections.len() > declared {
                declared = f.detections.len();
                base.reset();
            }
            let (gram, rhs, _) = f.sig.sums();
            let (gram_b, rhs_b, _) = base.sums();
            assert!(gram.iter().zip(gram_b).all(|(a, b)| a.to_bits() == b.to_bits()), "Σ ρᵀS⁻¹ρ");
            assert!(rhs.iter().zip(rhs_b).all(|(a, b)| a.to_bits() == b.to_bits()), "Σ ρᵀS⁻¹e");
            for s in 0..ns {
                f.sig.g_of(s, &mut g);
                base.g_of(s, &mut g_base);
                assert!(g.iter().zip(&g_base).all(|(a, b)| a.to_bits() == b.to_bits()), "G at {s}");
                assert_eq!(f.sig.has(s, 0), base.has(s, 0));
                assert!(s < ring || !f.sig.has(s, 0), "padding slot {s} followed");
            }
            bounds.compute(&f.sig, &cols);
            bounds_base.compute_body(&base, &cols);
            assert!(bounds.ub.iter().zip(&bounds_base.ub).all(|(a, b)| a.to_bits() == b.to_bits()), "the pairs' bound");
            compared += 1;
        },
    );
    println!("{compared} samples compared, {declared} declarations; {} slots ({ring} in the ring)", ns);
    assert!(compared == 700 && declared >= 1, "{compared}, {declared}");
    assert!(ns > ring, "the test should cover padding slots");
}

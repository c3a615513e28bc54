//! What the fuzz targets of issue 13 (fuzz/) found, each kept as a test that
//! fails on the code before its fix.

mod common;

use nalgebra::DVector;
use rftca::airframe::{ADMIRE_JSON, Airframe, AirframeError};
use rftca::allocation::lines::LineServer;
use rftca::allocation::{MAX_MAGNITUDE, Method, Request, RequestError};
use rftca::fmi::controller::ControllerModel;
use rftca::fmi::vars::rftca_controller as cv;
use rftca::fmi::{Check, Model};

/// max over θ ∈ {0, ±ρ eⱼ} of ‖B(θ)Wu − d‖², from B(θ) = B + Σ θⱼ Bⱼ (SPEC §1):
/// feasible points of the worst case, so a lower bound on λ (SPEC §3).
fn residual_lower_bound(af: &Airframe, req: &Request, u: &DVector<f64>) -> f64 {
    let wu = u.component_mul(&req.eff);
    let n = &af.b * &wu - &req.d_des;
    let mut lower = n.norm_squared();
    for bj in &af.b_unc {
        for theta in [-req.rho, req.rho] {
            lower = lower.max((&n + bj * &wu * theta).norm_squared());
        }
    }
    lower
}

/// Found by `allocate_lines`: with ρ = 3.8e180, ρ² overflowed and λ came out as
/// the nominal residual, 1.7e-29, though θ = ρ e₁ alone makes it infinite. Such a
/// ρ is now refused, on the line and in the request.
#[test]
fn a_rho_whose_square_overflows_is_refused() {
    let af = Airframe::admire();
    let line = r#"{"d_des":[11.824,1.689238194161586e-52,31.522],"method":"cgi","rho":3.7849013396939786e+180}"#;
    let answer: serde_json::Value = serde_json::from_str(&LineServer::new(&af).answer(Ok(line))).unwrap();
    let error = answer["error"].as_str().unwrap_or_else(|| panic!("answered {answer}"));
    assert!(error.contains("rho"), "{error}");
    for rho in [1.0001 * MAX_MAGNITUDE, 1e200, 3.78e180] {
        let req = Request { rho, ..Request::healthy(&af, DVector::from_row_slice(&[0.1, 0.2, 0.1])) };
        assert_eq!(req.validate(&af), Err(RequestError::Rho(rho)));
    }
}

/// At the largest ρ accepted, every method's λ is at least the residual at the
/// feasible points θ = 0 and θ = ±ρ eⱼ (computed here from B(θ) directly), and finite.
#[test]
fn at_the_largest_rho_lambda_is_a_finite_worst_case() {
    let af = Airframe::admire();
    for d in [[0.1, 0.2, 0.1], [11.824, 0.0, 31.522], [-0.3, 0.05, 0.0]] {
        for m in [Method::Rftca, Method::Pinv, Method::Cgi, Method::Wls, Method::Rlsca] {
            let req = Request { rho: MAX_MAGNITUDE, ..Request::healthy(&af, DVector::from_row_slice(&d)) };
            let out = m.build(&af).allocate(&af, &req).unwrap();
            let lower = residual_lower_bound(&af, &req, &out.u);
            assert!(out.lambda.is_finite(), "{m}: λ = {}", out.lambda);
            assert!(out.lambda >= lower * (1.0 - 1e-9), "{m}: λ = {} below {lower}", out.lambda);
        }
    }
}

/// The same bound on the airframe's default ρ (else every request without a ρ
/// would be refused) and on the controller FMU's `rho` parameter.
#[test]
fn airframe_and_fmu_refuse_the_same_rho() {
    let text = ADMIRE_JSON.replacen("\"rho\":0.1", "\"rho\":1e300", 1);
    assert_ne!(text, ADMIRE_JSON, "the shipped file sets rho");
    match Airframe::from_json(&text, "big-rho.json") {
        Err(AirframeError::Field { field, .. }) => assert_eq!(field, "uncertainty.rho"),
        other => panic!("accepted or the wrong error: {other:?}"),
    }
    let c = ControllerModel::new();
    assert!(matches!(c.check_real(cv::RHO, 1e300), Check::Reject(_)));
    assert_eq!(c.check_real(cv::RHO, MAX_MAGNITUDE), Check::Accept);
}

/// Found by `allocate_lines`: for d_des = [1e10, 0, 0], WLS's λ was 1.4e-9 (relative)
/// below the residual at θ = ±ρ eⱼ. The worst case treated G = ρ² Σ (BⱼWu)(BⱼWu)ᵀ as
/// negligible when s²_max ≤ 1e-15 ‖n‖², dropping the cross term 2 s ‖n‖ (up to 6e-8 of λ).
#[test]
fn a_huge_demand_keeps_the_cross_term_of_the_worst_case() {
    use nalgebra::{Matrix3, Vector3};
    use rftca::allocation::worst_case::max_over_gram;
    // One direction of size s along n: max_{‖z‖≤1} ‖n + s z‖² = (‖n‖ + s)² in closed form.
    let (nn, s) = (1e10, 100.0);
    let got = max_over_gram(&Matrix3::from_diagonal(&Vector3::new(s * s, 0.0, 0.0)), &Vector3::new(nn, 0.0, 0.0));
    let exact = (nn + s) * (nn + s);
    assert!((got - exact).abs() <= 1e-14 * exact, "{got} against (‖n‖ + s)² = {exact}");
    // The fuzzer's line, through the CLI's code.
    let af = Airframe::admire();
    let req = Request {
        eff: DVector::from_element(7, 1.0),
        ..Request::healthy(&af, DVector::from_row_slice(&[1e10, 0.0, 0.0]))
    };
    for m in [Method::Wls, Method::Pinv, Method::Rftca] {
        let out = m.build(&af).allocate(&af, &req).unwrap();
        let lower = residual_lower_bound(&af, &req, &out.u);
        assert!(out.lambda >= lower * (1.0 - 1e-12), "{m}: λ = {} below {lower}", out.lambda);
    }
}

/// Found by `allocate_lines`: `rftca-sdp` reported its λ variable, which the
/// interior-point method makes an upper bound on r²(u) only to its tolerance: at
/// ρ = 8 it was 1.8e-8 (relative) below the residual at a feasible θ. It now reports
/// r²(u) of the u it returns, as every other method does (the trait's contract),
/// checked against the dual of the worst case minimised by golden section on
/// nalgebra's eigendecomposition (tests/common).
#[test]
fn the_sdp_reports_the_worst_case_of_its_own_answer() {
    use nalgebra::{Matrix3, Vector3};
    use rand::{RngExt, SeedableRng};
    let af = Airframe::admire();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(13);
    let mut sdp = Method::RftcaSdp.build(&af);
    let mut worst: f64 = 0.0;
    for k in 0..20 {
        let d = DVector::from_fn(3, |_, _| rng.random_range(-30.0..30.0));
        let rho = if k % 2 == 0 { 8.0 } else { 0.1 };
        let req = Request { rho, ..Request::healthy(&af, d) };
        let out = sdp.allocate(&af, &req).unwrap();
        let wu = out.u.component_mul(&req.eff);
        let n = &af.b * &wu - &req.d_des;
        let mut g = Matrix3::zeros();
        for bj in &af.b_unc {
            let mj = bj * &wu;
            let mj = Vector3::new(mj[0], mj[1], mj[2]);
            g += mj * mj.transpose() * (rho * rho);
        }
        let r2 = common::dual_upper_bound(&g, &Vector3::new(n[0], n[1], n[2]));
        worst = worst.max((out.lambda - r2).abs() / r2);
    }
    assert!(worst <= 1e-11, "SDP λ differs from r²(u) by {worst:e} (relative)");
    // The fuzzer's request: λ was 657.1019452, below the residual 657.1019569 at θ = ±ρ eⱼ.
    let req = Request { rho: 8.086, ..Request::healthy(&af, DVector::from_row_slice(&[25.634, 1.7e-52, 6.2e-315])) };
    let out = sdp.allocate(&af, &req).unwrap();
    let lower = residual_lower_bound(&af, &req, &out.u);
    assert!(out.lambda >= lower * (1.0 - 1e-12), "λ = {} below {lower}", out.lambda);
}

//! Bad input anywhere gets a clear error or a defined degraded answer; nothing panics.

use nalgebra::DVector;
use proptest::prelude::*;
use rftca::airframe::{ADMIRE_JSON, Airframe};
use rftca::allocation::{Method, Request, RequestError, Status};
use std::io::Write;
use std::process::{Command, Stdio};

fn edited(edit: impl FnOnce(&mut serde_json::Value)) -> String {
    let mut v: serde_json::Value = serde_json::from_str(ADMIRE_JSON).unwrap();
    edit(&mut v);
    v.to_string()
}

fn load_err(text: &str) -> String {
    Airframe::from_json(text, "test.json").unwrap_err().to_string()
}

#[test]
fn airframe_errors_name_the_file_the_field_and_the_shape() {
    let e = load_err(&edited(|v| v["a"][2] = serde_json::json!([1.0, 2.0])));
    assert!(e.contains("test.json") && e.contains("`a`") && e.contains("row 3 has 2 entries, expected 5"), "{e}");
    let e = load_err(&edited(|v| v["b"].as_array_mut().unwrap().pop().map(|_| ()).unwrap()));
    assert!(e.contains("`b`") && e.contains("expected 3 rows, found 2"), "{e}");
    let e = load_err(&edited(|v| v["surfaces"][2]["min"] = serde_json::json!(40.0)));
    assert!(e.contains("surfaces[2] (roe)") && e.contains("below max"), "{e}");
    let e = load_err(&edited(|v| v["surfaces"][0]["rate"] = serde_json::json!(-1.0)));
    assert!(e.contains("rate -1 must be positive"), "{e}");
    let e = load_err(&edited(|v| v["uncertainty"]["rho"] = serde_json::json!(-0.1)));
    assert!(e.contains("uncertainty.rho"), "{e}");
    let e = load_err(&edited(|v| v["ts"] = serde_json::json!(0.0)));
    assert!(e.contains("`ts`"), "{e}");
    let e = load_err(&edited(|v| {
        v["uncertainty"]["structure"] = serde_json::json!({"explicit": [[[1.0, 2.0]]]});
    }));
    assert!(e.contains("uncertainty.structure.explicit[0]"), "{e}");
    let e = load_err(&edited(|v| v["controller"]["k"] = serde_json::json!([[1.0]])));
    assert!(e.contains("controller.k"), "{e}");
    // JSON has no NaN: the parser says where the file stops being valid.
    let e = load_err(&ADMIRE_JSON.replacen("0.9947", "NaN", 1));
    assert!(e.contains("not a valid airframe file") && e.contains("line"), "{e}");
    let e = Airframe::load(std::path::Path::new("/nonexistent/airframe.json")).unwrap_err().to_string();
    assert!(e.contains("/nonexistent/airframe.json") && e.contains("cannot read"), "{e}");
}

#[test]
fn explicit_uncertainty_structure_is_accepted() {
    let text = edited(|v| {
        let b = v["b"].clone();
        v["uncertainty"]["structure"] = serde_json::json!({"explicit": [b]});
    });
    let af = Airframe::from_json(&text, "x.json").unwrap();
    assert_eq!(af.b_unc.len(), 1);
    // One direction, B(Θ) = (1 + θ) B, |θ| ≤ ρ: the worst case is at θ = ±ρ, in closed form
    // ‖N‖² + 2ρ|(Bu)ᵀN| + ρ²‖Bu‖² with N = Bu − d.
    let mut a = Method::Rftca.build(&af);
    let req = Request::healthy(&af, DVector::from_vec(vec![1.0, 0.5, -0.2]));
    let out = a.allocate(&af, &req).unwrap();
    assert_eq!(out.status, Status::Optimal);
    let bu = &af.b * &out.u;
    let closed = (&bu - &req.d_des).norm_squared()
        + 2.0 * req.rho * bu.dot(&(&bu - &req.d_des)).abs()
        + (req.rho * bu.norm()).powi(2);
    assert!((out.lambda - closed).abs() < 1e-5 * (1.0 + closed), "{} vs {closed}", out.lambda);
}

#[test]
fn bad_requests_get_clear_errors() {
    let af = Airframe::admire();
    let good = Request::healthy(&af, DVector::from_vec(vec![1.0, 2.0, 3.0]));
    let mut cases: Vec<(Request, RequestError)> = Vec::new();
    let mut r = good.clone();
    r.d_des[1] = f64::NAN;
    cases.push((r, RequestError::NotFinite { field: "d_des", index: 1, value: f64::NAN }));
    let mut r = good.clone();
    r.eff[4] = 1.5;
    cases.push((r, RequestError::Effectiveness { index: 4, value: 1.5 }));
    let mut r = good.clone();
    r.eff[0] = -0.1;
    cases.push((r, RequestError::Effectiveness { index: 0, value: -0.1 }));
    let mut r = good.clone();
    r.d_des = DVector::from_vec(vec![1.0]);
    cases.push((r, RequestError::Length { field: "d_des", expected: 3, found: 1 }));
    let mut r = good.clone();
    r.rho = -1.0;
    cases.push((r, RequestError::Rho(-1.0)));
    let mut r = good.clone();
    r.u_prev = Some(DVector::from_element(7, f64::INFINITY));
    cases.push((r, RequestError::NotFinite { field: "u_prev", index: 0, value: f64::INFINITY }));
    for m in Method::ALL {
        let mut a = m.build(&af);
        for (req, expected) in &cases {
            let e = a.allocate(&af, req).unwrap_err();
            // NaN ≠ NaN: compare the messages.
            assert_eq!(e.to_string(), expected.to_string(), "{m}");
        }
    }
}

#[test]
fn all_surfaces_lost_gives_the_neutral_fallback() {
    let af = Airframe::admire();
    let mut req = Request::healthy(&af, DVector::from_vec(vec![5.0, 1.0, -1.0]));
    req.eff = DVector::zeros(7);
    for m in Method::ALL {
        let out = m.build(&af).allocate(&af, &req).unwrap();
        assert_eq!(out.status, Status::Fallback, "{m}");
        assert_eq!(out.u, af.u_neutral(), "{m}");
        assert!((out.lambda - req.d_des.norm_squared()).abs() < 1e-12, "{m}: λ = ‖d‖² when nothing acts");
    }
}

/// A value of magnitude 10^e with a random sign, e uniform: spans every scale.
fn log_uniform(max_exp: f64) -> impl Strategy<Value = f64> {
    (-3.0f64..max_exp, any::<bool>()).prop_map(|(e, neg)| if neg { -(10f64.powf(e)) } else { 10f64.powf(e) })
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]
    /// Extreme but finite requests: every method answers inside the bounds with a
    /// finite certificate, and a fallback is the bounded pseudo-inverse itself.
    #[test]
    fn extreme_requests_never_panic(
        d in proptest::collection::vec(log_uniform(100.0), 3),
        eff in proptest::collection::vec(prop_oneof![Just(0.0), Just(1.0), 0.0f64..1.0], 7),
        rho in prop_oneof![Just(0.0), 0.0f64..5.0],
        u_prev in proptest::option::of(proptest::collection::vec(-100.0f64..100.0, 7)),
    ) {
        let af = Airframe::admire();
        let req = Request { d_des: DVector::from_vec(d), eff: DVector::from_vec(eff), rho, u_prev: u_prev.map(DVector::from_vec) };
        let bounds = rftca::allocation::Bounds::new(&af, &req);
        let pinv = Method::Pinv.build(&af).allocate(&af, &req).unwrap();
        for m in Method::ALL {
            let out = m.build(&af).allocate(&af, &req).unwrap();
            prop_assert!(bounds.contains(&out.u, 1e-9), "{} left the bounds", m);
            prop_assert!(out.u.iter().all(|v| v.is_finite()));
            prop_assert!(out.lambda.is_finite() && out.lambda >= 0.0, "{}: λ = {}", m, out.lambda);
            if out.status == Status::Fallback && !bounds.all_lost() {
                prop_assert_eq!(&out.u, &pinv.u, "{} fell back to something else than the pseudo-inverse", m);
            }
        }
    }
}

#[test]
fn demands_beyond_the_representable_are_refused() {
    let af = Airframe::admire();
    let req = Request::healthy(&af, DVector::from_vec(vec![1e200, 5.0, -2.0]));
    for m in Method::ALL {
        let e = m.build(&af).allocate(&af, &req).unwrap_err();
        assert!(matches!(e, RequestError::Magnitude { field: "d_des", index: 0, .. }), "{m}: {e}");
    }
}

#[test]
fn cli_allocate_answers_every_line() {
    let mut child = Command::new(env!("CARGO_BIN_EXE_rftca"))
        .arg("allocate")
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    let lines = [
        r#"{"d_des":[10,5,-2]}"#,
        r#"not json"#,
        r#"{"d_des":[1,2]}"#,
        r#"{"d_des":[1,2,3],"eff":[1,1,1,1,1,1,2]}"#,
        r#"{"d_des":[1,2,3],"method":"magic"}"#,
        r#"{"d_des":[NaN,2,3]}"#,
        r#"{"d_des":[1,2,3],"typo":1}"#,
        r#"{"d_des":[10,5,-2],"eff":[1,1,1,0,1,1,0.8],"method":"rftca","rho":0.1,"u_prev":[0,0,0,0,0,0,0]}"#,
        r#"{"d_des":[1,2,3],"eff":[0,0,0,0,0,0,0],"method":"wls"}"#,
    ];
    {
        let mut stdin = child.stdin.take().unwrap();
        for l in lines {
            writeln!(stdin, "{l}").unwrap();
        }
        stdin.write_all(&[0xff, 0xfe, b'\n']).unwrap();
    }
    let out = child.wait_with_output().unwrap();
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    let replies: Vec<serde_json::Value> = text.lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    assert_eq!(replies.len(), lines.len() + 1, "one answer per line: {text}");
    let lambda = replies[0]["lambda"].as_f64().unwrap();
    // The CLI allocates with the default RFTCA, whose speed-weighted term (issue 9) raises λ
    // above the paper's λ* = 0.299106 (SPEC §3) by at most the measured 5.4 % (the policy
    // tests hold it to 6 %), and never below it (less SPEC's rounding, 5e-7).
    assert!((0.299106 - 5e-7..=0.299106 * 1.06).contains(&lambda), "λ = {lambda}");
    assert_eq!(replies[0]["status"], "optimal");
    for (i, needle) in [
        (1, "bad JSON"),
        (2, "d_des has 2 entries"),
        (3, "outside [0, 1]"),
        (4, "unknown method"),
        (5, "bad JSON"),
        (6, "unknown field"),
        (9, "UTF-8"),
    ] {
        let e = replies[i]["error"].as_str().unwrap_or_else(|| panic!("line {i}: {}", replies[i]));
        assert!(e.contains(needle), "line {i}: {e}");
    }
    // Rate limits from u_prev = 0: every surface within rate·Ts of zero.
    let u: Vec<f64> = replies[7]["u"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
    let af = Airframe::admire();
    for (i, s) in af.surfaces.iter().enumerate() {
        assert!(u[i].abs() <= s.rate * af.ts + 1e-9, "u[{i}] = {} beyond the rate window", u[i]);
    }
    assert_eq!(replies[8]["status"], "fallback");
}

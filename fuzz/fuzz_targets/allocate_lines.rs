//! `rftca allocate` lines (issue 13): arbitrary text, and request objects with
//! arbitrary numbers, through the CLI's own [`LineServer`] in one long-lived
//! server (warm starts carry over, as in one process). Every non-blank line
//! gets exactly one answer, on one line; it is `{"error": <non-empty text>}`,
//! or u has m entries inside its bounds (position limits ∩ rate window,
//! src/allocation/bounds.rs) and λ is finite and ≥ 0.

#![no_main]

use arbitrary::{Arbitrary, Unstructured};
use libfuzzer_sys::fuzz_target;
use nalgebra::DVector;
use rftca::airframe::Airframe;
use rftca::allocation::Request;
use rftca::allocation::bounds::Bounds;
use rftca::allocation::lines::LineServer;
use serde_json::{Value, json};
use std::sync::OnceLock;

#[derive(Arbitrary, Debug)]
enum Num {
    Any(f64),
    /// Near the surface limits and the usual moments, where the solvers branch.
    Small(i16),
    Big(i8),
}

impl Num {
    fn value(&self) -> f64 {
        match self {
            Num::Any(x) => *x,
            Num::Small(k) => f64::from(*k) / 1000.0,
            Num::Big(e) => 10f64.powi(i32::from(*e) * 3),
        }
    }
}

#[derive(Arbitrary, Debug)]
struct Req {
    d_des: Vec<Num>,
    eff: Option<Vec<Num>>,
    method: Option<u8>,
    rho: Option<Num>,
    u_prev: Option<Vec<Num>>,
    /// A key the protocol does not know.
    extra: bool,
}

const METHODS: [&str; 7] = ["rftca", "pinv", "cgi", "wls", "rlsca", "rftca-sdp", "nope"];

fn numbers(v: &[Num]) -> Value {
    // JSON has no NaN or ±∞: serde_json writes them as null, itself a refused entry.
    Value::Array(v.iter().take(12).map(|n| json!(n.value())).collect())
}

impl Req {
    fn line(&self) -> String {
        let mut o = serde_json::Map::new();
        o.insert("d_des".into(), numbers(&self.d_des));
        if let Some(e) = &self.eff {
            o.insert("eff".into(), numbers(e));
        }
        if let Some(m) = self.method {
            // rftca-sdp is the slow reference: rarely, so the fuzzer keeps its pace.
            let i = if m == 255 {
                5
            } else if m % 7 == 5 {
                0
            } else {
                (m % 7) as usize
            };
            o.insert("method".into(), json!(METHODS[i]));
        }
        if let Some(r) = &self.rho {
            o.insert("rho".into(), json!(r.value()));
        }
        if let Some(u) = &self.u_prev {
            o.insert("u_prev".into(), numbers(u));
        }
        if self.extra {
            o.insert("speed".into(), json!(1));
        }
        Value::Object(o).to_string()
    }
}

fn airframe() -> &'static Airframe {
    static AF: OnceLock<Airframe> = OnceLock::new();
    AF.get_or_init(Airframe::admire)
}

/// The request the line asks for, when it is one the allocator must serve.
fn request(af: &Airframe, line: &str) -> Option<Request> {
    let v: Value = serde_json::from_str(line).ok()?;
    let vec = |k: &str| -> Option<DVector<f64>> {
        let a = v.get(k)?.as_array()?;
        Some(DVector::from_iterator(a.len(), a.iter().map(|x| x.as_f64().unwrap_or(f64::NAN))))
    };
    Some(Request {
        d_des: vec("d_des")?,
        eff: vec("eff").unwrap_or_else(|| DVector::from_element(af.n_surfaces(), 1.0)),
        rho: v.get("rho").and_then(Value::as_f64).unwrap_or(af.rho),
        u_prev: vec("u_prev"),
    })
}

fn check_answer(af: &Airframe, line: &str, answer: &str) {
    assert!(!answer.contains('\n'), "an answer spans lines: {answer:?}");
    let v: Value = serde_json::from_str(answer).unwrap_or_else(|e| panic!("answer is not JSON ({e}): {answer}"));
    if let Some(e) = v.get("error") {
        assert!(e.as_str().is_some_and(|s| !s.is_empty()), "empty error for {line:?}");
        assert_eq!(v.as_object().map(|o| o.len()), Some(1));
        return;
    }
    let u: Vec<f64> = v["u"].as_array().expect("u").iter().map(|x| x.as_f64().expect("u entry is a number")).collect();
    let lambda = v["lambda"].as_f64().unwrap_or_else(|| panic!("λ is not a finite number: {answer}"));
    assert!(lambda.is_finite() && lambda >= 0.0, "λ = {lambda} for {line:?}");
    assert_eq!(u.len(), af.n_surfaces());
    let req = request(af, line).expect("a served line is a request");
    req.validate(af).expect("a served request is valid");
    let b = Bounds::new(af, &req);
    for (i, &ui) in u.iter().enumerate() {
        let tol = 1e-9 * (1.0 + b.lo[i].abs().max(b.hi[i].abs()));
        assert!(
            b.lo[i] - tol <= ui && ui <= b.hi[i] + tol,
            "u[{i}] = {ui} outside [{}, {}] for {line:?}",
            b.lo[i],
            b.hi[i]
        );
        assert!(af.surfaces[i].min <= ui && ui <= af.surfaces[i].max, "u[{i}] = {ui} beyond the position limits");
    }
    // λ is the worst case over ‖θ‖ ≤ ρ (SPEC §3): at least the residual at θ = 0
    // and at each θ = ±ρ eⱼ, computed here directly from B(θ) = B + Σ θⱼ Bⱼ.
    let wu = DVector::from_iterator(u.len(), u.iter().zip(req.eff.iter()).map(|(u, f)| u * f));
    let n = &af.b * &wu - &req.d_des;
    let mut lower = n.norm_squared();
    for bj in &af.b_unc {
        let mj = bj * &wu;
        let r2 = n.norm_squared() + req.rho * req.rho * mj.norm_squared() + 2.0 * req.rho * n.dot(&mj).abs();
        lower = lower.max(r2);
    }
    // Every method reports r²(u) of its own u (rftca-sdp too, since finding 3 of issue 13).
    let tol = 1e-9;
    assert!(
        lambda >= lower * (1.0 - tol) - 1e-12,
        "λ = {lambda} below the residual {lower} at a θ with ‖θ‖ ≤ ρ for {line:?}"
    );
}

fuzz_target!(|data: &[u8]| {
    let af = airframe();
    let mut server = LineServer::new(af);
    let Some((&mode, rest)) = data.split_first() else { return };
    let lines: Vec<Vec<u8>> = if mode % 2 == 0 {
        // Arbitrary bytes, split as the CLI splits stdin.
        rest.split(|&c| c == b'\n').map(<[u8]>::to_vec).collect()
    } else {
        let mut u = Unstructured::new(rest);
        let Ok(reqs) = Vec::<Req>::arbitrary(&mut u) else { return };
        reqs.iter().take(16).map(|r| r.line().into_bytes()).collect()
    };
    for raw in lines.iter().take(32) {
        if LineServer::is_blank(raw) {
            continue;
        }
        let text = std::str::from_utf8(raw);
        let answer = server.answer(text);
        check_answer(af, text.unwrap_or(""), &answer);
    }
});

//! Airframe files (issue 13): arbitrary JSON, and the shipped ADMIRE file with
//! arbitrary edits, through `Airframe::from_json`. Either the error names the
//! field (or, for a parse error, the line and column), or the airframe passes
//! its own checks: its dimensions agree, its limits are ordered, and it
//! writes out a file that loads back to the same airframe (src/airframe.rs).

#![no_main]

use arbitrary::{Arbitrary, Unstructured};
use libfuzzer_sys::fuzz_target;
use nalgebra::DVector;
use rftca::airframe::{ADMIRE_JSON, Airframe, AirframeError};
use rftca::allocation::{Method, Request};
use serde_json::Value;

/// The fields `from_file` checks, as its errors name them.
const FIELDS: [&str; 12] =
    ["ts", "states", "outputs", "a", "bd", "bv", "b", "c", "surfaces", "uncertainty.", "controller.", "surfaces["];

#[derive(Arbitrary, Debug)]
enum Leaf {
    Null,
    Bool(bool),
    Float(f64),
    Int(i64),
    Str(String),
    EmptyArray,
    EmptyObject,
    /// The number as a JSON literal beyond f64 (1e400) or a bare NaN.
    Raw(u8),
}

#[derive(Arbitrary, Debug)]
enum Edit {
    /// Replace the value at the path (indices into objects and arrays, modulo their size).
    Set(Vec<u16>, Leaf),
    /// Remove the object key or array entry at the path.
    Remove(Vec<u16>),
    /// Duplicate an array entry at the path (a row or a surface too many).
    Duplicate(Vec<u16>),
}

fn leaf(l: &Leaf) -> Value {
    match l {
        Leaf::Null => Value::Null,
        Leaf::Bool(b) => Value::Bool(*b),
        Leaf::Float(x) => serde_json::Number::from_f64(*x).map_or(Value::Null, Value::Number),
        Leaf::Int(i) => Value::from(*i),
        Leaf::Str(s) => Value::String(s.clone()),
        Leaf::EmptyArray => Value::Array(vec![]),
        Leaf::EmptyObject => Value::Object(Default::default()),
        Leaf::Raw(_) => Value::String("\u{0}RAW".into()),
    }
}

/// The parent container of the path and the index of its last step within it.
fn walk<'v>(v: &'v mut Value, path: &[u16]) -> Option<(&'v mut Value, usize)> {
    let (&last, init) = path.split_last()?;
    let mut cur = v;
    for &step in init {
        cur = match cur {
            Value::Array(a) if !a.is_empty() => {
                let n = a.len();
                &mut a[step as usize % n]
            }
            Value::Object(o) if !o.is_empty() => {
                let n = o.len();
                o.values_mut().nth(step as usize % n)?
            }
            _ => return None,
        };
    }
    Some((cur, last as usize))
}

fn apply(v: &mut Value, e: &Edit) {
    match e {
        Edit::Set(path, l) => {
            if let Some((parent, i)) = walk(v, path) {
                match parent {
                    Value::Array(a) if !a.is_empty() => {
                        let n = a.len();
                        a[i % n] = leaf(l);
                    }
                    Value::Object(o) if !o.is_empty() => {
                        let n = o.len();
                        if let Some(x) = o.values_mut().nth(i % n) {
                            *x = leaf(l);
                        }
                    }
                    _ => {}
                }
            }
        }
        Edit::Remove(path) => {
            if let Some((parent, i)) = walk(v, path) {
                match parent {
                    Value::Array(a) if !a.is_empty() => {
                        let n = a.len();
                        a.remove(i % n);
                    }
                    Value::Object(o) if !o.is_empty() => {
                        let n = o.len();
                        let key = o.keys().nth(i % n).cloned();
                        if let Some(k) = key {
                            o.shift_remove(&k);
                        }
                    }
                    _ => {}
                }
            }
        }
        Edit::Duplicate(path) => {
            if let Some((Value::Array(a), i)) = walk(v, path)
                && !a.is_empty()
            {
                let n = a.len();
                let x = a[i % n].clone();
                a.insert(i % n, x);
            }
        }
    }
}

fn check(text: &str) {
    match Airframe::from_json(text, "fuzz.json") {
        Err(AirframeError::Field { file, field, msg }) => {
            assert_eq!(file, "fuzz.json");
            assert!(FIELDS.iter().any(|f| field == *f || field.starts_with(f)), "unnamed field {field:?}: {msg}");
            assert!(!msg.is_empty(), "field {field} refused without a reason");
        }
        Err(AirframeError::Parse { file, source }) => {
            assert_eq!(file, "fuzz.json");
            // serde_json locates every error; a data error names the field or type expected.
            assert!(source.line() >= 1, "parse error without a position: {source}");
        }
        Err(AirframeError::Io { .. }) => panic!("from_json reads no file"),
        Ok(af) => {
            own_checks(&af);
            usable(&af);
        }
    }
}

/// An accepted airframe is one the allocators can serve: each method (but the
/// slow SDP reference) answers a healthy request with u inside the position limits.
fn usable(af: &Airframe) {
    if af.n_states() > 12 || af.n_surfaces() > 16 {
        return; // keeps the fuzzer's pace; the shapes are what matters
    }
    let d = DVector::from_row_slice(&[0.1, -0.05, 0.02]);
    for m in [Method::Rftca, Method::Pinv, Method::Cgi, Method::Wls, Method::Rlsca] {
        let out = m
            .build(af)
            .allocate(af, &Request::healthy(af, d.clone()))
            .unwrap_or_else(|e| panic!("{m}: a healthy request refused: {e}"));
        assert_eq!(out.u.len(), af.n_surfaces());
        for (u, s) in out.u.iter().zip(&af.surfaces) {
            let tol = 1e-9 * (1.0 + s.min.abs().max(s.max.abs()));
            assert!(s.min - tol <= *u && *u <= s.max + tol, "{m}: u = {u} outside [{}, {}]", s.min, s.max);
        }
    }
}

/// What the rest of the crate relies on (src/airframe.rs, SPEC §1).
fn own_checks(af: &Airframe) {
    let (n, m) = (af.n_states(), af.n_surfaces());
    assert!(af.ts.is_finite() && af.ts > 0.0);
    assert!(n >= 1 && m >= 1);
    assert_eq!(af.states.len(), n);
    assert_eq!((af.a.nrows(), af.a.ncols()), (n, n));
    assert_eq!(af.bd.nrows(), n);
    assert_eq!((af.bv.nrows(), af.bv.ncols()), (n, 3));
    assert_eq!((af.b.nrows(), af.b.ncols()), (3, m));
    assert_eq!((af.c.nrows(), af.c.ncols()), (3, n));
    assert_eq!(af.surfaces.len(), m);
    for s in &af.surfaces {
        assert!(s.min < s.max && s.rate > 0.0 && s.min <= s.neutral && s.neutral <= s.max);
        assert!(s.bandwidth.is_finite() && s.bandwidth > 0.0);
    }
    assert!(af.rho.is_finite() && af.rho >= 0.0);
    assert!(!af.b_unc.is_empty());
    for bi in &af.b_unc {
        assert_eq!((bi.nrows(), bi.ncols()), (3, m));
    }
    assert_eq!(af.k.is_some(), af.kref.is_some());
    if let Some(k) = &af.k {
        assert_eq!((k.nrows(), k.ncols()), (3, n));
    }
    let all = [&af.a, &af.bd, &af.bv, &af.b, &af.c];
    assert!(all.iter().all(|x| x.iter().all(|v| v.is_finite())));
    // Written out and read back: the same airframe (serde_json may move a float by an ulp).
    let again = Airframe::from_json(&af.to_file().to_json(), "again.json")
        .unwrap_or_else(|e| panic!("an accepted airframe does not load back: {e}"));
    let close = |x: &nalgebra::DMatrix<f64>, y: &nalgebra::DMatrix<f64>| {
        x.shape() == y.shape() && x.iter().zip(y.iter()).all(|(p, q)| (p - q).abs() <= 1e-15 * p.abs().max(q.abs()))
    };
    assert!(close(&af.a, &again.a) && close(&af.b, &again.b) && close(&af.bd, &again.bd));
    assert_eq!(af.b_unc.len(), again.b_unc.len());
    assert_eq!(af.surfaces.len(), again.surfaces.len());
    assert_eq!(af.k.is_some(), again.k.is_some());
}

fuzz_target!(|data: &[u8]| {
    let Some((&mode, rest)) = data.split_first() else { return };
    if mode % 2 == 0 {
        // Arbitrary text.
        if let Ok(text) = std::str::from_utf8(rest) {
            check(text);
        }
        return;
    }
    // The shipped file with arbitrary edits: reaches the field checks far more often.
    let mut u = Unstructured::new(rest);
    let Ok(edits) = Vec::<Edit>::arbitrary(&mut u) else { return };
    let mut v: Value = serde_json::from_str(ADMIRE_JSON).expect("the shipped file is JSON");
    for e in edits.iter().take(8) {
        apply(&mut v, e);
    }
    let mut text = serde_json::to_string(&v).expect("a Value serialises");
    let raw = edits.iter().find_map(|e| match e {
        Edit::Set(_, Leaf::Raw(r)) => Some(*r),
        _ => None,
    });
    if let Some(r) = raw {
        let lit = ["1e400", "-1e400", "NaN", "Infinity", "1e-400", "18446744073709551616"][r as usize % 6];
        text = text.replace("\"\\u0000RAW\"", lit);
    }
    check(&text);
});

//! The FMI 2.0 C API of both models (issue 13): random sequences of calls with
//! random arguments on up to four interleaved instances of `rftca_controller`
//! and `admire_plant` (fmu-src/src/lib.rs over src/fmi/): value references out
//! of range, NULL where the standard allows it (and where it does not), NaN and
//! ±∞, every step size and communication point, Reset, Terminate and
//! FreeInstance at any point.
//!
//! A shadow of the FMI 2.0 Co-Simulation state machine (FMI 2.0 §4.2.4) and of
//! every input and parameter the harness set asserts:
//! - a call illegal in the current state returns fmi2Error and changes nothing;
//! - every status is one the standard allows for that call in that state, and
//!   fmi2Fatal never occurs (it would be a contained panic);
//! - a refused call (fmi2Error) changes nothing: all values, the time and the
//!   last step status read the same before and after, and a refused set leaves
//!   the variable as it was (checked at the next read);
//! - an accepted step advances the time by the step size;
//! - every message reaches the logger of its own instance with a valid status,
//!   a known category and a format string without conversions.
//!
//! No panic crosses the ABI (it would abort the fuzzer), and every instance is
//! freed at the end of each input, so LeakSanitizer reports any leak.

#![no_main]
#![feature(c_variadic)]

use arbitrary::{Arbitrary, Unstructured};
use libfuzzer_sys::fuzz_target;
use rftca::fmi::{Causality, ModelInfo, Start, VarType, Variability, Variable, models};
use rftca_fmu::*;
use std::cell::Cell;
use std::ffi::{CStr, c_char, c_int, c_uint, c_void};

type LoggerFn = unsafe extern "C" fn(*mut c_void, *const c_char, c_int, *const c_char, *const c_char, ...);

/// `fmi2CallbackFunctions` (FMI 2.0 §2.1.5), laid out as the standard's header.
#[repr(C)]
struct Callbacks {
    logger: Option<LoggerFn>,
    allocate_memory: Option<unsafe extern "C" fn(usize, usize) -> *mut c_void>,
    free_memory: Option<unsafe extern "C" fn(*mut c_void)>,
    step_finished: Option<unsafe extern "C" fn(*mut c_void, c_int)>,
    component_environment: *mut c_void,
}

/// The component environment of one instance: what its logger received.
struct Env {
    name: String,
    messages: Cell<u64>,
}

const CATEGORIES: [&str; 5] = ["logStatusWarning", "logStatusError", "logStatusFatal", "logEvents", "logAll"];

unsafe extern "C" fn logger(
    env: *mut c_void,
    name: *const c_char,
    status: c_int,
    category: *const c_char,
    message: *const c_char,
    _args: ...
) {
    assert!(!env.is_null() && !name.is_null() && !category.is_null() && !message.is_null());
    // SAFETY: the environment is the Env this harness passed to fmi2Instantiate,
    // alive until after fmi2FreeInstance; the strings are NUL-terminated by the FMU.
    let (env, name, category, message) =
        unsafe { (&*(env as *const Env), CStr::from_ptr(name), CStr::from_ptr(category), CStr::from_ptr(message)) };
    assert_eq!(name.to_string_lossy(), env.name, "a message reached another instance's logger");
    assert!((FMI2_OK..=FMI2_ERROR).contains(&status), "logged status {status}");
    let category = category.to_str().expect("category is UTF-8");
    assert!(CATEGORIES.contains(&category), "unknown category {category}");
    // The message is a printf format: every '%' must be escaped as "%%".
    let bytes = message.to_bytes();
    let mut i = 0;
    while i < bytes.len() {
        if bytes[i] == b'%' {
            assert_eq!(bytes.get(i + 1), Some(&b'%'), "unescaped % in {message:?}");
            i += 1;
        }
        i += 1;
    }
    env.messages.set(env.messages.get() + 1);
}

/// Real arguments: finite, small, and the IEEE specials.
#[derive(Arbitrary, Debug, Clone, Copy)]
enum F {
    Any(f64),
    Milli(i16),
    /// k/8 in [−1, 2]: effectiveness in and out of [0, 1].
    Eighth(i8),
    Nan,
    Inf,
    NegInf,
}

impl F {
    fn v(self) -> f64 {
        match self {
            F::Any(x) => x,
            F::Milli(k) => f64::from(k) / 1000.0,
            F::Eighth(k) => f64::from(k % 17 - 8) / 8.0 + 0.5,
            F::Nan => f64::NAN,
            F::Inf => f64::INFINITY,
            F::NegInf => f64::NEG_INFINITY,
        }
    }
}

/// A value reference: one of the model's variables of that type, or any number.
#[derive(Arbitrary, Debug, Clone, Copy)]
enum Vr {
    Var(u8),
    Raw(u32),
}

#[derive(Arbitrary, Debug, Clone, Copy)]
enum Point {
    /// The FMU's current time.
    Now,
    /// Off by k·1e-12 s.
    Near(i8),
    Any(F),
}

#[derive(Arbitrary, Debug, Clone, Copy)]
enum Size {
    Samples(u8),
    /// k samples off by j·1e-9 s.
    Off(u8, i16),
    Huge(u32),
    Any(F),
}

/// Which array argument is NULL.
#[derive(Arbitrary, Debug, Clone, Copy, PartialEq)]
enum Null {
    Neither,
    Vr,
    Values,
    Both,
}

#[derive(Arbitrary, Debug)]
enum Op {
    Instantiate {
        slot: u8,
        model: u8,
        callbacks: u8,
        logging: bool,
        name: bool,
    },
    Free(u8),
    Setup {
        slot: u8,
        start: F,
    },
    Enter(u8),
    Exit(u8),
    Terminate(u8),
    Reset(u8),
    Step {
        slot: u8,
        t: Point,
        h: Size,
    },
    SetReal {
        slot: u8,
        vars: Vec<(Vr, F)>,
        null: Null,
    },
    SetInteger {
        slot: u8,
        vars: Vec<(Vr, i32)>,
        null: Null,
    },
    SetBoolean {
        slot: u8,
        vars: Vec<(Vr, i32)>,
        null: Null,
    },
    Get {
        slot: u8,
        ty: u8,
        vrs: Vec<Vr>,
        null: Null,
    },
    Strings {
        slot: u8,
        n: u8,
        set: bool,
    },
    Status {
        slot: u8,
        which: u8,
        kind: i8,
        null: bool,
    },
    DebugLogging {
        slot: u8,
        on: bool,
        cats: Vec<u8>,
        null: bool,
    },
    Unsupported {
        slot: u8,
        which: u8,
    },
    Cancel(u8),
    /// Every function with a NULL component.
    NullComponent,
    /// The legal path to stepComplete in one op (instantiate, setup at k ms,
    /// enter, exit), so that the fuzzer reaches the steps' code quickly.
    Boot {
        slot: u8,
        model: u8,
        start: i16,
    },
    /// A legal step of 1–4 samples at the FMU's time.
    Advance {
        slot: u8,
        n: u8,
    },
    /// One Gauss–Seidel exchange: the plant's outputs into a controller's
    /// inputs or the controller's u into a plant's, then legal steps of both.
    Couple {
        from: u8,
        to: u8,
    },
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum S {
    Instantiated,
    Init,
    Step,
    Terminated,
    Error,
}

impl S {
    /// fmi2Get* is allowed (FMI 2.0 CS: from initialisation mode on).
    fn readable(self) -> bool {
        self != S::Instantiated
    }
}

/// What the harness knows of one instance.
struct Slot {
    c: Fmi2Component,
    info: &'static ModelInfo,
    state: S,
    env: Box<Env>,
    /// Expected values of inputs and parameters, by type and value reference (None: unknown).
    reals: Vec<Option<f64>>,
    ints: Vec<Option<i32>>,
    bools: Vec<Option<bool>>,
    /// Expected communication time, once known.
    time: Option<f64>,
}

fn settable_kind(v: &Variable) -> bool {
    matches!(v.causality, Causality::Input | Causality::Parameter)
}

fn start_values(info: &'static ModelInfo) -> (Vec<Option<f64>>, Vec<Option<i32>>, Vec<Option<bool>>) {
    let mut r = vec![None; info.n_real];
    let mut i = vec![None; info.n_integer];
    let mut b = vec![None; info.n_boolean];
    for v in info.variables.iter().filter(|v| settable_kind(v)) {
        let k = v.vr as usize;
        match (v.ty, v.start) {
            (VarType::Real, Start::Real(x)) => r[k] = Some(x),
            (VarType::Real, _) => r[k] = Some(0.0),
            (VarType::Integer, Start::Integer(x)) => i[k] = Some(x),
            (VarType::Integer, _) => i[k] = Some(0),
            (VarType::Boolean, Start::Boolean(x)) => b[k] = Some(x),
            (VarType::Boolean, _) => b[k] = Some(false),
        }
    }
    (r, i, b)
}

/// May `v` be set in state `s`? (FMI 2.0 §4.2.4, the table of calls by causality and variability.)
fn may_set(v: &Variable, s: S) -> bool {
    match (v.causality, v.variability) {
        (Causality::Input, _) | (Causality::Parameter, Variability::Tunable) => {
            matches!(s, S::Instantiated | S::Init | S::Step)
        }
        (Causality::Parameter, Variability::Fixed) => matches!(s, S::Instantiated | S::Init),
        _ => false,
    }
}

fn same(a: f64, b: f64) -> bool {
    a == b || (a.is_nan() && b.is_nan())
}

fn vr_of(info: &ModelInfo, ty: VarType, sel: Vr) -> c_uint {
    match sel {
        Vr::Raw(x) => x,
        Vr::Var(i) => {
            let vs: Vec<&Variable> = info.variables.iter().filter(|v| v.ty == ty).collect();
            if vs.is_empty() { u32::from(i) } else { vs[i as usize % vs.len()].vr }
        }
    }
}

fn all_vrs(info: &ModelInfo, ty: VarType) -> Vec<c_uint> {
    info.variables.iter().filter(|v| v.ty == ty).map(|v| v.vr).collect()
}

/// Everything observable of an instance in a readable state.
#[derive(Debug, PartialEq)]
struct Snapshot {
    reals: Vec<u64>,
    ints: Vec<c_int>,
    bools: Vec<c_int>,
    time: u64,
    last_status: Fmi2Status,
}

fn snapshot(s: &Slot) -> Snapshot {
    let (rv, iv, bv) =
        (all_vrs(s.info, VarType::Real), all_vrs(s.info, VarType::Integer), all_vrs(s.info, VarType::Boolean));
    let mut reals = vec![0.0; rv.len()];
    let mut ints = vec![0; iv.len()];
    let mut bools = vec![0; bv.len()];
    let (mut time, mut last_status) = (0.0, -1);
    // SAFETY: a live instance and arrays of the stated lengths.
    unsafe {
        assert_eq!(fmi2GetReal(s.c, rv.as_ptr(), rv.len(), reals.as_mut_ptr()), FMI2_OK);
        assert_eq!(fmi2GetInteger(s.c, iv.as_ptr(), iv.len(), ints.as_mut_ptr()), FMI2_OK);
        assert_eq!(fmi2GetBoolean(s.c, bv.as_ptr(), bv.len(), bools.as_mut_ptr()), FMI2_OK);
        assert_eq!(fmi2GetRealStatus(s.c, 2, &mut time), FMI2_OK);
        assert_eq!(fmi2GetStatus(s.c, 0, &mut last_status), FMI2_OK);
    }
    // NaN payloads compare by bits; -0.0 and 0.0 are different writes.
    Snapshot { reals: reals.iter().map(|x| x.to_bits()).collect(), ints, bools, time: time.to_bits(), last_status }
}

/// Compare what the instance reports with what the harness set.
fn check_shadow(s: &mut Slot) {
    if !s.state.readable() {
        return;
    }
    let snap = snapshot(s);
    let rv = all_vrs(s.info, VarType::Real);
    for (k, &vr) in rv.iter().enumerate() {
        let got = f64::from_bits(snap.reals[k]);
        match s.reals[vr as usize] {
            Some(want) => assert!(same(got, want), "{}: real {vr} is {got}, was set to {want}", s.info.identifier),
            None => {
                if s.info.variable(VarType::Real, vr).is_some_and(settable_kind) {
                    s.reals[vr as usize] = Some(got);
                }
            }
        }
    }
    for (k, vr) in all_vrs(s.info, VarType::Integer).into_iter().enumerate() {
        if let Some(want) = s.ints[vr as usize] {
            assert_eq!(snap.ints[k], want, "{}: integer {vr}", s.info.identifier);
        } else if s.info.variable(VarType::Integer, vr).is_some_and(settable_kind) {
            s.ints[vr as usize] = Some(snap.ints[k]);
        }
    }
    for (k, vr) in all_vrs(s.info, VarType::Boolean).into_iter().enumerate() {
        if let Some(want) = s.bools[vr as usize] {
            assert_eq!(snap.bools[k] != 0, want, "{}: boolean {vr}", s.info.identifier);
        } else if s.info.variable(VarType::Boolean, vr).is_some_and(settable_kind) {
            s.bools[vr as usize] = Some(snap.bools[k] != 0);
        }
        assert!(snap.bools[k] == 0 || snap.bools[k] == 1, "fmi2Boolean is fmi2True or fmi2False");
    }
    let t = f64::from_bits(snap.time);
    if let Some(want) = s.time {
        assert!(same(t, want), "time {t}, expected {want}");
    }
    s.time = Some(t);
}

/// Sample time of both models (the ADMIRE airframe's Ts).
const TS: f64 = 0.01;
/// The harness keeps accepted steps short so that the fuzzer keeps its pace.
const MAX_FUZZ_SAMPLES: f64 = 64.0;

struct Harness {
    slots: [Option<Slot>; 4],
}

fn status_ok(s: Fmi2Status) {
    assert!((FMI2_OK..=FMI2_FATAL).contains(&s), "status {s} is not an fmi2Status");
    assert_ne!(s, FMI2_FATAL, "fmi2Fatal: a panic was contained");
}

impl Harness {
    /// Copy what one instance outputs into the other's inputs of the same name, then step both.
    fn couple(&mut self, from: usize, to: usize) {
        let (Some(a), Some(b)) = (self.slots[from].as_ref(), self.slots[to].as_ref()) else { return };
        if from == to || !a.state.readable() {
            return;
        }
        let pairs: Vec<(c_uint, c_uint)> = a
            .info
            .variables
            .iter()
            .filter(|v| v.ty == VarType::Real && v.causality == Causality::Output)
            .filter_map(|v| {
                b.info
                    .variables
                    .iter()
                    .find(|w| w.name == v.name && w.causality == Causality::Input)
                    .map(|w| (v.vr, w.vr))
            })
            .collect();
        let mut values = vec![0.0; pairs.len()];
        let out: Vec<c_uint> = pairs.iter().map(|p| p.0).collect();
        // SAFETY: a live instance, arrays of pairs.len() entries.
        assert_eq!(unsafe { fmi2GetReal(a.c, out.as_ptr(), out.len(), values.as_mut_ptr()) }, FMI2_OK);
        let vars = pairs.iter().zip(&values).map(|(p, x)| (Vr::Raw(p.1), F::Any(*x))).collect();
        self.op(&Op::SetReal { slot: to as u8, vars, null: Null::Neither });
        self.op(&Op::Advance { slot: from as u8, n: 0 });
        self.op(&Op::Advance { slot: to as u8, n: 0 });
    }

    fn instantiate(&mut self, slot: usize, model: u8, callbacks: u8, logging: bool, named: bool) {
        self.free(slot);
        let infos = models();
        let info = infos[model as usize % 2];
        let env = Box::new(Env { name: if named { "fuzz".into() } else { "unnamed".into() }, messages: Cell::new(0) });
        let cb = Callbacks {
            logger: if callbacks % 4 == 1 { None } else { Some(logger) },
            allocate_memory: None,
            free_memory: None,
            step_finished: None,
            component_environment: &*env as *const Env as *mut c_void,
        };
        let guid = std::ffi::CString::new(info.guid).expect("a GUID has no NUL");
        let bad_guid = c"{00000000-0000-0000-0000-000000000000}";
        let (fmu_type, guid_ptr, cb_ptr, expect_ok) = match callbacks % 8 {
            // A Model Exchange request, a wrong and a NULL GUID: refused with NULL.
            5 => (0, guid.as_ptr(), &cb as *const Callbacks, false),
            6 => (1, bad_guid.as_ptr(), &cb as *const Callbacks, false),
            7 => (1, std::ptr::null(), &cb as *const Callbacks, false),
            // NULL callbacks: tolerated, nothing is reported.
            3 => (1, guid.as_ptr(), std::ptr::null(), true),
            _ => (1, guid.as_ptr(), &cb as *const Callbacks, true),
        };
        let name = if named { c"fuzz".as_ptr() } else { std::ptr::null() };
        // SAFETY: valid strings or NULL; the callbacks live across the call (the FMU copies them).
        let c = unsafe {
            fmi2Instantiate(name, fmu_type, guid_ptr, std::ptr::null(), cb_ptr as *const _, 0, c_int::from(logging))
        };
        if !expect_ok {
            assert!(c.is_null(), "fmi2Instantiate accepted a bad request");
            return;
        }
        assert!(!c.is_null(), "fmi2Instantiate refused {}", info.identifier);
        let (reals, ints, bools) = start_values(info);
        self.slots[slot] = Some(Slot { c, info, state: S::Instantiated, env, reals, ints, bools, time: None });
    }

    fn free(&mut self, slot: usize) {
        if let Some(mut s) = self.slots[slot].take() {
            check_shadow(&mut s);
            // SAFETY: a live instance, freed once; its Env outlives the call.
            unsafe { fmi2FreeInstance(s.c) };
            drop(s.env);
        }
    }

    /// Run a call on a slot: snapshot before if readable; on fmi2Error with
    /// `refusal` true, assert nothing changed.
    fn call(&mut self, slot: usize, f: impl FnOnce(&mut Slot) -> (Fmi2Status, bool)) {
        let Some(s) = self.slots[slot].as_mut() else { return };
        let before = s.state.readable().then(|| snapshot(s));
        let state = s.state;
        let (status, refusal) = f(s);
        status_ok(status);
        if status == FMI2_ERROR && refusal {
            assert_eq!(s.state, state, "a refused call changed the state");
            if let Some(b) = before {
                assert_eq!(snapshot(s), b, "a refused call changed the instance");
            }
        }
        check_shadow(s);
    }

    fn op(&mut self, op: &Op) {
        let sl = |k: &u8| *k as usize % 4;
        match op {
            Op::Instantiate { slot, model, callbacks, logging, name } => {
                self.instantiate(sl(slot), *model, *callbacks, *logging, *name)
            }
            Op::Free(k) => self.free(sl(k)),
            Op::Setup { slot, start } => self.call(sl(slot), |s| {
                let t0 = start.v();
                // SAFETY: a live instance.
                let st = unsafe { fmi2SetupExperiment(s.c, 0, 0.0, t0, 0, 0.0) };
                if s.state == S::Instantiated && t0.is_finite() {
                    assert_eq!(st, FMI2_OK);
                    s.time = Some(t0);
                } else {
                    assert_eq!(st, FMI2_ERROR, "fmi2SetupExperiment({t0}) in {:?}", s.state);
                }
                (st, true)
            }),
            Op::Enter(k) => self.call(sl(k), |s| {
                // SAFETY: a live instance.
                let st = unsafe { fmi2EnterInitializationMode(s.c) };
                if s.state == S::Instantiated {
                    assert_eq!(st, FMI2_OK);
                    s.state = S::Init;
                    s.time.get_or_insert(0.0);
                } else {
                    assert_eq!(st, FMI2_ERROR);
                }
                (st, true)
            }),
            Op::Exit(k) => self.call(sl(k), |s| {
                // SAFETY: a live instance.
                let st = unsafe { fmi2ExitInitializationMode(s.c) };
                if s.state == S::Init {
                    match st {
                        FMI2_OK | FMI2_WARNING => s.state = S::Step,
                        FMI2_ERROR => s.state = S::Error,
                        _ => panic!("fmi2ExitInitializationMode returned {st}"),
                    }
                    (st, false)
                } else {
                    assert_eq!(st, FMI2_ERROR);
                    (st, true)
                }
            }),
            Op::Terminate(k) => self.call(sl(k), |s| {
                // SAFETY: a live instance.
                let st = unsafe { fmi2Terminate(s.c) };
                if s.state == S::Step {
                    assert_eq!(st, FMI2_OK);
                    s.state = S::Terminated;
                } else {
                    assert_eq!(st, FMI2_ERROR, "fmi2Terminate in {:?}", s.state);
                }
                (st, true)
            }),
            Op::Reset(k) => self.call(sl(k), |s| {
                // SAFETY: a live instance.
                let st = unsafe { fmi2Reset(s.c) };
                assert_eq!(st, FMI2_OK);
                s.state = S::Instantiated;
                (s.reals, s.ints, s.bools) = start_values(s.info);
                s.time = Some(0.0);
                (st, false)
            }),
            Op::Step { slot, t, h } => self.call(sl(slot), |s| step(s, *t, *h)),
            Op::SetReal { slot, vars, null } => self.call(sl(slot), |s| {
                let vrs: Vec<c_uint> = vars.iter().map(|(v, _)| vr_of(s.info, VarType::Real, *v)).collect();
                let vals: Vec<f64> = vars.iter().map(|(_, x)| x.v()).collect();
                set(
                    s,
                    VarType::Real,
                    &vrs,
                    &vals,
                    *null,
                    |c, p, n, q| unsafe { fmi2SetReal(c, p, n, q) },
                    |s, vr, x| s.reals[vr] = Some(x),
                    |s, vr| s.reals[vr] = None,
                )
            }),
            Op::SetInteger { slot, vars, null } => self.call(sl(slot), |s| {
                let vrs: Vec<c_uint> = vars.iter().map(|(v, _)| vr_of(s.info, VarType::Integer, *v)).collect();
                let vals: Vec<c_int> = vars.iter().map(|(_, x)| *x % 8).collect();
                set(
                    s,
                    VarType::Integer,
                    &vrs,
                    &vals,
                    *null,
                    |c, p, n, q| unsafe { fmi2SetInteger(c, p, n, q) },
                    |s, vr, x| s.ints[vr] = Some(x),
                    |s, vr| s.ints[vr] = None,
                )
            }),
            Op::SetBoolean { slot, vars, null } => self.call(sl(slot), |s| {
                let vrs: Vec<c_uint> = vars.iter().map(|(v, _)| vr_of(s.info, VarType::Boolean, *v)).collect();
                let vals: Vec<c_int> = vars.iter().map(|(_, x)| *x).collect();
                set(
                    s,
                    VarType::Boolean,
                    &vrs,
                    &vals,
                    *null,
                    |c, p, n, q| unsafe { fmi2SetBoolean(c, p, n, q) },
                    |s, vr, x| s.bools[vr] = Some(x != 0),
                    |s, vr| s.bools[vr] = None,
                )
            }),
            Op::Get { slot, ty, vrs, null } => self.call(sl(slot), |s| get(s, *ty, vrs, *null)),
            Op::Strings { slot, n, set } => self.call(sl(slot), |s| {
                let n = usize::from(*n % 3);
                let vrs = [0 as c_uint; 2];
                let mut out = [std::ptr::null::<c_char>(); 2];
                let strs = [c"x".as_ptr(); 2];
                // SAFETY: arrays of at least n entries.
                let st = unsafe {
                    if *set {
                        fmi2SetString(s.c, vrs.as_ptr(), n, strs.as_ptr())
                    } else {
                        fmi2GetString(s.c, vrs.as_ptr(), n, out.as_mut_ptr())
                    }
                };
                // No String variables: only the empty request succeeds.
                assert_eq!(st, if n == 0 { FMI2_OK } else { FMI2_ERROR });
                (st, true)
            }),
            Op::Status { slot, which, kind, null } => self.call(sl(slot), |s| status(s, *which, *kind, *null)),
            Op::DebugLogging { slot, on, cats, null } => self.call(sl(slot), |s| {
                let names: Vec<&CStr> = cats
                    .iter()
                    .take(6)
                    .map(|c| {
                        [c"logStatusWarning", c"logStatusError", c"logStatusFatal", c"logEvents", c"logAll", c"bogus"]
                            [*c as usize % 6]
                    })
                    .collect();
                let mut ptrs: Vec<*const c_char> = names.iter().map(|c| c.as_ptr()).collect();
                if *null && !ptrs.is_empty() {
                    ptrs[0] = std::ptr::null();
                }
                // SAFETY: an array of ptrs.len() strings or NULLs.
                let st = unsafe { fmi2SetDebugLogging(s.c, c_int::from(*on), ptrs.len(), ptrs.as_ptr()) };
                let want = if *null && !ptrs.is_empty() {
                    FMI2_ERROR
                } else if names.iter().any(|c| *c == c"bogus") {
                    FMI2_WARNING
                } else {
                    FMI2_OK
                };
                assert_eq!(st, want);
                (st, true)
            }),
            Op::Unsupported { slot, which } => self.call(sl(slot), |s| {
                let mut state: *mut c_void = std::ptr::null_mut();
                let mut size = 0usize;
                let mut buf = [0 as c_char; 8];
                let mut dv = [0.0f64; 2];
                let vr = [0 as c_uint; 2];
                let order = [1 as c_int; 2];
                // SAFETY: every pointer is valid for what the signatures describe.
                let st = unsafe {
                    match which % 9 {
                        0 => fmi2GetFMUstate(s.c, &mut state),
                        1 => fmi2SetFMUstate(s.c, state),
                        2 => fmi2FreeFMUstate(s.c, &mut state),
                        3 => fmi2SerializedFMUstateSize(s.c, state, &mut size),
                        4 => fmi2SerializeFMUstate(s.c, state, buf.as_mut_ptr(), buf.len()),
                        5 => fmi2DeSerializeFMUstate(s.c, buf.as_ptr(), buf.len(), &mut state),
                        6 => fmi2GetDirectionalDerivative(
                            s.c,
                            vr.as_ptr(),
                            1,
                            vr.as_ptr(),
                            1,
                            dv.as_ptr(),
                            dv.as_mut_ptr(),
                        ),
                        7 => fmi2SetRealInputDerivatives(s.c, vr.as_ptr(), 1, order.as_ptr(), dv.as_ptr()),
                        _ => fmi2GetRealOutputDerivatives(s.c, vr.as_ptr(), 1, order.as_ptr(), dv.as_mut_ptr()),
                    }
                };
                assert_eq!(st, FMI2_ERROR);
                assert!(state.is_null());
                (st, true)
            }),
            Op::Cancel(k) => self.call(sl(k), |s| {
                // SAFETY: a live instance. fmi2DoStep never returns fmi2Pending: nothing to cancel.
                let st = unsafe { fmi2CancelStep(s.c) };
                assert_eq!(st, FMI2_ERROR);
                (st, true)
            }),
            Op::NullComponent => null_component(),
            Op::Boot { slot, model, start } => {
                self.instantiate(sl(slot), *model, 0, false, true);
                self.op(&Op::Setup { slot: *slot, start: F::Milli(*start) });
                self.op(&Op::Enter(*slot));
                self.op(&Op::Exit(*slot));
            }
            Op::Advance { slot, n } => {
                self.op(&Op::Step { slot: *slot, t: Point::Now, h: Size::Samples(n % 4 + 1) });
            }
            Op::Couple { from, to } => self.couple(sl(from), sl(to)),
        }
    }
}

fn step(s: &mut Slot, t: Point, h: Size) -> (Fmi2Status, bool) {
    let now = s.time.unwrap_or(0.0);
    let t = match t {
        Point::Now => now,
        Point::Near(k) => now + f64::from(k) * 1e-12,
        Point::Any(f) => f.v(),
    };
    let h = match h {
        Size::Samples(k) => f64::from(k % 65) * TS,
        Size::Off(k, j) => f64::from(k % 65) * TS + f64::from(j) * 1e-9,
        Size::Huge(n) => f64::from(n) * TS,
        Size::Any(f) => f.v(),
    };
    let n = h / TS;
    // A long step that the FMU would accept: skip it, the fuzzer's time is better spent elsewhere.
    if n.is_finite() && n.round() > MAX_FUZZ_SAMPLES && n.round() <= 1e6 && (n - n.round()).abs() < 1e-5 {
        return (FMI2_OK, false);
    }
    let before = s.state;
    // SAFETY: a live instance.
    let st = unsafe { fmi2DoStep(s.c, t, h, 1) };
    // Clearly valid: in stepComplete, at the FMU's time, a whole positive number of samples.
    let whole = n.is_finite() && n.round() >= 1.0 && (n - n.round()).abs() < 1e-7;
    let at_now = (t - now).abs() <= 1e-10 * (1.0 + now.abs());
    // Clearly invalid: off the sample grid or the FMU's time by far more than any tolerance.
    let off_grid = !n.is_finite() || n.round() < 1.0 || (n - n.round()).abs() > 1e-5 || n.round() > 1e6;
    let off_time = !t.is_finite() || (t - now).abs() > 1e-8 * (1.0 + now.abs()) + 1e-5 * TS;
    if before != S::Step || off_grid || off_time {
        assert_eq!(st, FMI2_ERROR, "fmi2DoStep({t}, {h}) in {before:?} at {now} accepted");
        return (st, true);
    }
    match st {
        FMI2_OK | FMI2_WARNING => {
            let mut t1 = f64::NAN;
            // SAFETY: a live instance.
            assert_eq!(unsafe { fmi2GetRealStatus(s.c, 2, &mut t1) }, FMI2_OK);
            assert!((t1 - (t + h)).abs() <= 1e-8 * (1.0 + t1.abs()) + 1e-5 * TS, "time {t1} after a step {t} + {h}");
            s.time = Some(t1);
            (st, false)
        }
        FMI2_ERROR if whole && at_now => {
            // A model error: the instance is in the error state.
            s.state = S::Error;
            (st, false)
        }
        // Within a tolerance of the grid and of the time: a refusal must change nothing.
        FMI2_ERROR => (st, true),
        _ => panic!("fmi2DoStep returned {st}"),
    }
}

#[allow(clippy::too_many_arguments)]
fn set<T: Copy>(
    s: &mut Slot,
    ty: VarType,
    vrs: &[c_uint],
    vals: &[T],
    null: Null,
    call: impl FnOnce(Fmi2Component, *const c_uint, usize, *const T) -> Fmi2Status,
    store: impl Fn(&mut Slot, usize, T),
    forget: impl Fn(&mut Slot, usize),
) -> (Fmi2Status, bool) {
    let n = vrs.len().min(8);
    let p_vr = if matches!(null, Null::Vr | Null::Both) { std::ptr::null() } else { vrs.as_ptr() };
    let p_val = if matches!(null, Null::Values | Null::Both) { std::ptr::null() } else { vals.as_ptr() };
    let st = call(s.c, p_vr, n, p_val);
    let nulled = n > 0 && null != Null::Neither;
    let refused_by_table = vrs[..n].iter().any(|&vr| s.info.variable(ty, vr).is_none_or(|v| !may_set(v, s.state)));
    if nulled || refused_by_table {
        assert_eq!(st, FMI2_ERROR, "a set the standard forbids (NULL {nulled}, in {:?}) returned {st}", s.state);
        return (st, true);
    }
    match st {
        FMI2_OK => {
            for (&vr, &x) in vrs[..n].iter().zip(vals) {
                store(s, vr as usize, x);
            }
        }
        // Some values were adjusted (clamped): learn them at the next read.
        FMI2_WARNING => {
            for &vr in &vrs[..n] {
                forget(s, vr as usize);
            }
        }
        FMI2_ERROR => {}
        _ => panic!("fmi2Set* returned {st}"),
    }
    (st, true)
}

fn get(s: &mut Slot, ty: u8, sel: &[Vr], null: Null) -> (Fmi2Status, bool) {
    let ty = [VarType::Real, VarType::Integer, VarType::Boolean][ty as usize % 3];
    let vrs: Vec<c_uint> = sel.iter().take(8).map(|v| vr_of(s.info, ty, *v)).collect();
    let n = vrs.len();
    let p_vr = if matches!(null, Null::Vr | Null::Both) { std::ptr::null() } else { vrs.as_ptr() };
    let nulled = n > 0 && null != Null::Neither;
    let null_out = matches!(null, Null::Values | Null::Both);
    let mut reals = vec![0.0f64; n];
    let mut ints = vec![0 as c_int; n];
    // SAFETY: arrays of n entries or NULL.
    let st = unsafe {
        match ty {
            VarType::Real => {
                fmi2GetReal(s.c, p_vr, n, if null_out { std::ptr::null_mut() } else { reals.as_mut_ptr() })
            }
            VarType::Integer => {
                fmi2GetInteger(s.c, p_vr, n, if null_out { std::ptr::null_mut() } else { ints.as_mut_ptr() })
            }
            VarType::Boolean => {
                fmi2GetBoolean(s.c, p_vr, n, if null_out { std::ptr::null_mut() } else { ints.as_mut_ptr() })
            }
        }
    };
    let unknown = vrs.iter().any(|&vr| s.info.variable(ty, vr).is_none());
    if nulled || unknown || !s.state.readable() {
        assert_eq!(st, FMI2_ERROR, "fmi2Get in {:?} (NULL {nulled}, unknown {unknown}) returned {st}", s.state);
    } else {
        assert_eq!(st, FMI2_OK);
        // The values read one by one agree with the snapshot's (all at once).
        let snap = snapshot(s);
        let all = all_vrs(s.info, ty);
        for (k, &vr) in vrs.iter().enumerate() {
            let j = all.iter().position(|&a| a == vr).expect("a known reference");
            match ty {
                VarType::Real => assert_eq!(reals[k].to_bits(), snap.reals[j]),
                VarType::Integer => assert_eq!(ints[k], snap.ints[j]),
                VarType::Boolean => assert_eq!(ints[k], snap.bools[j]),
            }
        }
    }
    (st, true)
}

fn status(s: &mut Slot, which: u8, kind: i8, null: bool) -> (Fmi2Status, bool) {
    let kind = c_int::from(kind % 5);
    let mut st_v: Fmi2Status = 0;
    let mut r = 0.0;
    let mut i: c_int = 0;
    let mut p: *const c_char = std::ptr::null();
    // SAFETY: valid slots or NULL.
    let st = unsafe {
        match which % 5 {
            0 => fmi2GetStatus(s.c, kind, if null { std::ptr::null_mut() } else { &mut st_v }),
            1 => fmi2GetRealStatus(s.c, kind, if null { std::ptr::null_mut() } else { &mut r }),
            2 => fmi2GetIntegerStatus(s.c, kind, if null { std::ptr::null_mut() } else { &mut i }),
            3 => fmi2GetBooleanStatus(s.c, kind, if null { std::ptr::null_mut() } else { &mut i }),
            _ => fmi2GetStringStatus(s.c, kind, if null { std::ptr::null_mut() } else { &mut p }),
        }
    };
    // fmi2Discard for a status kind the FMU does not provide (FMI 2.0 §4.2.3).
    assert!(matches!(st, FMI2_OK | FMI2_DISCARD | FMI2_ERROR), "fmi2Get*Status returned {st}");
    if st == FMI2_OK {
        assert!(!null);
        if which % 5 == 0 {
            assert!((FMI2_OK..=FMI2_ERROR).contains(&st_v), "last step status {st_v}");
        }
        if which % 5 == 1 {
            assert!(r.is_finite());
        }
    }
    (st, true)
}

fn null_component() {
    let c: Fmi2Component = std::ptr::null_mut();
    let vr = [0 as c_uint];
    let mut x = [0.0f64];
    let mut i = [0 as c_int];
    // SAFETY: every function must refuse a NULL component.
    unsafe {
        fmi2FreeInstance(c);
        for st in [
            fmi2SetupExperiment(c, 0, 0.0, 0.0, 0, 0.0),
            fmi2EnterInitializationMode(c),
            fmi2ExitInitializationMode(c),
            fmi2Terminate(c),
            fmi2Reset(c),
            fmi2DoStep(c, 0.0, TS, 1),
            fmi2GetReal(c, vr.as_ptr(), 1, x.as_mut_ptr()),
            fmi2SetReal(c, vr.as_ptr(), 1, x.as_ptr()),
            fmi2GetInteger(c, vr.as_ptr(), 1, i.as_mut_ptr()),
            fmi2SetBoolean(c, vr.as_ptr(), 1, i.as_ptr()),
            fmi2GetStatus(c, 0, i.as_mut_ptr()),
            fmi2SetDebugLogging(c, 1, 0, std::ptr::null()),
            fmi2CancelStep(c),
        ] {
            assert_eq!(st, FMI2_ERROR);
        }
    }
    assert!(!unsafe { CStr::from_ptr(fmi2GetVersion()) }.is_empty());
    assert_eq!(unsafe { CStr::from_ptr(fmi2GetTypesPlatform()) }, c"default");
}

fuzz_target!(|data: &[u8]| {
    let mut u = Unstructured::new(data);
    let Ok(ops) = Vec::<Op>::arbitrary(&mut u) else { return };
    let mut h = Harness { slots: [None, None, None, None] };
    for op in ops.iter().take(64) {
        h.op(op);
    }
    for k in 0..4 {
        h.free(k);
    }
});

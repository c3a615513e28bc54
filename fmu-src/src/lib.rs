//! The FMI 2.0 Co-Simulation export layer, one for every model of the crate
//! (after the generic layer of modelica/Reference-FMUs, written anew in Rust).
//!
//! One shared object serves both FMUs: `fmi2Instantiate` picks the model by
//! its GUID, so `rftca pack` copies the same binary under each model
//! identifier. This layer owns what is generic: the C ABI of every common and
//! Co-Simulation function, the FMI 2.0 state machine, checks of value
//! references, causality and variability, logging through the master's
//! callback, panic containment at every entry point, and the instance
//! lifetime. The models (`rftca::fmi`) know nothing of C. There is no global
//! mutable state: each instance owns all of its data.

#![allow(non_snake_case)]
// Every entry point takes raw pointers from the master: the checks are in the functions.
#![allow(clippy::missing_safety_doc)]

mod logging;

use logging::{Callbacks, Logger};
use rftca::fmi::{Causality, Check, Model, ModelInfo, Store, VarType, Variability, instantiate};
use std::ffi::{CStr, c_char, c_int, c_uint, c_void};
use std::panic::{AssertUnwindSafe, catch_unwind};

pub type Fmi2Component = *mut c_void;
pub type Fmi2Status = c_int;
pub const FMI2_OK: Fmi2Status = 0;
pub const FMI2_WARNING: Fmi2Status = 1;
pub const FMI2_DISCARD: Fmi2Status = 2;
pub const FMI2_ERROR: Fmi2Status = 3;
pub const FMI2_FATAL: Fmi2Status = 4;
const FMI2_COSIMULATION: c_int = 1;
const FMI2_TRUE: c_int = 1;

/// The FMI 2.0 Co-Simulation states (FMI 2.0 §4.2.4).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum State {
    Instantiated,
    InitializationMode,
    StepComplete,
    Terminated,
    Error,
    Fatal,
}

use State::*;

struct Instance {
    name: String,
    info: &'static ModelInfo,
    model: Box<dyn Model>,
    store: Store,
    state: State,
    logger: Logger,
    /// Current communication time.
    time: f64,
    start_time: f64,
    last_step_status: Fmi2Status,
}

impl Instance {
    fn fresh_model(&mut self) {
        // The GUID was accepted at instantiation, so the model exists.
        if let Some(m) = instantiate(self.info.guid) {
            self.model = m;
        }
        self.store = Store::new(self.info);
    }

    fn error(&self, msg: &str) -> Fmi2Status {
        self.logger.log(FMI2_ERROR, msg);
        FMI2_ERROR
    }

    fn warning(&self, msg: &str) -> Fmi2Status {
        self.logger.log(FMI2_WARNING, msg);
        FMI2_WARNING
    }

    /// Refuse a call made in the wrong state, saying why.
    fn expect(&self, func: &str, allowed: &[State]) -> Result<(), Fmi2Status> {
        if allowed.contains(&self.state) {
            Ok(())
        } else {
            Err(self.error(&format!("{func}: illegal call in state {:?} (allowed in {allowed:?})", self.state)))
        }
    }
}

/// Run `f` on the instance behind `c`, containing any panic as fmi2Fatal.
fn with_instance(c: Fmi2Component, func: &str, f: impl FnOnce(&mut Instance) -> Fmi2Status) -> Fmi2Status {
    if c.is_null() {
        return FMI2_ERROR;
    }
    // SAFETY: a non-null component is a pointer that fmi2Instantiate returned and
    // fmi2FreeInstance has not freed (the master's obligation under FMI 2.0).
    let inst = unsafe { &mut *(c as *mut Instance) };
    if inst.state == Fatal {
        return FMI2_FATAL;
    }
    match catch_unwind(AssertUnwindSafe(|| f(inst))) {
        Ok(s) => s,
        Err(payload) => {
            let why = payload
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| payload.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "unknown panic".into());
            inst.state = Fatal;
            let _ = catch_unwind(AssertUnwindSafe(|| {
                inst.logger.log(FMI2_FATAL, &format!("{func}: internal error contained: {why}"));
            }));
            FMI2_FATAL
        }
    }
}

fn slice<'a, T>(ptr: *const T, n: usize) -> Option<&'a [T]> {
    if n == 0 {
        Some(&[])
    } else if ptr.is_null() {
        None
    } else {
        // SAFETY: the master passes arrays of `n` elements (FMI 2.0 §2.1.7).
        Some(unsafe { std::slice::from_raw_parts(ptr, n) })
    }
}

fn slice_mut<'a, T>(ptr: *mut T, n: usize) -> Option<&'a mut [T]> {
    if n == 0 {
        Some(&mut [])
    } else if ptr.is_null() {
        None
    } else {
        // SAFETY: as for `slice`, for output arrays.
        Some(unsafe { std::slice::from_raw_parts_mut(ptr, n) })
    }
}

// ---------------------------------------------------------------- inquiry

static TYPES_PLATFORM: &CStr = c"default";
static VERSION: &CStr = c"2.0";

#[unsafe(no_mangle)]
pub extern "C" fn fmi2GetTypesPlatform() -> *const c_char {
    TYPES_PLATFORM.as_ptr()
}

#[unsafe(no_mangle)]
pub extern "C" fn fmi2GetVersion() -> *const c_char {
    VERSION.as_ptr()
}

// ---------------------------------------------------------------- life cycle

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2Instantiate(
    instance_name: *const c_char,
    fmu_type: c_int,
    fmu_guid: *const c_char,
    _fmu_resource_location: *const c_char,
    functions: *const Callbacks,
    _visible: c_int,
    logging_on: c_int,
) -> Fmi2Component {
    let made = catch_unwind(|| {
        // SAFETY: the master passes a valid callbacks struct or NULL.
        let callbacks = unsafe { functions.as_ref() }.copied();
        let name = if instance_name.is_null() {
            "unnamed".to_string()
        } else {
            // SAFETY: a NUL-terminated string from the master.
            unsafe { CStr::from_ptr(instance_name) }.to_string_lossy().into_owned()
        };
        let logger = Logger::new(callbacks, &name, logging_on == FMI2_TRUE);
        if fmu_type != FMI2_COSIMULATION {
            logger.log(FMI2_ERROR, "fmi2Instantiate: this FMU supports Co-Simulation only");
            return std::ptr::null_mut();
        }
        let guid = if fmu_guid.is_null() {
            String::new()
        } else {
            // SAFETY: a NUL-terminated string from the master.
            unsafe { CStr::from_ptr(fmu_guid) }.to_string_lossy().into_owned()
        };
        let Some(model) = instantiate(&guid) else {
            logger.log(
                FMI2_ERROR,
                &format!(
                    "fmi2Instantiate: unknown GUID {guid:?}: the modelDescription.xml does not belong to this binary"
                ),
            );
            return std::ptr::null_mut();
        };
        let info = model.info();
        logger.log(FMI2_OK, &format!("fmi2Instantiate: {} instance {name:?}", info.identifier));
        let inst = Box::new(Instance {
            name,
            info,
            store: Store::new(info),
            model,
            state: Instantiated,
            logger,
            time: 0.0,
            start_time: 0.0,
            last_step_status: FMI2_OK,
        });
        Box::into_raw(inst) as Fmi2Component
    });
    made.unwrap_or(std::ptr::null_mut())
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2FreeInstance(c: Fmi2Component) {
    if c.is_null() {
        return;
    }
    let _ = catch_unwind(|| {
        // SAFETY: `c` came from fmi2Instantiate and is freed once (FMI 2.0).
        let inst = unsafe { Box::from_raw(c as *mut Instance) };
        inst.logger.log(FMI2_OK, &format!("fmi2FreeInstance: {}", inst.name));
        drop(inst);
    });
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2SetDebugLogging(
    c: Fmi2Component,
    logging_on: c_int,
    n_categories: usize,
    categories: *const *const c_char,
) -> Fmi2Status {
    with_instance(c, "fmi2SetDebugLogging", |inst| {
        let Some(cats) = slice(categories, n_categories) else {
            return inst.error("fmi2SetDebugLogging: categories is NULL");
        };
        let mut names = Vec::new();
        for &p in cats {
            if p.is_null() {
                return inst.error("fmi2SetDebugLogging: a category is NULL");
            }
            // SAFETY: NUL-terminated strings from the master.
            names.push(unsafe { CStr::from_ptr(p) }.to_string_lossy().into_owned());
        }
        match inst.logger.set(logging_on == FMI2_TRUE, &names) {
            Ok(()) => FMI2_OK,
            Err(unknown) => inst.warning(&format!("fmi2SetDebugLogging: unknown categories {unknown:?} ignored")),
        }
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2SetupExperiment(
    c: Fmi2Component,
    _tolerance_defined: c_int,
    _tolerance: f64,
    start_time: f64,
    _stop_time_defined: c_int,
    _stop_time: f64,
) -> Fmi2Status {
    with_instance(c, "fmi2SetupExperiment", |inst| {
        if let Err(s) = inst.expect("fmi2SetupExperiment", &[Instantiated]) {
            return s;
        }
        if !start_time.is_finite() {
            return inst.error(&format!("fmi2SetupExperiment: start time {start_time} is not finite"));
        }
        inst.start_time = start_time;
        inst.time = start_time;
        FMI2_OK
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2EnterInitializationMode(c: Fmi2Component) -> Fmi2Status {
    with_instance(c, "fmi2EnterInitializationMode", |inst| {
        if let Err(s) = inst.expect("fmi2EnterInitializationMode", &[Instantiated]) {
            return s;
        }
        inst.state = InitializationMode;
        FMI2_OK
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2ExitInitializationMode(c: Fmi2Component) -> Fmi2Status {
    with_instance(c, "fmi2ExitInitializationMode", |inst| {
        if let Err(s) = inst.expect("fmi2ExitInitializationMode", &[InitializationMode]) {
            return s;
        }
        match inst.model.initialize(&mut inst.store) {
            Ok(notes) => {
                inst.state = StepComplete;
                inst.logger.log(FMI2_OK, "fmi2ExitInitializationMode: initialised");
                notes.iter().fold(FMI2_OK, |s, n| s.max(inst.warning(n)))
            }
            Err(e) => {
                inst.state = Error;
                inst.error(&format!("fmi2ExitInitializationMode: {e}"))
            }
        }
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2Terminate(c: Fmi2Component) -> Fmi2Status {
    with_instance(c, "fmi2Terminate", |inst| {
        if let Err(s) = inst.expect("fmi2Terminate", &[StepComplete]) {
            return s;
        }
        inst.state = Terminated;
        FMI2_OK
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2Reset(c: Fmi2Component) -> Fmi2Status {
    with_instance(c, "fmi2Reset", |inst| {
        inst.fresh_model();
        inst.state = Instantiated;
        inst.time = 0.0;
        inst.start_time = 0.0;
        inst.last_step_status = FMI2_OK;
        inst.logger.log(FMI2_OK, "fmi2Reset: back to the instantiated state");
        FMI2_OK
    })
}

// ---------------------------------------------------------------- get / set

/// States in which fmi2Get* may be called (FMI 2.0 CS: not before initialisation).
const READABLE: [State; 4] = [InitializationMode, StepComplete, Terminated, Error];

/// May `var` be set in the instance's current state? (FMI 2.0 §4.2.4, table of calls.)
fn settable(inst: &Instance, func: &str, var: &rftca::fmi::Variable) -> Result<(), Fmi2Status> {
    let ok = match (var.causality, var.variability) {
        (Causality::Input, _) | (Causality::Parameter, Variability::Tunable) => {
            matches!(inst.state, Instantiated | InitializationMode | StepComplete)
        }
        (Causality::Parameter, Variability::Fixed) => matches!(inst.state, Instantiated | InitializationMode),
        _ => {
            return Err(inst.error(&format!(
                "{func}: {} is an {:?} ({:?}) and cannot be set",
                var.name, var.causality, var.variability
            )));
        }
    };
    if ok {
        Ok(())
    } else {
        Err(inst.error(&format!(
            "{func}: {} ({:?}, {:?}) cannot be set in state {:?}",
            var.name, var.causality, var.variability, inst.state
        )))
    }
}

/// Generic setter: look up, check state and causality, ask the model, store.
fn set_values<T: Copy + std::fmt::Debug>(
    inst: &mut Instance,
    func: &str,
    ty: VarType,
    vrs: &[c_uint],
    values: &[T],
    check: impl Fn(&dyn Model, u32, T) -> Check<T>,
    store: impl Fn(&mut Store, u32, T),
) -> Fmi2Status {
    if inst.state == Fatal {
        return FMI2_FATAL;
    }
    // Check every entry before storing any, so that a refused array leaves the
    // instance unchanged; then check again while storing (no buffer to allocate).
    for (&vr, &value) in vrs.iter().zip(values) {
        let Some(var) = inst.info.variable(ty, vr) else {
            return inst.error(&format!("{func}: no {ty:?} variable has value reference {vr}"));
        };
        if let Err(s) = settable(inst, func, var) {
            return s;
        }
        if let Check::Reject(why) = check(inst.model.as_ref(), vr, value) {
            return inst.error(&format!("{func}: {} = {value:?} refused: {why}", var.name));
        }
    }
    let mut warnings = Vec::new();
    for (&vr, &value) in vrs.iter().zip(values) {
        match check(inst.model.as_ref(), vr, value) {
            Check::Accept => store(&mut inst.store, vr, value),
            Check::Adjust(v, why) => {
                store(&mut inst.store, vr, v);
                let name = inst.info.variable(ty, vr).map_or("?", |var| var.name);
                warnings.push(format!("{func}: {name}: {why}"));
            }
            Check::Reject(_) => {} // refused in the first pass
        }
    }
    let status = warnings.iter().fold(FMI2_OK, |s, w| s.max(inst.warning(w)));
    if status == FMI2_OK && inst.state != Instantiated && inst.logger.wants(FMI2_OK) {
        inst.logger.log(FMI2_OK, &format!("{func}: {} value(s) set", vrs.len()));
    }
    status
}

fn get_values<T: Copy>(
    inst: &mut Instance,
    func: &str,
    ty: VarType,
    vrs: &[c_uint],
    out: &mut [T],
    load: impl Fn(&Store, u32) -> T,
) -> Fmi2Status {
    if let Err(s) = inst.expect(func, &READABLE) {
        return s;
    }
    for (&vr, slot) in vrs.iter().zip(out.iter_mut()) {
        if inst.info.variable(ty, vr).is_none() {
            return inst.error(&format!("{func}: no {ty:?} variable has value reference {vr}"));
        }
        *slot = load(&inst.store, vr);
    }
    FMI2_OK
}

macro_rules! getter {
    ($fname:ident, $t:ty, $ty:expr, $load:expr) => {
        #[unsafe(no_mangle)]
        pub unsafe extern "C" fn $fname(c: Fmi2Component, vr: *const c_uint, nvr: usize, value: *mut $t) -> Fmi2Status {
            with_instance(c, stringify!($fname), |inst| {
                let (Some(vrs), Some(out)) = (slice(vr, nvr), slice_mut(value, nvr)) else {
                    return inst.error(concat!(stringify!($fname), ": NULL array"));
                };
                get_values(inst, stringify!($fname), $ty, vrs, out, $load)
            })
        }
    };
}

macro_rules! setter {
    ($fname:ident, $t:ty, $ty:expr, $check:expr, $store:expr) => {
        #[unsafe(no_mangle)]
        pub unsafe extern "C" fn $fname(
            c: Fmi2Component,
            vr: *const c_uint,
            nvr: usize,
            value: *const $t,
        ) -> Fmi2Status {
            with_instance(c, stringify!($fname), |inst| {
                let (Some(vrs), Some(vals)) = (slice(vr, nvr), slice(value, nvr)) else {
                    return inst.error(concat!(stringify!($fname), ": NULL array"));
                };
                set_values(inst, stringify!($fname), $ty, vrs, vals, $check, $store)
            })
        }
    };
}

getter!(fmi2GetReal, f64, VarType::Real, |s: &Store, vr| s.reals[vr as usize]);
getter!(fmi2GetInteger, c_int, VarType::Integer, |s: &Store, vr| s.integers[vr as usize]);
getter!(fmi2GetBoolean, c_int, VarType::Boolean, |s: &Store, vr| c_int::from(s.booleans[vr as usize]));

setter!(fmi2SetReal, f64, VarType::Real, |m: &dyn Model, vr, v| m.check_real(vr, v), |s: &mut Store, vr, v| {
    s.reals[vr as usize] = v
});
setter!(
    fmi2SetInteger,
    c_int,
    VarType::Integer,
    |m: &dyn Model, vr, v| m.check_integer(vr, v),
    |s: &mut Store, vr, v| { s.integers[vr as usize] = v }
);
setter!(fmi2SetBoolean, c_int, VarType::Boolean, |_: &dyn Model, _, _| Check::Accept, |s: &mut Store, vr, v| {
    s.booleans[vr as usize] = v != 0
});

/// The models have no String variables: only empty requests succeed.
#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetString(
    c: Fmi2Component,
    _vr: *const c_uint,
    nvr: usize,
    _value: *mut *const c_char,
) -> Fmi2Status {
    with_instance(c, "fmi2GetString", |inst| {
        if nvr == 0 { FMI2_OK } else { inst.error("fmi2GetString: this model has no String variables") }
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2SetString(
    c: Fmi2Component,
    _vr: *const c_uint,
    nvr: usize,
    _value: *const *const c_char,
) -> Fmi2Status {
    with_instance(c, "fmi2SetString", |inst| {
        if nvr == 0 { FMI2_OK } else { inst.error("fmi2SetString: this model has no String variables") }
    })
}

// ---------------------------------------------------------------- stepping

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2DoStep(
    c: Fmi2Component,
    current_communication_point: f64,
    communication_step_size: f64,
    _no_set_fmu_state_prior: c_int,
) -> Fmi2Status {
    with_instance(c, "fmi2DoStep", |inst| {
        if let Err(s) = inst.expect("fmi2DoStep", &[StepComplete]) {
            return s;
        }
        let (t, h) = (current_communication_point, communication_step_size);
        let ts = inst.model.sample_time(&inst.store);
        if !(h.is_finite() && h > 0.0) {
            return inst.error(&format!("fmi2DoStep: step size {h} must be a positive number"));
        }
        let n = (h / ts).round();
        if n < 1.0 || (h / ts - n).abs() > 1e-6 {
            return inst
                .error(&format!("fmi2DoStep: step size {h} s is not a whole multiple of the sample time Ts = {ts} s"));
        }
        if n > MAX_SAMPLES_PER_STEP as f64 {
            return inst.error(&format!(
                "fmi2DoStep: step size {h} s is {n} samples; at most {MAX_SAMPLES_PER_STEP} per communication step"
            ));
        }
        let tol = 1e-9 * (1.0 + t.abs()) + 1e-6 * ts;
        if !t.is_finite() || (t - inst.time).abs() > tol {
            return inst
                .error(&format!("fmi2DoStep: communication point {t} s differs from the FMU's time {} s", inst.time));
        }
        let status = match inst.model.do_step(&mut inst.store, t, n as u64) {
            Ok(notes) => {
                inst.time = inst.start_time + ((t + h - inst.start_time) / ts).round() * ts;
                notes.iter().fold(FMI2_OK, |s, note| s.max(inst.warning(&format!("fmi2DoStep at t = {t} s: {note}"))))
            }
            Err(e) => {
                inst.state = Error;
                inst.error(&format!("fmi2DoStep at t = {t} s: {e}"))
            }
        };
        inst.last_step_status = status;
        status
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2CancelStep(c: Fmi2Component) -> Fmi2Status {
    with_instance(c, "fmi2CancelStep", |inst| {
        inst.error("fmi2CancelStep: fmi2DoStep never returns fmi2Pending, so there is nothing to cancel")
    })
}

/// Largest number of model samples one fmi2DoStep runs (a bound on its duration).
const MAX_SAMPLES_PER_STEP: u64 = 1_000_000;

const FMI2_DO_STEP_STATUS: c_int = 0;
const FMI2_LAST_SUCCESSFUL_TIME: c_int = 2;
const FMI2_TERMINATED: c_int = 3;

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetStatus(c: Fmi2Component, kind: c_int, value: *mut Fmi2Status) -> Fmi2Status {
    with_instance(c, "fmi2GetStatus", |inst| {
        if value.is_null() {
            return inst.error("fmi2GetStatus: NULL value");
        }
        if kind != FMI2_DO_STEP_STATUS {
            return FMI2_DISCARD;
        }
        // SAFETY: checked non-null; the master provides the slot.
        unsafe { *value = inst.last_step_status };
        FMI2_OK
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetRealStatus(c: Fmi2Component, kind: c_int, value: *mut f64) -> Fmi2Status {
    with_instance(c, "fmi2GetRealStatus", |inst| {
        if value.is_null() {
            return inst.error("fmi2GetRealStatus: NULL value");
        }
        if kind != FMI2_LAST_SUCCESSFUL_TIME {
            return FMI2_DISCARD;
        }
        // SAFETY: checked non-null.
        unsafe { *value = inst.time };
        FMI2_OK
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetIntegerStatus(c: Fmi2Component, _kind: c_int, _value: *mut c_int) -> Fmi2Status {
    with_instance(c, "fmi2GetIntegerStatus", |_| FMI2_DISCARD)
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetBooleanStatus(c: Fmi2Component, kind: c_int, value: *mut c_int) -> Fmi2Status {
    with_instance(c, "fmi2GetBooleanStatus", |inst| {
        if value.is_null() {
            return inst.error("fmi2GetBooleanStatus: NULL value");
        }
        if kind != FMI2_TERMINATED {
            return FMI2_DISCARD;
        }
        // SAFETY: checked non-null. The models never ask to stop the simulation.
        unsafe { *value = 0 };
        FMI2_OK
    })
}

#[unsafe(no_mangle)]
pub unsafe extern "C" fn fmi2GetStringStatus(c: Fmi2Component, _kind: c_int, _value: *mut *const c_char) -> Fmi2Status {
    with_instance(c, "fmi2GetStringStatus", |_| FMI2_DISCARD)
}

// ---------------------------------------------------------------- unsupported
// Exported because masters resolve every FMI 2.0 function when they load a
// binary; each says why it refuses and returns fmi2Error.

macro_rules! unsupported {
    ($fname:ident ( $($arg:ident : $t:ty),* ), $why:expr) => {
        #[unsafe(no_mangle)]
        pub unsafe extern "C" fn $fname(c: Fmi2Component, $($arg: $t),*) -> Fmi2Status {
            $(let _ = $arg;)*
            with_instance(c, stringify!($fname), |inst| inst.error(concat!(stringify!($fname), ": ", $why)))
        }
    };
}

unsupported!(fmi2GetFMUstate(state: *mut *mut c_void), "canGetAndSetFMUstate is false");
unsupported!(fmi2SetFMUstate(state: *mut c_void), "canGetAndSetFMUstate is false");
unsupported!(fmi2FreeFMUstate(state: *mut *mut c_void), "canGetAndSetFMUstate is false");
unsupported!(fmi2SerializedFMUstateSize(state: *mut c_void, size: *mut usize), "canSerializeFMUstate is false");
unsupported!(
    fmi2SerializeFMUstate(state: *mut c_void, bytes: *mut c_char, size: usize),
    "canSerializeFMUstate is false"
);
unsupported!(
    fmi2DeSerializeFMUstate(bytes: *const c_char, size: usize, state: *mut *mut c_void),
    "canSerializeFMUstate is false"
);
unsupported!(
    fmi2GetDirectionalDerivative(
        unknown: *const c_uint,
        n_unknown: usize,
        known: *const c_uint,
        n_known: usize,
        dv_known: *const f64,
        dv_unknown: *mut f64
    ),
    "providesDirectionalDerivative is false"
);
unsupported!(
    fmi2SetRealInputDerivatives(vr: *const c_uint, nvr: usize, order: *const c_int, value: *const f64),
    "canInterpolateInputs is false"
);
unsupported!(
    fmi2GetRealOutputDerivatives(vr: *const c_uint, nvr: usize, order: *const c_int, value: *mut f64),
    "maxOutputDerivativeOrder is 0"
);

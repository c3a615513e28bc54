//! The FMU models, free of any C: variable tables generated from
//! `modelDescription/*.xml` (by `build.rs`), a typed value [`Store`], and the
//! [`Model`] trait that the FMI 2.0 export layer (`fmu-src/`) drives.
//!
//! The export layer owns the FMI state machine, the C ABI, logging and panic
//! containment; a model only reads its inputs from the store, checks values,
//! and computes its outputs at initialisation and at each step (SPEC §4).

pub mod controller;
pub mod pack;
pub mod plant;

/// FMI base type of a variable.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum VarType {
    Real,
    Integer,
    Boolean,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Causality {
    Input,
    Output,
    Parameter,
    CalculatedParameter,
    Independent,
    Local,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Variability {
    Constant,
    Fixed,
    Tunable,
    Discrete,
    Continuous,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Start {
    None,
    Real(f64),
    Integer(i32),
    Boolean(bool),
}

/// One scalar variable of a model description.
#[derive(Debug, Clone, Copy)]
pub struct Variable {
    pub name: &'static str,
    pub vr: u32,
    pub ty: VarType,
    pub causality: Causality,
    pub variability: Variability,
    pub start: Start,
}

/// Generated tables: one module per model description.
pub mod vars {
    use super::{Causality, Start, VarType, Variability, Variable};
    include!(concat!(env!("OUT_DIR"), "/model_variables.rs"));
}

/// The [`ModelInfo`] of a generated variable module.
macro_rules! model_info {
    ($v:path) => {{
        use $v as v;
        $crate::fmi::ModelInfo {
            identifier: v::MODEL_IDENTIFIER,
            guid: v::GUID,
            xml: v::XML,
            variables: v::VARIABLES,
            n_real: v::N_REAL,
            n_integer: v::N_INTEGER,
            n_boolean: v::N_BOOLEAN,
        }
    }};
}
pub(crate) use model_info;

/// What the export layer needs to know about a model.
#[derive(Debug)]
pub struct ModelInfo {
    pub identifier: &'static str,
    pub guid: &'static str,
    pub xml: &'static str,
    pub variables: &'static [Variable],
    pub n_real: usize,
    pub n_integer: usize,
    pub n_boolean: usize,
}

impl ModelInfo {
    pub fn variable(&self, ty: VarType, vr: u32) -> Option<&'static Variable> {
        self.variables.iter().find(|v| v.ty == ty && v.vr == vr)
    }
}

/// Current values of all variables, indexed by value reference per type.
#[derive(Debug, Clone)]
pub struct Store {
    pub reals: Vec<f64>,
    pub integers: Vec<i32>,
    pub booleans: Vec<bool>,
}

impl Store {
    /// Every variable at its start value (0 / false where none is given).
    pub fn new(info: &ModelInfo) -> Self {
        let mut s = Self {
            reals: vec![0.0; info.n_real],
            integers: vec![0; info.n_integer],
            booleans: vec![false; info.n_boolean],
        };
        for v in info.variables {
            match v.start {
                Start::Real(x) => s.reals[v.vr as usize] = x,
                Start::Integer(x) => s.integers[v.vr as usize] = x,
                Start::Boolean(x) => s.booleans[v.vr as usize] = x,
                Start::None => {}
            }
        }
        s
    }

    pub fn real(&self, vr: u32) -> f64 {
        self.reals[vr as usize]
    }

    pub fn reals_at(&self, vrs: &[u32]) -> nalgebra::DVector<f64> {
        nalgebra::DVector::from_iterator(vrs.len(), vrs.iter().map(|&v| self.real(v)))
    }

    /// As [`reals_at`](Self::reals_at), into `out` (of `vrs.len()` entries): no allocation.
    pub fn reals_into(&self, vrs: &[u32], out: &mut nalgebra::DVector<f64>) {
        for (o, &vr) in out.iter_mut().zip(vrs) {
            *o = self.real(vr);
        }
    }

    pub fn set_reals(&mut self, vrs: &[u32], values: &[f64]) {
        for (&vr, &v) in vrs.iter().zip(values) {
            self.reals[vr as usize] = v;
        }
    }
}

/// A model's verdict on a value before it is stored.
#[derive(Debug, Clone, PartialEq)]
pub enum Check<T> {
    Accept,
    /// Store this value instead, and warn with the message.
    Adjust(T, String),
    /// Refuse the value (fmi2Error), keeping the old one, with the reason.
    Reject(String),
}

/// The outcome of a step or of initialisation: warnings to log, if any.
pub type Notes = Vec<String>;

/// A model the FMI layer can drive. Nothing here knows of C.
pub trait Model: Send {
    fn info(&self) -> &'static ModelInfo;

    /// Check a Real before it is stored (range, finiteness).
    fn check_real(&self, _vr: u32, _value: f64) -> Check<f64> {
        Check::Accept
    }

    /// Check an Integer before it is stored.
    fn check_integer(&self, _vr: u32, _value: i32) -> Check<i32> {
        Check::Accept
    }

    /// At fmi2ExitInitializationMode: read the parameters, set the initial outputs.
    fn initialize(&mut self, store: &mut Store) -> Result<Notes, String>;

    /// One communication step of `n` model samples from time `t`.
    fn do_step(&mut self, store: &mut Store, t: f64, n: u64) -> Result<Notes, String>;

    /// The model's own sample time (s): a communication step must be a whole multiple.
    fn sample_time(&self, store: &Store) -> f64;
}

/// The model whose GUID is `guid`, freshly built.
pub fn instantiate(guid: &str) -> Option<Box<dyn Model>> {
    if guid == vars::rftca_controller::GUID {
        Some(Box::new(controller::ControllerModel::new()))
    } else if guid == vars::admire_plant::GUID {
        Some(Box::new(plant::PlantModel::new()))
    } else {
        None
    }
}

/// Every model this crate exports, for packing.
pub fn models() -> [&'static ModelInfo; 2] {
    [&controller::INFO, &plant::INFO]
}

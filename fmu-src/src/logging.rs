//! Logging through the master's `fmi2CallbackLogger`, with the component
//! environment and a category (FMI 2.0 §2.1.5). Errors and warnings are always
//! reported; informational messages only with debug logging on. A NULL logger
//! or a NULL callbacks struct is tolerated: then nothing is reported.

use std::collections::BTreeSet;
use std::ffi::{CString, c_char, c_int, c_void};

/// `void logger(env, instanceName, status, category, message, ...)`.
pub type LoggerFn = unsafe extern "C" fn(*mut c_void, *const c_char, c_int, *const c_char, *const c_char, ...);

/// `fmi2CallbackFunctions`, as the master passes it to fmi2Instantiate.
#[repr(C)]
#[derive(Clone, Copy)]
pub struct Callbacks {
    pub logger: Option<LoggerFn>,
    pub allocate_memory: Option<unsafe extern "C" fn(usize, usize) -> *mut c_void>,
    pub free_memory: Option<unsafe extern "C" fn(*mut c_void)>,
    pub step_finished: Option<unsafe extern "C" fn(*mut c_void, c_int)>,
    pub component_environment: *mut c_void,
}

/// The categories of the model descriptions' `<LogCategories>`.
pub const CATEGORIES: [&str; 5] = ["logStatusWarning", "logStatusError", "logStatusFatal", "logEvents", "logAll"];

pub struct Logger {
    callbacks: Option<Callbacks>,
    name: CString,
    debug: bool,
    enabled: BTreeSet<&'static str>,
}

// SAFETY: the component environment is the master's opaque pointer; the FMU
// only hands it back to the master's own logger, from the thread that calls it.
unsafe impl Send for Logger {}

impl Logger {
    pub fn new(callbacks: Option<Callbacks>, name: &str, debug: bool) -> Self {
        Self {
            callbacks,
            name: CString::new(name.replace('\0', "")).unwrap_or_default(),
            debug,
            enabled: CATEGORIES.into_iter().collect(),
        }
    }

    /// fmi2SetDebugLogging: no categories means all of them.
    pub fn set(&mut self, on: bool, categories: &[String]) -> Result<(), Vec<String>> {
        self.debug = on;
        if categories.is_empty() {
            self.enabled = CATEGORIES.into_iter().collect();
            return Ok(());
        }
        let mut unknown = Vec::new();
        self.enabled.clear();
        for c in categories {
            match CATEGORIES.iter().find(|k| **k == c.as_str()) {
                Some(k) => {
                    self.enabled.insert(k);
                }
                None => unknown.push(c.clone()),
            }
        }
        if unknown.is_empty() { Ok(()) } else { Err(unknown) }
    }

    fn category(status: c_int) -> &'static str {
        match status {
            1 => "logStatusWarning",
            3 => "logStatusError",
            4 => "logStatusFatal",
            _ => "logEvents",
        }
    }

    /// Whether a message with `status` would reach the master: callers that format
    /// one on every call ask first (issue 12: no allocation per step when logging is off).
    pub fn wants(&self, status: c_int) -> bool {
        let category = Self::category(status);
        let listed = self.enabled.contains(category) || self.enabled.contains("logAll");
        // Errors and warnings are not debug output: report them unless the
        // master narrowed the categories and left this one out.
        if status >= 1 { listed } else { self.debug && listed }
    }

    /// Report `message` with `status` (0 OK is informational).
    pub fn log(&self, status: c_int, message: &str) {
        let category = Self::category(status);
        if !self.wants(status) {
            return;
        }
        let Some(logger) = self.callbacks.and_then(|c| c.logger) else {
            return;
        };
        let env = self.callbacks.map_or(std::ptr::null_mut(), |c| c.component_environment);
        // The message is a printf format for the master: escape '%'.
        let text = CString::new(message.replace('%', "%%").replace('\0', "")).unwrap_or_default();
        let cat = CString::new(category).unwrap_or_default();
        // SAFETY: the master's logger, called as FMI 2.0 defines it, with
        // NUL-terminated strings that live across the call.
        unsafe { logger(env, self.name.as_ptr(), status, cat.as_ptr(), text.as_ptr()) };
    }
}

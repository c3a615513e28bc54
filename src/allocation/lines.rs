//! The JSON-lines protocol of `rftca allocate` (SPEC §4): one request object
//! per line in, one answer object per line out, `{"error": …}` for a line
//! that cannot be served. Kept in the library so that the CLI and the fuzz
//! target (`fuzz/fuzz_targets/allocate_lines.rs`, issue 13) run the same code.

use super::{Allocator, Method, Request, Status};
use crate::airframe::Airframe;
use nalgebra::DVector;
use serde::{Deserialize, Serialize};
use std::collections::HashMap;

/// One request line.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Input {
    d_des: Vec<f64>,
    eff: Option<Vec<f64>>,
    method: Option<String>,
    rho: Option<f64>,
    u_prev: Option<Vec<f64>>,
}

/// One answer line.
#[derive(Serialize)]
struct Output {
    u: Vec<f64>,
    lambda: f64,
    status: Status,
    iterations: u32,
    solve_us: f64,
}

/// Serves request lines for one airframe, keeping one allocator per method
/// (warm starts carry over from line to line, as in one `rftca allocate` process).
pub struct LineServer<'a> {
    af: &'a Airframe,
    allocators: HashMap<Method, Box<dyn Allocator + Send>>,
}

impl<'a> LineServer<'a> {
    pub fn new(af: &'a Airframe) -> Self {
        Self { af, allocators: HashMap::new() }
    }

    fn serve(&mut self, line: &str) -> Result<Output, String> {
        let input: Input = serde_json::from_str(line).map_err(|e| format!("bad JSON line: {e}"))?;
        let method: Method = input.method.as_deref().unwrap_or("rftca").parse()?;
        let af = self.af;
        let req = Request {
            d_des: DVector::from_vec(input.d_des),
            eff: input.eff.map_or_else(|| DVector::from_element(af.n_surfaces(), 1.0), DVector::from_vec),
            rho: input.rho.unwrap_or(af.rho),
            u_prev: input.u_prev.map(DVector::from_vec),
        };
        let alloc = self.allocators.entry(method).or_insert_with(|| method.build(af));
        let out = alloc.allocate(af, &req).map_err(|e| e.to_string())?;
        Ok(Output {
            u: out.u.iter().copied().collect(),
            lambda: out.lambda,
            status: out.status,
            iterations: out.iterations,
            solve_us: out.solve_us,
        })
    }

    /// The answer to one line (without its newline): the allocation, or
    /// `{"error": …}`. `Err` on a line that is not UTF-8 gets the same treatment.
    pub fn answer(&mut self, line: Result<&str, std::str::Utf8Error>) -> String {
        let served = line.map_err(|_| "line is not UTF-8".to_string()).and_then(|l| self.serve(l));
        let text = match served {
            Ok(o) => serde_json::to_string(&o),
            Err(e) => serde_json::to_string(&serde_json::json!({ "error": e })),
        };
        // Serialising these two shapes cannot fail; say so rather than panic if it ever did.
        text.unwrap_or_else(|e| format!("{{\"error\":\"cannot serialise the answer: {e}\"}}"))
    }

    /// Blank lines get no answer (the CLI skips them).
    pub fn is_blank(line: &[u8]) -> bool {
        std::str::from_utf8(line).is_ok_and(|l| l.trim().is_empty())
    }
}

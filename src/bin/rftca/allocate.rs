//! `rftca allocate`: JSON lines in, JSON lines out (SPEC §4). A bad line gets
//! `{"error": …}` on its own line and the next lines are still served.

use nalgebra::DVector;
use rftca::airframe::Airframe;
use rftca::allocation::{Allocator, Method, Request, Status};
use serde::{Deserialize, Serialize};
use std::collections::HashMap;
use std::io::{BufRead, Write};

#[derive(clap::Args)]
pub struct Args {}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Input {
    d_des: Vec<f64>,
    eff: Option<Vec<f64>>,
    method: Option<String>,
    rho: Option<f64>,
    u_prev: Option<Vec<f64>>,
}

#[derive(Serialize)]
struct Output {
    u: Vec<f64>,
    lambda: f64,
    status: Status,
    iterations: u32,
    solve_us: f64,
}

fn answer(
    af: &Airframe,
    allocators: &mut HashMap<Method, Box<dyn Allocator + Send>>,
    line: &str,
) -> Result<Output, String> {
    let input: Input = serde_json::from_str(line).map_err(|e| format!("bad JSON line: {e}"))?;
    let method: Method = input.method.as_deref().unwrap_or("rftca").parse()?;
    let req = Request {
        d_des: DVector::from_vec(input.d_des),
        eff: input.eff.map_or_else(|| DVector::from_element(af.n_surfaces(), 1.0), DVector::from_vec),
        rho: input.rho.unwrap_or(af.rho),
        u_prev: input.u_prev.map(DVector::from_vec),
    };
    let alloc = allocators.entry(method).or_insert_with(|| method.build(af));
    let out = alloc.allocate(af, &req).map_err(|e| e.to_string())?;
    Ok(Output {
        u: out.u.iter().copied().collect(),
        lambda: out.lambda,
        status: out.status,
        iterations: out.iterations,
        solve_us: out.solve_us,
    })
}

pub fn run(af: &Airframe, _a: Args) -> Result<(), String> {
    let stdin = std::io::stdin();
    let mut stdout = std::io::stdout().lock();
    let mut allocators = HashMap::new();
    for raw in stdin.lock().split(b'\n') {
        let raw = raw.map_err(|e| format!("stdin: {e}"))?;
        let line = String::from_utf8(raw).map_err(|_| "line is not UTF-8".to_string());
        if line.as_deref().is_ok_and(|l| l.trim().is_empty()) {
            continue;
        }
        let text = match line.and_then(|l| answer(af, &mut allocators, &l)) {
            Ok(o) => serde_json::to_string(&o),
            Err(e) => serde_json::to_string(&serde_json::json!({ "error": e })),
        }
        .map_err(|e| e.to_string())?;
        writeln!(stdout, "{text}").map_err(|e| format!("stdout: {e}"))?;
        stdout.flush().map_err(|e| format!("stdout: {e}"))?;
    }
    Ok(())
}

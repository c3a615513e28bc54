//! `rftca allocate`: JSON lines in, JSON lines out (SPEC §4). A bad line gets
//! `{"error": …}` on its own line and the next lines are still served
//! (the protocol lives in [`rftca::allocation::lines`]).

use rftca::airframe::Airframe;
use rftca::allocation::lines::LineServer;
use std::io::{BufRead, Write};

#[derive(clap::Args)]
pub struct Args {}

pub fn run(af: &Airframe, _a: Args) -> Result<(), String> {
    let stdin = std::io::stdin();
    let mut stdout = std::io::stdout().lock();
    let mut server = LineServer::new(af);
    for raw in stdin.lock().split(b'\n') {
        let raw = raw.map_err(|e| format!("stdin: {e}"))?;
        if LineServer::is_blank(&raw) {
            continue;
        }
        let text = server.answer(std::str::from_utf8(&raw));
        writeln!(stdout, "{text}").map_err(|e| format!("stdout: {e}"))?;
        stdout.flush().map_err(|e| format!("stdout: {e}"))?;
    }
    Ok(())
}

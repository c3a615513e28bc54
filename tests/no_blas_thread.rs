//! No BLAS worker thread at process start (issue 12). The SDP reference path links
//! OpenBLAS statically; its pthread build starts a worker thread in its library
//! constructor in every process (~0.05–0.1 s of CPU), so build.rs links the serial
//! build. `rftca allocate` is single-threaded: after answering an SDP request (BLAS
//! called) and a fast one, its process has exactly one thread (/proc/PID/task).

mod common;

use std::io::{BufRead, BufReader, Write};
use std::process::{Command, Stdio};

/// Threads of process `pid` and its CPU time (user + system, clock ticks).
fn threads_and_ticks(pid: u32) -> (usize, u64) {
    let threads = std::fs::read_dir(format!("/proc/{pid}/task")).expect("/proc/PID/task").count();
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).expect("/proc/PID/stat");
    // Fields after the parenthesised command name: utime and stime are the 12th and 13th.
    let rest = &stat[stat.rfind(')').expect("comm") + 2..];
    let f: Vec<u64> = rest.split_whitespace().skip(11).take(2).map(|v| v.parse().unwrap_or(0)).collect();
    (threads, f.iter().sum())
}

#[test]
fn rftca_allocate_runs_on_one_thread() {
    let mut child = Command::new(env!("CARGO_BIN_EXE_rftca"))
        .arg("allocate")
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .spawn()
        .expect("start rftca allocate");
    let mut stdin = child.stdin.take().unwrap();
    let mut stdout = BufReader::new(child.stdout.take().unwrap());
    let mut line = String::new();
    for method in ["rftca-sdp", "rftca"] {
        writeln!(stdin, r#"{{"d_des":[10,5,-2],"eff":[1,1,1,0,1,1,0.8],"method":"{method}"}}"#).unwrap();
        stdin.flush().unwrap();
        line.clear();
        stdout.read_line(&mut line).unwrap();
        assert!(line.contains(r#""status":"optimal""#), "{method}: {line}");
    }
    // The process is alive (it waits for the next line): count its threads now.
    let (threads, ticks) = threads_and_ticks(child.id());
    drop(stdin);
    let status = child.wait().unwrap();
    eprintln!("rftca allocate: {threads} thread(s), {ticks} clock ticks of CPU after two requests");
    assert!(status.success());
    assert_eq!(threads, 1, "rftca allocate runs {threads} threads: a BLAS worker started?");
}

/// The serial OpenBLAS is not safe for two callers at once; `sdp.rs` serialises the
/// clarabel solves. SDP allocations from four threads at once equal, bit for bit, the
/// same requests solved on one thread (without the lock this fails: request 105 differed).
#[test]
fn concurrent_sdp_solves_equal_the_sequential_ones() {
    use rftca::airframe::Airframe;
    use rftca::allocation::Method;
    let af = Airframe::admire();
    let mut rng = common::rng(5);
    let requests: Vec<_> = (0..150).map(|_| common::random_request(&af, &mut rng)).collect();
    let mut sdp = Method::RftcaSdp.build(&af);
    let sequential: Vec<_> = requests.iter().map(|r| sdp.allocate(&af, r).unwrap()).collect();
    let answers: Vec<Vec<_>> = std::thread::scope(|s| {
        let handles: Vec<_> = (0..4)
            .map(|_| {
                s.spawn(|| {
                    let mut sdp = Method::RftcaSdp.build(&af);
                    requests.iter().map(|r| sdp.allocate(&af, r).unwrap()).collect()
                })
            })
            .collect();
        handles.into_iter().map(|h| h.join().unwrap()).collect()
    });
    for got in &answers {
        for (k, (a, b)) in got.iter().zip(&sequential).enumerate() {
            assert_eq!((&a.u, a.lambda, a.status), (&b.u, b.lambda, b.status), "request {k}");
        }
    }
}

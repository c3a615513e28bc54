//! The gateway runs on one thread (runner.rs: "one thread does it all"), and no
//! BLAS worker thread starts beside it (issue 12; build.rs links the serial OpenBLAS):
//! counted in /proc/PID/task once it has answered a state.

use gateway::MavMessage;
use gateway::framing::{Framer, encode_v2};
use mavlink::MavHeader;
use mavlink::dialects::common::HIL_STATE_QUATERNION_DATA;
use std::io::{Read, Write};
use std::net::TcpListener;
use std::process::{Command, Stdio};
use std::time::Duration;

#[test]
fn the_gateway_has_one_thread() {
    let listener = TcpListener::bind("127.0.0.1:0").unwrap();
    let port = listener.local_addr().unwrap().port();
    let mut child = Command::new(env!("CARGO_BIN_EXE_gateway"))
        .args(["--sim", &format!("tcpout:127.0.0.1:{port}"), "--log-level", "error", "--state-timeout", "60"])
        .stdout(Stdio::null())
        .spawn()
        .expect("start the gateway");
    let result = (|| {
        let (mut s, _) = listener.accept().map_err(|e| e.to_string())?;
        s.set_read_timeout(Some(Duration::from_secs(10))).map_err(|e| e.to_string())?;
        let state = MavMessage::HIL_STATE_QUATERNION(HIL_STATE_QUATERNION_DATA {
            time_usec: 1,
            attitude_quaternion: [1.0, 0.0, 0.0, 0.0],
            vx: 30000,
            ..Default::default()
        });
        let mut bytes = Vec::new();
        encode_v2(&mut bytes, MavHeader { system_id: 200, component_id: 1, sequence: 0 }, &state);
        s.write_all(&bytes).map_err(|e| e.to_string())?;
        let (mut framer, mut buf) = (Framer::new(), [0u8; 4096]);
        'wait: loop {
            while let Some(item) = framer.next_frame() {
                if let Ok(f) = item
                    && matches!(f.msg, MavMessage::HIL_ACTUATOR_CONTROLS(_))
                {
                    break 'wait;
                }
            }
            let n = s.read(&mut buf).map_err(|e| e.to_string())?;
            if n == 0 {
                return Err("the gateway closed the connection".to_string());
            }
            framer.push(&buf[..n]);
        }
        Ok(std::fs::read_dir(format!("/proc/{}/task", child.id())).map_err(|e| e.to_string())?.count())
    })();
    let _ = child.kill();
    let _ = child.wait();
    let threads = result.unwrap();
    assert_eq!(threads, 1, "the gateway runs {threads} threads: a BLAS worker started?");
}

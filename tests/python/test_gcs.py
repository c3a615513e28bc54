"""The gateway's ground-station link (issue 10, item 3; MAVProxy: item 4).

The simulator is the pymavlink peer of test_gateway.py (TCP, lockstep); the
ground station is a pymavlink UDP socket on a free loopback port (the gateway
runs `--gcs udpout:127.0.0.1:PORT`, as for QGroundControl on 14550), or
MAVProxy itself. Every wait is bounded; every test stops by itself.
"""

import contextlib
import os
import pathlib
import queue
import re
import select
import socket
import subprocess
import sys
import threading
import time

os.environ["MAVLINK20"] = "1"  # before pymavlink

import numpy as np  # noqa: E402
import pytest  # noqa: E402
from pymavlink.dialects.v20 import common as mav2  # noqa: E402

from test_gateway import (  # noqa: E402
    MAV_CMD_INJECT_FAILURE,
    PITCH,
    R_BN,
    ROLL,
    YAW,
    AIRSPEED,
    SCALE,
    Gateway,
    Peer,
    step,
)

MAVPROXY = pathlib.Path(sys.executable).parent / "mavproxy.py"
GCS_SYS, GCS_COMP = 255, 190  # a ground station's usual ids (MAV_COMP_ID_MISSIONPLANNER)
X = [1.0, 0.5, 2.0, 0.0, 0.0]  # a state that deflects every surface


def free_udp_port():
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


class Gcs:
    """A pymavlink ground station listening on UDP (the gateway sends to it)."""

    def __init__(self):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4 << 20)
        self.sock.bind(("127.0.0.1", 0))
        self.port = self.sock.getsockname()[1]
        self.mav = mav2.MAVLink(None, srcSystem=GCS_SYS, srcComponent=GCS_COMP)
        self.mav.robust_parsing = True
        self.gateway_addr = None
        self.inbox = []
        self.received = []

    def pump(self, timeout):
        r, _, _ = select.select([self.sock], [], [], max(0.0, timeout))
        if not r:
            return False
        while True:
            try:
                data, addr = self.sock.recvfrom(65536, socket.MSG_DONTWAIT)
            except BlockingIOError:
                return True
            self.gateway_addr = addr
            for m in self.mav.parse_buffer(data) or []:
                if m.get_type() != "BAD_DATA":
                    self.inbox.append(m)
                    self.received.append(m)

    def wait_type(self, mtype, timeout=5.0, cond=lambda m: True):
        deadline = time.monotonic() + timeout
        while True:
            for i, m in enumerate(self.inbox):
                if m.get_type() == mtype and cond(m):
                    return self.inbox.pop(i)
            left = deadline - time.monotonic()
            if left <= 0:
                return None
            self.pump(left)

    def send(self, msg):
        assert self.gateway_addr is not None, "no datagram from the gateway yet"
        self.sock.sendto(msg.pack(self.mav), self.gateway_addr)

    def close(self):
        self.sock.close()


@contextlib.contextmanager
def gcs_rig(tmp_path, *args, state_timeout=60):
    """Simulator peer, ground station, gateway with --gcs udpout to the ground station."""
    peer, gcs = Peer(), Gcs()
    gw = Gateway(
        peer.port, tmp_path, "--gcs", f"udpout:127.0.0.1:{gcs.port}", "--state-timeout", str(state_timeout), *args
    )
    try:
        peer.accept()
        hb = gcs.wait_type("HEARTBEAT", 5.0)
        assert hb is not None, "no HEARTBEAT on the ground-station link"
        yield peer, gcs, gw, hb
    finally:
        gw.stop()
        peer.close()
        gcs.close()


def test_gcs_heartbeat_telemetry_at_20hz_of_simulated_time_and_servo_outputs(tmp_path):
    with gcs_rig(tmp_path) as (peer, gcs, gw, hb):
        assert hb.type == mav2.MAV_TYPE_FIXED_WING
        assert hb.get_srcSystem() == 1 and hb.get_srcComponent() == 1, "the vehicle is 1:1 (autopilot)"
        assert hb.base_mode & mav2.MAV_MODE_FLAG_SAFETY_ARMED
        no_estimator(gcs)
        controls = {}
        n = 300  # 3 s of simulated time at 100 Hz, run as fast as the lockstep goes
        for k in range(n):
            t = 1_000_000 + k * 10_000
            controls[t] = np.array(step(peer, t, X).controls[:7])
            gcs.pump(0.0)
        gcs.pump(0.3)
        att = [m for m in gcs.received if m.get_type() == "ATTITUDE"]
        hud = [m for m in gcs.received if m.get_type() == "VFR_HUD"]
        raw = [m for m in gcs.received if m.get_type() == "SERVO_OUTPUT_RAW"]
        aos = [m for m in gcs.received if m.get_type() == "ACTUATOR_OUTPUT_STATUS"]
        span = (n - 1) * 0.01  # simulated seconds between the first and the last state
        # One per 50 ms of simulated time (every 5th state), the first state included.
        assert len(att) == len(hud) == len(raw) == len(aos) == 60, (len(att), len(hud), len(raw), len(aos))
        stamps = np.array([m.time_boot_ms for m in att]) / 1000.0
        assert np.all(np.diff(stamps) == pytest.approx(0.05)), "evenly spaced in simulated time"
        assert (len(att) - 1) / (stamps[-1] - stamps[0]) >= 10.0 and len(att) / span >= 10.0
        a = att[-1]
        assert (a.roll, a.pitch, a.yaw) == pytest.approx((ROLL, PITCH, YAW), abs=1e-4)
        h = hud[-1]
        assert h.airspeed == pytest.approx(AIRSPEED, rel=1e-3)
        assert h.heading == 30 and h.throttle == 0
        a_, b_ = np.radians(X[0]), np.radians(X[1])
        v_ned = R_BN @ (AIRSPEED * np.array([np.cos(a_) * np.cos(b_), np.sin(b_), np.sin(a_) * np.cos(b_)]))
        assert h.alt == 0.0 and h.climb == pytest.approx(-v_ned[2], abs=0.02)
        assert h.groundspeed == pytest.approx(np.hypot(v_ned[0], v_ned[1]), abs=0.02)
        # Servo outputs: PWM 1500 + 500·c of the command sent for that state; angles in degrees.
        for r in raw[-5:]:
            c = controls[r.time_usec]
            pwm = np.array([getattr(r, f"servo{i}_raw") for i in range(1, 8)])
            assert np.all(np.abs(pwm - (1500 + 500 * c)) <= 0.5 + 1e-6), (pwm, c)
            assert r.servo8_raw == 0
        for s in aos[-5:]:
            assert np.allclose(np.array(s.actuator[:7]) / SCALE, controls[s.time_usec], atol=1e-6)
        # The fault state, at 1 Hz: all effective, no failed servo.
        gcs.pump(1.2)
        effs = {m.name: m.value for m in gcs.received if m.get_type() == "NAMED_VALUE_FLOAT"}
        assert effs == {f"EFF_{i}": 1.0 for i in range(1, 8)}
        ints = {m.name: m.value for m in gcs.received if m.get_type() == "NAMED_VALUE_INT"}
        assert ints == {"SRV_OFF": 0, "SRV_STUCK": 0}
        # The simulator's link carries what it did before: no ground-station telemetry.
        peer.drain(0.2)
        kinds = {m.get_type() for m in peer.received}
        assert kinds <= {"HIL_ACTUATOR_CONTROLS", "ACTUATOR_OUTPUT_STATUS", "HEARTBEAT"}, kinds
        assert gw.alive()


def gcs_set(gcs, name, value, target=(1, 1), timeout=5.0):
    gcs.send(gcs.mav.param_set_encode(*target, name.encode(), value, mav2.MAV_PARAM_TYPE_REAL32))
    return gcs.wait_type("PARAM_VALUE", timeout, lambda m: m.param_id == name)


def no_estimator(gcs):
    """FDI = 0 from the ground station. These tests send synthetic states (a constant X, no
    plant behind it), which the on-board estimator (issue 11) rightly reads as surfaces
    that do nothing and declares faulty; the tests here are about the link."""
    pv = gcs_set(gcs, "FDI", 0.0)
    assert pv is not None and pv.param_value == 0.0
    gcs.received.clear()


# The parameters: EFF_1..7, RFTCA_RHO, CA_METHOD, REF_ALPHA_MAX, REF_P_MAX, REF_BETA_MAX,
# FDI and the read-only estimates EFF_HAT_1..7.
N_PARAMS = 20


def test_gcs_parameters_failure_injection_and_reallocation(tmp_path):
    with gcs_rig(tmp_path) as (peer, gcs, gw, _):
        no_estimator(gcs)
        for k in range(40):
            before = step(peer, 1 + k, X)
        before = np.array(before.controls[:7])
        assert np.all(before != 0.0)
        # The full list, each parameter once, with its index and the count.
        gcs.send(gcs.mav.param_request_list_encode(1, 0))
        values = {}
        for _ in range(N_PARAMS):
            pv = gcs.wait_type("PARAM_VALUE", 3.0)
            assert pv is not None and pv.param_count == N_PARAMS
            values[pv.param_index] = pv.param_id
        assert sorted(values) == list(range(N_PARAMS)) and values[6] == "EFF_7"
        # Set EFF_7 and read it back, from the ground station; the simulator's link reads the same.
        pv = gcs_set(gcs, "EFF_7", 0.8)
        assert pv is not None and pv.param_value == pytest.approx(0.8)
        txt = gcs.wait_type("STATUSTEXT", 3.0, lambda m: "EFF_7" in m.text)
        assert txt is not None and "0.8" in txt.text
        gcs.send(gcs.mav.param_request_read_encode(1, 1, b"EFF_7", -1))
        pv = gcs.wait_type("PARAM_VALUE", 3.0, lambda m: m.param_id == "EFF_7")
        assert pv is not None and pv.param_value == pytest.approx(0.8)
        peer.send(peer.mav.param_request_read_encode(1, 1, b"EFF_7", -1))
        pv = peer.wait_type("PARAM_VALUE", 3.0, lambda m: m.param_id == "EFF_7")
        assert pv is not None and pv.param_value == pytest.approx(0.8)
        # Addressed to another system or component: ignored.
        assert gcs_set(gcs, "EFF_6", 0.5, target=(9, 1), timeout=0.5) is None
        assert gcs_set(gcs, "EFF_6", 0.5, target=(1, 50), timeout=0.5) is None
        # INJECT_FAILURE from the ground station: OFF, servo 4.
        gcs.send(gcs.mav.command_long_encode(1, 1, MAV_CMD_INJECT_FAILURE, 0, 102, 1, 4, 0, 0, 0, 0))
        ack = gcs.wait_type("COMMAND_ACK", 3.0)
        assert ack is not None and ack.command == MAV_CMD_INJECT_FAILURE
        assert ack.result == mav2.MAV_RESULT_ACCEPTED
        assert (ack.target_system, ack.target_component) == (GCS_SYS, GCS_COMP)
        txt = gcs.wait_type("STATUSTEXT", 3.0, lambda m: "failure injected" in m.text)
        assert txt is not None and "servo 4 off" in txt.text
        # The fault state at once (older periodic ones may still be in the inbox).
        assert gcs.wait_type("NAMED_VALUE_INT", 3.0, lambda m: m.name == "SRV_OFF" and m.value == 1 << 3)
        assert gcs.wait_type("NAMED_VALUE_FLOAT", 3.0, lambda m: m.name == "EFF_4" and m.value == 0.0)
        assert gcs.wait_type("NAMED_VALUE_FLOAT", 3.0, lambda m: m.name == "EFF_7" and abs(m.value - 0.8) < 1e-6)
        # The simulator sees the effect: servo 4 travels to neutral at its rate and stays there,
        # the others take over (reallocation). The ACK went to the ground station only.
        for k in range(40):
            ctl = step(peer, 100 + k, X)
        after = np.array(ctl.controls[:7])
        assert after[3] == 0.0
        assert np.max(np.abs(np.delete(after - before, 3))) > 1e-3
        assert not [m for m in peer.received if m.get_type() == "COMMAND_ACK"]
        assert "failure injected: servo 4 off" in gw.text()
        # What arrives on the simulator's link is handled the same way, and the ground
        # station hears of it.
        peer.send(peer.mav.command_long_encode(1, 1, MAV_CMD_INJECT_FAILURE, 0, 102, 0, 4, 0, 0, 0, 0))
        ack = peer.wait_type("COMMAND_ACK", 3.0)
        assert ack is not None and ack.result == mav2.MAV_RESULT_ACCEPTED
        assert gcs.wait_type("STATUSTEXT", 3.0, lambda m: "servo 4 ok" in m.text) is not None
        assert gcs.wait_type("COMMAND_ACK", 0.3) is None, "the simulator's ACK stays on its link"
        assert gw.alive()


def test_gcs_hears_of_the_state_timeout_and_its_end(tmp_path):
    with gcs_rig(tmp_path, state_timeout=0.3) as (peer, gcs, gw, _):
        for k in range(5):
            step(peer, 1 + k, X)
        txt = gcs.wait_type("STATUSTEXT", 3.0, lambda m: "no state" in m.text)
        assert txt is not None and txt.severity == mav2.MAV_SEVERITY_CRITICAL
        hb = gcs.wait_type("HEARTBEAT", 2.5, lambda m: m.system_status == mav2.MAV_STATE_CRITICAL)
        assert hb is not None
        assert peer.wait_type("STATUSTEXT", 1.0, lambda m: "no state" in m.text) is not None, "as before"
        neutral = peer.wait_type("HIL_ACTUATOR_CONTROLS", 1.0)  # the surfaces to neutral, simulator only
        assert neutral is not None and all(v == 0.0 for v in neutral.controls)
        assert not [m for m in gcs.received if m.get_type() == "HIL_ACTUATOR_CONTROLS"]
        step(peer, 100, X)
        assert gcs.wait_type("STATUSTEXT", 2.0, lambda m: "resumed" in m.text) is not None
        assert gw.alive()


def test_gcs_is_served_while_the_simulator_is_away(tmp_path):
    """No simulator listening: the gateway keeps retrying it and the ground station still
    gets heartbeats and answers."""
    gcs = Gcs()
    nobody = free_udp_port()  # no TCP listener there either (a free UDP port is not proof; checked below)
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:
        assert probe.connect_ex(("127.0.0.1", nobody)) != 0
    gw = Gateway(nobody, tmp_path, "--gcs", f"udpout:127.0.0.1:{gcs.port}")
    try:
        assert gcs.wait_type("HEARTBEAT", 5.0) is not None
        gcs.send(gcs.mav.param_request_read_encode(1, 1, b"CA_METHOD", -1))
        pv = gcs.wait_type("PARAM_VALUE", 3.0, lambda m: m.param_id == "CA_METHOD")
        assert pv is not None and pv.param_value == 0.0
        assert gcs.wait_type("HEARTBEAT", 2.5) is not None, "heartbeats go on"
        assert "waiting for the simulator" in gw.text() and gw.alive()
    finally:
        gw.stop()
        gcs.close()


# ---------------------------------------------------------------- the lockstep is never held up
FLOODER = r"""
import os, socket, sys, time
os.environ["MAVLINK20"] = "1"
from pymavlink.dialects.v20 import common as mav2
port, seconds = int(sys.argv[1]), float(sys.argv[2])
mav = mav2.MAVLink(None, srcSystem=255, srcComponent=190)
burst = b"".join(m.pack(mav) for m in [
    mav.param_request_list_encode(1, 1),
    mav.heartbeat_encode(6, 8, 0, 0, 4),
    mav.command_long_encode(1, 1, 511, 0, 0, 0, 0, 0, 0, 0, 0),
    mav.param_request_read_encode(1, 1, b"EFF_1", -1),
]) + bytes(range(256))
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)  # a slow ground station: it never reads
s.bind(("127.0.0.1", 0))
end, sent = time.monotonic() + seconds, 0
while time.monotonic() < end:
    try:
        s.sendto(burst, ("127.0.0.1", port))
        sent += 1
    except OSError:
        pass
print(sent)
"""


def turnarounds(peer, n, t0):
    """Lockstep turnaround (s) of n states, as the simulator sees it: state sent → its answer."""
    out = []
    for k in range(n):
        t = time.perf_counter()
        step(peer, t0 + k, X)
        out.append(time.perf_counter() - t)
    return np.array(out)


def run_turnaround(tmp_path, n, *args, flood_port=None):
    peer = Peer()
    gw = Gateway(peer.port, tmp_path, "--state-timeout", "60", *args)
    flooder = None
    try:
        peer.accept()
        turnarounds(peer, 50, 1)  # warm-up
        if flood_port is not None:
            flooder = subprocess.Popen(
                [sys.executable, "-c", FLOODER, str(flood_port), "30"], stdout=subprocess.PIPE, text=True
            )
            time.sleep(0.5)
            assert flooder.poll() is None
        ta = turnarounds(peer, n, 1000)
        assert gw.alive()
        return ta, gw.text()
    finally:
        if flooder is not None:
            flooder.terminate()
            flooder.wait(timeout=5)
        gw.stop()
        peer.close()


def test_absent_slow_and_flooding_ground_stations_do_not_hold_up_the_lockstep(tmp_path):
    """Every state is answered, in order (step() checks it), with an absent ground station
    (udpout to a port nobody reads) and with a flooding one (udpin, a process sending as
    fast as it can: PARAM_REQUEST_LIST, which the gateway answers with 20 PARAM_VALUE into
    a socket never read, HEARTBEAT, COMMAND_LONG, PARAM_REQUEST_READ and garbage).

    Speed is reported, not asserted (the README's figures come from this print). What is
    asserted is structural: a link that blocked the lockstep (a send waiting on a full
    socket, a read waiting for a datagram) would hold every state for its timeout, so the
    median turnaround would be milliseconds to seconds; the loop serves the simulator first
    and gives the ground station at most 0.3 ms per pass, so the median stays near the
    0.2–0.3 ms of a run without one. The check allows 5 ms, twenty times that, so that
    load on a shared 2-core machine cannot fail it while a blocking link would."""
    n = 1000
    runs = {}
    (tmp_path / "none").mkdir()
    runs["none"], _ = run_turnaround(tmp_path / "none", n)
    nobody = free_udp_port()  # nobody listens there
    (tmp_path / "absent").mkdir()
    runs["absent"], _ = run_turnaround(tmp_path / "absent", n, "--gcs", f"udpout:127.0.0.1:{nobody}")
    port = free_udp_port()
    (tmp_path / "flood").mkdir()
    runs["flood"], log = run_turnaround(tmp_path / "flood", n, "--gcs", f"udpin:127.0.0.1:{port}", flood_port=port)
    assert "ground station at 127.0.0.1" in log, "the flood did reach the gateway"
    stats = {k: (np.median(v) * 1e3, np.percentile(v, 95) * 1e3, np.max(v) * 1e3) for k, v in runs.items()}
    print("turnaround ms (median, p95, max):", {k: tuple(round(x, 3) for x in v) for k, v in stats.items()})
    for k, v in runs.items():
        assert len(v) == n, f"{k}: {len(v)} of {n} states answered"
        assert stats[k][0] < 5.0, f"{k}: median turnaround {stats[k][0]:.2f} ms: the lockstep was held up"


# ---------------------------------------------------------------- MAVProxy
class MavProxy:
    """MAVProxy as the ground station, driven through a pipe on its standard input
    (no terminal, no console, no map, no saved state); its output is read line by line."""

    def __init__(self, port, workdir):
        self.lines = queue.Queue()
        self.seen = []
        self.proc = subprocess.Popen(
            [str(MAVPROXY), f"--master=udpin:127.0.0.1:{port}", "--no-state", "--source-system=255"],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            bufsize=1,
            cwd=workdir,
        )
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self):
        for line in self.proc.stdout:
            self.lines.put(line.rstrip("\n"))

    def cmd(self, text):
        self.proc.stdin.write(text + "\n")
        self.proc.stdin.flush()

    def expect(self, pattern, timeout=20.0):
        """The first line from now on matching pattern (a regex); None on timeout."""
        rx = re.compile(pattern)
        deadline = time.monotonic() + timeout
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                return None
            try:
                line = self.lines.get(timeout=left)
            except queue.Empty:
                return None
            self.seen.append(line)
            m = rx.search(line)
            if m:
                return m

    def stop(self):
        if self.proc.poll() is None:
            try:
                self.cmd("exit")
                self.proc.wait(timeout=5)
            except (OSError, subprocess.TimeoutExpired):
                self.proc.kill()
                self.proc.wait(timeout=5)


def test_mavproxy_sees_the_vehicle_fetches_sets_and_injects(tmp_path):
    """MAVProxy (scripts/requirements.txt) on the ground-station link, driven through its
    standard input, each command sent once the previous step shows in its output; the
    effects are checked on the simulator's side."""
    assert MAVPROXY.exists(), "scripts/setup installs MAVProxy into .venv"
    port = free_udp_port()
    peer = Peer()
    gw = Gateway(peer.port, tmp_path, "--gcs", f"udpout:127.0.0.1:{port}", "--state-timeout", "60")
    mp = MavProxy(port, tmp_path)
    try:
        peer.accept()
        for k in range(20):
            before = step(peer, 1 + k, X)
        # The heartbeat and the vehicle type.
        assert mp.expect(r"Detected vehicle 1:1 on link 0", 30.0), mp.seen
        mp.cmd("status HEARTBEAT")
        hb = mp.expect(r"HEARTBEAT \{type : (\d+), autopilot : (\d+)")
        assert hb and int(hb.group(1)) == mav2.MAV_TYPE_FIXED_WING, mp.seen
        # All parameters (MAVProxy tries MAVLink FTP first; the gateway's NAK sends it to
        # the parameter protocol at once).
        got = mp.expect(r"Received (\d+) parameters", 30.0)
        assert got and int(got.group(1)) == N_PARAMS, mp.seen
        # EFF_7 = 0.8, read back by MAVProxy and on the simulator's link.
        mp.cmd("param set EFF_7 0.8")
        assert mp.expect(r"RFTCA: EFF_7 = 0\.8"), mp.seen
        mp.cmd("param fetch EFF_7")
        mp.cmd("param show EFF_7")
        shown = mp.expect(r"^(?:.*> )?EFF_7\s+([0-9.]+)")
        assert shown and float(shown.group(1)) == pytest.approx(0.8), mp.seen
        peer.send(peer.mav.param_request_read_encode(1, 1, b"EFF_7", -1))
        pv = peer.wait_type("PARAM_VALUE", 3.0, lambda m: m.param_id == "EFF_7")
        assert pv is not None and pv.param_value == pytest.approx(0.8)
        # The failure command: OFF, servo 4. MAVProxy gets the ACK and the STATUSTEXT.
        mp.cmd(f"long {MAV_CMD_INJECT_FAILURE} 102 1 4")
        ack = mp.expect(r"COMMAND_ACK \{command : 420, result : (\d+)")
        assert ack and int(ack.group(1)) == mav2.MAV_RESULT_ACCEPTED, mp.seen
        assert mp.expect(r"failure injected: servo 4 off"), mp.seen
        # On the simulator's side: the gateway says so, and servo 4 goes to neutral.
        for k in range(40):
            ctl = step(peer, 100 + k, X)
        assert ctl.controls[3] == 0.0 and before.controls[3] != 0.0
        assert "failure injected: servo 4 off" in gw.text()
        assert gw.alive() and mp.proc.poll() is None
    finally:
        mp.stop()
        gw.stop()
        peer.close()

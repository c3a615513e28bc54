"""The MAVLink gateway against pymavlink playing a PX4-style simulator (issue 4).

The peer serves TCP on a free loopback port (the gateway connects to it, as to
PX4's simulator port 4560), runs the discrete ADMIRE plant of SPEC §1 in numpy
with ADMIRE's actuators by default (20 rad/s servo, rate and position limits;
`ideal=True` for the paper's δ = u, with the gateway's `--ideal-actuators`),
and steps in lockstep: MANUAL_CONTROL (references), HIL_STATE_QUATERNION (state),
then it waits for the one HIL_ACTUATOR_CONTROLS that answers that state and
applies its controls × surface scale to the plant.

Every wait is bounded; every test stops by itself.
"""

import contextlib
import math
import os
import pathlib
import random
import re
import select
import socket
import struct
import subprocess
import time

os.environ["MAVLINK20"] = "1"  # before pymavlink: MAVLink 2 out of the peer

import numpy as np  # noqa: E402
import pytest  # noqa: E402
from pymavlink.dialects.v10 import common as mav1  # noqa: E402
from pymavlink.dialects.v20 import common as mav2  # noqa: E402

ROOT = pathlib.Path(__file__).resolve().parents[2]
BINARY = ROOT / "target" / "release" / "gateway"

# ---------------------------------------------------------------- the plant (SPEC §1)
TS = 0.01
A = np.array(
    [
        [0.9947, 1.364e-4, 1.51e-7, 0.009727, -6.591e-7],
        [0, 0.9987, 2.207e-3, 0, -9.638e-3],
        [0, -0.1045, 0.99, 0, 0.006644],
        [0.02609, -2.812e-5, -3.177e-8, 0.9951, 1.387e-7],
        [0, 7.112e-3, -9.255e-4, 0, 0.9978],
    ]
)
BD = 1e-3 * np.array([1.0, 4.967, 7.724, 6.116, 8.005])
BV = np.array(
    [
        [5.039e-10, 4.872e-5, -2.199e-9],
        [1.105e-5, 0, -4.823e-5],
        [9.95e-3, 0, 3.244e-5],
        [-1.071e-10, 9.975e-3, 4.675e-10],
        [-4.65e-6, 0, 9.989e-3],
    ]
)
B = np.array(
    [
        [0.6031, -0.6031, -2.2849, -1.9574, 1.9574, 2.2849, 1.4871],
        [0.8266, 0.8266, -0.4628, -0.8107, -0.8107, -0.4628, 0.0024],
        [-0.2615, 0.2615, -0.0944, -0.1861, 0.1861, 0.0944, -0.8823],
    ]
)
U_MIN = np.array([-55, -55, -30, -30, -30, -30, -30.0])
U_MAX = np.array([25, 25, 30, 30, 30, 30, 30.0])
SCALE = np.maximum(np.abs(U_MIN), np.abs(U_MAX))  # normalised control 1 = this many deg
RATE_STEP = np.array([50, 50, 150, 150, 150, 150, 100.0]) * TS  # deg per sample (SPEC §1)
SERVO = math.exp(-20.0 * TS)  # first-order servo, 20 rad/s
# HIL_ACTUATOR_CONTROLS carries float32: each normalised control is within 2^-24 of
# the exact one, so a difference of two is within 2 · SCALE · 2^-24 deg of the exact one.
F32_DEG = 2 * SCALE * 2.0**-24
W_VARIANCE = 0.3
# MAV_CMD_INJECT_FAILURE is in common.xml upstream; pymavlink 2.4.43's common lacks the name.
MAV_CMD_INJECT_FAILURE = getattr(mav2, "MAV_CMD_INJECT_FAILURE", 420)

# Fixed, non-trivial attitude: the gateway must rotate NED velocity into the body frame.
ROLL, PITCH, YAW = math.radians(20), math.radians(5), math.radians(30)
AIRSPEED = 300.0  # m/s; HIL_STATE_QUATERNION velocities are int16 cm/s


def quat(roll, pitch, yaw):
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return [
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    ]


def dcm(q):  # body -> NED
    w, x, y, z = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


Q = quat(ROLL, PITCH, YAW)
R_BN = dcm(Q)


def references(t):
    """Stick steps, as a pilot gives them (the project's "steps" scenario, README):
    α 4° from 1 s, p 3°/s over 4–10 s (the fault at 6.5 s inside it), β −1.5° from 12 s."""
    alpha = 4.0 if 1 <= t < 11 else 0.0
    beta = -1.5 if t >= 12 else 0.0
    p = 3.0 if 4 <= t < 10 else 0.0
    return alpha, beta, p


def manual_axes(t):
    """References → MANUAL_CONTROL axes (±1000 = default full scale 10°, 30°/s, 5°),
    and the references they stand for after quantisation."""
    alpha, beta, p = references(t)
    x, y, r = round(alpha / 10 * 1000), round(p / 30 * 1000), round(beta / 5 * 1000)
    return (x, y, r), np.array([x * 10 / 1000, r * 5 / 1000, y * 30 / 1000])


def state_message(mav, time_usec, x, rates_nan=False):
    alpha, beta = math.radians(x[0]), math.radians(x[1])
    v_body = AIRSPEED * np.array([math.cos(alpha) * math.cos(beta), math.sin(beta), math.sin(alpha) * math.cos(beta)])
    v_ned = R_BN @ v_body
    vx, vy, vz = (int(round(c * 100)) for c in v_ned)
    p, q, r = (math.radians(c) for c in x[2:5])
    if rates_nan:
        p = float("nan")
    return mav.hil_state_quaternion_encode(
        time_usec, Q, p, q, r, 0, 0, 0, vx, vy, vz, int(AIRSPEED * 100), int(AIRSPEED * 100), 0, 0, 0
    )


# ---------------------------------------------------------------- the peer
class Peer:
    """A pymavlink "simulator": listens on loopback, one client at a time."""

    def __init__(self, port=0):
        self.server = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self.server.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.server.bind(("127.0.0.1", port))
        self.server.listen(1)
        self.port = self.server.getsockname()[1]
        self.conn = None
        self.mav = mav2.MAVLink(None, srcSystem=200, srcComponent=1)
        self.mav.robust_parsing = True
        self.inbox = []
        self.received = []  # every message, in order

    def accept(self, timeout=15.0):
        self.server.settimeout(timeout)
        self.conn, _ = self.server.accept()
        self.conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self.conn.settimeout(None)
        return self

    def send(self, msg):
        self.conn.sendall(msg.pack(self.mav))

    def send_raw(self, data):
        self.conn.sendall(data)

    def _pump(self, timeout):
        r, _, _ = select.select([self.conn], [], [], max(0.0, timeout))
        if not r:
            return False
        data = self.conn.recv(65536)
        if not data:
            raise ConnectionError("gateway closed the connection")
        msgs = self.mav.parse_buffer(data) or []
        for m in msgs:
            if m.get_type() != "BAD_DATA":
                self.inbox.append(m)
                self.received.append(m)
        return True

    def wait(self, pred, timeout=5.0):
        """First message in the inbox satisfying pred (earlier ones stay); None on timeout."""
        deadline = time.monotonic() + timeout
        while True:
            for i, m in enumerate(self.inbox):
                if pred(m):
                    return self.inbox.pop(i)
            left = deadline - time.monotonic()
            if left <= 0:
                return None
            self._pump(left)

    def wait_type(self, mtype, timeout=5.0, cond=lambda m: True):
        return self.wait(lambda m: m.get_type() == mtype and cond(m), timeout)

    def drain(self, seconds):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self._pump(end - time.monotonic())

    def close_client(self):
        if self.conn is not None:
            self.conn.close()
            self.conn = None
        self.inbox.clear()

    def close(self):
        self.close_client()
        self.server.close()


class Gateway:
    def __init__(self, port, tmp_path, *args):
        if not BINARY.exists():
            subprocess.run(["cargo", "build", "--release", "-p", "gateway"], cwd=ROOT, check=True, timeout=1800)
        self.log_path = tmp_path / f"gateway-{port}.log"
        self.log = open(self.log_path, "wb")
        cmd = [str(BINARY), "--sim", f"tcpout:127.0.0.1:{port}", "--log-level", "info", *args]
        self.proc = subprocess.Popen(cmd, stdout=self.log, stderr=subprocess.STDOUT)

    def alive(self):
        return self.proc.poll() is None

    def text(self):
        self.log.flush()
        return self.log_path.read_text(errors="replace")

    def rss_kib(self):
        for line in pathlib.Path(f"/proc/{self.proc.pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
        return 0

    def stop(self):
        if self.alive():
            self.proc.terminate()
            try:
                self.proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=5)
        self.log.close()


@contextlib.contextmanager
def make_rig(tmp_path, *args):
    """A peer on a free port and a gateway connected to it."""
    peer = Peer()
    gw = Gateway(peer.port, tmp_path, *args)
    try:
        peer.accept()
        yield peer, gw
    finally:
        gw.stop()
        peer.close()


@pytest.fixture
def rig(tmp_path):
    with make_rig(tmp_path) as r:
        yield r


@pytest.fixture
def patient_rig(tmp_path):
    """As rig, with a state timeout long enough for tests that do not stream states."""
    with make_rig(tmp_path, "--state-timeout", "60") as r:
        yield r


def step(peer, time_usec, x, timeout=5.0, **kw):
    """One lockstep exchange: the answer must be the next HIL_ACTUATOR_CONTROLS, for this state."""
    peer.send(state_message(peer.mav, time_usec, x, **kw))
    ctl = peer.wait_type("HIL_ACTUATOR_CONTROLS", timeout)
    assert ctl is not None, f"no HIL_ACTUATOR_CONTROLS for state t={time_usec}"
    assert ctl.time_usec == time_usec, f"lockstep broken: answer for t={ctl.time_usec}, sent t={time_usec}"
    assert ctl.flags & 1, "LOCKSTEP flag not set"
    assert ctl.mode & 128, "mode not armed"
    return ctl


def set_param(peer, name, value, timeout=5.0):
    peer.send(peer.mav.param_set_encode(1, 1, name.encode(), value, mav2.MAV_PARAM_TYPE_REAL32))
    return peer.wait_type("PARAM_VALUE", timeout, lambda m: m.param_id == name)


def inject(peer, kind, instance, unit=102, timeout=5.0):
    peer.send(peer.mav.command_long_encode(1, 1, MAV_CMD_INJECT_FAILURE, 0, unit, kind, instance, 0, 0, 0, 0))
    return peer.wait_type("COMMAND_ACK", timeout, lambda m: m.command == MAV_CMD_INJECT_FAILURE)


# ---------------------------------------------------------------- the closed loop
DURATION = 14.0  # s: α and p pulses, the fault at 6.5 s inside the roll pulse, β pulse from 12 s
FAULT_T = 6.5
SEED = 7


def closed_loop(peer, fault=None, tell_gateway=True, method=None, ideal=False, duration=DURATION, deltas=None,
                statustexts=None):
    """Fly `duration` seconds in lockstep. fault: None | "case1" (δrie lost, δr 20 % damaged)
    | "stuck6" (δloe stuck where it is). ideal: the plant applies u itself (the paper's
    actuators), else ADMIRE's servos with rate and position limits (their positions are
    appended to `deltas` when given; STATUSTEXTs received by the answer to state k are moved
    to `statustexts` as (k, text) when given). Returns the tracking errors y − r (steps × 3),
    the controls received, and the step at which the fault began."""
    rng = np.random.default_rng(SEED)
    if method is not None:
        pv = set_param(peer, "CA_METHOD", float(method))
        assert pv is not None and pv.param_value == method
    n = int(round(duration / TS))
    x = np.zeros(5)
    delta = np.zeros(7)  # surfaces at neutral
    eff = np.ones(7)
    errors, controls = [], []
    fault_k = None
    for k in range(n):
        t = k * TS
        if fault is not None and fault_k is None and t > FAULT_T:
            fault_k = k
            if fault == "case1":
                eff = np.array([1, 1, 1, 0, 1, 1, 0.8])  # the true fault, in the plant
                if tell_gateway:
                    ack = inject(peer, 1, 4)  # OFF, servo 4 (δrie)
                    assert ack is not None and ack.result == mav2.MAV_RESULT_ACCEPTED, ack
                    pv = set_param(peer, "EFF_7", 0.8)
                    assert pv is not None and abs(pv.param_value - 0.8) < 1e-6
            elif fault == "stuck6":
                ack = inject(peer, 2, 6)  # STUCK, servo 6 (δloe): the gateway holds it
                assert ack is not None and ack.result == mav2.MAV_RESULT_ACCEPTED, ack
        axes, r_q = manual_axes(t)
        peer.send(peer.mav.manual_control_encode(1, axes[0], axes[1], 0, axes[2], 0))
        ctl = step(peer, 1 + k * 10_000, x)
        if statustexts is not None:
            statustexts.extend((k, m.text) for m in peer.inbox if m.get_type() == "STATUSTEXT")
            peer.inbox[:] = [m for m in peer.inbox if m.get_type() != "STATUSTEXT"]
        c = np.array(ctl.controls[:7], dtype=float)
        assert np.all(np.abs(c) <= 1.0 + 1e-6)
        assert all(v == 0.0 for v in ctl.controls[7:])
        controls.append(c)
        errors.append(x[[0, 1, 2]] - r_q)
        u = c * SCALE
        if ideal:
            delta = u
        else:
            new = servo_step(delta, u)
            assert np.all(np.abs(new - delta) <= RATE_STEP + 1e-12)
            delta = new
        if deltas is not None:
            deltas.append(delta)
        w = rng.normal(0.0, math.sqrt(W_VARIANCE))
        x = A @ x + BV @ (B @ (eff * delta)) + BD * w
    # Nothing more than one answer per state: no stray actuator messages afterwards.
    peer.drain(0.2)
    extra = [m for m in peer.inbox if m.get_type() == "HIL_ACTUATOR_CONTROLS"]
    assert not extra, f"{len(extra)} HIL_ACTUATOR_CONTROLS beyond one per state"
    return np.array(errors), np.array(controls), fault_k


def servo_step(delta, u):
    """ADMIRE's actuators (SPEC §1): first-order lag, then rate, then position limits."""
    d = SERVO * delta + (1 - SERVO) * u
    d = np.clip(d, delta - RATE_STEP, delta + RATE_STEP)
    return np.clip(d, U_MIN, U_MAX)


def rms(e):
    return np.sqrt(np.mean(e**2, axis=0))


@pytest.fixture(scope="module")
def fault_free(tmp_path_factory):
    """The fault-free flight with physical actuators: ADMIRE's servos, rate and position
    limits in the plant, the gateway's defaults (rate-limited allocation)."""
    peer = Peer()
    gw = Gateway(peer.port, tmp_path_factory.mktemp("free"))
    try:
        peer.accept()
        errors, controls, _ = closed_loop(peer)
        assert gw.alive()
        return errors, controls
    finally:
        gw.stop()
        peer.close()


def post_fault_ratio(errors, free_errors, k0):
    """RMS tracking error faulty / fault-free per output (α, β, p), over the same steps
    after the fault: before it the two runs are identical (same references, same seed)."""
    return rms(errors[k0:]) / rms(free_errors[k0:])


def reference_rms():
    r = np.array([manual_axes(k * TS)[1] for k in range(int(round(DURATION / TS)))])
    return rms(r)


def test_closed_loop_fault_free_tracks(fault_free):
    errors, controls = fault_free
    # It does track: the RMS error per axis is a fraction of the reference's own RMS.
    # Not tracking at all gives 1; a step followed with an effective lag τ over T seconds
    # gives about √(τ/2T): 0.3 for α and p (T ≈ 6–10 s), 0.4 for β (its step comes 2 s
    # before the end), with τ ≈ 0.6 s (prefilter 0.3 s plus the loop's response).
    ratio = rms(errors) / reference_rms()
    print(f"\nfault-free: RMS error / RMS reference (α, β, p) = {np.round(ratio, 3)}")
    assert np.all(ratio < 0.6), ratio
    assert np.max(np.abs(controls)) > 0.005, "surfaces never moved"


def test_closed_loop_case1_failure_acknowledged_and_reallocated(rig, fault_free):
    peer, gw = rig
    free_errors, free_controls = fault_free
    errors, controls, k0 = closed_loop(peer, fault="case1")
    assert k0 is not None
    # Reallocated: δrie (channel 3) at neutral from the fault on, the others take over.
    assert np.all(controls[k0:, 3] == 0.0)
    assert np.max(np.abs(controls[k0:] - free_controls[k0:])) > 1e-3
    ratio = post_fault_ratio(errors, free_errors, k0)
    print(f"\ncase 1 told: post-fault RMS ratio (α, β, p) = {np.round(ratio, 3)}")
    assert np.all(ratio <= 1.25), f"post-fault RMS ratio (α, β, p) = {ratio}"
    assert "failure injected: servo 4 off" in gw.text()
    assert gw.alive()


def test_closed_loop_stuck_surface_is_held_and_compensated(rig, fault_free):
    peer, gw = rig
    free_errors, _ = fault_free
    errors, controls, k0 = closed_loop(peer, fault="stuck6")
    held = controls[k0:, 5]
    assert np.all(held == held[0]), "stuck servo moved"
    assert held[0] != 0.0, "stuck at neutral makes a weak test: the fault should hit a deflected surface"
    ratio = post_fault_ratio(errors, free_errors, k0)
    print(f"\nδloe stuck: post-fault RMS ratio (α, β, p) = {np.round(ratio, 3)}")
    assert np.all(ratio <= 1.25), f"post-fault RMS ratio (α, β, p) = {ratio}"
    assert gw.alive()


def test_untold_fault_with_pinv_is_measurably_worse(rig, fault_free, tmp_path):
    """The same plant fault, the gateway not told and on the nominal pseudo-inverse
    (CA_METHOD 1), tracks measurably worse than RFTCA told about it: by more than 0.02 in
    the worst axis' post-fault RMS ratio, several times its spread over seeds."""
    peer, gw = rig
    free_errors, _ = fault_free
    pv = set_param(peer, "FDI", 0.0)  # not told and no on-board estimator (on by default)
    assert pv is not None and pv.param_value == 0.0
    errors, _, k0 = closed_loop(peer, fault="case1", tell_gateway=False, method=1)
    untold = post_fault_ratio(errors, free_errors, k0)
    (tmp_path / "told").mkdir()
    with make_rig(tmp_path / "told") as (peer2, _):
        errors2, _, k2 = closed_loop(peer2, fault="case1")
    told = post_fault_ratio(errors2, free_errors, k2)
    print(f"\nnot told, pinv: {np.round(untold, 3)}; told, RFTCA: {np.round(told, 3)}")
    assert np.max(untold) > np.max(told) + 0.02, f"pinv not told {untold}, RFTCA told {told}"


def test_told_nothing_the_onboard_estimator_isolates_and_reallocates(rig, fault_free):
    """Issue 11: the plant loses δrie and the rudder is 80 % effective at 6.5 s; the
    gateway is told nothing, with its on-board estimator on (the default; PARAM_SET FDI = 1
    here to make it explicit). It declares servo 4 faulty by STATUSTEXT
    within 2 s, publishes EFF_HAT_4 near the plant's 0, and tracks with a post-fault RMS
    ratio ≤ 1.3 against the fault-free flight."""
    peer, gw = rig
    free_errors, _ = fault_free
    pv = set_param(peer, "FDI", 1.0)
    assert pv is not None and pv.param_value == 1.0
    texts = []
    errors, _, k0 = closed_loop(peer, fault="case1", tell_gateway=False, statustexts=texts)
    ratio = post_fault_ratio(errors, free_errors, k0)
    print(f"\ntold nothing, FDI on: post-fault RMS ratio (α, β, p) = {np.round(ratio, 3)}")
    assert np.all(ratio <= 1.3), f"post-fault RMS ratio (α, β, p) = {ratio}"
    faults = [(k, t) for k, t in texts if "FDI" in t]
    assert faults and "servo 4 fault" in faults[0][1], texts
    delay = (faults[0][0] - k0) * TS
    print(f"gateway: servo 4 declared {delay:.2f} s after the onset; post-fault RMS ratio {ratio}")
    assert 0 <= delay <= 2.0, delay
    assert all("servo 4" in t for _, t in faults), faults
    peer.send(peer.mav.param_request_read_encode(1, 1, b"EFF_HAT_4", -1))
    pv = peer.wait_type("PARAM_VALUE", 5.0, lambda m: m.param_id == "EFF_HAT_4")
    assert pv is not None and pv.param_value < 0.15, pv
    assert "RFTCA FDI: servo 4 fault" in gw.text()
    assert gw.alive()


@pytest.mark.parametrize("fault", ["case1", "stuck6"])
def test_physical_actuators_rate_limited_at_every_sample(rig, fault):
    """The gateway's defaults against the plant with ADMIRE's actuators, through a servo
    failure: no command moves more than rate·Ts in a sample (u(−1) = neutral), up to the
    float32 of HIL_ACTUATOR_CONTROLS, and the plant's surfaces move no faster. A short
    flight (the shipped gains are tuned for ideal actuators): the bound, not tracking."""
    peer, gw = rig
    deltas = []
    _, controls, k0 = closed_loop(peer, fault=fault, duration=8.0, deltas=deltas)
    assert k0 is not None
    u = controls * SCALE
    du = np.abs(np.diff(np.vstack([np.zeros(7), u]), axis=0))
    assert np.all(du <= RATE_STEP + 1e-9 + F32_DEG), np.max(du / RATE_STEP)
    assert np.max(du / RATE_STEP) > 0.999, "the rate window never bound: a weak test"
    dd = np.abs(np.diff(np.vstack([np.zeros(7), np.array(deltas)]), axis=0))
    assert np.all(dd <= RATE_STEP + 1e-9)
    assert "rate-limited actuators" in gw.text()
    assert gw.alive()


# ---------------------------------------------------------------- protocol
def test_heartbeat_parameters_and_command_answers(patient_rig):
    peer, gw = patient_rig
    hb = peer.wait_type("HEARTBEAT", 3.0)
    assert hb is not None and hb.type == mav2.MAV_TYPE_FIXED_WING
    assert hb.base_mode & mav2.MAV_MODE_FLAG_SAFETY_ARMED
    peer.drain(3.0)  # 1 Hz: three more in three seconds (give or take one for scheduling)
    beats = [m for m in peer.inbox if m.get_type() == "HEARTBEAT"]
    assert 2 <= len(beats) <= 4, f"{len(beats)} heartbeats in 3 s"
    peer.inbox.clear()
    peer.send(peer.mav.param_request_list_encode(1, 1))
    names = set()
    for _ in range(12):
        pv = peer.wait_type("PARAM_VALUE", 3.0)
        assert pv is not None
        names.add(pv.param_id)
    assert names == {f"EFF_{i}" for i in range(1, 8)} | {
        "RFTCA_RHO",
        "CA_METHOD",
        "REF_ALPHA_MAX",
        "REF_P_MAX",
        "REF_BETA_MAX",
    }
    peer.send(peer.mav.param_request_read_encode(1, 1, b"RFTCA_RHO", -1))
    pv = peer.wait_type("PARAM_VALUE", 3.0, lambda m: m.param_id == "RFTCA_RHO")
    assert pv is not None and abs(pv.param_value - 0.1) < 1e-6
    # Out of range: refused, the old value answered.
    pv = set_param(peer, "EFF_2", 1.5)
    assert pv is not None and pv.param_value == 1.0
    pv = set_param(peer, "CA_METHOD", 9.0)
    assert pv is not None and pv.param_value == 0.0
    pv = set_param(peer, "RFTCA_RHO", 0.2)
    assert pv is not None and abs(pv.param_value - 0.2) < 1e-6
    # Failure injection: unsupported unit, unsupported type, bad instance.
    # The reason code is in result_param2 (1 unit, 2 type, 3 instance), the words in a STATUSTEXT.
    ack = inject(peer, 1, 1, unit=101)
    assert ack is not None and (ack.result, ack.result_param2) == (mav2.MAV_RESULT_UNSUPPORTED, 1)
    ack = inject(peer, 5, 1)
    assert ack is not None and (ack.result, ack.result_param2) == (mav2.MAV_RESULT_UNSUPPORTED, 2)
    ack = inject(peer, 1, 9)
    assert ack is not None and (ack.result, ack.result_param2) == (mav2.MAV_RESULT_DENIED, 3)
    assert (ack.target_system, ack.target_component) == (200, 1), "the ACK is addressed to the sender"
    txt = peer.wait_type("STATUSTEXT", 3.0, lambda m: "instance" in m.text)
    assert txt is not None, "the refusal says why"
    # OFF for all, then OK for all: the surfaces go to neutral, then move again.
    assert inject(peer, 1, 0).result == mav2.MAV_RESULT_ACCEPTED
    ctl = step(peer, 10, [1.0, 0.5, 2.0, 0, 0])
    assert all(v == 0.0 for v in ctl.controls[:7])
    assert inject(peer, 0, 0).result == mav2.MAV_RESULT_ACCEPTED
    ctl = step(peer, 20, [1.0, 0.5, 2.0, 0, 0])
    assert any(v != 0.0 for v in ctl.controls[:7])
    status = peer.wait_type("ACTUATOR_OUTPUT_STATUS", 3.0, lambda m: m.time_usec == 20)
    assert status is not None and status.active == 0x7F
    assert np.allclose(np.array(status.actuator[:7]) / SCALE, ctl.controls[:7], atol=1e-6)
    assert gw.alive()


# ---------------------------------------------------------------- faults at the gateway
def test_garbage_bad_crc_unknown_ids_v1_and_a_flood(patient_rig):
    peer, gw = patient_rig
    step(peer, 1, [1.0, 0, 0, 0, 0])
    rss0 = gw.rss_kib()
    rnd = random.Random(3)
    # Random bytes, rich in start markers.
    junk = bytes(rnd.choice([0xFD, 0xFE, rnd.randrange(256)]) for _ in range(200_000))
    peer.send_raw(junk)
    # A good frame with a corrupted CRC, and a truncated one.
    good = state_message(peer.mav, 2, [1.0, 0, 0, 0, 0]).pack(peer.mav)
    peer.send_raw(good[:-1] + bytes([good[-1] ^ 0xFF]))
    peer.send_raw(good[: len(good) // 2])
    # A well-formed MAVLink 2 frame with an id no dialect has.
    body = bytes([4, 0, 0, 0, 200, 1, 0xDE, 0xBC, 0x0A]) + b"abcd"
    crc = mav2.x25crc(body)
    crc.accumulate(bytes([0]))
    peer.send_raw(bytes([0xFD]) + body + struct.pack("<H", crc.crc))
    # A flood: 20,000 messages the gateway must read and discard or store.
    flood = b"".join(peer.mav.heartbeat_encode(1, 0, 0, 0, 4).pack(peer.mav) for _ in range(10_000))
    flood += b"".join(peer.mav.manual_control_encode(1, 0, 0, 0, 0, 0).pack(peer.mav) for _ in range(10_000))
    peer.send_raw(flood)
    # Still serving: the next state is answered, in lockstep.
    step(peer, 3, [1.0, 0, 0, 0, 0], timeout=10.0)
    # A MAVLink 1 state (pymavlink's default protocol) is accepted too.
    v1 = mav1.MAVLink(None, srcSystem=200, srcComponent=1)
    peer.send_raw(state_message(v1, 4, [1.0, 0, 0, 0, 0]).pack(v1))
    ctl = peer.wait_type("HIL_ACTUATOR_CONTROLS", 5.0)
    assert ctl is not None and ctl.time_usec == 4
    for k in range(5, 50):
        step(peer, k, [1.0, 0, 0, 0, 0])
    assert gw.alive()
    assert gw.rss_kib() - rss0 < 20_000, f"memory grew from {rss0} to {gw.rss_kib()} KiB"


def test_nan_and_out_of_range_state_is_ignored_and_the_last_command_stands(patient_rig):
    peer, gw = patient_rig
    good = step(peer, 1, [2.0, 0.5, 3.0, 0.0, 0.0])
    bad = step(peer, 2, [2.0, 0.5, 3.0, 0.0, 0.0], rates_nan=True)
    assert list(bad.controls) == list(good.controls)
    # A zero quaternion and an impossible rate: ignored as well.
    peer.send(peer.mav.hil_state_quaternion_encode(3, [0, 0, 0, 0], 0, 0, 0, 0, 0, 0, 30000, 0, 0, 0, 0, 0, 0, 0))
    c3 = peer.wait_type("HIL_ACTUATOR_CONTROLS", 5.0)
    assert c3 is not None and c3.time_usec == 3 and list(c3.controls) == list(good.controls)
    peer.send(peer.mav.hil_state_quaternion_encode(4, Q, 500.0, 0, 0, 0, 0, 0, 30000, 0, 0, 0, 0, 0, 0, 0))
    c4 = peer.wait_type("HIL_ACTUATOR_CONTROLS", 5.0)
    assert c4 is not None and c4.time_usec == 4 and list(c4.controls) == list(good.controls)
    # The next good state is used again.
    again = step(peer, 5, [-2.0, 0.0, -3.0, 0.0, 0.0])
    assert list(again.controls) != list(good.controls)
    text = gw.text()
    assert "ignored" in text and "3 ignored so far" in text
    assert gw.alive()


def test_simulator_restart_gateway_reconnects(tmp_path):
    peer = Peer()
    port = peer.port
    gw = Gateway(port, tmp_path)
    try:
        peer.accept()
        for k in range(50):
            step(peer, 1 + k, [1.0, 0, 0.5, 0, 0])
        peer.close()  # the simulator goes away, listening socket and all
        time.sleep(0.5)
        peer = Peer(port)  # and comes back on the same port
        peer.accept(timeout=10.0)
        for k in range(50):
            step(peer, 1000 + k, [1.0, 0, 0.5, 0, 0])
        deadline = time.monotonic() + 5
        while "reconnected" not in gw.text() and time.monotonic() < deadline:
            time.sleep(0.05)
        assert re.search(r"simulator connection lost.*reconnecting", gw.text())
        assert "reconnected to the simulator" in gw.text()
        assert gw.alive()
    finally:
        gw.stop()
        peer.close()


def test_silent_simulator_neutral_statustext_then_serving_again(tmp_path):
    peer = Peer()
    gw = Gateway(peer.port, tmp_path, "--state-timeout", "0.3")
    try:
        peer.accept()
        for k in range(20):
            last = step(peer, 1 + k, [3.0, 1.0, 5.0, 0, 0])
        assert any(v != 0.0 for v in last.controls[:7])
        t0 = time.monotonic()
        txt = peer.wait_type("STATUSTEXT", 3.0, lambda m: "no state" in m.text)
        assert txt is not None, "no STATUSTEXT on a silent simulator"
        assert 0.25 < time.monotonic() - t0 < 1.5
        neutral = peer.wait_type("HIL_ACTUATOR_CONTROLS", 1.0)
        assert neutral is not None and all(v == 0.0 for v in neutral.controls)
        # Heartbeats go on while the simulator is silent.
        assert peer.wait_type("HEARTBEAT", 2.5) is not None
        assert "surfaces to neutral" in gw.text()
        # The simulator speaks again: served again.
        ctl = step(peer, 100, [3.0, 1.0, 5.0, 0, 0])
        assert any(v != 0.0 for v in ctl.controls[:7])
        assert peer.wait_type("STATUSTEXT", 2.0, lambda m: "resumed" in m.text) is not None
        assert gw.alive()
    finally:
        gw.stop()
        peer.close()


def test_udpout_link_serves_in_lockstep(tmp_path):
    """--sim udpout: the gateway sends to the simulator's UDP port and answers from its own."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    port = sock.getsockname()[1]
    log = open(tmp_path / "gateway-udp.log", "wb")
    proc = subprocess.Popen(
        [str(BINARY), "--sim", f"udpout:127.0.0.1:{port}", "--state-timeout", "60"], stdout=log, stderr=subprocess.STDOUT
    )
    mav = mav2.MAVLink(None, srcSystem=200, srcComponent=1)
    mav.robust_parsing = True
    try:
        sock.settimeout(5.0)
        data, gateway_addr = sock.recvfrom(65536)  # the first heartbeat tells where the gateway is
        assert any(m.get_type() == "HEARTBEAT" for m in mav.parse_buffer(data) or [])
        for k in range(20):
            sock.sendto(state_message(mav, 100 + k, [1.0, 0, 1.0, 0, 0]).pack(mav), gateway_addr)
            deadline = time.monotonic() + 5.0
            got = None
            while got is None and time.monotonic() < deadline:
                data, _ = sock.recvfrom(65536)
                for m in mav.parse_buffer(data) or []:
                    if m.get_type() == "HIL_ACTUATOR_CONTROLS":
                        got = m
            assert got is not None and got.time_usec == 100 + k
        assert proc.poll() is None
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=5)
        log.close()
        sock.close()

"""The JSBSim ADMIRE (issue 10, items 1, 2 and 4): generated model, JSBSim's own
linearisation against SPEC §1, the bridge's protocol, and the gateway flying it.

The flights start sim/jsbsim/bridge.py (the simulator, a TCP server on a free port) and
target/release/gateway (--sim tcpout:127.0.0.1:PORT) as subprocesses; every one is
bounded in time. The manoeuvre: α 3 deg, p ±20 deg/s (a 40 deg bank and back), β 1 deg,
0.5 s ramps, 14 s; faults at 6.5 s, in the return roll.
"""

import math
import os
import pathlib
import re
import socket
import subprocess
import sys
import time
import xml.etree.ElementTree as ET

os.environ["MAVLINK20"] = "1"

import numpy as np  # noqa: E402
import pytest  # noqa: E402
import scipy.linalg  # noqa: E402
from pymavlink.dialects.v20 import common as mav2  # noqa: E402

ROOT = pathlib.Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "sim" / "jsbsim"))
import admire_model as am  # noqa: E402
import fly  # noqa: E402
import linearise  # noqa: E402
from plant import Admire  # noqa: E402

FAULT_T = 6.5
SPEC = am.airframe()


# ---------------------------------------------------------------- the model (item 1)
@pytest.fixture(scope="module")
def lin():
    return linearise.compare()


def test_jsbsim_jacobian_matches_spec_in_continuous_time(lin):
    """FGLinearization (JSBSim's own Jacobian) about the trim vs A_c = logm(A)/Ts, and the
    surface Jacobian vs B̄_c = Φ⁻¹ Bv B. What is left in A is the Earth's rotation
    (7.3e-5 rad/s) and curvature, which JSBSim has and SPEC §1 does not."""
    a_j, a_c, b_j, b_c, _ = lin
    e = linearise.errors(a_j, a_c, b_j, b_c)
    print(f"\nmax |ΔA| = {e['A_abs']:.2e} ({e['A_rel']:.1e} relative), "
          f"max |ΔB| = {e['B_abs']:.2e} ({e['B_rel']:.1e} relative)")
    assert e["A_abs"] < 3e-4 and e["A_rel"] < 3e-5, e
    assert e["B_abs"] < 1e-6 and e["B_rel"] < 1e-6, e
    # The modes: the unstable short period 1.0773 /s included.
    ev_j = np.sort_complex(np.linalg.eigvals(a_j))
    ev_c = np.sort_complex(np.linalg.eigvals(a_c))
    assert np.max(np.abs(ev_j - ev_c)) < 1e-3
    assert np.max(ev_j.real) > 1.0


def test_jsbsim_jacobian_discretised_is_spec_discrete_model(lin):
    """Independent of the inversion: JSBSim's Jacobian, discretised with ZOH at Ts, gives
    SPEC §1's printed A and Bv·B back (within the printed digits and the Earth-rate terms)."""
    a_j, _, b_j, _, _ = lin
    ts = SPEC["ts"]
    m = np.zeros((12, 12))
    m[:5, :5], m[:5, 5:] = a_j * ts, b_j * ts
    e = scipy.linalg.expm(m)
    a_d, b_d = e[:5, :5], e[:5, 5:]
    a, bbar = np.array(SPEC["a"]), np.array(SPEC["bv"]) @ np.array(SPEC["b"])
    print(f"\ndiscrete: max |ΔA| = {np.abs(a_d - a).max():.2e}, max |ΔB̄| = {np.abs(b_d - bbar).max():.2e}")
    assert np.abs(a_d - a).max() < 3e-6
    assert np.abs(b_d - bbar).max() < 1e-6 * np.abs(bbar).max()


def test_generated_definition_carries_admire_data_and_seven_surfaces(tmp_path):
    m = am.generate(tmp_path)
    root = ET.parse(tmp_path / "aircraft" / "admire" / "admire.xml").getroot()
    assert "GENERATED" in (tmp_path / "aircraft" / "admire" / "admire.xml").read_text()[:200]
    p = Admire(root=tmp_path)
    f = p.fdm
    assert abs(f["inertia/mass-slugs"] * 14.5939029 - 9100) < 1.0
    for k, v in (("ixx", 21000), ("iyy", 81000), ("izz", 101000)):
        assert abs(f[f"inertia/{k}-slugs_ft2"] / am.KGM2_TO_SLUGFT2 - v) < 1.0
    assert abs(f["metrics/Sw-sqft"] * 0.3048**2 - 45.0) < 1e-3
    assert abs(f["position/h-sl-ft"] * 0.3048 - 3000) < 1.0
    assert abs(f["velocities/mach"] - 0.22) < 1e-6
    actuators = root.findall(".//actuator")
    assert len(actuators) == 7
    for a, s in zip(actuators, SPEC["surfaces"]):
        assert float(a.find("lag").text) == s["bandwidth"]
        assert float(a.find("rate_limit").text) == s["rate"]
        assert (float(a.find("clipto/min").text), float(a.find("clipto/max").text)) == (s["min"], s["max"])
    # Each surface has its own effectiveness property, and only its own column follows it.
    b0 = p.surface_jacobian()
    for i in range(1, 8):
        p.set_effectiveness(i, 0.5)
        b = p.surface_jacobian()
        p.set_effectiveness(i, 1.0)
        expect = b0.copy()
        expect[:, i - 1] *= 0.5
        assert np.allclose(b, expect, rtol=1e-8, atol=1e-12), i
    assert abs(math.degrees(m.alpha0) - 12.91) < 0.01


def test_trim_holds_and_servos_are_admire_s():
    """Surfaces neutral: level flight at α0 stays (the trim is an equilibrium of JSBSim).
    A servo: first order at 20 rad/s, then 50 deg/s for a canard, then its position limit."""
    p = Admire()
    v0 = p.airspeed()
    for _ in range(200):
        p.step()
    assert np.abs(p.x()).max() < 1e-3, p.x()
    assert abs(p.airspeed() - v0) < 1e-3
    # Small step on the rudder (not rate-limited): 1 − e^{−20 t}. JSBSim discretises its lag
    # with Tustin, which sees a step as a ramp over the first sample: the continuous
    # response, Ts/2 later (SPEC's ZOH form δ(k+1) = a δ(k) + (1 − a) u(k) leads it by that).
    p = Admire()
    p.command([0, 0, 0, 0, 0, 0, 2.0])
    trace = []
    for _ in range(10):
        p.step()
        trace.append(p.surfaces()[6])
    t = 0.01 * np.arange(1, 11)
    assert np.allclose(trace, 2.0 * (1 - np.exp(-20 * (t - 0.005))), atol=0.01 * 2.0), trace
    # Large step on a canard: rate-limited to 50 deg/s, then held at its +25 deg limit.
    p.command([40.0, 0, 0, 0, 0, 0, 0])
    prev = p.surfaces()[0]
    rates = []
    for _ in range(150):
        p.step()
        cur = p.surfaces()[0]
        rates.append((cur - prev) / 0.01)
        prev = cur
    assert max(rates) <= 50.0 + 1e-6 and max(rates) > 49.9
    assert abs(prev - 25.0) < 1e-9


# ---------------------------------------------------------------- the bridge (item 2)
def test_bridge_sends_px4_simulator_messages_in_lockstep(tmp_path):
    """The test plays the autopilot: per step one HIL_SENSOR and one HIL_STATE_QUATERNION
    with the same time_usec, and the next step waits for our HIL_ACTUATOR_CONTROLS. From
    the state message alone (quaternion, NED velocity) α and β agree with JSBSim's own."""
    port = fly.free_port()
    csv_path = tmp_path / "proto.csv"
    bridge = subprocess.Popen([sys.executable, str(ROOT / "sim" / "jsbsim" / "bridge.py"), "--port", str(port),
                               "--duration", "1.0", "--scenario", "level", "--csv", str(csv_path),
                               "--accept-timeout", "20"], stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    mav = mav2.MAVLink(None, srcSystem=1, srcComponent=1)
    mav.robust_parsing = True
    deadline = time.monotonic() + 20
    sock = None
    while sock is None and time.monotonic() < deadline:
        try:
            sock = socket.create_connection(("127.0.0.1", port), timeout=1.0)
        except OSError:
            time.sleep(0.1)
    assert sock is not None, "the bridge does not listen"
    sock.settimeout(10.0)
    got, alphas, betas, sensors, gps = [], [], [], 0, 0
    try:
        pending = []
        for k in range(100):
            state = None
            while state is None:
                if not pending:
                    data = sock.recv(65536)
                    assert data, "bridge closed early"
                    pending = mav.parse_buffer(data) or []
                m = pending.pop(0)
                if m.get_type() == "HIL_SENSOR":
                    sensors += 1
                    assert m.fields_updated & 0x1FFF == 0x1FFF
                    assert 600 < m.abs_pressure < 800  # hPa at 3000 m
                    assert abs(m.zacc + 9.8 * math.cos(math.radians(12.9))) < 0.5  # level: lift
                elif m.get_type() == "HIL_GPS":
                    gps += 1
                    assert m.fix_type == 3 and abs(m.alt / 1000 - 3000) < 5 and abs(m.vel / 100 - 72.3) < 1
                elif m.get_type() == "HIL_STATE_QUATERNION":
                    state = m
            assert state.time_usec == (k + 1) * 10_000
            qn = np.array(state.attitude_quaternion)
            assert abs(np.linalg.norm(qn) - 1) < 1e-6
            w, x, y, z = qn
            r_bn = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                             [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                             [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])
            ub, vb, wb = r_bn.T @ (np.array([state.vx, state.vy, state.vz]) / 100.0)
            alphas.append(math.degrees(math.atan2(wb, ub)))
            betas.append(math.degrees(math.asin(vb / math.sqrt(ub * ub + vb * vb + wb * wb))))
            # Answer with a small roll command on the elevons: the aircraft must react.
            c = [0.0] * 16
            c[2], c[5] = -0.1, 0.1
            sock.sendall(mav.hil_actuator_controls_encode(state.time_usec, c, 0, 1).pack(mav))
            got.append(state.time_usec)
        assert bridge.wait(timeout=20) == 0
    finally:
        sock.close()
        if bridge.poll() is None:
            bridge.kill()
            bridge.wait()
    out = bridge.stdout.read().decode()
    assert "0 missed replies" in out, out
    assert sensors == 100 and gps == 10
    d = fly.read_csv(csv_path)
    alpha_jsb = d["alpha"] + math.degrees(am.Model().alpha0)
    assert np.abs(np.array(alphas) - alpha_jsb).max() < 0.02  # int16 cm/s velocities
    assert np.abs(np.array(betas) - d["beta"]).max() < 0.02
    assert d["delta_roe"][-1] < -1.0 and d["delta_loe"][-1] > 1.0  # our controls drove the servos
    assert abs(d["p"][-1]) > 1.0, "the roll command did not roll the aircraft"


# ---------------------------------------------------------------- flights (item 4)
FLIGHTS = {}


def flight(tmp_path_factory, name, **kw):
    if name not in FLIGHTS:
        out = tmp_path_factory.mktemp(name)
        d, btext, gtext = fly.fly(out, name, timeout=120, **kw)
        assert "0 missed replies" in btext, btext
        FLIGHTS[name] = (d, btext, gtext)
    return FLIGHTS[name]


def assert_controlled(d):
    """Controlled flight: α and β bounded, bank bounded and back near level, speed held,
    the surfaces not pinned at their limits, p following its reference."""
    assert np.abs(d["alpha"]).max() < 6.0
    assert np.abs(d["beta"]).max() < 4.0
    assert np.abs(d["phi"]).max() < 60.0 and abs(d["phi"][-1]) < 15.0
    assert np.abs(d["airspeed"] - d["airspeed"][0]).max() < 5.0
    assert np.all(np.abs(d["q"]) < 20) and np.all(np.abs(d["r"]) < 20)
    e = fly.errors(d)
    ref = np.column_stack([d["alpha_ref"], d["beta_ref"], d["p_ref"]])
    ratio = fly.rms(e) / fly.rms(ref)
    assert ratio[0] < 0.6 and ratio[2] < 0.6, ratio  # α and p tracked; β carries the gravity coupling
    return ratio


def test_fault_free_manoeuvre_in_controlled_flight(tmp_path_factory):
    d, _, gtext = flight(tmp_path_factory, "free7")
    ratio = assert_controlled(d)
    print(f"\nfault-free: RMS error / RMS reference (α, β, p) = {np.round(ratio, 3)}")
    # The gateway's own count: every state used, none ignored, no timeouts.
    assert re.search(r"states 1400 ignored 0 timeouts 0", gtext), gtext[-500:]
    assert d["alpha"].max() > 2.5 and d["p"].max() > 18 and d["p"].min() < -18


def test_case1_told_stays_controlled_within_1_3(tmp_path_factory):
    """Case 1 told on the simulator link (INJECT_FAILURE OFF servo 4, PARAM_SET EFF_7 = 0.8)."""
    free, _, _ = flight(tmp_path_factory, "free7")
    d, btext, gtext = flight(tmp_path_factory, "told7", fault="case1", tell=True)
    assert_controlled(d)
    assert "failure injected: servo 4 off" in gtext
    assert "PARAM_SET EFF_7 = 0.8: answered 0.8" in btext
    k0 = int(np.searchsorted(d["t"], FAULT_T))
    assert np.all(d["eff_rie"][k0:] == 0) and np.all(d["eff_r"][k0:] == 0.8)
    assert np.all(d["u_rie"][k0 + 30:] == 0.0), "the gateway did not take δrie to neutral"
    ratio = fly.post_fault_ratio(d, free, FAULT_T)
    print(f"\ncase 1 told: post-fault RMS ratio (α, β, p) = {np.round(ratio, 3)}")
    assert np.all(ratio <= 1.3), ratio


def test_case1_told_by_the_ground_station_stays_controlled_within_1_3(tmp_path_factory):
    """Case 1 told on the gateway's ground-station link (--gcs udpout), as MAVProxy or
    QGroundControl would: the bridge listens as a ground station and sends INJECT_FAILURE
    OFF servo 4 and PARAM_SET EFF_7 = 0.8 there; the simulator link carries only the flight."""
    free, _, _ = flight(tmp_path_factory, "free7")
    d, btext, gtext = flight(tmp_path_factory, "gcs7", fault="case1", tell=True, tell_gcs=True)
    assert_controlled(d)
    assert "ground station listening on udp" in btext
    assert "told INJECT_FAILURE lost servo 4: result 0" in btext, btext[-2000:]
    assert "PARAM_SET EFF_7 = 0.8: answered 0.8" in btext
    assert "failure injected: servo 4 off" in gtext
    k0 = int(np.searchsorted(d["t"], FAULT_T))
    assert np.all(d["u_rie"][k0 + 30:] == 0.0), "the gateway did not take δrie to neutral"
    ratio = fly.post_fault_ratio(d, free, FAULT_T)
    print(f"\ncase 1 told by the ground station: post-fault RMS ratio (α, β, p) = {np.round(ratio, 3)}")
    assert np.all(ratio <= 1.3), ratio


def test_stuck_surface_told_stays_controlled_within_1_3(tmp_path_factory):
    free, _, _ = flight(tmp_path_factory, "free7")
    d, _, gtext = flight(tmp_path_factory, "stuck7", fault="stuck6", tell=True)
    assert_controlled(d)
    assert "failure injected: servo 6 stuck" in gtext
    k0 = int(np.searchsorted(d["t"], FAULT_T))
    assert np.ptp(d["delta_loe"][k0 + 1:]) == 0.0 and d["delta_loe"][k0] != 0.0
    ratio = fly.post_fault_ratio(d, free, FAULT_T)
    print(f"\nstuck δloe told: post-fault RMS ratio (α, β, p) = {np.round(ratio, 3)}")
    assert np.all(ratio <= 1.3), ratio


def test_case1_not_told_on_pinv_is_measurably_worse(tmp_path_factory):
    """The same fault not told, the nominal pseudo-inverse (CA_METHOD 1): its worst-axis
    post-fault ratio (against the shipped RFTCA's fault-free flight) exceeds RFTCA told by
    a margin that is large against the seed-to-seed spread of either (seeds 7 and 8)."""
    told, untold = [], []
    for seed in (7, 8):
        free, _, _ = flight(tmp_path_factory, f"free{seed}", seed=seed)
        d_t, _, _ = flight(tmp_path_factory, f"told{seed}", fault="case1", tell=True, seed=seed)
        # Not told and no on-board estimator (FDI is on by default).
        d_u, _, g_u = flight(tmp_path_factory, f"pinv_untold{seed}", fault="case1", method=1, seed=seed,
                             gateway_args=("--no-fdi",))
        assert "failure injected" not in g_u
        assert np.all(d_u["eff_rie"][-1] == 0)
        told.append(fly.post_fault_ratio(d_t, free, FAULT_T))
        untold.append(fly.post_fault_ratio(d_u, free, FAULT_T))
    told, untold = np.array(told), np.array(untold)
    worst_t, worst_u = told.max(axis=1), untold.max(axis=1)
    spread = max(np.ptp(worst_t), np.ptp(worst_u))
    margin = worst_u.min() - worst_t.max()
    print(f"\ntold (α, β, p) per seed {np.round(told, 3).tolist()}\n"
          f"pinv not told {np.round(untold, 3).tolist()}\n"
          f"worst-axis margin {margin:.3f}, seed-to-seed spread {spread:.4f}")
    assert margin > 0.1, (told, untold)
    assert margin > 10 * max(spread, 1e-3), (margin, spread)


# ---------------------------------------------------------------- on-board FDI (issue 11)
def fdi_events(btext):
    """The gateway's FDI notices as the bridge received them, in sim time:
    [(t, servo, "fault" | "healthy")], and the set declared at the end."""
    ev, held = [], set()
    for t, i, kind in re.findall(r"t ([\d.]+) STATUSTEXT RFTCA FDI: servo (\d) (fault|healthy)", btext):
        ev.append((float(t), int(i), kind))
        (held.add if kind == "fault" else held.discard)(int(i))
    return ev, held


def test_fdi_on_by_default_declares_nothing_in_the_fault_free_manoeuvre(tmp_path_factory):
    """The gateway's default settings (FDI = 1, its excitation on) against the 6-DoF
    aircraft: no declaration over the 14 s manoeuvre, for two seeds."""
    for seed in (7, 8):
        _, btext, _ = flight(tmp_path_factory, f"free{seed}", seed=seed)
        ev, _ = fdi_events(btext)
        print(f"\nseed {seed}, fault-free, FDI on: declarations {ev}")
        assert ev == [], ev


# (case, lost servo, damaged servo, bound on the isolation delay, s): the 2 s.
@pytest.mark.parametrize("case,lost,damaged,bound", [("case1", 4, 7, 2.0), ("case2", 6, 7, 2.0)])
def test_fdi_told_nothing_isolates_the_lost_surface(tmp_path_factory, case, lost, damaged, bound):
    """Paper cases 1 (δrie lost, rudder 0.8) and 2 (δloe lost, rudder 0.7) at 6.5 s, the
    gateway told nothing, FDI on by default: the lost surface is declared within the bound
    after the onset; at the end no healthy surface is held declared (the damaged rudder may
    be); the post-fault RMS ratio against the fault-free flight is ≤ 1.3. Two seeds."""
    for seed in (7, 8):
        free, _, _ = flight(tmp_path_factory, f"free{seed}", seed=seed)
        d, btext, gtext = flight(tmp_path_factory, f"fdi_{case}_{seed}", fault=case, seed=seed)
        assert "failure injected" not in gtext
        ev, held = fdi_events(btext)
        first = [t for t, i, k in ev if i == lost and k == "fault"]
        ratio = fly.post_fault_ratio(d, free, FAULT_T)
        delay = first[0] - FAULT_T if first else None
        print(f"\n{case} seed {seed} told nothing: {ev}; held at the end {sorted(held)}; "
              f"servo {lost} declared {delay} s after the onset; post-fault RMS ratio {np.round(ratio, 3)}")
        assert first and 0 <= delay <= bound, ev
        assert lost in held and held <= {lost, damaged}, (ev, held)
        assert np.all(ratio <= 1.3), ratio

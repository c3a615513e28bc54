#!/usr/bin/env python3
"""JSBSim ADMIRE as a PX4-style simulator (issue 10, item 2).

A TCP server (default 127.0.0.1:4560, where PX4's simulators listen). The autopilot side
(the RFTCA gateway) connects; then, in lockstep, every step of dt = 0.01 s:

  1. the scripted faults whose time has come are applied in JSBSim (effectiveness 0 for a
     lost surface, f for a damaged one, the actuator's own fail_stuck for a stuck one)
     and, with --tell, reported on this link as a ground station would: COMMAND_LONG
     MAV_CMD_INJECT_FAILURE (servo OFF / STUCK) and PARAM_SET EFF_i;
  2. MANUAL_CONTROL with the scripted references (α, β, p);
  3. HIL_SENSOR and HIL_STATE_QUATERNION of the current JSBSim state (the same time_usec;
     HIL_GPS every 10th step);
  4. it waits for the HIL_ACTUATOR_CONTROLS with that time_usec, sets the seven surface
     commands (controls[i] × max(|min|, |max|) deg) and runs JSBSim one step.

  .venv/bin/python sim/jsbsim/bridge.py --scenario manoeuvre --fault case1 --tell --csv out.csv

Every wait is bounded (--reply-timeout); a missing reply is counted and the last command
held. MAVLink 2, common dialect.
"""

import argparse
import csv
import math
import os
import pathlib
import select
import socket
import sys
import time

os.environ["MAVLINK20"] = "1"
import numpy as np  # noqa: E402
from pymavlink.dialects.v20 import common as mav2  # noqa: E402

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
from plant import Admire  # noqa: E402

MAV_CMD_INJECT_FAILURE = getattr(mav2, "MAV_CMD_INJECT_FAILURE", 420)
FAILURE_UNIT_SYSTEM_SERVO = 102
FAILURE_TYPE = {"ok": 0, "off": 1, "stuck": 2}
FT = 0.3048

# ---------------------------------------------------------------- scenarios (references)


def trapezoid(t, t0, t1, amp, ramp):
    """amp over [t0 + ramp, t1], rising over [t0, t0 + ramp], falling over [t1, t1 + ramp]."""
    if t < t0 or t > t1 + ramp:
        return 0.0
    if t < t0 + ramp:
        return amp * (t - t0) / ramp
    if t <= t1:
        return amp
    return amp * (1 - (t - t1) / ramp)


def manoeuvre(t):
    """α 3 deg over 1–12 s; p +20 deg/s over 3–5 s and −20 deg/s over 6–8 s (a 40 deg
    bank and back: the case-1 fault at 6.5 s falls in the return roll); β 1 deg over
    9.5–12 s; every edge a 0.5 s ramp. Returns (α_ref, β_ref, p_ref)."""
    r = 0.5
    return (trapezoid(t, 1.0, 12.0, 3.0, r),
            trapezoid(t, 9.5, 12.0, 1.0, r),
            trapezoid(t, 3.0, 5.0, 20.0, r) - trapezoid(t, 6.0, 8.0, 20.0, r))


def steps(t):
    """The project's "steps" scenario (README): α 4 deg over 1–11 s, p 3 deg/s over 4–10 s,
    β −1.5 deg from 12 s."""
    return (4.0 if 1 <= t < 11 else 0.0, -1.5 if t >= 12 else 0.0, 3.0 if 4 <= t < 10 else 0.0)


def level(t):
    return (0.0, 0.0, 0.0)


SCENARIOS = {"manoeuvre": manoeuvre, "steps": steps, "level": level}

# ---------------------------------------------------------------- faults

PRESETS = {
    "none": "",
    "case1": "lost:4,damaged:7:0.8",  # SPEC §1 case 1
    "case2": "lost:6,damaged:7:0.7",  # SPEC §1 case 2
    "stuck6": "stuck:6",
}


def parse_faults(spec, default_time=6.5):
    """'case1' or a list 'lost:4,damaged:7:0.8@9,stuck:6@3.2' → [(t, kind, surface 1..7, f)],
    sorted by time; an item without @T happens at default_time."""
    spec = PRESETS.get(spec, spec)
    out = []
    for item in filter(None, (s.strip() for s in spec.split(","))):
        item, _, at = item.partition("@")
        t = float(at) if at else default_time
        parts = item.split(":")
        kind, i = parts[0], int(parts[1])
        if kind not in ("lost", "damaged", "stuck") or not 1 <= i <= 7:
            raise ValueError(f"bad fault {item!r}: lost:I, damaged:I:F or stuck:I, I in 1..7")
        f = float(parts[2]) if kind == "damaged" else (0.0 if kind == "lost" else 1.0)
        if not 0.0 <= f <= 1.0:
            raise ValueError(f"effectiveness {f} of {item!r} is not in [0, 1]")
        out.append((t, kind, i, f))
    return sorted(out, key=lambda e: e[0])

# ---------------------------------------------------------------- MAVLink side


class Link:
    """The simulator's end of the TCP link: one client (the autopilot)."""

    def __init__(self, host, port, accept_timeout):
        self.server = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self.server.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.server.bind((host, port))
        self.server.listen(1)
        self.port = self.server.getsockname()[1]
        print(f"bridge: listening on {host}:{self.port}", flush=True)
        self.server.settimeout(accept_timeout)
        self.conn, peer = self.server.accept()
        self.conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        print(f"bridge: autopilot connected from {peer[0]}:{peer[1]}", flush=True)
        self.mav = mav2.MAVLink(None, srcSystem=1, srcComponent=51)  # 51: a simulator's id
        self.mav.robust_parsing = True
        self.inbox = []

    def send(self, msg):
        self.conn.sendall(msg.pack(self.mav))

    def _pump(self, timeout):
        r, _, _ = select.select([self.conn], [], [], max(0.0, timeout))
        if not r:
            return
        data = self.conn.recv(65536)
        if not data:
            raise ConnectionError("the autopilot closed the connection")
        for m in self.mav.parse_buffer(data) or []:
            if m.get_type() != "BAD_DATA":
                self.inbox.append(m)

    def wait(self, pred, timeout):
        deadline = time.monotonic() + timeout
        while True:
            for i, m in enumerate(self.inbox):
                if pred(m):
                    return self.inbox.pop(i)
            left = deadline - time.monotonic()
            if left <= 0:
                return None
            self._pump(left)

    def keep_only_recent(self, n=200):
        del self.inbox[:-n]

    def close(self):
        self.conn.close()
        self.server.close()


class GcsLink:
    """A ground station on UDP (`udpin`): the gateway, started with
    `--gcs udpout:127.0.0.1:PORT`, sends to it, and it answers to where the gateway's
    datagrams come from. Same send/wait interface as `Link`."""

    def __init__(self, host, port):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind((host, port))
        self.peer = None
        self.mav = mav2.MAVLink(None, srcSystem=255, srcComponent=190)  # a ground station's ids
        self.mav.robust_parsing = True
        self.inbox = []
        print(f"bridge: ground station listening on udp {host}:{port}", flush=True)

    def _pump(self, timeout):
        r, _, _ = select.select([self.sock], [], [], max(0.0, timeout))
        if not r:
            return
        data, self.peer = self.sock.recvfrom(65536)
        for m in self.mav.parse_buffer(data) or []:
            if m.get_type() != "BAD_DATA":
                self.inbox.append(m)

    def send(self, msg):
        if self.peer is None:  # nothing heard yet: wait for the gateway's first datagram
            deadline = time.monotonic() + 5.0
            while self.peer is None and time.monotonic() < deadline:
                self._pump(deadline - time.monotonic())
            if self.peer is None:
                raise ConnectionError("no datagram from the gateway on the ground-station link")
        self.sock.sendto(msg.pack(self.mav), self.peer)

    def wait(self, pred, timeout):
        return Link.wait(self, pred, timeout)

    def close(self):
        self.sock.close()


def quaternion(phi, theta, psi):
    cr, sr = math.cos(phi / 2), math.sin(phi / 2)
    cp, sp = math.cos(theta / 2), math.sin(theta / 2)
    cy, sy = math.cos(psi / 2), math.sin(psi / 2)
    return [cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy]


def dcm(q):  # body → NED
    w, x, y, z = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


MAG_NED = np.array([0.16, 0.0, 0.48])  # gauss, about Stockholm's field


def clamp16(v):
    return int(max(-32768, min(32767, round(v))))


def gps_message(link, plant, time_usec):
    """HIL_GPS (a 3D fix), which PX4's simulators send at a lower rate than the sensors."""
    f = plant.fdm
    v = plant.v_ned()
    ground = math.hypot(v[0], v[1])
    cog = (math.degrees(math.atan2(v[1], v[0])) % 360.0) * 100
    return link.mav.hil_gps_encode(
        time_usec, 3, int(round(f["position/lat-gc-deg"] * 1e7)), int(round(f["position/long-gc-deg"] * 1e7)),
        int(round(f["position/h-sl-ft"] * FT * 1000)), 100, 100, int(round(ground * 100)),
        *(clamp16(c * 100) for c in v), int(round(cog)) % 36000, 10)


def state_messages(link, plant, time_usec):
    """(HIL_SENSOR, HIL_STATE_QUATERNION) of the JSBSim state, as a PX4 simulator sends them."""
    f = plant.fdm
    phi, theta, psi = plant.attitude()
    q = quaternion(phi, theta, psi)
    p, qr, r = f["velocities/p-rad_sec"], f["velocities/q-rad_sec"], f["velocities/r-rad_sec"]
    acc = np.array([f["accelerations/a-pilot-x-ft_sec2"], f["accelerations/a-pilot-y-ft_sec2"],
                    f["accelerations/a-pilot-z-ft_sec2"]]) * FT  # specific force, body
    mag = dcm(q).T @ MAG_NED
    pressure_hpa = f["atmosphere/P-psf"] * 0.478802589
    diff_hpa = f["aero/qbar-psf"] * 0.478802589
    temp_c = f["atmosphere/T-R"] * 5 / 9 - 273.15
    alt_m = f["position/h-sl-ft"] * FT
    sensor = link.mav.hil_sensor_encode(
        time_usec, *acc, p, qr, r, *mag, pressure_hpa, diff_hpa, alt_m, temp_c, 0x1FFF, 0)
    v = plant.v_ned()
    tas = plant.airspeed()
    eas = tas * math.sqrt(f["atmosphere/rho-slugs_ft3"] / 0.00237689)
    g = acc / 9.80665 * 1000  # mG
    state = link.mav.hil_state_quaternion_encode(
        time_usec, q, p, qr, r,
        int(round(f["position/lat-gc-deg"] * 1e7)), int(round(f["position/long-gc-deg"] * 1e7)),
        int(round(alt_m * 1000)),
        *(clamp16(c * 100) for c in v),
        int(round(eas * 100)), int(round(tas * 100)),
        *(clamp16(c) for c in g))
    return sensor, state


# ---------------------------------------------------------------- the flight


class Flight:
    def __init__(self, args):
        self.a = args
        self.refs = SCENARIOS[args.scenario]
        self.faults = parse_faults(args.fault, args.fault_time)
        self.plant = Admire()
        self.scale = np.array([max(abs(s["min"]), abs(s["max"])) for s in self.plant.model.surfaces])
        self.rng = np.random.default_rng(args.seed)
        self.rows = []
        self.missed = 0
        self.acks = []
        # The link the faults are told on: the ground station's (--tell-gcs) or the simulator's.
        self.gcs = GcsLink(args.host, args.tell_gcs) if args.tell_gcs else None

    def tell(self, link, kind, i, f):
        if kind in ("lost", "stuck"):
            ftype = FAILURE_TYPE["off" if kind == "lost" else "stuck"]
            link.send(link.mav.command_long_encode(1, 1, MAV_CMD_INJECT_FAILURE, 0,
                                                   FAILURE_UNIT_SYSTEM_SERVO, ftype, i, 0, 0, 0, 0))
            ack = link.wait(lambda m: m.get_type() == "COMMAND_ACK" and m.command == MAV_CMD_INJECT_FAILURE,
                            self.a.reply_timeout)
            self.acks.append((kind, i, None if ack is None else ack.result))
            print(f"bridge: told INJECT_FAILURE {kind} servo {i}: "
                  f"{'no ACK' if ack is None else 'result ' + str(ack.result)}", flush=True)
        if kind in ("lost", "damaged") and f > 0.0:
            self.set_param(link, f"EFF_{i}", f)

    def set_param(self, link, name, value):
        link.send(link.mav.param_set_encode(1, 1, name.encode(), value, mav2.MAV_PARAM_TYPE_REAL32))
        pv = link.wait(lambda m: m.get_type() == "PARAM_VALUE" and m.param_id == name, self.a.reply_timeout)
        got = None if pv is None else pv.param_value
        self.acks.append((name, value, got))
        print(f"bridge: PARAM_SET {name} = {value}: answered {got}", flush=True)
        return got

    def apply_fault(self, kind, i, f):
        if kind == "stuck":
            self.plant.set_stuck(i)
        else:
            self.plant.set_effectiveness(i, f)
        print(f"bridge: t = {self.plant.time:.2f} s: surface {i} ({self.plant.names[i - 1]}) {kind}"
              + (f", effectiveness {f}" if kind == "damaged" else ""), flush=True)

    def run(self, link):
        a = self.a
        if a.method is not None:
            got = self.set_param(link, "CA_METHOD", float(a.method))
            if got != float(a.method):
                raise RuntimeError(f"CA_METHOD {a.method} refused (answered {got})")
        n = int(round(a.duration / self.plant.dt))
        u = np.zeros(7)
        eff = np.ones(7)
        stuck = np.zeros(7, dtype=bool)
        pending = list(self.faults)
        wall0 = time.monotonic()
        for k in range(n):
            t = k * self.plant.dt
            due = [e for e in pending if t >= e[0] - 1e-9]
            if due:
                pending = pending[len(due):]
                for _, kind, i, f in due:
                    self.apply_fault(kind, i, f)
                    if kind == "stuck":
                        stuck[i - 1] = True
                    else:
                        eff[i - 1] = f
                if a.tell:
                    for _, kind, i, f in due:
                        self.tell(self.gcs or link, kind, i, f)
            alpha_r, beta_r, p_r = self.refs(t)
            axes = (round(alpha_r / a.ref_alpha_max * 1000), round(p_r / a.ref_p_max * 1000),
                    round(beta_r / a.ref_beta_max * 1000))
            r_q = (axes[0] * a.ref_alpha_max / 1000, axes[2] * a.ref_beta_max / 1000, axes[1] * a.ref_p_max / 1000)
            link.send(link.mav.manual_control_encode(1, axes[0], axes[1], 0, axes[2], 0))
            time_usec = (k + 1) * 10_000
            x = self.plant.x()
            if k % a.gps_every == 0:
                link.send(gps_message(link, self.plant, time_usec))
            for msg in state_messages(link, self.plant, time_usec):
                link.send(msg)
            ctl = link.wait(lambda m: m.get_type() == "HIL_ACTUATOR_CONTROLS" and m.time_usec == time_usec,
                            a.reply_timeout)
            if ctl is None:
                self.missed += 1
            else:
                u = np.clip(np.array(ctl.controls[:7], dtype=float), -1, 1) * self.scale
            # The gateway's notices on this state (its FDI declarations among them), in sim time.
            for m in [m for m in link.inbox if m.get_type() == "STATUSTEXT"]:
                link.inbox.remove(m)
                print(f"bridge: t {t:.2f} STATUSTEXT {m.text}", flush=True)
            link.keep_only_recent()
            self.plant.command(u)
            delta = self.plant.surfaces()
            phi, theta, psi = self.plant.attitude()
            self.rows.append([t, *r_q, *x, math.degrees(phi), math.degrees(theta), math.degrees(psi),
                              self.plant.airspeed(), self.plant.fdm["position/h-sl-ft"] * FT,
                              self.plant.fdm["fcs/throttle-pos-norm"], *u, *delta, *eff, *stuck.astype(int),
                              0 if ctl is not None else 1])
            w = self.rng.normal(0.0, math.sqrt(a.w_variance)) if a.w_variance > 0 else 0.0
            self.plant.fdm["disturbance/w"] = w
            self.plant.step()
        self.wall = time.monotonic() - wall0

    def header(self):
        s = self.plant.names
        return (["t", "alpha_ref", "beta_ref", "p_ref", "alpha", "beta", "p", "q", "r", "phi", "theta", "psi",
                 "airspeed", "altitude", "throttle"]
                + [f"u_{n}" for n in s] + [f"delta_{n}" for n in s] + [f"eff_{n}" for n in s]
                + [f"stuck_{n}" for n in s] + ["missed"])

    def write_csv(self, path):
        path = pathlib.Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        with open(path, "w", newline="") as fh:
            wr = csv.writer(fh)
            wr.writerow(self.header())
            for row in self.rows:
                wr.writerow([f"{v:.9g}" for v in row])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--host", default="127.0.0.1")
    ap.add_argument("--port", type=int, default=4560)
    ap.add_argument("--scenario", choices=sorted(SCENARIOS), default="manoeuvre")
    ap.add_argument("--fault", default="none",
                    help="none | case1 | case2 | stuck6 | a list like lost:4,damaged:7:0.8,stuck:6@9.5 "
                    "(@T: at T seconds, else at --fault-time)")
    ap.add_argument("--fault-time", type=float, default=6.5)
    ap.add_argument("--tell", action="store_true",
                    help="report the fault to the autopilot (INJECT_FAILURE, PARAM_SET EFF_i)")
    ap.add_argument("--tell-gcs", type=int, default=None, metavar="PORT",
                    help="tell on a ground-station link instead: listen on UDP PORT, as a ground station "
                    "that the gateway reaches with --gcs udpout:127.0.0.1:PORT")
    ap.add_argument("--method", type=int, default=None, help="PARAM_SET CA_METHOD before the flight")
    ap.add_argument("--duration", type=float, default=14.0)
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--w-variance", type=float, default=0.3, help="SPEC §1's disturbance w, through Bd")
    ap.add_argument("--ref-alpha-max", type=float, default=10.0)
    ap.add_argument("--ref-p-max", type=float, default=30.0)
    ap.add_argument("--ref-beta-max", type=float, default=5.0)
    ap.add_argument("--gps-every", type=int, default=10, help="one HIL_GPS every N steps (10 Hz)")
    ap.add_argument("--reply-timeout", type=float, default=5.0)
    ap.add_argument("--accept-timeout", type=float, default=60.0)
    ap.add_argument("--csv", default=None)
    a = ap.parse_args(argv)
    flight = Flight(a)
    link = Link(a.host, a.port, a.accept_timeout)
    try:
        flight.run(link)
    finally:
        link.close()
        if flight.gcs:
            flight.gcs.close()
        if a.csv:
            flight.write_csv(a.csv)
    n = len(flight.rows)
    print(f"bridge: {n} steps in {flight.wall:.1f} s wall, {flight.missed} missed replies", flush=True)
    return 0 if flight.missed == 0 else 1


if __name__ == "__main__":
    sys.exit(main())

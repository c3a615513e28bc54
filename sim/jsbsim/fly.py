#!/usr/bin/env python3
"""Fly the RFTCA gateway against the JSBSim ADMIRE bridge: CSV, figure, RMS summary.

  bash scripts/fly --scenario manoeuvre --fault case1 --tell        # RFTCA told
  bash scripts/fly --fault case1 --method 1                         # pinv, not told

Starts sim/jsbsim/bridge.py (the simulator, TCP server) and target/release/gateway
(--sim tcpout:127.0.0.1:PORT --trim-alpha α0) as subprocesses, waits for the flight,
writes OUT/NAME.csv, OUT/NAME.png, the two logs, and with a fault also the fault-free
flight (same scenario, seed, method) and the post-fault RMS ratios faulty / fault-free
of the tracking errors α − α_ref, β − β_ref, p − p_ref.
"""

import argparse
import csv
import math
import pathlib
import socket
import subprocess
import sys
import time

import numpy as np

HERE = pathlib.Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
import admire_model  # noqa: E402

ROOT = admire_model.ROOT
GATEWAY = ROOT / "target" / "release" / "gateway"
PY = sys.executable


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def alpha0_deg():
    return math.degrees(admire_model.Model().alpha0)


def read_csv(path):
    with open(path) as f:
        rows = list(csv.DictReader(f))
    return {k: np.array([float(r[k]) for r in rows]) for k in rows[0]}


def free_udp_port():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def fly(out_dir, name, scenario="manoeuvre", fault="none", tell=False, method=None, seed=7, port=None,
        duration=14.0, fault_time=6.5, w_variance=0.3, timeout=120.0, gateway_args=(), tell_gcs=False):
    """One flight. Returns (csv dict, bridge log text, gateway log text). tell_gcs: the
    fault is told on the gateway's ground-station link (`--gcs udpout:…`), as a ground
    station such as MAVProxy would, instead of on the simulator link."""
    out = pathlib.Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if not GATEWAY.exists():
        subprocess.run(["cargo", "build", "--release", "-p", "gateway"], cwd=ROOT, check=True, timeout=1800)
    port = port or free_port()
    csv_path = out / f"{name}.csv"
    bcmd = [PY, str(HERE / "bridge.py"), "--port", str(port), "--scenario", scenario, "--fault", fault,
            "--fault-time", str(fault_time), "--seed", str(seed), "--duration", str(duration),
            "--w-variance", str(w_variance), "--csv", str(csv_path), "--accept-timeout", "30"]
    if tell:
        bcmd.append("--tell")
    if tell and tell_gcs:
        gcs_port = free_udp_port()
        bcmd += ["--tell-gcs", str(gcs_port)]
        gateway_args = (*gateway_args, "--gcs", f"udpout:127.0.0.1:{gcs_port}")
    if method is not None:
        bcmd += ["--method", str(method)]
    blog_path, glog_path = out / f"{name}.bridge.log", out / f"{name}.gateway.log"
    with open(blog_path, "wb") as blog, open(glog_path, "wb") as glog:
        bridge = subprocess.Popen(bcmd, stdout=blog, stderr=subprocess.STDOUT, cwd=ROOT)
        gw = subprocess.Popen([str(GATEWAY), "--sim", f"tcpout:127.0.0.1:{port}", "--trim-alpha",
                               f"{alpha0_deg():.6f}", "--log-level", "info", *gateway_args],
                              stdout=glog, stderr=subprocess.STDOUT)
        try:
            rc = bridge.wait(timeout=timeout)
        finally:
            if bridge.poll() is None:
                bridge.kill()
                bridge.wait()
            # Let the gateway log the end of the connection (its per-connection counts).
            end = time.monotonic() + 3.0
            while time.monotonic() < end and b"ended" not in glog_path.read_bytes():
                time.sleep(0.05)
            gw.terminate()
            try:
                gw.wait(timeout=5)
            except subprocess.TimeoutExpired:
                gw.kill()
                gw.wait()
    btext, gtext = blog_path.read_text(errors="replace"), glog_path.read_text(errors="replace")
    if rc != 0 or not csv_path.exists():
        raise RuntimeError(f"bridge exited with {rc}:\n{btext[-3000:]}\ngateway:\n{gtext[-2000:]}")
    return read_csv(csv_path), btext, gtext


def errors(d):
    """Tracking errors (steps × 3): α − α_ref, β − β_ref, p − p_ref."""
    return np.column_stack([d["alpha"] - d["alpha_ref"], d["beta"] - d["beta_ref"], d["p"] - d["p_ref"]])


def rms(e):
    return np.sqrt(np.mean(e**2, axis=0))


def post_fault_ratio(faulty, free, fault_time=6.5):
    """RMS faulty / fault-free of the tracking errors over the same steps after the fault."""
    k0 = int(np.searchsorted(faulty["t"], fault_time - 1e-9))
    return rms(errors(faulty)[k0:]) / rms(errors(free)[k0:])


def plot(path, d, free=None, title=""):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = [k[6:] for k in d if k.startswith("delta_")]
    fig, ax = plt.subplots(3, 2, figsize=(12, 9), sharex=True)
    t = d["t"]
    for a, (k, unit) in zip(ax[:, 0], [("alpha", "deg"), ("beta", "deg"), ("p", "deg/s")]):
        a.plot(t, d[f"{k}_ref"], "k--", lw=1, label="reference")
        if free is not None:
            a.plot(free["t"], free[k], color="0.6", lw=1, label="fault-free")
        a.plot(t, d[k], "C0", lw=1.3, label=title or "flight")
        a.set_ylabel(f"{'α − α0' if k == 'alpha' else k if k == 'p' else 'β'} ({unit})")
        a.grid(alpha=0.3)
    ax[0, 0].legend(fontsize=8, loc="upper right")
    a = ax[0, 1]
    a.plot(t, d["q"], label="q")
    a.plot(t, d["r"], label="r")
    a.set_ylabel("rates (deg/s)")
    a.legend(fontsize=8)
    a.grid(alpha=0.3)
    a = ax[1, 1]
    a.plot(t, d["phi"], label="φ bank")
    a.plot(t, d["theta"], label="θ pitch")
    a2 = a.twinx()
    a2.plot(t, d["airspeed"], "C3", lw=0.8, label="airspeed")
    a2.set_ylabel("airspeed (m/s)", color="C3")
    a.set_ylabel("attitude (deg)")
    a.legend(fontsize=8, loc="upper left")
    a.grid(alpha=0.3)
    a = ax[2, 1]
    for n in names:
        a.plot(t, d[f"delta_{n}"], lw=1, label=n)
    a.set_ylabel("surfaces δ (deg)")
    a.legend(fontsize=7, ncol=4)
    a.grid(alpha=0.3)
    for a in ax[2]:
        a.set_xlabel("t (s)")
    fig.suptitle(f"RFTCA gateway flying the JSBSim ADMIRE — {title}")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenario", default="manoeuvre", help="manoeuvre | steps | level")
    ap.add_argument("--fault", default="none", help="none | case1 | case2 | stuck6 | lost:4,damaged:7:0.8,…")
    ap.add_argument("--fault-time", type=float, default=6.5)
    ap.add_argument("--tell", action="store_true", help="tell the gateway (INJECT_FAILURE + EFF_i)")
    ap.add_argument("--tell-gcs", action="store_true",
                    help="tell it on the ground-station link (--gcs) instead of the simulator link")
    ap.add_argument("--method", type=int, default=None, help="CA_METHOD: 0 rftca, 1 pinv, 2 cgi, 3 wls, 4 rlsca")
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--duration", type=float, default=14.0)
    ap.add_argument("--w-variance", type=float, default=0.3)
    ap.add_argument("--port", type=int, default=4560)
    ap.add_argument("--out", default=str(ROOT / "out" / "jsbsim"))
    a = ap.parse_args()
    method = {None: "rftca", 0: "rftca", 1: "pinv", 2: "cgi", 3: "wls", 4: "rlsca"}[a.method]
    name = f"{a.scenario}_{a.fault.replace(':', '').replace(',', '-').replace('@', 'at')}_{method}"
    if a.fault != "none":
        name += "_told" if a.tell else "_untold"
    kw = dict(scenario=a.scenario, method=a.method, seed=a.seed, port=a.port, duration=a.duration,
              fault_time=a.fault_time, w_variance=a.w_variance)
    d, btext, _ = fly(a.out, name, fault=a.fault, tell=a.tell, tell_gcs=a.tell_gcs, **kw)
    free = None
    if a.fault != "none":
        free, _, _ = fly(a.out, f"{a.scenario}_none_{method}", **kw)
    out = pathlib.Path(a.out)
    plot(out / f"{name}.png", d, free, title=name.replace("_", " "))
    print(btext.strip().splitlines()[-1])
    print(f"wrote {out / (name + '.csv')} and {out / (name + '.png')}")
    e = rms(errors(d))
    print(f"RMS tracking error (α, β, p): {e[0]:.3f} deg, {e[1]:.3f} deg, {e[2]:.3f} deg/s; "
          f"max |α − α0| {np.abs(d['alpha']).max():.2f} deg, max |β| {np.abs(d['beta']).max():.2f} deg, "
          f"max |φ| {np.abs(d['phi']).max():.1f} deg")
    if free is not None:
        r = post_fault_ratio(d, free, a.fault_time)
        print(f"post-fault RMS ratio faulty / fault-free (α, β, p): {r[0]:.3f} {r[1]:.3f} {r[2]:.3f}")


if __name__ == "__main__":
    main()

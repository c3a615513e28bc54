"""The soak runs of scripts/soak (issue 13). Each prints one line:
<run>: <N> <units> in <s> s, RSS <a> KiB after warm-up, <b> KiB at the end (<b-a> KiB), ...
and exits non-zero when the RSS grew by more than 1 MiB after warm-up or a
reply was missed."""

import pathlib
import random
import shutil
import subprocess
import sys
import tempfile
import threading
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "scripts"))
sys.path.insert(0, str(ROOT / "tests" / "python"))

RFTCA = ROOT / "target" / "release" / "rftca"
LIMIT_KIB = 1024


def rss_kib(pid="self"):
    for line in pathlib.Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1])
    raise RuntimeError(f"no VmRSS for {pid}")


def report(run, n, unit, t0, start, end, extra=""):
    grew = end - start
    verdict = "flat" if grew <= LIMIT_KIB else "GREW"
    print(
        f"{run}: {n} {unit} in {time.monotonic() - t0:.0f} s, RSS {start} KiB after warm-up, "
        f"{end} KiB at the end ({grew:+d} KiB: {verdict}){extra}",
        flush=True,
    )
    return grew <= LIMIT_KIB


def soak_fmu(n):
    """n Gauss–Seidel steps of both FMUs through fmpy, in this process (RSS of this process)."""
    from fmu_master import STATES, Fmu, names

    out = pathlib.Path(tempfile.mkdtemp(prefix="soak-fmu-"))
    subprocess.run([str(RFTCA), "pack", "--out", str(out)], check=True, capture_output=True)
    ctrl = Fmu(out / "rftca_controller.fmu", "controller")
    plant = Fmu(out / "admire_plant.fmu", "plant")
    plant.start({"fault_case": 1})
    ctrl.start()
    c, p = ctrl.fmu, plant.fmu
    x_vr, x_in, r_vr = plant.vrs(STATES), ctrl.vrs(STATES), ctrl.vrs(["alpha_ref", "beta_ref", "p_ref"])
    u_out, u_in = ctrl.vrs(names("u", 7)), plant.vrs(names("u", 7))
    warm = min(10_000, n // 10)
    t0, t, start = time.monotonic(), 0.0, None
    ts = 0.01
    for k in range(n):
        if k == warm:
            start = rss_kib()
        # Stick steps every 5 s: α 4°, then p 3°/s, then rest.
        phase = (k // 500) % 3
        c.setReal(x_in, p.getReal(x_vr))
        c.setReal(r_vr, [4.0 if phase == 0 else 0.0, 0.0, 3.0 if phase == 1 else 0.0])
        c.doStep(t, ts)
        p.setReal(u_in, c.getReal(u_out))
        p.doStep(t, ts)
        t = (k + 1) * ts
    end = rss_kib()
    warnings = len(ctrl.log) + len(plant.log)
    x = p.getReal(x_vr)
    ctrl.free()
    plant.free()
    shutil.rmtree(out, ignore_errors=True)
    return report("fmu", n, "co-simulation steps", t0, start, end, f", {warnings} messages logged, final α {x[0]:.3f}°")


def soak_gateway(n):
    """n lockstep steps against the gateway over loopback TCP; a fault every 10^4 steps (RSS of the gateway)."""
    import numpy as np
    import test_gateway as tg

    tmp = pathlib.Path(tempfile.mkdtemp(prefix="soak-gw-"))
    peer = tg.Peer()
    gw = tg.Gateway(peer.port, tmp)
    peer.accept()
    x = np.zeros(5)
    missed = lagged = faults = 0
    warm = min(10_000, n // 10)
    t0, start = time.monotonic(), None
    try:
        for k in range(n):
            if k == warm:
                start = gw.rss_kib()
            if k and k % 10_000 == 0:
                # Servo 1..7 in turn: OFF, then STUCK, then OK again (MAVLink FAILURE_TYPE 1, 2, 0).
                j = k // 10_000
                ack = tg.inject(peer, [1, 2, 0][j % 3], (j // 3) % 7 + 1)
                faults += 1
                missed += ack is None
            time_usec = 1000 + k * 10_000
            peer.send(tg.state_message(peer.mav, time_usec, x))
            ctl = peer.wait_type("HIL_ACTUATOR_CONTROLS", 5.0)
            if ctl is None:
                missed += 1
            elif ctl.time_usec != time_usec:
                lagged += 1
            else:
                u = np.array(ctl.controls[:7]) * tg.SCALE
                x = tg.A @ x + tg.BV @ (tg.B @ u)
                if not np.all(np.abs(x) < 30.0):
                    x = np.zeros(5)
            # The peer keeps every message it parses: drop them, the soak measures the gateway.
            peer.inbox.clear()
            peer.received.clear()
        end = gw.rss_kib()
        alive = gw.alive()
    finally:
        gw.stop()
        peer.close()
        shutil.rmtree(tmp, ignore_errors=True)
    ok = report(
        "gateway", n, "lockstep steps", t0, start, end,
        f", {faults} faults injected, {missed} missed replies, {lagged} out of step, gateway alive: {alive}",
    )
    return ok and missed == 0 and lagged == 0 and alive


def soak_allocate(n):
    """n request lines through one `rftca allocate` process (RSS of that process)."""
    rng = random.Random(13)
    lines = []
    for i in range(1000):
        d = [round(rng.uniform(-0.5, 0.5), 4) for _ in range(3)]
        req = f'{{"d_des": {d}'
        if i % 3 == 1:
            eff = [1.0] * 7
            eff[i % 7] = round(rng.uniform(0.0, 1.0), 3)
            req += f', "eff": {eff}'
        if i % 5 == 2:
            req += f', "u_prev": {[round(rng.uniform(-20, 20), 2) for _ in range(7)]}'
        if i % 50 == 7:
            req += ', "method": "wls"'
        if i % 97 == 3:
            req = '{"d_des": [1, 2]}'  # refused: a clear error, and the next line is still served
        lines.append(req + "}\n")
    block = "".join(lines).encode()
    bad_per_block = sum(1 for s in lines if s.startswith('{"d_des": [1, 2]}'))
    proc = subprocess.Popen([str(RFTCA), "allocate"], stdin=subprocess.PIPE, stdout=subprocess.PIPE, bufsize=1 << 20)
    blocks = n // len(lines)

    def writer():
        for _ in range(blocks):
            proc.stdin.write(block)
        proc.stdin.close()

    th = threading.Thread(target=writer, daemon=True)
    t0, start, answers, errors = time.monotonic(), None, 0, 0
    th.start()
    warm = min(100_000, n // 10)
    end = None
    for line in proc.stdout:
        answers += 1
        if b'"error"' in line:
            errors += 1
        if answers == warm:
            start = rss_kib(proc.pid)
        if answers == blocks * len(lines) - 1:
            end = rss_kib(proc.pid)
    proc.wait()
    th.join()
    expected_errors = bad_per_block * blocks
    ok = report(
        "allocate", answers, "lines", t0, start, end,
        f", {errors} error answers ({expected_errors} expected), exit {proc.returncode}",
    )
    return ok and answers == blocks * len(lines) and errors == expected_errors and proc.returncode == 0


RUNS = {"fmu": (soak_fmu, 1_000_000), "gateway": (soak_gateway, 1_000_000), "allocate": (soak_allocate, 10_000_000)}

if __name__ == "__main__":
    run = sys.argv[1]
    fn, default = RUNS[run]
    n = int(float(sys.argv[2])) if len(sys.argv) > 2 else default
    sys.exit(0 if fn(n) else 1)

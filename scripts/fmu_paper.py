"""The paper's fault cases through the FMUs: a Gauss–Seidel master (fmpy)
steps rftca_controller.fmu then admire_plant.fmu at Ts for the fault-free run,
case 1 and case 2, writes their CSV, the figures (via `rftca plot`) and
out/fmu/summary.md, and checks the trajectories against the native run."""

import argparse
import csv
import pathlib
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor

import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
from fmu_master import AIRFRAME, ROOT, STATES, cosimulate_full, write_csv  # noqa: E402

CASES = {0: "none", 1: "case1", 2: "case2"}


def read_csv(path):
    with open(path) as f:
        rows = list(csv.DictReader(f))
    return {k: np.array([float(r[k]) for r in rows]) for k in rows[0]}


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--fmu-dir", default=str(ROOT / "target" / "fmu"))
    ap.add_argument("--native", default=str(ROOT / "out" / "paper"), help="folder of `rftca paper`")
    ap.add_argument("--out", default=str(ROOT / "out" / "fmu"))
    ap.add_argument("--ideal-actuators", action="store_true",
                    help="the paper's ideal actuators (FMU parameters rate_limits, actuator_lag false), "
                         "to compare with `rftca paper --ideal-actuators`")
    args = ap.parse_args()
    fmu_dir, native_dir, out = pathlib.Path(args.fmu_dir), pathlib.Path(args.native), pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    ctrl, plant = fmu_dir / "rftca_controller.fmu", fmu_dir / "admire_plant.fmu"
    native = {c: read_csv(native_dir / f"{name}_rftca.csv") for c, name in CASES.items()}
    refs = native[0]
    with ThreadPoolExecutor(len(CASES)) as pool:
        logs = dict(zip(CASES, pool.map(lambda c: cosimulate_full(ctrl, plant, c, refs, ideal=args.ideal_actuators), CASES)))
    lines = ["# RFTCA — the paper's fault cases through the FMUs", "",
             "Master: Gauss–Seidel, controller then plant, step 0.01 s (fmpy FMU2Slave).",
             "Actuators: " + ("ideal (the paper's)." if args.ideal_actuators else "physical (servo lag, rate and position limits)."), "",
             "| run | max \\|x − x_native\\| | max \\|u − u_native\\| |", "|---|---:|---:|"]
    worst = 0.0
    for c, name in CASES.items():
        path = out / f"{name}_fmu.csv"
        write_csv(path, logs[c])
        nx = np.column_stack([native[c][s] for s in STATES])
        nu = np.column_stack([native[c][f"u_{s['name']}"] for s in AIRFRAME["surfaces"]])
        dx, du = np.max(np.abs(logs[c]["x"] - nx)), np.max(np.abs(logs[c]["u"] - nu))
        worst = max(worst, dx, du)
        lines.append(f"| {name} | {dx:.3e} | {du:.3e} |")
    rftca = ROOT / "target" / "release" / "rftca"
    lines += ["", "Tracking (RMS of y − r) and surfaces:", ""]
    for c in (1, 2):
        table = subprocess.run(
            [str(rftca), "plot", "--run", f"fault-free (FMU)={out / 'none_fmu.csv'}",
             "--run", f"case {c} (FMU)={out / f'{CASES[c]}_fmu.csv'}", "--out", str(out),
             "--tag", f"{CASES[c]}_fmu", "--title", f"case {c} through the FMUs"],
            check=True, capture_output=True, text=True).stdout
        lines += [table.strip(), "", f"![states]({f'states_{CASES[c]}_fmu.png'}) ![surfaces]({f'surfaces_{CASES[c]}_fmu.png'})", ""]
    (out / "summary.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    print(f"wrote {out / 'summary.md'}", file=sys.stderr)
    if worst > 1e-9:
        sys.exit(f"the FMU co-simulation differs from the native run by {worst:.3e} > 1e-9")


if __name__ == "__main__":
    main()

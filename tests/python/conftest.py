"""Shared fixtures: the packed FMUs and the native reference runs. The FMU
wrapper and the co-simulation master live in scripts/fmu_master.py."""

import csv
import pathlib
import subprocess
import sys

import numpy as np
import pytest

ROOT = pathlib.Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "scripts"))
from fmu_master import AIRFRAME, STATES, TS, Fmu, cosimulate, names  # noqa: E402,F401

RFTCA = ROOT / "target" / "release" / "rftca"


@pytest.fixture(scope="session")
def fmu_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("fmu")
    subprocess.run([str(RFTCA), "pack", "--out", str(out)], check=True, capture_output=True)
    return out


@pytest.fixture(scope="session")
def controller_fmu(fmu_dir):
    return fmu_dir / "rftca_controller.fmu"


@pytest.fixture(scope="session")
def plant_fmu(fmu_dir):
    return fmu_dir / "admire_plant.fmu"


def read_csv(path):
    with open(path) as f:
        rows = list(csv.DictReader(f))
    return {k: np.array([float(r[k]) for r in rows]) for k in rows[0]}


def simulate_in_parallel(out, arg_lists):
    """`rftca simulate ARGS --out OUT` for each argument list, all at once; each must succeed."""
    procs = [subprocess.Popen([str(RFTCA), "simulate", *a, "--out", str(out)],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL) for a in arg_lists]
    for p in procs:
        assert p.wait() == 0


@pytest.fixture(scope="session")
def native_runs(tmp_path_factory):
    """`rftca simulate --ideal-actuators` (the paper's mode, in which the shipped gains
    track) for cases 1 and 2 (each also runs the fault-free case), in parallel."""
    out = tmp_path_factory.mktemp("native")
    simulate_in_parallel(out, [["--case", c, "--ideal-actuators"] for c in ("1", "2")])
    return {
        0: read_csv(out / "case1_rftca_faultfree.csv"),
        1: read_csv(out / "case1_rftca.csv"),
        2: read_csv(out / "case2_rftca.csv"),
    }



@pytest.fixture(scope="session")
def native_physical(tmp_path_factory):
    """`rftca simulate --scenario steps` with its defaults, the physical actuators: the
    fault-free run and both cases, RFTCA told about the fault and the nominal
    pseudo-inverse not told (--allocator pinv --no-reconfig)."""
    out = tmp_path_factory.mktemp("native-physical")
    runs = [["--case", c] + extra for c in ("1", "2") for extra in ([], ["--allocator", "pinv", "--no-reconfig"])]
    simulate_in_parallel(out, [["--scenario", "steps", *a] for a in runs])
    return {
        0: read_csv(out / "case1_rftca_faultfree.csv"),
        1: read_csv(out / "case1_rftca.csv"),
        2: read_csv(out / "case2_rftca.csv"),
        "pinv": {c: read_csv(out / f"case{c}_pinv_noreconfig.csv") for c in (1, 2)},
        "pinv_free": read_csv(out / "case1_pinv_noreconfig_faultfree.csv"),
    }


@pytest.fixture(scope="session")
def native_sdp_case1(tmp_path_factory):
    """`rftca simulate --case 1 --allocator rftca-sdp --ideal-actuators`: the clarabel reference route."""
    out = tmp_path_factory.mktemp("native-sdp")
    subprocess.run([str(RFTCA), "simulate", "--case", "1", "--allocator", "rftca-sdp", "--ideal-actuators",
                    "--out", str(out)],
                   check=True, capture_output=True)
    return read_csv(out / "case1_rftca-sdp.csv")

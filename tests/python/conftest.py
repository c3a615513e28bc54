"""Shared fixtures: the packed FMUs, the native reference runs, an FMU wrapper
that captures the FMU's log lines through the FMI logger callback."""

import csv
import json
import pathlib
import subprocess
import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)
from fmpy import calloc, free

ROOT = pathlib.Path(__file__).resolve().parents[2]
RFTCA = ROOT / "target" / "release" / "rftca"
AIRFRAME = json.loads((ROOT / "airframes" / "admire.json").read_text())
TS = AIRFRAME["ts"]
STATES = ["alpha", "beta", "p", "q", "r"]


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


@pytest.fixture(scope="session")
def native_runs(tmp_path_factory):
    """`rftca simulate` for cases 1 and 2 (each also runs the fault-free case), in parallel."""
    out = tmp_path_factory.mktemp("native")
    procs = [
        subprocess.Popen(
            [str(RFTCA), "simulate", "--case", c, "--out", str(out)],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        for c in ("1", "2")
    ]
    for p in procs:
        assert p.wait() == 0
    return {
        0: read_csv(out / "case1_rftca_faultfree.csv"),
        1: read_csv(out / "case1_rftca.csv"),
        2: read_csv(out / "case2_rftca.csv"),
    }


_extracted = {}


class Fmu:
    """One FMU instance with its value references and a captured log."""

    def __init__(self, path, name="instance", logging_on=False):
        path = str(path)
        if path not in _extracted:
            _extracted[path] = (read_model_description(path), extract(path))
        self.md, unzipdir = _extracted[path]
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.type = {v.name: v.type for v in self.md.modelVariables}
        self.log = []
        self.fmu = FMU2Slave(
            guid=self.md.guid,
            unzipDirectory=unzipdir,
            modelIdentifier=self.md.coSimulation.modelIdentifier,
            instanceName=name,
        )
        self._callbacks = self._make_callbacks()
        self.fmu.instantiate(callbacks=self._callbacks, loggingOn=logging_on)
        self.started = False

    def _make_callbacks(self):
        # No fmpy logger proxy: it keeps one global slot, so with several
        # instances every message would reach the last one. The FMU passes no
        # varargs (it escapes '%'), so the message is the text itself.
        def logger(env, instance, status, category, message):
            self.log.append((status, category.decode(), message.decode()))

        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(logger)
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        return cb

    def vrs(self, names):
        return [self.vr[n] for n in names]

    def start(self, params=None):
        self.fmu.setupExperiment(startTime=0.0)
        self.fmu.enterInitializationMode()
        for name, value in (params or {}).items():
            self.set(name, value)
        self.fmu.exitInitializationMode()
        self.started = True

    def set(self, name, value):
        t = self.type[name]
        if t == "Real":
            self.fmu.setReal([self.vr[name]], [value])
        elif t == "Integer":
            self.fmu.setInteger([self.vr[name]], [value])
        else:
            self.fmu.setBoolean([self.vr[name]], [value])

    def real(self, names):
        return np.array(self.fmu.getReal(self.vrs(names)))

    def messages(self):
        return [m for (_, _, m) in self.log]

    def free(self):
        if self.started:
            self.fmu.terminate()
        self.fmu.freeInstance()


def names(base, n):
    return [f"{base}[{i}]" for i in range(1, n + 1)]


def cosimulate(controller_fmu, plant_fmu, case, refs, seed=1, allocator=0):
    """Gauss–Seidel master: controller, then plant, step Ts (SPEC §4)."""
    ctrl = Fmu(controller_fmu, "controller")
    plant = Fmu(plant_fmu, "plant")
    plant.start({"fault_case": case, "seed": seed, "w_variance": 0.3})
    ctrl.start({"allocator": allocator})
    n = len(refs["alpha_ref"])
    x_log = np.zeros((n, 5))
    u_log = np.zeros((n, 7))
    status = np.zeros(n, dtype=int)
    in_vrs = ctrl.vrs(STATES + ["alpha_ref", "beta_ref", "p_ref"] + names("eff", 7))
    u_vrs = ctrl.vrs(names("u", 7))
    for k in range(n):
        t = k * TS
        x = plant.real(STATES)
        eff = plant.real(names("eff", 7))
        r = [refs["alpha_ref"][k], refs["beta_ref"][k], refs["p_ref"][k]]
        ctrl.fmu.setReal(in_vrs, list(x) + r + list(eff))
        ctrl.fmu.doStep(t, TS)
        u = np.array(ctrl.fmu.getReal(u_vrs))
        status[k] = ctrl.fmu.getInteger([ctrl.vr["alloc_status"]])[0]
        x_log[k], u_log[k] = x, u
        if k < n - 1:
            plant.fmu.setReal(plant.vrs(names("u", 7)), list(u))
            plant.fmu.doStep(t, TS)
    ctrl.free()
    plant.free()
    return x_log, u_log, status

"""A Gauss–Seidel FMI 2.0 master for the two RFTCA FMUs, on fmpy: used by the
tests (tests/python) and by the main job (scripts/fmu_paper.py)."""

import json
import pathlib

import numpy as np
from fmpy import calloc, extract, free, read_model_description
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)

ROOT = pathlib.Path(__file__).resolve().parents[1]
AIRFRAME = json.loads((ROOT / "airframes" / "admire.json").read_text())
TS = AIRFRAME["ts"]
STATES = ["alpha", "beta", "p", "q", "r"]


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


def actuator_params(ideal):
    """FMU parameters of `rftca simulate` (physical actuators: servo lag, rate
    limits in the plant and the allocator) or of `--ideal-actuators`."""
    on = not ideal
    return {"rate_limits": on, "actuator_lag": on}, {"rate_limits": on}


def cosimulate_full(controller_fmu, plant_fmu, case, refs, seed=1, allocator=0, ideal=False, reconfigure=True):
    """Gauss–Seidel master: controller, then plant, step Ts (SPEC §4). Returns
    every signal per sample: x, r, d_des, u, eff, delta (the plant's surface
    positions), lambda, alloc_status. ideal: the paper's ideal actuators, as
    `rftca simulate --ideal-actuators`; else physical, as `rftca simulate`.
    reconfigure=False: the controller keeps eff = 1 (`rftca simulate --no-reconfig`)."""
    ctrl = Fmu(controller_fmu, "controller")
    plant = Fmu(plant_fmu, "plant")
    plant_act, ctrl_act = actuator_params(ideal)
    plant.start({"fault_case": case, "seed": seed, "w_variance": 0.3, **plant_act})
    ctrl.start({"allocator": allocator, **ctrl_act})
    n = len(refs["alpha_ref"])
    log = {k: np.zeros((n, w)) for k, w in [("x", 5), ("r", 3), ("d_des", 3), ("u", 7), ("eff", 7), ("delta", 7)]}
    log["lambda"] = np.zeros(n)
    log["status"] = np.zeros(n, dtype=int)
    in_vrs = ctrl.vrs(STATES + ["alpha_ref", "beta_ref", "p_ref"] + names("eff", 7))
    out_vrs = ctrl.vrs(names("u", 7) + names("d_des", 3) + ["lambda"])
    for k in range(n):
        t = k * TS
        x = plant.real(STATES)
        eff = plant.real(names("eff", 7))
        log["delta"][k] = plant.real(names("delta", 7))
        r = [refs["alpha_ref"][k], refs["beta_ref"][k], refs["p_ref"][k]]
        ctrl.fmu.setReal(in_vrs, list(x) + r + (list(eff) if reconfigure else [1.0] * 7))
        ctrl.fmu.doStep(t, TS)
        out = np.array(ctrl.fmu.getReal(out_vrs))
        u = out[:7]
        log["x"][k], log["r"][k], log["eff"][k], log["u"][k] = x, r, eff, u
        log["d_des"][k], log["lambda"][k] = out[7:10], out[10]
        log["status"][k] = ctrl.fmu.getInteger([ctrl.vr["alloc_status"]])[0]
        if k < n - 1:
            plant.fmu.setReal(plant.vrs(names("u", 7)), list(u))
            plant.fmu.doStep(t, TS)
    ctrl.free()
    plant.free()
    return log


def cosimulate(controller_fmu, plant_fmu, case, refs, seed=1, allocator=0, ideal=False):
    """States, commands and statuses of a co-simulation."""
    log = cosimulate_full(controller_fmu, plant_fmu, case, refs, seed, allocator, ideal)
    return log["x"], log["u"], log["status"]


def write_csv(path, log):
    """The columns of `rftca simulate`'s CSV (iterations and solve time are not outputs: 0)."""
    surf = [s["name"] for s in AIRFRAME["surfaces"]]
    head = (["t"] + STATES + ["alpha_ref", "beta_ref", "p_ref"] + [f"d_des{i}" for i in (1, 2, 3)]
            + [f"u_{s}" for s in surf] + [f"eff_{s}" for s in surf] + [f"delta_{s}" for s in surf]
            + ["lambda", "alloc_status", "iterations", "solve_us"])
    with open(path, "w") as f:
        f.write(",".join(head) + "\n")
        for k in range(len(log["lambda"])):
            vals = [f"{k * TS:.2f}"] + [f"{v:.17e}" for key in ("x", "r", "d_des", "u", "eff", "delta") for v in log[key][k]]
            vals += [f"{log['lambda'][k]:.17e}", str(log["status"][k]), "0", "0"]
            f.write(",".join(vals) + "\n")

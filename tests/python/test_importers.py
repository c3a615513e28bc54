"""A second FMI importer: the C container of fmu-manipulation-toolbox (PyPI,
pinned in scripts/requirements.txt, installed by scripts/setup).

The container is an FMU whose C code (the toolbox's prebuilt container.so) is an
FMI 2.0 importer: it unzips the embedded FMUs into its resources, dlopens their
shared objects and calls fmi2Instantiate, fmi2SetReal, fmi2DoStep, fmi2GetReal
on them. fmpy only drives the container's own interface; every call that
reaches our FMUs comes from the container's code (checked in /proc/self/maps:
the FMU's .so is mapped from the container's resources).

fmpy's closed loop (scripts/fmu_master.py, physical actuators, fault case 1,
the default allocator) is recorded, each FMU is replayed from its recorded
inputs in a container of its own, and the closed loop is run inside one
container (sequential: controller, then plant, as the fmpy master). Every
output at every sample agrees with fmpy to 1e-12 (in fact exactly)."""

import pathlib
import shutil

import numpy as np
import pytest
from conftest import STATES, TS, Fmu, names

from fmu_master import cosimulate_full

try:
    from fmu_manipulation_toolbox.container import FMUContainer
except ImportError as e:  # every test here fails (never skips): the second importer is part of the suite
    FMUContainer, MISSING = None, f"fmu-manipulation-toolbox is missing ({e}): run scripts/setup"
else:
    MISSING = None

TOL = 1e-12
CTRL = "rftca_controller.fmu"
PLANT = "admire_plant.fmu"
CTRL_IN = STATES + ["alpha_ref", "beta_ref", "p_ref"] + names("eff", 7)
CTRL_OUT = names("u", 7) + names("d_des", 3) + ["lambda"]
PLANT_OUT = STATES + names("eff", 7) + names("delta", 7)
CASE = 1


@pytest.fixture(autouse=True)
def _importer_installed():
    if MISSING:
        pytest.fail(MISSING)


@pytest.fixture(scope="module")
def recorded(controller_fmu, plant_fmu, native_physical):
    """fmpy's closed loop: the step scenario, physical actuators (the FMUs' defaults), fault case 1, allocator 0."""
    return cosimulate_full(controller_fmu, plant_fmu, CASE, native_physical[0])


@pytest.fixture(scope="module")
def box_dir(tmp_path_factory, controller_fmu, plant_fmu):
    d = tmp_path_factory.mktemp("containers")
    for f in (controller_fmu, plant_fmu):
        shutil.copy(f, d / f.name)
    return d


def make_container(box_dir, name, fmus, inputs=(), outputs=(), links=(), start=(), sequential=False):
    """A container FMU of `fmus` (in this order): inputs (exposed, fmu, port), outputs (fmu, port, exposed),
    links (fmu, port, fmu, port), start values (fmu, port, value); nothing automatic. Built once per name."""
    path = box_dir / f"{name}.fmu"
    if path.exists():
        return path
    c = FMUContainer(name, box_dir)
    for f in fmus:
        c.get_fmu(f)
    for exposed, fmu, port in inputs:
        c.add_input(exposed, fmu, port)
    for fmu, port, exposed in outputs:
        c.add_output(fmu, port, exposed)
    for link in links:
        c.add_link(*link)
    for fmu, port, value in start:
        c.add_start_value(fmu, port, value)
    c.add_implicit_rule(auto_input=False, auto_output=False, auto_link=False)
    c.make_fmu(path.name, step_size=TS, sequential=sequential)
    return path


def run_container(path, embedded, inputs, real_out, int_out=()):
    """Drive a container with fmpy: at sample k set `inputs` (name -> array, one value per sample), step
    (k Ts, Ts), read the outputs. Returns the outputs after initialisation and after each step. Checks that the
    container, not fmpy, loaded each embedded FMU: its .so is mapped from the container's resources."""
    box = Fmu(path, path.stem)
    box.start()
    unzipdir = pathlib.Path(box.fmu.unzipDirectory).resolve()
    maps = pathlib.Path("/proc/self/maps").read_text().split()
    for stem in embedded:
        mapped = [m for m in maps if m.endswith(f"/binaries/linux64/{stem}.so")]
        assert any(pathlib.Path(m).is_relative_to(unzipdir / "resources") for m in mapped), \
            f"{stem}.so is not loaded from the container {path.name}: {mapped}"
    in_names = list(inputs)
    in_vrs, rv, iv = box.vrs(in_names), box.vrs(real_out), box.vrs(int_out)
    n = len(next(iter(inputs.values()))) if inputs else 0
    init = np.array(box.fmu.getReal(rv))
    real = np.zeros((n, len(real_out)))
    ints = np.zeros((n, len(int_out)), dtype=int)
    for k in range(n):
        if in_vrs:
            box.fmu.setReal(in_vrs, [float(inputs[i][k]) for i in in_names])
        box.fmu.doStep(k * TS, TS)
        real[k] = box.fmu.getReal(rv)
        if iv:
            ints[k] = box.fmu.getInteger(iv)
    box.free()
    return init, real, ints


def controller_inputs(log):
    cols = np.column_stack([log["x"], log["r"], log["eff"]])
    return {name: cols[:, j] for j, name in enumerate(CTRL_IN)}


def replay_controller(box_dir, log):
    path = make_container(box_dir, "controller_box", [CTRL],
                          inputs=[(n, CTRL, n) for n in CTRL_IN],
                          outputs=[(CTRL, n, n) for n in CTRL_OUT + ["alloc_status"]],
                          start=[(CTRL, "allocator", "0")])
    _, real, ints = run_container(path, ["rftca_controller"], controller_inputs(log), CTRL_OUT, ["alloc_status"])
    return real, ints[:, 0]


def replay_plant(box_dir, log, n=None):
    """The plant from the recorded commands: u[k] enters at sample k; its outputs after that step are fmpy's
    at sample k + 1."""
    path = make_container(box_dir, "plant_box", [PLANT],
                          inputs=[(n, PLANT, n) for n in names("u", 7)],
                          outputs=[(PLANT, n, n) for n in PLANT_OUT],
                          start=[(PLANT, "fault_case", str(CASE))])
    u = log["u"][:-1]
    init, real, _ = run_container(path, ["admire_plant"], {f"u[{i + 1}]": u[:, i] for i in range(7)}, PLANT_OUT)
    return init, real


def plant_record(log):
    return np.column_stack([log["x"], log["eff"], log["delta"]])


def worst(a, b):
    return float(np.max(np.abs(np.asarray(a, float) - np.asarray(b, float))))


def test_controller_in_the_container_replays_fmpy(box_dir, recorded):
    real, status = replay_controller(box_dir, recorded)
    want = np.column_stack([recorded["u"], recorded["d_des"], recorded["lambda"]])
    diff = worst(real, want)
    print(f"controller: {len(want)} samples, max |container - fmpy| = {diff:.3e}")
    assert diff <= TOL
    assert (status == recorded["status"]).all()
    assert np.ptp(recorded["u"], axis=0).max() > 1.0  # the run commands the surfaces


def test_plant_in_the_container_replays_fmpy(box_dir, recorded):
    init, real = replay_plant(box_dir, recorded)
    want = plant_record(recorded)
    diff = max(worst(init, want[0]), worst(real, want[1:]))
    print(f"plant: {len(want)} samples, max |container - fmpy| = {diff:.3e}")
    assert diff <= TOL
    assert (recorded["eff"][-1] < 1).any()  # the fault of case 1 was injected


def test_closed_loop_in_the_container_equals_fmpy(box_dir, recorded):
    """Controller and plant coupled inside the container, sequentially in this order (Gauss–Seidel, as the
    fmpy master): after the step at sample k, the controller's outputs are fmpy's at k and the plant's at k + 1."""
    links = [(PLANT, n, CTRL, n) for n in STATES + names("eff", 7)] + [(CTRL, n, PLANT, n) for n in names("u", 7)]
    outputs = ([(PLANT, n, f"plant.{n}") for n in PLANT_OUT] + [(CTRL, n, f"controller.{n}") for n in CTRL_OUT]
               + [(CTRL, "alloc_status", "controller.alloc_status")])
    path = make_container(box_dir, "loop_box", [CTRL, PLANT], sequential=True,
                          inputs=[(n, CTRL, n) for n in ("alpha_ref", "beta_ref", "p_ref")],
                          outputs=outputs, links=links,
                          start=[(PLANT, "fault_case", str(CASE)), (CTRL, "allocator", "0")])
    refs = {n: recorded["r"][:-1, j] for j, n in enumerate(("alpha_ref", "beta_ref", "p_ref"))}
    real_out = [f"plant.{n}" for n in PLANT_OUT] + [f"controller.{n}" for n in CTRL_OUT]
    init, real, ints = run_container(path, ["rftca_controller", "admire_plant"], refs, real_out,
                                     ["controller.alloc_status"])
    p = len(PLANT_OUT)
    want_plant = plant_record(recorded)
    want_ctrl = np.column_stack([recorded["u"], recorded["d_des"], recorded["lambda"]])[:-1]
    diff = max(worst(init[:p], want_plant[0]), worst(real[:, :p], want_plant[1:]), worst(real[:, p:], want_ctrl))
    print(f"closed loop: {len(want_plant)} samples, max |container - fmpy| = {diff:.3e}")
    assert diff <= TOL
    assert (ints[:, 0] == recorded["status"][:-1]).all()


@pytest.mark.parametrize("which", ["controller", "plant"])
def test_the_replay_catches_a_perturbed_input(which, box_dir, recorded):
    """The comparison is sharp: one input perturbed by 1e-9 at one sample after the fault moves the replayed
    outputs away from fmpy's by more than the tolerance."""
    k0 = int(7.0 / TS)
    log = {k: v.copy() for k, v in recorded.items()}
    if which == "controller":
        log["x"][k0, 0] += 1e-9
        real, _ = replay_controller(box_dir, log)
        want = np.column_stack([recorded["u"], recorded["d_des"], recorded["lambda"]])
    else:
        log["u"][k0, 0] += 1e-9
        _, real = replay_plant(box_dir, log)
        want = plant_record(recorded)[1:]
    # The plant's outputs after the step at sample k0 are row k0 of `real` too (fmpy's sample k0 + 1).
    diff = np.abs(real - want).max(axis=1)
    print(f"{which}: input perturbed by 1e-9 at sample {k0}: |container - fmpy| = {diff[k0]:.3e} there, "
          f"before it {diff[:k0].max():.1e}")
    assert (diff[:k0] <= TOL).all()
    assert diff[k0] > 100 * TOL

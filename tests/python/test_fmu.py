"""The two FMUs with fmpy (issue 3): validation, simulate_fmu on each alone,
the Gauss–Seidel co-simulation against the native `rftca simulate`, and
misuse of the FMI API: defined status, a log line, and a process that lives on.
Issue 9: the physical actuators (plant alone against numpy, the rate bound at
every sample of a co-simulation); the tracking comparisons run in the paper's
ideal-actuator mode."""

import subprocess
import zipfile
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest
from conftest import AIRFRAME, STATES, TS, Fmu, cosimulate, names
from fmu_master import cosimulate_full
from fmpy import simulate_fmu
from fmpy.fmi1 import FMICallException
from fmpy.validation import validate_fmu

A = np.array(AIRFRAME["a"])
BV = np.array(AIRFRAME["bv"])
B = np.array(AIRFRAME["b"])
C = np.array(AIRFRAME["c"])
K = np.array(AIRFRAME["controller"]["k"])
KREF = np.array(AIRFRAME["controller"]["kref"])
TAU = np.array(AIRFRAME["controller"]["prefilter_tau"])
UMIN = np.array([s["min"] for s in AIRFRAME["surfaces"]])
UMAX = np.array([s["max"] for s in AIRFRAME["surfaces"]])


@pytest.mark.parametrize("which", ["controller_fmu", "plant_fmu"])
def test_validates_with_no_problems(which, request):
    assert validate_fmu(str(request.getfixturevalue(which))) == []


@pytest.mark.parametrize("which", ["controller_fmu", "plant_fmu"])
def test_binary_depends_only_on_the_c_runtime(which, request, tmp_path):
    path = request.getfixturevalue(which)
    with zipfile.ZipFile(path) as z:
        so = [n for n in z.namelist() if n.startswith("binaries/linux64/")]
        assert so == [f"binaries/linux64/{path.stem}.so"]
        z.extract(so[0], tmp_path)
    out = subprocess.run(["ldd", str(tmp_path / so[0])], capture_output=True, text=True, check=True).stdout
    libs = {line.split()[0] for line in out.splitlines() if line.strip()}
    allowed = ("linux-vdso", "libc.so", "libm.so", "libgcc_s.so", "libpthread.so", "libdl.so", "ld-linux", "/lib64/ld-linux")
    assert libs and all(l.startswith(allowed) for l in libs), libs


def test_plant_alone_follows_the_difference_equation(plant_fmu):
    """Ideal actuators (rate_limits and actuator_lag false): today's x(k+1) = A x + Bv B u."""
    u = np.array([2.0, -1.0, 3.0, 0.5, -0.5, 1.0, 4.0])
    sig = np.array([(0.0, *u), (2.0, *u)], dtype=[("time", float)] + [(n, float) for n in names("u", 7)])
    res = simulate_fmu(str(plant_fmu), stop_time=2.0, step_size=TS, output_interval=TS, input=sig,
                       start_values={"w_variance": 0.0, "rate_limits": False, "actuator_lag": False}, output=STATES)
    x = np.zeros(5)
    for row in res:
        assert np.allclose([row[s] for s in STATES], x, atol=1e-12, rtol=1e-10), row["time"]
        x = A @ x + BV @ (B @ u)


def test_controller_alone_computes_the_control_law(controller_fmu):
    xs = {"alpha": 1.0, "beta": -0.5, "p": 2.0, "q": 0.3, "r": -0.2, "alpha_ref": 3.0, "beta_ref": 0.0, "p_ref": 1.0}
    eff = [1.0, 1.0, 1.0, 0.0, 1.0, 1.0, 0.8]
    start = dict(xs, **{f"eff[{i + 1}]": e for i, e in enumerate(eff)})
    res = simulate_fmu(str(controller_fmu), stop_time=0.05, step_size=TS, output_interval=TS, start_values=start,
                       output=names("u", 7) + names("d_des", 3) + ["lambda", "alloc_status"])
    row = res[-1]
    x = np.array([xs[s] for s in STATES])
    r = np.array([xs["alpha_ref"], xs["beta_ref"], xs["p_ref"]])
    # The reference passes the first-order prefilter τ ṙ_f = r − r_f from r_f = 0: after
    # n updates (one per doStep; the output at t_n follows the n-th) r_f = r (1 − e^{−n Ts/τ}).
    n = round(row["time"] / TS)
    r_f = r * (1 - np.exp(-n * TS / TAU))
    d = K @ x + KREF @ r_f
    assert np.allclose([row[n] for n in names("d_des", 3)], d, rtol=1e-12, atol=1e-12)
    u = np.array([row[n] for n in names("u", 7)])
    assert np.all(u >= UMIN) and np.all(u <= UMAX)
    assert u[3] == 0.0  # the lost surface is held at neutral
    # λ is the worst case of u over ‖θ‖ ≤ ρ, found here by ascent over θ (per-surface Bᵢ).
    assert abs(worst_case_by_ascent(u, np.array(eff), d, 0.1) - row["lambda"]) <= 1e-6 * (1 + row["lambda"])
    assert row["alloc_status"] == 0


def worst_case_by_ascent(u, eff, d, rho, starts=8, iters=3000, seed=0):
    """max over ‖θ‖ ≤ ρ of ‖(B + Σ θᵢ Bᵢ) W u − d‖², Bᵢ = column i of B: each step
    θ̃ ← g/‖g‖, g = Pᵀ(n + Pθ̃), maximises the linearisation over the ball."""
    wu = eff * u
    n = B @ wu - d
    p = rho * B * wu  # column i: ρ Bᵢ W u
    rng = np.random.default_rng(seed)
    best = float(n @ n)
    for _ in range(starts):
        th = rng.normal(size=7)
        th /= np.linalg.norm(th)
        for _ in range(iters):
            g = p.T @ (n + p @ th)
            if np.linalg.norm(g) == 0:
                break
            th = g / np.linalg.norm(g)
        best = max(best, float(np.sum((n + p @ th) ** 2)))
    return best


@pytest.mark.parametrize("case", [0, 1, 2])
def test_cosimulation_equals_native_simulation(case, controller_fmu, plant_fmu, native_runs):
    native = native_runs[case]
    x, u, status = cosimulate(controller_fmu, plant_fmu, case, native, ideal=True)
    nx = np.column_stack([native[s] for s in STATES])
    nu = np.column_stack([native[f"u_{s['name']}"] for s in AIRFRAME["surfaces"]])
    assert x.shape == nx.shape
    assert np.max(np.abs(x - nx)) <= 1e-9
    assert np.max(np.abs(u - nu)) <= 1e-9
    assert np.array_equal(status, native["alloc_status"].astype(int))
    assert np.count_nonzero(status == 2) == 0  # no fallback


def moment_error_gain(k):
    """gᵢ = Σⱼ ‖eᵢᵀ (A + Bv K)ʲ Bv‖₂: a moment error of norm ≤ δ at every sample moves
    state i of the closed loop by at most gᵢ δ (ℓ∞-induced norm)."""
    acl = A + BV @ k
    p, g = BV.copy(), np.zeros(A.shape[0])
    for _ in range(20000):
        g += np.linalg.norm(p, axis=1)
        p = acl @ p
    return g


def solver_trajectory_tolerance(lambda_max, rho=0.1):
    """Per-state bound on |x_sdp − x_fast| (issue 8). Clarabel stops within 1e-8·(1 + λ)
    of the optimal λ, the fast solver within 1e-9·λ + 1e-11; λ grows as ‖δv‖²(1 − ρ)² in a
    change δv of the nominal moment, so the moments differ by δ ≤ √(sum)/(1 − ρ); the
    loop carries it into the states by gᵢ, and a factor 2 covers the allocation's moment
    gain (within 1 ± ρ of identity). Same derivation as tests/common/mod.rs."""
    delta = np.sqrt(1e-8 * (1 + lambda_max) + 1e-9 * lambda_max + 1e-11) / (1 - rho)
    return 2 * moment_error_gain(K) * delta


def test_cosimulation_with_the_sdp_solver(controller_fmu, plant_fmu, native_runs, native_sdp_case1):
    """allocator = 5 (the clarabel SDP) through the FMUs equals the native SDP run (same
    code, same machine), and stays within the solvers' derived tolerance of the default
    fast solver's trajectory (issues 5, 8)."""
    x, u, _ = cosimulate(controller_fmu, plant_fmu, 1, native_runs[1], allocator=5, ideal=True)
    nx = np.column_stack([native_sdp_case1[s] for s in STATES])
    assert np.max(np.abs(x - nx)) <= 1e-9
    fast = np.column_stack([native_runs[1][s] for s in STATES])
    lam = max(np.max(native_runs[1]["lambda"]), np.max(native_sdp_case1["lambda"]))
    tol = solver_trajectory_tolerance(lam)
    assert np.all(np.max(np.abs(x - fast), axis=0) <= tol), (np.max(np.abs(x - fast), axis=0), tol)
    # The check has teeth: a trajectory whose u was 1e-4 relative off would fail it.
    off = perturbation_response(native_runs[1], 1e-4)
    assert np.any(np.max(np.abs(off), axis=0) > tol)


def perturbation_response(run, rel):
    """How far the closed loop A + Bv K moves from the native run when every command is
    off by `rel` relative: e(k+1) = (A + Bv K) e(k) + Bv B W u(k)·rel."""
    u = np.column_stack([run[f"u_{s['name']}"] for s in AIRFRAME["surfaces"]])
    eff = np.column_stack([run[f"eff_{s['name']}"] for s in AIRFRAME["surfaces"]])
    acl = A + BV @ K
    e = np.zeros((len(u), A.shape[0]))
    for k in range(len(u) - 1):
        e[k + 1] = acl @ e[k] + BV @ (B @ (eff[k] * u[k])) * rel
    return e


def test_cosimulation_tracks_faults_as_well_as_fault_free(controller_fmu, plant_fmu, native_runs):
    refs = native_runs[0]
    r = np.column_stack([refs["alpha_ref"], refs["beta_ref"], refs["p_ref"]])

    def rms(case):
        x, _, _ = cosimulate(controller_fmu, plant_fmu, case, refs, ideal=True)
        return np.sqrt(np.mean((x @ C.T - r) ** 2, axis=0))

    with ThreadPoolExecutor(3) as pool:
        free, c1, c2 = pool.map(rms, [0, 1, 2])
    for faulty in (c1, c2):
        assert np.all(faulty / free <= 1.25), faulty / free


# ---------------------------------------------------------------- physical actuators (issue 9)

# SPEC §1, typed in: rate·Ts per sample (deg), servo pole exp(−20 Ts).
STEP = np.array([50, 50, 150, 150, 150, 150, 100.0]) * TS
SERVO = np.exp(-20.0 * TS)


def servo_step(delta, u, lag=True, rate=True):
    """The actuator model of SPEC §1 / issue 9 in numpy: lag, then rate, then position."""
    d = SERVO * delta + (1 - SERVO) * u if lag else u.copy()
    if rate:
        d = np.clip(d, delta - STEP, delta + STEP)
    return np.clip(d, UMIN, UMAX)


def test_plant_defaults_are_physical(plant_fmu, controller_fmu):
    for path, flags in ((plant_fmu, ("rate_limits", "actuator_lag")), (controller_fmu, ("rate_limits",))):
        f = Fmu(path, "defaults")
        starts = {v.name: v.start for v in f.md.modelVariables}
        for flag in flags:
            assert f.type[flag] == "Boolean" and starts[flag] in ("true", True), (path.name, flag, starts[flag])
        f.free()


@pytest.mark.parametrize("lag,rate", [(True, True), (True, False), (False, True), (False, False)])
def test_plant_alone_against_numpy_actuators(plant_fmu, lag, rate):
    """Commands that jump beyond the rates and the limits, and a fault (case 1) and an
    uncertain θ: x and δ at every sample against the numpy model, to 1e-12."""
    theta = np.array([0.03, 0.0, -0.02, 0.0, 0.05, 0.0, -0.04])
    p = Fmu(plant_fmu, "plant-actuators")
    p.start({"w_variance": 0.0, "fault_case": 1, "rate_limits": rate, "actuator_lag": lag,
             **{f"theta[{i + 1}]": t for i, t in enumerate(theta)}})
    rng = np.random.default_rng(5)
    bt = B * (1 + theta)  # per-surface Bᵢ: column i scaled by 1 + θᵢ
    x, delta = np.zeros(5), np.zeros(7)
    for k in range(800):
        assert np.allclose(p.real(STATES), x, atol=1e-12, rtol=1e-10), k
        assert np.allclose(p.real(names("delta", 7)), delta, atol=1e-12, rtol=0), k
        eff = p.real(names("eff", 7))
        # Square waves of ±40 deg (beyond every limit), noisy in between.
        u = (40.0 if (k // 60) % 2 == 0 else -40.0) * np.array([1, -1, 1, -1, 1, -1, 1.0])
        if (k // 30) % 3 == 2:
            u = rng.uniform(-10, 10, 7)
        new = servo_step(delta, u, lag, rate)
        if rate:
            assert np.all(np.abs(new - delta) <= STEP + 1e-12)
        x = A @ x + BV @ (bt @ (eff * new))
        delta = new
        p.fmu.setReal(p.vrs(names("u", 7)), list(u))
        p.fmu.doStep(k * TS, TS)
    p.free()


def assert_rate_bounds(u, delta, label):
    """|u(k) − u(k−1)| ≤ rate·Ts + 1e-9 at every sample, u(−1) = neutral (0), and the
    plant's surfaces move no faster."""
    du = np.abs(np.diff(np.vstack([np.zeros(7), u]), axis=0))
    assert np.all(du <= STEP + 1e-9), (label, np.max(du / STEP))
    dd = np.abs(np.diff(delta, axis=0))
    assert np.all(dd <= STEP + 1e-9), (label, np.max(dd / STEP))
    return np.max(du / STEP)


def test_physical_cosimulation_equals_native_and_respects_the_rates(controller_fmu, plant_fmu, native_physical):
    """The FMUs with their default parameters equal `rftca simulate --scenario steps` with its
    defaults (physical actuators), and no command moves more than rate·Ts in a sample."""
    for case in (0, 1, 2):
        native = native_physical[case]
        log = cosimulate_full(controller_fmu, plant_fmu, case, native)
        nx = np.column_stack([native[s] for s in STATES])
        surf = [s["name"] for s in AIRFRAME["surfaces"]]
        nu = np.column_stack([native[f"u_{s}"] for s in surf])
        nd = np.column_stack([native[f"delta_{s}"] for s in surf])
        assert np.max(np.abs(log["x"] - nx)) <= 1e-9
        assert np.max(np.abs(log["u"] - nu)) <= 1e-9
        assert np.max(np.abs(log["delta"] - nd)) <= 1e-9
        worst = assert_rate_bounds(log["u"], log["delta"], f"case {case}")
        assert worst > 1 - 1e-6, "the rate window never bound: a weak test"
        # δ follows the servo model from the commands, recomputed in numpy.
        delta = np.zeros(7)
        for k in range(len(log["u"])):
            assert np.allclose(log["delta"][k], delta, atol=1e-9, rtol=0), k
            delta = servo_step(delta, log["u"][k])


def tracking_rms(log):
    return np.sqrt(np.mean((log["x"][:, :3] - log["r"]) ** 2, axis=0))


def test_physical_step_scenario_through_the_fmus(controller_fmu, plant_fmu, native_physical):
    """Issue 9 acceptance through fmpy: the step scenario with physical actuators is stable,
    leaves rate saturation within 2 s of each reference step and fault onset, tracks within
    1.25× the fault-free RMS in both cases, and the nominal pseudo-inverse not told about
    the fault is measurably worse (by more than 0.02 in the worst axis' ratio)."""
    refs = native_physical[0]
    free = cosimulate_full(controller_fmu, plant_fmu, 0, refs)
    pinv_free = cosimulate_full(controller_fmu, plant_fmu, 0, refs, allocator=1, reconfigure=False)
    native_pinv_free = np.column_stack([native_physical["pinv_free"][s] for s in STATES])
    assert np.max(np.abs(pinv_free["x"] - native_pinv_free)) <= 1e-9
    r = free["r"]
    jumps = set(np.flatnonzero(np.any(np.diff(r, axis=0) != 0, axis=1)) + 1)
    for case, onset in ((1, 6.5), (2, 8.5)):
        log = cosimulate_full(controller_fmu, plant_fmu, case, refs)
        assert np.max(np.abs(log["x"])) < 40 and np.max(np.abs(log["x"][-1])) < 2, "not stable"
        events = sorted(jumps | {int(round(onset / TS)) + 1})
        du = np.abs(np.diff(np.vstack([np.zeros(7), log["u"]]), axis=0))
        saturated = np.any(du >= STEP * (1 - 1e-6), axis=1)
        for e, k0 in enumerate(events):
            k1 = events[e + 1] if e + 1 < len(events) else len(saturated)
            hits = np.flatnonzero(saturated[k0:k1])
            assert len(hits) == 0 or hits[-1] * TS <= 2.0, f"case {case}: rate-saturated {hits[-1] * TS} s after {k0 * TS} s"
        ratio = tracking_rms(log) / tracking_rms(free)
        assert np.all(ratio <= 1.25), (case, ratio)
        untold = cosimulate_full(controller_fmu, plant_fmu, case, refs, allocator=1, reconfigure=False)
        native_untold = np.column_stack([native_physical["pinv"][case][s] for s in STATES])
        assert np.max(np.abs(untold["x"] - native_untold)) <= 1e-9, "FMU ≠ rftca simulate --no-reconfig"
        untold_ratio = tracking_rms(untold) / tracking_rms(pinv_free)
        assert np.max(untold_ratio) > np.max(ratio) + 0.02, (case, untold_ratio, ratio)


def test_controller_alone_rate_window_at_every_sample(controller_fmu):
    """A state that jumps every sample: the controller FMU's command still moves at most
    rate·Ts per sample (rate_limits true by default), for every allocator; with
    rate_limits false it jumps further."""
    rng = np.random.default_rng(11)
    states = rng.uniform(-8, 8, (60, 5))

    def commands(allocator, rate_limits):
        f = Fmu(controller_fmu, f"rate-{allocator}-{rate_limits}")
        f.start({"allocator": allocator, "rate_limits": rate_limits})
        out = []
        for k, x in enumerate(states):
            f.fmu.setReal(f.vrs(STATES + ["alpha_ref"]), list(x) + [4.0])
            f.fmu.doStep(k * TS, TS)
            out.append(f.real(names("u", 7)))
        f.free()
        return np.array(out)

    for allocator in range(6):
        u = commands(allocator, True)
        du = np.abs(np.diff(np.vstack([np.zeros(7), u]), axis=0))
        assert np.all(du <= STEP + 1e-9), (allocator, np.max(du / STEP))
        free = commands(allocator, False)
        dfree = np.abs(np.diff(np.vstack([np.zeros(7), free]), axis=0))
        assert np.max(dfree / STEP) > 1.5, allocator


# ---------------------------------------------------------------- misuse


def status_of(call):
    """The fmi2Status a wrapped fmpy call returned (fmpy raises above warning)."""
    try:
        call()
        return 0
    except FMICallException as e:
        return e.status


def test_wrong_call_order_is_refused_and_logged(controller_fmu):
    f = Fmu(controller_fmu, "order")
    assert status_of(lambda: f.fmu.doStep(0.0, TS)) == 3
    assert any("illegal call in state Instantiated" in m for m in f.messages())
    assert status_of(lambda: f.fmu.exitInitializationMode()) == 3
    assert status_of(lambda: f.fmu.setReal([f.vr["u[1]"]], [1.0])) == 3
    assert any("u[1] is an Output" in m for m in f.messages())
    # After the refusals the instance still works normally.
    f.start()
    assert status_of(lambda: f.fmu.doStep(0.0, TS)) == 0
    assert status_of(lambda: f.fmu.setReal([f.vr["Ts"]], [0.01])) == 3  # fixed parameter after initialisation
    assert any("cannot be set in state StepComplete" in m for m in f.messages())
    assert status_of(lambda: f.fmu.enterInitializationMode()) == 3
    assert status_of(lambda: f.fmu.getFMUState()) == 3
    f.free()


def test_nan_input_holds_the_last_command(controller_fmu, plant_fmu):
    f = Fmu(controller_fmu, "nan")
    f.start()
    f.fmu.setReal(f.vrs(["alpha", "alpha_ref"]), [1.0, 2.0])
    f.fmu.doStep(0.0, TS)
    u_good = f.real(names("u", 7))
    st = f.fmu.fmi2SetReal(f.fmu.component, (ctypes_vr := _vr_array([f.vr["beta"]])), 1, _real_array([float("nan")]))
    assert st == 1 and any("not finite" in m for m in f.messages())
    assert f.fmu.fmi2DoStep(f.fmu.component, TS, TS, 1) == 1
    assert np.array_equal(f.real(names("u", 7)), u_good)
    assert f.fmu.getInteger([f.vr["alloc_status"]])[0] == 2
    assert any("holding the last command" in m for m in f.messages())
    # A finite input again: a normal step.
    f.fmu.setReal([f.vr["beta"]], [0.0])
    assert f.fmu.fmi2DoStep(f.fmu.component, 2 * TS, TS, 1) == 0
    assert f.fmu.getInteger([f.vr["alloc_status"]])[0] == 0
    f.free()
    del ctypes_vr
    # The plant cannot integrate NaN: refused, old value kept.
    p = Fmu(plant_fmu, "plant-nan")
    p.start({"w_variance": 0.0})
    assert status_of(lambda: p.fmu.setReal([p.vr["u[2]"]], [float("nan")])) == 3
    assert any("not a finite number" in m for m in p.messages())
    assert p.real(["u[2]"])[0] == 0.0
    p.fmu.doStep(0.0, TS)
    p.free()


def _vr_array(v):
    from fmpy.fmi2 import fmi2ValueReference
    return (fmi2ValueReference * len(v))(*v)


def _real_array(v):
    from fmpy.fmi2 import fmi2Real
    return (fmi2Real * len(v))(*v)


def test_effectiveness_outside_unit_interval_is_clamped_with_a_warning(controller_fmu):
    f = Fmu(controller_fmu, "eff")
    f.start()
    st = f.fmu.fmi2SetReal(f.fmu.component, _vr_array([f.vr["eff[2]"], f.vr["eff[5]"]]), 2, _real_array([1.5, -0.2]))
    assert st == 1
    assert np.array_equal(f.real(["eff[2]", "eff[5]"]), [1.0, 0.0])
    assert sum("lies outside [0, 1]" in m for m in f.messages()) == 2
    assert status_of(lambda: f.fmu.setReal([f.vr["eff[3]"]], [float("nan")])) == 3
    assert status_of(lambda: f.fmu.setInteger([f.vr["allocator"]], [9])) == 3
    assert status_of(lambda: f.fmu.setReal([f.vr["rho"]], [-1.0])) == 3
    assert status_of(lambda: f.fmu.doStep(0.0, TS)) == 0
    f.free()


def test_step_size_must_be_a_multiple_of_ts(controller_fmu, plant_fmu):
    p = Fmu(plant_fmu, "multi")
    p.start({"w_variance": 0.0})
    assert status_of(lambda: p.fmu.doStep(0.0, 0.015)) == 3
    assert any("not a whole multiple of the sample time" in m for m in p.messages())
    assert status_of(lambda: p.fmu.doStep(0.0, 0.0)) == 3
    # A step of 3·Ts runs three plant samples: equal to three single steps of another instance.
    u = [1.0, 2.0, -1.0, 0.0, 0.5, 0.0, 3.0]
    p.fmu.setReal(p.vrs(names("u", 7)), u)
    p.fmu.doStep(0.0, 3 * TS)
    q = Fmu(plant_fmu, "single")
    q.start({"w_variance": 0.0})
    q.fmu.setReal(q.vrs(names("u", 7)), u)
    for k in range(3):
        q.fmu.doStep(k * TS, TS)
    assert np.array_equal(p.real(STATES), q.real(STATES))
    # The communication point must follow the FMU's time.
    assert status_of(lambda: p.fmu.doStep(0.5, TS)) == 3
    assert any("differs from the FMU's time" in m for m in p.messages())
    p.free()
    q.free()


def test_bounded_steps_atomic_arrays_and_no_reads_before_initialisation(controller_fmu):
    f = Fmu(controller_fmu, "bounds")
    assert status_of(lambda: f.fmu.getReal([f.vr["u[1]"]])) == 3
    assert any("fmi2GetReal: illegal call in state Instantiated" in m for m in f.messages())
    f.start()
    # A refused entry leaves the whole array unset.
    assert status_of(lambda: f.fmu.setReal(f.vrs(["alpha", "rho"]), [3.0, -1.0])) == 3
    assert f.real(["alpha", "rho"]).tolist() == [0.0, 0.1]
    # A communication step of more than 10⁶ samples is refused, not run.
    assert status_of(lambda: f.fmu.doStep(0.0, 1e9 * TS)) == 3
    assert any("at most 1000000 per communication step" in m for m in f.messages())
    assert status_of(lambda: f.fmu.doStep(0.0, TS)) == 0
    f.free()


def test_twenty_instances_side_by_side_from_threads(controller_fmu):
    def run(i, threaded_result=None):
        f = Fmu(controller_fmu, f"c{i}")
        f.start({"allocator": i % 5})
        for k in range(20):
            f.fmu.setReal(f.vrs(["alpha", "p_ref", "beta_ref"]), [0.1 * i, 0.2 * k, -0.05 * i])
            f.fmu.doStep(k * TS, TS)
        out = f.real(names("u", 7) + ["lambda"])
        f.free()
        return out

    instances = [Fmu(controller_fmu, f"side{i}") for i in range(20)]  # alive together
    with ThreadPoolExecutor(4) as pool:
        threaded = list(pool.map(run, range(20)))
    sequential = [run(i) for i in range(20)]
    for a, b in zip(threaded, sequential):
        assert np.array_equal(a, b)
    assert not np.array_equal(threaded[1], threaded[6])  # different inputs, same method: different answers
    for f in instances:
        f.free()


def test_reset_returns_to_a_fresh_instance(plant_fmu):
    p = Fmu(plant_fmu, "reset")
    p.start({"seed": 4})
    for k in range(10):
        p.fmu.doStep(k * TS, TS)
    first = p.real(STATES)
    p.fmu.reset()
    p.start({"seed": 4})
    for k in range(10):
        p.fmu.doStep(k * TS, TS)
    assert np.array_equal(p.real(STATES), first)
    assert not np.allclose(first, 0.0)
    p.free()


def test_fdi_parameter_estimates_and_flags_the_fault_told_nothing(controller_fmu, plant_fmu, tmp_path):
    """Issue 11: with `fdi` on, the controller FMU ignores its eff inputs (fed 0.3 here, a
    wrong value), estimates the effectiveness itself and equals `rftca simulate --case 1
    --fdi` (the same code); fault_flags gets bit 3 (δrie) within 2 s of the 6.5 s onset,
    and eff_hat[4] ends near the plant's true 0."""
    from conftest import RFTCA, read_csv
    subprocess.run([str(RFTCA), "simulate", "--case", "1", "--fdi", "--duration", "12", "--out", str(tmp_path)],
                   check=True, capture_output=True)
    native = read_csv(tmp_path / "case1_rftca_fdi.csv")
    ctrl = Fmu(controller_fmu, "controller")
    plant = Fmu(plant_fmu, "plant")
    plant.start({"fault_case": 1, "seed": 1, "w_variance": 0.3})
    ctrl.start({"fdi": True})
    n = len(native["t"])
    in_vrs = ctrl.vrs(STATES + ["alpha_ref", "beta_ref", "p_ref"] + names("eff", 7))
    u_vrs = ctrl.vrs(names("u", 7))
    hat_vrs = ctrl.vrs(names("eff_hat", 7))
    flags_vr = [ctrl.vr["fault_flags"]]
    us, flags, hats, effs = [], [], [], []
    for k in range(n):
        t = k * TS
        x = plant.real(STATES)
        effs.append(plant.real(names("eff", 7)))
        r = [native["alpha_ref"][k], native["beta_ref"][k], native["p_ref"][k]]
        ctrl.fmu.setReal(in_vrs, list(x) + r + [0.3] * 7)
        ctrl.fmu.doStep(t, TS)
        u = np.array(ctrl.fmu.getReal(u_vrs))
        us.append(u)
        hats.append(ctrl.fmu.getReal(hat_vrs))
        flags.append(ctrl.fmu.getInteger(flags_vr)[0])
        if k < n - 1:
            plant.fmu.setReal(plant.vrs(names("u", 7)), list(u))
            plant.fmu.doStep(t, TS)
    ctrl.free()
    plant.free()
    surf = [s["name"] for s in AIRFRAME["surfaces"]]
    nu = np.column_stack([native[f"u_{s}"] for s in surf])
    assert np.max(np.abs(np.array(us) - nu)) <= 1e-9
    flags = np.array(flags)
    assert np.all(flags[native["t"] <= 6.5] == 0)
    first = native["t"][np.argmax(flags & (1 << 3) != 0)]
    assert flags[-1] & (1 << 3) and 6.5 < first <= 8.5, first
    assert np.array_equal(flags, native["fault_flags"].astype(int))
    # The plant's truth (its eff output): δrie lost.
    assert effs[-1][3] == 0.0 and hats[-1][3] < 0.15

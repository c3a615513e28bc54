"""The JSBSim ADMIRE as a Python object: load, trim, step, read, fault, linearise."""

import math
import os
import pathlib
import sys

import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
import admire_model  # noqa: E402

os.environ.setdefault("JSBSIM_DEBUG", "0")
import jsbsim  # noqa: E402

DEFAULT_ROOT = admire_model.ROOT / "target" / "jsbsim"
FT = 0.3048


class Admire:
    """JSBSim flying the generated ADMIRE at dt = Ts, trimmed at SPEC §1's condition."""

    def __init__(self, root=DEFAULT_ROOT, dt=0.01):
        self.model = admire_model.generate(root)
        self.names = [s["name"] for s in self.model.surfaces]
        self.fdm = jsbsim.FGFDMExec(str(root), None)
        self.fdm.set_debug_level(0)
        # Before the model loads: JSBSim's FCS components (the servos' lag filters, the
        # rate limits) take their coefficients from the dt at load time.
        self.fdm.set_dt(dt)
        if not self.fdm.load_model("admire"):
            raise RuntimeError("JSBSim could not load the generated ADMIRE")
        self.fdm.load_ic("trim", True)
        self.fdm.set_dt(dt)
        self.dt = dt
        if not self.fdm.run_ic():
            raise RuntimeError("JSBSim run_ic failed")
        self.fdm["propulsion/set-running"] = -1
        self._refine_trim()

    def _refine_trim(self):
        """Balance the trim at JSBSim's own initial condition: its q̄ and airspeed (ISA to
        1e-4) and its gravity there (WGS84, not 9.80665), so that the level flight at α0
        with surfaces neutral is an equilibrium; then start the autothrottle's integrator."""
        f = self.fdm
        m = self.model
        f["trim/qbar0-psf"] = f["aero/qbar-psf"]
        f["trim/vt0-fps"] = f["velocities/vt-fps"]
        weight = f["inertia/mass-slugs"] * f["accelerations/gravity-ft_sec2"]
        f["trim/lift0-lbs"] = weight - m.thrust0 * admire_model.N_TO_LBF * math.sin(m.alpha0)
        # What is left (a rotating, curved Earth: centrifugal and Coriolis, ~1e-3 g), by
        # Newton on the lift, side force and thrust at the trim: α̇ = β̇ = V̇ = 0.
        mv = f["inertia/mass-slugs"] * f["velocities/vt-fps"]
        tmax = admire_model.T_MAX_N * admire_model.N_TO_LBF
        for _ in range(3):
            r = self.derivatives()
            vdot = r[5] * math.cos(m.alpha0) + r[6] * math.sin(m.alpha0)
            f["trim/lift0-lbs"] += r[0] * mv
            f["trim/side0-lbs"] -= r[1] * mv
            f["trim/throttle0-norm"] -= vdot * f["inertia/mass-slugs"] / math.cos(m.alpha0) / tmax
        self.trim_residual = self.derivatives()
        self.fdm.run_ic()
        f["fcs/at-reset"] = 0.0

    def derivatives(self):
        """JSBSim's state derivatives now, integration suspended: [α̇, β̇, ṗ, q̇, ṙ] (rad/s,
        rad/s²) and u̇, ẇ (ft/s²)."""
        f = self.fdm
        f.suspend_integration()
        f.run()
        f.run()  # α̇, β̇ (FGAuxiliary) run before the forces: they lag one run
        f.resume_integration()
        return np.array([f["aero/alphadot-rad_sec"], f["aero/betadot-rad_sec"],
                         f["accelerations/pdot-rad_sec2"], f["accelerations/qdot-rad_sec2"],
                         f["accelerations/rdot-rad_sec2"], f["accelerations/udot-ft_sec2"],
                         f["accelerations/wdot-ft_sec2"]])

    def __getitem__(self, k):
        return self.fdm[k]

    def __setitem__(self, k, v):
        self.fdm[k] = v

    @property
    def alpha0_deg(self):
        return math.degrees(self.model.alpha0)

    def command(self, u_deg):
        for n, u in zip(self.names, u_deg):
            self.fdm[f"fcs/{n}-cmd-deg"] = float(u)

    def surfaces(self):
        return np.array([self.fdm[f"fcs/{n}-pos-deg"] for n in self.names])

    def set_effectiveness(self, i, f):
        """Surface i (1..7): effectiveness f in [0, 1] (0 lost)."""
        self.fdm[f"fcs/{self.names[i - 1]}-effectiveness"] = float(f)

    def set_stuck(self, i, stuck=True):
        """Surface i (1..7) stuck where it is (JSBSim's actuator malfunction)."""
        self.fdm[f"fcs/{self.names[i - 1]}-servo/malfunction/fail_stuck"] = 1.0 if stuck else 0.0

    def step(self):
        if not self.fdm.run():
            raise RuntimeError("JSBSim stopped")

    @property
    def time(self):
        return self.fdm["simulation/sim-time-sec"]

    def x(self):
        """SPEC's state [α − α0, β, p, q, r] (deg, deg/s), from JSBSim's own aero angles."""
        f = self.fdm
        return np.array([
            f["aero/alpha-deg"] - self.alpha0_deg,
            f["aero/beta-deg"],
            math.degrees(f["velocities/p-rad_sec"]),
            math.degrees(f["velocities/q-rad_sec"]),
            math.degrees(f["velocities/r-rad_sec"]),
        ])

    def attitude(self):
        """(φ, θ, ψ) in rad."""
        return (self.fdm["attitude/phi-rad"], self.fdm["attitude/theta-rad"], self.fdm["attitude/psi-rad"])

    def v_ned(self):
        return np.array([self.fdm["velocities/v-north-fps"], self.fdm["velocities/v-east-fps"],
                         self.fdm["velocities/v-down-fps"]]) * FT

    def airspeed(self):
        return self.fdm["velocities/vt-fps"] * FT

    # ------------------------------------------------------------ linearisation
    def jsbsim_jacobian(self):
        """JSBSim's own Jacobian (FGLinearization) about the current state, restricted to
        SPEC's states (α, β, p, q, r): 5×5, rad-based (= deg-based)."""
        lin = jsbsim.FGLinearization(self.fdm)
        a = np.array(lin.system_matrix)
        names = list(lin.x_names)
        idx = [names.index(n) for n in ("Alpha", "Beta", "P", "Q", "R")]
        return a[np.ix_(idx, idx)], names

    def surface_jacobian(self, h_deg=0.01):
        """∂[α̇, β̇, ṗ, q̇, ṙ]/∂δ_i (rad/s² per rad): central differences of JSBSim's own
        state derivatives (integration suspended) in each surface's probe angle, which the
        aerodynamics adds to the actuator's output (0 in flight)."""
        out = np.zeros((5, 7))
        for i, n in enumerate(self.names):
            d = []
            for sgn in (1, -1):
                self.fdm[f"fcs/{n}-probe-deg"] = sgn * h_deg
                d.append(self.derivatives()[:5])
            self.fdm[f"fcs/{n}-probe-deg"] = 0.0
            out[:, i] = (d[0] - d[1]) / (2 * math.radians(h_deg))
        return out

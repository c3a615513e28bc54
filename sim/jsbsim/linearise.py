#!/usr/bin/env python3
"""JSBSim's own Jacobian of the generated ADMIRE about the trim, against SPEC §1 in
continuous time (A_c = logm(A)/Ts, B̄_c = Φ⁻¹ Bv B). Prints both and the errors.

  .venv/bin/python sim/jsbsim/linearise.py
"""

import pathlib
import sys

import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
from plant import Admire  # noqa: E402

STATES = ["alpha", "beta", "p", "q", "r"]


def compare():
    """(A_jsbsim, A_c, B_jsbsim, B̄_c): A from FGLinearization (JSBSim's own numerical
    Jacobian; it perturbs only the rigid-body states), B by central differences of JSBSim's
    state derivatives in each surface's angle."""
    plant = Admire()
    a_j, _ = plant.jsbsim_jacobian()
    plant = Admire()  # a fresh trim: FGLinearization leaves the IC it used
    b_j = plant.surface_jacobian()
    return a_j, plant.model.ac, b_j, plant.model.bbar, plant


def errors(a_j, a_c, b_j, b_c):
    return {
        "A_abs": float(np.abs(a_j - a_c).max()),
        "A_rel": float(np.abs(a_j - a_c).max() / np.abs(a_c).max()),
        "B_abs": float(np.abs(b_j - b_c).max()),
        "B_rel": float(np.abs(b_j - b_c).max() / np.abs(b_c).max()),
    }


def main():
    a_j, a_c, b_j, b_c, plant = compare()
    np.set_printoptions(precision=5, linewidth=150, suppress=False)
    print(f"trim: alpha0 = {plant.alpha0_deg:.4f} deg, V = {plant.airspeed():.3f} m/s, "
          f"Mach 0.22 at 3000 m; residual derivatives {np.abs(plant.trim_residual[:5]).max():.1e}")
    print("A_c (SPEC §1, continuous, per rad = per deg), states", STATES)
    print(a_c)
    print("JSBSim (FGLinearization) − A_c")
    print(a_j - a_c)
    print("B̄_c = Bv_c·B (per rad of deflection), surfaces", plant.names)
    print(b_c)
    print("JSBSim (central differences) − B̄_c")
    print(b_j - b_c)
    e = errors(a_j, a_c, b_j, b_c)
    print(f"max |ΔA| = {e['A_abs']:.2e} ({e['A_rel']:.1e} of max |A_c|); "
          f"max |ΔB| = {e['B_abs']:.2e} ({e['B_rel']:.1e} of max |B̄_c|)")
    print("eigenvalues A_c:      ", np.sort_complex(np.linalg.eigvals(a_c)))
    print("eigenvalues JSBSim's: ", np.sort_complex(np.linalg.eigvals(a_j)))


if __name__ == "__main__":
    main()

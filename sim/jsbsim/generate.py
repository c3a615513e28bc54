#!/usr/bin/env python3
"""Generate the JSBSim ADMIRE from airframes/admire.json.

  .venv/bin/python sim/jsbsim/generate.py [--out target/jsbsim] [--airframe FILE]

Writes OUT/aircraft/admire/admire.xml (aerodynamics, mass, servos, autothrottle),
OUT/aircraft/admire/trim.xml (the initial condition) and OUT/engine/*.xml, and prints
the mapping (see admire_model.py for the derivation).
"""

import argparse
import math
import pathlib
import sys

import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
import admire_model as am  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default=str(am.ROOT / "target" / "jsbsim"))
    ap.add_argument("--airframe", default=str(am.AIRFRAME))
    a = ap.parse_args()
    m = am.generate(a.out, am.airframe(a.airframe))
    np.set_printoptions(precision=4, linewidth=140)
    print(f"wrote {a.out}/aircraft/admire/admire.xml")
    print(f"trim: Mach {am.MACH} at {am.ALT_M:.0f} m, V0 = {am.V0:.2f} m/s, q̄0 = {am.QBAR0:.0f} Pa, "
          f"α0 = {math.degrees(m.alpha0):.3f} deg, CL0 = {m.cl0:.3f}, T0 = {m.thrust0:.0f} N")
    print(f"mass {am.MASS_KG:.0f} kg, S {am.S_M2} m², b {am.SPAN_M} m, c̄ {am.CHORD_M} m, "
          f"Ixx {am.IXX:.0f}, Iyy {am.IYY:.0f}, Izz {am.IZZ:.0f}, Ixz {am.IXZ:.0f} kg·m²")
    print("physical moment per unit of virtual moment d (N·m; rows L, M, N; columns d1, d2, d3):")
    print(m.moment_per_d)
    print("moment per deg of each surface at q̄0 (N·m; rows L, M, N):")
    print(m.mom_u * am.DEG)


if __name__ == "__main__":
    main()

"""ADMIRE for JSBSim, generated from airframes/admire.json (issue 10, item 1).

SPEC §1 gives the discrete model x(k+1) = A x(k) + Bv B W u(k) + Bd w(k) at Ts = 0.01 s,
x = [α − α0, β, p, q, r] (deg, deg/s). This module inverts the discretisation,
A_c = logm(A)/Ts and, from the ZOH relation Bd = (∫0^Ts e^{A_c s} ds) B_c,
B_c = Φ⁻¹ B_d with Φ = A_c⁻¹ (A − I), and writes a JSBSim aircraft whose Jacobian about
the trim is (A_c, Bv_c·B). Every entry of A_c is homogeneous in degrees (states and
their rates are all degree-based), so it is the same per rad; likewise Bv_c·B (deg/s²
per deg of deflection = rad/s² per rad).

How the linear model becomes forces and moments (m mass, V0 trim speed, J inertia
tensor, x in rad, δ_i the surface angle in rad, f_i its effectiveness property):
  - rotational rows: ω̇ = J⁻¹ M at ω = 0, so M = J · (A_c[2:5] x + B̄_c[2:5] W δ + Bd_c[2:5] w);
  - α row: α̇ = q − (L + T sin α)/(m V) + g cos(θ − α)/V at β = 0, so the lift is
    L = L0 − m V0 (A_c[0] x − q) − T0 cos α0 α̃ − m V0 (B̄_c[0] W δ + Bd_c[0] w),
    the q term being kinematic and the thrust's normal component compensated;
  - β row: β̇ = Y/(m V) + p sin α0 − r cos α0 + g cos θ sin φ / V, so the body side
    force is Y = m V0 (A_c[1] x − p sin α0 + r cos α0 + B̄_c[1] W δ + Bd_c[1] w).
  α0 is the one trim angle consistent with SPEC's β row: the kinematic terms sin α0 p
  and −cos α0 r give α0 = atan2(A_c[1,2], −A_c[1,4]) = 12.9 deg.
All aerodynamic terms scale with q̄/q̄0 (1 at the trim): outside the trim the model is
a plausible aircraft, at the trim it is SPEC §1. Attitude, gravity and speed are not in
SPEC's five states: in JSBSim they are physics (bank angle couples gravity into β,
the autothrottle holds the airspeed).
"""

import json
import math
import os
import pathlib

import numpy as np
import scipy.linalg

ROOT = pathlib.Path(__file__).resolve().parents[2]
AIRFRAME = ROOT / "airframes" / "admire.json"

# ---------------------------------------------------------------- ADMIRE (FOI, public data)
MASS_KG = 9100.0
S_M2 = 45.0
SPAN_M = 10.0
CHORD_M = 5.2
IXX, IYY, IZZ, IXZ = 21000.0, 81000.0, 101000.0, 2500.0  # kg·m², Ixz = ∫ x z dm
ALT_M = 3000.0
MACH = 0.22
G = 9.80665

# ISA at 3,000 m (JSBSim's standard atmosphere agrees to 1e-4)
T_K = 288.15 - 0.0065 * ALT_M
RHO = 1.225 * (T_K / 288.15) ** 4.2559
SOUND = math.sqrt(1.4 * 287.053 * T_K)
V0 = MACH * SOUND  # m/s
QBAR0 = 0.5 * RHO * V0**2  # Pa

# Not in SPEC §1 (they only move the speed): drag at the trim and its slope, and thrust.
CD_TRIM = 0.10
CD_ALPHA = 0.6  # per rad
T_MAX_N = 80_000.0
AT_KP = 0.5  # autothrottle: thrust per airspeed error, in m·g... (N per m/s per kg)
AT_KI = 0.1

# Units
N_TO_LBF = 0.224808943
NM_TO_LBFFT = 0.737562149
KGM2_TO_SLUGFT2 = NM_TO_LBFFT  # both are kg·m²/s² → slug·ft²/s²
M_TO_FT = 1 / 0.3048
PA_TO_PSF = 0.0208854342
DEG = math.pi / 180

STATE_PROPS = ["aero/alpha-dev-rad", "aero/beta-rad", "velocities/p-aero-rad_sec",
               "velocities/q-aero-rad_sec", "velocities/r-aero-rad_sec"]


def airframe(path=AIRFRAME):
    return json.loads(pathlib.Path(path).read_text())


def continuous(af=None):
    """(A_c, Bv_c, B, Bd_c): SPEC §1 in continuous time, ZOH inverted."""
    af = af or airframe()
    ts = af["ts"]
    a = np.array(af["a"])
    ac = scipy.linalg.logm(a).real / ts
    phi = np.linalg.solve(ac, a - np.eye(5))  # ∫0^Ts e^{A_c s} ds
    bvc = np.linalg.solve(phi, np.array(af["bv"]))
    bdc = np.linalg.solve(phi, np.array(af["bd"]))[:, 0]
    return ac, bvc, np.array(af["b"]), bdc


def inertia():
    """The inertia tensor (kg·m²): [[Ixx, 0, −Ixz], [0, Iyy, 0], [−Ixz, 0, Izz]], Ixz = ∫ x z dm.
    JSBSim's file holds the negated product (its default negated_crossproduct_inertia),
    so the XML says <ixz>−Ixz</ixz>; the linearisation test checks the result."""
    return np.array([[IXX, 0, -IXZ], [0, IYY, 0], [-IXZ, 0, IZZ]])


class Model:
    """Every number that goes into the XML, in SI, from the airframe."""

    def __init__(self, af=None):
        self.af = af or airframe()
        self.ac, self.bvc, self.b, self.bdc = continuous(self.af)
        self.bbar = self.bvc @ self.b  # 5×7, per rad of deflection
        self.surfaces = self.af["surfaces"]
        self.alpha0 = math.atan2(self.ac[1, 2], -self.ac[1, 4])  # rad
        self.mv = MASS_KG * V0
        self.drag0 = QBAR0 * S_M2 * CD_TRIM
        self.thrust0 = self.drag0 / math.cos(self.alpha0)  # along body x, level flight
        self.lift0 = MASS_KG * G - self.thrust0 * math.sin(self.alpha0)
        self.cl0 = self.lift0 / (QBAR0 * S_M2)
        j = inertia()
        sa, ca = math.sin(self.alpha0), math.cos(self.alpha0)
        # Lift (N) per state (rad, rad/s): the row that makes α̇ = A_c[0] x.
        kin_a = np.array([0, 0, 0, 1.0, 0])
        self.lift_x = -self.mv * (self.ac[0] - kin_a)
        self.lift_x[0] -= self.thrust0 * ca
        kin_b = np.array([0, 0, sa, 0, -ca])
        self.side_x = self.mv * (self.ac[1] - kin_b)
        self.mom_x = j @ self.ac[2:5]  # 3×5, N·m per rad
        # Per surface, per rad of deflection.
        self.lift_u = -self.mv * self.bbar[0]
        self.side_u = self.mv * self.bbar[1]
        self.mom_u = j @ self.bbar[2:5]  # 3×7
        # Disturbance w (SPEC's w, in deg-like units: w_rad = w·π/180).
        self.lift_w = -self.mv * self.bdc[0]
        self.side_w = self.mv * self.bdc[1]
        self.mom_w = j @ self.bdc[2:5]
        # The virtual moment d of SPEC §1: the physical moment per unit of d (N·m),
        # d entering through Bv_c (deg/s² per unit of d).
        self.moment_per_d = j @ self.bvc[2:5] * DEG  # 3×3


def _fmt(v):
    return f"{v:.12g}"


def _term(coef, *props):
    if coef == 0.0:
        return ""
    inner = "".join(f"<property>{p}</property>" for p in props)
    return f"<product><value>{_fmt(coef)}</value>{inner}</product>"


def _linear(name, desc, coef_x, coef_u, coef_w, surfaces, unit_scale):
    """A <function>: unit_scale·(Σ c_x·x + Σ c_u·f_i·δ_i) + c_w·w, SI → English by unit_scale."""
    terms = [_term(c * unit_scale, p) for c, p in zip(coef_x, STATE_PROPS)]
    terms += [_term(c * unit_scale, f"aero/{s['name']}-effective-rad") for c, s in zip(coef_u, surfaces)]
    terms = [t for t in terms if t]
    dist = _term(coef_w * unit_scale * DEG, "disturbance/w")
    return (f'    <function name="{name}">\n      <description>{desc}</description>\n'
            f'      <sum>\n        <product><property>aero/qbar-ratio</property><sum>\n          '
            + "\n          ".join(terms)
            + f"\n        </sum></product>\n        {dist or '<value>0</value>'}\n      </sum>\n    </function>\n")


def aircraft_xml(m):
    s = m.surfaces
    lines = []
    w = lines.append
    w('<?xml version="1.0"?>')
    w("<!-- GENERATED by sim/jsbsim/generate.py from airframes/admire.json: do not edit. -->")
    w('<fdm_config name="ADMIRE" version="2.0" release="BETA">')
    w("  <fileheader>")
    w("    <author>RFTCA (generated)</author>")
    w("    <description>ADMIRE at Mach 0.22, 3000 m: SPEC §1 linear model, continuous time,"
      " as JSBSim forces and moments; 7 surfaces with ADMIRE's servos; autothrottle.</description>")
    w("  </fileheader>")
    w("  <metrics>")
    w(f'    <wingarea unit="M2">{S_M2}</wingarea>')
    w(f'    <wingspan unit="M">{SPAN_M}</wingspan>')
    w(f'    <chord unit="M">{CHORD_M}</chord>')
    for loc in ("AERORP", "EYEPOINT", "VRP"):
        w(f'    <location name="{loc}" unit="M"><x>0</x><y>0</y><z>0</z></location>')
    w("  </metrics>")
    w("  <mass_balance>")
    # In slug·ft², converted here with the same factor as the moments (N·m → lbf·ft):
    # JSBSim's own KG*M2 factor differs from it by 9e-5.
    for name, v in (("ixx", IXX), ("iyy", IYY), ("izz", IZZ), ("ixz", -IXZ)):
        w(f'    <{name} unit="SLUG*FT2">{_fmt(v * KGM2_TO_SLUGFT2)}</{name}>')
    w(f'    <emptywt unit="KG">{MASS_KG}</emptywt>')
    w('    <location name="CG" unit="M"><x>0</x><y>0</y><z>0</z></location>')
    w("  </mass_balance>")
    w("  <ground_reactions/>")
    w("  <propulsion>")
    w('    <engine file="admire_engine">')
    w('      <thruster file="admire_direct">')
    w('        <location unit="M"><x>0</x><y>0</y><z>0</z></location>')
    w('        <orient unit="DEG"><roll>0</roll><pitch>0</pitch><yaw>0</yaw></orient>')
    w("      </thruster>")
    w("    </engine>")
    w("  </propulsion>")
    w('  <flight_control name="ADMIRE servos and autothrottle">')
    w('    <property value="0">disturbance/w</property>')
    # Trim values JSBSim refines at its own initial condition (plant.Admire): q̄0, V0 and
    # the lift that balances its gravity there; the generator's ISA values are the defaults.
    w(f'    <property value="{_fmt(QBAR0 * PA_TO_PSF)}">trim/qbar0-psf</property>')
    w(f'    <property value="{_fmt(V0 * M_TO_FT)}">trim/vt0-fps</property>')
    w(f'    <property value="{_fmt(m.lift0 * N_TO_LBF)}">trim/lift0-lbs</property>')
    w('    <property value="0">trim/side0-lbs</property>')
    w(f'    <property value="{_fmt(m.thrust0 / T_MAX_N)}">trim/throttle0-norm</property>')
    w('    <property value="-1">fcs/at-reset</property>')
    for sf in s:
        w(f'    <property value="0">fcs/{sf["name"]}-cmd-deg</property>')
        w(f'    <property value="1">fcs/{sf["name"]}-effectiveness</property>')
        w(f'    <property value="0">fcs/{sf["name"]}-probe-deg</property>')
    for sf in s:
        n = sf["name"]
        w(f'    <channel name="{n}">')
        w(f'      <actuator name="{n}-servo">')
        w(f"        <description>{sf['description']}: {sf['bandwidth']} rad/s first-order servo,"
          f" {sf['rate']} deg/s, [{sf['min']}, {sf['max']}] deg</description>")
        w(f"        <input>fcs/{n}-cmd-deg</input>")
        w(f"        <lag>{_fmt(sf['bandwidth'])}</lag>")
        w(f"        <rate_limit>{_fmt(sf['rate'])}</rate_limit>")
        w(f"        <clipto><min>{_fmt(sf['min'])}</min><max>{_fmt(sf['max'])}</max></clipto>")
        w(f"        <output>fcs/{n}-pos-deg</output>")
        w("      </actuator>")
        w("    </channel>")
    kp = AT_KP * MASS_KG / T_MAX_N / M_TO_FT  # throttle per fps
    ki = AT_KI * MASS_KG / T_MAX_N / M_TO_FT
    w('    <channel name="autothrottle">')
    w('      <summer name="fcs/at-error-fps">')
    w("        <input>-velocities/vt-fps</input>")
    w("        <input>trim/vt0-fps</input>")
    w("      </summer>")
    w('      <pid name="fcs/at-pid">')
    w("        <input>fcs/at-error-fps</input>")
    w("        <trigger>fcs/at-reset</trigger>")
    w(f"        <kp>{_fmt(kp)}</kp><ki>{_fmt(ki)}</ki><kd>0</kd>")
    w("      </pid>")
    w('      <summer name="fcs/at-throttle">')
    w("        <input>fcs/at-pid</input>")
    w("        <input>trim/throttle0-norm</input>")
    w("        <clipto><min>0</min><max>1</max></clipto>")
    w("        <output>fcs/throttle-pos-norm</output>")
    w("      </summer>")
    w("    </channel>")
    w("  </flight_control>")
    w("  <aerodynamics>")
    w('    <function name="aero/qbar-ratio">')
    w("      <quotient><property>aero/qbar-psf</property><property>trim/qbar0-psf</property></quotient>")
    w("    </function>")
    for sf in s:
        n = sf["name"]
        w(f'    <function name="aero/{n}-effective-rad">')
        w(f"      <description>{sf['description']}: angle (plus the linearisation probe, 0 in flight)"
          " × effectiveness, in rad</description>")
        w(f"      <product><value>{_fmt(DEG)}</value><property>fcs/{n}-effectiveness</property>"
          f"<sum><property>fcs/{n}-pos-deg</property><property>fcs/{n}-probe-deg</property></sum></product>")
        w("    </function>")
    w('    <function name="aero/alpha-dev-rad">')
    w(f"      <sum><property>aero/alpha-rad</property><value>{_fmt(-m.alpha0)}</value></sum>")
    w("    </function>")
    lift = _linear("aero/lift-dev-lbs", "lift beyond the trim (A_c row 1, surfaces, w)",
                   m.lift_x, m.lift_u, m.lift_w, s, N_TO_LBF)
    side = _linear("aero/side-lbs", "body side force (A_c row 2)", m.side_x, m.side_u, m.side_w, s, N_TO_LBF)
    w(lift.rstrip("\n"))
    w(side.rstrip("\n"))
    w('    <function name="aero/lift-lbs">')
    w("      <sum><product><property>aero/qbar-ratio</property><property>trim/lift0-lbs</property></product>"
      "<property>aero/lift-dev-lbs</property></sum>")
    w("    </function>")
    w('    <function name="aero/drag-lbs">')
    w(f"      <product><property>aero/qbar-psf</property><value>{_fmt(S_M2 * M_TO_FT**2)}</value>"
      f"<sum><value>{CD_TRIM}</value><product><value>{CD_ALPHA}</value>"
      "<property>aero/alpha-dev-rad</property></product></sum></product>")
    w("    </function>")
    axes = {"ROLL": 0, "PITCH": 1, "YAW": 2}
    for axis, i in axes.items():
        w(_linear(f"aero/moment-{axis.lower()}-lbsft", f"{axis.lower()} moment: J·(A_c, B̄_c, Bd_c) row {i + 3}",
                  m.mom_x[i], m.mom_u[i], m.mom_w[i], s, NM_TO_LBFFT).rstrip("\n"))
    w('    <axis name="X">')
    w('      <function name="aero/force/X">')
    w("        <difference>")
    w("          <product><property>aero/lift-lbs</property><sin><property>aero/alpha-rad</property></sin></product>")
    w("          <product><property>aero/drag-lbs</property><cos><property>aero/alpha-rad</property></cos></product>")
    w("        </difference>")
    w("      </function>")
    w("    </axis>")
    w('    <axis name="Y">')
    w('      <function name="aero/force/Y"><sum><property>aero/side-lbs</property>'
      '<property>trim/side0-lbs</property></sum></function>')
    w("    </axis>")
    w('    <axis name="Z">')
    w('      <function name="aero/force/Z">')
    w("        <product><value>-1</value><sum>")
    w("          <product><property>aero/lift-lbs</property><cos><property>aero/alpha-rad</property></cos></product>")
    w("          <product><property>aero/drag-lbs</property><sin><property>aero/alpha-rad</property></sin></product>")
    w("        </sum></product>")
    w("      </function>")
    w("    </axis>")
    for axis in axes:
        w(f'    <axis name="{axis}">')
        w(f'      <function name="aero/moment/{axis}"><property>aero/moment-{axis.lower()}-lbsft</property></function>')
        w("    </axis>")
    w("  </aerodynamics>")
    w("</fdm_config>")
    return "\n".join(lines) + "\n"


ENGINE_XML = f"""<?xml version="1.0"?>
<!-- GENERATED by sim/jsbsim/generate.py. Thrust = throttle × {T_MAX_N:.0f} N: an electric
     engine whose power, through a direct thruster, is the thrust in lbf (1 hp = 550 lbf·ft/s). -->
<electric_engine name="admire_engine">
  <power unit="WATTS">{_fmt(T_MAX_N * N_TO_LBF / 550 * 745.7)}</power>
</electric_engine>
"""

DIRECT_XML = """<?xml version="1.0"?>
<!-- GENERATED by sim/jsbsim/generate.py -->
<direct name="admire_direct">
</direct>
"""


def reset_xml(m):
    return f"""<?xml version="1.0"?>
<!-- GENERATED: the trim of SPEC §1, Mach {MACH} at {ALT_M:.0f} m, level, wings level. -->
<initialize name="trim">
  <altitude unit="M">{ALT_M}</altitude>
  <mach>{MACH}</mach>
  <alpha unit="RAD">{_fmt(m.alpha0)}</alpha>
  <beta unit="DEG">0</beta>
  <gamma unit="DEG">0</gamma>
  <phi unit="DEG">0</phi>
  <psi unit="DEG">0</psi>
  <latitude unit="DEG">59.35</latitude>
  <longitude unit="DEG">17.95</longitude>
  <running>-1</running>
</initialize>
"""


def generate(out_dir, af=None):
    """Write a JSBSim root under out_dir: aircraft/admire/{admire,trim}.xml, engine/…"""
    out = pathlib.Path(out_dir)
    m = Model(af)
    files = {
        out / "aircraft" / "admire" / "admire.xml": aircraft_xml(m),
        out / "aircraft" / "admire" / "trim.xml": reset_xml(m),
        out / "engine" / "admire_engine.xml": ENGINE_XML,
        out / "engine" / "admire_direct.xml": DIRECT_XML,
    }
    for path, text in files.items():
        # Atomic: several bridges (or tests) may generate into the same root at once.
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
        tmp.write_text(text)
        os.replace(tmp, path)
    return m

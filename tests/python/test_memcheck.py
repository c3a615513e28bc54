"""valgrind memcheck of a small C master (tests/c/fmu_memcheck.c) that loads
both FMUs' binaries, each from its own file, and drives two closed loops with
misuse on the way (issue 13). Runs when gcc and valgrind are installed
(scripts/setup installs valgrind); memcheck must report 0 errors and 0 leaks of
any kind, and the master's own FMI status checks must all pass."""

import re
import shutil
import subprocess
import xml.etree.ElementTree as ET
import zipfile

import pytest

from conftest import ROOT

pytestmark = pytest.mark.skipif(
    shutil.which("valgrind") is None or shutil.which("gcc") is None, reason="valgrind or gcc not installed"
)

MASTER = ROOT / "tests" / "c" / "fmu_memcheck.c"
STEPS = 1000

# The value references the C master uses, by variable name (as in tests/c/fmu_memcheck.c).
CONTROLLER_VRS = {
    **{n: ("Real", i) for i, n in enumerate(["alpha", "beta", "p", "q", "r", "alpha_ref", "beta_ref", "p_ref"])},
    **{f"eff[{i + 1}]": ("Real", 8 + i) for i in range(7)},
    **{f"u[{i + 1}]": ("Real", 15 + i) for i in range(7)},
    "lambda": ("Real", 25),
    "Ts": ("Real", 27),
    "allocator": ("Integer", 1),
    "fdi": ("Boolean", 1),
}
PLANT_VRS = {
    **{f"u[{i + 1}]": ("Real", i) for i in range(7)},
    **{n: ("Real", 7 + i) for i, n in enumerate(["alpha", "beta", "p", "q", "r"])},
    "fault_case": ("Integer", 0),
}


def unpack(fmu, identifier, vrs, out):
    """The FMU's Linux binary under its own name, and its GUID; checks the master's value references."""
    with zipfile.ZipFile(fmu) as z:
        md = ET.fromstring(z.read("modelDescription.xml"))
        so = out / f"{identifier}.so"
        so.write_bytes(z.read(f"binaries/linux64/{identifier}.so"))
    found = {}
    for v in md.iter("ScalarVariable"):
        ty = next(c.tag for c in v if c.tag in ("Real", "Integer", "Boolean", "String"))
        found[v.get("name")] = (ty, int(v.get("valueReference")))
    for name, want in vrs.items():
        assert found.get(name) == want, f"{identifier}: {name} is {found.get(name)}, the C master assumes {want}"
    return so, md.get("guid")


def test_c_master_under_memcheck(controller_fmu, plant_fmu, tmp_path):
    c_so, c_guid = unpack(controller_fmu, "rftca_controller", CONTROLLER_VRS, tmp_path)
    p_so, p_guid = unpack(plant_fmu, "admire_plant", PLANT_VRS, tmp_path)
    exe = tmp_path / "fmu_memcheck"
    subprocess.run(
        ["gcc", "-O1", "-g", "-Wall", "-Wextra", "-Werror", "-o", str(exe), str(MASTER), "-ldl", "-lm"], check=True
    )
    cmd = [
        "valgrind",
        "--tool=memcheck",
        "--error-exitcode=101",
        "--leak-check=full",
        "--show-leak-kinds=all",
        "--errors-for-leak-kinds=definite,indirect,possible",
        str(exe),
        str(c_so),
        c_guid,
        str(p_so),
        p_guid,
        str(STEPS),
    ]
    # One BLAS thread: the allocators' matrices are tiny, and memcheck serialises threads anyway.
    env = {"PATH": "/usr/bin:/bin", "OPENBLAS_NUM_THREADS": "1"}
    run = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=1200)
    log = run.stdout + run.stderr
    print(log[-1500:])
    assert run.returncode != 101, "memcheck found errors or leaks:\n" + log[-4000:]
    assert run.returncode == 0, f"{run.returncode} FMI status checks of the C master failed:\n" + log[-4000:]
    assert f"{STEPS} steps x 2 loops" in run.stdout
    m = re.search(r"ERROR SUMMARY: (\d+) errors", log)
    assert m and int(m.group(1)) == 0
    allocs = re.search(r"total heap usage: ([\d,]+) allocs, ([\d,]+) frees", log)
    assert allocs and allocs.group(1) == allocs.group(2), "every block allocated is freed"
    assert "All heap blocks were freed -- no leaks are possible" in log or re.search(
        r"definitely lost: 0 bytes.*indirectly lost: 0 bytes.*possibly lost: 0 bytes", log, re.S
    )

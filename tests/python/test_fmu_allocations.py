"""The controller FMU's fmi2DoStep makes no heap allocation (issue 12, the real-time
path), with the on-board estimator off and on, and loading it starts no thread (no BLAS worker: build.rs links the serial
OpenBLAS). A small C master, compiled with gcc, loads the FMU's shared object with
dlopen and runs N steps of fmi2SetReal (new inputs) → fmi2DoStep → fmi2GetReal under
valgrind; the total heap allocation count of the process must not depend on N.
Skipped without valgrind or gcc (scripts/setup installs valgrind)."""

import re
import shutil
import subprocess
import xml.etree.ElementTree as ET
import zipfile

import pytest
from conftest import AIRFRAME, ROOT, TS

pytestmark = pytest.mark.skipif(not (shutil.which("valgrind") and shutil.which("gcc")),
                                reason="needs valgrind and gcc")

MASTER = r"""
#include <dirent.h>
#include <dlfcn.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>

typedef void *Comp;
typedef int Status;
typedef unsigned int VR;
typedef struct {
    void (*logger)(void *, const char *, Status, const char *, const char *, ...);
    void *(*allocate)(size_t, size_t);
    void (*free_memory)(void *);
    void (*step_finished)(void *, Status);
    void *env;
} Callbacks;

static int bad_status = 0;
static void logger(void *env, const char *name, Status s, const char *cat, const char *msg, ...) {
    (void)env; (void)name;
    if (s > 0) { bad_status = 1; fprintf(stderr, "FMU %s: %s\n", cat, msg); }
}

static int threads(void) {
    DIR *d = opendir("/proc/self/task");
    int n = 0;
    for (struct dirent *e; (e = readdir(d));) n += e->d_name[0] != '.';
    closedir(d);
    return n;
}

/* dlsym's void * to a function pointer: POSIX guarantees the conversion. */
static void *sym(void *h, const char *name) {
    void *f = dlsym(h, name);
    if (!f) { fprintf(stderr, "no %s\n", name); exit(2); }
    return f;
}

int main(int argc, char **argv) {
    if (argc != 5) return 2;
    long steps = atol(argv[2]);
    int fdi = atoi(argv[3]), allocator = atoi(argv[4]);
    int before = threads();
    void *h = dlopen(argv[1], RTLD_NOW);
    if (!h) { fprintf(stderr, "%s\n", dlerror()); return 2; }
    Comp (*fmi2Instantiate)(const char *, int, const char *, const char *, const Callbacks *, int, int) = sym(h, "fmi2Instantiate");
    Status (*fmi2SetupExperiment)(Comp, int, double, double, int, double) = sym(h, "fmi2SetupExperiment");
    Status (*fmi2EnterInitializationMode)(Comp) = sym(h, "fmi2EnterInitializationMode");
    Status (*fmi2ExitInitializationMode)(Comp) = sym(h, "fmi2ExitInitializationMode");
    Status (*fmi2SetReal)(Comp, const VR *, size_t, const double *) = sym(h, "fmi2SetReal");
    Status (*fmi2GetReal)(Comp, const VR *, size_t, double *) = sym(h, "fmi2GetReal");
    Status (*fmi2SetInteger)(Comp, const VR *, size_t, const int *) = sym(h, "fmi2SetInteger");
    Status (*fmi2SetBoolean)(Comp, const VR *, size_t, const int *) = sym(h, "fmi2SetBoolean");
    Status (*fmi2GetInteger)(Comp, const VR *, size_t, int *) = sym(h, "fmi2GetInteger");
    Status (*fmi2DoStep)(Comp, double, double, int) = sym(h, "fmi2DoStep");
    Status (*fmi2Terminate)(Comp) = sym(h, "fmi2Terminate");
    void (*fmi2FreeInstance)(Comp) = sym(h, "fmi2FreeInstance");
    Callbacks cb = {logger, calloc, free, NULL, NULL};
    Comp c = fmi2Instantiate("c", 1, GUID, "file:///tmp", &cb, 0, 0);
    if (!c) return 3;
    const VR vr_allocator = VR_ALLOCATOR, vr_fdi = VR_FDI, vr_status = VR_STATUS;
    const VR vr_in[] = VR_IN, vr_out[] = VR_OUT;
    if (fmi2SetupExperiment(c, 0, 0.0, 0.0, 0, 0.0) || fmi2EnterInitializationMode(c)) return 4;
    if (fmi2SetInteger(c, &vr_allocator, 1, &allocator) || fmi2SetBoolean(c, &vr_fdi, 1, &fdi)) return 4;
    if (fmi2ExitInitializationMode(c)) return 4;
    int loaded = threads();
    double in[15], out[8];
    int fallbacks = 0;
    for (long k = 0; k < steps; k++) {
        double t = k * TS;
        /* The state of a manoeuvre and references that saturate: α ±8°, p ±60°/s square waves;
           surface 5 lost and surface 3 at 40 % from step 40. */
        in[0] = 3.0 * sin(1.3 * t); in[1] = 0.5 * sin(0.7 * t); in[2] = 20.0 * sin(2.1 * t);
        in[3] = 2.0 * cos(1.1 * t); in[4] = -1.0 * sin(0.9 * t);
        in[5] = (k / 50) % 2 ? -8.0 : 8.0; in[6] = 0.0; in[7] = (k / 30) % 2 ? -60.0 : 60.0;
        for (int i = 0; i < 7; i++) in[8 + i] = 1.0;
        if (k >= 40) { in[8 + 4] = 0.0; in[8 + 2] = 0.4; }
        if (fmi2SetReal(c, vr_in, 15, in) || fmi2DoStep(c, t, TS, 1) || fmi2GetReal(c, vr_out, 8, out)) return 5;
        int status;
        fmi2GetInteger(c, &vr_status, 1, &status);
        fallbacks += status == 2;
    }
    printf("threads %d %d %d fallbacks %d lambda %.17g u", before, loaded, threads(), fallbacks, out[7]);
    for (int i = 0; i < 7; i++) printf(" %.17g", out[i]);
    printf("\n");
    fmi2Terminate(c);
    fmi2FreeInstance(c);
    dlclose(h);
    return bad_status ? 6 : 0;
}
"""


def variables(xml):
    root = ET.fromstring(xml)
    vr = {}
    for sv in root.iter("ScalarVariable"):
        vr[sv.get("name")] = int(sv.get("valueReference"))
    return root.get("guid"), vr


@pytest.fixture(scope="module")
def master(controller_fmu, tmp_path_factory):
    d = tmp_path_factory.mktemp("alloc")
    with zipfile.ZipFile(controller_fmu) as z:
        so = z.extract("binaries/linux64/rftca_controller.so", d)
        guid, vr = variables(z.read("modelDescription.xml"))
    inputs = ["alpha", "beta", "p", "q", "r", "alpha_ref", "beta_ref", "p_ref"] + [f"eff[{i}]" for i in range(1, 8)]
    outputs = [f"u[{i}]" for i in range(1, 8)] + ["lambda"]
    defs = {
        "GUID": f'"{guid}"', "TS": repr(TS), "VR_ALLOCATOR": vr["allocator"], "VR_FDI": vr["fdi"],
        "VR_STATUS": vr["alloc_status"],
        "VR_IN": "{" + ",".join(str(vr[n]) for n in inputs) + "}",
        "VR_OUT": "{" + ",".join(str(vr[n]) for n in outputs) + "}",
    }
    src = d / "master.c"
    src.write_text(MASTER)
    exe = d / "master"
    subprocess.run(["gcc", "-O1", "-o", str(exe), str(src), *[f"-D{k}={v}" for k, v in defs.items()], "-ldl", "-lm"],
                   check=True)
    return exe, so


def run(master, steps, fdi, allocator):
    exe, so = master
    p = subprocess.run(["valgrind", "--error-exitcode=9", str(exe), so, str(steps), str(int(fdi)), str(allocator)],
                       capture_output=True, text=True, cwd=ROOT)
    assert p.returncode == 0, p.stderr[-3000:]
    allocs = re.search(r"total heap usage: ([\d,]+) allocs", p.stderr)
    assert allocs, p.stderr[-2000:]
    fields = p.stdout.split()
    threads = [int(v) for v in fields[1:4]]
    fallbacks = int(fields[5])
    u = [float(v) for v in fields[-7:]]
    return int(allocs.group(1).replace(",", "")), threads, fallbacks, u


# Allocator codes (SPEC §4): 0 rftca, 1 pinv, 3 wls; with the on-board estimator off and on
# (fdi = true: the eff inputs are then ignored, the estimator runs on the states given).
@pytest.mark.parametrize("fdi", [False, True], ids=["fdi-off", "fdi-on"])
@pytest.mark.parametrize("allocator", [0, 1, 3])
def test_do_step_allocates_nothing(master, allocator, fdi):
    short, threads, fallbacks, u = run(master, 60, fdi, allocator)
    long, _, fallbacks_long, _ = run(master, 600, fdi, allocator)
    print(f"allocator {allocator}, fdi {fdi}: {short} heap allocations in all for 60 steps, {long} for 600")
    assert fallbacks == 0 and fallbacks_long == 0
    assert all(s["min"] <= v <= s["max"] for v, s in zip(u, AIRFRAME["surfaces"])), u
    assert long == short, f"{long - short} heap allocations in 540 more steps"
    # Loading and instantiating the FMU starts no thread (a pthread OpenBLAS would add one).
    assert threads[1] == threads[0] == 1, threads


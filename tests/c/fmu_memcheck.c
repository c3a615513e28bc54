/*
 * A small FMI 2.0 Co-Simulation master for the memcheck test (issue 13,
 * tests/python/test_memcheck.py): loads the binaries of both FMUs, each from
 * its own file, with dlopen and drives two closed loops (controller + plant,
 * Gauss-Seidel, Ts = 0.01 s) side by side, with misuse on the way: calls
 * before initialisation, NULL arrays, value references out of range, NaN
 * inputs, eff 2.5, a step of 0.015 s, a fixed parameter set while stepping,
 * Reset and re-initialisation mid-run, Terminate twice, instances freed in
 * every state. Every status is checked against FMI 2.0 (section 4.2.4) and
 * this FMU's documented answers; the exit code is the number of failed checks
 * (0: all passed), which valgrind's --error-exitcode keeps apart from its own.
 *
 * Usage: fmu_memcheck CONTROLLER.so CONTROLLER_GUID PLANT.so PLANT_GUID [STEPS]
 * The value references below are those of the files in modelDescription/; the test
 * checks them against the packed model descriptions before it runs this.
 */
#include <dlfcn.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

typedef void *Component;
typedef int Status;
enum { OK = 0, WARNING = 1, DISCARD = 2, ERROR = 3, FATAL = 4 };
enum { MODEL_EXCHANGE = 0, CO_SIMULATION = 1 };

typedef struct {
    void (*logger)(void *env, const char *name, Status s, const char *category, const char *fmt, ...);
    void *(*allocate_memory)(size_t n, size_t size);
    void (*free_memory)(void *p);
    void (*step_finished)(void *env, Status s);
    void *env;
} Callbacks;

typedef struct {
    void *lib;
    Component (*instantiate)(const char *, int, const char *, const char *, const Callbacks *, int, int);
    void (*free_instance)(Component);
    Status (*setup)(Component, int, double, double, int, double);
    Status (*enter_init)(Component);
    Status (*exit_init)(Component);
    Status (*terminate)(Component);
    Status (*reset)(Component);
    Status (*get_real)(Component, const unsigned *, size_t, double *);
    Status (*set_real)(Component, const unsigned *, size_t, const double *);
    Status (*get_integer)(Component, const unsigned *, size_t, int *);
    Status (*set_integer)(Component, const unsigned *, size_t, const int *);
    Status (*set_boolean)(Component, const unsigned *, size_t, const int *);
    Status (*do_step)(Component, double, double, int);
    Status (*get_real_status)(Component, int, double *);
} Fmu;

static int failures = 0;
static long messages[5];

#define CHECK(cond)                                                                 \
    do {                                                                            \
        if (!(cond)) {                                                              \
            fprintf(stderr, "fmu_memcheck.c:%d: check failed: %s\n", __LINE__, #cond); \
            failures++;                                                             \
        }                                                                           \
    } while (0)

static void logger(void *env, const char *name, Status s, const char *category, const char *fmt, ...) {
    char text[1024];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(text, sizeof text, fmt, ap);
    va_end(ap);
    (void)env;
    (void)name;
    (void)category;
    if (s >= OK && s <= FATAL) messages[s]++;
    if (getenv("FMU_MEMCHECK_VERBOSE")) fprintf(stderr, "[%d %s] %s\n", s, category, text);
}

static const Callbacks callbacks = {logger, calloc, free, NULL, NULL};

static void *sym(void *lib, const char *name) {
    void *p = dlsym(lib, name);
    if (!p) {
        fprintf(stderr, "missing %s: %s\n", name, dlerror());
        exit(100);
    }
    return p;
}

static Fmu load(const char *path) {
    Fmu f;
    f.lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!f.lib) {
        fprintf(stderr, "dlopen %s: %s\n", path, dlerror());
        exit(100);
    }
    *(void **)&f.instantiate = sym(f.lib, "fmi2Instantiate");
    *(void **)&f.free_instance = sym(f.lib, "fmi2FreeInstance");
    *(void **)&f.setup = sym(f.lib, "fmi2SetupExperiment");
    *(void **)&f.enter_init = sym(f.lib, "fmi2EnterInitializationMode");
    *(void **)&f.exit_init = sym(f.lib, "fmi2ExitInitializationMode");
    *(void **)&f.terminate = sym(f.lib, "fmi2Terminate");
    *(void **)&f.reset = sym(f.lib, "fmi2Reset");
    *(void **)&f.get_real = sym(f.lib, "fmi2GetReal");
    *(void **)&f.set_real = sym(f.lib, "fmi2SetReal");
    *(void **)&f.get_integer = sym(f.lib, "fmi2GetInteger");
    *(void **)&f.set_integer = sym(f.lib, "fmi2SetInteger");
    *(void **)&f.set_boolean = sym(f.lib, "fmi2SetBoolean");
    *(void **)&f.do_step = sym(f.lib, "fmi2DoStep");
    *(void **)&f.get_real_status = sym(f.lib, "fmi2GetRealStatus");
    return f;
}

/* Controller: inputs x (0..4), r (5..7), eff (8..14); outputs u (15..21), lambda 25;
 * parameters Ts 27 (fixed), allocator integer 1 (tunable), fdi boolean 1 (fixed). */
static const unsigned C_X[5] = {0, 1, 2, 3, 4};
static const unsigned C_REF[3] = {5, 6, 7};
static const unsigned C_EFF[7] = {8, 9, 10, 11, 12, 13, 14};
static const unsigned C_U[7] = {15, 16, 17, 18, 19, 20, 21};
static const unsigned C_LAMBDA = 25, C_TS = 27, C_ALLOCATOR = 1, C_FDI = 1;
/* Plant: input u (0..6); outputs x (7..11), eff (12..18); fault_case integer 0 (fixed). */
static const unsigned P_U[7] = {0, 1, 2, 3, 4, 5, 6};
static const unsigned P_X[5] = {7, 8, 9, 10, 11};
static const unsigned P_FAULT = 0;

static const double TS = 0.01;

typedef struct {
    const Fmu *cf, *pf;
    Component c, p;
    double t;
} Loop;

static Component instantiate(const Fmu *f, const char *name, const char *guid) {
    Component c = f->instantiate(name, CO_SIMULATION, guid, "file:///tmp", &callbacks, 0, 0);
    CHECK(c != NULL);
    return c;
}

static void initialise(const Fmu *f, Component c, double t0) {
    CHECK(f->setup(c, 0, 0.0, t0, 0, 0.0) == OK);
    CHECK(f->enter_init(c) == OK);
    CHECK(f->exit_init(c) == OK);
}

/* One Gauss-Seidel step: x(k) from the plant to the controller, u(k) back. */
static void step(Loop *l, int k) {
    double x[5], u[7], ref[3] = {k >= 100 ? 2.0 : 0.0, 0.0, k >= 300 ? 10.0 : 0.0};
    CHECK(l->pf->get_real(l->p, P_X, 5, x) == OK);
    for (int i = 0; i < 5; i++) CHECK(isfinite(x[i]) && fabs(x[i]) < 1e3);
    CHECK(l->cf->set_real(l->c, C_X, 5, x) == OK);
    CHECK(l->cf->set_real(l->c, C_REF, 3, ref) == OK);
    Status s = l->cf->do_step(l->c, l->t, TS, 1);
    CHECK(s == OK || s == WARNING);
    CHECK(l->cf->get_real(l->c, C_U, 7, u) == OK);
    for (int i = 0; i < 7; i++) CHECK(isfinite(u[i]) && fabs(u[i]) <= 90.0);
    CHECK(l->pf->set_real(l->p, P_U, 7, u) == OK);
    CHECK(l->pf->do_step(l->p, l->t, TS, 1) == OK);
    l->t += TS;
}

static void misuse_before_initialisation(const Fmu *cf, const Fmu *pf, const char *cguid, const char *pguid) {
    double v[7] = {0};
    int i = 0;
    unsigned bad = 9999;
    Component c = instantiate(cf, "early", cguid);
    CHECK(cf->do_step(c, 0.0, TS, 1) == ERROR);
    CHECK(cf->get_real(c, C_U, 7, v) == ERROR);
    CHECK(cf->exit_init(c) == ERROR);
    CHECK(cf->terminate(c) == ERROR);
    CHECK(cf->set_real(c, &bad, 1, v) == ERROR);
    CHECK(cf->set_real(c, NULL, 1, v) == ERROR);
    CHECK(cf->set_real(c, C_X, 1, NULL) == ERROR);
    CHECK(cf->set_real(c, NULL, 0, NULL) == OK);
    i = 42;
    CHECK(cf->set_integer(c, &C_ALLOCATOR, 1, &i) == ERROR);
    v[0] = 0.02;
    CHECK(cf->set_real(c, &C_TS, 1, v) == ERROR);
    CHECK(cf->setup(c, 0, 0.0, NAN, 0, 0.0) == ERROR);
    /* Freed before initialisation. */
    cf->free_instance(c);
    /* Refused instantiations return NULL; NULL callbacks are tolerated. */
    CHECK(cf->instantiate("bad", CO_SIMULATION, "{not-a-guid}", "", &callbacks, 0, 0) == NULL);
    CHECK(cf->instantiate("me", MODEL_EXCHANGE, cguid, "", &callbacks, 0, 0) == NULL);
    CHECK(pf->instantiate("cross", CO_SIMULATION, NULL, "", &callbacks, 0, 0) == NULL);
    Component quiet = pf->instantiate(NULL, CO_SIMULATION, pguid, NULL, NULL, 0, 1);
    CHECK(quiet != NULL);
    CHECK(pf->do_step(quiet, 0.0, TS, 1) == ERROR);
    /* Freed in initialisation mode. */
    CHECK(pf->enter_init(quiet) == OK);
    pf->free_instance(quiet);
    /* NULL components are refused, not dereferenced. */
    CHECK(cf->do_step(NULL, 0.0, TS, 1) == ERROR);
    cf->free_instance(NULL);
}

int main(int argc, char **argv) {
    if (argc < 5) {
        fprintf(stderr, "usage: %s CONTROLLER.so GUID PLANT.so GUID [STEPS]\n", argv[0]);
        return 100;
    }
    int steps = argc > 5 ? atoi(argv[5]) : 1000;
    Fmu cf = load(argv[1]), pf = load(argv[3]);
    const char *cguid = argv[2], *pguid = argv[4];

    misuse_before_initialisation(&cf, &pf, cguid, pguid);

    /* Loop A: RFTCA (allocator 0) against fault case 1; loop B: WLS (3) with FDI on, fault case 2. */
    Loop a = {&cf, &pf, instantiate(&cf, "ctrl_a", cguid), instantiate(&pf, "plant_a", pguid), 0.0};
    Loop b = {&cf, &pf, instantiate(&cf, "ctrl_b", cguid), instantiate(&pf, "plant_b", pguid), 0.0};
    int one = 1, two = 2, wls = 3, on = 1;
    CHECK(pf.set_integer(a.p, &P_FAULT, 1, &one) == OK);
    CHECK(pf.set_integer(b.p, &P_FAULT, 1, &two) == OK);
    CHECK(cf.set_integer(b.c, &C_ALLOCATOR, 1, &wls) == OK);
    CHECK(cf.set_boolean(b.c, &C_FDI, 1, &on) == OK);
    initialise(&cf, a.c, 0.0);
    initialise(&pf, a.p, 0.0);
    initialise(&cf, b.c, 0.0);
    initialise(&pf, b.p, 0.0);

    for (int k = 0; k < steps; k++) {
        if (k == steps / 5) {
            /* A NaN state: accepted with a warning, the next step holds the last command. */
            double nan = NAN, u_before[7], u_after[7];
            CHECK(cf.get_real(a.c, C_U, 7, u_before) == OK);
            CHECK(cf.set_real(a.c, &C_X[2], 1, &nan) == WARNING);
            CHECK(cf.do_step(a.c, a.t, TS, 1) == WARNING);
            CHECK(cf.get_real(a.c, C_U, 7, u_after) == OK);
            CHECK(memcmp(u_before, u_after, sizeof u_before) == 0);
            /* The loop goes on from the same time: the plant has not moved. */
            a.t += TS;
            CHECK(pf.do_step(a.p, a.t - TS, TS, 1) == OK);
        }
        if (k == 3 * steps / 10) {
            /* eff 2.5: clamped to 1 with a warning. */
            double e = 2.5, back = 0.0;
            CHECK(cf.set_real(a.c, &C_EFF[3], 1, &e) == WARNING);
            CHECK(cf.get_real(a.c, &C_EFF[3], 1, &back) == OK);
            CHECK(back == 1.0);
            double nan = NAN;
            CHECK(cf.set_real(a.c, &C_EFF[4], 1, &nan) == ERROR);
        }
        if (k == 2 * steps / 5) {
            /* A step of 1.5 Ts is refused and changes nothing. */
            double t_before = -1.0, t_after = -2.0, lam_before, lam_after;
            CHECK(cf.get_real_status(b.c, 2, &t_before) == OK);
            CHECK(cf.get_real(b.c, &C_LAMBDA, 1, &lam_before) == OK);
            CHECK(cf.do_step(b.c, b.t, 0.015, 1) == ERROR);
            CHECK(cf.do_step(b.c, b.t + 1.0, TS, 1) == ERROR);
            CHECK(cf.get_real_status(b.c, 2, &t_after) == OK);
            CHECK(cf.get_real(b.c, &C_LAMBDA, 1, &lam_after) == OK);
            CHECK(t_before == t_after && lam_before == lam_after);
            /* A fixed parameter cannot change while stepping. */
            double ts = TS;
            CHECK(cf.set_real(b.c, &C_TS, 1, &ts) == ERROR);
            /* A plant input that is not finite is refused. */
            double inf = INFINITY;
            CHECK(pf.set_real(b.p, &P_U[0], 1, &inf) == ERROR);
        }
        if (k == 3 * steps / 5) {
            /* Reset controller B and initialise it again at the loop's time. */
            CHECK(cf.reset(b.c) == OK);
            CHECK(cf.set_integer(b.c, &C_ALLOCATOR, 1, &wls) == OK);
            initialise(&cf, b.c, b.t);
        }
        step(&a, k);
        step(&b, k);
    }

    CHECK(cf.terminate(a.c) == OK);
    CHECK(cf.terminate(a.c) == ERROR);
    double u[7];
    CHECK(cf.get_real(a.c, C_U, 7, u) == OK);
    CHECK(cf.do_step(a.c, a.t, TS, 1) == ERROR);
    CHECK(pf.terminate(a.p) == OK);
    /* Loop B's instances are freed while still stepping. */
    cf.free_instance(a.c);
    pf.free_instance(a.p);
    cf.free_instance(b.c);
    pf.free_instance(b.p);
    dlclose(cf.lib);
    dlclose(pf.lib);
    printf("fmu_memcheck: %d steps x 2 loops, %ld warnings and %ld errors logged as expected, %d failed checks\n",
           steps, messages[WARNING], messages[ERROR], failures);
    return failures > 99 ? 99 : failures;
}

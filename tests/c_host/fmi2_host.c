/* A plain C FMI 2.0 co-simulation host, for tests/test_c_host.py.
 *
 * It links no Python. For each FMU given, in turn, it dlopens the FMU's binary, makes two
 * instances, steps both for STEPS steps of H (setting every given real input before each step
 * and reading every given real output after it), terminates and frees them and dlcloses the
 * binary; then it returns 0. Any FMI error, a non-finite output or a missing symbol gives a
 * non-zero exit code and a message on stderr.
 *
 * usage: fmi2_host MODE STEPS H  NAME BINARY RESOURCE_URI GUID PARAMS IN_VRS IN_AMPS OUT_VRS
 *                                [NAME ...]
 *   MODE: "serial" (the two instances stepped alternately on the main thread) or "threads"
 *         (instance b stepped on a second thread at the same time as instance a)
 *   PARAMS: real parameters set before initialization, "vr=value,..." ("-" for none)
 *   IN_VRS, IN_AMPS, OUT_VRS: comma-separated lists ("-" for none)
 * Input i of an instance with scale s at step k (0-based) is
 *   s * amp_i * sin(0.05 * (k + 1) * (i + 1)),  s = 1 for instance a, -0.5 for instance b.
 * Output: one line per instance after its last step, "NAME a vr=value ..." (%.17g).
 */
#include <dlfcn.h>
#include <math.h>
#include <pthread.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2FunctionTypes.h"

#define MAXV 256

static struct {
    fmi2InstantiateTYPE *instantiate;
    fmi2FreeInstanceTYPE *freeInstance;
    fmi2SetupExperimentTYPE *setupExperiment;
    fmi2EnterInitializationModeTYPE *enterInit;
    fmi2ExitInitializationModeTYPE *exitInit;
    fmi2TerminateTYPE *terminate;
    fmi2SetRealTYPE *setReal;
    fmi2GetRealTYPE *getReal;
    fmi2DoStepTYPE *doStep;
    fmi2GetVersionTYPE *getVersion;
    fmi2GetTypesPlatformTYPE *getTypesPlatform;
} F;

typedef struct {
    const char *name;
    double scale;
    fmi2Component c;
    long steps;
    double h;
    int failed;
} Run;

static fmi2ValueReference in_vr[MAXV], out_vr[MAXV];
static double in_amp[MAXV];
static size_t n_in, n_out;

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status,
                   fmi2String category, fmi2String message, ...) {
    (void)env;
    va_list ap;
    va_start(ap, message);
    fprintf(stderr, "[%s] %s status %d: ", name ? name : "?", category ? category : "", status);
    vfprintf(stderr, message, ap);
    fputc('\n', stderr);
    va_end(ap);
}

static void *sym(void *lib, const char *name) {
    void *p = dlsym(lib, name);
    if (!p) {
        fprintf(stderr, "fmi2_host: missing symbol %s: %s\n", name, dlerror());
        exit(4);
    }
    return p;
}

static size_t parse_list(const char *s, double *d, fmi2ValueReference *vr) {
    size_t n = 0;
    if (strcmp(s, "-") == 0) return 0;
    char *copy = strdup(s), *save = NULL;
    for (char *tok = strtok_r(copy, ",", &save); tok && n < MAXV; tok = strtok_r(NULL, ",", &save)) {
        if (d) d[n] = strtod(tok, NULL);
        if (vr) vr[n] = (fmi2ValueReference)strtoul(tok, NULL, 10);
        n++;
    }
    free(copy);
    return n;
}

#define CHECK(call, what)                                                                    \
    do {                                                                                     \
        fmi2Status st_ = (call);                                                             \
        if (st_ > fmi2Warning) {                                                             \
            fprintf(stderr, "fmi2_host: %s: %s failed with status %d at step %ld\n", r->name, \
                    what, st_, k);                                                           \
            r->failed = 1;                                                                   \
            return;                                                                          \
        }                                                                                    \
    } while (0)

/* Step k of one instance: set the inputs, do the step, read and check the outputs. */
static void step_one(Run *r, long k) {
    double u[MAXV], y[MAXV];
    for (size_t i = 0; i < n_in; i++)
        u[i] = r->scale * in_amp[i] * sin(0.05 * (double)(k + 1) * (double)(i + 1));
    if (n_in) CHECK(F.setReal(r->c, in_vr, n_in, u), "fmi2SetReal");
    CHECK(F.doStep(r->c, (double)k * r->h, r->h, fmi2True), "fmi2DoStep");
    if (n_out) CHECK(F.getReal(r->c, out_vr, n_out, y), "fmi2GetReal");
    for (size_t i = 0; i < n_out; i++)
        if (!isfinite(y[i])) {
            fprintf(stderr, "fmi2_host: %s: output vr %u not finite at step %ld\n", r->name,
                    out_vr[i], k);
            r->failed = 1;
            return;
        }
}

static void *step_all(void *arg) {
    Run *r = arg;
    for (long k = 0; k < r->steps && !r->failed; k++) step_one(r, k);
    return NULL;
}

static void start(Run *r) {
    long k = -1;
    CHECK(F.setupExperiment(r->c, fmi2False, 0.0, 0.0, fmi2False, 0.0), "fmi2SetupExperiment");
    CHECK(F.enterInit(r->c), "fmi2EnterInitializationMode");
    CHECK(F.exitInit(r->c), "fmi2ExitInitializationMode");
}

/* "vr=value,vr=value" -> fmi2SetReal of each, then read back and compare. */
static int set_params(fmi2Component c, const char *list) {
    if (strcmp(list, "-") == 0) return 0;
    char *copy = strdup(list), *save = NULL;
    int bad = 0;
    for (char *tok = strtok_r(copy, ",", &save); tok && !bad; tok = strtok_r(NULL, ",", &save)) {
        char *eq = strchr(tok, '=');
        if (!eq) { bad = 1; break; }
        fmi2ValueReference vr = (fmi2ValueReference)strtoul(tok, NULL, 10);
        double v = strtod(eq + 1, NULL), back = 0.0;
        bad = F.setReal(c, &vr, 1, &v) > fmi2Warning || F.getReal(c, &vr, 1, &back) > fmi2Warning ||
              back != v;
    }
    free(copy);
    return bad;
}

/* Run one FMU (arguments a[0..7]: NAME BINARY URI GUID PARAMS IN_VRS IN_AMPS OUT_VRS). */
static int run_fmu(char **a, long steps, double h, int threads) {
    const char *name = a[0];
    void *lib = dlopen(a[1], RTLD_NOW | RTLD_LOCAL);
    if (!lib) {
        fprintf(stderr, "fmi2_host: %s: dlopen failed: %s\n", name, dlerror());
        return 3;
    }
    F.instantiate = sym(lib, "fmi2Instantiate");
    F.freeInstance = sym(lib, "fmi2FreeInstance");
    F.setupExperiment = sym(lib, "fmi2SetupExperiment");
    F.enterInit = sym(lib, "fmi2EnterInitializationMode");
    F.exitInit = sym(lib, "fmi2ExitInitializationMode");
    F.terminate = sym(lib, "fmi2Terminate");
    F.setReal = sym(lib, "fmi2SetReal");
    F.getReal = sym(lib, "fmi2GetReal");
    F.doStep = sym(lib, "fmi2DoStep");
    F.getVersion = sym(lib, "fmi2GetVersion");
    F.getTypesPlatform = sym(lib, "fmi2GetTypesPlatform");
    if (strcmp(F.getVersion(), "2.0") != 0 || strcmp(F.getTypesPlatform(), "default") != 0) {
        fprintf(stderr, "fmi2_host: %s: unexpected version %s / platform %s\n", name,
                F.getVersion(), F.getTypesPlatform());
        return 5;
    }
    n_in = parse_list(a[5], NULL, in_vr);
    if (parse_list(a[6], in_amp, NULL) != n_in) {
        fprintf(stderr, "fmi2_host: %s: IN_VRS and IN_AMPS differ in length\n", name);
        return 2;
    }
    n_out = parse_list(a[7], NULL, out_vr);

    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    Run runs[2] = {{"a", 1.0, NULL, steps, h, 0}, {"b", -0.5, NULL, steps, h, 0}};
    for (int j = 0; j < 2; j++) {
        runs[j].c = F.instantiate(runs[j].name, fmi2CoSimulation, a[3], a[2], &cb, fmi2False,
                                  fmi2False);
        if (!runs[j].c) {
            fprintf(stderr, "fmi2_host: %s: fmi2Instantiate(%s) returned NULL\n", name,
                    runs[j].name);
            return 6;
        }
    }
    for (int j = 0; j < 2; j++) {
        if (set_params(runs[j].c, a[4])) {
            fprintf(stderr, "fmi2_host: %s: %s: setting PARAMS failed\n", name, runs[j].name);
            return 6;
        }
        start(&runs[j]);
    }
    if (runs[0].failed || runs[1].failed) return 7;

    if (threads) {
        pthread_t tb;
        if (pthread_create(&tb, NULL, step_all, &runs[1]) != 0) return 8;
        step_all(&runs[0]);
        pthread_join(tb, NULL);
    } else { /* alternate: one step of a, one step of b */
        for (long k = 0; k < steps && !runs[0].failed && !runs[1].failed; k++)
            for (int j = 0; j < 2; j++) step_one(&runs[j], k);
    }
    if (runs[0].failed || runs[1].failed) return 9;

    for (int j = 0; j < 2; j++) {
        double y[MAXV];
        if (n_out && F.getReal(runs[j].c, out_vr, n_out, y) > fmi2Warning) return 10;
        printf("%s %s", name, runs[j].name);
        for (size_t i = 0; i < n_out; i++) printf(" %u=%.17g", out_vr[i], y[i]);
        printf("\n");
    }
    for (int j = 0; j < 2; j++) {
        if (F.terminate(runs[j].c) > fmi2Warning) {
            fprintf(stderr, "fmi2_host: %s: %s: fmi2Terminate failed\n", name, runs[j].name);
            return 11;
        }
        F.freeInstance(runs[j].c);
    }
    fflush(stdout);
    dlclose(lib);
    return 0;
}

int main(int argc, char **argv) {
    if (argc < 12 || (argc - 4) % 8 != 0) {
        fprintf(stderr, "usage: %s MODE STEPS H  NAME BINARY RESOURCE_URI GUID PARAMS IN_VRS "
                        "IN_AMPS OUT_VRS  [NAME ...]\n", argv[0]);
        return 2;
    }
    int threads = strcmp(argv[1], "threads") == 0;
    long steps = atol(argv[2]);
    double h = atof(argv[3]);
    for (int i = 4; i < argc; i += 8) {
        int rc = run_fmu(argv + i, steps, h, threads);
        if (rc) return rc;
    }
    return 0;
}

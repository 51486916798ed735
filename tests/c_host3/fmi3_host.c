/* A plain C FMI 3.0 co-simulation host, for tests/test_fmi3.py.
 *
 * It dlopens an FMU's binary, makes two instances, steps both for N steps (setting every given
 * Float64 input before each step, reading every given Float64 output after it), saves the FMU
 * state of instance a half-way, restores it after the last step and repeats the second half,
 * which must give bit-identical outputs; then it terminates and frees both instances, dlcloses
 * the binary and returns 0. Any FMI error, a non-finite output, a missing symbol or a state
 * mismatch gives a non-zero exit code and a message on stderr.
 *
 * usage: fmi3_host BINARY RESOURCE_DIR TOKEN STEPS H IN_VRS IN_AMPS OUT_VRS N_OUT
 *   IN_VRS: comma-separated value references of Float64 inputs ("-" for none), one per
 *           *element* (an array input of size 3 is its vr repeated 3 times, in order);
 *   IN_AMPS: one amplitude per element; OUT_VRS: output value references (each once);
 *   N_OUT: total number of output elements (arrays count their size).
 * Element i of the inputs of an instance with scale s at step k (0-based) is
 *   s * amp_i * sin(0.05 * (k + 1) * (i + 1)),  s = 1 for instance a, -0.5 for instance b.
 * Output: one line per instance, "a value value ..." (%.17g) after the last step.
 */
#include <dlfcn.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3FunctionTypes.h"

#define MAXV 512

static struct {
    fmi3InstantiateCoSimulationTYPE *instantiate;
    fmi3FreeInstanceTYPE *freeInstance;
    fmi3EnterInitializationModeTYPE *enterInit;
    fmi3ExitInitializationModeTYPE *exitInit;
    fmi3TerminateTYPE *terminate;
    fmi3SetFloat64TYPE *setFloat64;
    fmi3GetFloat64TYPE *getFloat64;
    fmi3DoStepTYPE *doStep;
    fmi3GetFMUStateTYPE *getState;
    fmi3SetFMUStateTYPE *setState;
    fmi3FreeFMUStateTYPE *freeState;
    fmi3GetVersionTYPE *getVersion;
} F;

static fmi3ValueReference in_vr[MAXV], in_vars[MAXV], out_vr[MAXV];
static double in_amp[MAXV];
static size_t n_in, n_in_vars, n_out_vars, n_out;
static double h;

static void logger(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category,
                   fmi3String message) {
    fprintf(stderr, "[%s] %s status %d: %s\n", (const char *)env, category ? category : "",
            status, message ? message : "");
}

static void *sym(void *lib, const char *name) {
    void *p = dlsym(lib, name);
    if (!p) {
        fprintf(stderr, "fmi3_host: missing symbol %s: %s\n", name, dlerror());
        exit(4);
    }
    return p;
}

static size_t parse_list(const char *s, double *d, fmi3ValueReference *vr) {
    size_t n = 0;
    if (strcmp(s, "-") == 0) return 0;
    char *copy = strdup(s), *save = NULL;
    for (char *tok = strtok_r(copy, ",", &save); tok && n < MAXV; tok = strtok_r(NULL, ",", &save)) {
        if (d) d[n] = strtod(tok, NULL);
        if (vr) vr[n] = (fmi3ValueReference)strtoul(tok, NULL, 10);
        n++;
    }
    free(copy);
    return n;
}

static void check(fmi3Status st, const char *inst, const char *what, long k) {
    if (st > fmi3Warning) {
        fprintf(stderr, "fmi3_host: %s: %s failed with status %d at step %ld\n", inst, what, st, k);
        exit(5);
    }
}

/* Step k of one instance with input scale s; the outputs after the step go to y. */
static void step_one(fmi3Instance c, const char *name, double s, long k, double *y) {
    double u[MAXV];
    fmi3Boolean event = fmi3False, terminate = fmi3False, early = fmi3False;
    fmi3Float64 last = 0.0;
    for (size_t i = 0; i < n_in; i++) u[i] = s * in_amp[i] * sin(0.05 * (double)(k + 1) * (double)(i + 1));
    if (n_in) check(F.setFloat64(c, in_vars, n_in_vars, u, n_in), name, "fmi3SetFloat64", k);
    check(F.doStep(c, (double)k * h, h, fmi3True, &event, &terminate, &early, &last), name,
          "fmi3DoStep", k);
    if (n_out) check(F.getFloat64(c, out_vr, n_out_vars, y, n_out), name, "fmi3GetFloat64", k);
    for (size_t i = 0; i < n_out; i++)
        if (!isfinite(y[i])) {
            fprintf(stderr, "fmi3_host: %s: output element %zu not finite at step %ld\n", name, i, k);
            exit(6);
        }
}

static fmi3Instance make(const char *name, const char *res, const char *token) {
    fmi3Instance c = F.instantiate(name, token, res, fmi3False, fmi3False, fmi3False, fmi3False,
                                   NULL, 0, (fmi3InstanceEnvironment)name, logger, NULL);
    if (!c) {
        fprintf(stderr, "fmi3_host: %s: fmi3InstantiateCoSimulation failed\n", name);
        exit(5);
    }
    check(F.enterInit(c, fmi3False, 0.0, 0.0, fmi3False, 0.0), name, "fmi3EnterInitializationMode", -1);
    check(F.exitInit(c), name, "fmi3ExitInitializationMode", -1);
    return c;
}

int main(int argc, char **argv) {
    if (argc != 10) {
        fprintf(stderr, "usage: %s BINARY RESOURCE_DIR TOKEN STEPS H IN_VRS IN_AMPS OUT_VRS N_OUT\n",
                argv[0]);
        return 2;
    }
    void *lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!lib) {
        fprintf(stderr, "fmi3_host: dlopen failed: %s\n", dlerror());
        return 3;
    }
    F.instantiate = sym(lib, "fmi3InstantiateCoSimulation");
    F.freeInstance = sym(lib, "fmi3FreeInstance");
    F.enterInit = sym(lib, "fmi3EnterInitializationMode");
    F.exitInit = sym(lib, "fmi3ExitInitializationMode");
    F.terminate = sym(lib, "fmi3Terminate");
    F.setFloat64 = sym(lib, "fmi3SetFloat64");
    F.getFloat64 = sym(lib, "fmi3GetFloat64");
    F.doStep = sym(lib, "fmi3DoStep");
    F.getState = sym(lib, "fmi3GetFMUState");
    F.setState = sym(lib, "fmi3SetFMUState");
    F.freeState = sym(lib, "fmi3FreeFMUState");
    F.getVersion = sym(lib, "fmi3GetVersion");
    if (strcmp(F.getVersion(), "3.0") != 0) {
        fprintf(stderr, "fmi3_host: fmi3GetVersion gave %s\n", F.getVersion());
        return 7;
    }
    long steps = strtol(argv[4], NULL, 10);
    h = strtod(argv[5], NULL);
    n_in = parse_list(argv[6], NULL, in_vr);
    if (parse_list(argv[7], in_amp, NULL) != n_in) {
        fprintf(stderr, "fmi3_host: IN_VRS and IN_AMPS differ in length\n");
        return 2;
    }
    for (size_t i = 0; i < n_in; i++) /* one vr per variable, in element order */
        if (i == 0 || in_vr[i] != in_vr[i - 1]) in_vars[n_in_vars++] = in_vr[i];
    n_out_vars = parse_list(argv[8], NULL, out_vr);
    n_out = (size_t)strtoul(argv[9], NULL, 10);
    if (n_out > MAXV) return 2;

    fmi3Instance a = make("a", argv[2], argv[3]);
    fmi3Instance b = make("b", argv[2], argv[3]);
    double ya[MAXV], yb[MAXV], again[MAXV];
    long half = steps / 2;
    fmi3FMUState state = NULL;
    for (long k = 0; k < steps; k++) {
        if (k == half) check(F.getState(a, &state), "a", "fmi3GetFMUState", k);
        step_one(a, "a", 1.0, k, ya);
        step_one(b, "b", -0.5, k, yb);
    }
    /* restore the half-way state of a and repeat the second half: bit-identical outputs */
    check(F.setState(a, state), "a", "fmi3SetFMUState", steps);
    for (long k = half; k < steps; k++) step_one(a, "a", 1.0, k, again);
    if (memcmp(again, ya, n_out * sizeof(double)) != 0) {
        fprintf(stderr, "fmi3_host: a: outputs after restoring the FMU state differ\n");
        return 8;
    }
    check(F.freeState(a, &state), "a", "fmi3FreeFMUState", steps);

    printf("a");
    for (size_t i = 0; i < n_out; i++) printf(" %.17g", ya[i]);
    printf("\nb");
    for (size_t i = 0; i < n_out; i++) printf(" %.17g", yb[i]);
    printf("\n");
    fflush(stdout);
    check(F.terminate(a), "a", "fmi3Terminate", steps);
    check(F.terminate(b), "b", "fmi3Terminate", steps);
    F.freeInstance(a);
    F.freeInstance(b);
    dlclose(lib);
    return 0;
}

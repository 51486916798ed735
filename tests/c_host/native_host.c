/* A plain C host for the native FMUs, FMI 2 and FMI 3 (tests/test_native.py).
 * Per FMU: two instances (inputs scaled 1 and -0.5), STEPS steps of H with set inputs, FMU
 * state saved at the middle, restored (also through serialization) and the second half run
 * again: the outputs must be identical. Prints the final outputs of both instances; exits 0,
 * or non-zero naming the failure; on Linux also fails when libpython is mapped. Builds with
 * gcc (dlopen) and x86_64-w64-mingw32-gcc (LoadLibrary).
 * usage: native_host STEPS H  VERSION BINARY TOKEN IN_VRS OUT_VRS  [VERSION ...]
 *        VRS: vr:count,vr:count or -
 * The outputs are printed with %a (hexadecimal, every bit); under mingw through its C99 printf
 * (msvcrt's has no %a). */
#ifdef _WIN32
#define __USE_MINGW_ANSI_STDIO 1
#endif
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "load_library.h"
#include "fmi2Functions.h"
#include "fmi3FunctionTypes.h"

#define MAXV 64
typedef struct { unsigned vr[MAXV]; int count[MAXV]; int n, total; } vlist;

static void parse(const char *s, vlist *l) {
    l->n = l->total = 0;
    if (strcmp(s, "-") == 0) return;
    while (*s && l->n < MAXV) {
        unsigned vr; int c;
        if (sscanf(s, "%u:%d", &vr, &c) != 2) break;
        l->vr[l->n] = vr; l->count[l->n++] = c; l->total += c;
        s = strchr(s, ',');
        if (!s) break;
        s++;
    }
}

static void log2cb(fmi2ComponentEnvironment e, fmi2String n, fmi2Status s, fmi2String c,
                   fmi2String m, ...) {
    (void)e; (void)c;
    fprintf(stderr, "[%s %d] %s\n", n, (int)s, m);
}
static void log3cb(fmi3InstanceEnvironment e, fmi3Status s, fmi3String c, fmi3String m) {
    (void)e; (void)c;
    fprintf(stderr, "[fmi3 %d] %s\n", (int)s, m);
}

#define NEED(x) do { if (!(x)) { fprintf(stderr, "failed: %s (%s)\n", #x, bin); return 2; } } while (0)

/* the unzipped FMU's resources folder, from its binary's path (<fmu>/binaries/<platform>/
 * <id>.so): as an FMI 2 file URI (uri != 0) or an FMI 3 path with a trailing separator */
static char resources[4096];
static const char *resources_of(const char *bin, int uri) {
    size_t n = strlen(bin);
    int cut = 0;
    while (n > 0 && cut < 3) {
        n--;
        if (bin[n] == '/' || bin[n] == '\\') cut++;
    }
    snprintf(resources, sizeof resources, "%s%s%.*s%cresources%c", uri ? "file://" : "",
             uri && bin[0] != '/' ? "/" : "", (int)n, bin, bin[n], bin[n]);
    return resources;
}

static double input_value(double scale, int k, int i) {
    return scale * 1e-3 * sin(0.05 * (double)(k + 1) * (double)(i + 1));
}

static int run2(const char *bin, const char *token, vlist *in, vlist *out, long steps, double h) {
    void *lib = LOAD(bin);
    fmi2InstantiateTYPE *inst; fmi2SetupExperimentTYPE *setup;
    fmi2EnterInitializationModeTYPE *enter; fmi2ExitInitializationModeTYPE *exit_;
    fmi2SetRealTYPE *set; fmi2GetRealTYPE *get; fmi2DoStepTYPE *step;
    fmi2GetFMUstateTYPE *gs; fmi2SetFMUstateTYPE *ss; fmi2FreeFMUstateTYPE *fs;
    fmi2SerializedFMUstateSizeTYPE *ssz; fmi2SerializeFMUstateTYPE *ser;
    fmi2DeSerializeFMUstateTYPE *des; fmi2TerminateTYPE *term; fmi2FreeInstanceTYPE *freei;
    fmi2CallbackFunctions cb = {log2cb, calloc, free, NULL, NULL};
    fmi2Component c[2];
    double scale[2] = {1.0, -0.5}, u[MAXV], y[2][MAXV], y2[MAXV];
    fmi2FMUstate st = NULL, st2 = NULL;
    long k; int j, i;
    NEED(lib);
    NEED(inst = (fmi2InstantiateTYPE *)SYM(lib, "fmi2Instantiate"));
    NEED(setup = (fmi2SetupExperimentTYPE *)SYM(lib, "fmi2SetupExperiment"));
    NEED(enter = (fmi2EnterInitializationModeTYPE *)SYM(lib, "fmi2EnterInitializationMode"));
    NEED(exit_ = (fmi2ExitInitializationModeTYPE *)SYM(lib, "fmi2ExitInitializationMode"));
    NEED(set = (fmi2SetRealTYPE *)SYM(lib, "fmi2SetReal"));
    NEED(get = (fmi2GetRealTYPE *)SYM(lib, "fmi2GetReal"));
    NEED(step = (fmi2DoStepTYPE *)SYM(lib, "fmi2DoStep"));
    NEED(gs = (fmi2GetFMUstateTYPE *)SYM(lib, "fmi2GetFMUstate"));
    NEED(ss = (fmi2SetFMUstateTYPE *)SYM(lib, "fmi2SetFMUstate"));
    NEED(fs = (fmi2FreeFMUstateTYPE *)SYM(lib, "fmi2FreeFMUstate"));
    NEED(ssz = (fmi2SerializedFMUstateSizeTYPE *)SYM(lib, "fmi2SerializedFMUstateSize"));
    NEED(ser = (fmi2SerializeFMUstateTYPE *)SYM(lib, "fmi2SerializeFMUstate"));
    NEED(des = (fmi2DeSerializeFMUstateTYPE *)SYM(lib, "fmi2DeSerializeFMUstate"));
    NEED(term = (fmi2TerminateTYPE *)SYM(lib, "fmi2Terminate"));
    NEED(freei = (fmi2FreeInstanceTYPE *)SYM(lib, "fmi2FreeInstance"));
    for (j = 0; j < 2; j++) {
        NEED(c[j] = inst(j ? "b" : "a", fmi2CoSimulation, token, resources_of(bin, 1), &cb,
                         fmi2False, fmi2False));
        NEED(setup(c[j], fmi2False, 0, 0.0, fmi2False, 0) == fmi2OK);
        NEED(enter(c[j]) == fmi2OK);
        NEED(exit_(c[j]) == fmi2OK);
    }
    for (k = 0; k < steps; k++) {
        if (k == steps / 2) NEED(gs(c[0], &st) == fmi2OK);
        for (j = 0; j < 2; j++) {
            for (i = 0; i < in->total; i++) u[i] = input_value(scale[j], (int)k, i);
            if (in->n) NEED(set(c[j], in->vr, (size_t)in->n, u) == fmi2OK);
            NEED(step(c[j], (double)k * h, h, fmi2True) == fmi2OK);
        }
    }
    for (j = 0; j < 2; j++)
        if (out->n) NEED(get(c[j], out->vr, (size_t)out->n, y[j]) == fmi2OK);
    {   /* restore through serialization, run the second half again */
        size_t n = 0;
        char *buf;
        NEED(ssz(c[0], st, &n) == fmi2OK);
        buf = (char *)malloc(n);
        NEED(buf && ser(c[0], st, (fmi2Byte *)buf, n) == fmi2OK);
        NEED(des(c[0], (fmi2Byte *)buf, n, &st2) == fmi2OK);
        free(buf);
        NEED(ss(c[0], st2) == fmi2OK);
    }
    for (k = steps / 2; k < steps; k++) {
        for (i = 0; i < in->total; i++) u[i] = input_value(scale[0], (int)k, i);
        if (in->n) NEED(set(c[0], in->vr, (size_t)in->n, u) == fmi2OK);
        NEED(step(c[0], (double)k * h, h, fmi2True) == fmi2OK);
    }
    if (out->n) NEED(get(c[0], out->vr, (size_t)out->n, y2) == fmi2OK);
    for (i = 0; i < out->total; i++)
        if (y2[i] != y[0][i]) { fprintf(stderr, "state restore differs (%s)\n", bin); return 3; }
    fs(c[0], &st); fs(c[0], &st2);
    for (j = 0; j < 2; j++) {
        printf("%s %c", bin, j ? 'b' : 'a');
        for (i = 0; i < out->total; i++) printf(" %a", y[j][i]);
        printf("\n");
        term(c[j]);
        freei(c[j]);
    }
    return 0;
}

static int run3(const char *bin, const char *token, vlist *in, vlist *out, long steps, double h) {
    void *lib = LOAD(bin);
    fmi3InstantiateCoSimulationTYPE *inst; fmi3EnterInitializationModeTYPE *enter;
    fmi3ExitInitializationModeTYPE *exit_; fmi3SetFloat64TYPE *set; fmi3GetFloat64TYPE *get;
    fmi3DoStepTYPE *step; fmi3GetFMUStateTYPE *gs; fmi3SetFMUStateTYPE *ss;
    fmi3FreeFMUStateTYPE *fs; fmi3SerializedFMUStateSizeTYPE *ssz;
    fmi3SerializeFMUStateTYPE *ser; fmi3DeserializeFMUStateTYPE *des;
    fmi3TerminateTYPE *term; fmi3FreeInstanceTYPE *freei;
    fmi3Instance c[2];
    double scale[2] = {1.0, -0.5}, u[MAXV], y[2][MAXV], y2[MAXV];
    fmi3FMUState st = NULL, st2 = NULL;
    fmi3Boolean ev, te, er;
    fmi3Float64 last;
    long k; int j, i;
    NEED(lib);
    NEED(inst = (fmi3InstantiateCoSimulationTYPE *)SYM(lib, "fmi3InstantiateCoSimulation"));
    NEED(enter = (fmi3EnterInitializationModeTYPE *)SYM(lib, "fmi3EnterInitializationMode"));
    NEED(exit_ = (fmi3ExitInitializationModeTYPE *)SYM(lib, "fmi3ExitInitializationMode"));
    NEED(set = (fmi3SetFloat64TYPE *)SYM(lib, "fmi3SetFloat64"));
    NEED(get = (fmi3GetFloat64TYPE *)SYM(lib, "fmi3GetFloat64"));
    NEED(step = (fmi3DoStepTYPE *)SYM(lib, "fmi3DoStep"));
    NEED(gs = (fmi3GetFMUStateTYPE *)SYM(lib, "fmi3GetFMUState"));
    NEED(ss = (fmi3SetFMUStateTYPE *)SYM(lib, "fmi3SetFMUState"));
    NEED(fs = (fmi3FreeFMUStateTYPE *)SYM(lib, "fmi3FreeFMUState"));
    NEED(ssz = (fmi3SerializedFMUStateSizeTYPE *)SYM(lib, "fmi3SerializedFMUStateSize"));
    NEED(ser = (fmi3SerializeFMUStateTYPE *)SYM(lib, "fmi3SerializeFMUState"));
    NEED(des = (fmi3DeserializeFMUStateTYPE *)SYM(lib, "fmi3DeserializeFMUState"));
    NEED(term = (fmi3TerminateTYPE *)SYM(lib, "fmi3Terminate"));
    NEED(freei = (fmi3FreeInstanceTYPE *)SYM(lib, "fmi3FreeInstance"));
    for (j = 0; j < 2; j++) {
        NEED(c[j] = inst(j ? "b" : "a", token, resources_of(bin, 0), fmi3False, fmi3False, fmi3False, fmi3False,
                         NULL, 0, NULL, log3cb, NULL));
        NEED(enter(c[j], fmi3False, 0, 0.0, fmi3False, 0) == fmi3OK);
        NEED(exit_(c[j]) == fmi3OK);
    }
    for (k = 0; k < steps; k++) {
        if (k == steps / 2) NEED(gs(c[0], &st) == fmi3OK);
        for (j = 0; j < 2; j++) {
            for (i = 0; i < in->total; i++) u[i] = input_value(scale[j], (int)k, i);
            if (in->n) NEED(set(c[j], in->vr, (size_t)in->n, u, (size_t)in->total) == fmi3OK);
            NEED(step(c[j], (double)k * h, h, fmi3True, &ev, &te, &er, &last) == fmi3OK);
        }
    }
    for (j = 0; j < 2; j++)
        if (out->n) NEED(get(c[j], out->vr, (size_t)out->n, y[j], (size_t)out->total) == fmi3OK);
    {
        size_t n = 0;
        unsigned char *buf;
        NEED(ssz(c[0], st, &n) == fmi3OK);
        buf = (unsigned char *)malloc(n);
        NEED(buf && ser(c[0], st, buf, n) == fmi3OK);
        NEED(des(c[0], buf, n, &st2) == fmi3OK);
        free(buf);
        NEED(ss(c[0], st2) == fmi3OK);
    }
    for (k = steps / 2; k < steps; k++) {
        for (i = 0; i < in->total; i++) u[i] = input_value(scale[0], (int)k, i);
        if (in->n) NEED(set(c[0], in->vr, (size_t)in->n, u, (size_t)in->total) == fmi3OK);
        NEED(step(c[0], (double)k * h, h, fmi3True, &ev, &te, &er, &last) == fmi3OK);
    }
    if (out->n) NEED(get(c[0], out->vr, (size_t)out->n, y2, (size_t)out->total) == fmi3OK);
    for (i = 0; i < out->total; i++)
        if (y2[i] != y[0][i]) { fprintf(stderr, "state restore differs (%s)\n", bin); return 3; }
    fs(c[0], &st); fs(c[0], &st2);
    for (j = 0; j < 2; j++) {
        printf("%s %c", bin, j ? 'b' : 'a');
        for (i = 0; i < out->total; i++) printf(" %a", y[j][i]);
        printf("\n");
        term(c[j]);
        freei(c[j]);
    }
    return 0;
}

int main(int argc, char **argv) {
    long steps;
    double h;
    int i, rc;
    if (argc < 3 || (argc - 3) % 5) {
        fprintf(stderr, "usage: %s STEPS H  VERSION BINARY TOKEN IN_VRS OUT_VRS ...\n", argv[0]);
        return 1;
    }
    steps = atol(argv[1]);
    h = atof(argv[2]);
    for (i = 3; i < argc; i += 5) {
        vlist in, out;
        parse(argv[i + 3], &in);
        parse(argv[i + 4], &out);
        rc = atoi(argv[i]) == 3 ? run3(argv[i + 1], argv[i + 2], &in, &out, steps, h)
                                : run2(argv[i + 1], argv[i + 2], &in, &out, steps, h);
        if (rc) return rc;
    }
#ifndef _WIN32
    {
        FILE *f = fopen("/proc/self/maps", "r");
        char line[4096];
        if (!f) return 5;
        while (fgets(line, sizeof line, f))
            if (strstr(line, "libpython")) { fprintf(stderr, "libpython mapped: %s", line); return 4; }
        fclose(f);
        printf("no libpython mapped\n");
    }
#endif
    return 0;
}

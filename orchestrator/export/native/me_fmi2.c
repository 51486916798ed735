/* FMI 2.0 Model Exchange plumbing of the mdof ME runtime (me_lti.h): a continuous linear
 * system, no events (no indicators, no time events; CompletedIntegratorStep not needed).
 * State machine: FMI 2.0.4 section 3.2.3; a call it does not allow returns fmi2Error. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "me_lti.h"

enum { S_INSTANTIATED = 1, S_INIT = 2, S_EVENT = 4, S_CONT = 8, S_TERMINATED = 16, S_ERROR = 32 };

typedef struct {
    int state;
    me_model m;
    char *name;
    fmi2CallbackFunctions cb;
} inst;

static fmi2Status fail(inst *c, const char *fn, const char *why) {
    if (c->cb.logger)
        c->cb.logger(c->cb.componentEnvironment, c->name, fmi2Error, "logStatusError", "%s: %s", fn,
                     why);
    c->state = S_ERROR;
    return fmi2Error;
}

#define CHECK(FN, ALLOWED)                                                   \
    inst *c = (inst *)comp;                                                  \
    if (!c) return fmi2Error;                                                \
    if (!(c->state & (ALLOWED))) return fail(c, FN, "not allowed in this state");

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String resources,
                              const fmi2CallbackFunctions *cb, fmi2Boolean visible,
                              fmi2Boolean loggingOn) {
    inst *c;
    size_t n;
    (void)resources;
    (void)visible;
    (void)loggingOn;
    if (!cb || !name) return NULL;
    if (type != fmi2ModelExchange || !guid || strcmp(guid, ME_GUID) != 0) {
        if (cb->logger)
            cb->logger(cb->componentEnvironment, name, fmi2Error, "logStatusError",
                       type != fmi2ModelExchange ? "%s offers Model Exchange only"
                                                 : "%s: wrong GUID", ME_IDENTIFIER);
        return NULL;
    }
    c = (inst *)calloc(1, sizeof(inst));
    if (!c) return NULL;
    n = strlen(name) + 1;
    c->name = (char *)malloc(n);
    if (!c->name) {
        free(c);
        return NULL;
    }
    memcpy(c->name, name, n);
    c->cb = *cb;
    me_defaults(&c->m);
    c->state = S_INSTANTIATED;
    return c;
}

void fmi2FreeInstance(fmi2Component comp) {
    inst *c = (inst *)comp;
    if (!c) return;
    free(c->name);
    free(c);
}

fmi2Status fmi2SetDebugLogging(fmi2Component comp, fmi2Boolean on, size_t n, const fmi2String cats[]) {
    CHECK("fmi2SetDebugLogging", ~0)
    (void)on;
    (void)n;
    (void)cats;
    return fmi2OK;
}

fmi2Status fmi2SetupExperiment(fmi2Component comp, fmi2Boolean tolDefined, fmi2Real tol,
                               fmi2Real start, fmi2Boolean stopDefined, fmi2Real stop) {
    CHECK("fmi2SetupExperiment", S_INSTANTIATED)
    (void)tolDefined;
    (void)tol;
    (void)stopDefined;
    (void)stop;
    c->m.time = start;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component comp) {
    CHECK("fmi2EnterInitializationMode", S_INSTANTIATED)
    c->state = S_INIT;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component comp) {
    CHECK("fmi2ExitInitializationMode", S_INIT)
    c->state = S_EVENT;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component comp) {
    CHECK("fmi2Terminate", S_EVENT | S_CONT)
    c->state = S_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component comp) {
    CHECK("fmi2Reset", ~0)
    me_defaults(&c->m);
    c->state = S_INSTANTIATED;
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t n, fmi2Real v[]) {
    size_t i;
    CHECK("fmi2GetReal", S_INIT | S_EVENT | S_CONT | S_TERMINATED | S_ERROR)
    for (i = 0; i < n; i++) {
        if (!me_kind(vr[i])) return fail(c, "fmi2GetReal", "unknown value reference");
        v[i] = c->m.r[vr[i]];
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t n, const fmi2Real v[]) {
    size_t i;
    CHECK("fmi2SetReal", S_INSTANTIATED | S_INIT | S_EVENT | S_CONT)
    for (i = 0; i < n; i++) {
        int k = me_kind(vr[i]);
        if (k == 0 || k == 3 || (k == 1 && c->state != S_INSTANTIATED && c->state != S_INIT))
            return fail(c, "fmi2SetReal", "the variable cannot be set (in this state)");
    }
    for (i = 0; i < n; i++) c->m.r[vr[i]] = v[i];
    me_update(&c->m);
    return fmi2OK;
}

#define NO_VARIABLES(FN, T, CONST)                                                               \
    fmi2Status FN(fmi2Component comp, const fmi2ValueReference vr[], size_t n, CONST T v[]) {    \
        CHECK(#FN, ~0)                                                                           \
        (void)vr;                                                                                \
        (void)v;                                                                                 \
        return n ? fail(c, #FN, "no such variable") : fmi2OK;                                    \
    }
NO_VARIABLES(fmi2GetInteger, fmi2Integer, )
NO_VARIABLES(fmi2GetBoolean, fmi2Boolean, )
NO_VARIABLES(fmi2GetString, fmi2String, )
NO_VARIABLES(fmi2SetInteger, fmi2Integer, const)
NO_VARIABLES(fmi2SetBoolean, fmi2Boolean, const)
NO_VARIABLES(fmi2SetString, fmi2String, const)

static fmi2Status unsupported(fmi2Component comp, const char *fn) {
    inst *c = (inst *)comp;
    if (!c) return fmi2Error;
    return fail(c, fn, "not supported by this FMU");
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s) {
    (void)s;
    return unsupported(c, "fmi2GetFMUstate");
}
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s) {
    (void)s;
    return unsupported(c, "fmi2SetFMUstate");
}
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s) {
    (void)s;
    return unsupported(c, "fmi2FreeFMUstate");
}
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *n) {
    (void)s;
    (void)n;
    return unsupported(c, "fmi2SerializedFMUstateSize");
}
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n) {
    (void)s;
    (void)b;
    (void)n;
    return unsupported(c, "fmi2SerializeFMUstate");
}
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate *s) {
    (void)b;
    (void)n;
    (void)s;
    return unsupported(c, "fmi2DeSerializeFMUstate");
}
fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                        const fmi2ValueReference z[], size_t nz, const fmi2Real du[],
                                        fmi2Real dz[]) {
    (void)u;
    (void)nu;
    (void)z;
    (void)nz;
    (void)du;
    (void)dz;
    return unsupported(c, "fmi2GetDirectionalDerivative");
}

/* ---- Model Exchange ---- */
fmi2Status fmi2EnterEventMode(fmi2Component comp) {
    CHECK("fmi2EnterEventMode", S_EVENT | S_CONT)
    c->state = S_EVENT;
    return fmi2OK;
}

fmi2Status fmi2NewDiscreteStates(fmi2Component comp, fmi2EventInfo *info) {
    CHECK("fmi2NewDiscreteStates", S_EVENT)
    if (!info) return fail(c, "fmi2NewDiscreteStates", "NULL argument");
    memset(info, 0, sizeof(*info)); /* a continuous system: nothing discrete, no time event */
    return fmi2OK;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component comp) {
    CHECK("fmi2EnterContinuousTimeMode", S_EVENT)
    c->state = S_CONT;
    return fmi2OK;
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component comp, fmi2Boolean noSetPrior,
                                       fmi2Boolean *enterEventMode, fmi2Boolean *terminate) {
    CHECK("fmi2CompletedIntegratorStep", S_CONT)
    (void)noSetPrior;
    if (!enterEventMode || !terminate) return fail(c, "fmi2CompletedIntegratorStep", "NULL argument");
    *enterEventMode = fmi2False;
    *terminate = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2SetTime(fmi2Component comp, fmi2Real time) {
    CHECK("fmi2SetTime", S_EVENT | S_CONT)
    c->m.time = time;
    return fmi2OK;
}

fmi2Status fmi2SetContinuousStates(fmi2Component comp, const fmi2Real x[], size_t nx) {
    CHECK("fmi2SetContinuousStates", S_CONT)
    if (nx != ME_NX || (nx && !x)) return fail(c, "fmi2SetContinuousStates", "wrong nx");
    if (nx) memcpy(c->m.r + ME_X, x, nx * sizeof(double));
    me_update(&c->m);
    return fmi2OK;
}

fmi2Status fmi2GetDerivatives(fmi2Component comp, fmi2Real dx[], size_t nx) {
    CHECK("fmi2GetDerivatives", S_INIT | S_EVENT | S_CONT | S_TERMINATED | S_ERROR)
    if (nx != ME_NX || (nx && !dx)) return fail(c, "fmi2GetDerivatives", "wrong nx");
    if (nx) memcpy(dx, c->m.r + ME_DX, nx * sizeof(double));
    return fmi2OK;
}

fmi2Status fmi2GetEventIndicators(fmi2Component comp, fmi2Real z[], size_t ni) {
    CHECK("fmi2GetEventIndicators", S_INIT | S_EVENT | S_CONT | S_TERMINATED | S_ERROR)
    (void)z;
    return ni ? fail(c, "fmi2GetEventIndicators", "no event indicators") : fmi2OK;
}

fmi2Status fmi2GetContinuousStates(fmi2Component comp, fmi2Real x[], size_t nx) {
    CHECK("fmi2GetContinuousStates", S_INIT | S_EVENT | S_CONT | S_TERMINATED | S_ERROR)
    if (nx != ME_NX || (nx && !x)) return fail(c, "fmi2GetContinuousStates", "wrong nx");
    if (nx) memcpy(x, c->m.r + ME_X, nx * sizeof(double));
    return fmi2OK;
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component comp, fmi2Real x[], size_t nx) {
    size_t i;
    CHECK("fmi2GetNominalsOfContinuousStates", ~0)
    if (nx != ME_NX || (nx && !x)) return fail(c, "fmi2GetNominalsOfContinuousStates", "wrong nx");
    for (i = 0; i < nx; i++) x[i] = ME_NOMINAL[i];
    return fmi2OK;
}

/* ---- Co-Simulation: not offered ---- */
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                       const fmi2Integer o[], const fmi2Real v[]) {
    (void)vr;
    (void)n;
    (void)o;
    (void)v;
    return unsupported(c, "fmi2SetRealInputDerivatives");
}
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                        const fmi2Integer o[], fmi2Real v[]) {
    (void)vr;
    (void)n;
    (void)o;
    (void)v;
    return unsupported(c, "fmi2GetRealOutputDerivatives");
}
fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetPrior) {
    (void)t;
    (void)h;
    (void)noSetPrior;
    return unsupported(c, "fmi2DoStep");
}
fmi2Status fmi2CancelStep(fmi2Component c) { return unsupported(c, "fmi2CancelStep"); }
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *v) {
    (void)s;
    (void)v;
    return unsupported(c, "fmi2GetStatus");
}
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *v) {
    (void)s;
    (void)v;
    return unsupported(c, "fmi2GetRealStatus");
}
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *v) {
    (void)s;
    (void)v;
    return unsupported(c, "fmi2GetIntegerStatus");
}
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *v) {
    (void)s;
    (void)v;
    return unsupported(c, "fmi2GetBooleanStatus");
}
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *v) {
    (void)s;
    (void)v;
    return unsupported(c, "fmi2GetStringStatus");
}

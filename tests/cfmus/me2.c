/* The FMI 2.0 Model Exchange test FMUs (LinearOde2, Ball2, Stair2, Feedthrough2), see README.md.
 *
 * Compile-time definitions (passed by build.py):
 *   MODEL_GUID   the guid of modelDescription.xml (string literal)
 *   MODEL_*      which model of me_models.h
 *
 * State machine: FMI 2.0.4 standard, section 3.2.3 "State Machine of Calling Sequence" (the
 * Model Exchange table of allowed calls per state and its footnotes on which variables
 * fmi2SetXXX may set), with section 2.1.3 "Status Returned by Functions" (after fmi2Error only
 * fmi2GetXXX, fmi2Reset, fmi2FreeInstance and the FMU-state functions; after fmi2Fatal no call
 * at all). A call the table does not allow in the current state returns fmi2Error, is written
 * to the call log as "FORBIDDEN <function> <state>" and moves the instance to state Error.
 * fmi2ExitInitializationMode leads to Event Mode (3.2.3).
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "calllog.h"
#include "me_models.h"

#ifndef MODEL_GUID
#error MODEL_GUID must be defined
#endif

typedef enum {
    S_INSTANTIATED = 1 << 0,
    S_INIT = 1 << 1,
    S_EVENT = 1 << 2,
    S_CONT = 1 << 3,
    S_TERMINATED = 1 << 4,
    S_ERROR = 1 << 5,
    S_FATAL = 1 << 6
} State;

/* The Model Exchange columns of the table in section 3.2.3. */
#define M_ALIVE (S_INSTANTIATED | S_INIT | S_EVENT | S_CONT | S_TERMINATED | S_ERROR)
#define M_SETUP_EXPERIMENT S_INSTANTIATED
#define M_ENTER_INIT S_INSTANTIATED
#define M_EXIT_INIT S_INIT
#define M_TERMINATE (S_EVENT | S_CONT)
#define M_GET (S_INIT | S_EVENT | S_CONT | S_TERMINATED | S_ERROR)
#define M_SET_REAL (S_INSTANTIATED | S_INIT | S_EVENT | S_CONT)
#define M_SET_OTHER (S_INSTANTIATED | S_INIT | S_EVENT)
#define M_ENTER_EVENT (S_EVENT | S_CONT)
#define M_NEW_DISCRETE S_EVENT
#define M_ENTER_CONT S_EVENT
#define M_COMPLETED_STEP S_CONT
#define M_SET_TIME (S_EVENT | S_CONT)
#define M_SET_STATES S_CONT
#define M_NOMINALS (S_INSTANTIATED | S_EVENT | S_CONT | S_TERMINATED | S_ERROR)
#define M_NONE 0

typedef struct {
    State state;
    Model m;
    char *logfile;
    char *instance_name;
    const fmi2CallbackFunctions *cb;
    int logging_on;
    CallLog log;
} Instance;

static const char *state_name(State s) {
    switch (s) {
        case S_INSTANTIATED: return "Instantiated";
        case S_INIT: return "InitializationMode";
        case S_EVENT: return "EventMode";
        case S_CONT: return "ContinuousTimeMode";
        case S_TERMINATED: return "Terminated";
        case S_ERROR: return "Error";
        case S_FATAL: return "Fatal";
    }
    return "?";
}

static const char *status_name(fmi2Status s) {
    switch (s) {
        case fmi2OK: return "OK";
        case fmi2Warning: return "Warning";
        case fmi2Discard: return "Discard";
        case fmi2Error: return "Error";
        case fmi2Fatal: return "Fatal";
        case fmi2Pending: return "Pending";
    }
    return "?";
}

static void message(Instance *c, fmi2Status status, const char *text) {
    if (c->cb && c->cb->logger && (c->logging_on || status >= fmi2Discard))
        c->cb->logger(c->cb->componentEnvironment, c->instance_name, status,
                      status >= fmi2Error ? "logStatusError" : "logAll", "%s", text);
}

static fmi2Status finish(Instance *c, const char *fn, fmi2Status status, const char *extra) {
    if (status == fmi2Error) c->state = S_ERROR;
    if (status == fmi2Fatal) c->state = S_FATAL;
    if (extra && extra[0])
        calllog_line(&c->log, "%s %s %s", fn, status_name(status), extra);
    else
        calllog_line(&c->log, "%s %s", fn, status_name(status));
    return status;
}

static int forbidden(Instance *c, const char *fn, int allowed) {
    char text[256];
    if (c->state & allowed) return 0;
    calllog_line(&c->log, "FORBIDDEN %s %s", fn, state_name(c->state));
    snprintf(text, sizeof(text), "%s: not allowed in state %s", fn, state_name(c->state));
    message(c, fmi2Error, text);
    if (c->state != S_FATAL) c->state = S_ERROR;
    return 1;
}

#define BEGIN(NAME, ALLOWED)                              \
    Instance *c = (Instance *)comp;                       \
    if (!c) return fmi2Error;                             \
    if (forbidden(c, NAME, ALLOWED)) return fmi2Error;

/* Footnotes of the table in section 3.2.3: which variables fmi2SetXXX may set per state. */
static int settable(const Instance *c, Kind kind) {
    switch (c->state) {
        case S_INSTANTIATED: case S_INIT: return kind == K_PARAMETER || kind == K_INPUT || kind == K_INPUT_D;
        case S_EVENT: return kind == K_INPUT || kind == K_INPUT_D;
        case S_CONT: return kind == K_INPUT;
        default: return 0;
    }
}

/* ---- functions without instance ---- */
const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

/* ---- creation and destruction ---- */
fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    Instance *c;
    const char *name = instanceName ? instanceName : "?";
    fmi2CallbackLogger logger = functions ? functions->logger : NULL;
    void *env = functions ? functions->componentEnvironment : NULL;
    (void)fmuResourceLocation;
    (void)visible;
    if (fmuType != fmi2ModelExchange) {
        if (logger) logger(env, name, fmi2Error, "logStatusError", "only Model Exchange is supported");
        return NULL;
    }
    if (!fmuGUID || strcmp(fmuGUID, MODEL_GUID) != 0) {
        if (logger) logger(env, name, fmi2Error, "logStatusError", "wrong GUID %s, expected %s",
                           fmuGUID ? fmuGUID : "(null)", MODEL_GUID);
        return NULL;
    }
    c = (Instance *)calloc(1, sizeof(Instance));
    if (!c) return NULL;
    c->instance_name = cfmu_strdup(name);
    c->logfile = cfmu_strdup("");
    c->cb = functions;
    c->logging_on = loggingOn;
    calllog_init(&c->log);
    model_defaults(&c->m);
    model_initial(&c->m);
    c->state = S_INSTANTIATED;
    calllog_line(&c->log, "fmi2Instantiate");
    return c;
}

void fmi2FreeInstance(fmi2Component comp) {
    Instance *c = (Instance *)comp;
    if (!c) return;
    if (!forbidden(c, "fmi2FreeInstance", M_ALIVE)) calllog_line(&c->log, "fmi2FreeInstance");
    calllog_close(&c->log);
    free(c->logfile);
    free(c->instance_name);
    free(c);
}

fmi2Status fmi2SetDebugLogging(fmi2Component comp, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    BEGIN("fmi2SetDebugLogging", M_ALIVE)
    (void)nCategories;
    (void)categories;
    c->logging_on = loggingOn;
    return finish(c, "fmi2SetDebugLogging", fmi2OK, NULL);
}

fmi2Status fmi2SetupExperiment(fmi2Component comp, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    char extra[96];
    BEGIN("fmi2SetupExperiment", M_SETUP_EXPERIMENT)
    (void)toleranceDefined;
    (void)tolerance;
    (void)stopTimeDefined;
    (void)stopTime;
    c->m.time = startTime;
    snprintf(extra, sizeof(extra), "start=%.17g", startTime);
    return finish(c, "fmi2SetupExperiment", fmi2OK, extra);
}

fmi2Status fmi2EnterInitializationMode(fmi2Component comp) {
    BEGIN("fmi2EnterInitializationMode", M_ENTER_INIT)
    c->state = S_INIT;
    model_initial(&c->m);
    return finish(c, "fmi2EnterInitializationMode", fmi2OK, NULL);
}

fmi2Status fmi2ExitInitializationMode(fmi2Component comp) {
    BEGIN("fmi2ExitInitializationMode", M_EXIT_INIT)
    c->state = S_EVENT;
    finish(c, "fmi2ExitInitializationMode", fmi2OK, NULL);
    calllog_stop_buffering(&c->log);
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component comp) {
    BEGIN("fmi2Terminate", M_TERMINATE)
    c->state = S_TERMINATED;
    return finish(c, "fmi2Terminate", fmi2OK, NULL);
}

fmi2Status fmi2Reset(fmi2Component comp) {
    BEGIN("fmi2Reset", M_ALIVE)
    model_defaults(&c->m); /* the call log goes on in the same file */
    model_initial(&c->m);
    c->state = S_INSTANTIATED;
    return finish(c, "fmi2Reset", fmi2OK, NULL);
}

/* ---- getters and setters ---- */
fmi2Status fmi2GetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    size_t i;
    char extra[512];
    BEGIN("fmi2GetReal", M_GET)
    calllog_vrs(extra, sizeof(extra), vr, nvr);
    for (i = 0; i < nvr; i++) {
        if (kind_of(vr[i]) == K_NONE) {
            message(c, fmi2Error, "fmi2GetReal: unknown value reference");
            return finish(c, "fmi2GetReal", fmi2Error, extra);
        }
        value[i] = c->m.r[vr[i]];
    }
    return finish(c, "fmi2GetReal", fmi2OK, extra);
}

fmi2Status fmi2GetInteger(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
    size_t i;
    BEGIN("fmi2GetInteger", M_GET)
    for (i = 0; i < nvr; i++) {
        if (vr[i] != VR_COUNT) return finish(c, "fmi2GetInteger", fmi2Error, "unknown value reference");
        value[i] = c->m.count;
    }
    return finish(c, "fmi2GetInteger", fmi2OK, "vr=50");
}

fmi2Status fmi2GetBoolean(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
    BEGIN("fmi2GetBoolean", M_GET)
    (void)vr;
    (void)value;
    return finish(c, "fmi2GetBoolean", nvr ? fmi2Error : fmi2OK, nvr ? "no Boolean variables" : NULL);
}

fmi2Status fmi2GetString(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
    size_t i;
    BEGIN("fmi2GetString", M_GET)
    for (i = 0; i < nvr; i++) {
        if (vr[i] != VR_LOGFILE) return finish(c, "fmi2GetString", fmi2Error, "unknown value reference");
        value[i] = c->logfile;
    }
    return finish(c, "fmi2GetString", fmi2OK, NULL);
}

fmi2Status fmi2SetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    size_t i;
    char extra[512];
    BEGIN("fmi2SetReal", M_SET_REAL)
    calllog_vrs(extra, sizeof(extra), vr, nvr);
    for (i = 0; i < nvr; i++) {
        Kind kind = kind_of(vr[i]);
        if (kind == K_NONE) {
            message(c, fmi2Error, "fmi2SetReal: unknown value reference");
            return finish(c, "fmi2SetReal", fmi2Error, extra);
        }
        if (!settable(c, kind)) {
            calllog_line(&c->log, "FORBIDDEN fmi2SetReal %s vr=%u", state_name(c->state), vr[i]);
            message(c, fmi2Error, "fmi2SetReal: variable may not be set in this state");
            c->state = S_ERROR;
            return fmi2Error;
        }
    }
    for (i = 0; i < nvr; i++) c->m.r[vr[i]] = value[i];
    if (c->state == S_INIT || c->state == S_INSTANTIATED) model_initial(&c->m);
    else model_update(&c->m);
    return finish(c, "fmi2SetReal", fmi2OK, extra);
}

fmi2Status fmi2SetInteger(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]) {
    BEGIN("fmi2SetInteger", M_SET_OTHER)
    (void)vr;
    (void)value;
    return finish(c, "fmi2SetInteger", nvr ? fmi2Error : fmi2OK, nvr ? "no Integer parameters or inputs" : NULL);
}

fmi2Status fmi2SetBoolean(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[]) {
    BEGIN("fmi2SetBoolean", M_SET_OTHER)
    (void)vr;
    (void)value;
    return finish(c, "fmi2SetBoolean", nvr ? fmi2Error : fmi2OK, nvr ? "no Boolean variables" : NULL);
}

fmi2Status fmi2SetString(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
    size_t i;
    BEGIN("fmi2SetString", M_SET_OTHER)
    for (i = 0; i < nvr; i++) {
        if (vr[i] != VR_LOGFILE) return finish(c, "fmi2SetString", fmi2Error, "unknown value reference");
        if (c->state != S_INSTANTIATED && c->state != S_INIT) {
            calllog_line(&c->log, "FORBIDDEN fmi2SetString %s vr=%u", state_name(c->state), vr[i]);
            c->state = S_ERROR;
            return fmi2Error;
        }
        free(c->logfile);
        c->logfile = cfmu_strdup(value[i]);
        calllog_open(&c->log, c->logfile);
    }
    return finish(c, "fmi2SetString", fmi2OK, NULL);
}

/* ---- what this FMU does not support ---- */
static fmi2Status unsupported(fmi2Component comp, const char *fn, int allowed) {
    char text[160];
    BEGIN(fn, allowed)
    snprintf(text, sizeof(text), "%s is not supported by this FMU", fn);
    message(c, fmi2Error, text);
    return finish(c, fn, fmi2Error, "unsupported");
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s) {
    (void)s;
    return unsupported(c, "fmi2GetFMUstate", M_ALIVE);
}
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s) {
    (void)s;
    return unsupported(c, "fmi2SetFMUstate", M_ALIVE);
}
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s) {
    (void)s;
    return unsupported(c, "fmi2FreeFMUstate", M_ALIVE);
}
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *n) {
    (void)s;
    (void)n;
    return unsupported(c, "fmi2SerializedFMUstateSize", M_ALIVE);
}
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n) {
    (void)s;
    (void)b;
    (void)n;
    return unsupported(c, "fmi2SerializeFMUstate", M_ALIVE);
}
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate *s) {
    (void)b;
    (void)n;
    (void)s;
    return unsupported(c, "fmi2DeSerializeFMUstate", M_ALIVE);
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
    return unsupported(c, "fmi2GetDirectionalDerivative", M_GET);
}

/* Co-Simulation functions: this is a Model Exchange FMU, so none is allowed in any state. */
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    (void)vr;
    (void)nvr;
    (void)order;
    (void)value;
    return unsupported(c, "fmi2SetRealInputDerivatives", M_NONE);
}
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
    (void)vr;
    (void)nvr;
    (void)order;
    (void)value;
    return unsupported(c, "fmi2GetRealOutputDerivatives", M_NONE);
}
fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetPrior) {
    (void)t;
    (void)h;
    (void)noSetPrior;
    return unsupported(c, "fmi2DoStep", M_NONE);
}
fmi2Status fmi2CancelStep(fmi2Component c) { return unsupported(c, "fmi2CancelStep", M_NONE); }
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *v) {
    (void)s;
    (void)v;
    return unsupported(c, "fmi2GetStatus", M_NONE);
}
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *v) {
    (void)s;
    (void)v;
    return unsupported(c, "fmi2GetRealStatus", M_NONE);
}
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *v) {
    (void)s;
    (void)v;
    return unsupported(c, "fmi2GetIntegerStatus", M_NONE);
}
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *v) {
    (void)s;
    (void)v;
    return unsupported(c, "fmi2GetBooleanStatus", M_NONE);
}
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *v) {
    (void)s;
    (void)v;
    return unsupported(c, "fmi2GetStringStatus", M_NONE);
}

/* ---- Model Exchange ---- */
fmi2Status fmi2EnterEventMode(fmi2Component comp) {
    BEGIN("fmi2EnterEventMode", M_ENTER_EVENT)
    c->state = S_EVENT;
    return finish(c, "fmi2EnterEventMode", fmi2OK, NULL);
}

fmi2Status fmi2NewDiscreteStates(fmi2Component comp, fmi2EventInfo *info) {
    EventResult ev;
    char extra[128];
    BEGIN("fmi2NewDiscreteStates", M_NEW_DISCRETE)
    if (!info) return finish(c, "fmi2NewDiscreteStates", fmi2Error, "NULL argument");
    model_event(&c->m, &ev);
    info->newDiscreteStatesNeeded = ev.more ? fmi2True : fmi2False;
    info->terminateSimulation = ev.terminate ? fmi2True : fmi2False;
    info->nominalsOfContinuousStatesChanged = fmi2False;
    info->valuesOfContinuousStatesChanged = ev.states_changed ? fmi2True : fmi2False;
    info->nextEventTimeDefined = c->m.next_event_defined ? fmi2True : fmi2False;
    info->nextEventTime = c->m.next_event;
    snprintf(extra, sizeof(extra), "t=%.17g more=%d terminate=%d", c->m.time, ev.more, ev.terminate);
    return finish(c, "fmi2NewDiscreteStates", fmi2OK, extra);
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component comp) {
    BEGIN("fmi2EnterContinuousTimeMode", M_ENTER_CONT)
    c->state = S_CONT;
    return finish(c, "fmi2EnterContinuousTimeMode", fmi2OK, NULL);
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component comp, fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode, fmi2Boolean *terminateSimulation) {
    BEGIN("fmi2CompletedIntegratorStep", M_COMPLETED_STEP)
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!enterEventMode || !terminateSimulation)
        return finish(c, "fmi2CompletedIntegratorStep", fmi2Error, "NULL argument");
    {
        int enter, terminate;
        char extra[96];
        model_completed(&c->m, &enter, &terminate);
        *enterEventMode = enter ? fmi2True : fmi2False;
        *terminateSimulation = terminate ? fmi2True : fmi2False;
        snprintf(extra, sizeof(extra), "t=%.17g enter=%d terminate=%d", c->m.time, enter, terminate);
        return finish(c, "fmi2CompletedIntegratorStep", fmi2OK, extra);
    }
}

fmi2Status fmi2SetTime(fmi2Component comp, fmi2Real time) {
    BEGIN("fmi2SetTime", M_SET_TIME)
    c->m.time = time;
    model_update(&c->m);
    return finish(c, "fmi2SetTime", fmi2OK, NULL);
}

fmi2Status fmi2SetContinuousStates(fmi2Component comp, const fmi2Real x[], size_t nx) {
    size_t i;
    BEGIN("fmi2SetContinuousStates", M_SET_STATES)
    if (nx != NX || !x) return finish(c, "fmi2SetContinuousStates", fmi2Error, "wrong nx");
    for (i = 0; i < nx; i++) c->m.r[STATE_VR[i]] = x[i];
    model_update(&c->m);
    return finish(c, "fmi2SetContinuousStates", fmi2OK, NULL);
}

fmi2Status fmi2GetDerivatives(fmi2Component comp, fmi2Real dx[], size_t nx) {
    size_t i;
    BEGIN("fmi2GetDerivatives", M_GET)
    if (nx != NX || !dx) return finish(c, "fmi2GetDerivatives", fmi2Error, "wrong nx");
    for (i = 0; i < nx; i++) dx[i] = c->m.r[DERIVATIVE_VR[i]];
    return finish(c, "fmi2GetDerivatives", fmi2OK, NULL);
}

fmi2Status fmi2GetEventIndicators(fmi2Component comp, fmi2Real z[], size_t ni) {
    BEGIN("fmi2GetEventIndicators", M_GET)
    if (ni != NZ) return finish(c, "fmi2GetEventIndicators", fmi2Error, "wrong ni");
    model_indicators(&c->m, z);
    return finish(c, "fmi2GetEventIndicators", fmi2OK, NULL);
}

fmi2Status fmi2GetContinuousStates(fmi2Component comp, fmi2Real x[], size_t nx) {
    size_t i;
    BEGIN("fmi2GetContinuousStates", M_GET)
    if (nx != NX || !x) return finish(c, "fmi2GetContinuousStates", fmi2Error, "wrong nx");
    for (i = 0; i < nx; i++) x[i] = c->m.r[STATE_VR[i]];
    return finish(c, "fmi2GetContinuousStates", fmi2OK, NULL);
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component comp, fmi2Real x_nominal[], size_t nx) {
    size_t i;
    BEGIN("fmi2GetNominalsOfContinuousStates", M_NOMINALS)
    if (nx != NX || !x_nominal) return finish(c, "fmi2GetNominalsOfContinuousStates", fmi2Error, "wrong nx");
    for (i = 0; i < nx; i++) x_nominal[i] = NOMINAL[i];
    return finish(c, "fmi2GetNominalsOfContinuousStates", fmi2OK, NULL);
}

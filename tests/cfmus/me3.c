/* The FMI 3.0 Model Exchange test FMUs (LinearOde3, Ball3, Stair3, Feedthrough3), see README.md.
 *
 * Compile-time definitions (passed by build.py):
 *   MODEL_GUID   the instantiationToken of modelDescription.xml (string literal)
 *   MODEL_*      which model of me_models.h
 *
 * State machine: FMI 3.0 standard, section 2.3 "State Machine and Semantics" (common states;
 * 2.3.1: if a function returns fmi3Error the FMU enters Terminated, where only the getters,
 * fmi3SetDebugLogging, fmi3Reset, fmi3FreeInstance and the FMU-state functions may follow;
 * after fmi3Fatal nothing) and section 3.2 "State Machine for Model Exchange":
 * fmi3ExitInitializationMode leads to Event Mode; fmi3UpdateDiscreteStates and
 * fmi3EnterContinuousTimeMode only in Event Mode; fmi3EnterEventMode, fmi3SetTime,
 * fmi3SetContinuousStates and fmi3CompletedIntegratorStep only in Continuous-Time Mode; in
 * Continuous-Time Mode only continuous inputs may be set, in Event Mode inputs of any
 * variability. A call not allowed in the current state returns fmi3Error and is written to the
 * call log as "FORBIDDEN <function> <state>".
 */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"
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
    S_FATAL = 1 << 5
} State;

#define M_ALIVE (S_INSTANTIATED | S_INIT | S_EVENT | S_CONT | S_TERMINATED)
#define M_GET (S_INSTANTIATED | S_INIT | S_EVENT | S_CONT | S_TERMINATED)
#define M_SET (S_INSTANTIATED | S_INIT | S_EVENT | S_CONT)
#define M_TERMINATE (S_EVENT | S_CONT)
#define M_MODEL_GET (S_INIT | S_EVENT | S_CONT | S_TERMINATED)
#define M_NOMINALS (S_INSTANTIATED | S_EVENT | S_CONT | S_TERMINATED)
#define M_NONE 0

typedef struct {
    State state;
    int errored;
    Model m;
    char *logfile;
    char *instance_name;
    fmi3InstanceEnvironment env;
    fmi3LogMessageCallback log_message;
    int logging_on;
    CallLog log;
} Instance;

static const char *state_name(const Instance *c) {
    switch (c->state) {
        case S_INSTANTIATED: return "Instantiated";
        case S_INIT: return "InitializationMode";
        case S_EVENT: return "EventMode";
        case S_CONT: return "ContinuousTimeMode";
        case S_TERMINATED: return c->errored ? "Terminated(Error)" : "Terminated";
        case S_FATAL: return "Fatal";
    }
    return "?";
}

static const char *status_name(fmi3Status s) {
    switch (s) {
        case fmi3OK: return "OK";
        case fmi3Warning: return "Warning";
        case fmi3Discard: return "Discard";
        case fmi3Error: return "Error";
        case fmi3Fatal: return "Fatal";
    }
    return "?";
}

static void message(Instance *c, fmi3Status status, const char *text) {
    if (c->log_message && (c->logging_on || status >= fmi3Discard))
        c->log_message(c->env, status, status >= fmi3Error ? "logStatusError" : "logEvents", text);
}

static void to_error(Instance *c) {
    if (c->state == S_FATAL) return;
    c->state = S_TERMINATED;
    c->errored = 1;
}

static fmi3Status finish(Instance *c, const char *fn, fmi3Status status, const char *extra) {
    if (status == fmi3Error) to_error(c);
    if (status == fmi3Fatal) c->state = S_FATAL;
    if (extra && extra[0])
        calllog_line(&c->log, "%s %s %s", fn, status_name(status), extra);
    else
        calllog_line(&c->log, "%s %s", fn, status_name(status));
    return status;
}

static int forbidden(Instance *c, const char *fn, int allowed) {
    char text[256];
    if (c->state & allowed) return 0;
    calllog_line(&c->log, "FORBIDDEN %s %s", fn, state_name(c));
    snprintf(text, sizeof(text), "%s: not allowed in state %s", fn, state_name(c));
    message(c, fmi3Error, text);
    to_error(c);
    return 1;
}

#define BEGIN(NAME, ALLOWED)                              \
    Instance *c = (Instance *)instance;                   \
    if (!c) return fmi3Error;                             \
    if (forbidden(c, NAME, ALLOWED)) return fmi3Error;

static int settable(const Instance *c, Kind kind) {
    switch (c->state) {
        case S_INSTANTIATED: case S_INIT: return kind == K_PARAMETER || kind == K_INPUT || kind == K_INPUT_D;
        case S_EVENT: return kind == K_INPUT || kind == K_INPUT_D;
        case S_CONT: return kind == K_INPUT;
        default: return 0;
    }
}

static fmi3Status unsupported(fmi3Instance instance, const char *fn, int allowed) {
    char text[160];
    BEGIN(fn, allowed)
    snprintf(text, sizeof(text), "%s is not supported by this FMU", fn);
    message(c, fmi3Error, text);
    return finish(c, fn, fmi3Error, "unsupported");
}

/* ---- creation and destruction ---- */
const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible,
                                          fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage) {
    Instance *c;
    (void)resourcePath;
    (void)visible;
    if (!instantiationToken || strcmp(instantiationToken, MODEL_GUID) != 0) {
        if (logMessage) logMessage(instanceEnvironment, fmi3Error, "logStatusError", "wrong instantiationToken");
        return NULL;
    }
    c = (Instance *)calloc(1, sizeof(Instance));
    if (!c) return NULL;
    c->instance_name = cfmu_strdup(instanceName ? instanceName : "?");
    c->logfile = cfmu_strdup("");
    c->env = instanceEnvironment;
    c->log_message = logMessage;
    c->logging_on = loggingOn;
    calllog_init(&c->log);
    model_defaults(&c->m);
    model_initial(&c->m);
    c->state = S_INSTANTIATED;
    calllog_line(&c->log, "fmi3InstantiateModelExchange");
    return c;
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                         fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment,
                                         fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate) {
    (void)instanceName;
    (void)instantiationToken;
    (void)resourcePath;
    (void)visible;
    (void)loggingOn;
    (void)eventModeUsed;
    (void)earlyReturnAllowed;
    (void)requiredIntermediateVariables;
    (void)nRequiredIntermediateVariables;
    (void)intermediateUpdate;
    if (logMessage) logMessage(instanceEnvironment, fmi3Error, "logStatusError", "only Model Exchange is supported");
    return NULL;
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName, fmi3String instantiationToken,
                                               fmi3String resourcePath, fmi3Boolean visible,
                                               fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
                                               fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
                                               fmi3LockPreemptionCallback lockPreemption,
                                               fmi3UnlockPreemptionCallback unlockPreemption) {
    (void)instanceName;
    (void)instantiationToken;
    (void)resourcePath;
    (void)visible;
    (void)loggingOn;
    (void)clockUpdate;
    (void)lockPreemption;
    (void)unlockPreemption;
    if (logMessage) logMessage(instanceEnvironment, fmi3Error, "logStatusError", "only Model Exchange is supported");
    return NULL;
}

void fmi3FreeInstance(fmi3Instance instance) {
    Instance *c = (Instance *)instance;
    if (!c) return;
    if (!forbidden(c, "fmi3FreeInstance", M_ALIVE)) calllog_line(&c->log, "fmi3FreeInstance");
    calllog_close(&c->log);
    free(c->logfile);
    free(c->instance_name);
    free(c);
}

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[]) {
    BEGIN("fmi3SetDebugLogging", M_ALIVE)
    (void)nCategories;
    (void)categories;
    c->logging_on = loggingOn;
    return finish(c, "fmi3SetDebugLogging", fmi3OK, NULL);
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined,
                                       fmi3Float64 tolerance, fmi3Float64 startTime,
                                       fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    char extra[96];
    BEGIN("fmi3EnterInitializationMode", S_INSTANTIATED)
    (void)toleranceDefined;
    (void)tolerance;
    (void)stopTimeDefined;
    (void)stopTime;
    c->m.time = startTime;
    c->state = S_INIT;
    model_initial(&c->m);
    snprintf(extra, sizeof(extra), "start=%.17g", startTime);
    return finish(c, "fmi3EnterInitializationMode", fmi3OK, extra);
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {
    BEGIN("fmi3ExitInitializationMode", S_INIT)
    c->state = S_EVENT;
    finish(c, "fmi3ExitInitializationMode", fmi3OK, NULL);
    calllog_stop_buffering(&c->log);
    return fmi3OK;
}

fmi3Status fmi3EnterEventMode(fmi3Instance instance) {
    BEGIN("fmi3EnterEventMode", S_CONT)
    c->state = S_EVENT;
    return finish(c, "fmi3EnterEventMode", fmi3OK, NULL);
}

fmi3Status fmi3Terminate(fmi3Instance instance) {
    BEGIN("fmi3Terminate", M_TERMINATE)
    c->state = S_TERMINATED;
    return finish(c, "fmi3Terminate", fmi3OK, NULL);
}

fmi3Status fmi3Reset(fmi3Instance instance) {
    BEGIN("fmi3Reset", M_ALIVE)
    model_defaults(&c->m);
    model_initial(&c->m);
    c->errored = 0;
    c->state = S_INSTANTIATED;
    return finish(c, "fmi3Reset", fmi3OK, NULL);
}

/* ---- getters and setters ---- */
fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          fmi3Float64 values[], size_t nValues) {
    size_t i;
    char extra[512];
    BEGIN("fmi3GetFloat64", M_GET)
    calllog_vrs(extra, sizeof(extra), vr, nvr);
    if (nValues != nvr) return finish(c, "fmi3GetFloat64", fmi3Error, "nValues != nValueReferences");
    for (i = 0; i < nvr; i++) {
        if (vr[i] == 0) { /* the independent variable */
            values[i] = c->m.time;
            continue;
        }
        if (kind_of(vr[i]) == K_NONE) {
            message(c, fmi3Error, "fmi3GetFloat64: unknown value reference");
            return finish(c, "fmi3GetFloat64", fmi3Error, extra);
        }
        values[i] = c->m.r[vr[i]];
    }
    return finish(c, "fmi3GetFloat64", fmi3OK, extra);
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          const fmi3Float64 values[], size_t nValues) {
    size_t i;
    char extra[512];
    BEGIN("fmi3SetFloat64", M_SET)
    calllog_vrs(extra, sizeof(extra), vr, nvr);
    if (nValues != nvr) return finish(c, "fmi3SetFloat64", fmi3Error, "nValues != nValueReferences");
    for (i = 0; i < nvr; i++) {
        Kind kind = kind_of(vr[i]);
        if (kind == K_NONE) {
            message(c, fmi3Error, "fmi3SetFloat64: unknown value reference");
            return finish(c, "fmi3SetFloat64", fmi3Error, extra);
        }
        if (!settable(c, kind)) {
            calllog_line(&c->log, "FORBIDDEN fmi3SetFloat64 %s vr=%u", state_name(c), vr[i]);
            message(c, fmi3Error, "fmi3SetFloat64: variable may not be set in this state");
            to_error(c);
            return fmi3Error;
        }
    }
    for (i = 0; i < nvr; i++) c->m.r[vr[i]] = values[i];
    if (c->state == S_INIT || c->state == S_INSTANTIATED) model_initial(&c->m);
    else model_update(&c->m);
    return finish(c, "fmi3SetFloat64", fmi3OK, extra);
}

fmi3Status fmi3GetInt32(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                        fmi3Int32 values[], size_t nValues) {
    size_t i;
    BEGIN("fmi3GetInt32", M_GET)
    if (nValues != nvr) return finish(c, "fmi3GetInt32", fmi3Error, "nValues != nValueReferences");
    for (i = 0; i < nvr; i++) {
        if (vr[i] != VR_COUNT) return finish(c, "fmi3GetInt32", fmi3Error, "unknown value reference");
        values[i] = c->m.count;
    }
    return finish(c, "fmi3GetInt32", fmi3OK, "vr=50");
}

fmi3Status fmi3GetString(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                         fmi3String values[], size_t nValues) {
    size_t i;
    BEGIN("fmi3GetString", M_GET)
    (void)nValues;
    for (i = 0; i < nvr; i++) {
        if (vr[i] != VR_LOGFILE) return finish(c, "fmi3GetString", fmi3Error, "unknown value reference");
        values[i] = c->logfile;
    }
    return finish(c, "fmi3GetString", fmi3OK, NULL);
}

fmi3Status fmi3SetString(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                         const fmi3String values[], size_t nValues) {
    size_t i;
    BEGIN("fmi3SetString", M_SET)
    (void)nValues;
    for (i = 0; i < nvr; i++) {
        if (vr[i] != VR_LOGFILE) return finish(c, "fmi3SetString", fmi3Error, "unknown value reference");
        if (c->state != S_INSTANTIATED && c->state != S_INIT) {
            calllog_line(&c->log, "FORBIDDEN fmi3SetString %s vr=%u", state_name(c), vr[i]);
            to_error(c);
            return fmi3Error;
        }
        free(c->logfile);
        c->logfile = cfmu_strdup(values[i]);
        calllog_open(&c->log, c->logfile);
    }
    return finish(c, "fmi3SetString", fmi3OK, NULL);
}

/* Variable types this FMU has none of: any value reference is an error. */
#define NO_GET(T)                                                                              \
    fmi3Status fmi3Get##T(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,      \
                          fmi3##T values[], size_t nValues) {                                  \
        (void)vr;                                                                              \
        (void)values;                                                                          \
        (void)nValues;                                                                         \
        return nvr ? unsupported(instance, "fmi3Get" #T, M_GET) : fmi3OK;                      \
    }                                                                                          \
    fmi3Status fmi3Set##T(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,      \
                          const fmi3##T values[], size_t nValues) {                            \
        (void)vr;                                                                              \
        (void)values;                                                                          \
        (void)nValues;                                                                         \
        return nvr ? unsupported(instance, "fmi3Set" #T, M_SET) : fmi3OK;                      \
    }
NO_GET(Float32)
NO_GET(Int8)
NO_GET(UInt8)
NO_GET(Int16)
NO_GET(UInt16)
NO_GET(UInt32)
NO_GET(Int64)
NO_GET(UInt64)
NO_GET(Boolean)

fmi3Status fmi3SetInt32(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                        const fmi3Int32 values[], size_t nValues) {
    (void)vr;
    (void)values;
    (void)nValues;
    return nvr ? unsupported(instance, "fmi3SetInt32", M_SET) : fmi3OK;
}

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                         size_t valueSizes[], fmi3Binary values[], size_t nValues) {
    (void)vr;
    (void)valueSizes;
    (void)values;
    (void)nValues;
    return nvr ? unsupported(instance, "fmi3GetBinary", M_GET) : fmi3OK;
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                         const size_t valueSizes[], const fmi3Binary values[], size_t nValues) {
    (void)vr;
    (void)valueSizes;
    (void)values;
    (void)nValues;
    return nvr ? unsupported(instance, "fmi3SetBinary", M_SET) : fmi3OK;
}

fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Clock values[]) {
    (void)vr;
    (void)values;
    return nvr ? unsupported(instance, "fmi3GetClock", M_GET) : fmi3OK;
}

fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, const fmi3Clock values[]) {
    (void)vr;
    (void)values;
    return nvr ? unsupported(instance, "fmi3SetClock", M_SET) : fmi3OK;
}

/* ---- what this FMU does not support ---- */
fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance, fmi3ValueReference vr, size_t *n) {
    (void)vr;
    (void)n;
    return unsupported(instance, "fmi3GetNumberOfVariableDependencies", M_GET);
}
fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent,
                                       size_t elementIndicesOfDependent[], fmi3ValueReference independents[],
                                       size_t elementIndicesOfIndependents[],
                                       fmi3DependencyKind dependencyKinds[], size_t nDependencies) {
    (void)dependent;
    (void)elementIndicesOfDependent;
    (void)independents;
    (void)elementIndicesOfIndependents;
    (void)dependencyKinds;
    (void)nDependencies;
    return unsupported(instance, "fmi3GetVariableDependencies", M_GET);
}
fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *s) {
    (void)s;
    return unsupported(instance, "fmi3GetFMUState", M_ALIVE);
}
fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState s) {
    (void)s;
    return unsupported(instance, "fmi3SetFMUState", M_ALIVE);
}
fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *s) {
    (void)s;
    return unsupported(instance, "fmi3FreeFMUState", M_ALIVE);
}
fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState s, size_t *n) {
    (void)s;
    (void)n;
    return unsupported(instance, "fmi3SerializedFMUStateSize", M_ALIVE);
}
fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState s, fmi3Byte b[], size_t n) {
    (void)s;
    (void)b;
    (void)n;
    return unsupported(instance, "fmi3SerializeFMUState", M_ALIVE);
}
fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte b[], size_t n, fmi3FMUState *s) {
    (void)b;
    (void)n;
    (void)s;
    return unsupported(instance, "fmi3DeserializeFMUState", M_ALIVE);
}
fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[],
                                        size_t nUnknowns, const fmi3ValueReference knowns[], size_t nKnowns,
                                        const fmi3Float64 seed[], size_t nSeed, fmi3Float64 sensitivity[],
                                        size_t nSensitivity) {
    (void)unknowns;
    (void)nUnknowns;
    (void)knowns;
    (void)nKnowns;
    (void)seed;
    (void)nSeed;
    (void)sensitivity;
    (void)nSensitivity;
    return unsupported(instance, "fmi3GetDirectionalDerivative", M_MODEL_GET);
}
fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[],
                                    size_t nUnknowns, const fmi3ValueReference knowns[], size_t nKnowns,
                                    const fmi3Float64 seed[], size_t nSeed, fmi3Float64 sensitivity[],
                                    size_t nSensitivity) {
    (void)unknowns;
    (void)nUnknowns;
    (void)knowns;
    (void)nKnowns;
    (void)seed;
    (void)nSeed;
    (void)sensitivity;
    (void)nSensitivity;
    return unsupported(instance, "fmi3GetAdjointDerivative", M_MODEL_GET);
}
fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance) {
    return unsupported(instance, "fmi3EnterConfigurationMode", M_NONE);
}
fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance) {
    return unsupported(instance, "fmi3ExitConfigurationMode", M_NONE);
}
fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                  fmi3Float64 intervals[], fmi3IntervalQualifier qualifiers[]) {
    (void)vr;
    (void)nvr;
    (void)intervals;
    (void)qualifiers;
    return unsupported(instance, "fmi3GetIntervalDecimal", M_NONE);
}
fmi3Status fmi3GetIntervalFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                   fmi3UInt64 counters[], fmi3UInt64 resolutions[],
                                   fmi3IntervalQualifier qualifiers[]) {
    (void)vr;
    (void)nvr;
    (void)counters;
    (void)resolutions;
    (void)qualifiers;
    return unsupported(instance, "fmi3GetIntervalFraction", M_NONE);
}
fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                               fmi3Float64 shifts[]) {
    (void)vr;
    (void)nvr;
    (void)shifts;
    return unsupported(instance, "fmi3GetShiftDecimal", M_NONE);
}
fmi3Status fmi3GetShiftFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                fmi3UInt64 counters[], fmi3UInt64 resolutions[]) {
    (void)vr;
    (void)nvr;
    (void)counters;
    (void)resolutions;
    return unsupported(instance, "fmi3GetShiftFraction", M_NONE);
}
fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                  const fmi3Float64 intervals[]) {
    (void)vr;
    (void)nvr;
    (void)intervals;
    return unsupported(instance, "fmi3SetIntervalDecimal", M_NONE);
}
fmi3Status fmi3SetIntervalFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                   const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]) {
    (void)vr;
    (void)nvr;
    (void)counters;
    (void)resolutions;
    return unsupported(instance, "fmi3SetIntervalFraction", M_NONE);
}
fmi3Status fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                               const fmi3Float64 shifts[]) {
    (void)vr;
    (void)nvr;
    (void)shifts;
    return unsupported(instance, "fmi3SetShiftDecimal", M_NONE);
}
fmi3Status fmi3SetShiftFraction(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]) {
    (void)vr;
    (void)nvr;
    (void)counters;
    (void)resolutions;
    return unsupported(instance, "fmi3SetShiftFraction", M_NONE);
}
fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance) {
    return unsupported(instance, "fmi3EvaluateDiscreteStates", M_NONE);
}
/* Co-Simulation and Scheduled Execution: none is allowed for a Model Exchange instance. */
fmi3Status fmi3EnterStepMode(fmi3Instance instance) { return unsupported(instance, "fmi3EnterStepMode", M_NONE); }
fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                                    const fmi3Int32 orders[], fmi3Float64 values[], size_t nValues) {
    (void)vr;
    (void)nvr;
    (void)orders;
    (void)values;
    (void)nValues;
    return unsupported(instance, "fmi3GetOutputDerivatives", M_NONE);
}
fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation,
                      fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime) {
    (void)currentCommunicationPoint;
    (void)communicationStepSize;
    (void)noSetFMUStatePriorToCurrentPoint;
    (void)eventHandlingNeeded;
    (void)terminateSimulation;
    (void)earlyReturn;
    (void)lastSuccessfulTime;
    return unsupported(instance, "fmi3DoStep", M_NONE);
}
fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clockReference,
                                      fmi3Float64 activationTime) {
    (void)clockReference;
    (void)activationTime;
    return unsupported(instance, "fmi3ActivateModelPartition", M_NONE);
}

/* ---- Model Exchange ---- */
fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation,
                                    fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged,
                                    fmi3Boolean *nextEventTimeDefined, fmi3Float64 *nextEventTime) {
    EventResult ev;
    char extra[128];
    BEGIN("fmi3UpdateDiscreteStates", S_EVENT)
    model_event(&c->m, &ev);
    if (discreteStatesNeedUpdate) *discreteStatesNeedUpdate = ev.more ? fmi3True : fmi3False;
    if (terminateSimulation) *terminateSimulation = ev.terminate ? fmi3True : fmi3False;
    if (nominalsOfContinuousStatesChanged) *nominalsOfContinuousStatesChanged = fmi3False;
    if (valuesOfContinuousStatesChanged)
        *valuesOfContinuousStatesChanged = ev.states_changed ? fmi3True : fmi3False;
    if (nextEventTimeDefined) *nextEventTimeDefined = c->m.next_event_defined ? fmi3True : fmi3False;
    if (nextEventTime) *nextEventTime = c->m.next_event;
    snprintf(extra, sizeof(extra), "t=%.17g more=%d terminate=%d", c->m.time, ev.more, ev.terminate);
    return finish(c, "fmi3UpdateDiscreteStates", fmi3OK, extra);
}

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance) {
    BEGIN("fmi3EnterContinuousTimeMode", S_EVENT)
    c->state = S_CONT;
    return finish(c, "fmi3EnterContinuousTimeMode", fmi3OK, NULL);
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode, fmi3Boolean *terminateSimulation) {
    BEGIN("fmi3CompletedIntegratorStep", S_CONT)
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!enterEventMode || !terminateSimulation)
        return finish(c, "fmi3CompletedIntegratorStep", fmi3Error, "NULL argument");
    {
        int enter, terminate;
        char extra[96];
        model_completed(&c->m, &enter, &terminate);
        *enterEventMode = enter ? fmi3True : fmi3False;
        *terminateSimulation = terminate ? fmi3True : fmi3False;
        snprintf(extra, sizeof(extra), "t=%.17g enter=%d terminate=%d", c->m.time, enter, terminate);
        return finish(c, "fmi3CompletedIntegratorStep", fmi3OK, extra);
    }
}

fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time) {
    BEGIN("fmi3SetTime", S_CONT)
    c->m.time = time;
    model_update(&c->m);
    return finish(c, "fmi3SetTime", fmi3OK, NULL);
}

fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 x[], size_t nx) {
    size_t i;
    BEGIN("fmi3SetContinuousStates", S_CONT)
    if (nx != NX || !x) return finish(c, "fmi3SetContinuousStates", fmi3Error, "wrong nContinuousStates");
    for (i = 0; i < nx; i++) c->m.r[STATE_VR[i]] = x[i];
    model_update(&c->m);
    return finish(c, "fmi3SetContinuousStates", fmi3OK, NULL);
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 dx[], size_t nx) {
    size_t i;
    BEGIN("fmi3GetContinuousStateDerivatives", M_MODEL_GET)
    if (nx != NX || !dx) return finish(c, "fmi3GetContinuousStateDerivatives", fmi3Error, "wrong nContinuousStates");
    for (i = 0; i < nx; i++) dx[i] = c->m.r[DERIVATIVE_VR[i]];
    return finish(c, "fmi3GetContinuousStateDerivatives", fmi3OK, NULL);
}

fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 z[], size_t nz) {
    BEGIN("fmi3GetEventIndicators", M_MODEL_GET)
    if (nz != NZ) return finish(c, "fmi3GetEventIndicators", fmi3Error, "wrong nEventIndicators");
    model_indicators(&c->m, z);
    return finish(c, "fmi3GetEventIndicators", fmi3OK, NULL);
}

fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 x[], size_t nx) {
    size_t i;
    BEGIN("fmi3GetContinuousStates", M_MODEL_GET)
    if (nx != NX || !x) return finish(c, "fmi3GetContinuousStates", fmi3Error, "wrong nContinuousStates");
    for (i = 0; i < nx; i++) x[i] = c->m.r[STATE_VR[i]];
    return finish(c, "fmi3GetContinuousStates", fmi3OK, NULL);
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[], size_t nx) {
    size_t i;
    BEGIN("fmi3GetNominalsOfContinuousStates", M_NOMINALS)
    if (nx != NX || !nominals) return finish(c, "fmi3GetNominalsOfContinuousStates", fmi3Error, "wrong nContinuousStates");
    for (i = 0; i < nx; i++) nominals[i] = NOMINAL[i];
    return finish(c, "fmi3GetNominalsOfContinuousStates", fmi3OK, NULL);
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t *n) {
    BEGIN("fmi3GetNumberOfEventIndicators", M_ALIVE)
    if (n) *n = NZ;
    return finish(c, "fmi3GetNumberOfEventIndicators", fmi3OK, NULL);
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *n) {
    BEGIN("fmi3GetNumberOfContinuousStates", M_ALIVE)
    if (n) *n = NX;
    return finish(c, "fmi3GetNumberOfContinuousStates", fmi3OK, NULL);
}

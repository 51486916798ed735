/* FMI 3.0 co-simulation plumbing of the mdof native runtime (one translation unit: the
 * description reader and the runtime are included). FMI3_FUNCTION_PREFIX renames the
 * exported functions for static linking. Value reference 0 is time; reference k is the
 * variable vars3[k - 1] of the description, an array of consecutive ports; the next one
 * is the String parameter description_file. */
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"
#include "mdof_data.c"
#include "mdof_runtime.c"

/* a folder path with a trailing separator (FMI 3 resourcePath) */
static char *mdof_folder(const char *p) {
    size_t n = strlen(p);
    char *d = (char *)malloc(n + 2);
    if (!d) return NULL;
    memcpy(d, p, n + 1);
    if (!n || (p[n - 1] != '/' && p[n - 1] != '\\')) { d[n] = '/'; d[n + 1] = 0; }
    return d;
}

typedef struct {
    mdof_inst *rt;
    fmi3InstanceEnvironment env;
    fmi3LogMessageCallback logger;
    fmi3Boolean logging;
} inst3;

static void mdof_log3(void *env, int status, const char *message) {
    inst3 *c = (inst3 *)env;
    if (c->logger)
        c->logger(c->env, (fmi3Status)status,
                  status >= MDOF_ERROR ? "logStatusError" : "logStatusWarning", message);
}

#define RT (((inst3 *)instance)->rt)
#define MDOF_MODEL (*RT->m)
#define FILE_VR ((fmi3ValueReference)RT->m->n_vars3 + 1)
#define CHECK if (!instance) return fmi3Error
#define UNUSED(x) (void)(x)

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn,
                               size_t nCategories, const fmi3String categories[]) {
    UNUSED(nCategories); UNUSED(categories);
    CHECK;
    ((inst3 *)instance)->logging = loggingOn;
    return fmi3OK;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName,
                                          fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible,
                                          fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage) {
    UNUSED(instanceName); UNUSED(instantiationToken); UNUSED(resourcePath); UNUSED(visible);
    UNUSED(loggingOn);
    if (logMessage)
        logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                   "this native FMU supports co-simulation only");
    return NULL;
}

fmi3Instance fmi3InstantiateCoSimulation(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3Boolean eventModeUsed,
    fmi3Boolean earlyReturnAllowed, const fmi3ValueReference requiredIntermediateVariables[],
    size_t nRequiredIntermediateVariables, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3IntermediateUpdateCallback intermediateUpdate) {
    inst3 *c;
    UNUSED(visible); UNUSED(earlyReturnAllowed);
    UNUSED(requiredIntermediateVariables); UNUSED(nRequiredIntermediateVariables);
    UNUSED(intermediateUpdate);
    if (eventModeUsed) {
        if (logMessage)
            logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                       "hasEventMode is false: eventModeUsed must be false");
        return NULL;
    }
    c = (inst3 *)calloc(1, sizeof *c);
    if (!c) return NULL;
    c->env = instanceEnvironment;
    c->logger = logMessage;
    c->logging = loggingOn;
    /* the description: resources/description.txt, its token checked against
     * instantiationToken */
    c->rt = mdof_new(instanceName ? instanceName : "", instantiationToken,
                     resourcePath ? mdof_folder(resourcePath) : NULL, mdof_log3, c);
    if (!c->rt) { free(c); return NULL; }
    return c;
}

fmi3Instance fmi3InstantiateScheduledExecution(
    fmi3String instanceName, fmi3String instantiationToken, fmi3String resourcePath,
    fmi3Boolean visible, fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
    fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
    fmi3LockPreemptionCallback lockPreemption, fmi3UnlockPreemptionCallback unlockPreemption) {
    UNUSED(instanceName); UNUSED(instantiationToken); UNUSED(resourcePath); UNUSED(visible);
    UNUSED(loggingOn); UNUSED(clockUpdate); UNUSED(lockPreemption); UNUSED(unlockPreemption);
    if (logMessage)
        logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                   "this native FMU supports co-simulation only");
    return NULL;
}

void fmi3FreeInstance(fmi3Instance instance) {
    if (!instance) return;
    mdof_free_inst(RT);
    free(instance);
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined,
                                       fmi3Float64 tolerance, fmi3Float64 startTime,
                                       fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    UNUSED(toleranceDefined); UNUSED(tolerance); UNUSED(stopTimeDefined); UNUSED(stopTime);
    CHECK;
    RT->start = startTime;
    RT->phase = 1;
    return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {
    CHECK;
    return (fmi3Status)mdof_exit_init(RT);
}

fmi3Status fmi3Terminate(fmi3Instance instance) {
    CHECK;
    RT->phase = 3;
    return fmi3OK;
}

fmi3Status fmi3Reset(fmi3Instance instance) {
    CHECK;
    mdof_load_defaults(RT);
    return RT->mem ? fmi3OK : fmi3Error;
}

/* the ports of value reference vr (time: -1) */
static int var3(fmi3Instance instance, fmi3ValueReference vr, int type, int *first,
                int *count) {
    if (vr == 0) {
        if (type != MDOF_REAL) return -1;
        *first = -1; *count = 1;
        return 0;
    }
    if ((int)vr > MDOF_MODEL.n_vars3) {
        mdof_log(RT, MDOF_ERROR, "no variable with value reference %u", (unsigned)vr);
        return -1;
    }
    *first = MDOF_MODEL.vars3[vr - 1].first;
    *count = MDOF_MODEL.vars3[vr - 1].count;
    if (MDOF_MODEL.ports[*first].type != type) {
        mdof_log(RT, MDOF_ERROR, "%s: accessed with the wrong type",
                 MDOF_MODEL.vars3[vr - 1].name);
        return -1;
    }
    return 0;
}

static fmi3Status get3(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                       int type, fmi3Float64 *r, fmi3Int32 *iv, fmi3Boolean *b, size_t nv) {
    size_t k, at = 0;
    CHECK;
    for (k = 0; k < nvr; k++) {
        int first, count, e;
        if (var3(instance, vr[k], type, &first, &count)) return fmi3Error;
        if (at + (size_t)count > nv) {
            mdof_log(RT, MDOF_ERROR, "get: nValues too small");
            return fmi3Error;
        }
        for (e = 0; e < count; e++, at++) {
            double v;
            if (first < 0) v = RT->phase >= 2 ? RT->mem[0] : RT->start;
            else if (mdof_get_value(RT, first + e, &v)) return fmi3Error;
            if (r) r[at] = v;
            else if (iv) iv[at] = (fmi3Int32)v;
            else b[at] = v != 0;
        }
    }
    return fmi3OK;
}

static fmi3Status set3(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                       int type, const fmi3Float64 *r, const fmi3Int32 *iv,
                       const fmi3Boolean *b, size_t nv) {
    size_t k, at = 0;
    CHECK;
    for (k = 0; k < nvr; k++) {
        int first, count, e;
        if (var3(instance, vr[k], type, &first, &count) || first < 0) return fmi3Error;
        if (at + (size_t)count > nv) {
            mdof_log(RT, MDOF_ERROR, "set: nValues too small");
            return fmi3Error;
        }
        for (e = 0; e < count; e++, at++) {
            double v = r ? r[at] : iv ? (double)iv[at] : (b[at] ? 1.0 : 0.0);
            if (mdof_set_value(RT, first + e, v)) return fmi3Error;
        }
    }
    return fmi3OK;
}

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          fmi3Float64 values[], size_t nValues) {
    return get3(instance, vr, nvr, MDOF_REAL, values, NULL, NULL, nValues);
}
fmi3Status fmi3GetInt32(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                        fmi3Int32 values[], size_t nValues) {
    return get3(instance, vr, nvr, MDOF_INTEGER, NULL, values, NULL, nValues);
}
fmi3Status fmi3GetBoolean(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          fmi3Boolean values[], size_t nValues) {
    return get3(instance, vr, nvr, MDOF_BOOLEAN, NULL, NULL, values, nValues);
}
fmi3Status fmi3GetString(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                         fmi3String values[], size_t nValues) {
    size_t k, at = 0;
    CHECK;
    for (k = 0; k < nvr; k++) {
        int first, count, e;
        if (vr[k] == FILE_VR) {
            if (at >= nValues) return fmi3Error;
            values[at++] = RT->file;
            continue;
        }
        if (var3(instance, vr[k], MDOF_STRING, &first, &count) || first < 0) return fmi3Error;
        for (e = 0; e < count; e++, at++) {
            if (at >= nValues) return fmi3Error;
            values[at] = RT->ps[first + e];
        }
    }
    return fmi3OK;
}
fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          const fmi3Float64 values[], size_t nValues) {
    return set3(instance, vr, nvr, MDOF_REAL, values, NULL, NULL, nValues);
}
fmi3Status fmi3SetInt32(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                        const fmi3Int32 values[], size_t nValues) {
    return set3(instance, vr, nvr, MDOF_INTEGER, NULL, values, NULL, nValues);
}
fmi3Status fmi3SetBoolean(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          const fmi3Boolean values[], size_t nValues) {
    return set3(instance, vr, nvr, MDOF_BOOLEAN, NULL, NULL, values, nValues);
}
fmi3Status fmi3SetString(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                         const fmi3String values[], size_t nValues) {
    size_t k, at = 0;
    CHECK;
    for (k = 0; k < nvr; k++) {
        int first, count, e;
        if (vr[k] == FILE_VR) {
            if (at >= nValues || mdof_set_file(RT, values[at++])) return fmi3Error;
            continue;
        }
        if (var3(instance, vr[k], MDOF_STRING, &first, &count) || first < 0) return fmi3Error;
        for (e = 0; e < count; e++, at++) {
            if (at >= nValues || mdof_set_string(RT, first + e, values[at])) return fmi3Error;
        }
    }
    return fmi3OK;
}

/* the types this FMU has no variables of */
#define NO_TYPE(NAME, T)                                                                     \
    fmi3Status fmi3Get##NAME(fmi3Instance instance, const fmi3ValueReference vr[],          \
                             size_t nvr, T values[], size_t nValues) {                      \
        UNUSED(vr); UNUSED(nvr); UNUSED(values); UNUSED(nValues);                          \
        CHECK;                                                                               \
        mdof_log(RT, MDOF_ERROR, "%s: no variable of type " #NAME, MDOF_MODEL.identifier);   \
                                                                                             \
        return fmi3Error;                                                                    \
    }                                                                                        \
    fmi3Status fmi3Set##NAME(fmi3Instance instance, const fmi3ValueReference vr[],          \
                             size_t nvr, const T values[], size_t nValues) {                \
        UNUSED(vr); UNUSED(nvr); UNUSED(values); UNUSED(nValues);                          \
        CHECK;                                                                               \
        mdof_log(RT, MDOF_ERROR, "%s: no variable of type " #NAME, MDOF_MODEL.identifier);   \
                                                                                             \
        return fmi3Error;                                                                    \
    }

NO_TYPE(Float32, fmi3Float32)
NO_TYPE(Int8, fmi3Int8)
NO_TYPE(UInt8, fmi3UInt8)
NO_TYPE(Int16, fmi3Int16)
NO_TYPE(UInt16, fmi3UInt16)
NO_TYPE(UInt32, fmi3UInt32)
NO_TYPE(Int64, fmi3Int64)
NO_TYPE(UInt64, fmi3UInt64)

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                         size_t valueSizes[], fmi3Binary values[], size_t nValues) {
    UNUSED(vr); UNUSED(nvr); UNUSED(valueSizes); UNUSED(values); UNUSED(nValues);
    CHECK;
    return fmi3Error;
}
fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                         const size_t valueSizes[], const fmi3Binary values[],
                         size_t nValues) {
    UNUSED(vr); UNUSED(nvr); UNUSED(valueSizes); UNUSED(values); UNUSED(nValues);
    CHECK;
    return fmi3Error;
}
fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                        fmi3Clock values[]) {
    UNUSED(vr); UNUSED(nvr); UNUSED(values);
    CHECK;
    return fmi3Error;
}
fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                        const fmi3Clock values[]) {
    UNUSED(vr); UNUSED(nvr); UNUSED(values);
    CHECK;
    return fmi3Error;
}

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance, fmi3ValueReference vr,
                                               size_t *n) {
    UNUSED(vr); UNUSED(n);
    CHECK;
    return fmi3Error;
}
fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent,
                                       size_t elementIndicesOfDependent[],
                                       fmi3ValueReference independents[],
                                       size_t elementIndicesOfIndependents[],
                                       fmi3DependencyKind dependencyKinds[],
                                       size_t nDependencies) {
    UNUSED(dependent); UNUSED(elementIndicesOfDependent); UNUSED(independents);
    UNUSED(elementIndicesOfIndependents); UNUSED(dependencyKinds); UNUSED(nDependencies);
    CHECK;
    return fmi3Error;
}

/* FMU state: the description's identity and a copy of the state vector (mdof_runtime.c) */
fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *s) {
    CHECK;
    return mdof_state_get(RT, s) ? fmi3Error : fmi3OK;
}
fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState s) {
    CHECK;
    return mdof_state_set(RT, s) ? fmi3Error : fmi3OK;
}
fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *s) {
    CHECK;
    if (s) { free(*s); *s = NULL; }
    return fmi3OK;
}
fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState s, size_t *size) {
    UNUSED(s);
    CHECK;
    *size = mdof_state_bytes(RT);
    return fmi3OK;
}
fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState s,
                                 fmi3Byte serializedState[], size_t size) {
    CHECK;
    if (!s || size < mdof_state_bytes(RT)) return fmi3Error;
    memcpy(serializedState, s, mdof_state_bytes(RT));
    return fmi3OK;
}
fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[],
                                   size_t size, fmi3FMUState *s) {
    CHECK;
    return mdof_state_read(RT, serializedState, size, s) ? fmi3Error : fmi3OK;
}

fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance,
                                        const fmi3ValueReference unknowns[], size_t nUnknowns,
                                        const fmi3ValueReference knowns[], size_t nKnowns,
                                        const fmi3Float64 seed[], size_t nSeed,
                                        fmi3Float64 sensitivity[], size_t nSensitivity) {
    UNUSED(unknowns); UNUSED(nUnknowns); UNUSED(knowns); UNUSED(nKnowns); UNUSED(seed);
    UNUSED(nSeed); UNUSED(sensitivity); UNUSED(nSensitivity);
    CHECK;
    return fmi3Error;
}
fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance,
                                    const fmi3ValueReference unknowns[], size_t nUnknowns,
                                    const fmi3ValueReference knowns[], size_t nKnowns,
                                    const fmi3Float64 seed[], size_t nSeed,
                                    fmi3Float64 sensitivity[], size_t nSensitivity) {
    UNUSED(unknowns); UNUSED(nUnknowns); UNUSED(knowns); UNUSED(nKnowns); UNUSED(seed);
    UNUSED(nSeed); UNUSED(sensitivity); UNUSED(nSensitivity);
    CHECK;
    return fmi3Error;
}

#define NOT_HERE(CALL)                                                                       \
    fmi3Status CALL(fmi3Instance instance) {                                                 \
        CHECK;                                                                               \
        mdof_log(RT, MDOF_ERROR, "%s: " #CALL " is not supported (co-simulation without "    \
                 "event mode)", MDOF_MODEL.identifier);                           \
        return fmi3Error;                                                                    \
    }
NOT_HERE(fmi3EnterConfigurationMode)
NOT_HERE(fmi3ExitConfigurationMode)
NOT_HERE(fmi3EnterEventMode)
NOT_HERE(fmi3EvaluateDiscreteStates)
NOT_HERE(fmi3EnterContinuousTimeMode)
NOT_HERE(fmi3EnterStepMode)

fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference vr[],
                                  size_t nvr, fmi3Float64 intervals[],
                                  fmi3IntervalQualifier qualifiers[]) {
    UNUSED(vr); UNUSED(nvr); UNUSED(intervals); UNUSED(qualifiers);
    CHECK;
    return fmi3Error;
}
fmi3Status fmi3GetIntervalFraction(fmi3Instance instance, const fmi3ValueReference vr[],
                                   size_t nvr, fmi3UInt64 counters[], fmi3UInt64 resolutions[],
                                   fmi3IntervalQualifier qualifiers[]) {
    UNUSED(vr); UNUSED(nvr); UNUSED(counters); UNUSED(resolutions); UNUSED(qualifiers);
    CHECK;
    return fmi3Error;
}
fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference vr[],
                               size_t nvr, fmi3Float64 shifts[]) {
    UNUSED(vr); UNUSED(nvr); UNUSED(shifts);
    CHECK;
    return fmi3Error;
}
fmi3Status fmi3GetShiftFraction(fmi3Instance instance, const fmi3ValueReference vr[],
                                size_t nvr, fmi3UInt64 counters[], fmi3UInt64 resolutions[]) {
    UNUSED(vr); UNUSED(nvr); UNUSED(counters); UNUSED(resolutions);
    CHECK;
    return fmi3Error;
}
fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference vr[],
                                  size_t nvr, const fmi3Float64 intervals[]) {
    UNUSED(vr); UNUSED(nvr); UNUSED(intervals);
    CHECK;
    return fmi3Error;
}
fmi3Status fmi3SetIntervalFraction(fmi3Instance instance, const fmi3ValueReference vr[],
                                   size_t nvr, const fmi3UInt64 counters[],
                                   const fmi3UInt64 resolutions[]) {
    UNUSED(vr); UNUSED(nvr); UNUSED(counters); UNUSED(resolutions);
    CHECK;
    return fmi3Error;
}
fmi3Status fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference vr[],
                               size_t nvr, const fmi3Float64 shifts[]) {
    UNUSED(vr); UNUSED(nvr); UNUSED(shifts);
    CHECK;
    return fmi3Error;
}
fmi3Status fmi3SetShiftFraction(fmi3Instance instance, const fmi3ValueReference vr[],
                                size_t nvr, const fmi3UInt64 counters[],
                                const fmi3UInt64 resolutions[]) {
    UNUSED(vr); UNUSED(nvr); UNUSED(counters); UNUSED(resolutions);
    CHECK;
    return fmi3Error;
}
fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *a, fmi3Boolean *b,
                                    fmi3Boolean *cc, fmi3Boolean *d, fmi3Boolean *e,
                                    fmi3Float64 *f) {
    UNUSED(a); UNUSED(b); UNUSED(cc); UNUSED(d); UNUSED(e); UNUSED(f);
    CHECK;
    return fmi3Error;
}
fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode,
                                       fmi3Boolean *terminateSimulation) {
    UNUSED(noSetFMUStatePriorToCurrentPoint); UNUSED(enterEventMode);
    UNUSED(terminateSimulation);
    CHECK;
    return fmi3Error;
}
fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time) {
    UNUSED(time);
    CHECK;
    return fmi3Error;
}
fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 x[], size_t nx) {
    UNUSED(x); UNUSED(nx);
    CHECK;
    return fmi3Error;
}
fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 d[],
                                             size_t n) {
    UNUSED(d); UNUSED(n);
    CHECK;
    return fmi3Error;
}
fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 e[], size_t n) {
    UNUSED(e); UNUSED(n);
    CHECK;
    return fmi3Error;
}
fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 x[], size_t n) {
    UNUSED(x); UNUSED(n);
    CHECK;
    return fmi3Error;
}
fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 x[],
                                             size_t n) {
    UNUSED(x); UNUSED(n);
    CHECK;
    return fmi3Error;
}
fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t *n) {
    CHECK;
    *n = 0;
    return fmi3OK;
}
fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *n) {
    CHECK;
    *n = 0;
    return fmi3OK;
}
fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference vr[],
                                    size_t nvr, const fmi3Int32 order[], fmi3Float64 values[],
                                    size_t nValues) {
    UNUSED(vr); UNUSED(nvr); UNUSED(order); UNUSED(values); UNUSED(nValues);
    CHECK;
    return fmi3Error;
}

/* a communication step; a Trip asks the host to stop: terminateSimulation, fmi3Discard */
fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize,
                      fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation,
                      fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime) {
    int st;
    UNUSED(noSetFMUStatePriorToCurrentPoint);
    CHECK;
    st = mdof_step(RT, currentCommunicationPoint, communicationStepSize);
    if (eventHandlingNeeded) *eventHandlingNeeded = fmi3False;
    if (earlyReturn) *earlyReturn = fmi3False;
    if (terminateSimulation) *terminateSimulation = RT->mem[3] != 0;
    if (lastSuccessfulTime) *lastSuccessfulTime = RT->mem[0];
    return (fmi3Status)st;
}
fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clockReference,
                                      fmi3Float64 activationTime) {
    UNUSED(clockReference); UNUSED(activationTime);
    CHECK;
    return fmi3Error;
}

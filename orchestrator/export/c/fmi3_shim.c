/* fmi3_shim.c: the x86_64-linux binary of every `mdof build3` FMU (docs/fmi3.md, docs/hosts.md).
 *
 * The FMI 3 counterpart of fmi2_shim.c. pythonfmu3 0.3's binary (shipped next to this one as
 * libpythonfmu3-export.so) leaves the Python C API unresolved, as pythonfmu 0.7's does, so a
 * host without Python cannot dlopen it ("undefined symbol: _Py_NoneStruct"; fmusim: "Failed to
 * load shared library"). This shim links no Python and sits in front of it:
 *
 *  - fmi3InstantiateCoSimulation / ModelExchange / ScheduledExecution, first call: find the
 *    host's Python C API or load and start the Python named in resources/mdof_python.txt
 *    (python_embed.h: an isolated interpreter run as the build environment's python), then dlopen
 *    pythonfmu3's library (RTLD_LOCAL) and forward every fmi3 function to it, instance pointers
 *    unchanged. pythonfmu3 then finds an initialized interpreter and never starts or finalizes
 *    one itself (its own start, as "./PythonFMU", sees no venv and crashes at exit: docs/fmi3.md).
 *  - Threads, exit and unloading: as in fmi2_shim.c (one thread state per host thread while the
 *    shim owns the interpreter; an exit handler calls pythonfmu3's finalizePythonInterpreter()
 *    before its static destructors; that interpreter is never finalized).
 *
 * Unlike pythonfmu 0.7, pythonfmu3 reports every fmi3DoStep outcome itself (Error, Discard with
 * terminateSimulation, lastSuccessfulTime), so nothing else is answered here.
 */
#include "python_embed.h"

#include "fmi3Functions.h"

#define PYTHONFMU_LIB "libpythonfmu3-export.so"

/* Every fmi3 function returning an fmi3Status (all of them exported by pythonfmu3 0.3),
 * forwarded as it is: X(name, parameters, arguments). */
#define FORWARDED(X)                                                                              \
    X(fmi3SetDebugLogging, (fmi3Instance c, fmi3Boolean loggingOn, size_t nCategories,             \
       const fmi3String categories[]), (c, loggingOn, nCategories, categories))                    \
    X(fmi3EnterInitializationMode, (fmi3Instance c, fmi3Boolean toleranceDefined,                  \
       fmi3Float64 tolerance, fmi3Float64 startTime, fmi3Boolean stopTimeDefined,                  \
       fmi3Float64 stopTime),                                                                      \
      (c, toleranceDefined, tolerance, startTime, stopTimeDefined, stopTime))                      \
    X(fmi3EnterEventMode, (fmi3Instance c), (c))                                                   \
    X(fmi3Terminate, (fmi3Instance c), (c))                                                        \
    X(fmi3GetFloat32, (fmi3Instance c, const fmi3ValueReference valueReferences[],                 \
       size_t nValueReferences, fmi3Float32 values[], size_t nValues),                             \
      (c, valueReferences, nValueReferences, values, nValues))                                     \
    X(fmi3GetFloat64, (fmi3Instance c, const fmi3ValueReference valueReferences[],                 \
       size_t nValueReferences, fmi3Float64 values[], size_t nValues),                             \
      (c, valueReferences, nValueReferences, values, nValues))                                     \
    X(fmi3GetInt8, (fmi3Instance c, const fmi3ValueReference valueReferences[],                    \
       size_t nValueReferences, fmi3Int8 values[], size_t nValues),                                \
      (c, valueReferences, nValueReferences, values, nValues))                                     \
    X(fmi3GetUInt8, (fmi3Instance c, const fmi3ValueReference valueReferences[],                   \
       size_t nValueReferences, fmi3UInt8 values[], size_t nValues),                               \
      (c, valueReferences, nValueReferences, values, nValues))                                     \
    X(fmi3GetInt16, (fmi3Instance c, const fmi3ValueReference valueReferences[],                   \
       size_t nValueReferences, fmi3Int16 values[], size_t nValues),                               \
      (c, valueReferences, nValueReferences, values, nValues))                                     \
    X(fmi3GetUInt16, (fmi3Instance c, const fmi3ValueReference valueReferences[],                  \
       size_t nValueReferences, fmi3UInt16 values[], size_t nValues),                              \
      (c, valueReferences, nValueReferences, values, nValues))                                     \
    X(fmi3GetInt32, (fmi3Instance c, const fmi3ValueReference valueReferences[],                   \
       size_t nValueReferences, fmi3Int32 values[], size_t nValues),                               \
      (c, valueReferences, nValueReferences, values, nValues))                                     \
    X(fmi3GetUInt32, (fmi3Instance c, const fmi3ValueReference valueReferences[],                  \
       size_t nValueReferences, fmi3UInt32 values[], size_t nValues),                              \
      (c, valueReferences, nValueReferences, values, nValues))                                     \
    X(fmi3GetInt64, (fmi3Instance c, const fmi3ValueReference valueReferences[],                   \
       size_t nValueReferences, fmi3Int64 values[], size_t nValues),                               \
      (c, valueReferences, nValueReferences, values, nValues))                                     \
    X(fmi3GetUInt64, (fmi3Instance c, const fmi3ValueReference valueReferences[],                  \
       size_t nValueReferences, fmi3UInt64 values[], size_t nValues),                              \
      (c, valueReferences, nValueReferences, values, nValues))                                     \
    X(fmi3GetBoolean, (fmi3Instance c, const fmi3ValueReference valueReferences[],                 \
       size_t nValueReferences, fmi3Boolean values[], size_t nValues),                             \
      (c, valueReferences, nValueReferences, values, nValues))                                     \
    X(fmi3GetString, (fmi3Instance c, const fmi3ValueReference valueReferences[],                  \
       size_t nValueReferences, fmi3String values[], size_t nValues),                              \
      (c, valueReferences, nValueReferences, values, nValues))                                     \
    X(fmi3GetBinary, (fmi3Instance c, const fmi3ValueReference valueReferences[],                  \
       size_t nValueReferences, size_t valueSizes[], fmi3Binary values[], size_t nValues),         \
      (c, valueReferences, nValueReferences, valueSizes, values, nValues))                         \
    X(fmi3GetClock, (fmi3Instance c, const fmi3ValueReference valueReferences[],                   \
       size_t nValueReferences, fmi3Clock values[]),                                               \
      (c, valueReferences, nValueReferences, values))                                              \
    X(fmi3SetFloat32, (fmi3Instance c, const fmi3ValueReference valueReferences[],                 \
       size_t nValueReferences, const fmi3Float32 values[], size_t nValues),                       \
      (c, valueReferences, nValueReferences, values, nValues))                                     \
    X(fmi3SetInt8, (fmi3Instance c, const fmi3ValueReference valueReferences[],                    \
       size_t nValueReferences, const fmi3Int8 values[], size_t nValues),                          \
      (c, valueReferences, nValueReferences, values, nValues))                                     \
    X(fmi3SetUInt8, (fmi3Instance c, const fmi3ValueReference valueReferences[],                   \
       size_t nValueReferences, const fmi3UInt8 values[], size_t nValues),                         \
      (c, valueReferences, nValueReferences, values, nValues))                                     \
    X(fmi3SetInt16, (fmi3Instance c, const fmi3ValueReference valueReferences[],                   \
       size_t nValueReferences, const fmi3Int16 values[], size_t nValues),                         \
      (c, valueReferences, nValueReferences, values, nValues))                                     \
    X(fmi3SetUInt16, (fmi3Instance c, const fmi3ValueReference valueReferences[],                  \
       size_t nValueReferences, const fmi3UInt16 values[], size_t nValues),                        \
      (c, valueReferences, nValueReferences, values, nValues))                                     \
    X(fmi3SetUInt32, (fmi3Instance c, const fmi3ValueReference valueReferences[],                  \
       size_t nValueReferences, const fmi3UInt32 values[], size_t nValues),                        \
      (c, valueReferences, nValueReferences, values, nValues))                                     \
    X(fmi3SetInt64, (fmi3Instance c, const fmi3ValueReference valueReferences[],                   \
       size_t nValueReferences, const fmi3Int64 values[], size_t nValues),                         \
      (c, valueReferences, nValueReferences, values, nValues))                                     \
    X(fmi3SetUInt64, (fmi3Instance c, const fmi3ValueReference valueReferences[],                  \
       size_t nValueReferences, const fmi3UInt64 values[], size_t nValues),                        \
      (c, valueReferences, nValueReferences, values, nValues))                                     \
    X(fmi3SetBoolean, (fmi3Instance c, const fmi3ValueReference valueReferences[],                 \
       size_t nValueReferences, const fmi3Boolean values[], size_t nValues),                       \
      (c, valueReferences, nValueReferences, values, nValues))                                     \
    X(fmi3SetString, (fmi3Instance c, const fmi3ValueReference valueReferences[],                  \
       size_t nValueReferences, const fmi3String values[], size_t nValues),                        \
      (c, valueReferences, nValueReferences, values, nValues))                                     \
    X(fmi3SetBinary, (fmi3Instance c, const fmi3ValueReference valueReferences[],                  \
       size_t nValueReferences, const size_t valueSizes[], const fmi3Binary values[],              \
       size_t nValues), (c, valueReferences, nValueReferences, valueSizes, values, nValues))       \
    X(fmi3SetClock, (fmi3Instance c, const fmi3ValueReference valueReferences[],                   \
       size_t nValueReferences, const fmi3Clock values[]),                                         \
      (c, valueReferences, nValueReferences, values))                                              \
    X(fmi3GetNumberOfVariableDependencies, (fmi3Instance c, fmi3ValueReference valueReference,     \
       size_t* nDependencies), (c, valueReference, nDependencies))                                 \
    X(fmi3GetVariableDependencies, (fmi3Instance c, fmi3ValueReference dependent,                  \
       size_t elementIndicesOfDependent[], fmi3ValueReference independents[],                      \
       size_t elementIndicesOfIndependents[], fmi3DependencyKind dependencyKinds[],                \
       size_t nDependencies),                                                                      \
      (c, dependent, elementIndicesOfDependent, independents, elementIndicesOfIndependents,        \
       dependencyKinds, nDependencies))                                                            \
    X(fmi3GetFMUState, (fmi3Instance c, fmi3FMUState* FMUState), (c, FMUState))                    \
    X(fmi3SetFMUState, (fmi3Instance c, fmi3FMUState FMUState), (c, FMUState))                     \
    X(fmi3FreeFMUState, (fmi3Instance c, fmi3FMUState* FMUState), (c, FMUState))                   \
    X(fmi3SerializedFMUStateSize, (fmi3Instance c, fmi3FMUState FMUState, size_t* size),           \
      (c, FMUState, size))                                                                         \
    X(fmi3SerializeFMUState, (fmi3Instance c, fmi3FMUState FMUState, fmi3Byte serializedState[],   \
       size_t size), (c, FMUState, serializedState, size))                                         \
    X(fmi3DeserializeFMUState, (fmi3Instance c, const fmi3Byte serializedState[], size_t size,     \
       fmi3FMUState* FMUState), (c, serializedState, size, FMUState))                              \
    X(fmi3GetDirectionalDerivative, (fmi3Instance c, const fmi3ValueReference unknowns[],          \
       size_t nUnknowns, const fmi3ValueReference knowns[], size_t nKnowns,                        \
       const fmi3Float64 seed[], size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity),    \
      (c, unknowns, nUnknowns, knowns, nKnowns, seed, nSeed, sensitivity, nSensitivity))           \
    X(fmi3GetAdjointDerivative, (fmi3Instance c, const fmi3ValueReference unknowns[],              \
       size_t nUnknowns, const fmi3ValueReference knowns[], size_t nKnowns,                        \
       const fmi3Float64 seed[], size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity),    \
      (c, unknowns, nUnknowns, knowns, nKnowns, seed, nSeed, sensitivity, nSensitivity))           \
    X(fmi3EnterConfigurationMode, (fmi3Instance c), (c))                                           \
    X(fmi3ExitConfigurationMode, (fmi3Instance c), (c))                                            \
    X(fmi3GetIntervalDecimal, (fmi3Instance c, const fmi3ValueReference valueReferences[],         \
       size_t nValueReferences, fmi3Float64 intervals[], fmi3IntervalQualifier qualifiers[]),      \
      (c, valueReferences, nValueReferences, intervals, qualifiers))                               \
    X(fmi3GetIntervalFraction, (fmi3Instance c, const fmi3ValueReference valueReferences[],        \
       size_t nValueReferences, fmi3UInt64 counters[], fmi3UInt64 resolutions[],                   \
       fmi3IntervalQualifier qualifiers[]),                                                        \
      (c, valueReferences, nValueReferences, counters, resolutions, qualifiers))                   \
    X(fmi3GetShiftDecimal, (fmi3Instance c, const fmi3ValueReference valueReferences[],            \
       size_t nValueReferences, fmi3Float64 shifts[]),                                             \
      (c, valueReferences, nValueReferences, shifts))                                              \
    X(fmi3GetShiftFraction, (fmi3Instance c, const fmi3ValueReference valueReferences[],           \
       size_t nValueReferences, fmi3UInt64 counters[], fmi3UInt64 resolutions[]),                  \
      (c, valueReferences, nValueReferences, counters, resolutions))                               \
    X(fmi3SetIntervalDecimal, (fmi3Instance c, const fmi3ValueReference valueReferences[],         \
       size_t nValueReferences, const fmi3Float64 intervals[]),                                    \
      (c, valueReferences, nValueReferences, intervals))                                           \
    X(fmi3SetIntervalFraction, (fmi3Instance c, const fmi3ValueReference valueReferences[],        \
       size_t nValueReferences, const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]),      \
      (c, valueReferences, nValueReferences, counters, resolutions))                               \
    X(fmi3SetShiftDecimal, (fmi3Instance c, const fmi3ValueReference valueReferences[],            \
       size_t nValueReferences, const fmi3Float64 shifts[]),                                       \
      (c, valueReferences, nValueReferences, shifts))                                              \
    X(fmi3SetShiftFraction, (fmi3Instance c, const fmi3ValueReference valueReferences[],           \
       size_t nValueReferences, const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]),      \
      (c, valueReferences, nValueReferences, counters, resolutions))                               \
    X(fmi3EvaluateDiscreteStates, (fmi3Instance c), (c))                                           \
    X(fmi3UpdateDiscreteStates, (fmi3Instance c, fmi3Boolean* discreteStatesNeedUpdate,            \
       fmi3Boolean* terminateSimulation, fmi3Boolean* nominalsOfContinuousStatesChanged,           \
       fmi3Boolean* valuesOfContinuousStatesChanged, fmi3Boolean* nextEventTimeDefined,            \
       fmi3Float64* nextEventTime),                                                                \
      (c, discreteStatesNeedUpdate, terminateSimulation, nominalsOfContinuousStatesChanged,        \
       valuesOfContinuousStatesChanged, nextEventTimeDefined, nextEventTime))                      \
    X(fmi3EnterContinuousTimeMode, (fmi3Instance c), (c))                                          \
    X(fmi3CompletedIntegratorStep, (fmi3Instance c, fmi3Boolean noSetFMUStatePriorToCurrentPoint,  \
       fmi3Boolean* enterEventMode, fmi3Boolean* terminateSimulation),                             \
      (c, noSetFMUStatePriorToCurrentPoint, enterEventMode, terminateSimulation))                  \
    X(fmi3SetTime, (fmi3Instance c, fmi3Float64 time), (c, time))                                  \
    X(fmi3SetContinuousStates, (fmi3Instance c, const fmi3Float64 continuousStates[],              \
       size_t nContinuousStates), (c, continuousStates, nContinuousStates))                        \
    X(fmi3GetContinuousStateDerivatives, (fmi3Instance c, fmi3Float64 derivatives[],               \
       size_t nContinuousStates), (c, derivatives, nContinuousStates))                             \
    X(fmi3GetEventIndicators, (fmi3Instance c, fmi3Float64 eventIndicators[],                      \
       size_t nEventIndicators), (c, eventIndicators, nEventIndicators))                           \
    X(fmi3GetContinuousStates, (fmi3Instance c, fmi3Float64 continuousStates[],                    \
       size_t nContinuousStates), (c, continuousStates, nContinuousStates))                        \
    X(fmi3GetNominalsOfContinuousStates, (fmi3Instance c, fmi3Float64 nominals[],                  \
       size_t nContinuousStates), (c, nominals, nContinuousStates))                                \
    X(fmi3GetNumberOfEventIndicators, (fmi3Instance c, size_t* nEventIndicators),                  \
      (c, nEventIndicators))                                                                       \
    X(fmi3GetNumberOfContinuousStates, (fmi3Instance c, size_t* nContinuousStates),                \
      (c, nContinuousStates))                                                                      \
    X(fmi3EnterStepMode, (fmi3Instance c), (c))                                                    \
    X(fmi3GetOutputDerivatives, (fmi3Instance c, const fmi3ValueReference valueReferences[],       \
       size_t nValueReferences, const fmi3Int32 orders[], fmi3Float64 values[], size_t nValues),   \
      (c, valueReferences, nValueReferences, orders, values, nValues))                             \
    X(fmi3DoStep, (fmi3Instance c, fmi3Float64 currentCommunicationPoint,                          \
       fmi3Float64 communicationStepSize, fmi3Boolean noSetFMUStatePriorToCurrentPoint,            \
       fmi3Boolean* eventHandlingNeeded, fmi3Boolean* terminateSimulation,                         \
       fmi3Boolean* earlyReturn, fmi3Float64* lastSuccessfulTime),                                 \
      (c, currentCommunicationPoint, communicationStepSize, noSetFMUStatePriorToCurrentPoint,      \
       eventHandlingNeeded, terminateSimulation, earlyReturn, lastSuccessfulTime))                 \
    X(fmi3ActivateModelPartition, (fmi3Instance c, fmi3ValueReference clockReference,              \
       fmi3Float64 activationTime), (c, clockReference, activationTime))

/* The functions the shim answers itself (RANGES below), calling pythonfmu3's. */
#define OWN(X)                                                                                    \
    X(fmi3SetFloat64, , )                                                                         \
    X(fmi3SetInt32, , )                                                                           \
    X(fmi3ExitInitializationMode, , )                                                             \
    X(fmi3Reset, , )

/* pythonfmu3's functions */
static struct {
#define FIELD(name, params, args) name##TYPE *name;
    FORWARDED(FIELD)
    OWN(FIELD)
#undef FIELD
    fmi3InstantiateModelExchangeTYPE *fmi3InstantiateModelExchange;
    fmi3InstantiateCoSimulationTYPE *fmi3InstantiateCoSimulation;
    fmi3InstantiateScheduledExecutionTYPE *fmi3InstantiateScheduledExecution;
    fmi3FreeInstanceTYPE *fmi3FreeInstance;
} P;

static void forget_functions(void) { memset(&P, 0, sizeof P); }

static int load_pythonfmu(char *err, size_t en) {
    char path[PATH_MAX];
    void *lib = open_pythonfmu(PYTHONFMU_LIB, path, sizeof path, err, en);
    if (!lib) return -1;
#define LOAD(name, params, args)                                                                 \
    if (!(*(void **)&P.name = dlsym(lib, #name))) {                                               \
        snprintf(err, en, "%s: missing %s", path, #name);                                         \
        return -1;                                                                                \
    }
    FORWARDED(LOAD)
    OWN(LOAD)
    LOAD(fmi3InstantiateModelExchange, , )
    LOAD(fmi3InstantiateCoSimulation, , )
    LOAD(fmi3InstantiateScheduledExecution, , )
    LOAD(fmi3FreeInstance, , )
#undef LOAD
    *(void **)&finalize_python_interpreter = dlsym(lib, "finalizePythonInterpreter");
    pythonfmu = lib;
    atexit(at_exit); /* runs before lib's static destructors (loading succeeds once per shim) */
    return 0;
}

/* Load on the first instantiation (any interface); 0 when pythonfmu3's functions are ready.
 * A failure is logged through the host's callback (or stderr) with its reason. */
static int ready(fmi3String name, fmi3String resource_path, fmi3InstanceEnvironment env,
                 fmi3LogMessageCallback log) {
    char err[PATH_MAX + 256] = "";
    pthread_mutex_lock(&load_lock);
    int ok = loaded || (find_python(resource_path, 0, err, sizeof err) == 0 &&
                        load_pythonfmu(err, sizeof err) == 0);
    if (ok) loaded = 1;
    pthread_mutex_unlock(&load_lock);
    if (!ok) {
        if (log)
            log(env, fmi3Fatal, "logStatusFatal", err);
        else
            fprintf(stderr, "%s: %s\n", name ? name : "fmi3Instantiate", err);
        return -1;
    }
    ensure_thread();
    return 0;
}

/* ---------------------------------------------------------------------------------------- */
/* FMI 3 functions                                                                           */

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Instance fmi3InstantiateModelExchange(fmi3String name, fmi3String token, fmi3String resources,
                                          fmi3Boolean visible, fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment env, fmi3LogMessageCallback log) {
    if (ready(name, resources, env, log)) return NULL;
    return P.fmi3InstantiateModelExchange(name, token, resources, visible, loggingOn, env, log);
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String name, fmi3String token, fmi3String resources,
                                         fmi3Boolean visible, fmi3Boolean loggingOn,
                                         fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference required[], size_t nRequired,
                                         fmi3InstanceEnvironment env, fmi3LogMessageCallback log,
                                         fmi3IntermediateUpdateCallback update) {
    if (ready(name, resources, env, log)) return NULL;
    fmi3Instance c = P.fmi3InstantiateCoSimulation(name, token, resources, visible, loggingOn,
                                                   eventModeUsed, earlyReturnAllowed, required,
                                                   nRequired, env, log, update);
    configuring_set(c, 1);
    return c;
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String name, fmi3String token,
                                               fmi3String resources, fmi3Boolean visible,
                                               fmi3Boolean loggingOn, fmi3InstanceEnvironment env,
                                               fmi3LogMessageCallback log,
                                               fmi3ClockUpdateCallback clockUpdate,
                                               fmi3LockPreemptionCallback lock,
                                               fmi3UnlockPreemptionCallback unlock) {
    if (ready(name, resources, env, log)) return NULL;
    return P.fmi3InstantiateScheduledExecution(name, token, resources, visible, loggingOn, env,
                                               log, clockUpdate, lock, unlock);
}

void fmi3FreeInstance(fmi3Instance c) {
    if (!loaded) return;
    ensure_thread();
    configuring_set(c, 0);
    P.fmi3FreeInstance(c);
}

/* RANGES: a parameter set outside its port's range (before the end of initialization) is
 * logged by the adapter, which cannot fail the call itself (an exception is pythonfmu3's
 * fmi3Fatal): the shim asks it (VR_SET_REFUSED, python_embed.h) and returns fmi3Error. */
static fmi3Status refused_set(fmi3Instance c, fmi3Status st) {
    const fmi3ValueReference vr = VR_SET_REFUSED;
    fmi3Int32 v = 0;
    if (st != fmi3OK || !is_configuring(c)) return st;
    return P.fmi3GetInt32(c, &vr, 1, &v, 1) == fmi3OK && v ? fmi3Error : st;
}

#define REFUSABLE(name, type)                                                                     \
    fmi3Status name(fmi3Instance c, const fmi3ValueReference vr[], size_t nvr,                    \
                    const type values[], size_t n) {                                              \
        if (!loaded) return fmi3Error;                                                            \
        ensure_thread();                                                                          \
        return refused_set(c, P.name(c, vr, nvr, values, n));                                     \
    }
REFUSABLE(fmi3SetFloat64, fmi3Float64)
REFUSABLE(fmi3SetInt32, fmi3Int32)
#undef REFUSABLE

/* a reset, or the end of initialization, moves an instance into or out of configuring */
fmi3Status fmi3Reset(fmi3Instance c) {
    if (!loaded) return fmi3Error;
    ensure_thread();
    configuring_set(c, 1);
    return P.fmi3Reset(c);
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance c) {
    if (!loaded) return fmi3Error;
    ensure_thread();
    return (fmi3Status)initialized(c, P.fmi3ExitInitializationMode(c));
}

#define DEFINE(name, params, args)                                                               \
    fmi3Status name params {                                                                      \
        if (!loaded) return fmi3Error;                                                            \
        ensure_thread();                                                                          \
        return P.name args;                                                                       \
    }
FORWARDED(DEFINE)
#undef DEFINE

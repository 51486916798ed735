/* fmi2_shim.c: the linux64 binary of every mdof FMU (compiled by `mdof build`, see docs/hosts.md).
 *
 * pythonfmu 0.7's own binary (shipped next to this one as libpythonfmu-export.so) leaves the
 * Python C API unresolved, so a host without Python cannot dlopen it (pythonfmu issue #202), and
 * its exit-time cleanup frees one static shared_ptr twice ("free(): corrupted unsorted chunks").
 * This shim, which links no Python, sits in front of it:
 *
 *  - fmi2Instantiate, first call: if the host already has a Python C API in its global symbol
 *    scope (a Python process: fmpy, libcosimpy, the mdof master), use it. Else dlopen the libpython
 *    named in resources/mdof_python.txt with RTLD_GLOBAL and, if no interpreter runs, initialize one
 *    with an isolated PyConfig whose program name is the build environment's python (so sys.prefix
 *    and site-packages are the venv's; the host's PYTHON* variables, signals and locale are left
 *    alone). Then dlopen pythonfmu's library (RTLD_LOCAL) and forward every fmi2 function to it,
 *    with the component pointers unchanged.
 *  - Threads: pythonfmu takes the GIL with PyGILState_Ensure/Release around every call. When the
 *    shim owns the interpreter it keeps one thread state per host thread alive (created on the
 *    thread's first call, released when the thread exits), so those calls never create and
 *    destroy a thread state each time.
 *  - Exit and unload: an atexit handler, registered after pythonfmu's library has been loaded (so
 *    it runs before that library's static destructors, at exit() or when the host dlcloses this
 *    shim), calls pythonfmu's finalizePythonInterpreter(), which drops the static shared_ptr;
 *    pythonfmu's destructors then find it empty and the double free cannot happen. In a Python
 *    host the handler then dlcloses pythonfmu's library, so a host that loads and unloads FMUs
 *    repeatedly does not accumulate them. A shim that started Python pins itself and pythonfmu's
 *    library (RTLD_NODELETE): its thread-exit hook must stay valid. That interpreter is
 *    deliberately never finalized:
 *    several FMUs share it, FMI allows calls from any thread, numpy cannot be re-initialized after
 *    Py_Finalize, and the operating system reclaims it at exit (docs/hosts.md).
 */
#include "python_embed.h"

#include "fmi2Functions.h"

#define PYTHONFMU_LIB "libpythonfmu-export.so"

/* The fmi2 functions that pythonfmu 0.7 exports and that are forwarded as they are. */
#define FORWARDED(X)                                                                           \
    X(fmi2SetDebugLogging, (fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[]), \
      (c, on, n, cat))                                                                         \
    X(fmi2SetupExperiment, (fmi2Component c, fmi2Boolean td, fmi2Real tol, fmi2Real t0,         \
                            fmi2Boolean sd, fmi2Real t1), (c, td, tol, t0, sd, t1))            \
    X(fmi2EnterInitializationMode, (fmi2Component c), (c))                                     \
    X(fmi2Terminate, (fmi2Component c), (c))                                                   \
    X(fmi2GetReal, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]),    \
      (c, vr, n, v))                                                                           \
    X(fmi2GetInteger, (fmi2Component c, const fmi2ValueReference vr[], size_t n,               \
                       fmi2Integer v[]), (c, vr, n, v))                                        \
    X(fmi2GetBoolean, (fmi2Component c, const fmi2ValueReference vr[], size_t n,               \
                       fmi2Boolean v[]), (c, vr, n, v))                                        \
    X(fmi2GetString, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[]), \
      (c, vr, n, v))                                                                           \
    X(fmi2SetBoolean, (fmi2Component c, const fmi2ValueReference vr[], size_t n,               \
                       const fmi2Boolean v[]), (c, vr, n, v))                                  \
    X(fmi2SetString, (fmi2Component c, const fmi2ValueReference vr[], size_t n,                \
                      const fmi2String v[]), (c, vr, n, v))                                    \
    X(fmi2GetFMUstate, (fmi2Component c, fmi2FMUstate *s), (c, s))                              \
    X(fmi2SetFMUstate, (fmi2Component c, fmi2FMUstate s), (c, s))                               \
    X(fmi2FreeFMUstate, (fmi2Component c, fmi2FMUstate *s), (c, s))                             \
    X(fmi2SerializedFMUstateSize, (fmi2Component c, fmi2FMUstate s, size_t *n), (c, s, n))      \
    X(fmi2SerializeFMUstate, (fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n),         \
      (c, s, b, n))                                                                            \
    X(fmi2DeSerializeFMUstate, (fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate *s), \
      (c, b, n, s))                                                                            \
    X(fmi2GetDirectionalDerivative, (fmi2Component c, const fmi2ValueReference u[], size_t nu,  \
                                     const fmi2ValueReference z[], size_t nz,                  \
                                     const fmi2Real dv[], fmi2Real dz[]),                      \
      (c, u, nu, z, nz, dv, dz))                                                               \
    X(fmi2SetRealInputDerivatives, (fmi2Component c, const fmi2ValueReference vr[], size_t n,   \
                                    const fmi2Integer order[], const fmi2Real v[]),            \
      (c, vr, n, order, v))                                                                    \
    X(fmi2GetRealOutputDerivatives, (fmi2Component c, const fmi2ValueReference vr[], size_t n,  \
                                     const fmi2Integer order[], fmi2Real v[]),                 \
      (c, vr, n, order, v))                                                                    \
    X(fmi2CancelStep, (fmi2Component c), (c))                                                  \
    X(fmi2GetStatus, (fmi2Component c, const fmi2StatusKind k, fmi2Status *v), (c, k, v))       \
    X(fmi2GetIntegerStatus, (fmi2Component c, const fmi2StatusKind k, fmi2Integer *v), (c, k, v)) \
    X(fmi2GetStringStatus, (fmi2Component c, const fmi2StatusKind k, fmi2String *v), (c, k, v))

/* The functions the shim answers itself (STATUS and RANGES below), calling pythonfmu's. */
#define OWN(X)                                                                                 \
    X(fmi2DoStep, , )                                                                          \
    X(fmi2GetRealStatus, , )                                                                   \
    X(fmi2GetBooleanStatus, , )                                                                \
    X(fmi2SetReal, , )                                                                         \
    X(fmi2SetInteger, , )                                                                      \
    X(fmi2ExitInitializationMode, , )                                                          \
    X(fmi2Reset, , )

/* pythonfmu's functions */
static struct {
#define FIELD(name, params, args) name##TYPE *name;
    FORWARDED(FIELD)
    OWN(FIELD)
#undef FIELD
    fmi2InstantiateTYPE *fmi2Instantiate;
    fmi2FreeInstanceTYPE *fmi2FreeInstance;
} P;

static void forget_functions(void) { memset(&P, 0, sizeof P); }

static int load_pythonfmu(char *err, size_t en) {
    char path[PATH_MAX];
    void *lib = open_pythonfmu(PYTHONFMU_LIB, path, sizeof path, err, en);
    if (!lib) return -1;
#define LOAD(name, params, args)                                                              \
    if (!(*(void **)&P.name = dlsym(lib, #name))) {                                            \
        snprintf(err, en, "%s: missing %s", path, #name);                                      \
        return -1;                                                                             \
    }
    FORWARDED(LOAD)
    OWN(LOAD)
    LOAD(fmi2Instantiate, , )
    LOAD(fmi2FreeInstance, , )
#undef LOAD
    *(void **)&finalize_python_interpreter = dlsym(lib, "finalizePythonInterpreter");
    pythonfmu = lib;
    atexit(at_exit); /* runs before lib's static destructors (loading succeeds once per shim) */
    return 0;
}

static int load(fmi2String resource_uri, char *err, size_t en) {
    return find_python(resource_uri, 1, err, en) || load_pythonfmu(err, en);
}

/* ---------------------------------------------------------------------------------------- */
/* FMI 2 functions                                                                           */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String uri,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn) {
    char err[PATH_MAX + 256] = "";
    pthread_mutex_lock(&load_lock);
    int ok = loaded || load(uri, err, sizeof err) == 0;
    if (ok) loaded = 1;
    pthread_mutex_unlock(&load_lock);
    if (!ok) {
        if (functions && functions->logger)
            functions->logger(functions->componentEnvironment, name, fmi2Fatal, "logStatusFatal",
                              "%s", err);
        else
            fprintf(stderr, "%s: %s\n", name ? name : "fmi2Instantiate", err);
        return NULL;
    }
    ensure_thread();
    fmi2Component c = P.fmi2Instantiate(name, type, guid, uri, functions, visible, loggingOn);
    configuring_set(c, 1);
    return c;
}

void fmi2FreeInstance(fmi2Component c) {
    if (!loaded) return;
    ensure_thread();
    configuring_set(c, 0);
    P.fmi2FreeInstance(c);
}

#define DEFINE(name, params, args)                                                            \
    fmi2Status name params {                                                                   \
        if (!loaded) return fmi2Error;                                                         \
        ensure_thread();                                                                       \
        return P.name args;                                                                    \
    }
FORWARDED(DEFINE)
#undef DEFINE

/* ---------------------------------------------------------------------------------------- */
/* STATUS: what pythonfmu 0.7 cannot say. Its doStep knows OK and Discard only, and it answers */
/* no fmi2Get*Status. Our adapter (src/fmu_kit/fmi2_slave.py) publishes the outcome of a step  */
/* under two value references outside the modelDescription: VR_VERDICT (0 ok, 1 the model     */
/* asked to terminate, 2 the model refused the step) and VR_LAST_TIME (the time reached).      */
/* A Discard with verdict 2 becomes fmi2Error; fmi2Terminated and fmi2LastSuccessfulTime are   */
/* answered from them. FMUs of other adapters do not answer VR_VERDICT: Discard stays.         */

#define VR_VERDICT 0x7FFFFF00u
#define VR_LAST_TIME 0x7FFFFF01u

static int verdict(fmi2Component c) {
    const fmi2ValueReference vr = VR_VERDICT;
    fmi2Integer v = 0;
    return P.fmi2GetInteger(c, &vr, 1, &v) == fmi2OK ? (int)v : 0;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetPrior) {
    if (!loaded) return fmi2Error;
    ensure_thread();
    fmi2Status st = P.fmi2DoStep(c, t, h, noSetPrior);
    if (st == fmi2Discard && verdict(c) == 2) return fmi2Error; /* a refusal is an error */
    return st;
}

/* RANGES: a parameter set outside its port's range (before the end of initialization) is   */
/* logged by the adapter, which cannot fail the call itself (an exception is pythonfmu's      */
/* fmi2Fatal, after which the instance is unusable): the shim asks it and returns fmi2Error.  */

static fmi2Status refused_set(fmi2Component c, fmi2Status st) {
    const fmi2ValueReference vr = VR_SET_REFUSED;
    fmi2Integer v = 0;
    if (st != fmi2OK || !is_configuring(c)) return st;
    return P.fmi2GetInteger(c, &vr, 1, &v) == fmi2OK && v ? fmi2Error : st;
}

#define REFUSABLE(name, type)                                                                  \
    fmi2Status name(fmi2Component c, const fmi2ValueReference vr[], size_t n, const type v[]) { \
        if (!loaded) return fmi2Error;                                                         \
        ensure_thread();                                                                       \
        return refused_set(c, P.name(c, vr, n, v));                                            \
    }
REFUSABLE(fmi2SetReal, fmi2Real)
REFUSABLE(fmi2SetInteger, fmi2Integer)
#undef REFUSABLE

/* the end of initialization, or a reset, moves an instance out of or into configuring */
fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    if (!loaded) return fmi2Error;
    ensure_thread();
    return (fmi2Status)initialized(c, P.fmi2ExitInitializationMode(c));
}

fmi2Status fmi2Reset(fmi2Component c) {
    if (!loaded) return fmi2Error;
    ensure_thread();
    configuring_set(c, 1);
    return P.fmi2Reset(c);
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind k, fmi2Boolean *v) {
    if (!loaded) return fmi2Error;
    ensure_thread();
    if (k == fmi2Terminated) {
        *v = verdict(c) == 1 ? fmi2True : fmi2False;
        return fmi2OK;
    }
    return P.fmi2GetBooleanStatus(c, k, v);
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind k, fmi2Real *v) {
    if (!loaded) return fmi2Error;
    ensure_thread();
    if (k == fmi2LastSuccessfulTime) {
        const fmi2ValueReference vr = VR_LAST_TIME;
        return P.fmi2GetReal(c, &vr, 1, v);
    }
    return P.fmi2GetRealStatus(c, k, v);
}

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
#define _GNU_SOURCE 1
#define PY_SSIZE_T_CLEAN
#include <Python.h> /* types and PyConfig layout only: every Python function is found by dlsym */

#include <ctype.h>
#include <dlfcn.h>
#include <limits.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "fmi2Functions.h"

#define PYTHONFMU_LIB "libpythonfmu-export.so"
#define CONFIG_FILE "mdof_python.txt"

/* The fmi2 functions that pythonfmu 0.7 exports and that are forwarded as they are. */
#define FORWARDED(X)                                                                           \
    X(fmi2SetDebugLogging, (fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[]), \
      (c, on, n, cat))                                                                         \
    X(fmi2SetupExperiment, (fmi2Component c, fmi2Boolean td, fmi2Real tol, fmi2Real t0,         \
                            fmi2Boolean sd, fmi2Real t1), (c, td, tol, t0, sd, t1))            \
    X(fmi2EnterInitializationMode, (fmi2Component c), (c))                                     \
    X(fmi2ExitInitializationMode, (fmi2Component c), (c))                                      \
    X(fmi2Terminate, (fmi2Component c), (c))                                                   \
    X(fmi2Reset, (fmi2Component c), (c))                                                       \
    X(fmi2GetReal, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]),    \
      (c, vr, n, v))                                                                           \
    X(fmi2GetInteger, (fmi2Component c, const fmi2ValueReference vr[], size_t n,               \
                       fmi2Integer v[]), (c, vr, n, v))                                        \
    X(fmi2GetBoolean, (fmi2Component c, const fmi2ValueReference vr[], size_t n,               \
                       fmi2Boolean v[]), (c, vr, n, v))                                        \
    X(fmi2GetString, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[]), \
      (c, vr, n, v))                                                                           \
    X(fmi2SetReal, (fmi2Component c, const fmi2ValueReference vr[], size_t n,                  \
                    const fmi2Real v[]), (c, vr, n, v))                                        \
    X(fmi2SetInteger, (fmi2Component c, const fmi2ValueReference vr[], size_t n,               \
                       const fmi2Integer v[]), (c, vr, n, v))                                  \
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

/* The functions the shim answers itself (STATUS below), calling pythonfmu's. */
#define OWN(X)                                                                                 \
    X(fmi2DoStep, , )                                                                          \
    X(fmi2GetRealStatus, , )                                                                   \
    X(fmi2GetBooleanStatus, , )

/* pythonfmu's functions */
static struct {
#define FIELD(name, params, args) name##TYPE *name;
    FORWARDED(FIELD)
    OWN(FIELD)
#undef FIELD
    fmi2InstantiateTYPE *fmi2Instantiate;
    fmi2FreeInstanceTYPE *fmi2FreeInstance;
    void (*finalizePythonInterpreter)(void);
} P;

/* the Python C API functions the shim calls */
static struct {
    __typeof__(&Py_IsInitialized) IsInitialized;
    __typeof__(&Py_GetVersion) GetVersion;
    __typeof__(&PyConfig_InitIsolatedConfig) ConfigInitIsolated;
    __typeof__(&PyConfig_SetBytesString) ConfigSetBytesString;
    __typeof__(&PyConfig_Clear) ConfigClear;
    __typeof__(&Py_InitializeFromConfig) InitializeFromConfig;
    __typeof__(&PyStatus_Exception) StatusException;
    __typeof__(&PyEval_SaveThread) SaveThread;
    __typeof__(&PyEval_RestoreThread) RestoreThread;
    __typeof__(&PyGILState_Ensure) GILStateEnsure;
    __typeof__(&PyThreadState_Clear) ThreadStateClear;
    __typeof__(&PyThreadState_DeleteCurrent) ThreadStateDeleteCurrent;
} Py;

static pthread_mutex_t load_lock = PTHREAD_MUTEX_INITIALIZER;
static void *pythonfmu;   /* pythonfmu's library */
static int loaded;        /* pythonfmu's library is loaded and P is complete */
static int owned;         /* this shim initialized the interpreter */
static pthread_key_t thread_key;

typedef struct {
    PyThreadState *ts;
} ThreadSlot;
static ThreadSlot init_thread_slot; /* marks the thread that initialized Python (keeps its own) */

/* ---------------------------------------------------------------------------------------- */
/* One Python thread state per host thread, while the shim owns the interpreter.             */

static void thread_exit(void *p) {
    ThreadSlot *s = p;
    if (s == &init_thread_slot) return;
    /* Not PyGILState_Release: glibc may already have cleared Python's own thread-specific key
     * (it clears every key of an exiting thread in one pass), and Release would then abort. */
    Py.RestoreThread(s->ts);
    Py.ThreadStateClear(s->ts);
    Py.ThreadStateDeleteCurrent(); /* also releases the GIL */
    free(s);
}

static void ensure_thread(void) {
    if (!owned || pthread_getspecific(thread_key)) return;
    ThreadSlot *s = malloc(sizeof *s);
    if (!s) return; /* pythonfmu's own PyGILState_Ensure still works, just slower */
    Py.GILStateEnsure(); /* a new thread state, bound to this thread (its counter stays at 1) */
    s->ts = Py.SaveThread();
    pthread_setspecific(thread_key, s);
}

static void at_exit(void) { /* at exit(), or when the host dlcloses this shim */
    if (P.finalizePythonInterpreter) P.finalizePythonInterpreter();
    if (pythonfmu && !owned) {
        dlclose(pythonfmu);
        pythonfmu = NULL;
        memset(&P, 0, sizeof P);
        loaded = 0;
    }
}

/* This shim's own file name (dladdr on a static function: no interposition). */
static const char *own_path(void) {
    Dl_info info;
    return dladdr((void *)&own_path, &info) ? info.dli_fname : NULL;
}

/* ---------------------------------------------------------------------------------------- */
/* Loading                                                                                   */

typedef struct {
    char python[64], libpython[PATH_MAX], executable[PATH_MAX];
} Config;

/* "file:///a/b%20c/resources/" -> "/a/b c/resources" */
static int uri_to_path(const char *uri, char *out, size_t n) {
    if (!uri) return -1;
    if (strncmp(uri, "file://localhost/", 17) == 0) uri += 16;
    else if (strncmp(uri, "file://", 7) == 0) uri += 7;
    else if (strncmp(uri, "file:", 5) == 0) uri += 5;
    size_t j = 0;
    for (const char *p = uri; *p && j + 1 < n; p++) {
        if (p[0] == '%' && isxdigit((unsigned char)p[1]) && isxdigit((unsigned char)p[2])) {
            char hex[3] = {p[1], p[2], 0};
            out[j++] = (char)strtol(hex, NULL, 16);
            p += 2;
        } else {
            out[j++] = *p;
        }
    }
    while (j > 1 && out[j - 1] == '/') j--;
    out[j] = 0;
    return j ? 0 : -1;
}

static void trim(char *s) {
    size_t n = strlen(s);
    while (n && isspace((unsigned char)s[n - 1])) s[--n] = 0;
    size_t i = 0;
    while (s[i] && isspace((unsigned char)s[i])) i++;
    memmove(s, s + i, n - i + 1);
}

static int read_config(const char *resources, Config *cfg, char *err, size_t en) {
    char path[PATH_MAX + 32], line[PATH_MAX + 64];
    snprintf(path, sizeof path, "%s/%s", resources, CONFIG_FILE);
    FILE *f = fopen(path, "r");
    if (!f) {
        snprintf(err, en, "cannot read %s", path);
        return -1;
    }
    memset(cfg, 0, sizeof *cfg);
    while (fgets(line, sizeof line, f)) {
        char *eq = strchr(line, '=');
        if (line[0] == '#' || !eq) continue;
        *eq = 0;
        char *key = line, *val = eq + 1;
        trim(key);
        trim(val);
        if (strcmp(key, "python") == 0) snprintf(cfg->python, sizeof cfg->python, "%s", val);
        else if (strcmp(key, "libpython") == 0) snprintf(cfg->libpython, sizeof cfg->libpython, "%s", val);
        else if (strcmp(key, "executable") == 0) snprintf(cfg->executable, sizeof cfg->executable, "%s", val);
    }
    fclose(f);
    if (!cfg->python[0] || !cfg->libpython[0] || !cfg->executable[0]) {
        snprintf(err, en, "%s: needs the keys python, libpython and executable", path);
        return -1;
    }
    return 0;
}

/* "3.11.7" and "3.11.2 (main, ...)" agree on 3.11 */
static int same_minor(const char *want, const char *have) {
    int a = -1, b = -1, c = -2, d = -2;
    return sscanf(want, "%d.%d", &a, &b) == 2 && sscanf(have, "%d.%d", &c, &d) == 2 && a == c &&
           b == d;
}

static int resolve_python(void *lib, char *err, size_t en) {
#define RESOLVE(field, name)                                                                  \
    if (!(*(void **)&Py.field = dlsym(lib, #name))) {                                          \
        snprintf(err, en, "Python C API function %s not found", #name);                        \
        return -1;                                                                             \
    }
    RESOLVE(IsInitialized, Py_IsInitialized)
    RESOLVE(GetVersion, Py_GetVersion)
    RESOLVE(ConfigInitIsolated, PyConfig_InitIsolatedConfig)
    RESOLVE(ConfigSetBytesString, PyConfig_SetBytesString)
    RESOLVE(ConfigClear, PyConfig_Clear)
    RESOLVE(InitializeFromConfig, Py_InitializeFromConfig)
    RESOLVE(StatusException, PyStatus_Exception)
    RESOLVE(SaveThread, PyEval_SaveThread)
    RESOLVE(RestoreThread, PyEval_RestoreThread)
    RESOLVE(GILStateEnsure, PyGILState_Ensure)
    RESOLVE(ThreadStateClear, PyThreadState_Clear)
    RESOLVE(ThreadStateDeleteCurrent, PyThreadState_DeleteCurrent)
#undef RESOLVE
    return 0;
}

#define REPOINT "; if that environment moved, set libpython and executable in the FMU's " \
    "resources/mdof_python.txt to its new place, or rebuild the FMU (docs/hosts.md)"

static int start_python(const Config *cfg, char *err, size_t en) {
    void *lib = RTLD_DEFAULT;
    if (!dlsym(RTLD_DEFAULT, "Py_IsInitialized")) { /* a host without Python */
        lib = dlopen(cfg->libpython, RTLD_NOW | RTLD_GLOBAL);
        if (!lib) {
            snprintf(err, en, "this FMU needs Python %s: %s" REPOINT, cfg->python, dlerror());
            return -1;
        }
        if (access(cfg->executable, X_OK) != 0) { /* the build environment is gone */
            snprintf(err, en, "this FMU needs the Python environment of its build: %s not found"
                     REPOINT, cfg->executable);
            return -1;
        }
    }
    if (resolve_python(lib, err, en)) return -1;
    if (!same_minor(cfg->python, Py.GetVersion())) {
        snprintf(err, en, "this FMU needs Python %s, the process has Python %s", cfg->python,
                 Py.GetVersion());
        return -1;
    }
    if (Py.IsInitialized()) return 0;

    PyConfig config;
    Py.ConfigInitIsolated(&config);
    PyStatus st = Py.ConfigSetBytesString(&config, &config.program_name, cfg->executable);
    if (!Py.StatusException(st)) st = Py.InitializeFromConfig(&config);
    Py.ConfigClear(&config);
    if (Py.StatusException(st)) {
        snprintf(err, en, "Python %s (%s) failed to start: %s", cfg->python, cfg->executable,
                 st.err_msg ? st.err_msg : "unknown error");
        return -1;
    }
    pthread_key_create(&thread_key, thread_exit);
    pthread_setspecific(thread_key, &init_thread_slot);
    Py.SaveThread(); /* the init thread keeps its thread state; the GIL is free */
    owned = 1;
    const char *self = own_path(); /* pin: thread_exit must outlive any dlclose of the host */
    if (!self || !dlopen(self, RTLD_NOW | RTLD_NOLOAD | RTLD_NODELETE)) {
        snprintf(err, en, "cannot pin the FMU binary: %s", dlerror());
        return -1;
    }
    return 0;
}

static int load_pythonfmu(char *err, size_t en) {
    char path[PATH_MAX];
    const char *self = own_path();
    if (!self) {
        snprintf(err, en, "dladdr cannot locate the FMU binary");
        return -1;
    }
    snprintf(path, sizeof path, "%s", self);
    char *slash = strrchr(path, '/');
    snprintf(slash ? slash + 1 : path, sizeof path - (size_t)(slash ? slash + 1 - path : 0), "%s",
             PYTHONFMU_LIB);
    void *lib = dlopen(path, RTLD_NOW | RTLD_LOCAL | (owned ? RTLD_NODELETE : 0));
    if (!lib) {
        snprintf(err, en, "cannot load pythonfmu's library: %s", dlerror());
        return -1;
    }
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
    *(void **)&P.finalizePythonInterpreter = dlsym(lib, "finalizePythonInterpreter");
    pythonfmu = lib;
    atexit(at_exit); /* runs before lib's static destructors (loading succeeds once per shim) */
    return 0;
}

static int load(fmi2String resource_uri, char *err, size_t en) {
    char resources[PATH_MAX];
    Config cfg;
    if (uri_to_path(resource_uri, resources, sizeof resources)) {
        snprintf(err, en, "unusable fmuResourceLocation '%s'", resource_uri ? resource_uri : "(null)");
        return -1;
    }
    if (read_config(resources, &cfg, err, en) || start_python(&cfg, err, en)) return -1;
    return load_pythonfmu(err, en);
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
    return P.fmi2Instantiate(name, type, guid, uri, functions, visible, loggingOn);
}

void fmi2FreeInstance(fmi2Component c) {
    if (!loaded) return;
    ensure_thread();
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

/* python_embed.h: the part of the FMI 2 and FMI 3 shims that finds or starts Python
 * (included by fmi2_shim.c and fmi3_shim.c only; every function is static).
 *
 * It reads resources/mdof_python.txt, uses the host's Python C API if the process has one, else
 * dlopens the named libpython (RTLD_GLOBAL) and starts an isolated interpreter whose program
 * name is the build environment's python; it keeps one Python thread state per host thread
 * while it owns the interpreter, and opens pythonfmu's library from the shim's own folder. The
 * exit handler calls pythonfmu's finalizePythonInterpreter() before pythonfmu's static
 * destructors run. Why each step: the comment at the top of fmi2_shim.c and docs/hosts.md.
 */
#ifndef MDOF_PYTHON_EMBED_H
#define MDOF_PYTHON_EMBED_H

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

#define CONFIG_FILE "mdof_python.txt"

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
static int loaded;        /* pythonfmu's library is loaded, its functions found */
static int owned;         /* this shim initialized the interpreter */
static pthread_key_t thread_key;

typedef struct {
    PyThreadState *ts;
} ThreadSlot;
static ThreadSlot init_thread_slot; /* marks the thread that initialized Python (keeps its own) */

/* ---------------------------------------------------------------------------------------- */
/* Instances before the end of their initialization (instantiated or reset): the only time a  */
/* parameter can be set, so the only time a set may be refused for its range. The shims ask  */
/* the adapter (src/fmu_kit/binding.py, _set_refused) after a set on these only, so a set of  */
/* inputs while stepping costs nothing more.                                                  */

static pthread_mutex_t configuring_lock = PTHREAD_MUTEX_INITIALIZER;
static void **configuring;
static size_t n_configuring, cap_configuring;

static void configuring_set(void *c, int on) {
    size_t i;
    if (!c) return;
    pthread_mutex_lock(&configuring_lock);
    for (i = 0; i < n_configuring && configuring[i] != c; i++) {}
    if (!on && i < n_configuring) {
        configuring[i] = configuring[--n_configuring];
    } else if (on && i == n_configuring) {
        if (n_configuring == cap_configuring) {
            size_t cap = cap_configuring ? 2 * cap_configuring : 16;
            void **grown = realloc(configuring, cap * sizeof *grown);
            if (grown) {
                configuring = grown;
                cap_configuring = cap;
            }
        }
        if (n_configuring < cap_configuring) configuring[n_configuring++] = c;
    }
    pthread_mutex_unlock(&configuring_lock);
}

static int is_configuring(void *c) {
    size_t i;
    int found = 0;
    if (!n_configuring) return 0; /* stepping: no lock, nothing to ask */
    pthread_mutex_lock(&configuring_lock);
    for (i = 0; i < n_configuring && !found; i++) found = configuring[i] == c;
    pthread_mutex_unlock(&configuring_lock);
    return found;
}

/* after fmi2/fmi3ExitInitializationMode: ok or warning (0, 1 in both standards) ends it */
static int initialized(void *c, int status) {
    if (status <= 1) configuring_set(c, 0);
    return status;
}

/* hidden value reference of the adapters: 1 if a value set since the last read was outside its
 * port's range (keep equal to VR_SET_REFUSED in fmi2_slave.py and fmi3_slave.py) */
#define VR_SET_REFUSED 0x7FFFFF02u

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

static void forget_functions(void); /* each shim: clear its table of pythonfmu's functions */
static void (*finalize_python_interpreter)(void); /* pythonfmu's, found by load_pythonfmu */

static void at_exit(void) { /* at exit(), or when the host dlcloses this shim */
    if (finalize_python_interpreter) finalize_python_interpreter();
    if (pythonfmu && !owned) {
        dlclose(pythonfmu);
        pythonfmu = NULL;
        finalize_python_interpreter = NULL;
        forget_functions();
        loaded = 0;
    }
}

/* This shim's own file name (dladdr on a static object of it: no interposition). */
static const char own_anchor = 0;
static const char *own_path(void) {
    Dl_info info;
    return dladdr(&own_anchor, &info) ? info.dli_fname : NULL;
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

/* dlopen pythonfmu's library `name` from this shim's folder (RTLD_LOCAL; pinned when the shim
 * owns the interpreter) and register the exit handler; NULL and a message in err on failure. */
static void *open_pythonfmu(const char *name, char *path, size_t pn, char *err, size_t en) {
    const char *self = own_path();
    if (!self) {
        snprintf(err, en, "dladdr cannot locate the FMU binary");
        return NULL;
    }
    snprintf(path, pn, "%s", self);
    char *slash = strrchr(path, '/');
    snprintf(slash ? slash + 1 : path, pn - (size_t)(slash ? slash + 1 - path : 0), "%s", name);
    void *lib = dlopen(path, RTLD_NOW | RTLD_LOCAL | (owned ? RTLD_NODELETE : 0));
    if (!lib) snprintf(err, en, "cannot load pythonfmu's library: %s", dlerror());
    return lib;
}

/* read resources/mdof_python.txt and find or start the Python it names; `location` is FMI 2's
 * fmuResourceLocation (a URI: is_uri = 1) or FMI 3's resourcePath (a plain path: is_uri = 0) */
static int find_python(const char *location, int is_uri, char *err, size_t en) {
    char resources[PATH_MAX];
    Config cfg;
    int bad = !location || !location[0];
    if (!bad && is_uri) {
        bad = uri_to_path(location, resources, sizeof resources) != 0;
    } else if (!bad) {
        size_t n = strlen(location);
        while (n > 1 && location[n - 1] == '/') n--;
        bad = n >= sizeof resources;
        if (!bad) {
            memcpy(resources, location, n);
            resources[n] = 0;
        }
    }
    if (bad) {
        snprintf(err, en, "unusable %s '%s'", is_uri ? "fmuResourceLocation" : "resourcePath",
                 location ? location : "(null)");
        return -1;
    }
    if (read_config(resources, &cfg, err, en) || start_python(&cfg, err, en)) return -1;
    return 0;
}

#endif

/* Types2 (and Once2): an FMI 2.0 Co-Simulation test FMU, see README.md.
 *
 * Compile-time definitions (passed by build.py):
 *   MODEL_GUID   the guid of modelDescription.xml (string literal)
 *   ONCE_ONLY    defined for the Once2 variant (canBeInstantiatedOnlyOncePerProcess)
 *
 * State machine: FMI 2.0.4 standard, section 4.2.4 "State Machine of Calling
 * Sequence from Master to Slave" (figure and table of allowed calls per state),
 * together with section 2.1.3 "Status Returned by Functions" (fmi2Error: only
 * fmi2GetXXX for debugging, fmi2Reset, fmi2FreeInstance and fmi2SetFMUstate may
 * follow; fmi2Fatal: no further call at all). A call the table does not allow in
 * the current state returns fmi2Error, is written to the call log as
 * "FORBIDDEN <function> <state>" and, as the standard requires for fmi2Error,
 * moves the instance to state Error.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "calllog.h"

#ifndef MODEL_GUID
#error MODEL_GUID must be defined
#endif

/* ---- value references (one number space for all types) ---- */
enum {
    VR_K = 0, VR_Y0 = 1, VR_Y = 2, VR_U = 3, VR_U_COPY = 4, VR_INIT_OUT = 5,
    VR_X_CM = 6, VR_X_MM = 7, VR_TIME_S = 8,
    VR_TERMINATE_AT = 9, VR_DISCARD_AT = 10, VR_ERROR_AT = 11, VR_FATAL_AT = 12,
    VR_I_STEP = 20, VR_COUNTER = 21, VR_I_IN = 22, VR_I_COPY = 23,
    VR_TOGGLE_ENABLED = 30, VR_TOGGLE = 31, VR_B_IN = 32, VR_B_COPY = 33,
    VR_S_PAR = 40, VR_S_ECHO = 41, VR_S_IN = 42, VR_S_COPY = 43, VR_LOGFILE = 44,
    VR_E_PAR = 50, VR_MODE = 51, VR_E_IN = 52, VR_E_COPY = 53
};

/* ---- states of section 4.2.4 (bit masks) ---- */
typedef enum {
    S_INSTANTIATED = 1 << 0,
    S_INIT = 1 << 1,
    S_STEP_COMPLETE = 1 << 2,
    S_STEP_IN_PROGRESS = 1 << 3, /* never entered: doStep is synchronous */
    S_STEP_FAILED = 1 << 4,
    S_STEP_CANCELED = 1 << 5,    /* never entered */
    S_TERMINATED = 1 << 6,
    S_ERROR = 1 << 7,
    S_FATAL = 1 << 8
} State;

/* Allowed states per function, from the table of section 4.2.4 (Co-Simulation
 * columns). fmi2GetTypesPlatform and fmi2GetVersion take no instance. */
#define M_SET_DEBUG_LOGGING (S_INSTANTIATED | S_INIT | S_STEP_COMPLETE | S_STEP_IN_PROGRESS \
                             | S_STEP_FAILED | S_STEP_CANCELED | S_TERMINATED | S_ERROR)
#define M_FREE_INSTANCE (S_INSTANTIATED | S_INIT | S_STEP_COMPLETE | S_STEP_FAILED \
                         | S_STEP_CANCELED | S_TERMINATED | S_ERROR)
#define M_RESET M_FREE_INSTANCE
#define M_FMU_STATE M_FREE_INSTANCE
#define M_SETUP_EXPERIMENT S_INSTANTIATED
#define M_ENTER_INIT S_INSTANTIATED
#define M_EXIT_INIT S_INIT
#define M_TERMINATE (S_STEP_COMPLETE | S_STEP_FAILED)
#define M_GET (S_INIT | S_STEP_COMPLETE | S_STEP_FAILED | S_STEP_CANCELED | S_TERMINATED | S_ERROR)
#define M_SET (S_INSTANTIATED | S_INIT | S_STEP_COMPLETE)
#define M_DIRECTIONAL_DERIVATIVE M_GET
#define M_SET_INPUT_DERIVATIVES (S_INSTANTIATED | S_INIT | S_STEP_COMPLETE)
#define M_GET_OUTPUT_DERIVATIVES (S_STEP_COMPLETE | S_STEP_FAILED | S_STEP_CANCELED | S_TERMINATED | S_ERROR)
#define M_DO_STEP S_STEP_COMPLETE
#define M_CANCEL_STEP S_STEP_IN_PROGRESS
#define M_GET_STATUS (S_STEP_COMPLETE | S_STEP_IN_PROGRESS | S_STEP_FAILED | S_TERMINATED)

/* ---- the model ---- */
typedef struct {
    State state;
    double time;
    double k, y0, y, u, init_out, x_cm;
    double terminate_at, discard_at, error_at, fatal_at;
    int i_step, counter, i_in;
    int toggle_enabled, toggle, b_in;
    char *s_par, *s_in, *logfile;
    int e_par, mode, e_in;
    int terminated;          /* fmi2Terminated status */
    double last_successful;  /* fmi2LastSuccessfulTime status */
} Values;

typedef struct {
    Values v;
    int discard_done;        /* the discard_at discard happens once per run (not in FMU state) */
    int stop_time_defined;
    double stop_time;
    char *instance_name;
    const fmi2CallbackFunctions *cb;
    int logging_on;
    CallLog log;
} Instance;

static int live_instances = 0;

static const char *state_name(State s) {
    switch (s) {
        case S_INSTANTIATED: return "Instantiated";
        case S_INIT: return "InitializationMode";
        case S_STEP_COMPLETE: return "StepComplete";
        case S_STEP_IN_PROGRESS: return "StepInProgress";
        case S_STEP_FAILED: return "StepFailed";
        case S_STEP_CANCELED: return "StepCanceled";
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

/* The status a function returns also decides the next state (section 2.1.3). */
static fmi2Status finish(Instance *c, const char *fn, fmi2Status status, const char *extra) {
    if (status == fmi2Error) c->v.state = S_ERROR;
    if (status == fmi2Fatal) c->v.state = S_FATAL;
    if (extra && extra[0])
        calllog_line(&c->log, "%s %s %s", fn, status_name(status), extra);
    else
        calllog_line(&c->log, "%s %s", fn, status_name(status));
    return status;
}

/* Returns 1 (and records the call) if fn is not allowed in the current state. */
static int forbidden(Instance *c, const char *fn, int allowed) {
    char text[256];
    if (c->v.state & allowed) return 0;
    calllog_line(&c->log, "FORBIDDEN %s %s", fn, state_name(c->v.state));
    snprintf(text, sizeof(text), "%s: not allowed in state %s", fn, state_name(c->v.state));
    message(c, fmi2Error, text);
    if (c->v.state != S_FATAL) c->v.state = S_ERROR;
    return 1;
}

/* ---- variables ---- */
typedef enum { T_REAL, T_INTEGER, T_BOOLEAN, T_STRING } Type;
typedef enum { K_PARAMETER, K_INPUT, K_OUTPUT_EXACT, K_OUTPUT_CALCULATED } Kind;

static int describe(fmi2ValueReference vr, Type *type, Kind *kind) {
    switch (vr) {
        case VR_K: case VR_Y0: case VR_TERMINATE_AT: case VR_DISCARD_AT: case VR_ERROR_AT:
        case VR_FATAL_AT: *type = T_REAL; *kind = K_PARAMETER; return 1;
        case VR_U: case VR_X_CM: *type = T_REAL; *kind = K_INPUT; return 1;
        case VR_Y: case VR_U_COPY: case VR_INIT_OUT: case VR_X_MM: case VR_TIME_S:
            *type = T_REAL; *kind = K_OUTPUT_CALCULATED; return 1;
        case VR_I_STEP: case VR_E_PAR: *type = T_INTEGER; *kind = K_PARAMETER; return 1;
        case VR_I_IN: case VR_E_IN: *type = T_INTEGER; *kind = K_INPUT; return 1;
        case VR_COUNTER: *type = T_INTEGER; *kind = K_OUTPUT_EXACT; return 1;
        case VR_I_COPY: case VR_MODE: case VR_E_COPY:
            *type = T_INTEGER; *kind = K_OUTPUT_CALCULATED; return 1;
        case VR_TOGGLE_ENABLED: *type = T_BOOLEAN; *kind = K_PARAMETER; return 1;
        case VR_B_IN: *type = T_BOOLEAN; *kind = K_INPUT; return 1;
        case VR_TOGGLE: *type = T_BOOLEAN; *kind = K_OUTPUT_EXACT; return 1;
        case VR_B_COPY: *type = T_BOOLEAN; *kind = K_OUTPUT_CALCULATED; return 1;
        case VR_S_PAR: case VR_LOGFILE: *type = T_STRING; *kind = K_PARAMETER; return 1;
        case VR_S_IN: *type = T_STRING; *kind = K_INPUT; return 1;
        case VR_S_ECHO: case VR_S_COPY: *type = T_STRING; *kind = K_OUTPUT_CALCULATED; return 1;
        default: return 0;
    }
}

/* Footnotes of the table in section 4.2.4: which variables fmi2SetXXX may set.
 * Instantiated: variability != constant and initial exact/approx (parameters,
 * inputs, outputs with initial="exact"); Initialization Mode: initial exact or
 * causality input; StepComplete: inputs and tunable parameters (there are none). */
static int settable(const Instance *c, Kind kind) {
    switch (c->v.state) {
        case S_INSTANTIATED: return kind != K_OUTPUT_CALCULATED;
        case S_INIT: return kind != K_OUTPUT_CALCULATED;
        case S_STEP_COMPLETE: return kind == K_INPUT;
        default: return 0;
    }
}

static void set_defaults(Values *v) {
    v->time = 0.0;
    v->k = 2.0; v->y0 = 1.0; v->y = 1.0; v->u = 0.0; v->init_out = 1.0; v->x_cm = 0.0;
    v->terminate_at = -1.0; v->discard_at = -1.0; v->error_at = -1.0; v->fatal_at = -1.0;
    v->i_step = 1; v->counter = 0; v->i_in = 0;
    v->toggle_enabled = 1; v->toggle = 0; v->b_in = 0;
    v->s_par = cfmu_strdup("hello"); v->s_in = cfmu_strdup(""); v->logfile = cfmu_strdup("");
    v->e_par = 2; v->mode = 2; v->e_in = 1;
    v->terminated = 0;
    v->last_successful = 0.0;
}

static void free_strings(Values *v) {
    free(v->s_par); free(v->s_in); free(v->logfile);
    v->s_par = v->s_in = v->logfile = NULL;
}

static void copy_values(Values *dst, const Values *src) {
    *dst = *src;
    dst->s_par = cfmu_strdup(src->s_par);
    dst->s_in = cfmu_strdup(src->s_in);
    dst->logfile = cfmu_strdup(src->logfile);
}

/* Values that Initialization Mode computes from parameters and inputs. While
 * the instance is in Initialization Mode they follow every fmi2SetXXX; they are
 * frozen by fmi2ExitInitializationMode. */
static void initial_equations(Values *v) {
    v->y = v->y0;
    v->init_out = 2.0 * v->u + 1.0;
    v->mode = v->e_par;
}

static double real_value(const Instance *c, fmi2ValueReference vr) {
    const Values *v = &c->v;
    switch (vr) {
        case VR_K: return v->k;
        case VR_Y0: return v->y0;
        case VR_Y: return v->y;
        case VR_U: return v->u;
        case VR_U_COPY: return v->u;
        case VR_INIT_OUT: return v->init_out;
        case VR_X_CM: return v->x_cm;
        case VR_X_MM: return 10.0 * v->x_cm;
        case VR_TIME_S: return v->time;
        case VR_TERMINATE_AT: return v->terminate_at;
        case VR_DISCARD_AT: return v->discard_at;
        case VR_ERROR_AT: return v->error_at;
        case VR_FATAL_AT: return v->fatal_at;
    }
    return 0.0;
}

static int integer_value(const Instance *c, fmi2ValueReference vr) {
    const Values *v = &c->v;
    switch (vr) {
        case VR_I_STEP: return v->i_step;
        case VR_COUNTER: return v->counter;
        case VR_I_IN: return v->i_in;
        case VR_I_COPY: return v->i_in;
        case VR_E_PAR: return v->e_par;
        case VR_MODE: return v->mode;
        case VR_E_IN: return v->e_in;
        case VR_E_COPY: return v->e_in;
    }
    return 0;
}

static int boolean_value(const Instance *c, fmi2ValueReference vr) {
    const Values *v = &c->v;
    switch (vr) {
        case VR_TOGGLE_ENABLED: return v->toggle_enabled;
        case VR_TOGGLE: return v->toggle;
        case VR_B_IN: return v->b_in;
        case VR_B_COPY: return v->b_in;
    }
    return 0;
}

static const char *string_value(const Instance *c, fmi2ValueReference vr) {
    const Values *v = &c->v;
    switch (vr) {
        case VR_S_PAR: return v->s_par;
        case VR_S_ECHO: return v->s_par;
        case VR_S_IN: return v->s_in;
        case VR_S_COPY: return v->s_in;
        case VR_LOGFILE: return v->logfile;
    }
    return "";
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
    if (fmuType != fmi2CoSimulation) {
        if (logger) logger(env, name, fmi2Error, "logStatusError", "only Co-Simulation is supported");
        return NULL;
    }
    if (!fmuGUID || strcmp(fmuGUID, MODEL_GUID) != 0) {
        if (logger) logger(env, name, fmi2Error, "logStatusError", "wrong GUID %s, expected %s",
                           fmuGUID ? fmuGUID : "(null)", MODEL_GUID);
        return NULL;
    }
#ifdef ONCE_ONLY
    if (live_instances > 0) {
        if (logger) logger(env, name, fmi2Error, "logStatusError",
                           "canBeInstantiatedOnlyOncePerProcess: an instance already exists");
        return NULL;
    }
#endif
    c = (Instance *)calloc(1, sizeof(Instance));
    if (!c) return NULL;
    c->instance_name = cfmu_strdup(name);
    c->cb = functions;
    c->logging_on = loggingOn;
    calllog_init(&c->log);
    set_defaults(&c->v);
    c->v.state = S_INSTANTIATED;
    live_instances++;
    calllog_line(&c->log, "fmi2Instantiate");
    return c;
}

void fmi2FreeInstance(fmi2Component comp) {
    Instance *c = (Instance *)comp;
    if (!c) return;
    /* After fmi2Fatal the standard allows no call at all; the call is recorded
     * but the memory is released anyway. */
    if (!forbidden(c, "fmi2FreeInstance", M_FREE_INSTANCE))
        calllog_line(&c->log, "fmi2FreeInstance");
    calllog_close(&c->log);
    free_strings(&c->v);
    free(c->instance_name);
    free(c);
    live_instances--;
}

fmi2Status fmi2SetDebugLogging(fmi2Component comp, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    Instance *c = (Instance *)comp;
    (void)nCategories;
    (void)categories;
    if (!c) return fmi2Error;
    if (forbidden(c, "fmi2SetDebugLogging", M_SET_DEBUG_LOGGING)) return fmi2Error;
    c->logging_on = loggingOn;
    return finish(c, "fmi2SetDebugLogging", fmi2OK, NULL);
}

fmi2Status fmi2SetupExperiment(fmi2Component comp, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    Instance *c = (Instance *)comp;
    char extra[96];
    (void)toleranceDefined;
    (void)tolerance;
    if (!c) return fmi2Error;
    if (forbidden(c, "fmi2SetupExperiment", M_SETUP_EXPERIMENT)) return fmi2Error;
    c->v.time = startTime;
    c->v.last_successful = startTime;
    c->stop_time_defined = stopTimeDefined;
    c->stop_time = stopTime;
    snprintf(extra, sizeof(extra), "start=%.17g", startTime);
    return finish(c, "fmi2SetupExperiment", fmi2OK, extra);
}

fmi2Status fmi2EnterInitializationMode(fmi2Component comp) {
    Instance *c = (Instance *)comp;
    if (!c) return fmi2Error;
    if (forbidden(c, "fmi2EnterInitializationMode", M_ENTER_INIT)) return fmi2Error;
    c->v.state = S_INIT;
    initial_equations(&c->v);
    return finish(c, "fmi2EnterInitializationMode", fmi2OK, NULL);
}

fmi2Status fmi2ExitInitializationMode(fmi2Component comp) {
    Instance *c = (Instance *)comp;
    if (!c) return fmi2Error;
    if (forbidden(c, "fmi2ExitInitializationMode", M_EXIT_INIT)) return fmi2Error;
    initial_equations(&c->v);
    c->v.state = S_STEP_COMPLETE;
    finish(c, "fmi2ExitInitializationMode", fmi2OK, NULL);
    calllog_stop_buffering(&c->log);
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component comp) {
    Instance *c = (Instance *)comp;
    if (!c) return fmi2Error;
    if (forbidden(c, "fmi2Terminate", M_TERMINATE)) return fmi2Error;
    c->v.state = S_TERMINATED;
    return finish(c, "fmi2Terminate", fmi2OK, NULL);
}

fmi2Status fmi2Reset(fmi2Component comp) {
    Instance *c = (Instance *)comp;
    char *logfile;
    if (!c) return fmi2Error;
    if (forbidden(c, "fmi2Reset", M_RESET)) return fmi2Error;
    /* The log file stays open: the log records the whole life of the instance. */
    logfile = cfmu_strdup(c->v.logfile);
    free_strings(&c->v);
    set_defaults(&c->v);
    free(c->v.logfile);
    c->v.logfile = logfile;
    c->discard_done = 0;
    c->stop_time_defined = 0;
    c->v.state = S_INSTANTIATED;
    return finish(c, "fmi2Reset", fmi2OK, NULL);
}

/* ---- getters ---- */
#define GET_PROLOGUE(NAME, TYPE)                                                     \
    Instance *c = (Instance *)comp;                                                  \
    size_t i;                                                                        \
    Type type;                                                                       \
    Kind kind;                                                                       \
    char extra[512];                                                                 \
    if (!c) return fmi2Error;                                                        \
    calllog_vrs(extra, sizeof(extra), vr, nvr);                                      \
    if (forbidden(c, NAME, M_GET)) return fmi2Error;                                 \
    if (nvr > 0 && (!vr || !value)) return finish(c, NAME, fmi2Error, "NULL argument"); \
    for (i = 0; i < nvr; i++) {                                                      \
        if (!describe(vr[i], &type, &kind) || type != TYPE) {                        \
            message(c, fmi2Error, NAME ": unknown value reference");                 \
            return finish(c, NAME, fmi2Error, extra);                                \
        }                                                                            \
    }

fmi2Status fmi2GetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    GET_PROLOGUE("fmi2GetReal", T_REAL)
    for (i = 0; i < nvr; i++) value[i] = real_value(c, vr[i]);
    return finish(c, "fmi2GetReal", fmi2OK, extra);
}

fmi2Status fmi2GetInteger(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
    GET_PROLOGUE("fmi2GetInteger", T_INTEGER)
    for (i = 0; i < nvr; i++) value[i] = integer_value(c, vr[i]);
    return finish(c, "fmi2GetInteger", fmi2OK, extra);
}

fmi2Status fmi2GetBoolean(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
    GET_PROLOGUE("fmi2GetBoolean", T_BOOLEAN)
    for (i = 0; i < nvr; i++) value[i] = boolean_value(c, vr[i]) ? fmi2True : fmi2False;
    return finish(c, "fmi2GetBoolean", fmi2OK, extra);
}

fmi2Status fmi2GetString(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
    GET_PROLOGUE("fmi2GetString", T_STRING)
    for (i = 0; i < nvr; i++) value[i] = string_value(c, vr[i]);
    return finish(c, "fmi2GetString", fmi2OK, extra);
}

/* ---- setters ---- */
#define SET_PROLOGUE(NAME, TYPE)                                                     \
    Instance *c = (Instance *)comp;                                                  \
    size_t i;                                                                        \
    Type type;                                                                       \
    Kind kind;                                                                       \
    char extra[512];                                                                 \
    if (!c) return fmi2Error;                                                        \
    calllog_vrs(extra, sizeof(extra), vr, nvr);                                      \
    if (forbidden(c, NAME, M_SET)) return fmi2Error;                                 \
    if (nvr > 0 && (!vr || !value)) return finish(c, NAME, fmi2Error, "NULL argument"); \
    for (i = 0; i < nvr; i++) {                                                      \
        if (!describe(vr[i], &type, &kind) || type != TYPE) {                        \
            message(c, fmi2Error, NAME ": unknown value reference");                 \
            return finish(c, NAME, fmi2Error, extra);                                \
        }                                                                            \
        if (!settable(c, kind)) {                                                    \
            calllog_line(&c->log, "FORBIDDEN %s %s vr=%u", NAME,                     \
                         state_name(c->v.state), vr[i]);                             \
            message(c, fmi2Error, NAME ": variable may not be set in this state");   \
            c->v.state = S_ERROR;                                                    \
            return fmi2Error;                                                        \
        }                                                                            \
    }

#define SET_EPILOGUE(NAME)                            \
    if (c->v.state == S_INIT) initial_equations(&c->v); \
    return finish(c, NAME, fmi2OK, extra);

fmi2Status fmi2SetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    SET_PROLOGUE("fmi2SetReal", T_REAL)
    for (i = 0; i < nvr; i++) {
        Values *v = &c->v;
        double x = value[i];
        switch (vr[i]) {
            case VR_K: v->k = x; break;
            case VR_Y0: v->y0 = x; break;
            case VR_U: v->u = x; break;
            case VR_X_CM: v->x_cm = x; break;
            case VR_TERMINATE_AT: v->terminate_at = x; break;
            case VR_DISCARD_AT: v->discard_at = x; break;
            case VR_ERROR_AT: v->error_at = x; break;
            case VR_FATAL_AT: v->fatal_at = x; break;
            default: break;
        }
    }
    SET_EPILOGUE("fmi2SetReal")
}

fmi2Status fmi2SetInteger(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]) {
    SET_PROLOGUE("fmi2SetInteger", T_INTEGER)
    for (i = 0; i < nvr; i++) {
        Values *v = &c->v;
        int x = value[i];
        if ((vr[i] == VR_E_PAR || vr[i] == VR_E_IN) && (x < 1 || x > 3)) {
            message(c, fmi2Error, "fmi2SetInteger: enumeration value out of range 1..3");
            return finish(c, "fmi2SetInteger", fmi2Error, extra);
        }
        switch (vr[i]) {
            case VR_I_STEP: v->i_step = x; break;
            case VR_COUNTER: v->counter = x; break;
            case VR_I_IN: v->i_in = x; break;
            case VR_E_PAR: v->e_par = x; break;
            case VR_E_IN: v->e_in = x; break;
            default: break;
        }
    }
    SET_EPILOGUE("fmi2SetInteger")
}

fmi2Status fmi2SetBoolean(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[]) {
    SET_PROLOGUE("fmi2SetBoolean", T_BOOLEAN)
    for (i = 0; i < nvr; i++) {
        Values *v = &c->v;
        int x = value[i] ? 1 : 0;
        switch (vr[i]) {
            case VR_TOGGLE_ENABLED: v->toggle_enabled = x; break;
            case VR_TOGGLE: v->toggle = x; break;
            case VR_B_IN: v->b_in = x; break;
            default: break;
        }
    }
    SET_EPILOGUE("fmi2SetBoolean")
}

fmi2Status fmi2SetString(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
    SET_PROLOGUE("fmi2SetString", T_STRING)
    for (i = 0; i < nvr; i++) {
        Values *v = &c->v;
        char **slot = vr[i] == VR_S_PAR ? &v->s_par : vr[i] == VR_S_IN ? &v->s_in : &v->logfile;
        free(*slot);
        *slot = cfmu_strdup(value[i]);
        if (vr[i] == VR_LOGFILE) calllog_open(&c->log, v->logfile);
    }
    SET_EPILOGUE("fmi2SetString")
}

/* ---- FMU state (canGetAndSetFMUstate) ---- */
fmi2Status fmi2GetFMUstate(fmi2Component comp, fmi2FMUstate *FMUstate) {
    Instance *c = (Instance *)comp;
    Values *copy;
    if (!c) return fmi2Error;
    if (forbidden(c, "fmi2GetFMUstate", M_FMU_STATE)) return fmi2Error;
    if (!FMUstate) return finish(c, "fmi2GetFMUstate", fmi2Error, "NULL argument");
    copy = (Values *)*FMUstate;
    if (copy) free_strings(copy);
    else copy = (Values *)calloc(1, sizeof(Values));
    if (!copy) return finish(c, "fmi2GetFMUstate", fmi2Error, "out of memory");
    copy_values(copy, &c->v);
    *FMUstate = copy;
    return finish(c, "fmi2GetFMUstate", fmi2OK, NULL);
}

/* Restores variables, time, status values and the state-machine state that were
 * current when the FMU state was taken (section 2.1.3: after fmi2Error the
 * simulation can be restarted from a state stored before). */
fmi2Status fmi2SetFMUstate(fmi2Component comp, fmi2FMUstate FMUstate) {
    Instance *c = (Instance *)comp;
    char *logfile;
    if (!c) return fmi2Error;
    if (forbidden(c, "fmi2SetFMUstate", M_FMU_STATE)) return fmi2Error;
    if (!FMUstate) return finish(c, "fmi2SetFMUstate", fmi2Error, "NULL argument");
    logfile = cfmu_strdup(c->v.logfile);
    free_strings(&c->v);
    copy_values(&c->v, (const Values *)FMUstate);
    free(c->v.logfile);
    c->v.logfile = logfile;
    return finish(c, "fmi2SetFMUstate", fmi2OK, NULL);
}

fmi2Status fmi2FreeFMUstate(fmi2Component comp, fmi2FMUstate *FMUstate) {
    Instance *c = (Instance *)comp;
    if (!c) return fmi2Error;
    if (forbidden(c, "fmi2FreeFMUstate", M_FMU_STATE)) return fmi2Error;
    if (FMUstate && *FMUstate) {
        free_strings((Values *)*FMUstate);
        free(*FMUstate);
        *FMUstate = NULL;
    }
    return finish(c, "fmi2FreeFMUstate", fmi2OK, NULL);
}

static fmi2Status unsupported(fmi2Component comp, const char *fn, int allowed) {
    Instance *c = (Instance *)comp;
    char text[160];
    if (!c) return fmi2Error;
    if (forbidden(c, fn, allowed)) return fmi2Error;
    snprintf(text, sizeof(text), "%s is not supported by this FMU", fn);
    message(c, fmi2Error, text);
    return finish(c, fn, fmi2Error, "unsupported");
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component comp, fmi2FMUstate FMUstate, size_t *size) {
    (void)FMUstate;
    (void)size;
    return unsupported(comp, "fmi2SerializedFMUstateSize", M_FMU_STATE);
}

fmi2Status fmi2SerializeFMUstate(fmi2Component comp, fmi2FMUstate FMUstate, fmi2Byte serializedState[],
                                 size_t size) {
    (void)FMUstate;
    (void)serializedState;
    (void)size;
    return unsupported(comp, "fmi2SerializeFMUstate", M_FMU_STATE);
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component comp, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate) {
    (void)serializedState;
    (void)size;
    (void)FMUstate;
    return unsupported(comp, "fmi2DeSerializeFMUstate", M_FMU_STATE);
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component comp, const fmi2ValueReference vUnknown_ref[],
                                        size_t nUnknown, const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
    (void)vUnknown_ref;
    (void)nUnknown;
    (void)vKnown_ref;
    (void)nKnown;
    (void)dvKnown;
    (void)dvUnknown;
    return unsupported(comp, "fmi2GetDirectionalDerivative", M_DIRECTIONAL_DERIVATIVE);
}

/* ---- Co-Simulation ---- */
fmi2Status fmi2SetRealInputDerivatives(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    (void)vr;
    (void)nvr;
    (void)order;
    (void)value;
    return unsupported(comp, "fmi2SetRealInputDerivatives", M_SET_INPUT_DERIVATIVES);
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
    (void)vr;
    (void)nvr;
    (void)order;
    (void)value;
    return unsupported(comp, "fmi2GetRealOutputDerivatives", M_GET_OUTPUT_DERIVATIVES);
}

static void advance(Values *v, double h) {
    v->time += h;
    v->y += v->k * h;
    v->counter += v->i_step;
    if (v->toggle_enabled) v->toggle = !v->toggle;
    v->mode = v->mode % 3 + 1;
}

static int reaches(double end, double at, double h) {
    return at >= 0.0 && end >= at - 1e-9 * h;
}

fmi2Status fmi2DoStep(fmi2Component comp, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    Instance *c = (Instance *)comp;
    Values *v;
    double t = currentCommunicationPoint, h = communicationStepSize, end = t + h;
    char extra[96], text[160];
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!c) return fmi2Error;
    v = &c->v;
    snprintf(extra, sizeof(extra), "t=%.17g h=%.17g", t, h);
    if (forbidden(c, "fmi2DoStep", M_DO_STEP)) return fmi2Error;
    if (!(h > 0.0)) {
        message(c, fmi2Error, "fmi2DoStep: communicationStepSize must be > 0");
        return finish(c, "fmi2DoStep", fmi2Error, extra);
    }
    if (fabs(t - v->time) > 1e-9 * (1.0 + fabs(t))) {
        snprintf(text, sizeof(text), "fmi2DoStep: currentCommunicationPoint %.17g is not the FMU time %.17g",
                 t, v->time);
        message(c, fmi2Error, text);
        return finish(c, "fmi2DoStep", fmi2Error, extra);
    }
    if (c->stop_time_defined && end > c->stop_time + 1e-9 * h) {
        message(c, fmi2Error, "fmi2DoStep: step ends after stopTime");
        return finish(c, "fmi2DoStep", fmi2Error, extra);
    }
    if (reaches(end, v->error_at, h)) {
        snprintf(text, sizeof(text), "error_at: step to %.17g reaches %.17g", end, v->error_at);
        message(c, fmi2Error, text);
        return finish(c, "fmi2DoStep", fmi2Error, extra);
    }
    if (reaches(end, v->fatal_at, h)) {
        snprintf(text, sizeof(text), "fatal_at: step to %.17g reaches %.17g", end, v->fatal_at);
        message(c, fmi2Fatal, text);
        return finish(c, "fmi2DoStep", fmi2Fatal, extra);
    }
    if (!c->discard_done && reaches(end, v->discard_at, h)) {
        c->discard_done = 1;
        v->last_successful = v->time;
        v->terminated = 0;
        v->state = S_STEP_FAILED;
        snprintf(text, sizeof(text), "discard_at: step to %.17g reaches %.17g", end, v->discard_at);
        message(c, fmi2Discard, text);
        return finish(c, "fmi2DoStep", fmi2Discard, extra);
    }
    if (reaches(end, v->terminate_at, h)) {
        double stop = end < v->terminate_at ? end : v->terminate_at;
        advance(v, stop - v->time);
        v->time = stop;
        v->last_successful = stop;
        v->terminated = 1;
        v->state = S_STEP_FAILED;
        snprintf(text, sizeof(text), "terminate_at: simulation ends at %.17g", stop);
        message(c, fmi2Discard, text);
        return finish(c, "fmi2DoStep", fmi2Discard, extra);
    }
    advance(v, h);
    v->time = end;
    v->last_successful = end;
    return finish(c, "fmi2DoStep", fmi2OK, extra);
}

fmi2Status fmi2CancelStep(fmi2Component comp) {
    Instance *c = (Instance *)comp;
    if (!c) return fmi2Error;
    if (forbidden(c, "fmi2CancelStep", M_CANCEL_STEP)) return fmi2Error;
    return finish(c, "fmi2CancelStep", fmi2OK, NULL);
}

fmi2Status fmi2GetStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Status *value) {
    Instance *c = (Instance *)comp;
    if (!c) return fmi2Error;
    if (forbidden(c, "fmi2GetStatus", M_GET_STATUS)) return fmi2Error;
    if (s != fmi2DoStepStatus || !value) return finish(c, "fmi2GetStatus", fmi2Discard, "unsupported kind");
    *value = fmi2OK; /* doStep never runs asynchronously */
    return finish(c, "fmi2GetStatus", fmi2OK, NULL);
}

fmi2Status fmi2GetRealStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Real *value) {
    Instance *c = (Instance *)comp;
    if (!c) return fmi2Error;
    if (forbidden(c, "fmi2GetRealStatus", M_GET_STATUS)) return fmi2Error;
    if (s != fmi2LastSuccessfulTime || !value)
        return finish(c, "fmi2GetRealStatus", fmi2Discard, "unsupported kind");
    *value = c->v.last_successful;
    return finish(c, "fmi2GetRealStatus", fmi2OK, "fmi2LastSuccessfulTime");
}

fmi2Status fmi2GetIntegerStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Integer *value) {
    Instance *c = (Instance *)comp;
    (void)s;
    (void)value;
    if (!c) return fmi2Error;
    if (forbidden(c, "fmi2GetIntegerStatus", M_GET_STATUS)) return fmi2Error;
    return finish(c, "fmi2GetIntegerStatus", fmi2Discard, "unsupported kind");
}

fmi2Status fmi2GetBooleanStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Boolean *value) {
    Instance *c = (Instance *)comp;
    if (!c) return fmi2Error;
    if (forbidden(c, "fmi2GetBooleanStatus", M_GET_STATUS)) return fmi2Error;
    if (s != fmi2Terminated || !value)
        return finish(c, "fmi2GetBooleanStatus", fmi2Discard, "unsupported kind");
    *value = c->v.terminated ? fmi2True : fmi2False;
    return finish(c, "fmi2GetBooleanStatus", fmi2OK, "fmi2Terminated");
}

fmi2Status fmi2GetStringStatus(fmi2Component comp, const fmi2StatusKind s, fmi2String *value) {
    Instance *c = (Instance *)comp;
    (void)s;
    (void)value;
    if (!c) return fmi2Error;
    if (forbidden(c, "fmi2GetStringStatus", M_GET_STATUS)) return fmi2Error;
    return finish(c, "fmi2GetStringStatus", fmi2Discard, "unsupported kind");
}

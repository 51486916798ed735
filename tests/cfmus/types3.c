/* Types3: an FMI 3.0 Co-Simulation test FMU, see README.md.
 *
 * Compile-time definition (passed by build.py):
 *   MODEL_GUID   the instantiationToken of modelDescription.xml (string literal)
 *
 * State machine: FMI 3.0 standard, section 2.3 "State Machine and Semantics"
 * (common states) and section 4.2 "State Machine for Co-Simulation" (Step Mode).
 * In particular (2.3.1, super state "FMU State Setable"): if any function returns
 * fmi3Error the FMU enters state Terminated, where only fmi3Get{VariableType},
 * the derivative getters, fmi3SetDebugLogging, fmi3Reset, fmi3FreeInstance and
 * the FMU-state functions may follow (2.3 "State: Terminated"); after fmi3Fatal
 * no call at all is allowed (2.2.4 "Status Returned by Functions"). In Step Mode
 * fmi3Get{VariableType} must not follow fmi3Set{VariableType} without an
 * fmi3DoStep in between (4.2 "State: Step Mode").
 *
 * A call the standard does not allow in the current state returns fmi3Error and
 * is written to the call log as "FORBIDDEN <function> <state>".
 *
 * The FMU has hasEventMode="false": fmi3InstantiateCoSimulation with
 * eventModeUsed = true fails (returns NULL), as section 2.3.1 requires. With
 * earlyReturnAllowed = false fmi3DoStep never returns early; with true it
 * returns early only at terminate_at (see fmi3DoStep).
 */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"
#include "calllog.h"

#ifndef MODEL_GUID
#error MODEL_GUID must be defined
#endif

/* ---- value references ---- */
/* Blocks of three per type: base + 0 parameter, + 1 input, + 2 output = f(parameter, input). */
enum {
    B_F32 = 10, B_F64 = 20, B_I8 = 30, B_U8 = 40, B_I16 = 50, B_U16 = 60, B_I32 = 70, B_U32 = 80,
    B_I64 = 90, B_U64 = 100, B_BOOL = 110, B_STR = 120, B_BIN = 130
};
enum {
    VR_TIME = 0,
    VR_K = 200, VR_Y0 = 201, VR_Y = 202, VR_U = 203, VR_INIT_OUT = 204, VR_X_CM = 205, VR_X_MM = 206,
    VR_T_OUT = 207, VR_TERMINATE_AT = 210, VR_DISCARD_AT = 211, VR_ERROR_AT = 212, VR_FATAL_AT = 213,
    VR_VEC_IN = 220, VR_VEC_OUT = 221,
    VR_COUNTER = 230, VR_BIG_I64 = 231, VR_BIG_U64 = 232, VR_TOGGLE = 233, VR_BIN_OUT = 234, VR_LOGFILE = 235,
    VR_N = 240, VR_DYN_OUT = 241,
    VR_EL_IN = 250, VR_EL_OUT = 253  /* scalars el_in[1..3] (250..252), el_out[1..3] (253..255) */
};
#define N_MAX 8

/* ---- states (bit masks) ---- */
typedef enum {
    S_INSTANTIATED = 1 << 0,
    S_CONFIGURATION = 1 << 1,
    S_INIT = 1 << 2,
    S_STEP = 1 << 3,
    S_TERMINATED = 1 << 4,
    S_FATAL = 1 << 5
} State;

#define M_SETABLE (S_INSTANTIATED | S_CONFIGURATION | S_INIT | S_STEP | S_TERMINATED)
#define M_NONE 0
/* fmi3Get{VariableType}: Instantiated (start values, table of 2.3 "State: Instantiated"),
 * Configuration Mode, Initialization Mode, Step Mode, Terminated. */
#define M_GET (S_INSTANTIATED | S_CONFIGURATION | S_INIT | S_STEP | S_TERMINATED)
#define M_SET (S_INSTANTIATED | S_CONFIGURATION | S_INIT | S_STEP)
#define M_DERIVATIVES (S_INIT | S_STEP | S_TERMINATED)
#define M_OUTPUT_DERIVATIVES (S_STEP | S_TERMINATED)

typedef struct {
    uint8_t *data;
    size_t size;
} Bytes;

typedef struct {
    State state;
    int errored;             /* Terminated was entered because of fmi3Error */
    int set_since_step;      /* an fmi3Set call since the last fmi3DoStep (Step Mode) */
    int terminate_requested; /* fmi3DoStep returned terminateSimulation = true */
    double time;
    float f32[2];
    double f64[2];
    int8_t i8[2];
    uint8_t u8[2];
    int16_t i16[2];
    uint16_t u16[2];
    int32_t i32[2];
    uint32_t u32[2];
    int64_t i64[2];
    uint64_t u64[2];
    int b[2];
    char *s[2];
    Bytes bin[2];
    double k, y0, y, u, init_out, x_cm;
    double terminate_at, discard_at, error_at, fatal_at;
    double vec_in[3];
    double el_in[3];
    int32_t counter;
    int toggle;
    char *logfile;
    uint64_t n;
} Values;

typedef struct {
    Values v;
    int discard_done;
    int stop_time_defined;
    double stop_time;
    int early_return_allowed;
    char *instance_name;
    fmi3InstanceEnvironment env;
    fmi3LogMessageCallback log_message;
    int logging_on;
    CallLog log;
    char *str_out;           /* buffer of the String output */
    uint8_t bin_out[4];      /* buffer of bin_out */
    Bytes bin_sum;           /* buffer of the Binary block output */
} Instance;

static const char *state_name(const Instance *c) {
    switch (c->v.state) {
        case S_INSTANTIATED: return "Instantiated";
        case S_CONFIGURATION: return "ConfigurationMode";
        case S_INIT: return "InitializationMode";
        case S_STEP: return "StepMode";
        case S_TERMINATED: return c->v.errored ? "Terminated(Error)" : "Terminated";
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

static fmi3Status finish(Instance *c, const char *fn, fmi3Status status, const char *extra) {
    if (status == fmi3Error) {
        c->v.state = S_TERMINATED;
        c->v.errored = 1;
    }
    if (status == fmi3Fatal) c->v.state = S_FATAL;
    if (extra && extra[0])
        calllog_line(&c->log, "%s %s %s", fn, status_name(status), extra);
    else
        calllog_line(&c->log, "%s %s", fn, status_name(status));
    return status;
}

static fmi3Status refuse(Instance *c, const char *fn, const char *why) {
    char text[256];
    calllog_line(&c->log, "FORBIDDEN %s %s%s%s", fn, state_name(c), why ? " " : "", why ? why : "");
    snprintf(text, sizeof(text), "%s: not allowed in state %s%s%s", fn, state_name(c), why ? ": " : "",
             why ? why : "");
    message(c, fmi3Error, text);
    if (c->v.state != S_FATAL) {
        c->v.state = S_TERMINATED;
        c->v.errored = 1;
    }
    return fmi3Error;
}

static int forbidden(Instance *c, const char *fn, int allowed) {
    if (c->v.state & allowed) return 0;
    refuse(c, fn, NULL);
    return 1;
}

/* ---- variables ---- */
typedef enum { T_F32, T_F64, T_I8, T_U8, T_I16, T_U16, T_I32, T_U32, T_I64, T_U64, T_BOOL, T_STR, T_BIN } Type;
typedef enum { K_INDEPENDENT, K_STRUCTURAL, K_PARAMETER, K_INPUT, K_OUTPUT_EXACT, K_OUTPUT_CALCULATED } Kind;

static int describe(const Instance *c, fmi3ValueReference vr, Type *type, Kind *kind, size_t *count) {
    *count = 1;
    if (vr >= B_F32 && vr < B_BIN + 10 && vr % 10 < 3) {
        static const Kind kinds[3] = {K_PARAMETER, K_INPUT, K_OUTPUT_CALCULATED};
        *type = (Type)(vr / 10 - 1);
        *kind = kinds[vr % 10];
        return 1;
    }
    switch (vr) {
        case VR_TIME: *type = T_F64; *kind = K_INDEPENDENT; return 1;
        case VR_K: case VR_Y0: case VR_TERMINATE_AT: case VR_DISCARD_AT: case VR_ERROR_AT: case VR_FATAL_AT:
            *type = T_F64; *kind = K_PARAMETER; return 1;
        case VR_U: case VR_X_CM: *type = T_F64; *kind = K_INPUT; return 1;
        case VR_VEC_IN: *type = T_F64; *kind = K_INPUT; *count = 3; return 1;
        case VR_EL_IN: case VR_EL_IN + 1: case VR_EL_IN + 2: *type = T_F64; *kind = K_INPUT; return 1;
        case VR_EL_OUT: case VR_EL_OUT + 1: case VR_EL_OUT + 2:
            *type = T_F64; *kind = K_OUTPUT_CALCULATED; return 1;
        case VR_Y: case VR_INIT_OUT: case VR_X_MM: case VR_T_OUT:
            *type = T_F64; *kind = K_OUTPUT_CALCULATED; return 1;
        case VR_VEC_OUT: *type = T_F64; *kind = K_OUTPUT_CALCULATED; *count = 3; return 1;
        case VR_DYN_OUT: *type = T_F64; *kind = K_OUTPUT_CALCULATED; *count = (size_t)c->v.n; return 1;
        case VR_COUNTER: *type = T_I32; *kind = K_OUTPUT_EXACT; return 1;
        case VR_BIG_I64: *type = T_I64; *kind = K_OUTPUT_CALCULATED; return 1;
        case VR_BIG_U64: *type = T_U64; *kind = K_OUTPUT_CALCULATED; return 1;
        case VR_N: *type = T_U64; *kind = K_STRUCTURAL; return 1;
        case VR_TOGGLE: *type = T_BOOL; *kind = K_OUTPUT_EXACT; return 1;
        case VR_BIN_OUT: *type = T_BIN; *kind = K_OUTPUT_CALCULATED; return 1;
        case VR_LOGFILE: *type = T_STR; *kind = K_PARAMETER; return 1;
        default: return 0;
    }
}

/* Which variables fmi3Set{VariableType} may set (2.3 "Allowed Function Calls" of
 * Instantiated, Configuration Mode, Initialization Mode; 4.2 Step Mode). There are
 * no tunable parameters. */
static int settable(const Instance *c, Kind kind) {
    switch (c->v.state) {
        case S_INSTANTIATED:
        case S_INIT: return kind == K_PARAMETER || kind == K_INPUT || kind == K_OUTPUT_EXACT;
        case S_CONFIGURATION: return kind == K_STRUCTURAL;
        case S_STEP: return kind == K_INPUT;
        default: return 0;
    }
}

static void bytes_set(Bytes *b, const uint8_t *data, size_t size) {
    free(b->data);
    b->data = (uint8_t *)malloc(size ? size : 1);
    b->size = b->data ? size : 0;
    if (b->data && size) memcpy(b->data, data, size);
}

static void set_defaults(Values *v) {
    static const uint8_t bin_par[2] = {0x01, 0x02};
    memset(v, 0, sizeof(*v));
    v->f32[0] = 0.5f;
    v->f64[0] = 0.5;
    v->i8[0] = 1; v->u8[0] = 1; v->i16[0] = 1; v->u16[0] = 1; v->i32[0] = 1; v->u32[0] = 1;
    v->i64[0] = INT64_C(9007199254740993);   /* 2^53 + 1 */
    v->u64[0] = UINT64_C(9007199254740993);
    v->b[0] = 1;
    v->s[0] = cfmu_strdup("abc");
    v->s[1] = cfmu_strdup("");
    bytes_set(&v->bin[0], bin_par, 2);
    bytes_set(&v->bin[1], NULL, 0);
    v->k = 2.0; v->y0 = 1.0; v->y = 1.0; v->init_out = 1.0;
    v->terminate_at = v->discard_at = v->error_at = v->fatal_at = -1.0;
    v->vec_in[0] = 1.0; v->vec_in[1] = 2.0; v->vec_in[2] = 3.0;
    v->logfile = cfmu_strdup("");
    v->n = 2;
}

static void free_values(Values *v) {
    free(v->s[0]); free(v->s[1]); free(v->logfile);
    free(v->bin[0].data); free(v->bin[1].data);
    v->s[0] = v->s[1] = v->logfile = NULL;
    v->bin[0].data = v->bin[1].data = NULL;
}

static void copy_values(Values *dst, const Values *src) {
    int i;
    *dst = *src;
    for (i = 0; i < 2; i++) {
        dst->s[i] = cfmu_strdup(src->s[i]);
        dst->bin[i].data = NULL;
        bytes_set(&dst->bin[i], src->bin[i].data, src->bin[i].size);
    }
    dst->logfile = cfmu_strdup(src->logfile);
}

/* Initialization Mode: computed from parameters and inputs, follows every set while
 * in Initialization Mode, frozen by fmi3ExitInitializationMode. */
static void initial_equations(Values *v) {
    v->y = v->y0;
    v->init_out = 2.0 * v->u + 1.0;
}

/* ---- getters and setters ---- */
#define PUT(X)                               \
    do {                                     \
        if (*index >= nValues) return -1;    \
        values[(*index)++] = (X);            \
    } while (0)

#define TAKE(DST)                            \
    do {                                     \
        if (*index >= nValues) return -1;    \
        (DST) = values[(*index)++];          \
    } while (0)

/* Specials of a type: return 1 if handled, -1 if values[] is too short. */
static int get_special_F64(Instance *c, fmi3ValueReference vr, fmi3Float64 values[], size_t *index,
                           size_t nValues) {
    Values *v = &c->v;
    size_t i;
    switch (vr) {
        case VR_TIME: PUT(v->time); return 1;
        case VR_K: PUT(v->k); return 1;
        case VR_Y0: PUT(v->y0); return 1;
        case VR_Y: PUT(v->y); return 1;
        case VR_U: PUT(v->u); return 1;
        case VR_INIT_OUT: PUT(v->init_out); return 1;
        case VR_X_CM: PUT(v->x_cm); return 1;
        case VR_X_MM: PUT(10.0 * v->x_cm); return 1;
        case VR_T_OUT: PUT(v->time); return 1;
        case VR_TERMINATE_AT: PUT(v->terminate_at); return 1;
        case VR_DISCARD_AT: PUT(v->discard_at); return 1;
        case VR_ERROR_AT: PUT(v->error_at); return 1;
        case VR_FATAL_AT: PUT(v->fatal_at); return 1;
        case VR_VEC_IN: for (i = 0; i < 3; i++) PUT(v->vec_in[i]); return 1;
        case VR_VEC_OUT: for (i = 0; i < 3; i++) PUT(v->vec_in[i] + (double)(i + 1) * v->counter); return 1;
        case VR_DYN_OUT: for (i = 0; i < v->n; i++) PUT((double)i + v->counter); return 1;
        case VR_EL_IN: case VR_EL_IN + 1: case VR_EL_IN + 2: PUT(v->el_in[vr - VR_EL_IN]); return 1;
        case VR_EL_OUT: case VR_EL_OUT + 1: case VR_EL_OUT + 2:
            PUT(10.0 * v->el_in[vr - VR_EL_OUT]); return 1;
    }
    return 1;
}

static int set_special_F64(Instance *c, fmi3ValueReference vr, const fmi3Float64 values[], size_t *index,
                           size_t nValues) {
    Values *v = &c->v;
    size_t i;
    switch (vr) {
        case VR_K: TAKE(v->k); return 1;
        case VR_Y0: TAKE(v->y0); return 1;
        case VR_U: TAKE(v->u); return 1;
        case VR_X_CM: TAKE(v->x_cm); return 1;
        case VR_TERMINATE_AT: TAKE(v->terminate_at); return 1;
        case VR_DISCARD_AT: TAKE(v->discard_at); return 1;
        case VR_ERROR_AT: TAKE(v->error_at); return 1;
        case VR_FATAL_AT: TAKE(v->fatal_at); return 1;
        case VR_VEC_IN: for (i = 0; i < 3; i++) TAKE(v->vec_in[i]); return 1;
        case VR_EL_IN: case VR_EL_IN + 1: case VR_EL_IN + 2: TAKE(v->el_in[vr - VR_EL_IN]); return 1;
    }
    return 1;
}

static int get_special_I32(Instance *c, fmi3ValueReference vr, fmi3Int32 values[], size_t *index, size_t nValues) {
    (void)vr;
    PUT(c->v.counter);
    return 1;
}
static int set_special_I32(Instance *c, fmi3ValueReference vr, const fmi3Int32 values[], size_t *index,
                           size_t nValues) {
    (void)vr;
    TAKE(c->v.counter);
    return 1;
}
static int get_special_I64(Instance *c, fmi3ValueReference vr, fmi3Int64 values[], size_t *index, size_t nValues) {
    (void)vr;
    PUT(INT64_C(4611686018427387904) + c->v.counter); /* 2^62 + counter */
    return 1;
}
static int get_special_U64(Instance *c, fmi3ValueReference vr, fmi3UInt64 values[], size_t *index,
                           size_t nValues) {
    if (vr == VR_N) PUT(c->v.n);
    else PUT(UINT64_C(13835058055282163712) + (uint64_t)c->v.counter); /* 2^63 + 2^62 + counter */
    return 1;
}
static int set_special_U64(Instance *c, fmi3ValueReference vr, const fmi3UInt64 values[], size_t *index,
                           size_t nValues) {
    uint64_t n;
    (void)vr;
    TAKE(n);
    if (n < 1 || n > N_MAX) {
        message(c, fmi3Error, "n must be in 1..8");
        return 0;
    }
    c->v.n = n;
    return 1;
}
static int get_special_BOOL(Instance *c, fmi3ValueReference vr, fmi3Boolean values[], size_t *index,
                            size_t nValues) {
    (void)vr;
    PUT(c->v.toggle ? true : false);
    return 1;
}
static int set_special_BOOL(Instance *c, fmi3ValueReference vr, const fmi3Boolean values[], size_t *index,
                            size_t nValues) {
    (void)vr;
    if (*index >= nValues) return -1;
    c->v.toggle = values[(*index)++] ? 1 : 0;
    return 1;
}

#define NO_SPECIALS(NAME, CT)                                                                    \
    static int get_special_##NAME(Instance *c, fmi3ValueReference vr, CT values[], size_t *index, \
                                  size_t nValues) {                                               \
        (void)c; (void)vr; (void)values; (void)index; (void)nValues;                              \
        return 1;                                                                                 \
    }
#define NO_SET_SPECIALS(NAME, CT)                                                                      \
    static int set_special_##NAME(Instance *c, fmi3ValueReference vr, const CT values[], size_t *index, \
                                  size_t nValues) {                                                     \
        (void)c; (void)vr; (void)values; (void)index; (void)nValues;                                    \
        return 1;                                                                                       \
    }
NO_SPECIALS(F32, fmi3Float32)
NO_SPECIALS(I8, fmi3Int8)
NO_SPECIALS(U8, fmi3UInt8)
NO_SPECIALS(I16, fmi3Int16)
NO_SPECIALS(U16, fmi3UInt16)
NO_SPECIALS(U32, fmi3UInt32)
NO_SET_SPECIALS(F32, fmi3Float32)
NO_SET_SPECIALS(I8, fmi3Int8)
NO_SET_SPECIALS(U8, fmi3UInt8)
NO_SET_SPECIALS(I16, fmi3Int16)
NO_SET_SPECIALS(U16, fmi3UInt16)
NO_SET_SPECIALS(U32, fmi3UInt32)
NO_SET_SPECIALS(I64, fmi3Int64)

/* Common checks of fmi3Get{Type}/fmi3Set{Type}: state, value references, count. */
static fmi3Status check_access(Instance *c, const char *fn, int is_set, Type want, const fmi3ValueReference vr[],
                               size_t nvr, size_t nValues, const void *values, const char *extra) {
    size_t i, total = 0;
    Type type;
    Kind kind;
    size_t count;
    if (forbidden(c, fn, is_set ? M_SET : M_GET)) return fmi3Error;
    if (!is_set && c->v.state == S_STEP && c->v.set_since_step)
        return refuse(c, fn, "get after set without fmi3DoStep");
    if (nvr > 0 && (!vr || !values)) return finish(c, fn, fmi3Error, "NULL argument");
    for (i = 0; i < nvr; i++) {
        if (!describe(c, vr[i], &type, &kind, &count) || type != want) {
            message(c, fmi3Error, "unknown value reference");
            return finish(c, fn, fmi3Error, extra);
        }
        if (is_set && !settable(c, kind)) {
            char why[48];
            snprintf(why, sizeof(why), "vr=%u", (unsigned)vr[i]);
            return refuse(c, fn, why);
        }
        total += count;
    }
    if (total != nValues) {
        message(c, fmi3Error, "nValues does not match the value references");
        return finish(c, fn, fmi3Error, extra);
    }
    return fmi3OK;
}

static void after_set(Instance *c) {
    if (c->v.state == S_INIT) initial_equations(&c->v);
    if (c->v.state == S_STEP) c->v.set_since_step = 1;
}

#define NUMERIC(FMINAME, NAME, CT, FIELD, BASE, WIDE)                                                          \
    fmi3Status fmi3Get##FMINAME(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,         \
                             CT values[], size_t nValues) {                                            \
        Instance *c = (Instance *)instance;                                                            \
        size_t i, idx = 0, *index = &idx;                                                              \
        char extra[512];                                                                               \
        if (!c) return fmi3Error;                                                                      \
        calllog_vrs(extra, sizeof(extra), vr, nvr);                                                    \
        if (check_access(c, "fmi3Get" #FMINAME, 0, T_##NAME, vr, nvr, nValues, values, extra) != fmi3OK)  \
            return fmi3Error;                                                                          \
        for (i = 0; i < nvr; i++) {                                                                    \
            if (vr[i] == BASE) PUT(c->v.FIELD[0]);                                                     \
            else if (vr[i] == BASE + 1) PUT(c->v.FIELD[1]);                                            \
            else if (vr[i] == BASE + 2) PUT((CT)((WIDE)c->v.FIELD[0] + (WIDE)c->v.FIELD[1]));          \
            else get_special_##NAME(c, vr[i], values, index, nValues);                                 \
        }                                                                                              \
        return finish(c, "fmi3Get" #FMINAME, fmi3OK, extra);                                              \
    }                                                                                                  \
    fmi3Status fmi3Set##FMINAME(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,         \
                             const CT values[], size_t nValues) {                                      \
        Instance *c = (Instance *)instance;                                                            \
        size_t i, idx = 0, *index = &idx;                                                              \
        char extra[512];                                                                               \
        if (!c) return fmi3Error;                                                                      \
        calllog_vrs(extra, sizeof(extra), vr, nvr);                                                    \
        if (check_access(c, "fmi3Set" #FMINAME, 1, T_##NAME, vr, nvr, nValues, values, extra) != fmi3OK)  \
            return fmi3Error;                                                                          \
        for (i = 0; i < nvr; i++) {                                                                    \
            if (vr[i] == BASE) TAKE(c->v.FIELD[0]);                                                    \
            else if (vr[i] == BASE + 1) TAKE(c->v.FIELD[1]);                                           \
            else if (set_special_##NAME(c, vr[i], values, index, nValues) != 1)                        \
                return finish(c, "fmi3Set" #FMINAME, fmi3Error, extra);                                   \
        }                                                                                              \
        after_set(c);                                                                                  \
        return finish(c, "fmi3Set" #FMINAME, fmi3OK, extra);                                              \
    }

/* In the fmi3Get/fmi3Set functions below PUT/TAKE return fmi3Error instead of -1;
 * check_access has verified nValues before, so the guards never fire in practice.
 * The block outputs are parameter + input, computed in WIDE and wrapped to the type. */
#undef PUT
#undef TAKE
#define PUT(X)                                   \
    do {                                         \
        if (*index >= nValues) return fmi3Error; \
        values[(*index)++] = (X);                \
    } while (0)
#define TAKE(DST)                                \
    do {                                         \
        if (*index >= nValues) return fmi3Error; \
        (DST) = values[(*index)++];              \
    } while (0)

NUMERIC(Float32, F32, fmi3Float32, f32, B_F32, float)
NUMERIC(Float64, F64, fmi3Float64, f64, B_F64, double)
NUMERIC(Int8, I8, fmi3Int8, i8, B_I8, int64_t)
NUMERIC(UInt8, U8, fmi3UInt8, u8, B_U8, uint64_t)
NUMERIC(Int16, I16, fmi3Int16, i16, B_I16, int64_t)
NUMERIC(UInt16, U16, fmi3UInt16, u16, B_U16, uint64_t)
NUMERIC(Int32, I32, fmi3Int32, i32, B_I32, int64_t)
NUMERIC(UInt32, U32, fmi3UInt32, u32, B_U32, uint64_t)
NUMERIC(Int64, I64, fmi3Int64, i64, B_I64, uint64_t)
NUMERIC(UInt64, U64, fmi3UInt64, u64, B_U64, uint64_t)

fmi3Status fmi3GetBoolean(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3Boolean values[],
                          size_t nValues) {
    Instance *c = (Instance *)instance;
    size_t i, idx = 0, *index = &idx;
    char extra[512];
    if (!c) return fmi3Error;
    calllog_vrs(extra, sizeof(extra), vr, nvr);
    if (check_access(c, "fmi3GetBoolean", 0, T_BOOL, vr, nvr, nValues, values, extra) != fmi3OK)
        return fmi3Error;
    for (i = 0; i < nvr; i++) {
        if (vr[i] == B_BOOL) PUT(c->v.b[0] ? true : false);
        else if (vr[i] == B_BOOL + 1) PUT(c->v.b[1] ? true : false);
        else if (vr[i] == B_BOOL + 2) PUT(c->v.b[0] != c->v.b[1] ? true : false); /* exclusive or */
        else get_special_BOOL(c, vr[i], values, index, nValues);
    }
    return finish(c, "fmi3GetBoolean", fmi3OK, extra);
}

fmi3Status fmi3SetBoolean(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          const fmi3Boolean values[], size_t nValues) {
    Instance *c = (Instance *)instance;
    size_t i, idx = 0, *index = &idx;
    char extra[512];
    if (!c) return fmi3Error;
    calllog_vrs(extra, sizeof(extra), vr, nvr);
    if (check_access(c, "fmi3SetBoolean", 1, T_BOOL, vr, nvr, nValues, values, extra) != fmi3OK)
        return fmi3Error;
    for (i = 0; i < nvr; i++) {
        if (vr[i] == B_BOOL || vr[i] == B_BOOL + 1) c->v.b[vr[i] - B_BOOL] = values[idx++] ? 1 : 0;
        else set_special_BOOL(c, vr[i], values, index, nValues);
    }
    after_set(c);
    return finish(c, "fmi3SetBoolean", fmi3OK, extra);
}

fmi3Status fmi3GetString(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, fmi3String values[],
                         size_t nValues) {
    Instance *c = (Instance *)instance;
    size_t i;
    char extra[512];
    if (!c) return fmi3Error;
    calllog_vrs(extra, sizeof(extra), vr, nvr);
    if (check_access(c, "fmi3GetString", 0, T_STR, vr, nvr, nValues, values, extra) != fmi3OK)
        return fmi3Error;
    for (i = 0; i < nvr; i++) {
        if (vr[i] == B_STR) values[i] = c->v.s[0];
        else if (vr[i] == B_STR + 1) values[i] = c->v.s[1];
        else if (vr[i] == B_STR + 2) { /* concatenation parameter + input */
            size_t a = strlen(c->v.s[0]), b = strlen(c->v.s[1]);
            char *p = (char *)realloc(c->str_out, a + b + 1);
            if (!p) return finish(c, "fmi3GetString", fmi3Error, "out of memory");
            memcpy(p, c->v.s[0], a);
            memcpy(p + a, c->v.s[1], b + 1);
            c->str_out = p;
            values[i] = p;
        } else values[i] = c->v.logfile;
    }
    return finish(c, "fmi3GetString", fmi3OK, extra);
}

fmi3Status fmi3SetString(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                         const fmi3String values[], size_t nValues) {
    Instance *c = (Instance *)instance;
    size_t i;
    char extra[512];
    if (!c) return fmi3Error;
    calllog_vrs(extra, sizeof(extra), vr, nvr);
    if (check_access(c, "fmi3SetString", 1, T_STR, vr, nvr, nValues, values, extra) != fmi3OK)
        return fmi3Error;
    for (i = 0; i < nvr; i++) {
        char **slot = vr[i] == B_STR ? &c->v.s[0] : vr[i] == B_STR + 1 ? &c->v.s[1] : &c->v.logfile;
        free(*slot);
        *slot = cfmu_strdup(values[i]);
        if (vr[i] == VR_LOGFILE) calllog_open(&c->log, c->v.logfile);
    }
    after_set(c);
    return finish(c, "fmi3SetString", fmi3OK, extra);
}

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr, size_t valueSizes[],
                         fmi3Binary values[], size_t nValues) {
    Instance *c = (Instance *)instance;
    size_t i;
    char extra[512];
    if (!c) return fmi3Error;
    calllog_vrs(extra, sizeof(extra), vr, nvr);
    if (check_access(c, "fmi3GetBinary", 0, T_BIN, vr, nvr, nValues, values, extra) != fmi3OK)
        return fmi3Error;
    if (nvr > 0 && !valueSizes) return finish(c, "fmi3GetBinary", fmi3Error, "NULL argument");
    for (i = 0; i < nvr; i++) {
        if (vr[i] == B_BIN || vr[i] == B_BIN + 1) {
            const Bytes *b = &c->v.bin[vr[i] - B_BIN];
            values[i] = b->data;
            valueSizes[i] = b->size;
        } else if (vr[i] == B_BIN + 2) { /* parameter bytes followed by input bytes */
            const Bytes *p = &c->v.bin[0], *q = &c->v.bin[1];
            uint8_t *buf = (uint8_t *)realloc(c->bin_sum.data, p->size + q->size + 1);
            if (!buf) return finish(c, "fmi3GetBinary", fmi3Error, "out of memory");
            if (p->size) memcpy(buf, p->data, p->size);
            if (q->size) memcpy(buf + p->size, q->data, q->size);
            c->bin_sum.data = buf;
            c->bin_sum.size = p->size + q->size;
            values[i] = buf;
            valueSizes[i] = c->bin_sum.size;
        } else { /* bin_out: 0xDE 0xAD and the counter's low byte */
            c->bin_out[0] = 0xDE;
            c->bin_out[1] = 0xAD;
            c->bin_out[2] = (uint8_t)(c->v.counter & 0xFF);
            values[i] = c->bin_out;
            valueSizes[i] = 3;
        }
    }
    return finish(c, "fmi3GetBinary", fmi3OK, extra);
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                         const size_t valueSizes[], const fmi3Binary values[], size_t nValues) {
    Instance *c = (Instance *)instance;
    size_t i;
    char extra[512];
    if (!c) return fmi3Error;
    calllog_vrs(extra, sizeof(extra), vr, nvr);
    if (check_access(c, "fmi3SetBinary", 1, T_BIN, vr, nvr, nValues, values, extra) != fmi3OK)
        return fmi3Error;
    if (nvr > 0 && !valueSizes) return finish(c, "fmi3SetBinary", fmi3Error, "NULL argument");
    for (i = 0; i < nvr; i++) bytes_set(&c->v.bin[vr[i] - B_BIN], values[i], valueSizes[i]);
    after_set(c);
    return finish(c, "fmi3SetBinary", fmi3OK, extra);
}

/* ---- common functions ---- */
const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[]) {
    Instance *c = (Instance *)instance;
    (void)nCategories;
    (void)categories;
    if (!c) return fmi3Error;
    if (forbidden(c, "fmi3SetDebugLogging", M_SETABLE)) return fmi3Error;
    c->logging_on = loggingOn;
    return finish(c, "fmi3SetDebugLogging", fmi3OK, NULL);
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage) {
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible; (void)loggingOn;
    if (logMessage) logMessage(instanceEnvironment, fmi3Error, "logStatusError", "only Co-Simulation is supported");
    return NULL;
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName, fmi3String instantiationToken,
                                               fmi3String resourcePath, fmi3Boolean visible,
                                               fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
                                               fmi3LogMessageCallback logMessage,
                                               fmi3ClockUpdateCallback clockUpdate,
                                               fmi3LockPreemptionCallback lockPreemption,
                                               fmi3UnlockPreemptionCallback unlockPreemption) {
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible; (void)loggingOn;
    (void)clockUpdate; (void)lockPreemption; (void)unlockPreemption;
    if (logMessage) logMessage(instanceEnvironment, fmi3Error, "logStatusError", "only Co-Simulation is supported");
    return NULL;
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                         fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment,
                                         fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate) {
    Instance *c;
    char text[256];
    (void)resourcePath; (void)visible; (void)requiredIntermediateVariables; (void)intermediateUpdate;
    if (!instantiationToken || strcmp(instantiationToken, MODEL_GUID) != 0) {
        snprintf(text, sizeof(text), "wrong instantiationToken %s, expected %s",
                 instantiationToken ? instantiationToken : "(null)", MODEL_GUID);
        if (logMessage) logMessage(instanceEnvironment, fmi3Error, "logStatusError", text);
        return NULL;
    }
    if (eventModeUsed) { /* hasEventMode = false: section 2.3.1 requires an error */
        if (logMessage)
            logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                       "eventModeUsed = true but the FMU has hasEventMode = false");
        return NULL;
    }
    if (nRequiredIntermediateVariables > 0) {
        if (logMessage)
            logMessage(instanceEnvironment, fmi3Error, "logStatusError", "the FMU has no intermediate variables");
        return NULL;
    }
    c = (Instance *)calloc(1, sizeof(Instance));
    if (!c) return NULL;
    c->instance_name = cfmu_strdup(instanceName);
    c->env = instanceEnvironment;
    c->log_message = logMessage;
    c->logging_on = loggingOn;
    c->early_return_allowed = earlyReturnAllowed;
    calllog_init(&c->log);
    set_defaults(&c->v);
    c->v.state = S_INSTANTIATED;
    calllog_line(&c->log, "fmi3InstantiateCoSimulation eventModeUsed=%d earlyReturnAllowed=%d",
                 eventModeUsed ? 1 : 0, earlyReturnAllowed ? 1 : 0);
    return c;
}

void fmi3FreeInstance(fmi3Instance instance) {
    Instance *c = (Instance *)instance;
    if (!c) return;
    /* After fmi3Fatal no call is allowed; recorded, but the memory is released anyway. */
    if (!forbidden(c, "fmi3FreeInstance", M_SETABLE)) calllog_line(&c->log, "fmi3FreeInstance");
    calllog_close(&c->log);
    free_values(&c->v);
    free(c->instance_name);
    free(c->str_out);
    free(c->bin_sum.data);
    free(c);
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                       fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    Instance *c = (Instance *)instance;
    char extra[96];
    (void)toleranceDefined;
    (void)tolerance;
    if (!c) return fmi3Error;
    if (forbidden(c, "fmi3EnterInitializationMode", S_INSTANTIATED)) return fmi3Error;
    c->v.time = startTime;
    c->stop_time_defined = stopTimeDefined;
    c->stop_time = stopTime;
    c->v.state = S_INIT;
    initial_equations(&c->v);
    snprintf(extra, sizeof(extra), "start=%.17g", startTime);
    return finish(c, "fmi3EnterInitializationMode", fmi3OK, extra);
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {
    Instance *c = (Instance *)instance;
    if (!c) return fmi3Error;
    if (forbidden(c, "fmi3ExitInitializationMode", S_INIT)) return fmi3Error;
    initial_equations(&c->v);
    c->v.state = S_STEP; /* eventModeUsed is always false */
    c->v.set_since_step = 0;
    finish(c, "fmi3ExitInitializationMode", fmi3OK, NULL);
    calllog_stop_buffering(&c->log);
    return fmi3OK;
}

fmi3Status fmi3EnterEventMode(fmi3Instance instance) {
    Instance *c = (Instance *)instance;
    if (!c) return fmi3Error;
    /* must not be called with eventModeUsed = false (4.2, fmi3EnterEventMode) */
    return refuse(c, "fmi3EnterEventMode", "eventModeUsed=false");
}

fmi3Status fmi3Terminate(fmi3Instance instance) {
    Instance *c = (Instance *)instance;
    if (!c) return fmi3Error;
    if (forbidden(c, "fmi3Terminate", S_STEP)) return fmi3Error;
    c->v.state = S_TERMINATED;
    return finish(c, "fmi3Terminate", fmi3OK, NULL);
}

fmi3Status fmi3Reset(fmi3Instance instance) {
    Instance *c = (Instance *)instance;
    char *logfile;
    if (!c) return fmi3Error;
    if (forbidden(c, "fmi3Reset", M_SETABLE)) return fmi3Error;
    logfile = cfmu_strdup(c->v.logfile);
    free_values(&c->v);
    set_defaults(&c->v);
    free(c->v.logfile);
    c->v.logfile = logfile;
    c->discard_done = 0;
    c->stop_time_defined = 0;
    c->v.state = S_INSTANTIATED;
    return finish(c, "fmi3Reset", fmi3OK, NULL);
}

fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance) {
    Instance *c = (Instance *)instance;
    if (!c) return fmi3Error;
    /* from Step Mode only with tunable structural parameters; n is fixed */
    if (forbidden(c, "fmi3EnterConfigurationMode", S_INSTANTIATED)) return fmi3Error;
    c->v.state = S_CONFIGURATION;
    return finish(c, "fmi3EnterConfigurationMode", fmi3OK, NULL);
}

fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance) {
    Instance *c = (Instance *)instance;
    if (!c) return fmi3Error;
    if (forbidden(c, "fmi3ExitConfigurationMode", S_CONFIGURATION)) return fmi3Error;
    c->v.state = S_INSTANTIATED;
    return finish(c, "fmi3ExitConfigurationMode", fmi3OK, NULL);
}

/* ---- FMU state ---- */
fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    Instance *c = (Instance *)instance;
    Values *copy;
    if (!c) return fmi3Error;
    if (forbidden(c, "fmi3GetFMUState", M_SETABLE)) return fmi3Error;
    if (!FMUState) return finish(c, "fmi3GetFMUState", fmi3Error, "NULL argument");
    copy = (Values *)*FMUState;
    if (copy) free_values(copy);
    else copy = (Values *)calloc(1, sizeof(Values));
    if (!copy) return finish(c, "fmi3GetFMUState", fmi3Error, "out of memory");
    copy_values(copy, &c->v);
    *FMUState = copy;
    return finish(c, "fmi3GetFMUState", fmi3OK, NULL);
}

/* Restores the variables and the state-machine state of the snapshot (2.2.4: after
 * fmi3Error a previously retrieved FMU state can be restored). */
fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState) {
    Instance *c = (Instance *)instance;
    char *logfile;
    if (!c) return fmi3Error;
    if (forbidden(c, "fmi3SetFMUState", M_SETABLE)) return fmi3Error;
    if (!FMUState) return finish(c, "fmi3SetFMUState", fmi3Error, "NULL argument");
    logfile = cfmu_strdup(c->v.logfile);
    free_values(&c->v);
    copy_values(&c->v, (const Values *)FMUState);
    free(c->v.logfile);
    c->v.logfile = logfile;
    return finish(c, "fmi3SetFMUState", fmi3OK, NULL);
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    Instance *c = (Instance *)instance;
    if (!c) return fmi3Error;
    if (forbidden(c, "fmi3FreeFMUState", M_SETABLE)) return fmi3Error;
    if (FMUState && *FMUState) {
        free_values((Values *)*FMUState);
        free(*FMUState);
        *FMUState = NULL;
    }
    return finish(c, "fmi3FreeFMUState", fmi3OK, NULL);
}

static fmi3Status unsupported(fmi3Instance instance, const char *fn, int allowed) {
    Instance *c = (Instance *)instance;
    char text[160];
    if (!c) return fmi3Error;
    if (forbidden(c, fn, allowed)) return fmi3Error;
    snprintf(text, sizeof(text), "%s is not supported by this FMU", fn);
    message(c, fmi3Error, text);
    return finish(c, fn, fmi3Error, "unsupported");
}

/* Functions of other interface types or of Event Mode / Clock Activation Mode: never
 * allowed for this FMU (Co-Simulation, eventModeUsed = false, no clocks). */
static fmi3Status not_in_this_fmu(fmi3Instance instance, const char *fn) {
    Instance *c = (Instance *)instance;
    if (!c) return fmi3Error;
    return refuse(c, fn, NULL);
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState, size_t *size) {
    (void)FMUState; (void)size;
    return unsupported(instance, "fmi3SerializedFMUStateSize", M_SETABLE);
}
fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState, fmi3Byte serializedState[],
                                 size_t size) {
    (void)FMUState; (void)serializedState; (void)size;
    return unsupported(instance, "fmi3SerializeFMUState", M_SETABLE);
}
fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[], size_t size,
                                   fmi3FMUState *FMUState) {
    (void)serializedState; (void)size; (void)FMUState;
    return unsupported(instance, "fmi3DeserializeFMUState", M_SETABLE);
}
fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance, fmi3ValueReference valueReference,
                                               size_t *nDependencies) {
    (void)valueReference; (void)nDependencies;
    return unsupported(instance, "fmi3GetNumberOfVariableDependencies", M_SETABLE);
}
fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent,
                                       size_t elementIndicesOfDependent[], fmi3ValueReference independents[],
                                       size_t elementIndicesOfIndependents[], fmi3DependencyKind dependencyKinds[],
                                       size_t nDependencies) {
    (void)dependent; (void)elementIndicesOfDependent; (void)independents; (void)elementIndicesOfIndependents;
    (void)dependencyKinds; (void)nDependencies;
    return unsupported(instance, "fmi3GetVariableDependencies", M_SETABLE);
}
fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[],
                                        size_t nUnknowns, const fmi3ValueReference knowns[], size_t nKnowns,
                                        const fmi3Float64 seed[], size_t nSeed, fmi3Float64 sensitivity[],
                                        size_t nSensitivity) {
    (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed; (void)sensitivity;
    (void)nSensitivity;
    return unsupported(instance, "fmi3GetDirectionalDerivative", M_DERIVATIVES);
}
fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                    const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
                                    size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity) {
    (void)unknowns; (void)nUnknowns; (void)knowns; (void)nKnowns; (void)seed; (void)nSeed; (void)sensitivity;
    (void)nSensitivity;
    return unsupported(instance, "fmi3GetAdjointDerivative", M_DERIVATIVES);
}
fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                    size_t nValueReferences, const fmi3Int32 orders[], fmi3Float64 values[],
                                    size_t nValues) {
    (void)valueReferences; (void)nValueReferences; (void)orders; (void)values; (void)nValues;
    return unsupported(instance, "fmi3GetOutputDerivatives", M_OUTPUT_DERIVATIVES);
}

fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        fmi3Clock values[]) {
    (void)valueReferences; (void)nValueReferences; (void)values;
    return not_in_this_fmu(instance, "fmi3GetClock");
}
fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        const fmi3Clock values[]) {
    (void)valueReferences; (void)nValueReferences; (void)values;
    return not_in_this_fmu(instance, "fmi3SetClock");
}
fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                  size_t nValueReferences, fmi3Float64 intervals[],
                                  fmi3IntervalQualifier qualifiers[]) {
    (void)valueReferences; (void)nValueReferences; (void)intervals; (void)qualifiers;
    return not_in_this_fmu(instance, "fmi3GetIntervalDecimal");
}
fmi3Status fmi3GetIntervalFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                   size_t nValueReferences, fmi3UInt64 counters[], fmi3UInt64 resolutions[],
                                   fmi3IntervalQualifier qualifiers[]) {
    (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions; (void)qualifiers;
    return not_in_this_fmu(instance, "fmi3GetIntervalFraction");
}
fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                               size_t nValueReferences, fmi3Float64 shifts[]) {
    (void)valueReferences; (void)nValueReferences; (void)shifts;
    return not_in_this_fmu(instance, "fmi3GetShiftDecimal");
}
fmi3Status fmi3GetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                size_t nValueReferences, fmi3UInt64 counters[], fmi3UInt64 resolutions[]) {
    (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions;
    return not_in_this_fmu(instance, "fmi3GetShiftFraction");
}
fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                  size_t nValueReferences, const fmi3Float64 intervals[]) {
    (void)valueReferences; (void)nValueReferences; (void)intervals;
    return not_in_this_fmu(instance, "fmi3SetIntervalDecimal");
}
fmi3Status fmi3SetIntervalFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                   size_t nValueReferences, const fmi3UInt64 counters[],
                                   const fmi3UInt64 resolutions[]) {
    (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions;
    return not_in_this_fmu(instance, "fmi3SetIntervalFraction");
}
fmi3Status fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                               size_t nValueReferences, const fmi3Float64 shifts[]) {
    (void)valueReferences; (void)nValueReferences; (void)shifts;
    return not_in_this_fmu(instance, "fmi3SetShiftDecimal");
}
fmi3Status fmi3SetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                size_t nValueReferences, const fmi3UInt64 counters[],
                                const fmi3UInt64 resolutions[]) {
    (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions;
    return not_in_this_fmu(instance, "fmi3SetShiftFraction");
}
fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance) {
    return not_in_this_fmu(instance, "fmi3EvaluateDiscreteStates");
}
fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation,
                                    fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged, fmi3Boolean *nextEventTimeDefined,
                                    fmi3Float64 *nextEventTime) {
    (void)discreteStatesNeedUpdate; (void)terminateSimulation; (void)nominalsOfContinuousStatesChanged;
    (void)valuesOfContinuousStatesChanged; (void)nextEventTimeDefined; (void)nextEventTime;
    return not_in_this_fmu(instance, "fmi3UpdateDiscreteStates");
}
fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance) {
    return not_in_this_fmu(instance, "fmi3EnterContinuousTimeMode");
}
fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode, fmi3Boolean *terminateSimulation) {
    (void)noSetFMUStatePriorToCurrentPoint; (void)enterEventMode; (void)terminateSimulation;
    return not_in_this_fmu(instance, "fmi3CompletedIntegratorStep");
}
fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time) {
    (void)time;
    return not_in_this_fmu(instance, "fmi3SetTime");
}
fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 continuousStates[],
                                   size_t nContinuousStates) {
    (void)continuousStates; (void)nContinuousStates;
    return not_in_this_fmu(instance, "fmi3SetContinuousStates");
}
fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 derivatives[],
                                             size_t nContinuousStates) {
    (void)derivatives; (void)nContinuousStates;
    return not_in_this_fmu(instance, "fmi3GetContinuousStateDerivatives");
}
fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 eventIndicators[], size_t nEventIndicators) {
    (void)eventIndicators; (void)nEventIndicators;
    return not_in_this_fmu(instance, "fmi3GetEventIndicators");
}
fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 continuousStates[],
                                   size_t nContinuousStates) {
    (void)continuousStates; (void)nContinuousStates;
    return not_in_this_fmu(instance, "fmi3GetContinuousStates");
}
fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[],
                                             size_t nContinuousStates) {
    (void)nominals; (void)nContinuousStates;
    return not_in_this_fmu(instance, "fmi3GetNominalsOfContinuousStates");
}
fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t *nEventIndicators) {
    (void)nEventIndicators;
    return not_in_this_fmu(instance, "fmi3GetNumberOfEventIndicators");
}
fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *nContinuousStates) {
    (void)nContinuousStates;
    return not_in_this_fmu(instance, "fmi3GetNumberOfContinuousStates");
}
fmi3Status fmi3EnterStepMode(fmi3Instance instance) {
    /* only from Event Mode, which this FMU never enters */
    return not_in_this_fmu(instance, "fmi3EnterStepMode");
}
fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clockReference,
                                      fmi3Float64 activationTime) {
    (void)clockReference; (void)activationTime;
    return not_in_this_fmu(instance, "fmi3ActivateModelPartition");
}

/* ---- fmi3DoStep ---- */
static void advance(Values *v, double h) {
    v->y += v->k * h;
    v->counter += 1;
    v->toggle = !v->toggle;
}

static int reaches(double end, double at, double h) {
    return at >= 0.0 && end >= at - 1e-9 * h;
}

/* terminate_at: the step reaching it returns fmi3OK with terminateSimulation = true.
 * With earlyReturnAllowed and terminate_at inside the step, the FMU stops there
 * (earlyReturn = true, lastSuccessfulTime = terminate_at); otherwise it completes
 * the step. A later fmi3DoStep returns fmi3Error (the FMU asked to stop).
 * discard_at: the first step reaching it returns fmi3Discard and leaves the FMU as
 * it was before the call (2.2.4); the FMU stays in Step Mode, a repeated step
 * succeeds. error_at / fatal_at: fmi3Error / fmi3Fatal. */
fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn,
                      fmi3Float64 *lastSuccessfulTime) {
    Instance *c = (Instance *)instance;
    Values *v;
    double t = currentCommunicationPoint, h = communicationStepSize, end = t + h, reached = end;
    int early = 0, term = 0;
    char extra[160], text[160];
    fmi3Status status = fmi3OK;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!c) return fmi3Error;
    v = &c->v;
    snprintf(extra, sizeof(extra), "t=%.17g h=%.17g", t, h);
    if (forbidden(c, "fmi3DoStep", S_STEP)) return fmi3Error;
    if (!eventHandlingNeeded || !terminateSimulation || !earlyReturn || !lastSuccessfulTime)
        return finish(c, "fmi3DoStep", fmi3Error, "NULL argument");
    *eventHandlingNeeded = false;
    *terminateSimulation = false;
    *earlyReturn = false;
    *lastSuccessfulTime = v->time;
    if (v->terminate_requested) {
        message(c, fmi3Error, "fmi3DoStep after terminateSimulation = true");
        return finish(c, "fmi3DoStep", fmi3Error, extra);
    }
    if (!(h > 0.0)) {
        message(c, fmi3Error, "fmi3DoStep: communicationStepSize must be > 0");
        return finish(c, "fmi3DoStep", fmi3Error, extra);
    }
    if (fabs(t - v->time) > 1e-9 * (1.0 + fabs(t))) {
        snprintf(text, sizeof(text), "fmi3DoStep: currentCommunicationPoint %.17g is not the FMU time %.17g",
                 t, v->time);
        message(c, fmi3Error, text);
        return finish(c, "fmi3DoStep", fmi3Error, extra);
    }
    if (c->stop_time_defined && end > c->stop_time + 1e-9 * h) {
        message(c, fmi3Error, "fmi3DoStep: step ends after stopTime");
        return finish(c, "fmi3DoStep", fmi3Error, extra);
    }
    if (reaches(end, v->error_at, h)) {
        snprintf(text, sizeof(text), "error_at: step to %.17g reaches %.17g", end, v->error_at);
        message(c, fmi3Error, text);
        return finish(c, "fmi3DoStep", fmi3Error, extra);
    }
    if (reaches(end, v->fatal_at, h)) {
        snprintf(text, sizeof(text), "fatal_at: step to %.17g reaches %.17g", end, v->fatal_at);
        message(c, fmi3Fatal, text);
        return finish(c, "fmi3DoStep", fmi3Fatal, extra);
    }
    if (!c->discard_done && reaches(end, v->discard_at, h)) {
        c->discard_done = 1;
        snprintf(text, sizeof(text), "discard_at: step to %.17g reaches %.17g", end, v->discard_at);
        message(c, fmi3Discard, text);
        return finish(c, "fmi3DoStep", fmi3Discard, extra);
    }
    if (reaches(end, v->terminate_at, h)) {
        term = 1;
        if (c->early_return_allowed && v->terminate_at < end - 1e-9 * h && v->terminate_at > t) {
            reached = v->terminate_at;
            early = 1;
        }
    }
    advance(v, reached - t);
    v->time = reached;
    v->set_since_step = 0;
    *terminateSimulation = term ? true : false;
    *earlyReturn = early ? true : false;
    *lastSuccessfulTime = reached;
    if (term) {
        v->terminate_requested = 1;
        snprintf(text, sizeof(text), "terminate_at: terminateSimulation at %.17g", reached);
        message(c, fmi3OK, text);
        snprintf(extra, sizeof(extra), "t=%.17g h=%.17g terminateSimulation=1 earlyReturn=%d lastSuccessfulTime=%.17g",
                 t, h, early, reached);
    }
    return finish(c, "fmi3DoStep", status, extra);
}

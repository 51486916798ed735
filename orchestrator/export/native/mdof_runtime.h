/* mdof native runtime: executes a core's exported description (docs/native.md).
 * Plain C99, libc and libm only, no platform calls. One translation unit per FMU:
 * fmi2.c or fmi3.c includes this runtime and the generated model_data.c, so every
 * symbol but the FMI functions is static (several FMUs can be linked together). */
#ifndef MDOF_RUNTIME_H
#define MDOF_RUNTIME_H

#include <stddef.h>

enum { MDOF_LTI = 1, MDOF_CLAMP, MDOF_TABLE, MDOF_SEQUENCE, MDOF_DELAY, MDOF_TRIP, MDOF_SAMPLED };
enum { MDOF_PARAMETER = 1, MDOF_CALCULATED, MDOF_INPUT, MDOF_OUTPUT };
enum { MDOF_REAL = 1, MDOF_INTEGER, MDOF_BOOLEAN, MDOF_STRING };
enum { MDOF_SET = 1, MDOF_NEG, MDOF_RATIO };
/* status codes, the FMI numbering */
enum { MDOF_OK = 0, MDOF_WARNING = 1, MDOF_DISCARD = 2, MDOF_ERROR = 3 };
/* port flags */
#define MDOF_FIXED 1        /* baked at export: only the exported value is accepted */
#define MDOF_NO_ZERO 2      /* 0 needs the design step */
#define MDOF_NO_NEGATIVE 4  /* a negative value is refused by the core */

typedef struct {
    int type;
    int n_in, in;    /* input signals: offset in ints[] */
    int n_out, out;  /* output signals */
    int n;           /* Lti: states; Delay: length; Table: points; Sequence: rows; Sampled: inner blocks */
    int first;       /* Sampled: index of its first inner block */
    int in2, out2;   /* Sampled: inner slots of its inputs and outputs (offsets in ints[]) */
    int s;           /* offset of its state in the state vector */
    int p[5];        /* offsets in the parameter pool (Lti: A B C D x0; Clamp: lo hi; Table: scale
                        time_scale; Sequence: scale; Delay: init; Trip: threshold; Sampled:
                        period start y0) */
    int big[2];      /* offsets in the constant data (Table: times values; Sequence: values) */
    const char *name;
    const char *message; /* Trip */
} mdof_block;

typedef struct {
    const char *name;
    int causality, type;
    int signal;          /* inputs, outputs: signal index */
    double start;        /* parameters, calculated parameters (not String) */
    const char *start_string;
    int flags;
} mdof_port;

typedef struct {
    int port;    /* the parameter */
    int kind;    /* MDOF_SET: v = p; MDOF_NEG: v = -p; MDOF_RATIO: v = v0 * p / p0 */
    int target;  /* pool index, or -1 - port index of a calculated parameter */
    int zero_inf; /* p = 0 gives +inf (SET) or -inf (NEG) */
    double v0, p0;
} mdof_rule;

typedef struct {                 /* FMI 3 variables: consecutive ports */
    const char *name;
    int first, count;
} mdof_var3;

typedef struct {
    const char *identifier, *token, *reexport;
    double h, start, stop;        /* the step it was discretized for; the exported experiment */
    int n_blocks, n_top, n_signals, n_states, n_scratch;
    const mdof_block *blocks;
    const int *ints;
    int n_pool;
    const double *pool;
    const double *big;
    int n_ports;
    const mdof_port *ports;
    int n_rules;
    const mdof_rule *rules;
    int n_vars3;
    const mdof_var3 *vars3;
} mdof_model;

typedef void (*mdof_logger)(void *env, int status, const char *message);

typedef struct mdof_inst mdof_inst;

#endif

/* mdof native runtime: executes a core's description (docs/native.md). Plain C99, libc and
 * libm only, no platform calls. One translation unit per FMU: fmi2.c or fmi3.c includes
 * mdof_data.c (the description file) and mdof_runtime.c (the evaluator), so every symbol but
 * the FMI functions is static (several FMUs can be linked together). The binary is the same
 * for every model: what a model is comes from its description file, read at run time. */
#ifndef MDOF_RUNTIME_H
#define MDOF_RUNTIME_H

#include <stddef.h>
#include <stdint.h>

enum { MDOF_LTI = 1, MDOF_CLAMP, MDOF_TABLE, MDOF_SEQUENCE, MDOF_DELAY, MDOF_TRIP, MDOF_SAMPLED };
enum { MDOF_PARAMETER = 1, MDOF_CALCULATED, MDOF_INPUT, MDOF_OUTPUT };
enum { MDOF_REAL = 1, MDOF_INTEGER, MDOF_BOOLEAN, MDOF_STRING };
enum { MDOF_SET = 1, MDOF_NEG, MDOF_RATIO };
/* status codes, the FMI numbering */
enum { MDOF_OK = 0, MDOF_WARNING = 1, MDOF_DISCARD = 2, MDOF_ERROR = 3 };
/* port flags */
#define MDOF_FIXED 1        /* only the value the description was made for is accepted */
#define MDOF_NO_ZERO 2      /* 0 needs the design step */
#define MDOF_NO_NEGATIVE 4  /* a negative value is refused by the core */

/* the format version of the description file (mdof_data.c) */
#define MDOF_FORMAT 2
/* the FMU's own description: a file of its resources folder */
#define MDOF_DEFAULT_FILE "description.txt"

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
    char *name;
    char *message;   /* Trip */
} mdof_block;

typedef struct {
    char *name;
    int causality, type;
    int signal;          /* inputs, outputs: signal index */
    double start;        /* the value the description was made for (not String) */
    char *start_string;  /* String parameters */
    int flags;
    double min, max;     /* the physical range (-inf, inf: none); a parameter outside is refused */
} mdof_port;

typedef struct {
    int port;    /* the parameter */
    int kind;    /* MDOF_SET: v = p; MDOF_NEG: v = -p; MDOF_RATIO: v = v0 * p / p0 */
    int target;  /* pool index, or -1 - port index of a calculated parameter */
    int zero_inf; /* p = 0 gives +inf (SET) or -inf (NEG) */
    double v0, p0;
} mdof_rule;

typedef struct {                 /* FMI 3 variables: consecutive ports */
    char *name;
    int first, count;
} mdof_var3;

/* a parsed description file (mdof_data.c); owned by the instances that read it */
typedef struct {
    char *identifier, *token, *reexport;
    double h, start, stop;        /* the step it was discretized for; the experiment */
    int n_blocks, n_top, n_signals, n_states, n_scratch, n_ints;
    mdof_block *blocks;
    int *ints;
    int n_pool, n_big;
    double *pool;
    double *big;
    int n_ports;
    mdof_port *ports;
    int n_rules;
    mdof_rule *rules;
    int n_vars3;
    mdof_var3 *vars3;
    uint32_t crc;                 /* CRC-32 of the file: its identity in an FMU state */
} mdof_model;

typedef void (*mdof_logger)(void *env, int status, const char *message);

typedef struct mdof_inst mdof_inst;

#endif

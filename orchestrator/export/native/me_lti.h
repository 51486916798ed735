/* mdof Model Exchange runtime: a core's continuous linear system x' = A x + B u,
 * y = C x + D u, executed from the exported data (me_data.h, generated; docs/native.md, "Model
 * Exchange"). Plain C99, libc only; no model equation here. Shared by me_fmi2.c and
 * me_fmi3.c, which include it once per FMU.
 *
 * Values by value reference (one array r[], the modelDescription agrees):
 *   [0, NX)                 the states (local, continuous; start = the exported x0)
 *   [NX, 2 NX)              their derivatives
 *   [2 NX, 2 NX + NU)       the inputs (continuous)
 *   [2 NX + NU, NR)         the outputs
 */
#ifndef MDOF_ME_LTI_H
#define MDOF_ME_LTI_H

#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include "me_data.h"

#define ME_NR (2 * ME_NX + ME_NU + ME_NY)
#define ME_X 0
#define ME_DX ME_NX
#define ME_U (2 * ME_NX)
#define ME_Y (2 * ME_NX + ME_NU)

typedef struct {
    double time;
    double r[ME_NR];
} me_model;

/* derivatives and outputs from the states and inputs */
static void me_update(me_model *m) {
    int i, j;
    double *r = m->r;
    for (i = 0; i < ME_NX; i++) {
        double s = 0.0;
        for (j = 0; j < ME_NX; j++) s += ME_A[i * ME_NX + j] * r[ME_X + j];
        for (j = 0; j < ME_NU; j++) s += ME_B[i * ME_NU + j] * r[ME_U + j];
        r[ME_DX + i] = s;
    }
    for (i = 0; i < ME_NY; i++) {
        double s = 0.0;
        for (j = 0; j < ME_NX; j++) s += ME_C[i * ME_NX + j] * r[ME_X + j];
        for (j = 0; j < ME_NU; j++) s += ME_D[i * ME_NU + j] * r[ME_U + j];
        r[ME_Y + i] = s;
    }
}

static void me_defaults(me_model *m) {
    int i;
    memset(m, 0, sizeof(*m));
    for (i = 0; i < ME_NX; i++) m->r[ME_X + i] = ME_X0[i];
    for (i = 0; i < ME_NU; i++) m->r[ME_U + i] = ME_U0[i];
    me_update(m);
}

/* 1: a state (settable before initialization), 2: an input (settable but after
 * termination), 3: calculated; 0: no such value reference */
static int me_kind(unsigned vr) {
    int64_t v = (int64_t)vr; /* signed (ME_NX may be 0) and wider than any vr: a 32-bit
                              * long (win64) would make a vr >= 2^31 negative, a state */
    if (v < ME_NX) return 1;
    if (v < 2 * ME_NX) return 3;
    if (v < 2 * ME_NX + ME_NU) return 2;
    return v < ME_NR ? 3 : 0;
}

#endif

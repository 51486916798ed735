/* The four Model Exchange test models, shared by me2.c (FMI 2) and me3.c (FMI 3); see README.md.
 *
 * One model is compiled in, chosen by a definition that build.py passes:
 *   MODEL_LINEAR_ODE   x' = v, v' = -2 zeta omega v - omega^2 x (a damped oscillator)
 *   MODEL_BALL         a bouncing ball: state event h = 0, v := -e v, terminate at rest
 *   MODEL_STAIR        a stair rising by `height` at t_first + i period (time events), each
 *                      rise taken in `substeps` event iterations; area' = y; a step event
 *                      (CompletedIntegratorStep) at the first completed step at or after
 *                      step_event_at, a terminate request there at or after stop_at
 *   MODEL_FEEDTHROUGH  x' = -a x + b u, y = k u + x + offset (u continuous, offset discrete)
 *
 * Every model has Real variables with value references 1 .. NR-1 (r[vr]), one Integer output
 * slot (`count`, value reference VR_COUNT, used by the ball and the stair) and the String
 * parameter `logfile` (VR_LOGFILE). Value references and kinds must agree with models.py.
 */
#ifndef CFMU_ME_MODELS_H
#define CFMU_ME_MODELS_H

#include <math.h>

#define VR_COUNT 50
#define VR_LOGFILE 100

/* What a variable is, which decides where it may be set (me2.c, me3.c). */
typedef enum {
    K_NONE,      /* no such value reference */
    K_PARAMETER, /* fixed parameter, initial = exact */
    K_INPUT,     /* continuous input: settable in Continuous-Time Mode */
    K_INPUT_D,   /* discrete input: settable in Event Mode only (after initialization) */
    K_STATE,     /* continuous state (calculated from parameters in Initialization Mode) */
    K_CALC       /* derivative, output, event indicator: calculated */
} Kind;

#if defined(MODEL_LINEAR_ODE)
enum { VR_OMEGA = 1, VR_ZETA, VR_X0, VR_V0, VR_NAN_AT, VR_X, VR_V, VR_DER_X, VR_DER_V, NR };
#define NX 2
#define NZ 0
static const unsigned STATE_VR[NX] = {VR_X, VR_V};
static const unsigned DERIVATIVE_VR[NX] = {VR_DER_X, VR_DER_V};
static const double NOMINAL[NX] = {1.0, 1.0};
static const Kind KIND[NR] = {K_NONE, K_PARAMETER, K_PARAMETER, K_PARAMETER, K_PARAMETER,
                              K_PARAMETER, K_STATE, K_STATE, K_CALC, K_CALC};
static const double START[NR] = {0, 6.283185307179586, 0.05, 1.0, 0.0, -1.0, 1.0, 0.0, 0, 0};
#elif defined(MODEL_BALL)
enum { VR_G = 1, VR_E, VR_H0, VR_V0, VR_V_MIN, VR_H, VR_V, VR_DER_H, VR_DER_V, VR_T_IMPACT, VR_Z,
       NR };
#define NX 2
#define NZ 1
static const unsigned STATE_VR[NX] = {VR_H, VR_V};
static const unsigned DERIVATIVE_VR[NX] = {VR_DER_H, VR_DER_V};
static const double NOMINAL[NX] = {1.0, 1.0};
static const Kind KIND[NR] = {K_NONE, K_PARAMETER, K_PARAMETER, K_PARAMETER, K_PARAMETER,
                              K_PARAMETER, K_STATE, K_STATE, K_CALC, K_CALC, K_CALC, K_CALC};
static const double START[NR] = {0, 9.81, 0.7, 1.0, 0.0, 0.5, 1.0, 0.0, 0, 0, -1.0, 0};
#elif defined(MODEL_STAIR)
enum { VR_PERIOD = 1, VR_HEIGHT, VR_T_FIRST, VR_SUBSTEPS, VR_Y, VR_T_STEP, VR_AREA, VR_DER_AREA,
       VR_STEP_EVENT_AT, VR_T_STEP_EVENT, VR_STOP_AT, NR };
#define NX 1
#define NZ 0
static const unsigned STATE_VR[NX] = {VR_AREA};
static const unsigned DERIVATIVE_VR[NX] = {VR_DER_AREA};
static const double NOMINAL[NX] = {1.0};
static const Kind KIND[NR] = {K_NONE, K_PARAMETER, K_PARAMETER, K_PARAMETER, K_PARAMETER,
                              K_CALC, K_CALC, K_STATE, K_CALC, K_PARAMETER, K_CALC, K_PARAMETER};
static const double START[NR] = {0, 0.3, 1.0, 0.1, 2.0, 0.0, -1.0, 0.0, 0, -1.0, -1.0, -1.0};
#elif defined(MODEL_FEEDTHROUGH)
enum { VR_A = 1, VR_B, VR_K, VR_X0, VR_U, VR_OFFSET, VR_X, VR_DER_X, VR_Y, NR };
#define NX 1
#define NZ 0
static const unsigned STATE_VR[NX] = {VR_X};
static const unsigned DERIVATIVE_VR[NX] = {VR_DER_X};
static const double NOMINAL[NX] = {1e-3};
static const Kind KIND[NR] = {K_NONE, K_PARAMETER, K_PARAMETER, K_PARAMETER, K_PARAMETER,
                              K_INPUT, K_INPUT_D, K_STATE, K_CALC, K_CALC};
static const double START[NR] = {0, 2.0, 1.0, 0.5, 0.0, 0.0, 0.0, 0.0, 0, 0};
#else
#error define one of MODEL_LINEAR_ODE, MODEL_BALL, MODEL_STAIR, MODEL_FEEDTHROUGH
#endif

typedef struct {
    double time;
    double r[NR];
    int count;
    double next_event;  /* the next time event (stair), valid if next_event_defined */
    int next_event_defined;
    int pending;        /* stair: event iterations still to take at this instant */
    int step_event;     /* stair: 0 none yet, 1 asked for (CompletedIntegratorStep), 2 taken */
} Model;

/* What one event update (fmi2NewDiscreteStates / fmi3UpdateDiscreteStates) reports. */
typedef struct {
    int more;            /* newDiscreteStatesNeeded / discreteStatesNeedUpdate */
    int terminate;       /* terminateSimulation */
    int states_changed;  /* valuesOfContinuousStatesChanged */
} EventResult;

static Kind kind_of(unsigned vr) { return vr > 0 && vr < NR ? KIND[vr] : K_NONE; }

static void model_defaults(Model *m) {
    int i;
    m->time = 0.0;
    for (i = 0; i < NR; i++) m->r[i] = START[i];
    m->count = 0;
    m->next_event = 0.0;
    m->next_event_defined = 0;
    m->pending = 0;
    m->step_event = 0;
}

/* Everything calculated from time, states, inputs and parameters. */
static void model_update(Model *m) {
    double *r = m->r;
#if defined(MODEL_LINEAR_ODE)
    r[VR_DER_X] = r[VR_V];
    r[VR_DER_V] = -2.0 * r[VR_ZETA] * r[VR_OMEGA] * r[VR_V] - r[VR_OMEGA] * r[VR_OMEGA] * r[VR_X];
    if (r[VR_NAN_AT] >= 0.0 && m->time >= r[VR_NAN_AT]) r[VR_DER_V] = NAN;
#elif defined(MODEL_BALL)
    r[VR_DER_H] = r[VR_V];
    r[VR_DER_V] = -r[VR_G];
    r[VR_Z] = r[VR_H];
#elif defined(MODEL_STAIR)
    r[VR_DER_AREA] = r[VR_Y];
#elif defined(MODEL_FEEDTHROUGH)
    r[VR_DER_X] = -r[VR_A] * r[VR_X] + r[VR_B] * r[VR_U];
    r[VR_Y] = r[VR_K] * r[VR_U] + r[VR_X] + r[VR_OFFSET];
#endif
}

/* Initial equations (Initialization Mode, after every set): states from parameters. */
static void model_initial(Model *m) {
    double *r = m->r;
#if defined(MODEL_LINEAR_ODE)
    r[VR_X] = r[VR_X0];
    r[VR_V] = r[VR_V0];
#elif defined(MODEL_BALL)
    r[VR_H] = r[VR_H0];
    r[VR_V] = r[VR_V0];
    r[VR_T_IMPACT] = -1.0;
    m->count = 0;
#elif defined(MODEL_STAIR)
    r[VR_Y] = 0.0;
    r[VR_T_STEP] = -1.0;
    r[VR_AREA] = 0.0;
    m->count = 0;
    m->pending = 0;
    m->step_event = 0;
    r[VR_T_STEP_EVENT] = -1.0;
    m->next_event = r[VR_T_FIRST];
    m->next_event_defined = 1;
#elif defined(MODEL_FEEDTHROUGH)
    r[VR_X] = r[VR_X0];
#endif
    model_update(m);
}

static void model_indicators(const Model *m, double z[]) {
#if NZ > 0
    z[0] = m->r[VR_Z];
#else
    (void)m;
    (void)z;
#endif
}

/* One event update at the current time (Event Mode). */
static void model_event(Model *m, EventResult *ev) {
    double *r = m->r;
    ev->more = ev->terminate = ev->states_changed = 0;
#if defined(MODEL_BALL)
    if (r[VR_H] <= 0.0 && r[VR_V] < 0.0) { /* the impact: reinitialize the velocity */
        r[VR_H] = 0.0;
        r[VR_V] = -r[VR_E] * r[VR_V];
        r[VR_T_IMPACT] = m->time;
        m->count++;
        ev->states_changed = 1;
        if (r[VR_V] < r[VR_V_MIN]) ev->terminate = 1; /* at rest */
    }
#elif defined(MODEL_STAIR)
    if (m->step_event == 1) { /* the event CompletedIntegratorStep asked for */
        m->step_event = 2;
        r[VR_T_STEP_EVENT] = m->time;
    }
    /* a rise is due at next_event (to a relative 1e-12, time events are met exactly) */
    if (!m->pending && m->time >= m->next_event - 1e-12 * (1.0 + fabs(m->next_event))) {
        m->pending = r[VR_SUBSTEPS] >= 1.0 ? (int)r[VR_SUBSTEPS] : 1;
        r[VR_T_STEP] = m->time;
    }
    if (m->pending) { /* one part of the rise per event iteration */
        r[VR_Y] += r[VR_HEIGHT] / (r[VR_SUBSTEPS] >= 1.0 ? (int)r[VR_SUBSTEPS] : 1);
        if (--m->pending == 0) {
            m->count++;
            r[VR_Y] = r[VR_HEIGHT] * m->count; /* no rounding drift */
            m->next_event = r[VR_T_FIRST] + m->count * r[VR_PERIOD];
        }
        ev->more = m->pending > 0;
    }
#else
    (void)r;
#endif
    model_update(m);
}

/* After a completed integrator step: (enter Event Mode, terminate) requests. */
static void model_completed(Model *m, int *enter, int *terminate) {
    *enter = *terminate = 0;
#if defined(MODEL_STAIR)
    if (m->r[VR_STEP_EVENT_AT] >= 0.0 && m->step_event == 0 && m->time >= m->r[VR_STEP_EVENT_AT]) {
        m->step_event = 1;
        *enter = 1;
    }
    if (m->r[VR_STOP_AT] >= 0.0 && m->time >= m->r[VR_STOP_AT]) *terminate = 1;
#else
    (void)m;
#endif
}

#endif

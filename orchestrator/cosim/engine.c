/* The master's stepping loop in C: executes the plan data of orchestrator/cosim/engine.py, the
 * same transfers, delay rings, step multiples, unit conversions, bounds and records the Python
 * reference loop (orchestrator/cosim/master.py, execute) interprets, operation for operation
 * and in the same order (docs/master.md, "The compiled engine").
 *
 * mdof_run() steps until the run ends or Python must act: a full chunk of recorded rows
 * (unpaced runs), the first call whose status is not OK (the call, its status and time are
 * left in the Engine), the divergence guard, a signal, the test hook. It resumes where it
 * returned (Engine.k, phase, pos). A paced run hands full chunks to a writer thread instead
 * (double buffer, mdof_chunk_*) and goes on in the other buffer; it waits (and counts it) only
 * when both are full.
 *
 * Plain C99 plus POSIX (clock_gettime, clock_nanosleep, sigaction, pthread, sched, mlockall),
 * compiled at first use with -ffp-contract=off so that no fused multiply-add makes a result
 * depend on the engine. It is master code, not FMU code. */
#define _GNU_SOURCE

#include <errno.h>
#include <math.h>
#include <pthread.h>
#include <sched.h>
#include <signal.h>
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <sys/resource.h>
#include <time.h>

/* value stores and the C types of FMU value buffers (engine.py: STORES, VTYPES) */
enum { S_FLOAT, S_INT, S_UINT, S_BOOL };
enum { V_F64, V_F32, V_I8, V_U8, V_I16, V_U16, V_I32, V_U32, V_I64, V_U64, V_B8, V_B32 };
/* calling conventions: FMI 2 (and thunks) fn(c, vr, nvr, values); FMI 3 fn(..., nvalues) */
enum { A_FMI2, A_FMI3, A_THUNK };
/* where a communication point is (Engine.phase) and why mdof_run returned */
enum { P_POINT, P_OPS, P_RECORD, P_PUSH, P_STEPS };
enum { R_DONE, R_STATUS, R_DIVERGED, R_INTERRUPTED, R_HOOK, R_CHUNK, R_ABORTED };

typedef void (*mdof_fn)(void);
typedef int (*io2_t)(void *, const uint32_t *, size_t, void *);
typedef int (*io3_t)(void *, const uint32_t *, size_t, void *, size_t);
typedef int (*step2_t)(void *, double, double, int);
typedef int (*step3_t)(void *, double, double, _Bool, _Bool *, _Bool *, _Bool *, double *);
typedef int (*stepx_t)(void *, double, double);

/* one batched get or set (engine.py: Op) */
typedef struct {
    int32_t get, api, inst, multiple;
    int32_t n, nvr, store, to_store; /* store: of the slots; to_store: of the inputs (set) */
    int32_t vtype, pad;
    int64_t nvalues;
    mdof_fn fn; /* a function pointer of its own type (ctypes: a c_void_p of the same size) */
    void *c;
    const uint32_t *vrs;
    void *values;          /* the call's buffer, nvalues of vtype */
    const int64_t *slots;  /* n slots in the store */
    const int64_t *pick;   /* get: position in values of each element; set: its shadow index */
    void *shadow;          /* set: the instance's whole arrays (to_store's type); NULL: none */
    const int64_t *whole;  /* set: the shadow index of each position in values */
    const double *gain;    /* set into floats: input = gain src + offset; NULL: none */
    const double *offset;
} Op;

/* one component's doStep (engine.py: Stepper) */
typedef struct {
    int32_t api, inst, multiple, pad;
    mdof_fn fn;
    void *c;
    _Bool *flags[3]; /* FMI 3: eventHandlingNeeded, terminateSimulation, earlyReturn */
    double *last;    /* FMI 3: lastSuccessfulTime */
} Stepper;

typedef struct {
    pthread_mutex_t mu;
    pthread_cond_t cv;
    int64_t ready[2]; /* rows of a full buffer the writer has not given back; 0: free */
    int closing, aborted;
} Sync;

typedef struct {
    /* the plan */
    Op *ops;
    Stepper *steppers;
    int32_t n_ops, n_steppers, n_out, nd;
    void *stores[4];
    const int64_t *delayed_src, *delayed_n;
    double *ring; /* nd x ring_len, row-major */
    int64_t ring_len;
    const double *bounds;
    int32_t guard, n_rec;
    const int64_t *rec_idx;
    int32_t n_trec[4];
    const int64_t *trec_idx[4];
    void *chunk[2][4]; /* per buffer, per store: chunk_rows x columns */
    int64_t chunk_rows;
    double t0, h;
    int64_t final_k, hook_k;
    uint8_t *stopped; /* per instance: no more sets or steps (it asked to end the run) */
    /* pacing: point k is due at w0 + k period (CLOCK_MONOTONIC seconds) */
    int32_t paced, profile;
    double period, spin, w0;
    double *late; /* per point: the start of its work minus its due time (>= 0) */
    double *ends; /* per point: the end of its work */
    int64_t points, writer_waits;
    /* profiling: seconds inside the FMU calls, wall seconds inside mdof_run */
    double call_s, run_s;
    /* where the loop is */
    int64_t k, ci;
    int32_t phase, pos, buf, pad0;
    /* the call that returned: op (>= 0) or stepper (-1 - index), status, time, FMI 3 flags */
    int32_t where, status, flagged, pad1;
    double t_call;
    Sync *sync;
    /* the stepping thread inside mdof_run (RUSAGE_THREAD): minor and major page faults,
     * involuntary context switches (preempted), CPU time (s) */
    int64_t minflt, majflt, nivcsw;
    double cpu_s;
} Engine;

static const int STORE_VT[4] = {V_F64, V_I64, V_U64, V_B8};

typedef union {
    double f;
    int64_t i;
    uint64_t u;
} Val;

/* element j of array a of C type vt, in its store's representation (floats: f, unsigned 64:
 * u, booleans 0/1 and other integers: i); Float32 widens exactly */
static Val load(const void *a, int vt, int64_t j) {
    Val v;
    v.u = 0;
    switch (vt) {
    case V_F64: v.f = ((const double *)a)[j]; break;
    case V_F32: v.f = (double)((const float *)a)[j]; break;
    case V_I8: v.i = ((const int8_t *)a)[j]; break;
    case V_U8: v.i = ((const uint8_t *)a)[j]; break;
    case V_I16: v.i = ((const int16_t *)a)[j]; break;
    case V_U16: v.i = ((const uint16_t *)a)[j]; break;
    case V_I32: v.i = ((const int32_t *)a)[j]; break;
    case V_U32: v.i = (int64_t)((const uint32_t *)a)[j]; break;
    case V_I64: v.i = ((const int64_t *)a)[j]; break;
    case V_U64: v.u = ((const uint64_t *)a)[j]; break;
    case V_B8: v.i = ((const unsigned char *)a)[j] != 0; break;
    case V_B32: v.i = ((const int *)a)[j] != 0; break;
    default: break;
    }
    return v;
}

/* store v (in its store's representation) as element j of array a of C type vt */
static void put(void *a, int vt, int64_t j, Val v) {
    switch (vt) {
    case V_F64: ((double *)a)[j] = v.f; break;
    case V_F32: ((float *)a)[j] = (float)v.f; break;
    case V_I8: ((int8_t *)a)[j] = (int8_t)v.i; break;
    case V_U8: ((uint8_t *)a)[j] = (uint8_t)v.i; break;
    case V_I16: ((int16_t *)a)[j] = (int16_t)v.i; break;
    case V_U16: ((uint16_t *)a)[j] = (uint16_t)v.i; break;
    case V_I32: ((int32_t *)a)[j] = (int32_t)v.i; break;
    case V_U32: ((uint32_t *)a)[j] = (uint32_t)v.i; break;
    case V_I64: ((int64_t *)a)[j] = v.i; break;
    case V_U64: ((uint64_t *)a)[j] = v.u; break;
    case V_B8: ((unsigned char *)a)[j] = (unsigned char)(v.i != 0); break;
    case V_B32: ((int *)a)[j] = v.i != 0; break;
    default: break;
    }
}

/* a lossless connection's conversion between stores (schedule.py: integers into floats or
 * into UInt64) */
static Val convert(Val v, int from, int to) {
    Val r = v;
    if (from == to) return v;
    if (to == S_FLOAT) r.f = from == S_UINT ? (double)v.u : (double)v.i;
    else if (to == S_UINT) r.u = (uint64_t)v.i;
    else if (to == S_INT) r.i = (int64_t)v.u;
    return r;
}

static double now_s(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* ---------------------------------------------------------------- signals */
static volatile sig_atomic_t sig_count = 0, sig_num = 0;
static struct sigaction old_int, old_term;
static int installed = 0;

static void on_signal(int signum) {
    if (!sig_count) sig_num = signum;
    if (sig_count < 1000) sig_count = sig_count + 1;
}

/* install the handler for SIGINT and SIGTERM (``pending``: a signal that came before) */
int mdof_signals_install(int pending) {
    struct sigaction sa;
    memset(&sa, 0, sizeof(sa));
    sa.sa_handler = on_signal;
    sigemptyset(&sa.sa_mask);
    sig_count = pending ? 1 : 0;
    sig_num = pending;
    if (sigaction(SIGINT, &sa, &old_int) != 0) return -1;
    if (sigaction(SIGTERM, &sa, &old_term) != 0) {
        sigaction(SIGINT, &old_int, NULL);
        return -1;
    }
    installed = 1;
    return 0;
}

/* restore the handlers of before */
void mdof_signals_restore(void) {
    if (installed) {
        sigaction(SIGINT, &old_int, NULL);
        sigaction(SIGTERM, &old_term, NULL);
        installed = 0;
    }
}

/* the first signal received since the install (0: none); ``count``: how many */
int mdof_signal_received(int *count) {
    if (count) *count = (int)sig_count;
    return sig_count ? (int)sig_num : 0;
}

/* ---------------------------------------------------------------- real-time priority */
/* SCHED_FIFO at ``prio`` for the calling thread, then mlockall: 0 each granted, else errno */
int mdof_fifo(int prio) {
    struct sched_param sp;
    memset(&sp, 0, sizeof(sp));
    sp.sched_priority = prio;
    return pthread_setschedparam(pthread_self(), SCHED_FIFO, &sp);
}

int mdof_mlockall(void) { return mlockall(MCL_CURRENT | MCL_FUTURE) == 0 ? 0 : errno; }

void mdof_unprioritize(void) {
    struct sched_param sp;
    memset(&sp, 0, sizeof(sp));
    pthread_setschedparam(pthread_self(), SCHED_OTHER, &sp);
    munlockall();
}

/* ---------------------------------------------------------------- chunk hand-off */
Sync *mdof_sync_new(void) {
    Sync *s = (Sync *)calloc(1, sizeof(Sync));
    if (!s) return NULL;
    pthread_mutex_init(&s->mu, NULL);
    pthread_cond_init(&s->cv, NULL);
    return s;
}

void mdof_sync_free(Sync *s) {
    if (!s) return;
    pthread_cond_destroy(&s->cv);
    pthread_mutex_destroy(&s->mu);
    free(s);
}

/* the writer: wait until buffer b is full (its rows), or 0 once the run closed with b empty */
int64_t mdof_chunk_wait(Sync *s, int b) {
    int64_t n;
    pthread_mutex_lock(&s->mu);
    while (!s->ready[b] && !s->closing && !s->aborted) pthread_cond_wait(&s->cv, &s->mu);
    n = s->aborted ? 0 : s->ready[b];
    pthread_mutex_unlock(&s->mu);
    return n;
}

/* the writer gives buffer b back (written) */
void mdof_chunk_release(Sync *s, int b) {
    pthread_mutex_lock(&s->mu);
    s->ready[b] = 0;
    pthread_cond_broadcast(&s->cv);
    pthread_mutex_unlock(&s->mu);
}

/* wait until the writer gave every full buffer back */
/* the run is over: the writer writes what is full, then stops */
void mdof_chunk_close(Sync *s) {
    pthread_mutex_lock(&s->mu);
    s->closing = 1;
    pthread_cond_broadcast(&s->cv);
    pthread_mutex_unlock(&s->mu);
}

/* the writer failed: the engine stops at its next hand-off */
void mdof_chunk_abort(Sync *s) {
    pthread_mutex_lock(&s->mu);
    s->aborted = 1;
    pthread_cond_broadcast(&s->cv);
    pthread_mutex_unlock(&s->mu);
}

/* the current buffer is full: hand it over, continue in the other one once it is free */
static int hand_off(Engine *e) {
    Sync *s = e->sync;
    int nb = e->buf ^ 1, aborted;
    pthread_mutex_lock(&s->mu);
    s->ready[e->buf] = e->ci;
    pthread_cond_broadcast(&s->cv);
    if (s->ready[nb] && !s->aborted) e->writer_waits++;
    while (s->ready[nb] && !s->aborted) pthread_cond_wait(&s->cv, &s->mu);
    aborted = s->aborted;
    pthread_mutex_unlock(&s->mu);
    e->buf = nb;
    e->ci = 0;
    return aborted;
}

/* ---------------------------------------------------------------- pacing */
static void sleep_until(double t) {
    struct timespec ts;
    double whole = floor(t);
    ts.tv_sec = (time_t)whole;
    ts.tv_nsec = (long)((t - whole) * 1e9);
    if (ts.tv_nsec > 999999999L) ts.tv_nsec = 999999999L;
    while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, NULL) == EINTR)
        if (sig_count) return;
}

/* wait until point k is due (realtime.py: the same policy); a signal cuts the wait short */
static void wait_point(Engine *e, int64_t k) {
    double now = now_s(), due;
    if (k == 0) e->w0 = now;
    else e->ends[k - 1] = now;
    due = e->w0 + (double)k * e->period;
    while (due - now > e->spin && !sig_count) { /* sleep in slices of at most 20 ms */
        double until = due - e->spin;
        sleep_until(until < now + 0.02 ? until : now + 0.02);
        now = now_s();
    }
    while (now < due && !sig_count) now = now_s();
    e->late[k] = now > due ? now - due : 0.0;
    e->points = k + 1;
}

/* ---------------------------------------------------------------- calls */
static int call_io(const Op *op) {
    if (op->api == A_FMI3)
        return ((io3_t)op->fn)(op->c, op->vrs, (size_t)op->nvr, op->values, (size_t)op->nvalues);
    return ((io2_t)op->fn)(op->c, op->vrs, (size_t)op->nvr, op->values);
}

/* one get or set: sources converted into the call's buffer (through the shadow of whole FMI 3
 * arrays), the call, the values into the store (get, status ok or warning) */
static int run_op(Engine *e, const Op *op) {
    int64_t i;
    int st, svt = STORE_VT[op->to_store];
    double t = 0.0;
    if (!op->get && op->store == S_FLOAT && op->to_store == S_FLOAT && op->vtype == V_F64 &&
        !op->shadow) { /* the common case: float64 sources into a float64 buffer */
        const double *src = (const double *)e->stores[S_FLOAT];
        double *dst = (double *)op->values;
        if (op->gain)
            for (i = 0; i < op->n; i++) {
                double y = src[op->slots[i]] * op->gain[i];
                dst[i] = y + op->offset[i];
            }
        else
            for (i = 0; i < op->n; i++) dst[i] = src[op->slots[i]];
    } else if (!op->get) {
        const void *src = e->stores[op->store];
        int vt = STORE_VT[op->store];
        for (i = 0; i < op->n; i++) {
            Val v = convert(load(src, vt, op->slots[i]), op->store, op->to_store);
            if (op->gain) {
                double y = v.f * op->gain[i];
                v.f = y + op->offset[i];
            }
            if (op->shadow) put(op->shadow, svt, op->pick[i], v);
            else put(op->values, op->vtype, i, v);
        }
        if (op->shadow)
            for (i = 0; i < op->nvalues; i++)
                put(op->values, op->vtype, i, load(op->shadow, svt, op->whole[i]));
    }
    if (e->profile) t = now_s();
    st = call_io(op);
    if (e->profile) e->call_s += now_s() - t;
    if (op->get && (st == 0 || st == 1)) {
        void *dst = e->stores[op->store];
        int dvt = STORE_VT[op->store];
        if (op->vtype == V_F64 && dvt == V_F64 && !op->pick) {
            double *d = (double *)dst;
            const double *s = (const double *)op->values;
            for (i = 0; i < op->n; i++) d[op->slots[i]] = s[i];
        } else {
            for (i = 0; i < op->n; i++)
                put(dst, dvt, op->slots[i], load(op->values, op->vtype, op->pick ? op->pick[i] : i));
        }
    }
    return st;
}

static int run_step(Engine *e, const Stepper *s, double t, double dt, int32_t *flagged) {
    int st;
    double t_in = 0.0;
    if (e->profile) t_in = now_s();
    switch (s->api) {
    case A_FMI2: st = ((step2_t)s->fn)(s->c, t, dt, 1); break;
    case A_FMI3:
        st = ((step3_t)s->fn)(s->c, t, dt, 1, s->flags[0], s->flags[1], s->flags[2], s->last);
        *flagged = (st == 0 || st == 1) && (*s->flags[1] || *s->flags[2]);
        break;
    default: st = ((stepx_t)s->fn)(s->c, t, dt); break;
    }
    if (e->profile) e->call_s += now_s() - t_in;
    return st;
}

/* ---------------------------------------------------------------- the loop */
static void record(Engine *e) {
    const double *vals = (const double *)e->stores[S_FLOAT];
    double *row = (double *)e->chunk[e->buf][S_FLOAT] + e->ci * e->n_rec;
    int32_t j;
    int st;
    for (j = 0; j < e->n_rec; j++) row[j] = vals[e->rec_idx[j]];
    for (st = S_INT; st <= S_BOOL; st++) {
        int vt = STORE_VT[st];
        int64_t base = e->ci * e->n_trec[st];
        for (j = 0; j < e->n_trec[st]; j++)
            put(e->chunk[e->buf][st], vt, base + j, load(e->stores[st], vt, e->trec_idx[st][j]));
    }
    e->ci++;
}

static int within_bounds(const Engine *e) {
    const double *vals = (const double *)e->stores[S_FLOAT];
    int32_t i;
    for (i = 0; i < e->n_out; i++)
        if (!(fabs(vals[i]) <= e->bounds[i])) return 0; /* a NaN fails it too */
    return 1;
}

static int64_t ring_at(int64_t k, int64_t len) {
    int64_t r = k % len;
    return r < 0 ? r + len : r;
}

static int mdof_loop(Engine *e) {
    double *vals = (double *)e->stores[S_FLOAT];
    for (;;) {
        int64_t k = e->k;
        double t = e->t0 + (double)k * e->h;
        if (e->phase == P_POINT) {
            int32_t i;
            if (e->paced) wait_point(e, k);
            for (i = 0; i < e->nd; i++)
                vals[e->n_out + i] =
                    e->ring[i * e->ring_len + ring_at(k - e->delayed_n[i], e->ring_len)];
            e->phase = P_OPS;
            e->pos = 0;
        }
        if (e->phase == P_OPS) {
            while (e->pos < e->n_ops) {
                const Op *op = &e->ops[e->pos++];
                int st;
                if ((op->multiple != 1 && k % op->multiple) || (!op->get && e->stopped[op->inst]))
                    continue;
                st = run_op(e, op);
                if (st) {
                    e->where = (int32_t)(op - e->ops);
                    e->status = st;
                    e->flagged = 0;
                    e->t_call = t;
                    return R_STATUS;
                }
            }
            e->phase = P_RECORD;
        }
        if (e->phase == P_RECORD) {
            record(e);
            if (e->guard && !within_bounds(e)) return R_DIVERGED;
            e->phase = P_PUSH;
            if (e->ci == e->chunk_rows) {
                if (!e->sync) return R_CHUNK; /* Python flushes it, sets ci = 0, resumes */
                if (hand_off(e)) return R_ABORTED;
            }
        }
        if (e->phase == P_PUSH) {
            int32_t i;
            for (i = 0; i < e->nd; i++)
                e->ring[i * e->ring_len + ring_at(k, e->ring_len)] = vals[e->delayed_src[i]];
            if (k == e->final_k) return R_DONE;
            if (sig_count) return R_INTERRUPTED;
            e->phase = P_STEPS;
            e->pos = 0;
        }
        if (e->phase == P_STEPS) {
            while (e->pos < e->n_steppers) {
                const Stepper *s = &e->steppers[e->pos++];
                int32_t flagged = 0;
                int st;
                if ((s->multiple != 1 && k % s->multiple) || e->stopped[s->inst]) continue;
                st = run_step(e, s, t, (double)s->multiple * e->h, &flagged);
                if (st || flagged) {
                    e->where = -1 - (int32_t)(s - e->steppers);
                    e->status = st;
                    e->flagged = flagged;
                    e->t_call = t;
                    return R_STATUS;
                }
            }
        }
        e->k = k + 1;
        e->phase = P_POINT;
        if (!(k & 255) && e->hook_k >= 0 && k >= e->hook_k) {
            e->hook_k = -1;
            return R_HOOK;
        }
    }
}

static double cpu_of(const struct rusage *u) {
    return (double)(u->ru_utime.tv_sec + u->ru_stime.tv_sec) +
           1e-6 * (double)(u->ru_utime.tv_usec + u->ru_stime.tv_usec);
}

/* step from the state in ``e`` until the run ends or Python must act (see the top) */
int mdof_run(Engine *e) {
    double t = now_s();
    struct rusage u0, u1;
    int r, got = getrusage(RUSAGE_THREAD, &u0) == 0;
    r = mdof_loop(e);
    if (e->paced && (r == R_DONE || r == R_INTERRUPTED || r == R_DIVERGED) && e->points)
        e->ends[e->points - 1] = now_s();
    if (got && getrusage(RUSAGE_THREAD, &u1) == 0) {
        e->minflt += u1.ru_minflt - u0.ru_minflt;
        e->majflt += u1.ru_majflt - u0.ru_majflt;
        e->nivcsw += u1.ru_nivcsw - u0.ru_nivcsw;
        e->cpu_s += cpu_of(&u1) - cpu_of(&u0);
    }
    e->run_s += now_s() - t;
    return r;
}

size_t mdof_engine_size(void) { return sizeof(Engine); }
size_t mdof_op_size(void) { return sizeof(Op); }
size_t mdof_stepper_size(void) { return sizeof(Stepper); }

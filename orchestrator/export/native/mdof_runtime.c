/* mdof native runtime: the evaluation order of docs/native.md ("Evaluation order"), the
 * sample rule of src/fmu_kit/sampling.py, the parameter rules of docs/native.md
 * ("What is tunable"). An instance runs one description at a time: the FMU's own
 * (resources/description.txt, read at instantiation) or the one its String parameter
 * description_file names (read when that is set). Included by fmi2.c / fmi3.c after
 * mdof_data.c: everything here is static. */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "mdof_runtime.h"

#define MDOF_TOL 1e-9
/* header of the state vector: time, step index, outputs stale, terminated */
#define MDOF_HDR 4
/* header of an FMU state: phase, the description's CRC-32, the state vector's length */
#define MDOF_STATE_HDR 3

struct mdof_inst {
    mdof_model *def;    /* the FMU's own description */
    mdof_model *own;    /* the one description_file names; NULL: the default */
    const mdof_model *m;  /* the one in use */
    char *name, *token, *resources, *file;  /* instance, GUID/token, resources folder, file */
    mdof_logger log;
    void *env;
    int phase;          /* 0 instantiated, 1 initialization, 2 stepping, 3 terminated */
    double start;
    double *pv;         /* per port: parameter / calculated values, input values */
    char **ps;          /* per port: String values */
    double *P;          /* the parameter pool after the rules */
    double *mem;        /* state vector: header, signals, block states */
    double *sig, *st;
    double *scratch;
    double **tl, **vl;  /* per block: scaled table breakpoints and values */
    int *seg;           /* per block: table segment of the last query */
    char msg[1200];
};

static void mdof_log(mdof_inst *in, int status, const char *fmt, ...) {
    va_list ap;
    if (!in->log) return;
    va_start(ap, fmt);
    vsnprintf(in->msg, sizeof in->msg, fmt, ap);
    va_end(ap);
    in->log(in->env, status, in->msg);
}

static char *mdof_strdup(const char *s) {
    size_t n = strlen(s ? s : "") + 1;
    char *d = (char *)malloc(n);
    if (d) memcpy(d, s ? s : "", n);
    return d;
}

/* the per-description buffers */
static void mdof_free_buffers(mdof_inst *in) {
    int i;
    if (in->tl && in->m)
        for (i = 0; i < in->m->n_blocks; i++) { free(in->tl[i]); free(in->vl[i]); }
    free(in->tl); free(in->vl); free(in->seg); free(in->P); free(in->mem); free(in->scratch);
    in->tl = in->vl = NULL; in->seg = NULL; in->P = in->mem = in->scratch = NULL;
}

/* make ``m`` the description in use: buffers sized for it, the inputs' values kept */
static int mdof_use(mdof_inst *in, const mdof_model *m) {
    size_t nmem = (size_t)(MDOF_HDR + m->n_signals + m->n_states);
    int i;
    mdof_free_buffers(in);
    in->m = m;
    in->P = (double *)calloc((size_t)m->n_pool + 1, sizeof(double));
    in->mem = (double *)calloc(nmem, sizeof(double));
    in->scratch = (double *)calloc((size_t)m->n_scratch + 1, sizeof(double));
    in->tl = (double **)calloc((size_t)m->n_blocks + 1, sizeof(double *));
    in->vl = (double **)calloc((size_t)m->n_blocks + 1, sizeof(double *));
    in->seg = (int *)calloc((size_t)m->n_blocks + 1, sizeof(int));
    if (!in->P || !in->mem || !in->scratch || !in->tl || !in->vl || !in->seg) {
        mdof_log(in, MDOF_ERROR, "%s: out of memory", m->identifier);
        return MDOF_ERROR;
    }
    in->sig = in->mem + MDOF_HDR;
    in->st = in->sig + m->n_signals;
    for (i = 0; i < m->n_ports; i++) {
        const mdof_port *p = &m->ports[i];
        if (p->causality == MDOF_INPUT) in->sig[p->signal] = in->pv[i];
        else if (p->causality == MDOF_CALCULATED) in->pv[i] = p->start;
    }
    return MDOF_OK;
}

/* read and check a description file; NULL after logging why */
static mdof_model *mdof_load(mdof_inst *in, const char *value) {
    char err[600], *path = mdof_path(in->resources, value), *text;
    size_t n = 0;
    mdof_model *m = NULL;
    const mdof_model *d = in->def;
    int i;
    if (!path) return NULL;
    text = mdof_read_file(path, &n, err, sizeof err);
    if (text) {
        m = mdof_parse(text, n, err, sizeof err);
        free(text);
    }
    if (m && d) {  /* the interface of the FMU: same model, same export, same ports */
        int same = strcmp(m->identifier, d->identifier) == 0 && m->n_ports == d->n_ports
                   && m->n_vars3 == d->n_vars3;
        for (i = 0; same && i < m->n_ports; i++)
            same = strcmp(m->ports[i].name, d->ports[i].name) == 0
                   && m->ports[i].causality == d->ports[i].causality
                   && m->ports[i].type == d->ports[i].type;
        for (i = 0; same && i < m->n_vars3; i++)
            same = strcmp(m->vars3[i].name, d->vars3[i].name) == 0
                   && m->vars3[i].first == d->vars3[i].first
                   && m->vars3[i].count == d->vars3[i].count;
        if (!same) snprintf(err, sizeof err, "it describes model %.100s, not the interface of "
                            "this FMU (%.100s)", m->identifier, d->identifier);
        else if (strcmp(m->token, in->token) != 0)
            snprintf(err, sizeof err, "it was made for the FMU with GUID/token %.100s, this "
                     "FMU is %.100s", m->token, in->token);
        if (!same || strcmp(m->token, in->token) != 0) { mdof_model_free(m); m = NULL; }
    } else if (m && strcmp(m->token, in->token) != 0) {
        snprintf(err, sizeof err, "GUID/token mismatch: the modelDescription (%.100s) and "
                 "the description (%.100s) come from different exports", in->token, m->token);
        mdof_model_free(m);
        m = NULL;
    }
    if (!m)
        mdof_log(in, MDOF_ERROR, "%s: description file %.500s: %s",
                 d ? d->identifier : "native FMU", path, err);
    free(path);
    return m;
}

static void mdof_load_defaults(mdof_inst *in) {
    int i;
    const mdof_model *m = in->def;
    for (i = 0; i < m->n_ports; i++) {
        in->pv[i] = m->ports[i].start;
        if (m->ports[i].type == MDOF_STRING) {
            free(in->ps[i]);
            in->ps[i] = mdof_strdup(m->ports[i].start_string);
        }
    }
    free(in->file);
    in->file = mdof_strdup(MDOF_DEFAULT_FILE);
    mdof_use(in, m);
    mdof_model_free(in->own);
    in->own = NULL;
    in->phase = 0;
}

static void mdof_free_inst(mdof_inst *in) {
    int i;
    if (!in) return;
    mdof_free_buffers(in);
    if (in->ps && in->def)
        for (i = 0; i < in->def->n_ports; i++) free(in->ps[i]);
    mdof_model_free(in->own);
    mdof_model_free(in->def);
    free(in->ps); free(in->pv); free(in->name); free(in->token); free(in->resources);
    free(in->file);
    free(in);
}

/* an instance running the FMU's own description, read from resources/description.txt and
 * checked against the host's GUID / instantiation token; NULL after logging why */
static mdof_inst *mdof_new(const char *name, const char *token, char *resources,
                           mdof_logger log, void *env) {
    mdof_inst *in = (mdof_inst *)calloc(1, sizeof *in);
    if (!in) { free(resources); return NULL; }
    in->log = log; in->env = env;
    in->resources = resources;
    in->name = mdof_strdup(name);
    in->token = mdof_strdup(token ? token : "");
    if (!in->resources) {
        mdof_log(in, MDOF_ERROR, "native FMU: no resources folder (fmuResourceLocation / "
                 "resourcePath): its description is resources/%s", MDOF_DEFAULT_FILE);
        mdof_free_inst(in);
        return NULL;
    }
    if (!in->name || !in->token || !(in->def = mdof_load(in, MDOF_DEFAULT_FILE))) {
        mdof_free_inst(in);
        return NULL;
    }
    in->pv = (double *)calloc((size_t)in->def->n_ports + 1, sizeof(double));
    in->ps = (char **)calloc((size_t)in->def->n_ports + 1, sizeof(char *));
    if (!in->pv || !in->ps) { mdof_free_inst(in); return NULL; }
    mdof_load_defaults(in);
    if (!in->mem) { mdof_free_inst(in); return NULL; }
    return in;
}

/* description_file: read now (a missing or malformed file is refused at this call); the
 * parameters are checked against it at ExitInitializationMode */
static int mdof_set_file(mdof_inst *in, const char *value) {
    mdof_model *m;
    if (in->phase >= 2) {
        mdof_log(in, MDOF_ERROR, "%s: description_file cannot be set after initialization",
                 in->def->identifier);
        return MDOF_ERROR;
    }
    if (!value || !*value) value = MDOF_DEFAULT_FILE;
    if (strcmp(value, MDOF_DEFAULT_FILE) == 0) {
        m = NULL;
    } else if (!(m = mdof_load(in, value))) {
        return MDOF_ERROR;
    }
    if (mdof_use(in, m ? m : in->def) && !m) return MDOF_ERROR;
    mdof_model_free(in->own);
    in->own = m;
    if (!in->mem) return MDOF_ERROR;
    free(in->file);
    in->file = mdof_strdup(value);
    return in->file ? MDOF_OK : MDOF_ERROR;
}

/* set a numeric port (Real, Integer, Boolean as 0/1); parameters are checked at
 * ExitInitializationMode, against the description in use then */
static int mdof_set_value(mdof_inst *in, int i, double v) {
    const mdof_port *p = &in->m->ports[i];
    if (p->causality == MDOF_INPUT) {
        in->sig[p->signal] = v;
        in->pv[i] = v;
        in->mem[2] = 1.0;
        return MDOF_OK;
    }
    if (p->causality != MDOF_PARAMETER || in->phase >= 2) {
        mdof_log(in, MDOF_ERROR, "%s is not an input: it cannot be set after initialization"
                 " (or at all)", p->name);
        return MDOF_ERROR;
    }
    if (!(p->min <= v && v <= p->max) && (p->min > -HUGE_VAL || p->max < HUGE_VAL)) {
        /* outside a declared range, NaN included */
        mdof_log(in, MDOF_ERROR, "%s: %s = %.17g is outside its range [%g, %g]",
                 in->m->identifier, p->name, v, p->min, p->max);
        return MDOF_ERROR;
    }
    in->pv[i] = v;
    return MDOF_OK;
}

static const char *mdof_base(const char *s) {
    const char *b = s;
    for (; *s; s++)
        if (*s == '/' || *s == '\\') b = s + 1;
    return b;
}

static int mdof_set_string(mdof_inst *in, int i, const char *v) {
    const mdof_port *p = &in->m->ports[i];
    if (p->type != MDOF_STRING || p->causality != MDOF_PARAMETER || in->phase >= 2) {
        mdof_log(in, MDOF_ERROR, "%s: not a String parameter settable now", p->name);
        return MDOF_ERROR;
    }
    free(in->ps[i]);
    in->ps[i] = mdof_strdup(v ? v : "");
    return in->ps[i] ? MDOF_OK : MDOF_ERROR;
}

/* every parameter against the description in use (its flags, the values it was made for) */
static int mdof_check_parameters(mdof_inst *in) {
    const mdof_model *m = in->m;
    const char *which = in->own ? in->file : "resources/" MDOF_DEFAULT_FILE;
    int i;
    for (i = 0; i < m->n_ports; i++) {
        const mdof_port *p = &m->ports[i];
        double v = in->pv[i];
        if (p->causality != MDOF_PARAMETER) continue;
        if (p->type == MDOF_STRING) {
            /* a String is baked into the description; a file name is compared without its
             * folder (the data are in the description) */
            const char *s = in->ps[i];
            if (strcmp(s, p->start_string) != 0
                && strcmp(mdof_base(s), mdof_base(p->start_string)) != 0) {
                mdof_log(in, MDOF_ERROR, "%s: %s = '%.200s' differs from '%.200s', the value "
                         "its description (%.300s) was made for: make one for it (mdof run "
                         "--native, --fmus native) or re-export with %s --set COMPONENT.%s=...",
                         m->identifier, p->name, s, p->start_string, which, m->reexport,
                         p->name);
                return MDOF_ERROR;
            }
        } else if ((p->flags & MDOF_FIXED) && v != p->start) {
            mdof_log(in, MDOF_ERROR, "%s: %s = %.17g differs from %.17g, the value its "
                     "description (%.300s) was made for, and needs the design step in Python: "
                     "make a description for it (mdof run --native, --fmus native) or re-export "
                     "with %s --set COMPONENT.%s=%.17g", m->identifier, p->name, v, p->start,
                     which, m->reexport, p->name, v);
            return MDOF_ERROR;
        } else if ((p->flags & MDOF_NO_ZERO) && v == 0 && p->start != 0) {
            mdof_log(in, MDOF_ERROR, "%s: %s = 0 changes the model's structure: re-export "
                     "with %s --set COMPONENT.%s=0", m->identifier, p->name, m->reexport,
                     p->name);
            return MDOF_ERROR;
        } else if ((p->flags & MDOF_NO_NEGATIVE) && v < 0) {
            mdof_log(in, MDOF_ERROR, "%s: %s must not be negative, got %g", m->identifier,
                     p->name, v);
            return MDOF_ERROR;
        }
    }
    return MDOF_OK;
}

/* ---- evaluation ------------------------------------------------------------------------- */

static double mdof_interp(mdof_inst *in, int b, double t) {
    const double *tl = in->tl[b], *vl = in->vl[b];
    int n = in->m->blocks[b].n, i = in->seg[b];
    double w;
    if (!(tl[0] <= t && t <= tl[n - 1])) return 0.0;
    if (!(tl[i] <= t)) i = 0;
    while (i + 2 < n && tl[i + 1] < t) i++;
    in->seg[b] = i;
    if (t == tl[i + 1]) return vl[i + 1];
    w = (t - tl[i]) / (tl[i + 1] - tl[i]);
    return vl[i] + w * (vl[i + 1] - vl[i]);
}

static double mdof_instant(const double *P, const mdof_block *b, double start_shift, double j) {
    return (P[b->p[1]] + start_shift) + j * P[b->p[0]];
}

static double mdof_tol(double period, double ts) {
    double a = fabs(ts);
    return MDOF_TOL * (period > a ? period : a);
}

static int mdof_eval(mdof_inst *in, int first, int count, double t, double k);

static void mdof_lti_out(mdof_inst *in, const mdof_block *b) {
    const double *P = in->P, *C = P + b->p[2], *D = P + b->p[3], *x = in->st + b->s;
    const int *u = in->m->ints + b->in, *y = in->m->ints + b->out;
    double *tmp = in->scratch;
    int i, j;
    for (i = 0; i < b->n_out; i++) {
        double acc = 0.0;
        for (j = 0; j < b->n; j++) acc += C[i * b->n + j] * x[j];
        for (j = 0; j < b->n_in; j++) acc += D[i * b->n_in + j] * in->sig[u[j]];
        tmp[i] = acc;
    }
    for (i = 0; i < b->n_out; i++) in->sig[y[i]] = tmp[i];
}

static void mdof_lti_update(mdof_inst *in, const mdof_block *b) {
    const double *P = in->P, *A = P + b->p[0], *B = P + b->p[1];
    double *x = in->st + b->s, *tmp = in->scratch;
    const int *u = in->m->ints + b->in;
    int i, j;
    for (i = 0; i < b->n; i++) {
        double acc = 0.0;
        for (j = 0; j < b->n; j++) acc += A[i * b->n + j] * x[j];
        for (j = 0; j < b->n_in; j++) acc += B[i * b->n_in + j] * in->sig[u[j]];
        tmp[i] = acc;
    }
    memcpy(x, tmp, (size_t)b->n * sizeof(double));
}

static void mdof_copy(mdof_inst *in, int n, int from, int to) {
    const int *a = in->m->ints + from, *c = in->m->ints + to;
    int i;
    for (i = 0; i < n; i++) in->sig[c[i]] = in->sig[a[i]];
}

/* every signal at (t, k): step 1 of the evaluation order; no state changes */
static int mdof_eval(mdof_inst *in, int first, int count, double t, double k) {
    const mdof_model *m = in->m;
    int bi, i;
    for (bi = first; bi < first + count; bi++) {
        const mdof_block *b = &m->blocks[bi];
        const int *u = m->ints + b->in, *y = m->ints + b->out;
        const double *P = in->P;
        switch (b->type) {
        case MDOF_LTI:
            mdof_lti_out(in, b);
            break;
        case MDOF_CLAMP:
            for (i = 0; i < b->n_in; i++) {
                double v = in->sig[u[i]], lo = P[b->p[0] + i], hi = P[b->p[1] + i];
                if (v < lo) v = lo;
                if (v > hi) v = hi;
                in->sig[y[i]] = v;
            }
            break;
        case MDOF_TABLE:
            in->sig[y[0]] = mdof_interp(in, bi, t);
            break;
        case MDOF_SEQUENCE:
            if (k >= b->n) {
                snprintf(in->msg, sizeof in->msg, "%s: Sequence %s holds %d communication "
                         "points (steps 0..%d); step %.0f at t = %.9g s is past its end: "
                         "re-export with a later stop time (%s --set experiment.stop=...)",
                         m->identifier, b->name, b->n, b->n - 1, k, t, m->reexport);
                if (in->log) in->log(in->env, MDOF_ERROR, in->msg);
                return MDOF_ERROR;
            }
            for (i = 0; i < b->n_out; i++)
                in->sig[y[i]] = P[b->p[0] + i] * m->big[b->big[0] + (size_t)k * b->n_out + i];
            break;
        case MDOF_DELAY:
            in->sig[y[0]] = in->st[b->s];
            break;
        case MDOF_SAMPLED: {
            double *j = in->st + b->s, *held = j + 1;
            double ts = mdof_instant(P, b, in->start - m->start, *j);
            int due = P[b->p[0]] == 0 || ts <= t + mdof_tol(P[b->p[0]], ts);
            if (due) {
                mdof_copy(in, b->n_in, b->in, b->in2);
                if (mdof_eval(in, b->first, b->n, t, k)) return MDOF_ERROR;
                mdof_copy(in, b->n_out, b->out2, b->out);
            } else {
                for (i = 0; i < b->n_out; i++) in->sig[y[i]] = held[i];
            }
            break;
        }
        default:
            break;
        }
    }
    return MDOF_OK;
}

/* step 2: advance over [t, t + h) with the signals at t held */
static void mdof_update(mdof_inst *in, int first, int count, double t, double h) {
    const mdof_model *m = in->m;
    int bi, i;
    for (bi = first; bi < first + count; bi++) {
        const mdof_block *b = &m->blocks[bi];
        const double *P = in->P;
        switch (b->type) {
        case MDOF_LTI:
            if (b->n) mdof_lti_update(in, b);
            break;
        case MDOF_DELAY: {
            double *buf = in->st + b->s;
            if (b->n > 1) memmove(buf, buf + 1, (size_t)(b->n - 1) * sizeof(double));
            buf[b->n - 1] = in->sig[m->ints[b->in]];
            break;
        }
        case MDOF_SAMPLED: {
            double *j = in->st + b->s, *held = j + 1, T = P[b->p[0]];
            int n = 0;
            if (T == 0) {
                n = 1;
            } else {
                for (;;) {
                    double ts = mdof_instant(P, b, in->start - m->start, *j);
                    if (ts < t + h - mdof_tol(T, ts)) { *j += 1; n++; } else break;
                }
            }
            while (n-- > 0) {
                mdof_copy(in, b->n_in, b->in, b->in2);
                mdof_eval(in, b->first, b->n, t, 0);
                mdof_update(in, b->first, b->n, t, h);
                for (i = 0; i < b->n_out; i++) held[i] = in->sig[m->ints[b->out2 + i]];
            }
            break;
        }
        default:
            break;
        }
    }
}

/* ---- lifecycle -------------------------------------------------------------------------- */

static int mdof_exit_init(mdof_inst *in) {
    const mdof_model *m = in->m;
    int i;
    if (mdof_check_parameters(in)) return MDOF_ERROR;
    memcpy(in->P, m->pool, (size_t)m->n_pool * sizeof(double));
    for (i = 0; i < m->n_rules; i++) {
        const mdof_rule *r = &m->rules[i];
        double p = in->pv[r->port], v;
        if (p == m->ports[r->port].start) continue;  /* the pool holds it, exactly */
        if (r->kind == MDOF_RATIO) v = r->v0 * p / r->p0;
        else if (r->zero_inf && p == 0) v = r->kind == MDOF_NEG ? -INFINITY : INFINITY;
        else v = r->kind == MDOF_NEG ? -p : p;
        if (r->target >= 0) in->P[r->target] = v;
        else in->pv[-1 - r->target] = v;
    }
    memset(in->st, 0, (size_t)m->n_states * sizeof(double));
    for (i = 0; i < m->n_blocks; i++) {
        const mdof_block *b = &m->blocks[i];
        if (b->type == MDOF_LTI && b->n) {
            memcpy(in->st + b->s, in->P + b->p[4], (size_t)b->n * sizeof(double));
        } else if (b->type == MDOF_DELAY) {
            memcpy(in->st + b->s, in->P + b->p[0], (size_t)b->n * sizeof(double));
        } else if (b->type == MDOF_SAMPLED) {
            in->st[b->s] = 0;  /* index of the next sample instant */
            memcpy(in->st + b->s + 1, in->P + b->p[2], (size_t)b->n_out * sizeof(double));
        } else if (b->type == MDOF_TABLE) {
            int k;
            double sc = in->P[b->p[0]], ts = in->P[b->p[1]];
            free(in->tl[i]); free(in->vl[i]);
            in->tl[i] = (double *)malloc((size_t)b->n * sizeof(double));
            in->vl[i] = (double *)malloc((size_t)b->n * sizeof(double));
            if (!in->tl[i] || !in->vl[i]) {
                mdof_log(in, MDOF_ERROR, "%s: out of memory", m->identifier);
                return MDOF_ERROR;
            }
            for (k = 0; k < b->n; k++) {
                in->tl[i][k] = m->big[b->big[0] + k] * ts;
                in->vl[i][k] = m->big[b->big[1] + k] * sc;
            }
            in->seg[i] = 0;
        }
    }
    in->mem[0] = in->start;
    in->mem[1] = 0;
    in->mem[2] = 1;
    in->mem[3] = 0;
    in->phase = 2;
    return MDOF_OK;
}

static int mdof_refresh(mdof_inst *in) {
    if (in->phase >= 2 && in->mem[2] != 0) {
        if (mdof_eval(in, 0, in->m->n_top, in->mem[0], in->mem[1])) return MDOF_ERROR;
        in->mem[2] = 0;
    }
    return MDOF_OK;
}

static int mdof_get_value(mdof_inst *in, int i, double *v) {
    const mdof_port *p = &in->m->ports[i];
    if (p->causality == MDOF_INPUT) { *v = in->sig[p->signal]; return MDOF_OK; }
    if (p->causality == MDOF_OUTPUT) {
        if (in->phase < 2) { *v = 0; return MDOF_OK; }
        if (mdof_refresh(in)) return MDOF_ERROR;
        *v = in->sig[p->signal];
        return MDOF_OK;
    }
    *v = in->pv[i];
    return MDOF_OK;
}

/* a communication step: an integer multiple of the exported step, run as substeps */
static int mdof_step(mdof_inst *in, double t, double H) {
    const mdof_model *m = in->m;
    double h = m->h, r = H / h;
    /* the substep count, in 64 bits whatever the width of long; a ratio beyond 2^53 (or NaN)
     * gives 0, refused below: converting an out-of-range double is undefined behaviour */
    int64_t n = r >= 0.5 && r < 9007199254740992.0 ? (int64_t)floor(r + 0.5) : 0, i;
    int bi;
    if (in->phase != 2) {
        mdof_log(in, MDOF_ERROR, "%s: doStep %s", m->identifier,
                 in->mem[3] != 0 ? "after the FMU asked to terminate" : "outside step mode");
        return MDOF_ERROR;
    }
    if (n < 1 || fabs(H - (double)n * h) > MDOF_TOL * h * (double)n) {
        snprintf(in->msg, sizeof in->msg, "%s: communication step %.17g s is not an integer "
                 "multiple of the step %.17g s this native FMU was discretized for (re-export "
                 "with %s for another step)", m->identifier, H, h, m->reexport);
        if (in->log) in->log(in->env, MDOF_ERROR, in->msg);
        return MDOF_ERROR;
    }
    for (i = 0; i < n; i++) {
        double ts = n == 1 ? t : t + (double)i * h;
        if (mdof_eval(in, 0, m->n_top, ts, in->mem[1])) return MDOF_ERROR;
        for (bi = 0; bi < m->n_top; bi++) {
            const mdof_block *b = &m->blocks[bi];
            double v;
            if (b->type != MDOF_TRIP) continue;
            v = fabs(in->sig[m->ints[b->in]]);
            if (v > in->P[b->p[0]]) {
                snprintf(in->msg, sizeof in->msg, "%s/%s: %.6g > %g at t = %.6g s: %s",
                         m->identifier, b->name, v, in->P[b->p[0]], ts, b->message);
                if (in->log) in->log(in->env, MDOF_DISCARD, in->msg);
                in->mem[3] = 1;
                in->phase = 3;
                return MDOF_DISCARD;
            }
        }
        mdof_update(in, 0, m->n_top, ts, h);
        in->mem[1] += 1;
    }
    in->mem[0] = t + H;
    in->mem[2] = 1;
    return MDOF_OK;
}

static size_t mdof_state_size(const mdof_inst *in) {
    return (size_t)(MDOF_HDR + in->m->n_signals + in->m->n_states);
}

/* an FMU state: phase, the description's CRC-32, the length, the state vector */
static size_t mdof_state_bytes(const mdof_inst *in) {
    return (MDOF_STATE_HDR + mdof_state_size(in)) * sizeof(double);
}

static int mdof_state_get(mdof_inst *in, void **s) {
    double *d;
    if (!*s) *s = malloc(mdof_state_bytes(in));
    if (!*s) return MDOF_ERROR;
    d = (double *)*s;
    d[0] = (double)in->phase;
    d[1] = (double)in->m->crc;
    d[2] = (double)mdof_state_size(in);
    memcpy(d + MDOF_STATE_HDR, in->mem, mdof_state_size(in) * sizeof(double));
    return MDOF_OK;
}

static int mdof_state_check(mdof_inst *in, const double *d) {
    if (d[1] != (double)in->m->crc || d[2] != (double)mdof_state_size(in)) {
        mdof_log(in, MDOF_ERROR, "%s: the FMU state was taken under another description",
                 in->m->identifier);
        return MDOF_ERROR;
    }
    return MDOF_OK;
}

static int mdof_state_set(mdof_inst *in, const void *s) {
    const double *d = (const double *)s;
    if (!s || mdof_state_check(in, d)) return MDOF_ERROR;
    in->phase = (int)d[0];
    memcpy(in->mem, d + MDOF_STATE_HDR, mdof_state_size(in) * sizeof(double));
    in->mem[2] = 1;
    return MDOF_OK;
}

/* a serialized state is the FMU state's bytes */
static int mdof_state_read(mdof_inst *in, const unsigned char *data, size_t size, void **s) {
    double hdr[MDOF_STATE_HDR];
    if (size != mdof_state_bytes(in)) {
        mdof_log(in, MDOF_ERROR, "%s: serialized FMU state of the wrong size", in->m->identifier);
        return MDOF_ERROR;
    }
    memcpy(hdr, data, sizeof hdr);
    if (mdof_state_check(in, hdr)) return MDOF_ERROR;
    if (!*s) *s = malloc(size);
    if (!*s) return MDOF_ERROR;
    memcpy(*s, data, size);
    return MDOF_OK;
}

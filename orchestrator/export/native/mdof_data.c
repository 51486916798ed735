/* mdof native runtime: the description file (docs/native.md, "The description file").
 * A strict reader: a format header, keywords in a fixed order, counts that must match,
 * doubles only as C99 hexadecimal floats (exact, no locale), every index checked against the
 * sizes it points into, and a CRC-32 of the whole text at the end. Any deviation is an error
 * naming the line; nothing is guessed. Included by fmi2.c / fmi3.c: everything is static. */
#include <inttypes.h>
#include <limits.h>
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "mdof_runtime.h"

#define MDOF_MAX_COUNT 100000000 /* no count beyond this (the sizes of the allocations) */

typedef struct {
    const char *s, *end, *start;
    int line;
    char *err;
    size_t errlen;
    int failed;
} mdof_reader;

static void mdof_fail(mdof_reader *r, const char *fmt, ...) {
    va_list ap;
    int n;
    if (r->failed) return;
    r->failed = 1;
    n = snprintf(r->err, r->errlen, "line %d: ", r->line);
    if (n < 0 || (size_t)n >= r->errlen) return;
    va_start(ap, fmt);
    vsnprintf(r->err + n, r->errlen - (size_t)n, fmt, ap);
    va_end(ap);
}

static int mdof_space(char c) { return c == ' ' || c == '\n' || c == '\r' || c == '\t'; }

static void mdof_skip(mdof_reader *r) {
    while (r->s < r->end && mdof_space(*r->s)) {
        if (*r->s == '\n') r->line++;
        r->s++;
    }
}

/* the next bare word into buf (NUL-terminated); 0 on success */
static int mdof_word(mdof_reader *r, char *buf, size_t n, const char *what) {
    size_t k = 0;
    mdof_skip(r);
    if (r->failed) return -1;
    if (r->s >= r->end) { mdof_fail(r, "end of file where %s was expected", what); return -1; }
    while (r->s < r->end && !mdof_space(*r->s)) {
        if (k + 1 >= n) { mdof_fail(r, "%s: word too long", what); return -1; }
        buf[k++] = *r->s++;
    }
    buf[k] = 0;
    return 0;
}

static int mdof_expect(mdof_reader *r, const char *keyword) {
    char w[64];
    if (mdof_word(r, w, sizeof w, keyword)) return -1;
    if (strcmp(w, keyword) != 0) {
        mdof_fail(r, "expected '%s', found '%.40s'", keyword, w);
        return -1;
    }
    return 0;
}

/* a decimal integer in [lo, hi] into *v. The digits are accumulated in an int and checked
 * before each multiply, so no input overflows whatever the width of long (32 bits on win64,
 * LLP64); a value beyond the range, however long, is refused by its text. */
static int mdof_int(mdof_reader *r, int *v, int lo, int hi, const char *what) {
    char w[32], *p = w;
    int x = 0, neg = 0, big = 0, d;
    if (mdof_word(r, w, sizeof w, what)) return -1;
    if (*p == '-') { neg = 1; p++; }
    if (!*p) { mdof_fail(r, "%s: '%s' is not an integer", what, w); return -1; }
    for (; *p; p++) {
        if (*p < '0' || *p > '9') {
            mdof_fail(r, "%s: '%s' is not an integer", what, w);
            return -1;
        }
        d = *p - '0';
        if (x > (INT_MAX - d) / 10) big = 1; /* 10 * x + d would exceed INT_MAX */
        else x = 10 * x + d;
    }
    if (neg) x = -x;
    if (big || x < lo || x > hi) {
        mdof_fail(r, "%s: %s is outside %d .. %d", what, w, lo, hi);
        return -1;
    }
    *v = x;
    return 0;
}

static int mdof_hexdigit(char c) {
    if (c >= '0' && c <= '9') return c - '0';
    if (c >= 'a' && c <= 'f') return c - 'a' + 10;
    if (c >= 'A' && c <= 'F') return c - 'A' + 10;
    return -1;
}

/* [-]0xH[.HHH]p[+-]D as Python's float.hex writes it, or inf, -inf, nan: exact */
static int mdof_hexfloat(const char *w, double *out) {
    const char *p = w;
    unsigned long long mant = 0;
    int neg = 0, digits = 0, frac = 0, ed = 0, esign = 1, d;
    int32_t e = 0; /* at most 5 digits */
    if (*p == '-') { neg = 1; p++; }
    if (strcmp(p, "inf") == 0) { *out = neg ? -INFINITY : INFINITY; return 0; }
    if (strcmp(p, "nan") == 0 && !neg) { *out = NAN; return 0; }
    if (p[0] != '0' || p[1] != 'x') return -1;
    for (p += 2; (d = mdof_hexdigit(*p)) >= 0; p++, digits++) {
        if (digits >= 15) return -1;
        mant = 16 * mant + (unsigned long long)d;
    }
    if (!digits) return -1;
    if (*p == '.') {
        for (p++; (d = mdof_hexdigit(*p)) >= 0; p++, digits++, frac++) {
            if (digits >= 15) return -1;
            mant = 16 * mant + (unsigned long long)d;
        }
        if (!frac) return -1;
    }
    if (*p++ != 'p') return -1;
    if (*p == '+' || *p == '-') esign = *p++ == '-' ? -1 : 1;
    for (; *p >= '0' && *p <= '9'; p++, ed++) {
        if (ed >= 5) return -1;
        e = 10 * e + (*p - '0');
    }
    if (!ed || *p || mant >= (1ULL << 53)) return -1; /* 53 bits: (double)mant is exact */
    *out = ldexp((double)mant, (int)(esign * e - 4 * frac));
    if (neg) *out = -*out;
    return 0;
}

static int mdof_double(mdof_reader *r, double *v, const char *what) {
    char w[64];
    if (mdof_word(r, w, sizeof w, what)) return -1;
    if (mdof_hexfloat(w, v)) {
        mdof_fail(r, "%s: '%s' is not a hexadecimal float (0x1.8p+1, inf, -inf, nan)", what, w);
        return -1;
    }
    return 0;
}

/* a quoted string with the escapes \\ \" \n */
static int mdof_string(mdof_reader *r, char **out, const char *what) {
    const char *p;
    char *d;
    size_t n = 0;
    mdof_skip(r);
    if (r->failed) return -1;
    if (r->s >= r->end || *r->s != '"') { mdof_fail(r, "%s: expected a quoted string", what); return -1; }
    for (p = r->s + 1; p < r->end && *p != '"'; p++, n++) {
        if ((unsigned char)*p < 32) { mdof_fail(r, "%s: control character in a string", what); return -1; }
        if (*p == '\\') {
            if (p + 1 >= r->end || (p[1] != '\\' && p[1] != '"' && p[1] != 'n')) {
                mdof_fail(r, "%s: bad escape in a string", what);
                return -1;
            }
            p++;
        }
    }
    if (p >= r->end) { mdof_fail(r, "%s: unterminated string", what); return -1; }
    d = *out = (char *)malloc(n + 1);
    if (!d) { mdof_fail(r, "out of memory"); return -1; }
    for (p = r->s + 1; *p != '"'; p++) {
        if (*p == '\\') { p++; *d++ = *p == 'n' ? '\n' : *p; }
        else *d++ = *p;
    }
    *d = 0;
    r->s = p + 1;
    return 0;
}

static void *mdof_alloc(mdof_reader *r, int n, size_t size) {
    void *p = calloc((size_t)n + 1, size);
    if (!p) mdof_fail(r, "out of memory");
    return p;
}

/* CRC-32 (IEEE 802.3, zlib's) of data[0..n) */
static uint32_t mdof_crc32(const char *data, size_t n) {
    uint32_t table[256], crc = 0xFFFFFFFFu, c;
    size_t i;
    int k;
    for (i = 0; i < 256; i++) {
        c = (uint32_t)i;
        for (k = 0; k < 8; k++) c = c & 1 ? 0xEDB88320u ^ (c >> 1) : c >> 1;
        table[i] = c;
    }
    for (i = 0; i < n; i++) crc = table[(crc ^ (unsigned char)data[i]) & 0xFF] ^ (crc >> 8);
    return crc ^ 0xFFFFFFFFu;
}

static void mdof_model_free(mdof_model *m) {
    int i;
    if (!m) return;
    if (m->blocks)
        for (i = 0; i < m->n_blocks; i++) { free(m->blocks[i].name); free(m->blocks[i].message); }
    if (m->ports)
        for (i = 0; i < m->n_ports; i++) { free(m->ports[i].name); free(m->ports[i].start_string); }
    if (m->vars3)
        for (i = 0; i < m->n_vars3; i++) free(m->vars3[i].name);
    free(m->identifier); free(m->token); free(m->reexport);
    free(m->blocks); free(m->ints); free(m->pool); free(m->big); free(m->ports); free(m->rules);
    free(m->vars3);
    free(m);
}

/* ---- checks: every index within what it points into ----------------------------------- */
/* Sizes are products of two counts (each at most MDOF_MAX_COUNT, 1e8): 64 bits hold them
 * exactly, whatever the width of long. */

static int mdof_range(mdof_reader *r, const char *what, int b, int64_t off, int64_t n,
                      int64_t size) {
    if (off < 0 || n < 0 || off + n > size) {
        mdof_fail(r, "block %d: %s [%" PRId64 ", %" PRId64 ") outside [0, %" PRId64 ")", b, what,
                  off, off + n, size);
        return -1;
    }
    return 0;
}

static int mdof_signals(mdof_reader *r, const mdof_model *m, int b, int off, int n) {
    int i;
    if (mdof_range(r, "signal list", b, off, n, m->n_ints)) return -1;
    for (i = 0; i < n; i++)
        if (m->ints[off + i] < 0 || m->ints[off + i] >= m->n_signals) {
            mdof_fail(r, "block %d: signal %d outside [0, %d)", b, m->ints[off + i], m->n_signals);
            return -1;
        }
    return 0;
}

static int mdof_check_block(mdof_reader *r, mdof_model *m, int b, int inner) {
    const mdof_block *k = &m->blocks[b];
    int64_t np = m->n_pool, nb = m->n_big, ns = m->n_states, n = k->n;
    int i;
    if (mdof_signals(r, m, b, k->in, k->n_in) || mdof_signals(r, m, b, k->out, k->n_out)) return -1;
    if (inner && k->type != MDOF_LTI && k->type != MDOF_CLAMP) {
        mdof_fail(r, "block %d: a Sampled block holds only Lti and Clamp blocks", b);
        return -1;
    }
    switch (k->type) {
    case MDOF_LTI:
        if (n < 0 || mdof_range(r, "A", b, k->p[0], n * n, np)
            || mdof_range(r, "B", b, k->p[1], n * k->n_in, np)
            || mdof_range(r, "C", b, k->p[2], (int64_t)k->n_out * n, np)
            || mdof_range(r, "D", b, k->p[3], (int64_t)k->n_out * k->n_in, np)
            || mdof_range(r, "x0", b, k->p[4], n, np) || mdof_range(r, "states", b, k->s, n, ns))
            return -1;
        if (n > m->n_scratch) m->n_scratch = (int)n;
        if (k->n_out > m->n_scratch) m->n_scratch = k->n_out;
        break;
    case MDOF_CLAMP:
        if (k->n_in != k->n_out) { mdof_fail(r, "block %d: a Clamp has as many outputs as inputs", b); return -1; }
        if (mdof_range(r, "lo", b, k->p[0], k->n_in, np) || mdof_range(r, "hi", b, k->p[1], k->n_in, np))
            return -1;
        break;
    case MDOF_TABLE:
        if (k->n_in != 0 || k->n_out != 1 || n < 2) {
            mdof_fail(r, "block %d: a Table has no input, one output and 2 or more points", b);
            return -1;
        }
        if (mdof_range(r, "scale", b, k->p[0], 1, np) || mdof_range(r, "time_scale", b, k->p[1], 1, np)
            || mdof_range(r, "times", b, k->big[0], n, nb) || mdof_range(r, "values", b, k->big[1], n, nb))
            return -1;
        for (i = 1; i < n; i++)
            if (!(m->big[k->big[0] + i - 1] <= m->big[k->big[0] + i])) {
                mdof_fail(r, "block %d: the table's times must increase", b);
                return -1;
            }
        break;
    case MDOF_SEQUENCE:
        if (k->n_in != 0 || n < 1 || mdof_range(r, "scale", b, k->p[0], k->n_out, np)
            || mdof_range(r, "values", b, k->big[0], n * k->n_out, nb))
            return mdof_fail(r, "block %d: a Sequence has no input and 1 or more rows", b), -1;
        break;
    case MDOF_DELAY:
        if (k->n_in != 1 || k->n_out != 1 || n < 1)
            return mdof_fail(r, "block %d: a DelayLine has one input, one output, n >= 1", b), -1;
        if (mdof_range(r, "init", b, k->p[0], n, np) || mdof_range(r, "states", b, k->s, n, ns))
            return -1;
        break;
    case MDOF_TRIP:
        if (k->n_in != 1 || k->n_out != 0)
            return mdof_fail(r, "block %d: a Trip has one input and no output", b), -1;
        if (mdof_range(r, "threshold", b, k->p[0], 1, np)) return -1;
        break;
    case MDOF_SAMPLED:
        if (inner || b >= m->n_top || k->first < m->n_top || n < 0 || k->first + n > m->n_blocks)
            return mdof_fail(r, "block %d: a Sampled block is top-level and its inner blocks "
                             "follow the top-level ones", b), -1;
        if (mdof_range(r, "period", b, k->p[0], 1, np) || mdof_range(r, "start", b, k->p[1], 1, np)
            || mdof_range(r, "y0", b, k->p[2], k->n_out, np)
            || mdof_range(r, "states", b, k->s, 1 + (int64_t)k->n_out, ns)
            || mdof_signals(r, m, b, k->in2, k->n_in) || mdof_signals(r, m, b, k->out2, k->n_out))
            return -1;
        for (i = k->first; i < k->first + n; i++)
            if (mdof_check_block(r, m, i, 1)) return -1;
        break;
    default:
        mdof_fail(r, "block %d: unknown block type %d", b, k->type);
        return -1;
    }
    return 0;
}

static int mdof_check(mdof_reader *r, mdof_model *m) {
    int i;
    m->n_scratch = 1;
    if (m->n_top > m->n_blocks) return mdof_fail(r, "more top-level blocks than blocks"), -1;
    for (i = 0; i < m->n_top; i++)
        if (mdof_check_block(r, m, i, 0)) return -1;
    for (i = 0; i < m->n_ports; i++) {
        const mdof_port *p = &m->ports[i];
        int io = p->causality == MDOF_INPUT || p->causality == MDOF_OUTPUT;
        if (io ? p->signal < 0 || p->signal >= m->n_signals : p->signal != -1)
            return mdof_fail(r, "port %s: signal %d", p->name, p->signal), -1;
        if (p->type == MDOF_STRING && p->causality != MDOF_PARAMETER)
            return mdof_fail(r, "port %s: only parameters are Strings", p->name), -1;
    }
    for (i = 0; i < m->n_rules; i++) {
        const mdof_rule *u = &m->rules[i];
        int calc = -1 - u->target;
        if (u->port < 0 || u->port >= m->n_ports || m->ports[u->port].causality != MDOF_PARAMETER
            || m->ports[u->port].type == MDOF_STRING || u->kind < MDOF_SET || u->kind > MDOF_RATIO
            || (u->target >= 0 ? u->target >= m->n_pool
                : calc >= m->n_ports || m->ports[calc].causality != MDOF_CALCULATED))
            return mdof_fail(r, "rule %d: port, kind or target out of range", i), -1;
    }
    for (i = 0; i < m->n_vars3; i++)
        if (m->vars3[i].first < 0 || m->vars3[i].count < 1
            || m->vars3[i].first + m->vars3[i].count > m->n_ports)
            return mdof_fail(r, "variable %s: ports out of range", m->vars3[i].name), -1;
    return 0;
}

/* ---- the file ----------------------------------------------------------------------------- */

static int mdof_read_block(mdof_reader *r, mdof_block *b) {
    int *f[] = {&b->type, &b->n_in, &b->in, &b->n_out, &b->out, &b->n, &b->first, &b->in2,
                &b->out2, &b->s, &b->p[0], &b->p[1], &b->p[2], &b->p[3], &b->p[4], &b->big[0],
                &b->big[1]};
    size_t i;
    if (mdof_expect(r, "block")) return -1;
    for (i = 0; i < sizeof f / sizeof f[0]; i++)
        if (mdof_int(r, f[i], i == 0 ? 1 : 0, MDOF_MAX_COUNT, "block field")) return -1;
    return mdof_string(r, &b->name, "block name") || mdof_string(r, &b->message, "block message");
}

/* parse text[0..n) (NUL-terminated); NULL with the reason in err */
static mdof_model *mdof_parse(const char *text, size_t n, char *err, size_t errlen) {
    mdof_reader r;
    mdof_model *m = (mdof_model *)calloc(1, sizeof *m);
    int version, i, *counts[10];
    const char *end_at;
    char w[16];
    uint32_t crc;
    r.s = r.start = text; r.end = text + n; r.line = 1; r.err = err; r.errlen = errlen;
    r.failed = 0;
    if (!m) { snprintf(err, errlen, "out of memory"); return NULL; }
    if (mdof_expect(&r, "mdof-description") || mdof_int(&r, &version, 0, 1000000, "format"))
        goto fail;
    if (version != MDOF_FORMAT) {
        mdof_fail(&r, "format version %d; this runtime reads version %d", version, MDOF_FORMAT);
        goto fail;
    }
    if (mdof_expect(&r, "model") || mdof_string(&r, &m->identifier, "model")
        || mdof_expect(&r, "token") || mdof_string(&r, &m->token, "token")
        || mdof_expect(&r, "reexport") || mdof_string(&r, &m->reexport, "reexport")
        || mdof_expect(&r, "experiment") || mdof_double(&r, &m->h, "h")
        || mdof_double(&r, &m->start, "start") || mdof_double(&r, &m->stop, "stop")
        || mdof_expect(&r, "counts"))
        goto fail;
    if (!(m->h > 0)) { mdof_fail(&r, "the step h must be > 0"); goto fail; }
    counts[0] = &m->n_blocks; counts[1] = &m->n_top; counts[2] = &m->n_signals;
    counts[3] = &m->n_states; counts[4] = &m->n_ints; counts[5] = &m->n_pool;
    counts[6] = &m->n_big; counts[7] = &m->n_ports; counts[8] = &m->n_rules;
    counts[9] = &m->n_vars3;
    for (i = 0; i < 10; i++)
        if (mdof_int(&r, counts[i], 0, MDOF_MAX_COUNT, "count")) goto fail;
    if (!(m->blocks = (mdof_block *)mdof_alloc(&r, m->n_blocks, sizeof(mdof_block)))
        || !(m->ints = (int *)mdof_alloc(&r, m->n_ints, sizeof(int)))
        || !(m->pool = (double *)mdof_alloc(&r, m->n_pool, sizeof(double)))
        || !(m->big = (double *)mdof_alloc(&r, m->n_big, sizeof(double)))
        || !(m->ports = (mdof_port *)mdof_alloc(&r, m->n_ports, sizeof(mdof_port)))
        || !(m->rules = (mdof_rule *)mdof_alloc(&r, m->n_rules, sizeof(mdof_rule)))
        || !(m->vars3 = (mdof_var3 *)mdof_alloc(&r, m->n_vars3, sizeof(mdof_var3))))
        goto fail;
    for (i = 0; i < m->n_blocks; i++)
        if (mdof_read_block(&r, &m->blocks[i])) goto fail;
    if (mdof_expect(&r, "ints")) goto fail;
    for (i = 0; i < m->n_ints; i++)
        if (mdof_int(&r, &m->ints[i], 0, MDOF_MAX_COUNT, "ints")) goto fail;
    if (mdof_expect(&r, "pool")) goto fail;
    for (i = 0; i < m->n_pool; i++)
        if (mdof_double(&r, &m->pool[i], "pool")) goto fail;
    if (mdof_expect(&r, "big")) goto fail;
    for (i = 0; i < m->n_big; i++)
        if (mdof_double(&r, &m->big[i], "big")) goto fail;
    for (i = 0; i < m->n_ports; i++) {
        mdof_port *p = &m->ports[i];
        if (mdof_expect(&r, "port") || mdof_string(&r, &p->name, "port name")
            || mdof_int(&r, &p->causality, MDOF_PARAMETER, MDOF_OUTPUT, "causality")
            || mdof_int(&r, &p->type, MDOF_REAL, MDOF_STRING, "type")
            || mdof_int(&r, &p->signal, -1, MDOF_MAX_COUNT, "signal")
            || mdof_int(&r, &p->flags, 0, 7, "flags"))
            goto fail;
        if ((p->type == MDOF_STRING ? mdof_string(&r, &p->start_string, "value")
                                    : mdof_double(&r, &p->start, "value"))
            || mdof_double(&r, &p->min, "min") || mdof_double(&r, &p->max, "max"))
            goto fail;
    }
    for (i = 0; i < m->n_rules; i++) {
        mdof_rule *u = &m->rules[i];
        if (mdof_expect(&r, "rule") || mdof_int(&r, &u->port, 0, MDOF_MAX_COUNT, "rule port")
            || mdof_int(&r, &u->kind, MDOF_SET, MDOF_RATIO, "rule kind")
            || mdof_int(&r, &u->target, -MDOF_MAX_COUNT, MDOF_MAX_COUNT, "rule target")
            || mdof_int(&r, &u->zero_inf, 0, 1, "rule zero_inf")
            || mdof_double(&r, &u->v0, "rule v0") || mdof_double(&r, &u->p0, "rule p0"))
            goto fail;
    }
    for (i = 0; i < m->n_vars3; i++) {
        mdof_var3 *v = &m->vars3[i];
        if (mdof_expect(&r, "var3") || mdof_string(&r, &v->name, "variable name")
            || mdof_int(&r, &v->first, 0, MDOF_MAX_COUNT, "first")
            || mdof_int(&r, &v->count, 1, MDOF_MAX_COUNT, "count"))
            goto fail;
    }
    mdof_skip(&r);
    end_at = r.s;
    if (mdof_expect(&r, "end") || mdof_word(&r, w, sizeof w, "checksum")) goto fail;
    crc = mdof_crc32(text, (size_t)(end_at - text));
    {
        char want[16];
        snprintf(want, sizeof want, "%08" PRIx32, crc);
        if (strcmp(w, want) != 0) {
            mdof_fail(&r, "checksum %s, the text gives %s: the file is damaged or was edited", w, want);
            goto fail;
        }
    }
    mdof_skip(&r);
    if (r.s != r.end) { mdof_fail(&r, "text after the end"); goto fail; }
    m->crc = crc;
    if (mdof_check(&r, m)) goto fail;
    return m;
fail:
    mdof_model_free(m);
    return NULL;
}

/* the whole file, NUL-terminated; NULL with the reason in err. Bounded: the header is checked
 * on the first bytes (leading white space, then "mdof-description"), before the rest is read,
 * and a file of MDOF_MAX_FILE bytes or more is refused (/dev/zero, an endless pipe). */
#define MDOF_MAX_FILE ((size_t)64 << 20) /* 64 MiB, as orchestrator/files.py MAX_BYTES */
#define MDOF_MAGIC "mdof-description"
static char *mdof_read_file(const char *path, size_t *n, char *err, size_t errlen) {
    FILE *f = fopen(path, "rb");
    size_t cap = 65536, len = 0, got, at = 0, want = sizeof MDOF_MAGIC - 1;
    char *buf, *more;
    if (!f) { snprintf(err, errlen, "cannot open the file"); return NULL; }
    buf = (char *)malloc(cap + 1);
    while (buf && (got = fread(buf + len, 1, cap - len, f)) > 0) {
        len += got;
        while (at < len && at < 4096 && mdof_space(buf[at])) at++;
        if ((len >= at + want || len == cap) && strncmp(buf + at, MDOF_MAGIC, want) != 0) {
            snprintf(err, errlen, "not a description file (it does not start with '"
                     MDOF_MAGIC "')");
            free(buf); fclose(f); return NULL;
        }
        if (len == cap && cap >= MDOF_MAX_FILE) {
            snprintf(err, errlen, "%lu MiB or more: not a description file",
                     (unsigned long)(MDOF_MAX_FILE >> 20));
            free(buf); fclose(f); return NULL;
        }
        if (len == cap) {
            more = (char *)realloc(buf, 2 * cap + 1);
            if (!more) { free(buf); buf = NULL; break; }
            buf = more;
            cap *= 2;
        }
    }
    if (buf && ferror(f)) { free(buf); buf = NULL; snprintf(err, errlen, "read error"); }
    else if (!buf) snprintf(err, errlen, "out of memory");
    fclose(f);
    if (buf) { buf[len] = 0; *n = len; }
    return buf;
}

/* ---- paths ---------------------------------------------------------------------------------- */

static int mdof_absolute(const char *p) {
    return p[0] == '/' || p[0] == '\\'
        || (((p[0] >= 'A' && p[0] <= 'Z') || (p[0] >= 'a' && p[0] <= 'z')) && p[1] == ':');
}

/* folder + name, or name when it is absolute */
static char *mdof_path(const char *folder, const char *name) {
    size_t a = folder && !mdof_absolute(name) ? strlen(folder) : 0, b = strlen(name);
    char *p = (char *)malloc(a + b + 1);
    if (!p) return NULL;
    if (a) memcpy(p, folder, a);
    memcpy(p + a, name, b + 1);
    return p;
}

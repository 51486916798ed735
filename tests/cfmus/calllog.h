/* Call log shared by the test FMUs (FMI 2 and FMI 3).
 *
 * Every FMI call an instance receives is one line. Until the String parameter
 * `logfile` is set, lines are kept in memory; setting it opens the file in append
 * mode and writes the kept lines first, so the log starts with the instantiate
 * call. Lines are flushed one by one, so the file is complete even if the host
 * process dies right after an error. If `logfile` is still empty when the
 * instance leaves Initialization Mode, the kept lines are dropped and nothing
 * more is recorded.
 */
#ifndef CFMU_CALLLOG_H
#define CFMU_CALLLOG_H

#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

typedef struct {
    FILE *file;      /* open log file, or NULL */
    char *pending;   /* lines kept until the file is known */
    size_t used;
    size_t capacity;
    int buffering;   /* 1 while lines are kept in memory */
} CallLog;

static void calllog_init(CallLog *log) {
    log->file = NULL;
    log->pending = NULL;
    log->used = 0;
    log->capacity = 0;
    log->buffering = 1;
}

static void calllog_keep(CallLog *log, const char *line, size_t n) {
    if (log->used + n + 1 > log->capacity) {
        size_t cap = log->capacity ? log->capacity : 1024;
        char *p;
        while (log->used + n + 1 > cap) cap *= 2;
        p = (char *)realloc(log->pending, cap);
        if (!p) return;
        log->pending = p;
        log->capacity = cap;
    }
    memcpy(log->pending + log->used, line, n);
    log->used += n;
    log->pending[log->used] = '\0';
}

static void calllog_line(CallLog *log, const char *fmt, ...) {
    char line[1024];
    va_list args;
    int n;
    if (!log->file && !log->buffering) return;
    va_start(args, fmt);
    n = vsnprintf(line, sizeof(line) - 1, fmt, args);
    va_end(args);
    if (n < 0) return;
    if ((size_t)n > sizeof(line) - 2) n = (int)sizeof(line) - 2;
    line[n] = '\n';
    line[n + 1] = '\0';
    if (log->file) {
        fputs(line, log->file);
        fflush(log->file);
    } else {
        calllog_keep(log, line, (size_t)n + 1);
    }
}

/* Called when `logfile` is set: open the file and write what was kept. */
static void calllog_open(CallLog *log, const char *path) {
    if (log->file || !path || !path[0]) return;
    log->file = fopen(path, "a");
    if (!log->file) return;
    if (log->pending) {
        fputs(log->pending, log->file);
        fflush(log->file);
    }
    free(log->pending);
    log->pending = NULL;
    log->used = log->capacity = 0;
    log->buffering = 0;
}

/* Called when the instance leaves Initialization Mode. */
static void calllog_stop_buffering(CallLog *log) {
    if (log->file) return;
    free(log->pending);
    log->pending = NULL;
    log->used = log->capacity = 0;
    log->buffering = 0;
}

static void calllog_close(CallLog *log) {
    if (log->file) fclose(log->file);
    free(log->pending);
    calllog_init(log);
    log->buffering = 0;
}

/* Appends "vr=a,b,c" for a list of value references to buf. */
static void calllog_vrs(char *buf, size_t size, const unsigned int vr[], size_t nvr) {
    size_t i, used = 0;
    int n = snprintf(buf, size, "vr=");
    if (n < 0) return;
    used = (size_t)n;
    for (i = 0; i < nvr && used + 12 < size; i++) {
        n = snprintf(buf + used, size - used, i ? ",%u" : "%u", vr[i]);
        if (n < 0) return;
        used += (size_t)n;
    }
}

static char *cfmu_strdup(const char *s) {
    size_t n = strlen(s ? s : "") + 1;
    char *p = (char *)malloc(n);
    if (p) memcpy(p, s ? s : "", n);
    return p;
}

#endif

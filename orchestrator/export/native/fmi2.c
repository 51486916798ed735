/* FMI 2.0 co-simulation plumbing of the mdof native runtime (one translation unit: the
 * description reader and the runtime are included). FMI2_FUNCTION_PREFIX renames the
 * exported functions for static linking. Value reference k < number of ports is port k of
 * the description; the next one is the String parameter description_file. */
#include <stdarg.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#ifdef FMI2_FUNCTION_PREFIX
/* the prefix, also with headers whose fmi2FullName ignores it (fmpy's copy) */
#undef fmi2FullName
#define mdof_paste(a, b) a##b
#define mdof_paste2(a, b) mdof_paste(a, b)
#define fmi2FullName(name) mdof_paste2(FMI2_FUNCTION_PREFIX, name)
#endif
#include "mdof_data.c"
#include "mdof_runtime.c"

/* the folder of an FMI 2 fmuResourceLocation URI (file:///dir, file:/dir, file://host/dir;
 * %XX decoded), with a trailing '/'; NULL if it is not a file URI */
static char *mdof_uri_folder(const char *uri) {
    const char *p;
    char *out, *d;
    if (!uri || strncmp(uri, "file:", 5) != 0) return NULL;
    p = uri + 5;
    if (p[0] == '/' && p[1] == '/') {  /* an authority: empty or localhost */
        p += 2;
        if (strncmp(p, "localhost", 9) == 0) p += 9;
        if (*p != '/') return NULL;
    }
    if (p[0] == '/' && ((p[1] >= 'A' && p[1] <= 'Z') || (p[1] >= 'a' && p[1] <= 'z'))
        && p[2] == ':')
        p++;  /* /C:/dir */
    d = out = (char *)malloc(strlen(p) + 2);
    if (!out) return NULL;
    for (; *p; p++) {
        if (*p == '%' && mdof_hexdigit(p[1]) >= 0 && mdof_hexdigit(p[2]) >= 0) {
            *d++ = (char)(16 * mdof_hexdigit(p[1]) + mdof_hexdigit(p[2]));
            p += 2;
        } else {
            *d++ = *p;
        }
    }
    if (d == out || (d[-1] != '/' && d[-1] != '\\')) *d++ = '/';
    *d = 0;
    return out;
}

#define MDOF_MODEL (*RT->m)
#define FILE_VR (RT->m->n_ports)

static int mdof_port_index(mdof_inst *in, int vr, const char *what) {
    if (vr < 0 || vr >= in->m->n_ports) {
        mdof_log(in, MDOF_ERROR, "%s: no variable with this value reference (%d)", what, vr);
        return -1;
    }
    return vr;
}

typedef struct {
    mdof_inst *rt;
    fmi2CallbackFunctions cb;
    fmi2Boolean logging;
} inst2;

/* the message is passed as the format, '%' doubled: hosts that format it and hosts that
 * print it as it is (a ctypes logger cannot read varargs) both show the text */
static void mdof_log2(void *env, int status, const char *message) {
    inst2 *c = (inst2 *)env;
    char buf[1300];
    size_t i, j = 0;
    for (i = 0; message[i] && j + 2 < sizeof buf; i++) {
        if (message[i] == '%') buf[j++] = '%';
        buf[j++] = message[i];
    }
    buf[j] = 0;
    if (c->cb.logger)
        c->cb.logger(c->cb.componentEnvironment, c->rt ? c->rt->name : "", (fmi2Status)status,
                     status >= MDOF_ERROR ? "logStatusError" : "logStatusWarning", buf);
}

static void fail2(const fmi2CallbackFunctions *cb, fmi2String name, const char *message) {
    if (cb && cb->logger)
        cb->logger(cb->componentEnvironment, name ? name : "", fmi2Error, "logStatusError",
                   message);
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    (void)nCategories; (void)categories;
    if (!c) return fmi2Error;
    ((inst2 *)c)->logging = loggingOn;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn) {
    inst2 *c;
    (void)visible;
    if (fmuType != fmi2CoSimulation) {
        fail2(functions, instanceName, "this native FMU supports co-simulation only");
        return NULL;
    }
    c = (inst2 *)calloc(1, sizeof *c);
    if (!c) return NULL;
    if (functions) c->cb = *functions;
    c->logging = loggingOn;
    /* the description: resources/description.txt, its token checked against fmuGUID */
    c->rt = mdof_new(instanceName ? instanceName : "", fmuGUID,
                     mdof_uri_folder(fmuResourceLocation), mdof_log2, c);
    if (!c->rt) { free(c); return NULL; }
    return c;
}

void fmi2FreeInstance(fmi2Component c) {
    if (!c) return;
    mdof_free_inst(((inst2 *)c)->rt);
    free(c);
}

#define RT (((inst2 *)c)->rt)
#define CHECK if (!c) return fmi2Error

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined,
                               fmi2Real tolerance, fmi2Real startTime,
                               fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    (void)toleranceDefined; (void)tolerance; (void)stopTimeDefined; (void)stopTime;
    CHECK;
    RT->start = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    CHECK;
    RT->phase = 1;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    CHECK;
    return (fmi2Status)mdof_exit_init(RT);
}

fmi2Status fmi2Terminate(fmi2Component c) {
    CHECK;
    RT->phase = 3;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    CHECK;
    mdof_load_defaults(RT);
    return RT->mem ? fmi2OK : fmi2Error;
}

static fmi2Status get2(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       int type, fmi2Real *r, fmi2Integer *iv, fmi2Boolean *b) {
    size_t k;
    CHECK;
    for (k = 0; k < nvr; k++) {
        int i = mdof_port_index(RT, (int)vr[k], "get");
        double v;
        if (i < 0) return fmi2Error;
        if (MDOF_MODEL.ports[i].type != type) {
            mdof_log(RT, MDOF_ERROR, "%s: get with the wrong type", MDOF_MODEL.ports[i].name);
            return fmi2Error;
        }
        if (mdof_get_value(RT, i, &v)) return fmi2Error;
        if (r) r[k] = v;
        else if (iv) iv[k] = (fmi2Integer)v;
        else b[k] = v != 0 ? fmi2True : fmi2False;
    }
    return fmi2OK;
}

static fmi2Status set2(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, int type,
                       const fmi2Real *r, const fmi2Integer *iv, const fmi2Boolean *b) {
    size_t k;
    CHECK;
    for (k = 0; k < nvr; k++) {
        int i = mdof_port_index(RT, (int)vr[k], "set");
        double v;
        if (i < 0) return fmi2Error;
        if (MDOF_MODEL.ports[i].type != type) {
            mdof_log(RT, MDOF_ERROR, "%s: set with the wrong type", MDOF_MODEL.ports[i].name);
            return fmi2Error;
        }
        v = r ? r[k] : iv ? (double)iv[k] : (b[k] ? 1.0 : 0.0);
        if (mdof_set_value(RT, i, v)) return fmi2Error;
    }
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[]) {
    return get2(c, vr, nvr, MDOF_REAL, value, NULL, NULL);
}
fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Integer value[]) {
    return get2(c, vr, nvr, MDOF_INTEGER, NULL, value, NULL);
}
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Boolean value[]) {
    return get2(c, vr, nvr, MDOF_BOOLEAN, NULL, NULL, value);
}
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         fmi2String value[]) {
    size_t k;
    CHECK;
    for (k = 0; k < nvr; k++) {
        int i;
        if ((int)vr[k] == FILE_VR) { value[k] = RT->file; continue; }
        i = mdof_port_index(RT, (int)vr[k], "get");
        if (i < 0 || MDOF_MODEL.ports[i].type != MDOF_STRING) return fmi2Error;
        value[k] = RT->ps[i];
    }
    return fmi2OK;
}
fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[]) {
    return set2(c, vr, nvr, MDOF_REAL, value, NULL, NULL);
}
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[]) {
    return set2(c, vr, nvr, MDOF_INTEGER, NULL, value, NULL);
}
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[]) {
    return set2(c, vr, nvr, MDOF_BOOLEAN, NULL, NULL, value);
}
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String value[]) {
    size_t k;
    CHECK;
    for (k = 0; k < nvr; k++) {
        int i;
        if ((int)vr[k] == FILE_VR) {
            if (mdof_set_file(RT, value[k])) return fmi2Error;
            continue;
        }
        i = mdof_port_index(RT, (int)vr[k], "set");
        if (i < 0 || mdof_set_string(RT, i, value[k])) return fmi2Error;
    }
    return fmi2OK;
}

/* FMU state: the description's identity and a copy of the state vector (mdof_runtime.c) */
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s) {
    CHECK;
    return mdof_state_get(RT, s) ? fmi2Error : fmi2OK;
}
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s) {
    CHECK;
    return mdof_state_set(RT, s) ? fmi2Error : fmi2OK;
}
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s) {
    CHECK;
    if (s) { free(*s); *s = NULL; }
    return fmi2OK;
}
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *size) {
    (void)s;
    CHECK;
    *size = mdof_state_bytes(RT);
    return fmi2OK;
}
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte data[],
                                 size_t size) {
    CHECK;
    if (!s || size < mdof_state_bytes(RT)) return fmi2Error;
    memcpy(data, s, mdof_state_bytes(RT));
    return fmi2OK;
}
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte data[], size_t size,
                                   fmi2FMUstate *s) {
    CHECK;
    return mdof_state_read(RT, (const unsigned char *)data, size, s) ? fmi2Error : fmi2OK;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[],
                                        size_t nu, const fmi2ValueReference z[], size_t nz,
                                        const fmi2Real dv[], fmi2Real dz[]) {
    (void)u; (void)nu; (void)z; (void)nz; (void)dv; (void)dz;
    CHECK;
    mdof_log(RT, MDOF_ERROR, "%s: no directional derivatives (providesDirectionalDerivative "
             "is false)", MDOF_MODEL.identifier);
    return fmi2Error;
}
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                       size_t nvr, const fmi2Integer order[],
                                       const fmi2Real value[]) {
    (void)vr; (void)nvr; (void)order; (void)value;
    CHECK;
    mdof_log(RT, MDOF_ERROR, "%s: canInterpolateInputs is false", MDOF_MODEL.identifier);
    return fmi2Error;
}
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                        size_t nvr, const fmi2Integer order[],
                                        fmi2Real value[]) {
    (void)vr; (void)nvr; (void)order; (void)value;
    CHECK;
    mdof_log(RT, MDOF_ERROR, "%s: maxOutputDerivativeOrder is 0", MDOF_MODEL.identifier);
    return fmi2Error;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetPrior) {
    (void)noSetPrior;
    CHECK;
    return (fmi2Status)mdof_step(RT, t, h);
}
fmi2Status fmi2CancelStep(fmi2Component c) {
    CHECK;
    return fmi2Error;  /* doStep never returns fmi2Pending */
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    (void)s; (void)value;
    CHECK;
    return fmi2Discard;
}
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    CHECK;
    if (s == fmi2LastSuccessfulTime) { *value = RT->mem[0]; return fmi2OK; }
    return fmi2Discard;
}
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    (void)s; (void)value;
    CHECK;
    return fmi2Discard;
}
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    CHECK;
    if (s == fmi2Terminated) { *value = RT->mem[3] != 0 ? fmi2True : fmi2False; return fmi2OK; }
    return fmi2Discard;
}
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    (void)s; (void)value;
    CHECK;
    return fmi2Discard;
}

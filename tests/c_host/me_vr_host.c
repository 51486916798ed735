/* A value reference of 2^31 and beyond, given to a native FMI 2 Model Exchange FMU
 * (tests/test_win64.py): fmi2SetReal before initialization and fmi2GetReal after it must
 * refuse it (fmi2Error), on Linux and under wine alike; a 32-bit long made it a state on
 * win64. Prints one line per value reference: "VR set STATUS get STATUS".
 * usage: me_vr_host BINARY GUID VR [VR ...]. Builds with gcc (dlopen) and mingw. */
#include <stdio.h>
#include <stdlib.h>
#include "load_library.h"
#include "fmi2Functions.h"

static void logger(fmi2ComponentEnvironment e, fmi2String n, fmi2Status s, fmi2String c,
                   fmi2String m, ...) {
    (void)e; (void)n; (void)s; (void)c; (void)m;
}

int main(int argc, char **argv) {
    void *lib;
    fmi2InstantiateTYPE *inst; fmi2SetRealTYPE *set; fmi2GetRealTYPE *get;
    fmi2EnterInitializationModeTYPE *enter; fmi2FreeInstanceTYPE *freei;
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    int i;
    if (argc < 4) { fprintf(stderr, "usage: %s BINARY GUID VR...\n", argv[0]); return 1; }
    lib = LOAD(argv[1]);
    if (!lib) { fprintf(stderr, "cannot load %s\n", argv[1]); return 2; }
    inst = (fmi2InstantiateTYPE *)SYM(lib, "fmi2Instantiate");
    set = (fmi2SetRealTYPE *)SYM(lib, "fmi2SetReal");
    get = (fmi2GetRealTYPE *)SYM(lib, "fmi2GetReal");
    enter = (fmi2EnterInitializationModeTYPE *)SYM(lib, "fmi2EnterInitializationMode");
    freei = (fmi2FreeInstanceTYPE *)SYM(lib, "fmi2FreeInstance");
    if (!inst || !set || !get || !enter || !freei) { fprintf(stderr, "missing symbols\n"); return 2; }
    for (i = 3; i < argc; i++) {
        fmi2ValueReference vr = (fmi2ValueReference)strtoul(argv[i], NULL, 10);
        fmi2Real v = 1.0;
        fmi2Status s, g;
        fmi2Component a = inst("a", fmi2ModelExchange, argv[2], "", &cb, fmi2False, fmi2False);
        fmi2Component b = inst("b", fmi2ModelExchange, argv[2], "", &cb, fmi2False, fmi2False);
        if (!a || !b) { fprintf(stderr, "instantiate failed\n"); return 2; }
        s = set(a, &vr, 1, &v); /* a refusal puts the instance in its error state: b gets */
        if (enter(b) != fmi2OK) { fprintf(stderr, "enterInitializationMode failed\n"); return 2; }
        g = get(b, &vr, 1, &v);
        printf("%s set %d get %d\n", argv[i], (int)s, (int)g);
        freei(a);
        freei(b);
    }
    return 0;
}

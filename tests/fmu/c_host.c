/* Minimal FMI 3.0 co-simulation host (test_c_host.py): dlopen the FMU binary, instantiate, initialise, 10 steps of
   1 ms, print one output. argv: binary, resource folder, instantiation token, value reference. */
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include "fmi3Functions.h"

static void logger(fmi3InstanceEnvironment env, fmi3Status status, fmi3String cat, fmi3String msg) {
    printf("[log %d] %s\n", (int)status, msg);
}
#define LOAD(name) name##TYPE *name = (name##TYPE *)dlsym(h, #name); if (!name) { printf("no %s\n", #name); return 2; }
int main(int argc, char **argv) {
    /* argv: binary, resource dir, token, value reference of an output */
    void *h = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!h) { printf("dlopen: %s\n", dlerror()); return 2; }
    LOAD(fmi3InstantiateCoSimulation) LOAD(fmi3EnterInitializationMode) LOAD(fmi3ExitInitializationMode)
    LOAD(fmi3DoStep) LOAD(fmi3GetFloat64) LOAD(fmi3FreeInstance) LOAD(fmi3Terminate)
    fmi3Instance c = fmi3InstantiateCoSimulation("chost", argv[3], argv[2], fmi3False, fmi3True, fmi3False, fmi3False,
                                                 NULL, 0, NULL, logger, NULL);
    if (!c) { printf("instantiate failed\n"); return 3; }
    if (fmi3EnterInitializationMode(c, fmi3False, 0.0, 0.0, fmi3False, 0.0) > fmi3Warning) return 4;
    if (fmi3ExitInitializationMode(c) > fmi3Warning) return 5;
    fmi3ValueReference vr = (fmi3ValueReference)atoi(argv[4]);
    double t = 0.0, v = 0.0;
    for (int k = 0; k < 10; k++) {
        fmi3Boolean ev, term, early; fmi3Float64 last;
        if (fmi3DoStep(c, t, 1e-3, fmi3True, &ev, &term, &early, &last) > fmi3Warning) { printf("doStep failed\n"); return 6; }
        t += 1e-3;
    }
    fmi3GetFloat64(c, &vr, 1, &v, 1);
    printf("t = %g s, output %u = %.10g\n", t, vr, v);
    printf("terminate: %d\n", (int)fmi3Terminate(c));
    fflush(stdout);                 /* the lines above reach the test even if the teardown below aborts */
    fmi3FreeInstance(c);
    printf("freed\n");
    return 0;
}

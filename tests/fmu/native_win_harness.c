/*
 * A tiny Windows FMI importer for tests/fmu/test_native_windows.py: cross-compiled with mingw-w64
 * and run under wine, it LoadLibrary's a native FMU's DLL and runs one fixed co-simulation.
 *
 *     native_win_harness.exe 2|3 DLL TOKEN VR_NX VR_NZ VR_MU MU VR_OUT...
 *
 * instantiate, nx = 30, nz = 20, mu = MU, initialise, one doStep of 1e-5 s, read the outputs
 * VR_OUT... (Float64/Real), then mu = -1 and a doStep that must be discarded, terminate, free.
 * Prints "status CALL CODE" per call, "value VR NUMBER" per output, "log ..." per message and
 * "done" at the end; exits 1 at the first unexpected status.
 */
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <windows.h>

#include "fmi2FunctionTypes.h"
#include "fmi3FunctionTypes.h"

static HMODULE lib;

static void *sym(const char *name) {
    void *p = (void *)GetProcAddress(lib, name);
    if (p == NULL) {
        printf("error missing %s\n", name);
        exit(2);
    }
    return p;
}

static void check(const char *call, int status, int expected) {
    printf("status %s %d\n", call, status);
    if (status != expected) {
        printf("error %s returned %d, expected %d\n", call, status, expected);
        exit(1);
    }
}

static void on_log2(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                 fmi2String message, ...) {
    va_list ap;
    (void)env, (void)name, (void)category;
    printf("log %d ", (int)status);
    va_start(ap, message);
    vprintf(message, ap);
    va_end(ap);
    printf("\n");
}

static void on_log3(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category, fmi3String message) {
    (void)env, (void)category;
    printf("log %d %s\n", (int)status, message);
}

int main(int argc, char **argv) {
    int version, n, k;
    unsigned int vr_nx, vr_nz, vr_mu, *vrs;
    double mu, bad = -1.0, *values;
    if (argc < 9) {
        printf("error usage\n");
        return 2;
    }
    version = atoi(argv[1]);
    lib = LoadLibraryA(argv[2]);
    if (lib == NULL) {
        printf("error LoadLibrary %s failed (%lu)\n", argv[2], (unsigned long)GetLastError());
        return 2;
    }
    vr_nx = (unsigned int)atoi(argv[4]);
    vr_nz = (unsigned int)atoi(argv[5]);
    vr_mu = (unsigned int)atoi(argv[6]);
    mu = atof(argv[7]);
    n = argc - 8;
    vrs = (unsigned int *)calloc((size_t)n, sizeof *vrs);
    values = (double *)calloc((size_t)n, sizeof *values);
    for (k = 0; k < n; k++) vrs[k] = (unsigned int)atoi(argv[8 + k]);
    if (version == 2) {
        fmi2CallbackFunctions cb = {on_log2, calloc, free, NULL, NULL};
        fmi2Integer grid[2] = {30, 20};
        fmi2ValueReference gvr[2];
        fmi2Component c = ((fmi2InstantiateTYPE *)sym("fmi2Instantiate"))("win", fmi2CoSimulation, argv[3], "",
                                                                           &cb, fmi2False, fmi2False);
        gvr[0] = vr_nx;
        gvr[1] = vr_nz;
        if (c == NULL) {
            printf("error instantiate\n");
            return 1;
        }
        check("setup", ((fmi2SetupExperimentTYPE *)sym("fmi2SetupExperiment"))(c, fmi2False, 0, 0, fmi2False, 0), 0);
        check("set_grid", ((fmi2SetIntegerTYPE *)sym("fmi2SetInteger"))(c, gvr, 2, grid), 0);
        check("set_mu", ((fmi2SetRealTYPE *)sym("fmi2SetReal"))(c, &vr_mu, 1, &mu), 0);
        check("enter_init", ((fmi2EnterInitializationModeTYPE *)sym("fmi2EnterInitializationMode"))(c), 0);
        check("exit_init", ((fmi2ExitInitializationModeTYPE *)sym("fmi2ExitInitializationMode"))(c), 0);
        check("do_step", ((fmi2DoStepTYPE *)sym("fmi2DoStep"))(c, 0.0, 1e-5, fmi2True), 0);
        check("get", ((fmi2GetRealTYPE *)sym("fmi2GetReal"))(c, vrs, (size_t)n, values), 0);
        for (k = 0; k < n; k++) printf("value %u %.17g\n", vrs[k], values[k]);
        check("set_bad_mu", ((fmi2SetRealTYPE *)sym("fmi2SetReal"))(c, &vr_mu, 1, &bad), 0);
        check("do_step_bad", ((fmi2DoStepTYPE *)sym("fmi2DoStep"))(c, 1e-5, 1e-5, fmi2True), fmi2Discard);
        check("terminate", ((fmi2TerminateTYPE *)sym("fmi2Terminate"))(c), 0);
        ((fmi2FreeInstanceTYPE *)sym("fmi2FreeInstance"))(c);
    } else {
        fmi3UInt64 grid[2] = {30, 20};
        fmi3ValueReference gvr[2];
        fmi3Boolean event = fmi3False, term = fmi3False, early = fmi3False;
        fmi3Float64 last = 0.0;
        fmi3Instance c = ((fmi3InstantiateCoSimulationTYPE *)sym("fmi3InstantiateCoSimulation"))(
            "win", argv[3], "", fmi3False, fmi3False, fmi3False, fmi3False, NULL, 0, NULL, on_log3, NULL);
        gvr[0] = vr_nx;
        gvr[1] = vr_nz;
        if (c == NULL) {
            printf("error instantiate\n");
            return 1;
        }
        check("set_grid", ((fmi3SetUInt64TYPE *)sym("fmi3SetUInt64"))(c, gvr, 2, grid, 2), 0);
        check("set_mu", ((fmi3SetFloat64TYPE *)sym("fmi3SetFloat64"))(c, &vr_mu, 1, &mu, 1), 0);
        check("enter_init",
              ((fmi3EnterInitializationModeTYPE *)sym("fmi3EnterInitializationMode"))(c, fmi3False, 0, 0, fmi3False, 0),
              0);
        check("exit_init", ((fmi3ExitInitializationModeTYPE *)sym("fmi3ExitInitializationMode"))(c), 0);
        check("do_step", ((fmi3DoStepTYPE *)sym("fmi3DoStep"))(c, 0.0, 1e-5, fmi3True, &event, &term, &early, &last), 0);
        check("get", ((fmi3GetFloat64TYPE *)sym("fmi3GetFloat64"))(c, vrs, (size_t)n, values, (size_t)n), 0);
        for (k = 0; k < n; k++) printf("value %u %.17g\n", vrs[k], values[k]);
        check("set_bad_mu", ((fmi3SetFloat64TYPE *)sym("fmi3SetFloat64"))(c, &vr_mu, 1, &bad, 1), 0);
        check("do_step_bad",
              ((fmi3DoStepTYPE *)sym("fmi3DoStep"))(c, 1e-5, 1e-5, fmi3True, &event, &term, &early, &last),
              fmi3Discard);
        check("terminate", ((fmi3TerminateTYPE *)sym("fmi3Terminate"))(c), 0);
        ((fmi3FreeInstanceTYPE *)sym("fmi3FreeInstance"))(c);
    }
    printf("done\n");
    fflush(stdout);
    return 0;
}

/*
 * A small, generic FMI 2.0 / FMI 3.0 co-simulation importer for the tests (no FMU-specific code).
 *
 *     fmi_harness [--preload LIB] [--keep-loaded] 2|3 BINARY RESOURCES TOKEN < SCRIPT
 *
 * BINARY is the FMU's shared library (binaries/<platform>/<id>.so of an extracted FMU), RESOURCES the
 * resource location (FMI 2.0: a file:// URI; FMI 3.0: a path ending in '/'), TOKEN the guid (FMI 2.0) or
 * instantiationToken (FMI 3.0) of the model description. --preload dlopens LIB (e.g. libpython3.11.so)
 * with RTLD_GLOBAL first, as a tool that embeds the FMU's Python must. The library is dlclose'd at the end
 * unless --keep-loaded is given.
 *
 * SCRIPT has one FMI call per line; '#' starts a comment. Every call's status is checked against the
 * expected status, OK unless the line ends with "=> STATUS" (ok, warning, discard, error, fatal, any):
 *
 *     instantiate [NAME]            enter_init [START]            exit_init
 *     set_real|set_float64 VR V...  set_int|set_int32 VR V...     set_uint64 VR V...
 *     set_bool VR 0|1...            set_string VR TEXT             (one value reference, N values)
 *     get_real|get_float64|get_int|get_int32|get_uint64|get_bool|get_string VR... [n=N]
 *     do_step T DT                  get_terminated (FMI 2.0: fmi2GetBooleanStatus(fmi2Terminated))
 *     get_state   set_state         reset   terminate   free
 *
 * Output: one JSON object per line, flushed at once, so a crash loses nothing already done:
 *     {"log": {"status": "error", "category": "...", "message": "..."}}   (logger callback)
 *     {"call": "do_step", "line": 7, "status": "discard", "expected": "discard", "ok": true, "values": [...]}
 *     {"done": true, "mismatches": 0}                                      (last line)
 * A status other than the expected one stops the script (exit code 1); a script or loading error prints
 * {"error": "..."} and exits with 2. After the script the instance is freed if the script did not.
 */
#define _GNU_SOURCE
#ifdef _WIN32
/* the same harness cross-compiled with mingw-w64 and run under wine: LoadLibrary for dlopen */
#include <windows.h>
#define RTLD_NOW 0
#define RTLD_LOCAL 0
#define RTLD_GLOBAL 0
static void *dlopen(const char *path, int flags)
{
    (void)flags;
    return (void *)LoadLibraryA(path);
}
static void *dlsym(void *lib, const char *name) { return (void *)GetProcAddress((HMODULE)lib, name); }
static int dlclose(void *lib) { return FreeLibrary((HMODULE)lib) ? 0 : 1; }
static const char *dlerror(void) { return "LoadLibrary failed"; }
#else
#include <dlfcn.h>
#endif
#include <math.h>
#include <stdarg.h>
#include <stdbool.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2FunctionTypes.h"
#include "fmi3FunctionTypes.h"

#define MAX_ITEMS 100000
#define MAX_LINE (1 << 22)

static const char *STATUS_NAMES[] = {"ok", "warning", "discard", "error", "fatal", "pending"};

static int version;
static void *library;
static void *instance;
static void *saved_state;
static char *string_values[MAX_ITEMS];

/* ---------------------------------------------------------------- JSON output */
static void json_string(const char *s)
{
    putchar('"');
    for (const unsigned char *p = (const unsigned char *)(s ? s : ""); *p; ++p) {
        if (*p == '"' || *p == '\\') {
            printf("\\%c", *p);
        } else if (*p == '\n') {
            fputs("\\n", stdout);
        } else if (*p == '\t') {
            fputs("\\t", stdout);
        } else if (*p < 0x20) {
            printf("\\u%04x", *p);
        } else {
            putchar(*p);
        }
    }
    putchar('"');
}

static void json_number(double v)
{
    if (isfinite(v)) {
        printf("%.17g", v);
    } else {
        json_string(isnan(v) ? "nan" : (v > 0 ? "inf" : "-inf"));
    }
}

static const char *status_name(int status)
{
    return status >= 0 && status <= 5 ? STATUS_NAMES[status] : "invalid";
}

static void fail(const char *what, const char *detail)
{
    printf("{\"error\": ");
    json_string(what);
    printf(", \"detail\": ");
    json_string(detail);
    printf("}\n");
    fflush(stdout);
    exit(2);
}

static void log_line(int status, const char *category, const char *message)
{
    printf("{\"log\": {\"status\": \"%s\", \"category\": ", status_name(status));
    json_string(category);
    printf(", \"message\": ");
    json_string(message);
    printf("}}\n");
    fflush(stdout);
}

/* ---------------------------------------------------------------- callbacks */
static void logger2(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                    fmi2String message, ...)
{
    (void)env;
    (void)name;
    char text[8192];
    va_list args;
    va_start(args, message);
    vsnprintf(text, sizeof text, message ? message : "", args);
    va_end(args);
    log_line((int)status, category, text);
}

static void logger3(fmi3InstanceEnvironment env, fmi3Status status, fmi3String category, fmi3String message)
{
    (void)env;
    log_line((int)status, category, message);
}

static const fmi2CallbackFunctions callbacks2 = {logger2, calloc, free, NULL, NULL};

/* ---------------------------------------------------------------- helpers */
static void *symbol(const char *name)
{
    void *f = dlsym(library, name);
    if (f == NULL) {
        fail("missing FMI function", name);
    }
    return f;
}

#define CALL(type, name, ...) (((type *)symbol(name))(__VA_ARGS__))

static bool is_get(const char *cmd) { return strncmp(cmd, "get_", 4) == 0 && strcmp(cmd, "get_state") != 0; }

/* ---------------------------------------------------------------- one call */
/* Runs one command; fills values (printed by the caller) and returns the FMI status. */
static int run(const char *cmd, char **args, int nargs, const char *name, const char *resources,
               const char *token, double *reals, long long *ints, size_t *nvalues, int *kind)
{
    *nvalues = 0;
    *kind = 0; /* 0 none, 1 real, 2 integer, 3 bool, 4 string */
    if (strcmp(cmd, "instantiate") == 0) {
        const char *iname = nargs > 0 ? args[0] : name;
        if (version == 2) {
            instance = CALL(fmi2InstantiateTYPE, "fmi2Instantiate", iname, fmi2CoSimulation, token, resources,
                            &callbacks2, fmi2False, fmi2True);
        } else {
            instance = CALL(fmi3InstantiateCoSimulationTYPE, "fmi3InstantiateCoSimulation", iname, token,
                            resources, fmi3False, fmi3True, fmi3False, fmi3False, NULL, 0, NULL, logger3, NULL);
        }
        return instance == NULL ? 3 : 0; /* a NULL instance is reported as error */
    }
    if (instance == NULL) {
        fail("no instance (instantiate failed or was not called) before", cmd);
    }
    if (strcmp(cmd, "enter_init") == 0) {
        double start = nargs > 0 ? strtod(args[0], NULL) : 0.0;
        if (version == 2) {
            int s = CALL(fmi2SetupExperimentTYPE, "fmi2SetupExperiment", instance, fmi2False, 0.0, start, fmi2False,
                         0.0);
            if (s != 0) {
                return s;
            }
            return CALL(fmi2EnterInitializationModeTYPE, "fmi2EnterInitializationMode", instance);
        }
        return CALL(fmi3EnterInitializationModeTYPE, "fmi3EnterInitializationMode", instance, fmi3False, 0.0, start,
                    fmi3False, 0.0);
    }
    if (strcmp(cmd, "exit_init") == 0) {
        return version == 2 ? CALL(fmi2ExitInitializationModeTYPE, "fmi2ExitInitializationMode", instance)
                            : CALL(fmi3ExitInitializationModeTYPE, "fmi3ExitInitializationMode", instance);
    }
    if (strcmp(cmd, "do_step") == 0) {
        if (nargs != 2) {
            fail("do_step needs T DT", cmd);
        }
        double t = strtod(args[0], NULL), dt = strtod(args[1], NULL);
        if (version == 2) {
            return CALL(fmi2DoStepTYPE, "fmi2DoStep", instance, t, dt, fmi2False);
        }
        fmi3Boolean event = fmi3False, terminate = fmi3False, early = fmi3False;
        fmi3Float64 last = NAN;
        int s = CALL(fmi3DoStepTYPE, "fmi3DoStep", instance, t, dt, fmi3False, &event, &terminate, &early, &last);
        *kind = 1;
        reals[0] = terminate ? 1.0 : 0.0; /* values: terminateSimulation, earlyReturn, lastSuccessfulTime */
        reals[1] = early ? 1.0 : 0.0;
        reals[2] = last;
        *nvalues = 3;
        return s;
    }
    if (strcmp(cmd, "get_terminated") == 0) {
        if (version != 2) {
            fail("get_terminated is FMI 2.0 only", cmd);
        }
        fmi2Boolean value = fmi2False;
        int s = CALL(fmi2GetBooleanStatusTYPE, "fmi2GetBooleanStatus", instance, fmi2Terminated, &value);
        *kind = 3;
        ints[0] = value;
        *nvalues = 1;
        return s;
    }
    if (strcmp(cmd, "get_state") == 0 || strcmp(cmd, "set_state") == 0) {
        bool get = cmd[0] == 'g';
        if (version == 2) {
            return get ? CALL(fmi2GetFMUstateTYPE, "fmi2GetFMUstate", instance, &saved_state)
                       : CALL(fmi2SetFMUstateTYPE, "fmi2SetFMUstate", instance, saved_state);
        }
        return get ? CALL(fmi3GetFMUStateTYPE, "fmi3GetFMUState", instance, &saved_state)
                   : CALL(fmi3SetFMUStateTYPE, "fmi3SetFMUState", instance, saved_state);
    }
    if (strcmp(cmd, "reset") == 0) {
        return version == 2 ? CALL(fmi2ResetTYPE, "fmi2Reset", instance) : CALL(fmi3ResetTYPE, "fmi3Reset", instance);
    }
    if (strcmp(cmd, "terminate") == 0) {
        return version == 2 ? CALL(fmi2TerminateTYPE, "fmi2Terminate", instance)
                            : CALL(fmi3TerminateTYPE, "fmi3Terminate", instance);
    }
    if (strcmp(cmd, "free") == 0) {
        if (saved_state != NULL) {
            if (version == 2) {
                CALL(fmi2FreeFMUstateTYPE, "fmi2FreeFMUstate", instance, &saved_state);
            } else {
                CALL(fmi3FreeFMUStateTYPE, "fmi3FreeFMUState", instance, &saved_state);
            }
            saved_state = NULL;
        }
        if (version == 2) {
            CALL(fmi2FreeInstanceTYPE, "fmi2FreeInstance", instance);
        } else {
            CALL(fmi3FreeInstanceTYPE, "fmi3FreeInstance", instance);
        }
        instance = NULL;
        return 0;
    }

    /* value access: set_T VR V... (one reference, N values) or get_T VR... [n=N] */
    const char *type = strchr(cmd, '_') + 1;
    if (nargs < 1) {
        fail("a value reference is needed by", cmd);
    }
    static fmi2ValueReference vrs[MAX_ITEMS];
    size_t nvr = 0, n = 0;
    if (is_get(cmd)) {
        for (int i = 0; i < nargs; ++i) {
            if (strncmp(args[i], "n=", 2) == 0) {
                n = strtoull(args[i] + 2, NULL, 10);
            } else {
                vrs[nvr++] = (fmi2ValueReference)strtoul(args[i], NULL, 10);
            }
        }
        if (n == 0) {
            n = nvr;
        }
    } else {
        vrs[nvr++] = (fmi2ValueReference)strtoul(args[0], NULL, 10);
        n = (size_t)(nargs - 1);
        if (strcmp(type, "string") == 0) {
            n = 1;
        }
    }
    if (n > MAX_ITEMS) {
        fail("too many values", cmd);
    }
    *nvalues = is_get(cmd) ? n : 0;
    if (strcmp(cmd, "set_real") == 0 || strcmp(cmd, "set_float64") == 0) {
        for (size_t i = 0; i < n; ++i) {
            reals[i] = strtod(args[i + 1], NULL);
        }
        return version == 2 ? CALL(fmi2SetRealTYPE, "fmi2SetReal", instance, vrs, nvr, reals)
                            : CALL(fmi3SetFloat64TYPE, "fmi3SetFloat64", instance, vrs, nvr, reals, n);
    }
    if (strcmp(cmd, "set_int") == 0 || strcmp(cmd, "set_int32") == 0) {
        static int32_t values[MAX_ITEMS];
        for (size_t i = 0; i < n; ++i) {
            values[i] = (int32_t)strtol(args[i + 1], NULL, 10);
        }
        return version == 2 ? CALL(fmi2SetIntegerTYPE, "fmi2SetInteger", instance, vrs, nvr, values)
                            : CALL(fmi3SetInt32TYPE, "fmi3SetInt32", instance, vrs, nvr, values, n);
    }
    if (strcmp(cmd, "set_uint64") == 0) {
        static uint64_t values[MAX_ITEMS];
        for (size_t i = 0; i < n; ++i) {
            values[i] = strtoull(args[i + 1], NULL, 10);
        }
        return CALL(fmi3SetUInt64TYPE, "fmi3SetUInt64", instance, vrs, nvr, values, n);
    }
    if (strcmp(cmd, "set_bool") == 0) {
        static int values2[MAX_ITEMS];
        static bool values3[MAX_ITEMS];
        for (size_t i = 0; i < n; ++i) {
            values2[i] = values3[i] = strtol(args[i + 1], NULL, 10) != 0;
        }
        return version == 2 ? CALL(fmi2SetBooleanTYPE, "fmi2SetBoolean", instance, vrs, nvr, values2)
                            : CALL(fmi3SetBooleanTYPE, "fmi3SetBoolean", instance, vrs, nvr, values3, n);
    }
    if (strcmp(cmd, "set_string") == 0) {
        const char *text = nargs > 1 ? args[1] : "";
        return version == 2 ? CALL(fmi2SetStringTYPE, "fmi2SetString", instance, vrs, nvr, &text)
                            : CALL(fmi3SetStringTYPE, "fmi3SetString", instance, vrs, nvr, &text, 1);
    }
    if (strcmp(cmd, "get_real") == 0 || strcmp(cmd, "get_float64") == 0) {
        *kind = 1;
        for (size_t i = 0; i < n; ++i) {
            reals[i] = NAN; /* an FMU that reports OK must write every value */
        }
        return version == 2 ? CALL(fmi2GetRealTYPE, "fmi2GetReal", instance, vrs, nvr, reals)
                            : CALL(fmi3GetFloat64TYPE, "fmi3GetFloat64", instance, vrs, nvr, reals, n);
    }
    if (strcmp(cmd, "get_int") == 0 || strcmp(cmd, "get_int32") == 0) {
        static int32_t values[MAX_ITEMS];
        int s = version == 2 ? CALL(fmi2GetIntegerTYPE, "fmi2GetInteger", instance, vrs, nvr, values)
                             : CALL(fmi3GetInt32TYPE, "fmi3GetInt32", instance, vrs, nvr, values, n);
        *kind = 2;
        for (size_t i = 0; i < n; ++i) {
            ints[i] = values[i];
        }
        return s;
    }
    if (strcmp(cmd, "get_uint64") == 0) {
        static uint64_t values[MAX_ITEMS];
        int s = CALL(fmi3GetUInt64TYPE, "fmi3GetUInt64", instance, vrs, nvr, values, n);
        *kind = 2;
        for (size_t i = 0; i < n; ++i) {
            ints[i] = (long long)values[i];
        }
        return s;
    }
    if (strcmp(cmd, "get_bool") == 0) {
        static int values2[MAX_ITEMS];
        static bool values3[MAX_ITEMS];
        int s = version == 2 ? CALL(fmi2GetBooleanTYPE, "fmi2GetBoolean", instance, vrs, nvr, values2)
                             : CALL(fmi3GetBooleanTYPE, "fmi3GetBoolean", instance, vrs, nvr, values3, n);
        *kind = 3;
        for (size_t i = 0; i < n; ++i) {
            ints[i] = version == 2 ? values2[i] : values3[i];
        }
        return s;
    }
    if (strcmp(cmd, "get_string") == 0) {
        for (size_t i = 0; i < n; ++i) {
            string_values[i] = NULL;
        }
        int s = version == 2 ? CALL(fmi2GetStringTYPE, "fmi2GetString", instance, vrs, nvr,
                                    (fmi2String *)string_values)
                             : CALL(fmi3GetStringTYPE, "fmi3GetString", instance, vrs, nvr,
                                    (fmi3String *)string_values, n);
        *kind = 4;
        return s;
    }
    fail("unknown command", cmd);
    return -1;
}

/* ---------------------------------------------------------------- main */
static int parse_status(const char *text)
{
    if (strcmp(text, "any") == 0) {
        return -1;
    }
    for (int i = 0; i < 5; ++i) {
        if (strcmp(text, STATUS_NAMES[i]) == 0) {
            return i;
        }
    }
    fail("unknown expected status", text);
    return -2;
}

int main(int argc, char **argv)
{
    int a = 1;
    bool keep_loaded = false;
    while (a < argc && strncmp(argv[a], "--", 2) == 0) {
        if (strcmp(argv[a], "--preload") == 0 && a + 1 < argc) {
            if (dlopen(argv[a + 1], RTLD_NOW | RTLD_GLOBAL) == NULL) {
                fail("cannot preload", dlerror());
            }
            a += 2;
        } else if (strcmp(argv[a], "--keep-loaded") == 0) {
            keep_loaded = true;
            a += 1;
        } else {
            fail("unknown option", argv[a]);
        }
    }
    if (argc - a != 4 || (strcmp(argv[a], "2") != 0 && strcmp(argv[a], "3") != 0)) {
        fail("usage", "fmi_harness [--preload LIB] [--keep-loaded] 2|3 BINARY RESOURCES TOKEN < SCRIPT");
    }
    version = argv[a][0] - '0';
    const char *binary = argv[a + 1], *resources = argv[a + 2], *token = argv[a + 3];
    library = dlopen(binary, RTLD_NOW | RTLD_LOCAL);
    if (library == NULL) {
        fail("cannot load the FMU binary", dlerror());
    }

    static double reals[MAX_ITEMS];
    static long long ints[MAX_ITEMS];
    static char *args[MAX_ITEMS];
    char *line = malloc(MAX_LINE);
    int mismatches = 0, lineno = 0;
    while (mismatches == 0 && fgets(line, MAX_LINE, stdin) != NULL) {
        ++lineno;
        char *hash = strchr(line, '#');
        if (hash != NULL) {
            *hash = '\0';
        }
        int expected = 0;
        char *arrow = strstr(line, "=>");
        if (arrow != NULL) {
            *arrow = '\0';
            char *word = strtok(arrow + 2, " \t\r\n");
            expected = parse_status(word ? word : "");
        }
        char *cmd = strtok(line, " \t\r\n");
        if (cmd == NULL) {
            continue;
        }
        int nargs = 0;
        for (char *w = strtok(NULL, " \t\r\n"); w != NULL && nargs < MAX_ITEMS; w = strtok(NULL, " \t\r\n")) {
            args[nargs++] = w;
        }
        size_t n = 0;
        int kind = 0;
        int status = run(cmd, args, nargs, "harness", resources, token, reals, ints, &n, &kind);
        bool ok = expected < 0 || status == expected;
        printf("{\"call\": \"%s\", \"line\": %d, \"status\": \"%s\", \"expected\": \"%s\", \"ok\": %s", cmd, lineno,
               status_name(status), expected < 0 ? "any" : STATUS_NAMES[expected], ok ? "true" : "false");
        if (kind != 0) {
            printf(", \"values\": [");
            for (size_t i = 0; i < n; ++i) {
                if (i > 0) {
                    fputs(", ", stdout);
                }
                if (kind == 1) {
                    json_number(reals[i]);
                } else if (kind == 2) {
                    printf("%lld", ints[i]);
                } else if (kind == 3) {
                    fputs(ints[i] ? "true" : "false", stdout);
                } else if (string_values[i] == NULL) {
                    fputs("null", stdout);
                } else {
                    json_string(string_values[i]);
                }
            }
            putchar(']');
        }
        printf("}\n");
        fflush(stdout);
        mismatches += !ok;
    }
    free(line);
    if (instance != NULL) {
        /* a script that stops early still releases its instance, as a tool would */
        if (version == 2) {
            CALL(fmi2FreeInstanceTYPE, "fmi2FreeInstance", instance);
        } else {
            CALL(fmi3FreeInstanceTYPE, "fmi3FreeInstance", instance);
        }
    }
    if (!keep_loaded) {
        dlclose(library);
    }
    printf("{\"done\": true, \"mismatches\": %d}\n", mismatches);
    fflush(stdout);
    return mismatches == 0 ? 0 : 1;
}

/* squeal native FMU, the FMI 3.0 co-simulation entry points over the instance layer (instance.h).
 * build.py compiles this file for the FMI 3.0 FMU only (fmi2.c is the FMI 2.0 one). */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "instance.h"

#if SQ_FMI_VERSION != 3
#error "fmi3.c is the FMI 3.0 entry points: compile it with the FMI 3.0 squeal_fmu_vars.h"
#endif

#include "fmi3Functions.h"

static void sq_fmi3_log(void *p, int status, const char *message) {
    sq_instance *in = (sq_instance *)p;
    fmi3LogMessageCallback cb = (fmi3LogMessageCallback)(size_t)in->env2;
    static const char *const category[] = {"logStatusOK", "logStatusWarning", "logStatusDiscard", "logStatusError"};
    fmi3Status st = status == SQ_LOG_OK        ? fmi3OK
                    : status == SQ_LOG_WARNING ? fmi3Warning
                    : status == SQ_LOG_DISCARD ? fmi3Discard
                                               : fmi3Error;
    if (cb != NULL) cb((fmi3InstanceEnvironment)in->env1, st, category[status], message);
}

#define SQ_I3 sq_instance *in = (sq_instance *)instance
#define SQ_NULL_CHECK \
    if (in == NULL) return fmi3Error
/* The opening of a getter or setter (as the Reference FMUs' BEGIN_FUNCTION): the instance, then its value
 * references checked for their type (kind, -1: a type without variables) and their count of values. */
#define SQ_BEGIN_ACCESS3(kind, setting, fn) \
    SQ_I3;                                  \
    SQ_NULL_CHECK;                          \
    if (sq_check_count3(in, valueReferences, nValueReferences, nValues, kind, setting, fn)) return fmi3Error

static fmi3Status sq_unsupported3(fmi3Instance instance, const char *fn) {
    SQ_I3;
    SQ_NULL_CHECK;
    sq_log(in, SQ_LOG_ERROR, "%s: %s is not provided by this co-simulation FMU", in->name, fn);
    return fmi3Error;
}

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[]) {
    SQ_I3;
    (void)nCategories, (void)categories;
    SQ_NULL_CHECK;
    in->logging_on = loggingOn;
    return fmi3OK;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage) {
    (void)instantiationToken, (void)resourcePath, (void)visible, (void)loggingOn, (void)instanceName;
    if (logMessage != NULL)
        logMessage(instanceEnvironment, fmi3Error, "logStatusError", "this FMU supports co-simulation only");
    return NULL;
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                         fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment,
                                         fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate) {
    sq_instance *in;
    (void)resourcePath, (void)visible, (void)earlyReturnAllowed, (void)requiredIntermediateVariables;
    (void)nRequiredIntermediateVariables, (void)intermediateUpdate;
    if (instantiationToken == NULL || strcmp(instantiationToken, SQ_TOKEN) != 0) {
        if (logMessage != NULL) {
            char text[SQ_MSG];
            snprintf(text, sizeof text,
                     "fmi3InstantiateCoSimulation: the instantiation token '%.200s' does not match this FMU's '%s' "
                     "(modelDescription.xml)",
                     instantiationToken ? instantiationToken : "(null)", SQ_TOKEN);
            logMessage(instanceEnvironment, fmi3Error, "logStatusError", text);
        }
        return NULL;
    }
    if (eventModeUsed) {
        if (logMessage != NULL)
            logMessage(instanceEnvironment, fmi3Error, "logStatusError",
                       "fmi3InstantiateCoSimulation: event mode is not supported (hasEventMode is false)");
        return NULL;
    }
    in = sq_new_instance(instanceName);
    if (in == NULL) {
        if (logMessage != NULL) logMessage(instanceEnvironment, fmi3Error, "logStatusError", "out of memory");
        return NULL;
    }
    in->env1 = instanceEnvironment;
    in->env2 = (const void *)(size_t)logMessage;
    in->log = sq_fmi3_log;
    in->logging_on = loggingOn;
    return in;
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName, fmi3String instantiationToken,
                                               fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                               fmi3InstanceEnvironment instanceEnvironment,
                                               fmi3LogMessageCallback logMessage, fmi3ClockUpdateCallback clockUpdate,
                                               fmi3LockPreemptionCallback lockPreemption,
                                               fmi3UnlockPreemptionCallback unlockPreemption) {
    (void)instanceName, (void)instantiationToken, (void)resourcePath, (void)visible, (void)loggingOn;
    (void)clockUpdate, (void)lockPreemption, (void)unlockPreemption;
    if (logMessage != NULL)
        logMessage(instanceEnvironment, fmi3Error, "logStatusError", "this FMU supports co-simulation only");
    return NULL;
}

void fmi3FreeInstance(fmi3Instance instance) { sq_free_instance((sq_instance *)instance); }

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                       fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime) {
    SQ_I3;
    (void)toleranceDefined, (void)tolerance, (void)stopTimeDefined, (void)stopTime;
    SQ_NULL_CHECK;
    if (in->phase != SQ_PHASE_INSTANTIATED) {
        sq_log(in, SQ_LOG_ERROR, "%s: fmi3EnterInitializationMode: only allowed once after instantiation", in->name);
        return fmi3Error;
    }
    in->phase = SQ_PHASE_INIT;
    in->time = startTime;
    return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) {
    SQ_I3;
    double start;
    SQ_NULL_CHECK;
    if (in->phase != SQ_PHASE_INIT) {
        sq_log(in, SQ_LOG_ERROR, "%s: fmi3ExitInitializationMode: not in initialization mode", in->name);
        return fmi3Error;
    }
    start = in->time;
    in->phase = SQ_PHASE_STEP;
    if (sq_initialise(in) != SQ_OK) {
        sq_log(in, SQ_LOG_ERROR, "%s: initialisation failed: %s", in->name, in->failure);
        return fmi3Error;
    }
    in->time = start;
    return fmi3OK;
}

fmi3Status fmi3EnterEventMode(fmi3Instance instance) { return sq_unsupported3(instance, "fmi3EnterEventMode"); }

fmi3Status fmi3Terminate(fmi3Instance instance) {
    SQ_I3;
    SQ_NULL_CHECK;
    in->phase = SQ_PHASE_TERMINATED;
    return fmi3OK;
}

fmi3Status fmi3Reset(fmi3Instance instance) {
    SQ_I3;
    SQ_NULL_CHECK;
    sq_defaults(in);
    return fmi3OK;
}

/* Check the value references of a get/set call and the number of values they hold. */
static int sq_check_count3(sq_instance *in, const fmi3ValueReference vr[], size_t nvr, size_t nValues, int kind,
                           int set, const char *fn) {
    size_t k, total = 0;
    for (k = 0; k < nvr; k++) {
        int v = set ? sq_settable(in, vr[k], kind, fn) : sq_gettable(in, vr[k], kind, fn);
        if (v < 0) return 1;
        total += sq_var_size(in, v);
    }
    if (total != nValues) {
        sq_log(in, SQ_LOG_ERROR, "%s: %s: nValues = %zu, but the %zu value reference(s) hold %zu value(s)", in->name,
               fn, nValues, nvr, total);
        return 1;
    }
    return 0;
}

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                          fmi3Float64 values[], size_t nValues) {
    SQ_BEGIN_ACCESS3(SQ_KIND_REAL, 0, "fmi3GetFloat64");
    size_t k, pos = 0, j;
    for (k = 0; k < nValueReferences; k++) {
        int v = (int)valueReferences[k];
        size_t n = sq_var_size(in, v);
        if (SQ_VARS[v].dims == 0) {
            values[pos++] = sq_get_real(in, v);
        } else if (v == SQ_VR_cell_young_modulus_pa) {
            double e0 = sq_get_real(in, SQ_VR_young_modulus_pa);
            for (j = 0; j < n; j++) values[pos + j] = (in->field != NULL && in->field_n == n) ? in->field[j] : e0;
            pos += n;
        } else { /* column stiffness of the field in use */
            for (j = 0; j < n; j++)
                values[pos + j] = (in->initialised && in->model.kraw != NULL && (size_t)in->model.nx == n) ? in->model.kraw[j]
                                                                                                      : 0.0;
            pos += n;
        }
    }
    return fmi3OK;
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                          const fmi3Float64 values[], size_t nValues) {
    SQ_BEGIN_ACCESS3(SQ_KIND_REAL, 1, "fmi3SetFloat64");
    size_t k, pos = 0;
    for (k = 0; k < nValueReferences; k++) {
        int v = (int)valueReferences[k];
        if (SQ_VARS[v].dims == 0) {
            in->r[SQ_VARS[v].slot] = values[pos++];
        } else { /* cell_young_modulus_pa */
            size_t n = sq_var_size(in, v);
            double *copy = (double *)malloc((n ? n : 1) * sizeof(double));
            if (copy == NULL) {
                sq_log(in, SQ_LOG_ERROR, "%s: fmi3SetFloat64: out of memory", in->name);
                return fmi3Error;
            }
            memcpy(copy, values + pos, n * sizeof(double));
            free(in->field);
            in->field = copy;
            in->field_n = n;
            pos += n;
        }
        in->set[v] = 1;
    }
    return fmi3OK;
}

fmi3Status fmi3GetInt32(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        fmi3Int32 values[], size_t nValues) {
    SQ_BEGIN_ACCESS3(SQ_KIND_INT, 0, "fmi3GetInt32");
    size_t k;
    for (k = 0; k < nValueReferences; k++) values[k] = (fmi3Int32)sq_get_int(in, (int)valueReferences[k]);
    return fmi3OK;
}

fmi3Status fmi3SetInt32(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        const fmi3Int32 values[], size_t nValues) {
    SQ_BEGIN_ACCESS3(SQ_KIND_INT, 1, "fmi3SetInt32");
    size_t k;
    for (k = 0; k < nValueReferences; k++) {
        in->i[SQ_VARS[valueReferences[k]].slot] = values[k];
        in->set[valueReferences[k]] = 1;
    }
    return fmi3OK;
}

fmi3Status fmi3GetUInt64(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                         fmi3UInt64 values[], size_t nValues) {
    SQ_BEGIN_ACCESS3(SQ_KIND_UINT64, 0, "fmi3GetUInt64");
    size_t k;
    for (k = 0; k < nValueReferences; k++) values[k] = (fmi3UInt64)sq_get_int(in, (int)valueReferences[k]);
    return fmi3OK;
}

fmi3Status fmi3SetUInt64(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                         const fmi3UInt64 values[], size_t nValues) {
    SQ_BEGIN_ACCESS3(SQ_KIND_UINT64, 1, "fmi3SetUInt64");
    size_t k;
    for (k = 0; k < nValueReferences; k++) {
        /* beyond 100000 springs the parameter check fails at initialisation; keep the value meaningful */
        in->i[SQ_VARS[valueReferences[k]].slot] = values[k] > 1000000000ull ? 1000000000ll : (long long)values[k];
        in->set[valueReferences[k]] = 1;
    }
    return fmi3OK;
}

fmi3Status fmi3GetBoolean(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                          fmi3Boolean values[], size_t nValues) {
    SQ_BEGIN_ACCESS3(SQ_KIND_BOOL, 0, "fmi3GetBoolean");
    size_t k;
    for (k = 0; k < nValueReferences; k++) values[k] = in->b[SQ_VARS[valueReferences[k]].slot] != 0;
    return fmi3OK;
}

fmi3Status fmi3SetBoolean(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                          const fmi3Boolean values[], size_t nValues) {
    SQ_BEGIN_ACCESS3(SQ_KIND_BOOL, 1, "fmi3SetBoolean");
    size_t k;
    for (k = 0; k < nValueReferences; k++) {
        in->b[SQ_VARS[valueReferences[k]].slot] = values[k] != 0;
        in->set[valueReferences[k]] = 1;
    }
    return fmi3OK;
}

fmi3Status fmi3GetString(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                         fmi3String values[], size_t nValues) {
    SQ_BEGIN_ACCESS3(SQ_KIND_STRING, 0, "fmi3GetString");
    size_t k;
    for (k = 0; k < nValueReferences; k++) values[k] = in->s[SQ_VARS[valueReferences[k]].slot];
    return fmi3OK;
}

fmi3Status fmi3SetString(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                         const fmi3String values[], size_t nValues) {
    SQ_BEGIN_ACCESS3(SQ_KIND_STRING, 1, "fmi3SetString");
    size_t k;
    for (k = 0; k < nValueReferences; k++) {
        char *copy = sq_strdup(values[k]);
        if (copy == NULL) return fmi3Error;
        free(in->s[SQ_VARS[valueReferences[k]].slot]);
        in->s[SQ_VARS[valueReferences[k]].slot] = copy;
        in->set[valueReferences[k]] = 1;
    }
    return fmi3OK;
}

/* Types this FMU has no variables of: every value reference is unknown for them. */
#define SQ_NO_VARIABLES_OF_TYPE(fn, ctype)                                                     \
    fmi3Status fmi3Get##fn(fmi3Instance instance, const fmi3ValueReference valueReferences[], \
                           size_t nValueReferences, ctype values[], size_t nValues) {         \
        (void)values;                                                                          \
        SQ_BEGIN_ACCESS3(-1, 0, "fmi3Get" #fn);                                                \
        return fmi3OK;                                                                         \
    }                                                                                          \
    fmi3Status fmi3Set##fn(fmi3Instance instance, const fmi3ValueReference valueReferences[], \
                           size_t nValueReferences, const ctype values[], size_t nValues) {   \
        (void)values;                                                                          \
        SQ_BEGIN_ACCESS3(-1, 1, "fmi3Set" #fn);                                                \
        return fmi3OK;                                                                         \
    }
SQ_NO_VARIABLES_OF_TYPE(Float32, fmi3Float32)
SQ_NO_VARIABLES_OF_TYPE(Int8, fmi3Int8)
SQ_NO_VARIABLES_OF_TYPE(UInt8, fmi3UInt8)
SQ_NO_VARIABLES_OF_TYPE(Int16, fmi3Int16)
SQ_NO_VARIABLES_OF_TYPE(UInt16, fmi3UInt16)
SQ_NO_VARIABLES_OF_TYPE(UInt32, fmi3UInt32)
SQ_NO_VARIABLES_OF_TYPE(Int64, fmi3Int64)

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                         size_t valueSizes[], fmi3Binary values[], size_t nValues) {
    (void)valueSizes, (void)values;
    SQ_BEGIN_ACCESS3(-1, 0, "fmi3GetBinary");
    return fmi3OK;
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                         const size_t valueSizes[], const fmi3Binary values[], size_t nValues) {
    (void)valueSizes, (void)values;
    SQ_BEGIN_ACCESS3(-1, 1, "fmi3SetBinary");
    return fmi3OK;
}

fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        fmi3Clock values[]) {
    (void)valueReferences, (void)nValueReferences, (void)values;
    return sq_unsupported3(instance, "fmi3GetClock (the FMU has no clocks)");
}

fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        const fmi3Clock values[]) {
    (void)valueReferences, (void)nValueReferences, (void)values;
    return sq_unsupported3(instance, "fmi3SetClock (the FMU has no clocks)");
}

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance, fmi3ValueReference valueReference,
                                               size_t *nDependencies) {
    (void)valueReference, (void)nDependencies;
    return sq_unsupported3(instance, "fmi3GetNumberOfVariableDependencies");
}

fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent,
                                       size_t elementIndicesOfDependent[], fmi3ValueReference independents[],
                                       size_t elementIndicesOfIndependents[], fmi3DependencyKind dependencyKinds[],
                                       size_t nDependencies) {
    (void)dependent, (void)elementIndicesOfDependent, (void)independents, (void)elementIndicesOfIndependents;
    (void)dependencyKinds, (void)nDependencies;
    return sq_unsupported3(instance, "fmi3GetVariableDependencies");
}

fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    SQ_I3;
    SQ_NULL_CHECK;
    if (FMUState == NULL) return fmi3Error;
    return sq_state_get(in, FMUState, "fmi3GetFMUState") == SQ_OK ? fmi3OK : fmi3Error;
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState) {
    SQ_I3;
    SQ_NULL_CHECK;
    return sq_state_set(in, FMUState, "fmi3SetFMUState") == SQ_OK ? fmi3OK : fmi3Error;
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *FMUState) {
    (void)instance;
    sq_state_free(FMUState);
    return fmi3OK;
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState, size_t *size) {
    (void)instance;
    if (FMUState == NULL || size == NULL) return fmi3Error;
    *size = ((const sq_state *)FMUState)->size;
    return fmi3OK;
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState, fmi3Byte serializedState[],
                                 size_t size) {
    SQ_I3;
    SQ_NULL_CHECK;
    return sq_state_copy_out(in, FMUState, serializedState, size, "fmi3SerializeFMUState") == SQ_OK ? fmi3OK
                                                                                                   : fmi3Error;
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[], size_t size,
                                   fmi3FMUState *FMUState) {
    SQ_I3;
    SQ_NULL_CHECK;
    if (FMUState == NULL) return fmi3Error;
    return sq_state_from_bytes(in, serializedState, size, FMUState, "fmi3DeserializeFMUState") == SQ_OK ? fmi3OK
                                                                                                          : fmi3Error;
}

fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                        const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
                                        size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity) {
    (void)unknowns, (void)nUnknowns, (void)knowns, (void)nKnowns, (void)seed, (void)nSeed, (void)sensitivity;
    (void)nSensitivity;
    return sq_unsupported3(instance, "fmi3GetDirectionalDerivative");
}

fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns,
                                    const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[],
                                    size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity) {
    (void)unknowns, (void)nUnknowns, (void)knowns, (void)nKnowns, (void)seed, (void)nSeed, (void)sensitivity;
    (void)nSensitivity;
    return sq_unsupported3(instance, "fmi3GetAdjointDerivative");
}

fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance) {
    SQ_I3;
    SQ_NULL_CHECK;
    if (in->phase != SQ_PHASE_INSTANTIATED) {
        sq_log(in, SQ_LOG_ERROR,
               "%s: fmi3EnterConfigurationMode: only allowed in the Instantiated state, before "
               "fmi3EnterInitializationMode",
               in->name);
        return fmi3Error;
    }
    in->phase = SQ_PHASE_CONFIGURATION; /* structural parameters may be set in the instantiated state too */
    return fmi3OK;
}

fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance) {
    SQ_I3;
    SQ_NULL_CHECK;
    if (in->phase != SQ_PHASE_CONFIGURATION) {
        sq_log(in, SQ_LOG_ERROR,
               "%s: fmi3ExitConfigurationMode: the instance is not in Configuration Mode (call "
               "fmi3EnterConfigurationMode)",
               in->name);
        return fmi3Error;
    }
    in->phase = SQ_PHASE_INSTANTIATED;
    return fmi3OK;
}

fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                  size_t nValueReferences, fmi3Float64 intervals[],
                                  fmi3IntervalQualifier qualifiers[]) {
    (void)valueReferences, (void)nValueReferences, (void)intervals, (void)qualifiers;
    return sq_unsupported3(instance, "fmi3GetIntervalDecimal");
}

fmi3Status fmi3GetIntervalFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                   size_t nValueReferences, fmi3UInt64 counters[], fmi3UInt64 resolutions[],
                                   fmi3IntervalQualifier qualifiers[]) {
    (void)valueReferences, (void)nValueReferences, (void)counters, (void)resolutions, (void)qualifiers;
    return sq_unsupported3(instance, "fmi3GetIntervalFraction");
}

fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                               size_t nValueReferences, fmi3Float64 shifts[]) {
    (void)valueReferences, (void)nValueReferences, (void)shifts;
    return sq_unsupported3(instance, "fmi3GetShiftDecimal");
}

fmi3Status fmi3GetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                size_t nValueReferences, fmi3UInt64 counters[], fmi3UInt64 resolutions[]) {
    (void)valueReferences, (void)nValueReferences, (void)counters, (void)resolutions;
    return sq_unsupported3(instance, "fmi3GetShiftFraction");
}

fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                  size_t nValueReferences, const fmi3Float64 intervals[]) {
    (void)valueReferences, (void)nValueReferences, (void)intervals;
    return sq_unsupported3(instance, "fmi3SetIntervalDecimal");
}

fmi3Status fmi3SetIntervalFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                   size_t nValueReferences, const fmi3UInt64 counters[],
                                   const fmi3UInt64 resolutions[]) {
    (void)valueReferences, (void)nValueReferences, (void)counters, (void)resolutions;
    return sq_unsupported3(instance, "fmi3SetIntervalFraction");
}

fmi3Status fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                               size_t nValueReferences, const fmi3Float64 shifts[]) {
    (void)valueReferences, (void)nValueReferences, (void)shifts;
    return sq_unsupported3(instance, "fmi3SetShiftDecimal");
}

fmi3Status fmi3SetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                size_t nValueReferences, const fmi3UInt64 counters[], const fmi3UInt64 resolutions[]) {
    (void)valueReferences, (void)nValueReferences, (void)counters, (void)resolutions;
    return sq_unsupported3(instance, "fmi3SetShiftFraction");
}

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance) {
    return sq_unsupported3(instance, "fmi3EvaluateDiscreteStates");
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation, fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged, fmi3Boolean *nextEventTimeDefined,
                                    fmi3Float64 *nextEventTime) {
    (void)discreteStatesNeedUpdate, (void)terminateSimulation, (void)nominalsOfContinuousStatesChanged;
    (void)valuesOfContinuousStatesChanged, (void)nextEventTimeDefined, (void)nextEventTime;
    return sq_unsupported3(instance, "fmi3UpdateDiscreteStates");
}

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance) {
    return sq_unsupported3(instance, "fmi3EnterContinuousTimeMode");
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode, fmi3Boolean *terminateSimulation) {
    (void)noSetFMUStatePriorToCurrentPoint, (void)enterEventMode, (void)terminateSimulation;
    return sq_unsupported3(instance, "fmi3CompletedIntegratorStep");
}

fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time) {
    (void)time;
    return sq_unsupported3(instance, "fmi3SetTime");
}

fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 continuousStates[],
                                   size_t nContinuousStates) {
    (void)continuousStates, (void)nContinuousStates;
    return sq_unsupported3(instance, "fmi3SetContinuousStates");
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 derivatives[],
                                             size_t nContinuousStates) {
    (void)derivatives, (void)nContinuousStates;
    return sq_unsupported3(instance, "fmi3GetContinuousStateDerivatives");
}

fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 eventIndicators[], size_t nEventIndicators) {
    (void)eventIndicators, (void)nEventIndicators;
    return sq_unsupported3(instance, "fmi3GetEventIndicators");
}

fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 continuousStates[], size_t nContinuousStates) {
    (void)continuousStates, (void)nContinuousStates;
    return sq_unsupported3(instance, "fmi3GetContinuousStates");
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[],
                                             size_t nContinuousStates) {
    (void)nominals, (void)nContinuousStates;
    return sq_unsupported3(instance, "fmi3GetNominalsOfContinuousStates");
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t *nEventIndicators) {
    (void)nEventIndicators;
    return sq_unsupported3(instance, "fmi3GetNumberOfEventIndicators");
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *nContinuousStates) {
    (void)nContinuousStates;
    return sq_unsupported3(instance, "fmi3GetNumberOfContinuousStates");
}

fmi3Status fmi3EnterStepMode(fmi3Instance instance) {
    SQ_I3;
    SQ_NULL_CHECK;
    return in->phase == SQ_PHASE_STEP ? fmi3OK : sq_unsupported3(instance, "fmi3EnterStepMode before initialisation");
}

fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                    size_t nValueReferences, const fmi3Int32 orders[], fmi3Float64 values[],
                                    size_t nValues) {
    (void)valueReferences, (void)nValueReferences, (void)orders, (void)values, (void)nValues;
    return sq_unsupported3(instance, "fmi3GetOutputDerivatives");
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn,
                      fmi3Float64 *lastSuccessfulTime) {
    SQ_I3;
    int rc;
    (void)noSetFMUStatePriorToCurrentPoint;
    SQ_NULL_CHECK;
    if (eventHandlingNeeded != NULL) *eventHandlingNeeded = fmi3False;
    if (terminateSimulation != NULL) *terminateSimulation = fmi3False;
    if (earlyReturn != NULL) *earlyReturn = fmi3False;
    if (in->phase != SQ_PHASE_STEP) {
        sq_log(in, SQ_LOG_ERROR, "%s: fmi3DoStep: the instance is not in step mode (call fmi3ExitInitializationMode)",
               in->name);
        return fmi3Error;
    }
    rc = sq_step(in, currentCommunicationPoint, communicationStepSize);
    if (lastSuccessfulTime != NULL) *lastSuccessfulTime = in->time;
    if (rc == SQ_OK) return fmi3OK;
    if (in->failure[0] || !in->initialised || rc == SQ_ENOMEM || rc == SQ_ECALL) {
        sq_log(in, SQ_LOG_ERROR, "%s: doStep at t = %g s failed: %s", in->name, currentCommunicationPoint, in->msg);
        return fmi3Error;
    }
    sq_log(in, SQ_LOG_DISCARD, "%s: doStep at t = %g s failed: %s", in->name, currentCommunicationPoint, in->msg);
    return fmi3Discard;
}

fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clockReference,
                                      fmi3Float64 activationTime) {
    (void)clockReference, (void)activationTime;
    return sq_unsupported3(instance, "fmi3ActivateModelPartition");
}

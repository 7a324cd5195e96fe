/* squeal native FMU, the FMI 2.0 co-simulation entry points over the instance layer (instance.h).
 * build.py compiles this file for the FMI 2.0 FMU only (fmi3.c is the FMI 3.0 one). */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "instance.h"

#if SQ_FMI_VERSION != 2
#error "fmi2.c is the FMI 2.0 entry points: compile it with the FMI 2.0 squeal_fmu_vars.h"
#endif

#include "fmi2Functions.h"

static const char *const sq_fmi2_category[] = {"logStatusOK", "logStatusWarning", "logStatusDiscard",
                                               "logStatusError"};

static void sq_fmi2_log(void *p, int status, const char *message) {
    sq_instance *in = (sq_instance *)p;
    const fmi2CallbackFunctions *cb = (const fmi2CallbackFunctions *)in->env1;
    fmi2Status st = status == SQ_LOG_OK        ? fmi2OK
                    : status == SQ_LOG_WARNING ? fmi2Warning
                    : status == SQ_LOG_DISCARD ? fmi2Discard
                                               : fmi2Error;
    if (cb != NULL && cb->logger != NULL)
        cb->logger(cb->componentEnvironment, in->name, st, sq_fmi2_category[status], "%s", message);
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    (void)nCategories;
    (void)categories;
    if (c == NULL) return fmi2Error;
    ((sq_instance *)c)->logging_on = loggingOn != fmi2False;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn) {
    sq_instance *in;
    (void)fmuResourceLocation;
    (void)visible;
    if (functions == NULL || functions->logger == NULL) return NULL;
    if (fmuType != fmi2CoSimulation) {
        functions->logger(functions->componentEnvironment, instanceName, fmi2Error, "logStatusError", "%s",
                          "fmi2Instantiate: this FMU supports co-simulation only");
        return NULL;
    }
    if (fmuGUID == NULL || strcmp(fmuGUID, SQ_TOKEN) != 0) {
        functions->logger(functions->componentEnvironment, instanceName, fmi2Error, "logStatusError",
                          "fmi2Instantiate: the GUID '%s' does not match this FMU's '%s' (modelDescription.xml)",
                          fmuGUID ? fmuGUID : "(null)", SQ_TOKEN);
        return NULL;
    }
    in = sq_new_instance(instanceName);
    if (in == NULL) {
        functions->logger(functions->componentEnvironment, instanceName, fmi2Error, "logStatusError", "%s",
                          "fmi2Instantiate: out of memory");
        return NULL;
    }
    in->env1 = functions;
    in->log = sq_fmi2_log;
    in->logging_on = loggingOn != fmi2False;
    return in;
}

void fmi2FreeInstance(fmi2Component c) { sq_free_instance((sq_instance *)c); }

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    sq_instance *in = (sq_instance *)c;
    (void)toleranceDefined;
    (void)tolerance;
    (void)stopTimeDefined;
    (void)stopTime;
    if (in == NULL) return fmi2Error;
    if (in->phase != SQ_PHASE_INSTANTIATED) {
        sq_log(in, SQ_LOG_ERROR,
               "%s: fmi2SetupExperiment: only allowed in the instantiated state, before fmi2EnterInitializationMode",
               in->name);
        return fmi2Error;
    }
    in->time = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    sq_instance *in = (sq_instance *)c;
    if (in == NULL) return fmi2Error;
    if (in->phase != SQ_PHASE_INSTANTIATED) {
        sq_log(in, SQ_LOG_ERROR, "%s: fmi2EnterInitializationMode: only allowed once after instantiation", in->name);
        return fmi2Error;
    }
    in->phase = SQ_PHASE_INIT;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    sq_instance *in = (sq_instance *)c;
    double start;
    if (in == NULL) return fmi2Error;
    if (in->phase != SQ_PHASE_INIT) {
        sq_log(in, SQ_LOG_ERROR, "%s: fmi2ExitInitializationMode: not in initialization mode", in->name);
        return fmi2Error;
    }
    start = in->time;
    in->phase = SQ_PHASE_STEP;
    if (sq_initialise(in) != SQ_OK) {
        sq_log(in, SQ_LOG_ERROR, "%s: initialisation failed: %s", in->name, in->failure);
        return fmi2Error;
    }
    in->time = start;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) {
    sq_instance *in = (sq_instance *)c;
    if (in == NULL) return fmi2Error;
    in->phase = SQ_PHASE_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    sq_instance *in = (sq_instance *)c;
    if (in == NULL) return fmi2Error;
    sq_defaults(in);
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]) {
    sq_instance *in = (sq_instance *)c;
    size_t k;
    if (in == NULL) return fmi2Error;
    for (k = 0; k < nvr; k++) {
        int v = sq_gettable(in, vr[k], SQ_KIND_REAL, "fmi2GetReal");
        if (v < 0) return fmi2Error;
        value[k] = sq_get_real(in, v);
    }
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[]) {
    sq_instance *in = (sq_instance *)c;
    size_t k;
    if (in == NULL) return fmi2Error;
    for (k = 0; k < nvr; k++) {
        int v = sq_gettable(in, vr[k], SQ_KIND_INT, "fmi2GetInteger");
        if (v < 0) return fmi2Error;
        value[k] = (fmi2Integer)sq_get_int(in, v);
    }
    return fmi2OK;
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[]) {
    sq_instance *in = (sq_instance *)c;
    size_t k;
    if (in == NULL) return fmi2Error;
    for (k = 0; k < nvr; k++) {
        int v = sq_gettable(in, vr[k], SQ_KIND_BOOL, "fmi2GetBoolean");
        if (v < 0) return fmi2Error;
        value[k] = in->b[SQ_VARS[v].slot] ? fmi2True : fmi2False;
    }
    return fmi2OK;
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[]) {
    sq_instance *in = (sq_instance *)c;
    size_t k;
    if (in == NULL) return fmi2Error;
    for (k = 0; k < nvr; k++) {
        int v = sq_gettable(in, vr[k], SQ_KIND_STRING, "fmi2GetString");
        if (v < 0) return fmi2Error;
        value[k] = in->s[SQ_VARS[v].slot];
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[]) {
    sq_instance *in = (sq_instance *)c;
    size_t k;
    if (in == NULL) return fmi2Error;
    for (k = 0; k < nvr; k++)
        if (sq_settable(in, vr[k], SQ_KIND_REAL, "fmi2SetReal") < 0) return fmi2Error;
    for (k = 0; k < nvr; k++) {
        in->r[SQ_VARS[vr[k]].slot] = value[k];
        in->set[vr[k]] = 1;
    }
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[]) {
    sq_instance *in = (sq_instance *)c;
    size_t k;
    if (in == NULL) return fmi2Error;
    for (k = 0; k < nvr; k++)
        if (sq_settable(in, vr[k], SQ_KIND_INT, "fmi2SetInteger") < 0) return fmi2Error;
    for (k = 0; k < nvr; k++) {
        in->i[SQ_VARS[vr[k]].slot] = value[k];
        in->set[vr[k]] = 1;
    }
    return fmi2OK;
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[]) {
    sq_instance *in = (sq_instance *)c;
    size_t k;
    if (in == NULL) return fmi2Error;
    for (k = 0; k < nvr; k++)
        if (sq_settable(in, vr[k], SQ_KIND_BOOL, "fmi2SetBoolean") < 0) return fmi2Error;
    for (k = 0; k < nvr; k++) {
        in->b[SQ_VARS[vr[k]].slot] = value[k] != fmi2False;
        in->set[vr[k]] = 1;
    }
    return fmi2OK;
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[]) {
    sq_instance *in = (sq_instance *)c;
    size_t k;
    if (in == NULL) return fmi2Error;
    for (k = 0; k < nvr; k++)
        if (sq_settable(in, vr[k], SQ_KIND_STRING, "fmi2SetString") < 0) return fmi2Error;
    for (k = 0; k < nvr; k++) {
        char *copy = sq_strdup(value[k]);
        if (copy == NULL) return fmi2Error;
        free(in->s[SQ_VARS[vr[k]].slot]);
        in->s[SQ_VARS[vr[k]].slot] = copy;
        in->set[vr[k]] = 1;
    }
    return fmi2OK;
}

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    sq_instance *in = (sq_instance *)c;
    if (in == NULL || FMUstate == NULL) return fmi2Error;
    return sq_state_get(in, FMUstate, "fmi2GetFMUstate") == SQ_OK ? fmi2OK : fmi2Error;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate) {
    sq_instance *in = (sq_instance *)c;
    if (in == NULL) return fmi2Error;
    return sq_state_set(in, FMUstate, "fmi2SetFMUstate") == SQ_OK ? fmi2OK : fmi2Error;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate) {
    (void)c;
    sq_state_free(FMUstate);
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size) {
    (void)c;
    if (FMUstate == NULL || size == NULL) return fmi2Error;
    *size = ((const sq_state *)FMUstate)->size;
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size) {
    sq_instance *in = (sq_instance *)c;
    if (in == NULL) return fmi2Error;
    return sq_state_copy_out(in, FMUstate, (unsigned char *)serializedState, size, "fmi2SerializeFMUstate") == SQ_OK
               ? fmi2OK
               : fmi2Error;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate) {
    sq_instance *in = (sq_instance *)c;
    if (in == NULL || FMUstate == NULL) return fmi2Error;
    return sq_state_from_bytes(in, (const unsigned char *)serializedState, size, FMUstate,
                               "fmi2DeSerializeFMUstate") == SQ_OK
               ? fmi2OK
               : fmi2Error;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                        const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[]) {
    sq_instance *in = (sq_instance *)c;
    (void)vUnknown_ref, (void)nUnknown, (void)vKnown_ref, (void)nKnown, (void)dvKnown, (void)dvUnknown;
    if (in != NULL) sq_log(in, SQ_LOG_ERROR, "%s: fmi2GetDirectionalDerivative is not provided", in->name);
    return fmi2Error;
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[]) {
    sq_instance *in = (sq_instance *)c;
    (void)vr, (void)nvr, (void)order, (void)value;
    if (in != NULL)
        sq_log(in, SQ_LOG_ERROR, "%s: fmi2SetRealInputDerivatives: the FMU does not interpolate inputs", in->name);
    return fmi2Error;
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[]) {
    sq_instance *in = (sq_instance *)c;
    (void)vr, (void)nvr, (void)order, (void)value;
    if (in != NULL)
        sq_log(in, SQ_LOG_ERROR, "%s: fmi2GetRealOutputDerivatives: output derivatives are not provided", in->name);
    return fmi2Error;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    sq_instance *in = (sq_instance *)c;
    int rc;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (in == NULL) return fmi2Error;
    if (in->phase != SQ_PHASE_STEP) {
        sq_log(in, SQ_LOG_ERROR, "%s: fmi2DoStep: the instance is not in step mode (call fmi2ExitInitializationMode)",
               in->name);
        return fmi2Error;
    }
    rc = sq_step(in, currentCommunicationPoint, communicationStepSize);
    if (rc == SQ_OK) return fmi2OK;
    if (in->failure[0] || !in->initialised || rc == SQ_ENOMEM || rc == SQ_ECALL) {
        sq_log(in, SQ_LOG_ERROR, "%s: doStep at t = %g s failed: %s", in->name, currentCommunicationPoint, in->msg);
        return fmi2Error;
    }
    sq_log(in, SQ_LOG_DISCARD, "%s: doStep at t = %g s failed: %s", in->name, currentCommunicationPoint, in->msg);
    return fmi2Discard;
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    sq_instance *in = (sq_instance *)c;
    if (in != NULL) sq_log(in, SQ_LOG_ERROR, "%s: fmi2CancelStep: doStep never runs asynchronously", in->name);
    return fmi2Error;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    (void)c, (void)s;
    if (value != NULL) *value = fmi2OK;
    return s == fmi2DoStepStatus ? fmi2OK : fmi2Discard;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    sq_instance *in = (sq_instance *)c;
    if (in == NULL || value == NULL || s != fmi2LastSuccessfulTime) return fmi2Discard;
    *value = in->time;
    return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    (void)c, (void)s, (void)value;
    return fmi2Discard;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    (void)c;
    if (value == NULL || s != fmi2Terminated) return fmi2Discard;
    *value = fmi2False; /* a discarded step never ends the simulation: the master may continue */
    return fmi2OK;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    (void)c, (void)s, (void)value;
    return fmi2Discard;
}

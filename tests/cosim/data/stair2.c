/* Test-only FMI 2.0 FMU "stair" (Co-Simulation and Model Exchange): see stair_model.h. */
#include "stair_model.h" /* first: it sets _POSIX_C_SOURCE */

#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

#define GUID "{0c5b8a39-2f7e-4c61-9d3a-5e8f1b2c7a40}"

typedef struct {
    Stair s;
    fmi2Type type;
    fmi2CallbackFunctions cb;
} Model;

static fmi2Status error(Model *m, const char *message) {
    if (m && m->cb.logger)
        m->cb.logger(m->cb.componentEnvironment, "stair", fmi2Error, "logStatusError",
                     message);
    return fmi2Error;
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n,
                               const fmi2String categories[]) {
    (void)c; (void)on; (void)n; (void)categories;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid,
                              fmi2String location, const fmi2CallbackFunctions *cb,
                              fmi2Boolean visible, fmi2Boolean logging) {
    Model *m;
    (void)name; (void)location; (void)visible; (void)logging;
    if (cb == NULL || guid == NULL || strcmp(guid, GUID) != 0) return NULL;
    m = (Model *)calloc(1, sizeof(Model));
    if (m == NULL) return NULL;
    m->cb = *cb;
    m->type = type;
    stair_defaults(&m->s);
    return m;
}

void fmi2FreeInstance(fmi2Component c) { free(c); }

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean td, fmi2Real tol, fmi2Real start,
                               fmi2Boolean sd, fmi2Real stop) {
    (void)td; (void)tol; (void)sd; (void)stop;
    ((Model *)c)->s.time = start;
    ((Model *)c)->s.next_event = floor(start) + 1.0;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    stair_exit_initialization(&((Model *)c)->s);
    return fmi2OK;
}
fmi2Status fmi2Terminate(fmi2Component c) { (void)c; return fmi2OK; }
fmi2Status fmi2Reset(fmi2Component c) { stair_defaults(&((Model *)c)->s); return fmi2OK; }

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]) {
    size_t i;
    for (i = 0; i < n; i++)
        if (!stair_get(&((Model *)c)->s, vr[i], &v[i]))
            return error((Model *)c, "fmi2GetReal: unknown value reference");
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                       const fmi2Real v[]) {
    size_t i;
    for (i = 0; i < n; i++)
        if (!stair_set(&((Model *)c)->s, vr[i], v[i]))
            return error((Model *)c, "fmi2SetReal: variable not settable");
    return fmi2OK;
}

#define NO_VARIABLES(name, type)                                                         \
    fmi2Status name(fmi2Component c, const fmi2ValueReference vr[], size_t n, type v[]) { \
        (void)vr; (void)v;                                                               \
        return n ? error((Model *)c, #name ": no such variables") : fmi2OK;              \
    }
NO_VARIABLES(fmi2GetInteger, fmi2Integer)
NO_VARIABLES(fmi2GetBoolean, fmi2Boolean)
NO_VARIABLES(fmi2GetString, fmi2String)
NO_VARIABLES(fmi2SetInteger, const fmi2Integer)
NO_VARIABLES(fmi2SetBoolean, const fmi2Boolean)
NO_VARIABLES(fmi2SetString, const fmi2String)

#define UNSUPPORTED(name, ...) \
    fmi2Status name(__VA_ARGS__) { return error((Model *)c, #name ": not supported"); }
UNSUPPORTED(fmi2GetFMUstate, fmi2Component c, fmi2FMUstate *s)
UNSUPPORTED(fmi2SetFMUstate, fmi2Component c, fmi2FMUstate s)
UNSUPPORTED(fmi2FreeFMUstate, fmi2Component c, fmi2FMUstate *s)
UNSUPPORTED(fmi2SerializedFMUstateSize, fmi2Component c, fmi2FMUstate s, size_t *n)
UNSUPPORTED(fmi2SerializeFMUstate, fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n)
UNSUPPORTED(fmi2DeSerializeFMUstate, fmi2Component c, const fmi2Byte b[], size_t n,
            fmi2FMUstate *s)
UNSUPPORTED(fmi2GetDirectionalDerivative, fmi2Component c, const fmi2ValueReference u[],
            size_t nu, const fmi2ValueReference k[], size_t nk, const fmi2Real dk[],
            fmi2Real du[])
UNSUPPORTED(fmi2SetRealInputDerivatives, fmi2Component c, const fmi2ValueReference vr[],
            size_t n, const fmi2Integer o[], const fmi2Real v[])
UNSUPPORTED(fmi2GetRealOutputDerivatives, fmi2Component c, const fmi2ValueReference vr[],
            size_t n, const fmi2Integer o[], fmi2Real v[])
UNSUPPORTED(fmi2CancelStep, fmi2Component c)
UNSUPPORTED(fmi2GetStatus, fmi2Component c, const fmi2StatusKind k, fmi2Status *v)
UNSUPPORTED(fmi2GetIntegerStatus, fmi2Component c, const fmi2StatusKind k, fmi2Integer *v)
UNSUPPORTED(fmi2GetStringStatus, fmi2Component c, const fmi2StatusKind k, fmi2String *v)

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind k, fmi2Real *v) {
    if (k != fmi2LastSuccessfulTime) return error((Model *)c, "fmi2GetRealStatus: no such kind");
    *v = ((Model *)c)->s.time;
    return fmi2OK;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind k, fmi2Boolean *v) {
    if (k != fmi2Terminated) return error((Model *)c, "fmi2GetBooleanStatus: no such kind");
    *v = ((Model *)c)->s.terminated ? fmi2True : fmi2False;
    return fmi2OK;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean no_prior_state) {
    Model *m = (Model *)c;
    (void)no_prior_state;
    if (m->s.terminated) return error(m, "fmi2DoStep: the simulation was terminated");
    return stair_do_step(&m->s, t, h) ? fmi2Discard : fmi2OK;
}

fmi2Status fmi2EnterEventMode(fmi2Component c) { (void)c; return fmi2OK; }

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *info) {
    Model *m = (Model *)c;
    stair_event(&m->s);
    info->newDiscreteStatesNeeded = fmi2False;
    info->terminateSimulation = m->s.terminated ? fmi2True : fmi2False;
    info->nominalsOfContinuousStatesChanged = fmi2False;
    info->valuesOfContinuousStatesChanged = fmi2False;
    info->nextEventTimeDefined = fmi2True;
    info->nextEventTime = m->s.next_event;
    return fmi2OK;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) { (void)c; return fmi2OK; }

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean s, fmi2Boolean *enter,
                                       fmi2Boolean *terminate) {
    (void)c; (void)s;
    *enter = fmi2False;
    *terminate = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real t) { ((Model *)c)->s.time = t; return fmi2OK; }

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t n) {
    if (n != 1) return error((Model *)c, "fmi2SetContinuousStates: expected 1 state");
    ((Model *)c)->s.x = x[0];
    return fmi2OK;
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real dx[], size_t n) {
    if (n != 1) return error((Model *)c, "fmi2GetDerivatives: expected 1 state");
    dx[0] = ((Model *)c)->s.u;
    return fmi2OK;
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real z[], size_t n) {
    (void)z;
    return n ? error((Model *)c, "fmi2GetEventIndicators: there are none") : fmi2OK;
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t n) {
    if (n != 1) return error((Model *)c, "fmi2GetContinuousStates: expected 1 state");
    x[0] = ((Model *)c)->s.x;
    return fmi2OK;
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x[], size_t n) {
    size_t i;
    (void)c;
    for (i = 0; i < n; i++) x[i] = 1.0;
    return fmi2OK;
}

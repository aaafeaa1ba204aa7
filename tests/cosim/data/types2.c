/* Test-only FMI 2.0 FMU "types" (Co-Simulation and Model Exchange): see types_model.h. */
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

#define ENUM_CALL_TYPE T_I32 /* fmi2SetInteger / fmi2GetInteger */
#include "types_model.h"

#define GUID "{9e8d7c6b-5a4f-4e3d-8c2b-1a0f9e8d7c6b}"

static const Var VARS[] = {
    /* vr, type, causality, discrete, size, offset, source, factor */
    {1, T_REAL, C_INPUT, 0, 1, 0, 0, 0},    {2, T_REAL, C_INPUT, 1, 1, 1, 0, 0},
    {3, T_I32, C_INPUT, 1, 1, 2, 0, 0},     {4, T_BOOL, C_INPUT, 1, 1, 3, 0, 0},
    {5, T_ENUM, C_INPUT, 1, 1, 4, 0, 0},    {6, T_STRING, C_INPUT, 1, 1, 0, 0, 0},
    {101, T_REAL, C_OUTPUT, 0, 1, 0, 1, 1}, {102, T_REAL, C_OUTPUT, 1, 1, 0, 2, 1},
    {103, T_I32, C_OUTPUT, 1, 1, 0, 3, 1},  {104, T_BOOL, C_OUTPUT, 1, 1, 0, 4, 1},
    {105, T_ENUM, C_OUTPUT, 1, 1, 0, 5, 1}, {106, T_STRING, C_OUTPUT, 1, 1, 0, 0, 0},
    {120, T_REAL, C_OUTPUT, 0, 1, 0, 0, 1}, {121, T_REAL, C_LOCAL, 0, 1, 0, 1, 1},
    {130, T_STRING, C_PARAMETER, 0, 1, 0, 0, 0},
};
#define N_VARS ((int)(sizeof VARS / sizeof VARS[0]))

static const Var *find_var(unsigned vr) {
    int i;
    for (i = 0; i < N_VARS; i++)
        if (VARS[i].vr == vr) return &VARS[i];
    return NULL;
}

static double *real_input(Model *m) { return &m->values[0]; }

typedef struct {
    Model m;
    fmi2CallbackFunctions cb;
} Instance;

static fmi2Status fail(fmi2Component c, const char *call) {
    Instance *inst = (Instance *)c;
    char text[2 * MAX_TEXT];
    snprintf(text, sizeof text, "%s: %s", call, inst->m.message);
    if (inst->cb.logger)
        inst->cb.logger(inst->cb.componentEnvironment, "types", fmi2Error, "logStatusError",
                        "%s", text);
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
    Instance *inst;
    (void)name; (void)location; (void)visible; (void)logging;
    if (cb == NULL || guid == NULL || strcmp(guid, GUID) != 0) return NULL;
    inst = (Instance *)calloc(1, sizeof(Instance));
    if (inst == NULL) return NULL;
    inst->cb = *cb;
    model_defaults(&inst->m, VARS, N_VARS);
    inst->m.me = type == fmi2ModelExchange;
    return inst;
}

void fmi2FreeInstance(fmi2Component c) { free(c); }

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean td, fmi2Real tol, fmi2Real start,
                               fmi2Boolean sd, fmi2Real stop) {
    (void)td; (void)tol; (void)sd; (void)stop;
    ((Instance *)c)->m.time = start;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    ((Instance *)c)->m.mode = MODE_INIT;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    Model *m = &((Instance *)c)->m;
    m->mode = m->me ? MODE_EVENT : MODE_STEP;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) { (void)c; return fmi2OK; }

fmi2Status fmi2Reset(fmi2Component c) {
    int me = ((Instance *)c)->m.me;
    model_defaults(&((Instance *)c)->m, VARS, N_VARS);
    ((Instance *)c)->m.me = me;
    return fmi2OK;
}

#define NUMBER_CALLS(NAME, CTYPE, TYPE)                                                 \
    fmi2Status fmi2Set##NAME(fmi2Component c, const fmi2ValueReference vr[], size_t n,  \
                             const CTYPE v[]) {                                         \
        Model *m = &((Instance *)c)->m;                                                 \
        size_t i;                                                                       \
        for (i = 0; i < n; i++) {                                                       \
            const Var *var = find_var(vr[i]);                                           \
            if (!may_set(m, var, TYPE)) return fail(c, "fmi2Set" #NAME);                \
            m->values[var->offset] = (double)v[i];                                      \
        }                                                                               \
        return fmi2OK;                                                                  \
    }                                                                                   \
    fmi2Status fmi2Get##NAME(fmi2Component c, const fmi2ValueReference vr[], size_t n,  \
                             CTYPE v[]) {                                               \
        Model *m = &((Instance *)c)->m;                                                 \
        size_t i;                                                                       \
        for (i = 0; i < n; i++) {                                                       \
            const Var *var = find_var(vr[i]);                                           \
            if (!may_get(m, var, TYPE)) return fail(c, "fmi2Get" #NAME);                \
            v[i] = (CTYPE)value_of(m, var, 0);                                          \
        }                                                                               \
        return fmi2OK;                                                                  \
    }

NUMBER_CALLS(Real, fmi2Real, T_REAL)
NUMBER_CALLS(Integer, fmi2Integer, T_I32)
NUMBER_CALLS(Boolean, fmi2Boolean, T_BOOL)

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                         const fmi2String v[]) {
    Model *m = &((Instance *)c)->m;
    size_t i;
    for (i = 0; i < n; i++) {
        const Var *var = find_var(vr[i]);
        if (!may_set(m, var, T_STRING)) return fail(c, "fmi2SetString");
        strncpy(var->vr == 130 ? m->label : m->string_in, v[i] ? v[i] : "", MAX_TEXT - 1);
    }
    return fmi2OK;
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                         fmi2String v[]) {
    Model *m = &((Instance *)c)->m;
    size_t i;
    for (i = 0; i < n; i++) {
        const Var *var = find_var(vr[i]);
        if (!may_get(m, var, T_STRING)) return fail(c, "fmi2GetString");
        /* string_out: string_in once it is set, else the label */
        v[i] = var->vr == 6 || m->string_in[0] ? m->string_in : m->label;
    }
    return fmi2OK;
}

#define UNSUPPORTED(name, ...) \
    fmi2Status name(__VA_ARGS__) { (void)c; return fmi2Error; }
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
UNSUPPORTED(fmi2GetRealStatus, fmi2Component c, const fmi2StatusKind k, fmi2Real *v)
UNSUPPORTED(fmi2GetBooleanStatus, fmi2Component c, const fmi2StatusKind k, fmi2Boolean *v)

/* FMU states: copies of the model */
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *state) {
    Model *copy = (Model *)malloc(sizeof(Model));
    if (copy == NULL) return fmi2Error;
    *copy = ((Instance *)c)->m;
    *state = copy;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate state) {
    ((Instance *)c)->m = *(Model *)state;
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *state) {
    (void)c;
    free(*state);
    *state = NULL;
    return fmi2OK;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean no_prior_state) {
    Model *m = &((Instance *)c)->m;
    (void)no_prior_state;
    m->time = t;
    model_step(m, h);
    return fmi2OK;
}

fmi2Status fmi2EnterEventMode(fmi2Component c) {
    ((Instance *)c)->m.mode = MODE_EVENT;
    return fmi2OK;
}

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *info) {
    (void)c;
    info->newDiscreteStatesNeeded = fmi2False;
    info->terminateSimulation = fmi2False;
    info->nominalsOfContinuousStatesChanged = fmi2False;
    info->valuesOfContinuousStatesChanged = fmi2False;
    info->nextEventTimeDefined = fmi2False;
    info->nextEventTime = 0.0;
    return fmi2OK;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) {
    ((Instance *)c)->m.mode = MODE_CONTINUOUS;
    return fmi2OK;
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean s, fmi2Boolean *enter,
                                       fmi2Boolean *terminate) {
    (void)c; (void)s;
    *enter = fmi2False;
    *terminate = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real t) {
    ((Instance *)c)->m.time = t;
    return fmi2OK;
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t n) {
    if (n != 1) return fmi2Error;
    ((Instance *)c)->m.x = x[0];
    return fmi2OK;
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real dx[], size_t n) {
    if (n != 1) return fmi2Error;
    dx[0] = *real_input(&((Instance *)c)->m);
    return fmi2OK;
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real z[], size_t n) {
    (void)c; (void)z;
    return n ? fmi2Error : fmi2OK;
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t n) {
    if (n != 1) return fmi2Error;
    x[0] = ((Instance *)c)->m.x;
    return fmi2OK;
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x[], size_t n) {
    size_t i;
    (void)c;
    for (i = 0; i < n; i++) x[i] = 1.0;
    return fmi2OK;
}

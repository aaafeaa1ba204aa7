/*
 * Test-only FMI 3.0 FMU "types" (Co-Simulation and Model Exchange): see types_model.h.
 * It declares its entry points itself (as stair3.c does); the ones a plant never calls
 * exist and return fmi3Error.
 */
#include <stdlib.h>
#include <string.h>

#include "fmi3FunctionTypes.h"

#define ENUM_CALL_TYPE T_I64
#include "types_model.h"

#if defined(_WIN32)
#define EXPORT __declspec(dllexport)
#else
#define EXPORT __attribute__((visibility("default")))
#endif

#define TOKEN "{4b1d7c2e-8f3a-4e6b-9c5d-1a2b3c4d5e6f}"

static const Var VARS[] = {
    /* vr, type, causality, discrete, size, offset, source, factor */
    {1, T_REAL, C_INPUT, 0, 1, 0, 0, 0},   {2, T_REAL, C_INPUT, 1, 1, 1, 0, 0},
    {3, T_F32, C_INPUT, 0, 1, 2, 0, 0},    {4, T_I8, C_INPUT, 1, 1, 3, 0, 0},
    {5, T_U8, C_INPUT, 1, 1, 4, 0, 0},     {6, T_I16, C_INPUT, 1, 1, 5, 0, 0},
    {7, T_U16, C_INPUT, 1, 1, 6, 0, 0},    {8, T_I32, C_INPUT, 1, 1, 7, 0, 0},
    {9, T_U32, C_INPUT, 1, 1, 8, 0, 0},    {10, T_I64, C_INPUT, 1, 1, 9, 0, 0},
    {11, T_U64, C_INPUT, 1, 1, 10, 0, 0},  {12, T_BOOL, C_INPUT, 1, 1, 11, 0, 0},
    {13, T_ENUM, C_INPUT, 1, 1, 12, 0, 0}, {14, T_REAL, C_INPUT, 0, 3, 13, 0, 0},
    {15, T_STRING, C_INPUT, 1, 1, 0, 0, 0}, {16, T_BINARY, C_INPUT, 1, 1, 0, 0, 0},
    {101, T_REAL, C_OUTPUT, 0, 1, 0, 1, 1}, {102, T_REAL, C_OUTPUT, 1, 1, 0, 2, 1},
    {103, T_F32, C_OUTPUT, 0, 1, 0, 3, 1},  {104, T_I8, C_OUTPUT, 1, 1, 0, 4, 1},
    {105, T_U8, C_OUTPUT, 1, 1, 0, 5, 1},   {106, T_I16, C_OUTPUT, 1, 1, 0, 6, 1},
    {107, T_U16, C_OUTPUT, 1, 1, 0, 7, 1},  {108, T_I32, C_OUTPUT, 1, 1, 0, 8, 1},
    {109, T_U32, C_OUTPUT, 1, 1, 0, 9, 1},  {110, T_I64, C_OUTPUT, 1, 1, 0, 10, 1},
    {111, T_U64, C_OUTPUT, 1, 1, 0, 11, 1}, {112, T_BOOL, C_OUTPUT, 1, 1, 0, 12, 1},
    {113, T_ENUM, C_OUTPUT, 1, 1, 0, 13, 1}, {114, T_REAL, C_OUTPUT, 0, 3, 0, 14, 2},
    {115, T_STRING, C_OUTPUT, 1, 1, 0, 0, 0}, {116, T_BINARY, C_OUTPUT, 1, 1, 0, 0, 0},
    {120, T_REAL, C_OUTPUT, 0, 1, 0, 0, 1}, {121, T_REAL, C_LOCAL, 0, 1, 0, 1, 1},
    {130, T_STRING, C_PARAMETER, 0, 1, 0, 0, 0}, {131, T_U64, C_STRUCTURAL, 0, 1, N_AT, 0, 0},
};
#define N_VARS ((int)(sizeof VARS / sizeof VARS[0]))

static const Var *find_var(unsigned vr) {
    int i;
    for (i = 0; i < N_VARS; i++)
        if (VARS[i].vr == vr) return &VARS[i];
    return NULL;
}

typedef struct {
    Model m;
    fmi3InstanceEnvironment env;
    fmi3LogMessageCallback logger;
} Instance;

static double *real_input(Model *m) { return &m->values[0]; }

static fmi3Status fail(fmi3Instance c, const char *call) {
    Instance *inst = (Instance *)c;
    char text[2 * MAX_TEXT];
    snprintf(text, sizeof text, "%s: %s", call, inst->m.message);
    if (inst->logger) inst->logger(inst->env, fmi3Error, "logStatusError", text);
    return fmi3Error;
}

EXPORT const char *fmi3GetVersion(void) { return "3.0"; }

EXPORT fmi3Status fmi3SetDebugLogging(fmi3Instance c, fmi3Boolean on, size_t n,
                                      const fmi3String categories[]) {
    (void)c; (void)on; (void)n; (void)categories;
    return fmi3OK;
}

static Instance *make(fmi3String token, fmi3InstanceEnvironment env,
                      fmi3LogMessageCallback logger, int me) {
    Instance *inst;
    if (token == NULL || strcmp(token, TOKEN) != 0) return NULL;
    inst = (Instance *)calloc(1, sizeof(Instance));
    if (inst == NULL) return NULL;
    model_defaults(&inst->m, VARS, N_VARS);
    inst->m.me = me;
    inst->env = env;
    inst->logger = logger;
    return inst;
}

EXPORT fmi3Instance fmi3InstantiateModelExchange(fmi3String name, fmi3String token,
                                                 fmi3String resources, fmi3Boolean visible,
                                                 fmi3Boolean logging,
                                                 fmi3InstanceEnvironment env,
                                                 fmi3LogMessageCallback logger) {
    (void)name; (void)resources; (void)visible; (void)logging;
    return make(token, env, logger, 1);
}

EXPORT fmi3Instance fmi3InstantiateCoSimulation(
    fmi3String name, fmi3String token, fmi3String resources, fmi3Boolean visible,
    fmi3Boolean logging, fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
    const fmi3ValueReference required[], size_t nRequired, fmi3InstanceEnvironment env,
    fmi3LogMessageCallback logger, fmi3IntermediateUpdateCallback update) {
    (void)name; (void)resources; (void)visible; (void)logging; (void)earlyReturnAllowed;
    (void)required; (void)update;
    if (eventModeUsed || nRequired) return NULL;
    return make(token, env, logger, 0);
}

EXPORT void fmi3FreeInstance(fmi3Instance c) { free(c); }

EXPORT fmi3Status fmi3EnterInitializationMode(fmi3Instance c, fmi3Boolean td, fmi3Float64 tol,
                                              fmi3Float64 start, fmi3Boolean sd,
                                              fmi3Float64 stop) {
    (void)td; (void)tol; (void)sd; (void)stop;
    ((Instance *)c)->m.time = start;
    ((Instance *)c)->m.mode = MODE_INIT;
    return fmi3OK;
}

EXPORT fmi3Status fmi3ExitInitializationMode(fmi3Instance c) {
    Model *m = &((Instance *)c)->m;
    m->mode = m->me ? MODE_EVENT : MODE_STEP;
    return fmi3OK;
}

EXPORT fmi3Status fmi3EnterConfigurationMode(fmi3Instance c) {
    Model *m = &((Instance *)c)->m;
    if (m->mode != MODE_INSTANTIATED) return fmi3Error;
    m->mode = MODE_CONFIG;
    return fmi3OK;
}

EXPORT fmi3Status fmi3ExitConfigurationMode(fmi3Instance c) {
    Model *m = &((Instance *)c)->m;
    if (m->mode != MODE_CONFIG) return fmi3Error;
    if (m->values[N_AT] < 1 || m->values[N_AT] > 40) { /* the arrays stay below N_AT */
        strcpy(m->message, "n must be between 1 and 40");
        return fail(c, "fmi3ExitConfigurationMode");
    }
    m->mode = MODE_INSTANTIATED;
    return fmi3OK;
}

EXPORT fmi3Status fmi3EnterEventMode(fmi3Instance c) {
    ((Instance *)c)->m.mode = MODE_EVENT;
    return fmi3OK;
}

EXPORT fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance c) {
    ((Instance *)c)->m.mode = MODE_CONTINUOUS;
    return fmi3OK;
}

EXPORT fmi3Status fmi3Terminate(fmi3Instance c) { (void)c; return fmi3OK; }

EXPORT fmi3Status fmi3Reset(fmi3Instance c) {
    int me = ((Instance *)c)->m.me;
    model_defaults(&((Instance *)c)->m, VARS, N_VARS);
    ((Instance *)c)->m.me = me;
    return fmi3OK;
}

#define NUMBER_CALLS(NAME, CTYPE, TYPE)                                                  \
    EXPORT fmi3Status fmi3Set##NAME(fmi3Instance c, const fmi3ValueReference vr[],      \
                                    size_t n, const CTYPE v[], size_t nv) {             \
        Model *m = &((Instance *)c)->m;                                                 \
        size_t i, j = 0;                                                                \
        int k;                                                                          \
        for (i = 0; i < n; i++) {                                                       \
            const Var *var = find_var(vr[i]);                                           \
            if (!may_set(m, var, TYPE)) return fail(c, "fmi3Set" #NAME);                \
            if (j + (size_t)size_of(m, var) > nv) {                                     \
                strcpy(m->message, "too few values");                                   \
                return fail(c, "fmi3Set" #NAME);                                        \
            }                                                                           \
            for (k = 0; k < size_of(m, var); k++)                                       \
                m->values[var->offset + k] = (double)v[j++];                            \
        }                                                                               \
        if (j != nv) {                                                                  \
            strcpy(m->message, "too many values");                                      \
            return fail(c, "fmi3Set" #NAME);                                            \
        }                                                                               \
        return fmi3OK;                                                                  \
    }                                                                                   \
    EXPORT fmi3Status fmi3Get##NAME(fmi3Instance c, const fmi3ValueReference vr[],      \
                                    size_t n, CTYPE v[], size_t nv) {                   \
        Model *m = &((Instance *)c)->m;                                                 \
        size_t i, j = 0;                                                                \
        int k;                                                                          \
        for (i = 0; i < n; i++) {                                                       \
            const Var *var = find_var(vr[i]);                                           \
            if (!may_get(m, var, TYPE)) return fail(c, "fmi3Get" #NAME);                \
            if (j + (size_t)size_of(m, var) > nv) {                                     \
                strcpy(m->message, "too few values");                                   \
                return fail(c, "fmi3Get" #NAME);                                        \
            }                                                                           \
            for (k = 0; k < size_of(m, var); k++) v[j++] = (CTYPE)value_of(m, var, k);  \
        }                                                                               \
        return fmi3OK;                                                                  \
    }

NUMBER_CALLS(Float64, fmi3Float64, T_REAL)
NUMBER_CALLS(Float32, fmi3Float32, T_F32)
NUMBER_CALLS(Int8, fmi3Int8, T_I8)
NUMBER_CALLS(UInt8, fmi3UInt8, T_U8)
NUMBER_CALLS(Int16, fmi3Int16, T_I16)
NUMBER_CALLS(UInt16, fmi3UInt16, T_U16)
NUMBER_CALLS(Int32, fmi3Int32, T_I32)
NUMBER_CALLS(UInt32, fmi3UInt32, T_U32)
NUMBER_CALLS(Int64, fmi3Int64, T_I64)
NUMBER_CALLS(UInt64, fmi3UInt64, T_U64)
NUMBER_CALLS(Boolean, fmi3Boolean, T_BOOL)

EXPORT fmi3Status fmi3SetString(fmi3Instance c, const fmi3ValueReference vr[], size_t n,
                                const fmi3String v[], size_t nv) {
    Model *m = &((Instance *)c)->m;
    size_t i;
    if (nv != n) return fail(c, "fmi3SetString");
    for (i = 0; i < n; i++) {
        const Var *var = find_var(vr[i]);
        if (!may_set(m, var, T_STRING)) return fail(c, "fmi3SetString");
        strncpy(var->vr == 130 ? m->label : m->string_in, v[i] ? v[i] : "", MAX_TEXT - 1);
    }
    return fmi3OK;
}

EXPORT fmi3Status fmi3GetString(fmi3Instance c, const fmi3ValueReference vr[], size_t n,
                                fmi3String v[], size_t nv) {
    Model *m = &((Instance *)c)->m;
    size_t i;
    if (nv != n) return fail(c, "fmi3GetString");
    for (i = 0; i < n; i++) {
        const Var *var = find_var(vr[i]);
        if (!may_get(m, var, T_STRING)) return fail(c, "fmi3GetString");
        /* string_out: string_in once it is set, else the label */
        v[i] = var->vr == 15 || m->string_in[0] ? m->string_in : m->label;
    }
    return fmi3OK;
}

/* binary_out echoes binary_in */
EXPORT fmi3Status fmi3SetBinary(fmi3Instance c, const fmi3ValueReference vr[], size_t n,
                                const size_t sizes[], const fmi3Binary v[], size_t nv) {
    Model *m = &((Instance *)c)->m;
    size_t i;
    if (nv != n) return fail(c, "fmi3SetBinary");
    for (i = 0; i < n; i++) {
        const Var *var = find_var(vr[i]);
        if (!may_set(m, var, T_BINARY)) return fail(c, "fmi3SetBinary");
        if (sizes[i] > MAX_TEXT) {
            strcpy(m->message, "too long");
            return fail(c, "fmi3SetBinary");
        }
        memcpy(m->binary, v[i], sizes[i]);
        m->binary_size = sizes[i];
    }
    return fmi3OK;
}

EXPORT fmi3Status fmi3GetBinary(fmi3Instance c, const fmi3ValueReference vr[], size_t n,
                                size_t sizes[], fmi3Binary v[], size_t nv) {
    Model *m = &((Instance *)c)->m;
    size_t i;
    if (nv != n) return fail(c, "fmi3GetBinary");
    for (i = 0; i < n; i++) {
        const Var *var = find_var(vr[i]);
        if (!may_get(m, var, T_BINARY)) return fail(c, "fmi3GetBinary");
        v[i] = m->binary;
        sizes[i] = m->binary_size;
    }
    return fmi3OK;
}

/* FMU states: copies of the model */
EXPORT fmi3Status fmi3GetFMUState(fmi3Instance c, fmi3FMUState *state) {
    Model *copy = (Model *)malloc(sizeof(Model));
    if (copy == NULL) return fmi3Error;
    *copy = ((Instance *)c)->m;
    *state = copy;
    return fmi3OK;
}

EXPORT fmi3Status fmi3SetFMUState(fmi3Instance c, fmi3FMUState state) {
    ((Instance *)c)->m = *(Model *)state;
    return fmi3OK;
}

EXPORT fmi3Status fmi3FreeFMUState(fmi3Instance c, fmi3FMUState *state) {
    (void)c;
    free(*state);
    *state = NULL;
    return fmi3OK;
}

EXPORT fmi3Status fmi3DoStep(fmi3Instance c, fmi3Float64 t, fmi3Float64 h,
                             fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                             fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminate,
                             fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime) {
    Model *m = &((Instance *)c)->m;
    (void)noSetFMUStatePriorToCurrentPoint;
    m->time = t;
    model_step(m, h);
    *eventHandlingNeeded = fmi3False;
    *terminate = fmi3False;
    *earlyReturn = fmi3False;
    *lastSuccessfulTime = m->time;
    return fmi3OK;
}

EXPORT fmi3Status fmi3UpdateDiscreteStates(fmi3Instance c, fmi3Boolean *needed,
                                           fmi3Boolean *terminate,
                                           fmi3Boolean *nominalsChanged,
                                           fmi3Boolean *valuesChanged,
                                           fmi3Boolean *nextDefined, fmi3Float64 *next) {
    (void)c;
    *needed = fmi3False;
    *terminate = fmi3False;
    *nominalsChanged = fmi3False;
    *valuesChanged = fmi3False;
    *nextDefined = fmi3False;
    *next = 0.0;
    return fmi3OK;
}

EXPORT fmi3Status fmi3CompletedIntegratorStep(fmi3Instance c, fmi3Boolean noPrior,
                                              fmi3Boolean *enter, fmi3Boolean *terminate) {
    (void)c; (void)noPrior;
    *enter = fmi3False;
    *terminate = fmi3False;
    return fmi3OK;
}

EXPORT fmi3Status fmi3SetTime(fmi3Instance c, fmi3Float64 t) {
    ((Instance *)c)->m.time = t;
    return fmi3OK;
}

EXPORT fmi3Status fmi3SetContinuousStates(fmi3Instance c, const fmi3Float64 x[], size_t n) {
    if (n != 1) return fmi3Error;
    ((Instance *)c)->m.x = x[0];
    return fmi3OK;
}

EXPORT fmi3Status fmi3GetContinuousStates(fmi3Instance c, fmi3Float64 x[], size_t n) {
    if (n != 1) return fmi3Error;
    x[0] = ((Instance *)c)->m.x;
    return fmi3OK;
}

EXPORT fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance c, fmi3Float64 dx[],
                                                    size_t n) {
    if (n != 1) return fmi3Error;
    dx[0] = *real_input(&((Instance *)c)->m);
    return fmi3OK;
}

EXPORT fmi3Status fmi3GetEventIndicators(fmi3Instance c, fmi3Float64 z[], size_t n) {
    (void)c; (void)z;
    return n ? fmi3Error : fmi3OK;
}

EXPORT fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance c, fmi3Float64 x[],
                                                    size_t n) {
    size_t i;
    (void)c;
    for (i = 0; i < n; i++) x[i] = 1.0;
    return fmi3OK;
}

EXPORT fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance c, size_t *n) {
    (void)c;
    *n = 0;
    return fmi3OK;
}

EXPORT fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance c, size_t *n) {
    (void)c;
    *n = 1;
    return fmi3OK;
}

/* every other entry point: present, and an error when called */
#define NOT_PROVIDED(name) EXPORT int name(void) { return (int)fmi3Error; }
NOT_PROVIDED(fmi3InstantiateScheduledExecution)
NOT_PROVIDED(fmi3ActivateModelPartition)
NOT_PROVIDED(fmi3EnterStepMode)
NOT_PROVIDED(fmi3EvaluateDiscreteStates)
NOT_PROVIDED(fmi3SerializedFMUStateSize)
NOT_PROVIDED(fmi3SerializeFMUState)
NOT_PROVIDED(fmi3DeserializeFMUState)
NOT_PROVIDED(fmi3GetAdjointDerivative)
NOT_PROVIDED(fmi3GetDirectionalDerivative)
NOT_PROVIDED(fmi3GetOutputDerivatives)
NOT_PROVIDED(fmi3GetNumberOfVariableDependencies)
NOT_PROVIDED(fmi3GetVariableDependencies)
NOT_PROVIDED(fmi3GetIntervalDecimal)
NOT_PROVIDED(fmi3GetIntervalFraction)
NOT_PROVIDED(fmi3GetShiftDecimal)
NOT_PROVIDED(fmi3GetShiftFraction)
NOT_PROVIDED(fmi3SetIntervalDecimal)
NOT_PROVIDED(fmi3SetIntervalFraction)
NOT_PROVIDED(fmi3SetShiftDecimal)
NOT_PROVIDED(fmi3SetShiftFraction)
NOT_PROVIDED(fmi3GetClock)
NOT_PROVIDED(fmi3SetClock)

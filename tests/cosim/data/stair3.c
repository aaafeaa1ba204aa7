/*
 * Test-only FMI 3.0 FMU "stair" (Co-Simulation and Model Exchange): see stair_model.h.
 * It implements the calls a plant makes; every other FMI 3 entry point exists (FMPy binds
 * them all) and returns fmi3Error, so this file declares them itself instead of including
 * fmi3Functions.h.
 */
#include "stair_model.h" /* first: it sets _POSIX_C_SOURCE */

#include <stdlib.h>
#include <string.h>

#include "fmi3FunctionTypes.h"

#if defined(_WIN32)
#define EXPORT __declspec(dllexport)
#else
#define EXPORT __attribute__((visibility("default")))
#endif

#define TOKEN "{7d2e4f10-9a3b-4c8d-b1e6-2f5a8c3d9e71}"

typedef struct {
    Stair s;
    int cs;
    fmi3InstanceEnvironment env;
    fmi3LogMessageCallback logger;
} Instance;

static fmi3Status error(Instance *m, const char *message) {
    if (m && m->logger) m->logger(m->env, fmi3Error, "logStatusError", message);
    return fmi3Error;
}

EXPORT const char *fmi3GetVersion(void) { return "3.0"; }

EXPORT fmi3Status fmi3SetDebugLogging(fmi3Instance c, fmi3Boolean on, size_t n,
                                      const fmi3String categories[]) {
    (void)c; (void)on; (void)n; (void)categories;
    return fmi3OK;
}

static Instance *make(fmi3String token, fmi3InstanceEnvironment env,
                      fmi3LogMessageCallback logger, int cs) {
    Instance *m;
    if (token == NULL || strcmp(token, TOKEN) != 0) return NULL;
    m = (Instance *)calloc(1, sizeof(Instance));
    if (m == NULL) return NULL;
    m->cs = cs;
    m->env = env;
    m->logger = logger;
    stair_defaults(&m->s);
    return m;
}

EXPORT fmi3Instance fmi3InstantiateModelExchange(fmi3String name, fmi3String token,
                                                 fmi3String resources, fmi3Boolean visible,
                                                 fmi3Boolean logging,
                                                 fmi3InstanceEnvironment env,
                                                 fmi3LogMessageCallback logger) {
    (void)name; (void)resources; (void)visible; (void)logging;
    return make(token, env, logger, 0);
}

EXPORT fmi3Instance fmi3InstantiateCoSimulation(
    fmi3String name, fmi3String token, fmi3String resources, fmi3Boolean visible,
    fmi3Boolean logging, fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
    const fmi3ValueReference required[], size_t nRequired, fmi3InstanceEnvironment env,
    fmi3LogMessageCallback logger, fmi3IntermediateUpdateCallback update) {
    (void)name; (void)resources; (void)visible; (void)logging; (void)earlyReturnAllowed;
    (void)required; (void)update;
    if (eventModeUsed || nRequired) return NULL;
    return make(token, env, logger, 1);
}

EXPORT void fmi3FreeInstance(fmi3Instance c) { free(c); }

EXPORT fmi3Status fmi3EnterInitializationMode(fmi3Instance c, fmi3Boolean td, fmi3Float64 tol,
                                              fmi3Float64 start, fmi3Boolean sd,
                                              fmi3Float64 stop) {
    (void)td; (void)tol; (void)sd; (void)stop;
    ((Instance *)c)->s.time = start;
    ((Instance *)c)->s.next_event = floor(start) + 1.0;
    return fmi3OK;
}

EXPORT fmi3Status fmi3ExitInitializationMode(fmi3Instance c) {
    stair_exit_initialization(&((Instance *)c)->s);
    return fmi3OK;
}
EXPORT fmi3Status fmi3EnterEventMode(fmi3Instance c) { (void)c; return fmi3OK; }
EXPORT fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance c) { (void)c; return fmi3OK; }
EXPORT fmi3Status fmi3Terminate(fmi3Instance c) { (void)c; return fmi3OK; }

EXPORT fmi3Status fmi3Reset(fmi3Instance c) {
    stair_defaults(&((Instance *)c)->s);
    return fmi3OK;
}

EXPORT fmi3Status fmi3GetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t n,
                                 fmi3Float64 v[], size_t nv) {
    size_t i;
    if (nv != n) return error((Instance *)c, "fmi3GetFloat64: scalars only");
    for (i = 0; i < n; i++)
        if (!stair_get(&((Instance *)c)->s, vr[i], &v[i]))
            return error((Instance *)c, "fmi3GetFloat64: unknown value reference");
    return fmi3OK;
}

EXPORT fmi3Status fmi3SetFloat64(fmi3Instance c, const fmi3ValueReference vr[], size_t n,
                                 const fmi3Float64 v[], size_t nv) {
    size_t i;
    if (nv != n) return error((Instance *)c, "fmi3SetFloat64: scalars only");
    for (i = 0; i < n; i++)
        if (!stair_set(&((Instance *)c)->s, vr[i], v[i]))
            return error((Instance *)c, "fmi3SetFloat64: variable not settable");
    return fmi3OK;
}

EXPORT fmi3Status fmi3DoStep(fmi3Instance c, fmi3Float64 t, fmi3Float64 h,
                             fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                             fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminate,
                             fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime) {
    Instance *m = (Instance *)c;
    int stopped;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (m->s.terminated) return error(m, "fmi3DoStep: the simulation was terminated");
    stopped = stair_do_step(&m->s, t, h);
    *eventHandlingNeeded = fmi3False;
    *terminate = stopped ? fmi3True : fmi3False;
    *earlyReturn = stopped && m->s.time < t + h - STAIR_EPS ? fmi3True : fmi3False;
    *lastSuccessfulTime = m->s.time;
    return fmi3OK;
}

EXPORT fmi3Status fmi3UpdateDiscreteStates(fmi3Instance c, fmi3Boolean *needed,
                                           fmi3Boolean *terminate,
                                           fmi3Boolean *nominalsChanged,
                                           fmi3Boolean *valuesChanged,
                                           fmi3Boolean *nextDefined, fmi3Float64 *next) {
    Instance *m = (Instance *)c;
    stair_event(&m->s);
    *needed = fmi3False;
    *terminate = m->s.terminated ? fmi3True : fmi3False;
    *nominalsChanged = fmi3False;
    *valuesChanged = fmi3False;
    *nextDefined = fmi3True;
    *next = m->s.next_event;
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
    ((Instance *)c)->s.time = t;
    return fmi3OK;
}

EXPORT fmi3Status fmi3SetContinuousStates(fmi3Instance c, const fmi3Float64 x[], size_t n) {
    if (n != 1) return error((Instance *)c, "fmi3SetContinuousStates: expected 1 state");
    ((Instance *)c)->s.x = x[0];
    return fmi3OK;
}

EXPORT fmi3Status fmi3GetContinuousStates(fmi3Instance c, fmi3Float64 x[], size_t n) {
    if (n != 1) return error((Instance *)c, "fmi3GetContinuousStates: expected 1 state");
    x[0] = ((Instance *)c)->s.x;
    return fmi3OK;
}

EXPORT fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance c, fmi3Float64 dx[],
                                                    size_t n) {
    if (n != 1) return error((Instance *)c, "fmi3GetContinuousStateDerivatives: 1 state");
    dx[0] = ((Instance *)c)->s.u;
    return fmi3OK;
}

EXPORT fmi3Status fmi3GetEventIndicators(fmi3Instance c, fmi3Float64 z[], size_t n) {
    (void)z;
    return n ? error((Instance *)c, "fmi3GetEventIndicators: there are none") : fmi3OK;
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
NOT_PROVIDED(fmi3EnterConfigurationMode)
NOT_PROVIDED(fmi3ExitConfigurationMode)
NOT_PROVIDED(fmi3EnterStepMode)
NOT_PROVIDED(fmi3EvaluateDiscreteStates)
NOT_PROVIDED(fmi3GetFMUState)
NOT_PROVIDED(fmi3SetFMUState)
NOT_PROVIDED(fmi3FreeFMUState)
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
NOT_PROVIDED(fmi3GetBinary)
NOT_PROVIDED(fmi3SetBinary)
NOT_PROVIDED(fmi3GetClock)
NOT_PROVIDED(fmi3SetClock)
NOT_PROVIDED(fmi3GetBoolean)
NOT_PROVIDED(fmi3SetBoolean)
NOT_PROVIDED(fmi3GetString)
NOT_PROVIDED(fmi3SetString)
NOT_PROVIDED(fmi3GetFloat32)
NOT_PROVIDED(fmi3SetFloat32)
NOT_PROVIDED(fmi3GetInt8)
NOT_PROVIDED(fmi3SetInt8)
NOT_PROVIDED(fmi3GetUInt8)
NOT_PROVIDED(fmi3SetUInt8)
NOT_PROVIDED(fmi3GetInt16)
NOT_PROVIDED(fmi3SetInt16)
NOT_PROVIDED(fmi3GetUInt16)
NOT_PROVIDED(fmi3SetUInt16)
NOT_PROVIDED(fmi3GetInt32)
NOT_PROVIDED(fmi3SetInt32)
NOT_PROVIDED(fmi3GetUInt32)
NOT_PROVIDED(fmi3SetUInt32)
NOT_PROVIDED(fmi3GetInt64)
NOT_PROVIDED(fmi3SetInt64)
NOT_PROVIDED(fmi3GetUInt64)
NOT_PROVIDED(fmi3SetUInt64)

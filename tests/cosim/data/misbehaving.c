/*
 * Test-only FMI 2.0 FMU (Co-Simulation and Model Exchange from one binary) that misbehaves
 * on demand, to exercise how the co-simulation copes with FMUs that crash, hang or fail.
 *
 * Model: one state x with x' = -x + u (input u), outputs y = x and z = x*x, x(0) = x0.
 * Co-Simulation integrates exactly: x(t+h) = u + (x - u) e^{-h} (u held over the step).
 *
 * The fault (Integer parameter "fault") happens when the simulated time reaches fail_at:
 *   CS: in fmi2DoStep when currentCommunicationPoint + h >= fail_at - 1e-12;
 *   ME: in fmi2SetTime, fmi2GetDerivatives or fmi2CompletedIntegratorStep when the time
 *       (the argument of fmi2SetTime, else the last time set) >= fail_at - 1e-12.
 * Faults: 0 none; 1 abort(); 2 segmentation fault; 3 exit(3); 4 sleep hang_seconds of wall
 * time (once per run; the flag is part of the FMU state); 5 return fmi2Error, logging
 * "the model broke at t=..." (category logStatusError), on every such call; 6 output y
 * reads NaN whenever the time >= fail_at - 1e-12 (every call still returns fmi2OK).
 */
#if !defined(_WIN32) && !defined(_POSIX_C_SOURCE)
#define _POSIX_C_SOURCE 200809L /* nanosleep, clock_gettime under -std=c99 */
#endif

#include <math.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#ifdef _WIN32
#include <windows.h>
#else
#include <time.h>
#endif

#include "fmi2Functions.h"

#define GUID "{fb163256-1286-4b81-bebc-5e22c5cb7e94}"
#define EPS 1e-12

/* value references (unique over all types); r[] holds the Real ones */
enum { VR_X, VR_DER_X, VR_U, VR_Y, VR_Z, VR_X0, VR_FAIL_AT, VR_HANG_SECONDS, VR_REALS };
enum { VR_FAULT = 8 };
enum { FAULT_NONE, FAULT_ABORT, FAULT_SEGFAULT, FAULT_EXIT, FAULT_HANG, FAULT_ERROR,
       FAULT_NAN, FAULT_COUNT };
enum { MODE_INSTANTIATED, MODE_INITIALIZATION, MODE_RUNNING, MODE_TERMINATED };

/* everything an FMU state holds (plain data: serialised as its bytes) */
typedef struct {
    double r[VR_REALS];
    double time;
    int fault;
    int hang_done;
    int mode;
} Data;

typedef struct {
    Data d;
    fmi2Type type;
    char *name;
    fmi2CallbackFunctions cb;
} Model;

#define STATE_MAGIC 0x4d495342u /* "MISB" */
typedef struct {
    unsigned magic;
    unsigned size;
} StateHeader;

static const char *const CATEGORIES[] = {"logStatusError"};
#define N_CATEGORIES (sizeof(CATEGORIES) / sizeof(CATEGORIES[0]))

static void log_message(Model *m, fmi2Status status, const char *message) {
    if (m && m->cb.logger)
        m->cb.logger(m->cb.componentEnvironment, m->name ? m->name : "misbehaving", status,
                     "logStatusError", message);
}

static fmi2Status error(Model *m, const char *message) {
    log_message(m, fmi2Error, message);
    return fmi2Error;
}

static void defaults(Data *d) {
    memset(d, 0, sizeof(*d));
    d->r[VR_X0] = 1.0;
    d->r[VR_FAIL_AT] = 0.5;
    d->r[VR_HANG_SECONDS] = 3600.0;
    d->r[VR_X] = d->r[VR_X0];
    d->fault = FAULT_NONE;
    d->mode = MODE_INSTANTIATED;
}

static double wall_seconds(void) {
#ifdef _WIN32
    return (double)GetTickCount64() * 1e-3;
#else
    struct timespec now;
    clock_gettime(CLOCK_MONOTONIC, &now);
    return (double)now.tv_sec + 1e-9 * (double)now.tv_nsec;
#endif
}

/* sleep `seconds` of wall time; a signal that interrupts one sleep does not end the hang */
static void hang(double seconds) {
    double end = wall_seconds() + seconds;
    for (;;) {
        double left = end - wall_seconds();
        if (!(left > 0.0)) break;
        if (left > 0.1) left = 0.1;
#ifdef _WIN32
        Sleep((DWORD)(left * 1e3) + 1);
#else
        {
            struct timespec pause;
            pause.tv_sec = 0;
            pause.tv_nsec = (long)(left * 1e9) + 1;
            nanosleep(&pause, NULL);
        }
#endif
    }
}

static void segfault(void) {
    volatile int *volatile nowhere = NULL; /* volatile: the compiler cannot see it is NULL */
    *nowhere = 42;
    raise(SIGSEGV);
    abort(); /* unreachable unless SIGSEGV is ignored */
}

/* the simulated time has reached t: do the fault if it is due (returns the call's status) */
static fmi2Status reached(Model *m, double t) {
    char message[128];
    if (m->d.fault == FAULT_NONE || t < m->d.r[VR_FAIL_AT] - EPS) return fmi2OK;
    switch (m->d.fault) {
    case FAULT_ABORT:
        abort();
    case FAULT_SEGFAULT:
        segfault();
        break;
    case FAULT_EXIT:
        exit(3);
    case FAULT_HANG:
        if (!m->d.hang_done) {
            m->d.hang_done = 1;
            hang(m->d.r[VR_HANG_SECONDS]);
        }
        break;
    case FAULT_ERROR:
        snprintf(message, sizeof(message), "the model broke at t=%.9g", t);
        return error(m, message);
    default: /* FAULT_NAN acts in get_real */
        break;
    }
    return fmi2OK;
}

static double get_real(const Model *m, fmi2ValueReference vr) {
    const Data *d = &m->d;
    double x = d->mode == MODE_RUNNING || d->mode == MODE_TERMINATED ? d->r[VR_X] : d->r[VR_X0];
    switch (vr) {
    case VR_X: return x;
    case VR_DER_X: return -x + d->r[VR_U];
    case VR_Y:
        if (d->fault == FAULT_NAN && d->time >= d->r[VR_FAIL_AT] - EPS) return NAN;
        return x;
    case VR_Z: return x * x;
    default: return d->r[vr];
    }
}

/* ---- common functions -------------------------------------------------------------- */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n,
                               const fmi2String categories[]) {
    size_t i, k;
    (void)on;
    for (i = 0; i < n; i++) {
        for (k = 0; k < N_CATEGORIES; k++)
            if (categories[i] && strcmp(categories[i], CATEGORIES[k]) == 0) break;
        if (k == N_CATEGORIES) return error((Model *)c, "unknown log category");
    }
    return fmi2OK; /* errors are always logged */
}

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid,
                              fmi2String location, const fmi2CallbackFunctions *cb,
                              fmi2Boolean visible, fmi2Boolean logging) {
    Model *m;
    (void)location; (void)visible; (void)logging;
    if (cb == NULL || guid == NULL || strcmp(guid, GUID) != 0) return NULL;
    if (type != fmi2ModelExchange && type != fmi2CoSimulation) return NULL;
    m = (Model *)calloc(1, sizeof(Model));
    if (m == NULL) return NULL;
    m->cb = *cb;
    m->type = type;
    if (name) {
        m->name = (char *)malloc(strlen(name) + 1);
        if (m->name) strcpy(m->name, name);
    }
    defaults(&m->d);
    return m;
}

void fmi2FreeInstance(fmi2Component c) {
    Model *m = (Model *)c;
    if (m == NULL) return;
    free(m->name);
    free(m);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean td, fmi2Real tol, fmi2Real start,
                               fmi2Boolean sd, fmi2Real stop) {
    (void)td; (void)tol; (void)sd; (void)stop;
    ((Model *)c)->d.time = start;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    ((Model *)c)->d.mode = MODE_INITIALIZATION;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    Model *m = (Model *)c;
    m->d.r[VR_X] = m->d.r[VR_X0];
    m->d.hang_done = 0;
    m->d.mode = MODE_RUNNING;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) {
    ((Model *)c)->d.mode = MODE_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    defaults(&((Model *)c)->d);
    return fmi2OK;
}

/* ---- variables --------------------------------------------------------------------- */

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[]) {
    Model *m = (Model *)c;
    size_t i;
    for (i = 0; i < n; i++) {
        if (vr[i] >= VR_REALS) return error(m, "fmi2GetReal: unknown value reference");
        v[i] = get_real(m, vr[i]);
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                       const fmi2Real v[]) {
    Model *m = (Model *)c;
    size_t i;
    for (i = 0; i < n; i++) {
        switch (vr[i]) {
        case VR_X0: /* fixed: before the end of initialisation only */
            if (m->d.mode != MODE_INSTANTIATED && m->d.mode != MODE_INITIALIZATION)
                return error(m, "fmi2SetReal: x0 is fixed after initialisation");
            break;
        case VR_U: case VR_FAIL_AT: case VR_HANG_SECONDS: /* input and tunables */
            break;
        default:
            return error(m, "fmi2SetReal: variable not settable");
        }
        m->d.r[vr[i]] = v[i];
    }
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                          fmi2Integer v[]) {
    Model *m = (Model *)c;
    size_t i;
    for (i = 0; i < n; i++) {
        if (vr[i] != VR_FAULT) return error(m, "fmi2GetInteger: unknown value reference");
        v[i] = m->d.fault;
    }
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                          const fmi2Integer v[]) {
    Model *m = (Model *)c;
    size_t i;
    for (i = 0; i < n; i++) {
        if (vr[i] != VR_FAULT) return error(m, "fmi2SetInteger: unknown value reference");
        if (v[i] < 0 || v[i] >= FAULT_COUNT) return error(m, "fmi2SetInteger: no such fault");
        m->d.fault = v[i];
    }
    return fmi2OK;
}

#define NO_VARIABLES(name, type)                                                         \
    fmi2Status name(fmi2Component c, const fmi2ValueReference vr[], size_t n, type v[]) { \
        (void)vr; (void)v;                                                               \
        return n ? error((Model *)c, #name ": no such variables") : fmi2OK;              \
    }
NO_VARIABLES(fmi2GetBoolean, fmi2Boolean)
NO_VARIABLES(fmi2GetString, fmi2String)
NO_VARIABLES(fmi2SetBoolean, const fmi2Boolean)
NO_VARIABLES(fmi2SetString, const fmi2String)

/* ---- FMU state ------------------------------------------------------------------------ */

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s) {
    Model *m = (Model *)c;
    if (s == NULL) return error(m, "fmi2GetFMUstate: no state pointer");
    if (*s == NULL) {
        *s = malloc(sizeof(Data));
        if (*s == NULL) return error(m, "fmi2GetFMUstate: out of memory");
    }
    memcpy(*s, &m->d, sizeof(Data));
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s) {
    Model *m = (Model *)c;
    if (s == NULL) return error(m, "fmi2SetFMUstate: no state");
    memcpy(&m->d, s, sizeof(Data));
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s) {
    (void)c;
    if (s) {
        free(*s);
        *s = NULL;
    }
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *n) {
    (void)c; (void)s;
    *n = sizeof(StateHeader) + sizeof(Data);
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte bytes[],
                                 size_t n) {
    Model *m = (Model *)c;
    StateHeader header;
    if (s == NULL) return error(m, "fmi2SerializeFMUstate: no state");
    if (n < sizeof(StateHeader) + sizeof(Data))
        return error(m, "fmi2SerializeFMUstate: buffer too small");
    header.magic = STATE_MAGIC;
    header.size = (unsigned)sizeof(Data);
    memcpy(bytes, &header, sizeof(header));
    memcpy(bytes + sizeof(header), s, sizeof(Data));
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte bytes[], size_t n,
                                   fmi2FMUstate *s) {
    Model *m = (Model *)c;
    StateHeader header;
    if (s == NULL) return error(m, "fmi2DeSerializeFMUstate: no state pointer");
    if (n != sizeof(StateHeader) + sizeof(Data))
        return error(m, "fmi2DeSerializeFMUstate: wrong size");
    memcpy(&header, bytes, sizeof(header));
    if (header.magic != STATE_MAGIC || header.size != sizeof(Data))
        return error(m, "fmi2DeSerializeFMUstate: not a state of this FMU");
    if (*s == NULL) {
        *s = malloc(sizeof(Data));
        if (*s == NULL) return error(m, "fmi2DeSerializeFMUstate: out of memory");
    }
    memcpy(*s, bytes + sizeof(header), sizeof(Data));
    return fmi2OK;
}

/* ---- not provided ------------------------------------------------------------------ */

#define UNSUPPORTED(name, ...) \
    fmi2Status name(__VA_ARGS__) { return error((Model *)c, #name ": not supported"); }
UNSUPPORTED(fmi2GetDirectionalDerivative, fmi2Component c, const fmi2ValueReference u[],
            size_t nu, const fmi2ValueReference k[], size_t nk, const fmi2Real dk[],
            fmi2Real du[])
UNSUPPORTED(fmi2SetRealInputDerivatives, fmi2Component c, const fmi2ValueReference vr[],
            size_t n, const fmi2Integer o[], const fmi2Real v[])
UNSUPPORTED(fmi2GetRealOutputDerivatives, fmi2Component c, const fmi2ValueReference vr[],
            size_t n, const fmi2Integer o[], fmi2Real v[])
UNSUPPORTED(fmi2CancelStep, fmi2Component c)
UNSUPPORTED(fmi2GetStatus, fmi2Component c, const fmi2StatusKind k, fmi2Status *v)
UNSUPPORTED(fmi2GetRealStatus, fmi2Component c, const fmi2StatusKind k, fmi2Real *v)
UNSUPPORTED(fmi2GetIntegerStatus, fmi2Component c, const fmi2StatusKind k, fmi2Integer *v)
UNSUPPORTED(fmi2GetBooleanStatus, fmi2Component c, const fmi2StatusKind k, fmi2Boolean *v)
UNSUPPORTED(fmi2GetStringStatus, fmi2Component c, const fmi2StatusKind k, fmi2String *v)

/* ---- Co-Simulation ----------------------------------------------------------------- */

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean no_prior_state) {
    Model *m = (Model *)c;
    double u = m->d.r[VR_U];
    fmi2Status status;
    (void)no_prior_state;
    if (m->type != fmi2CoSimulation) return error(m, "fmi2DoStep: not a Co-Simulation instance");
    if (m->d.mode != MODE_RUNNING) return error(m, "fmi2DoStep: not initialised");
    if (!(h >= 0.0)) return error(m, "fmi2DoStep: negative step size");
    status = reached(m, t + h);
    if (status != fmi2OK) return status;
    m->d.r[VR_X] = u + (m->d.r[VR_X] - u) * exp(-h);
    m->d.time = t + h;
    return fmi2OK;
}

/* ---- Model Exchange ---------------------------------------------------------------- */

fmi2Status fmi2EnterEventMode(fmi2Component c) { (void)c; return fmi2OK; }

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

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) { (void)c; return fmi2OK; }

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean s, fmi2Boolean *enter,
                                       fmi2Boolean *terminate) {
    Model *m = (Model *)c;
    (void)s;
    *enter = fmi2False;
    *terminate = fmi2False;
    return reached(m, m->d.time);
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real t) {
    Model *m = (Model *)c;
    m->d.time = t;
    return reached(m, t);
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t n) {
    Model *m = (Model *)c;
    if (n != 1) return error(m, "fmi2SetContinuousStates: expected 1 state");
    m->d.r[VR_X] = x[0];
    return fmi2OK;
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real dx[], size_t n) {
    Model *m = (Model *)c;
    fmi2Status status;
    if (n != 1) return error(m, "fmi2GetDerivatives: expected 1 state");
    status = reached(m, m->d.time);
    if (status != fmi2OK) return status;
    dx[0] = get_real(m, VR_DER_X);
    return fmi2OK;
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real z[], size_t n) {
    (void)z;
    return n ? error((Model *)c, "fmi2GetEventIndicators: there are none") : fmi2OK;
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t n) {
    Model *m = (Model *)c;
    if (n != 1) return error(m, "fmi2GetContinuousStates: expected 1 state");
    x[0] = get_real(m, VR_X);
    return fmi2OK;
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x[], size_t n) {
    size_t i;
    (void)c;
    for (i = 0; i < n; i++) x[i] = 1.0;
    return fmi2OK;
}

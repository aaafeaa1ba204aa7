/*
 * The model of the test-only "stair" FMUs (stair2.c: FMI 2.0, stair3.c: FMI 3.0; both
 * Co-Simulation and Model Exchange): an input u, its feedthrough y = u, a state x with
 * x' = u, and a counter that steps up by one at every whole time (a time event at
 * t = 1, 2, ...).  When the counter reaches the parameter stop, the FMU asks to terminate
 * the simulation there (FMI 2 CS: fmi2DoStep returns fmi2Discard and
 * fmi2GetBooleanStatus(fmi2Terminated) is true; FMI 3 CS: fmi3DoStep sets
 * terminateSimulation; ME: the event update sets terminateSimulation).  The parameter
 * init_hang is the wall time (seconds) that exit-initialisation sleeps (a hang there).
 */
#ifndef STAIR_MODEL_H
#define STAIR_MODEL_H

#if !defined(_WIN32) && !defined(_POSIX_C_SOURCE)
#define _POSIX_C_SOURCE 200809L /* nanosleep under -std=c99 */
#endif

#include <math.h>
#include <string.h>
#ifdef _WIN32
#include <windows.h>
#else
#include <time.h>
#endif

#define STAIR_EPS 1e-9

/* value references (the same in both versions) */
enum { VR_U, VR_Y, VR_X, VR_DER_X, VR_COUNT, VR_STOP, VR_TIME, VR_INIT_HANG, VR_N };

typedef struct {
    double u, x, count, stop, init_hang;
    double time, next_event;
    int terminated;
} Stair;

static void stair_defaults(Stair *s) {
    memset(s, 0, sizeof *s);
    s->stop = 1e9;
    s->next_event = 1.0;
}

static int stair_get(const Stair *s, unsigned vr, double *value) {
    switch (vr) {
    case VR_U: case VR_Y: case VR_DER_X: *value = s->u; return 1;
    case VR_X: *value = s->x; return 1;
    case VR_COUNT: *value = s->count; return 1;
    case VR_STOP: *value = s->stop; return 1;
    case VR_TIME: *value = s->time; return 1;
    case VR_INIT_HANG: *value = s->init_hang; return 1;
    default: return 0;
    }
}

/* 1 when set; 0 for a value reference that cannot be set */
static int stair_set(Stair *s, unsigned vr, double value) {
    switch (vr) {
    case VR_U: s->u = value; return 1;
    case VR_STOP: s->stop = value; return 1;
    case VR_INIT_HANG: s->init_hang = value; return 1;
    default: return 0;
    }
}

/* exit-initialisation: sleep init_hang seconds of wall time (none by default) */
static void stair_exit_initialization(const Stair *s) {
    if (s->init_hang > 0.0) {
#ifdef _WIN32
        Sleep((DWORD)(s->init_hang * 1000.0));
#else
        struct timespec wait;
        wait.tv_sec = (time_t)s->init_hang;
        wait.tv_nsec = (long)((s->init_hang - (double)wait.tv_sec) * 1e9);
        while (nanosleep(&wait, &wait) != 0) {
        }
#endif
    }
}

/* the time event, when it is due at the current time */
static void stair_event(Stair *s) {
    if (s->time >= s->next_event - STAIR_EPS) {
        s->count += 1.0;
        s->next_event += 1.0;
        if (s->count >= s->stop - STAIR_EPS) s->terminated = 1;
    }
}

/* a Co-Simulation step from the current time to t + h (events inside); 1 when the FMU
 * asked to terminate (s->time is where) */
static int stair_do_step(Stair *s, double t, double h) {
    double end = t + h;
    while (s->time < end - STAIR_EPS) {
        double next = s->next_event < end ? s->next_event : end;
        s->x += s->u * (next - s->time);
        s->time = next;
        stair_event(s);
        if (s->terminated) return 1;
    }
    s->time = end;
    return 0;
}

#endif

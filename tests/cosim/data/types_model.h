/*
 * The model of the test-only "types" FMUs (types2.c: FMI 2.0, types3.c: FMI 3.0; both
 * Co-Simulation and Model Exchange): one input of every numeric type of its version, each
 * with an output that echoes it (out = in), an array input whose output is twice it
 * (FMI 3), a String input and output and a String parameter `label` (the String output
 * echoes the input once it is set, else the label), an FMI 3 Binary input echoed by a Binary output, and a state x with
 * x' = the Float64/Real input.
 *
 * Every value is kept as a double (the test values are small integers or exact floats).
 * The FMU enforces FMI's rule on discrete inputs in Model Exchange: they may be set
 * before initialisation, in initialisation mode and in event mode only; setting one in
 * continuous-time mode is an error (the Reference FMU Feedthrough does the same).
 */
#ifndef TYPES_MODEL_H
#define TYPES_MODEL_H

#include <stdio.h>
#include <string.h>

enum { T_REAL, T_F32, T_I8, T_U8, T_I16, T_U16, T_I32, T_U32, T_I64, T_U64, T_BOOL,
       T_ENUM, T_STRING, T_BINARY };
enum { C_INPUT, C_OUTPUT, C_PARAMETER, C_LOCAL, C_STRUCTURAL };
enum { MODE_INSTANTIATED, MODE_INIT, MODE_EVENT, MODE_CONTINUOUS, MODE_STEP, MODE_CONFIG };

/* FMI 3: the structural parameter n (its value is kept at values[N_AT]) sizes the arrays
 * array_in/array_out (value references ARRAY_IN, ARRAY_OUT); it may be set in
 * configuration mode only */
#define N_AT 60
#define ARRAY_IN 14
#define ARRAY_OUT 114

typedef struct {
    unsigned vr;
    int type;
    int causality;
    int discrete;
    int size;
    int offset;      /* into Model.values */
    unsigned source; /* an output's input (its value reference) */
    double factor;   /* an output's factor on its input */
} Var;

#define MAX_VALUES 64
#define MAX_TEXT 256

typedef struct {
    double values[MAX_VALUES];
    char string_in[MAX_TEXT];
    char label[MAX_TEXT];
    unsigned char binary[MAX_TEXT];
    size_t binary_size;
    double x, time;
    int mode, me;
    char message[MAX_TEXT];
} Model;

/* the version's table of variables and its size, defined by types2.c / types3.c */
static const Var *find_var(unsigned vr);
static double *real_input(Model *m); /* the input that drives x */

static void model_defaults(Model *m, const Var *vars, int n_vars) {
    int i, k;
    memset(m, 0, sizeof *m);
    m->values[N_AT] = 3.0;
    for (i = 0; i < n_vars; i++)
        if (vars[i].causality == C_INPUT && vars[i].type == T_REAL && vars[i].size > 1)
            for (k = 0; k < vars[i].size; k++) m->values[vars[i].offset + k] = k + 1.0;
    strcpy(m->label, "none");
}

/* whether a call for type `type` reaches a variable of type `vtype` (Enumerations travel
 * as the version's integer: ENUM_CALL_TYPE, defined before this header is included) */
static int type_matches(int vtype, int type) {
    return vtype == type || (vtype == T_ENUM && type == ENUM_CALL_TYPE);
}

/* 0 and m->message set when the value cannot be set now */
static int may_set(Model *m, const Var *v, int type) {
    if (v == NULL) { strcpy(m->message, "unknown value reference"); return 0; }
    if (!type_matches(v->type, type)) {
        snprintf(m->message, MAX_TEXT, "variable %u is of another type", v->vr);
        return 0;
    }
    if (v->causality == C_STRUCTURAL) {
        if (m->mode != MODE_CONFIG) {
            snprintf(m->message, MAX_TEXT, "structural parameter %u can only be set in "
                     "configuration mode", v->vr);
            return 0;
        }
        return 1;
    }
    if (v->causality != C_INPUT && v->causality != C_PARAMETER) {
        snprintf(m->message, MAX_TEXT, "variable %u cannot be set", v->vr);
        return 0;
    }
    if (v->causality == C_PARAMETER && m->mode != MODE_INSTANTIATED && m->mode != MODE_INIT) {
        snprintf(m->message, MAX_TEXT, "parameter %u is fixed after initialisation", v->vr);
        return 0;
    }
    if (m->me && v->discrete && m->mode == MODE_CONTINUOUS) {
        snprintf(m->message, MAX_TEXT, "discrete input %u can only be set before "
                 "initialisation, in initialisation mode or in event mode", v->vr);
        return 0;
    }
    return 1;
}

static int may_get(Model *m, const Var *v, int type) {
    if (v == NULL) { strcpy(m->message, "unknown value reference"); return 0; }
    if (!type_matches(v->type, type)) {
        snprintf(m->message, MAX_TEXT, "variable %u is of another type", v->vr);
        return 0;
    }
    return 1;
}

/* the number of values of variable v (the arrays: n) */
static int size_of(const Model *m, const Var *v) {
    if (v->vr == ARRAY_IN || v->vr == ARRAY_OUT) return (int)m->values[N_AT];
    return v->size;
}

/* value k of variable v (an output computed from its input) */
static double value_of(Model *m, const Var *v, int k) {
    if (v->causality == C_OUTPUT) {
        if (v->source == 0) return m->x; /* the state */
        return v->factor * m->values[find_var(v->source)->offset + k];
    }
    return m->values[v->offset + k];
}

static void model_step(Model *m, double h) {
    m->x += *real_input(m) * h;
    m->time += h;
}

#endif

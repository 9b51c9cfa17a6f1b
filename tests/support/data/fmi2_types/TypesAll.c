/*
 * TypesAll: a small FMI 2.0 co-simulation FMU with a variable of every FMI 2.0 type, written
 * for the tests of the master's typed exchange (tests/fmi/test_fmi2_types.py, test_termination.py,
 * test_unfed_inputs.py), which compile it with gcc against fmpy's FMI 2.0 headers
 * (-DFMU_GUID) and write its modelDescription.xml (tests/support/fmi2_types.py: the value references
 * below, the start values of DEFAULTS).
 *
 *   y_real = gain * u_real          Real, direct feedthrough
 *   y_int  = u_int + offset         Integer, direct feedthrough
 *   y_bool = !u_bool                Boolean, direct feedthrough
 *   y_str  = prefix + u_str         String, direct feedthrough (its own copy)
 *   y_enum = u_enum                 Enumeration, direct feedthrough
 *   clock  = the time reached       Real, state
 *   steps  = doSteps done           Integer, state
 *
 * fmi2DoStep from t >= stop_at returns fmi2Discard with fmi2Terminated true (a termination
 * request); from t >= discard_at fmi2Discard with fmi2Terminated false (a step it cannot do).
 * The state (all of the above) can be got, set and serialized.
 */

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

#ifndef FMU_GUID
#error "compile with -DFMU_GUID=\"{...}\" (the GUID of the modelDescription.xml)"
#endif

#define TEXT 256

/* value references, one numbering over the types */
enum {
    /* Real */ U_REAL, Y_REAL, GAIN, STOP_AT, DISCARD_AT, CLOCK,
    /* Integer */ U_INT, Y_INT, OFFSET, STEPS,
    /* Boolean */ U_BOOL, Y_BOOL,
    /* String */ U_STR, Y_STR, PREFIX,
    /* Enumeration */ U_ENUM, Y_ENUM,
    N_VARIABLES
};

typedef struct {
    double real[N_VARIABLES];
    int integer[N_VARIABLES]; /* Integer, Boolean and Enumeration values */
    char u_str[TEXT], prefix[TEXT], y_str[2 * TEXT];
    int terminated;
} State;

typedef struct {
    State s;
    fmi2CallbackFunctions callbacks;
    char name[64];
} Instance;

static void defaults(State *s)
{
    memset(s, 0, sizeof *s);
    s->real[U_REAL] = 1.5;
    s->real[GAIN] = 2.0;
    s->real[STOP_AT] = 1e300;
    s->real[DISCARD_AT] = 1e300;
    s->integer[U_INT] = 3;
    s->integer[OFFSET] = 1;
    s->integer[U_BOOL] = fmi2True;
    s->integer[U_ENUM] = 2;
    strcpy(s->u_str, "hello");
    strcpy(s->prefix, "> ");
}

static void log_error(Instance *inst, const char *text)
{
    if (inst->callbacks.logger != NULL)
        inst->callbacks.logger(inst->callbacks.componentEnvironment, inst->name, fmi2Error,
                               "logStatusError", "%s", text);
}

/* the outputs from the inputs and parameters (direct feedthrough) */
static void outputs(State *s)
{
    s->real[Y_REAL] = s->real[GAIN] * s->real[U_REAL];
    s->integer[Y_INT] = s->integer[U_INT] + s->integer[OFFSET];
    s->integer[Y_BOOL] = !s->integer[U_BOOL];
    s->integer[Y_ENUM] = s->integer[U_ENUM];
    snprintf(s->y_str, sizeof s->y_str, "%s%s", s->prefix, s->u_str);
}

static int is_real(fmi2ValueReference vr) { return vr <= CLOCK; }
static int is_integer(fmi2ValueReference vr)
{ return (vr >= U_INT && vr <= STEPS) || vr == U_ENUM || vr == Y_ENUM; }
static int is_boolean(fmi2ValueReference vr) { return vr == U_BOOL || vr == Y_BOOL; }
static int is_string(fmi2ValueReference vr) { return vr >= U_STR && vr <= PREFIX; }
static int settable(fmi2ValueReference vr)
{
    return vr == U_REAL || vr == GAIN || vr == STOP_AT || vr == DISCARD_AT || vr == U_INT
           || vr == OFFSET || vr == U_BOOL || vr == U_STR || vr == PREFIX || vr == U_ENUM;
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n, const fmi2String cat[])
{
    (void)on; (void)n; (void)cat;
    return c == NULL ? fmi2Error : fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid,
                              fmi2String resources, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean logging)
{
    Instance *inst;
    (void)resources; (void)visible; (void)logging;
    if (functions == NULL || type != fmi2CoSimulation || guid == NULL || strcmp(guid, FMU_GUID) != 0)
        return NULL;
    inst = (Instance *)calloc(1, sizeof *inst);
    if (inst == NULL)
        return NULL;
    inst->callbacks = *functions;
    strncpy(inst->name, name != NULL ? name : "?", sizeof inst->name - 1);
    defaults(&inst->s);
    return inst;
}

void fmi2FreeInstance(fmi2Component c) { free(c); }

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean a, fmi2Real b, fmi2Real t0,
                               fmi2Boolean d, fmi2Real t1)
{
    (void)a; (void)b; (void)d; (void)t1;
    if (c == NULL)
        return fmi2Error;
    ((Instance *)c)->s.real[CLOCK] = t0;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) { return c == NULL ? fmi2Error : fmi2OK; }
fmi2Status fmi2ExitInitializationMode(fmi2Component c) { return c == NULL ? fmi2Error : fmi2OK; }
fmi2Status fmi2Terminate(fmi2Component c) { return c == NULL ? fmi2Error : fmi2OK; }

fmi2Status fmi2Reset(fmi2Component c)
{
    if (c == NULL)
        return fmi2Error;
    defaults(&((Instance *)c)->s);
    return fmi2OK;
}

/* a value-reference check of a get or set call: fmi2OK, or fmi2Error logged */
static fmi2Status check(Instance *inst, const fmi2ValueReference vr[], size_t n, const void *v,
                        int (*of_type)(fmi2ValueReference), int set, const char *function)
{
    size_t i;
    if (inst == NULL || (n > 0 && (vr == NULL || v == NULL)))
        return fmi2Error;
    for (i = 0; i < n; ++i) {
        if (vr[i] >= N_VARIABLES || !of_type(vr[i]) || (set && !settable(vr[i]))) {
            log_error(inst, function);
            return fmi2Error;
        }
    }
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Real v[])
{
    Instance *inst = (Instance *)c;
    size_t i;
    if (check(inst, vr, n, v, is_real, 0, "fmi2GetReal: not a Real") != fmi2OK)
        return fmi2Error;
    outputs(&inst->s);
    for (i = 0; i < n; ++i)
        v[i] = inst->s.real[vr[i]];
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Real v[])
{
    Instance *inst = (Instance *)c;
    size_t i;
    if (check(inst, vr, n, v, is_real, 1, "fmi2SetReal: not a settable Real") != fmi2OK)
        return fmi2Error;
    for (i = 0; i < n; ++i)
        inst->s.real[vr[i]] = v[i];
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[])
{
    Instance *inst = (Instance *)c;
    size_t i;
    if (check(inst, vr, n, v, is_integer, 0, "fmi2GetInteger: not an Integer") != fmi2OK)
        return fmi2Error;
    outputs(&inst->s);
    for (i = 0; i < n; ++i)
        v[i] = inst->s.integer[vr[i]];
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                          const fmi2Integer v[])
{
    Instance *inst = (Instance *)c;
    size_t i;
    if (check(inst, vr, n, v, is_integer, 1, "fmi2SetInteger: not a settable Integer") != fmi2OK)
        return fmi2Error;
    for (i = 0; i < n; ++i)
        inst->s.integer[vr[i]] = v[i];
    return fmi2OK;
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[])
{
    Instance *inst = (Instance *)c;
    size_t i;
    if (check(inst, vr, n, v, is_boolean, 0, "fmi2GetBoolean: not a Boolean") != fmi2OK)
        return fmi2Error;
    outputs(&inst->s);
    for (i = 0; i < n; ++i)
        v[i] = inst->s.integer[vr[i]] ? fmi2True : fmi2False;
    return fmi2OK;
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                          const fmi2Boolean v[])
{
    Instance *inst = (Instance *)c;
    size_t i;
    if (check(inst, vr, n, v, is_boolean, 1, "fmi2SetBoolean: not a settable Boolean") != fmi2OK)
        return fmi2Error;
    for (i = 0; i < n; ++i)
        inst->s.integer[vr[i]] = v[i] != fmi2False;
    return fmi2OK;
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[])
{
    Instance *inst = (Instance *)c;
    size_t i;
    if (check(inst, vr, n, v, is_string, 0, "fmi2GetString: not a String") != fmi2OK)
        return fmi2Error;
    outputs(&inst->s);
    for (i = 0; i < n; ++i)
        v[i] = vr[i] == U_STR ? inst->s.u_str : vr[i] == PREFIX ? inst->s.prefix : inst->s.y_str;
    return fmi2OK;
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                         const fmi2String v[])
{
    Instance *inst = (Instance *)c;
    size_t i;
    if (check(inst, vr, n, v, is_string, 1, "fmi2SetString: not a settable String") != fmi2OK)
        return fmi2Error;
    for (i = 0; i < n; ++i) {
        char *to = vr[i] == U_STR ? inst->s.u_str : inst->s.prefix;
        if (v[i] == NULL || strlen(v[i]) >= TEXT) {
            log_error(inst, "fmi2SetString: NULL or longer than 255 bytes");
            return fmi2Error;
        }
        strcpy(to, v[i]);
    }
    return fmi2OK;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetPrior)
{
    Instance *inst = (Instance *)c;
    (void)noSetPrior;
    if (inst == NULL || !(h > 0.0))
        return fmi2Error;
    if (t >= inst->s.real[STOP_AT]) {
        inst->s.terminated = 1;
        return fmi2Discard;
    }
    if (t >= inst->s.real[DISCARD_AT])
        return fmi2Discard;
    inst->s.real[CLOCK] = t + h;
    inst->s.integer[STEPS] += 1;
    return fmi2OK;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind k, fmi2Boolean *v)
{
    if (c == NULL || v == NULL || k != fmi2Terminated)
        return fmi2Discard; /* the one status this FMU can say */
    *v = ((Instance *)c)->s.terminated ? fmi2True : fmi2False;
    return fmi2OK;
}

/* ------------------------------------------------- the FMU state */
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s)
{
    State *copy;
    if (c == NULL || s == NULL)
        return fmi2Error;
    copy = *s != NULL ? (State *)*s : (State *)malloc(sizeof *copy);
    if (copy == NULL)
        return fmi2Error;
    *copy = ((Instance *)c)->s;
    *s = copy;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s)
{
    if (c == NULL || s == NULL)
        return fmi2Error;
    ((Instance *)c)->s = *(State *)s;
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s)
{
    if (c == NULL || s == NULL)
        return fmi2Error;
    free(*s);
    *s = NULL;
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *n)
{
    (void)s;
    if (c == NULL || n == NULL)
        return fmi2Error;
    *n = sizeof(State);
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n)
{
    if (c == NULL || s == NULL || b == NULL || n != sizeof(State))
        return fmi2Error;
    memcpy(b, s, sizeof(State));
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate *s)
{
    State *copy;
    if (c == NULL || b == NULL || s == NULL || n != sizeof(State))
        return fmi2Error;
    copy = (State *)malloc(sizeof *copy);
    if (copy == NULL)
        return fmi2Error;
    memcpy(copy, b, sizeof *copy);
    *s = copy;
    return fmi2OK;
}

/* ------------------------------------------------- what this FMU does not support */
static fmi2Status unsupported(fmi2Component c, const char *function)
{
    if (c != NULL)
        log_error((Instance *)c, function);
    return fmi2Error;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                        const fmi2ValueReference z[], size_t nz,
                                        const fmi2Real dz[], fmi2Real du[])
{ (void)u; (void)nu; (void)z; (void)nz; (void)dz; (void)du; return unsupported(c, "no derivatives"); }
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                       const fmi2Integer order[], const fmi2Real v[])
{ (void)vr; (void)n; (void)order; (void)v; return unsupported(c, "no input derivatives"); }
fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                        const fmi2Integer order[], fmi2Real v[])
{ (void)vr; (void)n; (void)order; (void)v; return unsupported(c, "no output derivatives"); }
fmi2Status fmi2CancelStep(fmi2Component c) { return unsupported(c, "no asynchronous steps"); }
fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind k, fmi2Status *v)
{ (void)k; (void)v; (void)c; return fmi2Discard; }
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind k, fmi2Real *v)
{ (void)k; (void)v; (void)c; return fmi2Discard; }
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind k, fmi2Integer *v)
{ (void)k; (void)v; (void)c; return fmi2Discard; }
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind k, fmi2String *v)
{ (void)k; (void)v; (void)c; return fmi2Discard; }

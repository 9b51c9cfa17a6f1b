/*
 * Fmi3Types: a small FMI 3.0 co-simulation FMU with a variable of every type the master
 * exchanges, an array sized by a structural parameter, a termination request at a known time
 * and get/set FMU state. tests/fmi/test_fmi3.py writes its modelDescription.xml (the value
 * references below) and builds it with tests/support/fmi3_harness.py (the functions not defined here
 * are stubs returning fmi3Error).
 *
 *   n        UInt64 structural parameter (start 3, 1..MAX_N): the size of u and y
 *   u[n]     Float64 input array;  y[n] = gain * u   (Float64 output array)
 *   gain     Float64 parameter (start 2)
 *   x32_in   Float32 input;        x32_out = 3 * x32_in (Float32 output, float arithmetic)
 *   <t>_in   Int8 ... UInt64 inputs; <t>_out = <t>_in + 1 in its own type (wrapping)
 *   b_in     Boolean input;        b_out = !b_in
 *   e_in     Enumeration input;    e_out = e_in
 *   label    String parameter
 *   s_in     String input;         s_out = label + s_in (String output, the FMU's own copy)
 *   checksum Float64 output: sum of the integer inputs * 10^i + 1e9 b_in + 1e10 e_in
 *            + 1e11 strlen(label) (an independent witness of what was set)
 *   stop_at  Float64 parameter: the step from t >= stop_at asks to end the simulation
 *   steps    Float64 output: steps taken (the state get/set FMU state saves)
 *   late     Boolean parameter: when true, every step reports lastSuccessfulTime = t (wrong)
 */

#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"

#ifndef FMU_TOKEN
#error "compile with -DFMU_TOKEN=\"{...}\" (the instantiationToken of the modelDescription.xml)"
#endif

#define MAX_N 16

enum {
    VR_TIME = 0, VR_N = 1, VR_U = 2, VR_Y = 3, VR_GAIN = 4, VR_X32_IN = 5, VR_X32_OUT = 6,
    VR_I8_IN = 7, VR_U8_IN, VR_I16_IN, VR_U16_IN, VR_I32_IN, VR_U32_IN, VR_I64_IN, VR_U64_IN,
    VR_I8_OUT = 15, VR_U8_OUT, VR_I16_OUT, VR_U16_OUT, VR_I32_OUT, VR_U32_OUT, VR_I64_OUT,
    VR_U64_OUT,
    VR_B_IN = 23, VR_B_OUT = 24, VR_E_IN = 25, VR_E_OUT = 26, VR_LABEL = 27, VR_CHECKSUM = 28,
    VR_STOP_AT = 29, VR_STEPS = 30, VR_LATE = 31, VR_S_IN = 32, VR_S_OUT = 33
};

typedef struct {
    double time, gain, u[MAX_N], stop_at, steps;
    uint64_t n;
    float x32;
    int8_t i8; uint8_t u8; int16_t i16; uint16_t u16; int32_t i32; uint32_t u32;
    int64_t i64; uint64_t u64;
    bool b, late, configuring;
    int64_t e;
    char label[64], s_in[64];
} State;

typedef struct {
    State s;
    fmi3InstanceEnvironment environment;
    fmi3LogMessageCallback log;
    char s_out[128];  /* label + s_in, valid until the next call */
} Instance;

static fmi3Status fail(Instance *inst, const char *text)
{
    if (inst != NULL && inst->log != NULL)
        inst->log(inst->environment, fmi3Error, "logStatusError", text);
    return fmi3Error;
}

static double checksum(const State *s)
{
    return (double)s->i8 + 10.0 * s->u8 + 100.0 * s->i16 + 1e3 * s->u16 + 1e4 * s->i32
           + 1e5 * s->u32 + 1e6 * (double)s->i64 + 1e7 * (double)s->u64 + 1e9 * s->b
           + 1e10 * (double)s->e + 1e11 * (double)strlen(s->label);
}

static void defaults(State *s)
{
    memset(s, 0, sizeof *s);
    s->n = 3; s->gain = 2.0; s->u[0] = 1.0; s->u[1] = 2.0; s->u[2] = 3.0; s->x32 = 0.5f;
    s->i8 = 1; s->u8 = 2; s->i16 = 3; s->u16 = 4; s->i32 = 5; s->u32 = 6; s->i64 = 7; s->u64 = 8;
    s->e = 1; s->stop_at = 1e300;
    strcpy(s->label, "abc");
    strcpy(s->s_in, "x");
}

/* ------------------------------------------------------------------ lifecycle */
const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean on, size_t n,
                               const fmi3String categories[])
{
    (void)on; (void)n; (void)categories;
    return instance == NULL ? fmi3Error : fmi3OK;
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String name, fmi3String token, fmi3String resources,
                                         fmi3Boolean visible, fmi3Boolean logging,
                                         fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference required[], size_t nRequired,
                                         fmi3InstanceEnvironment environment,
                                         fmi3LogMessageCallback log,
                                         fmi3IntermediateUpdateCallback intermediateUpdate)
{
    Instance *inst;
    (void)name; (void)resources; (void)visible; (void)logging; (void)required; (void)nRequired;
    (void)intermediateUpdate;
    if (token == NULL || strcmp(token, FMU_TOKEN) != 0 || eventModeUsed || earlyReturnAllowed)
        return NULL; /* this FMU has neither event mode nor early return */
    inst = (Instance *)calloc(1, sizeof *inst);
    if (inst == NULL) return NULL;
    inst->environment = environment;
    inst->log = log;
    defaults(&inst->s);
    return inst;
}

void fmi3FreeInstance(fmi3Instance instance) { free(instance); }

fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance)
{
    if (instance == NULL) return fmi3Error;
    ((Instance *)instance)->s.configuring = true;
    return fmi3OK;
}

fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance)
{
    if (instance == NULL) return fmi3Error;
    ((Instance *)instance)->s.configuring = false;
    return fmi3OK;
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined,
                                       fmi3Float64 tolerance, fmi3Float64 startTime,
                                       fmi3Boolean stopTimeDefined, fmi3Float64 stopTime)
{
    (void)toleranceDefined; (void)tolerance; (void)stopTimeDefined; (void)stopTime;
    if (instance == NULL) return fmi3Error;
    ((Instance *)instance)->s.time = startTime;
    return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) { return instance ? fmi3OK : fmi3Error; }
fmi3Status fmi3Terminate(fmi3Instance instance) { return instance ? fmi3OK : fmi3Error; }

fmi3Status fmi3Reset(fmi3Instance instance)
{
    if (instance == NULL) return fmi3Error;
    defaults(&((Instance *)instance)->s);
    return fmi3OK;
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 t, fmi3Float64 h,
                      fmi3Boolean noSetPrior, fmi3Boolean *eventHandlingNeeded,
                      fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn,
                      fmi3Float64 *lastSuccessfulTime)
{
    Instance *inst = (Instance *)instance;
    (void)noSetPrior;
    if (inst == NULL || !(h > 0.0)) return fmi3Error;
    *eventHandlingNeeded = fmi3False;
    *earlyReturn = fmi3False;
    if (t >= inst->s.stop_at) {  /* the known time: stop here, without stepping */
        *terminateSimulation = fmi3True;
        *lastSuccessfulTime = t;
        return fmi3OK;
    }
    *terminateSimulation = fmi3False;
    inst->s.time = t + h;
    inst->s.steps += 1.0;
    *lastSuccessfulTime = inst->s.late ? t : t + h;
    return fmi3OK;
}

/* ------------------------------------------------------------------ values */
#define CHECK(inst, vr, nvr, values) \
    if ((inst) == NULL || ((nvr) > 0 && ((vr) == NULL || (values) == NULL))) return fmi3Error

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          fmi3Float64 values[], size_t nValues)
{
    Instance *inst = (Instance *)instance;
    size_t i, j, k = 0;
    CHECK(inst, vr, nvr, values);
    for (i = 0; i < nvr; ++i) {
        switch (vr[i]) {
        case VR_TIME: if (k >= nValues) return fail(inst, "too few values"); values[k++] = inst->s.time; break;
        case VR_GAIN: if (k >= nValues) return fail(inst, "too few values"); values[k++] = inst->s.gain; break;
        case VR_STOP_AT: if (k >= nValues) return fail(inst, "too few values"); values[k++] = inst->s.stop_at; break;
        case VR_STEPS: if (k >= nValues) return fail(inst, "too few values"); values[k++] = inst->s.steps; break;
        case VR_CHECKSUM: if (k >= nValues) return fail(inst, "too few values"); values[k++] = checksum(&inst->s); break;
        case VR_U: case VR_Y:
            if (k + inst->s.n > nValues) return fail(inst, "fmi3GetFloat64: too few values for the array");
            for (j = 0; j < inst->s.n; ++j)
                values[k++] = vr[i] == VR_U ? inst->s.u[j] : inst->s.gain * inst->s.u[j];
            break;
        default: return fail(inst, "fmi3GetFloat64: no such Float64 variable");
        }
    }
    return k == nValues ? fmi3OK : fail(inst, "fmi3GetFloat64: nValues does not match");
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          const fmi3Float64 values[], size_t nValues)
{
    Instance *inst = (Instance *)instance;
    size_t i, j, k = 0;
    CHECK(inst, vr, nvr, values);
    for (i = 0; i < nvr; ++i) {
        if (vr[i] == VR_U) {
            if (k + inst->s.n > nValues) return fail(inst, "fmi3SetFloat64: too few values for u");
            for (j = 0; j < inst->s.n; ++j) inst->s.u[j] = values[k++];
            continue;
        }
        if (k >= nValues) return fail(inst, "fmi3SetFloat64: too few values");
        switch (vr[i]) {
        case VR_GAIN: inst->s.gain = values[k++]; break;
        case VR_STOP_AT: inst->s.stop_at = values[k++]; break;
        default: return fail(inst, "fmi3SetFloat64: not a Float64 parameter or input");
        }
    }
    return k == nValues ? fmi3OK : fail(inst, "fmi3SetFloat64: nValues does not match");
}

fmi3Status fmi3GetFloat32(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          fmi3Float32 values[], size_t nValues)
{
    Instance *inst = (Instance *)instance;
    size_t i;
    CHECK(inst, vr, nvr, values);
    if (nvr != nValues) return fail(inst, "fmi3GetFloat32: scalars only");
    for (i = 0; i < nvr; ++i) {
        if (vr[i] == VR_X32_IN) values[i] = inst->s.x32;
        else if (vr[i] == VR_X32_OUT) values[i] = 3.0f * inst->s.x32;
        else return fail(inst, "fmi3GetFloat32: no such Float32 variable");
    }
    return fmi3OK;
}

fmi3Status fmi3SetFloat32(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          const fmi3Float32 values[], size_t nValues)
{
    Instance *inst = (Instance *)instance;
    size_t i;
    CHECK(inst, vr, nvr, values);
    if (nvr != nValues) return fail(inst, "fmi3SetFloat32: scalars only");
    for (i = 0; i < nvr; ++i) {
        if (vr[i] != VR_X32_IN) return fail(inst, "fmi3SetFloat32: not a Float32 input");
        inst->s.x32 = values[i];
    }
    return fmi3OK;
}

/* the integer types: <T>_in settable, <T>_out = <T>_in + 1 in type T */
#define INTEGER_ACCESS(T, CT, FIELD, VR_IN, VR_OUT)                                            \
fmi3Status fmi3Get##T(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,        \
                      CT values[], size_t nValues)                                             \
{                                                                                              \
    Instance *inst = (Instance *)instance;                                                     \
    size_t i;                                                                                  \
    CHECK(inst, vr, nvr, values);                                                              \
    if (nvr != nValues) return fail(inst, "fmi3Get" #T ": scalars only");                      \
    for (i = 0; i < nvr; ++i) {                                                                \
        if (vr[i] == VR_IN) values[i] = inst->s.FIELD;                                         \
        else if (vr[i] == VR_OUT) values[i] = (CT)(inst->s.FIELD + (CT)1);                     \
        else if (VR_IN == VR_U64_IN && vr[i] == VR_N) values[i] = (CT)inst->s.n;               \
        else if (VR_IN == VR_I64_IN && vr[i] == VR_E_IN) values[i] = (CT)inst->s.e;            \
        else if (VR_IN == VR_I64_IN && vr[i] == VR_E_OUT) values[i] = (CT)inst->s.e;           \
        else return fail(inst, "fmi3Get" #T ": no such variable");                             \
    }                                                                                          \
    return fmi3OK;                                                                             \
}                                                                                              \
fmi3Status fmi3Set##T(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,        \
                      const CT values[], size_t nValues)                                       \
{                                                                                              \
    Instance *inst = (Instance *)instance;                                                     \
    size_t i;                                                                                  \
    CHECK(inst, vr, nvr, values);                                                              \
    if (nvr != nValues) return fail(inst, "fmi3Set" #T ": scalars only");                      \
    for (i = 0; i < nvr; ++i) {                                                                \
        if (vr[i] == VR_IN) inst->s.FIELD = values[i];                                         \
        else if (VR_IN == VR_U64_IN && vr[i] == VR_N) {                                        \
            if (!inst->s.configuring) return fail(inst, "n is set in configuration mode only");\
            if (values[i] < 1 || values[i] > MAX_N) return fail(inst, "n out of 1..16");       \
            inst->s.n = (uint64_t)values[i];                                                   \
        }                                                                                      \
        else if (VR_IN == VR_I64_IN && vr[i] == VR_E_IN) inst->s.e = (int64_t)values[i];       \
        else return fail(inst, "fmi3Set" #T ": not an input of this type");                    \
    }                                                                                          \
    return fmi3OK;                                                                             \
}

INTEGER_ACCESS(Int8, fmi3Int8, i8, VR_I8_IN, VR_I8_OUT)
INTEGER_ACCESS(UInt8, fmi3UInt8, u8, VR_U8_IN, VR_U8_OUT)
INTEGER_ACCESS(Int16, fmi3Int16, i16, VR_I16_IN, VR_I16_OUT)
INTEGER_ACCESS(UInt16, fmi3UInt16, u16, VR_U16_IN, VR_U16_OUT)
INTEGER_ACCESS(Int32, fmi3Int32, i32, VR_I32_IN, VR_I32_OUT)
INTEGER_ACCESS(UInt32, fmi3UInt32, u32, VR_U32_IN, VR_U32_OUT)
INTEGER_ACCESS(Int64, fmi3Int64, i64, VR_I64_IN, VR_I64_OUT)
INTEGER_ACCESS(UInt64, fmi3UInt64, u64, VR_U64_IN, VR_U64_OUT)

fmi3Status fmi3GetBoolean(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          fmi3Boolean values[], size_t nValues)
{
    Instance *inst = (Instance *)instance;
    size_t i;
    CHECK(inst, vr, nvr, values);
    if (nvr != nValues) return fail(inst, "fmi3GetBoolean: scalars only");
    for (i = 0; i < nvr; ++i) {
        if (vr[i] == VR_B_IN) values[i] = inst->s.b;
        else if (vr[i] == VR_B_OUT) values[i] = !inst->s.b;
        else if (vr[i] == VR_LATE) values[i] = inst->s.late;
        else return fail(inst, "fmi3GetBoolean: no such variable");
    }
    return fmi3OK;
}

fmi3Status fmi3SetBoolean(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          const fmi3Boolean values[], size_t nValues)
{
    Instance *inst = (Instance *)instance;
    size_t i;
    CHECK(inst, vr, nvr, values);
    if (nvr != nValues) return fail(inst, "fmi3SetBoolean: scalars only");
    for (i = 0; i < nvr; ++i) {
        if (vr[i] == VR_B_IN) inst->s.b = values[i];
        else if (vr[i] == VR_LATE) inst->s.late = values[i];
        else return fail(inst, "fmi3SetBoolean: not a Boolean input");
    }
    return fmi3OK;
}

fmi3Status fmi3GetString(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                         fmi3String values[], size_t nValues)
{
    Instance *inst = (Instance *)instance;
    size_t i;
    CHECK(inst, vr, nvr, values);
    if (nvr != nValues) return fail(inst, "fmi3GetString: scalars only");
    for (i = 0; i < nvr; ++i) {
        if (vr[i] == VR_LABEL) values[i] = inst->s.label;
        else if (vr[i] == VR_S_IN) values[i] = inst->s.s_in;
        else if (vr[i] == VR_S_OUT) {
            snprintf(inst->s_out, sizeof inst->s_out, "%s%s", inst->s.label, inst->s.s_in);
            values[i] = inst->s_out;
        }
        else return fail(inst, "fmi3GetString: no such variable");
    }
    return fmi3OK;
}

fmi3Status fmi3SetString(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                         const fmi3String values[], size_t nValues)
{
    Instance *inst = (Instance *)instance;
    size_t i;
    CHECK(inst, vr, nvr, values);
    if (nvr != nValues) return fail(inst, "fmi3SetString: scalars only");
    for (i = 0; i < nvr; ++i) {
        char *into = vr[i] == VR_LABEL ? inst->s.label : vr[i] == VR_S_IN ? inst->s.s_in : NULL;
        if (into == NULL || values[i] == NULL || strlen(values[i]) >= sizeof inst->s.label)
            return fail(inst, "fmi3SetString: not the label or s_in, or too long");
        strcpy(into, values[i]);
    }
    return fmi3OK;
}

/* ------------------------------------------------------------------ FMU state */
fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *state)
{
    State *copy;
    if (instance == NULL || state == NULL) return fmi3Error;
    copy = *state != NULL ? (State *)*state : (State *)malloc(sizeof *copy);
    if (copy == NULL) return fmi3Error;
    *copy = ((Instance *)instance)->s;
    *state = copy;
    return fmi3OK;
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState state)
{
    if (instance == NULL || state == NULL) return fmi3Error;
    ((Instance *)instance)->s = *(State *)state;
    return fmi3OK;
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *state)
{
    if (instance == NULL || state == NULL) return fmi3Error;
    free(*state);
    *state = NULL;
    return fmi3OK;
}

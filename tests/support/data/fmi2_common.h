/*
 * The FMI 2.0 co-simulation boilerplate of the Real-only foreign test blocks
 * (foreign_msd/MassSpringDamper.c, foreign_msd/PIController.c, ForeignBaseline.c): instances
 * holding the Real variables v[] by value reference, get/set by value reference, and every
 * other fmi2 function fmpy binds (the unsupported ones return fmi2Error with a log message). The model file defines, before including this one:
 *
 *   N_VARIABLES, FIRST_OUTPUT       variables v[0..N_VARIABLES), settable below FIRST_OUTPUT
 *   DEFAULTS[FIRST_OUTPUT]          the start values of the model description
 *   N_STATES                        doubles of model state (s[]), >= 1
 *   model_initialize(v, s)          at fmi2ExitInitializationMode: the state from v
 *   model_outputs(v, s)             the outputs v[FIRST_OUTPUT..] from the inputs and state
 *   model_step(v, s, h)             advance the state by h seconds (inputs held)
 *
 * The tests (tests/support/foreign_msd.py, tests/system/test_replace_foreign.py) compile each model with gcc
 * against fmpy's FMI 2.0 headers (-DFMU_GUID) and write its modelDescription.xml (value
 * reference = index in v[]).
 */

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

#ifndef FMU_GUID
#error "compile with -DFMU_GUID=\"{...}\" (the GUID of the modelDescription.xml)"
#endif

typedef struct {
    double v[N_VARIABLES];
    double s[N_STATES];
    fmi2CallbackFunctions callbacks;
    char name[64];
} Instance;

static void log_error(Instance *inst, const char *text)
{
    if (inst->callbacks.logger != NULL)
        inst->callbacks.logger(inst->callbacks.componentEnvironment, inst->name, fmi2Error,
                               "logStatusError", "%s", text);
}

static void reset(Instance *inst)
{
    memcpy(inst->v, DEFAULTS, sizeof DEFAULTS);
    memset(inst->s, 0, sizeof inst->s);
    model_initialize(inst->v, inst->s);
    model_outputs(inst->v, inst->s);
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
    if (inst == NULL) return NULL;
    inst->callbacks = *functions;
    strncpy(inst->name, name != NULL ? name : "?", sizeof inst->name - 1);
    reset(inst);
    return inst;
}

void fmi2FreeInstance(fmi2Component c) { free(c); }

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean a, fmi2Real b, fmi2Real t0,
                               fmi2Boolean d, fmi2Real t1)
{
    (void)a; (void)b; (void)t0; (void)d; (void)t1;
    return c == NULL ? fmi2Error : fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) { return c == NULL ? fmi2Error : fmi2OK; }

fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    Instance *inst = (Instance *)c;
    if (inst == NULL) return fmi2Error;
    model_initialize(inst->v, inst->s);  /* from the parameters set before */
    model_outputs(inst->v, inst->s);
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) { return c == NULL ? fmi2Error : fmi2OK; }

fmi2Status fmi2Reset(fmi2Component c)
{
    if (c == NULL) return fmi2Error;
    reset((Instance *)c);
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[])
{
    Instance *inst = (Instance *)c;
    size_t i;
    if (inst == NULL || (nvr > 0 && (vr == NULL || value == NULL))) return fmi2Error;
#ifndef LATE_OUTPUTS  /* (defined: the outputs of the last doStep, one step late) */
    model_outputs(inst->v, inst->s);  /* direct feedthrough: from the inputs as set now */
#endif
    for (i = 0; i < nvr; ++i) {
        if (vr[i] >= N_VARIABLES) {
            log_error(inst, "fmi2GetReal: unknown value reference");
            return fmi2Error;
        }
        value[i] = inst->v[vr[i]];
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[])
{
    Instance *inst = (Instance *)c;
    size_t i;
    if (inst == NULL || (nvr > 0 && (vr == NULL || value == NULL))) return fmi2Error;
    for (i = 0; i < nvr; ++i) {
        if (vr[i] >= FIRST_OUTPUT) {
            log_error(inst, "fmi2SetReal: not a parameter or input");
            return fmi2Error;
        }
        if (!isfinite(value[i])) {
            log_error(inst, "fmi2SetReal: value is not finite");
            return fmi2Error;
        }
        inst->v[vr[i]] = value[i];
    }
    return fmi2OK;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetPrior)
{
    Instance *inst = (Instance *)c;
    (void)t; (void)noSetPrior;
    if (inst == NULL || !(h > 0.0)) return fmi2Error;
#ifdef REFUSE_STEPS_BELOW  /* (defined [s]: a shorter doStep fails, as a block with a minimum step) */
    if (h < REFUSE_STEPS_BELOW) {
        log_error(inst, "fmi2DoStep: the step is shorter than REFUSE_STEPS_BELOW");
        return fmi2Error;
    }
#endif
    model_step(inst->v, inst->s, h);
    model_outputs(inst->v, inst->s);
    return fmi2OK;
}

/* ------------------------------------------------- what these FMUs do not support */
static fmi2Status unsupported(fmi2Component c, const char *function)
{
    if (c != NULL) log_error((Instance *)c, function);
    return fmi2Error;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[])
{ (void)vr; (void)v; return n == 0 ? fmi2OK : unsupported(c, "no Integer variables"); }
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[])
{ (void)vr; (void)v; return n == 0 ? fmi2OK : unsupported(c, "no Integer variables"); }
fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[])
{ (void)vr; (void)v; return n == 0 ? fmi2OK : unsupported(c, "no Boolean variables"); }
fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[])
{ (void)vr; (void)v; return n == 0 ? fmi2OK : unsupported(c, "no Boolean variables"); }
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[])
{ (void)vr; (void)v; return n == 0 ? fmi2OK : unsupported(c, "no String variables"); }
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[])
{ (void)vr; (void)v; return n == 0 ? fmi2OK : unsupported(c, "no String variables"); }
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s)
{ (void)s; return unsupported(c, "no FMU state"); }
fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s)
{ (void)s; return unsupported(c, "no FMU state"); }
fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s)
{ (void)s; return unsupported(c, "no FMU state"); }
fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *n)
{ (void)s; (void)n; return unsupported(c, "no FMU state"); }
fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n)
{ (void)s; (void)b; (void)n; return unsupported(c, "no FMU state"); }
fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate *s)
{ (void)b; (void)n; (void)s; return unsupported(c, "no FMU state"); }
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
{ (void)k; (void)v; return unsupported(c, "no status"); }
fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind k, fmi2Real *v)
{ (void)k; (void)v; return unsupported(c, "no status"); }
fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind k, fmi2Integer *v)
{ (void)k; (void)v; return unsupported(c, "no status"); }
fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind k, fmi2Boolean *v)
{ (void)k; (void)v; return unsupported(c, "no status"); }
fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind k, fmi2String *v)
{ (void)k; (void)v; return unsupported(c, "no status"); }

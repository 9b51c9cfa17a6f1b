/*
 * ForeignBaseline: the baseline boundary control of eqs 67-69 (fmus/controller/laws.py,
 * BaselineLaw in derivative mode 0) as a native FMI 2.0 co-simulation FMU that does NOT match
 * the published interface name for name, as an export from another tool might not:
 *
 *   - it reads only the 9 measurements the law uses (not gamma_tip, gamma_tip_dot);
 *   - the hub angle input is "y_meas", not "theta";
 *   - its parameters are Kp, Kp1..Kp4 (k, k1..k4), varrho1..3 (varrho[1..3]), theta_ref
 *     (theta_d), K_design, M_design, EI_design, J_design, Ih_design; their defaults are NOT
 *     the paper's gains, so only a system whose bindings reach them runs the paper's loop.
 *
 * tests/test_replace_foreign.py compiles it (gcc -ffp-contract=off, fmpy's FMI 2.0 headers,
 * -DFMU_GUID) and writes its modelDescription.xml; the value references below are that test's
 * VARIABLES table, in order. The arithmetic is the same sequence of IEEE operations as
 * laws.sliding_variables / laws.model_based_terms / BaselineLaw.evaluate, so the commands are
 * bit-identical to the project's BaselineController.
 */

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

#ifndef FMU_GUID
#error "compile with -DFMU_GUID=\"{...}\" (the GUID of the modelDescription.xml)"
#endif

enum {
    /* parameters */
    KP, KP1, KP2, KP3, KP4, VARRHO1, VARRHO2, VARRHO3, THETA_REF,
    K_DESIGN, M_DESIGN, EI_DESIGN, J_DESIGN, IH_DESIGN,
    /* inputs */
    Y_MEAS, THETA_DOT, GAMMA_SLOPE, GAMMA_SLOPE_DOT, ALPHA, ALPHA_DOT, ALPHA_SLOPE,
    ALPHA_SLOPE_DOT, X_TIP_DOT,
    /* outputs */
    U1, U2, U3,
    N_VARIABLES
};
#define FIRST_OUTPUT U1

/* the FMU's own defaults (the start values of its model description) */
static const double DEFAULTS[FIRST_OUTPUT] = {
    20.0, 40.0, 100.0, 200.0, 2.0, 0.25, 0.25, 0.5, 1.0,
    2.0, 2.0, 10.0, 0.1, 1.0,
    0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
};

typedef struct {
    double v[N_VARIABLES];
    fmi2CallbackFunctions callbacks;
    char name[64];
} Instance;

static void log_error(Instance *inst, const char *text)
{
    if (inst->callbacks.logger != NULL)
        inst->callbacks.logger(inst->callbacks.componentEnvironment, inst->name, fmi2Error,
                               "logStatusError", "%s", text);
}

static double sgn(double x) { return (double)((x > 0.0) - (x < 0.0)); }

/* u_i = b_i - sgn(varpi_i) varrho_i, b_i and varpi_i as in fmus/controller/laws.py */
static void commands(double *v)
{
    double e = v[Y_MEAS] - v[THETA_REF];
    double varpi1 = v[X_TIP_DOT] - v[ALPHA] + v[GAMMA_SLOPE];
    double varpi2 = v[ALPHA_DOT] + v[ALPHA_SLOPE];
    double varpi3 = e + v[THETA_DOT];
    double b1 = -v[K_DESIGN] * (v[ALPHA] - v[GAMMA_SLOPE])
                + v[M_DESIGN] * (v[ALPHA_DOT] - v[GAMMA_SLOPE_DOT]) - v[KP] * varpi1;
    double b2 = -v[KP1] * varpi2 + v[EI_DESIGN] * v[ALPHA_SLOPE] - v[J_DESIGN] * v[ALPHA_SLOPE_DOT];
    double b3 = -v[KP2] * varpi3 - v[KP3] * e - v[IH_DESIGN] * v[THETA_DOT] - v[KP4] * v[THETA_DOT];
    v[U1] = b1 - sgn(varpi1) * v[VARRHO1];
    v[U2] = b2 - sgn(varpi2) * v[VARRHO2];
    v[U3] = b3 - sgn(varpi3) * v[VARRHO3];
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
    memcpy(inst->v, DEFAULTS, sizeof DEFAULTS);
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
fmi2Status fmi2ExitInitializationMode(fmi2Component c) { return c == NULL ? fmi2Error : fmi2OK; }
fmi2Status fmi2Terminate(fmi2Component c) { return c == NULL ? fmi2Error : fmi2OK; }

fmi2Status fmi2Reset(fmi2Component c)
{
    if (c == NULL) return fmi2Error;
    memcpy(((Instance *)c)->v, DEFAULTS, sizeof DEFAULTS);
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[])
{
    Instance *inst = (Instance *)c;
    size_t i;
    if (inst == NULL || (nvr > 0 && (vr == NULL || value == NULL))) return fmi2Error;
    commands(inst->v);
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
    (void)t; (void)noSetPrior;
    return c == NULL || !(h > 0.0) ? fmi2Error : fmi2OK; /* no state: nothing to advance */
}

/* ------------------------------------------------- what this FMU does not support */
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

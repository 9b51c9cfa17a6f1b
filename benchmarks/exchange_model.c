/*
 * One C model exported both as an FMI 2.0 and as an FMI 3.0 co-simulation FMU, for
 * benchmarks/fmi3_exchange.py (the cost per exchanged value of FMI 3.0 vs FMI 2.0 in the
 * compiled step loop): compiled with -DEXCHANGE_FMI=2 or 3, -DEXCHANGE_N=<values>,
 * -DEXCHANGE_TOKEN=\"{...}\"; the functions not defined here are tests/support/fmi3_harness.py's stubs.
 *
 *   u_i  Float64 (Real) inputs, value references 0 .. N-1
 *   y_i  Float64 (Real) outputs, value references N .. 2N-1: the state, no direct feedthrough
 *   doStep: y_i = 0.5 (y_i + u_i) + 1e-3 (moves every step, stays bounded)
 */

#include <stdbool.h>
#include <stdlib.h>
#include <string.h>

#if EXCHANGE_FMI == 3
#include "fmi3Functions.h"
#else
#include "fmi2Functions.h"
#endif

#define N EXCHANGE_N

typedef struct {
    double u[N], y[N];
} Model;

static Model *model_new(const char *token)
{
    if (token == NULL || strcmp(token, EXCHANGE_TOKEN) != 0)
        return NULL;
    return (Model *)calloc(1, sizeof(Model));
}

static int model_get(const Model *m, const unsigned int vr[], size_t nvr, double values[])
{
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] >= 2 * N)
            return 0;
        values[i] = vr[i] < N ? m->u[vr[i]] : m->y[vr[i] - N];
    }
    return 1;
}

static int model_set(Model *m, const unsigned int vr[], size_t nvr, const double values[])
{
    for (size_t i = 0; i < nvr; i++) {
        if (vr[i] >= N)
            return 0;
        m->u[vr[i]] = values[i];
    }
    return 1;
}

static void model_step(Model *m)
{
    for (size_t i = 0; i < N; i++)
        m->y[i] = 0.5 * (m->y[i] + m->u[i]) + 1e-3;
}

#if EXCHANGE_FMI == 3
const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Instance fmi3InstantiateCoSimulation(fmi3String name, fmi3String token, fmi3String resources,
                                         fmi3Boolean visible, fmi3Boolean logging,
                                         fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference required[], size_t nRequired,
                                         fmi3InstanceEnvironment environment,
                                         fmi3LogMessageCallback log,
                                         fmi3IntermediateUpdateCallback intermediateUpdate)
{
    (void)name; (void)resources; (void)visible; (void)logging; (void)eventModeUsed;
    (void)earlyReturnAllowed; (void)required; (void)nRequired; (void)environment; (void)log;
    (void)intermediateUpdate;
    return model_new(token);
}

void fmi3FreeInstance(fmi3Instance instance) { free(instance); }

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined,
                                       fmi3Float64 tolerance, fmi3Float64 startTime,
                                       fmi3Boolean stopTimeDefined, fmi3Float64 stopTime)
{
    (void)toleranceDefined; (void)tolerance; (void)startTime; (void)stopTimeDefined;
    (void)stopTime;
    return instance ? fmi3OK : fmi3Error;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) { return instance ? fmi3OK : fmi3Error; }
fmi3Status fmi3Terminate(fmi3Instance instance) { return instance ? fmi3OK : fmi3Error; }

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          fmi3Float64 values[], size_t nValues)
{
    if (instance == NULL || nValues != nvr) return fmi3Error; /* scalars only */
    return model_get(instance, vr, nvr, values) ? fmi3OK : fmi3Error;
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          const fmi3Float64 values[], size_t nValues)
{
    if (instance == NULL || nValues != nvr) return fmi3Error;
    return model_set(instance, vr, nvr, values) ? fmi3OK : fmi3Error;
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 t, fmi3Float64 h,
                      fmi3Boolean noSetPrior, fmi3Boolean *eventHandlingNeeded,
                      fmi3Boolean *terminateSimulation, fmi3Boolean *earlyReturn,
                      fmi3Float64 *lastSuccessfulTime)
{
    (void)noSetPrior;
    if (instance == NULL) return fmi3Error;
    model_step(instance);
    *eventHandlingNeeded = fmi3False;
    *terminateSimulation = fmi3False;
    *earlyReturn = fmi3False;
    *lastSuccessfulTime = t + h;
    return fmi3OK;
}
#else
const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid,
                              fmi2String resources, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean logging)
{
    (void)name; (void)resources; (void)functions; (void)visible; (void)logging;
    return type == fmi2CoSimulation ? model_new(guid) : NULL;
}

void fmi2FreeInstance(fmi2Component c) { free(c); }

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    (void)toleranceDefined; (void)tolerance; (void)startTime; (void)stopTimeDefined;
    (void)stopTime;
    return c ? fmi2OK : fmi2Error;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) { return c ? fmi2OK : fmi2Error; }
fmi2Status fmi2ExitInitializationMode(fmi2Component c) { return c ? fmi2OK : fmi2Error; }
fmi2Status fmi2Terminate(fmi2Component c) { return c ? fmi2OK : fmi2Error; }

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real values[])
{
    if (c == NULL) return fmi2Error;
    return model_get(c, vr, nvr, values) ? fmi2OK : fmi2Error;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real values[])
{
    if (c == NULL) return fmi2Error;
    return model_set(c, vr, nvr, values) ? fmi2OK : fmi2Error;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real h, fmi2Boolean noSetPrior)
{
    (void)t; (void)h; (void)noSetPrior;
    if (c == NULL) return fmi2Error;
    model_step(c);
    return fmi2OK;
}
#endif

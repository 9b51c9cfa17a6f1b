/*
 * Fmi3Baseline: the baseline boundary control of eqs 67-69 (fmus/controller/laws.py,
 * BaselineLaw in derivative mode 0) as a native FMI 3.0 co-simulation FMU: the FMI 3.0 twin
 * of tests/data/ForeignBaseline.c, with its interface (its names, its 9 measurements, its
 * defaults that are not the paper's) and its arithmetic (both tests/data/baseline_law.h's),
 * the same sequence of IEEE operations
 * as the project's BaselineController, so swapped into the baseline system it gives the same
 * trajectory.
 *
 * tests/master/test_fmi3_loop.py compiles it (gcc -ffp-contract=off, fmpy's FMI 3.0 headers,
 * -DFMU_TOKEN; tests/support/fmi3_harness.py adds the FMI 3.0 functions not defined here as stubs
 * returning fmi3Error) and writes its modelDescription.xml: the value references below are
 * tests/system/test_replace_foreign.py's VARIABLES table in order, then the independent "time".
 */

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"

#ifndef FMU_TOKEN
#error "compile with -DFMU_TOKEN=\"{...}\" (the instantiationToken of the modelDescription.xml)"
#endif

#include "../baseline_law.h"  /* the variables, the defaults and the law: commands(v) */
enum { TIME = BASELINE_VARIABLES, N_VARIABLES };  /* then the independent variable */

typedef struct {
    double v[N_VARIABLES];
    fmi3InstanceEnvironment environment;
    fmi3LogMessageCallback log;
} Instance;

static fmi3Status fail(Instance *inst, const char *text)
{
    if (inst != NULL && inst->log != NULL)
        inst->log(inst->environment, fmi3Error, "logStatusError", text);
    return fmi3Error;
}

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
        return NULL;
    inst = (Instance *)calloc(1, sizeof *inst);
    if (inst == NULL) return NULL;
    inst->environment = environment;
    inst->log = log;
    memcpy(inst->v, DEFAULTS, sizeof DEFAULTS);
    return inst;
}

void fmi3FreeInstance(fmi3Instance instance) { free(instance); }

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined,
                                       fmi3Float64 tolerance, fmi3Float64 startTime,
                                       fmi3Boolean stopTimeDefined, fmi3Float64 stopTime)
{
    (void)toleranceDefined; (void)tolerance; (void)stopTimeDefined; (void)stopTime;
    if (instance == NULL) return fmi3Error;
    ((Instance *)instance)->v[TIME] = startTime;
    return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance) { return instance ? fmi3OK : fmi3Error; }
fmi3Status fmi3Terminate(fmi3Instance instance) { return instance ? fmi3OK : fmi3Error; }

fmi3Status fmi3Reset(fmi3Instance instance)
{
    if (instance == NULL) return fmi3Error;
    memcpy(((Instance *)instance)->v, DEFAULTS, sizeof DEFAULTS);
    return fmi3OK;
}

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          fmi3Float64 values[], size_t nValues)
{
    Instance *inst = (Instance *)instance;
    size_t i;
    if (inst == NULL || (nvr > 0 && (vr == NULL || values == NULL))) return fmi3Error;
    if (nvr != nValues) return fail(inst, "fmi3GetFloat64: this FMU has scalars only");
#ifndef LATE_OUTPUTS  /* (defined: the commands of the last doStep, one step late) */
    commands(inst->v);  /* direct feedthrough: from the measurements as set now */
#endif
    for (i = 0; i < nvr; ++i) {
        if (vr[i] >= N_VARIABLES) return fail(inst, "fmi3GetFloat64: unknown value reference");
        values[i] = inst->v[vr[i]];
    }
    return fmi3OK;
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference vr[], size_t nvr,
                          const fmi3Float64 values[], size_t nValues)
{
    Instance *inst = (Instance *)instance;
    size_t i;
    if (inst == NULL || (nvr > 0 && (vr == NULL || values == NULL))) return fmi3Error;
    if (nvr != nValues) return fail(inst, "fmi3SetFloat64: this FMU has scalars only");
    for (i = 0; i < nvr; ++i) {
        if (vr[i] >= FIRST_OUTPUT) return fail(inst, "fmi3SetFloat64: not a parameter or input");
        if (!isfinite(values[i])) return fail(inst, "fmi3SetFloat64: value is not finite");
        inst->v[vr[i]] = values[i];
    }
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
    *terminateSimulation = fmi3False;
    *earlyReturn = fmi3False;
    inst->v[TIME] = t + h;  /* no state: nothing else to advance */
#ifdef LATE_OUTPUTS
    commands(inst->v);
#endif
    *lastSuccessfulTime = t + h;
    return fmi3OK;
}

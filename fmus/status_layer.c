/* The FMI status layer of the project's pythonfmu FMUs (built by fmus/status_layer.py).
 *
 * pythonfmu 0.7's C wrapper returns fmi2OK from every call whose Python method returns (it has
 * no other status than fmi2Fatal, for an escaped exception, and fmi2Discard from a doStep that
 * returns False), and passes the Python side's log messages to the host's logger only when the
 * instance was created with loggingOn = fmi2True. This library is the FMU's binary; it loads
 * pythonfmu's unchanged library from beside it (PYTHONFMU_LIBRARY) and forwards every FMI call
 * to it, with two differences that make a Python block behave as its C twin
 * (native/common/fmi2_block.c):
 *
 *   - pythonfmu's instance always logs (loggingOn = fmi2True); messages of status fmi2Warning
 *     and worse reach the host's logger whatever loggingOn and fmi2SetDebugLogging say, the
 *     others only when the host asked for debug logging;
 *   - a call that logged an fmi2Error (or fmi2Fatal) message but would return fmi2OK or
 *     fmi2Warning returns fmi2Error: the adapter (fmus/_fmi/slave.py) logs at error level
 *     exactly when it refuses a call, so the refusal is the call's status.
 *
 * pythonfmu hands a message to the logger as its format string; here it is never formatted,
 * and passed on with every '%' doubled (see log_message).
 *
 * It also keeps pythonfmu's library from corrupting the heap when the process exits (see
 * release_at_exit).
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <pthread.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

#define PYTHONFMU_LIBRARY "libpythonfmu-export.so"

/* pythonfmu's FMI functions, loaded once per process */
static struct {
    fmi2GetTypesPlatformTYPE *GetTypesPlatform;
    fmi2GetVersionTYPE *GetVersion;
    fmi2SetDebugLoggingTYPE *SetDebugLogging;
    fmi2InstantiateTYPE *Instantiate;
    fmi2FreeInstanceTYPE *FreeInstance;
    fmi2SetupExperimentTYPE *SetupExperiment;
    fmi2EnterInitializationModeTYPE *EnterInitializationMode;
    fmi2ExitInitializationModeTYPE *ExitInitializationMode;
    fmi2TerminateTYPE *Terminate;
    fmi2ResetTYPE *Reset;
    fmi2GetRealTYPE *GetReal;
    fmi2GetIntegerTYPE *GetInteger;
    fmi2GetBooleanTYPE *GetBoolean;
    fmi2GetStringTYPE *GetString;
    fmi2SetRealTYPE *SetReal;
    fmi2SetIntegerTYPE *SetInteger;
    fmi2SetBooleanTYPE *SetBoolean;
    fmi2SetStringTYPE *SetString;
    fmi2GetFMUstateTYPE *GetFMUstate;
    fmi2SetFMUstateTYPE *SetFMUstate;
    fmi2FreeFMUstateTYPE *FreeFMUstate;
    fmi2SerializedFMUstateSizeTYPE *SerializedFMUstateSize;
    fmi2SerializeFMUstateTYPE *SerializeFMUstate;
    fmi2DeSerializeFMUstateTYPE *DeSerializeFMUstate;
    fmi2GetDirectionalDerivativeTYPE *GetDirectionalDerivative;
    fmi2SetRealInputDerivativesTYPE *SetRealInputDerivatives;
    fmi2GetRealOutputDerivativesTYPE *GetRealOutputDerivatives;
    fmi2DoStepTYPE *DoStep;
    fmi2CancelStepTYPE *CancelStep;
    fmi2GetStatusTYPE *GetStatus;
    fmi2GetRealStatusTYPE *GetRealStatus;
    fmi2GetIntegerStatusTYPE *GetIntegerStatus;
    fmi2GetBooleanStatusTYPE *GetBooleanStatus;
    fmi2GetStringStatusTYPE *GetStringStatus;
} api;

static pthread_once_t api_once = PTHREAD_ONCE_INIT;
static char api_problem[1024]; /* why pythonfmu's library could not be loaded ("": it was) */

/* pythonfmu's finalizePythonInterpreter: releases its global interpreter keeper (PyState) */
static void (*release_pythonfmu_state)(void);

/* pythonfmu 0.7's library can never be unloaded (its C++ code has STB_GNU_UNIQUE symbols), so
 * its teardown runs at exit, in two steps in the wrong order: exit's handlers first run the C++
 * destructor of its global std::shared_ptr<PyState> (freeing the PyState's block), then its
 * __attribute__((destructor)) assigns nullptr to that destroyed shared_ptr, which decrements
 * the use count inside the freed block: 8 bytes in, where glibc keeps a free chunk's back link.
 * glibc aborts later ("corrupted double-linked list") when a neighbouring block is freed, which
 * depends on the heap's layout: now and then, more often under load. Releasing the PyState
 * through pythonfmu's own call from an exit handler registered after its library was loaded
 * (exit runs handlers in reverse order) happens before both steps, which then see an empty
 * pointer and touch nothing. */
static void release_at_exit(void)
{
    release_pythonfmu_state();
}

typedef struct {
    fmi2Component inner;            /* pythonfmu's instance */
    fmi2CallbackFunctions host;     /* the host's callbacks */
    fmi2CallbackFunctions mine;     /* given to pythonfmu: its logger is log_message */
    int debug_logging;              /* the host's loggingOn / fmi2SetDebugLogging */
    fmi2Status worst;               /* the worst status logged during the current call */
} Layer;

static void load_api(void)
{
    Dl_info self;
    char path[4096];
    char *slash;
    void *library;
    if (dladdr((void *)&load_api, &self) == 0 || self.dli_fname == NULL ||
        strlen(self.dli_fname) + sizeof PYTHONFMU_LIBRARY >= sizeof path) {
        strcpy(api_problem, "cannot find the folder of the FMU's binary");
        return;
    }
    strcpy(path, self.dli_fname);
    slash = strrchr(path, '/');
    strcpy(slash != NULL ? slash + 1 : path, PYTHONFMU_LIBRARY);
    library = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (library == NULL) {
        const char *why = dlerror();
        snprintf(api_problem, sizeof api_problem, "%s", why != NULL ? why : path);
        return;
    }
    /* never closed: pythonfmu's interpreter thread outlives any one instance */
#define LOAD(name)                                                                          \
    if ((*(void **)&api.name = dlsym(library, "fmi2" #name)) == NULL) {                    \
        strcpy(api_problem, "pythonfmu's library has no fmi2" #name);                      \
        return;                                                                             \
    }
    LOAD(GetTypesPlatform) LOAD(GetVersion) LOAD(SetDebugLogging) LOAD(Instantiate)
    LOAD(FreeInstance) LOAD(SetupExperiment) LOAD(EnterInitializationMode)
    LOAD(ExitInitializationMode) LOAD(Terminate) LOAD(Reset) LOAD(GetReal) LOAD(GetInteger)
    LOAD(GetBoolean) LOAD(GetString) LOAD(SetReal) LOAD(SetInteger) LOAD(SetBoolean)
    LOAD(SetString) LOAD(GetFMUstate) LOAD(SetFMUstate) LOAD(FreeFMUstate)
    LOAD(SerializedFMUstateSize) LOAD(SerializeFMUstate) LOAD(DeSerializeFMUstate)
    LOAD(GetDirectionalDerivative) LOAD(SetRealInputDerivatives) LOAD(GetRealOutputDerivatives)
    LOAD(DoStep) LOAD(CancelStep) LOAD(GetStatus) LOAD(GetRealStatus) LOAD(GetIntegerStatus)
    LOAD(GetBooleanStatus) LOAD(GetStringStatus)
#undef LOAD
    /* this layer stays loaded as pythonfmu's library does, so that the handler runs at exit and
     * not when a host unloads the FMU (a native host's interpreter would end with it) */
    *(void **)&release_pythonfmu_state = dlsym(library, "finalizePythonInterpreter");
    if (release_pythonfmu_state != NULL &&
        dlopen(self.dli_fname, RTLD_NOW | RTLD_NOLOAD | RTLD_NODELETE) != NULL)
        atexit(release_at_exit);
    api_problem[0] = '\0';
}

/* pythonfmu's logger: noted for the call's status, passed on as the format of a message with
 * no arguments (every '%' doubled), so that a host that formats it (fmpy's proxy) and one that
 * prints it as it comes (the master's logger) both show the text */
static void log_message(fmi2ComponentEnvironment environment, fmi2String instanceName,
                        fmi2Status status, fmi2String category, fmi2String message, ...)
{
    Layer *layer = (Layer *)environment;
    char small[2048], *text = small;
    const char *from;
    size_t n, percents = 0;
    if (layer == NULL) return;
    if (status > layer->worst && status <= fmi2Fatal) layer->worst = status;
    if (status < fmi2Warning && !layer->debug_logging) return;
    if (message == NULL) message = "";
    for (from = message; *from != '\0'; ++from) percents += *from == '%';
    n = strlen(message) + percents + 1;
    if (percents > 0 && n > sizeof small && (text = (char *)malloc(n)) == NULL) {
        text = small;   /* out of memory: the text cut to what fits */
        n = sizeof small;
    }
    if (percents > 0) {
        char *to = text, *end = text + n - 1;
        for (from = message; *from != '\0' && to < end; ++from) {
            if (*from == '%') {
                if (to + 1 >= end) break;
                *to++ = '%';
            }
            *to++ = *from;
        }
        *to = '\0';
    }
    layer->host.logger(layer->host.componentEnvironment, instanceName, status, category,
                       percents > 0 ? text : message);
    if (text != small) free(text);
}

/* the status of a call that returned `status` (see the top of the file) */
static fmi2Status settled(Layer *layer, fmi2Status status)
{
    if (layer->worst >= fmi2Error && status <= fmi2Warning) return fmi2Error;
    return status;
}

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn)
{
    Layer *layer;
    if (functions == NULL || functions->logger == NULL) return NULL;
    pthread_once(&api_once, load_api);
    if (api_problem[0] != '\0') {
        functions->logger(functions->componentEnvironment, instanceName ? instanceName : "?",
                          fmi2Error, "logStatusError", "%s: fmi2Instantiate: cannot load "
                          "pythonfmu's library: %s", instanceName ? instanceName : "?",
                          api_problem);
        return NULL;
    }
    layer = (Layer *)calloc(1, sizeof *layer);
    if (layer == NULL) return NULL;
    layer->host = *functions;
    layer->mine = *functions;
    layer->mine.logger = log_message;
    layer->mine.componentEnvironment = layer;
    layer->debug_logging = loggingOn ? 1 : 0;
    layer->inner = api.Instantiate(instanceName, fmuType, fmuGUID, fmuResourceLocation,
                                   &layer->mine, visible, fmi2True);
    if (layer->inner == NULL) {
        free(layer);
        return NULL;
    }
    return layer;
}

void fmi2FreeInstance(fmi2Component c)
{
    Layer *layer = (Layer *)c;
    if (layer == NULL) return;
    api.FreeInstance(layer->inner);
    free(layer);
}

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[])
{
    (void)nCategories; (void)categories;  /* as the C twins: all categories */
    if (c == NULL) return fmi2Error;
    ((Layer *)c)->debug_logging = loggingOn ? 1 : 0;
    return fmi2OK;
}

/* every other call: forwarded with pythonfmu's instance, its status settled */
#define FORWARD(name, parameters, ...)                                                       \
    fmi2Status fmi2##name parameters                                                         \
    {                                                                                        \
        Layer *layer = (Layer *)c;                                                           \
        if (layer == NULL) return fmi2Error;                                                 \
        layer->worst = fmi2OK;                                                               \
        return settled(layer, api.name(layer->inner, __VA_ARGS__));                          \
    }
#define FORWARD0(name)                                                                       \
    fmi2Status fmi2##name(fmi2Component c)                                                   \
    {                                                                                        \
        Layer *layer = (Layer *)c;                                                           \
        if (layer == NULL) return fmi2Error;                                                 \
        layer->worst = fmi2OK;                                                               \
        return settled(layer, api.name(layer->inner));                                       \
    }

FORWARD(SetupExperiment, (fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
        fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime),
        toleranceDefined, tolerance, startTime, stopTimeDefined, stopTime)
FORWARD0(EnterInitializationMode)
FORWARD0(ExitInitializationMode)
FORWARD0(Terminate)
FORWARD0(Reset)
FORWARD0(CancelStep)
FORWARD(GetReal, (fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[]),
        vr, nvr, value)
FORWARD(GetInteger, (fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
        fmi2Integer value[]), vr, nvr, value)
FORWARD(GetBoolean, (fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
        fmi2Boolean value[]), vr, nvr, value)
FORWARD(GetString, (fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
        fmi2String value[]), vr, nvr, value)
FORWARD(SetReal, (fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
        const fmi2Real value[]), vr, nvr, value)
FORWARD(SetInteger, (fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
        const fmi2Integer value[]), vr, nvr, value)
FORWARD(SetBoolean, (fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
        const fmi2Boolean value[]), vr, nvr, value)
FORWARD(SetString, (fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
        const fmi2String value[]), vr, nvr, value)
FORWARD(GetFMUstate, (fmi2Component c, fmi2FMUstate *FMUstate), FMUstate)
FORWARD(SetFMUstate, (fmi2Component c, fmi2FMUstate FMUstate), FMUstate)
FORWARD(FreeFMUstate, (fmi2Component c, fmi2FMUstate *FMUstate), FMUstate)
FORWARD(SerializedFMUstateSize, (fmi2Component c, fmi2FMUstate FMUstate, size_t *size),
        FMUstate, size)
FORWARD(SerializeFMUstate, (fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[],
        size_t size), FMUstate, serializedState, size)
FORWARD(DeSerializeFMUstate, (fmi2Component c, const fmi2Byte serializedState[], size_t size,
        fmi2FMUstate *FMUstate), serializedState, size, FMUstate)
FORWARD(GetDirectionalDerivative, (fmi2Component c, const fmi2ValueReference vUnknown_ref[],
        size_t nUnknown, const fmi2ValueReference vKnown_ref[], size_t nKnown,
        const fmi2Real dvKnown[], fmi2Real dvUnknown[]),
        vUnknown_ref, nUnknown, vKnown_ref, nKnown, dvKnown, dvUnknown)
FORWARD(SetRealInputDerivatives, (fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
        const fmi2Integer order[], const fmi2Real value[]), vr, nvr, order, value)
FORWARD(GetRealOutputDerivatives, (fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
        const fmi2Integer order[], fmi2Real value[]), vr, nvr, order, value)
FORWARD(DoStep, (fmi2Component c, fmi2Real currentCommunicationPoint,
        fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint),
        currentCommunicationPoint, communicationStepSize, noSetFMUStatePriorToCurrentPoint)
FORWARD(GetStatus, (fmi2Component c, const fmi2StatusKind s, fmi2Status *value), s, value)
FORWARD(GetRealStatus, (fmi2Component c, const fmi2StatusKind s, fmi2Real *value), s, value)
FORWARD(GetIntegerStatus, (fmi2Component c, const fmi2StatusKind s, fmi2Integer *value), s, value)
FORWARD(GetBooleanStatus, (fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value), s, value)
FORWARD(GetStringStatus, (fmi2Component c, const fmi2StatusKind s, fmi2String *value), s, value)

/*
 * fmi2_block.c: every fmi2* function of an FMI 2.0 co-simulation FMU, once, over the block
 * declared in block.h (the adapter `<ModelIdentifier>.c` defines BLOCK).
 *
 * The FMI 2.0 co-simulation state machine (standard section 4.2.4): the state is the phase
 * (instantiated, initialization mode, step mode, terminated), or error once a call failed
 * (an invalid parameter, a non-finite input, a step the block reports as an error), or step
 * failed after a step the block discards (fmi2Discard: the outputs stay readable and
 * fmi2Terminate is allowed, a further doStep is not). A call not allowed in the current
 * state returns fmi2Error with a log message naming the call and the state, and has no effect.
 * Every refusal is logged at error level with the instance, the call, the variable, its value
 * and what is allowed. No global mutable state: any number of instances per process.
 *
 * Parameters are checked (finite, the declared min/max of the model description, then the
 * block's own rules) when the core is created: at fmi2ExitInitializationMode, or when an output
 * is read in initialization mode. Outputs are computed on demand, per group, and kept until an
 * input they depend on changes, a step is taken or the state is set.
 */
#include <math.h>
#include <stdarg.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "block.h"
#include "state_format.h"

typedef enum { PHASE_INSTANTIATED, PHASE_INITIALIZATION, PHASE_STEPPING, PHASE_TERMINATED } Phase;

/* the states of the state machine as bits (a call's allowed states are a mask); ST_ERROR
 * and ST_STEP_FAILED stand for the flag `failed`, whatever the phase */
enum {
    ST_INSTANTIATED = 1u << PHASE_INSTANTIATED,
    ST_INITIALIZATION = 1u << PHASE_INITIALIZATION,
    ST_STEP = 1u << PHASE_STEPPING,
    ST_TERMINATED = 1u << PHASE_TERMINATED,
    ST_ERROR = 1u << 4,
    ST_STEP_FAILED = 1u << 5
};
#define N_STATES 6
static const char *const STATE_NAME[N_STATES] = {"instantiated", "initialization mode", "step mode",
                                                 "terminated", "error", "step failed"};
/* the allowed states of the calls that depend on the state (section 4.2.4; these FMUs never
 * are in stepInProgress or stepCanceled: doStep is synchronous) */
#define ALLOWED_GET (ST_INITIALIZATION | ST_STEP | ST_TERMINATED | ST_ERROR | ST_STEP_FAILED)
#define ALLOWED_SET (ST_INSTANTIATED | ST_INITIALIZATION | ST_STEP)
#define ALLOWED_STATUS (ST_STEP | ST_TERMINATED | ST_STEP_FAILED)
enum { FAILED_NOT = 0, FAILED_ERROR = 1, FAILED_STEP = 2 }; /* BlockState.failed */

static const char *const TYPE_NAME[] = {"Real", "Integer", "Boolean"};

/* everything that evolves or is set: an FMU state is a copy of this */
typedef struct {
    double *values; /* BLOCK.n_variables, by value reference */
    void *core;     /* NULL until needed, and after a parameter changed */
    double time;    /* [s] */
    Phase phase;
    int failed;     /* FAILED_ERROR, FAILED_STEP (a discarded step): doStep refuses to continue */
} BlockState;

/* what a Real get or set of a value reference must check, one word per value reference built
 * at instantiation (no walk of the variable table per call): an output's group bit (ready when
 * that group is fresh) and its group's number (ACCESS_GROUP), ACCESS_NOT_REAL (the checked
 * path: a refusal), ACCESS_REAL_INPUT (set directly when finite) */
#define ACCESS_GROUPS ((1u << BLOCK_MAX_GROUPS) - 1u)
#define ACCESS_GROUP_SHIFT BLOCK_MAX_GROUPS
#define ACCESS_GROUP(access) (((access) >> ACCESS_GROUP_SHIFT) & ACCESS_GROUPS)
#define ACCESS_REAL_INPUT (1u << 30)
#define ACCESS_NOT_REAL (1u << 31)
#define ACCESS_GET (ACCESS_GROUPS | ACCESS_NOT_REAL) /* never in `fresh` but the groups' bits */

typedef struct {
    BlockState s;
    unsigned fresh;           /* bit g: the outputs of group g are up to date */
    unsigned *access;         /* BLOCK.n_variables: ACCESS_* of each value reference */
    unsigned input_dependent; /* bit g: group g has an output that depends on an input */
    char *instance_name;
    fmi2CallbackFunctions callbacks;
    int logging_on;
} Instance;

/* ------------------------------------------------------------------ logging */
const char *block_number(BlockNumber text, double value)
{
    snprintf(text, sizeof(BlockNumber), "%.15g", value);
    if (strtod(text, NULL) != value) snprintf(text, sizeof(BlockNumber), "%.17g", value);
    return text;
}

/* the message, prefixed with the instance name, to the host's logger with `status`
 * (fmi2Error or fmi2Discard, in the model description's category for it) */
static void log_status(Instance *inst, fmi2Status status, const char *format, va_list args)
{
    char buffer[1024];
    if (inst == NULL || inst->callbacks.logger == NULL) return;
    vsnprintf(buffer, sizeof buffer, format, args);
    inst->callbacks.logger(inst->callbacks.componentEnvironment, inst->instance_name, status,
                           status == fmi2Discard ? "logStatusDiscard" : "logStatusError",
                           "%s: %s", inst->instance_name, buffer);
}

static void log_error(Instance *inst, const char *format, ...)
{
    va_list args;
    va_start(args, format);
    log_status(inst, fmi2Error, format, args);
    va_end(args);
}

static void log_discard(Instance *inst, const char *format, ...)
{
    va_list args;
    va_start(args, format);
    log_status(inst, fmi2Discard, format, args);
    va_end(args);
}

/* a failure: logged, and the instance is in the error state (step failed for fmi2Discard) */
static fmi2Status fail(Instance *inst, fmi2Status status, const char *call, const char *message)
{
    inst->s.failed = status == fmi2Discard ? FAILED_STEP : FAILED_ERROR;
    if (status == fmi2Discard) log_discard(inst, "%s: %s", call, message);
    else log_error(inst, "%s: %s", call, message);
    return status;
}

/* ------------------------------------------------------------------ the state machine */
static unsigned current_state(const Instance *inst)
{
    if (inst->s.failed) return inst->s.failed == FAILED_STEP ? ST_STEP_FAILED : ST_ERROR;
    return 1u << inst->s.phase;
}

static void state_names(unsigned states, char *names, size_t size)
{
    int i;
    names[0] = '\0';
    for (i = 0; i < N_STATES; ++i) {
        if (!(states & (1u << i))) continue;
        if (names[0] != '\0') strncat(names, ", ", size - strlen(names) - 1);
        strncat(names, STATE_NAME[i], size - strlen(names) - 1);
    }
}

/* whether `call` may be made now (the current state is in `states`); if not, logged with the
 * call, the state and the allowed states, and the caller returns fmi2Error unchanged */
static int allowed(Instance *inst, const char *call, unsigned states)
{
    char names[128], now[32];
    const unsigned state = current_state(inst);
    if (state & states) return 1;
    state_names(states, names, sizeof names);
    state_names(state, now, sizeof now);
    log_error(inst, "%s is not allowed in state %s (FMI 2.0 co-simulation state machine; allowed "
              "in: %s); the call had no effect", call, now, names);
    return 0;
}

/* allowed() on the calls of every step: the common case (not failed, in an allowed phase) is
 * one test in the caller, no call */
#define ALLOWED(inst, call, states) \
    ((!(inst)->s.failed && ((1u << (inst)->s.phase) & (states))) || allowed(inst, call, states))

/* ------------------------------------------------------------------ the block's state */
/* every variable at its start value; an output NaN until computed, so that one read where it
 * cannot be computed (after a failure) is never a number the block did not compute, as in the
 * Python twin */
static void reset_state(BlockState *s)
{
    size_t vr;
    for (vr = 0; vr < BLOCK.n_variables; ++vr)
        s->values[vr] = BLOCK.variables[vr].causality == BLOCK_OUTPUT ? NAN : BLOCK.variables[vr].start;
    if (s->core != NULL) BLOCK.destroy(s->core);
    s->core = NULL;
    s->time = 0.0;
    s->phase = PHASE_INSTANTIATED;
    s->failed = 0;
}

static void free_state(BlockState *s)
{
    if (s->core != NULL) BLOCK.destroy(s->core);
    free(s->values);
    s->core = NULL;
    s->values = NULL;
}

/* *to = a deep copy of *from (to's own memory reused or freed); 0 when out of memory */
static int copy_state(BlockState *to, const BlockState *from)
{
    void *core = from->core != NULL ? BLOCK.clone(from->core) : NULL;
    if (from->core != NULL && core == NULL) return 0;
    if (to->values == NULL) to->values = (double *)malloc(BLOCK.n_variables * sizeof(double));
    if (to->values == NULL) {
        if (core != NULL) BLOCK.destroy(core);
        return 0;
    }
    memcpy(to->values, from->values, BLOCK.n_variables * sizeof(double));
    if (to->core != NULL) BLOCK.destroy(to->core);
    to->core = core;
    to->time = from->time;
    to->phase = from->phase;
    to->failed = from->failed;
    return 1;
}

static unsigned group_of(fmi2ValueReference vr)
{
    return BLOCK.group_of != NULL ? BLOCK.group_of(vr) : 0u;
}

/* ------------------------------------------------------------------ parameters and the core */
/* the declared range of a parameter: finite (Real), min <= value <= max; 0 with the message */
static int in_declared_range(const BlockVariable *v, double value, BlockMessage message)
{
    char allowed_range[96];
    BlockNumber low, high, given;
    /* a min of the smallest positive double is the open bound > 0 (fmus/interface.py) */
    int above_zero = v->has_min && v->min == nextafter(0.0, 1.0);
    block_number(low, v->min);
    block_number(high, v->max);
    if (v->has_min && v->has_max && above_zero)
        snprintf(allowed_range, sizeof allowed_range, "in (0, %s]", high);
    else if (v->has_min && v->has_max)
        snprintf(allowed_range, sizeof allowed_range, "in [%s, %s]", low, high);
    else if (above_zero)
        snprintf(allowed_range, sizeof allowed_range, "> 0");
    else if (v->has_min)
        snprintf(allowed_range, sizeof allowed_range, ">= %s", low);
    else if (v->has_max)
        snprintf(allowed_range, sizeof allowed_range, "<= %s", high);
    else
        snprintf(allowed_range, sizeof allowed_range, "a finite number");
    if (isfinite(value) && !(v->has_min && value < v->min) && !(v->has_max && value > v->max))
        return 1;
    snprintf(message, BLOCK_MESSAGE_SIZE, "invalid parameter: %s = %s is out of range: must be "
             "%s (the model description's range)", v->name, block_number(given, value),
             allowed_range);
    return 0;
}

static BlockStatus check_parameters(const double *values, BlockMessage message)
{
    size_t vr;
    for (vr = 0; vr < BLOCK.n_variables; ++vr) {
        const BlockVariable *v = &BLOCK.variables[vr];
        if (v->causality == BLOCK_PARAMETER && v->type != BLOCK_BOOLEAN &&
            !in_declared_range(v, values[vr], message))
            return BLOCK_ERROR;
    }
    return BLOCK.check_parameters != NULL ? BLOCK.check_parameters(values, message) : BLOCK_OK;
}

/* a new core for the parameters in values, or NULL with the message */
static void *checked_core(const double *values, BlockMessage message)
{
    void *core;
    message[0] = '\0';
    if (check_parameters(values, message) != BLOCK_OK) return NULL;
    core = BLOCK.create(values, message);
    if (core == NULL && message[0] == '\0')
        snprintf(message, BLOCK_MESSAGE_SIZE, "creating the model failed (out of memory)");
    return core;
}

/* a new core (there is none); 0 after a logged failure */
static int create_core(Instance *inst, const char *call)
{
    BlockMessage message;
    inst->s.core = checked_core(inst->s.values, message);
    inst->fresh = 0;
    if (inst->s.core == NULL) {
        fail(inst, fmi2Error, call, message);
        return 0;
    }
    return 1;
}

/* the core exists (created now if needed); 0 after a logged failure */
static inline int ensure_core(Instance *inst, const char *call)
{
    return inst->s.core != NULL || create_core(inst, call);
}

/* computes the outputs of `group` (not up to date); 0 after a logged failure */
static inline int refresh_outputs(Instance *inst, unsigned group, const char *call)
{
    BlockMessage message;
    if (inst->s.failed) return 1; /* the values as they were when it failed */
    if (!ensure_core(inst, call)) return 0;
    message[0] = '\0';
    if (BLOCK.outputs(inst->s.core, inst->s.time, inst->s.values, group, message) != BLOCK_OK) {
        fail(inst, fmi2Error, call, message);
        return 0;
    }
    inst->fresh |= 1u << group;
    return 1;
}

/* ------------------------------------------------------------------ FMI: common */
const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[])
{
    (void)nCategories; (void)categories;
    if (c == NULL) return fmi2Error;
    ((Instance *)c)->logging_on = loggingOn ? 1 : 0;
    return fmi2OK;
}

/* why an instance cannot be made (NULL: it can) */
static const char *instantiate_problem(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID)
{
    if (instanceName == NULL || instanceName[0] == '\0') return "missing instance name";
    if (fmuType != fmi2CoSimulation) return "supports co-simulation only (fmuType must be fmi2CoSimulation)";
    if (fmuGUID == NULL || strcmp(fmuGUID, BLOCK.guid) != 0) return "the GUID does not match the binary's";
    return NULL;
}

/* the ACCESS_* word of each value reference into access[BLOCK.n_variables] */
static void fill_access(unsigned *access)
{
    size_t vr;
    for (vr = 0; vr < BLOCK.n_variables; ++vr) {
        const BlockVariable *v = &BLOCK.variables[vr];
        access[vr] = v->type != BLOCK_REAL ? ACCESS_NOT_REAL : 0u;
        if (v->causality == BLOCK_OUTPUT) {
            const unsigned group = group_of((fmi2ValueReference)vr);
            access[vr] |= (1u << group) | (group << ACCESS_GROUP_SHIFT);
        } else if (v->causality == BLOCK_INPUT && v->type == BLOCK_REAL) {
            access[vr] = ACCESS_REAL_INPUT;
        }
    }
}

static unsigned input_dependent_groups(void)
{
    unsigned groups = 0;
    size_t vr;
    for (vr = 0; vr < BLOCK.n_variables; ++vr)
        if (BLOCK.variables[vr].causality == BLOCK_OUTPUT && BLOCK.variables[vr].feedthrough)
            groups |= 1u << group_of((fmi2ValueReference)vr);
    return groups;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn)
{
    Instance *inst;
    const char *problem = instantiate_problem(instanceName, fmuType, fmuGUID);
    (void)fmuResourceLocation; (void)visible;
    if (functions == NULL || functions->logger == NULL) return NULL;
    if (problem != NULL) {
        functions->logger(functions->componentEnvironment, instanceName ? instanceName : "?",
                          fmi2Error, "logStatusError", "%s: fmi2Instantiate: %s (GUID %s, the "
                          "binary's %s)", BLOCK.model_identifier, problem,
                          fmuGUID ? fmuGUID : "(null)", BLOCK.guid);
        return NULL;
    }
    inst = (Instance *)calloc(1, sizeof *inst);
    if (inst == NULL) return NULL;
    inst->instance_name = (char *)malloc(strlen(instanceName) + 1);
    inst->s.values = (double *)malloc(BLOCK.n_variables * sizeof(double));
    inst->access = (unsigned *)malloc(BLOCK.n_variables * sizeof(unsigned));
    if (inst->instance_name == NULL || inst->s.values == NULL || inst->access == NULL) {
        free(inst->instance_name);
        free(inst->s.values);
        free(inst->access);
        free(inst);
        return NULL;
    }
    fill_access(inst->access);
    strcpy(inst->instance_name, instanceName);
    inst->callbacks = *functions;
    inst->logging_on = loggingOn ? 1 : 0;
    inst->input_dependent = input_dependent_groups();
    reset_state(&inst->s);
    return inst;
}

void fmi2FreeInstance(fmi2Component c)
{
    Instance *inst = (Instance *)c;
    if (inst == NULL) return;
    free_state(&inst->s);
    free(inst->instance_name);
    free(inst->access);
    free(inst);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    Instance *inst = (Instance *)c;
    (void)toleranceDefined; (void)tolerance; (void)stopTimeDefined; (void)stopTime;
    if (inst == NULL) return fmi2Error;
    if (!allowed(inst, "fmi2SetupExperiment", ST_INSTANTIATED)) return fmi2Error;
    if (!isfinite(startTime)) {
        log_error(inst, "fmi2SetupExperiment: start time %g s is not finite; allowed: any finite "
                  "time", startTime);
        return fmi2Error;
    }
    inst->s.time = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    Instance *inst = (Instance *)c;
    if (inst == NULL) return fmi2Error;
    if (!allowed(inst, "fmi2EnterInitializationMode", ST_INSTANTIATED)) return fmi2Error;
    inst->s.phase = PHASE_INITIALIZATION;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    Instance *inst = (Instance *)c;
    if (inst == NULL) return fmi2Error;
    if (!allowed(inst, "fmi2ExitInitializationMode", ST_INITIALIZATION)) return fmi2Error;
    if (!ensure_core(inst, "fmi2ExitInitializationMode")) return fmi2Error;
    inst->s.phase = PHASE_STEPPING;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c)
{
    Instance *inst = (Instance *)c;
    if (inst == NULL) return fmi2Error;
    if (!allowed(inst, "fmi2Terminate", ST_STEP | ST_STEP_FAILED)) return fmi2Error;
    inst->s.phase = PHASE_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c)
{
    Instance *inst = (Instance *)c;
    if (inst == NULL) return fmi2Error;
    reset_state(&inst->s);
    inst->fresh = 0;
    return fmi2OK;
}

/* ------------------------------------------------------------------ FMI: values */
/* the variable `vr` of `type`, or NULL (logged) */
static const BlockVariable *variable(Instance *inst, fmi2ValueReference vr, BlockType type,
                                     const char *call)
{
    if (vr < BLOCK.n_variables && BLOCK.variables[vr].type == type) return &BLOCK.variables[vr];
    log_error(inst, "%s: %u is not the value reference of a%s %s variable", call, (unsigned)vr,
              type == BLOCK_INTEGER ? "n" : "", TYPE_NAME[type]);
    return NULL;
}

static fmi2Status check_arrays(Instance *inst, const fmi2ValueReference vr[], size_t nvr,
                               const void *values, const char *call, unsigned states)
{
    if (inst == NULL) return fmi2Error;
    if (nvr > 0 && (vr == NULL || values == NULL)) {
        log_error(inst, "%s: null value-reference or value array for %zu values", call, nvr);
        return fmi2Error;
    }
    return ALLOWED(inst, call, states) ? fmi2OK : fmi2Error;
}

/* the common case of check_arrays(), tested in the caller of every step: the arrays given, not
 * failed, in an allowed phase (where not, check_arrays decides and logs) */
#define ARRAYS_READY(inst, vr, values, states)                                                \
    ((inst) != NULL && (vr) != NULL && (values) != NULL && !(inst)->s.failed &&              \
     ((1u << (inst)->s.phase) & (states)))

/* reads the value of vr, of `type`, into *out (as a double); outputs computed if needed. The
 * checked path of every get (fmi2GetReal's hot path is get_ready_reals). */
static fmi2Status get_value(Instance *inst, fmi2ValueReference vr, BlockType type, const char *call,
                            double *out)
{
    const BlockVariable *v = vr < BLOCK.n_variables && BLOCK.variables[vr].type == type
                             ? &BLOCK.variables[vr] : variable(inst, vr, type, call);
    if (v == NULL) return fmi2Error;
    if (v->causality == BLOCK_OUTPUT) {
        const unsigned group = ACCESS_GROUP(inst->access[vr]);
        if (!(inst->fresh & (1u << group)) && !refresh_outputs(inst, group, call)) return fmi2Error;
    }
    *out = inst->s.values[vr];
    return fmi2OK;
}

/* writes one value of `type` (as a double) to vr; refusals name the variable and value */
static fmi2Status set_value(Instance *inst, fmi2ValueReference vr, BlockType type, double value,
                            const char *call)
{
    char text[BLOCK_MESSAGE_SIZE];
    const BlockVariable *v = variable(inst, vr, type, call);
    if (v == NULL) return fmi2Error;
    if (v->causality == BLOCK_OUTPUT) {
        log_error(inst, "%s: %s is an output and cannot be set", call, v->name);
        return fmi2Error;
    }
    if (type == BLOCK_REAL && !isfinite(value)) {
        snprintf(text, sizeof text, "%s = %g is not a finite number (t = %.9g s); allowed: any "
                 "finite real", v->name, value, inst->s.time);
        return fail(inst, fmi2Error, call, text);
    }
    if (v->causality == BLOCK_PARAMETER) {
        if (inst->s.phase != PHASE_INSTANTIATED && inst->s.phase != PHASE_INITIALIZATION) {
            log_error(inst, "%s: %s is a fixed parameter: it can be set only before "
                      "fmi2ExitInitializationMode", call, v->name);
            return fmi2Error;
        }
        if (inst->s.core != NULL && inst->s.values[vr] != value) { /* rebuilt when needed */
            BLOCK.destroy(inst->s.core);
            inst->s.core = NULL;
            inst->fresh = 0;
        }
    } else if (inst->s.values[vr] != value) {
        inst->fresh &= ~inst->input_dependent;
    }
    inst->s.values[vr] = value;
    return fmi2OK;
}

/* the calls by BlockType */
static const char *const GET_CALL[] = {"fmi2GetReal", "fmi2GetInteger", "fmi2GetBoolean"};
static const char *const SET_CALL[] = {"fmi2SetReal", "fmi2SetInteger", "fmi2SetBoolean"};

/* the checked path of the fmi2Get* of `type`: get_value into value[k..] (fmi2Real, fmi2Integer
 * or fmi2Boolean by type), from the start (k = 0) the arrays and the state checked first. Six
 * arguments: the hot paths' calls to it are tail calls. */
static fmi2Status get_values(Instance *inst, const fmi2ValueReference vr[], size_t k, size_t nvr,
                             void *value, BlockType type)
{
    const char *const call = GET_CALL[type];
    double x;
    if (k == 0 && check_arrays(inst, vr, nvr, value, call, ALLOWED_GET) != fmi2OK) return fmi2Error;
    for (; k < nvr; ++k) {
        if (get_value(inst, vr[k], type, call, &x) != fmi2OK) return fmi2Error;
        if (type == BLOCK_REAL) ((fmi2Real *)value)[k] = x;
        else if (type == BLOCK_INTEGER) ((fmi2Integer *)value)[k] = (fmi2Integer)x;
        else ((fmi2Boolean *)value)[k] = x != 0.0 ? fmi2True : fmi2False;
    }
    return fmi2OK;
}

/* the checked path of the fmi2Set* of `type`: value[k..] (fmi2Real, fmi2Integer or fmi2Boolean
 * by type) through set_value, from the start (k = 0) the arrays and the state checked first */
static fmi2Status set_values(Instance *inst, const fmi2ValueReference vr[], size_t k, size_t nvr,
                             const void *value, BlockType type)
{
    const char *const call = SET_CALL[type];
    if (k == 0 && check_arrays(inst, vr, nvr, value, call, ALLOWED_SET) != fmi2OK) return fmi2Error;
    for (; k < nvr; ++k) {
        const double x = type == BLOCK_REAL ? ((const fmi2Real *)value)[k]
                         : type == BLOCK_INTEGER ? (double)((const fmi2Integer *)value)[k]
                         : ((const fmi2Boolean *)value)[k] ? 1.0 : 0.0;
        if (set_value(inst, vr[k], type, x, call) != fmi2OK) return fmi2Error;
    }
    return fmi2OK;
}

/* the hot path of fmi2GetReal: value[k] = the value of vr[k] from k on while it is a Real
 * whose value is ready; returns the first k that is not (nvr: all read) */
static inline size_t get_ready_reals(const Instance *inst, const fmi2ValueReference vr[], size_t k,
                                     size_t nvr, fmi2Real value[])
{
    const unsigned stale = ACCESS_GET & ~inst->fresh, *const access = inst->access;
    const double *const values = inst->s.values;
    for (; k < nvr; ++k) {
        const fmi2ValueReference r = vr[k];
        if (r >= BLOCK.n_variables || (access[r] & stale)) break;
        value[k] = values[r];
    }
    return k;
}

/* the value of r where get_ready_reals stopped: a Real there is an output of a stale group,
 * computed now (as get_value does it); anything else get_value refuses */
static inline fmi2Status get_stale_real(Instance *inst, fmi2ValueReference r, fmi2Real *out)
{
    if (r >= BLOCK.n_variables || (inst->access[r] & ACCESS_NOT_REAL))
        return get_value(inst, r, BLOCK_REAL, "fmi2GetReal", out);
    if (!refresh_outputs(inst, ACCESS_GROUP(inst->access[r]), "fmi2GetReal")) return fmi2Error;
    *out = inst->s.values[r];
    return fmi2OK;
}

/* on every step: two tests and a load per value, between the stretches of ready values a
 * stale group computed */
fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[])
{
    Instance *inst = (Instance *)c;
    size_t k;
    if (!ARRAYS_READY(inst, vr, value, ALLOWED_GET))
        return get_values(inst, vr, 0, nvr, value, BLOCK_REAL);
    for (k = 0;; ++k) {
        if ((k = get_ready_reals(inst, vr, k, nvr, value)) == nvr) return fmi2OK;
        if (get_stale_real(inst, vr[k], &value[k]) != fmi2OK) return fmi2Error;
    }
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[])
{
    return get_values((Instance *)c, vr, 0, nvr, value, BLOCK_INTEGER);
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[])
{
    return get_values((Instance *)c, vr, 0, nvr, value, BLOCK_BOOLEAN);
}

/* value x may go straight to vr r (the hot path of fmi2SetReal, as set_value would do it): a
 * Real input, x finite */
static inline int settable_input(const unsigned *access, fmi2ValueReference r, double x)
{
    return r < BLOCK.n_variables && (access[r] & ACCESS_REAL_INPUT) && isfinite(x);
}

/* the values of vr[k..] = value[k..] while settable_input; returns the first k that is not
 * (nvr: all set). A changed value makes the input-dependent outputs stale: the values are
 * compared only until one has changed, or not at all where those are stale already (after a
 * step) */
static inline size_t set_real_inputs(Instance *inst, const fmi2ValueReference vr[], size_t k,
                                     size_t nvr, const fmi2Real value[])
{
    const unsigned *const access = inst->access;
    double *const values = inst->s.values;
    if (inst->fresh & inst->input_dependent) {
        for (; k < nvr && settable_input(access, vr[k], value[k]); ++k) {
            const int changed = values[vr[k]] != value[k];
            values[vr[k]] = value[k];
            if (changed) {
                inst->fresh &= ~inst->input_dependent;
                ++k;
                break;
            }
        }
    }
    for (; k < nvr && settable_input(access, vr[k], value[k]); ++k) values[vr[k]] = value[k];
    return k;
}

/* on every step: a leaf, unless a value is not a finite Real input (then a tail call) */
fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[])
{
    Instance *inst = (Instance *)c;
    size_t k;
    if (!ARRAYS_READY(inst, vr, value, ALLOWED_SET))
        return set_values(inst, vr, 0, nvr, value, BLOCK_REAL);
    k = set_real_inputs(inst, vr, 0, nvr, value); /* stopped at 0: checked again, silently */
    return k == nvr ? fmi2OK : set_values(inst, vr, k, nvr, value, BLOCK_REAL);
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[])
{
    return set_values((Instance *)c, vr, 0, nvr, value, BLOCK_INTEGER);
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[])
{
    return set_values((Instance *)c, vr, 0, nvr, value, BLOCK_BOOLEAN);
}

/* the String functions and the derivative functions: these FMUs have no such variables */
static fmi2Status no_such_variables(fmi2Component c, size_t nvr, const char *call, unsigned states)
{
    Instance *inst = (Instance *)c;
    if (inst == NULL) return fmi2Error;
    if (!allowed(inst, call, states)) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    log_error(inst, "%s: the FMU has no variables of this kind (%zu value references given)", call, nvr);
    return fmi2Error;
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[])
{ (void)vr; (void)value; return no_such_variables(c, nvr, "fmi2GetString", ALLOWED_GET); }
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[])
{ (void)vr; (void)value; return no_such_variables(c, nvr, "fmi2SetString", ALLOWED_SET); }

/* ------------------------------------------------------------------ FMI: FMU state */
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    Instance *inst = (Instance *)c;
    BlockState *copy;
    if (inst == NULL || FMUstate == NULL) return fmi2Error;
    copy = (BlockState *)(*FMUstate != NULL ? *FMUstate : calloc(1, sizeof(BlockState)));
    if (copy == NULL || !copy_state(copy, &inst->s)) {
        if (copy != NULL && *FMUstate == NULL) free(copy);
        log_error(inst, "fmi2GetFMUstate: out of memory");
        return fmi2Error;
    }
    *FMUstate = copy;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate)
{
    Instance *inst = (Instance *)c;
    if (inst == NULL || FMUstate == NULL) return fmi2Error;
    if (!copy_state(&inst->s, (const BlockState *)FMUstate)) {
        log_error(inst, "fmi2SetFMUstate: out of memory; the FMU's state is unchanged");
        return fmi2Error;
    }
    inst->fresh = 0;
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    (void)c;
    if (FMUstate == NULL || *FMUstate == NULL) return fmi2OK;
    free_state((BlockState *)*FMUstate);
    free(*FMUstate);
    *FMUstate = NULL;
    return fmi2OK;
}

/* ------------------------------------------------------------------ FMI: serialized state
 * The fields: "parameters/<name>" of each parameter (FLOAT, INTEGER or BOOLEAN by its type),
 * "inputs" (the Real inputs in value-reference order, FLOATS), the core's arrays (FLOATS, only
 * while a core exists), "time" (FLOAT), "phase" (INTEGER), "failed" (BOOLEAN). A state that is
 * not well formed, damaged, of another FMU or GUID, or whose values do not fit this FMU is
 * refused with fmi2Error and changes nothing. */
#define PARAMETER_PREFIX "parameters/"
#define NAME_SIZE 160
#define MAX_FIELDS 512 /* parameters + inputs, time, phase, failed + the arrays */

static size_t count_of(BlockCausality causality)
{
    size_t vr, n = 0;
    for (vr = 0; vr < BLOCK.n_variables; ++vr) n += BLOCK.variables[vr].causality == causality;
    return n;
}

static void parameter_field(char name[NAME_SIZE], const BlockVariable *v)
{
    snprintf(name, NAME_SIZE, PARAMETER_PREFIX "%s", v->name);
}

/* the serialized state of s (buffer NULL: nothing written); returns its size */
static size_t write_state(const BlockState *s, unsigned char *buffer)
{
    StateWriter w = {NULL, 0};
    BlockArray arrays[BLOCK_MAX_ARRAYS];
    const size_t n_arrays = s->core != NULL ? BLOCK.arrays(s->core, arrays) : 0;
    char name[NAME_SIZE];
    size_t vr, k;
    w.buffer = buffer;
    state_begin(&w, BLOCK.model_identifier, BLOCK.guid,
                (uint32_t)(count_of(BLOCK_PARAMETER) + 1 + n_arrays + 3));
    for (vr = 0; vr < BLOCK.n_variables; ++vr) {
        const BlockVariable *v = &BLOCK.variables[vr];
        if (v->causality != BLOCK_PARAMETER) continue;
        parameter_field(name, v);
        if (v->type == BLOCK_REAL) state_put_float(&w, name, s->values[vr]);
        else if (v->type == BLOCK_INTEGER) state_put_integer(&w, name, (int64_t)s->values[vr]);
        else state_put_boolean(&w, name, s->values[vr] != 0.0);
    }
    state_put_floats_head(&w, "inputs", count_of(BLOCK_INPUT));
    for (vr = 0; vr < BLOCK.n_variables; ++vr)
        if (BLOCK.variables[vr].causality == BLOCK_INPUT) state_put_real(&w, s->values[vr]);
    for (k = 0; k < n_arrays; ++k) state_put_floats(&w, arrays[k].name, arrays[k].data, arrays[k].count);
    state_put_float(&w, "time", s->time);
    state_put_integer(&w, "phase", s->phase);
    state_put_boolean(&w, "failed", s->failed != FAILED_NOT); /* restored as an error */
    return state_end(&w);
}

#define REFUSE(...) do { snprintf(message, BLOCK_MESSAGE_SIZE, __VA_ARGS__); return 0; } while (0)

/* the field `name` of `kind` (and for FLOATS, of `count` values), or NULL with the message */
static const StateField *field_of(const StateIndex *index, const char *name, unsigned kind,
                                  size_t count, BlockMessage message)
{
    const StateField *field = state_find(index, name);
    if (field == NULL || field->kind != kind || (kind == STATE_FLOATS && field->count != count)) {
        snprintf(message, BLOCK_MESSAGE_SIZE, "field %s is missing or not of kind %u%s", name, kind,
                 kind == STATE_FLOATS ? " with this FMU's count" : "");
        return NULL;
    }
    return field;
}

/* the parameters and inputs of the state into s->values; 0 with the message */
static int read_values(const StateIndex *index, BlockState *s, BlockMessage message)
{
    static const unsigned KIND_OF_TYPE[] = {STATE_FLOAT, STATE_INTEGER, STATE_BOOLEAN};
    const StateField *inputs = field_of(index, "inputs", STATE_FLOATS, count_of(BLOCK_INPUT), message);
    const StateField *field;
    char name[NAME_SIZE];
    size_t vr, n = 0;
    if (inputs == NULL) return 0;
    for (vr = 0; vr < BLOCK.n_variables; ++vr) {
        const BlockVariable *v = &BLOCK.variables[vr];
        if (v->causality == BLOCK_INPUT) {
            s->values[vr] = state_float(inputs, n++);
            if (!isfinite(s->values[vr])) REFUSE("input %s = %g is not finite", v->name, s->values[vr]);
        }
        if (v->causality != BLOCK_PARAMETER) continue;
        parameter_field(name, v);
        if ((field = field_of(index, name, KIND_OF_TYPE[v->type], 1, message)) == NULL) return 0;
        if (v->type == BLOCK_REAL) s->values[vr] = state_float(field, 0);
        else if (v->type == BLOCK_BOOLEAN) s->values[vr] = state_boolean(field);
        else if (state_integer(field) < INT32_MIN || state_integer(field) > INT32_MAX)
            REFUSE("parameter %s = %lld is not an fmi2Integer", v->name, (long long)state_integer(field));
        else s->values[vr] = (double)state_integer(field);
    }
    return 1;
}

/* time, phase and failed of the state into s; 0 with the message */
static int read_progress(const StateIndex *index, BlockState *s, BlockMessage message)
{
    const StateField *time = field_of(index, "time", STATE_FLOAT, 1, message);
    const StateField *phase = time ? field_of(index, "phase", STATE_INTEGER, 1, message) : NULL;
    const StateField *failed = phase ? field_of(index, "failed", STATE_BOOLEAN, 1, message) : NULL;
    if (failed == NULL) return 0;
    s->time = state_float(time, 0);
    if (!isfinite(s->time)) REFUSE("time = %g s is not finite", s->time);
    if (state_integer(phase) < PHASE_INSTANTIATED || state_integer(phase) > PHASE_TERMINATED)
        REFUSE("phase = %lld is not a phase of the FMU (0 to 3)", (long long)state_integer(phase));
    s->phase = (Phase)state_integer(phase);
    s->failed = state_boolean(failed) ? FAILED_ERROR : FAILED_NOT;
    return 1;
}

/* the core of the state (when it has one, or is past initialization) into s; 0 with the message */
static int read_core(const StateIndex *index, BlockState *s, BlockMessage message)
{
    BlockArray arrays[BLOCK_MAX_ARRAYS];
    const size_t n_known = count_of(BLOCK_PARAMETER) + 4;
    size_t n_arrays, k, j;
    if (index->n_fields == n_known && s->phase < PHASE_STEPPING) return 1; /* no core yet */
    if ((s->core = checked_core(s->values, message)) == NULL) return 0;
    n_arrays = BLOCK.arrays(s->core, arrays);
    if (index->n_fields != n_known + n_arrays)
        REFUSE("the state has %u fields, expected %zu (the core's %zu arrays included)",
               (unsigned)index->n_fields, n_known + n_arrays, n_arrays);
    for (k = 0; k < n_arrays; ++k) {
        const StateField *field = field_of(index, arrays[k].name, STATE_FLOATS, arrays[k].count, message);
        if (field == NULL) return 0;
        for (j = 0; j < arrays[k].count; ++j) {
            arrays[k].data[j] = state_float(field, j);
            if (!isfinite(arrays[k].data[j]))
                REFUSE("%s[%zu] = %g is not finite", arrays[k].name, j, arrays[k].data[j]);
        }
    }
    return BLOCK.check_state == NULL || BLOCK.check_state(s->core, s->values, message) == BLOCK_OK;
}

/* decodes the serialized state into *s (a copy of the instance's state); 0 with the message */
static int read_state(const unsigned char *data, size_t size, BlockState *s, BlockMessage message)
{
    StateField fields[MAX_FIELDS];
    StateIndex index;
    char text[STATE_TEXT_SIZE];
    const size_t max_fields = count_of(BLOCK_PARAMETER) + 4 + BLOCK_MAX_ARRAYS;
    if (max_fields > MAX_FIELDS) REFUSE("this FMU has more than %d state fields", MAX_FIELDS);
    if (!state_parse(data, size, &index, fields, (uint32_t)max_fields, message, BLOCK_MESSAGE_SIZE))
        return 0;
    if (!state_text_is(index.model_identifier, index.model_identifier_length, BLOCK.model_identifier))
        REFUSE("the state is of model %s, not %s", state_printable(index.model_identifier,
               index.model_identifier_length, text), BLOCK.model_identifier);
    if (!state_text_is(index.guid, index.guid_length, BLOCK.guid))
        REFUSE("the state has GUID %s, this FMU is %s", state_printable(index.guid,
               index.guid_length, text), BLOCK.guid);
    return read_values(&index, s, message) && read_progress(&index, s, message) &&
           read_core(&index, s, message);
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size)
{
    if (c == NULL || FMUstate == NULL || size == NULL) return fmi2Error;
    *size = write_state((const BlockState *)FMUstate, NULL);
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[],
                                 size_t size)
{
    Instance *inst = (Instance *)c;
    size_t needed;
    if (inst == NULL || FMUstate == NULL || serializedState == NULL) return fmi2Error;
    needed = write_state((const BlockState *)FMUstate, NULL);
    if (size < needed) {
        log_error(inst, "fmi2SerializeFMUstate: buffer of %zu bytes is too small: %zu needed", size, needed);
        return fmi2Error;
    }
    write_state((const BlockState *)FMUstate, (unsigned char *)serializedState);
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate)
{
    Instance *inst = (Instance *)c;
    BlockState decoded = {NULL, NULL, 0.0, PHASE_INSTANTIATED, 0};
    BlockMessage message = "";
    if (inst == NULL || serializedState == NULL || FMUstate == NULL) return fmi2Error;
    if (!copy_state(&decoded, &inst->s)) return fmi2Error;
    if (decoded.core != NULL) BLOCK.destroy(decoded.core);
    decoded.core = NULL;
    if (!read_state((const unsigned char *)serializedState, size, &decoded, message)) {
        free_state(&decoded);
        log_error(inst, "fmi2DeSerializeFMUstate: %s; the state is refused", message);
        return fmi2Error;
    }
    if (*FMUstate != NULL) {
        free_state((BlockState *)*FMUstate);
        *(BlockState *)*FMUstate = decoded;
    } else if ((*FMUstate = malloc(sizeof(BlockState))) != NULL) {
        *(BlockState *)*FMUstate = decoded;
    } else {
        free_state(&decoded);
        return fmi2Error;
    }
    return fmi2OK;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[],
                                        size_t nUnknown, const fmi2ValueReference vKnown_ref[],
                                        size_t nKnown, const fmi2Real dvKnown[], fmi2Real dvUnknown[])
{
    (void)vUnknown_ref; (void)nUnknown; (void)vKnown_ref; (void)nKnown; (void)dvKnown; (void)dvUnknown;
    if (c == NULL) return fmi2Error;
    log_error((Instance *)c, "fmi2GetDirectionalDerivative: directional derivatives are not "
              "provided (providesDirectionalDerivative is false)");
    return fmi2Error;
}

/* ------------------------------------------------------------------ FMI: co-simulation */
fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[])
{
    (void)vr; (void)order; (void)value;
    return no_such_variables(c, nvr, "fmi2SetRealInputDerivatives (canInterpolateInputs is false)",
                             ALLOWED_SET);
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[])
{
    (void)vr; (void)order; (void)value;
    return no_such_variables(c, nvr, "fmi2GetRealOutputDerivatives (maxOutputDerivativeOrder is 0)",
                             ST_STEP | ST_TERMINATED | ST_ERROR);
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    Instance *inst = (Instance *)c;
    BlockMessage message; /* not zero-filled: this is on every step */
    BlockStatus status;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (inst == NULL) return fmi2Error;
    if (!ALLOWED(inst, "fmi2DoStep", ST_STEP)) return fmi2Error; /* error: after a failure */
    if (!isfinite(currentCommunicationPoint) || !(communicationStepSize > 0.0) ||
        !isfinite(communicationStepSize)) {
        log_error(inst, "fmi2DoStep: from t = %.9g s with communication step size %.9g s: out of "
                  "range: the time must be finite and the step finite and > 0",
                  currentCommunicationPoint, communicationStepSize);
        return fmi2Error;
    }
    if (!ensure_core(inst, "fmi2DoStep")) return fmi2Error;
    message[0] = '\0';
    status = BLOCK.step(inst->s.core, currentCommunicationPoint, communicationStepSize,
                        inst->s.values, message);
    inst->fresh = 0;
    if (status != BLOCK_OK)
        return fail(inst, status == BLOCK_DISCARD ? fmi2Discard : fmi2Error, "fmi2DoStep", message);
    inst->s.time = currentCommunicationPoint + communicationStepSize;
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component c)
{
    if (c == NULL) return fmi2Error;
    log_error((Instance *)c, "fmi2CancelStep: doStep never returns fmi2Pending");
    return fmi2Error;
}

/* the status queries of a state that allows them; fmi2Discard for a status these FMUs lack */
static fmi2Status status_query(fmi2Component c, const char *call, int known, const void *value)
{
    Instance *inst = (Instance *)c;
    if (inst == NULL) return fmi2Error;
    if (!allowed(inst, call, ALLOWED_STATUS)) return fmi2Error;
    return value != NULL && known ? fmi2OK : fmi2Discard;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value)
{
    const fmi2Status status = status_query(c, "fmi2GetStatus", s == fmi2DoStepStatus, value);
    if (status == fmi2OK) *value = ((Instance *)c)->s.failed == FAILED_STEP ? fmi2Discard : fmi2OK;
    return status;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value)
{
    const fmi2Status status = status_query(c, "fmi2GetRealStatus", s == fmi2LastSuccessfulTime, value);
    if (status == fmi2OK) *value = ((Instance *)c)->s.time;
    return status;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value)
{
    (void)c; (void)s; (void)value;
    return fmi2Discard;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value)
{
    const fmi2Status status = status_query(c, "fmi2GetBooleanStatus", s == fmi2Terminated, value);
    if (status == fmi2OK) /* after a discarded step the FMU cannot go on */
        *value = ((Instance *)c)->s.failed == FAILED_STEP ? fmi2True : fmi2False;
    return status;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value)
{
    (void)c; (void)s; (void)value;
    return fmi2Discard;
}

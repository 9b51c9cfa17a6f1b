/*
 * FaultyActuatorC: the faulty actuator of MODEL.md section 2 as a native FMI 2.0 co-simulation
 * FMU, written in C against the FMI 2.0 headers that ship with fmpy (no Python inside).
 *
 * It stands for a block exported by a third-party tool: same variables (names, value
 * references, units, dependencies) as the Python FMU "FaultyActuator"; the model description
 * is generated from that FMU's by `timoshenko-cosim build --native` (fmus/native.py), which
 * also checks the value-reference layout below against it.
 *
 * Per channel i (tip force, tip moment, hub torque):
 *
 *     v_i   = min(max(v_{i,k-1}, omega*(u_i - A_r)), omega*(u_i - A_l))     (play operator)
 *     tau_i = varsigma_i(t) * v_i
 *     varsigma_i(t) = 1 for t < t_f; varsigma for t >= t_f + T; linear in between (T = ramp)
 *
 * Outputs at a communication point: the play operator applied to the current command against
 * the committed memory (pure, any number of reads). fmi2DoStep commits the memory once.
 * Memory initially 0. "healthy": effectiveness 1 always; "no_backlash": A_r = A_l = 0.
 *
 * It follows the FMI 2.0 co-simulation state machine (standard section 4.2.4): the state is the
 * phase (instantiated, initialization mode, step mode, terminated), or error once a call failed
 * (invalid parameters, a non-finite input). A call not allowed in the current state returns
 * fmi2Error with a log message naming the call and the state, and has no effect.
 * The arithmetic is the same sequence of IEEE operations as fmus/actuator/backlash.py (compile
 * with -ffp-contract=off so no fused multiply-add changes a rounding), so both FMUs give
 * bit-identical outputs.
 */

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

#ifndef FMU_GUID
#error "compile with -DFMU_GUID=\"{...}\" (the GUID of the generated modelDescription.xml)"
#endif

#define MODEL_IDENTIFIER_STRING "FaultyActuatorC"
#define N_CHANNELS 3
#define FIELDS_PER_CHANNEL 8 /* slope, A_r, A_l, t_f, varsigma, ramp, healthy, no_backlash */

/* value references (the Python FMU's layout; fmus/native.py checks it) */
enum {
    F_SLOPE = 0, F_RIGHT = 1, F_LEFT = 2, F_FAILURE_TIME = 3, F_EFFECTIVENESS = 4, F_RAMP = 5,
    F_HEALTHY = 6, F_NO_BACKLASH = 7
};
#define VR_COMMAND0 24       /* 24..26 tip_force_command, tip_moment_command, hub_torque_command */
#define VR_TAU0 27           /* 27..29 tip_force, tip_moment, hub_torque */
#define VR_IDEAL0 30         /* 30..32 tip_force_ideal, tip_moment_ideal, hub_torque_ideal */
#define VR_EFFECTIVENESS0 33 /* 33..35 effectiveness[1..3] */
#define VR_COUNT 36

static const char *CHANNEL[N_CHANNELS] = {"tip_force", "tip_moment", "hub_torque"};
static const char *FIELD[FIELDS_PER_CHANNEL] = {"slope", "right_crossing", "left_crossing",
                                                "failure_time", "effectiveness", "ramp_duration",
                                                "healthy", "no_backlash"};

/* paper defaults (MODEL.md section 5), the start values of the model description */
static const double DEFAULT_RIGHT[N_CHANNELS] = {0.5, 0.1, 0.3};
static const double DEFAULT_LEFT[N_CHANNELS] = {-0.3, -0.1, -0.3};
static const double DEFAULT_EFFECTIVENESS[N_CHANNELS] = {0.2, 0.5, 0.3};

typedef enum { PHASE_INSTANTIATED, PHASE_INITIALIZATION, PHASE_STEPPING, PHASE_TERMINATED } Phase;

/* the states of the FMI 2.0 co-simulation state machine, as bits (a call's allowed states are a
 * mask); ST_ERROR stands for the flag `failed`, whatever the phase */
enum {
    ST_INSTANTIATED = 1u << PHASE_INSTANTIATED,
    ST_INITIALIZATION = 1u << PHASE_INITIALIZATION,
    ST_STEP = 1u << PHASE_STEPPING,
    ST_TERMINATED = 1u << PHASE_TERMINATED,
    ST_ERROR = 1u << 4
};
#define N_STATES 5
static const char *STATE_NAME[N_STATES] = {"instantiated", "initialization mode", "step mode",
                                           "terminated", "error"};
/* the allowed states of the calls that depend on the state (section 4.2.4, co-simulation; this
 * FMU never is in stepInProgress, stepFailed or stepCanceled: doStep never returns pending or
 * discard) */
#define ALLOWED_GET (ST_INITIALIZATION | ST_STEP | ST_TERMINATED | ST_ERROR)
#define ALLOWED_SET (ST_INSTANTIATED | ST_INITIALIZATION | ST_STEP)
#define ALLOWED_STATUS (ST_STEP | ST_TERMINATED)

typedef struct {
    double slope, right, left, failure_time, effectiveness, ramp;
    int healthy, no_backlash;
} Channel;

/* everything that evolves or is set: the FMU state is a copy of this */
typedef struct {
    Channel channel[N_CHANNELS];
    double command[N_CHANNELS];
    double memory[N_CHANNELS]; /* v_{k-1}, the committed backlash outputs */
    double time;
    Phase phase;
    int failed; /* an error was reported: doStep refuses to continue */
} State;

typedef struct {
    State s;
    char *instance_name;
    fmi2CallbackFunctions callbacks;
    int logging_on;
} Instance;

/* ------------------------------------------------------------------ logging */
static void log_message(Instance *inst, fmi2Status status, const char *category, const char *format, ...)
{
    char buffer[1024];
    va_list args;
    if (inst == NULL || inst->callbacks.logger == NULL) return;
    if (!inst->logging_on && status == fmi2OK) return;
    va_start(args, format);
    vsnprintf(buffer, sizeof buffer, format, args);
    va_end(args);
    inst->callbacks.logger(inst->callbacks.componentEnvironment, inst->instance_name, status,
                           category, "%s", buffer);
}

#define LOG_ERROR(inst, ...) log_message((inst), fmi2Error, "logStatusError", __VA_ARGS__)

static fmi2Status fail(Instance *inst, const char *format, const char *a, const char *b, double x,
                       const char *allowed)
{
    char text[600];
    if (b != NULL)
        snprintf(text, sizeof text, format, a, b, x, allowed);
    else
        snprintf(text, sizeof text, format, a, x, allowed);
    inst->s.failed = 1;
    LOG_ERROR(inst, "%s: %s", inst->instance_name, text);
    return fmi2Error;
}

/* ------------------------------------------------------------------ the state machine */
static unsigned current_state(const Instance *inst)
{
    return inst->s.failed ? ST_ERROR : 1u << inst->s.phase;
}

static const char *state_name(unsigned state)
{
    int i;
    for (i = 0; i < N_STATES; ++i)
        if (state == 1u << i) return STATE_NAME[i];
    return "?";
}

/* whether `function` may be called now (the current state is in `states`); if not, logged with
 * the call, the state and the allowed states, and the caller returns fmi2Error unchanged */
static int allowed(Instance *inst, const char *function, unsigned states)
{
    char names[128] = "";
    const unsigned state = current_state(inst);
    int i;
    if (state & states) return 1;
    for (i = 0; i < N_STATES; ++i) {
        if (!(states & (1u << i))) continue;
        if (names[0] != '\0') strncat(names, ", ", sizeof names - strlen(names) - 1);
        strncat(names, STATE_NAME[i], sizeof names - strlen(names) - 1);
    }
    LOG_ERROR(inst, "%s: %s is not allowed in state %s (FMI 2.0 co-simulation state machine; "
              "allowed in: %s); the call had no effect", inst->instance_name, function,
              state_name(state), names);
    return 0;
}

/* ------------------------------------------------------------------ the physics */
static void reset_state(State *s)
{
    int i;
    memset(s, 0, sizeof *s);
    for (i = 0; i < N_CHANNELS; ++i) {
        s->channel[i].slope = 1.5;
        s->channel[i].right = DEFAULT_RIGHT[i];
        s->channel[i].left = DEFAULT_LEFT[i];
        s->channel[i].failure_time = 1.0;
        s->channel[i].effectiveness = DEFAULT_EFFECTIVENESS[i];
        s->channel[i].ramp = 0.0;
        s->channel[i].healthy = 0;
        s->channel[i].no_backlash = 0;
        s->command[i] = 0.0;
        s->memory[i] = 0.0;
    }
    s->time = 0.0;
    s->phase = PHASE_INSTANTIATED;
    s->failed = 0;
}

/* v = B(u; v_prev): the exact discrete play operator (same operations as backlash.py) */
static double play(const Channel *c, double v_previous, double u)
{
    const double right = c->no_backlash ? 0.0 : c->right;
    const double left = c->no_backlash ? 0.0 : c->left;
    const double lower = c->slope * (u - right);
    const double upper = c->slope * (u - left);
    double v = v_previous;
    if (v < lower) v = lower;
    if (v > upper) v = upper;
    return v;
}

static double effectiveness_at(const Channel *c, double t)
{
    const double end = c->failure_time + c->ramp;
    if (c->healthy || t < c->failure_time) return 1.0;
    if (t >= end) return c->effectiveness;
    return 1.0 + (c->effectiveness - 1.0) * ((t - c->failure_time) / c->ramp);
}

/* the parameter checks of ChannelParameters.validate, same names and ranges */
static fmi2Status validate(Instance *inst)
{
    int i;
    for (i = 0; i < N_CHANNELS; ++i) {
        const Channel *c = &inst->s.channel[i];
        const char *ch = CHANNEL[i];
        if (!isfinite(c->slope) || !(c->slope > 0.0))
            return fail(inst, "invalid parameter: %s_slope = %.17g is out of range: must be %s", ch,
                        NULL, c->slope, "finite and > 0 (backlash slope omega)");
        if (!isfinite(c->right))
            return fail(inst, "invalid parameter: %s_right_crossing = %.17g is out of range: must be %s",
                        ch, NULL, c->right,
                        "a finite number greater than left_crossing (backlash crossings A_r > A_l)");
        if (!isfinite(c->left))
            return fail(inst, "invalid parameter: %s_left_crossing = %.17g is out of range: must be %s",
                        ch, NULL, c->left,
                        "a finite number less than right_crossing (backlash crossings A_r > A_l)");
        if (!(c->right > c->left)) {
            char text[400];
            snprintf(text, sizeof text,
                     "invalid parameter: %s_right_crossing = %.17g must be greater than "
                     "%s_left_crossing = %.17g (backlash crossings A_r > A_l)",
                     ch, c->right, ch, c->left);
            inst->s.failed = 1;
            LOG_ERROR(inst, "%s: %s", inst->instance_name, text);
            return fmi2Error;
        }
        if (!isfinite(c->failure_time) || !(c->failure_time >= 0.0))
            return fail(inst, "invalid parameter: %s_failure_time = %.17g is out of range: must be %s",
                        ch, NULL, c->failure_time, ">= 0 s (failure time t_f)");
        if (!(c->effectiveness > 0.0 && c->effectiveness <= 1.0))
            return fail(inst, "invalid parameter: %s_effectiveness = %.17g is out of range: must be %s",
                        ch, NULL, c->effectiveness,
                        "in (0, 1] (effectiveness varsigma after the failure)");
        if (!isfinite(c->ramp) || !(c->ramp >= 0.0))
            return fail(inst, "invalid parameter: %s_ramp_duration = %.17g is out of range: must be %s",
                        ch, NULL, c->ramp, ">= 0 s (failure ramp duration)");
    }
    return fmi2OK;
}

static double *real_parameter(State *s, fmi2ValueReference vr)
{
    Channel *c = &s->channel[vr / FIELDS_PER_CHANNEL];
    switch (vr % FIELDS_PER_CHANNEL) {
    case F_SLOPE: return &c->slope;
    case F_RIGHT: return &c->right;
    case F_LEFT: return &c->left;
    case F_FAILURE_TIME: return &c->failure_time;
    case F_EFFECTIVENESS: return &c->effectiveness;
    case F_RAMP: return &c->ramp;
    default: return NULL;
    }
}

static int *boolean_parameter(State *s, fmi2ValueReference vr)
{
    Channel *c;
    if (vr >= VR_COMMAND0) return NULL;
    c = &s->channel[vr / FIELDS_PER_CHANNEL];
    switch (vr % FIELDS_PER_CHANNEL) {
    case F_HEALTHY: return &c->healthy;
    case F_NO_BACKLASH: return &c->no_backlash;
    default: return NULL;
    }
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

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn)
{
    Instance *inst;
    (void)fmuResourceLocation; (void)visible;
    if (functions == NULL || functions->logger == NULL) return NULL;
    if (instanceName == NULL || instanceName[0] == '\0') {
        functions->logger(functions->componentEnvironment, "?", fmi2Error, "logStatusError",
                          "%s", MODEL_IDENTIFIER_STRING ": missing instance name");
        return NULL;
    }
    if (fmuType != fmi2CoSimulation) {
        functions->logger(functions->componentEnvironment, instanceName, fmi2Error, "logStatusError",
                          "%s", MODEL_IDENTIFIER_STRING " supports co-simulation only");
        return NULL;
    }
    if (fmuGUID == NULL || strcmp(fmuGUID, FMU_GUID) != 0) {
        functions->logger(functions->componentEnvironment, instanceName, fmi2Error, "logStatusError",
                          MODEL_IDENTIFIER_STRING ": GUID %s does not match the binary's %s",
                          fmuGUID ? fmuGUID : "(null)", FMU_GUID);
        return NULL;
    }
    inst = (Instance *)calloc(1, sizeof *inst);
    if (inst == NULL) return NULL;
    inst->instance_name = (char *)malloc(strlen(instanceName) + 1);
    if (inst->instance_name == NULL) {
        free(inst);
        return NULL;
    }
    strcpy(inst->instance_name, instanceName);
    inst->callbacks = *functions;
    inst->logging_on = loggingOn ? 1 : 0;
    reset_state(&inst->s);
    return inst;
}

void fmi2FreeInstance(fmi2Component c)
{
    Instance *inst = (Instance *)c;
    if (inst == NULL) return;
    free(inst->instance_name);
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
        LOG_ERROR(inst, "%s: start time %g is not finite", inst->instance_name, startTime);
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
    if (validate(inst) != fmi2OK) return fmi2Error;
    inst->s.phase = PHASE_STEPPING;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c)
{
    Instance *inst = (Instance *)c;
    if (inst == NULL) return fmi2Error;
    if (!allowed(inst, "fmi2Terminate", ST_STEP)) return fmi2Error;
    inst->s.phase = PHASE_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c)
{
    Instance *inst = (Instance *)c;
    if (inst == NULL) return fmi2Error;
    reset_state(&inst->s);
    return fmi2OK;
}

/* ------------------------------------------------------------------ FMI: values */
static fmi2Status check_vrs(Instance *inst, const fmi2ValueReference vr[], size_t nvr, const void *values)
{
    if (inst == NULL) return fmi2Error;
    if (nvr > 0 && (vr == NULL || values == NULL)) {
        LOG_ERROR(inst, "%s: null value-reference or value array", inst->instance_name);
        return fmi2Error;
    }
    return fmi2OK;
}

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[])
{
    Instance *inst = (Instance *)c;
    size_t k;
    if (check_vrs(inst, vr, nvr, value) != fmi2OK) return fmi2Error;
    if (!allowed(inst, "fmi2GetReal", ALLOWED_GET)) return fmi2Error;
    for (k = 0; k < nvr; ++k) {
        const fmi2ValueReference r = vr[k];
        if (r < VR_COMMAND0) {
            double *p = real_parameter(&inst->s, r);
            if (p == NULL) goto bad;
            value[k] = *p;
        } else if (r < VR_TAU0) {
            value[k] = inst->s.command[r - VR_COMMAND0];
        } else if (r < VR_IDEAL0) {
            const int i = (int)(r - VR_TAU0);
            const Channel *ch = &inst->s.channel[i];
            const double v = play(ch, inst->s.memory[i], inst->s.command[i]);
            value[k] = effectiveness_at(ch, inst->s.time) * v;
        } else if (r < VR_EFFECTIVENESS0) {
            const int i = (int)(r - VR_IDEAL0);
            value[k] = play(&inst->s.channel[i], inst->s.memory[i], inst->s.command[i]);
        } else if (r < VR_COUNT) {
            const int i = (int)(r - VR_EFFECTIVENESS0);
            value[k] = effectiveness_at(&inst->s.channel[i], inst->s.time);
        } else {
            goto bad;
        }
        continue;
    bad:
        LOG_ERROR(inst, "%s: fmi2GetReal: %u is not the value reference of a Real variable",
                  inst->instance_name, (unsigned)r);
        return fmi2Error;
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[])
{
    Instance *inst = (Instance *)c;
    size_t k;
    if (check_vrs(inst, vr, nvr, value) != fmi2OK) return fmi2Error;
    if (!allowed(inst, "fmi2SetReal", ALLOWED_SET)) return fmi2Error;
    for (k = 0; k < nvr; ++k) {
        const fmi2ValueReference r = vr[k];
        if (r < VR_COMMAND0) {
            double *p = real_parameter(&inst->s, r);
            if (p == NULL) goto bad;
            if (inst->s.phase != PHASE_INSTANTIATED && inst->s.phase != PHASE_INITIALIZATION) {
                LOG_ERROR(inst, "%s: %s_%s is a fixed parameter: it can be set only before "
                          "fmi2ExitInitializationMode", inst->instance_name,
                          CHANNEL[r / FIELDS_PER_CHANNEL], FIELD[r % FIELDS_PER_CHANNEL]);
                return fmi2Error;
            }
            *p = value[k];
        } else if (r < VR_TAU0) {
            const int i = (int)(r - VR_COMMAND0);
            if (!isfinite(value[k])) {
                inst->s.failed = 1;
                LOG_ERROR(inst, "%s: %s_command = %g is not a finite number (t = %.9g s); allowed: "
                          "any finite real", inst->instance_name, CHANNEL[i], value[k], inst->s.time);
                return fmi2Error;
            }
            inst->s.command[i] = value[k];
        } else if (r < VR_COUNT) {
            LOG_ERROR(inst, "%s: value reference %u is an output and cannot be set",
                      inst->instance_name, (unsigned)r);
            return fmi2Error;
        } else {
            goto bad;
        }
        continue;
    bad:
        LOG_ERROR(inst, "%s: fmi2SetReal: %u is not the value reference of a Real variable",
                  inst->instance_name, (unsigned)r);
        return fmi2Error;
    }
    return fmi2OK;
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[])
{
    Instance *inst = (Instance *)c;
    size_t k;
    if (check_vrs(inst, vr, nvr, value) != fmi2OK) return fmi2Error;
    if (!allowed(inst, "fmi2GetBoolean", ALLOWED_GET)) return fmi2Error;
    for (k = 0; k < nvr; ++k) {
        int *p = boolean_parameter(&inst->s, vr[k]);
        if (p == NULL) {
            LOG_ERROR(inst, "%s: fmi2GetBoolean: %u is not the value reference of a Boolean variable",
                      inst->instance_name, (unsigned)vr[k]);
            return fmi2Error;
        }
        value[k] = *p ? fmi2True : fmi2False;
    }
    return fmi2OK;
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[])
{
    Instance *inst = (Instance *)c;
    size_t k;
    if (check_vrs(inst, vr, nvr, value) != fmi2OK) return fmi2Error;
    if (!allowed(inst, "fmi2SetBoolean", ALLOWED_SET)) return fmi2Error;
    for (k = 0; k < nvr; ++k) {
        int *p = boolean_parameter(&inst->s, vr[k]);
        if (p == NULL) {
            LOG_ERROR(inst, "%s: fmi2SetBoolean: %u is not the value reference of a Boolean variable",
                      inst->instance_name, (unsigned)vr[k]);
            return fmi2Error;
        }
        if (inst->s.phase != PHASE_INSTANTIATED && inst->s.phase != PHASE_INITIALIZATION) {
            LOG_ERROR(inst, "%s: %s_%s is a fixed parameter: it can be set only before "
                      "fmi2ExitInitializationMode", inst->instance_name,
                      CHANNEL[vr[k] / FIELDS_PER_CHANNEL], FIELD[vr[k] % FIELDS_PER_CHANNEL]);
            return fmi2Error;
        }
        *p = value[k] ? 1 : 0;
    }
    return fmi2OK;
}

static fmi2Status no_such_variables(fmi2Component c, size_t nvr, const char *function,
                                    unsigned states)
{
    Instance *inst = (Instance *)c;
    if (inst == NULL) return fmi2Error;
    if (!allowed(inst, function, states)) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    LOG_ERROR(inst, "%s: %s: the FMU has no variables of this type", inst->instance_name, function);
    return fmi2Error;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[])
{ (void)vr; (void)value; return no_such_variables(c, nvr, "fmi2GetInteger", ALLOWED_GET); }
fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[])
{ (void)vr; (void)value; return no_such_variables(c, nvr, "fmi2SetInteger", ALLOWED_SET); }
fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[])
{ (void)vr; (void)value; return no_such_variables(c, nvr, "fmi2GetString", ALLOWED_GET); }
fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[])
{ (void)vr; (void)value; return no_such_variables(c, nvr, "fmi2SetString", ALLOWED_SET); }

/* ------------------------------------------------------------------ FMI: FMU state */
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    Instance *inst = (Instance *)c;
    State *copy;
    if (inst == NULL || FMUstate == NULL) return fmi2Error;
    copy = (State *)(*FMUstate != NULL ? *FMUstate : malloc(sizeof(State)));
    if (copy == NULL) return fmi2Error;
    *copy = inst->s;
    *FMUstate = copy;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate)
{
    Instance *inst = (Instance *)c;
    if (inst == NULL || FMUstate == NULL) return fmi2Error;
    inst->s = *(const State *)FMUstate;
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    (void)c;
    if (FMUstate == NULL) return fmi2OK;
    free(*FMUstate);
    *FMUstate = NULL;
    return fmi2OK;
}

/* serialized: a version tag, then the State bytes */
#define STATE_TAG 0x46414331u /* "FAC1" */

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size)
{
    (void)c; (void)FMUstate;
    if (size == NULL) return fmi2Error;
    *size = sizeof(unsigned) + sizeof(State);
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size)
{
    const unsigned tag = STATE_TAG;
    Instance *inst = (Instance *)c;
    if (inst == NULL || FMUstate == NULL || serializedState == NULL) return fmi2Error;
    if (size < sizeof tag + sizeof(State)) {
        LOG_ERROR(inst, "%s: serialization buffer of %zu bytes is too small", inst->instance_name, size);
        return fmi2Error;
    }
    memcpy(serializedState, &tag, sizeof tag);
    memcpy(serializedState + sizeof tag, FMUstate, sizeof(State));
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate)
{
    unsigned tag = 0;
    Instance *inst = (Instance *)c;
    State *copy;
    if (inst == NULL || serializedState == NULL || FMUstate == NULL) return fmi2Error;
    if (size != sizeof tag + sizeof(State)) {
        LOG_ERROR(inst, "%s: serialized state has %zu bytes, expected %zu", inst->instance_name, size,
                  sizeof tag + sizeof(State));
        return fmi2Error;
    }
    memcpy(&tag, serializedState, sizeof tag);
    if (tag != STATE_TAG) {
        LOG_ERROR(inst, "%s: not a serialized " MODEL_IDENTIFIER_STRING " state", inst->instance_name);
        return fmi2Error;
    }
    copy = (State *)(*FMUstate != NULL ? *FMUstate : malloc(sizeof(State)));
    if (copy == NULL) return fmi2Error;
    memcpy(copy, serializedState + sizeof tag, sizeof(State));
    *FMUstate = copy;
    return fmi2OK;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[],
                                        size_t nUnknown, const fmi2ValueReference vKnown_ref[],
                                        size_t nKnown, const fmi2Real dvKnown[], fmi2Real dvUnknown[])
{
    (void)vUnknown_ref; (void)nUnknown; (void)vKnown_ref; (void)nKnown; (void)dvKnown; (void)dvUnknown;
    LOG_ERROR((Instance *)c, "%s: directional derivatives are not provided",
              c ? ((Instance *)c)->instance_name : "?");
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
    int i;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (inst == NULL) return fmi2Error;
    if (!allowed(inst, "fmi2DoStep", ST_STEP)) return fmi2Error;  /* error: after a failure */
    if (!isfinite(currentCommunicationPoint) || !isfinite(communicationStepSize) ||
        communicationStepSize < 0.0) {
        LOG_ERROR(inst, "%s: doStep from t = %.9g s with step %.9g s: invalid time or step",
                  inst->instance_name, currentCommunicationPoint, communicationStepSize);
        return fmi2Error;
    }
    for (i = 0; i < N_CHANNELS; ++i)
        inst->s.memory[i] = play(&inst->s.channel[i], inst->s.memory[i], inst->s.command[i]);
    inst->s.time = currentCommunicationPoint + communicationStepSize;
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component c)
{
    Instance *inst = (Instance *)c;
    if (inst == NULL) return fmi2Error;
    LOG_ERROR(inst, "%s: fmi2CancelStep: doStep never returns fmi2Pending", inst->instance_name);
    return fmi2Error;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value)
{
    Instance *inst = (Instance *)c;
    if (inst == NULL) return fmi2Error;
    if (!allowed(inst, "fmi2GetStatus", ALLOWED_STATUS)) return fmi2Error;
    if (value == NULL || s != fmi2DoStepStatus) return fmi2Discard;
    *value = fmi2OK; /* allowed only before an error */
    return fmi2OK;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value)
{
    Instance *inst = (Instance *)c;
    if (inst == NULL) return fmi2Error;
    if (!allowed(inst, "fmi2GetRealStatus", ALLOWED_STATUS)) return fmi2Error;
    if (value == NULL || s != fmi2LastSuccessfulTime) return fmi2Discard;
    *value = inst->s.time;
    return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value)
{
    (void)c; (void)s; (void)value;
    return fmi2Discard;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value)
{
    Instance *inst = (Instance *)c;
    if (inst == NULL) return fmi2Error;
    if (!allowed(inst, "fmi2GetBooleanStatus", ALLOWED_STATUS)) return fmi2Error;
    if (value == NULL || s != fmi2Terminated) return fmi2Discard;
    *value = fmi2False; /* allowed only before an error */
    return fmi2OK;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value)
{
    (void)c; (void)s; (void)value;
    return fmi2Discard;
}

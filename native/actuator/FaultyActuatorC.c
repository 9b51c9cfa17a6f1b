/*
 * FaultyActuatorC: the faulty actuator of fmus/actuator/README.md as a native FMI 2.0 co-simulation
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
#include <stdint.h>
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

/* paper defaults (the paper's Section 4), the start values of the model description */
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

/* ------------------------------------------------------------------ FMI: serialized state
 * The layout of fmus/_fmi/state_format.py (its docstring is the specification), format version
 * 1: magic, version, total length, model identifier, GUID, named typed fields, CRC-32 of all
 * bytes before it; little-endian. Only numbers are read, every length is checked against the
 * bytes that are left, and a state that is not well formed, damaged, of another FMU or GUID,
 * or of another format version is refused with fmi2Error and changes nothing. */
static const unsigned char STATE_MAGIC[8] = {0x89, 'T', 'C', 'S', '\r', '\n', 0x1a, '\n'};
#define STATE_FORMAT_VERSION 1u
#define STATE_PREAMBLE 16 /* magic, version, total length */
enum { KIND_NONE, KIND_FLOAT, KIND_FLOATS, KIND_INTEGER, KIND_BOOLEAN, KIND_TEXT };
#define N_STATE_FIELDS (N_CHANNELS * FIELDS_PER_CHANNEL + 5)

/* the fields of a serialized State: name, kind, count, where the value lives */
typedef struct {
    char name[48];
    int kind;
    unsigned count;
    double *reals; /* FLOAT, FLOATS */
    int *integer;  /* INTEGER, BOOLEAN */
} StateField;

static void state_fields(State *s, StateField field[N_STATE_FIELDS])
{
    int i, f, n = 0;
    memset(field, 0, N_STATE_FIELDS * sizeof *field);
    for (i = 0; i < N_CHANNELS; ++i) {
        for (f = 0; f < FIELDS_PER_CHANNEL; ++f, ++n) {
            snprintf(field[n].name, sizeof field[n].name, "parameters/%s_%s", CHANNEL[i], FIELD[f]);
            field[n].count = 1;
            if (f == F_HEALTHY || f == F_NO_BACKLASH) {
                field[n].kind = KIND_BOOLEAN;
                field[n].integer = f == F_HEALTHY ? &s->channel[i].healthy : &s->channel[i].no_backlash;
            } else {
                field[n].kind = KIND_FLOAT;
                field[n].reals = real_parameter(s, (fmi2ValueReference)(i * FIELDS_PER_CHANNEL + f));
            }
        }
    }
    field[n++] = (StateField){"inputs", KIND_FLOATS, N_CHANNELS, s->command, NULL};
    field[n++] = (StateField){"core", KIND_FLOATS, N_CHANNELS, s->memory, NULL};
    field[n++] = (StateField){"time", KIND_FLOAT, 1, &s->time, NULL};
    field[n++] = (StateField){"phase", KIND_INTEGER, 1, NULL, (int *)&s->phase};
    field[n++] = (StateField){"failed", KIND_BOOLEAN, 1, NULL, &s->failed};
}

static uint32_t crc32_of(const unsigned char *data, size_t size)
{
    uint32_t crc = 0xFFFFFFFFu;
    size_t k;
    int bit;
    for (k = 0; k < size; ++k) {
        crc ^= data[k];
        for (bit = 0; bit < 8; ++bit) crc = (crc >> 1) ^ (0xEDB88320u & (0u - (crc & 1u)));
    }
    return ~crc;
}

/* writes little-endian values into buffer (or only counts them when buffer is NULL) */
typedef struct { unsigned char *buffer; size_t position; } Writer;

static void put_uint(Writer *w, uint64_t value, int bytes)
{
    int k;
    for (k = 0; k < bytes; ++k, ++w->position)
        if (w->buffer) w->buffer[w->position] = (unsigned char)(value >> (8 * k));
}

static void put_bytes(Writer *w, const void *data, size_t size)
{
    if (w->buffer) memcpy(w->buffer + w->position, data, size);
    w->position += size;
}

static void put_text16(Writer *w, const char *text)
{
    put_uint(w, strlen(text), 2);
    put_bytes(w, text, strlen(text));
}

static void put_real(Writer *w, double value)
{
    uint64_t bits;
    memcpy(&bits, &value, sizeof bits);
    put_uint(w, bits, 8);
}

/* the serialized state (buffer NULL: nothing written); returns its size */
static size_t write_state(const State *state, unsigned char *buffer)
{
    Writer w = {buffer, 0};
    StateField field[N_STATE_FIELDS];
    State copy = *state;
    unsigned k;
    int n;
    state_fields(&copy, field);
    put_bytes(&w, STATE_MAGIC, sizeof STATE_MAGIC);
    put_uint(&w, STATE_FORMAT_VERSION, 4);
    put_uint(&w, 0, 4); /* the total length, filled in below */
    put_text16(&w, MODEL_IDENTIFIER_STRING);
    put_text16(&w, FMU_GUID);
    put_uint(&w, N_STATE_FIELDS, 4);
    for (n = 0; n < N_STATE_FIELDS; ++n) {
        put_text16(&w, field[n].name);
        put_uint(&w, (uint64_t)field[n].kind, 1);
        put_uint(&w, field[n].count, 4);
        for (k = 0; k < field[n].count; ++k) {
            if (field[n].kind == KIND_BOOLEAN) put_uint(&w, *field[n].integer ? 1 : 0, 1);
            else if (field[n].kind == KIND_INTEGER) put_uint(&w, (uint64_t)(int64_t)*field[n].integer, 8);
            else put_real(&w, field[n].reals[k]);
        }
    }
    if (buffer) {
        Writer total = {buffer, 12};
        put_uint(&total, w.position + 4, 4);
        put_uint(&w, crc32_of(buffer, w.position), 4);
    } else {
        w.position += 4;
    }
    return w.position;
}

/* reads little-endian values; take() refuses any length beyond the bytes that are left */
typedef struct { const unsigned char *data; size_t position, end; } Reader;

static const unsigned char *take(Reader *r, size_t size)
{
    const unsigned char *p;
    if (size > r->end - r->position) return NULL;
    p = r->data + r->position;
    r->position += size;
    return p;
}

static int get_uint(Reader *r, int bytes, uint64_t *value)
{
    const unsigned char *p = take(r, (size_t)bytes);
    int k;
    if (p == NULL) return 0;
    *value = 0;
    for (k = 0; k < bytes; ++k) *value |= (uint64_t)p[k] << (8 * k);
    return 1;
}

/* reads a u16-length text (not NUL-terminated); 0 when truncated */
static int get_text16(Reader *r, const char **text, size_t *length)
{
    uint64_t n;
    if (!get_uint(r, 2, &n) || (*text = (const char *)take(r, (size_t)n)) == NULL) return 0;
    *length = (size_t)n;
    return 1;
}

static int text_is(const char *text, size_t length, const char *expected)
{
    return length == strlen(expected) && memcmp(text, expected, length) == 0;
}

#define REFUSE(...) do { LOG_ERROR(inst, __VA_ARGS__); return fmi2Error; } while (0)

/* decodes serialized into *state (a copy of the instance's state overwritten field by field) */
static fmi2Status read_state(Instance *inst, const unsigned char *data, size_t size, State *state)
{
    Reader r = {data, 0, size >= 4 ? size - 4 : 0};
    StateField field[N_STATE_FIELDS];
    int seen[N_STATE_FIELDS] = {0};
    uint64_t version = 0, total = 0, stored_crc = 0, count = 0, kind = 0, n_values = 0, value = 0, f;
    const char *text = NULL;
    size_t length = 0;
    unsigned k;
    int n;
    const char *name = inst->instance_name;
    if (size < STATE_PREAMBLE + 4 || memcmp(data, STATE_MAGIC, sizeof STATE_MAGIC) != 0)
        REFUSE("%s: fmi2DeSerializeFMUstate: %zu bytes that do not start with the serialized-state "
               "magic: not an FMU state of timoshenko-cosim", name, size);
    r.position = sizeof STATE_MAGIC;
    get_uint(&r, 4, &version);
    get_uint(&r, 4, &total);
    if (version != STATE_FORMAT_VERSION)
        REFUSE("%s: fmi2DeSerializeFMUstate: format version %llu: this FMU reads version %u only",
               name, (unsigned long long)version, STATE_FORMAT_VERSION);
    if (total != size)
        REFUSE("%s: fmi2DeSerializeFMUstate: %zu bytes where the header declares %llu: truncated or "
               "padded", name, size, (unsigned long long)total);
    r.position = size - 4;
    r.end = size;
    get_uint(&r, 4, &stored_crc);
    if (crc32_of(data, size - 4) != (uint32_t)stored_crc)
        REFUSE("%s: fmi2DeSerializeFMUstate: the CRC-32 checksum does not match: the state is damaged",
               name);
    r.position = STATE_PREAMBLE;
    r.end = size - 4;
    if (!get_text16(&r, &text, &length) || !text_is(text, length, MODEL_IDENTIFIER_STRING))
        REFUSE("%s: fmi2DeSerializeFMUstate: the state is of model %.*s, not " MODEL_IDENTIFIER_STRING,
               name, text ? (int)(length > 200 ? 200 : length) : 0, text ? text : "");
    if (!get_text16(&r, &text, &length) || !text_is(text, length, FMU_GUID))
        REFUSE("%s: fmi2DeSerializeFMUstate: the state has GUID %.*s, this FMU is %s", name,
               text ? (int)(length > 200 ? 200 : length) : 0, text ? text : "", FMU_GUID);
    state_fields(state, field);
    if (!get_uint(&r, 4, &count) || count != N_STATE_FIELDS)
        REFUSE("%s: fmi2DeSerializeFMUstate: the state has %llu fields, expected %d", name,
               (unsigned long long)count, N_STATE_FIELDS);
    for (f = 0; f < count; ++f) {
        if (!get_text16(&r, &text, &length) || !get_uint(&r, 1, &kind) || !get_uint(&r, 4, &n_values))
            REFUSE("%s: fmi2DeSerializeFMUstate: field %llu is truncated", name, (unsigned long long)f);
        for (n = 0; n < N_STATE_FIELDS && !text_is(text, length, field[n].name); ++n) {}
        if (n == N_STATE_FIELDS || seen[n] || kind != (uint64_t)field[n].kind || n_values != field[n].count)
            REFUSE("%s: fmi2DeSerializeFMUstate: field %.*s (kind %llu, count %llu) is unknown, "
                   "repeated or of the wrong kind or count", name, (int)(length > 60 ? 60 : length),
                   text, (unsigned long long)kind, (unsigned long long)n_values);
        seen[n] = 1;
        for (k = 0; k < field[n].count; ++k) {
            if (!get_uint(&r, kind == KIND_BOOLEAN ? 1 : 8, &value))
                REFUSE("%s: fmi2DeSerializeFMUstate: field %s is truncated", name, field[n].name);
            if (kind == KIND_BOOLEAN && value > 1)
                REFUSE("%s: fmi2DeSerializeFMUstate: field %s = %llu: a boolean must be 0 or 1", name,
                       field[n].name, (unsigned long long)value);
            if (kind == KIND_INTEGER && value > PHASE_TERMINATED) /* the phase */
                REFUSE("%s: fmi2DeSerializeFMUstate: field %s = %lld is not a phase of the FMU", name,
                       field[n].name, (long long)(int64_t)value);
            if (kind == KIND_BOOLEAN || kind == KIND_INTEGER) *field[n].integer = (int)value;
            else memcpy(&field[n].reals[k], &value, sizeof(double));
        }
    }
    if (r.position != r.end)
        REFUSE("%s: fmi2DeSerializeFMUstate: %zu bytes after the last field", name, r.end - r.position);
    if (!isfinite(state->time)) REFUSE("%s: fmi2DeSerializeFMUstate: time is not finite", name);
    for (k = 0; k < N_CHANNELS; ++k)
        if (!isfinite(state->command[k]) || !isfinite(state->memory[k]))
            REFUSE("%s: fmi2DeSerializeFMUstate: %s command or memory is not finite", name, CHANNEL[k]);
    if (state->phase >= PHASE_STEPPING) { /* parameters in use: the checks of initialization */
        Instance probe = *inst;
        probe.s = *state;
        if (validate(&probe) != fmi2OK) return fmi2Error;
    }
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size)
{
    if (c == NULL || FMUstate == NULL || size == NULL) return fmi2Error;
    *size = write_state((const State *)FMUstate, NULL);
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size)
{
    Instance *inst = (Instance *)c;
    size_t needed;
    if (inst == NULL || FMUstate == NULL || serializedState == NULL) return fmi2Error;
    needed = write_state((const State *)FMUstate, NULL);
    if (size < needed) {
        LOG_ERROR(inst, "%s: serialization buffer of %zu bytes is too small: %zu needed",
                  inst->instance_name, size, needed);
        return fmi2Error;
    }
    write_state((const State *)FMUstate, (unsigned char *)serializedState);
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate)
{
    Instance *inst = (Instance *)c;
    State decoded, *copy;
    if (inst == NULL || serializedState == NULL || FMUstate == NULL) return fmi2Error;
    decoded = inst->s;
    if (read_state(inst, (const unsigned char *)serializedState, size, &decoded) != fmi2OK)
        return fmi2Error;
    copy = (State *)(*FMUstate != NULL ? *FMUstate : malloc(sizeof(State)));
    if (copy == NULL) return fmi2Error;
    *copy = decoded;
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

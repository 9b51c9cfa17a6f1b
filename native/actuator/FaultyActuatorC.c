/*
 * FaultyActuatorC: the faulty actuator of fmus/actuator/README.md as a native FMI 2.0
 * co-simulation FMU (no Python inside): the variable table and hooks of block.h over
 * actuator_core.h; fmi2_block.c does the FMI.
 *
 * Same interface as the Python FMU "FaultyActuator" (its model description, with only the
 * identity changed: fmus/native.py), bit-identical outputs. Outputs at a communication point:
 * the play operator applied to the current command against the committed memory (direct
 * feedthrough, pure, any number of reads); fmi2DoStep commits the memory once.
 */

/* The version of the Python block FaultyActuator this C code mirrors: the code digest of its
 * FMU (fmus/build.py block_code_digest: fmus/actuator, the shared modules it bundles, its entry
 * script). fmus/native.py builds this twin only for that version and records it as the
 * FMU's version; after porting a change of the block, record its new digest here
 * (python -m fmus.native --record-mirrors). */
#define MIRRORS_CODE_DIGEST "38b4ac175a8b"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "actuator_core.h"
#include "block.h"
#include "FaultyActuatorC_description.h"

/* the value references of one channel's parameters, by name */
typedef struct {
    fmi2ValueReference slope, right_crossing, left_crossing, failure_time, effectiveness,
        ramp_duration, healthy, no_backlash;
} ChannelReferences;

#define CHANNEL_REFERENCES(c)                                                                 \
    {VR_##c##_slope, VR_##c##_right_crossing, VR_##c##_left_crossing, VR_##c##_failure_time, \
     VR_##c##_effectiveness, VR_##c##_ramp_duration, VR_##c##_healthy, VR_##c##_no_backlash}

static const ChannelReferences CHANNEL[ACTUATOR_CHANNELS] = {
    CHANNEL_REFERENCES(tip_force), CHANNEL_REFERENCES(tip_moment), CHANNEL_REFERENCES(hub_torque)};

/* the commands (inputs) and each kind of output are consecutive by channel: the core reads and
 * writes them in place from the first channel's */
#define BY_CHANNEL(first, second, third)                                                      \
    (BLOCK_FOLLOWS(first, second) && BLOCK_FOLLOWS(second, third))
BLOCK_ASSERT(ACTUATOR_CHANNELS == 3 &&
             BY_CHANNEL(tip_force_command, tip_moment_command, hub_torque_command) &&
             BY_CHANNEL(tip_force, tip_moment, hub_torque) &&
             BY_CHANNEL(tip_force_ideal, tip_moment_ideal, hub_torque_ideal) &&
             BY_CHANNEL(effectiveness_1, effectiveness_2, effectiveness_3),
             commands_and_outputs_are_consecutive_by_channel);

static ActuatorChannel channel_parameters(const double *values, int i)
{
    const ChannelReferences *r = &CHANNEL[i];
    ActuatorChannel c;
    c.slope = values[r->slope];
    c.right_crossing = values[r->right_crossing];
    c.left_crossing = values[r->left_crossing];
    c.failure_time = values[r->failure_time];
    c.effectiveness = values[r->effectiveness];
    c.ramp_duration = values[r->ramp_duration];
    c.healthy = values[r->healthy] != 0.0;
    c.no_backlash = values[r->no_backlash] != 0.0;
    return c;
}

/* the message of ChannelParameters.validate for the rule channel i breaks */
static void describe_problem(ActuatorProblem problem, const double *values, int i, BlockMessage message)
{
    const ChannelReferences *r = &CHANNEL[i];
    fmi2ValueReference vr = r->slope;
    const char *allowed = "finite and > 0 (backlash slope omega)";
    BlockNumber a, b;
    switch (problem) {
    case ACTUATOR_CROSSINGS_ORDER:
        snprintf(message, BLOCK_MESSAGE_SIZE, "invalid parameter: %s = %s must be greater than "
                 "%s = %s (backlash crossings A_r > A_l)", VARIABLES[r->right_crossing].name,
                 block_number(a, values[r->right_crossing]), VARIABLES[r->left_crossing].name,
                 block_number(b, values[r->left_crossing]));
        return;
    case ACTUATOR_BAD_RIGHT_CROSSING: vr = r->right_crossing;
        allowed = "a finite number greater than left_crossing (backlash crossings A_r > A_l)"; break;
    case ACTUATOR_BAD_LEFT_CROSSING: vr = r->left_crossing;
        allowed = "a finite number less than right_crossing (backlash crossings A_r > A_l)"; break;
    case ACTUATOR_BAD_FAILURE_TIME: vr = r->failure_time; allowed = ">= 0 s (failure time t_f)"; break;
    case ACTUATOR_BAD_EFFECTIVENESS: vr = r->effectiveness;
        allowed = "in (0, 1] (effectiveness varsigma after the failure)"; break;
    case ACTUATOR_BAD_RAMP_DURATION: vr = r->ramp_duration;
        allowed = ">= 0 s (failure ramp duration)"; break;
    default: break;
    }
    snprintf(message, BLOCK_MESSAGE_SIZE, "invalid parameter: %s = %s is out of range: must be %s",
             VARIABLES[vr].name, block_number(a, values[vr]), allowed);
}

static BlockStatus check_parameters(const double *values, BlockMessage message)
{
    int i;
    for (i = 0; i < ACTUATOR_CHANNELS; ++i) {
        const ActuatorChannel c = channel_parameters(values, i);
        const ActuatorProblem problem = actuator_check_channel(&c);
        if (problem != ACTUATOR_VALID) {
            describe_problem(problem, values, i, message);
            return BLOCK_ERROR;
        }
    }
    return BLOCK_OK;
}

static void *create(const double *values, BlockMessage message)
{
    ActuatorChannel channels[ACTUATOR_CHANNELS];
    ActuatorCore *core = (ActuatorCore *)malloc(sizeof *core);
    int i;
    (void)message; /* NULL: out of memory, fmi2_block.c says so */
    if (core == NULL) return NULL;
    for (i = 0; i < ACTUATOR_CHANNELS; ++i) channels[i] = channel_parameters(values, i);
    actuator_init(core, channels);
    return core;
}

static void *clone(const void *core)
{
    ActuatorCore *copy = (ActuatorCore *)malloc(sizeof *copy);
    if (copy != NULL) memcpy(copy, core, sizeof *copy);
    return copy;
}

static void destroy(void *core) { free(core); }

static size_t arrays(void *core, BlockArray out[BLOCK_MAX_ARRAYS])
{
    out[0].name = "core"; /* the memories v_{k-1}, as the Python FMU's core state */
    out[0].data = ((ActuatorCore *)core)->memory;
    out[0].count = ACTUATOR_CHANNELS;
    return 1;
}

static BlockStatus outputs(const void *core, double time, double *values, unsigned group,
                           BlockMessage message)
{
    (void)group; (void)message;
    actuator_evaluate((const ActuatorCore *)core, time, &values[VR_tip_force_command],
                      &values[VR_tip_force], &values[VR_tip_force_ideal],
                      &values[VR_effectiveness_1]);
    return BLOCK_OK;
}

static BlockStatus step(void *core, double time, double h, const double *values, BlockMessage message)
{
    (void)h; (void)message;
    actuator_commit((ActuatorCore *)core, time, &values[VR_tip_force_command]);
    return BLOCK_OK;
}

const BlockDescription BLOCK = {
    MODEL_IDENTIFIER, FMU_GUID, VARIABLES, N_VARIABLES,
    check_parameters, create, clone, destroy, arrays, NULL,
    1, NULL, outputs, step};

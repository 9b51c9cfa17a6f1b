/* actuator_core.c: the faulty actuator's physics (see actuator_core.h), as fmus/actuator/backlash.py */
#include "actuator_core.h"

#include <math.h>

double actuator_play(double v_previous, double u, double slope, double right_crossing,
                     double left_crossing)
{
    const double lower = slope * (u - right_crossing);
    const double upper = slope * (u - left_crossing);
    double v = v_previous;
    if (v < lower) v = lower;
    if (v > upper) v = upper;
    return v;
}

ActuatorProblem actuator_check_channel(const ActuatorChannel *c)
{
    if (!isfinite(c->slope) || !(c->slope > 0.0)) return ACTUATOR_BAD_SLOPE;
    if (!isfinite(c->right_crossing)) return ACTUATOR_BAD_RIGHT_CROSSING;
    if (!isfinite(c->left_crossing)) return ACTUATOR_BAD_LEFT_CROSSING;
    if (!(c->right_crossing > c->left_crossing)) return ACTUATOR_CROSSINGS_ORDER;
    if (!isfinite(c->failure_time) || !(c->failure_time >= 0.0)) return ACTUATOR_BAD_FAILURE_TIME;
    if (!(c->effectiveness > 0.0 && c->effectiveness <= 1.0)) return ACTUATOR_BAD_EFFECTIVENESS;
    if (!isfinite(c->ramp_duration) || !(c->ramp_duration >= 0.0)) return ACTUATOR_BAD_RAMP_DURATION;
    return ACTUATOR_VALID;
}

void actuator_init(ActuatorCore *core, const ActuatorChannel channels[ACTUATOR_CHANNELS])
{
    int i;
    for (i = 0; i < ACTUATOR_CHANNELS; ++i) {
        const ActuatorChannel *c = &channels[i];
        ActuatorConstants *k = &core->constants[i];
        k->slope = c->slope;
        k->right = c->no_backlash ? 0.0 : c->right_crossing;
        k->left = c->no_backlash ? 0.0 : c->left_crossing;
        k->t_fail = c->healthy ? HUGE_VAL : c->failure_time;
        k->t_end = c->healthy ? HUGE_VAL : c->failure_time + c->ramp_duration;
        k->effectiveness = c->effectiveness;
        k->ramp = c->ramp_duration;
        core->memory[i] = 0.0;
    }
}

/* varsigma(t) of one channel's constants */
static double effectiveness_at(const ActuatorConstants *k, double t)
{
    if (t < k->t_fail) return 1.0;
    if (t >= k->t_end) return k->effectiveness;
    return 1.0 + (k->effectiveness - 1.0) * ((t - k->t_fail) / k->ramp);
}

void actuator_evaluate(const ActuatorCore *core, double t, const double commands[ACTUATOR_CHANNELS],
                       double tau[ACTUATOR_CHANNELS], double ideal[ACTUATOR_CHANNELS],
                       double effectiveness[ACTUATOR_CHANNELS])
{
    int i;
    for (i = 0; i < ACTUATOR_CHANNELS; ++i) {
        const ActuatorConstants *k = &core->constants[i];
        const double v = actuator_play(core->memory[i], commands[i], k->slope, k->right, k->left);
        const double e = effectiveness_at(k, t);
        tau[i] = e * v;
        ideal[i] = v;
        effectiveness[i] = e;
    }
}

void actuator_commit(ActuatorCore *core, double t, const double commands[ACTUATOR_CHANNELS])
{
    double tau[ACTUATOR_CHANNELS], ideal[ACTUATOR_CHANNELS], effectiveness[ACTUATOR_CHANNELS];
    int i;
    actuator_evaluate(core, t, commands, tau, ideal, effectiveness);
    for (i = 0; i < ACTUATOR_CHANNELS; ++i) core->memory[i] = ideal[i];
}

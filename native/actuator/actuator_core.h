/*
 * actuator_core.h: the faulty actuator's physics in plain C99 (no FMI, no globals, no I/O, no
 * allocation), mirroring fmus/actuator/backlash.py function by function. Per channel i (tip
 * force, tip moment, hub torque; fmus/actuator/README.md):
 *
 *     v_i   = min(max(v_{i,k-1}, omega*(u_i - A_r)), omega*(u_i - A_l))     (play operator)
 *     tau_i = varsigma_i(t) * v_i
 *     varsigma_i(t) = 1 for t < t_f; varsigma for t >= t_f + T; linear in between (T = ramp)
 *
 * The same IEEE operations in the same order as the Python core (compile with
 * -ffp-contract=off): the outputs are bit-identical.
 */
#ifndef TIMOSHENKO_ACTUATOR_CORE_H
#define TIMOSHENKO_ACTUATOR_CORE_H

#define ACTUATOR_CHANNELS 3

/* ChannelParameters: one channel's parameters (units: the channel's command unit for the
 * crossings, tau unit per command unit for the slope, s for the times) */
typedef struct {
    double slope;          /* omega > 0 */
    double right_crossing; /* A_r > A_l */
    double left_crossing;  /* A_l */
    double failure_time;   /* t_f >= 0 [s] */
    double effectiveness;  /* varsigma in (0, 1] */
    double ramp_duration;  /* T >= 0 [s]: 0 is the paper's jump */
    int healthy;           /* never fails: varsigma(t) = 1 */
    int no_backlash;       /* A_r = A_l = 0: v = omega*u */
} ActuatorChannel;

/* which rule of ChannelParameters.validate a channel breaks */
typedef enum {
    ACTUATOR_VALID,
    ACTUATOR_BAD_SLOPE,          /* must be finite and > 0 */
    ACTUATOR_BAD_RIGHT_CROSSING, /* must be finite */
    ACTUATOR_BAD_LEFT_CROSSING,  /* must be finite */
    ACTUATOR_CROSSINGS_ORDER,    /* right_crossing must be > left_crossing */
    ACTUATOR_BAD_FAILURE_TIME,   /* must be finite and >= 0 */
    ACTUATOR_BAD_EFFECTIVENESS,  /* must be in (0, 1] */
    ACTUATOR_BAD_RAMP_DURATION   /* must be finite and >= 0 */
} ActuatorProblem;

/* FaultyActuatorModel: the hot-path constants of each channel (healthy: t_fail = inf;
 * no_backlash: A_r = A_l = 0) and the backlash memories v_{k-1} (initially 0) */
typedef struct {
    double slope, right, left, t_fail, t_end, effectiveness, ramp;
} ActuatorConstants;

typedef struct {
    ActuatorConstants constants[ACTUATOR_CHANNELS];
    double memory[ACTUATOR_CHANNELS]; /* v_{k-1} [tau unit] */
} ActuatorCore;

/* play_operator: one step of the discrete play operator from memory v_previous for command u */
double actuator_play(double v_previous, double u, double slope, double right_crossing,
                     double left_crossing);
/* ChannelParameters.validate: the first rule the channel breaks, or ACTUATOR_VALID */
ActuatorProblem actuator_check_channel(const ActuatorChannel *channel);
/* FaultyActuatorModel(channels): the constants of valid channels, memory 0 */
void actuator_init(ActuatorCore *core, const ActuatorChannel channels[ACTUATOR_CHANNELS]);
/* FaultyActuatorModel.evaluate: tau, v and varsigma at time t [s] for the commands against the
 * committed memory (pure) */
void actuator_evaluate(const ActuatorCore *core, double t, const double commands[ACTUATOR_CHANNELS],
                       double tau[ACTUATOR_CHANNELS], double ideal[ACTUATOR_CHANNELS],
                       double effectiveness[ACTUATOR_CHANNELS]);
/* FaultyActuatorModel.commit: the memory advances once, v_k = B(u_k; v_{k-1}) */
void actuator_commit(ActuatorCore *core, double t, const double commands[ACTUATOR_CHANNELS]);

#endif

/*
 * ftc_block.h: what the two controller adapters (AdaptiveFTCC.c, BaselineControllerC.c) share,
 * as fmus/controller/fmu.py's _BoundaryControllerSlave: the block.h hooks over ftc_core.h,
 * parametrized by the FMU's value references (each adapter fills an FtcReferences from its
 * generated description header; the shared code never sees a number).
 */
#ifndef TIMOSHENKO_FTC_BLOCK_H
#define TIMOSHENKO_FTC_BLOCK_H

#include "block.h"
#include "ftc_core.h"

/* a value reference, or NO_VARIABLE where the FMU has no such variable (the baseline has no
 * phi, varphi, omega, initial estimates or estimate outputs: the core's defaults are used) */
#define NO_VARIABLE (-1)

/* for the adapters' tables, where the generated VR_<name> constants are defined: a channel
 * triple name[1..3], no triple, and the references both controllers have (designated
 * initializers: each adapter adds its own, NO_VARIABLE for what it lacks) */
#define FTC_TRIPLE(name) {VR_##name##_1, VR_##name##_2, VR_##name##_3}
#define FTC_NO_TRIPLE {NO_VARIABLE, NO_VARIABLE, NO_VARIABLE}
#define FTC_SHARED_REFERENCES(law_kind)                                                       \
    .kind = law_kind,                                                                        \
    .measurements = VR_theta,                                                                \
    .k = VR_k, .k1 = VR_k1, .k2 = VR_k2, .k3 = VR_k3, .k4 = VR_k4, .K = VR_K, .M = VR_M,      \
    .EI = VR_EI, .J = VR_J, .I_h = VR_I_h, .arm_length = VR_arm_length, .theta_d = VR_theta_d, \
    .derivative_mode = VR_derivative_mode,                                                   \
    .commands = VR_tip_force_command, .varpi = VR_varpi_1

/* what ftc_block.c reads and writes in place (no copy per call), stated at file scope in each
 * adapter: the measurement inputs consecutive in MEASUREMENT_NAMES order, the commands and
 * varpi outputs each consecutive by channel */
#define FTC_CONSECUTIVE_INPUTS_AND_OUTPUTS                                                    \
    BLOCK_ASSERT(BLOCK_FOLLOWS(theta, theta_dot) && BLOCK_FOLLOWS(theta_dot, gamma_tip) &&    \
                 BLOCK_FOLLOWS(gamma_tip, gamma_tip_dot) &&                                   \
                 BLOCK_FOLLOWS(gamma_tip_dot, gamma_slope_tip) &&                             \
                 BLOCK_FOLLOWS(gamma_slope_tip, gamma_slope_tip_dot) &&                       \
                 BLOCK_FOLLOWS(gamma_slope_tip_dot, alpha_tip) &&                             \
                 BLOCK_FOLLOWS(alpha_tip, alpha_tip_dot) &&                                   \
                 BLOCK_FOLLOWS(alpha_tip_dot, alpha_slope_tip) &&                             \
                 BLOCK_FOLLOWS(alpha_slope_tip, alpha_slope_tip_dot) &&                       \
                 BLOCK_FOLLOWS(alpha_slope_tip_dot, x_tip_dot) &&                             \
                 BLOCK_FOLLOWS(tip_force_command, tip_moment_command) &&                      \
                 BLOCK_FOLLOWS(tip_moment_command, hub_torque_command) &&                     \
                 BLOCK_FOLLOWS(varpi_1, varpi_2) && BLOCK_FOLLOWS(varpi_2, varpi_3),          \
                 ftc_measurements_commands_and_varpi_are_consecutive)

/* the value references of one controller FMU, by what they are */
typedef struct {
    FtcKind kind;
    int measurements; /* the first of the inputs, in MEASUREMENT_NAMES order */
    int k, k1, k2, k3, k4;
    int phi[FTC_N_CHANNELS], varphi[FTC_N_CHANNELS], varrho[FTC_N_CHANNELS];
    int omega, K, M, EI, J, I_h, arm_length;
    int theta_d, derivative_mode;
    int qhat_initial[FTC_N_CHANNELS], Qhat_initial[FTC_N_CHANNELS];
    int commands, varpi; /* the first of each by channel: output group 0 (feedthrough) */
    int qhat[FTC_N_CHANNELS], Qhat[FTC_N_CHANNELS];      /* output group 1 (the state) */
} FtcReferences;

/* the output groups: the law at the inputs (commands, varpi), the estimates (qhat, Qhat) */
enum { FTC_GROUP_LAW = 0, FTC_GROUP_ESTIMATES = 1 };

/* the hooks of block.h, for the FMU whose value references are `references` */
void *ftc_block_create(const FtcReferences *references, const double *values,
                       BlockMessage message);
void *ftc_block_clone(const void *core);
void ftc_block_destroy(void *core);
/* the state as the one FLOATS field "core", laws.py get_state's layout (the Python FMU's) */
size_t ftc_block_arrays(void *core, BlockArray arrays[BLOCK_MAX_ARRAYS]);
BlockStatus ftc_block_check_state(const void *core, const double *values, BlockMessage message);
BlockStatus ftc_block_outputs(const void *core, double time, double *values, unsigned group,
                              BlockMessage message);
BlockStatus ftc_block_step(void *core, double time, double h, const double *values,
                           BlockMessage message);

#endif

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
    .measurements = {VR_theta, VR_theta_dot, VR_gamma_tip, VR_gamma_tip_dot,                 \
                     VR_gamma_slope_tip, VR_gamma_slope_tip_dot, VR_alpha_tip,               \
                     VR_alpha_tip_dot, VR_alpha_slope_tip, VR_alpha_slope_tip_dot,           \
                     VR_x_tip_dot},                                                          \
    .k = VR_k, .k1 = VR_k1, .k2 = VR_k2, .k3 = VR_k3, .k4 = VR_k4, .K = VR_K, .M = VR_M,      \
    .EI = VR_EI, .J = VR_J, .I_h = VR_I_h, .arm_length = VR_arm_length, .theta_d = VR_theta_d, \
    .derivative_mode = VR_derivative_mode,                                                   \
    .commands = {VR_tip_force_command, VR_tip_moment_command, VR_hub_torque_command},        \
    .varpi = FTC_TRIPLE(varpi)

/* the value references of one controller FMU, by what they are */
typedef struct {
    FtcKind kind;
    int measurements[FTC_N_MEASUREMENTS]; /* inputs, in MEASUREMENT_NAMES order */
    int k, k1, k2, k3, k4;
    int phi[FTC_N_CHANNELS], varphi[FTC_N_CHANNELS], varrho[FTC_N_CHANNELS];
    int omega, K, M, EI, J, I_h, arm_length;
    int theta_d, derivative_mode;
    int qhat_initial[FTC_N_CHANNELS], Qhat_initial[FTC_N_CHANNELS];
    int commands[FTC_N_CHANNELS], varpi[FTC_N_CHANNELS]; /* output group 0 (feedthrough) */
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

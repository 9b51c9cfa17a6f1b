/*
 * AdaptiveFTCC: the paper's boundary adaptive fault-tolerant controller (eqs 28-35,
 * fmus/controller/README.md) as a native FMI 2.0 co-simulation FMU (no Python inside): the
 * value references of its generated description header, over the hooks both controllers share
 * (ftc_block.h, ftc_core.h); fmi2_block.c does the FMI.
 *
 * Same interface as the Python FMU "AdaptiveFTC" (its model description, with only the
 * identity changed: fmus/native.py), bit-identical outputs. Outputs: the commands and varpi of
 * the law at the current inputs (direct feedthrough, pure) and the estimates qhat, Qhat of the
 * state; fmi2DoStep advances the estimates by RK4 at the held inputs.
 */
#include "AdaptiveFTCC_description.h"
#include "ftc_block.h"

#define TRIPLE(name) {VR_##name##_1, VR_##name##_2, VR_##name##_3}
#define NONE3 {NO_VARIABLE, NO_VARIABLE, NO_VARIABLE}

static const FtcReferences REFERENCES = {
    FTC_ADAPTIVE,
    {VR_theta, VR_theta_dot, VR_gamma_tip, VR_gamma_tip_dot, VR_gamma_slope_tip,
     VR_gamma_slope_tip_dot, VR_alpha_tip, VR_alpha_tip_dot, VR_alpha_slope_tip,
     VR_alpha_slope_tip_dot, VR_x_tip_dot},
    VR_k, VR_k1, VR_k2, VR_k3, VR_k4,
    TRIPLE(phi), TRIPLE(varphi), NONE3,
    VR_omega, VR_K, VR_M, VR_EI, VR_J, VR_I_h, VR_arm_length,
    VR_theta_d, VR_derivative_mode,
    TRIPLE(qhat_initial), TRIPLE(Qhat_initial),
    {VR_tip_force_command, VR_tip_moment_command, VR_hub_torque_command}, TRIPLE(varpi),
    TRIPLE(qhat), TRIPLE(Qhat)};

static void *create(const double *values, BlockMessage message)
{
    return ftc_block_create(&REFERENCES, values, message);
}

/* the estimates are the state's: a new input does not change them */
static unsigned group_of(fmi2ValueReference vr)
{
    return vr >= VR_qhat_1 && vr <= VR_Qhat_3 ? FTC_GROUP_ESTIMATES : FTC_GROUP_LAW;
}

const BlockDescription BLOCK = {
    MODEL_IDENTIFIER, FMU_GUID, VARIABLES, N_VARIABLES,
    NULL, create, ftc_block_clone, ftc_block_destroy, ftc_block_arrays, ftc_block_check_state,
    2, group_of, ftc_block_outputs, ftc_block_step};

/*
 * BaselineControllerC: the comparison controller of eqs 67-69 (He et al. 2018,
 * fmus/controller/README.md) as a native FMI 2.0 co-simulation FMU (no Python inside): the
 * value references of its generated description header, over the hooks both controllers share
 * (ftc_block.h, ftc_core.h); fmi2_block.c does the FMI.
 *
 * Same interface as the Python FMU "BaselineController" (its model description, with only the
 * identity changed: fmus/native.py), bit-identical outputs. Outputs: the commands and varpi of
 * the law at the current inputs (direct feedthrough, pure); no adaptive state (in derivative
 * modes 1/2 the held position samples are its state, committed by fmi2DoStep). It has no
 * omega, phi, varphi: the core's defaults, which eqs 67-69 do not use.
 */
#include "BaselineControllerC_description.h"
#include "ftc_block.h"

#define TRIPLE(name) {VR_##name##_1, VR_##name##_2, VR_##name##_3}
#define NONE3 {NO_VARIABLE, NO_VARIABLE, NO_VARIABLE}

static const FtcReferences REFERENCES = {
    FTC_BASELINE,
    {VR_theta, VR_theta_dot, VR_gamma_tip, VR_gamma_tip_dot, VR_gamma_slope_tip,
     VR_gamma_slope_tip_dot, VR_alpha_tip, VR_alpha_tip_dot, VR_alpha_slope_tip,
     VR_alpha_slope_tip_dot, VR_x_tip_dot},
    VR_k, VR_k1, VR_k2, VR_k3, VR_k4,
    NONE3, NONE3, TRIPLE(varrho),
    NO_VARIABLE, VR_K, VR_M, VR_EI, VR_J, VR_I_h, VR_arm_length,
    VR_theta_d, VR_derivative_mode,
    NONE3, NONE3,
    {VR_tip_force_command, VR_tip_moment_command, VR_hub_torque_command}, TRIPLE(varpi),
    NONE3, NONE3};

static void *create(const double *values, BlockMessage message)
{
    return ftc_block_create(&REFERENCES, values, message);
}

const BlockDescription BLOCK = {
    MODEL_IDENTIFIER, FMU_GUID, VARIABLES, N_VARIABLES,
    NULL, create, ftc_block_clone, ftc_block_destroy, ftc_block_arrays, ftc_block_check_state,
    1, NULL, ftc_block_outputs, ftc_block_step};

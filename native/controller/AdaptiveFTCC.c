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

/* The version of the Python block AdaptiveFTC this C code mirrors: the code digest of its
 * FMU (fmus/build.py block_code_digest: fmus/controller, the shared modules it bundles, its entry
 * script). fmus/native.py builds this twin only for that version and records it as the
 * FMU's version; after porting a change of the block, record its new digest here
 * (python -m fmus.native --record-mirrors). */
#define MIRRORS_CODE_DIGEST "ad5368470694"

#include "AdaptiveFTCC_description.h"
#include "ftc_block.h"

FTC_CONSECUTIVE_INPUTS_AND_OUTPUTS;

static const FtcReferences REFERENCES = {
    FTC_SHARED_REFERENCES(FTC_ADAPTIVE),
    .phi = FTC_TRIPLE(phi), .varphi = FTC_TRIPLE(varphi), .varrho = FTC_NO_TRIPLE,
    .omega = VR_omega, .qhat_initial = FTC_TRIPLE(qhat_initial),
    .Qhat_initial = FTC_TRIPLE(Qhat_initial), .qhat = FTC_TRIPLE(qhat), .Qhat = FTC_TRIPLE(Qhat)};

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

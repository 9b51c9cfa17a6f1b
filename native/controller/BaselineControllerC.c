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

/* The version of the Python block BaselineController this C code mirrors: the code digest of its
 * FMU (fmus/build.py block_code_digest: fmus/controller, the shared modules it bundles, its entry
 * script). fmus/native.py builds this twin only for that version and records it as the
 * FMU's version; after porting a change of the block, record its new digest here
 * (python -m fmus.native --record-mirrors). */
#define MIRRORS_CODE_DIGEST "f2bdb8ec2bbc"

#include "BaselineControllerC_description.h"
#include "ftc_block.h"

FTC_CONSECUTIVE_INPUTS_AND_OUTPUTS;

static const FtcReferences REFERENCES = {
    FTC_SHARED_REFERENCES(FTC_BASELINE),
    .phi = FTC_NO_TRIPLE, .varphi = FTC_NO_TRIPLE, .varrho = FTC_TRIPLE(varrho),
    .omega = NO_VARIABLE, .qhat_initial = FTC_NO_TRIPLE, .Qhat_initial = FTC_NO_TRIPLE,
    .qhat = FTC_NO_TRIPLE, .Qhat = FTC_NO_TRIPLE};

static void *create(const double *values, BlockMessage message)
{
    return ftc_block_create(&REFERENCES, values, message);
}

const BlockDescription BLOCK = {
    MODEL_IDENTIFIER, FMU_GUID, VARIABLES, N_VARIABLES,
    NULL, create, ftc_block_clone, ftc_block_destroy, ftc_block_arrays, ftc_block_check_state,
    1, NULL, ftc_block_outputs, ftc_block_step};

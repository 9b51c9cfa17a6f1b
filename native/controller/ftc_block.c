/*
 * ftc_block.c: the block.h hooks both controller FMUs share (ftc_block.h), a thin layer over
 * ftc_core.h as fmus/controller/fmu.py is over laws.py: parameters -> FtcLaw, inputs ->
 * measurement vector, the law -> outputs, doStep -> ftc_do_step; messages as the Python FMU's.
 */
#include "ftc_block.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

typedef struct {
    FtcLaw law;
    const FtcReferences *references;
} FtcBlock;

/* values[vr], or `otherwise` where the FMU has no such variable */
static double value_or(const double *values, int vr, double otherwise)
{
    return vr == NO_VARIABLE ? otherwise : values[vr];
}

static void triple_or(const double *values, const int vr[FTC_N_CHANNELS],
                      const double otherwise[FTC_N_CHANNELS], double out[FTC_N_CHANNELS])
{
    int i;
    for (i = 0; i < FTC_N_CHANNELS; ++i) out[i] = value_or(values, vr[i], otherwise[i]);
}

static void gains_of(const FtcReferences *r, const double *values, FtcGains *gains)
{
    FtcGains defaults;
    ftc_gains_default(&defaults);
    gains->k = values[r->k];
    gains->k1 = values[r->k1];
    gains->k2 = values[r->k2];
    gains->k3 = values[r->k3];
    gains->k4 = values[r->k4];
    triple_or(values, r->phi, defaults.phi, gains->phi);
    triple_or(values, r->varphi, defaults.varphi, gains->varphi);
    triple_or(values, r->varrho, defaults.varrho, gains->varrho);
}

static void design_of(const FtcReferences *r, const double *values, FtcDesign *design)
{
    FtcDesign defaults;
    ftc_design_default(&defaults);
    design->omega = value_or(values, r->omega, defaults.omega);
    design->K = values[r->K];
    design->M = values[r->M];
    design->EI = values[r->EI];
    design->J = values[r->J];
    design->I_h = values[r->I_h];
    design->arm_length = values[r->arm_length];
}

/* a core message into the block's (shorter) buffer, after `prefix`; cut to "..." if need be */
static BlockStatus refuse(BlockMessage message, const char *prefix, const char *text)
{
    if (snprintf(message, BLOCK_MESSAGE_SIZE, "%s%s", prefix, text) >= BLOCK_MESSAGE_SIZE)
        memcpy(message + BLOCK_MESSAGE_SIZE - 4, "...", 4);
    return BLOCK_ERROR;
}

void *ftc_block_create(const FtcReferences *references, const double *values,
                       BlockMessage message)
{
    FtcGains gains;
    FtcDesign design;
    double qhat_defaults[FTC_N_CHANNELS], Qhat_defaults[FTC_N_CHANNELS];
    double qhat_initial[FTC_N_CHANNELS], Qhat_initial[FTC_N_CHANNELS];
    FtcMessage text;
    FtcBlock *block;
    gains_of(references, values, &gains);
    design_of(references, values, &design);
    ftc_initial_estimates_default(qhat_defaults, Qhat_defaults);
    triple_or(values, references->qhat_initial, qhat_defaults, qhat_initial);
    triple_or(values, references->Qhat_initial, Qhat_defaults, Qhat_initial);
    block = (FtcBlock *)malloc(sizeof *block);
    if (block == NULL) return NULL; /* fmi2_block.c says: out of memory */
    block->references = references;
    if (ftc_law_init(&block->law, references->kind, &gains, &design, values[references->theta_d],
                     qhat_initial, Qhat_initial, (int)values[references->derivative_mode], text)) {
        refuse(message, "invalid parameter: ", text);
        free(block);
        return NULL;
    }
    return block;
}

void *ftc_block_clone(const void *core)
{
    FtcBlock *copy = (FtcBlock *)malloc(sizeof *copy);
    if (copy != NULL) memcpy(copy, core, sizeof *copy);
    return copy;
}

void ftc_block_destroy(void *core)
{
    free(core);
}

size_t ftc_block_arrays(void *core, BlockArray arrays[BLOCK_MAX_ARRAYS])
{
    FtcBlock *block = (FtcBlock *)core;
    arrays[0].name = "core";
    arrays[0].data = block->law.state;
    arrays[0].count = ftc_state_size(&block->law);
    return 1;
}

BlockStatus ftc_block_check_state(const void *core, const double *values, BlockMessage message)
{
    /* the deserialized state is in place: set_state on a copy checks it as laws.py does */
    FtcLaw copy = ((const FtcBlock *)core)->law;
    double state[FTC_STATE_SIZE_MAX];
    FtcMessage text;
    (void)values;
    ftc_get_state(&copy, state);
    if (ftc_set_state(&copy, state, ftc_state_size(&copy), text))
        return refuse(message, "", text);
    return BLOCK_OK;
}

BlockStatus ftc_block_outputs(const void *core, double time, double *values, unsigned group,
                              BlockMessage message)
{
    const FtcBlock *block = (const FtcBlock *)core;
    const FtcReferences *r = block->references;
    double first[FTC_N_CHANNELS], second[FTC_N_CHANNELS];
    char prefix[64];
    FtcMessage text;
    int i;
    if (group == FTC_GROUP_ESTIMATES) {
        ftc_estimates(&block->law, first, second);
        for (i = 0; i < FTC_N_CHANNELS; ++i) {
            values[r->qhat[i]] = first[i];
            values[r->Qhat[i]] = second[i];
        }
        return BLOCK_OK;
    }
    /* in place (ftc_block.h): a refused evaluation writes nothing */
    if (ftc_evaluate(&block->law, time, &values[r->measurements], &values[r->commands],
                     &values[r->varpi], text)) {
        snprintf(prefix, sizeof prefix, "t = %.9g s: ", time);
        return refuse(message, prefix, text);
    }
    return BLOCK_OK;
}

BlockStatus ftc_block_step(void *core, double time, double h, const double *values,
                           BlockMessage message)
{
    FtcBlock *block = (FtcBlock *)core;
    char prefix[96];
    FtcMessage text;
    /* a time not later than the held sample, too many RK4 sub-steps: the step cannot be taken
     * (the master may roll back and retry, smaller), as the Python twin discards it */
    if (ftc_do_step(&block->law, time, h, &values[block->references->measurements], text)) {
        snprintf(prefix, sizeof prefix, "doStep from t = %.9g s (step %.9g s) failed: ", time, h);
        refuse(message, prefix, text);
        return BLOCK_DISCARD;
    }
    return BLOCK_OK;
}

/*
 * probe_block.c: a block for the tests of the generic layer alone (native/common), with what
 * the real blocks use between them: Integer, Real and Boolean parameters, a state whose size
 * is a parameter, two output groups (one with direct feedthrough, one from the state only), a
 * step that the block discards and one that it reports as an error. Its variable table is
 * written by hand (no model description: the C host drives it).
 *
 *     n       Integer parameter in [1, 1000]: the length of the history
 *     gain    Real parameter in [0, 10]
 *     negate  Boolean parameter
 *     x       Real input
 *     y       output, group 0, feedthrough: (negate ? -1 : 1) * gain * x + sum of the history
 *     steps   output, group 1, state only: the number of steps taken
 *
 * A step pushes x into the history (a ring of n values); x > 100 is discarded, x < -100 an error.
 */
#include <stdlib.h>
#include <string.h>
#include <stdio.h>

#include "block.h"

#define PROBE_GUID "{5e0b1a5e-0000-4000-8000-000000000001}"
enum { VR_n, VR_gain, VR_negate, VR_x, VR_y, VR_steps, N_VARIABLES };

static const BlockVariable VARIABLES[N_VARIABLES] = {
    {"n", BLOCK_INTEGER, BLOCK_PARAMETER, 3.0, 1, 1, 1.0, 1000.0, 0},
    {"gain", BLOCK_REAL, BLOCK_PARAMETER, 2.0, 1, 1, 0.0, 10.0, 0},
    {"negate", BLOCK_BOOLEAN, BLOCK_PARAMETER, 0.0, 0, 0, 0.0, 0.0, 0},
    {"x", BLOCK_REAL, BLOCK_INPUT, 0.0, 0, 0, 0.0, 0.0, 0},
    {"y", BLOCK_REAL, BLOCK_OUTPUT, 0.0, 0, 0, 0.0, 0.0, 1},
    {"steps", BLOCK_REAL, BLOCK_OUTPUT, 0.0, 0, 0, 0.0, 0.0, 0}};

typedef struct {
    size_t n;
    double steps;    /* as a double: a serialized array */
    double *history; /* n values, the newest at steps mod n */
} Probe;

static void *create(const double *values, BlockMessage message)
{
    Probe *p = (Probe *)calloc(1, sizeof *p);
    (void)message;
    if (p == NULL) return NULL;
    p->n = (size_t)values[VR_n];
    p->history = (double *)calloc(p->n, sizeof(double));
    if (p->history == NULL) {
        free(p);
        return NULL;
    }
    return p;
}

static void destroy(void *core)
{
    Probe *p = (Probe *)core;
    free(p->history);
    free(p);
}

static void *clone(const void *core)
{
    const Probe *from = (const Probe *)core;
    Probe *p = (Probe *)malloc(sizeof *p);
    if (p == NULL) return NULL;
    *p = *from;
    p->history = (double *)malloc(p->n * sizeof(double));
    if (p->history == NULL) {
        free(p);
        return NULL;
    }
    memcpy(p->history, from->history, p->n * sizeof(double));
    return p;
}

static size_t arrays(void *core, BlockArray out[BLOCK_MAX_ARRAYS])
{
    Probe *p = (Probe *)core;
    out[0].name = "core/history";
    out[0].data = p->history;
    out[0].count = p->n;
    out[1].name = "core/steps";
    out[1].data = &p->steps;
    out[1].count = 1;
    return 2;
}

static BlockStatus check_state(const void *core, const double *values, BlockMessage message)
{
    const Probe *p = (const Probe *)core;
    (void)values;
    if (p->steps >= 0.0 && p->steps == (double)(long)p->steps) return BLOCK_OK;
    snprintf(message, BLOCK_MESSAGE_SIZE, "core/steps = %g is not a whole number >= 0", p->steps);
    return BLOCK_ERROR;
}

static unsigned group_of(fmi2ValueReference vr) { return vr == VR_steps ? 1u : 0u; }

static BlockStatus outputs(const void *core, double time, double *values, unsigned group,
                           BlockMessage message)
{
    const Probe *p = (const Probe *)core;
    double sum = 0.0;
    size_t k;
    (void)time; (void)message;
    if (group == 1) {
        values[VR_steps] = p->steps;
        return BLOCK_OK;
    }
    for (k = 0; k < p->n; ++k) sum += p->history[k];
    values[VR_y] = (values[VR_negate] != 0.0 ? -1.0 : 1.0) * values[VR_gain] * values[VR_x] + sum;
    return BLOCK_OK;
}

static BlockStatus step(void *core, double time, double h, const double *values, BlockMessage message)
{
    Probe *p = (Probe *)core;
    const double x = values[VR_x];
    (void)h;
    if (x > 100.0 || x < -100.0) {
        snprintf(message, BLOCK_MESSAGE_SIZE, "x = %g at t = %g s: the probe %s beyond 100",
                 x, time, x > 0.0 ? "discards a step" : "fails");
        return x > 0.0 ? BLOCK_DISCARD : BLOCK_ERROR;
    }
    p->history[(size_t)p->steps % p->n] = x;
    p->steps += 1.0;
    return BLOCK_OK;
}

const BlockDescription BLOCK = {
    "ProbeBlock", PROBE_GUID, VARIABLES, N_VARIABLES,
    NULL, create, clone, destroy, arrays, check_state,
    2, group_of, outputs, step};

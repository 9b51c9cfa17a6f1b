/*
 * block.h: what a native block declares for the generic FMI 2.0 co-simulation adapter
 * (fmi2_block.c). A block is one FMU: its adapter file `<ModelIdentifier>.c` defines
 *
 *     const BlockDescription BLOCK = {...};
 *
 * over the generated `<ModelIdentifier>_description.h` (fmus/native.py writes it from the
 * Python twin's model description: GUID, one VR_<name> constant and one BlockVariable per
 * variable, in value-reference order). fmi2_block.c implements every fmi2* function once:
 * the state machine, logging, get/set through the variable table, the declared ranges, the
 * FMU state copy and its serialization in the format of fmus/_fmi/state_format.py.
 *
 * The instance keeps every variable's value in one array `values`, indexed by value
 * reference (Real, Integer and Boolean alike, as doubles: an fmi2Integer is exact in a
 * double, a Boolean is 0 or 1). Parameters and inputs are written there by fmi2Set*; the
 * block's `outputs` hook writes the outputs there; the hooks read parameters and inputs by
 * name: values[VR_tip_force_slope].
 *
 * The core (the block's physics, plain C99) lives behind `void *core`, created by the block's
 * `create` hook from the parameters when it is first needed (fmi2ExitInitializationMode, or an
 * output read in initialization mode) and rebuilt after a parameter changes; its size may
 * depend on the parameters (the plant's arrays on n_cells).
 */
#ifndef TIMOSHENKO_BLOCK_H
#define TIMOSHENKO_BLOCK_H

#include <stddef.h>

#include "fmi2Functions.h"

typedef enum { BLOCK_REAL, BLOCK_INTEGER, BLOCK_BOOLEAN } BlockType;
typedef enum { BLOCK_PARAMETER, BLOCK_INPUT, BLOCK_OUTPUT } BlockCausality;

/* one variable of the model description (the generated header has one per value reference) */
typedef struct {
    const char *name;
    BlockType type;
    BlockCausality causality;
    double start;          /* parameters and inputs: the start value (Boolean 0/1) */
    int has_min, has_max;  /* the declared range min <= value <= max, where declared */
    double min, max;
    int feedthrough;       /* outputs: depends on an input (<ModelStructure>) */
} BlockVariable;

/* what a hook reports: BLOCK_DISCARD is fmi2Discard (the step could not be done, the FMU
 * stays readable), BLOCK_ERROR fmi2Error; either way `message` says why and the instance
 * refuses further steps */
typedef enum { BLOCK_OK, BLOCK_DISCARD, BLOCK_ERROR } BlockStatus;

/* a message buffer the hooks fill: what failed, the variable, its value and what is allowed
 * (fmi2_block.c prefixes the instance name and the call) */
#define BLOCK_MESSAGE_SIZE 512
typedef char BlockMessage[BLOCK_MESSAGE_SIZE];

/* `value` as the shortest of %.15g and %.17g that reads back exactly (for messages) */
typedef char BlockNumber[32];
const char *block_number(BlockNumber text, double value);

/* a part of the core's state, serialized as the FLOATS field `name` (count doubles) */
typedef struct {
    const char *name;
    double *data;
    size_t count;
} BlockArray;

/* a check at compile time (C99 has no static_assert): the build stops where `condition` is
 * false, with `what` (an identifier saying what must hold) in the compiler's message */
#define BLOCK_ASSERT(condition, what) typedef char what[(condition) ? 1 : -1]
/* for it in an adapter (over its generated VR_<name> constants): b's value reference is a's + 1 */
#define BLOCK_FOLLOWS(a, b) (VR_##b == VR_##a + 1)

/* at most this many arrays and output groups per block */
#define BLOCK_MAX_ARRAYS 16
#define BLOCK_MAX_GROUPS 8

typedef struct {
    const char *model_identifier;
    const char *guid;
    const BlockVariable *variables; /* index = value reference */
    size_t n_variables;

    /* block-specific parameter rules beyond the declared ranges (fmi2_block.c has already
     * checked those and finiteness): BLOCK_OK, or BLOCK_ERROR with the message (may be NULL) */
    BlockStatus (*check_parameters)(const double *values, BlockMessage message);
    /* a new core for the (checked) parameters in values; NULL with the message on failure */
    void *(*create)(const double *values, BlockMessage message);
    void *(*clone)(const void *core);   /* a deep copy, NULL when out of memory */
    void (*destroy)(void *core);
    /* the core's state as arrays pointing into it (their count may depend on the parameters
     * the core was created with); returns how many (<= BLOCK_MAX_ARRAYS) */
    size_t (*arrays)(void *core, BlockArray arrays[BLOCK_MAX_ARRAYS]);
    /* a deserialized core state is acceptable (arrays already finite); may be NULL */
    BlockStatus (*check_state)(const void *core, const double *values, BlockMessage message);

    /* output groups: group_of(vr) of each output (NULL: all outputs are group 0); the
     * `outputs` hook computes the outputs of one group into values at time t [s] from the
     * parameters and inputs in values and the committed core state, without changing it */
    size_t n_groups;
    unsigned (*group_of)(fmi2ValueReference vr);
    BlockStatus (*outputs)(const void *core, double time, double *values, unsigned group,
                           BlockMessage message);
    /* one communication step from time t [s] of size h [s] > 0 with the inputs in values */
    BlockStatus (*step)(void *core, double time, double h, const double *values,
                        BlockMessage message);
} BlockDescription;

/* the block of this FMU, defined by its adapter `<ModelIdentifier>.c` */
extern const BlockDescription BLOCK;

#endif

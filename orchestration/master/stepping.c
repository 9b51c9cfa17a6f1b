/*
 * The master's compiled stepping kernel: the fixed-step loop of orchestration/master/simulation.py with
 * no Python between the FMI calls.
 *
 * The master (Python) builds a plan once - the exchange schedule as batches of fmi2GetReal /
 * fmi2SetReal calls on value slots, and the fmi2DoStep of every block - and calls
 * cosim_advance() for the stretch of steps up to its next recording point. Per step the kernel
 * does exactly what orchestration/master/stepping.py's Python executor does, in the same order and
 * with the same floating-point operations, so both give bit-identical runs:
 *
 *   for k in [k_begin, k_end):
 *       t_k = t0 + k*H;  h_k = (t0 + (k+1)*H) - t_k       (no drift of the time grid)
 *       k >= 1 with input extrapolation: the extrapolated sets (`extrapolate`, below)
 *       fmi2DoStep(block, t_k, h_k, fmi2True) for every block
 *       the exchange at t_{k+1}: each batch in schedule order
 *           get: fmi2GetReal into the batch's values, each checked finite, copied to slots
 *           set: the slots copied into the batch's values, each transformed one mapped
 *                to factor*value + offset (a connection's transformation / unit conversion;
 *                none: no arithmetic at all), fmi2SetReal (slots that are consecutive and
 *                unmapped: fmi2SetReal on the store's values in place, the same values)
 *           a batch of another value kind (Integer, Boolean, String): fmi2Get/Set<Kind>, the
 *           numbers converted to and from the double store, Strings copied into their own
 *           a batch of an FMI 3.0 block: one fmi3Get/Set<Type> (whole arrays), its values
 *           converted to and from the double store as orchestration/fmi/fmi3_block.py does
 *
 * An extrapolated set (input extrapolation, COSIM_SET_EXTRAPOLATED, only in `extrapolate`, the
 * batches called before the doSteps from t_k, k >= 1): each slot's value u and its value at the
 * previous point last[i] give u + ahead*(u - last[i]), the line through them at the step's
 * midpoint, then last[i] = u, then the maps, then fmi2SetReal. With no such batches
 * (n_extrapolate 0) a step does what it did before extrapolation existed, but one test.
 *
 * Corrector passes (iterative coupling, a non-NULL `correction`, cosim_correction): the step
 * from t_k first saves every block's state (fmi2GetFMUstate into a NULL state) and the value
 * store (`start`), then makes the prediction (the extrapolated sets, the doSteps, the exchange
 * at t_{k+1}), then `corrections` times: every block rolled back (fmi2SetFMUstate), every
 * connected Real input set weight * (start + store) - its mean over the step, its values at
 * t_k and t_{k+1} (COSIM_SET_CORRECTED, the `correction` batches) - the doSteps and the
 * exchange at t_{k+1} again; then the states freed (fmi2FreeFMUstate), after a failure too.
 *       (an FMI 3.0 block's fmi3DoStep: terminateSimulation a discard, lastSuccessfulTime
 *       checked, as fmi3_block.Fmi3Block.do_step_function)
 *
 * A status worse than fmi2Warning, or a non-finite output, stops the loop and is described in
 * the outcome (which step, which call, which status / element); the master turns it into its
 * error report. Compile with -ffp-contract=off so t0 + k*H is not fused into an FMA.
 *
 * cosim_advance_recording() is cosim_advance() that also records: after the exchange at each
 * t_{k+1} that is due for a recording (k+1 a multiple of its interval, or its last point), the
 * recording's fmi2GetReal calls fill one row of its buffer, [t_{k+1}, values...], the calls
 * and the time exactly those of the master's Python recorder (orchestration/master/recording.py), so
 * a stretch of many recording points needs one call from Python instead of one per point. A
 * row outside its recording's bounds (the envelope) ends the stretch after it: return value 2,
 * outcome->step its k, so the master sees the run at that point as it would have without it.
 *
 * With a non-NULL ``observer`` (cosim_observer) the metrics' signals are accumulated at every
 * communication point after its exchange (observe(): max |x| per window segment, the trapezoid
 * integral of x^2), the same operations in the same order as orchestration/results/metrics.py
 * Accumulator.add, so the metrics are over every step, whatever the recording interval.
 *
 * With a non-NULL ``call_ns`` every call is timed (CLOCK_MONOTONIC): call_ns[b] accumulates the
 * nanoseconds spent in batch b, call_ns[n_batches + s] those in the doStep of stepper s.
 */

#define _POSIX_C_SOURCE 199309L /* clock_gettime */

#include <limits.h>
#include <math.h>
#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "fmi2FunctionTypes.h"

#define COSIM_GET_REAL 0
#define COSIM_SET_REAL 1
/* a get or set of another value kind (value_kind says which): tested after the Real cases, so
 * a Real batch costs what it did before there were other kinds */
#define COSIM_GET_TYPED 2
#define COSIM_SET_TYPED 3

/* The value kind of a batch (orchestration/master/stepping.py VALUE_KINDS): Real values go through
 * `values`; the others through `typed`, numbers converted to and from the double store (an
 * FMI 2.0 Integer is exact in a double, a Boolean is 1.0 or 0.0), Strings copied into a store
 * of their own (the FMU's pointers are valid only until its next call). */
#define COSIM_KIND_REAL 0
#define COSIM_KIND_INTEGER 1
#define COSIM_KIND_BOOLEAN 2
#define COSIM_KIND_STRING 3

/* A batch of an FMI 3.0 block (tested after every FMI 2.0 case: an FMI 2.0 batch costs what it
 * did before FMI 3.0): one fmi3Get<Type> or fmi3Set<Type> of whole arrays into `typed`, its
 * value_kind the FMI 3.0 type (COSIM_FMI3_*, orchestration/master/stepping.py FMI3_TYPE_CODES). */
#define COSIM_GET_FMI3 4
#define COSIM_SET_FMI3 5

/* A Real set of extrapolated values (orchestration/master/stepping.py Batch.extrapolated): tested
 * after the FMI 2.0 cases of the held values, so a run that holds costs what it did before. */
#define COSIM_SET_EXTRAPOLATED 6

/* A Real set of the values' means over the step (orchestration/master/stepping.py
 * Batch.corrected), only in a cosim_correction's batches: each slot's value at the step's
 * start (`start`, by slot) and its end (the store) give ahead * (start + end), then the maps. */
#define COSIM_SET_CORRECTED 7

#define COSIM_FMI3_FLOAT64 0
#define COSIM_FMI3_FLOAT32 1
#define COSIM_FMI3_INT8 2
#define COSIM_FMI3_UINT8 3
#define COSIM_FMI3_INT16 4
#define COSIM_FMI3_UINT16 5
#define COSIM_FMI3_INT32 6
#define COSIM_FMI3_UINT32 7
#define COSIM_FMI3_INT64 8
#define COSIM_FMI3_UINT64 9
#define COSIM_FMI3_BOOLEAN 10
#define COSIM_FMI3_STRING 11

/* a double holds every integer of magnitude up to 2^53 exactly */
#define COSIM_EXACT_INTEGER 9007199254740992.0

/* fmi3Get<Type> / fmi3Set<Type> (fmi3Status, fmi3Instance, const fmi3ValueReference[], size_t,
 * values, size_t nValues) and fmi3DoStep, without the FMI 3.0 headers: an fmi3Status is an
 * enum, an fmi3ValueReference an uint32_t (as fmi2's unsigned int here), fmi3Boolean a bool */
typedef int cosim_fmi3_values(void *instance, const unsigned int vrs[], size_t n_vrs,
                              void *values, size_t n_values);
typedef int cosim_fmi3_do_step(void *instance, double t, double h, bool no_set_prior,
                               bool *event_handling_needed, bool *terminate, bool *early_return,
                               double *last_successful_time);

#define COSIM_PHASE_EXCHANGE 1
#define COSIM_PHASE_DO_STEP 2
#define COSIM_PHASE_RECORD 3
#define COSIM_PHASE_OBSERVE 4
#define COSIM_PHASE_EXTRAPOLATE 5
#define COSIM_PHASE_STATE 6        /* a rollback's FMU-state call: element 0 get, 1 set, 2 free */
#define COSIM_PHASE_CORRECT 7      /* a corrected set (index: its batch in the correction's) */

/* the accumulators of one observed signal (orchestration/results/metrics.py ACCUMULATORS) */
#define COSIM_ACCUMULATORS 9

/* One fmi2Get<Kind> or fmi2Set<Kind> call of the exchange schedule. */
typedef struct {
    int kind;                          /* COSIM_GET_REAL, COSIM_SET_REAL, COSIM_*_TYPED */
    fmi2Component component;
    void *function;                    /* the block's fmi2GetReal or fmi2SetReal */
    size_t n;                          /* number of values */
    const fmi2ValueReference *vrs;     /* n valueReferences */
    const int *slots;                  /* n indices into the value store */
    fmi2Real *values;                  /* n values: scratch buffer of the call */
    size_t n_transformed;              /* set: number of mapped values (0: none, NULLs below) */
    const int *transformed;            /* n_transformed indices into values */
    const double *factors;             /* their factors */
    const double *offsets;             /* their offsets */
    int value_kind;                    /* COSIM_KIND_* */
    void *typed;                       /* not Real: n fmi2Integer, fmi2Boolean or fmi2String;
                                          FMI 3.0: n_values of its type (whole arrays) */
    char **strings;                    /* String: the String store, by slot (malloc'd copies) */
    size_t n_vrs;                      /* FMI 3.0: the call's value references (vrs) */
    size_t n_values;                   /* FMI 3.0: the call's values (every array's all) */
    const int *places;                 /* FMI 3.0: per value i of the batch, its index in typed;
                                          NULL: Float64 scalars, the call on values (or, direct,
                                          on the store) as a Real batch's */
    int *refused;                      /* FMI 3.0: the value the master refused (an integer
                                          beyond 2^53, or outside its type), else untouched */
    double *last;                      /* extrapolated set: n values of the slots at the
                                          previous point, updated by each call */
    double ahead;                      /* extrapolated set: the fraction of the step past t_k
                                          the line is taken at (EXTRAPOLATION_AHEAD, 0.5);
                                          corrected set: the weight of start + end
                                          (CORRECTION_WEIGHT, 0.5) */
    const double *start;               /* corrected set: the store's values at the step's
                                          start, by slot */
    const double *weights;             /* extrapolated set of order 2: w0..w3, the parabola's
                                          mean (w0 u + w1 last[i] + w2 last[n + i]) / w3 at
                                          k >= 2 (EXTRAPOLATION_MEAN_2), last holding 2n
                                          values; NULL: order 1 */
} cosim_batch;

/* The fmi2DoStep of one block (fmi3: an fmi3DoStep), and its FMU-state functions for the
 * corrector passes' rollback (NULL where the run makes none). */
typedef struct {
    fmi2Component component;
    fmi2DoStepTYPE *do_step;
    int fmi3;
    fmi2GetFMUstateTYPE *get_state;
    fmi2SetFMUstateTYPE *set_state;
    fmi2FreeFMUstateTYPE *free_state;
} cosim_stepper;

/* The corrector passes of a step (the file's comment): `batches` the corrected sets, `start`
 * the store's values at the step's start (n_slots), `states` one FMU state per stepper.
 * Error control (n_scales > 0, orchestration/master/error_control.py): each step crossed in
 * sub-steps H / 2^level, each judged by its error ratio max |y - y_pred| / (a + b |y|) over
 * the controlled slots (`predicted` the store after the prediction), rejected above 1 while
 * level < max_halvings, the next one doubled below grow_below where it stays on its grid. */
typedef struct {
    const cosim_batch *batches;
    int n_batches;
    int corrections;
    double *start;
    size_t n_slots;
    fmi2FMUstate *states;
    int n_scales;
    const int *scale_slots;
    const double *scale_a, *scale_b;
    double *predicted;
    int max_halvings;
    int level;                         /* carried from step to step */
    double grow_below;
    long long substeps, rejected, forced;
    int finest;
} cosim_correction;

/* What an FMI 3.0 block's step said beyond its status (cosim_outcome's element for a failed
 * do-step): it asked to end the simulation, returned early, or reached another time. */
#define COSIM_STEP_TERMINATE 1
#define COSIM_STEP_EARLY 2
#define COSIM_STEP_ELSEWHERE 3

/* The rows one recorder fills: its fmi2GetReal batches write columns 1.. of a row (their
 * ``slots`` are column indices), column 0 is the time. */
typedef struct {
    long long every;                   /* record at k % every == 0 ... */
    long long k_last;                  /* ... and at k == k_last (the run's last point) */
    const cosim_batch *batches;
    int n_batches;
    size_t width;                      /* doubles per row */
    double *rows;                      /* capacity rows of width doubles */
    long long capacity;
    long long filled;                  /* rows written so far (the caller resets it) */
    const double *low, *high;          /* NULL, or the bounds of columns 1..: a row with a
                                          value outside them (or NaN) ends the stretch */
} cosim_recording;

/* Where the observed signals' values are at a communication point: the exchange's value store
 * where it holds the value a recording would read there, else a tap (one more fmi2GetReal). */
typedef struct {
    const int *sources;                /* per signal: >= 0 a store slot, < 0 tap value -1 - s */
    const cosim_batch *taps;           /* fmi2GetReal calls; their slots index tap_values */
    int n_taps;
    double *tap_values;
} cosim_sources;

/* The metrics' accumulators over every communication point (orchestration/results/metrics.py
 * Observation; Accumulator.add does the same operations in the same order in Python). */
typedef struct {
    int n;                             /* observed signals */
    cosim_sources at_start;            /* k = 0, after the start's exchange */
    cosim_sources at_steps;            /* k >= 1 */
    const double *factors, *offsets, *centres; /* x = factor * value + offset - centre */
    double t0, step;
    long long k_after, k_half;         /* the windows: after the start transient, last half */
    double *acc;                       /* n * COSIM_ACCUMULATORS, then the last point's time */
    long long *points;                 /* points observed, k of the last */
} cosim_observer;

/* What stopped the loop (filled only when cosim_advance / cosim_exchange return non-zero). */
typedef struct {
    long long step;      /* k of the communication point t_k at which the failing call was made */
    int phase;           /* COSIM_PHASE_EXCHANGE, COSIM_PHASE_DO_STEP or COSIM_PHASE_RECORD */
    int index;           /* index of the batch (exchange), stepper (doStep) or recording */
    int status;          /* the fmi2Status returned; fmi2OK for a non-finite value */
    int element;         /* a non-finite value: its index in the batch, else -1; an FMI 3.0
                            do-step: COSIM_STEP_* */
    double value;        /* the non-finite value; an FMI 3.0 do-step: its lastSuccessfulTime */
} cosim_outcome;

/* sizeof of the structs, so the Python side can check its ctypes layout: 0, 1, 2, 3, 4, 5. */
size_t cosim_struct_size(int which)
{
    switch (which) {
    case 0: return sizeof(cosim_batch);
    case 1: return sizeof(cosim_stepper);
    case 2: return sizeof(cosim_outcome);
    case 3: return sizeof(cosim_recording);
    case 4: return sizeof(cosim_observer);
    case 5: return sizeof(cosim_correction);
    default: return 0;
    }
}

static long long now_ns(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (long long)ts.tv_sec * 1000000000LL + ts.tv_nsec;
}

static int stop(cosim_outcome *outcome, long long k, int phase, int index, int status,
                int element, double value)
{
    outcome->step = k;
    outcome->phase = phase;
    outcome->index = index;
    outcome->status = status;
    outcome->element = element;
    outcome->value = value;
    return 1;
}

/* Whether the n values are all finite, in one pass without a branch per value: x * 0 is 0 for
 * a finite x and NaN for an infinite or NaN one, and a sum of zeros is exact (two values per
 * turn of the loop: half its own counting and branching). */
#if defined(__GNUC__)
__attribute__((always_inline)) /* inlined in each caller, as when it had one */
#endif
static inline int all_finite(const double *values, size_t n)
{
    double sum_of_zeros = n % 2 ? values[n - 1] * 0.0 : 0.0;
    for (size_t i = 0; i + 1 < n; i += 2)
        sum_of_zeros += values[i] * 0.0 + values[i + 1] * 0.0;
    return sum_of_zeros == 0.0;
}

/* The index of the first non-finite of the n values (a batch that all_finite refused). */
static int first_not_finite(const double *values, size_t n)
{
    size_t i = 0;
    while (i < n - 1 && isfinite(values[i]))
        i++;
    return (int)i;
}

/* Whether the batch has values and its slots are consecutive: slots[i] = slots[0] + i. */
static int consecutive(const cosim_batch *batch)
{
    size_t i = 1;
    if (batch->n == 0)
        return 0;
    while (i < batch->n && batch->slots[i] == batch->slots[0] + (int)i)
        i++;
    return i == batch->n;
}

/* Bit b (b < 64): batch b's values are in call order in the store (consecutive slots, for a
 * set none mapped). A set hands fmi2SetReal the store's values in place (the values it would
 * copy), a get copies its values there without the slots. */
static uint64_t direct_batches(const cosim_batch *batches, int n_batches)
{
    uint64_t direct = 0;
    for (int b = 0; b < n_batches && b < 64; b++) {
        const cosim_batch *batch = &batches[b];
        const int real = batch->kind == COSIM_GET_REAL || batch->kind == COSIM_SET_REAL
            || ((batch->kind == COSIM_GET_FMI3 || batch->kind == COSIM_SET_FMI3)
                && batch->places == NULL);
        if (real && (batch->kind == COSIM_GET_REAL || batch->kind == COSIM_GET_FMI3
                     || batch->n_transformed == 0)
            && consecutive(batch))
            direct |= (uint64_t)1 << b;
    }
    return direct;
}

/* A get of a batch that is not Real: the values into dest[index[i]] (the store and the slots,
 * or a recording row and its columns); a String's copied into batch->strings[index[i]]. */
static fmi2Status typed_get(const cosim_batch *batch, double *dest, const int *index)
{
    const size_t n = batch->n;
    fmi2Status status;
    if (batch->value_kind == COSIM_KIND_STRING) {
        fmi2String *got = batch->typed;
        status = ((fmi2GetStringTYPE *)batch->function)(batch->component, batch->vrs, n, got);
        if (status > fmi2Warning)
            return status;
        for (size_t i = 0; i < n; i++) {
            const char *text = got[i] ? got[i] : "";
            const size_t size = strlen(text) + 1;
            char *copy = realloc(batch->strings[index[i]], size);
            if (copy == NULL)
                return fmi2Fatal; /* out of memory: the run cannot go on */
            memcpy(copy, text, size);
            batch->strings[index[i]] = copy;
        }
        return status;
    }
    fmi2Integer *got = batch->typed; /* fmi2Boolean is an int as fmi2Integer */
    if (batch->value_kind == COSIM_KIND_BOOLEAN) {
        status = ((fmi2GetBooleanTYPE *)batch->function)(batch->component, batch->vrs, n, got);
        for (size_t i = 0; status <= fmi2Warning && i < n; i++)
            dest[index[i]] = got[i] != 0;
    } else {
        status = ((fmi2GetIntegerTYPE *)batch->function)(batch->component, batch->vrs, n, got);
        for (size_t i = 0; status <= fmi2Warning && i < n; i++)
            dest[index[i]] = (double)got[i];
    }
    return status;
}

/* A set of a batch that is not Real, from the store (a Boolean true for any non-zero value;
 * a String slot never got: ""). */
static fmi2Status typed_set(const cosim_batch *batch, const double *store)
{
    const size_t n = batch->n;
    const int *slots = batch->slots;
    if (batch->value_kind == COSIM_KIND_STRING) {
        fmi2String *to = batch->typed;
        for (size_t i = 0; i < n; i++)
            to[i] = batch->strings[slots[i]] ? batch->strings[slots[i]] : "";
        return ((fmi2SetStringTYPE *)batch->function)(batch->component, batch->vrs, n, to);
    }
    fmi2Integer *to = batch->typed;
    if (batch->value_kind == COSIM_KIND_BOOLEAN) {
        for (size_t i = 0; i < n; i++)
            to[i] = store[slots[i]] != 0.0;
        return ((fmi2SetBooleanTYPE *)batch->function)(batch->component, batch->vrs, n, to);
    }
    for (size_t i = 0; i < n; i++)
        to[i] = (fmi2Integer)store[slots[i]];
    return ((fmi2SetIntegerTYPE *)batch->function)(batch->component, batch->vrs, n, to);
}

/* Free the n copies of a String store (and empty it). */
void cosim_free_strings(char **strings, size_t n)
{
    for (size_t i = 0; i < n; i++) {
        free(strings[i]);
        strings[i] = NULL;
    }
}

/* The fmi3Get<Type> of an FMI 3.0 batch: its n values converted into batch->values (a Boolean
 * 1.0 or 0.0), a String's copied into batch->strings[index[i]]; an Int64/UInt64 beyond 2^53
 * is refused (*refused = its index, fmi2Error), never rounded. */
static int fmi3_read(const cosim_batch *batch, const int *index)
{
    const size_t n = batch->n;
    const int *at = batch->places;
    double *v = batch->values;
    if (at == NULL) /* Float64 scalars: straight into the values */
        return ((cosim_fmi3_values *)batch->function)(batch->component, batch->vrs, n, v, n);
    const int status = ((cosim_fmi3_values *)batch->function)(batch->component, batch->vrs,
                                                              batch->n_vrs, batch->typed,
                                                              batch->n_values);
    if (status > fmi2Warning)
        return status;
    switch (batch->value_kind) {
#define COSIM_READ(CT) { const CT *got = batch->typed; \
        for (size_t i = 0; i < n; i++) v[i] = (double)got[at[i]]; } break
    case COSIM_FMI3_FLOAT64: COSIM_READ(double);
    case COSIM_FMI3_FLOAT32: COSIM_READ(float);
    case COSIM_FMI3_INT8: COSIM_READ(int8_t);
    case COSIM_FMI3_UINT8: COSIM_READ(uint8_t);
    case COSIM_FMI3_INT16: COSIM_READ(int16_t);
    case COSIM_FMI3_UINT16: COSIM_READ(uint16_t);
    case COSIM_FMI3_INT32: COSIM_READ(int32_t);
    case COSIM_FMI3_UINT32: COSIM_READ(uint32_t);
#undef COSIM_READ
    case COSIM_FMI3_INT64: {
        const int64_t *got = batch->typed;
        for (size_t i = 0; i < n; i++) {
            const int64_t x = got[at[i]];
            if (x > (int64_t)COSIM_EXACT_INTEGER || x < -(int64_t)COSIM_EXACT_INTEGER) {
                *batch->refused = (int)i;
                return fmi2Error;
            }
            v[i] = (double)x;
        }
        break;
    }
    case COSIM_FMI3_UINT64: {
        const uint64_t *got = batch->typed;
        for (size_t i = 0; i < n; i++) {
            if (got[at[i]] > (uint64_t)COSIM_EXACT_INTEGER) {
                *batch->refused = (int)i;
                return fmi2Error;
            }
            v[i] = (double)got[at[i]];
        }
        break;
    }
    case COSIM_FMI3_BOOLEAN: {
        const bool *got = batch->typed;
        for (size_t i = 0; i < n; i++)
            v[i] = got[at[i]] ? 1.0 : 0.0;
        break;
    }
    default: { /* COSIM_FMI3_STRING */
        const char *const *got = batch->typed;
        for (size_t i = 0; i < n; i++) {
            const char *text = got[at[i]] ? got[at[i]] : "";
            const size_t size = strlen(text) + 1;
            char *copy = realloc(batch->strings[index[i]], size);
            if (copy == NULL)
                return fmi2Fatal; /* out of memory: the run cannot go on */
            memcpy(copy, text, size);
            batch->strings[index[i]] = copy;
        }
    }
    }
    return status;
}

/* The fmi3Set<Type> of an FMI 3.0 batch from the store: a Real value mapped (factor * value
 * + offset) where its connection maps it, an integer truncated and refused outside its type
 * (*refused = its index, fmi2Error: C would wrap it), a Boolean true for any non-zero value, a
 * String slot never got "". The arrays' elements the batch does not set keep their values in
 * typed (the block's, orchestration/fmi/fmi3_block.py). */
static int fmi3_write(const cosim_batch *batch, const double *store)
{
    const size_t n = batch->n;
    const int *at = batch->places, *slots = batch->slots;
    double *v = batch->values;
    for (size_t i = 0; i < n; i++)
        v[i] = store[slots[i]];
    for (size_t j = 0; j < batch->n_transformed; j++) {
        const int i = batch->transformed[j];
        v[i] = batch->factors[j] * v[i] + batch->offsets[j];
    }
    if (at == NULL) /* Float64 scalars: the values as they are */
        return ((cosim_fmi3_values *)batch->function)(batch->component, batch->vrs, n, v, n);
    switch (batch->value_kind) {
    case COSIM_FMI3_FLOAT64: {
        double *to = batch->typed;
        for (size_t i = 0; i < n; i++) to[at[i]] = v[i];
        break;
    }
    case COSIM_FMI3_FLOAT32: {
        float *to = batch->typed;
        for (size_t i = 0; i < n; i++) to[at[i]] = (float)v[i];
        break;
    }
#define COSIM_WRITE(CT, LOW, HIGH) { CT *to = batch->typed; \
        for (size_t i = 0; i < n; i++) { const double x = trunc(v[i]); \
            if (!(x >= (LOW) && x < (HIGH))) { *batch->refused = (int)i; return fmi2Error; } \
            to[at[i]] = (CT)x; } } break
    case COSIM_FMI3_INT8: COSIM_WRITE(int8_t, -128.0, 128.0);
    case COSIM_FMI3_UINT8: COSIM_WRITE(uint8_t, 0.0, 256.0);
    case COSIM_FMI3_INT16: COSIM_WRITE(int16_t, -32768.0, 32768.0);
    case COSIM_FMI3_UINT16: COSIM_WRITE(uint16_t, 0.0, 65536.0);
    case COSIM_FMI3_INT32: COSIM_WRITE(int32_t, -2147483648.0, 2147483648.0);
    case COSIM_FMI3_UINT32: COSIM_WRITE(uint32_t, 0.0, 4294967296.0);
    case COSIM_FMI3_INT64: COSIM_WRITE(int64_t, -9223372036854775808.0, 9223372036854775808.0);
    case COSIM_FMI3_UINT64: COSIM_WRITE(uint64_t, 0.0, 18446744073709551616.0);
#undef COSIM_WRITE
    case COSIM_FMI3_BOOLEAN: {
        bool *to = batch->typed;
        for (size_t i = 0; i < n; i++) to[at[i]] = v[i] != 0.0;
        break;
    }
    default: { /* COSIM_FMI3_STRING */
        const char **to = batch->typed;
        for (size_t i = 0; i < n; i++)
            to[at[i]] = batch->strings[slots[i]] ? batch->strings[slots[i]] : "";
    }
    }
    return ((cosim_fmi3_values *)batch->function)(batch->component, batch->vrs, batch->n_vrs,
                                                  batch->typed, batch->n_values);
}

/* An FMI 3.0 batch's get into dest[index[i]] (the store and the slots, a recording row and its
 * columns, or a tap's values): 1 for a non-finite value (its index in *bad), else 0 with the
 * call's status in *status. */
static int fmi3_get(const cosim_batch *batch, double *dest, const int *index, int *status,
                    int *bad)
{
    *status = fmi3_read(batch, index);
    if (*status > fmi2Warning || batch->value_kind == COSIM_FMI3_STRING)
        return 0;
    if (!all_finite(batch->values, batch->n)) {
        *bad = first_not_finite(batch->values, batch->n);
        return 1;
    }
    for (size_t i = 0; i < batch->n; i++)
        dest[index[i]] = batch->values[i];
    return 0;
}

/* An FMI 3.0 block's fmi3DoStep from t by h, as fmi3_block.Fmi3Block.do_step_function: a
 * terminateSimulation (with ok, warning or discard) is a discard (*why COSIM_STEP_TERMINATE);
 * a success that returned early or reached a lastSuccessfulTime (*reached) other than t + h
 * (relative 1e-12) an error (*why COSIM_STEP_EARLY, COSIM_STEP_ELSEWHERE). */
static int fmi3_step(const cosim_stepper *stepper, double time, double step_size, int *why,
                     double *reached)
{
    bool event = false, terminate = false, early = false;
    double last = 0.0;
    const int status = ((cosim_fmi3_do_step *)(void *)stepper->do_step)(
        stepper->component, time, step_size, true, &event, &terminate, &early, &last);
    *reached = last;
    if (terminate && status <= fmi2Discard) {
        *why = COSIM_STEP_TERMINATE;
        return fmi2Discard;
    }
    if (status > fmi2Warning)
        return status;
    const double target = time + step_size;
    if (early || fabs(last - target) > 1e-12 * fmax(1.0, fabs(target))) {
        *why = early ? COSIM_STEP_EARLY : COSIM_STEP_ELSEWHERE;
        return fmi2Error;
    }
    return status;
}

/* The observed signals' values at t_k (its taps read first) added to the accumulators: per
 * signal, max |x| of the window segment t_k falls in (before/after the start transient x
 * before/in the last half: one compare a point), the trapezoid integral of x^2, the last x and
 * x^2, the least and the greatest x. A NaN is not a maximum here: it turns the integral NaN, which makes every maximum NaN
 * (orchestration/results/metrics.py). */
static int observe(const cosim_observer *obs, const cosim_sources *src, const double *store,
                   long long k, cosim_outcome *outcome)
{
    for (int b = 0; b < src->n_taps; b++) {
        const cosim_batch *tap = &src->taps[b];
        if (tap->kind == COSIM_GET_FMI3) { /* (a non-finite value: the accumulators say so) */
            int status, bad;
            if (!fmi3_get(tap, src->tap_values, tap->slots, &status, &bad)) {
                if (status > fmi2Warning)
                    return stop(outcome, k, COSIM_PHASE_OBSERVE, b, status, -1, 0.0);
                continue;
            }
            for (size_t i = 0; i < tap->n; i++)
                src->tap_values[tap->slots[i]] = tap->values[i];
            continue;
        }
        const fmi2Status status = ((fmi2GetRealTYPE *)tap->function)(tap->component, tap->vrs,
                                                                     tap->n, tap->values);
        if (status > fmi2Warning)
            return stop(outcome, k, COSIM_PHASE_OBSERVE, b, (int)status, -1, 0.0);
        for (size_t i = 0; i < tap->n; i++)
            src->tap_values[tap->slots[i]] = tap->values[i];
    }
    double *acc = obs->acc;
    const int n = obs->n;
    const double t = obs->t0 + (double)k * obs->step;
    const double dt_half = obs->points[0] == 0 ? 0.0 : 0.5 * (t - acc[n * COSIM_ACCUMULATORS]);
    const int segment = (k >= obs->k_after) + 2 * (k >= obs->k_half);
    const int *sources = src->sources;
    const double *taps = src->tap_values;
    for (int i = 0; i < n; i++, acc += COSIM_ACCUMULATORS) {
        const int s = sources[i];
        const double value = s >= 0 ? store[s] : taps[-1 - s];
        const double x = obs->factors[i] * value + obs->offsets[i] - obs->centres[i];
        const double a = fabs(x), square = x * x;
        if (a > acc[segment])
            acc[segment] = a;
        acc[4] += dt_half * (acc[6] + square);
        acc[5] = x;
        acc[6] = square;
        if (x < acc[7])
            acc[7] = x;
        if (x > acc[8])
            acc[8] = x;
    }
    obs->acc[n * COSIM_ACCUMULATORS] = t;
    obs->points[0]++;
    obs->points[1] = k;
    return 0;
}

/* The observation at t_k (k = 0: the start's sources), after the exchange there. */
int cosim_observe(const cosim_observer *observer, const double *store, long long k,
                  cosim_outcome *outcome)
{
    return observe(observer, k == 0 ? &observer->at_start : &observer->at_steps, store, k,
                   outcome);
}

/* A Real set's tail: its mapped values (a connection's factor * value + offset, in place in
 * `values`), then fmi2SetReal of them; a held, an extrapolated and a corrected set share it. */
static fmi2Status mapped_set(const cosim_batch *batch)
{
    double *values = batch->values;
    for (size_t j = 0; j < batch->n_transformed; j++) {
        const int i = batch->transformed[j];
        values[i] = batch->factors[j] * values[i] + batch->offsets[j];
    }
    return ((fmi2SetRealTYPE *)batch->function)(batch->component, batch->vrs, batch->n, values);
}

/* cosim_exchange, the batches in `direct` (direct_batches) on the store in place. A get's
 * non-finite value stops the exchange with the store as it was. */
static int exchange(const cosim_batch *batches, int n_batches, uint64_t direct, double *store,
                    long long k, cosim_outcome *outcome, long long *call_ns)
{
    for (int b = 0; b < n_batches; b++) {
        const cosim_batch *batch = &batches[b];
        const size_t n = batch->n;
        double *values = batch->values;
        const int *slots = batch->slots;
        const long long started = call_ns ? now_ns() : 0;
        fmi2Status status;
        if (batch->kind == COSIM_GET_REAL) {
            status = ((fmi2GetRealTYPE *)batch->function)(batch->component, batch->vrs, n, values);
            if (status <= fmi2Warning) {
                if (!all_finite(values, n)) {
                    const int bad = first_not_finite(values, n);
                    return stop(outcome, k, COSIM_PHASE_EXCHANGE, b, fmi2OK, bad, values[bad]);
                }
                if (b < 64 && (direct >> b & 1)) {
                    double *to = store + slots[0];
                    for (size_t i = 0; i < n; i++)
                        to[i] = values[i];
                } else {
                    for (size_t i = 0; i < n; i++)
                        store[slots[i]] = values[i];
                }
            }
        } else if (batch->kind == COSIM_SET_REAL) {
            if (b < 64 && (direct >> b & 1)) {
                status = ((fmi2SetRealTYPE *)batch->function)(batch->component, batch->vrs, n,
                                                              store + slots[0]);
            } else {
                for (size_t i = 0; i < n; i++)
                    values[i] = store[slots[i]];
                status = mapped_set(batch);
            }
        } else if (batch->kind <= COSIM_SET_TYPED) {
            status = batch->kind == COSIM_GET_TYPED ? typed_get(batch, store, slots)
                                                    : typed_set(batch, store);
        } else if (batch->kind == COSIM_SET_EXTRAPOLATED) {
            double *last = batch->last;
            const double ahead = batch->ahead;
            const double *w = batch->weights;
            if (w != NULL && k > 1) { /* order 2: the parabola's mean over the step */
                for (size_t i = 0; i < n; i++) {
                    const double value = store[slots[i]];
                    values[i] = (w[0] * value + w[1] * last[i] + w[2] * last[n + i]) / w[3];
                    last[n + i] = last[i];
                    last[i] = value;
                }
            } else {
                for (size_t i = 0; i < n; i++) {
                    const double value = store[slots[i]];
                    values[i] = value + ahead * (value - last[i]);
                    if (w != NULL)
                        last[n + i] = last[i];
                    last[i] = value;
                }
            }
            status = mapped_set(batch);
        } else if (batch->kind == COSIM_SET_CORRECTED) {
            const double *start = batch->start;
            const double weight = batch->ahead;
            for (size_t i = 0; i < n; i++)
                values[i] = weight * (start[slots[i]] + store[slots[i]]);
            status = mapped_set(batch);
        } else if (batch->places == NULL && b < 64 && (direct >> b & 1)) {
            /* FMI 3.0 Float64 scalars in consecutive slots: a get as a Real one, a set on the
             * store in place */
            cosim_fmi3_values *call = (cosim_fmi3_values *)batch->function;
            if (batch->kind == COSIM_GET_FMI3) {
                status = call(batch->component, batch->vrs, n, values, n);
                if (status <= fmi2Warning) {
                    if (!all_finite(values, n)) {
                        const int bad = first_not_finite(values, n);
                        return stop(outcome, k, COSIM_PHASE_EXCHANGE, b, fmi2OK, bad,
                                    values[bad]);
                    }
                    double *to = store + slots[0];
                    for (size_t i = 0; i < n; i++)
                        to[i] = values[i];
                }
            } else {
                status = call(batch->component, batch->vrs, n, store + slots[0], n);
            }
        } else if (batch->kind == COSIM_GET_FMI3) {
            int got, bad;
            if (fmi3_get(batch, store, slots, &got, &bad))
                return stop(outcome, k, COSIM_PHASE_EXCHANGE, b, fmi2OK, bad, values[bad]);
            status = got;
        } else {
            status = fmi3_write(batch, store);
        }
        if (call_ns)
            call_ns[b] += now_ns() - started;
        if (status > fmi2Warning)
            return stop(outcome, k, COSIM_PHASE_EXCHANGE, b, (int)status, -1, 0.0);
    }
    return 0;
}

int cosim_exchange(const cosim_batch *batches, int n_batches, double *store, long long k,
                   cosim_outcome *outcome, long long *call_ns)
{
    return exchange(batches, n_batches, direct_batches(batches, n_batches), store, k, outcome,
                    call_ns);
}

/* Every block's do-step from t_k = time by step_size; call_ns: per stepper (or NULL). */
static int do_steps(const cosim_stepper *steppers, int n_steppers, double time, double step_size,
                    long long k, cosim_outcome *outcome, long long *call_ns)
{
    for (int s = 0; s < n_steppers; s++) {
        const long long started = call_ns ? now_ns() : 0;
        if (steppers[s].fmi3) { /* its own call: an FMI 2.0 step costs what it did */
            int why = -1;
            double reached = 0.0;
            const int status = fmi3_step(&steppers[s], time, step_size, &why, &reached);
            if (call_ns)
                call_ns[s] += now_ns() - started;
            if (status > fmi2Warning)
                return stop(outcome, k, COSIM_PHASE_DO_STEP, s, status, why, reached);
            continue;
        }
        const fmi2Status status = steppers[s].do_step(steppers[s].component, time, step_size,
                                                      fmi2True);
        if (call_ns)
            call_ns[s] += now_ns() - started;
        if (status > fmi2Warning)
            return stop(outcome, k, COSIM_PHASE_DO_STEP, s, (int)status, -1, 0.0);
    }
    return 0;
}

/* The s-th stepper's FMU-state call `which` (0 get into states[s], 1 set, 2 free), timed into
 * call_ns[which * n_steppers + s]; a failed one stops the loop (phase COSIM_PHASE_STATE). */
static int state_call(const cosim_stepper *steppers, int n_steppers, int s, int which,
                      fmi2FMUstate *states, long long k, cosim_outcome *outcome,
                      long long *call_ns)
{
    const cosim_stepper *stepper = &steppers[s];
    const long long started = call_ns ? now_ns() : 0;
    fmi2Status status;
    if (which == 0)
        status = stepper->get_state(stepper->component, &states[s]);
    else if (which == 1)
        status = stepper->set_state(stepper->component, states[s]);
    else
        status = stepper->free_state(stepper->component, &states[s]);
    if (call_ns)
        call_ns[which * n_steppers + s] += now_ns() - started;
    if (status > fmi2Warning)
        return stop(outcome, k, COSIM_PHASE_STATE, s, (int)status, which, 0.0);
    return 0;
}

/* The error ratio of a sub-step: max over the controlled slots of |y - y_pred| / (a + b |y|)
 * (a NaN the largest of all), as error_control.Adaptive.ratio. */
static double error_ratio(const cosim_correction *c, const double *store)
{
    double worst = 0.0;
    for (int j = 0; j < c->n_scales; j++) {
        const int slot = c->scale_slots[j];
        const double value = store[slot];
        const double r = fabs(value - c->predicted[slot]) / (c->scale_a[j] + c->scale_b[j] * fabs(value));
        if (!(r <= worst))
            worst = r;
    }
    return worst;
}

/* The step from t_k with corrector passes (the file's comment); call_ns as advance's. The
 * states are freed whatever happens (a failed free after a failure is not reported over it).
 * With error control: *ratio the step's error ratio; where may_reject and it is above 1,
 * *rejected = 1 and the blocks are rolled back and the store restored before the frees. */
static int corrected_step(const cosim_batch *batches, int n_batches, uint64_t direct,
                          const cosim_stepper *steppers, int n_steppers,
                          const cosim_batch *extrapolate, int n_extrapolate,
                          const cosim_correction *correction, double *store, double time,
                          double step_size, long long k, cosim_outcome *outcome,
                          long long *call_ns, int may_reject, double *ratio, int *rejected)
{
    fmi2FMUstate *states = correction->states;
    long long *stepper_ns = call_ns ? call_ns + n_batches : NULL;
    long long *correct_ns = call_ns ? call_ns + n_batches + n_steppers + n_extrapolate : NULL;
    long long *state_ns = call_ns ? correct_ns + correction->n_batches : NULL;
    int failed = 0;
    for (int s = 0; s < n_steppers; s++)
        states[s] = NULL;
    for (int s = 0; s < n_steppers && !failed; s++)
        failed = state_call(steppers, n_steppers, s, 0, states, k, outcome, state_ns);
    if (!failed) {
        memcpy(correction->start, store, correction->n_slots * sizeof(double));
        if (n_extrapolate && k > 0 &&
            exchange(extrapolate, n_extrapolate, 0, store, k, outcome,
                     call_ns ? stepper_ns + n_steppers : NULL)) {
            outcome->phase = COSIM_PHASE_EXTRAPOLATE;
            failed = 1;
        }
    }
    if (!failed)
        failed = do_steps(steppers, n_steppers, time, step_size, k, outcome, stepper_ns)
                 || exchange(batches, n_batches, direct, store, k + 1, outcome, call_ns);
    if (!failed && correction->n_scales)
        memcpy(correction->predicted, store, correction->n_slots * sizeof(double));
    for (int pass = 0; pass < correction->corrections && !failed; pass++) {
        for (int s = 0; s < n_steppers && !failed; s++)
            failed = state_call(steppers, n_steppers, s, 1, states, k, outcome, state_ns);
        if (!failed && exchange(correction->batches, correction->n_batches, 0, store, k, outcome,
                                correct_ns)) {
            outcome->phase = COSIM_PHASE_CORRECT;
            failed = 1;
        }
        if (!failed)
            failed = do_steps(steppers, n_steppers, time, step_size, k, outcome, stepper_ns)
                     || exchange(batches, n_batches, direct, store, k + 1, outcome, call_ns);
    }
    if (!failed && correction->n_scales) {
        *ratio = error_ratio(correction, store);
        if (may_reject && !(*ratio <= 1.0)) {
            for (int s = 0; s < n_steppers && !failed; s++)
                failed = state_call(steppers, n_steppers, s, 1, states, k, outcome, state_ns);
            memcpy(store, correction->start, correction->n_slots * sizeof(double));
            *rejected = 1;
        }
    }
    for (int s = 0; s < n_steppers; s++) {
        if (states[s] == NULL)
            continue;
        if (failed) { /* the failure's outcome stays the one reported */
            steppers[s].free_state(steppers[s].component, &states[s]);
            states[s] = NULL;
        } else if (state_call(steppers, n_steppers, s, 2, states, k, outcome, state_ns)) {
            failed = 1;
        }
    }
    return failed;
}

/* The step from t_k = time to t_k+1 = next_time in error-controlled sub-steps (the
 * cosim_correction's comment), as stepping.py PythonExecutor._adaptive_step. */
static int adaptive_step(const cosim_batch *batches, int n_batches, uint64_t direct,
                         const cosim_stepper *steppers, int n_steppers,
                         cosim_correction *c, double *store, double time, double next_time,
                         double step, long long k, cosim_outcome *outcome, long long *call_ns)
{
    const int most = c->max_halvings;
    const long long end = 1LL << most;
    long long position = 0;
    int level = c->level;
    while (position < end) {
        const long long size = 1LL << (most - level);
        const double begin = position == 0 ? time : time + ((double)position * step) / (double)end;
        const double after = position + size == end
                                 ? next_time
                                 : time + ((double)(position + size) * step) / (double)end;
        double ratio = 0.0;
        int rejected = 0;
        if (corrected_step(batches, n_batches, direct, steppers, n_steppers, NULL, 0, c, store,
                           begin, after - begin, k, outcome, call_ns, level < most, &ratio,
                           &rejected)) {
            c->level = level;
            return 1;
        }
        if (rejected) { /* halve it */
            level++;
            c->rejected++;
            if (level > c->finest)
                c->finest = level;
            continue;
        }
        position += size;
        c->substeps++;
        if (!(ratio <= 1.0))
            c->forced++;
        else if (ratio < c->grow_below && level > 0 && position % (2 * size) == 0)
            level--;
    }
    c->level = level;
    return 0;
}

/* cosim_advance, the batches in `direct` (direct_batches) on the store in place; call_ns: the
 * batches', then the steppers', then the extrapolated sets', then with corrections the
 * corrected sets' and the steppers' FMU-state calls (all gets, all sets, all frees) */
static int advance(const cosim_batch *batches, int n_batches, uint64_t direct,
                   const cosim_stepper *steppers, int n_steppers,
                   const cosim_batch *extrapolate, int n_extrapolate,
                   cosim_correction *correction, double *store, double t0,
                   double step, long long k_begin, long long k_end,
                   const cosim_observer *observer, cosim_outcome *outcome, long long *call_ns)
{
    for (long long k = k_begin; k < k_end; k++) {
        const double time = t0 + (double)k * step;
        const double step_size = (t0 + (double)(k + 1) * step) - time;
        if (correction && correction->n_scales) {
            if (adaptive_step(batches, n_batches, direct, steppers, n_steppers, correction, store,
                              time, t0 + (double)(k + 1) * step, step, k, outcome, call_ns))
                return 1;
        } else if (correction) {
            double ratio;
            int rejected = 0;
            if (corrected_step(batches, n_batches, direct, steppers, n_steppers, extrapolate,
                               n_extrapolate, correction, store, time, step_size, k, outcome,
                               call_ns, 0, &ratio, &rejected))
                return 1;
        } else {
            if (n_extrapolate && k > 0) { /* the inputs for [t_k, t_k+1] (t_0: held, one point) */
                if (exchange(extrapolate, n_extrapolate, 0, store, k, outcome,
                             call_ns ? call_ns + n_batches + n_steppers : NULL)) {
                    outcome->phase = COSIM_PHASE_EXTRAPOLATE;
                    return 1;
                }
            }
            if (do_steps(steppers, n_steppers, time, step_size, k, outcome,
                         call_ns ? call_ns + n_batches : NULL))
                return 1;
            if (exchange(batches, n_batches, direct, store, k + 1, outcome, call_ns))
                return 1;
        }
        if (observer && observe(observer, &observer->at_steps, store, k + 1, outcome))
            return 1;
    }
    return 0;
}

int cosim_advance(const cosim_batch *batches, int n_batches, const cosim_stepper *steppers,
                  int n_steppers, const cosim_batch *extrapolate, int n_extrapolate,
                  cosim_correction *correction, double *store, double t0, double step,
                  long long k_begin, long long k_end, const cosim_observer *observer,
                  cosim_outcome *outcome, long long *call_ns)
{
    return advance(batches, n_batches, direct_batches(batches, n_batches), steppers, n_steppers,
                   extrapolate, n_extrapolate, correction, store, t0, step, k_begin, k_end,
                   observer, outcome, call_ns);
}

/* Whether the values row[1..width-1] lie inside [low, high] (NaN does not). */
static int inside(const cosim_recording *rec, const double *row)
{
    if (rec->low == NULL)
        return 1;
    for (size_t i = 1; i < rec->width; i++) {
        if (!(row[i] >= rec->low[i - 1] && row[i] <= rec->high[i - 1]))
            return 0;
    }
    return 1;
}

/* Bit j (j < 64, the batches of all the recordings counted in order): batch j's columns are
 * consecutive, so its fmi2GetReal writes them into the row in place (a row counts once all its
 * calls succeeded: what a failed one leaves is never taken). */
static uint64_t direct_columns(const cosim_recording *recordings, int n_recordings)
{
    uint64_t direct = 0;
    int j = 0;
    for (int r = 0; r < n_recordings; r++) {
        for (int b = 0; b < recordings[r].n_batches; b++, j++) {
            if (j < 64 && recordings[r].batches[b].kind == COSIM_GET_REAL
                && consecutive(&recordings[r].batches[b]))
                direct |= (uint64_t)1 << j;
        }
    }
    return direct;
}

/* cosim_record, the batches in `direct` (direct_columns) into the row in place */
static int record(cosim_recording *recordings, int n_recordings, uint64_t direct, double t0,
                  double step, long long k, cosim_outcome *outcome)
{
    int j = 0; /* the batch's number over all the recordings */
    for (int r = 0; r < n_recordings; r++) {
        cosim_recording *rec = &recordings[r];
        if (k % rec->every != 0 && k != rec->k_last) {
            j += rec->n_batches;
            continue;
        }
        if (rec->filled >= rec->capacity)
            return stop(outcome, k, COSIM_PHASE_RECORD, r, fmi2Fatal, -1, 0.0);
        double *row = rec->rows + (size_t)rec->filled * rec->width;
        row[0] = t0 + (double)k * step;
        for (int b = 0; b < rec->n_batches; b++, j++) {
            const cosim_batch *batch = &rec->batches[b];
            const int in_place = j < 64 && (direct >> j & 1);
            if (!in_place && batch->kind == COSIM_GET_TYPED) { /* numbers only: no String */
                const fmi2Status status = typed_get(batch, row, batch->slots);
                if (status > fmi2Warning)
                    return stop(outcome, k, COSIM_PHASE_RECORD, r, (int)status, b, 0.0);
                continue;
            }
            if (batch->kind == COSIM_GET_FMI3) { /* numbers only; a non-finite value recorded */
                int status, bad;
                if (fmi3_get(batch, row, batch->slots, &status, &bad))
                    for (size_t i = 0; i < batch->n; i++)
                        row[batch->slots[i]] = batch->values[i];
                else if (status > fmi2Warning)
                    return stop(outcome, k, COSIM_PHASE_RECORD, r, status, b, 0.0);
                continue;
            }
            const fmi2Status status = ((fmi2GetRealTYPE *)batch->function)(
                batch->component, batch->vrs, batch->n,
                in_place ? row + batch->slots[0] : batch->values);
            if (status > fmi2Warning)
                return stop(outcome, k, COSIM_PHASE_RECORD, r, (int)status, b, 0.0);
            for (size_t i = 0; !in_place && i < batch->n; i++)
                row[batch->slots[i]] = batch->values[i];
        }
        rec->filled++;
        if (!inside(rec, row)) {
            outcome->step = k;
            return 2;
        }
    }
    return 0;
}

/* The rows due at t_k = t0 + k*H (the time as the Python recorder computes it): 0, or 1 for a
 * failed call (a full buffer is a caller's error: status fmi2Fatal, element -1), or 2 after a
 * row outside its bounds. */
int cosim_record(cosim_recording *recordings, int n_recordings, double t0, double step,
                 long long k, cosim_outcome *outcome)
{
    return record(recordings, n_recordings, direct_columns(recordings, n_recordings), t0, step, k,
                  outcome);
}

/* The first point k' > k at which one of the recordings is due (k' a multiple of its interval,
 * or its last point); LLONG_MAX for none. */
static long long next_due(const cosim_recording *recordings, int n_recordings, long long k)
{
    long long next = LLONG_MAX;
    for (int r = 0; r < n_recordings; r++) {
        const cosim_recording *rec = &recordings[r];
        long long past = k % rec->every; /* k's distance past a multiple, in [0, every) */
        if (past < 0)
            past += rec->every;
        long long due = k + (rec->every - past);
        if (rec->k_last > k && rec->k_last < due)
            due = rec->k_last;
        if (due < next)
            next = due;
    }
    return next;
}

/* The steps run in stretches up to the next point that is due for a recording: the same calls
 * as cosim_advance one step at a time with cosim_record after each (which records nothing at
 * a point not due), without the test at every point. */
int cosim_advance_recording(const cosim_batch *batches, int n_batches,
                            const cosim_stepper *steppers, int n_steppers,
                            const cosim_batch *extrapolate, int n_extrapolate,
                            cosim_correction *correction, double *store,
                            double t0, double step, long long k_begin, long long k_end,
                            cosim_recording *recordings, int n_recordings,
                            const cosim_observer *observer, cosim_outcome *outcome)
{
    const uint64_t direct = direct_batches(batches, n_batches);
    const uint64_t direct_rows = direct_columns(recordings, n_recordings);
    long long k = k_begin;
    while (k < k_end) {
        const long long due = next_due(recordings, n_recordings, k);
        const long long reached = due < k_end ? due : k_end;
        if (advance(batches, n_batches, direct, steppers, n_steppers, extrapolate, n_extrapolate,
                    correction, store, t0, step, k, reached, observer, outcome, NULL))
            return 1;
        k = reached;
        if (k == due) {
            const int recorded = record(recordings, n_recordings, direct_rows, t0, step, k,
                                        outcome);
            if (recorded)
                return recorded;
        }
    }
    return 0;
}

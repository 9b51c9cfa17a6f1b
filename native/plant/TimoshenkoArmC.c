/*
 * TimoshenkoArmC: the flexible Timoshenko arm (fmus/plant/README.md) as a native FMI 2.0
 * co-simulation FMU (no Python inside): the variable table and hooks of block.h over
 * arm_core.h; fmi2_block.c does the FMI.
 *
 * Same interface as the Python FMU "TimoshenkoArm" (its model description, with only the
 * identity changed: fmus/native.py) and the same adapter rules as fmus/plant/fmu.py: the paper's
 * disturbances built in (parameter paper_disturbances), the external disturbance inputs added
 * to the actuator outputs tau and held over the step, the profiles gamma[j], alpha[j] at the
 * P + 1 points j*s/P of the interface (the nodal values when n_cells = P, else numpy.interp of
 * the nodal values there).
 */

/* The version of the Python block TimoshenkoArm this C code mirrors: the code digest of its
 * FMU (fmus/build.py block_code_digest: fmus/plant, the shared modules it bundles, its entry
 * script). fmus/native.py builds this twin only for that version and records it as the
 * FMU's version; after porting a change of the block, record its new digest here
 * (python -m fmus.native --record-mirrors). */
#define MIRRORS_CODE_DIGEST "eb7b78022b7b"

#include <stdio.h>

#include "arm_core.h"
#include "block.h"
#include "TimoshenkoArmC_description.h"

/* P, the intervals of the recorded profiles gamma[0..P], alpha[0..P] (the interface's) */
#define PROFILE_CELLS (VR_alpha_0 - VR_gamma_0 - 1)

/* the output groups (those of the Python FMU): what a read brings up to date together */
enum { GROUP_MEASUREMENTS, GROUP_ENERGY, GROUP_POWER, GROUP_PROFILES, N_GROUPS };

/* the measurements are consecutive outputs in the core's order (fmus/interface.py
 * MEASUREMENT_NAMES) from VR_theta on: the core writes them in place */
BLOCK_ASSERT(BLOCK_FOLLOWS(theta, theta_dot) && BLOCK_FOLLOWS(theta_dot, gamma_tip) &&
             BLOCK_FOLLOWS(gamma_tip, gamma_tip_dot) &&
             BLOCK_FOLLOWS(gamma_tip_dot, gamma_slope_tip) &&
             BLOCK_FOLLOWS(gamma_slope_tip, gamma_slope_tip_dot) &&
             BLOCK_FOLLOWS(gamma_slope_tip_dot, alpha_tip) &&
             BLOCK_FOLLOWS(alpha_tip, alpha_tip_dot) &&
             BLOCK_FOLLOWS(alpha_tip_dot, alpha_slope_tip) &&
             BLOCK_FOLLOWS(alpha_slope_tip, alpha_slope_tip_dot) &&
             BLOCK_FOLLOWS(alpha_slope_tip_dot, x_tip_dot) &&
             VR_x_tip_dot - VR_theta + 1 == ARM_N_MEASUREMENTS,
             measurements_are_consecutive_in_the_cores_order);

static ArmParameters parameters_of(const double *values)
{
    ArmParameters p;
    p.EI = values[VR_EI];
    p.arm_length = values[VR_arm_length];
    p.I_rho = values[VR_I_rho];
    p.J = values[VR_J];
    p.M = values[VR_M];
    p.rho = values[VR_rho];
    p.K = values[VR_K];
    p.I_h = values[VR_I_h];
    return p;
}

static ArmInitialState initial_state_of(const double *values)
{
    ArmInitialState s;
    s.theta_initial = values[VR_theta_initial];
    s.theta_dot_initial = values[VR_theta_dot_initial];
    s.gamma_tip_initial = values[VR_gamma_tip_initial];
    s.alpha_tip_initial = values[VR_alpha_tip_initial];
    return s;
}

/* the FMU's forces: tau + external d, held over the step, plus the paper's d(t) if chosen */
static ArmHeldForces held_forces_of(const double *values)
{
    ArmHeldForces f;
    f.held[0] = values[VR_tip_force] + values[VR_tip_force_disturbance];
    f.held[1] = values[VR_tip_moment] + values[VR_tip_moment_disturbance];
    f.held[2] = values[VR_hub_torque] + values[VR_hub_torque_disturbance];
    f.paper_disturbances = values[VR_paper_disturbances] != 0.0;
    return f;
}

/* the core's message after `prefix` (at most 95 characters; a core message longer than 400,
 * which only a communication step near the float maximum gives, is cut) */
static BlockStatus report(BlockStatus status, BlockMessage message, const char *prefix, const char *text)
{
    snprintf(message, BLOCK_MESSAGE_SIZE, "%s%.400s", prefix, text);
    return status;
}

static BlockStatus check_parameters(const double *values, BlockMessage message)
{
    char text[ARM_MESSAGE_SIZE];
    const ArmParameters params = parameters_of(values);
    const ArmInitialState initial = initial_state_of(values);
    if (arm_validate_parameters(&params, text, sizeof text) != ARM_OK ||
        arm_validate_cells((long)values[VR_n_cells], text, sizeof text) != ARM_OK ||
        arm_validate_min_substeps((long)values[VR_min_substeps], text, sizeof text) != ARM_OK ||
        arm_validate_initial_state(&initial, text, sizeof text) != ARM_OK)
        return report(BLOCK_ERROR, message, "invalid parameter: ", text);
    return BLOCK_OK;
}

static void *create(const double *values, BlockMessage message)
{
    char text[ARM_MESSAGE_SIZE];
    const ArmParameters params = parameters_of(values);
    const ArmInitialState initial = initial_state_of(values);
    ArmModel *arm;
    if (arm_create(&params, (long)values[VR_n_cells], (long)values[VR_min_substeps], &arm, text,
                   sizeof text) != ARM_OK) {
        report(BLOCK_ERROR, message, "invalid parameter: ", text);
        return NULL;
    }
    if (arm_set_paper_initial_state(arm, &initial, text, sizeof text) != ARM_OK) {
        report(BLOCK_ERROR, message, "invalid parameter: ", text);
        arm_destroy(arm);
        return NULL;
    }
    return arm;
}

static void *clone(const void *core) { return arm_clone((const ArmModel *)core); }
static void destroy(void *core) { arm_destroy((ArmModel *)core); }

/* the whole core: y = [q, v] (the Python FMU's core state) and the stepper's caches, so that
 * a restored state continues bit-identically, the blow-up detector included */
static size_t arrays(void *core, BlockArray out[BLOCK_MAX_ARRAYS])
{
    ArmModel *arm = (ArmModel *)core;
    out[0].name = "core";
    out[0].data = arm_state_data(arm);
    out[0].count = arm_state_length(arm);
    out[1].name = "acceleration";
    out[1].data = arm_acceleration_data(arm);
    out[1].count = arm_n_dof(arm);
    out[2].name = "stepper";
    out[2].data = arm_stepper_data(arm);
    out[2].count = ARM_STEPPER_SCALARS;
    return 3;
}

static BlockStatus check_state(const void *core, const double *values, BlockMessage message)
{
    char text[ARM_MESSAGE_SIZE];
    (void)values;
    if (arm_check_caches((const ArmModel *)core, text, sizeof text) == ARM_OK) return BLOCK_OK;
    return report(BLOCK_ERROR, message, "the state's core is not consistent: ", text);
}

static unsigned group_of(fmi2ValueReference vr)
{
    if (vr == VR_energy) return GROUP_ENERGY;
    if (vr == VR_boundary_power) return GROUP_POWER;
    if (vr >= VR_gamma_0) return GROUP_PROFILES;
    return GROUP_MEASUREMENTS;
}

/* gamma and alpha at x [m] as numpy.interp of the nodal values: the nodal value on a node (and
 * from the last node on), else slope * (x - p_j) + value_j on the cell p_j <= x < p_{j+1} */
static void profile_at(const ArmModel *arm, double x, double *gamma, double *alpha)
{
    const double *p = arm_nodes(arm);
    int low = 0, high = arm_n_cells(arm), j;
    double gamma_j, alpha_j, gamma_next, alpha_next;
    if (x >= p[high]) {
        arm_nodal_profile(arm, high, gamma, alpha);
        return;
    }
    while (high - low > 1) {
        const int middle = low + (high - low) / 2;
        if (p[middle] <= x) low = middle;
        else high = middle;
    }
    j = low;
    arm_nodal_profile(arm, j, &gamma_j, &alpha_j);
    if (p[j] == x) {
        *gamma = gamma_j;
        *alpha = alpha_j;
        return;
    }
    arm_nodal_profile(arm, j + 1, &gamma_next, &alpha_next);
    *gamma = (gamma_next - gamma_j) / (p[j + 1] - p[j]) * (x - p[j]) + gamma_j;
    *alpha = (alpha_next - alpha_j) / (p[j + 1] - p[j]) * (x - p[j]) + alpha_j;
}

/* the profile outputs at the points of numpy.linspace(0, s, P + 1) */
static void profiles(const ArmModel *arm, double *values)
{
    const int nodal = arm_n_cells(arm) == PROFILE_CELLS;
    const double length = arm_nodes(arm)[arm_n_cells(arm)];
    const double spacing = length / PROFILE_CELLS;
    int j;
    for (j = 0; j <= PROFILE_CELLS; ++j) {
        double *gamma = &values[VR_gamma_0 + j], *alpha = &values[VR_alpha_0 + j];
        if (nodal) arm_nodal_profile(arm, j, gamma, alpha);
        else profile_at(arm, j == PROFILE_CELLS ? length : (double)j * spacing + 0.0, gamma, alpha);
    }
}

static BlockStatus outputs(const void *core, double time, double *values, unsigned group,
                           BlockMessage message)
{
    const ArmModel *arm = (const ArmModel *)core;
    double forces_now[3];
    ArmHeldForces forces;
    (void)message;
    switch (group) {
    case GROUP_MEASUREMENTS:
        arm_measurement_vector(arm, &values[VR_theta]);
        break;
    case GROUP_ENERGY:
        values[VR_energy] = arm_energy(arm);
        break;
    case GROUP_POWER:
        forces = held_forces_of(values);
        arm_held_forces(&forces, time, forces_now);
        values[VR_boundary_power] = arm_boundary_power(arm, forces_now);
        break;
    default:
        profiles(arm, values);
    }
    return BLOCK_OK;
}

static BlockStatus step(void *core, double time, double h, const double *values, BlockMessage message)
{
    char text[ARM_MESSAGE_SIZE], prefix[96];
    ArmHeldForces forces = held_forces_of(values);
    const ArmStatus status = arm_advance((ArmModel *)core, time, h, arm_held_forces, &forces,
                                         text, sizeof text);
    if (status == ARM_OK) return BLOCK_OK;
    snprintf(prefix, sizeof prefix, "doStep from t = %.9g s (step %.9g s) failed: ", time, h);
    /* a blow-up is a step that could not be done (the Python FMU's discard); a step the core
     * refuses (too many substeps) is an error */
    return report(status == ARM_DIVERGED ? BLOCK_DISCARD : BLOCK_ERROR, message, prefix, text);
}

const BlockDescription BLOCK = {
    MODEL_IDENTIFIER, FMU_GUID, VARIABLES, N_VARIABLES,
    check_parameters, create, clone, destroy, arrays, check_state,
    N_GROUPS, group_of, outputs, step};

/*
 * arm_core.h: the flexible Timoshenko arm's physics (fmus/plant, paper eqs 1-6) in plain C99.
 *
 * No FMI, no globals, no I/O; memory is allocated only by arm_create / arm_clone (the arrays
 * depend on n_cells), never inside a step. It mirrors the Python core function by function:
 *
 *     fmus/plant/parameters.py      ArmParameters, ArmInitialState, arm_paper_disturbances,
 *                                   arm_validate_parameters / _initial_state / _cells
 *     fmus/plant/discretisation.py  arm_create (masses, stability bound, the gather tables),
 *                                   arm_accel (accel_banded or accel_stencil),
 *                                   arm_measurement_vector, arm_profiles, the energies,
 *                                   arm_boundary_power, arm_set_state
 *     fmus/plant/stepper.py         arm_stable_step, arm_advance, arm_advance_substeps,
 *                                   arm_energy_balance, arm_refresh (the blow-up detector's reset),
 *                                   arm_validate_min_substeps
 *     fmus/plant/arm.py             arm_create (ArmModel(params, n_cells, min_substeps)),
 *                                   arm_set_paper_initial_state, arm_get/set_state_vector, arm_rhs
 *
 * Generalised coordinates q = [theta, x_1..x_N, alpha_1..alpha_N] (n_dof = 2N+1, x_j =
 * p_j*theta + gamma_j, clamp eliminated), the state y = [q, qdot] (2*n_dof doubles), the same
 * layout as the Python stepper's y. Units: SI (m, rad, s, kg, N, N.m, J, W).
 *
 * Every result is the Python core's bit for bit: the Python sums in orders its code pins (no
 * BLAS), and this core does the same IEEE operations in the same order: the internal force is
 * the banded gather for n_dof <= ARM_BAND_MAX_DOF (ArmDiscretisation.accel_banded), the stencil
 * beyond (accel_stencil), the measurements and energies gather tables and numpy's pairwise sum.
 * Compile with -ffp-contract=off: a fused multiply-add would change roundings against the
 * Python twin.
 *
 * Errors: every function that can fail returns an ArmStatus and writes the reason into
 * message[0..message_size) in the Python core's words ("<name> = <value> is out of range: must
 * be <allowed>"); message may be NULL. ARM_INVALID is the Python core's ValueError,
 * ARM_DIVERGED its ArmDivergedError.
 */
#ifndef TIMOSHENKO_ARM_CORE_H
#define TIMOSHENKO_ARM_CORE_H

#include <stddef.h>

/* the Python core's constants (tests/native/test_native_plant.py checks them against fmus/plant) */
#define ARM_DEFAULT_CELLS 40            /* default number of cells N */
#define ARM_MAX_CELLS 4000              /* largest N (n_cells in [2, ARM_MAX_CELLS]) */
#define ARM_STABILITY_SAFETY 0.9        /* stable step = 0.9 * 2 / omega_bound */
#define ARM_ENERGY_BALANCE_LIMIT 10.0   /* blow-up: |E - E0 - W| > 10 x (E0 + sum |dW|) */
#define ARM_MAX_SUBSTEPS 100000         /* most Verlet substeps per arm_advance */
#define ARM_DEFAULT_MIN_SUBSTEPS 1      /* fewest substeps per arm_advance, by default */
#define ARM_BALANCE_CHECK_SUBSTEPS 32   /* the energy balance is checked every 32 substeps */
#define ARM_N_MEASUREMENTS 11           /* the boundary measurements (fmus/interface.py) */
#define ARM_BAND_MAX_DOF 241            /* the banded force up to this n_dof, the stencil beyond */
#define ARM_MESSAGE_SIZE 1024           /* a message buffer large enough for every message */

typedef enum {
    ARM_OK = 0,
    ARM_INVALID = 1,   /* a bad argument (Python: ValueError); nothing changed */
    ARM_DIVERGED = 2,  /* the integration blew up (Python: ArmDivergedError); state is garbage */
    ARM_NO_MEMORY = 3  /* allocation failed (arm_create, arm_clone) */
} ArmStatus;

/* physical parameters, each finite and > 0; the paper's Section 4: arm_paper_parameters() */
typedef struct {
    double EI;          /* bending stiffness EI [N.m2] */
    double arm_length;  /* arm length s [m] */
    double I_rho;       /* rotary inertia per unit length I_rho [kg.m] */
    double J;           /* tip payload rotary inertia J [kg.m2] */
    double M;           /* tip payload mass M [kg] */
    double rho;         /* mass per unit length rho [kg/m] */
    double K;           /* shear stiffness K = c*B*R [N] */
    double I_h;         /* hub inertia I_h [kg.m2] */
} ArmParameters;

/* initial state at rest: gamma(p,0) = gamma_tip_initial*p/s, alpha(p,0) = alpha_tip_initial*p/s;
 * each finite; the paper's: arm_paper_initial_state() */
typedef struct {
    double theta_initial;      /* theta(0) [rad] */
    double theta_dot_initial;  /* theta_t(0) [rad/s] */
    double gamma_tip_initial;  /* gamma(s,0) [m] */
    double alpha_tip_initial;  /* alpha(s,0) [rad] */
} ArmInitialState;

/* forces(context, t, out): the total generalised boundary forces tau + d at time t [s] into
 * out = (F1 [N] on x_N, F2 [N.m] on alpha_N, F3 [N.m] on theta) */
typedef void (*ArmForces)(void *context, double t, double out[3]);

/* the FMU's forces: held[i] = tau_i + external d_i (constant over a communication step), plus
 * the paper's d(t) if paper_disturbances (the context of arm_held_forces) */
typedef struct {
    double held[3];          /* [N, N.m, N.m] */
    int paper_disturbances;  /* 0 or 1 */
} ArmHeldForces;

typedef struct ArmModel ArmModel; /* opaque: the discretisation, the stepper and the state */

/* ------------------------------------------------------------------ parameters.py */
/* the paper's Section 4 values (ArmParameters(), ArmInitialState()) */
ArmParameters arm_paper_parameters(void);
ArmInitialState arm_paper_initial_state(void);
/* the paper's disturbances at t [s]: d[0] = d[1] = (sin(10 pi t) + cos(3 pi t))/4 [N, N.m],
 * d[2] = cos(3 pi t) [N.m] */
void arm_paper_disturbances(double t, double d[3]);
/* ArmForces of an ArmHeldForces context: out = held (+ d(t)) */
void arm_held_forces(void *held_forces, double t, double out[3]);
/* ARM_OK, or ARM_INVALID naming the first parameter that is not finite and > 0 */
ArmStatus arm_validate_parameters(const ArmParameters *params, char *message, size_t message_size);
/* ARM_OK, or ARM_INVALID naming the first entry that is not finite */
ArmStatus arm_validate_initial_state(const ArmInitialState *initial, char *message,
                                     size_t message_size);
/* ARM_OK if 2 <= n_cells <= ARM_MAX_CELLS, else ARM_INVALID */
ArmStatus arm_validate_cells(long n_cells, char *message, size_t message_size);
/* ARM_OK if 1 <= min_substeps <= ARM_MAX_SUBSTEPS, else ARM_INVALID (stepper.py) */
ArmStatus arm_validate_min_substeps(long min_substeps, char *message, size_t message_size);

/* ------------------------------------------------------------------ the model */
/* a new arm of params on n_cells cells, stepping at least min_substeps substeps per
 * arm_advance (all three validated, in this order), in the paper's initial state (as
 * ArmModel(params, n_cells, min_substeps)); *model = NULL unless ARM_OK. Free with
 * arm_destroy. */
ArmStatus arm_create(const ArmParameters *params, long n_cells, long min_substeps,
                     ArmModel **model, char *message, size_t message_size);
/* a deep copy (NULL when out of memory): continues bit-identically to the original */
ArmModel *arm_clone(const ArmModel *model);
void arm_destroy(ArmModel *model);  /* NULL is allowed */

int arm_n_cells(const ArmModel *model);           /* N */
long arm_min_substeps(const ArmModel *model);     /* the fewest substeps per arm_advance */
size_t arm_n_dof(const ArmModel *model);          /* 2N+1 */
const double *arm_nodes(const ArmModel *model);   /* N+1 node positions p_j = j*s/N [m] */
/* the diagonal mass in the coordinates q (n_dof) [kg.m2 for theta and alpha, kg for x] */
const double *arm_mass_diagonal(const ArmModel *model);
/* Gershgorin upper bound of the largest natural frequency of the discretisation [rad/s] */
double arm_omega_max_bound(const ArmModel *model);
/* the largest Verlet substep of arm_advance: 0.9 * 2 / arm_omega_max_bound [s] */
double arm_stable_step(const ArmModel *model);

/* ------------------------------------------------------------------ outputs (discretisation.py) */
/* the 11 boundary measurements in the order of fmus/interface.py MEASUREMENT_NAMES: theta [rad],
 * theta_dot [rad/s], gamma(s) [m], gamma_t(s) [m/s], gamma'(s) [1], gamma_t'(s) [1/s],
 * alpha(s) [rad], alpha_t(s) [rad/s], alpha'(s) [rad/m], alpha_t'(s) [rad/(m.s)], x_t(s) [m/s];
 * tip slopes by the one-sided (3 w_N - 4 w_{N-1} + w_{N-2}) / (2h) */
void arm_measurement_vector(const ArmModel *model, double out[ARM_N_MEASUREMENTS]);
/* the nodal profiles gamma [m] and alpha [rad] at the N+1 nodes (index 0 = clamp = 0); with
 * alpha = gamma + N + 1 this is the Python profile_vector's [gamma, alpha] */
void arm_profiles(const ArmModel *model, double *gamma, double *alpha);
/* gamma(p_j) [m] and alpha(p_j) [rad] at node j (0..N) alone, the same values */
void arm_nodal_profile(const ArmModel *model, int j, double *gamma, double *alpha);
/* discrete energies [J]: T = 1/2 sum m_i qdot_i^2, V = sum_c h (EI/2 kappa_c^2 + K/2 sigma_c^2),
 * E = T + V */
double arm_kinetic_energy(const ArmModel *model);
double arm_potential_energy(const ArmModel *model);
double arm_energy(const ArmModel *model);
/* power of the boundary forces [W]: x_t(s) F1 + alpha_t(s) F2 + theta_t F3 (forces_now as in
 * ArmForces) = dE/dt */
double arm_boundary_power(const ArmModel *model, const double forces_now[3]);
/* (E - E0 - W, E0 + sum |dW|) [J] since the last refresh: the blow-up detector's energy
 * balance mismatch and the scale it is judged against (stepper.energy_balance) */
void arm_energy_balance(const ArmModel *model, double *mismatch, double *scale);

/* ------------------------------------------------------------------ state */
/* set the state from theta [rad], theta_dot [rad/s] and the nodal arrays (N+1 each, index 0 =
 * clamp, must be 0) gamma [m], alpha [rad], gamma_dot [m/s], alpha_dot [rad/s]; then refresh.
 * ARM_INVALID (nothing changed) for a non-finite value or a non-zero clamp value */
ArmStatus arm_set_state(ArmModel *model, double theta, double theta_dot, const double *gamma,
                        const double *alpha, const double *gamma_dot, const double *alpha_dot,
                        char *message, size_t message_size);
/* the state of ArmInitialState's shape (set_paper_initial_state); ARM_INVALID if not finite */
ArmStatus arm_set_paper_initial_state(ArmModel *model, const ArmInitialState *initial,
                                      char *message, size_t message_size);
/* the length of the state vector y = [q, qdot]: 2 * n_dof */
size_t arm_state_length(const ArmModel *model);
/* copy y into out (arm_state_length doubles) */
void arm_get_state_vector(const ArmModel *model, double *out);
/* restore y (length must be arm_state_length, every entry finite; else ARM_INVALID and nothing
 * changed) and refresh: an advance then continues bit-identically to the one after the get */
ArmStatus arm_set_state_vector(ArmModel *model, const double *y, size_t length, char *message,
                               size_t message_size);
/* y in place (arm_state_length doubles), for a caller that serializes into it; after writing
 * it call arm_refresh */
double *arm_state_data(ArmModel *model);
/* recompute the caches from y (internal acceleration, boundary velocities) and restart the
 * energy balance (E0 = E(y), W = 0) */
void arm_refresh(ArmModel *model);
/* the stepper's caches in place, for a caller that saves and restores the whole core (then a
 * restore continues bit-identically, the blow-up detector's balance included): the internal
 * acceleration at q (n_dof [1/s^2, m/s^2]) and ARM_STEPPER_SCALARS numbers: the boundary
 * velocities v[0], v[N], v[2N] after the last kick, the energy balance's E0, W, sum |dW| [J]
 * and the substeps since its last check */
#define ARM_STEPPER_SCALARS 7
double *arm_acceleration_data(ArmModel *model);
double *arm_stepper_data(ArmModel *model);
/* ARM_OK if the caches are those of y (as after a step or a refresh: the acceleration is
 * arm_accel of q bit for bit, the boundary velocities are v's, the balance finite, the substep
 * count a whole number in [0, ARM_BALANCE_CHECK_SUBSTEPS)), else ARM_INVALID naming the first
 * that is not (ARM_NO_MEMORY if its work array cannot be allocated) */
ArmStatus arm_check_caches(const ArmModel *model, char *message, size_t message_size);

/* ------------------------------------------------------------------ dynamics (stepper.py) */
/* advance from t0 to t0 + H [s] with max(min_substeps, ceil(H / stable step)) equal
 * velocity-Verlet substeps, forces evaluated at every kick time. ARM_INVALID (nothing
 * advanced) for a non-finite t0, an H that is not finite and >= 0, or more than
 * ARM_MAX_SUBSTEPS substeps of the stable step; ARM_DIVERGED if the state becomes non-finite
 * or the energy leaves its balance with the boundary work. H = 0 does nothing. */
ArmStatus arm_advance(ArmModel *model, double t0, double H, ArmForces forces, void *context,
                      char *message, size_t message_size);
/* the same with exactly n_substeps substeps (ARM_INVALID if < 1), no stability rule
 * (convergence studies); the blow-up detector runs */
ArmStatus arm_advance_substeps(ArmModel *model, double t0, double H, long n_substeps,
                               ArmForces forces, void *context, char *message,
                               size_t message_size);
/* the right-hand side f(t, y) of the semi-discrete ODE y' = f(t, y) into out (both
 * arm_state_length; out must not alias y); the model's state is not used */
void arm_rhs(const ArmModel *model, double t, const double *y, ArmForces forces, void *context,
             double *out);
/* the internal-force acceleration M^-1 (-dV/dq) at q into out (n_dof each; no aliasing) */
void arm_accel(const ArmModel *model, const double *q, double *out);

#endif

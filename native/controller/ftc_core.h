/*
 * ftc_core.h: the control-law core of the two boundary controllers (AdaptiveFTCC,
 * BaselineControllerC) in plain C99: no FMI, no globals, no I/O, no allocation.
 *
 * It mirrors fmus/controller/ (laws.py, derivatives.py, parameters.py; spec
 * fmus/controller/README.md) function by function, with the same IEEE operations in the same
 * order (compile with -ffp-contract=off), so both give bit-identical numbers; a bad argument
 * gives FTC_ERROR with the Python core's ValueError text in `message` (floats formatted as
 * Python's repr). Paper: Zhao et al., Automatica 2021, eqs (28)-(35), (67)-(69), Remark 3.
 *
 * Measurement vectors `m` have FTC_N_MEASUREMENTS entries in the order of the published
 * interface (fmus/interface.py MEASUREMENT_NAMES): theta [rad], theta_dot [rad/s], gamma_tip
 * [m], gamma_tip_dot [m/s], gamma_slope_tip [1], gamma_slope_tip_dot [1/s], alpha_tip [rad],
 * alpha_tip_dot [rad/s], alpha_slope_tip [rad/m], alpha_slope_tip_dot [rad/(m.s)], x_tip_dot
 * [m/s]. Channels i = 1..3 are index 0..2: tip force [N], tip moment [N.m], hub torque [N.m].
 *
 * Protocol (as laws.py): ftc_evaluate(t_k, m) gives the commands from the measurements and the
 * current state, pure; ftc_do_step(t_k, H, m) advances the state from t_k to t_k + H with the
 * measurements held (zero-order hold) and, in derivative modes 1/2, commits the position
 * sample of t_k; ftc_get_state / ftc_set_state give exact rollback. A refused call changes
 * nothing.
 */
#ifndef TIMOSHENKO_FTC_CORE_H
#define TIMOSHENKO_FTC_CORE_H

#include <stddef.h>

#define FTC_N_CHANNELS 3
#define FTC_N_MEASUREMENTS 11
/* the positions whose rates modes 1/2 estimate: theta, gamma_tip, gamma_slope_tip, alpha_tip,
 * alpha_slope_tip (laws.py POSITION_NAMES) */
#define FTC_N_POSITIONS 5
/* qhat_1..3, Qhat_1m..3m */
#define FTC_N_ADAPTIVE 6
/* the estimator's state: [count, t_1, v_1 (5), t_2, v_2 (5)] for order 2 */
#define FTC_ESTIMATOR_STATE_MAX (1 + 2 * (1 + FTC_N_POSITIONS))
#define FTC_STATE_SIZE_MAX (FTC_N_ADAPTIVE + FTC_ESTIMATOR_STATE_MAX)
/* RK4 accuracy bound: a sub-step h has h * max_i(phi_i, varphi_i) <= this (laws.py) */
#define FTC_RK4_MAX_LEAKAGE_STEP 0.1
/* most RK4 sub-steps one do_step may take (laws.py MAX_SUBSTEPS) */
#define FTC_MAX_SUBSTEPS 100000
/* size of a message buffer (a refused substep count prints an integer of up to 309 digits) */
#define FTC_MESSAGE_SIZE 1024
/* derivative modes (Remark 3): 0 measured rates, 1/2 backward differences of that order */
#define FTC_DERIVATIVE_MODE_MAX 2

/* indices into a measurement vector (MEASUREMENT_NAMES order) */
enum {
    FTC_THETA, FTC_THETA_DOT, FTC_GAMMA, FTC_GAMMA_DOT, FTC_GAMMA_SLOPE, FTC_GAMMA_SLOPE_DOT,
    FTC_ALPHA, FTC_ALPHA_DOT, FTC_ALPHA_SLOPE, FTC_ALPHA_SLOPE_DOT, FTC_X_TIP_DOT
};

typedef enum { FTC_OK = 0, FTC_ERROR = 1 } FtcStatus;

/* which law: the proposed adaptive FTC (28)-(35), or the baseline of He et al. (67)-(69) */
typedef enum { FTC_ADAPTIVE = 0, FTC_BASELINE = 1 } FtcKind;

/* a message buffer of FTC_MESSAGE_SIZE chars; every `message` argument may be NULL */
typedef char FtcMessage[FTC_MESSAGE_SIZE];

/* ControllerGains (parameters.py): all finite and >= 0.
 * k [N.s/m], k1 [N.m.s], k2 [N.m.s], k3 [N.m per rad], k4 [N.m.s per rad];
 * phi, varphi [1/s] leakage rates of (34), (35) (adaptive only);
 * varrho [N, N.m, N.m] bounds of the baseline's sgn term (baseline only) */
typedef struct {
    double k, k1, k2, k3, k4;
    double phi[FTC_N_CHANNELS], varphi[FTC_N_CHANNELS], varrho[FTC_N_CHANNELS];
} FtcGains;

/* DesignModel (parameters.py), the controller's copies of the plant/actuator values, all
 * finite and > 0: omega [1], K [N], M [kg], EI [N.m2], J [kg.m2], I_h [kg.m2], arm_length [m] */
typedef struct {
    double omega, K, M, EI, J, I_h, arm_length;
} FtcDesign;

/* a law: its parameters and its state. Treat as opaque: use the functions below. */
typedef struct {
    FtcKind kind;
    FtcGains gains;
    FtcDesign design;
    double theta_d;        /* desired hub angle [rad] */
    int derivative_mode;   /* 0, 1, 2 */
    double max_leakage;    /* max_i(phi_i, varphi_i) [1/s] (adaptive) */
    size_t estimator_offset; /* where the estimator's part starts in state: 6 adaptive, 0 baseline */
    size_t state_size;     /* ftc_state_size */
    /* the state in the layout of laws.py get_state(): adaptive [qhat_1..3, Qhat_1m..3m] then,
     * in modes 1/2, the estimator's [count, t_1, v_1 (5), (t_2, v_2 (5))] (oldest sample
     * first); only the first state_size entries are used */
    double state[FTC_STATE_SIZE_MAX];
} FtcLaw;

/* ------------------------------------------------------------------ parameters.py */
/* the paper's Section 4 values (ControllerGains(), DesignModel()), theta_d = pi/3 [rad],
 * qhat_i(0) = 1 [1], Qhat_im(0) = 0 [N, N.m, N.m] */
void ftc_gains_default(FtcGains *gains);
void ftc_design_default(FtcDesign *design);
double ftc_theta_d_default(void);
void ftc_initial_estimates_default(double qhat_initial[FTC_N_CHANNELS],
                                   double Qhat_initial[FTC_N_CHANNELS]);
/* ControllerGains.validate / DesignModel.validate: FTC_ERROR naming the first bad field
 * (k..k4, phi[1..3], varphi[1..3], varrho[1..3]; omega, K, M, EI, J, I_h, arm_length) */
FtcStatus ftc_gains_validate(const FtcGains *gains, char *message);
FtcStatus ftc_design_validate(const FtcDesign *design, char *message);

/* ------------------------------------------------------------------ laws.py: shared formulas */
/* varpi1..3 of (28)-(29) from the measurements [m/s, 1/s, rad/s]:
 * varpi1 = x_t(s) - alpha(s) + gamma'(s), varpi2 = alpha_t(s) + alpha'(s),
 * varpi3 = e + theta_t with e = theta - theta_d */
void ftc_sliding_variables(const double m[FTC_N_MEASUREMENTS], double theta_d,
                           double varpi[FTC_N_CHANNELS]);
/* the model-based part b1..3 of the brackets of (31)-(33) = (67)-(69) without sgn [N, N.m, N.m]:
 * b1 = -K[alpha(s) - gamma'(s)] + M[alpha_t(s) - gamma_t'(s)] - k varpi1
 * b2 = -k1 varpi2 + EI alpha'(s) - J alpha_t'(s)
 * b3 = -k2 varpi3 - k3 e - I_h theta_t - k4 theta_t */
void ftc_model_based_terms(const double m[FTC_N_MEASUREMENTS], double theta_d,
                           const double varpi[FTC_N_CHANNELS], const FtcGains *gains,
                           const FtcDesign *design, double bracket[FTC_N_CHANNELS]);
/* f_i of (31)-(33): (b_i - tanh(varpi_i) Qhat_im) / omega [N, N.m, N.m] */
double ftc_auxiliary_function(double bracket_i, double tanh_varpi_i, double Qhat_im,
                              double omega);
/* (34)-(35) at held measurements: d qhat_i/dt [1/s] = -varpi_i omega f_i - phi_i qhat_i,
 * d Qhat_im/dt [N/s, N.m/s] = varpi_i tanh(varpi_i) - varphi_i Qhat_im */
void ftc_adaptive_law_rates(double qhat_i, double Qhat_im, double varpi_i, double tanh_varpi_i,
                            double bracket_i, double omega, double phi_i, double varphi_i,
                            double *dqhat_i, double *dQhat_im);
/* numpy.sign: -1, 0 or 1 (sgn(0) = 0; NaN gives 0 as in laws.py _sgn) */
double ftc_sgn(double x);

/* ------------------------------------------------------------------ derivatives.py */
/* BackwardDifferenceEstimator of order 1 or 2 over FTC_N_POSITIONS signals, working on its
 * state `held` = [count, t_1, v_1 (5), t_2, v_2 (5)] (get_state layout, oldest first) */
/* length of the state: 1 + order * (1 + FTC_N_POSITIONS); 0 for order 0 (no estimator) */
size_t ftc_estimator_state_size(int order);
/* no held sample: all zeros */
void ftc_estimator_reset(double *held, int order);
/* the rates [value/s] of `values` at t [s] from the held samples; pure. 0 with no sample,
 * first order with one; FTC_ERROR unless t is later than the newest held sample time */
FtcStatus ftc_estimator_estimate(const double *held, int order, double t,
                                 const double values[FTC_N_POSITIONS],
                                 double rates[FTC_N_POSITIONS], char *message);
/* hold the sample (t, values), dropping the oldest when full; FTC_ERROR unless t is later
 * than the newest held sample time */
FtcStatus ftc_estimator_commit(double *held, int order, double t,
                               const double values[FTC_N_POSITIONS], char *message);
/* set_state's check of a state s (ftc_estimator_state_size(order) entries): the sample count
 * s[0] is 0..order, the first s[0] held samples have finite times [s], the newer later, and
 * finite values (the slots past the count are not samples: anything goes) */
FtcStatus ftc_estimator_check_state(const double *s, int order, char *message);

/* ------------------------------------------------------------------ laws.py: the laws */
/* AdaptiveFTCLaw(gains, design, theta_d, qhat_initial, Qhat_initial, derivative_mode) or
 * BaselineLaw(gains, design, theta_d, derivative_mode) (qhat_initial, Qhat_initial unused,
 * may be NULL): checks in the Python order (gains, design, derivative_mode, theta_d, the
 * initial estimates) and sets up the law with no held sample; FTC_ERROR leaves law unusable */
FtcStatus ftc_law_init(FtcLaw *law, FtcKind kind, const FtcGains *gains, const FtcDesign *design,
                       double theta_d, const double qhat_initial[FTC_N_CHANNELS],
                       const double Qhat_initial[FTC_N_CHANNELS], int derivative_mode,
                       char *message);
/* sizeof(FtcLaw), for callers that allocate it without the struct (ctypes) */
size_t ftc_law_size(void);
/* the measurements the law uses at t [s]: `measurements` checked finite (FTC_ERROR naming the
 * first bad one, and a non-finite t), in modes 1/2 the rates replaced by their estimates and
 * x_tip_dot = arm_length*theta_dot + gamma_tip_dot; `positions` (may be NULL) gets theta,
 * gamma_tip, gamma_slope_tip, alpha_tip, alpha_slope_tip */
FtcStatus ftc_effective_measurements(const FtcLaw *law, double t,
                                     const double measurements[FTC_N_MEASUREMENTS],
                                     double m[FTC_N_MEASUREMENTS],
                                     double positions[FTC_N_POSITIONS], char *message);
/* the law at time t [s]: commands u_1..3 [N, N.m, N.m] (adaptive (30): qhat_i f_i; baseline:
 * b_i - sgn(varpi_i) varrho_i) and varpi_1..3 (either may be NULL); pure */
FtcStatus ftc_evaluate(const FtcLaw *law, double t, const double measurements[FTC_N_MEASUREMENTS],
                       double commands[FTC_N_CHANNELS], double varpi[FTC_N_CHANNELS],
                       char *message);
/* the RK4 sub-steps of a step H [s] > 0: max(1, ceil(H * max_leakage / 0.1)); FTC_ERROR for
 * a bad H or more than FTC_MAX_SUBSTEPS (baseline: 1) */
FtcStatus ftc_substep_count(const FtcLaw *law, double H, long *substeps, char *message);
/* advance from t to t + H [s] at the held measurements: adaptive (34)-(35) by classical RK4 in
 * ftc_substep_count(H) equal sub-steps; then, in modes 1/2, commit the position sample of t */
FtcStatus ftc_do_step(FtcLaw *law, double t, double H,
                      const double measurements[FTC_N_MEASUREMENTS], char *message);
/* length of the state: adaptive 6 / 13 / 19, baseline 0 / 7 / 13 in modes 0 / 1 / 2 */
size_t ftc_state_size(const FtcLaw *law);
/* copy the state (ftc_state_size entries) into s */
void ftc_get_state(const FtcLaw *law, double *s);
/* restore a state of `size` entries exactly; FTC_ERROR (law unchanged) for a wrong size, a
 * non-finite qhat/Qhat or bad held samples (ftc_estimator_check_state) */
FtcStatus ftc_set_state(FtcLaw *law, const double *s, size_t size, char *message);
/* the current estimates qhat_1..3 [1] and Qhat_1m..3m [N, N.m, N.m] (adaptive; baseline: 0) */
void ftc_estimates(const FtcLaw *law, double qhat[FTC_N_CHANNELS], double Qhat[FTC_N_CHANNELS]);

/* (the floats in messages are written by native/common/python_repr.h, as Python's repr) */

#endif

/*
 * ftc_core.c: the control-law core of the two boundary controllers (ftc_core.h), a line-by-line
 * twin of fmus/controller/{parameters,derivatives,laws}.py: the same IEEE operations in the
 * same order (compile with -ffp-contract=off), the same checks in the same order with the same
 * message texts. Plain C99, no FMI, no globals, no allocation.
 */
#include "ftc_core.h"
#include "python_repr.h"

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* the allowed texts of parameters.py (NONNEGATIVE, POSITIVE, ANY_FINITE) */
#define NONNEGATIVE " (allowed range [0, inf))"
#define POSITIVE " (allowed range (0, inf))"
#define ANY_FINITE "a finite real number (allowed range (-inf, inf))"

/* one sample of the estimator's state: its time and the FTC_N_POSITIONS values */
#define SAMPLE_STRIDE (1 + FTC_N_POSITIONS)

static const char *const MEASUREMENT_NAMES[FTC_N_MEASUREMENTS] = {
    "theta", "theta_dot", "gamma_tip", "gamma_tip_dot", "gamma_slope_tip",
    "gamma_slope_tip_dot", "alpha_tip", "alpha_tip_dot", "alpha_slope_tip",
    "alpha_slope_tip_dot", "x_tip_dot"};
static const char *const ADAPTIVE_STATE_NAMES[FTC_N_ADAPTIVE] = {
    "qhat[1]", "qhat[2]", "qhat[3]", "Qhat[1]", "Qhat[2]", "Qhat[3]"};

/* ------------------------------------------------------------------ messages */
static FtcStatus refuse(char *message, const char *format, ...)
{
    va_list args;
    if (message != NULL) {
        va_start(args, format);
        vsnprintf(message, FTC_MESSAGE_SIZE, format, args);
        va_end(args);
    }
    return FTC_ERROR;
}

/* ------------------------------------------------------------------ fmus/_checks.py */
/* _checks.finite: x finite, else the error naming `name` with what is `allowed` */
static FtcStatus check_finite(const char *name, double x, const char *allowed, char *message)
{
    char value[32];
    if (isnan(x)) return refuse(message, "%s = nan is not a number: must be %s", name, allowed);
    if (isinf(x))
        return refuse(message, "%s = %s is out of range: must be %s", name,
                      python_repr(x, value), allowed);
    return FTC_OK;
}

/* parameters.nonnegative: finite and >= 0 */
static FtcStatus check_nonnegative(const char *name, double x, char *message)
{
    char value[32];
    if (check_finite(name, x, "finite and >= 0" NONNEGATIVE, message)) return FTC_ERROR;
    if (!(x >= 0.0))
        return refuse(message, "%s = %s is out of range: must be >= 0" NONNEGATIVE, name,
                      python_repr(x, value));
    return FTC_OK;
}

/* parameters.positive: finite and > 0 */
static FtcStatus check_positive(const char *name, double x, char *message)
{
    char value[32];
    if (check_finite(name, x, "finite and > 0" POSITIVE, message)) return FTC_ERROR;
    if (!(x > 0.0))
        return refuse(message, "%s = %s is out of range: must be > 0" POSITIVE, name,
                      python_repr(x, value));
    return FTC_OK;
}

typedef FtcStatus (*Check)(const char *name, double x, char *message);

static FtcStatus check_any_finite(const char *name, double x, char *message)
{
    return check_finite(name, x, ANY_FINITE, message);
}

/* _checks.triple: the entries name[1]..name[3] */
static FtcStatus check_triple(const char *name, const double values[FTC_N_CHANNELS], Check check,
                              char *message)
{
    char entry[64];
    int i;
    for (i = 0; i < FTC_N_CHANNELS; ++i) {
        snprintf(entry, sizeof entry, "%s[%d]", name, i + 1);
        if (check(entry, values[i], message)) return FTC_ERROR;
    }
    return FTC_OK;
}

/* _checks.finite_vector: one finiteness test of the (left-to-right) sum; only if it fails are
 * the entries scanned to name the culprit (a finite overflowing sum passes, as in Python) */
static FtcStatus check_finite_vector(const char *const *names, const double *values, size_t n,
                                     const char *what, char *message)
{
    char entry[64];
    double sum = 0.0;
    size_t i;
    for (i = 0; i < n; ++i) sum += values[i];
    if (isfinite(sum)) return FTC_OK;
    for (i = 0; i < n; ++i) {
        snprintf(entry, sizeof entry, "%s %s", what, names[i]);
        if (check_any_finite(entry, values[i], message)) return FTC_ERROR;
    }
    return FTC_OK;
}

/* ------------------------------------------------------------------ parameters.py */
void ftc_gains_default(FtcGains *gains)
{
    int i;
    gains->k = 30.0;
    gains->k1 = 55.0;
    gains->k2 = 150.0;
    gains->k3 = 300.0;
    gains->k4 = 1.0;
    for (i = 0; i < FTC_N_CHANNELS; ++i) {
        gains->phi[i] = 0.001;
        gains->varphi[i] = 0.001;
        gains->varrho[i] = i < 2 ? 0.5 : 1.0;
    }
}

void ftc_design_default(FtcDesign *design)
{
    design->omega = 1.5;
    design->K = 2.0;
    design->M = 2.0;
    design->EI = 10.0;
    design->J = 0.1;
    design->I_h = 1.0;
    design->arm_length = 1.0;
}

double ftc_theta_d_default(void)
{
    return 3.14159265358979323846 / 3; /* math.pi / 3 */
}

void ftc_initial_estimates_default(double qhat_initial[FTC_N_CHANNELS],
                                   double Qhat_initial[FTC_N_CHANNELS])
{
    int i;
    for (i = 0; i < FTC_N_CHANNELS; ++i) {
        qhat_initial[i] = 1.0;
        Qhat_initial[i] = 0.0;
    }
}

FtcStatus ftc_gains_validate(const FtcGains *gains, char *message)
{
    const double scalars[5] = {gains->k, gains->k1, gains->k2, gains->k3, gains->k4};
    static const char *const names[5] = {"k", "k1", "k2", "k3", "k4"};
    int i;
    for (i = 0; i < 5; ++i)
        if (check_nonnegative(names[i], scalars[i], message)) return FTC_ERROR;
    if (check_triple("phi", gains->phi, check_nonnegative, message)) return FTC_ERROR;
    if (check_triple("varphi", gains->varphi, check_nonnegative, message)) return FTC_ERROR;
    return check_triple("varrho", gains->varrho, check_nonnegative, message);
}

FtcStatus ftc_design_validate(const FtcDesign *design, char *message)
{
    const double values[7] = {design->omega, design->K, design->M, design->EI, design->J,
                              design->I_h, design->arm_length};
    static const char *const names[7] = {"omega", "K", "M", "EI", "J", "I_h", "arm_length"};
    int i;
    for (i = 0; i < 7; ++i)
        if (check_positive(names[i], values[i], message)) return FTC_ERROR;
    return FTC_OK;
}

/* ------------------------------------------------------------------ laws.py: shared formulas */
void ftc_sliding_variables(const double m[FTC_N_MEASUREMENTS], double theta_d,
                           double varpi[FTC_N_CHANNELS])
{
    const double e = m[FTC_THETA] - theta_d;
    varpi[0] = m[FTC_X_TIP_DOT] - m[FTC_ALPHA] + m[FTC_GAMMA_SLOPE];
    varpi[1] = m[FTC_ALPHA_DOT] + m[FTC_ALPHA_SLOPE];
    varpi[2] = e + m[FTC_THETA_DOT];
}

void ftc_model_based_terms(const double m[FTC_N_MEASUREMENTS], double theta_d,
                           const double varpi[FTC_N_CHANNELS], const FtcGains *gains,
                           const FtcDesign *design, double bracket[FTC_N_CHANNELS])
{
    const double e = m[FTC_THETA] - theta_d;
    const double theta_dot = m[FTC_THETA_DOT];
    bracket[0] = -design->K * (m[FTC_ALPHA] - m[FTC_GAMMA_SLOPE])
                 + design->M * (m[FTC_ALPHA_DOT] - m[FTC_GAMMA_SLOPE_DOT]) - gains->k * varpi[0];
    bracket[1] = -gains->k1 * varpi[1] + design->EI * m[FTC_ALPHA_SLOPE]
                 - design->J * m[FTC_ALPHA_SLOPE_DOT];
    bracket[2] = -gains->k2 * varpi[2] - gains->k3 * e - design->I_h * theta_dot
                 - gains->k4 * theta_dot;
}

double ftc_auxiliary_function(double bracket_i, double tanh_varpi_i, double Qhat_im,
                              double omega)
{
    return (bracket_i - tanh_varpi_i * Qhat_im) / omega;
}

void ftc_adaptive_law_rates(double qhat_i, double Qhat_im, double varpi_i, double tanh_varpi_i,
                            double bracket_i, double omega, double phi_i, double varphi_i,
                            double *dqhat_i, double *dQhat_im)
{
    const double f_i = ftc_auxiliary_function(bracket_i, tanh_varpi_i, Qhat_im, omega);
    *dqhat_i = -varpi_i * omega * f_i - phi_i * qhat_i;
    *dQhat_im = varpi_i * tanh_varpi_i - varphi_i * Qhat_im;
}

double ftc_sgn(double x)
{
    return (double)((x > 0.0) - (x < 0.0));
}

/* ------------------------------------------------------------------ derivatives.py */
size_t ftc_estimator_state_size(int order)
{
    return order > 0 ? (size_t)(1 + order * SAMPLE_STRIDE) : 0;
}

void ftc_estimator_reset(double *held, int order)
{
    size_t i;
    for (i = 0; i < ftc_estimator_state_size(order); ++i) held[i] = 0.0;
}

/* the time of held sample j (0: the oldest) and its values */
static double sample_time(const double *held, int j)
{
    return held[1 + j * SAMPLE_STRIDE];
}

static const double *sample_values(const double *held, int j)
{
    return held + 2 + j * SAMPLE_STRIDE;
}

static FtcStatus not_later(double t, double t_newest, char *message)
{
    char t_text[32], newest_text[32];
    return refuse(message, "t = %s is outside the allowed range: later than the newest held "
                  "sample time %s", python_repr(t, t_text),
                  python_repr(t_newest, newest_text));
}

FtcStatus ftc_estimator_estimate(const double *held, int order, double t,
                                 const double values[FTC_N_POSITIONS],
                                 double rates[FTC_N_POSITIONS], char *message)
{
    const int count = (int)held[0];
    double t_b, h2, inv_h, h1, h12, c_a, c_b, c_now;
    const double *v_b, *v_a;
    int i;
    if (count == 0) {
        for (i = 0; i < FTC_N_POSITIONS; ++i) rates[i] = 0.0;
        return FTC_OK;
    }
    t_b = sample_time(held, count - 1);
    h2 = t - t_b;
    if (!(h2 > 0.0)) return not_later(t, t_b, message);
    v_b = sample_values(held, count - 1);
    if (count == 1 || order == 1) {
        inv_h = 1.0 / h2;
        for (i = 0; i < FTC_N_POSITIONS; ++i) rates[i] = (values[i] - v_b[i]) * inv_h;
        return FTC_OK;
    }
    h1 = t_b - sample_time(held, 0);
    v_a = sample_values(held, 0);
    h12 = h1 + h2;
    c_a = h2 / (h1 * h12);
    c_b = -h12 / (h1 * h2);
    c_now = (h1 + 2.0 * h2) / (h2 * h12);
    for (i = 0; i < FTC_N_POSITIONS; ++i)
        rates[i] = c_a * v_a[i] + c_b * v_b[i] + c_now * values[i];
    return FTC_OK;
}

FtcStatus ftc_estimator_commit(double *held, int order, double t,
                               const double values[FTC_N_POSITIONS], char *message)
{
    const int count = (int)held[0];
    double *slot;
    if (count && !(t > sample_time(held, count - 1)))
        return not_later(t, sample_time(held, count - 1), message);
    if (count < order) {
        held[0] = (double)(count + 1);
        slot = held + 1 + count * SAMPLE_STRIDE;
    } else { /* shift: drop the oldest */
        memmove(held + 1, held + 1 + SAMPLE_STRIDE, (size_t)(order - 1) * SAMPLE_STRIDE * sizeof *held);
        slot = held + 1 + (order - 1) * SAMPLE_STRIDE;
    }
    slot[0] = t;
    memcpy(slot + 1, values, FTC_N_POSITIONS * sizeof *values);
    return FTC_OK;
}

/* derivatives.py _check_samples: the first `count` held samples have finite times, the newer
 * later, and finite values */
static FtcStatus check_samples(const double *s, int count, char *message)
{
    char name[80], value[32], previous[32];
    int j, k, position;
    for (j = 0; j < count; ++j) {
        position = 1 + j * SAMPLE_STRIDE;
        snprintf(name, sizeof name, "state[%d] (time of held sample %d)", position, j + 1);
        if (check_any_finite(name, s[position], message)) return FTC_ERROR;
        for (k = 0; k < FTC_N_POSITIONS; ++k) {
            snprintf(name, sizeof name, "state[%d] (held sample %d, value %d)",
                     position + 1 + k, j + 1, k + 1);
            if (check_any_finite(name, s[position + 1 + k], message)) return FTC_ERROR;
        }
        if (j && !(s[position] > s[position - SAMPLE_STRIDE]))
            return refuse(message, "state[%d] (time of held sample %d) = %s is outside the "
                          "allowed range: later than the time of held sample %d, %s", position,
                          j + 1, python_repr(s[position], value), j,
                          python_repr(s[position - SAMPLE_STRIDE], previous));
    }
    return FTC_OK;
}

FtcStatus ftc_estimator_check_state(const double *s, int order, char *message)
{
    static const char name[] = "state[0] (sample count)";
    char value[32];
    if (isnan(s[0])) return refuse(message, "%s = nan is not a number: must be a real number", name);
    if (!(s[0] == 0.0 || s[0] == 1.0 || s[0] == 2.0) || s[0] > order)
        return refuse(message, "%s = %s is outside the allowed range {0..%d}", name,
                      python_repr(s[0], value), order);
    return check_samples(s, (int)s[0], message);
}

/* ------------------------------------------------------------------ laws.py: the laws */
static FtcStatus check_derivative_mode(int derivative_mode, char *message)
{
    if (derivative_mode >= 0 && derivative_mode <= FTC_DERIVATIVE_MODE_MAX) return FTC_OK;
    return refuse(message, "derivative_mode = %d is outside the allowed range {0, 1, 2} (0: "
                  "measured rates, 1: first-order, 2: second-order backward differences)",
                  derivative_mode);
}

/* max(phi + varphi) of laws.py: the first of the largest */
static double largest_leakage(const FtcGains *gains)
{
    double largest = gains->phi[0];
    int i;
    for (i = 1; i < FTC_N_CHANNELS; ++i)
        if (gains->phi[i] > largest) largest = gains->phi[i];
    for (i = 0; i < FTC_N_CHANNELS; ++i)
        if (gains->varphi[i] > largest) largest = gains->varphi[i];
    return largest;
}

FtcStatus ftc_law_init(FtcLaw *law, FtcKind kind, const FtcGains *gains, const FtcDesign *design,
                       double theta_d, const double qhat_initial[FTC_N_CHANNELS],
                       const double Qhat_initial[FTC_N_CHANNELS], int derivative_mode,
                       char *message)
{
    int i;
    if (kind != FTC_ADAPTIVE && kind != FTC_BASELINE)
        return refuse(message, "kind = %d is outside the allowed range {0, 1} (0: adaptive, "
                      "1: baseline)", (int)kind);
    if (ftc_gains_validate(gains, message) || ftc_design_validate(design, message)
        || check_derivative_mode(derivative_mode, message)
        || check_any_finite("theta_d", theta_d, message))
        return FTC_ERROR;
    if (kind == FTC_ADAPTIVE
        && (check_triple("qhat_initial", qhat_initial, check_any_finite, message)
            || check_triple("Qhat_initial", Qhat_initial, check_any_finite, message)))
        return FTC_ERROR;
    memset(law, 0, sizeof *law);
    law->kind = kind;
    law->gains = *gains;
    law->design = *design;
    law->theta_d = theta_d;
    law->derivative_mode = derivative_mode;
    law->max_leakage = largest_leakage(gains);
    law->estimator_offset = kind == FTC_ADAPTIVE ? FTC_N_ADAPTIVE : 0;
    law->state_size = law->estimator_offset + ftc_estimator_state_size(derivative_mode);
    if (kind == FTC_ADAPTIVE)
        for (i = 0; i < FTC_N_CHANNELS; ++i) {
            law->state[i] = qhat_initial[i];
            law->state[FTC_N_CHANNELS + i] = Qhat_initial[i];
        }
    ftc_estimator_reset(law->state + law->estimator_offset, derivative_mode);
    return FTC_OK;
}

size_t ftc_law_size(void)
{
    return sizeof(FtcLaw);
}

FtcStatus ftc_effective_measurements(const FtcLaw *law, double t,
                                     const double measurements[FTC_N_MEASUREMENTS],
                                     double m[FTC_N_MEASUREMENTS],
                                     double positions[FTC_N_POSITIONS], char *message)
{
    double held_positions[FTC_N_POSITIONS], rates[FTC_N_POSITIONS];
    double *p = positions != NULL ? positions : held_positions;
    if (check_any_finite("t", t, message)
        || check_finite_vector(MEASUREMENT_NAMES, measurements, FTC_N_MEASUREMENTS,
                               "measurement", message))
        return FTC_ERROR;
    memcpy(m, measurements, FTC_N_MEASUREMENTS * sizeof *m);
    p[0] = m[FTC_THETA];
    p[1] = m[FTC_GAMMA];
    p[2] = m[FTC_GAMMA_SLOPE];
    p[3] = m[FTC_ALPHA];
    p[4] = m[FTC_ALPHA_SLOPE];
    if (law->derivative_mode == 0) return FTC_OK;
    if (ftc_estimator_estimate(law->state + law->estimator_offset, law->derivative_mode, t, p,
                               rates, message))
        return FTC_ERROR;
    m[FTC_THETA_DOT] = rates[0];
    m[FTC_GAMMA_DOT] = rates[1];
    m[FTC_GAMMA_SLOPE_DOT] = rates[2];
    m[FTC_ALPHA_DOT] = rates[3];
    m[FTC_ALPHA_SLOPE_DOT] = rates[4];
    m[FTC_X_TIP_DOT] = law->design.arm_length * rates[0] + rates[1];
    return FTC_OK;
}

/* _BoundaryLaw._evaluated without the cache: the positions, varpi and the brackets at t */
static FtcStatus terms(const FtcLaw *law, double t, const double measurements[FTC_N_MEASUREMENTS],
                       double positions[FTC_N_POSITIONS], double varpi[FTC_N_CHANNELS],
                       double bracket[FTC_N_CHANNELS], char *message)
{
    double m[FTC_N_MEASUREMENTS];
    if (ftc_effective_measurements(law, t, measurements, m, positions, message)) return FTC_ERROR;
    ftc_sliding_variables(m, law->theta_d, varpi);
    ftc_model_based_terms(m, law->theta_d, varpi, &law->gains, &law->design, bracket);
    return FTC_OK;
}

FtcStatus ftc_evaluate(const FtcLaw *law, double t, const double measurements[FTC_N_MEASUREMENTS],
                       double commands[FTC_N_CHANNELS], double varpi[FTC_N_CHANNELS],
                       char *message)
{
    double positions[FTC_N_POSITIONS], w[FTC_N_CHANNELS], bracket[FTC_N_CHANNELS];
    const double *qhat = law->state, *Qhat = law->state + FTC_N_CHANNELS;
    int i;
    if (terms(law, t, measurements, positions, w, bracket, message)) return FTC_ERROR;
    for (i = 0; i < FTC_N_CHANNELS; ++i) {
        if (commands != NULL)
            commands[i] = law->kind == FTC_ADAPTIVE
                              ? qhat[i] * ftc_auxiliary_function(bracket[i], tanh(w[i]), Qhat[i],
                                                                 law->design.omega)
                              : bracket[i] - ftc_sgn(w[i]) * law->gains.varrho[i];
        if (varpi != NULL) varpi[i] = w[i];
    }
    return FTC_OK;
}

/* _check_step: H finite and > 0 */
static FtcStatus check_step(double H, char *message)
{
    return check_positive("H", H, message);
}

FtcStatus ftc_substep_count(const FtcLaw *law, double H, long *substeps, char *message)
{
    char h_text[32], rate_text[32], needed[FTC_MESSAGE_SIZE / 2];
    double x;
    if (check_step(H, message)) return FTC_ERROR;
    if (law->kind != FTC_ADAPTIVE) {
        *substeps = 1;
        return FTC_OK;
    }
    x = H * law->max_leakage / FTC_RK4_MAX_LEAKAGE_STEP;
    if (x > FTC_MAX_SUBSTEPS) {
        if (isfinite(x))
            snprintf(needed, sizeof needed, "%.0f", ceil(x));
        else
            python_repr(x, needed);
        return refuse(message, "H = %s s is out of range: the adaptive law (largest rate "
                      "max(phi, varphi) = %s 1/s) needs %s RK4 sub-steps, more than the %d "
                      "allowed per step (MAX_SUBSTEPS); use a communication step <= %.6g s",
                      python_repr(H, h_text), python_repr(law->max_leakage, rate_text),
                      needed, FTC_MAX_SUBSTEPS,
                      FTC_MAX_SUBSTEPS * FTC_RK4_MAX_LEAKAGE_STEP / law->max_leakage);
    }
    *substeps = x > 1.0 ? (long)ceil(x) : 1;
    return FTC_OK;
}

/* AdaptiveFTCLaw.do_step's RK4 over n sub-steps of h, channel by channel */
static void integrate_adaptive(FtcLaw *law, double H, long n, const double varpi[FTC_N_CHANNELS],
                               const double bracket[FTC_N_CHANNELS])
{
    const double h = H / (double)n;
    const double half = 0.5 * h;
    const double sixth = h / 6.0;
    const double omega = law->design.omega;
    double dq1, dQ1, dq2, dQ2, dq3, dQ3, dq4, dQ4;
    long step;
    int i;
    for (i = 0; i < FTC_N_CHANNELS; ++i) {
        double q = law->state[i], Q = law->state[FTC_N_CHANNELS + i];
        const double w = varpi[i], b = bracket[i];
        const double ph = law->gains.phi[i], vph = law->gains.varphi[i];
        const double th = tanh(w);
        for (step = 0; step < n; ++step) {
            ftc_adaptive_law_rates(q, Q, w, th, b, omega, ph, vph, &dq1, &dQ1);
            ftc_adaptive_law_rates(q + half * dq1, Q + half * dQ1, w, th, b, omega, ph, vph,
                                   &dq2, &dQ2);
            ftc_adaptive_law_rates(q + half * dq2, Q + half * dQ2, w, th, b, omega, ph, vph,
                                   &dq3, &dQ3);
            ftc_adaptive_law_rates(q + h * dq3, Q + h * dQ3, w, th, b, omega, ph, vph, &dq4,
                                   &dQ4);
            q += sixth * (dq1 + 2.0 * dq2 + 2.0 * dq3 + dq4);
            Q += sixth * (dQ1 + 2.0 * dQ2 + 2.0 * dQ3 + dQ4);
        }
        law->state[i] = q;
        law->state[FTC_N_CHANNELS + i] = Q;
    }
}

FtcStatus ftc_do_step(FtcLaw *law, double t, double H,
                      const double measurements[FTC_N_MEASUREMENTS], char *message)
{
    double positions[FTC_N_POSITIONS], varpi[FTC_N_CHANNELS], bracket[FTC_N_CHANNELS];
    long n;
    /* everything checked before anything changes: a refused step leaves no trace */
    if (ftc_substep_count(law, H, &n, message)
        || terms(law, t, measurements, positions, varpi, bracket, message))
        return FTC_ERROR;
    if (law->kind == FTC_ADAPTIVE) integrate_adaptive(law, H, n, varpi, bracket);
    if (law->derivative_mode == 0) return FTC_OK;
    /* estimate() accepted t, so the commit cannot refuse it */
    return ftc_estimator_commit(law->state + law->estimator_offset, law->derivative_mode, t,
                                positions, message);
}

size_t ftc_state_size(const FtcLaw *law)
{
    return law->state_size;
}

void ftc_get_state(const FtcLaw *law, double *s)
{
    memcpy(s, law->state, law->state_size * sizeof *s);
}

FtcStatus ftc_set_state(FtcLaw *law, const double *s, size_t size, char *message)
{
    double *held = law->state + law->estimator_offset;
    if (size != law->state_size)
        return refuse(message, "state: expected %lu floats for derivative_mode %d; got %lu",
                      (unsigned long)law->state_size, law->derivative_mode, (unsigned long)size);
    if (law->kind == FTC_ADAPTIVE
        && check_finite_vector(ADAPTIVE_STATE_NAMES, s, FTC_N_ADAPTIVE, "state", message))
        return FTC_ERROR;
    if (law->derivative_mode != 0
        && ftc_estimator_check_state(s + law->estimator_offset, law->derivative_mode, message))
        return FTC_ERROR;
    memcpy(law->state, s, size * sizeof *s);
    if (law->derivative_mode != 0) held[0] = (double)(int)held[0]; /* the count, -0.0 as 0 */
    return FTC_OK;
}

void ftc_estimates(const FtcLaw *law, double qhat[FTC_N_CHANNELS], double Qhat[FTC_N_CHANNELS])
{
    int i;
    for (i = 0; i < FTC_N_CHANNELS; ++i) {
        qhat[i] = law->kind == FTC_ADAPTIVE ? law->state[i] : 0.0;
        Qhat[i] = law->kind == FTC_ADAPTIVE ? law->state[FTC_N_CHANNELS + i] : 0.0;
    }
}

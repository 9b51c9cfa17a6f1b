/*
 * The baseline boundary control of eqs 67-69 (fmus/controller/laws.py, BaselineLaw in
 * derivative mode 0) with the interface of a foreign export (its names, its 9 measurements, its
 * defaults that are not the paper's): the law of the test FMUs ForeignBaseline.c (FMI 2.0) and
 * fmi3_baseline/Fmi3Baseline.c (FMI 3.0). The arithmetic is the same sequence of IEEE
 * operations as laws.sliding_variables / laws.model_based_terms / BaselineLaw.evaluate, so the
 * commands are bit-identical to the project's BaselineController (compiled with
 * -ffp-contract=off). The value references are tests/system/test_replace_foreign.py's VARIABLES table,
 * in order; the including file defines N_VARIABLES (>= BASELINE_VARIABLES).
 */

#include <math.h>

enum {
    /* parameters */
    KP, KP1, KP2, KP3, KP4, VARRHO1, VARRHO2, VARRHO3, THETA_REF,
    K_DESIGN, M_DESIGN, EI_DESIGN, J_DESIGN, IH_DESIGN,
    /* inputs */
    Y_MEAS, THETA_DOT, GAMMA_SLOPE, GAMMA_SLOPE_DOT, ALPHA, ALPHA_DOT, ALPHA_SLOPE,
    ALPHA_SLOPE_DOT, X_TIP_DOT,
    /* outputs */
    U1, U2, U3,
    BASELINE_VARIABLES
};
#define FIRST_OUTPUT U1

/* the FMU's own defaults (the start values of its model description) */
static const double DEFAULTS[FIRST_OUTPUT] = {
    20.0, 40.0, 100.0, 200.0, 2.0, 0.25, 0.25, 0.5, 1.0,
    2.0, 2.0, 10.0, 0.1, 1.0,
    0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
};

static double sgn(double x) { return (double)((x > 0.0) - (x < 0.0)); }

/* u_i = b_i - sgn(varpi_i) varrho_i, b_i and varpi_i as in fmus/controller/laws.py */
static void commands(double *v)
{
    double e = v[Y_MEAS] - v[THETA_REF];
    double varpi1 = v[X_TIP_DOT] - v[ALPHA] + v[GAMMA_SLOPE];
    double varpi2 = v[ALPHA_DOT] + v[ALPHA_SLOPE];
    double varpi3 = e + v[THETA_DOT];
    double b1 = -v[K_DESIGN] * (v[ALPHA] - v[GAMMA_SLOPE])
                + v[M_DESIGN] * (v[ALPHA_DOT] - v[GAMMA_SLOPE_DOT]) - v[KP] * varpi1;
    double b2 = -v[KP1] * varpi2 + v[EI_DESIGN] * v[ALPHA_SLOPE] - v[J_DESIGN] * v[ALPHA_SLOPE_DOT];
    double b3 = -v[KP2] * varpi3 - v[KP3] * e - v[IH_DESIGN] * v[THETA_DOT] - v[KP4] * v[THETA_DOT];
    v[U1] = b1 - sgn(varpi1) * v[VARRHO1];
    v[U2] = b2 - sgn(varpi2) * v[VARRHO2];
    v[U3] = b3 - sgn(varpi3) * v[VARRHO3];
}


/*
 * PIController: u = Kp (r - y) + Ki I, I' = r - y, a small FMI 2.0 co-simulation block of another
 * "tool": parameters Kp [N/m], Ki [N/(m.s)], r [m] (the set point), the input measurement y [m],
 * the output force u [N] (direct feedthrough of y). Each doStep of h seconds adds (r - y) h to
 * the integral I (y held over the step). Value references: the enum below (PIController.xml).
 */

enum { KP, KI, R, Y, U, N_VARIABLES };
#define FIRST_OUTPUT U
#define N_STATES 1

static const double DEFAULTS[FIRST_OUTPUT] = {10.0, 8.0, 0.5, 0.0};

static void model_initialize(double *v, double *s) { (void)v; s[0] = 0.0; }

static void model_outputs(double *v, const double *s) { v[U] = v[KP] * (v[R] - v[Y]) + v[KI] * s[0]; }

static void model_step(const double *v, double *s, double h) { s[0] += (v[R] - v[Y]) * h; }

#include "../fmi2_common.h"

/*
 * MassSpringDamper: m x'' + c x' + k x = F, a small FMI 2.0 co-simulation block of another
 * "tool" (not the project's arm): parameters m [kg], c [N.s/m], k [N/m], x0 [m], v0 [m/s], the
 * input force F [N] (held over a step), the outputs position x [m] and velocity v [m/s]. Each
 * doStep of h seconds integrates with classical RK4 in ceil(h / 1 ms) equal substeps.
 * Value references: the enum below (MassSpringDamper.xml).
 */

#include <math.h>

enum { M, C, K, X0, V0, F, X, V, N_VARIABLES };
#define FIRST_OUTPUT X
#define N_STATES 2

static const double DEFAULTS[FIRST_OUTPUT] = {1.0, 0.5, 4.0, 0.0, 0.0, 0.0};

static void model_initialize(double *v, double *s) { s[0] = v[X0]; s[1] = v[V0]; }

static void model_outputs(double *v, const double *s) { v[X] = s[0]; v[V] = s[1]; }

static double acceleration(const double *v, double x, double xdot)
{
    return (v[F] - v[C] * xdot - v[K] * x) / v[M];
}

static void model_step(const double *v, double *s, double h)
{
    int n = (int)ceil(h / 1e-3 - 1e-9), i;
    double dt;
    if (n < 1) n = 1;
    dt = h / n;
    for (i = 0; i < n; ++i) {
        double x = s[0], u = s[1];
        double k1x = u, k1u = acceleration(v, x, u);
        double k2x = u + 0.5 * dt * k1u, k2u = acceleration(v, x + 0.5 * dt * k1x, k2x);
        double k3x = u + 0.5 * dt * k2u, k3u = acceleration(v, x + 0.5 * dt * k2x, k3x);
        double k4x = u + dt * k3u, k4u = acceleration(v, x + dt * k3x, k4x);
        s[0] = x + dt / 6.0 * (k1x + 2.0 * k2x + 2.0 * k3x + k4x);
        s[1] = u + dt / 6.0 * (k1u + 2.0 * k2u + 2.0 * k3u + k4u);
    }
}

#include "../fmi2_common.h"

/*
 * arm_core.c: the flexible Timoshenko arm in plain C99 (the API and its units: arm_core.h).
 *
 * Each function is the Python core's (fmus/plant) with the same IEEE operations in the same
 * order, so every result is bit-identical: the Python uses no BLAS, only elementwise numpy,
 * scalar arithmetic, numpy's pairwise sum (np.add.reduce of a contiguous 1-D array: numpy_sum
 * here) and axis-0 reduces of gathered products (the terms of a row one after another, from
 * 0: band_row). So: the masses, the Gershgorin bound and the force tables (the Python COO
 * assembly's summation order is kept), the banded force, the Verlet kicks and drifts, the
 * measurements, the energies and the blow-up detector's balance.
 */
#include "arm_core.h"
#include "python_repr.h"

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define ARM_PI 3.141592653589793 /* math.pi */

/* a banded matrix as gather tables (discretisation.py: gather.GatherTable): row i
 * (0..rows-1) is the sum of coefficients[k*rows + i] * x[columns[k*rows + i]], k = 0..width-1
 * in order, from 0 */
typedef struct {
    size_t width, rows;
    int *columns;
    double *coefficients;
} Band;

/* the terms of the force, strain and measurement rows (BAND_WIDTH, STRAIN_WIDTH,
 * MEASUREMENT_WIDTH in discretisation.py) */
#define BAND_WIDTH 7
#define STRAIN_WIDTH 5
#define MEASUREMENT_WIDTH 4

struct ArmModel {
    ArmParameters params;
    int n;                 /* N, cells */
    long min_substeps;     /* the fewest substeps per arm_advance */
    size_t n_dof;          /* 2N+1 */
    double length, h, inv_h; /* s [m], h = s/N [m], 1/h [1/m] */
    double inv_I_h, inv_m_xN, inv_m_aN; /* inverse masses of theta, x_N, alpha_N */
    double omega2_bound;   /* Gershgorin bound of the largest squared natural frequency [1/s^2] */
    double stable_step;    /* [s] */
    /* one block of doubles (block_size) and one of columns (columns_size), the arrays below
     * point into them */
    double *block;
    size_t block_size;
    int *columns;
    size_t columns_size;
    double *nodes;         /* N+1 [m] */
    double *mass;          /* n_dof */
    double *inv_mass;      /* n_dof */
    double *y;             /* state [q, v], 2 n_dof */
    double *acc;           /* the internal acceleration at q, n_dof (cache) */
    double *hub_row;       /* row 0 of M^-1 (-K_stiff), n_dof [1/s^2] */
    Band band;             /* rows 1..2N of M^-1 (-K_stiff) */
    Band strains;          /* B: B q = [sqrt(h EI) kappa_c, sqrt(h K) sigma_c], V = |B q|^2 / 2 */
    Band energy;           /* z = [sqrt(m_i) v_i, B q] of y, E = |z|^2 / 2 */
    Band measured;         /* the measurements of y */
    double *work;          /* scratch: the terms of a sum before they are summed (energy.rows) */
    /* the boundary velocities after the last kick and the blow-up detector's energy balance
     * (reset by arm_refresh), indexed by StepperScalar */
    double stepper[ARM_STEPPER_SCALARS];
};

typedef enum {
    THETA_DOT, X_TIP_DOT, ALPHA_TIP_DOT, /* v[0], v[N], v[2N] after the last kick */
    ENERGY_REFERENCE, WORK, WORK_MOVED,  /* E0, W, sum |dW| [J] */
    UNCHECKED_SUBSTEPS                   /* substeps since the last balance check */
} StepperScalar;

/* ------------------------------------------------------------------ messages */
static ArmStatus say(ArmStatus status, char *message, size_t message_size, const char *format, ...)
{
    va_list args;
    if (message == NULL || message_size == 0) return status;
    va_start(args, format);
    vsnprintf(message, message_size, format, args);
    va_end(args);
    return status;
}

/* fmus/_checks.finite: x finite, else ARM_INVALID in its words */
static ArmStatus check_finite(const char *name, double x, const char *allowed, char *message,
                              size_t message_size)
{
    char text[40];
    if (isnan(x))
        return say(ARM_INVALID, message, message_size, "%s = nan is not a number: must be %s",
                   name, allowed);
    if (!isfinite(x))
        return say(ARM_INVALID, message, message_size, "%s = %s is out of range: must be %s",
                   name, python_repr(x, text), allowed);
    return ARM_OK;
}

/* fmus/_checks.positive: x finite and > 0; about ends the allowed text */
static ArmStatus check_positive(const char *name, double x, const char *about, char *message,
                                size_t message_size)
{
    char allowed[200], text[40];
    ArmStatus status;
    snprintf(allowed, sizeof allowed, "finite and > 0%s", about);
    status = check_finite(name, x, allowed, message, message_size);
    if (status != ARM_OK) return status;
    if (!(x > 0.0))
        return say(ARM_INVALID, message, message_size, "%s = %s is out of range: must be > 0%s",
                   name, python_repr(x, text), about);
    return ARM_OK;
}

/* ------------------------------------------------------------------ parameters.py */
/* PARAMETER_TABLE: name, unit, description of each ArmParameters field (in field order) */
static const struct {
    const char *name, *unit, *description;
    size_t offset;
} PARAMETER_TABLE[] = {
    {"EI", "N.m2", "bending stiffness EI", offsetof(ArmParameters, EI)},
    {"arm_length", "m", "arm length s", offsetof(ArmParameters, arm_length)},
    {"I_rho", "kg.m", "rotary inertia per unit length I_rho", offsetof(ArmParameters, I_rho)},
    {"J", "kg.m2", "tip payload rotary inertia J", offsetof(ArmParameters, J)},
    {"M", "kg", "tip payload mass M", offsetof(ArmParameters, M)},
    {"rho", "kg/m", "mass per unit length rho", offsetof(ArmParameters, rho)},
    {"K", "N", "shear stiffness K = c*B*R", offsetof(ArmParameters, K)},
    {"I_h", "kg.m2", "hub inertia I_h", offsetof(ArmParameters, I_h)},
};
#define N_PARAMETERS (sizeof PARAMETER_TABLE / sizeof PARAMETER_TABLE[0])

static const struct {
    const char *name;
    size_t offset;
} INITIAL_TABLE[] = {
    {"theta_initial", offsetof(ArmInitialState, theta_initial)},
    {"theta_dot_initial", offsetof(ArmInitialState, theta_dot_initial)},
    {"gamma_tip_initial", offsetof(ArmInitialState, gamma_tip_initial)},
    {"alpha_tip_initial", offsetof(ArmInitialState, alpha_tip_initial)},
};
#define N_INITIAL (sizeof INITIAL_TABLE / sizeof INITIAL_TABLE[0])

ArmParameters arm_paper_parameters(void)
{
    ArmParameters p;
    p.EI = 10.0;
    p.arm_length = 1.0;
    p.I_rho = 1.0;
    p.J = 0.1;
    p.M = 2.0;
    p.rho = 1.0;
    p.K = 2.0;
    p.I_h = 1.0;
    return p;
}

ArmInitialState arm_paper_initial_state(void)
{
    ArmInitialState s;
    s.theta_initial = ARM_PI / 3 + 0.1;
    s.theta_dot_initial = 0.0;
    s.gamma_tip_initial = 0.5;
    s.alpha_tip_initial = 0.5;
    return s;
}

void arm_paper_disturbances(double t, double d[3])
{
    double c3 = cos(3.0 * ARM_PI * t);
    double d12 = 0.25 * (sin(10.0 * ARM_PI * t) + c3);
    d[0] = d12;
    d[1] = d12;
    d[2] = c3;
}

void arm_held_forces(void *held_forces, double t, double out[3])
{
    const ArmHeldForces *forces = (const ArmHeldForces *)held_forces;
    double d[3];
    int i;
    if (!forces->paper_disturbances) {
        for (i = 0; i < 3; ++i) out[i] = forces->held[i];
        return;
    }
    arm_paper_disturbances(t, d);
    for (i = 0; i < 3; ++i) out[i] = forces->held[i] + d[i];
}

ArmStatus arm_validate_parameters(const ArmParameters *params, char *message, size_t message_size)
{
    size_t i;
    for (i = 0; i < N_PARAMETERS; ++i) {
        char about[160];
        double value = *(const double *)((const char *)params + PARAMETER_TABLE[i].offset);
        ArmStatus status;
        snprintf(about, sizeof about, " (%s [%s])", PARAMETER_TABLE[i].description,
                 PARAMETER_TABLE[i].unit);
        status = check_positive(PARAMETER_TABLE[i].name, value, about, message, message_size);
        if (status != ARM_OK) return status;
    }
    return ARM_OK;
}

ArmStatus arm_validate_initial_state(const ArmInitialState *initial, char *message,
                                     size_t message_size)
{
    size_t i;
    for (i = 0; i < N_INITIAL; ++i) {
        double value = *(const double *)((const char *)initial + INITIAL_TABLE[i].offset);
        ArmStatus status = check_finite(INITIAL_TABLE[i].name, value, "a finite number", message,
                                        message_size);
        if (status != ARM_OK) return status;
    }
    return ARM_OK;
}

ArmStatus arm_validate_cells(long n_cells, char *message, size_t message_size)
{
    if (n_cells < 2 || n_cells > ARM_MAX_CELLS)
        return say(ARM_INVALID, message, message_size,
                   "n_cells = %ld is out of range: must be an integer in [2, %d] (number of "
                   "cells of the spatial grid)", n_cells, ARM_MAX_CELLS);
    return ARM_OK;
}

/* stepper.py validate_min_substeps */
ArmStatus arm_validate_min_substeps(long min_substeps, char *message, size_t message_size)
{
    if (min_substeps < 1 || min_substeps > ARM_MAX_SUBSTEPS)
        return say(ARM_INVALID, message, message_size,
                   "min_substeps = %ld is out of range: must be an integer in [1, %d] (fewest "
                   "Verlet substeps per communication step)", min_substeps, ARM_MAX_SUBSTEPS);
    return ARM_OK;
}

/* ------------------------------------------------------------------ discretisation.py */
/* numpy's pairwise summation of a[0..n-1] (8 accumulators per block of up to 128, halves
 * beyond) */
static double pairwise_sum(const double *a, size_t n)
{
    if (n < 8) {
        double sum = 0.0;
        size_t i;
        for (i = 0; i < n; ++i) sum += a[i];
        return sum;
    }
    if (n <= 128) {
        double r[8], sum;
        size_t i, j;
        for (j = 0; j < 8; ++j) r[j] = a[j];
        for (i = 8; i < n - n % 8; i += 8)
            for (j = 0; j < 8; ++j) r[j] += a[i + j];
        sum = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]));
        for (; i < n; ++i) sum += a[i];
        return sum;
    }
    {
        size_t half = n / 2;
        half -= half % 8;
        return pairwise_sum(a, half) + pairwise_sum(a + half, n - half);
    }
}

/* np.add.reduce of a[0..n-1] as a contiguous 1-D float64 array: 0 + their pairwise sum */
static double numpy_sum(const double *a, size_t n)
{
    return 0.0 + pairwise_sum(a, n);
}

/* row i of a band at x: its terms in order, from 0 (the Python's axis-0 reduce) */
static double band_row(const Band *band, const double *x, size_t i)
{
    double sum = 0.0;
    size_t k;
    for (k = 0; k < band->width; ++k)
        sum += band->coefficients[k * band->rows + i] * x[band->columns[k * band->rows + i]];
    return sum;
}

/* every row of a band at x into out[0..rows-1] (band_row of each) */
static void band_rows(const Band *band, const double *x, double *out)
{
    size_t i;
    for (i = 0; i < band->rows; ++i) out[i] = band_row(band, x, i);
}

/* 0.5 * numpy's sum of the squares of a band's rows at x (an energy |B x|^2 / 2) */
static double half_sum_of_squares(const ArmModel *m, const Band *band, const double *x)
{
    size_t i;
    band_rows(band, x, m->work);
    for (i = 0; i < band->rows; ++i) m->work[i] *= m->work[i];
    return 0.5 * numpy_sum(m->work, band->rows);
}

/* the force band's rows at q into out (band_rows of m->band): the rows of nodes 1 and N by
 * the table; the others, whose seven terms are theta, x_{j-1}, x_j, x_{j+1}, alpha_{j-1},
 * alpha_j, alpha_{j+1} in that order (band_column), read directly: the same operations
 * without the gather of their columns */
static void force_rows(const ArmModel *m, const double *q, double *out)
{
    const Band *band = &m->band;
    const size_t n = (size_t)m->n, rows = band->rows;
    const double *c = band->coefficients;
    size_t half, j;
    for (half = 0; half < 2; ++half) {
        const size_t base = half * n; /* row base + j - 1 is node j's */
        out[base] = band_row(band, q, base);
        out[base + n - 1] = band_row(band, q, base + n - 1);
        for (j = 2; j < n; ++j) {
            const size_t r = base + j - 1;
            double sum = 0.0;
            sum += c[r] * q[0];
            sum += c[rows + r] * q[j - 1];
            sum += c[2 * rows + r] * q[j];
            sum += c[3 * rows + r] * q[j + 1];
            sum += c[4 * rows + r] * q[n + j - 1];
            sum += c[5 * rows + r] * q[n + j];
            sum += c[6 * rows + r] * q[n + j + 1];
            out[r] = sum;
        }
    }
}

/* gamma_j = p_j*(-theta) + x_j at node j (0 at the clamp), as numpy computes it */
static double nodal_gamma(const ArmModel *m, const double *q, int j)
{
    return j == 0 ? 0.0 : m->nodes[j] * -q[0] + q[j];
}

/* sigma_c = (gamma_c - gamma_{c-1})/h - (alpha_c + alpha_{c-1})/2 and kappa_c = (alpha_c -
 * alpha_{c-1})/h of cell c from its end values, with numpy's rounding steps (times 1/h, times
 * 0.5); cell N+1 (padding of the stencil) has none: both 0 */
static void cell_strains(const ArmModel *m, const double *q, int c, double *sigma, double *kappa)
{
    const int n = m->n;
    double gamma_c, gamma_prev, alpha_c, alpha_prev;
    if (c > n) {
        *sigma = *kappa = 0.0;
        return;
    }
    gamma_c = nodal_gamma(m, q, c);
    gamma_prev = nodal_gamma(m, q, c - 1);
    alpha_c = q[n + c];
    alpha_prev = c > 1 ? q[n + c - 1] : 0.0;
    *sigma = (gamma_c - gamma_prev) * m->inv_h - (alpha_c + alpha_prev) * 0.5;
    *kappa = (alpha_c - alpha_prev) * m->inv_h;
}

/* accel_stencil (n_dof > ARM_BAND_MAX_DOF): -dV/dx_j = K (sigma_{j+1} - sigma_j), -dV/dalpha_j =
 * EI (kappa_{j+1} - kappa_j) + h K/2 (sigma_j + sigma_{j+1}), -dV/dtheta = K (gamma_N -
 * trapz(alpha)) (eq. 6), times M^-1 */
static void accel_stencil(const ArmModel *m, const double *q, double *out)
{
    const int n = m->n;
    const double K = m->params.K, EI = m->params.EI, h = m->h;
    const double half_hK = 0.5 * h * K;
    double sigma, kappa, sigma_next, kappa_next, trapezoid;
    size_t i;
    int j;
    cell_strains(m, q, 1, &sigma, &kappa);
    for (j = 1; j <= n; ++j) {
        cell_strains(m, q, j + 1, &sigma_next, &kappa_next);
        out[j] = (sigma_next - sigma) * K;
        out[n + j] = (sigma_next + sigma) * half_hK + (kappa_next - kappa) * EI;
        sigma = sigma_next;
        kappa = kappa_next;
    }
    trapezoid = numpy_sum(q + n + 1, (size_t)(n - 1)) + 0.5 * q[2 * n];
    out[0] = K * (nodal_gamma(m, q, n) - h * trapezoid);
    for (i = 0; i < m->n_dof; ++i) out[i] *= m->inv_mass[i];
}

/* accel_banded (n_dof <= ARM_BAND_MAX_DOF): out = M^-1 (-K_stiff q), row 0 numpy's sum of the
 * hub row's products, rows 1..2N the force band's */
static void accel_banded(const ArmModel *m, const double *q, double *out)
{
    size_t i;
    for (i = 0; i < m->n_dof; ++i) m->work[i] = m->hub_row[i] * q[i];
    out[0] = numpy_sum(m->work, m->n_dof);
    force_rows(m, q, out + 1);
}

void arm_accel(const ArmModel *m, const double *q, double *out)
{
    if (m->n_dof <= ARM_BAND_MAX_DOF)
        accel_banded(m, q, out);
    else
        accel_stencil(m, q, out);
}

/* the coefficient of dof d in the shear strain sigma_c (1 if d is in the cell, else 0):
 * sigma_c = (x_c - x_{c-1})/h - theta*(p_c - p_{c-1})/h - (a_c + a_{c-1})/2 */
static int shear_coefficient(const ArmModel *m, size_t d, int c, double *coefficient)
{
    const size_t n = (size_t)m->n, cell = (size_t)c;
    if (d == 0) *coefficient = -1.0;
    else if (d == cell) *coefficient = 1.0 / m->h;
    else if (d == n + cell) *coefficient = -0.5;
    else if (c > 1 && d == cell - 1) *coefficient = -1.0 / m->h;
    else if (c > 1 && d == n + cell - 1) *coefficient = -0.5;
    else return 0;
    return 1;
}

/* the coefficient of dof d in the curvature kappa_c = (a_c - a_{c-1})/h */
static int bending_coefficient(const ArmModel *m, size_t d, int c, double *coefficient)
{
    const size_t n = (size_t)m->n, cell = (size_t)c;
    if (d == n + cell) *coefficient = 1.0 / m->h;
    else if (c > 1 && d == n + cell - 1) *coefficient = -1.0 / m->h;
    else return 0;
    return 1;
}

/* the cells c (first..last) whose strains involve dof d */
static void cells_of(const ArmModel *m, size_t d, int *first, int *last)
{
    int j = d == 0 ? 0 : (d <= (size_t)m->n ? (int)d : (int)d - m->n);
    *first = d == 0 ? 1 : j;
    *last = d == 0 ? m->n : (j < m->n ? j + 1 : m->n);
}

/* the stiffness entry K_stiff[r][col] = sum_c h (K s_c[r] s_c[col] + EI b_c[r] b_c[col]),
 * summed as the Python assembly does (cells in order, shear before bending, from 0) */
static double stiffness_entry(const ArmModel *m, size_t r, size_t col)
{
    const double hK = m->h * m->params.K, hEI = m->h * m->params.EI;
    int first_r, last_r, first_col, last_col, c;
    double sum = 0.0, a, b;
    cells_of(m, r, &first_r, &last_r);
    cells_of(m, col, &first_col, &last_col);
    for (c = first_r > first_col ? first_r : first_col; c <= last_r && c <= last_col; ++c) {
        if (shear_coefficient(m, r, c, &a) && shear_coefficient(m, col, c, &b)) sum += hK * (a * b);
        if (bending_coefficient(m, r, c, &a) && bending_coefficient(m, col, c, &b)) sum += hEI * (a * b);
    }
    return sum;
}

/* sum over the columns of row r of |K_stiff[r][col]| / sqrt(m_col), in column order (the
 * Python np.add.at over the sorted COO triplets); the columns with no common cell add 0 */
static double gershgorin_row_sum(const ArmModel *m, size_t r, const double *inv_sqrt_mass)
{
    const size_t n = (size_t)m->n;
    double sum = 0.0;
    size_t col, base, k, j;
    if (r == 0) {
        for (col = 0; col < m->n_dof; ++col)
            sum += fabs(stiffness_entry(m, r, col)) * inv_sqrt_mass[col];
        return sum;
    }
    j = r <= n ? r : r - n;
    sum += fabs(stiffness_entry(m, r, 0)) * inv_sqrt_mass[0];
    for (base = 0; base <= n; base += n)      /* the x columns, then the alpha columns */
        for (k = j - 1; k <= j + 1; ++k) {
            if (k < 1 || k > n) continue;
            col = base + k;
            sum += fabs(stiffness_entry(m, r, col)) * inv_sqrt_mass[col];
        }
    return sum;
}

/* Gershgorin bound of the largest eigenvalue of M^-1/2 K_stiff M^-1/2 [1/s^2] */
static double omega2_bound(const ArmModel *m, double *inv_sqrt_mass)
{
    double bound = 0.0;
    size_t i;
    for (i = 0; i < m->n_dof; ++i) inv_sqrt_mass[i] = 1.0 / sqrt(m->mass[i]);
    for (i = 0; i < m->n_dof; ++i) {
        double row = gershgorin_row_sum(m, i, inv_sqrt_mass) * inv_sqrt_mass[i];
        if (row > bound || i == 0) bound = row;
    }
    return bound;
}

/* column col of the force band's row i (1..2N) as term k, if that node is on the grid: theta,
 * x_{j-1}, x_j, x_{j+1}, alpha_{j-1}, alpha_j, alpha_{j+1} (j = i or i - N) */
static int band_column(const ArmModel *m, size_t i, int k, size_t *col)
{
    const size_t n = (size_t)m->n, j = i <= n ? i : i - n;
    const int side = k == 0 ? 0 : (k - 1) % 3 - 1;   /* -1, 0, +1: node j-1, j, j+1 */
    if ((side < 0 && j == 1) || (side > 0 && j == n)) return 0;
    *col = k == 0 ? 0 : (k <= 3 ? 0 : n) + j + (size_t)(side + 1) - 1;
    return 1;
}

/* the hub row and the force band (_band_tables): -K_stiff / m_row, a term off the grid 0 on
 * column i */
static void force_tables(ArmModel *m)
{
    Band *band = &m->band;
    size_t i, col;
    int k;
    for (col = 0; col < m->n_dof; ++col)
        m->hub_row[col] = -stiffness_entry(m, 0, col) * m->inv_mass[0];
    for (i = 1; i < m->n_dof; ++i)
        for (k = 0; k < BAND_WIDTH; ++k) {
            size_t at = (size_t)k * band->rows + i - 1;
            int on_grid = band_column(m, i, k, &col);
            band->columns[at] = (int)(on_grid ? col : i);
            band->coefficients[at] = on_grid ? -stiffness_entry(m, i, col) * m->inv_mass[i] : 0.0;
        }
}

/* term k of row r of a band: column col, coefficient c */
static void band_term(Band *band, size_t r, int k, size_t col, double c)
{
    band->columns[(size_t)k * band->rows + r] = (int)col;
    band->coefficients[(size_t)k * band->rows + r] = c;
}

/* every term of a band 0 on column 0 */
static void clear_band(Band *band)
{
    size_t i;
    int k;
    for (k = 0; k < (int)band->width; ++k)
        for (i = 0; i < band->rows; ++i) band_term(band, i, k, 0, 0.0);
}

/* the strain rows (_strain_table) from row first of band on: kappa_c over alpha_{c-1},
 * alpha_c; sigma_c over theta, x_{c-1}, x_c, alpha_{c-1}, alpha_c (the terms off the grid
 * stay 0 on column 0) */
static void strain_rows(const ArmModel *m, Band *band, size_t first)
{
    const size_t n = (size_t)m->n;
    const double inv_h = m->inv_h;
    const double bending = sqrt(m->h * m->params.EI), shear = sqrt(m->h * m->params.K);
    size_t c;
    for (c = 1; c <= n; ++c) {
        const size_t kappa = first + c - 1, sigma = first + n + c - 1;
        if (c > 1) {
            band_term(band, kappa, 0, n + c - 1, bending * -inv_h);
            band_term(band, sigma, 1, c - 1, shear * -inv_h);
            band_term(band, sigma, 3, n + c - 1, shear * -0.5);
        }
        band_term(band, kappa, 1, n + c, bending * inv_h);
        band_term(band, sigma, 0, 0, -shear);
        band_term(band, sigma, 2, c, shear * inv_h);
        band_term(band, sigma, 4, n + c, shear * -0.5);
    }
}

/* the strain band, and the energy band: the kinetic rows sqrt(m_i) on v_i, then the strains */
static void energy_tables(ArmModel *m)
{
    size_t i;
    clear_band(&m->strains);
    strain_rows(m, &m->strains, 0);
    clear_band(&m->energy);
    for (i = 0; i < m->n_dof; ++i) band_term(&m->energy, i, 0, m->n_dof + i, sqrt(m->mass[i]));
    strain_rows(m, &m->energy, m->n_dof);
}

/* the rows of the tip slope (3 w_N - 4 w_{N-1} + w_{N-2})/(2h) of w_N = y[last] into row r:
 * w_{N-2}/(2h), -4 w_{N-1}/(2h), 3 w_N/(2h) (at N = 2 w_0 is the clamp's 0: coefficient 0
 * on y[rate]) */
static void slope_terms(ArmModel *m, size_t r, size_t rate, size_t last)
{
    const double two_h = 2.0 * m->h;
    const int n = m->n;
    band_term(&m->measured, r, 0, rate + (n > 2 ? last - 2 : 0), n > 2 ? 1.0 / two_h : 0.0);
    band_term(&m->measured, r, 1, rate + last - 1, -4.0 / two_h);
    band_term(&m->measured, r, 2, rate + last, 3.0 / two_h);
}

/* the measurement band (_measurement_table), on y = [q, v]: theta, gamma(s) = x_N - s theta,
 * gamma'(s) = x-slope - theta, alpha(s), alpha'(s), interleaved with their rates, x_t(s) */
static void measurement_table(ArmModel *m)
{
    const size_t n = (size_t)m->n, nd = m->n_dof;
    Band *band = &m->measured;
    size_t rate, r;
    clear_band(band);
    for (rate = 0, r = 0; rate <= nd; rate += nd, ++r) {
        band_term(band, r, 0, rate, 1.0);                        /* theta, theta_dot */
        band_term(band, r + 2, 0, rate + n, 1.0);                /* gamma(s), gamma_t(s) */
        band_term(band, r + 2, 1, rate, -m->length);
        slope_terms(m, r + 4, rate, n);                          /* gamma'(s), gamma_t'(s) */
        band_term(band, r + 4, 3, rate, -1.0);
        band_term(band, r + 6, 0, rate + 2 * n, 1.0);            /* alpha(s), alpha_t(s) */
        slope_terms(m, r + 8, rate, 2 * n);                      /* alpha'(s), alpha_t'(s) */
    }
    band_term(band, 10, 0, nd + n, 1.0);                         /* x_t(s) */
}

/* nodes, masses and their inverses (ArmDiscretisation.__init__) */
static void assemble(ArmModel *m)
{
    const int n = m->n;
    const ArmParameters *p = &m->params;
    size_t i;
    int j;
    m->length = p->arm_length;
    m->h = m->length / n;
    m->inv_h = 1.0 / m->h;
    for (j = 0; j <= n; ++j) m->nodes[j] = (double)j * m->h;
    m->nodes[n] = m->length;
    m->mass[0] = p->I_h;
    for (j = 1; j < n; ++j) {
        m->mass[j] = p->rho * m->h;
        m->mass[n + j] = p->I_rho * m->h;
    }
    m->mass[n] = 0.5 * p->rho * m->h + p->M;
    m->mass[2 * n] = 0.5 * p->I_rho * m->h + p->J;
    for (i = 0; i < m->n_dof; ++i) m->inv_mass[i] = 1.0 / m->mass[i];
    m->inv_I_h = 1.0 / m->mass[0];
    m->inv_m_xN = 1.0 / m->mass[n];
    m->inv_m_aN = 1.0 / m->mass[2 * n];
}

/* the arrays of the blocks: nodes, mass, inv_mass, y, acc, hub_row, the bands' coefficients;
 * the bands' columns */
static void point_arrays(ArmModel *m)
{
    size_t nd = m->n_dof, rows = 2 * (size_t)m->n;
    m->nodes = m->block;
    m->mass = m->nodes + m->n + 1;
    m->inv_mass = m->mass + nd;
    m->y = m->inv_mass + nd;
    m->acc = m->y + 2 * nd;
    m->hub_row = m->acc + nd;
    Band *bands[4];
    size_t i, used = 0;
    m->band.width = BAND_WIDTH;
    m->band.rows = rows;
    m->strains.width = STRAIN_WIDTH;
    m->strains.rows = rows;
    m->energy.width = STRAIN_WIDTH;
    m->energy.rows = nd + rows;
    m->measured.width = MEASUREMENT_WIDTH;
    m->measured.rows = ARM_N_MEASUREMENTS;
    bands[0] = &m->band;
    bands[1] = &m->strains;
    bands[2] = &m->energy;
    bands[3] = &m->measured;
    for (i = 0; i < 4; ++i) {
        bands[i]->coefficients = m->hub_row + nd + used;
        bands[i]->columns = m->columns + used;
        used += bands[i]->width * bands[i]->rows;
    }
    m->work = m->hub_row + nd + used;
}

/* the sizes of the blocks of an arm of n_cells cells: the bands' terms, 6 n_dof + N + 1
 * doubles before them and the scratch (energy.rows = n_dof + 2N) after them */
static void block_sizes(ArmModel *m)
{
    size_t rows = 2 * (size_t)m->n;
    m->columns_size = BAND_WIDTH * rows + STRAIN_WIDTH * (rows + m->n_dof + rows) +
                      MEASUREMENT_WIDTH * ARM_N_MEASUREMENTS;
    m->block_size = (size_t)m->n + 1 + 6 * m->n_dof + m->columns_size + m->n_dof + rows;
}

ArmStatus arm_create(const ArmParameters *params, long n_cells, long min_substeps,
                     ArmModel **model, char *message, size_t message_size)
{
    ArmModel *m;
    ArmStatus status;
    ArmInitialState paper = arm_paper_initial_state();
    *model = NULL;
    status = arm_validate_parameters(params, message, message_size);
    if (status == ARM_OK) status = arm_validate_cells(n_cells, message, message_size);
    if (status == ARM_OK) status = arm_validate_min_substeps(min_substeps, message, message_size);
    if (status != ARM_OK) return status;
    m = (ArmModel *)calloc(1, sizeof *m);
    if (m == NULL) return say(ARM_NO_MEMORY, message, message_size, "out of memory (arm model)");
    m->params = *params;
    m->n = (int)n_cells;
    m->min_substeps = min_substeps;
    m->n_dof = 2 * (size_t)n_cells + 1;
    block_sizes(m);
    m->block = (double *)calloc(m->block_size, sizeof(double));
    m->columns = (int *)calloc(m->columns_size, sizeof(int));
    if (m->block == NULL || m->columns == NULL) {
        free(m->block);
        free(m->columns);
        free(m);
        return say(ARM_NO_MEMORY, message, message_size,
                   "out of memory (arm model of n_cells = %ld)", n_cells);
    }
    point_arrays(m);
    assemble(m);
    /* the acceleration cache is free until the state is set: it holds 1/sqrt(mass) meanwhile */
    m->omega2_bound = omega2_bound(m, m->acc);
    m->stable_step = ARM_STABILITY_SAFETY * 2.0 / sqrt(m->omega2_bound);
    force_tables(m);
    energy_tables(m);
    measurement_table(m);
    arm_set_paper_initial_state(m, &paper, NULL, 0);
    *model = m;
    return ARM_OK;
}

ArmModel *arm_clone(const ArmModel *model)
{
    ArmModel *copy = (ArmModel *)malloc(sizeof *copy);
    if (copy == NULL) return NULL;
    *copy = *model;
    copy->block = (double *)malloc(model->block_size * sizeof(double));
    copy->columns = (int *)malloc(model->columns_size * sizeof(int));
    if (copy->block == NULL || copy->columns == NULL) {
        free(copy->block);
        free(copy->columns);
        free(copy);
        return NULL;
    }
    memcpy(copy->block, model->block, model->block_size * sizeof(double));
    memcpy(copy->columns, model->columns, model->columns_size * sizeof(int));
    point_arrays(copy);
    return copy;
}

void arm_destroy(ArmModel *model)
{
    if (model == NULL) return;
    free(model->block);
    free(model->columns);
    free(model);
}

int arm_n_cells(const ArmModel *model) { return model->n; }
long arm_min_substeps(const ArmModel *model) { return model->min_substeps; }
size_t arm_n_dof(const ArmModel *model) { return model->n_dof; }
const double *arm_nodes(const ArmModel *model) { return model->nodes; }
const double *arm_mass_diagonal(const ArmModel *model) { return model->mass; }
double arm_omega_max_bound(const ArmModel *model) { return sqrt(model->omega2_bound); }
double arm_stable_step(const ArmModel *model) { return model->stable_step; }

/* ------------------------------------------------------------------ outputs */
void arm_measurement_vector(const ArmModel *m, double out[ARM_N_MEASUREMENTS])
{
    band_rows(&m->measured, m->y, out);
}

void arm_nodal_profile(const ArmModel *m, int j, double *gamma, double *alpha)
{
    *gamma = nodal_gamma(m, m->y, j);
    *alpha = j == 0 ? 0.0 : m->y[m->n + j];
}

void arm_profiles(const ArmModel *m, double *gamma, double *alpha)
{
    int j;
    for (j = 0; j <= m->n; ++j) arm_nodal_profile(m, j, &gamma[j], &alpha[j]);
}

double arm_kinetic_energy(const ArmModel *m)
{
    const double *v = m->y + m->n_dof;
    size_t i;
    for (i = 0; i < m->n_dof; ++i) m->work[i] = v[i] * v[i] * m->mass[i];
    return 0.5 * numpy_sum(m->work, m->n_dof);
}

double arm_potential_energy(const ArmModel *m)
{
    return half_sum_of_squares(m, &m->strains, m->y);
}

double arm_energy(const ArmModel *m)
{
    return half_sum_of_squares(m, &m->energy, m->y);
}

double arm_boundary_power(const ArmModel *m, const double forces_now[3])
{
    const double *v = m->y + m->n_dof;
    return v[m->n] * forces_now[0] + v[2 * m->n] * forces_now[1] + v[0] * forces_now[2];
}

/* E = T + V from the cached acceleration (V = -q.M acc / 2): stepper._energy_from_cache */
static double energy_from_cache(const ArmModel *m)
{
    const double kinetic = arm_kinetic_energy(m);
    size_t i;
    for (i = 0; i < m->n_dof; ++i) m->work[i] = m->y[i] * m->mass[i] * m->acc[i];
    return kinetic - 0.5 * numpy_sum(m->work, m->n_dof);
}

void arm_energy_balance(const ArmModel *m, double *mismatch, double *scale)
{
    *mismatch = energy_from_cache(m) - m->stepper[ENERGY_REFERENCE] - m->stepper[WORK];
    *scale = m->stepper[ENERGY_REFERENCE] + m->stepper[WORK_MOVED];
}

/* ------------------------------------------------------------------ state */
void arm_refresh(ArmModel *m)
{
    const double *v = m->y + m->n_dof;
    arm_accel(m, m->y, m->acc);
    m->stepper[THETA_DOT] = v[0];
    m->stepper[X_TIP_DOT] = v[m->n];
    m->stepper[ALPHA_TIP_DOT] = v[2 * m->n];
    m->stepper[ENERGY_REFERENCE] = energy_from_cache(m);
    m->stepper[WORK] = m->stepper[WORK_MOVED] = 0.0;
    m->stepper[UNCHECKED_SUBSTEPS] = 0.0;
}

/* a nodal array (N+1) is finite and 0 at the clamp */
static ArmStatus check_nodal(const char *name, const double *a, int n, char *message,
                             size_t message_size)
{
    char text[40];
    int j;
    for (j = 0; j <= n; ++j)
        if (!isfinite(a[j]))
            return say(ARM_INVALID, message, message_size,
                       "%s contains non-finite values: must be finite", name);
    if (a[0] != 0.0)
        return say(ARM_INVALID, message, message_size,
                   "%s[0] = %s is out of range: must be 0 (clamped end p = 0)", name,
                   python_repr(a[0], text));
    return ARM_OK;
}

ArmStatus arm_set_state(ArmModel *m, double theta, double theta_dot, const double *gamma,
                        const double *alpha, const double *gamma_dot, const double *alpha_dot,
                        char *message, size_t message_size)
{
    const int n = m->n;
    double *q = m->y, *v = m->y + m->n_dof;
    ArmStatus status = check_finite("theta", theta, "a finite number", message, message_size);
    int j;
    if (status == ARM_OK)
        status = check_finite("theta_dot", theta_dot, "a finite number", message, message_size);
    if (status == ARM_OK) status = check_nodal("gamma", gamma, n, message, message_size);
    if (status == ARM_OK) status = check_nodal("alpha", alpha, n, message, message_size);
    if (status == ARM_OK) status = check_nodal("gamma_dot", gamma_dot, n, message, message_size);
    if (status == ARM_OK) status = check_nodal("alpha_dot", alpha_dot, n, message, message_size);
    if (status != ARM_OK) return status;
    /* generalised_coordinates: x_j = p_j theta + gamma_j */
    q[0] = theta;
    v[0] = theta_dot;
    for (j = 1; j <= n; ++j) {
        q[j] = m->nodes[j] * theta + gamma[j];
        q[n + j] = alpha[j];
        v[j] = m->nodes[j] * theta_dot + gamma_dot[j];
        v[n + j] = alpha_dot[j];
    }
    arm_refresh(m);
    return ARM_OK;
}

ArmStatus arm_set_paper_initial_state(ArmModel *m, const ArmInitialState *initial, char *message,
                                      size_t message_size)
{
    /* set_state with gamma = gamma_tip_initial*p/s, alpha = alpha_tip_initial*p/s, zero
     * nodal velocities, written straight into the coordinates (no nodal arrays needed) */
    const int n = m->n;
    double *v = m->y + m->n_dof;
    double *q = m->y;
    ArmStatus status = arm_validate_initial_state(initial, message, message_size);
    int j;
    if (status != ARM_OK) return status;
    q[0] = initial->theta_initial;
    v[0] = initial->theta_dot_initial;
    for (j = 1; j <= n; ++j) {
        double ratio = m->nodes[j] / m->length;
        q[j] = m->nodes[j] * initial->theta_initial + initial->gamma_tip_initial * ratio;
        q[n + j] = initial->alpha_tip_initial * ratio;
        v[j] = m->nodes[j] * initial->theta_dot_initial + 0.0;
        v[n + j] = 0.0;
    }
    arm_refresh(m);
    return ARM_OK;
}

size_t arm_state_length(const ArmModel *model) { return 2 * model->n_dof; }

void arm_get_state_vector(const ArmModel *model, double *out)
{
    memcpy(out, model->y, arm_state_length(model) * sizeof(double));
}

ArmStatus arm_set_state_vector(ArmModel *m, const double *y, size_t length, char *message,
                               size_t message_size)
{
    size_t i, expected = arm_state_length(m);
    if (length != expected)
        return say(ARM_INVALID, message, message_size,
                   "state vector has shape (%lu,): must have shape (%lu,)", (unsigned long)length,
                   (unsigned long)expected);
    for (i = 0; i < length; ++i)
        if (!isfinite(y[i]))
            return say(ARM_INVALID, message, message_size,
                       "state vector contains non-finite values: must be finite");
    memcpy(m->y, y, length * sizeof(double));
    arm_refresh(m);
    return ARM_OK;
}

double *arm_state_data(ArmModel *model) { return model->y; }
double *arm_acceleration_data(ArmModel *model) { return model->acc; }
double *arm_stepper_data(ArmModel *model) { return model->stepper; }

/* the first entry of the acceleration cache that is not arm_accel of q, or n_dof */
static size_t first_stale_acceleration(const ArmModel *m, double *work)
{
    size_t i;
    arm_accel(m, m->y, work);
    for (i = 0; i < m->n_dof; ++i)
        if (memcmp(&work[i], &m->acc[i], sizeof(double)) != 0) return i;
    return m->n_dof;
}

ArmStatus arm_check_caches(const ArmModel *m, char *message, size_t message_size)
{
    static const char *const NAMES[ARM_STEPPER_SCALARS] = {
        "v[0]", "v[N]", "v[2N]", "energy reference E0", "boundary work W", "work moved sum |dW|",
        "substeps since the balance check"};
    const double *v = m->y + m->n_dof;
    const double velocity[3] = {v[0], v[m->n], v[2 * m->n]};
    const double substeps = m->stepper[UNCHECKED_SUBSTEPS];
    char text[40];
    double *work = (double *)malloc(m->n_dof * sizeof(double));
    size_t i;
    if (work == NULL) return say(ARM_NO_MEMORY, message, message_size, "out of memory (cache check)");
    i = first_stale_acceleration(m, work);
    free(work);
    if (i < m->n_dof)
        return say(ARM_INVALID, message, message_size, "acceleration[%lu] = %s is out of range: "
                   "must be the internal acceleration at the state's coordinates",
                   (unsigned long)i, python_repr(m->acc[i], text));
    for (i = THETA_DOT; i <= ALPHA_TIP_DOT; ++i)
        if (memcmp(&m->stepper[i], &velocity[i], sizeof(double)) != 0)
            return say(ARM_INVALID, message, message_size, "stepper %s = %s is out of range: must "
                       "be the state's velocity", NAMES[i], python_repr(m->stepper[i], text));
    for (i = ENERGY_REFERENCE; i <= WORK_MOVED; ++i)
        if (!isfinite(m->stepper[i]) || (i == WORK_MOVED && m->stepper[i] < 0.0))
            return say(ARM_INVALID, message, message_size, "stepper %s = %s is out of range: must "
                       "be finite%s", NAMES[i], python_repr(m->stepper[i], text),
                       i == WORK_MOVED ? " and >= 0" : "");
    if (!(substeps >= 0.0 && substeps < ARM_BALANCE_CHECK_SUBSTEPS && substeps == floor(substeps)))
        return say(ARM_INVALID, message, message_size, "stepper %s = %s is out of range: must be "
                   "a whole number in [0, %d)", NAMES[UNCHECKED_SUBSTEPS],
                   python_repr(substeps, text), ARM_BALANCE_CHECK_SUBSTEPS);
    return ARM_OK;
}

/* ------------------------------------------------------------------ dynamics */
/* v += c * (acc + M^-1 F on the boundary coordinates), as the Python kick: the vector kick,
 * then the three boundary velocities overwritten with their forced values */
static void kick(ArmModel *m, double c, const double f[3], double *th, double *xN, double *aN)
{
    double *v = m->y + m->n_dof;
    size_t i;
    for (i = 0; i < m->n_dof; ++i) v[i] += m->acc[i] * c;
    *th = v[0] + c * m->inv_I_h * f[2];
    v[0] = *th;
    *xN = v[m->n] + c * m->inv_m_xN * f[0];
    v[m->n] = *xN;
    *aN = v[2 * m->n] + c * m->inv_m_aN * f[1];
    v[2 * m->n] = *aN;
}

static ArmStatus check_energy_balance(ArmModel *m, double t0, double H, double dt, char *message,
                                      size_t message_size)
{
    double mismatch, scale;
    char t0_text[40], t1_text[40], dt_text[40], stable_text[40];
    m->stepper[UNCHECKED_SUBSTEPS] = 0.0;
    arm_energy_balance(m, &mismatch, &scale);
    if (!(fabs(mismatch) > ARM_ENERGY_BALANCE_LIMIT * scale)) return ARM_OK;
    return say(ARM_DIVERGED, message, message_size,
               "numerical blow-up of the arm's time integration during the step from t = %s s "
               "to t = %s s: its energy left the balance with the work of the boundary forces, "
               "|E - E0 - W| = %.3g J > %g x the energy scale E0 + sum|dW| = %.3g J (substeps of "
               "%s s; the stable step is %s s)", python_repr(t0, t0_text),
               python_repr(t0 + H, t1_text), fabs(mismatch), ARM_ENERGY_BALANCE_LIMIT, scale,
               python_repr(dt, dt_text), python_repr(m->stable_step, stable_text));
}

/* numpy's sum of the state is finite (NaN and inf propagate into it) */
static int state_is_finite(const ArmModel *m)
{
    return isfinite(numpy_sum(m->y, 2 * m->n_dof));
}

ArmStatus arm_advance_substeps(ArmModel *m, double t0, double H, long n_substeps,
                               ArmForces forces, void *context, char *message,
                               size_t message_size)
{
    const long n = n_substeps;
    const double dt = H / (double)n, hdt = 0.5 * dt;
    double *q = m->y, *v = m->y + m->n_dof;
    double f[3], th, xN, aN, power, c, work;
    size_t i;
    long k;
    if (n < 1)
        return say(ARM_INVALID, message, message_size,
                   "n_substeps = %ld is out of range: must be >= 1", n);
    forces(context, t0, f);
    /* the boundary velocities as the kicks leave them; power * hdt is the work of the step
     * (trapezoid rule on the full-step velocities; a merged inner kick counts twice) */
    th = m->stepper[THETA_DOT];
    xN = m->stepper[X_TIP_DOT];
    aN = m->stepper[ALPHA_TIP_DOT];
    power = f[0] * xN + f[1] * aN + f[2] * th;
    kick(m, hdt, f, &th, &xN, &aN);
    for (k = 1; k <= n; ++k) {
        for (i = 0; i < m->n_dof; ++i) q[i] += v[i] * dt;   /* drift */
        arm_accel(m, q, m->acc);
        if (k < n) {
            forces(context, t0 + (double)k * dt, f);
            c = dt;                                          /* merged half kicks */
            power += f[0] * xN + f[1] * aN + f[2] * th;
        } else {
            forces(context, t0 + H, f);
            c = hdt;
        }
        kick(m, c, f, &th, &xN, &aN);
        power += f[0] * xN + f[1] * aN + f[2] * th;
    }
    m->stepper[THETA_DOT] = th;
    m->stepper[X_TIP_DOT] = xN;
    m->stepper[ALPHA_TIP_DOT] = aN;
    if (!state_is_finite(m)) {
        char t0_text[40], t1_text[40], dt_text[40], stable_text[40];
        return say(ARM_DIVERGED, message, message_size,
                   "arm state became non-finite (numerical blow-up or non-finite forces) during "
                   "the step from t = %s s to t = %s s (%ld substeps of %s s; stable step %s s)",
                   python_repr(t0, t0_text), python_repr(t0 + H, t1_text), n,
                   python_repr(dt, dt_text), python_repr(m->stable_step, stable_text));
    }
    work = hdt * power;
    m->stepper[WORK] += work;
    m->stepper[WORK_MOVED] += fabs(work);
    m->stepper[UNCHECKED_SUBSTEPS] += (double)n;
    if (m->stepper[UNCHECKED_SUBSTEPS] >= ARM_BALANCE_CHECK_SUBSTEPS)
        return check_energy_balance(m, t0, H, dt, message, message_size);
    return ARM_OK;
}

ArmStatus arm_advance(ArmModel *m, double t0, double H, ArmForces forces, void *context,
                      char *message, size_t message_size)
{
    char text[40], stable_text[40];
    double ratio;
    long substeps;
    if (!isfinite(t0))
        return say(ARM_INVALID, message, message_size,
                   "t0 = %s is out of range: must be finite (start time, s)", python_repr(t0, text));
    if (!(H >= 0.0) || isinf(H))
        return say(ARM_INVALID, message, message_size,
                   "H = %s is out of range: must be finite and >= 0 (communication step, s)",
                   python_repr(H, text));
    if (H == 0.0) return ARM_OK;
    ratio = H / m->stable_step; /* may overflow to inf for H near the float maximum */
    if (ratio > ARM_MAX_SUBSTEPS)
        return say(ARM_INVALID, message, message_size,
                   "H = %s s is out of range: it needs %.0f substeps of the stable step %s s, "
                   "more than the %d allowed per step (MAX_SUBSTEPS); use a communication step "
                   "<= %.6g s", python_repr(H, text), ceil(ratio),
                   python_repr(m->stable_step, stable_text), ARM_MAX_SUBSTEPS,
                   (double)ARM_MAX_SUBSTEPS * m->stable_step);
    substeps = (long)ceil(ratio);
    if (substeps < m->min_substeps) substeps = m->min_substeps; /* also for a subnormal H */
    return arm_advance_substeps(m, t0, H, substeps, forces, context, message, message_size);
}

void arm_rhs(const ArmModel *m, double t, const double *y, ArmForces forces, void *context,
             double *out)
{
    const size_t nd = m->n_dof;
    double *acc = out + nd, f[3];
    memcpy(out, y + nd, nd * sizeof(double));
    arm_accel(m, y, acc);
    forces(context, t, f);
    acc[0] += f[2] * m->inv_I_h;
    acc[m->n] += f[0] * m->inv_m_xN;
    acc[2 * m->n] += f[1] * m->inv_m_aN;
}

/*
 * ForeignBaseline: the baseline boundary control of eqs 67-69 (fmus/controller/laws.py,
 * BaselineLaw in derivative mode 0) as a native FMI 2.0 co-simulation FMU that does NOT match
 * the published interface name for name, as an export from another tool might not:
 *
 *   - it reads only the 9 measurements the law uses (not gamma_tip, gamma_tip_dot);
 *   - the hub angle input is "y_meas", not "theta";
 *   - its parameters are Kp, Kp1..Kp4 (k, k1..k4), varrho1..3 (varrho[1..3]), theta_ref
 *     (theta_d), K_design, M_design, EI_design, J_design, Ih_design; their defaults are NOT
 *     the paper's gains, so only a system whose bindings reach them runs the paper's loop.
 *
 * tests/system/test_replace_foreign.py compiles it (gcc -ffp-contract=off, fmpy's FMI 2.0 headers,
 * -DFMU_GUID) and writes its modelDescription.xml. The variables (value references: that
 * test's VARIABLES table, in order), the defaults and the law, bit-identical to the project's
 * BaselineController, are tests/data/baseline_law.h's; the FMI 2.0 functions
 * tests/data/fmi2_common.h's.
 */

#include "baseline_law.h"  /* the variables, the defaults and the law: commands(v) */
#define N_VARIABLES BASELINE_VARIABLES

/* the model functions of tests/data/fmi2_common.h: no state; the commands are direct
 * feedthrough of the measurements (computed again at every fmi2GetReal) */
#define N_STATES 1
static void model_initialize(double *v, double *s) { (void)v; (void)s; }
static void model_outputs(double *v, const double *s) { (void)s; commands(v); }
static void model_step(const double *v, double *s, double h) { (void)v; (void)s; (void)h; }

#include "fmi2_common.h"

/*
 * native_monolithic.c: the paper's closed loop as one C program over the native cores, no FMI -
 * the physical limit of the native co-simulation on this machine (benchmarks/native.py).
 *
 * The same cores as the C FMUs (native/plant/arm_core.c, native/controller/ftc_core.c,
 * native/actuator/actuator_core.c) in the oracle's Gauss-Seidel schedule (fmus/oracle.py, the
 * master's default): at t_k = k*H the plant's measurements -> the control law -> the actuator,
 * then the plant advances to t_{k+1} with tau held (plus the paper's d(t)), the law and the
 * actuator commit. It records what the co-simulation records by default: every 10 steps the
 * 11 measurements, the energy and boundary power, the commands, varpi, the estimates, tau, v
 * and the effectiveness (35 values), every 50 steps the gamma and alpha profiles, into memory.
 *
 *     native_monolithic REPEATS STOP_TIME STEP N_CELLS LAW \
 *         [SLOPE A_R A_L T_F EFFECTIVENESS] x 3        (LAW 0 adaptive, 1 baseline)
 *
 * Runs the loop REPEATS times and prints one line per run: "wall_ns theta_end" (theta at the
 * stop time as %.17g, to check the run against the co-simulation's). Plant and controller
 * parameters are the paper's (the cores' defaults); the actuator channels come from the caller.
 */

#define _POSIX_C_SOURCE 199309L /* clock_gettime */

#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#include "actuator_core.h"
#include "arm_core.h"
#include "ftc_core.h"

#define SIGNALS_EVERY 10
#define PROFILES_EVERY 50
#define ROW_WIDTH 36 /* time + 35 values */

static long long now_ns(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (long long)ts.tv_sec * 1000000000LL + ts.tv_nsec;
}

static void fail(const char *what, const char *message)
{
    fprintf(stderr, "native_monolithic: %s: %s\n", what, message ? message : "");
    exit(1);
}

/* one run of the loop; returns theta at the stop time */
static double run(long n_steps, double step, long n_cells, FtcKind kind,
                  const ActuatorChannel channels[ACTUATOR_CHANNELS], double *signals,
                  double *profiles)
{
    char message[ARM_MESSAGE_SIZE];
    ArmParameters params = arm_paper_parameters();
    ArmInitialState initial = arm_paper_initial_state();
    ArmModel *plant = NULL;
    if (arm_create(&params, n_cells, ARM_DEFAULT_MIN_SUBSTEPS, &plant, message, sizeof message) !=
        ARM_OK)
        fail("arm_create", message);
    if (arm_set_paper_initial_state(plant, &initial, message, sizeof message) != ARM_OK)
        fail("arm_set_paper_initial_state", message);
    FtcGains gains;
    FtcDesign design;
    double qhat0[FTC_N_CHANNELS], Qhat0[FTC_N_CHANNELS];
    ftc_gains_default(&gains);
    ftc_design_default(&design);
    ftc_initial_estimates_default(qhat0, Qhat0);
    FtcLaw law;
    FtcMessage law_message;
    if (ftc_law_init(&law, kind, &gains, &design, ftc_theta_d_default(), qhat0, Qhat0, 0,
                     law_message) != FTC_OK)
        fail("ftc_law_init", law_message);
    ActuatorCore actuator;
    actuator_init(&actuator, channels);

    const size_t n_nodes = (size_t)n_cells + 1;
    double m[ARM_N_MEASUREMENTS], u[3], varpi[3], tau[3], v[3], eff[3], qhat[3], Qhat[3];
    ArmHeldForces held = {{0.0, 0.0, 0.0}, 1};
    double theta_end = 0.0;
    for (long k = 0; k <= n_steps; k++) {
        const double t = (double)k * step;
        arm_measurement_vector(plant, m);
        if (ftc_evaluate(&law, t, m, u, varpi, law_message) != FTC_OK)
            fail("ftc_evaluate", law_message);
        actuator_evaluate(&actuator, t, u, tau, v, eff);
        if (k % SIGNALS_EVERY == 0 || k == n_steps) {
            const size_t index = (size_t)(k / SIGNALS_EVERY + (k % SIGNALS_EVERY != 0));
            double *row = signals + index * ROW_WIDTH;
            double now[3], *p = row + 1;
            arm_paper_disturbances(t, now);
            for (int i = 0; i < 3; i++)
                now[i] += tau[i];
            ftc_estimates(&law, qhat, Qhat);
            row[0] = t;
            for (int i = 0; i < ARM_N_MEASUREMENTS; i++)
                *p++ = m[i];
            *p++ = arm_energy(plant);
            *p++ = arm_boundary_power(plant, now);
            for (int i = 0; i < 3; i++) {
                p[i] = u[i];
                p[3 + i] = varpi[i];
                p[6 + i] = qhat[i];
                p[9 + i] = Qhat[i];
                p[12 + i] = tau[i];
                p[15 + i] = v[i];
                p[18 + i] = eff[i];
            }
        }
        if (k % PROFILES_EVERY == 0 || k == n_steps) {
            const size_t index = (size_t)(k / PROFILES_EVERY + (k % PROFILES_EVERY != 0));
            double *row = profiles + index * 2 * n_nodes;
            arm_profiles(plant, row, row + n_nodes);
        }
        if (k == n_steps) {
            theta_end = m[0];
            break;
        }
        const double h = (double)(k + 1) * step - t;  /* exact t_{k+1} - t_k, as the master */
        if (ftc_do_step(&law, t, h, m, law_message) != FTC_OK)
            fail("ftc_do_step", law_message);
        actuator_commit(&actuator, t, u);
        for (int i = 0; i < 3; i++)
            held.held[i] = tau[i] + 0.0;  /* the plant's external disturbance inputs: 0 */
        if (arm_advance(plant, t, h, arm_held_forces, &held, message, sizeof message) != ARM_OK)
            fail("arm_advance", message);
    }
    arm_destroy(plant);
    return theta_end;
}

int main(int argc, char **argv)
{
    if (argc != 6 + 5 * ACTUATOR_CHANNELS) {
        fprintf(stderr, "usage: %s REPEATS STOP_TIME STEP N_CELLS LAW [SLOPE A_R A_L T_F "
                        "EFFECTIVENESS] x 3\n", argv[0]);
        return 2;
    }
    const int repeats = atoi(argv[1]);
    const double stop_time = atof(argv[2]), step = atof(argv[3]);
    const long n_cells = atol(argv[4]);
    const FtcKind kind = atoi(argv[5]) ? FTC_BASELINE : FTC_ADAPTIVE;
    ActuatorChannel channels[ACTUATOR_CHANNELS];
    for (int i = 0; i < ACTUATOR_CHANNELS; i++) {
        char **a = argv + 6 + 5 * i;
        ActuatorChannel c = {atof(a[0]), atof(a[1]), atof(a[2]), atof(a[3]), atof(a[4]), 0.0, 0, 0};
        if (actuator_check_channel(&c) != ACTUATOR_VALID)
            fail("actuator channel", a[0]);
        channels[i] = c;
    }
    const long n_steps = (long)(stop_time / step + 0.5);
    double *signals = malloc(sizeof(double) * ROW_WIDTH * (size_t)(n_steps / SIGNALS_EVERY + 2));
    double *profiles = malloc(sizeof(double) * 2 * (size_t)(n_cells + 1)
                              * (size_t)(n_steps / PROFILES_EVERY + 2));
    if (signals == NULL || profiles == NULL)
        fail("malloc", "out of memory");
    for (int r = 0; r < repeats; r++) {
        const long long started = now_ns();
        const double theta_end = run(n_steps, step, n_cells, kind, channels, signals, profiles);
        printf("%lld %.17g\n", now_ns() - started, theta_end);
    }
    free(signals);
    free(profiles);
    return 0;
}

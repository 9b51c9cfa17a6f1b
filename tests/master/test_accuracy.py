"""The coupling error of today's Gauss-Seidel master against a converged reference:
first order in the communication step H, in the paper's start transient (0.2 s, native blocks).

This is the baseline that second-order coupling algorithms are measured against: their tests
assert an order of ~2 with the same reference. ``python -m benchmarks.accuracy`` measures the
same over the 10 s run, for both algorithms and both controllers."""

from __future__ import annotations

import numpy as np

from convergence import common_grid, error_against, observed_orders, richardson
from orchestration import simulate_system

STOP = 0.2                                        # covers the start transient (largest at ~0.04 s)
STEPS = (2e-3, 1e-3, 5e-4, 2.5e-4)                # [s] the steps whose order is measured
REFERENCE_STEPS = tuple(2.5e-4 / 2 ** k for k in range(1, 5))   # 125 ... 15.6 us
GRID = STEPS[0]                                   # the common recording grid [s]


def _theta(fmu_dir, step, algorithm="gauss-seidel"):
    run = simulate_system("paper", fmu_dir=fmu_dir, blocks="native", figures=False, step=step,
                          stop_time=STOP, algorithm=algorithm, output_interval=GRID)
    return run.result.signals["time"], run.result.signals["plant.theta"]


def _reference(fmu_dir, algorithm):
    runs = [_theta(fmu_dir, h, algorithm) for h in REFERENCE_STEPS]
    return common_grid([t for t, _ in runs]), richardson([y for _, y in runs], REFERENCE_STEPS)


def test_gauss_seidel_is_first_order_in_the_step(twin_fmu_dir):
    times, reference = _reference(twin_fmu_dir, "gauss-seidel")
    errors = []
    for h in STEPS:
        t, theta = _theta(twin_fmu_dir, h)
        common_grid([times, t])
        errors.append(error_against(theta, reference.values, times).max_abs)
    # the reference is far more accurate than the runs measured against it
    assert reference.error_estimate < 1e-2 * errors[-1]
    # Jacobi's runs converge to the same limit: a reference made independently of the first
    jacobi_times, jacobi = _reference(twin_fmu_dir, "jacobi")
    common_grid([times, jacobi_times])
    apart = float(np.max(np.abs(jacobi.values - reference.values)))
    assert apart < 1e-2 * errors[-1]
    orders = observed_orders(STEPS, errors)
    assert all(0.8 < p < 1.2 for p in orders), f"orders {orders} for errors {errors} rad"

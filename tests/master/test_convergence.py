"""tests/support/convergence.py against analytic cases: signals whose error is a known
expansion in H, where Richardson must recover the limit, its error estimate must bound the
true error, and the observed order must be the expansion's leading power."""

from __future__ import annotations

import math

import numpy as np
import pytest

from convergence import common_grid, error_against, observed_orders, richardson

TIMES = np.linspace(0.0, 1.0, 101)
LIMIT = np.sin(3.0 * TIMES)                 # y(t): the signal as H -> 0
STEPS = [2e-3 / 2 ** k for k in range(5)]   # 2, 1, 0.5, 0.25, 0.125 ms


def _runs(*terms):
    """y_H(t) = y(t) + sum of c_i(t) H^p_i, for (p_i, c_i) in ``terms``, at each of STEPS."""
    return [LIMIT + sum(c * h ** p for p, c in terms) for h in STEPS]


def test_one_level_removes_a_pure_first_order_error_exactly():
    runs = _runs((1, 40.0 * np.cos(TIMES)))
    reference = richardson(runs, STEPS, orders=(1,))
    np.testing.assert_allclose(reference.values, LIMIT, rtol=0, atol=1e-13)
    assert reference.error_estimate < 1e-13
    # level 0 (the runs) halves with the step: first order
    raw = reference.level_differences[0]
    assert all(math.isclose(a / b, 2.0, rel_tol=1e-9) for a, b in zip(raw, raw[1:]))


def test_two_levels_remove_first_and_second_order_terms():
    runs = _runs((1, 40.0 * np.cos(TIMES)), (2, -3e3 * TIMES))
    np.testing.assert_allclose(richardson(runs, STEPS, orders=(1, 2)).values, LIMIT, atol=1e-13)
    # one level leaves the H^2 term of the finest run, less its share in the extrapolation:
    # 2 y(H/2) - y(H) = y + c (2 (H/2)^2 - H^2) = y - c H^2 / 2
    one_level = richardson(runs, STEPS, orders=(1,))
    np.testing.assert_allclose(one_level.values - LIMIT, 3e3 * TIMES * STEPS[-2] ** 2 / 2,
                               rtol=1e-6, atol=1e-15)


def test_the_error_estimate_bounds_what_the_levels_leave():
    """With an H^3 term left after two levels, the last two extrapolants differ by
    (2^3 - 1) times the last one's error: the estimate is above the true error, not far."""
    runs = _runs((1, 40.0 * np.cos(TIMES)), (2, -3e3 * TIMES), (3, 5e5 * np.ones_like(TIMES)))
    reference = richardson(runs, STEPS, orders=(1, 2))
    true_error = float(np.max(np.abs(reference.values - LIMIT)))
    assert true_error > 0
    assert true_error < reference.error_estimate < 10 * true_error


def test_the_observed_order_is_the_leading_power():
    for p in (1.0, 1.5, 2.0):
        errors = [7e-2 * h ** p for h in STEPS]
        assert observed_orders(STEPS, errors) == pytest.approx([p] * 4, rel=1e-12)
    # errors of runs against a Richardson reference of finer runs: order 1 as H -> 0
    fine = [STEPS[-1] / 2 ** k for k in range(1, 5)]
    signal = lambda h: LIMIT + 40.0 * np.cos(TIMES) * h + 2e3 * TIMES * h ** 2
    reference = richardson([signal(h) for h in fine], fine, orders=(1, 2)).values
    errors = [error_against(signal(h), reference, TIMES).max_abs for h in STEPS]
    orders = observed_orders(STEPS, errors)
    assert all(0.9 < p < 1.1 for p in orders)
    assert orders == sorted(orders, key=lambda p: abs(p - 1), reverse=True)  # nearer 1 as H falls


def test_error_against_gives_the_largest_gap_and_its_time():
    gap = np.exp(-((TIMES - 0.37) / 0.05) ** 2) * 3e-4
    error = error_against(LIMIT - gap, LIMIT, TIMES)
    assert error.max_abs == pytest.approx(3e-4, rel=1e-3)
    assert error.at_time == pytest.approx(0.37)


def test_common_grid_accepts_rounding_and_refuses_another_grid():
    times = np.arange(201) * 5e-3
    rounded = np.cumsum(np.full(200, 5e-3))     # the same times summed step by step
    np.testing.assert_array_equal(common_grid([times, np.concatenate([[0.0], rounded])]), times)
    with pytest.raises(ValueError, match=r"run 1 has 101 recording times, run 0 has 201"):
        common_grid([times, times[::2]])
    with pytest.raises(ValueError, match=r"run 2's recording times differ from run 0's by up to 0.001 s"):
        common_grid([times, times, times + 1e-3])


@pytest.mark.parametrize("call, message", [
    (lambda: richardson(_runs()[:3], STEPS[:3], orders=(1, 2)), r"3 runs given, 4 needed for 2 levels"),
    (lambda: richardson(_runs(), STEPS[:4]), r"4 steps for 5 runs"),
    (lambda: richardson(_runs(), [2e-3 / 3 ** k for k in range(5)]),
     r"steps 0.002 s and 0.000666667 s are not in the ratio 2"),
    (lambda: richardson(_runs(), STEPS, orders=(0,)), r"orders \(0.0,\) must all be finite and > 0"),
    (lambda: richardson(_runs(), STEPS, ratio=1.0), r"ratio 1.0 must be > 1"),
    (lambda: richardson([*_runs()[:4], LIMIT[:50]], STEPS), r"one common grid"),
    (lambda: error_against(LIMIT * np.nan, LIMIT, TIMES), r"not finite at t = 0 s"),
    (lambda: error_against(LIMIT[:3], LIMIT, TIMES), r"must be one non-empty common grid"),
    (lambda: observed_orders(STEPS[:2], [1e-4, 0.0]), r"errors \[0.0001, 0.0\] must all be finite and > 0"),
    (lambda: observed_orders(STEPS[:1], [1e-4]), r"at least two"),
    (lambda: observed_orders([1e-3, 1e-3], [1e-4, 2e-4]), r"neighbouring steps .* must differ"),
])
def test_bad_input_is_refused_by_name(call, message):
    with pytest.raises(ValueError, match=message):
        call()

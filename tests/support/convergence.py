"""Step-convergence of recorded signals, in plain numpy (no FMI): a converged reference by
Richardson extrapolation of runs at H, H/r, H/r^2 ... on their common recording grid, the error
of a run against it, and the observed order between neighbouring steps.

Used by ``python -m benchmarks.accuracy`` and ``tests/master/test_accuracy.py``.

Richardson's assumption: a signal y_H(t) of a run at step H is y(t) + c_p(t) H^p + c_{p+1}(t)
H^(p+1) + ... with coefficients that do not depend on H. Each level of the tableau removes one
of these terms; a signal whose error is not such an expansion (a sign function sampled at the
communication points) shows it in ``Reference.level_differences``: the levels stop gaining.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

#: how far apart [s] the recording times of two runs may be and still count as one grid: the
#: rounding of k*H in the master's time, with a wide margin, far below any recording interval
GRID_TOLERANCE = 1e-9


def common_grid(times: Sequence[np.ndarray]) -> np.ndarray:
    """The recording times [s] that every run shares: the first run's, after checking that
    each other run recorded the same number of rows at the same times (within GRID_TOLERANCE)."""
    if len(times) == 0:
        raise ValueError("common_grid: no runs given (at least one time array is needed)")
    first = np.asarray(times[0], dtype=float)
    for index, other in enumerate(times[1:], start=1):
        other = np.asarray(other, dtype=float)
        if other.shape != first.shape:
            raise ValueError(f"common_grid: run {index} has {other.size} recording times, run 0 "
                             f"has {first.size}; the runs must be recorded at the same interval "
                             f"over the same span")
        gap = float(np.max(np.abs(other - first))) if first.size else 0.0
        if gap > GRID_TOLERANCE:
            raise ValueError(f"common_grid: run {index}'s recording times differ from run 0's by "
                             f"up to {gap:g} s (allowed: {GRID_TOLERANCE:g} s)")
    return first


@dataclass
class Reference:
    """A converged reference of one signal on a common grid.

    values               the reference signal (the last extrapolant of the highest level)
    error_estimate       max |last - previous extrapolant| of the highest level: the reference's
                         own error estimate, in the signal's unit
    steps                the communication steps [s] of the runs it was made from, coarse first
    orders               the error orders that the levels removed, lowest first
    level_differences    per level (0: the runs themselves, 1: after removing H^orders[0], ...):
                         max |difference| of neighbouring entries, coarse first; a level that
                         gains has differences falling faster than the level below
    """

    values: np.ndarray
    error_estimate: float
    steps: tuple[float, ...]
    orders: tuple[float, ...]
    level_differences: tuple[tuple[float, ...], ...]


def _check_steps(steps: Sequence[float], ratio: float, count: int) -> tuple[float, ...]:
    steps = tuple(float(h) for h in steps)
    if len(steps) != count:
        raise ValueError(f"richardson: {len(steps)} steps for {count} runs (one step per run)")
    if not all(math.isfinite(h) and h > 0 for h in steps):
        raise ValueError(f"richardson: steps {steps} must all be finite and > 0 [s]")
    for coarse, fine in zip(steps, steps[1:]):
        if not math.isclose(coarse / fine, ratio, rel_tol=1e-9):
            raise ValueError(f"richardson: steps {coarse:g} s and {fine:g} s are not in the ratio "
                             f"{ratio:g} (each run's step must be the previous one's / {ratio:g})")
    return steps


def richardson(samples: Sequence[np.ndarray], steps: Sequence[float], orders: Sequence[float] = (1, 2),
               ratio: float = 2.0) -> Reference:
    """The Richardson tableau of ``samples`` (one array per run, on the common grid, coarse
    step first) at ``steps`` [s], each the previous one divided by ``ratio``.

    Level j removes the error term H^orders[j-1]: T_j = T_{j-1}(fine) + (T_{j-1}(fine) -
    T_{j-1}(coarse)) / (ratio^p - 1). It needs len(orders) + 2 runs, so that the highest level
    has two extrapolants whose difference is the error estimate.
    """
    orders = tuple(float(p) for p in orders)
    if not all(math.isfinite(p) and p > 0 for p in orders):
        raise ValueError(f"richardson: orders {orders} must all be finite and > 0")
    if not (math.isfinite(ratio) and ratio > 1):
        raise ValueError(f"richardson: ratio {ratio!r} must be > 1 (the coarse step over the fine)")
    if len(samples) < len(orders) + 2:
        raise ValueError(f"richardson: {len(samples)} runs given, {len(orders) + 2} needed for "
                         f"{len(orders)} levels and an error estimate")
    steps = _check_steps(steps, ratio, len(samples))
    level = [np.asarray(s, dtype=float) for s in samples]
    shapes = {s.shape for s in level}
    if len(shapes) != 1:
        raise ValueError(f"richardson: the runs' signals have the shapes {sorted(shapes)}; they "
                         f"must be sampled on one common grid")
    differences = []
    for p in orders:
        differences.append(tuple(float(np.max(np.abs(f - c))) for c, f in zip(level, level[1:])))
        factor = ratio ** p - 1.0
        level = [f + (f - c) / factor for c, f in zip(level, level[1:])]
    last_differences = tuple(float(np.max(np.abs(f - c))) for c, f in zip(level, level[1:]))
    differences.append(last_differences)
    return Reference(values=level[-1], error_estimate=last_differences[-1], steps=steps,
                     orders=orders, level_differences=tuple(differences))


@dataclass
class RunError:
    """A run's signal against a reference: max |run - reference| (the signal's unit) and the
    recording time [s] where it is largest."""

    max_abs: float
    at_time: float


def error_against(signal: np.ndarray, reference: np.ndarray, times: np.ndarray) -> RunError:
    """max |signal - reference| over the common grid ``times`` [s], and where it is."""
    signal, reference, times = (np.asarray(a, dtype=float) for a in (signal, reference, times))
    if not signal.shape == reference.shape == times.shape or signal.size == 0:
        raise ValueError(f"error_against: signal {signal.shape}, reference {reference.shape} and "
                         f"times {times.shape} must be one non-empty common grid")
    gap = np.abs(signal - reference)
    if not np.all(np.isfinite(gap)):
        first = int(np.flatnonzero(~np.isfinite(gap))[0])
        raise ValueError(f"error_against: the signal is not finite at t = {times[first]:g} s "
                         f"(a diverged run has no error against the reference)")
    where = int(np.argmax(gap))
    return RunError(max_abs=float(gap[where]), at_time=float(times[where]))


def observed_orders(steps: Sequence[float], errors: Sequence[float]) -> list[float]:
    """The observed order between neighbouring runs, log(e_k / e_k+1) / log(H_k / H_k+1):
    p where the error is c*H^p. Errors must be > 0 (an error of 0 has no order)."""
    steps, errors = [float(h) for h in steps], [float(e) for e in errors]
    if len(steps) != len(errors) or len(steps) < 2:
        raise ValueError(f"observed_orders: {len(steps)} steps and {len(errors)} errors; one error "
                         f"per step and at least two of each are needed")
    if not all(math.isfinite(h) and h > 0 for h in steps):
        raise ValueError(f"observed_orders: steps {steps} must all be finite and > 0 [s]")
    if not all(math.isfinite(e) and e > 0 for e in errors):
        raise ValueError(f"observed_orders: errors {errors} must all be finite and > 0")
    if any(math.isclose(a, b) for a, b in zip(steps, steps[1:])):
        raise ValueError(f"observed_orders: neighbouring steps {steps} must differ")
    return [math.log(e0 / e1) / math.log(h0 / h1)
            for h0, h1, e0, e1 in zip(steps, steps[1:], errors, errors[1:])]


def errors_against_held_reference(run, steps: Sequence[float], reference_steps: Sequence[float]):
    """(the reference's times, the Reference, max |error| at each of ``steps``) of a coupling
    variant measured against the converged reference of the held runs: ``run(step, variant)``
    -> (recording times, signal), variant False for the held runs at ``reference_steps`` (made
    independently of the runs measured), True for the variant at ``steps``; every run on the
    reference's grid (:func:`common_grid`)."""
    held = [run(h, False) for h in reference_steps]
    times = common_grid([t for t, _ in held])
    reference = richardson([y for _, y in held], reference_steps)
    errors = []
    for h in steps:
        t, y = run(h, True)
        common_grid([times, t])
        errors.append(error_against(y, reference.values, times).max_abs)
    return times, reference, errors

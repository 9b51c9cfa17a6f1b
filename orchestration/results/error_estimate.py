"""An estimate of a run's coupling error, from a companion run of the same system at half its
step (``RunOptions.error_estimate``, ``--error-estimate``; docs/numerics.md "The run's own
error estimate").

A signal of a run at step H is y_H(t) = y(t) + c(t) H^p + ...; the run at H/2 is
y(t) + c(t) (H/2)^p + ..., so y_H - y_{H/2} = c H^p (1 - 2^-p) and the error of the run at H is

    e_H ~= F * max_t |y_H(t) - y_{H/2}(t)|,   F = 2^p / (2^p - 1)

over the recording times both runs share. :data:`ORDER` is the p taken: measured, not assumed
(the docs give the measurement). Plain numpy on the recorded arrays: no FMI here.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

#: the error order p the estimate assumes: the zero-order hold's 1. Measured against a converged
#: reference in the paper's 10 s run (benchmarks/error_estimate.py, docs/numerics.md "The
#: run's own error estimate"): with p = 1 the estimate is 0.98-1.61x the true error (theta and the tip
#: deflection, Gauss-Seidel and Jacobi, held and extrapolated, 0.25-2 ms); p = 2 gives
#: 0.65-1.08x, under the true error in most rows. An estimate is safer too large than too small
ORDER = 1
#: F = 2^p / (2^p - 1), the factor on the companion's difference (2 for p = 1)
FACTOR = 2.0 ** ORDER / (2.0 ** ORDER - 1.0)
#: the variables whose estimates the run summary prints for a system with the arm
ARM_SUMMARY = ("theta", "gamma_tip")
#: how many signals the summary of a system without them prints: the largest estimates
GENERIC_SUMMARY_COUNT = 3
#: how far apart [s] two recording times may be and still be one time: the rounding of k*H
#: in the master's time, with a wide margin, far below any recording interval
_SAME_TIME = 1e-9


@dataclass(frozen=True)
class SignalEstimate:
    """One signal's estimate: ``estimate`` (F times the largest difference to the companion,
    in ``unit``: the run's unit of the column, ``SimulationResult.units``, where it has one,
    else None: as the block gives it) and ``at_time`` [s], the recording time where the
    difference is largest."""

    estimate: float
    at_time: float
    unit: str | None = None


@dataclass(frozen=True)
class CouplingErrorEstimate:
    """A run's coupling error estimate (module docstring), or why it has none.

    step, companion_step   the run's communication step H and the companion's H/2 [s]
    order, factor          the p assumed and F = 2^p / (2^p - 1)
    signals                column ("component.variable") -> :class:`SignalEstimate`, each
                           recorded Real signal
    missing                None, or why there is no estimate (the run or its companion did
                           not finish: which block failed, when, why)
    companion_wall_time    the companion run's wall time [s] (None without one)
    arm                    whether the system has the arm: the summary then names theta and
                           the tip deflection
    """

    step: float
    companion_step: float
    order: float = ORDER
    factor: float = FACTOR
    signals: dict = field(default_factory=dict)
    missing: str | None = None
    companion_wall_time: float | None = None
    arm: bool = True

    @property
    def available(self) -> bool:
        return self.missing is None

    def summary_columns(self) -> list[str]:
        """The columns the run summary prints: theta and the tip deflection for a system with
        the arm (those it has), else the GENERIC_SUMMARY_COUNT largest estimates."""
        if self.arm:
            chosen = [c for variable in ARM_SUMMARY for c in self.signals
                      if c.split(".", 1)[-1] == variable]
            if chosen:
                return chosen
        ranked = sorted(self.signals, key=lambda c: -self.signals[c].estimate)
        return ranked[:GENERIC_SUMMARY_COUNT]

    def record(self) -> dict:
        """The ``coupling_error_estimate`` section of metrics.json."""
        section = {"step_s": self.step, "companion_step_s": self.companion_step,
                   "assumed_order": self.order, "factor": self.factor}
        if self.missing is not None:
            return {**section, "missing": self.missing}
        section["companion_wall_time_s"] = self.companion_wall_time
        section["signals"] = {column: {"estimate": s.estimate, "at_time_s": s.at_time,
                                       "unit": s.unit} for column, s in self.signals.items()}
        return section

    def columns(self) -> dict:
        """The sweep table's columns: ``coupling_error_estimate.<column>`` of the summary's
        signals (None where the estimate is missing, so every point has the same columns)."""
        if self.missing is not None:
            return {}
        return {f"coupling_error_estimate.{c}": self.signals[c].estimate
                for c in self.summary_columns()}

    def lines(self) -> list[str]:
        """The run summary's lines: the estimate of each summary signal, or why there is none."""
        head = (f"coupling error estimate (F = {self.factor:g} x the largest difference to a "
                f"companion run at H/2 = {self.companion_step:g} s)")
        if self.missing is not None:
            return [f"{head}: none: {self.missing}"]
        lines = [f"{head}:"]
        chosen = self.summary_columns()
        width = max((len(c) for c in chosen), default=0)
        for column in chosen:
            s = self.signals[column]
            unit = f" {s.unit}" if s.unit else ""
            lines.append(f"  {column:<{width}}  {s.estimate:.3g}{unit} (largest at "
                         f"t = {s.at_time:.6g} s)")
        if not chosen:
            lines.append("  (no recorded Real signal)")
        return lines


def missing_estimate(step: float, reason: str, arm: bool = True) -> CouplingErrorEstimate:
    """The estimate of a run at ``step`` [s] that has none, and why."""
    return CouplingErrorEstimate(step=step, companion_step=step / 2, missing=reason, arm=arm)


def estimate_coupling_error(signals: np.ndarray, companion: np.ndarray, step: float,
                            columns, units: dict | None = None, arm: bool = True,
                            companion_wall_time: float | None = None) -> CouplingErrorEstimate:
    """The estimate of the run ``signals`` (a structured array: ``time`` and the columns) at
    ``step`` [s] from its ``companion`` at step / 2, recorded on the same grid: for each of
    ``columns`` (the recorded Real signals) FACTOR * max |y_H - y_H/2| over the times both
    recorded. ``units``: column -> (unit, factor, offset, problem) of the columns in a
    documented unit (``SimulationResult.units``): their estimates in that unit.
    The run's rows may be every n-th of the grid (``keep_in_memory``), the companion's not."""
    times, companion_times = (np.asarray(a["time"], dtype=float) for a in (signals, companion))
    if not companion_times.size:
        return missing_estimate(step, "the companion run recorded no row", arm)
    # the companion's row at each of the run's times (the first at or after it, less the
    # rounding), then only the times both recorded
    nearest = np.minimum(np.searchsorted(companion_times, times - _SAME_TIME),
                         companion_times.size - 1)
    shared = np.abs(companion_times[nearest] - times) <= _SAME_TIME
    if not np.any(shared):
        return missing_estimate(step, "the companion run recorded none of the run's recording "
                                "times", arm)
    run_rows, companion_rows = np.flatnonzero(shared), nearest[shared]
    estimates = {}
    for column in columns:
        gap = np.abs(np.asarray(signals[column], dtype=float)[run_rows]
                     - np.asarray(companion[column], dtype=float)[companion_rows])
        if not np.all(np.isfinite(gap)):
            continue  # a non-finite value has no error to estimate (the run would have stopped)
        k = int(np.argmax(gap))
        unit, scale = None, 1.0
        if units and column in units and units[column][3] is None:
            unit, scale = units[column][0], abs(float(units[column][1]))
        estimates[column] = SignalEstimate(FACTOR * float(gap[k]) * scale,
                                           float(times[run_rows[k]]), unit)
    return CouplingErrorEstimate(step=step, companion_step=step / 2, signals=estimates,
                                 companion_wall_time=companion_wall_time, arm=arm)


def first_line(text: str) -> str:
    """A failure's message, its first line (the block, the time and the cause; the FMU log
    that follows is in the companion's own error)."""
    return text.strip().splitlines()[0] if text and text.strip() else "(no message)"


__all__ = ["ARM_SUMMARY", "FACTOR", "ORDER", "CouplingErrorEstimate", "SignalEstimate",
           "estimate_coupling_error", "first_line", "missing_estimate"]

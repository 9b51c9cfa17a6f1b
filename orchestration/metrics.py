"""The metrics summary of a run: how well the arm is held at theta_d.

Columns are found by variable name (the part after ``component.``), so any component naming
works; a free run (no controller, no actuator) simply has no command/actuator metrics.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import numpy as np

from .defaults import THETA_D
from .systems import CHANNELS

#: the start transient [s]: the loop's response to the initial error and deflection (in the
#: paper's run a jump at t = 0 to |u_3| = (k_2 + k_3) |e(0)| / omega = 30 N m that falls below
#: the later peaks within 0.03 s); the peak metrics leave it out, the start_peak metrics cover
#: only it (README "Metrics")
START_TRANSIENT_S = 0.1


def find_column(array: np.ndarray | None, variable: str, component: str | None = None) -> str | None:
    """The column of ``array`` whose variable name (after the first dot) is ``variable``.

    A full column name (``plant.gamma``) is accepted as is when present. With ``component``,
    that component's column is preferred. None when there is no such column; the first one
    in column order when several components have it.
    """
    names = () if array is None or array.dtype.names is None else array.dtype.names
    if variable in names and variable != "time":
        return variable
    if component is not None and f"{component}.{variable}" in names:
        return f"{component}.{variable}"
    for name in names:
        if name != "time" and name.split(".", 1)[-1] == variable:
            return name
    return None


def _rms(x: np.ndarray, t: np.ndarray) -> float:
    """Root mean square over time (trapezoid rule, so the sampling interval does not bias it)."""
    if len(t) < 2:
        return float(abs(x[0])) if len(x) else math.nan
    return float(math.sqrt(np.trapezoid(x * x, t) / (t[-1] - t[0])))


def parameter_value(parameters: dict | None, name: str, default):
    """Parameter ``name`` of the run's bindings (the first component that has it), else
    ``default``; ``parameters`` is component -> {parameter: value}."""
    for values in (parameters or {}).values():
        if name in values:
            return values[name]
    return default


def theta_desired(parameters: dict | None, default: float = THETA_D) -> float:
    """theta_d from the run's parameter bindings (any component's ``theta_d``), else ``default``."""
    return float(parameter_value(parameters, "theta_d", default))


def _peak(x: np.ndarray, window: np.ndarray) -> float:
    """max |x| over ``window`` (a mask), NaN when the window holds no sample."""
    return float(np.max(np.abs(x[window]))) if window.any() else math.nan


def compute_metrics(signals: np.ndarray, theta_d: float = THETA_D,
                    wall_time: float | None = None) -> dict[str, float]:
    """The summary: final |e|, max |e| (whole run and last half), max |gamma(s)| and |alpha(s)|
    over the last half, RMS of e, gamma(s), alpha(s) over the run, peak |u| and |tau| per
    channel after the start transient (t >= t_0 + START_TRANSIENT_S) and within it, wall time
    and real-time factor. e = theta - theta_d [rad]. README "Metrics" says what each is."""
    t = signals["time"]
    half = t >= t[0] + 0.5 * (t[-1] - t[0])
    # a recording time a hair below t_0 + START_TRANSIENT_S (round-off) is that time
    after_start = t >= t[0] + START_TRANSIENT_S - 1e-9
    metrics: dict[str, float] = {"simulated_time_s": float(t[-1] - t[0])}
    theta = find_column(signals, "theta")
    if theta is not None:
        e = signals[theta] - theta_d
        metrics.update({
            "final_abs_error_rad": float(abs(e[-1])),
            "max_abs_error_rad": float(np.max(np.abs(e))),
            "max_abs_error_last_half_rad": float(np.max(np.abs(e[half]))),
            "rms_error_rad": _rms(e, t),
        })
    for variable, unit in (("gamma_tip", "m"), ("alpha_tip", "rad")):
        column = find_column(signals, variable)
        if column is not None:
            x = signals[column]
            metrics[f"max_abs_{variable}_last_half_{unit}"] = float(np.max(np.abs(x[half])))
            metrics[f"rms_{variable}_{unit}"] = _rms(x, t)
    channels = [(f"{channel}_{label}", column) for channel in CHANNELS
                for variable, label in ((f"{channel}_command", "command"),
                                        (channel, "actuator_output"))
                # the plant also has inputs named like the channels, but only outputs are recorded
                if (column := find_column(signals, variable)) is not None]
    for prefix, window in (("peak_abs", after_start), ("start_peak_abs", ~after_start)):
        metrics.update({f"{prefix}_{name}": _peak(signals[column], window)
                        for name, column in channels})
    if wall_time is not None:
        metrics["wall_time_s"] = float(wall_time)
        metrics["real_time_factor"] = float((t[-1] - t[0]) / wall_time) if wall_time > 0 else math.inf
    return metrics


def write_metrics(metrics: dict, path: Path | str) -> Path:
    """Write ``metrics`` as JSON to ``path``, whole or not at all (``orchestration.atomic``)."""
    from .atomic import write_atomic

    return write_atomic(path, json.dumps(metrics, indent=2, sort_keys=True) + "\n")


def format_metrics(metrics: dict, title: str = "") -> str:
    """A printable two-column table."""
    width = max(len(k) for k in metrics) if metrics else 0
    lines = [title] if title else []
    lines += [f"  {k:<{width}}  {v:.6g}" for k, v in metrics.items()]
    return "\n".join(lines)


def format_comparison(table: dict[str, dict], metric_names=None) -> str:
    """Metrics of several runs side by side (rows: metrics, columns: runs)."""
    labels = list(table)
    names = metric_names or [k for k in table[labels[0]] if all(k in table[l] for l in labels)]
    width = max(len(n) for n in names)
    lines = [f"  {'metric':<{width}}  " + "  ".join(f"{l:>12}" for l in labels)]
    for n in names:
        lines.append(f"  {n:<{width}}  " + "  ".join(f"{table[l][n]:>12.5g}" for l in labels))
    return "\n".join(lines)

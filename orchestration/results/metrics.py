"""The metrics summary of a run: how well the arm is held at theta_d.

The metrics are taken over every communication point of the run, not only over the recorded
rows (a peak between two rows would be missed): the master hands each point's values of the
metrics' signals to an :class:`Observation`, which accumulates the peaks, the windows' peaks
and the RMS integrals as the run goes (in the compiled kernel, ``stepping.c``, the same
arithmetic in C), so the metrics do not depend on ``--output-interval`` and need no row kept in
memory. Each value is converted from the unit its block declares into the metric's unit
(docs/results-and-figures.md "Metrics", :data:`SIGNAL_UNITS`), as the connections convert (``units.to_si``); a
signal whose unit cannot be converted gives its metrics as None with a note, never a number in
another unit.

Columns are found by variable name (the part after ``component.``), so any component naming
works; a free run (no controller, no actuator) simply has no command/actuator metrics.

These are the arm's metrics, for a system that has the arm (``orchestration.system.arm.has_arm``).
Any other system gets the generic metrics (:func:`generic_signals`): per recorded Real output
``component.variable``, ``final.<column>``, ``min.<column>``, ``max.<column>`` and
``rms.<column>`` in the unit its block declares, over the same communication points.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..system.arm import has_arm, system_has_arm
from ..system.builtin import CHANNELS
from ..system.defaults import THETA_D
from ..system.units import declared_unit, to_si

#: the start transient [s]: the loop's response to the initial error and deflection (in the
#: paper's run a jump at t = 0 to |u_3| = (k_2 + k_3) |e(0)| / omega = 30 N m that falls below
#: the later peaks within 0.03 s); the peak metrics leave it out, the start_peak metrics cover
#: only it (docs/results-and-figures.md "Metrics")
START_TRANSIENT_S = 0.1

#: the unit of each metric's signal (docs/results-and-figures.md "Metrics"), by variable name: e = theta - theta_d,
#: the tip's deflection and rotation, per channel the command u_i and the actuator output tau_i
SIGNAL_UNITS = {"theta": "rad", "gamma_tip": "m", "alpha_tip": "rad",
                **{name: unit for channel, unit in zip(CHANNELS, ("N", "N.m", "N.m"))
                   for name in (f"{channel}_command", channel)}}

#: the accumulators of one signal in :attr:`Observation.acc`, in this order: max |x| in each
#: segment of the windows (segment = after the start transient + 2 * in the last half), the
#: trapezoid integral of x^2, the last x and x^2, the least and the greatest x (the generic
#: metrics); stepping.c's COSIM_ACCUMULATORS is their number
ACCUMULATORS = ("max_abs_start", "max_abs_after_start", "max_abs_start_last_half",
                "max_abs_last_half", "integral_of_square", "last", "last_square", "min", "max")
#: the generic metrics of each signal, in this order (docs/results-and-figures.md "Metrics")
GENERIC_METRICS = ("final", "min", "max", "rms")
_N_ACC = len(ACCUMULATORS)


def _names_of(signals) -> tuple[str, ...]:
    """The column names of a structured array (or of a sequence of names)."""
    if signals is None:
        return ()
    dtype = getattr(signals, "dtype", None)
    if dtype is not None:
        return dtype.names or ()
    return tuple(signals)


def find_column(array, variable: str, component: str | None = None) -> str | None:
    """The column of ``array`` (a structured array, or a sequence of column names) whose
    variable name (after the first dot) is ``variable``.

    A full column name (``plant.gamma``) is accepted as is when present. With ``component``,
    that component's column is preferred. None when there is no such column; the first one
    in column order when several components have it.
    """
    names = _names_of(array)
    if variable in names and variable != "time":
        return variable
    if component is not None and f"{component}.{variable}" in names:
        return f"{component}.{variable}"
    for name in names:
        if name != "time" and name.split(".", 1)[-1] == variable:
            return name
    return None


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


# ---------------------------------------------------------------------- the metrics' signals
@dataclass(frozen=True)
class MetricSignal:
    """One signal the metrics are taken of.

    key      its part of the metrics' names: "theta" (e = theta - theta_d), "gamma_tip",
             "alpha_tip", "<channel>_command", "<channel>_actuator_output"
    column   its recorded column, "component.variable"
    unit     the metrics' unit (:data:`SIGNAL_UNITS`)
    factor, offset, centre   the metrics see factor * value + offset - centre (the unit
             conversion from the block's declared unit; centre: theta_d for theta, else 0)
    problem  None, or why the block's unit cannot be converted (the metrics are None)
    """

    key: str
    column: str
    unit: str
    factor: float = 1.0
    offset: float = 0.0
    centre: float = 0.0
    problem: str | None = None


def metric_signals(columns, theta_d: float = THETA_D, descriptions: dict | None = None,
                   system_units: dict | None = None) -> list[MetricSignal]:
    """The signals of the metrics among ``columns`` (recorded "component.variable" names, or a
    structured array), in the metrics' order, each with the conversion from the unit its block
    declares in ``descriptions`` (component -> model description; None: taken as they are)."""
    wanted = [("theta", "theta", theta_d), ("gamma_tip", "gamma_tip", 0.0),
              ("alpha_tip", "alpha_tip", 0.0)]
    # the plant also has inputs named like the channels, but only outputs are recorded
    wanted += [(f"{channel}_{label}", variable, 0.0) for channel in CHANNELS
               for variable, label in ((f"{channel}_command", "command"),
                                       (channel, "actuator_output"))]
    found = []
    for key, variable, centre in wanted:
        column = find_column(columns, variable)
        if column is None:
            continue
        unit = SIGNAL_UNITS[variable]
        factor, offset, problem = _conversion(column, unit, descriptions, system_units)
        found.append(MetricSignal(key, column, unit, float(factor), float(offset),
                                  float(centre), problem))
    return found


def generic_signals(columns, descriptions: dict | None = None) -> list[MetricSignal]:
    """The signals of the generic metrics among ``columns``: every recorded Real output (all
    the columns but ``time`` where ``descriptions`` is None), as it is, in its block's declared
    unit (``MetricSignal.unit``: "" where it declares none)."""
    found = []
    for column in _names_of(columns):
        if column == "time":
            continue
        component, _, name = column.partition(".")
        md = (descriptions or {}).get(component)
        variable = (next((v for v in md.modelVariables if v.name == name), None)
                    if md is not None else None)
        if md is not None and (variable is None or variable.type not in ("Real", "Float64",
                                                                         "Float32")):
            continue
        found.append(MetricSignal(column, column,
                                  (declared_unit(variable) or "") if variable is not None else ""))
    return found


def observed_signals(columns, theta_d: float = THETA_D, descriptions: dict | None = None,
                     system_units: dict | None = None) -> tuple[list[MetricSignal], bool]:
    """(the signals the metrics are taken of, whether they are the generic ones): the arm's
    (:func:`metric_signals`) for a system that has the arm (its blocks' outputs in
    ``descriptions``, else the ``columns``), else every recorded Real output's."""
    arm = system_has_arm(descriptions) if descriptions else has_arm(_names_of(columns))
    if arm:
        return metric_signals(columns, theta_d, descriptions, system_units), False
    return generic_signals(columns, descriptions), True


def _conversion(column: str, unit: str, descriptions: dict | None,
                system_units: dict | None) -> tuple[float, float, str | None]:
    """(factor, offset, None) that take ``column``'s value from its block's declared unit to
    ``unit``; (1, 0, why) when it cannot be converted; (1, 0, None) without a description."""
    component, _, name = column.partition(".")
    md = (descriptions or {}).get(component)
    declared = next((v for v in md.modelVariables if v.name == name), None) if md else None
    if declared is None:
        return 1.0, 0.0, None
    try:
        factor, offset = to_si(declared, md, unit, system_units)
    except ValueError as error:
        return 1.0, 0.0, (f"{column} is in {declared_unit(declared)!r}, which cannot be "
                          f"converted to {unit!r}, the unit of its metrics ({error}): they "
                          "are null")
    return float(factor), float(offset), None


def documented_units(columns, descriptions: dict | None,
                     system_units: dict | None = None) -> dict[str, tuple]:
    """column -> (unit, factor, offset, problem) of every recorded column whose variable has a
    documented unit (:data:`SIGNAL_UNITS`, and a channel's ideal input v_i in its unit): what
    the figures, which label those units, convert it by (``problem``: it cannot be). For a
    system without the arm (``orchestration.system.arm``): every Real column in the unit its block
    declares, unconverted (the generic figure's axes)."""
    if descriptions and not system_has_arm(descriptions):
        return {s.column: (s.unit, 1.0, 0.0, None)
                for s in generic_signals(columns, descriptions) if s.unit}
    units = {**SIGNAL_UNITS, **{f"{c}_ideal": SIGNAL_UNITS[c] for c in CHANNELS}}
    found = {}
    for column in _names_of(columns):
        unit = units.get(column.partition(".")[2])
        if unit is not None:
            found[column] = (unit, *_conversion(column, unit, descriptions, system_units))
    return found


# ---------------------------------------------------------------------- the accumulation
def first_point_at(t0: float, step: float, time: float, n_steps: int) -> int:
    """The first k in [0, n_steps + 1] whose t_k = t0 + k * step (as the master computes the
    communication points) is >= ``time``."""
    k = (min(max(0, int((time - t0) / step) - 1), n_steps + 1)
         if math.isfinite((time - t0) / step) else n_steps + 1)
    while k > 0 and t0 + (k - 1) * step >= time:
        k -= 1
    while k <= n_steps and t0 + k * step < time:
        k += 1
    return k


class Observation:
    """The metrics' accumulators over the communication points t_k = t0 + k H, k = 0..n_steps,
    of a run: per signal (:data:`ACCUMULATORS`, in ``acc``) max |x| in each segment of the
    windows (after the start transient: k >= ``k_after``; the last half: k >= ``k_half``),
    the trapezoid integral of x^2, the last x and x^2, with x = factor * value + offset -
    centre; ``acc[-1]`` the time of the last point, ``points`` (points observed, k of the
    last). The windows are the planned run's (t_end = t0 + n_steps H, known before it runs).
    A NaN value makes the integral NaN, and then every maximum of that signal NaN.

    :class:`Accumulator` adds points from Python; the compiled kernel (``stepping.c``,
    ``observe``) adds them in C with the same operations in the same order, into the same
    arrays: both give bit-identical metrics.
    """

    def __init__(self, signals: list[MetricSignal], t0: float, step: float, n_steps: int,
                 generic: bool = False):
        self.signals = list(signals)
        self.generic = generic  # the generic metrics of the signals, not the arm's
        self.t0, self.step, self.n_steps = float(t0), float(step), int(n_steps)
        self.t_end = t0 + n_steps * step
        self.t_after = t0 + START_TRANSIENT_S - 1e-9  # a hair below (round-off) counts as it
        self.t_half = t0 + 0.5 * (self.t_end - t0)
        self.k_after = first_point_at(t0, step, self.t_after, n_steps)
        self.k_half = first_point_at(t0, step, self.t_half, n_steps)
        n = len(self.signals)
        self.factors = np.array([s.factor for s in self.signals], dtype=np.float64)
        self.offsets = np.array([s.offset for s in self.signals], dtype=np.float64)
        self.centres = np.array([s.centre for s in self.signals], dtype=np.float64)
        self.acc = np.zeros(n * _N_ACC + 1)
        table = self.table()
        table[:, :4] = -math.inf   # no sample yet
        table[:, 5] = math.nan
        table[:, 7] = math.inf    # the least x: none yet
        table[:, 8] = -math.inf   # the greatest
        self.acc[-1] = math.nan
        self.points = np.zeros(2, dtype=np.int64)
        self.pending: Accumulator | None = None  # adding in Python: saved before the metrics
        self.units: dict = {}  # documented_units of the run's columns, for its result

    @property
    def columns(self) -> list[str]:
        return [s.column for s in self.signals]

    def table(self) -> np.ndarray:
        """The accumulators as an (n signals, len(ACCUMULATORS)) view."""
        return self.acc[:-1].reshape(len(self.signals), _N_ACC)

    def accumulator(self) -> "Accumulator":
        """An :class:`Accumulator` that adds points from Python (saved before the metrics)."""
        self.pending = Accumulator(self)
        return self.pending

    def metrics(self, wall_time: float | None = None) -> tuple[dict, list[str]]:
        """(the metrics of the points observed, the notes): docs/results-and-figures.md "Metrics". A metric whose
        signal's unit cannot be converted is None (a note says why); a window no point fell
        into gives NaN. A run that stopped early has its metrics over what ran (t_0 to its
        last point), the windows as planned (a note says so)."""
        if self.pending is not None:
            self.pending.save()
        count, k_last = (int(p) for p in self.points)
        duration = float(self.acc[-1] - self.t0) if count else 0.0
        metrics: dict = {"simulated_time_s": duration}
        rows = {s.key: (s, row) for s, row in zip(self.signals, self.table())}

        def peak(row, *segments) -> float:
            value = max(row[s] for s in segments)
            if math.isnan(row[4]) or math.isnan(row[5]):  # a NaN value (see the docstring)
                return math.nan
            return math.nan if value == -math.inf else float(value)

        def rms(row) -> float:
            if duration > 0:
                return float(math.sqrt(row[4] / duration))
            return float(abs(row[5])) if count else math.nan

        def put(signal: MetricSignal, values: dict) -> None:
            metrics.update({name: (None if signal.problem else value)
                            for name, value in values.items()})

        def extreme(row, index: int) -> float:
            if not count or math.isnan(row[4]) or math.isnan(row[5]):  # as for the peaks
                return math.nan
            return float(row[index])

        if self.generic:
            rows = {}  # none of the arm's below: the generic metrics of every signal
            for signal, row in zip(self.signals, self.table()):
                values = {"final": float(row[5]) if count else math.nan,
                          "min": extreme(row, 7), "max": extreme(row, 8), "rms": rms(row)}
                put(signal, {f"{stat}.{signal.key}": values[stat] for stat in GENERIC_METRICS})
        if "theta" in rows:
            signal, row = rows["theta"]
            put(signal, {"final_abs_error_rad": float(abs(row[5])),
                         "max_abs_error_rad": peak(row, 0, 1, 2, 3),
                         "max_abs_error_last_half_rad": peak(row, 2, 3),
                         "rms_error_rad": rms(row)})
        for variable, unit in (("gamma_tip", "m"), ("alpha_tip", "rad")):
            if variable in rows:
                signal, row = rows[variable]
                put(signal, {f"max_abs_{variable}_last_half_{unit}": peak(row, 2, 3),
                             f"rms_{variable}_{unit}": rms(row)})
        channels = [key for key in rows if key not in ("theta", "gamma_tip", "alpha_tip")]
        for prefix, segments in (("peak_abs", (1, 3)), ("start_peak_abs", (0, 2))):
            for key in channels:
                signal, row = rows[key]
                put(signal, {f"{prefix}_{key}": peak(row, *segments)})
        if wall_time is not None:
            metrics["wall_time_s"] = float(wall_time)
            metrics["real_time_factor"] = (float(duration / wall_time) if wall_time > 0
                                           else math.inf)
        notes = [s.problem for s in self.signals if s.problem]
        if count and k_last < self.n_steps:
            notes.append(f"the run stopped at t = {self.acc[-1]:.6g} s, before its end "
                         f"t = {self.t_end:.6g} s: the metrics are over what ran, in the "
                         f"planned windows (last half t >= {self.t_half:.6g} s, start transient "
                         f"t < {self.t_after + 1e-9:.6g} s; a window not reached is NaN)")
        return metrics, notes


class Accumulator:
    """Adds points to an :class:`Observation` from Python (the Python stepping; rows of a
    recorded array): the operations of ``stepping.c``'s ``observe`` in the same order.
    :meth:`save` writes the state back into the observation's arrays."""

    def __init__(self, observation: Observation):
        self.observation = observation
        self.t0, self.step = observation.t0, observation.step
        self.k_after, self.k_half = observation.k_after, observation.k_half
        self.maps = list(zip(observation.factors.tolist(), observation.offsets.tolist(),
                             observation.centres.tolist()))
        self.acc = observation.acc.tolist()
        self.count, self.k_last = (int(p) for p in observation.points)

    def observe(self, k: int, values) -> None:
        """The values of the signals at t_k = t0 + k H."""
        self.add(self.t0 + k * self.step, k >= self.k_after, k >= self.k_half, values)
        self.k_last = k

    def add(self, t: float, after_start: bool, last_half: bool, values) -> None:
        """The values of the signals at time ``t`` [s], in or out of the windows."""
        acc = self.acc
        dt_half = 0.0 if self.count == 0 else 0.5 * (t - acc[-1])
        segment = (1 if after_start else 0) + (2 if last_half else 0)
        b = 0  # the signal's first accumulator
        for value, (factor, offset, centre) in zip(values, self.maps):
            x = factor * value + offset - centre
            a = abs(x)
            square = x * x
            if a > acc[b + segment]:
                acc[b + segment] = a
            acc[b + 4] += dt_half * (acc[b + 6] + square)
            acc[b + 5] = x
            acc[b + 6] = square
            if x < acc[b + 7]:
                acc[b + 7] = x
            if x > acc[b + 8]:
                acc[b + 8] = x
            b += _N_ACC
        acc[-1] = t
        self.count += 1

    def save(self) -> None:
        self.observation.acc[:] = self.acc
        self.observation.points[:] = (self.count, self.k_last)


def compute_metrics(signals: np.ndarray, theta_d: float = THETA_D,
                    wall_time: float | None = None) -> dict[str, float]:
    """The metrics (docs/results-and-figures.md "Metrics") of a recorded array's rows, the columns taken in the
    metrics' units as they are, the windows from its first and last time: what a run's
    :class:`Observation` computes over every communication point, over these rows only."""
    t = np.asarray(signals["time"], dtype=float)
    found, generic = observed_signals(signals, theta_d)
    if not len(t):
        raise ValueError("the signals have no row")
    observation = Observation(found, float(t[0]), 1.0, 0, generic)
    observation.t_end = float(t[-1])
    accumulator = observation.accumulator()
    t_half = t[0] + 0.5 * (t[-1] - t[0])
    after = t >= observation.t_after
    columns = [np.asarray(signals[s.column], dtype=float).tolist() for s in found]
    for i, time in enumerate(t.tolist()):
        accumulator.add(time, bool(after[i]), time >= t_half, [c[i] for c in columns])
    accumulator.save()
    return observation.metrics(wall_time)[0]


def write_metrics(metrics: dict, path: Path | str) -> Path:
    """Write ``metrics`` as JSON to ``path``, whole or not at all (``orchestration.files.atomic``)."""
    from ..files.atomic import write_atomic

    return write_atomic(path, json.dumps(metrics, indent=2, sort_keys=True) + "\n")


def format_metrics(metrics: dict, title: str = "") -> str:
    """A printable two-column table."""
    width = max(len(k) for k in metrics) if metrics else 0
    lines = [title] if title else []
    lines += [f"  {k:<{width}}  {_cell(v)}" for k, v in metrics.items()]
    return "\n".join(lines)


def format_comparison(table: dict[str, dict], metric_names=None) -> str:
    """Metrics of several runs side by side (rows: metrics, columns: runs)."""
    labels = list(table)
    names = metric_names or [k for k in table[labels[0]] if all(k in table[l] for l in labels)]
    width = max(len(n) for n in names)
    lines = [f"  {'metric':<{width}}  " + "  ".join(f"{l:>12}" for l in labels)]
    for n in names:
        lines.append(f"  {n:<{width}}  " + "  ".join(f"{_cell(table[l][n], '.5g'):>12}" for l in labels))
    return "\n".join(lines)


def _cell(value, spec: str = ".6g") -> str:
    """A metric's value as printed: None (a signal in a unit that cannot be converted) as null."""
    return "null" if value is None else format(value, spec)

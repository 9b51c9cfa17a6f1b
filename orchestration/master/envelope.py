"""When a run has diverged: the envelope of physically meaningful values of its signals.

A run whose signals leave the envelope stops as diverged (``master.SimulationDiverged``) instead
of finishing with values like 1e143 rad. The bounds come from what the blocks declare (their
model descriptions and the system's parameter values), never from knowing the blocks:

* every Real output: ``|value| <= 1e6 x |nominal|`` where the model description declares a
  nominal, else ``|value| <= 1e6`` (SI units; the paper's loop peaks at 7e2), and inside its
  declared ``min`` / ``max`` (up to a rounding slack);
* in a system that has the arm (``orchestration.system.arm``), and only there:
  an output ``gamma_tip`` of a component with a parameter ``arm_length``: ``|gamma_tip| <=
  arm_length`` (a tip deflection larger than the arm);
* an output ``theta`` when some component has a parameter ``theta_d``: ``|theta - theta_d| <=
  2 pi`` (the hub a full turn away from where the controller holds it). Without a ``theta_d``
  (the free arm, whose hub may wind up) only the generic bound applies.

``Envelope`` holds the settings: the defaults, ``NAME=LIMIT`` overrides (``fnmatch`` patterns of
``component.variable``; the matching signals get ``|value - centre| <= LIMIT``, centre theta_d
for the hub angle, else 0; ``inf`` or ``off`` drops their bounds) or ``off`` for no check at all.
``Monitor`` checks a run where it costs little: the recorded values at each recording point and
the store of exchanged values after a stretch of steps that ended elsewhere, a few numpy calls
each, nothing per step; after a block failure it tells whether the run had left the envelope.

``STEP_LIMITS`` holds the measured stability limits of the communication step, per ordering,
``EXTRAPOLATED_STEP_LIMITS`` those with input extrapolation (``RunOptions.extrapolation`` = 1)
and ``CORRECTED_STEP_LIMITS`` those with corrector passes (``RunOptions.corrections``), so that
a diverged run can name its likely cause (:func:`step_limit`).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from fnmatch import fnmatch

import numpy as np

from ..system.arm import system_has_arm

#: |value| bound of a Real output that declares no nominal [SI units]
GENERIC_LIMIT = 1e6
#: |value| bound of a Real output in units of its declared nominal
NOMINAL_FACTOR = 1e6
#: |theta - theta_d| bound [rad]: a full turn
HUB_ERROR_LIMIT = 2.0 * math.pi
#: how far outside its declared min/max an output may round, relative to max(1, |bound|)
RANGE_SLACK = 1e-9


@dataclass(frozen=True)
class StepLimit:
    """Stability of the communication step H [s] for one exchange ordering.

    stable    the largest H measured stable for both built-in loops (proposed and baseline)
    measured  what was measured
    """

    stable: float
    measured: str


#: Measured with the paper's gains, faults and disturbances: 10 s runs of the built-in "paper"
#: (proposed law) and "baseline" loops, stable = |gamma(s)| below 0.53 m and theta settled
#: (docs/troubleshooting.md "When a run diverges"). The one place for these numbers.
STEP_LIMITS = {
    "gauss-seidel": StepLimit(2.4e-3, "the proposed loop is stable up to H = 3.2 ms and "
                                      "diverges at 3.3 ms, the baseline loop is stable up to "
                                      "2.4 ms and diverges at 2.5 ms"),
    "jacobi": StepLimit(0.7e-3, "the proposed loop is stable up to H = 0.9 ms and diverges at "
                                "1 ms, the baseline loop is stable up to 0.7 ms and diverges "
                                "at 0.8 ms"),
}
# the one-FMU container's schedule (orchestration.export.container): measured the same as
# Gauss-Seidel's, to the same steps
STEP_LIMITS["sequential"] = STEP_LIMITS["gauss-seidel"]


#: The same as :data:`STEP_LIMITS` with input extrapolation 1 (linear, to the step's midpoint:
#: second order, and a smaller stable step), measured the same way on steps 10 s / n (which
#: divide the run; recorded every step). The sequential schedule does not extrapolate.
EXTRAPOLATED_STEP_LIMITS = {
    "gauss-seidel": StepLimit(1.2e-3, "the proposed loop is stable up to H = 1.72 ms and "
                                      "diverges at 1.75 ms, the baseline loop is stable up to "
                                      "1.22 ms and diverges at 1.23 ms"),
    "jacobi": StepLimit(0.27e-3, "the proposed loop is stable up to H = 0.45 ms and diverges "
                                 "at 0.5 ms, the baseline loop is stable up to 0.28 ms and "
                                 "diverges at 0.31 ms"),
}


#: The same as :data:`STEP_LIMITS` with corrector passes (``RunOptions.corrections`` K: each
#: step's blocks rolled back and stepped again on their Real inputs' means over the step, K
#: times), by (ordering, extrapolation, corrections); measured the same way on steps 10 s / n,
#: bisected until the stable and the unstable step are neighbours (``python -m
#: benchmarks.step_limits``: its results/step_limits.json); and those of input extrapolation 2
#: (the parabola's mean over the step), with 0 or 1 pass. The sequential schedule does not
#: correct; more passes are not measured.
CORRECTED_STEP_LIMITS = {
    ("gauss-seidel", 0, 1): StepLimit(2.3e-3, "the proposed loop is stable up to H = 3.4459 ms "
                                              "and unstable at 3.4471 ms, the baseline loop is "
                                              "stable up to 2.3518 ms and unstable at 2.3524 ms"),
    ("gauss-seidel", 1, 1): StepLimit(2.3e-3, "the proposed loop is stable up to H = 3.4305 ms "
                                              "and unstable at 3.4317 ms, the baseline loop is "
                                              "stable up to 2.3485 ms and unstable at 2.3491 ms"),
    ("gauss-seidel", 0, 2): StepLimit(2.4e-3, "the proposed loop is stable up to H = 3.2733 ms "
                                              "and unstable at 3.2744 ms, the baseline loop is "
                                              "stable up to 2.4166 ms and unstable at 2.4172 ms"),
    ("gauss-seidel", 1, 2): StepLimit(1.7e-3, "the proposed loop is stable up to H = 2.5304 ms "
                                              "and unstable at 2.531 ms, the baseline loop is "
                                              "stable up to 1.7876 ms and unstable at 1.7879 ms"),
    ("jacobi", 0, 1): StepLimit(1.3e-3, "the proposed loop is stable up to H = 1.7068 ms and "
                                        "unstable at 1.7071 ms, the baseline loop is stable up "
                                        "to 1.3734 ms and unstable at 1.3736 ms"),
    ("jacobi", 1, 1): StepLimit(1.3e-3, "the proposed loop is stable up to H = 1.7734 ms and "
                                        "unstable at 1.7737 ms, the baseline loop is stable up "
                                        "to 1.3243 ms and unstable at 1.3245 ms"),
    ("jacobi", 0, 2): StepLimit(2.2e-3, "the proposed loop is stable up to H = 2.7056 ms and "
                                        "unstable at 2.7064 ms, the baseline loop is stable up "
                                        "to 2.2722 ms and unstable at 2.2727 ms"),
    ("jacobi", 1, 2): StepLimit(2.2e-3, "the proposed loop is stable up to H = 3.0395 ms and "
                                        "unstable at 3.0404 ms, the baseline loop is stable up "
                                        "to 2.2109 ms and unstable at 2.2114 ms"),
    # input extrapolation 2 (the parabola's mean), held and with one pass
    ("gauss-seidel", 2, 0): StepLimit(0.68e-3, "the proposed loop is stable up to H = 1.064 ms "
                                               "and unstable at the next step, the baseline "
                                               "loop is stable up to 0.6859 ms and unstable "
                                               "at the next step"),
    ("gauss-seidel", 2, 1): StepLimit(1.9e-3, "the proposed loop is stable up to H = 2.756 ms "
                                              "and unstable at the next step, the baseline loop "
                                              "is stable up to 1.94 ms and unstable at the "
                                              "next step"),
    ("jacobi", 2, 0): StepLimit(0.05e-3, "the proposed loop is stable up to H = 0.07561 ms and "
                                         "unstable at the next step, the baseline loop is "
                                         "stable up to 0.05001 ms and unstable at the next "
                                         "step"),
    ("jacobi", 2, 1): StepLimit(0.89e-3, "the proposed loop is stable up to H = 1.277 ms and "
                                         "unstable at 1.278 ms, the baseline loop is stable up "
                                         "to 0.8909 ms and unstable at 0.891 ms"),
}


def step_limit(ordering: str, extrapolation: int = 0, corrections: int = 0) -> StepLimit | None:
    """The measured step limit of ``ordering`` with ``extrapolation`` and ``corrections``
    corrector passes (None: not measured)."""
    if corrections or extrapolation > 1:
        return CORRECTED_STEP_LIMITS.get((ordering, extrapolation, corrections))
    return (EXTRAPOLATED_STEP_LIMITS if extrapolation else STEP_LIMITS).get(ordering)


def _exchange(ordering: str, extrapolation: int, corrections: int) -> str:
    """The exchange as the messages name it: "jacobi exchange with extrapolation 1 and
    corrections 2"."""
    options = ([f"extrapolation {extrapolation}"] if extrapolation else []) + (
        [f"corrections {corrections}"] if corrections else [])
    return f"{ordering} exchange" + (" with " + " and ".join(options) if options else "")


def _alternatives(ordering: str, step: float, extrapolation: int, corrections: int) -> list[str]:
    """The settings one option away from (``extrapolation``, ``corrections``) whose measured
    limit is at least ``step`` [s]: "--corrections 2 (stable up to H = 0.0022 s)"."""
    measured = sorted({0} | {k for (o, _, k) in CORRECTED_STEP_LIMITS if o == ordering})
    others = [("extrapolation", e, e, corrections) for e in (0, 1, 2) if e != extrapolation]
    others += [("corrections", k, extrapolation, k) for k in measured if k != corrections]
    found = []
    for option, value, e, k in others:
        limit = step_limit(ordering, e, k)
        if limit is not None and limit.stable >= step:
            found.append(f"--{option} {value} (stable up to H = {limit.stable:g} s)")
    return found


def likely_cause(ordering: str, step: float, extrapolation: int = 0, corrections: int = 0) -> str:
    """What to suspect when a run with ``ordering``, communication step ``step`` [s], input
    ``extrapolation`` and ``corrections`` corrector passes diverges: the step when it is above
    the measured limit of the two loops, then the settings one option away that are stable
    at it."""
    limit = step_limit(ordering, extrapolation, corrections)
    exchange = _exchange(ordering, extrapolation, corrections)
    if limit is None:
        return f"no measured step limit for the {exchange}"
    if step > limit.stable:
        also = "".join(f", or {alternative}" for alternative in
                       _alternatives(ordering, step, extrapolation, corrections))
        return (f"the communication step H = {step:g} s is above the stability limit of the "
                f"{exchange}, H <= {limit.stable:g} s, measured with the paper's gains "
                f"({limit.measured}): the coupling itself is unstable; use --step "
                f"{limit.stable:g} or smaller{also}")
    return (f"H = {step:g} s is within the stability limit of the {exchange} measured "
            f"with the paper's gains (H <= {limit.stable:g} s): suspect the parameters or a "
            f"replaced block")


@dataclass(frozen=True)
class Bound:
    """Where one signal must stay: low <= value <= high; ``rule`` says why.

    centre    the value an override's |value - centre| <= LIMIT is measured from
    physical  a bound from the physics (arm length, hub error) or a setting: reported first
    """

    low: float
    high: float
    rule: str
    centre: float = 0.0
    physical: bool = False

    def excess(self, value: float) -> float:
        """How far outside: |value - middle| / half-width (> 1 outside; inf for NaN)."""
        if math.isnan(value):
            return math.inf
        half = 0.5 * (self.high - self.low)
        return abs(value - 0.5 * (self.high + self.low)) / half if half > 0 else math.inf


class OutsideEnvelope(Exception):
    """``signal`` had ``value`` at ``time`` [s], outside ``bound``."""

    def __init__(self, signal: str, value: float, time: float, bound: Bound):
        super().__init__(f"{signal} = {value:.6g} at t = {time:.6g} s, outside the envelope: "
                         f"{bound.rule}")
        self.signal, self.value, self.time, self.bound = signal, value, time, bound


class Envelope:
    """The envelope settings of a run.

    limits   {pattern: LIMIT}: the signals ``component.variable`` matching the fnmatch pattern
             get ``|value - centre| <= LIMIT`` instead of their default bounds (LIMIT inf:
             none); later patterns win
    enabled  False: no check at all
    """

    def __init__(self, limits: dict[str, float] | None = None, enabled: bool = True):
        self.limits = dict(limits or {})
        self.enabled = enabled
        for pattern, limit in self.limits.items():
            if not (isinstance(limit, (int, float)) and not isinstance(limit, bool)
                    and limit > 0):  # NaN fails too
                raise ValueError(f"envelope {pattern}={limit!r}: the limit must be a number "
                                 "> 0 (or inf / off for no bound)")

    @classmethod
    def from_setting(cls, setting) -> "Envelope":
        """An Envelope from the API/CLI setting: None (the defaults), False or "off" (no check),
        an Envelope, {"plant.theta": 0.5, ...} or ["plant.theta=0.5", "controller.*=off", ...]."""
        if setting is None:
            return cls()
        if isinstance(setting, cls):
            return setting
        if setting is False or (isinstance(setting, str) and setting.strip().lower() == "off"):
            return cls(enabled=False)
        if isinstance(setting, str):
            setting = [setting]
        if isinstance(setting, dict):
            items = list(setting.items())
        elif isinstance(setting, (list, tuple)):
            items = []
            for text in setting:
                if str(text).strip().lower() == "off":
                    return cls(enabled=False)
                if "=" not in str(text):
                    raise ValueError(f"envelope {text!r}: expected NAME=LIMIT "
                                     "(e.g. plant.theta=0.5) or off")
                name, value = str(text).split("=", 1)
                items.append((name.strip(), value.strip()))
        else:
            raise ValueError(f"envelope = {setting!r}: expected None, 'off', a dict "
                             "{NAME: LIMIT} or a list of 'NAME=LIMIT'")
        return cls({name: _limit(name, value) for name, value in items})

    def bounds(self, descriptions: dict, parameters: dict[str, dict]) -> dict[str, Bound]:
        """signal -> its Bound, for every Real output of the components (``descriptions``:
        component -> fmpy model description; ``parameters``: component -> the values applied).
        Raises ValueError for an override pattern that matches no output."""
        if not self.enabled:
            return {}
        bounds = default_bounds(descriptions, parameters)
        for pattern, limit in self.limits.items():
            matched = [name for name in bounds if fnmatch(name, pattern)]
            if not matched:
                raise ValueError(f"envelope {pattern}={limit:g}: matches no Real output of the "
                                 f"system (outputs: {', '.join(list(bounds)[:8])}, ...)")
            for name in matched:
                centre = bounds[name].centre
                bounds[name] = Bound(centre - limit, centre + limit,
                                     f"|value - {centre:.6g}| <= {limit:g} (set by the envelope "
                                     f"setting {pattern}={limit:g})", centre, physical=True)
        return {name: b for name, b in bounds.items() if not (b.low == -math.inf
                                                               and b.high == math.inf)}


def _limit(name: str, value) -> float:
    if isinstance(value, str):
        if value.lower() in ("off", "none", "inf"):
            return math.inf
        try:
            value = float(value)
        except ValueError:
            raise ValueError(f"envelope {name}={value!r}: the limit must be a number > 0 (or "
                             "inf / off for no bound)") from None
    return value


def _number(text) -> float | None:
    try:
        return None if text is None else float(text)
    except (TypeError, ValueError):
        return None


def _parameter(descriptions: dict, parameters: dict, component: str, name: str) -> float | None:
    """The value of parameter ``name`` of ``component``: applied, else its declared start."""
    if name in parameters.get(component, {}):
        return _number(parameters[component][name])
    for variable in descriptions[component].modelVariables:
        if variable.name == name and variable.causality == "parameter":
            return _number(variable.start)
    return None


def default_bounds(descriptions: dict, parameters: dict[str, dict]) -> dict[str, Bound]:
    """The default envelope (module docstring) of every Real output ``component.variable``:
    the arm's bounds only in a system that has the arm."""
    arm = system_has_arm(descriptions)
    theta_d = next(((c, v) for c in descriptions
                    if (v := _parameter(descriptions, parameters, c, "theta_d")) is not None),
                   None) if arm else None
    bounds = {}
    for component, md in descriptions.items():
        arm_length = _parameter(descriptions, parameters, component, "arm_length") if arm else None
        for name, (generic, v) in _generic_bounds(md).items():
            if name == "gamma_tip" and arm_length is not None and arm_length > 0:
                bound = Bound(-arm_length, arm_length,
                              f"|gamma_tip| <= arm_length = {arm_length:g} m of {component}: a tip "
                              "deflection larger than the arm", physical=True)
            elif name == "theta" and theta_d is not None:
                owner, value = theta_d
                bound = Bound(value - HUB_ERROR_LIMIT, value + HUB_ERROR_LIMIT,
                              f"|theta - theta_d| <= 2 pi rad, theta_d = {value:.6g} rad "
                              f"({owner}.theta_d): the hub a full turn away from its set point",
                              centre=value, physical=True)
            else:
                bounds[f"{component}.{name}"] = generic
                continue
            bounds[f"{component}.{name}"] = _within_declared_range(bound, v)
    return bounds


@functools.lru_cache(maxsize=64)
def _generic_bounds(md) -> dict:
    """name -> (its Bound from the nominal or the generic limit and its declared range, the
    variable) of every Real output of model description ``md`` (read once per file version,
    ``descriptions.read_description``): the part of :func:`default_bounds` no parameter changes."""
    generic = {}
    for v in md.modelVariables:
        if v.causality != "output" or v.type != "Real":
            continue
        nominal = _number(v.nominal)
        if nominal:
            limit = NOMINAL_FACTOR * abs(nominal)
            rule = f"|value| <= {NOMINAL_FACTOR:g} x its nominal {nominal:g}"
        else:
            limit, rule = GENERIC_LIMIT, f"|value| <= {GENERIC_LIMIT:g} (any output, SI units)"
        generic[v.name] = (_within_declared_range(Bound(-limit, limit, rule), v), v)
    return generic


def _within_declared_range(bound: Bound, v) -> Bound:
    """``bound`` narrowed to the variable's declared min and max (with RANGE_SLACK)."""
    low, high = _number(v.min), _number(v.max)
    if low is not None and low - RANGE_SLACK * max(1.0, abs(low)) > bound.low:
        bound = Bound(low - RANGE_SLACK * max(1.0, abs(low)), bound.high,
                      f"value >= {low:g}, its declared min", bound.centre, bound.physical)
    if high is not None and high + RANGE_SLACK * max(1.0, abs(high)) < bound.high:
        bound = Bound(bound.low, high + RANGE_SLACK * max(1.0, abs(high)),
                      f"value <= {high:g}, its declared max", bound.centre, bound.physical)
    return bound


_UNBOUNDED = Bound(-math.inf, math.inf, "no bound")


class _Check:
    """low <= values <= high for a fixed list of signals (one value per name, in order)."""

    def __init__(self, names: list[str], bounds: dict[str, Bound]):
        self.names = list(names)
        self.bounds = [bounds.get(name, _UNBOUNDED) for name in names]
        self.bounded = [name for name in names if name in bounds]
        self.low = np.array([b.low for b in self.bounds])
        self.high = np.array([b.high for b in self.bounds])
        self._clipped = np.zeros(len(names))
        self._differs = np.zeros(len(names), dtype=bool)

    def __bool__(self) -> bool:
        return bool(self.bounded)

    def inside(self, values: np.ndarray) -> bool:
        """All values inside their bounds (False for NaN), in four numpy calls: the values
        clipped to their bounds equal the values."""
        clipped = self._clipped
        np.maximum(values, self.low, out=clipped)
        np.minimum(clipped, self.high, out=clipped)
        np.not_equal(clipped, values, out=self._differs)   # NaN != NaN, inf == inf
        return np.count_nonzero(self._differs) == 0

    def violations(self, values: np.ndarray, time: float) -> list[OutsideEnvelope]:
        """The values outside their bounds (empty: none)."""
        if self.inside(values):
            return []
        outside = ~((values >= self.low) & (values <= self.high))
        return [OutsideEnvelope(self.names[i], float(values[i]), time, self.bounds[i])
                for i in np.flatnonzero(outside)]


class Monitor:
    """Checks one run against its bounds.

    bounds            signal -> Bound (``Envelope.bounds``)
    store             the executor's value store (a ctypes array or a list), slot -> value
    store_names       the signal of each slot
    recorded_columns  the recorded signal columns (a recorded row is [time, *columns])
    """

    def __init__(self, bounds: dict[str, Bound], store, store_names: list[str],
                 recorded_columns: list[str]):
        self.bounds = bounds
        self._store = store
        self._store_check = _Check(store_names, bounds)
        self._store_array = (np.zeros(len(store_names)) if isinstance(store, list)
                             else np.ctypeslib.as_array(store)[:len(store_names)])
        self._recorded_check = _Check(recorded_columns, bounds)
        self._row = np.zeros(len(recorded_columns) + 1)
        self._row_values = self._row[1:]
        # the store needs no look of its own where every bounded slot is recorded anyway
        recorded = set(self._recorded_check.bounded)
        self._store_recorded = all(name in recorded for name in self._store_check.bounded)

    def check(self, time: float, recorded_row: list[float] | None) -> None:
        """Raise OutsideEnvelope if a signal is outside the envelope at ``time`` [s]:
        ``recorded_row`` is what was recorded at ``time`` (None if nothing was)."""
        found = []
        if recorded_row is not None and self._recorded_check:
            self._row[:] = recorded_row
            found = self._recorded_check.violations(self._row_values, time)
            if not found and self._store_recorded:
                return
        found += self._store_violations(time)
        if found:
            raise self._most_telling(found)

    def rows_are_enough(self) -> bool:
        """Whether a recorded row is all :meth:`check` looks at where there is one (every
        bounded exchanged value is recorded too)."""
        return self._store_recorded

    def recorded_bounds(self) -> tuple[np.ndarray, np.ndarray] | None:
        """(low, high) of the recorded columns (a row is inside when every value is within
        them; NaN is not), None if no recorded column is bounded."""
        check = self._recorded_check
        return (check.low, check.high) if check else None

    def _store_violations(self, time: float) -> list[OutsideEnvelope]:
        if not self._store_check:
            return []
        if isinstance(self._store, list):
            self._store_array[:] = self._store
        return self._store_check.violations(self._store_array, time)

    def _most_telling(self, found: list[OutsideEnvelope]) -> OutsideEnvelope:
        """The violation to report: a physical bound first, then an exchanged signal, then the
        one furthest outside."""
        exchanged = set(self._store_check.names)
        return min(found, key=lambda v: (not v.bound.physical, v.signal not in exchanged,
                                         -v.bound.excess(v.value)))

    def explain(self, signal: str | None, value: float | None,
                time: float) -> OutsideEnvelope | None:
        """After a block failed at ``time``, (``signal``, ``value``: a non-finite output it
        returned, or None): the violation that shows the run had diverged, else None. An
        infinite output of a bounded signal has diverged; else the store is looked at."""
        bound = self.bounds.get(signal) if signal is not None else None
        if bound is not None and value is not None and math.isinf(value):
            return OutsideEnvelope(signal, value, time, bound)
        found = self._store_violations(time)
        return self._most_telling(found) if found else None

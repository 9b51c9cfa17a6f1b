"""Error-controlled sub-steps: what a tolerance asks for (:class:`Tolerance`) and the step
control that meets it (:class:`Adaptive`), run by the executors of ``orchestration.master.stepping``.

With a tolerance every communication step [t_k, t_k+1] of size H is crossed in sub-steps of
H / 2^m, 0 <= m <= ``max_halvings``. Each sub-step is a corrected step: the blocks' states
saved, the prediction stepped on the held inputs and exchanged, then the corrector passes
(rolled back, stepped on each input's mean over the sub-step, exchanged). The corrected values
y and the predicted ones y_pred at the sub-step's end give each controlled output's error
ratio |y - y_pred| / (a + b |y|) - its (a, b) from the tolerance (:meth:`Tolerance.scales`) -
and the sub-step's ratio is the largest of them:

* above 1 the sub-step is rejected: every block rolled back to its start (fmi2SetFMUstate),
  the exchanged values restored, and it is tried again at half the size; the finest,
  H / 2^max_halvings, is taken whatever its ratio (counted as ``forced``);
* below :data:`GROW_BELOW` the next sub-step may double, where the doubled one stays on its own
  grid (its start a multiple of its size), so every t_k is reached exactly and the recording,
  the envelope and the metrics see the communication points only.

The level m carries over from one communication step to the next. The predicted-corrected
difference is the prediction's local error (the hold's, O(h^2)): it over-states the corrected
step's own (O(h^3)), so the control is on the safe side; how the tolerance relates to a run's
global error is measured in docs/numerics.md 'Error control'.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from fnmatch import fnmatch

#: a sub-step whose ratio is below this lets the next one double: the prediction's local
#: error is O(h^2), so the doubled sub-step's is about 4x, still below the tolerance
GROW_BELOW = 0.25


def _positive(what: str, value) -> float:
    """``value`` as a float, ValueError naming ``what`` unless finite and > 0."""
    if isinstance(value, bool):
        raise ValueError(f"{what} = {value!r}: must be a finite number > 0")
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{what} = {value!r}: must be a finite number > 0") from None
    if not (math.isfinite(number) and number > 0):
        raise ValueError(f"{what} = {value!r}: must be a finite number > 0")
    return number


@dataclass(frozen=True)
class Tolerance:
    """What the error control holds each sub-step to.

    default  None, or X: every exchanged Real output within |y - y_pred| <= X (1 + |y|)
             (absolute below 1, relative above)
    limits   fnmatch pattern of "component.variable" -> L: the matching exchanged Real
             outputs within |y - y_pred| <= L, in the output's own unit (the smallest L of
             the patterns that match); with limits and no default, only they are controlled
    """

    default: float | None = None
    limits: dict = field(default_factory=dict)

    @classmethod
    def from_setting(cls, setting) -> "Tolerance | None":
        """None (fixed steps), a Tolerance, a number X, {"plant.theta": 1e-6, ...} or a list
        of "X" / "NAME=L" entries (the command line's); ValueError naming a bad entry."""
        if setting is None or isinstance(setting, cls):
            return setting
        if isinstance(setting, (int, float)) and not isinstance(setting, bool):
            return cls(default=_positive("tolerance", setting))
        if isinstance(setting, str):
            setting = [setting]
        if isinstance(setting, dict):
            entries = [(str(name), value) for name, value in setting.items()]
        elif isinstance(setting, (list, tuple)):
            entries = []
            for text in setting:
                name, equals, value = str(text).rpartition("=")
                if equals and not name.strip():
                    raise ValueError(f"tolerance {text!r}: no name before '=' (expected X or "
                                     "NAME=LIMIT, e.g. plant.theta=1e-7)")
                entries.append((name.strip() or None, value.strip()))
        else:
            raise ValueError(f"tolerance = {setting!r}: expected None, a number X, a dict "
                             "{NAME: LIMIT} or a list of 'X' / 'NAME=LIMIT' entries")
        default, limits = None, {}
        for name, value in entries:
            if name is None:
                default = _positive("tolerance", value)
            else:
                limits[name] = _positive(f"tolerance {name}", value)
        if default is None and not limits:
            raise ValueError("tolerance: no entry (expected X or NAME=LIMIT)")
        return cls(default, limits)

    def scales(self, outputs: dict[int, str]) -> list[tuple[int, float, float]]:
        """(slot, a, b) of each controlled output among ``outputs`` (slot -> "component.
        variable" of the exchanged Real outputs): its ratio is |y - y_pred| / (a + b |y|).
        ValueError for a pattern that matches none of them."""
        from ..system.suggest import listing, suggestion

        for pattern in self.limits:
            if not any(fnmatch(name, pattern) for name in outputs.values()):
                raise ValueError(f"tolerance {pattern}={self.limits[pattern]:g}: matches no "
                                 f"exchanged Real output of the system; "
                                 f"{suggestion(pattern, outputs.values())}they are: "
                                 f"{listing(outputs.values())}")
        scales = []
        for slot, name in sorted(outputs.items()):
            matched = [limit for pattern, limit in self.limits.items() if fnmatch(name, pattern)]
            if matched:
                scales.append((slot, min(matched), 0.0))
            elif self.default is not None:
                scales.append((slot, self.default, self.default))
        return scales

    def texts(self) -> list[str]:
        """The entries as the command line writes them ("X", "NAME=L")."""
        head = [] if self.default is None else [repr(self.default)]  # repr: exact again
        return head + [f"{name}={limit!r}" for name, limit in self.limits.items()]


class Adaptive:
    """The step control of one run (the module docstring).

    scales        (slot, a, b) of each controlled output (:meth:`Tolerance.scales`)
    max_halvings  the finest sub-step is H / 2^max_halvings
    level         the current m (sub-steps of H / 2^m), carried from step to step
    Counted: ``substeps`` taken, ``rejected``, ``forced`` (taken at the finest above the
    tolerance), ``finest`` (the largest m used).
    """

    def __init__(self, scales, max_halvings: int):
        self.scales = [(int(slot), float(a), float(b)) for slot, a, b in scales]
        self.max_halvings = int(max_halvings)
        self.level = 0
        self.substeps = self.rejected = self.forced = self.finest = 0

    def ratio(self, store, predicted) -> float:
        """The sub-step's error ratio: max over the controlled outputs of
        |y - y_pred| / (a + b |y|) (the same operations as stepping.c's error_ratio; a NaN
        is the largest of all)."""
        worst = 0.0
        for slot, a, b in self.scales:
            value = store[slot]
            r = abs(value - predicted[slot]) / (a + b * abs(value))
            if not r <= worst:
                worst = r
        return worst

    def counts(self) -> dict:
        """What the control did, for the run's notes."""
        return {"substeps": self.substeps, "rejected": self.rejected, "forced": self.forced,
                "finest_halvings": self.finest}


__all__ = ["Adaptive", "GROW_BELOW", "Tolerance"]

"""The varied parameters of a SPEC: one ``[parameters]`` entry parsed, and its values (a grid
axis, or the value at a quantile of a sampled range)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import SweepSpecError

_RANGE_KEYS = {"values", "low", "high", "num", "scale", "integer"}


@dataclass
class Parameter:
    """One varied COMPONENT.PARAMETER: discrete ``values`` or a range ``low``..``high``."""

    name: str
    values: list | None = None
    low: float | None = None
    high: float | None = None
    num: int | None = None
    scale: str = "linear"
    integer: bool = False

    def grid_values(self) -> list:
        if self.values is not None:
            return list(self.values)
        if self.num is None:
            raise SweepSpecError(f"parameter {self.name}: a grid needs a list of values or 'num' "
                                 "with low/high")
        if self.scale == "log":
            values = np.geomspace(self.low, self.high, self.num)
        else:
            values = np.linspace(self.low, self.high, self.num)
        return [self._convert(v) for v in values]

    def from_unit(self, u: float):
        """The value at quantile ``u`` in [0, 1) of the parameter's distribution."""
        if self.values is not None:
            return self.values[min(int(u * len(self.values)), len(self.values) - 1)]
        if self.scale == "log":
            value = math.exp(math.log(self.low) + u * (math.log(self.high) - math.log(self.low)))
        else:
            value = self.low + u * (self.high - self.low)
        return self._convert(value)

    def _convert(self, value):
        if self.integer:
            return int(round(float(value)))
        # 12 significant digits: ids stay stable under last-bit differences between platforms
        return float(f"{float(value):.12g}")



def _check_name(name: str, where: str) -> None:
    if "." not in name or name.startswith(".") or name.endswith("."):
        raise SweepSpecError(f"{where} {name!r}: expected COMPONENT.PARAMETER (e.g. plant.EI)")


def _scalar(value, where: str):
    if isinstance(value, bool) or isinstance(value, (int, float, str)):
        return value
    raise SweepSpecError(f"{where}: expected a number, boolean or string, got {value!r}")


def _parameter(name: str, entry) -> Parameter:
    _check_name(name, "parameter")
    if isinstance(entry, list):
        entry = {"values": entry}
    if not isinstance(entry, dict):
        raise SweepSpecError(f"parameter {name}: expected a list of values or a table "
                             f"{{low, high, ...}}, got {entry!r}")
    unknown = set(entry) - _RANGE_KEYS
    if unknown:
        raise SweepSpecError(f"parameter {name}: unknown key(s) {sorted(unknown)} "
                             f"(known: {sorted(_RANGE_KEYS)})")
    scale = entry.get("scale", "linear")
    if scale not in ("linear", "log"):
        raise SweepSpecError(f"parameter {name}: scale must be 'linear' or 'log', got {scale!r}")
    if "values" in entry:
        values = entry["values"]
        if not isinstance(values, list) or not values:
            raise SweepSpecError(f"parameter {name}: 'values' must be a non-empty list")
        if set(entry) - {"values"}:
            raise SweepSpecError(f"parameter {name}: give either values or low/high, not both")
        return Parameter(name, values=[_scalar(v, f"parameter {name}") for v in values])
    if "low" not in entry or "high" not in entry:
        raise SweepSpecError(f"parameter {name}: a range needs both 'low' and 'high'")
    low, high = entry["low"], entry["high"]
    if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in (low, high)):
        raise SweepSpecError(f"parameter {name}: low and high must be numbers")
    if not high > low:
        raise SweepSpecError(f"parameter {name}: high ({high}) must exceed low ({low})")
    if scale == "log" and low <= 0:
        raise SweepSpecError(f"parameter {name}: a log scale needs low > 0")
    num = entry.get("num")
    if num is not None and (not isinstance(num, int) or isinstance(num, bool) or num < 1):
        raise SweepSpecError(f"parameter {name}: num must be a positive integer")
    return Parameter(name, low=float(low), high=float(high), num=num, scale=scale,
                     integer=bool(entry.get("integer", False)))



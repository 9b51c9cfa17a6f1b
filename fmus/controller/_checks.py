"""Argument checks shared by the controller modules.

Every failure is a ``ValueError`` whose message names the parameter, shows its value and
states the allowed range, e.g. ``"k = -1.0 is outside the allowed range [0, inf)"``.
"""

from __future__ import annotations

import math
from typing import Sequence


def as_real(name: str, value) -> float:
    """``value`` as a float; ValueError naming ``name`` if it is not a real number."""
    if isinstance(value, bool):
        raise ValueError(f"{name} = {value!r} is not a real number")
    try:
        return float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} = {value!r} is not a real number") from None


def finite(name: str, value) -> float:
    """``value`` as a float; ValueError unless finite."""
    x = as_real(name, value)
    if not math.isfinite(x):
        raise ValueError(f"{name} = {x!r} is outside the allowed range: a finite real number")
    return x


def nonnegative(name: str, value) -> float:
    """``value`` as a float; ValueError unless finite and >= 0."""
    x = as_real(name, value)
    if not (math.isfinite(x) and x >= 0.0):
        raise ValueError(f"{name} = {x!r} is outside the allowed range [0, inf) (finite)")
    return x


def positive(name: str, value) -> float:
    """``value`` as a float; ValueError unless finite and > 0."""
    x = as_real(name, value)
    if not (math.isfinite(x) and x > 0.0):
        raise ValueError(f"{name} = {x!r} is outside the allowed range (0, inf) (finite)")
    return x


def triple(name: str, values, check) -> tuple[float, float, float]:
    """Three per-channel values, each passed through ``check`` as ``name[1]``..``name[3]``.

    Channels are numbered 1..3 as in the paper and in the FMU variables (``qhat[1]``...).
    """
    try:
        items = list(values)
    except TypeError:
        raise ValueError(f"{name} = {values!r} must be a sequence of 3 real numbers") from None
    if len(items) != 3:
        raise ValueError(f"{name} = {values!r} must have exactly 3 entries, has {len(items)}")
    return tuple(check(f"{name}[{i + 1}]", v) for i, v in enumerate(items))  # type: ignore


def finite_vector(names: Sequence[str], values, what: str) -> list[float]:
    """``values`` (one per entry of ``names``) as floats; ValueError naming the bad entry.

    Fast path for the hot loop: one finiteness test of the sum (NaN and inf propagate);
    only if that fails are the entries scanned one by one to name the culprit.
    """
    n = len(names)
    try:
        xs = list(map(float, values))
    except (TypeError, ValueError):
        for nm, v in zip(names, values):
            as_real(f"{what} {nm}", v)
        raise ValueError(f"{what}s = {values!r} must be real numbers") from None
    if len(xs) != n:
        raise ValueError(
            f"{what}s: expected {n} values in the order {', '.join(names)}; got {len(xs)}"
        )
    if not math.isfinite(sum(xs)):
        for nm, x in zip(names, xs):
            if not math.isfinite(x):
                raise ValueError(
                    f"{what} {nm} = {x!r} is outside the allowed range: a finite real number"
                )
        # every entry finite but the sum overflowed: nothing wrong with the entries
    return xs

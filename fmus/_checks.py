"""Argument checks shared by the physics cores (plain Python: no numpy, no FMI).

Every failure is a ``ValueError`` whose message names the thing, shows its value and says what
is allowed, in one shape: ``"<name> = <value> is out of range: must be <allowed>"``, or ``is not
a real number``, ``is not a number`` (NaN), ``is a bool`` for values that are no number at all.
``allowed`` is the caller's text (``"finite and > 0 (bending stiffness EI [N.m2])"``).
Bundled into every FMU beside the block's package (fmus/build.py).
"""

from __future__ import annotations

import math
from typing import Callable, Sequence


def _is_bool(value) -> bool:
    """A Python or numpy bool (numpy's is recognised by its dtype, without importing numpy)."""
    return isinstance(value, bool) or getattr(getattr(value, "dtype", None), "kind", "") == "b"


def out_of_range(name: str, value, allowed: str) -> ValueError:
    """The error for ``name = value`` outside what is ``allowed``."""
    return ValueError(f"{name} = {value!r} is out of range: must be {allowed}")


def real(name: str, value, allowed: str = "a real number") -> float:
    """``value`` as a float (+-inf allowed); ValueError for a bool, a non-number or NaN."""
    if _is_bool(value):
        raise ValueError(f"{name} = {value!r} is a bool: must be a real number ({allowed})")
    try:
        number = float(value)
    except (TypeError, ValueError, OverflowError):
        raise ValueError(f"{name} = {value!r} is not a real number: must be {allowed}") from None
    if math.isnan(number):
        raise ValueError(f"{name} = nan is not a number: must be {allowed}")
    return number


def finite(name: str, value, allowed: str = "a finite number") -> float:
    """``value`` as a finite float; ValueError naming ``name`` and ``allowed`` otherwise."""
    number = real(name, value, allowed)
    if not math.isfinite(number):
        raise out_of_range(name, number, allowed)
    return number


def positive(name: str, value, about: str = "") -> float:
    """``value`` as a finite float > 0; ``about`` (e.g. ``" (backlash slope omega)"``) ends the
    allowed text."""
    number = finite(name, value, f"finite and > 0{about}")
    if not number > 0.0:
        raise out_of_range(name, number, f"> 0{about}")
    return number


def nonnegative(name: str, value, about: str = "") -> float:
    """``value`` as a finite float >= 0; ``about`` ends the allowed text."""
    number = finite(name, value, f"finite and >= 0{about}")
    if not number >= 0.0:
        raise out_of_range(name, number, f">= 0{about}")
    return number


def flag(name: str, value) -> bool:
    """``value`` if it is a (Python or numpy) bool; ValueError otherwise."""
    if not _is_bool(value):
        raise ValueError(f"{name} = {value!r} is not a bool: must be True or False")
    return bool(value)


def triple(name: str, values, check: Callable[[str, object], float]) -> tuple[float, float, float]:
    """Three per-channel values, each passed through ``check`` as ``name[1]``..``name[3]``
    (channels numbered 1..3 as in the paper and the FMU variables)."""
    try:
        items = list(values)
    except TypeError:
        raise ValueError(f"{name} = {values!r} must be a sequence of 3 real numbers") from None
    if len(items) != 3:
        raise ValueError(f"{name} = {values!r} must have exactly 3 entries, has {len(items)}")
    return tuple(check(f"{name}[{i + 1}]", v) for i, v in enumerate(items))  # type: ignore


def finite_vector(names: Sequence[str], values, what: str, allowed: str) -> list[float]:
    """``values`` (one per entry of ``names``) as floats; ValueError naming the bad entry.

    Fast path for the hot loop: one finiteness test of the sum (NaN and inf propagate); only if
    that fails are the entries scanned one by one to name the culprit.
    """
    try:
        numbers = list(map(float, values))
    except (TypeError, ValueError):
        for entry, value in zip(names, values):
            real(f"{what} {entry}", value, allowed)
        raise ValueError(f"{what}s = {values!r} must be real numbers") from None
    if len(numbers) != len(names):
        raise ValueError(f"{what}s: expected {len(names)} values in the order "
                         f"{', '.join(names)}; got {len(numbers)}")
    if not math.isfinite(sum(numbers)):
        for entry, number in zip(names, numbers):
            finite(f"{what} {entry}", number, allowed)
        # every entry finite but the sum overflowed: nothing wrong with the entries
    return numbers

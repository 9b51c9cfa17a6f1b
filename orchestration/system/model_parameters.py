"""The parameters a block declares in its model description (what ``--set`` and a sweep can
vary), and the range it declares for each."""

from __future__ import annotations

import math

from fmpy.model_description import ModelDescription, ScalarVariable

#: variabilities of a parameter that can be given a value before initialization
SETTABLE_VARIABILITIES = ("fixed", "tunable")

#: a declared min of the smallest positive double is the open bound > 0 (FMI's min is
#: inclusive; for a double, x >= it is exactly x > 0): shown as "> 0"
ABOVE_ZERO = math.nextafter(0.0, 1.0)


def model_parameters(md: ModelDescription) -> dict[str, ScalarVariable]:
    """name -> variable of every parameter (causality "parameter", variability fixed or
    tunable) of a model description, in its order."""
    return {v.name: v for v in md.modelVariables
            if v.causality == "parameter" and v.variability in SETTABLE_VARIABILITIES}


def start_value(variable: ScalarVariable):
    """The model description's start literal as the variable's Python type (float, int, bool or
    str; None when it has none)."""
    start = variable.start
    if start is None or not isinstance(start, str):
        return start
    text = start.strip()
    if variable.type == "Real":
        return float(text)
    if variable.type in ("Integer", "Enumeration"):
        return int(text)
    if variable.type == "Boolean":
        return text.lower() in ("true", "1")
    return start


def declared_range(variable: ScalarVariable) -> tuple[float | None, float | None]:
    """(min, max) the model description declares for a Real, Integer or Enumeration variable,
    its own or else its declared type's (None where it declares none or an infinite bound;
    always (None, None) for Boolean and String)."""
    if variable.type not in ("Real", "Integer", "Enumeration"):
        return None, None
    convert = float if variable.type == "Real" else int
    bounds = []
    for side in ("min", "max"):
        bound = getattr(variable, side, None)
        if bound is None and variable.declaredType is not None:
            bound = getattr(variable.declaredType, side, None)
        bound = None if bound is None else convert(bound)
        bounds.append(None if bound is None or math.isinf(bound) else bound)
    return tuple(bounds)


def declared_unit(variable: ScalarVariable) -> str | None:
    """The variable's unit, its own or else its declared type's (None if it has none)."""
    if variable.unit:
        return variable.unit
    declared = variable.declaredType
    return declared.unit if declared is not None and declared.unit else None


def range_text(variable: ScalarVariable) -> str:
    """The declared range as text, e.g. "M > 0 kg" (a min of :data:`ABOVE_ZERO`), "c >= 0",
    "0 <= n_cells <= 4000"; "" when none."""
    low, high = declared_range(variable)
    unit = declared_unit(variable)
    unit = f" {unit}" if unit and unit != "1" else ""
    below = "<" if low == ABOVE_ZERO else "<="
    low = 0.0 if low == ABOVE_ZERO else low
    if low is not None and high is not None:
        return f"{low:g} {below} {variable.name} <= {high:g}{unit}"
    if low is not None:
        return f"{variable.name} {'>' if below == '<' else '>='} {low:g}{unit}"
    if high is not None:
        return f"{variable.name} <= {high:g}{unit}"
    return ""

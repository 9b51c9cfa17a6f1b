"""Units and the linear maps that connected values go through.

A connection carries its start connector's value to its end connector unchanged, unless

* the two connectors have different units that are both defined (an FMU's ``UnitDefinitions``,
  else the system's ``<ssd:Units>``) with the same SI dimensions: the value is converted,
  value_SI = factor * value + offset of each unit (e.g. an output in mm into an input in m),
  unless the connection says ``suppressUnitConversion``;
* the connection has an ``ssc:LinearTransformation``: end = factor * start + offset, applied
  after the unit conversion (SSP 1.0).

Both are folded into one map ``end = factor * start + offset`` per connection, computed once
before the run; the master applies it on the set side of the connection (``stepping.py``).
A connection whose map is the identity has none: its value is copied without arithmetic.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass, field

#: the SI base units of an SSP / FMI 2.0 BaseUnit, in the order of :attr:`Unit.exponents`
BASE_UNITS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")


@dataclass(frozen=True)
class Unit:
    """A unit: value_SI = factor * value + offset, SI dimensions ``exponents`` (of
    :data:`BASE_UNITS`; None when the definition has no BaseUnit, i.e. unknown dimensions)."""

    name: str
    exponents: tuple[int, ...] | None = None
    factor: float = 1.0
    offset: float = 0.0
    #: where it is defined ("the FMU TimoshenkoArm", a file), for messages
    source: str = field(default="", compare=False)

    def describe(self) -> str:
        if self.exponents is None:
            return f"{self.name!r} (no base unit)"
        dims = ".".join(f"{b}^{e}" if e != 1 else b for b, e in zip(BASE_UNITS, self.exponents) if e)
        return f"{self.name!r} ({dims or '1'})"


def definition_problem(factor: float, offset: float) -> str | None:
    """Why a unit definition with this BaseUnit ``factor`` and ``offset`` converts nothing
    (value_SI = factor * value + offset), or None: a factor that is 0, negative, NaN, infinite
    or subnormal (a division by it, or a sign flipped, or digits lost) or an offset that is not
    finite."""
    if not (math.isfinite(factor) and factor >= sys.float_info.min):
        return (f"factor = {factor!r} is out of range: must be a finite number > 0 (at least "
                f"{sys.float_info.min!r}, the smallest normal double)")
    if not math.isfinite(offset):
        return f"offset = {offset!r} is out of range: must be finite"
    return None


def unit_from_fmi(unit, source: str = "") -> Unit:
    """An fmpy ``Unit`` of a model description's UnitDefinitions as a :class:`Unit`."""
    base = unit.baseUnit
    if base is None:
        return Unit(unit.name, source=source)
    return Unit(unit.name, tuple(int(getattr(base, b, 0) or 0) for b in BASE_UNITS),
                float(base.factor), float(base.offset), source)


def fmu_units(md) -> dict[str, Unit]:
    """The units a model description defines, by name."""
    cosimulation = getattr(md, "coSimulation", None)
    identifier = cosimulation.modelIdentifier if cosimulation is not None else md.modelName
    return {u.name: unit_from_fmi(u, f"the UnitDefinitions of FMU {identifier}")
            for u in md.unitDefinitions}


def conversion(source: Unit | None, target: Unit | None, source_name: str,
               target_name: str) -> tuple[float, float]:
    """(factor, offset) with value_target = factor * value_source + offset; raises ValueError
    when a unit is undefined, has no base unit or an impossible factor or offset
    (:func:`definition_problem`), the dimensions differ, or the map is not finite."""
    for name, unit in ((source_name, source), (target_name, target)):
        if unit is None:
            raise ValueError(f"unit {name!r} is not defined (neither by the FMU's UnitDefinitions "
                             "nor by the system's Units), so it cannot be converted")
        if unit.exponents is None:
            raise ValueError(f"unit {name!r} has no BaseUnit, so it cannot be converted")
        problem = definition_problem(unit.factor, unit.offset)
        if problem is not None:
            where = f" of {unit.source}" if unit.source else ""
            raise ValueError(f"unit {name!r}{where}: BaseUnit {problem}")
    if source.exponents != target.exponents:
        raise ValueError(f"unit {source.describe()} cannot be converted to {target.describe()}: "
                         "different dimensions")
    factor = source.factor / target.factor
    offset = (source.offset - target.offset) / target.factor
    if not (math.isfinite(factor) and factor >= sys.float_info.min and math.isfinite(offset)):
        raise ValueError(f"unit {source.describe()} cannot be converted to {target.describe()}: "
                         f"the map value * {factor!r} + {offset!r} is out of the range of a double")
    return factor, offset


def connection_map(connection, start_variable, end_variable, start_units: dict[str, Unit],
                   end_units: dict[str, Unit],
                   system_units: dict[str, Unit]) -> tuple[float, float] | None:
    """The (factor, offset) that ``connection`` applies to its value, None for the identity.
    Raises ValueError when the units differ and cannot be converted."""
    factor, offset = 1.0, 0.0
    start_unit, end_unit = start_variable.unit, end_variable.unit
    if start_unit and end_unit and start_unit != end_unit and not connection.suppress_unit_conversion:
        factor, offset = conversion(start_units.get(start_unit, system_units.get(start_unit)),
                                    end_units.get(end_unit, system_units.get(end_unit)),
                                    start_unit, end_unit)
    transformation = connection.transformation
    if transformation is not None:  # applied after the unit conversion (SSP 1.0)
        factor, offset = (transformation.factor * factor,
                          transformation.factor * offset + transformation.offset)
    return None if (factor, offset) == (1.0, 0.0) else (factor, offset)


def connection_maps(system, descriptions) -> tuple[dict[tuple[str, str], tuple[float, float]], list[str]]:
    """(end component, end connector) -> (factor, offset) of every connection that changes its
    value, and the problems (units that cannot be converted, transformations of non-Real
    values). Connections to unknown components or variables are left to the checks."""
    units = {name: fmu_units(md) for name, md in descriptions.items()}
    variables = {name: {v.name: v for v in md.modelVariables} for name, md in descriptions.items()}
    maps, problems = {}, []
    for c in system.connections:
        start = variables.get(c.start_element, {}).get(c.start_connector)
        end = variables.get(c.end_element, {}).get(c.end_connector)
        if start is None or end is None:
            continue
        if start.type != "Real" or end.type != "Real":
            if c.transformation is not None:
                problems.append(f"connection {c}: a LinearTransformation needs Real connectors, "
                                f"not {start.type} -> {end.type}")
            continue
        try:
            linear = connection_map(c, start, end, units[c.start_element], units[c.end_element],
                                    system.units)
        except ValueError as error:
            problems.append(f"connection {c}: {error}")
            continue
        if linear is not None:
            maps[(c.end_element, c.end_connector)] = linear
    return maps, problems


def _si(**exponents: int) -> tuple[int, ...]:
    return tuple(exponents.get(b, 0) for b in BASE_UNITS)


#: the SI units the orchestration reports in (the metrics' units, docs/results-and-figures.md "Metrics"; the same
#: definitions as the project's FMUs declare, fmus/_fmi/units.py), by name
SI_UNITS: dict[str, Unit] = {
    "s": Unit("s", _si(s=1)),
    "m": Unit("m", _si(m=1)),
    "rad": Unit("rad", _si(rad=1)),
    "N": Unit("N", _si(kg=1, m=1, s=-2)),
    "N.m": Unit("N.m", _si(kg=1, m=2, s=-2)),
}


def declared_unit(variable) -> str | None:
    """The unit a model description's variable declares (its own, else its declared type's);
    None when it declares none."""
    unit = getattr(variable, "unit", None)
    if not unit and getattr(variable, "declaredType", None) is not None:
        unit = getattr(variable.declaredType, "unit", None)
    return unit or None


def to_si(variable, md, target: str, system_units: dict[str, Unit] | None = None
          ) -> tuple[float, float]:
    """(factor, offset) with value_target = factor * value + offset for the value of
    ``variable`` (of model description ``md``) in the SI unit ``target`` (of :data:`SI_UNITS`):
    the conversion the connections make (:func:`conversion`), from the unit the variable
    declares, defined by the FMU's UnitDefinitions, else the system's Units. A variable that
    declares no unit, or ``target`` itself, is taken as it is: (1.0, 0.0). Raises ValueError
    when the declared unit cannot be converted to ``target``."""
    unit = declared_unit(variable)
    if unit is None or unit == target:
        return 1.0, 0.0
    source = fmu_units(md).get(unit, (system_units or {}).get(unit))
    return conversion(source, SI_UNITS[target], unit, target)

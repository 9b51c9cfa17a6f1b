"""An FMI 3.0 model description as the master sees it: its variables in the master's kinds,
its arrays as one variable per element, and what the master cannot run of it.

The master's checks, recording, connections, envelope and ``params`` read a model description's
variables by their FMI 2.0 type names (Real, Integer, Boolean, String, Enumeration) and one
value per variable. :func:`master_view` gives an FMI 3.0 description in those terms, so every
one of them applies to FMI 3.0 as it is:

* Float64, Float32 -> Real; Int8 ... UInt64 -> Integer; Boolean, String, Enumeration as they
  are (the FMI 3.0 type stays in :class:`Element`, for the block's typed calls);
* an array ``x`` of shape (2, 3) -> six variables ``x[0]`` ... ``x[5]`` in row-major order, each
  with its element's start value and the array's unit, range and nominal; the model
  structure's dependencies follow (an element depends on every element of the arrays its array
  depends on);
* a structural parameter -> a parameter (bindings set it in configuration mode,
  ``fmi3_block``); its arrays take their shape from its start value, or from the value a
  system binds to it (:func:`sized`).

What the master refuses (:func:`problems`): an FMU without co-simulation (Model Exchange only,
or Scheduled Execution, which needs the importer to activate model partitions), Clock variables
(they need event mode, which the master does not use), Binary parameters, inputs and outputs
(no exchange of bytes), an array whose size a non-structural variable holds.
"""

from __future__ import annotations

import dataclasses
import math
import weakref
from dataclasses import dataclass, field

from attrs import evolve

#: FMI 3.0 type -> the master's kind (as FMI 2.0 names it)
KINDS = {"Float64": "Real", "Float32": "Real", "Int8": "Integer", "UInt8": "Integer",
         "Int16": "Integer", "UInt16": "Integer", "Int32": "Integer", "UInt32": "Integer",
         "Int64": "Integer", "UInt64": "Integer", "Boolean": "Boolean", "String": "String",
         "Enumeration": "Enumeration"}
#: the value range of each FMI 3.0 integer type (an FMI 2.0 Integer is an Int32, an FMI 3.0
#: Enumeration an Int64)
INTEGER_RANGES = {"Int8": (-2**7, 2**7 - 1), "UInt8": (0, 2**8 - 1),
                  "Int16": (-2**15, 2**15 - 1), "UInt16": (0, 2**16 - 1),
                  "Int32": (-2**31, 2**31 - 1), "UInt32": (0, 2**32 - 1),
                  "Int64": (-2**63, 2**63 - 1), "UInt64": (0, 2**64 - 1)}
#: FMI 3.0 types the master cannot exchange, and why
REFUSED_TYPES = {"Binary": "the master does not exchange Binary values",
                 "Clock": "a Clock needs event mode, which the master does not use"}
#: causalities whose variables the master sets, reads or exchanges
_INTERFACE = ("input", "output", "parameter", "structuralParameter")


@dataclass
class Element:
    """What an element variable of the view is in the FMU.

    variable  the FMI 3.0 variable (fmpy's ModelVariable) it belongs to
    index     its index in the array, row-major (0 for a scalar)
    size      the number of elements of that variable as sized (1 for a scalar)
    """

    variable: object
    index: int
    size: int

    @property
    def fmi_type(self) -> str:
        return self.variable.type


@dataclass
class Layout:
    """The FMI 3.0 side of a view: element variable name -> :class:`Element`; arrays: base name
    -> (shape, element names); structural: the structural parameters' names; problems: what the
    master cannot run of this FMU (:func:`problems`); original: fmpy's description it views."""

    elements: dict = field(default_factory=dict)
    arrays: dict = field(default_factory=dict)
    structural: set = field(default_factory=set)
    problems: list = field(default_factory=list)
    original: object = None


_LAYOUTS: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()
#: the resized views of a description, by (id of the original, the structural values)
_SIZED: dict = {}


def is_fmi3(md) -> bool:
    return str(getattr(md, "fmiVersion", "")).startswith("3.")


def layout(md) -> Layout | None:
    """The :class:`Layout` of a view made by :func:`master_view` (None for any other md)."""
    try:
        return _LAYOUTS.get(md)
    except TypeError:  # None, or an object without weak references: no view
        return None


def problems(md) -> list[str]:
    """Why the master cannot run the FMU of view ``md`` (empty: it can)."""
    found = layout(md)
    return list(found.problems) if found is not None else []


def integer_type(md, variable) -> str | None:
    """The integer type (:data:`INTEGER_RANGES`) of the Integer ``variable`` of view or model
    description ``md``: its FMI 3.0 type, Int32 for an FMI 2.0 Integer; None for any other
    variable."""
    if variable.type != "Integer":
        return None
    found = layout(md)
    if found is None:
        return "Int32"
    element = found.elements.get(variable.name)
    return element.fmi_type if element is not None else None


def integer_problem(start_md, start, end_md, end) -> str | None:
    """Why the Integer output ``start`` of ``start_md`` cannot feed the Integer input ``end``
    of ``end_md`` (None: it can): a connection converts from one integer type to another only
    where the input's type holds every value of the output's (Int16 -> Int64, UInt8 -> Int16,
    an FMI 2.0 Integer -> Int32 or Int64), as C converts exactly; a narrower one would wrap."""
    source, target = integer_type(start_md, start), integer_type(end_md, end)
    if source is None or target is None or source == target:
        return None
    (low, high), (into_low, into_high) = INTEGER_RANGES[source], INTEGER_RANGES[target]
    if into_low <= low and high <= into_high:
        return None
    return (f"{source} ({low}..{high}) does not fit in {target} ({into_low}..{into_high}): "
            "an integer connection must widen (its input's type holds every value of its "
            "output's)")


def enumeration_problem(start_md, start, end_md, end) -> str | None:
    """Why the Enumeration output ``start`` of ``start_md`` cannot feed the Enumeration input
    ``end`` of ``end_md`` (None: it can): an FMI 3.0 Enumeration is an Int64, an FMI 2.0 one an
    Int32, so one from FMI 3.0 feeds an FMI 2.0 input only where every value its type declares
    (its items; without items, every Int64) is an Int32; the C conversion would wrap others."""
    target = "Int64" if is_fmi3(end_md) else "Int32"
    source = "Int64" if is_fmi3(start_md) else "Int32"
    (into_low, into_high), (low, high) = INTEGER_RANGES[target], INTEGER_RANGES[source]
    items = getattr(getattr(start, "declaredType", None), "items", None) or []
    try:
        values = [int(item.value) for item in items]
    except (TypeError, ValueError):
        values = []
    if values:
        low, high = min(values), max(values)
    if into_low <= low and high <= into_high:
        return None
    declared = "its items' values" if values else f"its type's ({source})"
    return (f"the Enumeration values {low}..{high} ({declared}) do not fit in the "
            f"{target} of an FMI {'3.0' if target == 'Int64' else '2.0'} Enumeration "
            f"({into_low}..{into_high})")


def array_name(md, name: str) -> str | None:
    """The name of the FMI 3.0 array whose element is the view's variable ``name`` (None for a
    scalar, or any other model description)."""
    found = layout(md)
    element = found.elements.get(name) if found is not None else None
    return element.variable.name if element is not None and element.variable.dimensions else None


def master_view(md, structural_values: dict | None = None):
    """The view of fmpy's FMI 3.0 model description ``md`` (module docstring), its arrays sized
    by the start values of their structural parameters, or by ``structural_values`` (name ->
    value) where given."""
    structural_values = structural_values or {}
    found = Layout(original=md)
    by_vr = {v.valueReference: v for v in md.modelVariables}
    if md.coSimulation is None:
        what = ("Scheduled Execution only, which needs the importer to activate its model "
                "partitions" if md.scheduledExecution is not None else "not a co-simulation FMU")
        found.problems.append(f"{md.modelName}: the FMI 3.0 FMU is {what}; the master runs "
                              "co-simulation FMUs")
    view_variables, of_variable = [], {}
    for variable in md.modelVariables:
        if variable.type in REFUSED_TYPES:
            if variable.type == "Clock" or variable.causality in _INTERFACE:
                found.problems.append(f"variable {variable.name!r} is of type {variable.type}: "
                                      f"{REFUSED_TYPES[variable.type]}")
            continue
        if variable.causality == "structuralParameter":
            found.structural.add(variable.name)
        shape = _shape(variable, by_vr, structural_values, found)
        size = math.prod(shape)
        kind = KINDS[variable.type]
        causality = ("parameter" if variable.causality == "structuralParameter"
                     else variable.causality)
        if not variable.dimensions:
            element = evolve(variable, type=kind, causality=causality)
            found.elements[variable.name] = Element(variable, 0, 1)
            view_variables.append(element)
            of_variable[variable.name] = [element]
            continue
        starts = _array_starts(variable, size)
        elements = []
        for i in range(size):
            name = f"{variable.name}[{i}]"
            element = evolve(variable, name=name, type=kind, causality=causality,
                             start=starts[i], dimensions=[], shape=())
            found.elements[name] = Element(variable, i, size)
            elements.append(element)
        found.arrays[variable.name] = (shape, [e.name for e in elements])
        view_variables += elements
        of_variable[variable.name] = elements
    view = evolve(md, modelVariables=view_variables,
                  outputs=_unknowns(md.outputs, of_variable),
                  initialUnknowns=_unknowns(md.initialUnknowns, of_variable))
    _LAYOUTS[view] = found
    return view


def sized(view, structural_values: dict):
    """The view of the same FMU with the structural parameters ``structural_values`` (name ->
    value; others at their start values): ``view`` itself when they change nothing; made once
    per FMU version and values."""
    found = layout(view)
    if found is None or not structural_values:
        return view
    values = tuple(sorted((n, int(v)) for n, v in structural_values.items()))
    key = (id(found.original), values)
    cached = _SIZED.get(key)
    if cached is not None and layout(cached).original is found.original:
        return cached
    made = master_view(found.original, dict(values))
    _SIZED[key] = made
    while len(_SIZED) > 64:
        _SIZED.pop(next(iter(_SIZED)))
    return made


def _shape(variable, by_vr: dict, structural_values: dict, found: Layout) -> tuple[int, ...]:
    shape = []
    for dimension in variable.dimensions:
        if dimension.start is not None:
            shape.append(int(dimension.start))
            continue
        holder = by_vr.get(dimension.valueReference)
        if holder is None:
            found.problems.append(f"array {variable.name!r}: its size's value reference "
                                  f"{dimension.valueReference} is no variable")
            shape.append(0)
            continue
        if holder.causality != "structuralParameter" and holder.variability != "constant":
            found.problems.append(f"array {variable.name!r}: its size is held by "
                                  f"{holder.name!r}, which is no structural parameter")
        value = structural_values.get(holder.name, holder.start)
        shape.append(int(value))
    return tuple(shape)


def _array_starts(variable, size: int) -> list:
    """The start literal of each element: an array's start is its values separated by blanks
    (one value for all of them)."""
    if variable.start is None:
        return [None] * size
    text = variable.start if isinstance(variable.start, str) else str(variable.start)
    values = text.split() if variable.type != "String" else [text]
    if len(values) == 1:
        return values * size
    if len(values) != size:  # resized: the FMU's own values are read after initialization
        return [values[0]] * size
    return values


def _unknowns(unknowns, of_variable: dict) -> list:
    """The model structure's ``unknowns`` on the view's element variables."""
    result = []
    for unknown in unknowns:
        elements = of_variable.get(unknown.variable.name, [])
        dependencies = unknown.dependencies
        if dependencies is not None:
            dependencies = [e for d in dependencies for e in of_variable.get(d.name, [])]
        for element in elements:
            result.append(evolve(unknown, variable=element, dependencies=dependencies,
                                 dependenciesKind=None))
    return result


def element_connections(connections, description_of) -> list:
    """``connections`` with each whole-array connection (both ends arrays of FMI 3.0 views of
    the same shape) as one connection per element, in row-major order; ``description_of``:
    component name -> its model description (None where it cannot be read). Any other
    connection stays as it is (the checks say what is wrong with it)."""
    result = []
    for connection in connections:
        start = layout(description_of(connection.start_element))
        end = layout(description_of(connection.end_element))
        start_array = start.arrays.get(connection.start_connector) if start else None
        end_array = end.arrays.get(connection.end_connector) if end else None
        if start_array is None or end_array is None or start_array[0] != end_array[0]:
            result.append(connection)
            continue
        result += [dataclasses.replace(connection, start_connector=a, end_connector=b)
                   for a, b in zip(start_array[1], end_array[1])]
    return result

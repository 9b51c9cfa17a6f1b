"""Check a system description against its FMUs' model descriptions before anything runs.

Every problem is collected (unknown component or variable, wrong causality or type, unit
mismatch, an input fed twice, an unconnected input the system gives no value that declares no
start value (one with a start value runs at it: :func:`unfed_inputs`), a missing or
unreadable FMU or one without a binary for this platform, a parameter value of the wrong type
or outside the range its model description declares) and reported together in one
:class:`~orchestration.system.ssp.SystemDescriptionError`.
"""

from __future__ import annotations

import functools
import os
import zipfile

from fmpy import platform, platform_tuple, sharedLibraryExtension
from fmpy.model_description import ModelDescription

from . import fmi3_description
from .description import SystemDescription, SystemDescriptionError
from .model_description import (SLAVE_MODULE_FILE, component_description,  # noqa: F401  (re-exported)
                                read_description)
from .model_parameters import declared_range, model_parameters, range_text, start_value
from .suggest import listing, suggestion
from .units import connection_maps

_SETTABLE_CAUSALITIES = ("parameter", "input")
#: the archive member of a pythonfmu FMU that names the Python module its library loads
_SLAVE_MODULE = f"resources/{SLAVE_MODULE_FILE}"


def load_model_descriptions(system: SystemDescription) -> tuple[dict[str, ModelDescription], list[str]]:
    """Read every component's model description; returns (by component name, problems)."""
    descriptions, problems = {}, []
    seen = set()
    for component in system.components:
        if component.name in seen:
            problems.append(f"component name {component.name!r} is used twice")
        seen.add(component.name)
        path = system.fmu_path(component)
        if not path.is_file():
            problems.append(f"component {component.name!r}: FMU file {path} does not exist")
            continue
        try:
            md = read_description(path)
        except Exception as error:  # a corrupt archive, bad XML, ...
            problems.append(f"component {component.name!r}: cannot read FMU {path}: {error}")
            continue
        if fmi3_description.is_fmi3(md):
            refused = fmi3_description.problems(md)
            if refused:
                problems += [f"component {component.name!r}: {path.name}: {p}" for p in refused]
                continue
            md = component_description(path, component.parameters)
        elif md.fmiVersion != "2.0":
            problems.append(f"component {component.name!r}: {path.name} is FMI {md.fmiVersion}; "
                            "this master runs FMI 2.0 and 3.0 co-simulation FMUs")
            continue
        if md.coSimulation is None:
            problems.append(f"component {component.name!r}: {path.name} is not a co-simulation FMU")
            continue
        problems += _binary_problems(component.name, path, md)
        descriptions[component.name] = md
    return descriptions, problems


def archive_files(path) -> tuple[frozenset[str], str | None]:
    """(the member names of the FMU file ``path``, the entry module named in its
    resources/slavemodule.txt or None), read once per version of the file; OSError or
    zipfile.BadZipFile if it cannot be read."""
    status = os.stat(path)
    return _archive_files(os.path.abspath(path), status.st_mtime_ns, status.st_size)


@functools.lru_cache(maxsize=64)
def _archive_files(path: str, mtime_ns: int, size: int) -> tuple[frozenset[str], str | None]:
    with zipfile.ZipFile(path) as archive:
        files = frozenset(archive.namelist())
        entry = (archive.read(_SLAVE_MODULE).decode("utf-8", "replace").strip()
                 if _SLAVE_MODULE in files else None)
    return files, entry


def _binary_problems(name: str, path, md: ModelDescription) -> list[str]:
    """Why the FMU at ``path`` cannot be loaded here (else []): no shared library for this
    platform, or a pythonfmu FMU without the Python code its library loads (pythonfmu 0.7
    crashes the process on that instead of failing fmi2Instantiate)."""
    identifier = md.coSimulation.modelIdentifier
    folder = platform_tuple if fmi3_description.is_fmi3(md) else platform
    binary = f"binaries/{folder}/{identifier}{sharedLibraryExtension}"
    try:
        files, entry = archive_files(path)
    except (OSError, zipfile.BadZipFile) as error:
        return [f"component {name!r}: cannot read FMU {path}: {error}"]
    if binary not in files:
        platforms = sorted({f.split("/")[1] for f in files
                            if f.startswith("binaries/") and f.count("/") >= 2 and f.split("/")[2]})
        return [f"component {name!r}: {path} has no binary for this platform ({binary} is "
                f"missing; binaries for: {listing(platforms)}): export or build the FMU for "
                f"{platform}"]
    if not (md.generationTool or "").startswith("PythonFMU"):
        return []
    if entry is None:
        missing = _SLAVE_MODULE
    elif f"resources/{entry}.py" in files or any(f.startswith(f"resources/{entry}/") for f in files):
        return []
    else:
        missing = f"its entry module resources/{entry}.py (named in {_SLAVE_MODULE})"
    return [f"component {name!r}: {path} is a pythonfmu FMU without its Python code ({missing} "
            "is missing), which pythonfmu cannot instantiate: rebuild the FMU"]


def _value_fits(variable, value) -> bool:
    if variable.type == "Real":
        return isinstance(value, (int, float)) and not isinstance(value, bool)
    if variable.type in ("Integer", "Enumeration"):
        return isinstance(value, int) and not isinstance(value, bool) or (
            isinstance(value, float) and value.is_integer())
    if variable.type == "Boolean":  # as the SSD writer accepts it
        return isinstance(value, bool) or (isinstance(value, int) and value in (0, 1))
    return isinstance(value, str)


def binding_problem(component: str, md: ModelDescription, name: str, value,
                    variables: dict | None = None) -> str | None:
    """Why ``component.name = value`` cannot be set on the FMU of model description ``md``
    (no such variable, not settable, wrong type, outside its declared min/max), else None.
    ``variables``: md's variables by name, when the caller has them."""
    if variables is None:
        variables = {v.name: v for v in md.modelVariables}
    variable = variables.get(name)
    identifier = md.coSimulation.modelIdentifier
    arrays = getattr(fmi3_description.layout(md), "arrays", {})
    if variable is None and name in arrays:  # an FMI 3.0 array given all its values
        shape, names = arrays[name]
        if not isinstance(value, (list, tuple)) or len(value) != len(names):
            return (f"parameter {component}.{name} = {value!r}: {name} is an array of shape "
                    f"{'x'.join(map(str, shape))}: give a list of its {len(names)} values "
                    "(row-major), e.g. [1, 2, ...]")
        for element, item in zip(names, value):
            problem = binding_problem(component, md, element, item, variables)
            if problem is not None:
                return problem
        return None
    if variable is None:
        parameters = model_parameters(md)
        return (f"parameter {component}.{name}: {identifier} has no variable {name!r}; "
                f"{suggestion(name, parameters)}its parameters: {listing(parameters)}")
    if variable.causality not in _SETTABLE_CAUSALITIES or variable.variability == "constant":
        return (f"parameter {component}.{name}: variable has causality "
                f"{variable.causality!r} and variability {variable.variability!r}; "
                "only parameters and inputs can be given values")
    if not _value_fits(variable, value):
        return f"parameter {component}.{name} = {value!r}: not a valid {variable.type} value"
    low, high = declared_range(variable)
    if (low is not None and not value >= low) or (high is not None and not value <= high):
        return (f"parameter {component}.{name} = {value!r} is out of range: {identifier} "
                f"declares {range_text(variable)}")
    width = fmi3_description.integer_type(md, variable)
    if width is not None and not (fmi3_description.INTEGER_RANGES[width][0] <= value
                                  <= fmi3_description.INTEGER_RANGES[width][1]):
        low, high = fmi3_description.INTEGER_RANGES[width]
        return (f"parameter {component}.{name} = {value!r} is out of the range {low}..{high} "
                f"of its type {width}")
    return None


def check_system(system: SystemDescription, descriptions: dict[str, ModelDescription]) -> list[str]:
    """All problems of ``system`` given its components' model descriptions (empty: runnable)."""
    problems: list[str] = []
    variables = {name: {v.name: v for v in md.modelVariables} for name, md in descriptions.items()}
    identifiers = {name: md.coSimulation.modelIdentifier for name, md in descriptions.items()}
    known = {c.name for c in system.components}

    def lookup(element, connector, role):
        if element not in known:
            problems.append(f"connection {role} {element}.{connector}: no component {element!r} "
                            f"in the system (components: {', '.join(sorted(known))})")
            return None
        if element not in variables:  # its FMU could not be read: already reported
            return None
        variable = variables[element].get(connector)
        arrays = getattr(fmi3_description.layout(descriptions[element]), "arrays", {})
        if variable is None and connector in arrays:
            problems.append(f"connection {role} {element}.{connector}: an array of shape "
                            f"{'x'.join(map(str, arrays[connector][0]))} connects only to an "
                            "array of the same shape, or element by element "
                            f"({connector}[0], ...)")
        elif variable is None:
            problems.append(f"connection {role} {element}.{connector}: {identifiers[element]} "
                            f"has no variable {connector!r}")
        return variable

    fed: dict[tuple[str, str], str] = {}
    for connection in system.connections:
        start = lookup(connection.start_element, connection.start_connector, "from")
        end = lookup(connection.end_element, connection.end_connector, "to")
        target = (connection.end_element, connection.end_connector)
        if target in fed:
            problems.append(f"input {connection.end_element}.{connection.end_connector} is fed "
                            f"twice: by {fed[target]} and by "
                            f"{connection.start_element}.{connection.start_connector}")
        fed[target] = f"{connection.start_element}.{connection.start_connector}"
        if start is not None and start.causality != "output":
            problems.append(f"connection {connection}: {connection.start_element}."
                            f"{connection.start_connector} has causality {start.causality!r}, "
                            "must be 'output'")
        if end is not None and end.causality != "input":
            problems.append(f"connection {connection}: {connection.end_element}."
                            f"{connection.end_connector} has causality {end.causality!r}, "
                            "must be 'input'")
        if start is not None and end is not None:
            if start.type != end.type:
                problems.append(f"connection {connection}: type {start.type} does not match "
                                f"type {end.type}")
            elif start.type in ("Integer", "Enumeration"):  # FMI 3.0's integer widths
                check = fmi3_description.integer_problem if start.type == "Integer" else \
                    fmi3_description.enumeration_problem
                problem = check(descriptions[connection.start_element], start,
                                descriptions[connection.end_element], end)
                if problem is not None:
                    problems.append(f"connection {connection}: {problem}")
    problems += connection_maps(system, descriptions)[1]  # units converted, or why they cannot be

    for component in system.components:
        if component.name not in variables:
            continue
        table = variables[component.name]
        for name, value in component.parameters.items():
            problem = binding_problem(component.name, descriptions[component.name], name, value,
                                      table)
            if problem is not None:
                problems.append(problem)
    for component, variable in _unfed(system, descriptions, variables, fed):
        if start_value(variable) is None:
            problems.append(f"input {component}.{variable.name} is not connected, the system "
                            "gives it no value and it declares no start value: connect it, "
                            f"bind it in the system or give it one (--set "
                            f"{component}.{variable.name}=VALUE)")
    return problems


def _unfed(system: SystemDescription, descriptions: dict, variables: dict, fed) -> list:
    """(component, variable) of every input that no connection feeds (``fed``: the connected
    (component, input)s) and the system gives no value (itself, or an FMI 3.0 array it
    belongs to as a whole), in component and model order."""
    return [(component.name, variable) for component in system.components
            if component.name in variables
            for variable in variables[component.name].values()
            if variable.causality == "input" and (component.name, variable.name) not in fed
            and variable.name not in component.parameters
            and fmi3_description.array_name(descriptions[component.name], variable.name)
            not in component.parameters]


def unfed_inputs(system: SystemDescription,
                 descriptions: dict[str, ModelDescription]) -> list[str]:
    """"component.input = start" of every input that no connection feeds and the system gives
    no value, which runs at its declared start value (FMI 2.0 requires an input's start
    value; one without is a problem of :func:`check_system`)."""
    variables = {name: {v.name: v for v in md.modelVariables} for name, md in descriptions.items()}
    fed = {(c.end_element, c.end_connector) for c in system.connections}
    return [f"{component}.{variable.name} = {start_value(variable)!r}"
            for component, variable in _unfed(system, descriptions, variables, fed)
            if start_value(variable) is not None]


def checked_model_descriptions(system: SystemDescription) -> dict[str, ModelDescription]:
    """The model descriptions of a system that passes every check; otherwise raise
    SystemDescriptionError listing every problem."""
    descriptions, problems = load_model_descriptions(system)
    problems += check_system(system, descriptions)
    if problems:
        raise SystemDescriptionError(problems, what=f"system {system.name!r} cannot run")
    return descriptions

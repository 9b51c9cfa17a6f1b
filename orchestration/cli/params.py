"""``timoshenko-cosim params``: every parameter of a system, a component or an FMU, as a table.

Everything comes from the model descriptions (names, start values, units, ranges, the
descriptions with the paper's symbols) and the system description (the values a system binds,
which inputs it connects); nothing here imports the blocks. A row is a parameter of a
component, or an input that no connection of the system feeds (a value the system sets, such
as the plant's ``tip_force_disturbance``); a lone FMU's rows are its parameters.

Targets (``TARGET`` on the command line, :func:`target_rows` here):

    paper, baseline, free       a built-in system, every component (FMUs in --fmu-dir)
    plant, controller, actuator a component of the paper's system
    SYSTEM.COMPONENT            a component of a built-in system, e.g. baseline.controller
    FILE.ssd, FILE.ssp          a system file, every component
    FILE.fmu                    one FMU on its own: its parameters and their start values
"""

from __future__ import annotations

import json
import sys
from dataclasses import asdict, dataclass
from pathlib import Path

from ..system.builtin import BUILTIN
from ..system.model_parameters import ABOVE_ZERO, declared_range, declared_unit, start_value
from ..system.suggest import suggestion
from .options import add_fmu_dir_option

#: the default target: the paper's closed loop
DEFAULT_TARGET = "paper"
_FILE_SUFFIXES = (".fmu", ".ssd", ".ssp")
_COLUMNS = ("name", "value", "unit", "range", "kind", "from", "description")

NAME = "params"
HELP = ("list the parameters of a system, a component or an FMU: value, unit, range, "
        "description")
DESCRIPTION = None


class ParamsError(ValueError):
    """A target that names nothing readable (unknown name, missing or unreadable file)."""


@dataclass(frozen=True)
class ParameterRow:
    """One settable value of a component, as its model description and the system state it.

    system       the system's name ('' for a lone FMU)
    component    the component's name in the system (a lone FMU: its model identifier)
    fmu          the model identifier of the component's FMU
    name         the FMU variable name (what --set COMPONENT.NAME=VALUE takes)
    value        the value in the system: its binding if it has one, else ``start``
    start        the FMU's start value (None if it declares none)
    bound        whether ``value`` is the system's binding
    unit         the variable's unit (None: dimensionless without a declared unit)
    min, max     the declared range (None: unbounded on that side)
    type         Real, Integer, Boolean, String or Enumeration
    causality    'parameter', or 'input' for an input no connection feeds
    variability  'fixed' or 'tunable' for a parameter, 'continuous' or 'discrete' for an input
    description  the model description's text (with the paper's symbol)
    """

    system: str
    component: str
    fmu: str
    name: str
    value: object
    start: object
    bound: bool
    unit: str | None
    min: float | int | None
    max: float | int | None
    type: str
    causality: str
    variability: str
    description: str

    @property
    def kind(self) -> str:
        """'fixed' or 'tunable' (a parameter), or 'input' (an unconnected input)."""
        return "input" if self.causality == "input" else self.variability


# ---------------------------------------------------------------------------- reading
def _row(system: str, component: str, md, variable, bindings: dict) -> ParameterRow:
    start = start_value(variable)
    bound = variable.name in bindings
    low, high = declared_range(variable)
    return ParameterRow(
        system=system, component=component, fmu=md.coSimulation.modelIdentifier,
        name=variable.name, value=bindings[variable.name] if bound else start, start=start,
        bound=bound, unit=declared_unit(variable), min=low, max=high, type=variable.type,
        causality=variable.causality,
        variability=variable.variability, description=variable.description or "")


def system_rows(system, descriptions: dict, components=None) -> list[ParameterRow]:
    """The rows of ``system`` (an :class:`~orchestration.system.ssp.SystemDescription`) for the named
    ``components`` (default: all, in the system's order); ``descriptions``: model description
    by component name (:func:`orchestration.system.checks.load_model_descriptions`)."""
    fed = {(c.end_element, c.end_connector) for c in system.connections}
    rows = []
    for component in system.components:
        if components is not None and component.name not in components:
            continue
        md = descriptions[component.name]
        for variable in md.modelVariables:
            unfed_input = (variable.causality == "input"
                           and (component.name, variable.name) not in fed)
            if variable.causality == "parameter" or unfed_input:
                rows.append(_row(system.name, component.name, md, variable,
                                 component.parameters))
    return rows


def fmu_rows(path: Path | str) -> list[ParameterRow]:
    """The parameters of one FMU file with their start values (no system: nothing bound)."""
    from ..system.model_description import (read_description)  # the master's view (of an FMI 3.0 FMU too)

    path = Path(path)
    if not path.is_file():
        raise ParamsError(f"params: FMU file {path} does not exist")
    try:
        md = read_description(path)
    except Exception as error:  # not a zip, no or bad modelDescription.xml, ...
        raise ParamsError(f"params: cannot read the model description of {path}: {error}") from None
    if md.coSimulation is None:
        raise ParamsError(f"params: {path} is not a co-simulation FMU")
    identifier = md.coSimulation.modelIdentifier
    return [_row("", identifier, md, v, {}) for v in md.modelVariables
            if v.causality == "parameter"]


def _described_rows(system, components=None) -> list[ParameterRow]:
    from ..system.checks import load_model_descriptions

    descriptions, problems = load_model_descriptions(system)
    if problems:
        raise ParamsError(f"params: system {system.name!r}: " + "; ".join(problems))
    return system_rows(system, descriptions, components)


def _file_rows(path: Path) -> list[ParameterRow]:
    if path.suffix.lower() == ".fmu":
        return fmu_rows(path)
    from ..system.description import SystemDescriptionError
    from ..system.ssp import opened_system

    if not path.is_file():
        raise ParamsError(f"params: system file {path} does not exist")
    try:  # only model descriptions are read, no FMU code runs: FMUs outside the file are fine
        with opened_system(path, allow_external_fmus=True) as system:
            return _described_rows(system)
    except SystemDescriptionError as error:
        raise ParamsError(f"params: {path}: {error}") from None


def _choices() -> str:
    return (f"a built-in system ({', '.join(BUILTIN)}), a component of the paper's system "
            "(plant, controller, actuator), SYSTEM.COMPONENT (e.g. baseline.controller), "
            "or a .fmu, .ssd or .ssp file")


def _unknown(target: str) -> ParamsError:
    names = [*BUILTIN, "plant", "controller", "actuator"]
    return ParamsError(f"params: unknown target {target!r}; {suggestion(target, names)}"
                       f"valid: {_choices()}")


def target_rows(target: str, fmu_dir: Path | str) -> list[ParameterRow]:
    """The rows for one target (module docstring); ParamsError naming it and the valid ones
    if it names nothing. Built-in systems build missing FMUs into ``fmu_dir``."""
    path = Path(target)
    if path.suffix.lower() in _FILE_SUFFIXES:
        return _file_rows(path)
    if path.is_file():
        raise ParamsError(f"params: {target} is neither an FMU nor a system file (.fmu, .ssd, "
                          f".ssp); valid: {_choices()}")
    system_name, dot, component = target.partition(".")
    if not dot and system_name not in BUILTIN:
        system_name, component = DEFAULT_TARGET, target
    if system_name not in BUILTIN or not target.strip() or (dot and not component):
        raise _unknown(target)
    from ..system.loading import ensure_fmus
    from ..system.builtin import builtin_system

    system = builtin_system(system_name, ensure_fmus(fmu_dir))
    names = [c.name for c in system.components]
    if component and component not in names:
        if target == component:  # a bare name: neither a system nor a paper component
            raise _unknown(target)
        raise ParamsError(f"params: no component {component!r} in the system {system_name!r}; "
                          f"its components: {', '.join(names)}")
    return _described_rows(system, [component] if component else None)


# ---------------------------------------------------------------------------- formatting
def format_value(value) -> str:
    """A value as --set takes it: true/false, integers, reals in their shortest exact form."""
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        text = repr(value)
        return text[:-2] if text.endswith(".0") else text
    return str(value)


def format_range(low, high) -> str:
    """'[a, b]', '>= a', '<= b', '> 0' or '(0, b]' (a min of ABOVE_ZERO), or '' (unbounded)."""
    if low is None and high is None:
        return ""
    if high is None:
        return "> 0" if low == ABOVE_ZERO else f">= {format_value(low)}"
    if low is None:
        return f"<= {format_value(high)}"
    if low == ABOVE_ZERO:
        return f"(0, {format_value(high)}]"
    return f"[{format_value(low)}, {format_value(high)}]"


def _cells(row: ParameterRow) -> tuple[str, ...]:
    description = row.description
    suffix = f" [{row.unit}]"
    if row.unit and description.endswith(suffix):  # the unit has its own column
        description = description[:-len(suffix)]
    return (row.name, format_value(row.value), row.unit or "", format_range(row.min, row.max),
            row.kind, "system" if row.bound else "FMU", description)


def _groups(rows: list[ParameterRow]) -> list[tuple[str, str, list[ParameterRow]]]:
    """(title, model identifier, rows) per component, in order."""
    groups: dict[tuple[str, str], list[ParameterRow]] = {}
    for row in rows:
        groups.setdefault((row.system, row.component), []).append(row)
    return [(f"{system}.{component}" if system else component, members[0].fmu, members)
            for (system, component), members in groups.items()]


def format_table(rows: list[ParameterRow]) -> str:
    """An aligned text table, one block per component."""
    blocks = []
    for title, fmu, members in _groups(rows):
        table = [_COLUMNS, *(_cells(row) for row in members)]
        widths = [max(len(line[i]) for line in table) for i in range(len(_COLUMNS) - 1)]
        lines = ["  " + "  ".join(cell.ljust(width) for cell, width in zip(line, widths))
                 + "  " + line[-1] for line in table]
        blocks.append(f"{title} ({fmu}, {len(members)} values)\n" + "\n".join(lines))
    return "\n\n".join(blocks) + "\n"


def format_markdown(rows: list[ParameterRow]) -> str:
    """The same table in Markdown (docs/model.md holds the paper's), one per component."""
    blocks = []
    for title, fmu, members in _groups(rows):
        lines = [f"**{title}** (`{fmu}`)", "", "| " + " | ".join(_COLUMNS) + " |",
                 "|" + "---|" * len(_COLUMNS)]
        for row in members:
            cells = list(_cells(row))
            cells[0] = f"`{cells[0]}`"
            lines.append("| " + " | ".join(c.replace("|", "\\|") for c in cells) + " |")
        blocks.append("\n".join(lines))
    return "\n\n".join(blocks) + "\n"


def rows_json(rows: list[ParameterRow]) -> str:
    """The rows as a JSON list of objects (the fields of :class:`ParameterRow`, plus kind)."""
    return json.dumps([{**asdict(row), "kind": row.kind} for row in rows], indent=1)


# ---------------------------------------------------------------------------- command line
def add_arguments(parser) -> None:
    parser.add_argument("target", nargs="*", metavar="TARGET",
                        help=f"what to list (default {DEFAULT_TARGET}): {_choices()}")
    output = parser.add_mutually_exclusive_group()
    output.add_argument("--json", action="store_true", help="a JSON list of objects")
    output.add_argument("--markdown", action="store_true", help="Markdown tables")
    add_fmu_dir_option(parser)


def run(args) -> int:
    """The ``params`` subcommand."""
    import subprocess

    rows = []
    try:
        for target in args.target or [DEFAULT_TARGET]:
            rows += target_rows(target, args.fmu_dir)
    except ParamsError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    except subprocess.CalledProcessError as error:  # ensure_fmus: the build failed
        print(f"error: params: building the FMUs into {args.fmu_dir} failed ({error})",
              file=sys.stderr)
        return 1
    if args.json:
        text = rows_json(rows) + "\n"
    elif args.markdown:
        text = format_markdown(rows)
    else:
        text = format_table(rows)
        if any(row.system for row in rows):
            text += "\nchange a value: timoshenko-cosim run SYSTEM --set COMPONENT.NAME=VALUE\n"
    return _write(text)


def _write(text: str) -> int:
    """Print ``text`` (a reader that stops early, ``params | head``, is no error: the console
    script's stdout drops what a closed pipe cannot take, orchestration.cli.main)."""
    sys.stdout.write(text)
    return 0

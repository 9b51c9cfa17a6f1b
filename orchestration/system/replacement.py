"""Swapping a component's FMU for one that does not match the system name for name.

The published interface is "the outputs a block uses, same names"; an export from another tool
often reads only a subset of the measurements, names its parameters its own way (``varrho1``
for ``varrho[1]``) or its inputs differently (``y_meas`` for ``theta``). For each replaced
component (and only those; the others keep the strict checks of :mod:`.checks`):

1. a rename map (``--map controller.theta=y_meas``: the system's connector or parameter
   ``theta`` of ``controller`` is the replacement's variable ``y_meas``) renames first;
2. connections into inputs the replacement does not have, and bindings of parameters it does
   not have, are dropped: its own defaults apply (one :class:`ReplacementWarning` lists them);
3. an input of the replacement that no connection feeds keeps its start value, written into
   the system as a binding so that the recorded ``system.ssp`` states it (listed in the same warning).

The loop cannot run, and a :class:`~orchestration.system.ssp.SystemDescriptionError` lists every
problem at once (with those of :func:`~orchestration.system.checks.check_system`: unit, causality and
type mismatches), when an input is left unfed without a start value, when an output that
another block reads is missing, or when a map entry names a connector the system does not have
or a variable the replacement does not have (with "did you mean" suggestions).
"""

from __future__ import annotations

import dataclasses
import warnings
from pathlib import Path

from .checks import check_system, load_model_descriptions
from .model_parameters import start_value
# the options' parsing (re-exported: replacement.parse_map, ... keep working)
from .description import Connection, SystemDescription, SystemDescriptionError
from .overrides import parse_map, parse_replacements, split_sides  # noqa: F401
from .suggest import listing as _names, suggestion as _suggest


class ReplacementWarning(UserWarning):
    """What adapting the system to a replacement FMU dropped or left at its start value."""


def rename_parameters(values: dict[str, dict],
                      renames: dict[str, dict[str, str]]) -> dict[str, dict]:
    """Parameter overrides {component: {name: value}} under the map's renames (the system's
    names; a name the map does not rename is the replacement's own)."""
    return {component: {renames.get(component, {}).get(name, name): value
                        for name, value in assignments.items()}
            for component, assignments in values.items()}


#: a type-correct value for an input already reported as unfed, so the checks do not repeat it
_PLACEHOLDERS = {"Real": 0.0, "Integer": 0, "Enumeration": 0, "Boolean": False}


class _Adapter:
    """Adapts one system to its replaced components; collects problems and what it dropped."""

    def __init__(self, system: SystemDescription, replaced: dict[str, str], renames, overrides):
        self.system, self.replaced, self.renames = system, replaced, renames
        self.overrides = overrides
        self.problems: list[str] = []
        self.dropped: dict[str, list[Connection]] = {}   # component -> connections dropped
        self.unbound: dict[str, list[str]] = {}          # component -> bindings dropped
        self.started: dict[str, list[str]] = {}          # component -> inputs at their start
        self.connections = list(system.connections)
        self.parameters = {c.name: dict(c.parameters) for c in system.components}
        # reported here already, so left out of check_system: these connections, and these
        # (component, input)s get a placeholder value instead of "not connected"
        self.unchecked: list[Connection] = []
        self.placeholders: set[tuple[str, str]] = set()

    def run(self) -> SystemDescription:
        known = [c.name for c in self.system.components]
        for name, path in self.replaced.items():
            if name not in known:
                self.problems.append(f"--replace {name}={path}: no component {name!r} in system "
                                     f"{self.system.name!r}; {_suggest(name, known)}"
                                     f"components: {_names(known)}")
        for name in self.renames:
            if name not in self.replaced:
                self.problems.append(f"--map {name}.*: component {name!r} is not replaced; --map "
                                     "renames the connectors and parameters of replaced "
                                     f"components only (replaced: {_names(self.replaced)})")
        components = [dataclasses.replace(c, source=str(Path(self.replaced[c.name]).resolve()))
                      if c.name in self.replaced else c for c in self.system.components]
        swapped = dataclasses.replace(self.system, components=components)
        descriptions, unreadable = load_model_descriptions(swapped)
        self.problems += unreadable
        adapted = [n for n in self.replaced if n in descriptions]
        for name in adapted:
            self._rename(name, descriptions[name])
        for name in adapted:
            self._drop(name, descriptions[name])
        for name in adapted:
            self._require_outputs(name, descriptions[name])
            self._feed_inputs(name, descriptions[name])
        result = self._system(swapped, self.connections, self.parameters)
        self.problems += check_system(self._checked(swapped, descriptions), descriptions)
        if self.problems:
            raise SystemDescriptionError(self.problems, what=f"system {self.system.name!r} cannot "
                                         "run with the replacement(s)")
        self._warn()
        return result

    @staticmethod
    def _system(swapped, connections, parameters) -> SystemDescription:
        components = [dataclasses.replace(c, parameters=parameters[c.name])
                      for c in swapped.components]
        return dataclasses.replace(swapped, components=components, connections=connections)

    def _checked(self, swapped, descriptions) -> SystemDescription:
        """The adapted system with the overrides, without what is reported already, for
        check_system."""
        parameters = {n: {**p, **self.overrides.get(n, {})} for n, p in self.parameters.items()}
        for component, name in self.placeholders:
            md = descriptions.get(component)
            variables = {v.name: v for v in md.modelVariables} if md is not None else {}
            if name in variables:
                parameters[component][name] = _PLACEHOLDERS.get(variables[name].type, "")
        return self._system(swapped, [c for c in self.connections if c not in self.unchecked],
                            parameters)

    @staticmethod
    def _identifier(md) -> str:
        return md.coSimulation.modelIdentifier

    def _rename(self, name: str, md) -> None:
        """Apply the map of component ``name``, checking both sides of each entry."""
        renames = self.renames.get(name, {})
        if not renames:
            return
        connectors = ({c.start_connector for c in self.connections if c.start_element == name}
                      | {c.end_connector for c in self.connections if c.end_element == name})
        bound = set(self.parameters[name])
        variables = [v.name for v in md.modelVariables]
        for old, new in renames.items():
            if old not in connectors | bound:
                self.problems.append(
                    f"--map {name}.{old}={new}: the system has no connector or parameter "
                    f"{old!r} of {name!r}; {_suggest(old, connectors | bound)}(connectors: "
                    f"{_names(connectors)}; parameters: {_names(bound)})")
            if new not in variables:
                self.problems.append(
                    f"--map {name}.{old}={new}: {self._identifier(md)} has no variable {new!r}; "
                    f"{_suggest(new, variables)}(its variables: {_names(variables)})")

        def renamed(connection: Connection) -> Connection:
            if connection.start_element == name and connection.start_connector in renames:
                connection = dataclasses.replace(
                    connection, start_connector=renames[connection.start_connector])
            if connection.end_element == name and connection.end_connector in renames:
                connection = dataclasses.replace(
                    connection, end_connector=renames[connection.end_connector])
            return connection

        self.connections = [renamed(c) for c in self.connections]
        parameters = {}
        for old, value in self.parameters[name].items():
            new = renames.get(old, old)
            if new in parameters:
                self.problems.append(f"--map {name}.{old}={new}: {name}.{new} would be bound "
                                     "twice (the system binds both names)")
            parameters[new] = value
        self.parameters[name] = parameters

    def _drop(self, name: str, md) -> None:
        """Drop the connections into variables and the bindings the replacement does not have."""
        variables = {v.name for v in md.modelVariables}
        into = [c for c in self.connections if c.end_element == name]
        self.dropped[name] = [c for c in into if c.end_connector not in variables]
        self.connections = [c for c in self.connections if c not in self.dropped[name]]
        self.unbound[name] = [p for p in self.parameters[name] if p not in variables]
        for parameter in self.unbound[name]:
            del self.parameters[name][parameter]

    def _require_outputs(self, name: str, md) -> None:
        outputs = [v.name for v in md.modelVariables if v.causality == "output"]
        variables = {v.name for v in md.modelVariables}
        unused = set(outputs) - {c.start_connector for c in self.connections
                                 if c.start_element == name}
        for c in self.connections:
            if c.start_element == name and c.start_connector not in variables:
                self.problems.append(
                    f"output {name}.{c.start_connector}, which {c.end_element} reads "
                    f"({c}), is missing: {self._identifier(md)} has no variable "
                    f"{c.start_connector!r}; {_suggest(c.start_connector, unused)}(its outputs: "
                    f"{_names(outputs)}; --map {name}.{c.start_connector}=OUTPUT renames)")
                self.unchecked.append(c)
                if c.end_element in self.parameters:
                    self.placeholders.add((c.end_element, c.end_connector))

    def _feed_inputs(self, name: str, md) -> None:
        """Bind the start value of every input no connection feeds; report those without."""
        fed = ({c.end_connector for c in self.connections if c.end_element == name}
               | set(self.overrides.get(name, {})))
        lacking = {c.end_connector for c in self.dropped[name]}
        for variable in md.modelVariables:
            if (variable.causality != "input" or variable.name in fed
                    or variable.name in self.parameters[name]):
                continue
            start = start_value(variable)
            if start is None:
                self.problems.append(
                    f"input {name}.{variable.name} of {self._identifier(md)} is fed by no "
                    "connection and has no start value; connect it with --map "
                    f"{name}.CONNECTOR={variable.name} (the system's connectors into {name} "
                    f"that {self._identifier(md)} lacks: {_names(lacking)}) or give it a value "
                    f"with --set {name}.{variable.name}=VALUE")
                self.placeholders.add((name, variable.name))
            else:
                self.parameters[name][variable.name] = start
                self.started.setdefault(name, []).append(f"{name}.{variable.name} = {start!r}")

    def _warn(self) -> None:
        parts = []
        for name in self.replaced:
            dropped = ([str(c) for c in self.dropped.get(name, [])]
                       + [f"{name}.{p}" for p in self.unbound.get(name, [])])
            if dropped:
                parts.append(f"--replace {name}: dropped (no such variable in "
                             f"{Path(self.replaced[name]).name}; its own defaults apply; "
                             f"--map {name}.NAME=VARIABLE renames): " + ", ".join(dropped))
            if self.started.get(name):
                parts.append(f"--replace {name}: inputs fed by no connection keep their start "
                             "values: " + ", ".join(self.started[name]))
        if parts:
            warnings.warn("; ".join(parts), ReplacementWarning, stacklevel=4)


def replace_components(system: SystemDescription, replace: dict | list | None,
                       map: dict | list | None = None,
                       overrides: dict[str, dict] | None = None) -> SystemDescription:
    """The system with component FMUs swapped and adapted to them (module docstring).

    replace  {"actuator": "path/Other.fmu"} or ["actuator=path/Other.fmu"]
    map      {"controller.theta": "y_meas"} or ["controller.theta=y_meas"]: the system's
             connector or parameter ``theta`` of ``controller`` is the replacement's ``y_meas``
    overrides  {component: {name: value}}: the values the run will set (in the replacements'
             names), checked with the rest; an input they give a value needs no connection
    Returns a new SystemDescription (``system`` is not changed); raises SystemDescriptionError
    listing every problem, ValueError for a malformed entry.
    """
    replaced, renames = parse_replacements(replace), parse_map(map)
    if not replaced and not renames:
        return system
    return _Adapter(system, replaced, renames, overrides or {}).run()

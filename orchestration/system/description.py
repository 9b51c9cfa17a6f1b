"""The system description model: a co-simulation system as the master sees it, and the error
every reader and check raises.

A :class:`SystemDescription` holds what the master needs and nothing of the blocks' internals:
components (:class:`Component`: name, FMU file, parameter values), connections
(:class:`Connection`, with their :class:`LinearTransformation`) and the default experiment.
``ssp`` reads and writes it as SSP 1.0; the built-in systems and a lone FMU build it directly.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from .units import Unit


class SystemDescriptionError(Exception):
    """A system description that cannot be read or does not fit its FMUs; ``problems`` lists
    every problem found."""

    def __init__(self, problems: list[str], what: str = "system description"):
        self.problems = list(problems)
        super().__init__(f"{what}: {len(self.problems)} problem(s):\n  - " + "\n  - ".join(self.problems))


@dataclass
class Component:
    """One FMU instance of a system.

    name        instance name (unique in the system)
    source      path of the ``.fmu`` file (absolute, or relative to the system's base folder)
    parameters  FMU variable name -> value (float, int, bool or str) applied before initialization
    """

    name: str
    source: str
    parameters: dict[str, object] = field(default_factory=dict)


@dataclass(frozen=True)
class LinearTransformation:
    """``ssc:LinearTransformation`` of a connection: end = factor * start + offset."""

    factor: float = 1.0
    offset: float = 0.0


@dataclass(frozen=True)
class Connection:
    """``start_element.start_connector`` (an output) feeds ``end_element.end_connector`` (an input).

    transformation            applied to the value on its way (after any unit conversion)
    suppress_unit_conversion  pass the value on in the start connector's unit
    """

    start_element: str
    start_connector: str
    end_element: str
    end_connector: str
    transformation: LinearTransformation | None = None
    suppress_unit_conversion: bool = False

    def __str__(self) -> str:
        return f"{self.start_element}.{self.start_connector} -> {self.end_element}.{self.end_connector}"


@dataclass
class SystemDescription:
    """A co-simulation system: components, connections, default experiment.

    base_dir    folder that relative component sources are resolved against
    units       the system's own unit definitions (``<ssd:Units>``), by name; an FMU's
                UnitDefinitions take precedence for its own connectors
    step        the communication step [s] its default experiment gives (libcosim's OSP
                annotation; a lone FMU's stepSize), or None: a run's default step then
    """

    name: str
    components: list[Component]
    connections: list[Connection]
    description: str = ""
    start_time: float = 0.0
    stop_time: float | None = None
    base_dir: Path = field(default_factory=Path.cwd)
    units: dict[str, Unit] = field(default_factory=dict)
    step: float | None = None

    def component(self, name: str) -> Component:
        for component in self.components:
            if component.name == name:
                return component
        raise KeyError(f"no component {name!r} in system {self.name!r}; "
                       f"components: {', '.join(c.name for c in self.components)}")

    def fmu_path(self, component: Component) -> Path:
        path = Path(component.source)
        return path if path.is_absolute() else (self.base_dir / path)

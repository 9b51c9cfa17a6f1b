"""Master algorithms: the static schedule of one communication step.

The master splits a run the way libcosim splits ``algorithm`` from ``execution`` and
``observer``: a *master algorithm* (this module) decides, once before the run, what one
communication step does - which blocks step in which order and in which order the connected
values are exchanged at each communication point; the *execution* (``orchestration.master.stepping``:
the compiled C loop and the Python loop) runs that schedule step after step with no decision
left; the *observers* (``orchestration.master.recording``, ``orchestration.master.envelope``) look at the
values at the recording points.

The execution's loop has one shape: at every communication point t_k the exchange (each entry
an fmi2GetReal of a block's connected outputs into value slots, or an fmi2SetReal of slots into
a block's inputs, in schedule order), then fmi2DoStep of every block from t_k to t_{k+1}. Every
block steps on inputs set before any doStep, so the order of the doSteps fixes the order of the
calls, not the results; the exchange order decides which inputs see values of the current
point (an output read after the inputs it depends on directly were set) and which the previous
point's (one step of delay).

A new static-schedule algorithm is one :class:`MasterAlgorithm` subclass with a ``name``, a
``description`` and an :meth:`~MasterAlgorithm.exchange`, registered with :func:`register`;
``--algorithm`` (alias ``--ordering``), the API's ``algorithm=``, the sweep SPEC's ``algorithm``
(``ordering``) and docs/numerics.md's table take their choices from
:data:`ALGORITHMS`. A loop of another shape (blocks stepped one after the other with an
exchange between them, iterated steps, step rejection) is a new executor in
``orchestration.master.stepping`` (and ``stepping.c``), not an algorithm; its schedule names it by
its ``shape``. :class:`Sequential` is one: the blocks one after the other, the schedule of
the one-FMU container (``orchestration.export.container``), run by ``stepping.SequentialExecutor``.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import ClassVar

from ..system.description import SystemDescription, SystemDescriptionError

#: one exchange call: (component, "get" | "set", [(variable, value slot), ...])
Exchange = tuple[str, str, list[tuple[str, int]]]


@dataclass(frozen=True)
class Slots:
    """The value slots of a system: one per connected output; every connection copies its
    start's slot into its end.

    of_output  (component, output) -> slot
    of_input   (component, input) -> the slot it is fed from
    """

    of_output: dict[tuple[str, str], int]
    of_input: dict[tuple[str, str], int]

    @classmethod
    def of(cls, system: SystemDescription) -> "Slots":
        """Slots numbered in the order of the system's connections."""
        of_output: dict[tuple[str, str], int] = {}
        for c in system.connections:
            of_output.setdefault((c.start_element, c.start_connector), len(of_output))
        of_input = {(c.end_element, c.end_connector): of_output[(c.start_element, c.start_connector)]
                    for c in system.connections}
        return cls(of_output, of_input)

    def outputs_of(self, component: str) -> list[tuple[str, int]]:
        return [(var, slot) for (comp, var), slot in self.of_output.items() if comp == component]

    def inputs_of(self, component: str) -> list[tuple[str, int]]:
        return [(var, slot) for (comp, var), slot in self.of_input.items() if comp == component]


@dataclass(frozen=True)
class Schedule:
    """What a master algorithm gives the execution.

    step_order  component names, in the order of their fmi2DoStep calls
    exchange    the exchange at each communication point, :data:`Exchange` entries in order
    slots       the value slots the exchange reads and writes (:class:`Slots`)
    shape       the executor's loop: "exchange-then-step" (the exchange, then every doStep)
                or "sequential" (per block in step order: its sets, its doStep, its gets)
    """

    step_order: list[str]
    exchange: list[Exchange]
    slots: Slots
    shape: str = "exchange-then-step"


class MasterAlgorithm(ABC):
    """A static schedule for a system: built once from the system and the blocks' model
    descriptions, the same at every communication point."""

    #: the name ``--algorithm`` and the API's ``algorithm=`` (``RunOptions.algorithm``) take
    name: ClassVar[str]
    #: one line for the help text and docs/numerics.md
    description: ClassVar[str]
    #: whether its loop can extrapolate the inputs (``RunOptions.extrapolation``)
    extrapolates: ClassVar[bool] = True
    #: whether its loop can roll the blocks back for corrector passes (``RunOptions.corrections``)
    corrects: ClassVar[bool] = True

    def schedule(self, system: SystemDescription, descriptions: dict) -> Schedule:
        """The schedule of ``system`` (``descriptions``: component -> fmpy model description)."""
        slots = Slots.of(system)
        return Schedule(self.step_order(system), self.exchange(system, descriptions, slots), slots)

    def step_order(self, system: SystemDescription) -> list[str]:
        """The order of the doSteps: the system's component order."""
        return [c.name for c in system.components]

    @abstractmethod
    def exchange(self, system: SystemDescription, descriptions: dict,
                 slots: Slots) -> list[Exchange]:
        """The exchange at a communication point; raise SystemDescriptionError for a system
        the algorithm cannot schedule."""


#: name -> algorithm class, in the order the choices are listed
ALGORITHMS: dict[str, type[MasterAlgorithm]] = {}


def register(cls: type[MasterAlgorithm]) -> type[MasterAlgorithm]:
    """Add ``cls`` to :data:`ALGORITHMS` under its ``name`` (a class decorator)."""
    if not (isinstance(getattr(cls, "name", None), str) and cls.name):
        raise ValueError(f"master algorithm {cls.__name__} has no name")
    if cls.name in ALGORITHMS and ALGORITHMS[cls.name] is not cls:
        raise ValueError(f"a master algorithm named {cls.name!r} is registered already "
                         f"({ALGORITHMS[cls.name].__name__})")
    ALGORITHMS[cls.name] = cls
    return cls


def names() -> tuple[str, ...]:
    """The registered algorithms' names: the choices of ``RunOptions.algorithm``."""
    return tuple(ALGORITHMS)


def named(name: str) -> MasterAlgorithm:
    """The registered algorithm ``name``; ValueError naming the choices otherwise."""
    if name not in ALGORITHMS:
        raise ValueError(f"ordering = {name!r}; allowed: {', '.join(ALGORITHMS)}")
    return ALGORITHMS[name]()


@register
class GaussSeidel(MasterAlgorithm):
    """Values exchanged in the dependency order read from the model descriptions
    (``<Outputs>`` dependencies): an output is read only after every input it depends on
    directly has been set, so direct-feedthrough blocks see the current values
    (measurements -> controller -> actuator -> plant within one point). A cycle of direct
    dependencies is an algebraic loop, reported before anything runs."""

    name = "gauss-seidel"
    description = ("exchange in dependency order: a direct feedthrough passes the current "
                   "values on within the step")

    def exchange(self, system, descriptions, slots):
        successors = _variable_graph(system, descriptions, slots)
        sequence = _topological_order(successors, [c.name for c in system.components])
        if len(sequence) < len(successors):
            raise SystemDescriptionError(
                [_describe_loop(successors, set(successors) - set(sequence))],
                what=f"system {system.name!r} has an algebraic loop")
        schedule: list[Exchange] = []
        for kind, (comp, var) in sequence:
            slot = slots.of_output[(comp, var)] if kind == "get" else slots.of_input[(comp, var)]
            if schedule and schedule[-1][0] == comp and schedule[-1][1] == kind:
                schedule[-1][2].append((var, slot))
            else:
                schedule.append((comp, kind, [(var, slot)]))
        return schedule


@register
class Jacobi(MasterAlgorithm):
    """Every connected output read first, then every input set: each direct feedthrough adds
    one step of delay, as in masters that step all blocks in parallel (libcosim, ecos)."""

    name = "jacobi"
    description = ("read every output, then set every input: one step of delay per direct "
                   "feedthrough, as in parallel masters")

    def exchange(self, system, descriptions, slots):
        order = [c.name for c in system.components]
        gets = [(name, "get", slots.outputs_of(name)) for name in order]
        sets = [(name, "set", slots.inputs_of(name)) for name in order]
        return [entry for entry in gets + sets if entry[2]]


@register
class Sequential(MasterAlgorithm):
    """The blocks one after the other in the system's component order, each on the values
    just produced by the blocks before it: set its inputs, doStep, read its outputs (the
    sequential mode of fmu-manipulation-toolbox's FMU container, ``orchestration.export.container``).
    A block stepped later integrates over [t_k, t_k+1] on outputs already at t_k+1. The
    exchange at the start is the same sweep without the doSteps (each block's inputs set, its
    outputs read, in component order), as the container initializes its blocks; a block
    whose inputs come from later blocks (the plant) starts on their start values."""

    name = "sequential"
    description = ("the blocks one after the other, each stepped on the outputs just produced "
                   "(the schedule of the one-FMU container; Python stepping only)")
    extrapolates = False  # its executor, like the container, holds the values
    corrects = False  # and steps each block once

    def schedule(self, system, descriptions):
        slots = Slots.of(system)
        order = self.step_order(system)
        return Schedule(order, self.exchange(system, descriptions, slots), slots,
                        shape="sequential")

    def exchange(self, system, descriptions, slots):
        entries = []
        for name in self.step_order(system):
            entries += [(name, "set", slots.inputs_of(name)), (name, "get", slots.outputs_of(name))]
        return [entry for entry in entries if entry[2]]


def exchange_schedule(system: SystemDescription, descriptions: dict, ordering: str):
    """(exchange, slot of each connected output) of the registered algorithm ``ordering``."""
    schedule = named(ordering).schedule(system, descriptions)
    return schedule.exchange, schedule.slots.of_output


def inputs_read_later(exchange: list[Exchange], descriptions: dict) -> set[tuple[str, str]]:
    """The (component, input)s of ``exchange`` that an output read after their set in the same
    exchange depends on directly (the model descriptions' output dependencies, all inputs where
    undeclared): the direct feedthroughs that pass this point's values on (Gauss-Seidel's
    measurements -> controller -> actuator -> plant). Every other input's set can move to the
    end of the exchange without changing a value read in it."""
    dependencies = {name: output_dependencies(md) for name, md in descriptions.items()}
    read_later = set()
    for i, (component, kind, items) in enumerate(exchange):
        if kind != "set":
            continue
        later = set()
        for other, other_kind, other_items in exchange[i + 1:]:
            if other == component and other_kind == "get":
                for output, _ in other_items:
                    later |= dependencies[component].get(output, set())
        read_later |= {(component, variable) for variable, _ in items if variable in later}
    return read_later


def output_dependencies(md) -> dict[str, set[str]]:
    """output name -> names of the inputs it depends on directly (all inputs when undeclared)."""
    inputs = {v.name for v in md.modelVariables if v.causality == "input"}
    result = {}
    for unknown in md.outputs:
        if unknown.dependencies is None:
            result[unknown.variable.name] = set(inputs)
        else:
            result[unknown.variable.name] = {d.name for d in unknown.dependencies if d.name in inputs}
    return result


def _variable_graph(system, descriptions, slots: Slots) -> dict:
    """("get", output) -> the ("set", input)s it feeds; ("set", input) -> the ("get", output)s
    of connected outputs of the same block that depend on it directly."""
    dependencies = {name: output_dependencies(md) for name, md in descriptions.items()}
    successors = {("get", k): [] for k in slots.of_output}
    successors.update({("set", k): [] for k in slots.of_input})
    for c in system.connections:
        successors[("get", (c.start_element, c.start_connector))].append(
            ("set", (c.end_element, c.end_connector)))
    for (comp, var) in slots.of_input:
        for (out_comp, out_var) in slots.of_output:
            if out_comp == comp and var in dependencies[comp].get(out_var, ()):
                successors[("set", (comp, var))].append(("get", (out_comp, out_var)))
    return successors


def _topological_order(successors: dict, order: list[str]) -> list:
    """Kahn's algorithm over ``successors``; among the ready nodes keep to the current block
    and kind (to batch the calls), then gets first, then the component ``order``."""
    indegree = {node: 0 for node in successors}
    for node in successors:
        for succ in successors[node]:
            indegree[succ] += 1
    ready = [node for node in successors if indegree[node] == 0]
    sequence = []
    rank = {name: i for i, name in enumerate(order)}
    while ready:
        last = sequence[-1] if sequence else None

        def priority(node):
            same = last is not None and node[0] == last[0] and node[1][0] == last[1][0]
            return (not same, node[0] != "get", rank[node[1][0]])
        ready.sort(key=priority)
        node = ready.pop(0)
        sequence.append(node)
        for succ in successors[node]:
            indegree[succ] -= 1
            if indegree[succ] == 0:
                ready.append(succ)
    return sequence


def _describe_loop(successors, remaining) -> str:
    """A readable cycle through the nodes Kahn's algorithm could not schedule: each of them has
    a predecessor among them, so walking predecessors must close a cycle."""
    predecessors = {node: [p for p in remaining if node in successors[p]] for node in remaining}
    path, seen, node = [], set(), sorted(remaining)[0]
    while node not in seen:
        seen.add(node)
        path.append(node)
        node = predecessors[node][0]
    cycle = path[path.index(node):][::-1]
    cycle.append(cycle[0])
    return "direct-feedthrough cycle: " + " -> ".join(f"{c}.{v}" for _, (c, v) in cycle)

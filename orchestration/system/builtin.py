"""The built-in systems as data: the paper's closed loop, the baseline loop and the free arm.

Each entry of :data:`SYSTEMS` names its components' FMUs by model identifier (``<identifier>.fmu``
in the FMU folder, as ``timoshenko-cosim build`` writes them: docs/extending.md "A block"), the
chain its signals take, and the paper's Section 4 values as parameter bindings, so that the
``.ssd`` states the whole scenario. :func:`builtin_system` makes the
:class:`~orchestration.system.ssp.SystemDescription`; its connections are read off the FMUs' model
descriptions, name to name along the chain (the published names: fmus/interface.py).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from .defaults import STOP_TIME, THETA_D
from .description import Component, Connection, SystemDescription, SystemDescriptionError
from .suggest import listing, suggestion

#: the boundary actuation channels i = 1, 2, 3, the names of the actuator's outputs tau_i and of
#: the plant's inputs (fmus/interface.py; tests/system/test_systems.py checks them against the FMUs)
CHANNELS = ("tip_force", "tip_moment", "hub_torque")
DISTURBANCE_INPUTS = tuple(f"{c}_disturbance" for c in CHANNELS)

PAPER_PLANT = {
    "EI": 10.0, "arm_length": 1.0, "I_rho": 1.0, "J": 0.1, "M": 2.0, "rho": 1.0, "K": 2.0,
    "I_h": 1.0, "theta_initial": THETA_D + 0.1, "theta_dot_initial": 0.0,
    "gamma_tip_initial": 0.5, "alpha_tip_initial": 0.5, "paper_disturbances": True,
    # no external disturbance beyond the paper's built-in d1-d3
    **{name: 0.0 for name in DISTURBANCE_INPUTS},
}

PAPER_ACTUATOR = {}
for _channel, _right, _left, _eff in zip(CHANNELS, (0.5, 0.1, 0.3), (-0.3, -0.1, -0.3),
                                         (0.2, 0.5, 0.3)):
    PAPER_ACTUATOR.update({
        f"{_channel}_slope": 1.5, f"{_channel}_right_crossing": _right,
        f"{_channel}_left_crossing": _left, f"{_channel}_failure_time": 1.0,
        f"{_channel}_effectiveness": _eff,
    })

_GAINS = {"k": 30.0, "k1": 55.0, "k2": 150.0, "k3": 300.0, "k4": 1.0, "theta_d": THETA_D}
PAPER_ADAPTIVE = {**_GAINS, **{f"phi[{i}]": 0.001 for i in (1, 2, 3)},
                  **{f"varphi[{i}]": 0.001 for i in (1, 2, 3)}, "omega": 1.5}
PAPER_BASELINE = {**_GAINS, "varrho[1]": 0.5, "varrho[2]": 0.5, "varrho[3]": 1.0}

_LOOP = ("Flexible Timoshenko arm under {law}, through actuators with backlash that lose "
         "80/50/70 % of their effectiveness at 1 s (Zhao et al., Automatica 2021, Section 4)")


@dataclass(frozen=True)
class BuiltinSystem:
    """A built-in system as data.

    description  the system's description (in its ``.ssd``)
    components   component name -> model identifier of its FMU, in the order of their doSteps
    chain        component names in the order the signals flow (a loop ends where it starts):
                 each output of one feeds the input of the same name on the next
    bindings     component name -> {variable: value}, the system's parameter bindings
    renames      component name -> {variable: the name it has on the chain}, for a block whose
                 variables go by other names (a sensor cannot name its inputs as its outputs)
    """

    description: str
    components: dict[str, str]
    chain: tuple[str, ...] = ()
    bindings: dict[str, dict] = field(default_factory=dict)
    renames: dict[str, dict[str, str]] = field(default_factory=dict)


_LOOP_COMPONENTS = {"plant": "TimoshenkoArm", "controller": "AdaptiveFTC",
                    "actuator": "FaultyActuator"}
_LOOP_CHAIN = ("plant", "controller", "actuator", "plant")

#: the built-in systems by name
SYSTEMS: dict[str, BuiltinSystem] = {
    "paper": BuiltinSystem(
        _LOOP.format(law="the proposed boundary adaptive fault-tolerant control"),
        _LOOP_COMPONENTS, _LOOP_CHAIN,
        {"plant": PAPER_PLANT, "controller": PAPER_ADAPTIVE, "actuator": PAPER_ACTUATOR}),
    "baseline": BuiltinSystem(
        _LOOP.format(law="the baseline control of eqs 67-69"),
        {**_LOOP_COMPONENTS, "controller": "BaselineController"}, _LOOP_CHAIN,
        {"plant": PAPER_PLANT, "controller": PAPER_BASELINE, "actuator": PAPER_ACTUATOR}),
    "free": BuiltinSystem(
        "Free vibration of the flexible Timoshenko arm: no control, the paper's disturbances "
        "(Zhao et al., Automatica 2021, Fig. 4)",
        {"plant": "TimoshenkoArm"},
        bindings={"plant": {**PAPER_PLANT, **{name: 0.0 for name in CHANNELS}}}),  # tau = 0
}

BUILTIN = tuple(SYSTEMS)


def model_identifiers() -> tuple[str, ...]:
    """The model identifiers of the FMUs the built-in systems run, each once."""
    return tuple(dict.fromkeys(identifier for entry in SYSTEMS.values()
                               for identifier in entry.components.values()))


def builtin_system(name: str, fmu_dir: Path | str, stop_time: float = STOP_TIME) -> SystemDescription:
    """The built-in system ``name`` (a key of :data:`SYSTEMS`) over the FMUs in ``fmu_dir``;
    SystemDescriptionError if the FMUs of a chained component cannot be read."""
    if name not in SYSTEMS:
        raise ValueError(f"system = {name!r} is not a built-in system; built-in: "
                         f"{', '.join(SYSTEMS)}")
    entry = SYSTEMS[name]
    fmu_dir = Path(fmu_dir).resolve()
    system = SystemDescription(
        name=name, description=entry.description,
        components=[Component(component, str(fmu_dir / f"{identifier}.fmu"),
                              dict(entry.bindings.get(component, {})))
                    for component, identifier in entry.components.items()],
        connections=[], stop_time=stop_time, base_dir=fmu_dir)
    if entry.chain:
        system.connections = chain_connections(entry, _read_descriptions(system))
    return system


def _read_descriptions(system: SystemDescription) -> dict:
    from .checks import load_model_descriptions

    descriptions, problems = load_model_descriptions(system)
    if problems:
        raise SystemDescriptionError(problems, what=f"built-in system {system.name!r}")
    return descriptions


def chain_connections(entry: BuiltinSystem, descriptions: dict) -> list[Connection]:
    """The connections along ``entry``'s chain: each output of a component to the input of the
    same name (after ``entry.renames``) on the next, in the order of the chain and of the
    outputs in the model description (``descriptions``: component -> fmpy model description).
    SystemDescriptionError for a link that connects nothing."""
    connections, problems = [], []
    for start, end in zip(entry.chain, entry.chain[1:]):
        inputs = {_chain_name(entry, end, v.name): v.name
                  for v in descriptions[end].modelVariables if v.causality == "input"}
        link = [Connection(start, v.name, end, inputs[_chain_name(entry, start, v.name)])
                for v in descriptions[start].modelVariables
                if v.causality == "output" and _chain_name(entry, start, v.name) in inputs]
        if not link:
            problems.append(f"no output of {start} ({entry.components[start]}) has the name of "
                            f"an input of {end} ({entry.components[end]})")
        connections += link
    if problems:
        raise SystemDescriptionError(problems, what=f"the chain {' -> '.join(entry.chain)}")
    return connections


def _chain_name(entry: BuiltinSystem, component: str, variable: str) -> str:
    return entry.renames.get(component, {}).get(variable, variable)


def fmu_system(path: Path | str) -> SystemDescription:
    """A lone FMU as a system: one component named by its model identifier, no connections,
    its inputs at their start values; start, stop and step from its ``DefaultExperiment``
    (``startTime``, ``stopTime``, ``stepSize`` where given, the defaults of ``run``).
    SystemDescriptionError for a file whose model description cannot be read."""
    from .model_description import read_description

    path = Path(path).resolve()
    try:
        md = read_description(path)
    except Exception as error:  # not an FMU, a damaged one: say which file and why
        raise SystemDescriptionError([f"{path}: not a readable FMU: {error}"]) from None
    if md.coSimulation is None:
        raise SystemDescriptionError([f"{path}: {md.modelName} is not a co-simulation FMU"])
    experiment = md.defaultExperiment

    def time(name: str):
        value = getattr(experiment, name, None) if experiment is not None else None
        return float(value) if value not in (None, "") else None

    name = md.coSimulation.modelIdentifier
    return SystemDescription(
        name=name, description=md.description or f"the FMU {path.name} alone",
        components=[Component(name, str(path), {})], connections=[],
        start_time=time("startTime") or 0.0, stop_time=time("stopTime"), base_dir=path.parent,
        step=time("stepSize"))


def unknown_system(reference) -> str:
    """The message for a system argument that is neither a built-in system nor a file."""
    return (f"system {str(reference)!r} is neither a built-in system nor an existing file; "
            f"{suggestion(reference, BUILTIN)}built-in systems: {listing(BUILTIN, sort=False)}")

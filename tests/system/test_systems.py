"""The built-in systems as data (orchestration/system/builtin.py) against the block registry
(fmus/blocks.py) and the published interface (fmus/interface.py): every FMU a system names is a
registry block in its role, the channel names the orchestration keeps are the FMUs' own, and the
connections made name to name along the chain are the loop's, exactly as the systems were
written out before (plant -> controller: the measurements, controller -> actuator: the commands,
actuator -> plant: the channels)."""

from __future__ import annotations

import shutil

import pytest

from fmus.blocks import BLOCKS
from fmus.interface import CHANNELS as INTERFACE_CHANNELS, COMMANDS, MEASUREMENT_NAMES
from model_xml import fmu_variables
from orchestration.system import builtin as systems
from orchestration.system.builtin import BUILTIN, SYSTEMS, BuiltinSystem, builtin_system
from orchestration.system.description import (Component, Connection, SystemDescription,
                                              SystemDescriptionError)
from orchestration.system.ssp import to_xml

CHANNEL_NAMES = tuple(name for name, _, _ in INTERFACE_CHANNELS)


def written_out(name: str, fmu_dir) -> SystemDescription:
    """The built-in system ``name`` as the systems were written before they were data: each
    connection listed from the published names, the FMU files named per component."""
    controller = {"paper": "AdaptiveFTC", "baseline": "BaselineController"}.get(name)
    loop = ([Connection("plant", m, "controller", m) for m in MEASUREMENT_NAMES]
            + [Connection("controller", c, "actuator", c) for c in COMMANDS]
            + [Connection("actuator", c, "plant", c) for c in CHANNEL_NAMES])
    fmu_dir = fmu_dir.resolve()
    if controller is None:
        plant = {**systems.PAPER_PLANT, **{c: 0.0 for c in CHANNEL_NAMES}}
        components, connections = [Component("plant", str(fmu_dir / "TimoshenkoArm.fmu"), plant)], []
    else:
        gains = systems.PAPER_ADAPTIVE if name == "paper" else systems.PAPER_BASELINE
        components = [Component("plant", str(fmu_dir / "TimoshenkoArm.fmu"), dict(systems.PAPER_PLANT)),
                      Component("controller", str(fmu_dir / f"{controller}.fmu"), dict(gains)),
                      Component("actuator", str(fmu_dir / "FaultyActuator.fmu"),
                                dict(systems.PAPER_ACTUATOR))]
        connections = loop
    return SystemDescription(name=name, description=SYSTEMS[name].description,
                             components=components, connections=connections, stop_time=10.0,
                             base_dir=fmu_dir)


@pytest.mark.parametrize("name", BUILTIN)
def test_every_fmu_of_a_builtin_system_is_a_registry_block_in_its_role(name):
    for component, identifier in SYSTEMS[name].components.items():
        assert identifier in BLOCKS, f"{name}.{component}: {identifier} is not in fmus/blocks.py"
        assert BLOCKS[identifier].role == component, (name, component, identifier)


def test_every_block_of_the_registry_runs_in_a_builtin_system():
    used = {identifier for entry in SYSTEMS.values() for identifier in entry.components.values()}
    assert set(BLOCKS) == used


def test_the_orchestrations_channel_names_are_the_fmus(fmu_dir):
    """systems.CHANNELS is a copy (the orchestration does not import fmus): the published
    names, the actuator's outputs that are the plant's inputs, in their order."""
    assert systems.CHANNELS == CHANNEL_NAMES
    _, actuator = fmu_variables(fmu_dir / "FaultyActuator.fmu")
    _, plant = fmu_variables(fmu_dir / "TimoshenkoArm.fmu")
    fed = [n for n, v in actuator.items() if v["causality"] == "output"
           and plant.get(n, {}).get("causality") == "input"]
    assert tuple(fed) == systems.CHANNELS
    assert all(plant[n]["causality"] == "input" for n in systems.DISTURBANCE_INPUTS)


@pytest.mark.parametrize("name", BUILTIN)
def test_the_connections_along_the_chain_are_the_loops_written_out(name, fmu_dir):
    made, expected = builtin_system(name, fmu_dir), written_out(name, fmu_dir)
    assert made.connections == expected.connections
    assert [(c.name, c.source, c.parameters) for c in made.components] == [
        (c.name, c.source, c.parameters) for c in expected.components]


@pytest.mark.parametrize("name", BUILTIN)
def test_the_ssd_is_the_one_of_the_systems_written_out(name, fmu_dir):
    assert to_xml(builtin_system(name, fmu_dir)) == to_xml(written_out(name, fmu_dir))


def test_a_chain_link_that_connects_nothing_is_refused(fmu_dir, monkeypatch):
    """actuator -> controller: no output of the actuator is an input of the controller."""
    entry = BuiltinSystem("backwards", dict(SYSTEMS["paper"].components),
                          ("plant", "actuator", "controller"))
    monkeypatch.setitem(SYSTEMS, "backwards", entry)
    with pytest.raises(SystemDescriptionError) as error:
        builtin_system("backwards", fmu_dir)
    assert error.value.problems == [
        "no output of plant (TimoshenkoArm) has the name of an input of actuator (FaultyActuator)",
        "no output of actuator (FaultyActuator) has the name of an input of controller "
        "(AdaptiveFTC)"]


def test_a_missing_fmu_is_named(fmu_dir, tmp_path):
    for name in ("TimoshenkoArm", "FaultyActuator"):
        shutil.copy2(fmu_dir / f"{name}.fmu", tmp_path)
    with pytest.raises(SystemDescriptionError) as error:
        builtin_system("paper", tmp_path)
    assert error.value.problems == [
        f"component 'controller': FMU file {tmp_path.resolve() / 'AdaptiveFTC.fmu'} does not exist"]
    assert builtin_system("free", tmp_path).components[0].name == "plant"  # no chain: not read


def test_an_unknown_system_is_named():
    with pytest.raises(ValueError, match=r"^system = 'papr' is not a built-in system; built-in: "
                                         r"paper, baseline, free$"):
        builtin_system("papr", "build/fmus")

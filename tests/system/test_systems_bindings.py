"""The built-in systems state the paper's scenario twice: as explicit parameter bindings
(orchestration/system/builtin.py, so that each .ssd holds the whole scenario) and as the FMUs' start
values (declared from the physics cores' defaults). Every binding of the built-in systems is
the paper's value, so it must equal the built FMU's start value: a value changed on one side
only fails here."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from model_xml import fmu_variables
from orchestration.system.builtin import BUILTIN, builtin_system


def drift(system: str, fmu_dir: Path) -> list[str]:
    """`component.name: binding != start` for every binding of ``system`` that disagrees with
    its FMU's start value (or names no settable variable of it)."""
    found = []
    for component in builtin_system(system, fmu_dir).components:
        _, variables = fmu_variables(Path(component.source))
        for name, bound in component.parameters.items():
            variable = variables.get(name)
            if variable is None or variable["causality"] not in ("parameter", "input"):
                found.append(f"{component.name}.{name}: no such parameter or input")
                continue
            start = variable["start"]
            if isinstance(start, float) and not isinstance(bound, bool):
                same = math.isclose(float(bound), start, rel_tol=1e-15, abs_tol=0.0)
            else:
                same = type(bound) is type(start) and bound == start
            if not same:
                found.append(f"{component.name}.{name}: bound {bound!r}, FMU start {start!r}")
    return found


@pytest.mark.parametrize("system", BUILTIN)
def test_the_bindings_of_the_builtin_systems_are_the_fmus_start_values(system, fmu_dir):
    components = builtin_system(system, fmu_dir).components
    assert sum(len(c.parameters) for c in components) >= 15   # there is something to compare
    assert not drift(system, fmu_dir)


def test_a_binding_that_drifts_from_the_fmu_fails(fmu_dir, monkeypatch):
    """The check sees a changed gain, a changed initial angle in its 15th digit and a flag."""
    from orchestration.system import builtin as systems

    monkeypatch.setitem(systems.PAPER_ADAPTIVE, "k1", 56.0)
    monkeypatch.setitem(systems.PAPER_PLANT, "theta_initial", math.pi / 3 + 0.1 + 1e-14)
    monkeypatch.setitem(systems.PAPER_PLANT, "paper_disturbances", False)
    assert [entry.split(":")[0] for entry in drift("paper", fmu_dir)] == [
        "plant.theta_initial", "plant.paper_disturbances", "controller.k1"]


def test_the_copies_of_the_paper_values_in_other_blocks_agree():
    """A block imports no other block (fmus/build.py), so the controller keeps its own design
    copy of the plant's values and the actuator's slope, and its theta_d beside the plant's
    initial angle: they are the paper's, the same."""
    from fmus.actuator import PAPER_CHANNELS
    from fmus.controller import THETA_D_DEFAULT, DesignModel
    from fmus.plant import ArmInitialState, ArmParameters

    design, arm = DesignModel(), ArmParameters()
    for name in ("K", "M", "EI", "J", "I_h", "arm_length"):
        assert getattr(design, name) == getattr(arm, name), name
    assert {channel.slope for channel in PAPER_CHANNELS} == {design.omega}
    assert ArmInitialState().theta_initial == THETA_D_DEFAULT + 0.1   # the initial error 0.1 rad

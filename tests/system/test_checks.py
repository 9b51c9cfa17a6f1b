"""The checks of a system against its FMUs (orchestration/system/checks.py): every problem listed at
once before anything runs."""

from __future__ import annotations

import pytest
from fmpy import read_model_description

from orchestration import SystemDescriptionError, simulate
from orchestration.system.builtin import builtin_system
from orchestration.system.description import Connection


def test_missing_fmu_and_bad_connections_are_all_listed(fmu_dir, tmp_path):
    system = builtin_system("paper", fmu_dir)
    system.component("actuator").source = str(tmp_path / "nowhere.fmu")
    system.connections.append(Connection("plant", "thetaa", "controller", "theta"))
    system.connections.append(Connection("plant", "theta", "controller", "gamma_tip"))
    with pytest.raises(SystemDescriptionError) as info:
        simulate(system, stop_time=0.1)
    text = str(info.value)
    assert "nowhere.fmu does not exist" in text
    assert "has no variable 'thetaa'" in text
    assert "controller.gamma_tip is fed twice" in text
    assert "controller.theta is fed twice" in text


def test_unit_and_causality_mismatches_are_reported(fmu_dir):
    system = builtin_system("paper", fmu_dir)
    system.connections = [c for c in system.connections if c.end_connector != "gamma_tip"]
    system.connections.append(Connection("plant", "theta", "controller", "gamma_tip"))  # rad -> m
    system.connections.append(Connection("controller", "theta", "plant", "tip_force_disturbance"))
    with pytest.raises(SystemDescriptionError) as info:
        simulate(system, stop_time=0.1)
    text = str(info.value)
    assert "unit 'rad' (rad) cannot be converted to 'm' (m): different dimensions" in text
    assert "controller.theta has causality 'input', must be 'output'" in text
    assert "plant.tip_force_disturbance is fed twice" not in text


def test_unconnected_input_without_value_runs_at_its_start_value(fmu_dir):
    """An input no connection feeds and the system gives no value runs at the start value its
    model description declares (the refusal of one without: tests/system/test_unfed_inputs.py)."""
    system = builtin_system("free", fmu_dir)
    del system.component("plant").parameters["hub_torque"]
    plant = read_model_description(str(system.fmu_path(system.component("plant"))),
                                   validate=False)
    (hub_torque,) = [v for v in plant.modelVariables if v.name == "hub_torque"]
    result = simulate(system, stop_time=0.01)
    assert result.completed
    assert result.unfed_inputs == [f"plant.hub_torque = {float(hub_torque.start)!r}"]

"""The master (orchestration/master/simulation.py) through the built FMUs: the co-simulation against the
in-process oracle, its convergence in the step, an algebraic loop, a block that cannot load.

Independent expectation: the oracle (the same cores coupled without FMI, fmus/oracle.py).
"""

from __future__ import annotations

import numpy as np
import pytest

from fmus.oracle import run_closed_loop
from orchestration import SimulationError, SystemDescriptionError, simulate, simulate_system
from orchestration.system.builtin import builtin_system
from orchestration.system.description import Connection


def test_cosimulation_equals_the_oracle_at_the_same_step(fmu_dir):
    """Same cores, same sampled-data protocol without FMI: round-off agreement (bitwise here)."""
    report = simulate_system("paper", fmu_dir=fmu_dir, stop_time=1.5, output_interval=0.01,
                             figures=False)
    oracle = run_closed_loop(1.5, 1e-3, record_every=10)
    for column in oracle.dtype.names:
        np.testing.assert_allclose(report.result.signals[column], oracle[column], rtol=0,
                                   atol=1e-12, err_msg=column)


def test_cosimulation_converges_to_the_continuously_coupled_loop(fmu_dir):
    """Oracle at a 40x finer coupling step as reference; the co-simulation's error falls at
    first order in H (zero-order hold of the exchanged values)."""
    stop = 1.0
    reference = run_closed_loop(stop, 2.5e-5, record_every=40)  # samples every 1e-3 s
    errors = []
    for step in (2e-3, 1e-3, 5e-4):
        result = simulate_system("paper", fmu_dir=fmu_dir, stop_time=stop, step=step,
                                 output_interval=2e-3, profile_interval=None,
                                 record=["plant.theta"], figures=False).result
        idx = np.round(result.signals["time"] / 1e-3).astype(int)
        errors.append(np.max(np.abs(result.signals["plant.theta"] - reference["plant.theta"][idx])))
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert errors[1] < 5e-4  # at the default step
    assert np.all((orders > 0.8) & (orders < 1.4)), (errors, orders)


def test_algebraic_loop_is_reported(fmu_dir):
    system = builtin_system("paper", fmu_dir)
    # varpi[1] depends directly on gamma_slope_tip (eq 28): feeding it back closes a loop
    system.connections = [c for c in system.connections if c.end_connector != "gamma_slope_tip"]
    system.connections.append(Connection("controller", "varpi[1]", "controller", "gamma_slope_tip"))
    with pytest.raises(SystemDescriptionError, match="algebraic loop") as info:
        simulate(system, stop_time=0.01)
    assert "controller.gamma_slope_tip -> controller.varpi[1]" in str(info.value)


def test_a_block_whose_fmu_cannot_be_loaded_is_named(fmu_dir, monkeypatch):
    """Extracting the controller's FMU fails (e.g. a full disk): the error names the component,
    its model identifier and its file, not 'block None (?)'."""
    import orchestration.fmi.block as block

    real = block.extracted_fmu

    def failing(path):
        if "BaselineController" in str(path):
            raise OSError(28, "No space left on device")
        return real(path)

    monkeypatch.setattr(block, "extracted_fmu", failing)
    monkeypatch.setattr(block, "held", lambda path: None)  # no copy this process made before
    with pytest.raises(SimulationError) as info:
        simulate(builtin_system("baseline", fmu_dir), stop_time=0.01, step=1e-3)
    assert info.value.block == "controller"
    message = str(info.value)
    assert message.startswith("block 'controller' (BaselineController): loading its FMU ")
    assert "BaselineController.fmu" in message and "No space left on device" in message

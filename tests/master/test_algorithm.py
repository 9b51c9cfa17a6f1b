"""The master algorithms (orchestration/master/algorithms.py): the registry that --ordering, the sweep
SPEC and docs/numerics.md take their choices from, and a third static-schedule algorithm added as
one class in this file, run through both executors.

Independent expectation: a three-block loop whose delay through each schedule is known by
hand (a plant that outputs how many steps it has taken, a controller and an actuator that
pass their input on): after the exchange at t_k the plant's input is k - d, d the number of
direct feedthroughs the schedule delays (Gauss-Seidel 0, the actuator lag 1, Jacobi 2).
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from orchestration import SimulationError
from orchestration.api import simulate_system
from orchestration.master import algorithms as algorithm
from orchestration.master.algorithms import GaussSeidel, Jacobi, exchange_schedule
from orchestration.master.simulation import plan_of
from orchestration.master.stepping import (CompiledExecutor, PythonExecutor, SteppingUnavailable,
                                           load_kernel)
from orchestration.sweep import SweepSpecError, parse_spec
from orchestration.system.checks import checked_model_descriptions
from scripted_blocks import EchoBlock, echo_loop
from orchestration.system.builtin import builtin_system

ROOT = Path(__file__).resolve().parents[2]

try:
    load_kernel()
    EXECUTORS = [PythonExecutor, CompiledExecutor]
except SteppingUnavailable:
    EXECUTORS = [PythonExecutor]


class ActuatorLag(GaussSeidel):
    """Gauss-Seidel, except that the actuator's outputs are read before any input is set: one
    step of delay through the actuator, none through the controller."""

    name = "gauss-seidel-actuator-lag"
    description = "Gauss-Seidel with the actuator's outputs read first (one step of delay)"

    def exchange(self, system, descriptions, slots):
        schedule = super().exchange(system, descriptions, slots)
        first = [entry for entry in schedule if entry[:2] == ("actuator", "get")]
        return first + [entry for entry in schedule if entry[:2] != ("actuator", "get")]


@pytest.fixture
def actuator_lag():
    """ActuatorLag registered for one test."""
    algorithm.register(ActuatorLag)
    yield ActuatorLag
    del algorithm.ALGORITHMS[ActuatorLag.name]


#: the number of steps each schedule delays the loop plant -> controller -> actuator -> plant
DELAYS = {"gauss-seidel": 0, ActuatorLag.name: 1, "jacobi": 2}

@pytest.mark.parametrize("executor_class", EXECUTORS, ids=lambda c: c.name)
@pytest.mark.parametrize("name", list(DELAYS))
def test_each_schedule_delays_the_loop_by_its_feedthroughs(actuator_lag, name, executor_class):
    system, descriptions = echo_loop()
    schedule = algorithm.named(name).schedule(system, descriptions)
    log = []
    blocks = {c.name: EchoBlock(c.name, i + 1, log, counter=c.name == "plant")
              for i, c in enumerate(system.components)}
    loop = executor_class(plan_of(schedule, schedule.exchange, blocks, {}, 0.0, 0.1))
    loop.exchange(0)
    loop.advance(0, 4)
    loop.advance(4, 9)
    plant_inputs = [entry[2][0] for entry in log if entry[:2] == ("plant", "set")]
    assert plant_inputs == [float(max(k - DELAYS[name], 0)) for k in range(10)]
    steps = [entry[0] for entry in log if entry[1] == "doStep"]
    assert steps == schedule.step_order * 9


def test_the_registry_gives_the_cli_and_sweep_choices(actuator_lag):
    from orchestration.cli.main import subcommand_parsers

    run = subcommand_parsers()["run"]
    ordering = next(a for a in run._actions if "--ordering" in a.option_strings)
    assert tuple(ordering.choices) == algorithm.names() == ("gauss-seidel", "jacobi", "sequential",
                                                            ActuatorLag.name)
    assert ordering.default == "gauss-seidel"
    spec = {"system": "paper", "parameters": {"controller.k1": [50.0, 60.0]}}
    for name in algorithm.names():
        assert parse_spec({**spec, "ordering": name}).ordering == name
    with pytest.raises(SweepSpecError, match="ordering must be 'gauss-seidel' or 'jacobi' or "
                                             f"'sequential' or '{ActuatorLag.name}', got 'sideways'"):
        parse_spec({**spec, "ordering": "sideways"})


def test_an_unregistered_name_is_refused_with_the_choices():
    with pytest.raises(ValueError, match=r"ordering = 'sideways'; allowed: gauss-seidel, jacobi, sequential$"):
        algorithm.named("sideways")
    with pytest.raises(ValueError, match="registered already"):
        algorithm.register(type("Other", (Jacobi,), {"name": "jacobi"}))


def test_the_docs_list_the_registered_algorithms():
    text = (ROOT / "docs" / "numerics.md").read_text()
    section = text.split("\n## Master algorithms\n", 1)[1].split("\n#", 1)[0]
    listed = re.findall(r"^\| `([a-z][a-z-]*)` \|", section, flags=re.MULTILINE)
    assert listed == list(algorithm.names())
    for name, cls in algorithm.ALGORITHMS.items():
        assert f"| `{name}` | `{cls.__name__}` |" in section


def test_a_runtime_algorithm_runs_the_paper_bit_identically_in_both_executors(fmu_dir,
                                                                               actuator_lag):
    """One step of delay through the actuator: the same run from either executor, apart from
    Gauss-Seidel's (no delay) and closer to it than Jacobi's (two steps of delay)."""
    def theta(ordering, stepping="python"):
        report = simulate_system("paper", fmu_dir=fmu_dir, stop_time=1.0, step=5e-4,
                                 ordering=ordering, stepping=stepping, output_interval=1e-3,
                                 record=["plant.theta"], figures=False)
        assert report.result.ordering == ordering
        return report.result.signals["plant.theta"]

    lagged = theta(ActuatorLag.name)
    if CompiledExecutor in EXECUTORS:
        np.testing.assert_array_equal(theta(ActuatorLag.name, "compiled"), lagged)
    from_gauss_seidel = np.max(np.abs(lagged - theta("gauss-seidel")))
    assert 0 < from_gauss_seidel < np.max(np.abs(theta("jacobi") - theta("gauss-seidel")))


def test_jacobi_delays_each_feedthrough_by_one_step(fmu_dir):
    """Jacobi exchange puts two steps of delay into the loop (controller and actuator are
    direct feedthrough). The tip-moment loop (rate k1/J = 550 1/s) then needs a smaller step:
    at 0.5 ms Jacobi tracks Gauss-Seidel to first order; at the default 1 ms it diverges."""
    def theta(step, ordering):
        return simulate_system("paper", fmu_dir=fmu_dir, stop_time=1.0, step=step,
                               ordering=ordering, output_interval=1e-3, record=["plant.theta"],
                               figures=False).result.signals["plant.theta"]
    differences = [np.max(np.abs(theta(h, "jacobi") - theta(h, "gauss-seidel"))) for h in (5e-4, 2.5e-4)]
    assert 1e-5 < differences[1] < differences[0] < 5e-3
    assert 1.5 < differences[0] / differences[1] < 2.6  # first order in the step
    with pytest.raises(SimulationError):
        theta(1e-3, "jacobi")


def test_gauss_seidel_order_follows_the_declared_dependencies(fmu_dir):
    system = builtin_system("paper", fmu_dir)
    schedule, _ = exchange_schedule(system, checked_model_descriptions(system), "gauss-seidel")
    steps = [(component, kind) for component, kind, _ in schedule]
    assert steps == [("plant", "get"), ("controller", "set"), ("controller", "get"),
                     ("actuator", "set"), ("actuator", "get"), ("plant", "set")]

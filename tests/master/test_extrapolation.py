"""Input extrapolation (``RunOptions.extrapolation``, docs/numerics.md 'Input extrapolation'):
the calls of both executors against the documented loop, written out here; 0 is the run of
before; 1 is second order in the hub angle; the option's checks, label and step limits."""

from __future__ import annotations

import numpy as np
import pytest

from convergence import error_against, errors_against_held_reference, observed_orders
from orchestration import simulate_system
from orchestration.master import algorithms as algorithm
from orchestration.master import envelope
from orchestration.master.options import RunOptions
from orchestration.master.simulation import SimulationDiverged, plan_of
from orchestration.master.stepping import (EXTRAPOLATION_MEAN_2, CompiledExecutor,
                                           PythonExecutor, StepFailure)
from scripted_blocks import HAVE_KERNEL, EchoBlock, echo_loop

needs_kernel = pytest.mark.skipif(not HAVE_KERNEL, reason="the C kernel cannot be built here")

#: the plant's input arrives through a connection with a factor and an offset
FACTOR, OFFSET = 2.0, 0.5


class _RefusingEcho(EchoBlock):
    """An EchoBlock whose fmi2SetReal returns ``status`` at its ``refuse``-th call."""

    def __init__(self, *args, refuse, status=3):
        self.refuse, self.status_of_set, self.sets = refuse, status, 0
        super().__init__(*args)

    def _set(self, component, vrs, n, values):
        super()._set(component, vrs, n, values)
        self.sets += 1
        return self.status_of_set if self.sets == self.refuse else 0


def _echo_plan(log, extrapolation, t0=0.0, step=0.1, plant_refuses=None):
    """plant (y0 = its steps) -> controller (y0 = u0) -> actuator (y0 = u0) -> plant, in the
    Gauss-Seidel schedule of the echo loop's model descriptions (``plant_refuses``: the
    plant's set that fails)."""
    system, descriptions = echo_loop()
    blocks = {}
    for handle, name in enumerate(("plant", "controller", "actuator"), start=1):
        counter = name == "plant"
        blocks[name] = (_RefusingEcho(name, handle, log, counter, refuse=plant_refuses)
                        if counter and plant_refuses else EchoBlock(name, handle, log, counter))
        blocks[name].md = descriptions[name]
    schedule = algorithm.named("gauss-seidel").schedule(system, descriptions)
    maps = {("plant", "u0"): (FACTOR, OFFSET)}
    return plan_of(schedule, schedule.exchange, blocks, maps, t0, step,
                   extrapolation=extrapolation)


def _expected_log(extrapolation, n_steps, t0=0.0, step=0.1):
    """The sets and doSteps of the documented loop (the echo blocks' gets are not logged):
    the exchange at t_k sets the values of t_k where a later read depends on them (controller,
    actuator); with extrapolation, before the doSteps from t_k, k >= 1, every input is set
    u_k + (u_k - u_(k-1)) / 2, the plant's then mapped (its only set at k >= 1)."""
    def mapped(value):
        return FACTOR * value + OFFSET

    log = [("controller", "set", (0.0,)), ("actuator", "set", (0.0,)),
           ("plant", "set", (mapped(0.0),))]        # t_0: every input its value, held
    for k in range(n_steps):
        if extrapolation and k > 0:
            line = k + 0.5 * (k - (k - 1))           # every slot holds the plant's steps, k
            log += [("controller", "set", (line,)), ("actuator", "set", (line,)),
                    ("plant", "set", (mapped(line),))]
        time = t0 + k * step
        log += [(name, "doStep", time, (t0 + (k + 1) * step) - time)
                for name in ("plant", "controller", "actuator")]
        value = float(k + 1)                         # the plant's output at t_k+1
        log += [("controller", "set", (value,)), ("actuator", "set", (value,))]
        if not extrapolation:
            log.append(("plant", "set", (mapped(value),)))
    return log


def _run_echo(executor_class, extrapolation, n_steps=6):
    log = []
    loop = executor_class(_echo_plan(log, extrapolation))
    loop.exchange(0)
    loop.advance(0, 2)
    loop.advance(2, n_steps)  # two stretches: the previous values carry over between them
    return log, list(loop.store)


@needs_kernel
@pytest.mark.parametrize("extrapolation", [0, 1])
def test_both_executors_make_the_documented_calls(extrapolation):
    expected = _expected_log(extrapolation, 6)
    for executor_class in (PythonExecutor, CompiledExecutor):
        log, store = _run_echo(executor_class, extrapolation)
        assert log == expected, (executor_class.__name__, extrapolation)
        assert store == [6.0, 6.0, 6.0]  # the store keeps the values of t_k, not the lines


@needs_kernel
def test_both_executors_stop_at_a_refused_extrapolated_set_naming_it():
    """The plant's 2nd set is its first extrapolated one, before the doSteps from t_1."""
    runs = []
    for executor_class in (PythonExecutor, CompiledExecutor):
        log = []
        loop = executor_class(_echo_plan(log, 1, plant_refuses=2))
        loop.exchange(0)
        with pytest.raises(StepFailure) as error:
            loop.advance(0, 4)
        failure = error.value
        runs.append((log, failure.block.name, failure.function, failure.status, failure.k))
    assert runs[0] == runs[1]
    log, block, function, status, k = runs[0]
    assert (block, function, status, k) == ("plant", "fmi2SetReal", 3, 1)
    assert log == _expected_log(1, 1) + [("controller", "set", (1.5,)),
                                         ("actuator", "set", (1.5,)),
                                         ("plant", "set", (FACTOR * 1.5 + OFFSET,))]


def test_the_exchange_keeps_the_values_that_a_later_read_depends_on():
    """Gauss-Seidel passes the measurement through the controller and the actuator within the
    point: their inputs are read on, the plant's (no feedthrough) are not."""
    system, descriptions = echo_loop()
    exchange = algorithm.named("gauss-seidel").schedule(system, descriptions).exchange
    assert algorithm.inputs_read_later(exchange, descriptions) == {("controller", "u0"),
                                                                   ("actuator", "u0")}
    exchange = algorithm.named("jacobi").schedule(system, descriptions).exchange
    assert algorithm.inputs_read_later(exchange, descriptions) == set()


def _theta(fmu_dir, step, stop_time, extrapolation, **options):
    run = simulate_system("paper", fmu_dir=fmu_dir, blocks="native", figures=False, step=step,
                          stop_time=stop_time, extrapolation=extrapolation, **options)
    return run.result


def test_extrapolation_0_is_the_run_without_it(twin_fmu_dir):
    """0 makes the calls of before (no extrapolated sets, the algorithm's exchange as it is):
    the same signals, bit for bit."""
    held = _theta(twin_fmu_dir, 1e-3, 0.1, 0).signals
    default = simulate_system("paper", fmu_dir=twin_fmu_dir, blocks="native", figures=False,
                              stop_time=0.1).result.signals
    assert all(np.array_equal(held[name], default[name]) for name in default.dtype.names)
    log = []
    plan = _echo_plan(log, 0)
    assert plan.extrapolate == []
    assert [(b.block.name, b.kind, b.names) for b in plan.schedule] == [
        (c, kind, [v for v, _ in items]) for c, kind, items in
        algorithm.named("gauss-seidel").schedule(*echo_loop()).exchange]


@needs_kernel
def test_both_executors_are_bit_identical_on_the_paper_with_extrapolation(twin_fmu_dir):
    runs = [_theta(twin_fmu_dir, 1e-3, 0.3, 1, stepping=stepping, output_interval=None)
            for stepping in ("compiled", "python")]
    assert [run.stepping for run in runs] == ["compiled", "python"]
    a, b = (run.signals for run in runs)
    assert all(np.array_equal(a[name], b[name]) for name in a.dtype.names)
    timing = {"wall_time_s", "real_time_factor"}  # the only metrics that may differ
    assert ({k: v for k, v in runs[0].metrics.items() if k not in timing}
            == {k: v for k, v in runs[1].metrics.items() if k not in timing})
    held = _theta(twin_fmu_dir, 1e-3, 0.3, 0, output_interval=None).signals
    assert not np.array_equal(held["plant.theta"], a["plant.theta"])  # it did extrapolate


STOP = 0.2                                        # the start transient, as test_accuracy.py
STEPS = (1e-3, 5e-4, 2.5e-4)                      # [s] below the limit (1.2 ms)
REFERENCE_STEPS = tuple(2.5e-4 / 2 ** k for k in range(1, 5))   # 125 ... 15.6 us
GRID = 1e-3


def test_extrapolation_1_is_second_order_in_the_hub_angle(twin_fmu_dir):
    """Against the converged reference of the held (first-order) runs, made independently of
    the runs measured; the extrapolated runs converge to the same limit."""
    def theta(step, extrapolation):
        result = _theta(twin_fmu_dir, step, STOP, extrapolation, output_interval=GRID)
        return result.signals["time"], result.signals["plant.theta"]

    times, reference, errors = errors_against_held_reference(
        lambda h, extrapolated: theta(h, 1 if extrapolated else 0), STEPS, REFERENCE_STEPS)
    assert reference.error_estimate < 1e-2 * errors[-1]
    orders = observed_orders(STEPS, errors)
    assert all(1.7 < p < 2.3 for p in orders), f"orders {orders} for errors {errors} rad"
    # over 20 times closer than holding at 1 ms (docs/numerics.md 'Accuracy': 1.35e-4 rad)
    t, y = theta(1e-3, 0)
    assert errors[0] < error_against(y, reference.values, times).max_abs / 20


@pytest.mark.parametrize("value", [3, -1, True, 1.0, "1", None])
def test_a_bad_extrapolation_is_refused_naming_it_and_what_is_allowed(value):
    with pytest.raises(ValueError) as error:
        RunOptions(extrapolation=value)
    assert f"extrapolation = {value!r}" in str(error.value)
    assert "allowed: 0, 1, 2" in str(error.value)


def test_the_sequential_algorithm_refuses_extrapolation():
    with pytest.raises(ValueError, match="extrapolation = 1 with algorithm = 'sequential'.*"
                                         "allowed with extrapolation = 1: gauss-seidel, jacobi"):
        RunOptions(extrapolation=1, algorithm="sequential")
    assert RunOptions(extrapolation=0, algorithm="sequential").extrapolation == 0


def test_the_label_names_extrapolation_where_it_is_not_the_default(twin_fmu_dir):
    from orchestration.api import prepare_system

    prepared = prepare_system("paper", fmu_dir=twin_fmu_dir, blocks="native")
    extrapolated = prepared.simulate(stop_time=0.01, extrapolation=1, figures=False)
    held = prepared.simulate(stop_time=0.01, figures=False)
    assert extrapolated.label.text == "paper (--blocks native --stop-time 0.01 --extrapolation 1)"
    assert extrapolated.label.settings["extrapolation"] == 1
    assert "extrapolation" not in held.label.text
    assert "extrapolation" not in held.label.settings  # metrics.json as before


def test_a_run_above_the_extrapolated_limit_is_told_why(twin_fmu_dir):
    limit = envelope.EXTRAPOLATED_STEP_LIMITS["gauss-seidel"].stable
    assert limit < envelope.STEP_LIMITS["gauss-seidel"].stable
    for ordering, extrapolated in envelope.EXTRAPOLATED_STEP_LIMITS.items():
        likely_cause = envelope.likely_cause
        cause = likely_cause(ordering, 1.01 * extrapolated.stable, 1)
        assert f"above the stability limit of the {ordering} exchange with extrapolation 1" in cause
        assert f"--step {extrapolated.stable:g}" in cause
        assert "within the stability limit" in likely_cause(ordering, extrapolated.stable, 1)
    # 2 ms: stable held, diverged extrapolated (within 0.05 s)
    with pytest.raises(SimulationDiverged) as error:
        _theta(twin_fmu_dir, 2e-3, 0.1, 1)
    assert f"H <= {limit:g} s" in error.value.cause
    assert "--extrapolation 0 (stable up to H = 0.0024 s)" in error.value.cause
    _theta(twin_fmu_dir, 2e-3, 0.1, 0)


def test_the_command_line_refuses_what_cannot_extrapolate_without_a_traceback(capsys, tmp_path):
    from orchestration.cli.main import main

    assert main(["run", "paper", "--extrapolation", "1", "--algorithm", "sequential",
                 "--quiet", "--no-figures", "--out", str(tmp_path / "run")]) == 2
    message = capsys.readouterr().err
    assert "extrapolation = 1 with algorithm = 'sequential'" in message
    assert "Traceback" not in message
    assert main(["container", "paper", "--extrapolation", "1",
                 "--out", str(tmp_path / "loop.fmu")]) == 2
    message = capsys.readouterr().err
    assert message.startswith("error: container: extrapolation = 1: the container")
    assert "allowed: 0" in message and "Traceback" not in message
    assert not (tmp_path / "loop.fmu").exists()


class _SquareEcho(EchoBlock):
    """An EchoBlock whose y0 is the square of its steps: at t_k = k, y0 = k^2."""

    def _get(self, component, vrs, n, values):
        values[0] = float(self.steps) ** 2
        return 0


def _plant_sets_of_order_2(executor_class, n_steps=6):
    """The plant's input sets of the echo loop with extrapolation 2, its plant's output k^2."""
    log = []
    system, descriptions = echo_loop()
    blocks = {}
    for handle, name in enumerate(("plant", "controller", "actuator"), start=1):
        kind = _SquareEcho if name == "plant" else EchoBlock
        blocks[name] = kind(name, handle, log, False)
        blocks[name].md = descriptions[name]
    schedule = algorithm.named("gauss-seidel").schedule(system, descriptions)
    plan = plan_of(schedule, schedule.exchange, blocks, {("plant", "u0"): (1.0, 0.0)}, 0.0, 1.0,
                   extrapolation=2)
    loop = executor_class(plan)
    loop.exchange(0)
    loop.advance(0, 3)
    loop.advance(3, n_steps)  # two stretches: both previous points carry over
    return [values[0] for name, kind, *rest in log if (name, kind) == ("plant", "set")
            for values in rest]


@pytest.mark.parametrize("executor_class", [PythonExecutor, pytest.param(
    CompiledExecutor, marks=needs_kernel)])
def test_extrapolation_2_sets_the_parabola_s_mean_over_the_step(executor_class):
    """The slots carry k^2 at t_k: from k = 2 the parabola through the last three points is
    the square itself, whose mean over [k, k + 1] is k^2 + k + 1/3; at k = 1 the line's
    midpoint, 1 + (1 - 0) / 2 (one previous point only); at t_0 the value, held."""
    sets = _plant_sets_of_order_2(executor_class)
    assert sets[:2] == [0.0, 1.5]
    assert sets[2:] == pytest.approx([k * k + k + 1 / 3 for k in range(2, 6)], rel=1e-14)
    w0, w1, w2, w3 = EXTRAPOLATION_MEAN_2  # and exactly the documented operations
    assert sets[2:] == [(w0 * k * k + w1 * (k - 1) ** 2 + w2 * (k - 2) ** 2) / w3
                        for k in range(2, 6)]


@needs_kernel
def test_both_executors_are_bit_identical_with_extrapolation_2(twin_fmu_dir):
    runs = [_theta(twin_fmu_dir, 5e-4, 0.2, 2, stepping=stepping, output_interval=None)
            for stepping in ("compiled", "python")]
    a, b = (run.signals for run in runs)
    assert all(np.array_equal(a[name], b[name]) for name in a.dtype.names)
    line = _theta(twin_fmu_dir, 5e-4, 0.2, 1, output_interval=None).signals
    assert not np.array_equal(line["plant.theta"], a["plant.theta"])  # not the line's


def test_a_run_above_the_limit_of_extrapolation_2_is_told_why(twin_fmu_dir):
    """The baseline at the default 1 ms: stable held and extrapolated linearly, diverged with
    the parabola (stable up to 0.68 ms)."""
    limit = envelope.step_limit("gauss-seidel", 2, 0)
    assert limit is not None and limit.stable < 1e-3
    with pytest.raises(SimulationDiverged) as error:
        simulate_system("baseline", fmu_dir=twin_fmu_dir, blocks="native", figures=False,
                        stop_time=2.0, extrapolation=2)
    cause = error.value.cause
    assert "above the stability limit of the gauss-seidel exchange with extrapolation 2" in cause
    assert f"H <= {limit.stable:g} s" in cause and "--extrapolation 1" in cause

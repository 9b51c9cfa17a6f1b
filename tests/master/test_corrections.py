"""Corrector passes with rollback (``RunOptions.corrections``, docs/numerics.md 'Iterative
coupling'): the calls of both executors against the documented loop, written out here; 0 is
the run of before; K >= 1 is second order in the hub angle; a failed rollback names its block
and frees every state; the refusals of what cannot roll back."""

from __future__ import annotations

import shutil
import zipfile

import numpy as np
import pytest

from convergence import error_against, errors_against_held_reference, observed_orders
from orchestration import SimulationError, simulate_system
from orchestration.master import algorithms as algorithm
from orchestration.master.options import RunOptions
from orchestration.master.simulation import plan_of
from orchestration.master.stepping import CompiledExecutor, PythonExecutor, StepFailure
from orchestration.system.description import SystemDescriptionError
from scripted_blocks import HAVE_KERNEL, RollingEcho, echo_loop

needs_kernel = pytest.mark.skipif(not HAVE_KERNEL, reason="the C kernel cannot be built here")

#: the plant's input arrives through a connection with a factor and an offset
FACTOR, OFFSET = 2.0, 0.5

NAMES = ("plant", "controller", "actuator")


def _echo_plan(log, corrections, extrapolation=0, step=0.1, refuse_set=None):
    """plant (y0 = its steps) -> controller (y0 = u0) -> actuator (y0 = u0) -> plant, in the
    Gauss-Seidel schedule of the echo loop's model descriptions; ``refuse_set``: the
    controller's fmi2SetFMUstate fails with this status."""
    system, descriptions = echo_loop()
    blocks = {}
    for handle, name in enumerate(NAMES, start=1):
        blocks[name] = RollingEcho(name, handle, log, name == "plant",
                                    refuse_set=refuse_set if name == "controller" else None)
        blocks[name].md = descriptions[name]
    schedule = algorithm.named("gauss-seidel").schedule(system, descriptions)
    maps = {("plant", "u0"): (FACTOR, OFFSET)}
    return plan_of(schedule, schedule.exchange, blocks, maps, 0.0, step,
                   extrapolation=extrapolation, corrections=corrections), blocks


def _mapped(value):
    return FACTOR * value + OFFSET


def _expected_log(corrections, n_steps, step=0.1):
    """The documented loop, written out (the echo blocks' gets are not logged): every slot
    holds the plant's steps, k at t_k. Per step: every state got; the prediction (doSteps, the
    exchange at t_k+1: the plant's steps k + 1 set on); per pass every state set back, every
    input set its mean over the step, k + 1/2 (the plant's mapped), doSteps, the exchange again;
    then every state freed."""
    log = [("controller", "set", (0.0,)), ("actuator", "set", (0.0,)),
           ("plant", "set", (_mapped(0.0),))]        # t_0: every input its value
    for k in range(n_steps):
        time = k * step
        steps = [(name, "doStep", time, (k + 1) * step - time) for name in NAMES]
        end = float(k + 1)
        exchange = [("controller", "set", (end,)), ("actuator", "set", (end,)),
                    ("plant", "set", (_mapped(end),))]
        mean = 0.5 * (k + end)
        log += [(name, "getState") for name in NAMES] + steps + exchange
        for _ in range(corrections):
            log += [(name, "setState") for name in NAMES]
            log += [("controller", "set", (mean,)), ("actuator", "set", (mean,)),
                    ("plant", "set", (_mapped(mean),))]
            log += steps + exchange
        log += [(name, "freeState") for name in NAMES]
    return log


def _executors():
    return (PythonExecutor, CompiledExecutor) if HAVE_KERNEL else (PythonExecutor,)


@pytest.mark.parametrize("corrections", [1, 2])
def test_both_executors_make_the_documented_calls(corrections):
    expected = _expected_log(corrections, 5)
    for executor_class in _executors():
        log = []
        plan, blocks = _echo_plan(log, corrections)
        loop = executor_class(plan)
        loop.exchange(0)
        loop.advance(0, 2)
        loop.advance(2, 5)  # two stretches: nothing carries over but the blocks' own state
        assert log == expected, executor_class.__name__
        assert list(loop.store) == [5.0, 5.0, 5.0]  # the values of t_5, not the means
        assert all(not block.saved for block in blocks.values())  # every state freed


def test_corrections_0_plans_no_correction():
    plan, _ = _echo_plan([], 0)
    assert plan.correct == [] and plan.corrections == 0
    plan, _ = _echo_plan([], 1, extrapolation=1)  # the prediction extrapolates, the passes not
    assert [b.names for b in plan.correct] == [["u0"]] * 3
    assert all(b.corrected and b.last is None for b in plan.correct)
    assert all(b.last is not None and not b.corrected for b in plan.extrapolate)


def test_a_refused_rollback_names_the_block_and_frees_every_state():
    runs = []
    for executor_class in _executors():
        log = []
        plan, blocks = _echo_plan(log, 1, refuse_set=3)
        loop = executor_class(plan)
        loop.exchange(0)
        with pytest.raises(StepFailure) as error:
            loop.advance(0, 3)
        failure = error.value
        runs.append((log, failure.block.name, failure.function, failure.status, failure.k))
        assert all(not block.saved for block in blocks.values()), executor_class.__name__
    assert all(run == runs[0] for run in runs)
    log, block, function, status, k = runs[0]
    assert (block, function, status, k) == ("controller", "fmi2SetFMUstate", 3, 0)
    # the plant rolled back, the controller refused: nothing after it but the frees
    assert log[-5:] == [("plant", "setState"), ("controller", "setState"),
                        ("plant", "freeState"), ("controller", "freeState"),
                        ("actuator", "freeState")]


def _run(fmu_dir, step, stop_time, **options):
    return simulate_system("paper", fmu_dir=fmu_dir, blocks="native", figures=False, step=step,
                           stop_time=stop_time, **options).result


def test_corrections_0_is_the_run_without_them(twin_fmu_dir):
    plain = _run(twin_fmu_dir, 1e-3, 0.1, corrections=0).signals
    default = _run(twin_fmu_dir, 1e-3, 0.1).signals
    assert all(np.array_equal(plain[name], default[name]) for name in default.dtype.names)


@needs_kernel
@pytest.mark.parametrize("options", [{"corrections": 1}, {"corrections": 2, "extrapolation": 1},
                                     {"corrections": 1, "algorithm": "jacobi"},
                                     {"corrections": 1, "extrapolation": 2}])
def test_both_executors_are_bit_identical_on_the_paper_with_corrections(twin_fmu_dir, options):
    step = 5e-4 if options.get("algorithm") == "jacobi" else 1e-3  # held jacobi: <= 0.7 ms
    runs = [_run(twin_fmu_dir, step, 0.2, stepping=stepping, output_interval=None, **options)
            for stepping in ("compiled", "python")]
    assert [run.stepping for run in runs] == ["compiled", "python"]
    a, b = (run.signals for run in runs)
    assert all(np.array_equal(a[name], b[name]) for name in a.dtype.names)
    held = _run(twin_fmu_dir, step, 0.2, output_interval=None,
                algorithm=options.get("algorithm", "gauss-seidel")).signals
    assert not np.array_equal(held["plant.theta"], a["plant.theta"])  # it did correct


def test_the_python_blocks_roll_back_as_their_native_twins(fmu_dir, twin_fmu_dir):
    """pythonfmu's FMU state (a dict of every variable) and the C twins' (a copy of the
    core) restore the same run: the two block sets stay bit-identical with corrections."""
    python = simulate_system("paper", fmu_dir=fmu_dir, figures=False, stop_time=0.05,
                             corrections=1, output_interval=None).result.signals
    native = _run(twin_fmu_dir, 1e-3, 0.05, corrections=1, output_interval=None).signals
    assert all(np.array_equal(python[name], native[name]) for name in python.dtype.names)


STOP = 0.2                                        # the start transient, as test_accuracy.py
STEPS = (2e-3, 1e-3, 5e-4, 2.5e-4)                # [s] the range
REFERENCE_STEPS = tuple(2.5e-4 / 2 ** k for k in range(1, 5))   # 125 ... 15.6 us
GRID = 2e-3


def test_one_correction_is_second_order_in_the_hub_angle(twin_fmu_dir):
    """Against the converged reference of the held (first-order) Gauss-Seidel runs, made
    independently of the runs measured."""
    def theta(step, corrections):
        result = _run(twin_fmu_dir, step, STOP, corrections=corrections, output_interval=GRID)
        return result.signals["time"], result.signals["plant.theta"]

    times, reference, errors = errors_against_held_reference(
        lambda h, corrected: theta(h, 1 if corrected else 0), STEPS, REFERENCE_STEPS)
    assert reference.error_estimate < 1e-2 * errors[-1]
    orders = observed_orders(STEPS, errors)
    assert all(1.7 < p < 2.3 for p in orders), f"orders {orders} for errors {errors} rad"
    # ten times closer than holding at 1 ms (docs/numerics.md 'Accuracy': 1.35e-4 rad)
    t, y = theta(1e-3, 0)
    assert errors[1] < error_against(y, reference.values, times).max_abs / 10


@pytest.mark.parametrize("value", [-1, 11, True, 1.0, "1", None])
def test_a_bad_corrections_is_refused_naming_it_and_what_is_allowed(value):
    with pytest.raises(ValueError) as error:
        RunOptions(corrections=value)
    assert f"corrections = {value!r}" in str(error.value)
    assert "allowed: a whole number 0..10" in str(error.value)


def test_the_sequential_algorithm_refuses_corrections():
    with pytest.raises(ValueError, match="corrections = 1 with algorithm = 'sequential'.*"
                                         "allowed with corrections = 1: gauss-seidel, jacobi"):
        RunOptions(corrections=1, algorithm="sequential")


def _without_rollback(source, target):
    """A copy of the FMU ``source`` whose model description says canGetAndSetFMUstate false."""
    with zipfile.ZipFile(source) as old, zipfile.ZipFile(target, "w") as new:
        for item in old.infolist():
            data = old.read(item)
            if item.filename == "modelDescription.xml":
                text = data.decode()
                assert 'canGetAndSetFMUstate="true"' in text
                data = text.replace('canGetAndSetFMUstate="true"',
                                    'canGetAndSetFMUstate="false"').encode()
            new.writestr(item, data)


def _folder_without_rollback(twin_fmu_dir, tmp_path):
    folder = tmp_path / "fmus"
    shutil.copytree(twin_fmu_dir, folder)
    stiff = folder / "FaultyActuatorC.fmu"
    _without_rollback(twin_fmu_dir / "FaultyActuatorC.fmu", stiff)
    return folder


def test_a_block_that_cannot_roll_back_is_refused_by_name(twin_fmu_dir, tmp_path):
    folder = _folder_without_rollback(twin_fmu_dir, tmp_path)
    with pytest.raises(SystemDescriptionError) as error:
        _run(folder, 1e-3, 0.01, corrections=1)
    message = str(error.value)
    assert "corrections = 1" in message
    assert "component 'actuator' cannot roll back" in message
    assert "--rollback-fallback" in message
    _run(folder, 1e-3, 0.01)  # without corrections it runs


def test_the_fallback_runs_the_prediction_only_and_says_so(twin_fmu_dir, tmp_path):
    folder = _folder_without_rollback(twin_fmu_dir, tmp_path)
    fallback = _run(folder, 1e-3, 0.05, corrections=2, extrapolation=1, rollback_fallback=True,
                    output_interval=None)
    predicted = _run(folder, 1e-3, 0.05, extrapolation=1, output_interval=None)
    assert all(np.array_equal(fallback.signals[n], predicted.signals[n])
               for n in predicted.signals.dtype.names)
    assert fallback.no_rollback == ["actuator"]
    assert fallback.run_notes()["no_rollback"] == ["actuator"]
    assert "no_rollback" not in predicted.run_notes()


def test_the_command_line_refuses_corrections_without_a_traceback(capsys, tmp_path):
    from orchestration.cli.main import main

    assert main(["run", "paper", "--corrections", "1", "--algorithm", "sequential",
                 "--quiet", "--no-figures", "--out", str(tmp_path / "run")]) == 2
    message = capsys.readouterr().err
    assert "corrections = 1 with algorithm = 'sequential'" in message
    assert "Traceback" not in message
    assert main(["run", "paper", "--corrections", "12", "--quiet", "--no-figures",
                 "--out", str(tmp_path / "run")]) == 2
    message = capsys.readouterr().err
    assert "corrections = 12" in message and "Traceback" not in message


def test_a_diverged_rollback_run_keeps_its_rows(twin_fmu_dir):
    """A run with corrections that diverges (far above any stable step) is reported as
    diverged with the rows up to it, as every other run."""
    with pytest.raises(SimulationError) as error:
        _run(twin_fmu_dir, 1e-2, 2.0, corrections=1, output_interval=None)
    result = error.value.result
    assert result is not None and 0 < result.rows
    assert float(result.signals["time"][-1]) < 2.0


def test_the_label_names_corrections_where_they_are_not_the_default(twin_fmu_dir):
    from orchestration.api import prepare_system

    prepared = prepare_system("paper", fmu_dir=twin_fmu_dir, blocks="native")
    corrected = prepared.simulate(stop_time=0.01, corrections=2, figures=False)
    held = prepared.simulate(stop_time=0.01, figures=False)
    assert corrected.label.text == "paper (--blocks native --stop-time 0.01 --corrections 2)"
    assert corrected.label.settings["corrections"] == 2
    assert "corrections" not in held.label.text
    assert "corrections" not in held.label.settings  # metrics.json as before


@pytest.mark.slow
def test_compare_runs_both_sides_with_the_corrections(twin_fmu_dir, tmp_path):
    """compare's command line takes the loop's options into the RunOptions of both sides
    (the figures, which compare always writes, left out here: they take seconds)."""
    from orchestration.api import compare_systems
    from orchestration.cli.main import subcommand_parsers
    from orchestration.cli.run_options import run_options
    from orchestration.master.options import OutputOptions

    args = subcommand_parsers()["compare"].parse_args(
        ["--blocks", "native", "--stop-time", "0.02", "--corrections", "1", "--extrapolation",
         "1", "--algorithm", "jacobi", "--step", "5e-4"])
    options = run_options(args)
    assert (options.corrections, options.extrapolation, options.algorithm) == (1, 1, "jacobi")
    reports = compare_systems(tmp_path, fmu_dir=twin_fmu_dir, options=options,
                              output=OutputOptions(figures=False))
    for side, system in (("proposed", "paper"), ("baseline", "baseline")):
        assert reports[side].label.text == (f"{system} (--blocks native --stop-time 0.02 --step "
                                            f"0.0005 --ordering jacobi --extrapolation 1 "
                                            f"--corrections 1)")


def test_the_container_refuses_corrections_without_a_traceback(capsys, tmp_path):
    from orchestration.cli.main import main

    assert main(["container", "paper", "--corrections", "1",
                 "--out", str(tmp_path / "loop.fmu")]) == 2
    message = capsys.readouterr().err
    assert message.startswith("error: container: corrections = 1: the container")
    assert "allowed: 0" in message and "Traceback" not in message
    assert not (tmp_path / "loop.fmu").exists()


def test_a_fallback_run_that_diverges_names_the_limit_of_what_ran(twin_fmu_dir, tmp_path):
    """Jacobi at 1 ms: held it diverges (stable up to 0.7 ms), with one pass it would not
    (1.3 ms); a run that fell back to no corrections is told the held limit."""
    from orchestration.master import envelope
    from orchestration.master.simulation import SimulationDiverged

    folder = _folder_without_rollback(twin_fmu_dir, tmp_path)
    with pytest.raises(SimulationDiverged) as error:
        _run(folder, 1e-3, 1.0, algorithm="jacobi", corrections=1, rollback_fallback=True)
    held = envelope.step_limit("jacobi", 0, 0).stable
    assert f"H <= {held:g} s" in error.value.cause
    assert "above the stability limit of the jacobi exchange" in error.value.cause
    assert error.value.result.no_rollback == ["actuator"]


def test_the_run_s_system_ssp_says_how_the_master_ran_it(twin_fmu_dir, tmp_path):
    """An annotation of the default experiment with the label's settings; the file stays
    valid SSP 1.0 (write_ssp validates it) and runs again."""
    from lxml import etree

    from orchestration.system.ssp import MASTER_ANNOTATION, MASTER_NS

    out = tmp_path / "run"
    simulate_system("paper", fmu_dir=twin_fmu_dir, blocks="native", figures=False,
                    stop_time=0.02, corrections=2, extrapolation=1, out_dir=out)
    with zipfile.ZipFile(out / "system.ssp") as archive:
        root = etree.fromstring(archive.read("SystemStructure.ssd"))
    annotations = [a for a in root.iter("{*}Annotation") if a.get("type") == MASTER_ANNOTATION]
    assert len(annotations) == 1
    master = annotations[0].find(f"{{{MASTER_NS}}}Master")
    assert (master.get("ordering"), master.get("extrapolation"), master.get("corrections"),
            master.get("step_s")) == ("gauss-seidel", "1", "2", "0.001")
    again = simulate_system(out / "system.ssp", figures=False, stop_time=0.01)
    assert again.result.completed

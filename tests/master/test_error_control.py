"""Error-controlled sub-steps (``RunOptions.tolerance``, ``orchestration.master.error_control``,
docs/numerics.md 'Error control'): both executors take the sub-steps the documented rule
takes, computed here on the same loop by a second implementation; the paper with a tolerance
on theta is more accurate than the fixed step at fewer doSteps; the recording stays on the
grid; the refusals."""

from __future__ import annotations

import numpy as np
import pytest

from convergence import common_grid, error_against, richardson
from orchestration import simulate_system
from orchestration.master import algorithms as algorithm
from orchestration.master.error_control import GROW_BELOW, Adaptive, Tolerance
from orchestration.master.options import RunOptions
from orchestration.master.simulation import plan_of
from orchestration.master.stepping import CompiledExecutor, PythonExecutor, StepFailure
from orchestration.system.description import SystemDescriptionError
from scripted_blocks import HAVE_KERNEL, IntegratingEcho, RollingEcho, echo_loop

FACTOR, OFFSET = 2.0, 0.5     # the plant's input: FACTOR * (the actuator's output) + OFFSET
STEP = 0.1
NAMES = ("plant", "controller", "actuator")


def _executors():
    return (PythonExecutor, CompiledExecutor) if HAVE_KERNEL else (PythonExecutor,)


def _loop(log, limit, max_halvings, refuse_set=None):
    """plant (x' = its input, y0 = x) -> controller (y0 = u0) -> actuator (y0 = u0) -> plant
    (u0 = FACTOR * y + OFFSET): x' = FACTOR x + OFFSET; the tolerance on plant.y0 alone."""
    system, descriptions = echo_loop()
    blocks = {}
    for handle, name in enumerate(NAMES, start=1):
        kind = IntegratingEcho if name == "plant" else RollingEcho
        blocks[name] = kind(name, handle, log, False,
                            refuse_set=refuse_set if name == "controller" else None)
        blocks[name].md = descriptions[name]
    schedule = algorithm.named("gauss-seidel").schedule(system, descriptions)
    plan = plan_of(schedule, schedule.exchange, blocks, {("plant", "u0"): (FACTOR, OFFSET)},
                   0.0, STEP, corrections=1, tolerance={"plant.y0": limit},
                   max_halvings=max_halvings)
    return plan, blocks


def _documented_substeps(limit, max_halvings, n_steps):
    """The rule of error_control's docstring on x' = FACTOR x + OFFSET, written again: per
    sub-step [t, t + h] the prediction x_p = x + h u(x) on the held input, one corrector pass
    on the mean input, x_c = x + h (u(x) + u(x_p)) / 2; its ratio |x_c - x_p| / limit;
    rejected above 1 (halved) unless at the finest; doubled below GROW_BELOW where on grid.
    Returns the sub-steps taken and tried as (begin, size, accepted), and x at the end."""
    def u(x):
        return FACTOR * x + OFFSET

    x, level, tried = 0.0, 0, []
    end = 1 << max_halvings
    for k in range(n_steps):
        time, position = k * STEP, 0
        next_time = (k + 1) * STEP
        while position < end:
            size = 1 << (max_halvings - level)
            begin = time if position == 0 else time + (position * STEP) / end
            after = next_time if position + size == end else time + ((position + size) * STEP) / end
            h = after - begin
            predicted = x + h * u(x)
            corrected = x + h * (0.5 * (u(x) + u(predicted)))
            ratio = abs(corrected - predicted) / limit
            if ratio > 1 and level < max_halvings:
                tried.append((begin, h, False))
                level += 1
                continue
            tried.append((begin, h, True))
            x, position = corrected, position + size
            if ratio < GROW_BELOW and level > 0 and position % (2 * size) == 0:
                level -= 1
    return tried, x


@pytest.mark.parametrize("limit, max_halvings", [(2e-3, 4), (2e-4, 3), (1.0, 2)])
def test_both_executors_take_the_documented_sub_steps(limit, max_halvings):
    tried, x_end = _documented_substeps(limit, max_halvings, 6)
    assert any(not accepted for _, _, accepted in tried) or limit == 1.0  # it rejects
    for executor_class in _executors():
        log = []
        plan, blocks = _loop(log, limit, max_halvings)
        loop = executor_class(plan)
        loop.exchange(0)
        loop.advance(0, 4)
        loop.advance(4, 6)   # two stretches: the level carries over
        # the plant's doSteps: a prediction and a corrector pass per sub-step tried
        steps = [(entry[2], entry[3]) for entry in log if entry[:2] == ("plant", "doStep")]
        assert steps == [(b, h) for b, h, _ in tried for _ in range(2)], executor_class.__name__
        assert loop.store[0] == pytest.approx(x_end, rel=1e-12)
        counts = plan.adaptive.counts()
        assert counts["substeps"] == sum(a for _, _, a in tried)
        assert counts["rejected"] == sum(not a for _, _, a in tried)
        # a rejected sub-step rolls every block back before the states are freed
        assert log.count(("controller", "setState")) == counts["substeps"] + 2 * counts["rejected"]
        assert all(not block.saved for block in blocks.values())


def test_the_sub_steps_tile_every_communication_step():
    tried, _ = _documented_substeps(2e-4, 5, 6)
    for k in range(6):
        taken = [(b, h) for b, h, a in tried if a and k * STEP <= b < (k + 1) * STEP - 1e-12]
        assert taken[0][0] == k * STEP
        assert all(b1 + h1 == pytest.approx(b2, abs=1e-15)
                   for (b1, h1), (b2, _) in zip(taken, taken[1:]))
        assert taken[-1][0] + taken[-1][1] == pytest.approx((k + 1) * STEP, abs=1e-15)
        assert {round(STEP / h) for _, h in taken} <= {2 ** m for m in range(6)}


def test_a_refused_rollback_of_a_rejected_sub_step_names_the_block():
    for executor_class in _executors():
        log = []
        plan, blocks = _loop(log, 1e-9, 4, refuse_set=3)
        loop = executor_class(plan)
        loop.exchange(0)
        with pytest.raises(StepFailure) as error:
            loop.advance(0, 2)
        assert (error.value.block.name, error.value.function, error.value.k) == (
            "controller", "fmi2SetFMUstate", 0)
        assert all(not block.saved for block in blocks.values()), executor_class.__name__


def test_the_ratio_is_relative_above_one_and_absolute_below():
    scales = Tolerance.from_setting(1e-3).scales({0: "a.y", 1: "b.y"})
    adaptive = Adaptive(scales, 4)
    assert adaptive.ratio([0.0, 100.0], [5e-4, 100.0]) == pytest.approx(0.5)      # absolute
    assert adaptive.ratio([0.0, 100.0], [0.0, 100.0 + 0.0505]) == pytest.approx(0.5)  # relative
    named = Tolerance.from_setting(["1e-3", "b.*=1e-6"]).scales({0: "a.y", 1: "b.y"})
    assert named == [(0, 1e-3, 1e-3), (1, 1e-6, 0.0)]
    assert Tolerance.from_setting({"b.y": 2e-6}).scales({0: "a.y", 1: "b.y"}) == [(1, 2e-6, 0.0)]


@pytest.mark.parametrize("setting, message", [
    (0.0, "tolerance = 0.0: must be a finite number > 0"),
    ("plant.theta=-1", "tolerance plant.theta = '-1': must be a finite number > 0"),
    ({"plant.theta": float("nan")}, "tolerance plant.theta = nan"),
    (True, "tolerance = True"),
    ([], "tolerance: no entry"),
    (["=1e-3"], "tolerance '=1e-3': no name before '='")])
def test_a_bad_tolerance_is_refused_naming_it(setting, message):
    with pytest.raises(ValueError) as error:
        RunOptions(corrections=1, tolerance=setting)
    assert message in str(error.value)


def test_a_tolerance_needs_corrections_and_held_predictions():
    with pytest.raises(ValueError, match="tolerance = 1e-06 with corrections = 0.*allowed: "
                                         "corrections >= 1 with extrapolation = 0"):
        RunOptions(tolerance=1e-6)
    with pytest.raises(ValueError, match="with corrections = 1 and extrapolation = 1"):
        RunOptions(tolerance=1e-6, corrections=1, extrapolation=1)


def _run(fmu_dir, step, stop_time, **options):
    return simulate_system("paper", fmu_dir=fmu_dir, blocks="native", figures=False, step=step,
                           stop_time=stop_time, **options).result


def test_a_pattern_that_matches_no_exchanged_output_is_refused(twin_fmu_dir):
    with pytest.raises(SystemDescriptionError) as error:
        _run(twin_fmu_dir, 1e-3, 0.01, corrections=1, tolerance={"plant.thetta": 1e-6})
    assert "tolerance plant.thetta=1e-06: matches no exchanged Real output" in str(error.value)
    assert "plant.theta" in str(error.value)


@pytest.mark.skipif(not HAVE_KERNEL, reason="the C kernel cannot be built here")
def test_both_executors_are_bit_identical_on_the_paper_with_a_tolerance(twin_fmu_dir):
    runs = [_run(twin_fmu_dir, 2e-3, 0.3, corrections=1, tolerance=1e-3, stepping=stepping)
            for stepping in ("compiled", "python")]
    a, b = (run.signals for run in runs)
    assert all(np.array_equal(a[name], b[name]) for name in a.dtype.names)
    assert runs[0].adaptive == runs[1].adaptive
    assert runs[0].adaptive["rejected"] > 0 and runs[0].adaptive["substeps"] > 150
    fixed = _run(twin_fmu_dir, 2e-3, 0.3, corrections=1)
    assert np.array_equal(a["time"], fixed.signals["time"])  # the recording grid as asked
    assert runs[0].run_notes()["adaptive"] == runs[0].adaptive
    assert "adaptive" not in fixed.run_notes()


STOP = 1.5                                       # the start transient and the fault at 1 s
REFERENCE_STEPS = tuple(2.5e-4 / 2 ** k for k in range(1, 5))   # 125 ... 15.6 us
GRID = 2e-3


def test_a_tolerance_on_theta_beats_the_fixed_step_at_fewer_do_steps(twin_fmu_dir):
    """Against the converged reference of the held Gauss-Seidel runs: sub-steps of a 2 ms
    step controlled on theta (1e-7 rad per sub-step) are more accurate than the fixed 1 ms
    corrected step with less than its doSteps (one prediction and one pass per sub-step)."""
    held = [_run(twin_fmu_dir, h, STOP, output_interval=GRID) for h in REFERENCE_STEPS]
    times = common_grid([r.signals["time"] for r in held])
    reference = richardson([r.signals["plant.theta"] for r in held], REFERENCE_STEPS)

    def error(result):
        common_grid([times, result.signals["time"]])
        return error_against(result.signals["plant.theta"], reference.values, times).max_abs

    adaptive = _run(twin_fmu_dir, 2e-3, STOP, output_interval=GRID, corrections=1,
                    tolerance={"plant.theta": 1e-7})
    fixed = _run(twin_fmu_dir, 1e-3, STOP, output_interval=GRID, corrections=1)
    counts = adaptive.adaptive
    do_steps = 2 * (counts["substeps"] + counts["rejected"])
    assert counts["forced"] == 0
    assert error(adaptive) < error(fixed)
    assert do_steps < 2 * round(STOP / 1e-3)


def test_the_command_line_runs_a_tolerance_and_says_what_the_control_did(twin_fmu_dir, tmp_path,
                                                                        capsys):
    import json

    from orchestration.cli.main import main

    out = tmp_path / "run"
    assert main(["run", "paper", "--blocks", "native", "--fmu-dir", str(twin_fmu_dir),
                 "--stop-time", "0.1", "--step", "0.002", "--corrections", "1",
                 "--tolerance", "plant.theta=1e-7", "--no-figures", "--out", str(out)]) == 0
    said = capsys.readouterr().out
    written = json.loads((out / "metrics.json").read_text())
    counts = written["adaptive"]
    assert counts["substeps"] >= 50 and counts["forced"] == 0  # 50 steps, none coarser
    assert (f"error control: {counts['substeps']} sub-steps taken, {counts['rejected']} "
            f"rejected") in said
    assert "--tolerance plant.theta=1e-07" in written["run"]["label"]
    assert written["run"]["settings"]["tolerance"] == ["plant.theta=1e-07"]
    assert main(["run", "paper", "--tolerance", "1e-3", "--quiet", "--no-figures",
                 "--out", str(tmp_path / "refused")]) == 2
    message = capsys.readouterr().err
    assert "tolerance = 0.001 with corrections = 0" in message and "Traceback" not in message


def test_a_run_with_sub_steps_looks_at_ctrl_c_between_short_stretches(twin_fmu_dir,
                                                                      monkeypatch):
    """Up to 2^max_halvings sub-steps a step: the loop hands the executor at most
    max(1, 100 >> max_halvings) steps at a time (and not the kernel's recording chunks)."""
    from orchestration.master import stepping

    stretches = []
    advance = stepping.CompiledExecutor.advance

    def recorded(self, k_begin, k_end):
        stretches.append(k_end - k_begin)
        return advance(self, k_begin, k_end)

    monkeypatch.setattr(stepping.CompiledExecutor, "advance", recorded)
    _run(twin_fmu_dir, 1e-3, 0.05, corrections=1, tolerance=1e-3, max_halvings=4,
         stepping="compiled")
    assert stretches and max(stretches) == 100 >> 4
    stretches.clear()
    _run(twin_fmu_dir, 1e-3, 0.05, corrections=1, tolerance=1e-3, max_halvings=8,
         stepping="compiled")
    assert stretches and max(stretches) == 1

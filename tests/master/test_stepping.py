"""The master's two step executors (orchestration/master/stepping.py): the compiled C loop and the
Python loop make the same FMI calls in the same order with the same arguments, stop at the
same failing call, and give bit-identical runs of the paper's system."""

from __future__ import annotations

import ctypes
from types import SimpleNamespace

import numpy as np
import pytest

from orchestration.api import simulate_system
from orchestration.master.simulation import SimulationError
from orchestration.master.stepping import (CompiledExecutor, KernelRecording, NonFiniteOutput, Plan,
                                           PythonExecutor, RealBatch, StepFailure, SteppingUnavailable,
                                           VALUE_KINDS, executor)
from scripted_blocks import HAVE_KERNEL, ScriptedBlock

needs_kernel = pytest.mark.skipif(not HAVE_KERNEL, reason="the C kernel cannot be built here")


def _scripted_plan(log, t0=0.25, step=0.1, **b_options):
    """a.y0 -> b.u0 ; b.y0, b.y1 -> a.u0, a.u1 (a Gauss-Seidel chain, 3 slots)."""
    a = ScriptedBlock("a", 1, log, n_out=1, n_in=2, gain=1.0)
    b = ScriptedBlock("b", 2, log, n_out=2, n_in=1, gain=10.0, **b_options)
    schedule = [RealBatch(a, "get", ["y0"], [0]), RealBatch(b, "set", ["u0"], [0]),
                RealBatch(b, "get", ["y0", "y1"], [1, 2]), RealBatch(a, "set", ["u0", "u1"], [1, 2])]
    initial = [RealBatch(a, "get", ["y0"], [0]), RealBatch(b, "set", ["u0"], [0])]
    return Plan(schedule, initial, [a, b], 3, t0, step)


def _run(executor_class, stop_k=7, **options):
    log = []
    loop = executor_class(_scripted_plan(log, **options))
    failure = None
    try:
        loop.exchange(0)
        loop.advance(0, 3)
        loop.advance(3, stop_k)
    except (StepFailure, NonFiniteOutput) as error:
        failure = (type(error).__name__, error.block.name, error.k,
                   getattr(error, "status", None), getattr(error, "name", None))
    return log, list(loop.store), failure


def _expected_log(t0=0.25, step=0.1, stop_k=7):
    """The calls the documented loop makes, written out independently of both executors."""
    log, a_steps, b_steps = [], 0, 0
    a_inputs, b_input = [0.0, 0.0], 0.0
    # exchange at t_0 (initial schedule)
    y_a = 1.0 * a_steps + sum(a_inputs) + 0
    log += [("a", "get", (0,)), ("b", "set", (y_a,))]
    b_input = y_a
    for k in range(stop_k):
        time = t0 + k * step
        h = (t0 + (k + 1) * step) - time
        log += [("a", "doStep", time, h), ("b", "doStep", time, h)]
        a_steps, b_steps = a_steps + 1, b_steps + 1
        y_a = 1.0 * a_steps + sum(a_inputs) + 0
        b_input = y_a
        y_b = [10.0 * b_steps + b_input + vr for vr in (0, 1)]
        a_inputs = y_b
        log += [("a", "get", (0,)), ("b", "set", (y_a,)), ("b", "get", (0, 1)),
                ("a", "set", tuple(y_b))]
    return log


@needs_kernel
def test_both_executors_make_the_documented_calls_in_order():
    expected = _expected_log()
    for executor_class in (PythonExecutor, CompiledExecutor):
        log, store, failure = _run(executor_class)
        assert failure is None
        assert log == expected, executor_class.__name__
        assert store == [expected[-3][2][0], *expected[-1][2]]


@needs_kernel
@pytest.mark.parametrize("options, expected", [
    (dict(fail_step=5, status=2), ("StepFailure", "b", 4, 2, None)),    # discard from doStep
    (dict(fail_step=2, status=4), ("StepFailure", "b", 1, 4, None)),    # fatal, inside the first stretch
    (dict(nan_after=4), ("NonFiniteOutput", "b", 4, None, "y0")),      # NaN read at t_4
])
def test_both_executors_stop_at_the_same_failing_call(options, expected):
    runs = [_run(executor_class, **options) for executor_class in (PythonExecutor, CompiledExecutor)]
    assert runs[0] == runs[1]
    log, _, failure = runs[0]
    assert failure == expected
    last = log[-1]
    assert last[0] == "b" and last[1] == ("doStep" if expected[0] == "StepFailure" else "get")


@needs_kernel
def test_set_batches_take_their_values_by_slot_wherever_they_stand():
    """b's outputs set into a's inputs in reverse slot order, by the 4th and again by the 66th
    batch of the schedule (61 more reads of a between): both executors make the documented
    calls with the values of those slots (the compiled loop hands a set batch its values
    straight from the store only where its slots are consecutive, within the first 64
    batches)."""
    def plan(log):
        a = ScriptedBlock("a", 1, log, n_out=1, n_in=2, gain=1.0)
        b = ScriptedBlock("b", 2, log, n_out=2, n_in=1, gain=10.0)
        schedule = [RealBatch(a, "get", ["y0"], [0]), RealBatch(b, "set", ["u0"], [0]),
                    RealBatch(b, "get", ["y0", "y1"], [1, 2]),
                    RealBatch(a, "set", ["u1", "u0"], [2, 1]),
                    *[RealBatch(a, "get", ["y0"], [0]) for _ in range(61)],
                    RealBatch(a, "set", ["u1", "u0"], [2, 1])]
        return Plan(schedule, schedule[:2], [a, b], 3, 0.0, 0.1)

    expected, a_inputs, n_steps = [("a", "get", (0,)), ("b", "set", (0.0,))], [0.0, 0.0], 5
    for k in range(n_steps):
        expected += [("a", "doStep", k * 0.1, (k + 1) * 0.1 - k * 0.1),
                     ("b", "doStep", k * 0.1, (k + 1) * 0.1 - k * 0.1)]
        y_a = 1.0 * (k + 1) + sum(a_inputs)
        y_b = [10.0 * (k + 1) + y_a + vr for vr in (0, 1)]
        a_inputs = [y_b[0], y_b[1]]
        expected += [("a", "get", (0,)), ("b", "set", (y_a,)), ("b", "get", (0, 1)),
                     ("a", "set", (y_b[1], y_b[0])), *[("a", "get", (0,))] * 61,
                     ("a", "set", (y_b[1], y_b[0]))]
    for executor_class in (PythonExecutor, CompiledExecutor):
        log = []
        loop = executor_class(plan(log))
        loop.exchange(0)
        loop.advance(0, 2)
        loop.advance(2, n_steps)
        assert log == expected, executor_class.__name__
        # the reads after a's inputs were set: a's output on them
        assert list(loop.store) == [1.0 * n_steps + sum(a_inputs), *y_b], executor_class.__name__


@needs_kernel
@pytest.mark.parametrize("n_out, nan_only", [(1, 0), (2, 1), (3, 0), (3, 2), (4, 3)])
def test_a_non_finite_output_anywhere_in_a_batch_stops_both_executors_alike(n_out, nan_only):
    """b's output y<nan_only> alone NaN from t_2, in a batch of n_out: both executors stop at
    the same call naming it, the store as it was before that get."""
    def plan(log):
        a = ScriptedBlock("a", 1, log, n_out=1, n_in=n_out, gain=1.0)
        b = ScriptedBlock("b", 2, log, n_out=n_out, n_in=1, gain=10.0, nan_after=2,
                          nan_only=nan_only)
        outputs, slots = [f"y{i}" for i in range(n_out)], list(range(1, n_out + 1))
        schedule = [RealBatch(a, "get", ["y0"], [0]), RealBatch(b, "set", ["u0"], [0]),
                    RealBatch(b, "get", outputs, slots),
                    RealBatch(a, "set", [f"u{i}" for i in range(n_out)], slots)]
        return Plan(schedule, schedule[:2], [a, b], n_out + 1, 0.0, 0.1)

    runs = []
    for executor_class in (PythonExecutor, CompiledExecutor):
        loop = executor_class(plan([]))
        loop.exchange(0)
        with pytest.raises(NonFiniteOutput) as info:
            loop.advance(0, 4)
        runs.append((info.value.name, info.value.k, list(loop.store)))
    assert runs[0] == runs[1]
    name, k, store = runs[0]
    assert (name, k) == (f"y{nan_only}", 2)
    y_a = [1.0 * 1 + 0.0, None]                          # a's output at t_1 (no inputs yet)
    y_b = [10.0 * 1 + y_a[0] + vr for vr in range(n_out)]  # b's at t_1, set into a
    y_a[1] = 1.0 * 2 + sum(y_b)                           # a's output at t_2
    assert store == [y_a[1], *y_b]  # b's outputs of t_1: its failing get at t_2 stored nothing


@needs_kernel
@pytest.mark.parametrize("b_columns", [(1, 2), (2, 1)])
def test_the_kernel_records_each_value_in_its_column(b_columns):
    """b's two outputs and a's one recorded by the kernel at every 2nd point and the last: rows
    [t_k, b.y0, b.y1, a.y0] of the documented loop, b's two swapped where its columns are (the
    kernel writes a batch of consecutive columns in place, any other one column by column)."""
    log = []
    plan = _scripted_plan(log)
    a, b = plan.blocks

    def reader(block, n):
        return SimpleNamespace(block=block, vrs=(ctypes.c_uint * n)(*range(n)), n=n,
                               values=(ctypes.c_double * n)(), value_kind=VALUE_KINDS["Real"])

    recording = KernelRecording([reader(b, 2), reader(a, 1)], every=2, k_last=5, capacity=8)
    recording._keep[0][0], recording._keep[0][1] = b_columns  # b's columns, as given
    loop = CompiledExecutor(plan)
    loop.exchange(0)
    assert loop.advance_recording(0, 5, [recording]) is None
    expected, a_inputs = [], [0.0, 0.0]
    for k in range(1, 6):
        y_a = 1.0 * k + sum(a_inputs)
        a_inputs = [10.0 * k + y_a + vr for vr in (0, 1)]  # b's outputs, set into a
        if k % 2 == 0 or k == 5:
            row = [0.25 + k * 0.1, 0.0, 0.0, 1.0 * k + sum(a_inputs)]
            row[b_columns[0]], row[b_columns[1]] = a_inputs
            expected.append(row)
    assert recording.taken().tolist() == expected


def test_python_executor_runs_without_a_compiler(monkeypatch):
    monkeypatch.setenv("CC", "no-such-compiler-anywhere")
    monkeypatch.setenv("TIMOSHENKO_COSIM_CACHE", "/nonexistent/cache-for-this-test")
    monkeypatch.setattr("orchestration.master.stepping._fallback_warned", False)
    plan = _scripted_plan([])
    with pytest.warns(RuntimeWarning, match="no-such-compiler-anywhere"):
        assert executor(plan, "auto").name == "python"
    with pytest.raises(SteppingUnavailable, match="no-such-compiler-anywhere"):
        executor(plan, "compiled")
    with pytest.raises(ValueError, match="stepping = 'fast'"):
        executor(plan, "fast")


@needs_kernel
@pytest.mark.parametrize("options", [
    dict(output_interval=0.01, profile_interval=0.05),
    dict(output_interval=0.007, profile_interval=0.003, ordering="jacobi", step=5e-4),
    dict(output_interval=None, profile_interval=None, stop_time=0.05),
])
def test_paper_runs_are_bit_identical_with_either_executor(fmu_dir, options):
    options = {"stop_time": 0.5, **options}
    runs = {mode: simulate_system("paper", fmu_dir=fmu_dir, figures=False, stepping=mode, **options)
            for mode in ("python", "compiled")}
    assert {mode: run.result.stepping for mode, run in runs.items()} == {
        "python": "python", "compiled": "compiled"}
    a, b = (runs[m].result for m in ("python", "compiled"))
    assert a.signals.dtype == b.signals.dtype and len(a.signals) == len(b.signals)
    for name in a.signals.dtype.names:
        assert np.array_equal(a.signals[name], b.signals[name]), name
    for name in a.profiles.dtype.names:
        assert np.array_equal(a.profiles[name], b.profiles[name]), name
    # the recording grid: every multiple of the interval, and the end
    step = options.get("step", 1e-3)
    every = round((options["output_interval"] or step) / step)
    n_steps = round(options["stop_time"] / step)
    ks = sorted(set(range(0, n_steps + 1, every)) | {n_steps})
    assert np.array_equal(a.signals["time"], [0.0 + k * step for k in ks])


@needs_kernel
def test_a_failing_block_is_reported_the_same_by_both_executors(fmu_dir):
    errors = {}
    for mode in ("python", "compiled"):
        with pytest.raises(SimulationError) as info:
            simulate_system("paper", fmu_dir=fmu_dir, stop_time=5.0, figures=False,
                            stepping=mode, set={"controller.k1": 300.0})
        errors[mode] = info.value
    a, b = errors["python"], errors["compiled"]
    assert (a.block, a.time, len(a.result.signals)) == (b.block, b.time, len(b.result.signals))
    assert str(a) == str(b) and f"at t = {a.time:.6g} s" in str(a)


def test_cli_refuses_compiled_stepping_without_a_compiler(fmu_dir, tmp_path):
    import os
    import subprocess
    import sys

    env = dict(os.environ, CC="no-such-compiler-anywhere",
               TIMOSHENKO_COSIM_CACHE=str(tmp_path / "empty-cache"))
    done = subprocess.run(
        [sys.executable, "-m", "orchestration.cli", "run", "paper", "--fmu-dir", str(fmu_dir),
         "--stop-time", "0.01", "--out", str(tmp_path / "run"), "--no-figures", "--quiet",
         "--stepping", "compiled"], capture_output=True, text=True, env=env)
    assert done.returncode == 2
    assert "C compiler 'no-such-compiler-anywhere' not found" in done.stderr


@needs_kernel
@pytest.mark.parametrize("stepping", ["compiled", "python"])
def test_timed_calls_cover_every_call_and_fit_in_the_wall_time(fmu_dir, stepping):
    run = simulate_system("paper", fmu_dir=fmu_dir, stop_time=0.2, figures=False,
                          stepping=stepping, time_calls=True).result
    calls = {(component, call): seconds for component, call, seconds in run.call_times}
    assert set(calls) == {
        ("plant", "fmi2GetReal[11]"), ("controller", "fmi2SetReal[11]"),
        ("controller", "fmi2GetReal[3]"), ("actuator", "fmi2SetReal[3]"),
        ("actuator", "fmi2GetReal[3]"), ("plant", "fmi2SetReal[3]"),
        ("plant", "fmi2DoStep"), ("controller", "fmi2DoStep"), ("actuator", "fmi2DoStep"),
        ("master", "recording")}
    assert all(seconds > 0 for seconds in calls.values())
    assert sum(calls.values()) < run.wall_time  # the timed calls lie inside the run


@pytest.mark.skipif(not HAVE_KERNEL, reason="no C compiler here")
def test_the_kernel_compiles_without_warnings(tmp_path):
    import subprocess

    from orchestration.master.stepping import CFLAGS, SOURCE, _fmi_headers

    done = subprocess.run(["gcc", *CFLAGS, "-Werror", f"-I{_fmi_headers()}", "-o",
                           str(tmp_path / "k.so"), str(SOURCE), "-lm"],
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stderr

"""The recording inside the compiled kernel (``orchestration.master.kernel_recording``) against the
master's Python loop (``stepping="python"``, which records from Python at every point): the same
rows, profiles, files and errors, bit for bit, where the kernel records; the Python recorder
where it does not apply."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from orchestration.api import simulate_system
from orchestration.master import kernel_recording
from orchestration.master.simulation import SimulationDiverged

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="the kernel needs gcc")


@pytest.fixture
def kernel_calls(monkeypatch) -> list:
    """The runs that recorded in the kernel (one entry per run)."""
    calls = []
    original = kernel_recording.step_through_in_kernel

    def counted(*args, **kwargs):
        calls.append(args[0].settings)
        return original(*args, **kwargs)

    monkeypatch.setattr(kernel_recording, "step_through_in_kernel", counted)
    return calls


def _same(a, b) -> None:
    assert a.signals.dtype == b.signals.dtype
    assert a.signals.tobytes() == b.signals.tobytes()
    assert (a.profiles is None) == (b.profiles is None)
    if a.profiles is not None:
        assert a.profiles.tobytes() == b.profiles.tobytes()
    assert (a.steps, a.error) == (b.steps, b.error)


@pytest.mark.parametrize("options", [
    {},                                               # the defaults: 0.01 s rows, 0.05 s profiles
    {"stop_time": 0.4035, "step": 5e-4, "output_interval": 0.0025, "profile_interval": 0.005},
    {"output_interval": None, "profile_interval": 0.002, "stop_time": 0.1},
])
def test_kernel_rows_and_files_are_the_python_recorders(fmu_dir, tmp_path, kernel_calls, options):
    """Rows (more than one call of the kernel's worth, a last point off the grid), profiles and
    both CSV files equal to the Python loop's."""
    options = {"stop_time": 0.8, **options}
    runs = {mode: simulate_system("paper", fmu_dir=fmu_dir, figures=False, stepping=mode,
                                  out_dir=tmp_path / mode, **options).result
            for mode in ("python", "compiled")}
    assert len(kernel_calls) == 1  # the compiled run, not the Python one
    _same(runs["python"], runs["compiled"])
    assert len(runs["compiled"].signals) > kernel_recording.CHUNK_ROWS
    for name in ("signals.csv", "profiles.csv"):
        python, compiled = ((tmp_path / mode / name).read_bytes() for mode in ("python", "compiled"))
        assert python == compiled, name


def test_a_row_outside_the_envelope_stops_the_run_as_the_python_loop_does(fmu_dir, kernel_calls):
    """|tip force| <= 2 N is left mid-run (~0.8 s, inside a call of the kernel): the same
    error, time, rows (up to the row outside) and profiles (before its time)."""
    errors = {}
    for mode in ("python", "compiled"):
        with pytest.raises(SimulationDiverged) as info:
            simulate_system("paper", fmu_dir=fmu_dir, figures=False, stepping=mode,
                            stop_time=1.5, envelope={"actuator.tip_force": 2.0})
        errors[mode] = info.value
    assert len(kernel_calls) == 1
    a, b = errors["python"], errors["compiled"]
    assert str(a) == str(b) and (a.signal, a.value, a.time) == (b.signal, b.value, b.time)
    assert type(b.time) is type(b.value) is float  # as the Python loop's (repr in a table)
    assert 0.1 < a.time < 1.5 and abs(a.value) > 2.0
    _same(a.result, b.result)
    assert a.result.signals["time"][-1] == a.time
    assert np.all(b.result.profiles["time"] < a.time)


@pytest.mark.parametrize("options", [
    {"time_calls": True},                               # timed calls: the Python recorder
    {"record": ["plant.theta"]},                        # exchanged bounded values not recorded
    {"output_interval": 0.01, "profile_interval": 0.015},  # profiles between the rows
    {"output_interval": 0.2, "stop_time": 0.4},         # longer than a stretch between rows
])
def test_the_python_recorder_where_the_kernel_would_differ(fmu_dir, kernel_calls, options):
    options = {"stop_time": 0.3, **options}
    runs = {mode: simulate_system("paper", fmu_dir=fmu_dir, figures=False, stepping=mode,
                                  **options).result for mode in ("python", "compiled")}
    assert kernel_calls == []
    _same(runs["python"], runs["compiled"])

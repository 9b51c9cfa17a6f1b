"""A prepared system (``orchestration.api.prepare_system``): many runs in one process with the
FMUs loaded once. Each run must equal the same run made alone (no state of one run reaches
the next), a failed run must not spoil the next, and every run's bindings are checked."""

from __future__ import annotations

import os
import shutil

import numpy as np
import pytest

from orchestration.api import prepare_system, simulate_system
from orchestration.fmi.block import LoadedBlocks
from orchestration.master.simulation import SimulationDiverged, simulate
from orchestration.system.builtin import builtin_system
from orchestration.system.checks import read_description
from orchestration.system.description import SystemDescriptionError

STOP = 0.3
WEAK = {"actuator.tip_force_effectiveness": 0.1, "controller.k1": 40.0}
NOMINAL = {}


def _assert_same_run(a, b) -> None:
    assert a.result.signals.dtype.names == b.result.signals.dtype.names
    for name in a.result.signals.dtype.names:
        np.testing.assert_array_equal(a.result.signals[name], b.result.signals[name],
                                      err_msg=name)
    for name in a.result.profiles.dtype.names:
        np.testing.assert_array_equal(a.result.profiles[name], b.result.profiles[name],
                                      err_msg=name)


@pytest.mark.parametrize("blocks", ["native", "python"])
def test_each_run_of_a_prepared_system_equals_the_same_run_alone(fmu_dir, twin_fmu_dir, blocks):
    """Runs with other parameters in between give what a run in a fresh process state gives:
    every run instantiates its blocks afresh (a reused instance would start the third run
    where the second ended, with the second's parameters)."""
    folder = twin_fmu_dir if blocks == "native" else fmu_dir
    alone = {name: simulate_system("paper", fmu_dir=folder, blocks=blocks, stop_time=STOP,
                                   set=values, figures=False)
             for name, values in (("nominal", NOMINAL), ("weak", WEAK))}
    with prepare_system("paper", fmu_dir=folder, blocks=blocks) as paper:
        runs = [(name, paper.simulate(stop_time=STOP, set=values, figures=False))
                for name, values in (("nominal", NOMINAL), ("weak", WEAK), ("nominal", NOMINAL),
                                     ("weak", WEAK))]
    for name, run in runs:
        _assert_same_run(run, alone[name])
    # the two settings do differ (the comparison can tell runs apart)
    assert not np.array_equal(alone["nominal"].result.signals["actuator.tip_force"],
                              alone["weak"].result.signals["actuator.tip_force"])


def test_a_failed_run_does_not_spoil_the_next(twin_fmu_dir):
    """A run that diverges (a step above the loop's stability limit) is reported as such; the
    next run of the same prepared system equals the run alone."""
    alone = simulate_system("paper", fmu_dir=twin_fmu_dir, blocks="native", stop_time=STOP,
                            figures=False)
    with prepare_system("paper", fmu_dir=twin_fmu_dir, blocks="native") as paper:
        with pytest.raises(SimulationDiverged):
            paper.simulate(stop_time=2.0, step=0.01, figures=False)
        _assert_same_run(paper.simulate(stop_time=STOP, figures=False), alone)


def test_every_run_checks_its_own_bindings(fmu_dir):
    """After good runs, a value outside the declared range is refused before anything runs,
    with the message a run alone gives; a value checked once is not refused later."""
    bad = {"actuator.tip_force_effectiveness": 7.0}
    with pytest.raises(SystemDescriptionError) as alone:
        simulate_system("paper", fmu_dir=fmu_dir, stop_time=STOP, set=bad, figures=False)
    with prepare_system("paper", fmu_dir=fmu_dir) as paper:
        paper.simulate(stop_time=0.01, figures=False)
        paper.simulate(stop_time=0.01, set=WEAK, figures=False)
        with pytest.raises(SystemDescriptionError) as warm:
            paper.simulate(stop_time=STOP, set=bad, figures=False)
        assert str(warm.value) == str(alone.value)
        assert "tip_force_effectiveness = 7.0 is out of range" in str(warm.value)
        paper.simulate(stop_time=0.01, set=WEAK, figures=False)


def test_a_changed_fmu_file_is_loaded_again(fmu_dir, tmp_path):
    """The loaded block of an FMU file stays while the file is unchanged; a new version of the
    file (here: a new modification time) is loaded anew."""
    path = tmp_path / "FaultyActuator.fmu"
    path.write_bytes((fmu_dir / "FaultyActuator.fmu").read_bytes())
    with LoadedBlocks() as loaded:
        first = loaded.block("actuator", path, read_description(path))
        assert loaded.block("actuator", path, read_description(path)) is first
        status = path.stat()
        os.utime(path, ns=(status.st_atime_ns, status.st_mtime_ns + 10**9))
        again = loaded.block("actuator", path, read_description(path))
        assert again is not first and again.md is not first.md


def test_loaded_blocks_run_one_run_at_a_time(fmu_dir):
    with LoadedBlocks() as loaded:
        loaded.running = True  # as during a run
        with pytest.raises(RuntimeError, match="one run at a time"):
            simulate(builtin_system("paper", fmu_dir), stop_time=0.01, loaded=loaded)


def test_a_changed_fmu_file_is_checked_again(fmu_dir, tmp_path):
    """The checks of a system are remembered for the runs of a process; an FMU file replaced
    by another (here the actuator's by the baseline controller's) is checked again before
    anything runs, and refused, as a run in a new process refuses it."""
    folder = tmp_path / "fmus"
    shutil.copytree(fmu_dir, folder)
    system = builtin_system("paper", folder)
    simulate(system, stop_time=0.01)
    actuator = folder / "FaultyActuator.fmu"
    shutil.copy(fmu_dir / "BaselineController.fmu", actuator)
    status = actuator.stat()
    os.utime(actuator, ns=(status.st_atime_ns, status.st_mtime_ns + 10**9))
    with pytest.raises(SystemDescriptionError, match="BaselineController has no variable"):
        simulate(system, stop_time=0.01)


@pytest.mark.parametrize("kind", ["builtin", "ssp"])
def test_a_closed_prepared_system_refuses_to_run(fmu_dir, tmp_path, monkeypatch, kind):
    """After close(): PreparedSystemClosed, never a silent reload of the FMUs, never a
    FileNotFoundError naming the removed extraction of an .ssp."""
    import tempfile

    from orchestration.api import PreparedSystemClosed
    from orchestration.system.ssp import write_ssp

    monkeypatch.setenv("TMPDIR", str(tmp_path / "tmp"))
    (tmp_path / "tmp").mkdir()
    monkeypatch.setattr(tempfile, "tempdir", None)
    system = "paper"
    if kind == "ssp":
        system = write_ssp(builtin_system("paper", fmu_dir, 0.02), tmp_path / "paper.ssp")
    prepared = prepare_system(system, fmu_dir=fmu_dir, stop_time=0.02)
    prepared.simulate(figures=False)
    prepared.close()
    # what stays: this process's checked copies of the FMUs (cache.hold, removed at its exit)
    left = sorted((tmp_path / "tmp").iterdir())
    assert [p.name for p in left if not p.name.startswith("timoshenko-fmu-")] == []
    for _ in range(2):  # and again: the same error, nothing loaded or extracted meanwhile
        with pytest.raises(PreparedSystemClosed, match="the prepared system is closed"):
            prepared.simulate(figures=False)
    assert sorted((tmp_path / "tmp").iterdir()) == left
    prepared.close()  # closing twice is harmless

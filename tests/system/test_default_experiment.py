"""The DefaultExperiment of a system file and of a lone FMU gives the defaults of ``run``:
an .ssd's start and stop time and libcosim's OSP annotation
``osp:FixedStepAlgorithm baseStepSize`` as the step; a lone FMU's startTime, stopTime and
stepSize. Options given on the command line (or to the API) win.

The FMUs are tests/data/foreign_msd's (tests/support/foreign_msd.py), built with gcc.
"""

from __future__ import annotations

import json
import math
import shutil

import numpy as np
import pytest
from fmpy.util import read_csv

from foreign_msd import build_fmu, build_system, description_of, needs_gcc
from orchestration.api import simulate_system
from orchestration.cli.main import main
from orchestration.system.description import SystemDescriptionError
from orchestration.system.ssp import read_system, write_ssd

pytestmark = needs_gcc

#: the OSP annotation's step and the DefaultExperiment of tests/data/foreign_msd/system.ssd
SSD_STEP, SSD_STOP = 0.01, 20.0
#: the DefaultExperiment of tests/data/foreign_msd/MassSpringDamper.xml
FMU_STEP, FMU_STOP = 0.02, 4.0


@pytest.fixture(scope="module")
def system(tmp_path_factory):
    return build_system(tmp_path_factory.mktemp("foreign_msd"))


@pytest.fixture(scope="module")
def lone_fmu(tmp_path_factory):
    """The mass-spring-damper alone, its force F a parameter (nothing feeds an input)."""
    xml = description_of("MassSpringDamper").replace(
        'name="F" valueReference="5" causality="input" variability="continuous">',
        'name="F" valueReference="5" causality="parameter" variability="fixed" initial="exact">')
    return build_fmu("MassSpringDamper", tmp_path_factory.mktemp("alone"), xml)


def test_the_osp_annotation_and_the_experiment_are_read(system):
    read = read_system(system)
    assert (read.start_time, read.stop_time, read.step) == (0.0, SSD_STOP, SSD_STEP)


def test_a_run_without_options_takes_the_systems_step(system):
    report = simulate_system(system, stop_time=1.0, figures=False)
    assert report.result.step == SSD_STEP
    time = report.result.signals["time"]
    assert len(time) == 101 and np.allclose(np.diff(time), SSD_STEP, rtol=0, atol=1e-12)
    assert "--step" not in report.label.text  # the system's own step is no option


def test_the_command_line_wins(system, tmp_path):
    out = tmp_path / "given"
    assert main(["run", str(system), "--step", "0.05", "--stop-time", "1", "--out", str(out),
                 "--quiet", "--no-figures"]) == 0
    time = read_csv(str(out / "signals.csv"))["time"]
    assert len(time) == 21 and time[-1] == pytest.approx(1.0)
    settings = json.loads((out / "metrics.json").read_text())["run"]["settings"]
    assert settings["step_s"] == 0.05 and settings["stop_time_s"] == 1.0
    assert read_system(out / "system.ssp").step == 0.05  # the system as it ran


def test_start_and_stop_time_of_the_experiment(system, tmp_path):
    ssd = tmp_path / "system.ssd"
    ssd.write_text(system.read_text().replace('startTime="0" stopTime="20"',
                                              'startTime="1" stopTime="1.5"'))
    for fmu in system.parent.glob("*.fmu"):
        shutil.copy(fmu, tmp_path / fmu.name)
    time = simulate_system(ssd, figures=False).result.signals["time"]
    assert time[0] == 1.0 and time[-1] == pytest.approx(1.5) and len(time) == 51


def test_an_experiment_without_a_stop_time_runs_ten_seconds_from_its_start(system, tmp_path):
    """SSP leaves stopTime optional: the run's default (defaults.STOP_TIME = 10 s) after the
    experiment's start, on the system's step; the run label states it."""
    ssd = tmp_path / "system.ssd"
    ssd.write_text(system.read_text().replace('startTime="0" stopTime="20"', 'startTime="2"'))
    for fmu in system.parent.glob("*.fmu"):
        shutil.copy(fmu, tmp_path / fmu.name)
    assert read_system(ssd).stop_time is None
    out = tmp_path / "out"
    assert main(["run", str(ssd), "--out", str(out), "--quiet", "--no-figures"]) == 0
    time = read_csv(str(out / "signals.csv"))["time"]
    assert time[0] == 2.0 and time[-1] == pytest.approx(12.0) and len(time) == 1001
    settings = json.loads((out / "metrics.json").read_text())["run"]["settings"]
    assert settings["stop_time_s"] == pytest.approx(12.0)


def test_a_step_that_is_no_time_is_refused_by_name(system, tmp_path):
    ssd = tmp_path / "system.ssd"
    ssd.write_text(system.read_text().replace('baseStepSize="0.01"', 'baseStepSize="-1"'))
    with pytest.raises(SystemDescriptionError, match=r"baseStepSize='-1'.*finite time > 0"):
        read_system(ssd)


def test_a_written_ssd_keeps_the_step(system, tmp_path):
    again = read_system(write_ssd(read_system(system), system.parent / "again.ssd"))
    assert again.step == SSD_STEP and again.stop_time == SSD_STOP


def test_a_lone_fmu_runs_on_its_default_experiment(lone_fmu, tmp_path):
    """m x'' + c x' + k x = F from rest: the analytic step response, to RK4's round-off."""
    out = tmp_path / "alone"
    assert main(["run", str(lone_fmu), "--set", "MassSpringDamper.F=2", "--out", str(out),
                 "--quiet", "--no-figures"]) == 0
    signals = read_csv(str(out / "signals.csv"))
    t = signals["time"]
    assert len(t) == round(FMU_STOP / FMU_STEP) + 1 and t[-1] == pytest.approx(FMU_STOP)
    assert np.allclose(np.diff(t), FMU_STEP, rtol=0, atol=1e-12)
    m, c, k, force = 1.0, 0.5, 4.0, 2.0  # the model description's starts, and F
    omega, zeta = math.sqrt(k / m), c / (2.0 * math.sqrt(k * m))
    damped = omega * math.sqrt(1.0 - zeta ** 2)
    x = force / k * (1.0 - np.exp(-zeta * omega * t) * (
        np.cos(damped * t) + zeta * omega / damped * np.sin(damped * t)))
    assert np.max(np.abs(signals["MassSpringDamper.x"] - x)) < 1e-9
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["final.MassSpringDamper.x"] == signals["MassSpringDamper.x"][-1]

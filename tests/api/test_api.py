"""The Python API (orchestration/api.py) through the built FMUs: the paper's scenario and the
free arm against the paper's claims, the files a run writes, replacements, a run stopped by a
bad parameter or a failing block.

Independent expectations: the paper's claims (Section 4) as numeric bounds, fmpy's CSV reader,
a second build of the same FMU, the checks' own problem lists.
"""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest
from fmpy.util import read_csv

from fmus.interface import CHANNEL_NAMES, COMMANDS
from orchestration import SimulationError, SystemDescriptionError, simulate_system

THETA_D = math.pi / 3


@pytest.fixture(scope="module")
def paper_run(fmu_dir, tmp_path_factory):
    out = tmp_path_factory.mktemp("paper")
    return simulate_system("paper", fmu_dir=fmu_dir, stop_time=10.0, out_dir=out, figures=False), out


@pytest.fixture(scope="module")
def free_run(fmu_dir):
    return simulate_system("free", fmu_dir=fmu_dir, stop_time=10.0, figures=False)


def _paper_criteria(signals):
    t = signals["time"]
    late = (t >= 5.0) & (t <= 10.0)
    return (np.max(np.abs(signals["plant.theta"][late] - THETA_D)),
            np.max(np.abs(signals["plant.gamma_tip"][late])),
            np.max(np.abs(signals["plant.alpha_tip"][late])))


def test_paper_scenario_holds_the_arm_at_theta_d(paper_run):
    report, _ = paper_run
    e, gamma, alpha = _paper_criteria(report.result.signals)
    assert e < 0.01 and gamma < 0.02 and alpha < 0.02, (e, gamma, alpha)


def test_paper_scenario_actuators_lose_effectiveness_at_1_s(paper_run):
    report, _ = paper_run
    s = report.result.signals
    t = s["time"]
    for channel, remaining in zip(CHANNEL_NAMES, (0.2, 0.5, 0.3)):
        tau, v = s[f"actuator.{channel}"], s[f"actuator.{channel}_ideal"]
        moving = np.abs(v) > 1e-9
        after = (t >= 1.0) & moving
        before = (t < 1.0) & moving
        assert after.sum() > 100 and before.sum() > 10
        np.testing.assert_allclose(tau[after] / v[after], remaining, rtol=1e-12)
        np.testing.assert_allclose(tau[before] / v[before], 1.0, rtol=1e-12)


def test_free_arm_fails_every_criterion(free_run):
    e, gamma, alpha = _paper_criteria(free_run.result.signals)
    assert e >= 0.01 and gamma >= 0.02 and alpha >= 0.02, (e, gamma, alpha)


def test_results_on_disk_are_readable_by_fmpy(paper_run):
    report, out = paper_run
    signals = read_csv(out / "signals.csv")
    assert signals.dtype.names == report.result.signals.dtype.names
    np.testing.assert_array_equal(signals["plant.theta"], report.result.signals["plant.theta"])
    profiles = read_csv(out / "profiles.csv")
    assert profiles["plant.gamma"].shape[1] == report.result.profiles["plant.gamma"].shape[1]
    # profiles at their own, coarser interval: 0.05 s by default against 0.01 s for signals
    assert len(profiles) == 201 and len(signals) == 1001
    # the profile's tip element is the tip deflection output at the same instants
    idx = np.searchsorted(signals["time"], profiles["time"])
    np.testing.assert_allclose(profiles["plant.gamma"][:, -1], signals["plant.gamma_tip"][idx],
                               rtol=0, atol=1e-15)
    assert (out / "metrics.json").is_file() and (out / "system.ssp").is_file()


def test_replacement_by_a_second_build_gives_the_same_run(fmu_dir, tmp_path):
    subprocess.run([sys.executable, "-c",
                    "from fmus.build import build_fmu; import sys; "
                    "build_fmu('FaultyActuator', sys.argv[1], model_identifier='OtherActuator')",
                    str(tmp_path)], check=True)
    other = tmp_path / "OtherActuator.fmu"
    a = simulate_system("paper", fmu_dir=fmu_dir, stop_time=1.2, figures=False).result.signals
    b = simulate_system("paper", fmu_dir=fmu_dir, stop_time=1.2, figures=False,
                        replace={"actuator": other}).result.signals
    np.testing.assert_array_equal(a["actuator.tip_force"], b["actuator.tip_force"])
    np.testing.assert_array_equal(a["plant.theta"], b["plant.theta"])


def test_incompatible_replacement_is_rejected_with_every_mismatch(fmu_dir):
    with pytest.raises(SystemDescriptionError) as info:
        simulate_system("paper", fmu_dir=fmu_dir, stop_time=0.1, figures=False,
                        replace={"actuator": fmu_dir / "BaselineController.fmu"})
    problems = info.value.problems
    text = "\n".join(problems)
    # the controller's commands have no input to go to, the plant's tau no output to come from
    for name in COMMANDS:
        assert f"actuator.{name}" in text
    for name in CHANNEL_NAMES:
        assert f"actuator.{name} -> plant.{name}" in text or f"from actuator.{name}" in text
    # a replacement is adapted: the bindings of parameters it does not have are dropped, not
    # problems (tests/system/test_replace_foreign.py); the commands hit its outputs (causality), the
    # plant's tau find no output: six problems
    assert not any("tip_force_slope" in p for p in problems)
    assert sum("must be 'input'" in p for p in problems) == 3 and len(problems) == 6


def test_parameter_out_of_range_stops_before_the_first_step(fmu_dir, tmp_path):
    # outside the range the model description declares (max 1): refused before the run
    with pytest.raises(SystemDescriptionError, match=r"hub_torque_effectiveness = 1.5 is out of "
                       r"range: FaultyActuator declares 0 < hub_torque_effectiveness <= 1"):
        simulate_system("paper", fmu_dir=fmu_dir, stop_time=1.0, out_dir=tmp_path, figures=False,
                        set={"actuator.hub_torque_effectiveness": 1.5})
    # and its open bound: 0 (the declared min is the smallest positive double)
    with pytest.raises(SystemDescriptionError, match=r"hub_torque_effectiveness = 0.0 is out of "
                       r"range: FaultyActuator declares 0 < hub_torque_effectiveness <= 1"):
        simulate_system("paper", fmu_dir=fmu_dir, stop_time=1.0, out_dir=tmp_path, figures=False,
                        set={"actuator.hub_torque_effectiveness": 0.0})
    # inside every declared range (A_r below A_l), refused by the block itself when it
    # initializes
    with pytest.raises(SimulationError) as info:
        simulate_system("paper", fmu_dir=fmu_dir, stop_time=1.0, out_dir=tmp_path, figures=False,
                        set={"actuator.hub_torque_right_crossing": -0.5})
    error = info.value
    assert error.block == "actuator" and error.time == 0.0
    assert "hub_torque_right_crossing = -0.5 must be greater than" in str(error)


def test_block_failing_mid_run_keeps_results_on_disk(fmu_dir, tmp_path):
    """A tip-moment gain far beyond the sampling stability limit (k1*H/J > 2) makes the loop
    diverge; the plant reports it; everything before is kept."""
    with pytest.raises(SimulationError) as info:
        simulate_system("paper", fmu_dir=fmu_dir, stop_time=5.0, out_dir=tmp_path, figures=False,
                        output_interval=1e-3, set={"controller.k1": 300.0})
    error = info.value
    assert error.block is not None and 0.0 < error.time < 5.0
    assert f"t = {error.time:.6g}" in str(error)
    on_disk = read_csv(tmp_path / "signals.csv")
    assert len(on_disk) == len(error.result.signals) > 1
    assert on_disk["time"][-1] <= error.time

"""The master, the system descriptions and the command line, through the built FMUs.

Independent expectations: the paper's claims (Section 4) as numeric bounds, the in-process
oracle (the same cores coupled without FMI), the checks' own problem lists, fmpy's CSV reader.
"""

from __future__ import annotations

import math
import shutil
import subprocess
import sys
import zipfile

import numpy as np
import pytest
from fmpy.util import read_csv

from fmus.oracle import run_closed_loop
from orchestration import SimulationError, SystemDescriptionError, simulate, simulate_system
from orchestration.algorithm import exchange_schedule
from orchestration.checks import checked_model_descriptions
from orchestration.ssp import Connection, read_system, write_ssd, write_ssp
from orchestration.systems import builtin_system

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
    for channel, remaining in zip(("tip_force", "tip_moment", "hub_torque"), (0.2, 0.5, 0.3)):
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


def test_algebraic_loop_is_reported(fmu_dir):
    system = builtin_system("paper", fmu_dir)
    # varpi[1] depends directly on gamma_slope_tip (eq 28): feeding it back closes a loop
    system.connections = [c for c in system.connections if c.end_connector != "gamma_slope_tip"]
    system.connections.append(Connection("controller", "varpi[1]", "controller", "gamma_slope_tip"))
    with pytest.raises(SystemDescriptionError, match="algebraic loop") as info:
        simulate(system, stop_time=0.01)
    assert "controller.gamma_slope_tip -> controller.varpi[1]" in str(info.value)


def test_ssp_round_trip_runs_the_same(fmu_dir, tmp_path):
    system = builtin_system("baseline", fmu_dir, stop_time=0.5)
    direct = simulate(system, stop_time=0.5).signals
    for path in (write_ssp(system, tmp_path / "baseline.ssp"), write_ssd(system, tmp_path / "baseline.ssd")):
        # the .ssd names the FMUs in their folder, outside its own
        again = simulate(read_system(path, allow_external_fmus=True), stop_time=0.5).signals
        np.testing.assert_array_equal(again["plant.theta"], direct["plant.theta"])
    with zipfile.ZipFile(tmp_path / "baseline.ssp") as archive:
        assert {"SystemStructure.ssd", "resources/TimoshenkoArm.fmu"} <= set(archive.namelist())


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
    for name in ("tip_force_command", "tip_moment_command", "hub_torque_command"):
        assert f"actuator.{name}" in text
    for name in ("tip_force", "tip_moment", "hub_torque"):
        assert f"actuator.{name} -> plant.{name}" in text or f"from actuator.{name}" in text
    # a replacement is adapted: the bindings of parameters it does not have are dropped, not
    # problems (tests/test_replace_foreign.py); the commands hit its outputs (causality), the
    # plant's tau find no output: six problems
    assert not any("tip_force_slope" in p for p in problems)
    assert sum("must be 'input'" in p for p in problems) == 3 and len(problems) == 6


def test_missing_fmu_and_bad_connections_are_all_listed(fmu_dir, tmp_path):
    system = builtin_system("paper", fmu_dir)
    system.component("actuator").source = str(tmp_path / "nowhere.fmu")
    system.connections.append(Connection("plant", "thetaa", "controller", "theta"))
    system.connections.append(Connection("plant", "theta", "controller", "gamma_tip"))
    with pytest.raises(SystemDescriptionError) as info:
        simulate(system, stop_time=0.1)
    text = str(info.value)
    assert "nowhere.fmu does not exist" in text
    assert "has no variable 'thetaa'" in text
    assert "controller.gamma_tip is fed twice" in text
    assert "controller.theta is fed twice" in text


def test_unit_and_causality_mismatches_are_reported(fmu_dir):
    system = builtin_system("paper", fmu_dir)
    system.connections = [c for c in system.connections if c.end_connector != "gamma_tip"]
    system.connections.append(Connection("plant", "theta", "controller", "gamma_tip"))  # rad -> m
    system.connections.append(Connection("controller", "theta", "plant", "tip_force_disturbance"))
    with pytest.raises(SystemDescriptionError) as info:
        simulate(system, stop_time=0.1)
    text = str(info.value)
    assert "unit 'rad' (rad) cannot be converted to 'm' (m): different dimensions" in text
    assert "controller.theta has causality 'input', must be 'output'" in text
    assert "plant.tip_force_disturbance is fed twice" not in text


def test_unconnected_input_without_value_is_reported(fmu_dir):
    system = builtin_system("free", fmu_dir)
    del system.component("plant").parameters["hub_torque"]
    with pytest.raises(SystemDescriptionError, match="plant.hub_torque is not connected"):
        simulate(system, stop_time=0.1)


def test_bad_ssp_files_are_reported(tmp_path):
    broken = tmp_path / "broken.ssd"
    broken.write_text("<ssd:SystemStructureDescription")
    with pytest.raises(SystemDescriptionError, match="not well-formed"):
        read_system(broken)
    invalid = tmp_path / "invalid.ssd"
    invalid.write_text('<?xml version="1.0"?><ssd:SystemStructureDescription '
                       'xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription" '
                       'version="1.0" name="x"/>')
    with pytest.raises(SystemDescriptionError, match="SSP 1.0 schema"):
        read_system(invalid)
    with pytest.raises(SystemDescriptionError, match="does not exist"):
        read_system(tmp_path / "absent.ssp")


def test_parameter_out_of_range_stops_before_the_first_step(fmu_dir, tmp_path):
    with pytest.raises(SimulationError) as info:
        simulate_system("paper", fmu_dir=fmu_dir, stop_time=1.0, out_dir=tmp_path, figures=False,
                        set={"actuator.hub_torque_effectiveness": 1.5})
    error = info.value
    assert error.block == "actuator" and error.time == 0.0
    assert "hub_torque_effectiveness = 1.5" in str(error) and "(0, 1]" in str(error)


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


def test_cli_run_and_errors(fmu_dir, tmp_path):
    command = [sys.executable, "-m", "orchestration.cli", "run", "paper", "--fmu-dir", str(fmu_dir),
               "--stop-time", "0.2", "--out", str(tmp_path / "run"), "--no-figures", "--quiet",
               "--set", "controller.k=25", "--set", "plant.paper_disturbances=false"]
    done = subprocess.run(command, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert "max_abs_error_rad" in done.stdout
    ssd = read_system(tmp_path / "run" / "system.ssp")
    assert ssd.component("controller").parameters["k"] == 25
    assert ssd.component("plant").parameters["paper_disturbances"] is False
    bad = subprocess.run(command[:-4] + ["--set", "plant.no_such_parameter=1"],
                         capture_output=True, text=True)
    assert bad.returncode == 2 and "has no variable 'no_such_parameter'" in bad.stderr


def test_ctrl_c_stops_the_run_and_keeps_what_was_recorded(fmu_dir, tmp_path):
    import signal
    import time

    out = tmp_path / "interrupted"
    process = subprocess.Popen(
        [sys.executable, "-m", "orchestration.cli", "run", "paper", "--fmu-dir", str(fmu_dir),
         "--stop-time", "600", "--out", str(out), "--no-figures", "--quiet"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:  # wait until the run has recorded a few rows
        csv = out / "signals.csv"
        if csv.is_file() and csv.stat().st_size > 20000:
            break
        time.sleep(0.2)
    process.send_signal(signal.SIGINT)
    _, stderr = process.communicate(timeout=60)
    assert process.returncode == 130, stderr
    assert "interrupted" in stderr
    on_disk = read_csv(out / "signals.csv")
    assert len(on_disk) > 10 and on_disk["time"][-1] < 600


def test_a_block_whose_fmu_cannot_be_loaded_is_named(fmu_dir, monkeypatch):
    """Extracting the controller's FMU fails (e.g. a full disk): the error names the component,
    its model identifier and its file, not 'block None (?)'."""
    import orchestration.master as master

    real = master.extracted_fmu

    def failing(path):
        if "BaselineController" in str(path):
            raise OSError(28, "No space left on device")
        return real(path)

    monkeypatch.setattr(master, "extracted_fmu", failing)
    with pytest.raises(SimulationError) as info:
        simulate(builtin_system("baseline", fmu_dir), stop_time=0.01, step=1e-3)
    assert info.value.block == "controller"
    message = str(info.value)
    assert message.startswith("block 'controller' (BaselineController): loading its FMU ")
    assert "BaselineController.fmu" in message and "No space left on device" in message

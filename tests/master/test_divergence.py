"""A diverged run is a failed run: the master's envelope (orchestration/master/envelope.py),
its reports through the CLI, the API and sweeps, and the plant FMU's own blow-up detector.

The diverging cases are the ones of the issue, shortened: the Jacobi exchange at 1 ms (its
coupling is unstable above 0.7-0.9 ms), a communication step of 10 s, and a tip-moment gain
k1 = 300 (rate k1/J = 3000 1/s, unstable at 1 ms). Each blows up within 0.1 s of simulated time.
"""

from __future__ import annotations

import csv
import json
import math
import re
import subprocess
from pathlib import Path

import numpy as np
import pytest
from fmi_harness import model_description, module_command

from orchestration import SimulationDiverged, SimulationError, simulate_system
from orchestration.figures import sweep_figure
from orchestration.master import envelope
from orchestration.master.envelope import (GENERIC_LIMIT, HUB_ERROR_LIMIT, STEP_LIMITS, Envelope,
                                           default_bounds, likely_cause)
from orchestration.sweep import read_table, run_sweep
from orchestration.system.builtin import PAPER_ADAPTIVE

ROOT = Path(__file__).resolve().parents[2]
MESSAGE = re.compile(r"diverged: (?P<signal>[\w.\[\]]+) = (?P<value>\S+) at t = (?P<time>\S+) s")


def run_cli(fmu_dir, out, *arguments):
    command = module_command("orchestration.cli", "run", *arguments, "--fmu-dir", fmu_dir,
                             "--out", out, "--no-figures", "--quiet")
    return subprocess.run(command, cwd=ROOT, capture_output=True, text=True, timeout=300)


def recorded(out: Path) -> list[dict[str, float]]:
    with open(out / "signals.csv", newline="") as handle:
        return [{k: float(v) for k, v in row.items()} for row in csv.DictReader(handle)]


def assert_diverged_run(done, out: Path, ordering: str):
    """Exit 1, no metrics printed, the message names the signal, its value and time, and the
    ordering's step limit; what was recorded up to then is on disk and shows the blow-up."""
    assert done.returncode == 1, done.stderr
    assert "metrics" not in done.stdout and done.stdout.strip() == ""
    match = MESSAGE.search(done.stderr)
    assert match, done.stderr
    signal, value, at = match["signal"], float(match["value"]), float(match["time"])
    limit = STEP_LIMITS[ordering].stable
    assert f"above the stability limit of the {ordering} exchange, H <= {limit:g} s" in done.stderr
    rows = recorded(out)
    assert rows[-1]["time"] == pytest.approx(at)
    assert rows[-1][signal] == pytest.approx(value, rel=1e-5)
    # the recorded state itself shows that the run had left any sensible range
    assert max(abs(v) for k, v in rows[-1].items() if k != "time") > 1e6 or (
        abs(rows[-1]["plant.theta"] - math.pi / 3) > HUB_ERROR_LIMIT
        or abs(rows[-1]["plant.gamma_tip"]) > 1.0)
    metrics = json.loads((out / "metrics.json").read_text())
    assert "diverged" in metrics["failed"]
    return signal, value, at


# ------------------------------------------------------------------------- the command line

def test_jacobi_at_1ms_diverges_naming_signal_time_and_the_jacobi_limit(fmu_dir, tmp_path):
    done = run_cli(fmu_dir, tmp_path, "paper", "--ordering", "jacobi", "--stop-time", "0.07")
    signal, value, at = assert_diverged_run(done, tmp_path, "jacobi")
    assert 0.0 < at <= 0.07 and abs(value) > GENERIC_LIMIT
    assert signal.split(".")[0] in ("plant", "controller", "actuator")


def test_a_huge_communication_step_diverges_naming_the_hub_angle(fmu_dir, tmp_path):
    """One 10 s step with the torque held from t = 0 spins the hub hundreds of radians."""
    done = run_cli(fmu_dir, tmp_path, "paper", "--step", "10", "--stop-time", "20",
                   "--output-interval", "10", "--profile-interval", "10")
    signal, value, at = assert_diverged_run(done, tmp_path, "gauss-seidel")
    assert signal == "plant.theta" and at == 10.0
    assert abs(value - PAPER_ADAPTIVE["theta_d"]) > HUB_ERROR_LIMIT
    assert "the hub a full turn away" in done.stderr


def test_a_bad_envelope_setting_is_refused(fmu_dir, tmp_path):
    done = run_cli(fmu_dir, tmp_path, "paper", "--stop-time", "0.01",
                   "--envelope", "plant.gamma_tip=abc")
    assert done.returncode == 2 and "plant.gamma_tip" in done.stderr and "abc" in done.stderr
    assert "Traceback" not in done.stderr
    done = run_cli(fmu_dir, tmp_path, "paper", "--stop-time", "0.01",
                   "--envelope", "plant.no_such_output=1")
    assert done.returncode == 2 and "matches no Real output" in done.stderr


# --------------------------------------------------------------------------------- the API

@pytest.mark.parametrize("ordering, step, stop_time", [
    ("gauss-seidel", 3e-3, 2.1), ("jacobi", 5e-4, 2.0)])
def test_borderline_stable_runs_stay_ok(fmu_dir, ordering, step, stop_time):
    """Just inside the measured limits (proposed loop: Gauss-Seidel up to 3.2 ms, Jacobi up to
    0.9 ms) the run completes and holds the arm."""
    report = simulate_system("paper", fmu_dir=fmu_dir, stop_time=stop_time, step=step,
                             ordering=ordering, output_interval=10 * step,
                             profile_interval=10 * step, figures=False)
    assert report.result.completed
    assert report.metrics["max_abs_error_last_half_rad"] < 0.02
    assert report.metrics["max_abs_gamma_tip_last_half_m"] < 0.6


def test_a_destabilising_gain_diverges_and_names_the_parameters_as_likely_cause(fmu_dir):
    with pytest.raises(SimulationDiverged) as info:
        simulate_system("paper", fmu_dir=fmu_dir, stop_time=0.3, figures=False,
                        set={"controller.k1": 300})
    error = info.value
    assert isinstance(error, SimulationError) and 0 < error.time <= 0.1
    assert not (error.bound.low <= error.value <= error.bound.high)
    assert "within the stability limit of the gauss-seidel exchange" in error.cause
    assert error.result is not None and error.result.signals["time"][-1] <= error.time


@pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning")
def test_the_envelope_can_be_set_and_switched_off(fmu_dir):
    # off: the old behaviour, the diverging run completes with its absurd values
    report = simulate_system("paper", fmu_dir=fmu_dir, stop_time=0.07, ordering="jacobi",
                             figures=False, envelope="off")
    assert report.metrics["max_abs_error_rad"] > 1e100
    # a tighter bound of one signal: the paper's initial deflection is 0.5 m
    with pytest.raises(SimulationDiverged) as info:
        simulate_system("paper", fmu_dir=fmu_dir, stop_time=0.05, figures=False,
                        envelope=["plant.gamma_tip=0.4"])
    assert info.value.signal == "plant.gamma_tip" and info.value.time == 0.0
    assert info.value.value == pytest.approx(0.5)
    assert "plant.gamma_tip=0.4" in str(info.value)
    # a bound switched off: the same diverging run is then caught by another signal
    with pytest.raises(SimulationDiverged) as info:
        simulate_system("paper", fmu_dir=fmu_dir, stop_time=0.3, figures=False,
                        set={"controller.k1": 300}, envelope={"plant.gamma_tip": math.inf})
    assert info.value.signal != "plant.gamma_tip"


def test_default_bounds_come_from_the_model_descriptions_and_parameters(fmu_dir):
    descriptions = {"plant": model_description(fmu_dir / "TimoshenkoArm.fmu"),
                    "controller": model_description(fmu_dir / "AdaptiveFTC.fmu"),
                    "actuator": model_description(fmu_dir / "FaultyActuator.fmu")}
    bounds = default_bounds(descriptions, {"plant": {"arm_length": 2.5},
                                           "controller": {"theta_d": 0.7}})
    assert (bounds["plant.gamma_tip"].low, bounds["plant.gamma_tip"].high) == (-2.5, 2.5)
    theta = bounds["plant.theta"]
    assert theta.low == pytest.approx(0.7 - 2 * math.pi) and theta.high == pytest.approx(0.7 + 2 * math.pi)
    # declared ranges: energy >= 0, effectiveness in [0, 1] (up to the rounding slack)
    assert bounds["plant.energy"].low == pytest.approx(0.0, abs=1e-8)
    assert bounds["plant.energy"].high == GENERIC_LIMIT
    effectiveness = bounds["actuator.effectiveness[2]"]
    assert effectiveness.low == pytest.approx(0.0, abs=1e-8)
    assert effectiveness.high == pytest.approx(1.0, abs=1e-8)
    assert bounds["controller.hub_torque_command"].high == GENERIC_LIMIT
    # without theta_d anywhere (the free arm) the hub angle gets only the generic bound
    free = default_bounds({"plant": descriptions["plant"]}, {})
    assert free["plant.theta"].high == GENERIC_LIMIT
    assert free["plant.gamma_tip"].high == 1.0          # the FMU's default arm_length
    assert Envelope.from_setting("off").bounds(descriptions, {}) == {}


def test_likely_cause_compares_the_step_with_the_ordering_limit():
    for ordering, limit in STEP_LIMITS.items():
        assert "above the stability limit" in likely_cause(ordering, 1.01 * limit.stable)
        assert "within the stability limit" in likely_cause(ordering, limit.stable)
    assert STEP_LIMITS["jacobi"].stable < STEP_LIMITS["gauss-seidel"].stable


def test_likely_cause_with_corrections_compares_the_step_with_the_corrector_limit():
    """Each measured (ordering, extrapolation, corrections) - extrapolation 2 without passes
    too - is named with its own limit; a count that was not measured has none (not the limit
    of the loop without corrections)."""
    for (ordering, extrapolation, corrections), limit in envelope.CORRECTED_STEP_LIMITS.items():
        options = " and ".join(([f"extrapolation {extrapolation}"] if extrapolation else [])
                               + ([f"corrections {corrections}"] if corrections else []))
        above = likely_cause(ordering, 1.01 * limit.stable, extrapolation, corrections)
        assert (f"above the stability limit of the {ordering} exchange with {options}, "
                f"H <= {limit.stable:g} s") in above
        assert f"use --step {limit.stable:g} or smaller" in above and limit.measured in above
        within = likely_cause(ordering, limit.stable, extrapolation, corrections)
        assert f"within the stability limit of the {ordering} exchange with {options}" in within
    step_limit = envelope.step_limit
    assert step_limit("gauss-seidel", 0, 3) is None
    assert likely_cause("gauss-seidel", 1e-3, 0, 3) == \
        "no measured step limit for the gauss-seidel exchange with corrections 3"
    assert step_limit("sequential", 0, 1) is None


def test_likely_cause_names_the_settings_one_option_away_that_are_stable_at_the_step():
    """Above its limit, a run is told which other extrapolation or corrections count is stable
    at its step (by its measured limit), and not the ones that are not."""
    step_limit = envelope.step_limit
    held = STEP_LIMITS["jacobi"].stable
    step = 1.01 * held
    cause = likely_cause("jacobi", step)
    for corrections in (1, 2):
        limit = step_limit("jacobi", 0, corrections).stable
        assert limit >= step  # the passes raise Jacobi's limit (measured: 0.74 -> 1.3, 2.2 ms)
        assert f"or --corrections {corrections} (stable up to H = {limit:g} s)" in cause
    assert "--extrapolation 1" not in cause  # extrapolated Jacobi is stable only below 0.31 ms
    # gauss-seidel with both: one option away are no extrapolation (2.4 ms) and one pass
    # (2.3 ms), not no passes (extrapolated, held: 1.2 ms)
    step = 2e-3
    cause = likely_cause("gauss-seidel", step, 1, 2)
    assert "above the stability limit of the gauss-seidel exchange with extrapolation 1 and " \
        "corrections 2" in cause
    expected = {"--extrapolation 0": step_limit("gauss-seidel", 0, 2),
                "--corrections 1": step_limit("gauss-seidel", 1, 1),
                "--corrections 0": step_limit("gauss-seidel", 1, 0)}
    for option, limit in expected.items():
        named = f"or {option} (stable up to H = {limit.stable:g} s)" in cause
        assert named == (limit.stable >= step), (option, cause)
    assert expected["--corrections 0"].stable < step <= expected["--extrapolation 0"].stable


def test_a_run_with_corrections_above_their_limit_names_the_corrector_limit(fmu_dir):
    """Jacobi with one corrector pass at 2 ms (measured limit 1.3 ms) diverges: the cause is
    the corrector's limit, not Jacobi's without corrections (0.7 ms)."""
    with pytest.raises(SimulationDiverged) as info:
        simulate_system("paper", fmu_dir=fmu_dir, stop_time=0.1, step=2e-3, algorithm="jacobi",
                        corrections=1, figures=False)
    cause = info.value.cause
    assert f"H <= {STEP_LIMITS['jacobi'].stable:g} s" not in cause
    limit = envelope.CORRECTED_STEP_LIMITS["jacobi", 0, 1].stable
    assert ("the communication step H = 0.002 s is above the stability limit of the jacobi "
            f"exchange with corrections 1, H <= {limit:g} s") in cause
    assert f"likely cause: {cause}" in str(info.value)


def test_a_run_with_corrections_within_their_limit_blames_the_parameters(fmu_dir):
    """Jacobi with one corrector pass at 1 ms is stable with the paper's gains (above Jacobi's
    own limit): with k1 = 300 it diverges, and the gain is the suspect, not the step."""
    with pytest.raises(SimulationDiverged) as info:
        simulate_system("paper", fmu_dir=fmu_dir, stop_time=0.1, step=1e-3, algorithm="jacobi",
                        corrections=1, figures=False, set={"controller.k1": 300})
    assert "within the stability limit of the jacobi exchange with corrections 1" in \
        info.value.cause
    assert "suspect the parameters or a replaced block" in info.value.cause


def test_the_corrected_jacobi_limit_holds_in_runs(twin_fmu_dir):
    """What CORRECTED_STEP_LIMITS says for Jacobi with one pass, run (native blocks): at a step
    just inside its limit both loops hold the hub near theta_d over 10 s, where Jacobi without
    corrections diverges; at 1.5 ms (the baseline measured unstable from 1.3736 ms) the
    baseline diverges."""
    limit = envelope.CORRECTED_STEP_LIMITS["jacobi", 0, 1].stable
    step = 10.0 / math.ceil(10.0 / limit)  # a step that divides the 10 s run

    def run(system, step, stop_time=10.0, corrections=1):
        return simulate_system(system, fmu_dir=twin_fmu_dir, blocks="native", step=step,
                               stop_time=stop_time, algorithm="jacobi", corrections=corrections,
                               figures=False, output_interval=step,
                               record=["plant.theta", "plant.gamma_tip"])

    for system in ("paper", "baseline"):
        report = run(system, step)
        assert report.metrics["max_abs_error_last_half_rad"] < 0.01
        assert np.max(np.abs(report.result.signals["plant.gamma_tip"])) < 0.6
    with pytest.raises(SimulationDiverged):
        run("paper", step, stop_time=1000 * step, corrections=0)
    assert "unstable at 1.3736 ms" in envelope.CORRECTED_STEP_LIMITS["jacobi", 0, 1].measured
    with pytest.raises(SimulationDiverged):
        run("baseline", 1.5e-3, stop_time=3.0)


# ---------------------------------------------------------------------------------- sweeps

@pytest.mark.slow
def test_diverged_sweep_rows_are_diverged_and_left_out_of_the_colour_scale(fmu_dir, tmp_path):
    spec = tmp_path / "spec.toml"
    spec.write_text("""
system = "paper"
stop_time = 0.2
[parameters]
"controller.k1" = [55, 300]
"actuator.tip_force_effectiveness" = [0.2, 1.0]
""")
    out = tmp_path / "out"
    report = run_sweep(spec, out, fmu_dir=fmu_dir, workers=2, progress=False)
    assert report.complete and (report.ok, report.failed, report.diverged) == (2, 0, 2)
    rows = read_table(report.table)
    by_k1 = {k1: [r for r in rows if r["controller.k1"] == k1] for k1 in (55, 300)}
    assert all(r["status"] == "ok" for r in by_k1[55])
    for row in by_k1[300]:
        assert row["status"] == "diverged" and "diverged" in row["error"]
        assert row["max_abs_error_last_half_rad"] is None and 0 < row["error_time_s"] <= 0.2
    good = [r["max_abs_error_last_half_rad"] for r in by_k1[55]]
    figure = sweep_figure(rows, "max_abs_error_last_half_rad", "controller.k1",
                          "actuator.tip_force_effectiveness")
    image = figure.axes[0].images[0]
    assert image.norm.vmax == pytest.approx(max(good)) and image.norm.vmin == pytest.approx(min(good))
    failed, = [line for line in figure.axes[0].get_lines() if line.get_label() == "failed or diverged"]
    assert len(failed.get_xdata()) == 2  # both diverged points, marked apart from the colours
    assert (out / "max_abs_error_last_half_rad.png").is_file()
    # diverged points count as done, --retry-failed runs them again
    again = run_sweep(spec, out, fmu_dir=fmu_dir, progress=False, figures=False)
    assert (again.ok, again.diverged, again.skipped) == (0, 0, 4)
    retry = run_sweep(spec, out, fmu_dir=fmu_dir, workers=2, progress=False, figures=False,
                      retry_failed=True)
    assert (retry.ok, retry.diverged, retry.skipped) == (0, 2, 2)
    assert len(read_table(report.table)) == 4


# ------------------------------------------------------------------ the plant FMU itself

def test_the_plant_fmu_discards_a_step_on_its_own_numerical_blow_up():
    """The adapter turns the core's detection into fmi2Discard (do_step False) with an error
    log naming the cause, the time and the stable step. Unstable substeps are forced by
    claiming a 3x larger stable step than the discretisation has."""
    from pythonfmu.enums import Fmi2Status

    from fmus.plant.fmu import TimoshenkoArmSlave

    slave = TimoshenkoArmSlave(instance_name="plant", resources=None, logger=None, visible=False)
    slave.setup_experiment(0.0, None, None)
    slave.enter_initialization_mode()
    slave.exit_initialization_mode()
    model = slave._model
    true_stable = model.stable_step()
    model.stepper.stable_step = 3.0 * true_stable
    h = 0.05                                   # 3 substeps of 2.3x Verlet's limit
    results = [slave.do_step(k * h, h) for k in range(40)]
    assert False in results
    failed = results.index(False)
    assert failed <= 15, failed                # the state would overflow after ~70 steps
    assert np.all(np.isfinite(model.get_state_vector()))
    errors = [entry for entry in slave.log_queue if entry.status == Fmi2Status.error]
    assert errors, [entry.msg for entry in slave.log_queue]
    message = errors[0].msg
    assert "numerical blow-up" in message and "energy left the balance" in message
    assert f"to t = {(failed + 1) * h!r} s" in message or f"t = {failed * h:.9g} s" in message
    assert "the stable step is" in message
    assert slave.do_step(failed * h, h) is False      # discards from then on


def test_a_sweep_spec_sets_the_envelope(fmu_dir, tmp_path):
    """[envelope] in a SPEC reaches every point (a bound below the paper's initial deflection of
    0.5 m makes every run diverge at t = 0), "off" switches it off, and a bad one is refused
    before any point runs."""
    from orchestration.sweep import SweepSpecError, parse_spec

    base = """
system = "free"
stop_time = 0.01
[parameters]
"plant.M" = [1.0, 2.0]
"""
    tight = tmp_path / "tight.toml"
    tight.write_text(base + '[envelope]\n"plant.gamma_tip" = 0.4\n')
    report = run_sweep(tight, tmp_path / "tight", fmu_dir=fmu_dir, workers=1, progress=False,
                       figures=False)
    assert (report.ok, report.diverged) == (0, 2)
    for row in read_table(report.table):
        assert row["status"] == "diverged" and "plant.gamma_tip" in row["error"]
        assert row["error_time_s"] == 0.0
    plain = tmp_path / "plain.toml"
    plain.write_text(base)
    assert run_sweep(plain, tmp_path / "plain", fmu_dir=fmu_dir, workers=1, progress=False,
                     figures=False).ok == 2
    off = tmp_path / "off.toml"
    off.write_text('envelope = "off"\n' + base)
    assert parse_spec(off).envelope == "off"
    for bad in ('[envelope]\n"plant.theta" = -1\n', 'envelope = 3\n'):
        broken = tmp_path / "broken.toml"
        broken.write_text(bad + base if bad.startswith("envelope") else base + bad)
        with pytest.raises(SweepSpecError, match="envelope"):
            parse_spec(broken)


def test_compare_takes_the_envelope_too(fmu_dir, tmp_path):
    command = module_command("orchestration.cli", "compare", "--stop-time", "0.05", "--fmu-dir",
                             fmu_dir, "--out", tmp_path / "out", "--quiet",
                             "--envelope", "plant.gamma_tip=0.4")
    done = subprocess.run(command, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert done.returncode == 1, done.stderr
    assert "diverged: plant.gamma_tip = 0.5 at t = 0 s" in done.stderr
    assert "Traceback" not in done.stderr
    bad = subprocess.run([*command[:-1], "plant.gamma_tip=-3"], cwd=ROOT, capture_output=True,
                         text=True, timeout=300)
    assert bad.returncode == 2 and "plant.gamma_tip" in bad.stderr
    assert "Traceback" not in bad.stderr

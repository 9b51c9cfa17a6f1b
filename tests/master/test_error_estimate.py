"""The coupling error estimate (``error_estimate``, ``--error-estimate``,
``orchestration.results.error_estimate``): within a factor 3 of the true error against a
converged reference (Richardson, tests/support/convergence.py), where it lands (RunReport,
metrics.json, the run summary, a sweep's rows), a run without it as before, and a companion
that fails: the run's results stay, the estimate says why it is missing.

Native blocks (fine reference steps are cheap), 1.5 s: the start transient and the actuators'
failure at t = 1 s."""

from __future__ import annotations

import csv
import json
import math

import numpy as np
import pytest

from convergence import common_grid, error_against, richardson
from foreign_msd import build_fmu as build_foreign_fmu, build_system as build_foreign_msd, needs_gcc
from orchestration import SimulationError, simulate_system
from orchestration.cli.main import main
from orchestration.sweep import read_table, run_sweep

STOP = 1.5                                     # [s]: the start transient and the failure at 1 s
GRID = 2e-3                                    # [s]: the common recording grid
REFERENCE_STEPS = tuple(1.25e-4 / 2 ** k for k in range(4))   # 125 ... 15.6 us
SIGNALS = ("plant.theta", "plant.gamma_tip")


def _run(fmu_dir, system, **options):
    return simulate_system(system, fmu_dir=fmu_dir, blocks="native", figures=False,
                           stop_time=STOP, output_interval=GRID, **options)


@pytest.fixture(scope="module")
def references(twin_fmu_dir):
    """system -> (grid times, {signal: Reference}) from Gauss-Seidel runs at REFERENCE_STEPS."""
    out = {}
    for system in ("paper", "baseline"):
        runs = [_run(twin_fmu_dir, system, step=h).result.signals for h in REFERENCE_STEPS]
        times = common_grid([r["time"] for r in runs])
        out[system] = times, {name: richardson([r[name] for r in runs], REFERENCE_STEPS)
                              for name in SIGNALS}
    return out


# the paper's loop: theta and the tip deflection; the baseline's: theta held (its sliding mode
# chatters at the step rate, its tip deflection does not converge at these steps and its
# extrapolated runs do not converge at all: docs/numerics.md "Accuracy")
CASES = [("paper", "gauss-seidel", {}, 1e-3, SIGNALS),
         ("paper", "jacobi", {}, 5e-4, SIGNALS),
         ("paper", "gauss-seidel", {"extrapolation": 1}, 1e-3, SIGNALS),
         ("paper", "gauss-seidel", {"corrections": 1}, 1e-3, SIGNALS),
         ("paper", "gauss-seidel", {"corrections": 1, "extrapolation": 1}, 1e-3, SIGNALS),
         ("paper", "gauss-seidel", {"corrections": 1, "tolerance": {"plant.theta": 1e-7}},
          2e-3, ("plant.theta",)),
         ("baseline", "gauss-seidel", {}, 1e-3, ("plant.theta",)),
         ("baseline", "jacobi", {}, 5e-4, ("plant.theta",))]


@pytest.mark.parametrize("system, algorithm, options, step, signals", CASES)
def test_the_estimate_is_within_a_factor_3_of_the_true_error(
        twin_fmu_dir, references, system, algorithm, options, step, signals):
    times, reference = references[system]
    run = _run(twin_fmu_dir, system, step=step, algorithm=algorithm, error_estimate=True,
               **options)
    estimate = run.error_estimate
    assert estimate.available, estimate.missing
    assert (estimate.step, estimate.companion_step) == (step, step / 2)
    common_grid([times, run.result.signals["time"]])
    for name in signals:
        true = error_against(run.result.signals[name], reference[name].values, times).max_abs
        # the reference is far better known than the error it measures
        assert reference[name].error_estimate < 0.05 * true, (name, reference[name])
        ratio = estimate.signals[name].estimate / true
        assert 1 / 3 < ratio < 3, f"{name}: estimate {estimate.signals[name]} true {true:g}"


def test_the_estimate_is_f_times_the_largest_difference_where_the_rows_are_shared():
    """On signals with a known first-order error c*H: y_H = y + c H, y_H/2 = y + c H/2, so F = 2
    times their difference is c H, the true error, at the time |c| is largest; a run whose
    rows are every 2nd of the companion's grid (keep_in_memory thinned it) is compared at its
    own rows only."""
    from orchestration.results.error_estimate import FACTOR, estimate_coupling_error

    step, c_peak_at = 1e-3, 0.3
    t = np.linspace(0.0, 1.0, 101)
    exact = np.sin(3 * t)
    c = np.exp(-((t - c_peak_at) / 0.1) ** 2)            # the error coefficient [unit/s]
    fine = np.zeros(t.size, dtype=[("time", float), ("a.y", float), ("a.n", float)])
    fine["time"], fine["a.y"], fine["a.n"] = t, exact + c * step / 2, 1.0
    coarse = fine.copy()[::2]
    coarse["a.y"] = exact[::2] + c[::2] * step
    estimate = estimate_coupling_error(coarse, fine, step, ["a.y"], arm=False)
    assert FACTOR == 2
    assert math.isclose(estimate.signals["a.y"].estimate, step * c[::2].max(), rel_tol=1e-12)
    assert math.isclose(estimate.signals["a.y"].at_time, c_peak_at)
    assert list(estimate.signals) == ["a.y"]            # only the columns named Real


def test_it_lands_in_metrics_json_and_the_run_summary(twin_fmu_dir, tmp_path, capsys):
    out = tmp_path / "run"
    code = main(["run", "paper", "--blocks", "native", "--fmu-dir", str(twin_fmu_dir),
                 "--stop-time", str(STOP), "--no-figures", "--error-estimate", "--out", str(out)])
    printed = capsys.readouterr().out
    assert code == 0, printed
    section = json.loads((out / "metrics.json").read_text())["coupling_error_estimate"]
    assert (section["step_s"], section["companion_step_s"], section["factor"]) == (1e-3, 5e-4, 2.0)
    with open(out / "signals.csv", newline="") as handle:
        header = next(csv.reader(handle))
    assert set(section["signals"]) == set(header[1:])   # every recorded signal of the paper is Real
    lines = printed[printed.index("coupling error estimate"):].splitlines()
    assert "companion run at H/2 = 0.0005 s" in lines[0]
    for name, unit in (("plant.theta", "rad"), ("plant.gamma_tip", "m")):
        entry = section["signals"][name]
        assert entry["unit"] == unit and 0 < entry["estimate"] < 1e-2
        line = next(line for line in lines if line.split()[0] == name)
        assert f"{entry['estimate']:.3g} {unit}" in line and f"t = {entry['at_time_s']:.6g} s" in line
    shown = [line.split()[0] for line in lines[1:] if line.startswith("  ")]
    assert shown == list(SIGNALS)                        # the arm's two, no others


def test_a_run_with_it_writes_the_same_signals_and_without_it_no_section(twin_fmu_dir, tmp_path):
    """The companion runs after the run, without files of its own: signals.csv is the same
    bytes as a run's without the option, and metrics.json the same but for the section."""
    files = {}
    for on in (False, True):
        out = tmp_path / str(on)
        simulate_system("paper", fmu_dir=twin_fmu_dir, blocks="native", figures=False,
                        stop_time=0.3, out_dir=out, error_estimate=on)
        files[on] = out
        assert sorted(p.name for p in out.iterdir() if not p.name.startswith(".")) == [
            "metrics.json", "profiles.csv", "signals.csv", "system.ssp"]
    for name in ("signals.csv", "profiles.csv"):
        assert (files[True] / name).read_bytes() == (files[False] / name).read_bytes()
    without, with_it = (json.loads((files[on] / "metrics.json").read_text()) for on in (False, True))
    assert "coupling_error_estimate" not in without
    assert set(with_it) - set(without) == {"coupling_error_estimate"}
    timing = {"wall_time_s", "real_time_factor"}
    assert {k: v for k, v in with_it.items() if k not in timing | {"coupling_error_estimate"}} \
        == {k: v for k, v in without.items() if k not in timing}


@needs_gcc
def test_a_companion_that_fails_keeps_the_run_and_says_why_there_is_no_estimate(tmp_path,
                                                                               capsys):
    """The foreign mass-spring-damper built to refuse doSteps shorter than 6 ms: the run at the
    system's 10 ms step finishes, its companion at 5 ms fails at its first doStep."""
    system = build_foreign_msd(tmp_path / "fmus")
    build_foreign_fmu("MassSpringDamper", tmp_path / "fmus", defines=("REFUSE_STEPS_BELOW=0.006",))
    run = simulate_system(system, stop_time=1.0, out_dir=tmp_path / "api", figures=False,
                          error_estimate=True)
    assert run.result.completed and run.result.signals["time"][-1] == 1.0
    missing = run.error_estimate.missing
    assert not run.error_estimate.available and not run.error_estimate.signals
    assert "companion run at H/2 = 0.005 s did not finish" in missing, missing
    assert "'msd'" in missing and "t = 0 s" in missing and "fmi2DoStep" in missing, missing
    section = json.loads((tmp_path / "api" / "metrics.json").read_text())["coupling_error_estimate"]
    assert section["missing"] == missing and "signals" not in section
    assert (tmp_path / "api" / "signals.csv").is_file()
    # the command line: exit 0, the line says why, no traceback
    code = main(["run", str(system), "--stop-time", "1", "--no-figures", "--error-estimate",
                 "--out", str(tmp_path / "cli")])
    captured = capsys.readouterr()
    assert code == 0 and "Traceback" not in captured.err
    assert f"coupling error estimate (F = 2 x the largest difference to a companion run at " \
           f"H/2 = 0.005 s): none: {missing}" in captured.out


@needs_gcc
def test_a_system_without_the_arm_shows_its_largest_estimates(tmp_path):
    system = build_foreign_msd(tmp_path)
    run = simulate_system(system, stop_time=2.0, figures=False, error_estimate=True)
    estimates = run.error_estimate.signals
    assert set(estimates) == {"msd.x", "msd.v", "controller.u"}
    shown = [line.split()[0] for line in run.error_estimate.lines()[1:]]
    assert shown == sorted(estimates, key=lambda c: -estimates[c].estimate)
    # in the units the system declares (system.ssd's connectors)
    assert {c: e.unit for c, e in estimates.items()} == {"msd.x": "m", "msd.v": "m/s",
                                                          "controller.u": "N"}


def test_a_run_that_diverges_has_no_estimate_and_metrics_json_says_why(twin_fmu_dir, tmp_path):
    """Jacobi at 2 ms diverges in the start transient (docs/numerics.md): no companion runs."""
    with pytest.raises(SimulationError) as raised:
        simulate_system("paper", fmu_dir=twin_fmu_dir, blocks="native", figures=False,
                        stop_time=0.2, step=2e-3, algorithm="jacobi", out_dir=tmp_path,
                        error_estimate=True)
    section = json.loads((tmp_path / "metrics.json").read_text())["coupling_error_estimate"]
    assert section["missing"] == "the run did not finish: " + str(raised.value).splitlines()[0]
    assert section["missing"].startswith("the run did not finish: diverged: ")


def test_a_sweep_with_the_key_has_the_estimates_in_its_rows(twin_fmu_dir, tmp_path):
    spec = tmp_path / "spec.toml"
    spec.write_text('system = "paper"\nblocks = "native"\nstop_time = 0.2\n'
                    'error_estimate = true\n[parameters]\n"controller.k1" = [40, 55]\n')
    report = run_sweep(spec, tmp_path / "out", fmu_dir=twin_fmu_dir, workers=1, progress=False,
                       figures=False)
    assert report.complete and report.ok == 2
    for row in read_table(report.table):
        alone = simulate_system("paper", fmu_dir=twin_fmu_dir, blocks="native", figures=False,
                                stop_time=0.2, set={"controller.k1": row["controller.k1"]},
                                error_estimate=True).error_estimate
        for name in SIGNALS:
            assert row[f"coupling_error_estimate.{name}"] == alone.signals[name].estimate


@needs_gcc
def test_a_run_that_a_block_ends_early_has_no_companion_and_says_so(tmp_path):
    """The FMI 2.0 test FMU of every type asks to end the run at t = stop_at (fmi2_types.py):
    the run ends normally there, and no companion runs (it would end at the same time, not at
    the run's planned end)."""
    import fmi2_types as T

    fmu = T.built_fmu(tmp_path)
    system = T.system(fmu, ("a",), parameters={"a": {**T.STARTS, "stop_at": 0.03}})
    run = simulate_system(system, stop_time=0.1, step=0.01, output_interval=0.01,
                          figures=False, error_estimate=True)
    assert run.result.terminated == {"component": "a", "time": 0.03}
    assert run.error_estimate.missing == ("the run ended early: a asked to end the simulation "
                                          "at t = 0.03 s")
    assert run.error_estimate.companion_wall_time is None and not run.error_estimate.signals


def test_a_companion_refused_before_it_runs_keeps_the_run_and_says_why(twin_fmu_dir,
                                                                      monkeypatch):
    """A step limit that the run's 100 steps keep and the companion's 200 break: the run's
    results stand, the estimate names the refusal."""
    from orchestration.master import interrupts

    monkeypatch.setattr(interrupts, "MAX_STEPS", 150)
    run = simulate_system("paper", fmu_dir=twin_fmu_dir, blocks="native", figures=False,
                          stop_time=0.1, error_estimate=True)
    assert run.result.completed and run.result.steps == 100
    missing = run.error_estimate.missing
    assert missing.startswith("the companion run at H/2 = 0.0005 s was refused: step = 0.0005 s "
                              "is out of range"), missing
    assert "more than the limit of 2e+02" in missing, missing

"""The metrics over every communication point, in the metrics' units, and bounded memory.

The expectations are independent of orchestration.results.metrics: numpy maxima and np.trapezoid over
a recording at every step (output_interval = step), and the unit factor of a kN declaration.
"""

from __future__ import annotations

import math
import re
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path

import numpy as np
import pytest

from orchestration.api import simulate_system

ROOT = Path(__file__).resolve().parents[2]
STEP = 1e-3
#: metrics that depend on the machine
TIMING = ("wall_time_s", "real_time_factor")


def _run(system="paper", **options):
    options.setdefault("stop_time", 1.0)
    return simulate_system(system, figures=False, **options)


def _independent(signals, theta_d=math.pi / 3, columns=None):
    """The README's metrics of every row of ``signals`` (a recording at every step), by numpy."""
    t = signals["time"]
    half = t >= t[0] + 0.5 * (t[-1] - t[0])
    after = t >= t[0] + 0.1 - 1e-9
    duration = t[-1] - t[0]
    e = signals["plant.theta"] - theta_d
    out = {"final_abs_error_rad": abs(e[-1]), "max_abs_error_rad": np.max(np.abs(e)),
           "max_abs_error_last_half_rad": np.max(np.abs(e[half])),
           "rms_error_rad": math.sqrt(np.trapezoid(e * e, t) / duration)}
    for name, unit in (("gamma_tip", "m"), ("alpha_tip", "rad")):
        x = signals[f"plant.{name}"]
        out[f"max_abs_{name}_last_half_{unit}"] = np.max(np.abs(x[half]))
        out[f"rms_{name}_{unit}"] = math.sqrt(np.trapezoid(x * x, t) / duration)
    for channel in ("tip_force", "tip_moment", "hub_torque"):
        for column, key in ((f"controller.{channel}_command", f"{channel}_command"),
                            (f"actuator.{channel}", f"{channel}_actuator_output")):
            if column in signals.dtype.names:
                x = np.abs(signals[column])
                out[f"peak_abs_{key}"] = np.max(x[after])
                out[f"start_peak_abs_{key}"] = np.max(x[~after])
    return {k: float(v) for k, v in out.items()}


def _check_against(metrics, expected):
    for name, value in expected.items():
        if name.startswith("rms_"):
            # the same trapezoid terms, summed in another order (numpy: pairwise; the
            # accumulation: one point after the other): equal to round-off
            assert metrics[name] == pytest.approx(value, rel=1e-12, abs=0), name
        else:
            assert metrics[name] == value, name


def _without_timing(metrics):
    return {k: v for k, v in metrics.items() if k not in TIMING}


def test_metrics_are_over_every_step_not_the_recorded_rows(fmu_dir):
    """At 10 ms rows the metrics equal numpy's over a recording of every 1 ms step; the rows at
    10 ms alone miss peaks between them (so this test fails on metrics taken from rows)."""
    every_step = _run("baseline", fmu_dir=fmu_dir, output_interval=STEP)
    expected = _independent(every_step.result.signals)
    coarse = _run("baseline", fmu_dir=fmu_dir, output_interval=0.01)
    _check_against(coarse.metrics, expected)
    rows_only = _independent(coarse.result.signals)
    missed = [k for k in expected if k.startswith("peak_abs") and rows_only[k] < expected[k]]
    assert missed, "the 10 ms rows miss no peak here: the test would not see the difference"


@pytest.mark.slow
def test_metrics_do_not_change_with_the_output_interval(fmu_dir):
    """1, 10 and 50 ms rows, the compiled kernel and the Python stepping: the same metrics, bit
    for bit (every executor adds the same points with the same operations in the same order)."""
    runs = {(interval, stepping): _without_timing(
        _run(fmu_dir=fmu_dir, output_interval=interval, stepping=stepping).metrics)
        for interval in (STEP, 0.01, 0.05) for stepping in ("compiled", "python")}
    first = next(iter(runs.values()))
    for key, metrics in runs.items():
        assert metrics == first, key


def test_metrics_do_not_change_with_the_output_interval_native(twin_fmu_dir):
    """The same on the C twins (fast): both executors, three intervals."""
    runs = {(interval, stepping): _without_timing(
        _run(fmu_dir=twin_fmu_dir, blocks="native", output_interval=interval,
             stepping=stepping).metrics)
        for interval in (STEP, 0.01, 0.05) for stepping in ("compiled", "python")}
    first = next(iter(runs.values()))
    for key, metrics in runs.items():
        assert metrics == first, key
    every_step = _run(fmu_dir=twin_fmu_dir, blocks="native", output_interval=STEP)
    _check_against(first, _independent(every_step.result.signals))


@pytest.mark.parametrize("ordering", ["jacobi", "sequential"])
def test_metrics_where_the_store_does_not_hold_the_recorded_value(twin_fmu_dir, ordering):
    """jacobi reads a direct feedthrough's outputs before its inputs are set, so the metrics
    read them again (a tap); sequential steps each block on the last values: both match a
    recording at every step."""
    step = 0.0005  # jacobi's stability limit is 0.7 ms
    options = dict(fmu_dir=twin_fmu_dir, blocks="native", ordering=ordering, stop_time=0.5,
                   step=step)
    every_step = _run(output_interval=step, **options)
    coarse = _run(output_interval=0.01, **options)
    _check_against(coarse.metrics, _independent(every_step.result.signals))


def test_free_arm_metrics_read_unconnected_outputs(twin_fmu_dir):
    """The free arm's outputs are connected to nothing: the metrics read them by a tap."""
    every_step = _run("free", fmu_dir=twin_fmu_dir, blocks="native", output_interval=STEP)
    coarse = _run("free", fmu_dir=twin_fmu_dir, blocks="native", output_interval=0.05)
    expected = _independent(every_step.result.signals)
    _check_against(coarse.metrics, expected)
    assert "peak_abs_tip_force_actuator_output" not in coarse.metrics


# ------------------------------------------------------------------------------------ units
def _with_units(source: Path, target: Path, units: dict[str, str], definition: str) -> Path:
    """``source`` with the variables of ``units`` (name -> unit) declared in those units and
    ``definition`` (a <Unit> element) added to its UnitDefinitions."""
    with zipfile.ZipFile(source) as zin, zipfile.ZipFile(target, "w") as zout:
        for item in zin.infolist():
            data = zin.read(item.filename)
            if item.filename == "modelDescription.xml":
                text = data.decode().replace("<UnitDefinitions>",
                                             "<UnitDefinitions>" + definition, 1)
                for name, unit in units.items():
                    text, n = re.subn(rf'(<ScalarVariable name="{re.escape(name)}"[^>]*>\s*'
                                      r'<Real[^>]*?)unit="[^"]*"', rf'\1unit="{unit}"', text)
                    assert n == 1, name
                data = text.encode()
            zout.writestr(item, data)
    return target


def _actuator_in(unit: str, factor: float, native_dir: Path, folder: Path) -> Path:
    """The C twin of the actuator with its tip-force channel declared in ``unit`` (``factor``
    to N, in its UnitDefinitions): fed a command in that unit (the connection converts), with
    its crossings given in it too, it delivers the force in it."""
    return _with_units(native_dir / "FaultyActuatorC.fmu", folder / f"FaultyActuator_{unit}.fmu",
                       dict.fromkeys(("tip_force_command", "tip_force", "tip_force_ideal"), unit),
                       f'<Unit name="{unit}"><BaseUnit kg="1" m="1" s="-2" factor="{factor!r}"/>'
                       '</Unit>')


def test_a_kN_actuator_gives_its_metrics_in_N(native_dir, twin_fmu_dir, tmp_path):
    """Declared in kN, the actuator's force is 1000 times smaller as a number; the metric is
    in N: the value of the same run in N (to round-off: the kN run scales the force there and
    back, which is not exact in binary)."""
    kilo = _actuator_in("kN", 1000.0, native_dir, tmp_path)
    crossings = {"actuator.tip_force_right_crossing": 0.5e-3,
                 "actuator.tip_force_left_crossing": -0.3e-3}
    plain = _run(fmu_dir=twin_fmu_dir, blocks="native")
    in_kilo = _run(fmu_dir=twin_fmu_dir, blocks="native", replace={"actuator": str(kilo)},
                   set=crossings)
    recorded = np.max(np.abs(in_kilo.result.signals["actuator.tip_force"]))
    assert recorded < 0.01  # the block's own numbers, in kN
    for name in ("peak_abs_tip_force_actuator_output", "start_peak_abs_tip_force_actuator_output",
                 "peak_abs_tip_force_command"):
        assert in_kilo.metrics[name] == pytest.approx(plain.metrics[name], rel=1e-9), name
    assert in_kilo.notes == []
    # the figures label tau_1 in N: they draw the force converted
    from orchestration.figures.runs import in_documented_units

    drawn = in_documented_units(in_kilo.result.signals, in_kilo.result.units)
    for column in ("actuator.tip_force", "actuator.tip_force_ideal"):
        assert np.allclose(drawn[column], plain.result.signals[column], rtol=1e-9, atol=1e-12)
    assert np.array_equal(drawn["plant.theta"], in_kilo.result.signals["plant.theta"])


def test_a_kN_run_read_back_from_its_folder_is_drawn_in_N(native_dir, twin_fmu_dir, tmp_path):
    """`timoshenko-cosim figures FOLDER` and `figures --compare`: the units come from the
    recorded system's FMUs (system.ssp), as the run's own figures had them (the old read-back
    knew no units: the kN actuator's force drawn as 0.002 under an 'N' label)."""
    from orchestration.figures import read_run
    from orchestration.figures.runs import in_documented_units

    kilo = _actuator_in("kN", 1000.0, native_dir, tmp_path)
    crossings = {"actuator.tip_force_right_crossing": 0.5e-3,
                 "actuator.tip_force_left_crossing": -0.3e-3}
    plain = _run(fmu_dir=twin_fmu_dir, blocks="native", stop_time=0.5)
    simulate_system("paper", fmu_dir=twin_fmu_dir, blocks="native", stop_time=0.5,
                    replace={"actuator": str(kilo)}, set=crossings, out_dir=tmp_path / "kN",
                    figures=False)
    run = read_run(tmp_path / "kN")
    assert run.units["actuator.tip_force"][:3] == ("N", 1000.0, 0.0)
    drawn = in_documented_units(run.signals, run.units)
    recorded = plain.result.signals
    index = np.searchsorted(recorded["time"], run.signals["time"])
    assert np.array_equal(recorded["time"][index], run.signals["time"])  # the same rows
    assert np.allclose(drawn["actuator.tip_force"], recorded["actuator.tip_force"][index],
                       rtol=1e-9, atol=1e-12)


def test_a_unit_that_cannot_be_converted_gives_null_and_a_note(native_dir, twin_fmu_dir, tmp_path):
    """The free arm's theta declared in a unit without a base unit (connected to nothing, so
    the run goes): its metrics are None, a note names the signal, its unit and the metric's;
    metrics.json holds null and the note; the other metrics are as before."""
    import json

    plant = _with_units(native_dir / "TimoshenkoArmC.fmu", tmp_path / "arm.fmu",
                        {"theta": "deg_unknown"}, '<Unit name="deg_unknown"/>')
    plain = _run("free", fmu_dir=twin_fmu_dir, blocks="native")
    odd = simulate_system("free", fmu_dir=twin_fmu_dir, blocks="native", stop_time=1.0,
                          replace={"plant": str(plant)}, out_dir=tmp_path / "run",
                          figures=False)
    for name in ("final_abs_error_rad", "max_abs_error_rad", "max_abs_error_last_half_rad",
                 "rms_error_rad"):
        assert odd.metrics[name] is None, name
    assert odd.metrics["rms_gamma_tip_m"] == plain.metrics["rms_gamma_tip_m"]
    (note,) = odd.notes
    assert "plant.theta" in note and "'deg_unknown'" in note and "'rad'" in note
    written = json.loads((tmp_path / "run" / "metrics.json").read_text())
    assert written["max_abs_error_rad"] is None and written["notes"] == [note]
    # no figure draws theta under a 'rad' label
    from orchestration.figures.runs import result_run_figures

    with pytest.warns(RuntimeWarning, match="left out of the figures.*plant.theta"):
        makers = result_run_figures(odd.result)
    assert "theta" not in makers and "theta" in result_run_figures(plain.result)


def test_metric_signal_in_unconvertible_unit_is_null():
    """metrics.metric_signals on a model description whose theta is in a unit of another
    dimension: the metric signal carries the problem, and the metrics are None with a note."""
    from types import SimpleNamespace

    from orchestration.results.metrics import Observation, metric_signals

    def unit(name, exponents):
        base = SimpleNamespace(factor=1.0, offset=0.0, **dict(zip(
            ("kg", "m", "s", "A", "K", "mol", "cd", "rad"), exponents)))
        return SimpleNamespace(name=name, baseUnit=base)

    md = SimpleNamespace(
        modelName="arm", coSimulation=SimpleNamespace(modelIdentifier="Arm"),
        modelVariables=[SimpleNamespace(name="theta", unit="m", declaredType=None),
                        SimpleNamespace(name="gamma_tip", unit="mm", declaredType=None)],
        unitDefinitions=[unit("m", (0, 1, 0, 0, 0, 0, 0, 0)),
                         SimpleNamespace(name="mm", baseUnit=SimpleNamespace(
                             factor=1e-3, offset=0.0, kg=0, m=1, s=0, A=0, K=0, mol=0, cd=0,
                             rad=0))])
    found = metric_signals(["plant.theta", "plant.gamma_tip"], 1.0, {"plant": md})
    theta, gamma = found
    assert theta.problem is not None and "'m'" in theta.problem and "'rad'" in theta.problem
    assert "plant.theta" in theta.problem
    assert gamma.problem is None and gamma.factor == 1e-3
    observation = Observation(found, 0.0, 0.5, 2)
    accumulator = observation.accumulator()
    for k, (th, g) in enumerate([(1.0, 2000.0), (1.0, -3000.0), (1.0, 1000.0)]):
        accumulator.observe(k, [th, g])
    metrics, notes = observation.metrics()
    assert metrics["max_abs_error_rad"] is None and metrics["rms_error_rad"] is None
    assert metrics["max_abs_gamma_tip_last_half_m"] == pytest.approx(3.0)
    assert notes == [theta.problem]


def test_a_run_that_stops_early_has_metrics_over_what_ran():
    """Points up to k = 3 of a planned 10: the metrics over t in [0, 0.3], the last half
    (t >= 0.5) not reached: NaN, and a note says so."""
    from orchestration.results.metrics import MetricSignal, Observation

    observation = Observation([MetricSignal("gamma_tip", "plant.gamma_tip", "m")], 0.0, 0.1, 10)
    accumulator = observation.accumulator()
    for k, x in enumerate([1.0, -2.0, 0.5, 0.25]):
        accumulator.observe(k, [x])
    metrics, notes = observation.metrics()
    assert metrics["simulated_time_s"] == pytest.approx(0.3)
    assert math.isnan(metrics["max_abs_gamma_tip_last_half_m"])
    integral = 0.1 * ((1 + 4) / 2 + (4 + 0.25) / 2 + (0.25 + 0.0625) / 2)
    assert metrics["rms_gamma_tip_m"] == pytest.approx(math.sqrt(integral / 0.3), rel=1e-14)
    assert len(notes) == 1 and "stopped at t = 0.3 s" in notes[0]


# ----------------------------------------------------------------------------------- memory
def test_kept_rows_are_bounded_and_every_nth():
    """KeptRows with room for 10 rows of 2 columns: after 100 rows it holds those whose number
    is a multiple of its stride, and the last; the stride doubled until they fit."""
    from orchestration.master.recording import KeptRows

    kept = KeptRows(2, 10 * 2 * 8, "signal")
    rows = np.column_stack([np.arange(100.0), -np.arange(100.0)])
    with pytest.warns(RuntimeWarning, match="every 2nd"):
        for start in range(0, 100, 7):  # in blocks of another size than the stride
            kept.add_rows(rows[start:start + 7])
    table = kept.table()
    assert kept.every == 16 and kept.recorded == 100
    assert table[:, 0].tolist() == [0, 16, 32, 48, 64, 80, 96, 99]
    assert np.array_equal(table[:, 1], -table[:, 0])
    unbounded = KeptRows(2, None, "signal")
    for row in rows.tolist():
        unbounded.add_row(row)
        # counted as they come, also while they wait in the block added from Python
        assert unbounded.recorded == row[0] + 1
    assert np.array_equal(unbounded.table(), rows) and unbounded.every == 1


def test_a_long_runs_result_holds_every_nth_row(twin_fmu_dir):
    """A result over its memory bound says so (a warning, signals_every) and keeps the
    last row; the metrics are those of the run with every row kept."""
    full = _run(fmu_dir=twin_fmu_dir, blocks="native", output_interval=STEP, keep_in_memory=None)
    with pytest.warns(RuntimeWarning, match="more signal rows than the result keeps"):
        bounded = _run(fmu_dir=twin_fmu_dir, blocks="native", output_interval=STEP,
                       keep_in_memory=200 * 8 * len(full.result.signals.dtype))
    every = bounded.result.signals_every
    assert every > 1 and bounded.result.rows == len(full.result.signals) == 1001
    assert np.array_equal(bounded.result.signals[:-1], full.result.signals[::every][:len(
        bounded.result.signals) - 1])
    assert bounded.result.signals[-1] == full.result.signals[-1]
    assert _without_timing(bounded.metrics) == _without_timing(full.metrics)


_RSS_SCRIPT = textwrap.dedent("""
    import resource, sys, warnings
    from orchestration.api import simulate_system
    warnings.simplefilter("ignore", RuntimeWarning)
    fmus, out = sys.argv[1], sys.argv[2]
    def run(stop_time):
        return simulate_system("paper", fmu_dir=fmus, blocks="native", stop_time=stop_time,
                               out_dir=out, figures=False, overwrite=True)
    run(10.0)  # loaded, compiled, warmed up: the paper's run
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    report = run(1000.0)  # 100 times longer
    after = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    print(before, after, report.metrics["simulated_time_s"])
""")


@pytest.mark.slow
def test_memory_stays_flat_over_a_run_100_times_longer(twin_fmu_dir, tmp_path):
    """1000 s on the C twins (100 001 rows, ~50 MB of rows): the peak RSS grows by less than
    20 MB over that of the 10 s run, and signals.csv has every row."""
    done = subprocess.run([sys.executable, "-c", _RSS_SCRIPT, str(twin_fmu_dir),
                           str(tmp_path / "run")], cwd=ROOT, capture_output=True, text=True,
                          timeout=600)
    assert done.returncode == 0, done.stderr
    before, after, simulated = done.stdout.splitlines()[-1].split()
    assert float(simulated) == pytest.approx(1000.0)
    assert (int(after) - int(before)) * 1024 < 20e6, (before, after)
    with open(tmp_path / "run" / "signals.csv") as handle:
        assert sum(1 for _ in handle) == 100_001 + 1

"""A system of foreign FMUs gets none of the arm's behaviour.

The system is tests/data/foreign_msd (tests/support/foreign_msd.py): a mass-spring-damper under PI
position control, two small FMI 2.0 C FMUs built here with gcc, none of the arm's signals. It
runs with any step (no profile interval asked for), gets the generic metrics (final, min, max,
RMS of each recorded Real output over every communication point), the generic envelope (no
``gamma_tip <= arm_length`` bound however its variables are named) and the generic figure.
"""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest
from fmpy.util import read_csv

from foreign_msd import K, R, build_fmu, build_system, description_of, needs_gcc
from orchestration.api import simulate_system
from orchestration.cli.main import main
from orchestration.figures import read_run
from orchestration.master.envelope import default_bounds

pytestmark = needs_gcc

OUTPUTS = ("msd.x", "msd.v", "controller.u")
UNITS = {"msd.x": "m", "msd.v": "m/s", "controller.u": "N"}


@pytest.fixture(scope="module")
def system(tmp_path_factory) -> Path:
    return build_system(tmp_path_factory.mktemp("foreign_msd"))


@pytest.fixture(scope="module")
def run(system, tmp_path_factory):
    """The system's own run (its step 0.01 s, 20 s), recorded at every step, in a folder."""
    out = tmp_path_factory.mktemp("run") / "msd"
    report = simulate_system(system, out_dir=out)
    return report, out


def test_a_step_the_arm_profile_interval_is_no_whole_number_of_runs(system, tmp_path):
    """`run other.ssd --step 0.1` (the issue's report): no profile interval to fit."""
    out = tmp_path / "coarse"
    assert main(["run", str(system), "--step", "0.1", "--stop-time", "2", "--out", str(out),
                 "--quiet", "--no-figures"]) == 0
    signals = read_csv(str(out / "signals.csv"))
    assert np.allclose(signals["time"], np.arange(21) * 0.1, rtol=0, atol=1e-12)
    assert not (out / "profiles.csv").exists()


def test_a_profile_interval_given_for_a_system_without_profiles_is_said_unused(system, tmp_path,
                                                                             capsys):
    out = tmp_path / "given"
    assert main(["run", str(system), "--profile-interval", "0.05", "--stop-time", "0.5",
                 "--out", str(out), "--no-figures"]) == 0
    notes = [line for line in capsys.readouterr().err.splitlines() if "--profile-interval" in line]
    assert notes == ["note: --profile-interval 0.05 s is not used: this system has no profiles "
                     "(the arm's deflection and rotation arrays)"]
    assert not (out / "profiles.csv").exists()


def test_generic_metrics_are_final_min_max_rms_of_every_real_output(run):
    report, out = run
    metrics = json.loads((out / "metrics.json").read_text())
    expected = {f"{stat}.{column}" for stat in ("final", "min", "max", "rms") for column in OUTPUTS}
    assert expected | {"simulated_time_s", "wall_time_s", "real_time_factor"} \
        == set(metrics) - {"run"}
    # the closed loop settles: x = r, u = k r (tests/support/foreign_msd.py: slowest root -0.6 1/s)
    assert metrics["final.msd.x"] == pytest.approx(R, abs=1e-4)
    assert metrics["final.controller.u"] == pytest.approx(K * R, abs=1e-3)
    # recorded at every communication point: the same statistics of the rows (numpy)
    signals = read_csv(str(out / "signals.csv"))
    t = signals["time"]
    assert len(t) == 2001 and t[-1] == pytest.approx(20.0)
    for column in OUTPUTS:
        x = signals[column]
        assert metrics[f"final.{column}"] == x[-1]
        assert metrics[f"min.{column}"] == x.min()
        assert metrics[f"max.{column}"] == x.max()
        rms = math.sqrt(np.trapezoid(x * x, t) / (t[-1] - t[0]))
        assert metrics[f"rms.{column}"] == pytest.approx(rms, rel=1e-12)


def test_generic_metrics_are_over_every_point_not_the_rows(system, run):
    """Recorded every 0.5 s, the metrics still see every 0.01 s step: the same as above."""
    every_step = run[0].metrics
    sparse = simulate_system(system, output_interval=0.5, figures=False).metrics
    assert len(read_csv(str(run[1] / "signals.csv"))) == 2001
    for column in OUTPUTS:
        for stat in ("min", "max", "rms", "final"):
            assert sparse[f"{stat}.{column}"] == every_step[f"{stat}.{column}"]


def test_generic_figure_one_panel_per_component_units_on_the_axes(run, tmp_path):
    report, out = run
    assert (out / "outputs.png").is_file()
    assert not any((out / f"{name}.png").exists()
                   for name in ("theta", "channels", "gamma_surface", "energy"))
    from orchestration.figures.outputs import outputs_figure

    recorded = read_run(out)  # the units from the recorded system.ssp
    assert {c: u[0] for c, u in recorded.units.items()} == UNITS
    figure = outputs_figure(recorded.signals, recorded.units)
    labels = [ax.get_ylabel() for ax in figure.axes]
    assert labels == ["msd [m, m/s]", "controller [N]"]
    legend = [text.get_text() for text in figure.axes[0].get_legend().get_texts()]
    assert legend == ["x [m]", "v [m/s]"]
    # `figures FOLDER` draws it again from the folder alone
    copy = Path(shutil.copytree(out, tmp_path / "copy"))
    (copy / "outputs.png").unlink()
    assert main(["figures", str(copy)]) == 0
    assert (copy / "outputs.png").is_file()


def test_the_arms_envelope_bounds_do_not_apply_to_a_foreign_system(system, tmp_path):
    """The MSD's velocity named ``gamma_tip`` and its mass ``arm_length`` (1 kg): the arm's
    bound |gamma_tip| <= arm_length would stop the run at the velocity's 1.11 m/s peak; the
    system has no hub angle theta beside it (not the arm): the generic bound holds."""
    folder = tmp_path / "named"
    folder.mkdir()
    xml = (description_of("MassSpringDamper")
           .replace('name="v" valueReference', 'name="gamma_tip" valueReference')
           .replace('name="m" valueReference', 'name="arm_length" valueReference'))
    build_fmu("MassSpringDamper", folder, xml)
    build_fmu("PIController", folder)
    ssd = system.read_text().replace('Connector name="v"', 'Connector name="gamma_tip"')
    (folder / "system.ssd").write_text(ssd)
    report = simulate_system(folder / "system.ssd", stop_time=3.0, figures=False)
    peak = report.metrics["max.msd.gamma_tip"]
    assert peak > 1.0  # beyond the arm's |gamma_tip| <= arm_length = 1 m bound
    from orchestration.system.checks import load_model_descriptions
    from orchestration.system.ssp import read_system

    descriptions, problems = load_model_descriptions(read_system(folder / "system.ssd"))
    assert not problems
    bounds = default_bounds(descriptions, {"msd": {}, "controller": {}})
    assert bounds["msd.gamma_tip"].high == pytest.approx(1e6)
    assert "arm_length" not in bounds["msd.gamma_tip"].rule


def test_the_arm_keeps_its_bounds(fmu_dir):
    """The paper's system: the arm's bounds as before (the same function decides)."""
    from orchestration.system.checks import load_model_descriptions
    from orchestration.system.builtin import PAPER_PLANT, builtin_system

    descriptions, _ = load_model_descriptions(builtin_system("paper", fmu_dir))
    bounds = default_bounds(descriptions, {"plant": dict(PAPER_PLANT), "controller":
                                           {"theta_d": math.pi / 3}})
    assert bounds["plant.gamma_tip"].high == PAPER_PLANT["arm_length"]
    assert bounds["plant.theta"].high == pytest.approx(math.pi / 3 + 2 * math.pi)


def test_a_sweep_of_a_foreign_system_takes_its_defaults(system, run, tmp_path):
    """A SPEC without stop_time and step runs the system file's (20 s at 10 ms), checked and
    identified as such; the built-in systems' points keep their 10 s at 1 ms."""
    from orchestration.sweep import make_tasks, parse_spec, run_point, run_sweep
    from orchestration.sweep.checks import check_spec
    from orchestration.sweep.points import point_id

    spec = parse_spec({"system": str(system), "parameters": {"controller.Kp": [10.0]}},
                      base_dir=tmp_path)
    check_spec(spec, tmp_path)  # a profile or output interval to fit would be a SweepSpecError
    (task,) = make_tasks(spec, tmp_path)
    assert (task.stop_time, task.step) == (None, None)
    row = run_point(task)
    assert row["status"] == "ok", row["error"]
    for column in OUTPUTS:  # Kp = 10 is the system's own: the same run as its own defaults
        assert row[f"max.{column}"] == run[0].metrics[f"max.{column}"]
    # the whole sweep: no figure of the arm's default metric is asked of it
    report = run_sweep(spec, tmp_path / "sweep", fmu_dir=tmp_path, workers=1, progress=False)
    assert report.ok == 1 and not report.failed and report.figures == []
    paper = parse_spec({"system": "paper", "parameters": {"plant.M": [2.0]}})
    given = parse_spec({"system": "paper", "stop_time": 10.0, "step": 1e-3,
                        "parameters": {"plant.M": [2.0]}})
    assert point_id("paper", paper, {"plant.M": 2.0}) == point_id("paper", given,
                                                                   {"plant.M": 2.0})


def test_an_output_array_of_a_foreign_system_is_columns_not_a_profile(system, tmp_path):
    """Five outputs w[1]..w[5] (aliases of u): in the arm's system an array of more than 4
    elements is a profile (profiles.csv); here each element is a signals.csv column."""
    folder = tmp_path / "array"
    xml = description_of("PIController")
    aliases = "\n".join(
        f'    <ScalarVariable name="w[{i}]" valueReference="4" causality="output" '
        'variability="continuous" initial="calculated"><Real unit="N"/></ScalarVariable>'
        for i in range(1, 6))
    xml = xml.replace("  </ModelVariables>", aliases + "\n  </ModelVariables>")
    xml = xml.replace('      <Unknown index="5" dependencies="4"/>\n    </Outputs>',
                      '      <Unknown index="5" dependencies="4"/>\n' + "".join(
                          f'      <Unknown index="{i}" dependencies="4"/>\n'
                          for i in range(6, 11)) + "    </Outputs>")
    build_fmu("PIController", folder, xml)
    build_fmu("MassSpringDamper", folder)
    shutil.copy(system, folder / "system.ssd")
    out = tmp_path / "run"
    report = simulate_system(folder / "system.ssd", stop_time=1.0, out_dir=out, figures=False)
    assert report.result.profiles is None and not (out / "profiles.csv").exists()
    signals = read_csv(str(out / "signals.csv"))
    for i in range(1, 6):
        assert np.array_equal(signals[f"controller.w[{i}]"], signals["controller.u"])

"""Results say what ran: the run's label in metrics.json, in the recorded
system's description and in the figure titles; compare's per-side settings; the metrics
documented in the README; peak metrics after the start transient."""

from __future__ import annotations

import json
import math
import re
import shlex
import subprocess
import zipfile
from pathlib import Path

import numpy as np
import pytest
from lxml import etree

from fmi_harness import module_command
from fmus.interface import CHANNEL_NAMES
from orchestration import figures
from orchestration.api import compare_systems, simulate_system
from orchestration.results.metrics import compute_metrics

ROOT = Path(__file__).resolve().parents[2]
SSD = "{http://ssp-standard.org/SSP1/SystemStructureDescription}"
# the label format the issue asks for, written out (not built by the code under test)
FAULTY = "paper (--set actuator.tip_force_effectiveness=0.1)"
#: the machine's speed, not the run's
MACHINE_METRICS = ("wall_time_s", "real_time_factor")


def recorded_description(ssp: Path) -> str:
    """The description attribute of the system in an .ssp's SystemStructure.ssd."""
    root = etree.fromstring(zipfile.ZipFile(ssp).read("SystemStructure.ssd"))
    return root.find(f"{SSD}System").get("description")


def same_run(a: dict, b: dict) -> dict:
    """The metrics of ``a`` that differ from ``b``'s (the machine's speed left out)."""
    return {k: (a.get(k), b.get(k)) for k in set(a) | set(b)
            if k not in MACHINE_METRICS and a.get(k) != b.get(k)}


# ------------------------------------------------------------------------------ the label

def run_label(*args, **kwargs):
    from orchestration.results.label import run_label  # imported here: the old code has no such module

    return run_label(*args, **kwargs)


def test_label_lists_the_overrides_as_given_and_the_non_default_settings():
    label = run_label("paper", set={"actuator.tip_force_effectiveness": np.float64(0.1),
                                    "controller.k": 30,
                                    "plant.energy_check": False},
                      replace=["actuator=My Act.fmu"], map={"controller.theta": "y_meas"},
                      stop_time=2.0, system_stop_time=10.0, step=5e-4, default_step=1e-3,
                      ordering="jacobi")
    assert label.text == ("paper (--set actuator.tip_force_effectiveness=0.1 --set controller.k=30"
                          " --set plant.energy_check=false --replace actuator=My Act.fmu"
                          " --map controller.theta=y_meas --stop-time 2.0 --step 0.0005"
                          " --ordering jacobi)")
    record = label.record()
    assert record["overrides"] == {"set": {"actuator.tip_force_effectiveness": 0.1,
                                           "controller.k": 30, "plant.energy_check": False},
                                   "replace": {"actuator": "My Act.fmu"},
                                   "map": {"controller.theta": "y_meas"}}
    assert record["settings"] == {"stop_time_s": 2.0, "step_s": 5e-4, "ordering": "jacobi",
                                  "blocks": "python"}


def test_label_of_a_default_run_is_the_system_name_and_cli_text_is_kept_as_given():
    plain = run_label("baseline", stop_time=10.0, system_stop_time=10.0, step=1e-3,
                      default_step=1e-3)
    assert plain.text == "baseline" and str(plain) == "baseline"
    given = run_label("x.ssd", set=[" controller.k=30.0 "], step=1e-3, default_step=1e-3)
    assert given.text == "x.ssd (--set controller.k=30.0)"  # the text, not a re-formatted 30


# ------------------------------------------------------------------------------ a run

@pytest.mark.slow
def test_a_run_records_its_overrides_in_metrics_system_and_figure_titles(fmu_dir, tmp_path,
                                                                        monkeypatch):
    prefixes = []
    original = figures.result_figures

    def capture(result, out_dir, title_prefix=None, **kwargs):
        prefixes.append(title_prefix)
        return original(result, out_dir, title_prefix, **kwargs)

    monkeypatch.setattr(figures, "result_figures", capture)
    out = tmp_path / "faulty"
    report = simulate_system("paper", fmu_dir=fmu_dir, stop_time=0.3, out_dir=out,
                             set=["actuator.tip_force_effectiveness=0.1"])
    expected = "paper (--set actuator.tip_force_effectiveness=0.1 --stop-time 0.3)"
    assert report.label.text == expected

    written = json.loads((out / "metrics.json").read_text())
    assert written["run"]["label"] == expected
    assert written["run"]["system"] == "paper"
    assert written["run"]["overrides"]["set"] == {"actuator.tip_force_effectiveness": 0.1}
    assert written["run"]["settings"]["stop_time_s"] == 0.3
    # the metrics stay top-level numbers, as sweeps and scripts read them
    assert {k: v for k, v in written.items() if k != "run"} == pytest.approx(report.metrics)

    description = recorded_description(out / "system.ssp")
    assert description.startswith(expected + ": Flexible Timoshenko arm")

    assert prefixes == [expected]
    theta_title = figures.angle_figure(report.result.signals,
                                       title_prefix=prefixes[0]).axes[0].get_title()
    assert theta_title.startswith(expected)


def test_the_default_run_is_labelled_by_its_name_and_a_rerun_names_its_file(fmu_dir, tmp_path):
    first = tmp_path / "faulty"
    simulate_system("paper", fmu_dir=fmu_dir, stop_time=10.0, step=1e-3, out_dir=first,
                    set={"actuator.tip_force_effectiveness": 0.1}, figures=False,
                    record=["plant.theta"])
    assert json.loads((first / "metrics.json").read_text())["run"]["label"] == FAULTY
    # the recorded system rerun: its label is the file; the description keeps the history
    again = simulate_system(first / "system.ssp", stop_time=0.1, out_dir=tmp_path / "again",
                            figures=False)
    assert again.label.text == f"{first / 'system.ssp'} (--stop-time 0.1)"
    description = recorded_description(tmp_path / "again" / "system.ssp")
    assert description.startswith(f"{again.label.text}: {FAULTY}: Flexible Timoshenko arm")


# ------------------------------------------------------------------------------ compare

@pytest.mark.slow
def test_set_proposed_changes_only_the_proposed_side(fmu_dir, tmp_path, monkeypatch):
    titles = []
    original = figures.comparison_figure
    monkeypatch.setattr(figures, "comparison_figure",
                        lambda runs, path, theta_d, title=None, **kw:
                        titles.append(title) or original(runs, path, theta_d, title=title, **kw))
    out = tmp_path / "compare"
    reports = compare_systems(out, fmu_dir=fmu_dir, stop_time=0.3,
                              set=["actuator.tip_force_effectiveness=0.1"],
                              set_proposed=["controller.qhat_initial[3]=3.333"])
    common = "--set actuator.tip_force_effectiveness=0.1"
    assert str(reports["proposed"].label) == \
        f"paper ({common} --set controller.qhat_initial[3]=3.333 --stop-time 0.3)"
    assert str(reports["baseline"].label) == f"baseline ({common} --stop-time 0.3)"

    plain = {name: simulate_system(name, fmu_dir=fmu_dir, stop_time=0.3,
                                   set=["actuator.tip_force_effectiveness=0.1"])
             for name in ("paper", "baseline")}
    assert same_run(reports["baseline"].metrics, plain["baseline"].metrics) == {}
    # (30): u_i = qhat_i f_i, and f_3(0) is the same: u_3(0) scales with qhat_3(0) = 3.333 / 1
    u3 = "controller.hub_torque_command"
    assert reports["proposed"].result.signals[u3][0] == pytest.approx(
        3.333 * plain["paper"].result.signals[u3][0], rel=1e-12)

    table = json.loads((out / "comparison.json").read_text())
    for side in ("proposed", "baseline"):
        assert table[side] == json.loads((out / side / "metrics.json").read_text())
    from orchestration.results.label import comparison_title

    assert titles == [comparison_title({s: r.label for s, r in reports.items()})]
    assert all(str(r.label) in titles[0] for r in reports.values())


def test_a_common_set_of_a_one_sided_parameter_is_refused_before_anything_runs(fmu_dir, tmp_path):
    out = tmp_path / "compare"
    with pytest.raises(ValueError, match=r"--set-proposed controller\.qhat_initial\[3\]=3\.333"):
        compare_systems(out, fmu_dir=fmu_dir, stop_time=0.1,
                        set={"controller.qhat_initial[3]": 3.333})
    assert not out.exists()
    done = subprocess.run(module_command("orchestration.cli", "compare", "--fmu-dir", fmu_dir,
                                         "--out", out, "--stop-time", "0.1", "--quiet",
                                         "--set", "controller.qhat_initial[3]=3.333"),
                          cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert done.returncode == 2, done.stderr
    assert "Traceback" not in done.stderr
    assert "baseline" in done.stderr and "--set-proposed" in done.stderr
    assert not out.exists()


def documented_compare_commands() -> list[str]:
    """Every ``timoshenko-cosim compare`` command the README and the docs/ pages give (not the
    synopsis line)."""
    text = "\n".join(p.read_text() for p in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))])
    return [c.strip() for c in re.findall(r"timoshenko-cosim compare[^`\n]*", text)
            if " [" not in c]


@pytest.mark.slow
def test_the_documented_what_if_compare_commands_run(fmu_dir, tmp_path):
    commands = [c for c in documented_compare_commands() if "--set" in c]
    assert any("--set-proposed" in c and "qhat_initial[3]=3.333" in c for c in commands), commands
    for number, command in enumerate(commands):
        arguments = shlex.split(command)[2:]  # after "timoshenko-cosim compare"
        done = subprocess.run(
            module_command("orchestration.cli", "compare", *arguments, "--stop-time", "0.2",
                           "--fmu-dir", fmu_dir, "--out", tmp_path / str(number), "--quiet"),
            cwd=ROOT, capture_output=True, text=True, timeout=300)
        assert done.returncode == 0, f"{command}:\n{done.stderr}"


# ------------------------------------------------------------------------------ metrics

def synthetic_signals(t: np.ndarray, spikes: dict[float, float] | None = None) -> np.ndarray:
    """Every column compute_metrics reads; each command and actuator output a sine of
    amplitude 3 with its crest at t = 1.35 s, plus ``spikes`` {time: value}."""
    names = ["plant.theta", "plant.gamma_tip", "plant.alpha_tip"]
    for channel in CHANNEL_NAMES:
        names += [f"controller.{channel}_command", f"actuator.{channel}"]
    array = np.zeros(len(t), dtype=[("time", "f8")] + [(n, "f8") for n in names])
    array["time"] = t
    array["plant.theta"] = math.pi / 3 + 0.1 * np.exp(-t)
    for name in names[3:]:
        array[name] = 3.0 * np.sin(2 * np.pi * (t - 1.35) / 4 + np.pi / 2)
        for at, value in (spikes or {}).items():
            array[name][np.argmin(np.abs(t - at))] = value
    return array


def test_peaks_leave_out_the_start_transient_and_start_peaks_keep_it():
    t = np.arange(0, 1001) * 0.01                                  # 10 s, every 10 ms
    metrics = compute_metrics(synthetic_signals(t, {0.0: -50.0, 0.05: 40.0}), math.pi / 3)
    for channel in CHANNEL_NAMES:
        for kind in ("command", "actuator_output"):
            assert metrics[f"peak_abs_{channel}_{kind}"] == pytest.approx(3.0, rel=1e-12)
            assert metrics[f"start_peak_abs_{channel}_{kind}"] == 50.0
    # a sample at t = 0.1 s is after the start transient; one before it is not
    later = compute_metrics(synthetic_signals(t, {0.0: -50.0, 0.1: 7.0, 0.09: 8.0}))
    assert later["peak_abs_hub_torque_command"] == 7.0
    assert later["start_peak_abs_hub_torque_command"] == 50.0
    # a run that ends inside the start transient has no later peak
    short = compute_metrics(synthetic_signals(t[:6], {0.0: -50.0}))
    assert math.isnan(short["peak_abs_hub_torque_command"])
    assert short["start_peak_abs_hub_torque_command"] == 50.0


def test_the_paper_runs_hub_peak_is_not_the_jump_at_t0(fmu_dir):
    report = simulate_system("paper", fmu_dir=fmu_dir, stop_time=0.5)
    # (30)-(33) at t = 0 (theta_t = 0, Qhat = 0, qhat = 1, e(0) = 0.1 rad, varpi3 = e):
    # u_3 = -(k2 + k3) e(0) / omega = -(150 + 300) 0.1 / 1.5 = -30 N m
    jump = (150 + 300) * 0.1 / 1.5
    assert report.result.signals["controller.hub_torque_command"][0] == pytest.approx(-jump)
    assert report.metrics["start_peak_abs_hub_torque_command"] == pytest.approx(jump)
    assert report.metrics["peak_abs_hub_torque_command"] < 0.2 * jump


def documented_metric_names() -> set[str]:
    text = (ROOT / "docs" / "results-and-figures.md").read_text()
    section = text.split("\n## Metrics\n", 1)[1].split("\n#", 1)[0]
    rows = [line for line in section.splitlines() if line.startswith("| `")]
    return {name for row in rows for name in re.findall(r"`([a-z0-9_]+)`", row.split(" | ")[0])}


def test_the_docs_metrics_table_lists_exactly_the_metrics():
    t = np.arange(0, 201) * 0.01
    returned = set(compute_metrics(synthetic_signals(t), math.pi / 3, wall_time=0.5))
    assert documented_metric_names() == returned

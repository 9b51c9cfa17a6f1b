"""`timoshenko-cosim reproduce`, the figure formats of a run and the sweep figures' labels,
through the built FMUs.

Independent expectations: the metrics recomputed from the written signals.csv (fmpy's reader),
the variables' descriptions and units read from the FMUs with fmpy, the files' own magic bytes.
"""

from __future__ import annotations

import re

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.util import read_csv

from fmus.interface import CHANNEL_NAMES
from orchestration import simulate_system
from orchestration.cli.main import main
from orchestration.results.files import ARM_FIGURES, FIGURE_NAMES
from orchestration.results.metrics import compute_metrics

STOP = 1.5  # past the actuator failure at 1 s, short enough for a test


def _cells(report_text: str) -> dict[str, list[str]]:
    """quantity -> the cells of its row in report.md's table."""
    rows = {}
    for line in report_text.splitlines():
        if line.startswith("| ") and not line.startswith("| Fig.") and "---" not in line:
            cells = [c.strip().replace("\\|", "|") for c in re.split(r"(?<!\\)\|", line)[1:-1]]
            rows[cells[1]] = cells
    return rows


def _numbers(text: str) -> list[float]:
    return [float(x) for x in re.findall(r"-?\d+(?:\.\d+)?(?:e[-+]?\d+)?", text)]


@pytest.fixture(scope="module")
def reproduced(fmu_dir, tmp_path_factory):
    out = tmp_path_factory.mktemp("reproduce")
    code = main(["reproduce", "--out", str(out), "--fmu-dir", str(fmu_dir), "--quiet",
                 "--stop-time", str(STOP)])
    assert code == 0
    return out


@pytest.mark.slow
def test_reproduce_writes_every_listed_file(reproduced):
    expected = [f"fig{n}_{system}_{kind}.png" for n, system, kinds in (
        (4, "free", ("gamma", "alpha", "theta")), (5, "paper", ("gamma", "alpha", "theta")),
        (6, "paper", ("channels",)), (7, "baseline", ("gamma", "alpha", "theta")),
        (8, "baseline", ("channels",))) for kind in kinds]
    expected += ["paper_estimates.png", "paper_energy.png", "free_energy.png",
                 "baseline_energy.png", "comparison.png"]
    for name in expected:
        path = reproduced / name
        assert path.is_file() and path.read_bytes()[:4] == b"\x89PNG", name
    report = (reproduced / "report.md").read_text()
    for name in expected:
        assert f"`{name}`" in report
    for system in ("free", "paper", "baseline"):
        assert (reproduced / system / "signals.csv").is_file()
        assert (reproduced / system / "metrics.json").is_file()
        assert not list((reproduced / system).glob("*.png"))   # figures once, in the top folder


@pytest.mark.slow
def test_report_numbers_are_the_metrics_of_the_written_signals(reproduced):
    rows = _cells((reproduced / "report.md").read_text())
    metrics = {system: compute_metrics(read_csv(str(reproduced / system / "signals.csv")))
               for system in ("free", "paper", "baseline")}
    half = f"t >= {STOP / 2:g} s"
    checks = {
        f"free arm: max |gamma(s)|, {half}": [metrics["free"]["max_abs_gamma_tip_last_half_m"]],
        f"free arm: max |theta - pi/3|, {half}": [metrics["free"]["max_abs_error_last_half_rad"]],
        f"proposed: max |theta - theta_d|, {half}":
            [metrics["paper"]["max_abs_error_last_half_rad"]],
        f"proposed: max |gamma(s)| (tip deflection), {half}":
            [metrics["paper"]["max_abs_gamma_tip_last_half_m"]],
        "max |alpha(s)|, last half: proposed vs baseline":
            [metrics["paper"]["max_abs_alpha_tip_last_half_rad"],
             metrics["baseline"]["max_abs_alpha_tip_last_half_rad"]],
        "peak |tau_3| (hub torque): proposed vs baseline":
            [metrics["paper"]["peak_abs_hub_torque_actuator_output"],
             metrics["baseline"]["peak_abs_hub_torque_actuator_output"]],
    }
    for quantity, values in checks.items():
        shown = _numbers(rows[quantity][3])
        assert shown[:len(values)] == pytest.approx(values, rel=5e-3), quantity
    # the verdicts follow from the numbers
    bound_row = rows[f"proposed: max |theta - theta_d|, {half}"]
    holds = metrics["paper"]["max_abs_error_last_half_rad"] < 0.01
    assert bound_row[2] == "< 0.01 rad" and bound_row[3].endswith("(holds)" if holds else "(does not hold)")
    a, b = (metrics[s]["max_abs_alpha_tip_last_half_rad"] for s in ("paper", "baseline"))
    assert ("proposed smaller" if a < b else "baseline smaller") in rows[
        "max |alpha(s)|, last half: proposed vs baseline"][3]


@pytest.mark.slow
def test_report_effectiveness_and_estimates_come_from_the_signals(reproduced):
    rows = _cells((reproduced / "report.md").read_text())
    signals = read_csv(str(reproduced / "paper" / "signals.csv"))
    t = signals["time"]
    ratios = []
    for channel in CHANNEL_NAMES:
        v, tau = signals[f"actuator.{channel}_ideal"], signals[f"actuator.{channel}"]
        moving = (t >= 1.0) & (np.abs(v) > 1e-9)
        ratios.append(float(np.mean(tau[moving] / v[moving])))
    assert ratios == pytest.approx([0.2, 0.5, 0.3], rel=1e-9)   # the paper's faults
    row = next(r for q, r in rows.items() if q.startswith("proposed: tau_i / v_i"))
    assert _numbers(row[3]) == pytest.approx(ratios, rel=5e-3)
    row = next(r for q, r in rows.items() if q.startswith("proposed: qhat_i at t ="))
    final = [signals[f"controller.qhat[{i}]"][-1] for i in (1, 2, 3)]
    assert _numbers(row[3]) == pytest.approx(final, rel=5e-3)


@pytest.mark.slow
def test_run_writes_its_figures_in_the_asked_format_and_a_png_rerun_clears_them(fmu_dir, tmp_path):
    report = simulate_system("paper", fmu_dir=fmu_dir, stop_time=0.2, out_dir=tmp_path,
                             figure_format="pdf")
    pdfs = sorted(p.name for p in tmp_path.glob("*.pdf"))
    assert pdfs == sorted(f"{FIGURE_NAMES[key]}.pdf" for key in ARM_FIGURES)
    assert all((tmp_path / name).read_bytes()[:4] == b"%PDF" for name in pdfs)
    assert not list(tmp_path.glob("*.png"))
    assert {p.name for p in report.files} >= set(pdfs)
    simulate_system("paper", fmu_dir=fmu_dir, stop_time=0.2, out_dir=tmp_path)
    assert not list(tmp_path.glob("*.pdf"))                  # a run's folder: this run's files
    assert len(list(tmp_path.glob("*.png"))) == len(ARM_FIGURES)


def test_sweep_axes_are_labelled_from_the_model_descriptions(fmu_dir, tmp_path):
    from orchestration.figures import sweep_labels, write_sweep_figures
    from orchestration.sweep import parse_spec

    spec = parse_spec({"system": "paper", "stop_time": 0.1,
                       "parameters": {"actuator.tip_force_effectiveness": [0.2, 1.0],
                                      "controller.k1": [40.0, 55.0]}}, base_dir=tmp_path)
    labels = sweep_labels(spec, fmu_dir)
    for name, fmu in (("actuator.tip_force_effectiveness", "FaultyActuator.fmu"),
                      ("controller.k1", "AdaptiveFTC.fmu")):
        variable = next(v for v in read_model_description(str(fmu_dir / fmu)).modelVariables
                        if v.name == name.split(".", 1)[1])
        assert " ".join(labels[name].split()).startswith(" ".join(variable.description.split()))
        assert f"[{variable.unit}]" in labels[name] and labels[name].endswith(f"({name})")
    assert sweep_labels(spec, tmp_path / "no-fmus") == {}     # not built: names, no error
    table = tmp_path / "results.csv"
    table.write_text("point_id,index,system,actuator.tip_force_effectiveness,controller.k1,"
                     "status,error,error_block,error_time_s,max_abs_error_last_half_rad\n"
                     + "".join(f"p{i},{i},paper,{a},{k},ok,,,,{0.001 * (i + 1)}\n"
                               for i, (a, k) in enumerate([(0.2, 40), (0.2, 55), (1.0, 40), (1.0, 55)])))
    paths = write_sweep_figures(spec, table, tmp_path, fmu_dir=fmu_dir, figure_format="svg")
    assert [p.name for p in paths] == ["max_abs_error_last_half_rad.svg"]
    text = paths[0].read_text()
    assert text.startswith("<?xml") and "remaining effectiveness" in text


def test_an_unknown_figure_format_is_refused_before_the_run(fmu_dir, tmp_path):
    with pytest.raises(ValueError, match=r"'jpeg'.*png, pdf, svg"):
        simulate_system("paper", fmu_dir=fmu_dir, stop_time=0.1, out_dir=tmp_path,
                        figure_format="jpeg")
    assert not (tmp_path / "signals.csv").exists()


@pytest.mark.parametrize("stop_time", ["nan", "0", "-1", "inf"])
def test_reproduce_refuses_a_stop_time_that_is_no_finite_time_before_running(fmu_dir, tmp_path,
                                                                           capsys, stop_time):
    out = tmp_path / "out"
    code = main(["reproduce", "--stop-time", stop_time, "--out", str(out), "--fmu-dir",
                 str(fmu_dir), "--quiet"])
    err = capsys.readouterr().err
    assert code == 2 and "--stop-time" in err and "must be a finite time > 0 s" in err, err
    assert "Traceback" not in err and not out.exists()

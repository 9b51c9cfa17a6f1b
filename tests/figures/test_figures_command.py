"""``timoshenko-cosim figures FOLDER... [--compare]``: figures redrawn from the folders that
runs, comparisons and sweeps wrote are the figures those wrote (same files, same plotted data),
and a folder it cannot draw from is bad input (exit 2, one line, no traceback)."""

from __future__ import annotations

import math

import numpy as np
import pytest

import orchestration.figures as figures
import orchestration.sweep.figures as sweep_figures_module
from orchestration import compare_systems, simulate_system
from orchestration.cli.main import main
from orchestration.sweep import parse_spec, run_sweep

THETA_D = 1.0  # not the default pi/3: the redraw must read it from the recorded system


def _figure_data(figure) -> dict:
    """What a figure shows, as data: per axes its labels, limits, every line's x and y and
    every collection's colour array (the 3-D surfaces), and the figure's title."""
    axes = []
    for ax in figure.axes:
        limits = [ax.get_xlim(), ax.get_ylim()] + ([ax.get_zlim()] if hasattr(ax, "get_zlim")
                                                   else [])
        axes.append({"title": ax.get_title(), "xlabel": ax.get_xlabel(),
                     "ylabel": ax.get_ylabel(), "limits": np.asarray(limits),
                     "lines": [(np.asarray(line.get_xdata(), float),
                                np.asarray(line.get_ydata(), float)) for line in ax.get_lines()],
                     "legend": [text.get_text() for text in
                                (ax.get_legend().get_texts() if ax.get_legend() else [])],
                     "arrays": [np.asarray(c.get_array(), float) for c in ax.collections
                                if c.get_array() is not None]})
    return {"title": figure._suptitle.get_text() if figure._suptitle else None, "axes": axes}


def _assert_same(a, b, where: str = "") -> None:
    if isinstance(a, dict):
        assert a.keys() == b.keys(), where
        for key in a:
            _assert_same(a[key], b[key], f"{where}.{key}")
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b)):
            _assert_same(x, y, f"{where}[{i}]")
    elif isinstance(a, float) and math.isnan(a):
        assert isinstance(b, float) and math.isnan(b), where
    elif isinstance(a, np.ndarray):
        assert np.array_equal(a, b, equal_nan=True), where
    else:
        assert a == b, where


def _capture(monkeypatch, owner, name: str) -> list:
    """Record the arguments of every call of ``owner.name`` (which still runs)."""
    calls, original = [], getattr(owner, name)

    def recording(*args, **kwargs):
        calls.append((args, kwargs))
        return original(*args, **kwargs)

    monkeypatch.setattr(owner, name, recording)
    return calls


@pytest.mark.slow
def test_a_runs_figures_redrawn_from_its_folder_are_the_runs_own(fmu_dir, tmp_path, monkeypatch):
    calls = _capture(monkeypatch, figures, "result_figures")  # what the run draws with
    run = tmp_path / "run"
    report = simulate_system("paper", fmu_dir=fmu_dir, stop_time=0.3, out_dir=run,
                             set={"controller.theta_d": THETA_D})
    (result, _), drawn = calls[0]
    originals = figures.result_run_figures(result, drawn["title_prefix"], drawn["parameters"])
    written = sorted(p.name for p in run.glob("*.png"))
    assert len(written) == 6 and drawn["title_prefix"] == report.label.text

    assert main(["figures", str(run), "--out", str(tmp_path / "again")]) == 0
    assert sorted(p.name for p in (tmp_path / "again").glob("*.png")) == written
    recorded = figures.read_run(run)
    assert recorded.system == "paper (--set controller.theta_d=1.0 --stop-time 0.3)"
    redrawn = figures.result_run_figures(recorded)
    assert list(redrawn) == list(originals)
    for key in originals:
        _assert_same(_figure_data(originals[key]()), _figure_data(redrawn[key]()), key)
    angle = _figure_data(redrawn["theta"]())
    assert any(np.all(y == THETA_D) for _, y in angle["axes"][0]["lines"])  # theta_d drawn


@pytest.mark.slow
def test_redrawing_into_the_run_folder_keeps_the_folder_the_runs(fmu_dir, tmp_path):
    run = tmp_path / "run"
    simulate_system("paper", fmu_dir=fmu_dir, stop_time=0.1, out_dir=run, figures=False)
    assert main(["figures", str(run), "--figure-format", "svg"]) == 0
    assert len(list(run.glob("*.svg"))) == 6
    simulate_system("paper", fmu_dir=fmu_dir, stop_time=0.1, out_dir=run, figures=False)
    assert not list(run.glob("*.svg"))  # recorded as the run's files: the next run clears them


@pytest.mark.slow
def test_compare_redraws_the_comparison_of_two_run_folders(fmu_dir, tmp_path, monkeypatch):
    calls = _capture(monkeypatch, figures, "comparison_figure")
    out = tmp_path / "compare"
    compare_systems(out, fmu_dir=fmu_dir, stop_time=0.3, set=["controller.theta_d=1.0"])
    (runs, path), options = calls.pop()
    assert path == out / "comparison.png"
    made = (out / "comparison.png").stat().st_mtime_ns

    assert main(["figures", "--compare", str(out / "proposed"), str(out / "baseline")]) == 0
    (again, again_path), again_options = calls.pop()
    assert again_path == out / "comparison.png"           # the runs' common parent folder
    assert (out / "comparison.png").stat().st_mtime_ns >= made
    assert list(again) == list(runs) == ["proposed", "baseline"]
    for label in runs:
        assert runs[label].dtype.names == again[label].dtype.names
        for column in runs[label].dtype.names:
            assert np.array_equal(runs[label][column], again[label][column]), (label, column)
    assert again_options == options and options["theta_d"] == THETA_D

    assert main(["figures", "--compare", f"a={out / 'proposed'}", f"b={out / 'baseline'}",
                 "--out", str(tmp_path / "c.pdf")]) == 0
    (labelled, _), _ = calls.pop()
    assert list(labelled) == ["a", "b"] and (tmp_path / "c.pdf").read_bytes()[:4] == b"%PDF"


@pytest.mark.slow
def test_a_sweep_folder_redraws_its_sweep_figures(fmu_dir, tmp_path, monkeypatch):
    calls = _capture(monkeypatch, sweep_figures_module, "sweep_figure")
    spec_dir = tmp_path / "spec"
    spec_dir.mkdir()
    (spec_dir / "s.toml").write_text(
        'system = "paper"\nstop_time = 0.2\n[figure]\nmetric = ["rms_error_rad", '
        '"max_abs_error_rad"]\n[parameters]\n"actuator.tip_force_effectiveness" = [0.3, 1.0]\n')
    out = tmp_path / "sweep"
    report = run_sweep(spec_dir / "s.toml", out, fmu_dir=fmu_dir, workers=1, progress=False)
    assert [p.name for p in report.figures] == ["rms_error_rad.png", "max_abs_error_rad.png"]
    first = calls[:]
    calls.clear()
    assert main(["figures", str(out), "--out", str(tmp_path / "again"),
                 "--fmu-dir", str(fmu_dir)]) == 0
    assert sorted(p.name for p in (tmp_path / "again").glob("*.png")) == sorted(
        p.name for p in report.figures)
    assert len(calls) == len(first) == 2
    for (args, kwargs), (again_args, again_kwargs) in zip(first, calls):
        _assert_same(list(args), list(again_args))
        assert kwargs == again_kwargs and kwargs["labels"]  # labelled from the FMUs too
    # sweep --figures-only draws the same
    calls.clear()
    assert main(["sweep", str(spec_dir / "s.toml"), "--out", str(out), "--figures-only",
                 "--fmu-dir", str(fmu_dir)]) == 0
    for (args, kwargs), (again_args, again_kwargs) in zip(first, calls):
        _assert_same(list(args), list(again_args))
        assert kwargs == again_kwargs


def test_parse_of_a_sweep_folder_takes_paths_relative_to_the_spec(fmu_dir, tmp_path):
    """spec.toml in the sweep folder is read with the SPEC's own folder (sweep.json)."""
    from orchestration.api import ensure_fmus
    from orchestration.system.ssp import write_ssd
    from orchestration.system.builtin import builtin_system

    spec_dir = tmp_path / "spec"
    write_ssd(builtin_system("paper", ensure_fmus(fmu_dir), 0.2), spec_dir / "mine.ssd")
    (spec_dir / "s.toml").write_text(
        'system = "mine.ssd"\nallow_external_fmus = true\nstop_time = 0.2\n[parameters]\n'
        '"actuator.tip_force_effectiveness" = [0.3, 1.0]\n')
    out = tmp_path / "elsewhere" / "sweep"
    run_sweep(spec_dir / "s.toml", out, fmu_dir=fmu_dir, workers=1, progress=False,
              figures=False)
    spec = figures.read_sweep_spec(out)
    assert spec.base_dir == spec_dir.resolve() and spec.systems == ["mine.ssd"]
    assert figures.sweep_labels(spec, fmu_dir)  # the system file found: labelled axes
    assert main(["figures", str(out)]) == 0
    assert (out / "max_abs_error_last_half_rad.png").is_file()


@pytest.mark.parametrize("setup, argv, message", [
    (None, ["{tmp}/missing"], "missing: no such folder"),
    ("file", ["{tmp}/a_file"], "a_file: a file, not a folder"),
    ("empty", ["{tmp}/empty"], "neither a run folder (signals.csv) nor a sweep folder"),
    ("table", ["{tmp}/table"], "a sweep folder without its spec.toml"),
    ("empty", ["--compare", "{tmp}/empty", "{tmp}/empty"], "two or more run folders"),
    ("empty", ["--compare", "{tmp}/missing", "{tmp}/empty"], "missing: no such folder"),
    ("empty", ["{tmp}/missing", "{tmp}/empty"], "missing: no such folder"),
])
def test_a_folder_it_cannot_draw_from_is_bad_input(tmp_path, capsys, setup, argv, message):
    (tmp_path / "a_file").write_text("x")
    (tmp_path / "empty").mkdir()
    (tmp_path / "table").mkdir()
    (tmp_path / "table" / "results.csv").write_text("point_id\n")
    argv = [part.format(tmp=tmp_path) for part in argv]
    assert main(["figures", *argv]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a_file", "empty", "table"]
    assert not list((tmp_path / "empty").iterdir())  # nothing drawn, no lock left


def test_compare_refuses_a_sweep_folder(fmu_dir, tmp_path, capsys):
    run = tmp_path / "run"
    simulate_system("paper", fmu_dir=fmu_dir, stop_time=0.1, out_dir=run, figures=False)
    sweep = tmp_path / "sweep"
    sweep.mkdir()
    for name in ("results.csv", "spec.toml"):
        (sweep / name).write_text("")
    assert main(["figures", "--compare", str(run), str(sweep)]) == 2
    err = capsys.readouterr().err
    assert "a sweep folder, not a run folder" in err and "Traceback" not in err


def test_without_a_recorded_system_the_figures_defaults_apply(tmp_path):
    from fmpy.util import write_csv

    time = np.linspace(0.0, 1.0, 11)
    signals = np.zeros(11, dtype=[("time", float), ("plant.theta", float)])
    signals["time"], signals["plant.theta"] = time, math.pi / 3 + 0.1 * np.exp(-time)
    (tmp_path / "old").mkdir()
    write_csv(str(tmp_path / "old" / "signals.csv"), signals)
    run = figures.read_run(tmp_path / "old")
    assert run.system == "old" and run.parameters == {} and run.profiles is None
    assert main(["figures", str(tmp_path / "old")]) == 0
    assert sorted(p.name for p in (tmp_path / "old").glob("*.png")) == ["theta.png"]

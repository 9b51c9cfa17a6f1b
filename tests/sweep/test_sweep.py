"""Sweeps (orchestration/sweep/): SPEC parsing, points, ids, and sweeps through the FMUs.

The sweep tests run short closed loops (0.6 s) on tiny grids; the failure time is moved to
0.1 s so that the effectiveness values matter within the run.
"""

from __future__ import annotations

import csv
import math
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from orchestration.figures import sweep_figure
from orchestration.sweep import (TIMING_COLUMNS, ResultsTable, SweepSpecError, generate_points,
                                 make_tasks, parse_spec, read_table, run_sweep)

ROOT = Path(__file__).resolve().parents[2]

GRID_SPEC = """
system = "paper"
stop_time = 0.6
[set]
"actuator.tip_force_failure_time" = 0.1
"actuator.hub_torque_failure_time" = 0.1
[parameters]
"actuator.tip_force_effectiveness" = [0.2, 1.0]
"actuator.hub_torque_effectiveness" = [0.3, 1.0]
"""


def _table(path: Path) -> list[dict]:
    """The table as strings, without the machine-dependent timing columns."""
    with open(path, newline="") as handle:
        return [{k: v for k, v in row.items() if k not in TIMING_COLUMNS}
                for row in csv.DictReader(handle)]


def _write(tmp_path: Path, text: str, name: str = "spec.toml") -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


# ------------------------------------------------------------------------- SPEC and points

def test_grid_points_and_order(tmp_path):
    spec = parse_spec(_write(tmp_path, GRID_SPEC))
    points = generate_points(spec)
    assert points == [
        {"actuator.tip_force_effectiveness": 0.2, "actuator.hub_torque_effectiveness": 0.3},
        {"actuator.tip_force_effectiveness": 0.2, "actuator.hub_torque_effectiveness": 1.0},
        {"actuator.tip_force_effectiveness": 1.0, "actuator.hub_torque_effectiveness": 0.3},
        {"actuator.tip_force_effectiveness": 1.0, "actuator.hub_torque_effectiveness": 1.0}]
    assert spec.fixed == {"actuator.tip_force_failure_time": 0.1,
                          "actuator.hub_torque_failure_time": 0.1}


def test_ranges_dotted_keys_and_subtables(tmp_path):
    spec = parse_spec(_write(tmp_path, """
systems = ["paper", "baseline"]
[parameters]
controller.k1 = { low = 10, high = 1000, num = 3, scale = "log" }
[parameters.plant]
EI = { low = 5, high = 15, num = 3 }
"""))
    assert spec.parameter_names == ["controller.k1", "plant.EI"]
    points = generate_points(spec)
    assert len(points) == 9
    assert [p["controller.k1"] for p in points[::3]] == pytest.approx([10, 100, 1000])
    assert [p["plant.EI"] for p in points[:3]] == [5.0, 10.0, 15.0]
    assert len(make_tasks(spec, tmp_path)) == 18  # every point for both systems


def test_latin_hypercube_is_seeded_and_stratified(tmp_path):
    text = """
method = "latin-hypercube"
size = 20
seed = 7
[parameters]
"actuator.tip_force_effectiveness" = { low = 0.0, high = 1.0 }
"controller.k1" = { low = 10, high = 100, scale = "log" }
"controller.k" = [10, 20, 30, 40]
"""
    spec = parse_spec(_write(tmp_path, text))
    points = generate_points(spec)
    assert points == generate_points(parse_spec(_write(tmp_path, text, "again.toml")))
    eff = np.array([p["actuator.tip_force_effectiveness"] for p in points])
    # one sample in each of the 20 strata of [0, 1)
    assert sorted(np.floor(eff * 20).astype(int)) == list(range(20))
    k1 = np.array([p["controller.k1"] for p in points])
    assert np.all((k1 >= 10) & (k1 <= 100))
    assert {p["controller.k"] for p in points} == {10, 20, 30, 40}
    other = parse_spec(_write(tmp_path, text.replace("seed = 7", "seed = 8"), "other.toml"))
    assert generate_points(other) != points
    random = parse_spec(_write(tmp_path, text.replace("latin-hypercube", "random"), "r.toml"))
    assert len(generate_points(random)) == 20


def test_point_ids_are_stable_and_depend_on_the_settings(tmp_path):
    ids = [t.point_id for t in make_tasks(parse_spec(_write(tmp_path, GRID_SPEC)), tmp_path)]
    assert len(set(ids)) == 4
    assert ids == [t.point_id for t in
                   make_tasks(parse_spec(_write(tmp_path, GRID_SPEC, "b.toml")), tmp_path / "x")]
    longer = GRID_SPEC.replace("stop_time = 0.6", "stop_time = 0.7")
    assert not set(ids) & {t.point_id for t in
                           make_tasks(parse_spec(_write(tmp_path, longer, "c.toml")), tmp_path)}
    # extending an axis keeps the ids of the existing points (so they are not run again)
    wider = GRID_SPEC.replace("[0.3, 1.0]", "[0.3, 0.6, 1.0]")
    assert set(ids) < {t.point_id for t in
                       make_tasks(parse_spec(_write(tmp_path, wider, "d.toml")), tmp_path)}


def _format_point_id(identity: dict) -> str:
    """A point's id as the results table defines it: the first 16 hex digits of the SHA-256
    of the identity as compact JSON with sorted keys."""
    import hashlib
    import json

    text = json.dumps(identity, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def test_a_table_of_the_formats_point_ids_resumes_without_running(fmu_dir, tmp_path):
    """A table written with ids computed here from the format (as the code before the sweep
    package wrote them) counts as done: a rerun runs nothing and keeps the rows."""
    spec = parse_spec(_write(tmp_path, GRID_SPEC))
    fixed = {"actuator.tip_force_failure_time": 0.1, "actuator.hub_torque_failure_time": 0.1}
    names = ["actuator.tip_force_effectiveness", "actuator.hub_torque_effectiveness"]
    points = [dict(zip(names, values)) for values in ([0.2, 0.3], [0.2, 1.0], [1.0, 0.3],
                                                       [1.0, 1.0])]
    ids = [_format_point_id({"system": "paper", "stop_time": 0.6, "step": 0.001,
                             "output_interval": 0.01, "ordering": "gauss-seidel", "set": fixed,
                             "point": point}) for point in points]
    assert [t.point_id for t in make_tasks(spec, fmu_dir)] == ids
    out = tmp_path / "out"
    out.mkdir()
    lines = ["point_id,index,system," + ",".join(names) + ",status,error,error_block,"
             "error_time_s,rms_error_rad"]
    lines += [f"{pid},{i},paper,{p[names[0]]!r},{p[names[1]]!r},ok,,,,0.5"
              for i, (pid, p) in enumerate(zip(ids, points))]
    (out / "results.csv").write_text("\n".join(lines) + "\n")
    report = run_sweep(spec, out, fmu_dir=fmu_dir, workers=1, progress=False, figures=False)
    assert (report.total, report.skipped, report.ok, report.failed) == (4, 4, 0, 0)
    assert [row["rms_error_rad"] for row in read_table(out / "results.csv")] == [0.5] * 4


def test_a_task_is_frozen_and_pickles(fmu_dir, tmp_path):
    import dataclasses
    import pickle

    (task, *_) = make_tasks(parse_spec(_write(tmp_path, GRID_SPEC)), fmu_dir)
    assert pickle.loads(pickle.dumps(task)) == task
    with pytest.raises(dataclasses.FrozenInstanceError):
        task.stop_time = 1.0
    assert {f.name for f in dataclasses.fields(task)} == {
        "point_id", "index", "system", "reference", "values", "fixed", "fmu_dir", "replace",
        "map", "reading", "options"}


@pytest.mark.parametrize("text, message", [
    ("[parameters]\n", "nothing to vary"),
    ('[parameters]\nk1 = [1, 2]\n', "COMPONENT.PARAMETER"),
    ('[parameters]\n"controller.k1" = { low = 1, high = 2 }\n', "num"),
    ('method = "random"\nsize = 4\n[parameters]\n"controller.k1" = { low = 1, high = 2 }\n',
     "seed"),
    ('method = "sobol"\n[parameters]\n"controller.k1" = [1]\n', "method"),
    ('stop_tme = 1\n[parameters]\n"controller.k1" = [1]\n', "unknown"),
    ('[parameters]\n"controller.k1" = { low = 2, high = 1, num = 2 }\n', "exceed"),
    ('[set]\n"controller.k1" = 3\n[parameters]\n"controller.k1" = [1]\n', "both"),
    ('system = "nowhere.ssd"\n[parameters]\n"controller.k1" = [1]\n', "neither"),
])
def test_bad_specs_are_reported(tmp_path, text, message):
    with pytest.raises(SweepSpecError, match=message):
        make_tasks(parse_spec(_write(tmp_path, text)), tmp_path)


def test_cli_has_the_sweep_subcommand(tmp_path, capsys, fmu_dir):
    from orchestration.cli.main import main, make_parser

    args = make_parser().parse_args(["sweep", "s.toml", "--workers", "3",
                                     "--scheduler", "tcp://h:8786"])
    assert (args.workers, args.scheduler, args.spec) == (3, "tcp://h:8786", Path("s.toml"))
    spec = _write(tmp_path, GRID_SPEC)
    assert main(["sweep", str(spec), "--out", str(tmp_path / "o"), "--dry-run",
                 "--fmu-dir", str(fmu_dir)]) == 0
    assert "4 run(s), 0 done" in capsys.readouterr().out
    assert main(["sweep", str(tmp_path / "missing.toml")]) == 2


def test_sweep_figures_from_rows(tmp_path):
    rows = []
    for system, scale in (("paper", 1.0), ("baseline", 3.0)):
        for i, a in enumerate((0.1, 0.5, 1.0)):
            for j, b in enumerate((0.2, 1.0)):
                failed = system == "baseline" and i == 0 and j == 0
                rows.append({"system": system, "status": "failed" if failed else "ok",
                             "a.x": a, "a.y": b, "m": None if failed else scale * (1 + a * b)})
    heat = sweep_figure(rows, "m", "a.x", "a.y", ["paper", "baseline"])
    assert len(heat.axes) == 3  # two panels and the colour bar
    heat.savefig(tmp_path / "heat.png")
    line = sweep_figure([r for r in rows if r["a.y"] == 0.2], "m", "a.x")
    line.savefig(tmp_path / "line.png")
    scattered = [dict(r, **{"a.x": r["a.x"] + 0.01 * k}) for k, r in enumerate(rows)]
    sweep_figure(scattered, "m", "a.x", "a.y").savefig(tmp_path / "scatter.png")
    assert all((tmp_path / f).stat().st_size > 0 for f in ("heat.png", "line.png", "scatter.png"))


def test_only_complete_rows_count_as_done(tmp_path):
    path = tmp_path / "results.csv"
    path.write_text(
        "point_id,index,system,a.x,status,error,error_block,error_time_s,m1,m2\n"
        "p1,0,paper,1.0,ok,,,,0.5,0.25\n"
        "p2,1,paper,2.0,ok\n"                                # torn after its status
        "p3,2,paper,3.0,failed,SimulationError: x,plant,0.1,,\n"
        "p4,3,paper,4.0,ok,,,,,\n"                           # ok, but no metric at all
        "p5,4,paper,5.0,ok,,,,0.5,0.2x\n"                    # a metric that is no number
        "p6,5,free,6.0,ok,,,,0.5,\n"                         # a metric its system lacks
        "p7,6,paper,7.0,ok,,,,0.5,0.2")                       # no newline: cut short
    text = path.read_text()
    assert ResultsTable(path, [], repair=False).done() == {"p1", "p3", "p6"}
    assert path.read_text() == text  # a reader (--dry-run) leaves the file alone
    table = ResultsTable(path, ["point_id", "index", "system", "a.x", "status", "error",
                                "error_block", "error_time_s"])
    assert table.done() == {"p1", "p3", "p6"}
    assert [r["point_id"] for r in read_table(path)] == ["p1", "p3", "p6"]  # the rest dropped
    table.append({"point_id": "p2", "index": 1, "system": "paper", "a.x": 2.0, "status": "ok",
                  "error": None, "error_block": None, "error_time_s": None, "m1": 0.125,
                  "m2": 0.5})
    again = ResultsTable(path, [])
    assert again.done() == {"p1", "p2", "p3", "p6"}
    assert read_table(path)[-1]["m1"] == 0.125 and path.read_text().endswith("0.125,0.5\n")


# ---------------------------------------------------------------- sweeps through the FMUs

@pytest.fixture(scope="module")
def grid_sweep(fmu_dir, tmp_path_factory):
    """The 2x2 grid, run once with the local default (two worker processes)."""
    folder = tmp_path_factory.mktemp("grid")
    spec = _write(folder, GRID_SPEC)
    report = run_sweep(spec, folder / "out", fmu_dir=fmu_dir, workers=2, progress=False)
    return spec, report


def test_grid_matches_single_runs(grid_sweep, fmu_dir):
    from orchestration.api import simulate_system

    spec, report = grid_sweep
    assert report.complete and (report.ok, report.failed, report.total) == (4, 0, 4)
    rows = read_table(report.table)
    assert [r["index"] for r in rows] == [0, 1, 2, 3]
    assert report.figures and report.figures[0].is_file()
    for row in rows:
        values = {"actuator.tip_force_effectiveness": row["actuator.tip_force_effectiveness"],
                  "actuator.hub_torque_effectiveness": row["actuator.hub_torque_effectiveness"]}
        single = simulate_system("paper", fmu_dir=fmu_dir, stop_time=0.6, step=1e-3,
                                 output_interval=0.01, figures=False,
                                 set={"actuator.tip_force_failure_time": 0.1,
                                      "actuator.hub_torque_failure_time": 0.1, **values})
        for key, value in single.metrics.items():
            if key not in TIMING_COLUMNS:
                assert row[key] == pytest.approx(value, rel=1e-12, abs=1e-15), key
    # the effectiveness values do matter within the run
    errors = [r["max_abs_error_last_half_rad"] for r in rows]
    assert len(set(errors)) > 1


@pytest.mark.slow
def test_interrupted_sweep_resumes_with_only_the_missing_points(grid_sweep, fmu_dir, tmp_path):
    spec, full = grid_sweep
    out = tmp_path / "out"
    first = run_sweep(spec, out, fmu_dir=fmu_dir, workers=2, max_runs=2, progress=False)
    assert first.interrupted and first.ok == 2 and not first.figures
    assert len(_table(out / "results.csv")) == 2
    second = run_sweep(spec, out, fmu_dir=fmu_dir, workers=2, progress=False)
    assert (second.skipped, second.ok, second.failed) == (2, 2, 0) and second.complete
    assert _table(out / "results.csv") == _table(full.table)
    # nothing left to do: a third run skips everything
    third = run_sweep(spec, out, fmu_dir=fmu_dir, progress=False, figures=False)
    assert (third.skipped, third.ok, third.failed) == (4, 0, 0)
    assert _table(out / "results.csv") == _table(full.table)


def test_a_row_cut_short_by_a_kill_is_run_again(grid_sweep, fmu_dir, tmp_path):
    spec, full = grid_sweep
    out = tmp_path / "out"
    out.mkdir()
    text = Path(full.table).read_text()
    lines = text.splitlines(keepends=True)
    (out / "results.csv").write_text("".join(lines[:3]) + lines[3][:40])  # header, 2 rows, part
    report = run_sweep(spec, out, fmu_dir=fmu_dir, workers=2, progress=False, figures=False)
    assert (report.skipped, report.ok) == (2, 2)
    assert _table(out / "results.csv") == _table(full.table)


def test_a_row_torn_after_its_status_is_run_again(grid_sweep, fmu_dir, tmp_path):
    spec, full = grid_sweep
    out = tmp_path / "out"
    out.mkdir()
    lines = Path(full.table).read_text().splitlines(keepends=True)
    torn = lines[2][: lines[2].index(",ok,") + len(",ok")] + "\n"  # the second row, no metrics
    (out / "results.csv").write_text("".join([*lines[:2], torn, *lines[3:]]))
    report = run_sweep(spec, out, fmu_dir=fmu_dir, workers=1, progress=False, figures=False)
    assert (report.skipped, report.ok) == (3, 1)
    assert _table(out / "results.csv") == _table(full.table)


def test_ctrl_c_then_rerun_completes_the_table(grid_sweep, fmu_dir, tmp_path):
    """A real interruption: SIGINT to the command line while it runs, then the same command."""
    spec, full = grid_sweep
    out = tmp_path / "out"
    command = [sys.executable, "-m", "orchestration.cli", "sweep", str(spec), "--out", str(out),
               "--fmu-dir", str(fmu_dir), "--workers", "1", "--quiet", "--no-figures"]
    process = subprocess.Popen(command, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    table = out / "results.csv"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and process.poll() is None:
        if table.is_file() and len(table.read_text().splitlines()) >= 2:  # header + one row
            break
        time.sleep(0.02)
    process.send_signal(signal.SIGINT)
    _, stderr = process.communicate(timeout=60)
    if process.returncode == 0:
        pytest.skip("the sweep finished before the interruption")
    assert process.returncode == 130, stderr.decode()
    done = len(_table(table))
    assert 1 <= done < 4
    rerun = subprocess.run([a for a in command if a != "--quiet"], cwd=ROOT,  # its summary
                           capture_output=True, text=True, timeout=300)
    assert rerun.returncode == 0, rerun.stderr
    assert f"{4 - done} ok, 0 failed, 0 diverged, {done} already done" in rerun.stdout
    assert _table(table) == _table(full.table)


@pytest.mark.slow
def test_diverging_and_invalid_points_are_failed_rows(fmu_dir, tmp_path):
    spec = _write(tmp_path, """
systems = ["paper", "baseline"]
stop_time = 0.5
[parameters]
"controller.k1" = [55, 400]
""")
    report = run_sweep(spec, tmp_path / "out", fmu_dir=fmu_dir, workers=2, progress=False)
    assert report.complete and (report.ok, report.failed, report.diverged) == (2, 0, 2)
    rows = {(r["system"], r["controller.k1"]): r for r in read_table(report.table)}
    for system in ("paper", "baseline"):
        good, bad = rows[(system, 55)], rows[(system, 400)]
        assert good["status"] == "ok" and good["error"] is None
        assert math.isfinite(good["max_abs_error_last_half_rad"])
        assert bad["status"] == "diverged"
        assert "SimulationDiverged" in bad["error"] and bad["error_block"]
        assert 0 < bad["error_time_s"] <= 0.5
        assert bad["max_abs_error_last_half_rad"] is None
    # a value the block refuses at initialization (a right crossing below the left one is
    # inside every declared range, but the backlash needs A_r > A_l): that point's rows fail,
    # naming it
    spec = _write(tmp_path, """
systems = ["paper", "baseline"]
stop_time = 0.2
[parameters]
"actuator.tip_force_right_crossing" = [0.5, -0.5]
""", "payload.toml")
    report = run_sweep(spec, tmp_path / "payload", fmu_dir=fmu_dir, workers=2, progress=False)
    rows = {(r["system"], r["actuator.tip_force_right_crossing"]): r
            for r in read_table(report.table)}
    for system in ("paper", "baseline"):
        assert rows[(system, 0.5)]["status"] == "ok"
        refused = rows[(system, -0.5)]
        assert refused["status"] == "failed" and refused["error_block"] == "actuator"
        assert "tip_force_right_crossing = -0.5 must be greater than" in refused["error"]
    # failed points count as done; --retry-failed runs them again
    again = run_sweep(spec, tmp_path / "payload", fmu_dir=fmu_dir, progress=False, figures=False)
    assert (again.ok, again.failed, again.skipped) == (0, 0, 4)
    retry = run_sweep(spec, tmp_path / "payload", fmu_dir=fmu_dir, workers=1, progress=False,
                      retry_failed=True, figures=False)
    assert (retry.ok, retry.failed, retry.skipped) == (0, 2, 2)
    assert len(read_table(report.table)) == 4


@pytest.mark.parametrize("text, message", [
    # a parameter only one of the systems has: every point of the other would fail
    ('systems = ["paper", "baseline"]\n[parameters]\n"controller.varrho[1]" = [0.5]\n',
     "system 'paper': [parameters] controller.varrho[1]: AdaptiveFTC has no variable "
     "'varrho[1]'; did you mean 'varphi[1]'"),
    ('[parameters]\n"actuator.tip_force_efectiveness" = [0.5]\n',
     "did you mean 'tip_force_effectiveness'"),
    ('[parameters]\n"ghost.M" = [1.0]\n', "no component 'ghost'; components: actuator, "
                                          "controller, plant"),
    # the ends of a sampled range against the declared max 1
    ('method = "random"\nsize = 2\nseed = 1\n[parameters]\n'
     '"actuator.tip_force_effectiveness" = { low = 0.5, high = 1.5 }\n',
     "tip_force_effectiveness = 1.5 is out of range: FaultyActuator declares "
     "0 < tip_force_effectiveness <= 1"),
    ('[set]\n"plant.n_cells" = 1\n[parameters]\n"plant.M" = [1.0]\n',
     "[set] plant.n_cells = 1 is out of range"),
    ('[parameters]\n"plant.n_cells" = [40, 40.5]\n', "n_cells = 40.5: not a valid Integer"),
    ('step = 0.0007\nstop_time = 0.05\n[parameters]\n"plant.M" = [1.0]\n',
     "must be a positive integer multiple of the communication step 0.0007 s"),
    ('stop_time = 0.05\noutput_interval = 0.0015\n[parameters]\n"plant.M" = [1.0]\n',
     "output_interval = 0.0015 s must be a positive integer multiple"),
    ('[parameters]\n"plant.M" = [1.0]\n[figure]\nmetric = "rms_eror"\n',
     "unknown metric 'rms_eror'; did you mean 'rms_error_rad'"),
    # the free arm has no controller: no command metrics
    ('system = "free"\n[parameters]\n"plant.M" = [1.0]\n[figure]\n'
     'metric = "peak_abs_hub_torque_command"\n', "unknown metric 'peak_abs_hub_torque_command'"),
])
def test_a_spec_is_checked_against_its_systems_before_anything_runs(fmu_dir, tmp_path, text,
                                                                    message):
    spec = _write(tmp_path, text)
    with pytest.raises(SweepSpecError) as refused:
        run_sweep(spec, tmp_path / "out", fmu_dir=fmu_dir, workers=1, progress=False)
    assert message in str(refused.value)
    assert not (tmp_path / "out").exists()  # nothing ran, nothing was written


def test_a_parameter_given_twice_is_an_error(tmp_path):
    for twice in ('"plant.M" = [1.0]\nplant.M = [2.0]\n',
                  '"plant.M" = [1.0]\n[parameters.plant]\nM = [2.0]\n'):
        with pytest.raises(SweepSpecError, match=r'plant.M is given twice, as "plant.M" and as '
                                                 r'plant.M \(a dotted key'):
            parse_spec(_write(tmp_path, "[parameters]\n" + twice))


@pytest.mark.slow
def test_dask_local_cluster_gives_the_same_table(grid_sweep, fmu_dir, tmp_path):
    distributed = pytest.importorskip("distributed")
    spec, full = grid_sweep
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        report = run_sweep(spec, tmp_path / "out", fmu_dir=fmu_dir,
                           scheduler=cluster.scheduler_address, progress=False)
    assert report.complete and (report.ok, report.failed) == (4, 0)
    assert _table(report.table) == _table(full.table)


@pytest.mark.parametrize("workers", [1, 2])
def test_a_sweep_over_an_ssp_leaves_nothing_in_tmpdir(fmu_dir, tmp_path, monkeypatch, workers):
    """The workers close their prepared systems when they end: the .ssp's extraction in
    $TMPDIR goes with them (one extraction per worker once stayed after every sweep)."""
    import tempfile

    from orchestration.system.ssp import write_ssp
    from orchestration.system.builtin import builtin_system

    write_ssp(builtin_system("paper", fmu_dir, 0.05), tmp_path / "paper.ssp")
    spec = _write(tmp_path, 'system = "paper.ssp"\nstop_time = 0.05\n[parameters]\n'
                            '"actuator.tip_force_effectiveness" = [0.2, 0.5, 1.0]\n')
    temporary = tmp_path / "tmp"
    temporary.mkdir()
    monkeypatch.setenv("TMPDIR", str(temporary))  # the workers' (spawned: they inherit it)
    monkeypatch.setattr(tempfile, "tempdir", None)  # and this process's
    report = run_sweep(spec, tmp_path / "out", fmu_dir=fmu_dir, workers=workers,
                       progress=False, figures=False)
    assert report.ok == 3
    assert list(temporary.iterdir()) == []


def test_a_spec_that_sets_only_its_step_runs_on_the_nearest_whole_steps(fmu_dir, tmp_path,
                                                                          capsys):
    """As `run --step`: a SPEC step of 3 ms that divides neither the default 10 s nor the 10 ms
    recording interval runs 3333 steps (9.999 s, nearer than 10.002 s) and records every 3rd
    (9 ms, nearer than 12 ms), with one note; a recording interval the SPEC gives stays an
    error."""
    from orchestration.cli.main import main
    from orchestration.sweep.checks import check_spec

    spec = parse_spec({"system": "paper", "step": 0.003,
                       "parameters": {"actuator.tip_force_effectiveness": [0.5]}})
    (task,) = make_tasks(spec, fmu_dir)
    assert (task.stop_time, task.step, task.output_interval) == (9.999, 0.003, 0.009)
    check_spec(spec, fmu_dir)  # no problem left
    given = parse_spec({"system": "paper", "step": 0.003, "output_interval": 0.01,
                        "parameters": {"actuator.tip_force_effectiveness": [0.5]}})
    with pytest.raises(SweepSpecError, match="output_interval = 0.01 s must be a positive "
                                             "integer multiple of the communication step"):
        check_spec(given, fmu_dir)
    short = tmp_path / "short.toml"
    short.write_text('system = "paper"\nstop_time = 0.03\nstep = 0.003\n'
                     '[parameters]\n"actuator.tip_force_effectiveness" = [0.5]\n')
    assert main(["sweep", str(short), "--fmu-dir", str(fmu_dir), "--out", str(tmp_path / "out"),
                 "--no-figures"]) == 0
    notes = [line for line in capsys.readouterr().err.splitlines() if line.startswith("note:")]
    assert notes == ["note: SPEC step 0.003 s: system 'paper': output interval 0.009 s "
                     "(default 0.01 s), the whole numbers of steps nearest the defaults"]
    (row,) = read_table(tmp_path / "out" / "results.csv")
    assert row["status"] == "ok" and row["simulated_time_s"] == pytest.approx(0.03)

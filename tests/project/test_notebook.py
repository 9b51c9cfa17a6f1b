"""examples/paper.ipynb runs as shipped: executed cell by cell in a Jupyter kernel of this
Python (nbclient), with a short stop time, its printed results checked against the physics
and against the files it wrote by other paths (the sweep's workers, the comparison)."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")
kernelspec = pytest.importorskip("ipykernel.kernelspec")

from orchestration.sweep import read_table  # noqa: E402

pytestmark = pytest.mark.slow  # a kernel and a dozen runs: ~16 s

NOTEBOOK = Path(__file__).resolve().parents[2] / "examples" / "paper.ipynb"
STOP_TIME = 2.0  # [s]: past the failure at 1 s, so every fault acts for a second
LEVELS = [1.0, 0.2, 0.05]  # the notebook's tip-force effectiveness levels
# run-to-run values, not results of the simulation
TIMING_METRICS = {"wall_time_s", "real_time_factor"}
# left in the sweep's folder as by an earlier run of the notebook (another STOP_TIME's rows)
EARLIER = "from_an_earlier_run.txt"


def _printed(notebook, tag: str) -> str:
    """The stdout of the code cell tagged ``tag``."""
    cells = [c for c in notebook.cells if tag in c.get("metadata", {}).get("tags", [])]
    assert len(cells) == 1, f"expected one cell tagged {tag!r}, found {len(cells)}"
    return "".join(o.get("text", "") for o in cells[0].outputs
                   if o.output_type == "stream" and o.name == "stdout")


def test_notebook_is_stored_without_outputs():
    notebook = nbformat.read(NOTEBOOK, as_version=4)
    nbformat.validate(notebook)
    stored = [i for i, c in enumerate(notebook.cells)
              if c.cell_type == "code" and (c.outputs or c.execution_count is not None)]
    assert stored == [], f"cells {stored} of {NOTEBOOK.name} hold outputs: strip them"


@pytest.fixture(scope="module")
def executed(fmu_dir, tmp_path_factory):
    """The notebook executed in a kernel of this interpreter (its kernelspec written into a
    temporary JUPYTER_PATH, so no installed kernel is needed or used), cwd and OUT in tmp."""
    work = tmp_path_factory.mktemp("notebook")
    kernelspec.write_kernel_spec(work / "jupyter" / "kernels" / "python3")
    out = work / "out"
    (out / "sweep").mkdir(parents=True)
    (out / "sweep" / EARLIER).write_text("an earlier run's sweep\n")
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("JUPYTER_PATH", str(work / "jupyter"))
        patch.setenv("TIMOSHENKO_NOTEBOOK_STOP_TIME", str(STOP_TIME))
        patch.setenv("TIMOSHENKO_NOTEBOOK_FMU_DIR", str(fmu_dir))
        patch.setenv("TIMOSHENKO_NOTEBOOK_OUT", str(out))
        patch.delenv("MPLBACKEND", raising=False)  # the kernel's inline backend: PNG outputs
        notebook = nbformat.read(NOTEBOOK, as_version=4)
        client = nbclient.NotebookClient(notebook, kernel_name="python3", timeout=300,
                                         resources={"metadata": {"path": str(work)}})
        client.execute()  # CellExecutionError (with the cell and traceback) on any error
    return notebook, out


def test_paper_run_uses_the_stop_time(executed):
    notebook, out = executed
    metrics = json.loads((out / "paper" / "metrics.json").read_text())
    assert metrics["simulated_time_s"] == pytest.approx(STOP_TIME)
    printed = _printed(notebook, "paper-metrics")
    assert re.search(rf"^simulated_time_s\s+{STOP_TIME:g}$", printed, re.M), printed


def test_every_plot_is_drawn(executed):
    notebook, _ = executed
    plotting = [c for c in notebook.cells if c.cell_type == "code" and "plt.show()" in c.source]
    assert len(plotting) >= 5
    for cell in plotting:
        assert any("image/png" in o.get("data", {}) for o in cell.outputs), cell.source


def test_every_figure_is_saved(executed):
    """Each plotting cell writes its figure into OUT/figures (`jupyter execute` shows none)."""
    notebook, out = executed
    plotting = [c for c in notebook.cells if c.cell_type == "code" and "plt.show()" in c.source]
    saved = sorted((out / "figures").glob("*.png"))
    assert len(saved) == len(plotting), [p.name for p in saved]
    assert all(path.stat().st_size > 10_000 for path in saved)  # a drawn figure, not a stub


def test_a_rerun_starts_the_sweep_afresh(executed):
    """The sweep's folder of an earlier run is removed first: the table holds this run's
    points only (test_sweep_rows_match_the_direct_runs), nothing of the earlier one."""
    _, out = executed
    assert not (out / "sweep" / EARLIER).exists()


def test_fault_levels_reach_the_actuator(executed):
    """After the failure the actuator delivers tau1 = effectiveness * v1 (eq. 9): the ratio the
    notebook measures from the recorded signals is each level that was set."""
    notebook, _ = executed
    printed = _printed(notebook, "fault-levels")
    found = re.findall(r"tip_force_effectiveness = (\S+): tau1/v1 after t_f in \[(\S+), (\S+)\], "
                       r"RMS of gamma\(s\) after t_f = (\S+) m", printed)
    assert [float(level) for level, *_ in found] == LEVELS, printed
    for level, low, high, _ in found:
        assert float(low) == pytest.approx(float(level), abs=1e-9)
        assert float(high) == pytest.approx(float(level), abs=1e-9)
    # the fault changes the tip's motion after t_f
    assert len({rms for *_, rms in found}) == len(LEVELS), printed


def test_sweep_rows_match_the_direct_runs(executed):
    """The sweep ran each level for both systems in worker processes; its paper rows are the
    notebook's own runs of those levels (same system, settings and stop time)."""
    notebook, out = executed
    rows = read_table(out / "sweep" / "results.csv")
    assert sorted((r["system"], r["actuator.tip_force_effectiveness"]) for r in rows) == \
        sorted((s, level) for s in ("paper", "baseline") for level in LEVELS)
    assert {r["status"] for r in rows} == {"ok"}
    assert all(r["simulated_time_s"] == pytest.approx(STOP_TIME) for r in rows)
    direct = {float(level): float(error) for level, error in re.findall(
        r"tip_force_effectiveness = (\S+):.*max \|theta - theta_d\| last half = (\S+) rad",
        _printed(notebook, "fault-levels"))}
    for row in rows:
        if row["system"] == "paper":
            level = row["actuator.tip_force_effectiveness"]
            assert row["max_abs_error_last_half_rad"] == pytest.approx(direct[level], rel=1e-5)
    assert "6 runs: 6 ok" in _printed(notebook, "sweep")


def test_comparison_proposed_is_the_paper_run(executed):
    """compare_systems' proposed side is the paper's scenario: its metrics are those of the
    notebook's first run; the baseline differs from it."""
    notebook, out = executed
    compared = json.loads((out / "compare" / "comparison.json").read_text())
    paper = json.loads((out / "paper" / "metrics.json").read_text())
    for name, value in paper.items():
        if name == "run":  # what ran: the same system and settings on both
            assert compared["proposed"][name] == value
        elif name not in TIMING_METRICS:
            assert compared["proposed"][name] == pytest.approx(value, rel=1e-12), name
    assert compared["baseline"]["max_abs_error_last_half_rad"] != pytest.approx(
        paper["max_abs_error_last_half_rad"], rel=1e-3)
    printed = _printed(notebook, "compare")
    assert re.search(r"^max_abs_error_last_half_rad\s+\S+\s+\S+$", printed, re.M), printed

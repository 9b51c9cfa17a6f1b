"""One sweep: the SPEC checked, the missing points run, the table completed, the manifest
(``sweep.json``) and the figures written (:func:`run_sweep`)."""

from __future__ import annotations

import json
import os
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

from ..files.atomic import write_atomic
from ..files.lock import hold_folder
from ..system.builtin import BUILTIN
from .points import DEFAULT_FMU_DIR, make_tasks
from .progress import _Progress
from .runners import SCHEDULER_TIMEOUT, _run_dask, _run_local, connect_scheduler
from .spec import SweepSpec, parse_spec
from .table import ID_COLUMNS, RESULTS_FILE, STATUS_COLUMNS, STATUSES, ResultsTable


@dataclass
class SweepReport:
    """What :func:`run_sweep` did."""

    spec: SweepSpec
    out_dir: Path
    table: Path
    total: int
    skipped: int
    ok: int
    failed: int
    interrupted: bool = False
    figures: list[Path] = field(default_factory=list)
    wall_time_s: float = 0.0
    diverged: int = 0

    @property
    def complete(self) -> bool:
        return not self.interrupted


def run_sweep(spec: SweepSpec | str | Path, out_dir: Path | str | None = None, *,
              fmu_dir: Path | str = DEFAULT_FMU_DIR, workers: int | None = None,
              scheduler=None, retry_failed: bool = False, max_runs: int | None = None,
              figures: bool = True, progress: bool = True,
              wait_for_lock: bool = False, figure_format: str = "png",
              scheduler_timeout: float = SCHEDULER_TIMEOUT) -> SweepReport:
    """Run (or resume) a sweep; rows go to ``out_dir/results.csv`` as runs finish.

    spec          a :class:`SweepSpec` or a SPEC path
    out_dir       output folder (default results/sweeps/<spec name>)
    fmu_dir       the project's FMUs for the built-in systems (built here once if missing)
    workers       local worker processes (default: one per core)
    scheduler     address of a Dask distributed scheduler (or a ``dask.distributed.Client``)
                  to run the points on instead of local processes
    retry_failed  run the points recorded as failed or diverged again
    max_runs      run at most this many of the missing runs, then stop (as an interruption)
    figures       write the figure(s) of the SPEC's metric(s) when the sweep is complete
    figure_format their file format: png, pdf or svg (orchestration.results.files.FIGURE_FORMATS)
    wait_for_lock wait while another process writes into out_dir (else OutputFolderBusy)
    scheduler_timeout  how long to wait for the scheduler to answer [s] (else SweepRunnerError)
    Before anything runs, the SPEC is checked against its systems (SweepSpecError lists every
    problem: orchestration.sweep_checks).
    Ctrl-C stops the sweep (KeyboardInterrupt propagates); rerun to resume.
    """
    if not isinstance(spec, SweepSpec):
        spec = parse_spec(spec)
    out = Path(out_dir) if out_dir is not None else Path("results") / "sweeps" / spec.name
    fmu_dir = Path(fmu_dir).resolve()
    check_against_systems(spec, fmu_dir)
    with hold_folder(out, task=f"sweep {spec.name}", wait=wait_for_lock):
        return _run_sweep(spec, out, fmu_dir, workers, scheduler, retry_failed, max_runs,
                          figures, progress, scheduler_timeout, figure_format)


def _run_sweep(spec: SweepSpec, out: Path, fmu_dir: Path, workers, scheduler,
               retry_failed: bool, max_runs: int | None, figures: bool, progress: bool,
               scheduler_timeout: float, figure_format: str = "png") -> SweepReport:
    """:func:`run_sweep` in its held output folder, the SPEC checked."""
    tasks = make_tasks(spec, fmu_dir)
    if spec.text:
        write_atomic(out / "spec.toml", spec.text)
    table = ResultsTable(out / RESULTS_FILE,
                         [*ID_COLUMNS, *spec.parameter_names, *STATUS_COLUMNS])
    done = table.done(retry_failed)
    todo = [t for t in tasks if t.point_id not in done]
    skipped = len(tasks) - len(todo)
    if max_runs is not None:
        todo = todo[:max_runs]
    client = None  # connected before anything is shown or run: an unreachable one stops here
    if todo and isinstance(scheduler, str):
        client = connect_scheduler(scheduler, scheduler_timeout, announce=progress)
    bar = _Progress(len(todo), skipped, spec.name, progress)
    lock = threading.Lock()

    def on_row(row: dict) -> None:
        if row.get("status") not in STATUSES:
            return  # an interrupted run: not recorded, resumed later
        with lock:
            table.append(row)
            bar.update(row)

    start = time.perf_counter()
    interrupted = False
    try:
        if todo:
            if scheduler is not None:
                _run_dask(todo, on_row, client or scheduler)
            else:
                _run_local(todo, on_row, max(1, min(workers or os.cpu_count() or 1, len(todo))))
    except KeyboardInterrupt:
        interrupted = True
        raise
    finally:
        bar.close()
        if client is not None:
            client.close()
        elapsed = time.perf_counter() - start
        remaining = sum(1 for t in tasks if t.point_id not in table.done(retry_failed=False))
        report = SweepReport(spec, out, table.path, len(tasks), skipped, bar.ok, bar.failed,
                             interrupted or remaining > 0, wall_time_s=elapsed,
                             diverged=bar.diverged)
        if not report.interrupted:
            kept = table.finalize(tasks)
            if kept and progress:
                print(f"{spec.name}: {kept} row(s) of points not in this SPEC kept at the end of "
                      f"{table.path}", file=sys.stderr)
        _write_manifest(report, workers, scheduler, remaining)
    if figures and report.complete:
        from .figures import write_sweep_figures

        report.figures = write_sweep_figures(spec, table.path, out, fmu_dir=fmu_dir,
                                             figure_format=figure_format)
    return report


def check_against_systems(spec: SweepSpec, fmu_dir: Path) -> None:
    """Build the project's FMUs if the SPEC's built-in systems need them, then check the SPEC
    against its systems (orchestration.sweep_checks): SweepSpecError before any point runs.
    A replacement's ReplacementWarning is shown here once, not by every run."""
    if any(s in BUILTIN for s in spec.systems):
        from ..system.loading import ensure_fmus

        ensure_fmus(fmu_dir)
    from .checks import check_spec

    check_spec(spec, fmu_dir)


def _write_manifest(report: SweepReport, workers, scheduler, remaining: int) -> None:
    runner = (f"dask {scheduler}" if isinstance(scheduler, str) else
              "dask" if scheduler is not None else f"local, {workers or os.cpu_count()} workers")
    manifest = {"name": report.spec.name, "systems": report.spec.systems,
                "parameters": report.spec.parameter_names, "method": report.spec.method,
                "runs": report.total, "remaining": remaining, "skipped_at_start": report.skipped,
                "ok_this_session": report.ok, "failed_this_session": report.failed,
                "diverged_this_session": report.diverged,
                "wall_time_s": report.wall_time_s, "runner": runner,
                "table": report.table.name, "spec_dir": str(report.spec.base_dir)}
    write_atomic(report.out_dir / "sweep.json", json.dumps(manifest, indent=2) + "\n")


def format_summary(report: SweepReport) -> str:
    state = "interrupted" if report.interrupted else "complete"
    return (f"{report.spec.name}: {state}: {report.total} run(s) ({len(report.spec.systems)} "
            f"system(s)); this session {report.ok} ok, {report.failed} failed, "
            f"{report.diverged} diverged, "
            f"{report.skipped} already done; {report.wall_time_s:.1f} s\n"
            f"table: {report.table}")

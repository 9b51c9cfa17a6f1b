"""The ``timoshenko-cosim sweep`` subcommand (its options and what it does)."""

from __future__ import annotations

import sys
from pathlib import Path

from ..files.lock import OutputFolderError
from ..sweep.errors import SweepRunnerError, SweepSpecError
from ..sweep.points import make_tasks
from ..sweep.runners import SCHEDULER_TIMEOUT
from ..sweep.session import check_against_systems, format_summary, run_sweep
from ..sweep.spec import fitted_to_step, parse_spec
from ..sweep.table import ID_COLUMNS, RESULTS_FILE, ResultsTable
from .options import add_figure_format_option, add_fmu_dir_option, add_quiet_option, add_wait_option

NAME = "sweep"
HELP = ("parameter sweep / Monte Carlo from a TOML SPEC, locally or on a Dask cluster; "
        "resumable results table")
DESCRIPTION = None


def add_arguments(parser) -> None:
    parser.add_argument("spec", type=Path, help="the sweep's TOML SPEC (see examples/sweeps/)")
    parser.add_argument("--out", type=Path, default=None,
                        help="output folder (default results/sweeps/<spec name>); rerun into the "
                             "same folder to resume")
    parser.add_argument("--workers", type=int, default=None,
                        help="local worker processes (default: one per core)")
    parser.add_argument("--scheduler", default=None, metavar="ADDRESS",
                        help="run on an existing Dask distributed cluster (e.g. tcp://host:8786)")
    parser.add_argument("--scheduler-timeout", type=float, default=SCHEDULER_TIMEOUT,
                        metavar="SECONDS", help="how long to wait for the scheduler to answer "
                                                f"(default {SCHEDULER_TIMEOUT:g} s)")
    add_fmu_dir_option(parser)
    parser.add_argument("--retry-failed", action="store_true",
                        help="run failed and diverged points again")
    parser.add_argument("--metric", action="append", default=None,
                        help="metric of the figure (repeatable; default: the SPEC's)")
    parser.add_argument("--no-figures", action="store_true", help="skip the figure(s)")
    parser.add_argument("--figures-only", action="store_true",
                        help="only redraw the figure(s) from the existing table")
    parser.add_argument("--dry-run", action="store_true",
                        help="list the points and how many are already done; run nothing")
    add_quiet_option(parser)
    add_wait_option(parser)
    add_figure_format_option(parser)


def _dry_run(spec, out: Path, args) -> int:
    """--dry-run: list the points (index, system, id, done or todo, values); run nothing."""
    check_against_systems(spec, Path(args.fmu_dir).resolve())
    tasks = make_tasks(spec, args.fmu_dir)
    table = ResultsTable(out / RESULTS_FILE, list(ID_COLUMNS), repair=False)
    done = table.done(args.retry_failed)
    for t in tasks:
        mark = "done" if t.point_id in done else "todo"
        values = ", ".join(f"{k}={v}" for k, v in t.values.items())
        print(f"{t.index:5d} {t.system:<10} {t.point_id} {mark}  {values}")
    print(f"{len(tasks)} run(s), {sum(t.point_id in done for t in tasks)} done")
    return 0


def run(args) -> int:
    """The ``sweep`` subcommand."""
    try:
        spec = parse_spec(args.spec)
        if args.metric:
            spec.metrics, spec.metrics_given = args.metric, True
        out = args.out or Path("results") / "sweeps" / spec.name
        if args.figures_only:
            table = out / RESULTS_FILE
            if not table.is_file():
                print(f"error: no results table {table}", file=sys.stderr)
                return 2
            from ..sweep.figures import redraw_sweep_figures

            written = redraw_sweep_figures(spec, table, out, fmu_dir=args.fmu_dir,
                                           figure_format=args.figure_format,
                                           wait_for_lock=args.wait_for_lock)
            for path in written:
                print(f"wrote {path}")
            return 0
        if args.dry_run:
            return _dry_run(spec, out, args)
        moved = fitted_to_step(spec)
        if moved and not args.quiet:
            print(f"note: SPEC step {spec.step:g} s: " + "; ".join(moved)
                  + ", the whole numbers of steps nearest the defaults", file=sys.stderr)
        report = run_sweep(spec, out, fmu_dir=args.fmu_dir, workers=args.workers,
                           scheduler=args.scheduler, retry_failed=args.retry_failed,
                           figures=not args.no_figures, progress=not args.quiet,
                           wait_for_lock=args.wait_for_lock, figure_format=args.figure_format,
                           scheduler_timeout=args.scheduler_timeout)
    except (SweepSpecError, SweepRunnerError, OutputFolderError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    except OSError as error:  # writing the table or the figures, e.g. on a full disk
        print(f"\nFAILED: writing the sweep's files failed: {error}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:  # Ctrl-C, or SIGTERM (stopping.Terminated): status 130 / 143
        from ..master.interrupts import TERMINATED_EXIT_STATUS, interrupted_exit_status

        status = interrupted_exit_status()
        stopped = "terminated (SIGTERM)" if status == TERMINATED_EXIT_STATUS else "interrupted"
        print(f"\n{stopped}: the finished runs are in the table; rerun the same command to "
              "resume", file=sys.stderr)
        return status
    if args.quiet:  # the folder alone, and the summary (on stderr) when points failed
        if report.failed or report.diverged or not report.complete:
            print(format_summary(report), file=sys.stderr)
        print(f"table and figures in {out}/")
        return 0 if report.complete else 1
    print(format_summary(report))
    for path in report.figures:
        print(f"figure: {path}")
    return 0 if report.complete else 1

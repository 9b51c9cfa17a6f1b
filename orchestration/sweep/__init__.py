"""Parameter sweeps and Monte Carlo studies: many full co-simulations, one results table.

A sweep is described by a TOML file (the SPEC)::

    name = "effectiveness_grid"        # optional (default: the file's stem)
    systems = ["paper", "baseline"]    # or  system = "paper"; .ssd/.ssp paths are relative to the SPEC
    stop_time = 10.0                   # [s]; also step (1e-3), output_interval (0.01), algorithm
                                       # (or its former name ordering; RunOptions' fields
                                       # marked for the sweep: orchestration.master.options)
                                       # (stop_time, step: a system file's own without them)
    # blocks = "native"                # the C twins of the blocks (as --blocks; default "python")
    method = "grid"                    # "grid", "random" or "latin-hypercube"
    # size = 64                        # number of points (random, latin-hypercube)
    # seed = 1                         # sampling seed (random, latin-hypercube)

    [set]                              # fixed overrides for every point, COMPONENT.PARAMETER = value
    "actuator.tip_moment_effectiveness" = 0.5

    [replace]                          # optional: swap a block's FMU (path relative to the SPEC)
    controller = "MyController.fmu"
    [map]                              # optional: the system's names on a replaced block
    "controller.theta" = "y_meas"      #   (as --replace / --map of timoshenko-cosim run)
    [envelope]                         # optional: when a run counts as diverged (as --envelope)
    "plant.theta" = 0.5                #   a bound [SI]; envelope = "off" switches it off

    [parameters]                       # what varies, COMPONENT.PARAMETER = ...
    "actuator.tip_force_effectiveness" = [0.1, 0.3, 1.0]            # values (grid axis / choices)
    "actuator.hub_torque_effectiveness" = { low = 0.1, high = 1.0, num = 4 }  # grid: num values
    "controller.k1" = { low = 20, high = 200, scale = "log" }       # sampled range (random/LHS)

    [figure]
    metric = "max_abs_error_last_half_rad"   # or a list of metrics: one figure each
    x = "actuator.tip_force_effectiveness"   # defaults: the first two parameters
    y = "actuator.hub_torque_effectiveness"

Keys with dots or brackets must be quoted ("controller.phi[1]"); unquoted dotted keys
(``actuator.tip_force_effectiveness = [...]``) and sub-tables (``[parameters.actuator]``) are
accepted too. A parameter entry is a list of values, ``{values = [...]}``, or a range
``{low, high}`` with optional ``scale = "linear" | "log"``, ``integer = true`` and, for a grid,
``num``. In a grid every parameter needs a finite set of values (list or ``num``); the grid is
their Cartesian product, the first parameter varying slowest. In a random or Latin-hypercube
sample (``scipy.stats.qmc``) ranges are sampled uniformly (log-uniformly with ``scale = "log"``)
and a list is sampled as equally likely choices.

Every point is run for every system, each a full co-simulation through the FMUs
(:func:`orchestration.api.simulate_system`); a row of the results table (``results.csv`` in the
output folder) holds the point's id, its index, the system, the parameter values, the status
(``ok`` / ``failed`` / ``diverged``), the error of a failed or diverged run and the orchestration's metrics summary
(:func:`orchestration.results.metrics.compute_metrics`). Rows are appended (and flushed) as runs finish;
a point's id hashes the system, the base settings, the fixed overrides and the point's values, so
rerunning the same SPEC into the same folder skips every point already in the table: an
interrupted sweep resumes. When every point is done the table is rewritten in point order.
Before any point runs, the SPEC is checked against its systems (names, values and declared
ranges, the step rules, the metrics: :mod:`orchestration.sweep.checks`); a problem stops it.

Runners: local worker processes (the default, one per core, ``workers=N``; each process its
own FMU instances, since all pythonfmu FMUs of a process share one interpreter), or an existing
Dask distributed cluster (``scheduler="tcp://host:8786"``): its workers need this package and
the FMUs at the same path as here (a shared file system), and run one point at a time per
process (start them with ``--nthreads 1``).

The package: :mod:`~.spec` (parsing; :mod:`~.parameters`, one varied parameter),
:mod:`~.checks` (the SPEC against its systems), :mod:`~.points` (the points, their ids, the
:class:`Task` of each run), :mod:`~.table` (the results table), :mod:`~.runners` (a point in a
worker, the local pool, Dask; :mod:`~.progress`, the bar), :mod:`~.session`
(:func:`run_sweep`), :mod:`~.figures` (the sweep's figures, drawn with
:mod:`orchestration.figures`' helpers; imported when a sweep draws, not by this package) and
:mod:`~.command` (the ``timoshenko-cosim sweep`` subcommand).
"""

from .errors import SweepRunnerError, SweepSpecError
from .parameters import Parameter
from .points import DEFAULT_FMU_DIR, Task, generate_points, make_tasks, point_id
from .runners import (MAX_CRASHES, MAX_TASKS_PER_CHILD, PROFILE_INTERVAL, SCHEDULER_TIMEOUT,
                      connect_scheduler, run_point)
from .session import SweepReport, check_against_systems, format_summary, run_sweep
from .spec import DEFAULT_METRIC, METHODS, SweepSpec, parse_spec
from .table import (ID_COLUMNS, RESULTS_FILE, STATUS_COLUMNS, STATUSES, STATUSES_WITH_METRICS,
                    TIMING_COLUMNS, ResultsTable, read_table)

__all__ = ["Parameter", "SweepSpec", "SweepSpecError", "SweepRunnerError", "SweepReport", "Task",
           "parse_spec", "generate_points", "make_tasks", "point_id", "run_point", "run_sweep",
           "read_table", "ResultsTable", "check_against_systems", "connect_scheduler",
           "format_summary", "DEFAULT_FMU_DIR", "DEFAULT_METRIC", "METHODS", "RESULTS_FILE",
           "ID_COLUMNS", "STATUS_COLUMNS", "STATUSES", "STATUSES_WITH_METRICS", "TIMING_COLUMNS",
           "MAX_CRASHES", "MAX_TASKS_PER_CHILD", "PROFILE_INTERVAL", "SCHEDULER_TIMEOUT"]

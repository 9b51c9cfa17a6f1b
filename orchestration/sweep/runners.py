"""Running the sweep's tasks: one point in a worker process (:func:`run_point`, its row), the
local process pool and a Dask cluster."""

from __future__ import annotations

import atexit
import math
import os
import sys
import threading
from collections import deque

import numpy as np

from ..master.interrupts import exit_with_parent
from ..master.options import OutputOptions
from ..system.builtin import BUILTIN
from .errors import SweepRunnerError
from .points import Task

#: a local worker process is replaced after this many points (bounds any slow leak: a worker
#: grows by ~5 MB over 200 pythonfmu points, not measurably over 400 native ones); a new one
#: costs ~0.8 s of imports, ~2 ms a point at 500 (8 ms at 100: a quarter of a native point)
MAX_TASKS_PER_CHILD = 500
#: a point whose worker process died this many times is recorded as failed
MAX_CRASHES = 2
#: the profile recording interval of a point's run: the master's default, a whole number of
#: steps near 0.05 s (the profiles are not in a row; a fixed 0.05 s would refuse most steps)
PROFILE_INTERVAL = None
#: how long a sweep waits for a Dask scheduler to answer [s] (--scheduler-timeout)
SCHEDULER_TIMEOUT = 10.0

_RUN_LOCK = threading.Lock()  # one simulation at a time per process (threaded Dask workers)


def _failed_row(task: Task, error: BaseException | str, block=None, at=None) -> dict:
    message = error if isinstance(error, str) else f"{type(error).__name__}: {error}"
    return {**_row_start(task), "status": "failed", "error": " ".join(str(message).split()),
            "error_block": block, "error_time_s": at}


def _row_start(task: Task) -> dict:
    return {"point_id": task.point_id, "index": task.index, "system": task.system,
            **task.values}


def run_point(task: Task) -> dict:
    """Run one point (in a worker process) and return its row; never raises for a failed run."""
    import warnings

    from ..master.simulation import SimulationDiverged, SimulationError, SimulationInterrupted
    from ..system.replacement import ReplacementWarning

    with _RUN_LOCK, warnings.catch_warnings(), np.errstate(all="ignore"):
        # a diverging loop overflows inside the FMUs (same interpreter); the row records it
        warnings.simplefilter("ignore", RuntimeWarning)
        warnings.simplefilter("ignore", ReplacementWarning)  # shown once, by run_sweep
        try:
            report = _prepared(task).simulate(
                set={**task.fixed, **task.values},
                options=task.options.replaced(profile_interval=PROFILE_INTERVAL),
                output=OutputOptions(out_dir=None, figures=False))
        except SimulationInterrupted as error:
            return {**_row_start(task), "status": "interrupted", "error": str(error)}
        except SimulationDiverged as error:
            return {**_failed_row(task, error, error.block, error.time), "status": "diverged"}
        except SimulationError as error:
            return _failed_row(task, error, error.block, error.time)
        except Exception as error:  # bad parameter/system: SystemDescriptionError, ValueError
            return _failed_row(task, error)
    estimate = report.error_estimate.columns() if report.error_estimate is not None else {}
    return {**_row_start(task), "status": "ok", "error": None, "error_block": None,
            "error_time_s": None, **report.metrics, **estimate}


def _prepared(task: Task):
    """The worker's prepared system of ``task`` (``api.prepare_system``): a sweep's points of one
    system share it, so each FMU is loaded once per worker process, not once per point (a native
    10 s point steps in ~9 ms; loading its three FMUs costs ~2-3 ms more). The last few stay."""
    from ..api import prepare_system
    from ..system.builtin import builtin_system

    key = (task.reference, task.fmu_dir, task.stop_time, task.options.blocks, repr(task.replace),
           repr(task.map), repr(sorted(task.reading.items())))
    prepared = _PREPARED.pop(key, None)
    if prepared is None:
        # the parent made sure the FMUs are built: a worker never rebuilds them (that would
        # race with the other workers loading them)
        system = (builtin_system(task.reference, task.fmu_dir, task.stop_time)
                  if task.reference in BUILTIN else task.reference)
        prepared = prepare_system(system, fmu_dir=task.fmu_dir, stop_time=task.stop_time,
                                  replace=task.replace, map=task.map, blocks=task.options.blocks,
                                  **task.reading)
    _PREPARED[key] = prepared  # the most recently used last
    while len(_PREPARED) > _PREPARED_KEPT:
        _PREPARED.pop(next(iter(_PREPARED))).close()
    return prepared


#: the prepared systems a worker keeps (a sweep of several systems runs their points interleaved)
_PREPARED_KEPT = 4
_PREPARED: dict = {}


def close_prepared() -> None:
    """Close the worker's prepared systems: unload their FMUs and remove the extractions of
    .ssp systems (in $TMPDIR). A worker process does so when it ends."""
    while _PREPARED:
        _PREPARED.popitem()[1].close()


atexit.register(close_prepared)  # a spawned worker ends with sys.exit: atexit runs


def _worker_init(parent_pid: int) -> None:
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent handles Ctrl-C
    # SIGTERM (from the parent stopping the pool, or sent to the whole process group by
    # timeout or a batch scheduler): the point in flight is dropped (it is not in the table,
    # the next session runs it) and the worker ends at once, its FMU copies removed
    signal.signal(signal.SIGTERM, _end_worker)
    exit_with_parent(parent_pid)  # a parent killed by SIGKILL must not leave workers running


def _end_worker(signum, frame) -> None:
    from ..fmi.cache import remove_held
    from ..system.ssp import remove_extractions

    try:
        remove_held()
        remove_extractions()
    finally:
        os._exit(128 + signum)


def _run_local(tasks: list[Task], on_row, workers: int) -> None:
    import multiprocessing
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
    from concurrent.futures.process import BrokenProcessPool

    queue = deque(tasks)
    crashes: dict[str, int] = {}
    context = multiprocessing.get_context("spawn")
    while queue:
        pool = ProcessPoolExecutor(max_workers=workers, mp_context=context,
                                   initializer=_worker_init, initargs=(os.getpid(),),
                                   max_tasks_per_child=MAX_TASKS_PER_CHILD)
        running: dict = {}
        broken = False
        try:
            while queue or running:
                while queue and len(running) < 2 * workers and not broken:
                    task = queue.popleft()
                    running[pool.submit(run_point, task)] = task
                done, _ = wait(running, return_when=FIRST_COMPLETED)
                for future in done:
                    task = running.pop(future)
                    try:
                        on_row(future.result())
                    except BrokenProcessPool:
                        broken = True
                        crashes[task.point_id] = crashes.get(task.point_id, 0) + 1
                        if crashes[task.point_id] >= MAX_CRASHES:
                            on_row(_failed_row(task, f"the worker process died{_death(pool)} "
                                                     f"{MAX_CRASHES} times running this point"))
                        else:
                            queue.appendleft(task)
                if broken and not running:
                    break  # a new pool for the rest
        except BaseException:
            for process in list(getattr(pool, "_processes", {}).values()):
                process.terminate()  # Ctrl-C: do not wait for the points in flight
            pool.shutdown(wait=False, cancel_futures=True)
            raise
        pool.shutdown(wait=True)


def _death(pool) -> str:
    """How a worker of the broken ``pool`` died, e.g. " (killed by SIGBUS)", or "" if unknown;
    the workers the pool stopped itself (SIGTERM, ended by _end_worker) are passed over."""
    import signal
    from multiprocessing.connection import wait
    from time import monotonic, sleep

    processes = list((getattr(pool, "_processes", None) or {}).values())
    # the pool may see the dead worker's pipe close before the worker has ended (a core dump)
    ended = set(wait([p.sentinel for p in processes], timeout=5)) if processes else set()
    for process in processes:
        code = process.exitcode
        deadline = monotonic() + 5
        while code is None and process.sentinel in ended and monotonic() < deadline:
            sleep(0.01)  # the pool's thread may be reaping it
            code = process.exitcode
        if code is None or code == 0 or code in (-signal.SIGTERM, 128 + signal.SIGTERM):
            continue
        if code > 0:
            return f" (exit status {code})"
        try:
            return f" (killed by {signal.Signals(-code).name})"
        except ValueError:
            return f" (killed by signal {-code})"
    return ""


def _run_dask(tasks: list[Task], on_row, scheduler) -> None:
    """Run the tasks on the Dask scheduler (an address, connected here, or a Client)."""
    distributed = _distributed()
    own = not isinstance(scheduler, distributed.Client)
    client = connect_scheduler(scheduler) if own else scheduler
    as_completed = distributed.as_completed
    futures = {}
    try:
        for task in tasks:
            future = client.submit(run_point, task, key=f"timoshenko-sweep-{task.point_id}",
                                   pure=False)
            futures[future.key] = (future, task)
        for future in as_completed([f for f, _ in futures.values()]):
            task = futures[future.key][1]
            try:
                row = future.result()
            except Exception as error:  # e.g. KilledWorker: the worker died on this point
                row = _failed_row(task, error)
            on_row(row)
    except BaseException:
        client.cancel([f for f, _ in futures.values()])
        raise
    finally:
        if own:
            client.close()


def _distributed():
    try:
        import dask.distributed
    except ImportError:
        raise SweepRunnerError("--scheduler needs dask.distributed: pip install "
                               "'dask[distributed]' (or the project's [dask] extra)") from None
    return dask.distributed


def connect_scheduler(address: str, timeout: float = SCHEDULER_TIMEOUT, announce: bool = False):
    """A Client of the Dask scheduler at ``address``, or SweepRunnerError after ``timeout`` s;
    ``announce``: say on stderr that it waits."""
    if not (isinstance(timeout, (int, float)) and math.isfinite(timeout) and timeout > 0):
        raise SweepRunnerError(f"--scheduler-timeout {timeout!r}: must be a finite time > 0 s")
    client_class = _distributed().Client
    if announce:
        print(f"connecting to the Dask scheduler at {address} (waiting up to {timeout:g} s) ...",
              file=sys.stderr)
    try:
        return client_class(address, timeout=timeout)
    except (OSError, ValueError, TypeError) as error:  # no answer in time; a malformed address
        raise SweepRunnerError(f"--scheduler {address}: no Dask scheduler answered there "
                               f"({error}); start one (dask scheduler) or correct the address, "
                               "or give --scheduler-timeout SECONDS for a slow one") from None

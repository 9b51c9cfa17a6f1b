"""The master's loop with its recording inside the compiled kernel: many recording points a call.

``master.step_through`` records from Python at every recording point, between two calls of the
executor: the reads, the row and the envelope check cost ~13 us a point, 13 ms of a 10 s run at
the default 0.01 s - more than the native blocks' own work. :func:`step_through_in_kernel` lets
the compiled executor record the rows itself (``stepping.KernelRecording``: the same fmi2GetReal
calls at the same points, the same time t_0 + k H, the envelope's bounds on each signal row), up
to :data:`CHUNK_ROWS` signal rows per call. A row outside the envelope ends the call after it, and
the master checks that row as ``step_through`` does (``Monitor.check``, on the exchanged values
of that very point). The same calls and values in the same order: the run, its rows, its files
and its errors are bit for bit those of ``step_through``.

It is used where that holds by construction (:func:`applicable`): the compiled executor, not
timed, every profile point a signal point, a signal row at least every ``max_stretch`` steps
(``step_through`` looks at the exchanged values where a stretch ends between rows), and every
bounded exchanged value among the recorded signals (so that a row is all the envelope looks at),
and no String output recorded (the kernel records numbers; a String row is read from Python).
"""

from __future__ import annotations

from fmpy.fmi1 import FMICallException

from .recording import RecordingFailure
from .stepping import CompiledExecutor, KernelRecording, RecordingCallFailure

#: signal rows recorded per call of the kernel (Ctrl-C and the progress bar are seen between calls)
CHUNK_ROWS = 64


def applicable(run, loop, time_calls: bool, max_stretch: int) -> bool:
    """Whether :func:`step_through_in_kernel` gives exactly ``step_through``'s run here."""
    settings = run.settings
    return (isinstance(loop, CompiledExecutor) and not time_calls
            and loop.plan.adaptive is None  # sub-steps: short stretches (``step_through``)
            and settings.output_every <= max_stretch
            and settings.profile_every % settings.output_every == 0
            and run.monitor.rows_are_enough()
            and not run.recorder.has_text)  # a String row is read from Python


def step_through_in_kernel(run, loop: CompiledExecutor, progress_bar, interrupt) -> None:
    """``master.step_through`` with the recording in the kernel (module docstring)."""
    settings, recorder = run.settings, run.recorder
    n_steps, every = settings.n_steps, settings.output_every
    signals = KernelRecording(recorder.signal_readers, every, n_steps, CHUNK_ROWS + 1,
                              run.monitor.recorded_bounds())
    recordings = [signals]
    if recorder.profile_readers:
        per_chunk = CHUNK_ROWS * every // settings.profile_every + 2  # and the last point
        recordings.append(KernelRecording(recorder.profile_readers, settings.profile_every,
                                          n_steps, per_chunk))
    loop.exchange(0)
    outside = _recorded(run, lambda: loop.record(0, recordings), recordings)
    k = 0
    while outside is None and k < n_steps:
        if interrupt.requested:
            raise KeyboardInterrupt
        k_next = min(n_steps, k + CHUNK_ROWS * every)
        outside = _recorded(run, lambda: loop.advance_recording(k, k_next, recordings),
                            recordings)
        if progress_bar is not None:
            progress_bar.update(k_next - k)
        k = k_next
    if outside is not None:
        row = recorder.last_signal_row()
        run.monitor.check(row[0], row)  # raises the row's OutsideEnvelope
        raise AssertionError(f"the kernel found the row at step {outside} outside the "
                             "envelope, the monitor did not")


def _recorded(run, call, recordings: list[KernelRecording]) -> int | None:
    """``call()`` (a kernel call that records), then its rows kept; the k of a row outside the
    envelope (None: none). A recording read that failed raises RecordingFailure at its time,
    after the rows before it are kept."""
    try:
        try:
            return call()
        finally:
            rows = recordings[0].taken()
            if len(rows):
                run.recorder.add_signal_rows(rows)
                run.time = float(rows[-1, 0])
            if len(recordings) > 1:
                run.recorder.add_profile_rows(recordings[1].taken())
    except RecordingCallFailure as error:
        run.time = run.settings.start_time + error.k * run.settings.step
        failure = FMICallException(function=error.function, status=error.status)
        raise RecordingFailure(error.block, failure) from failure


__all__ = ["CHUNK_ROWS", "applicable", "step_through_in_kernel"]

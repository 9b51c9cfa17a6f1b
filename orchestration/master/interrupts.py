"""Every run can be stopped: limits checked before a run starts, and sweep workers that end
with their parent.

* :func:`check_step_count` refuses a run of more than :data:`MAX_STEPS` communication steps
  (``--step 1e-300`` would otherwise step for ever, recording nothing).
* :class:`DeferredInterrupt`: Ctrl-C noted as a flag that the code checks where stopping is
  safe (the master between stretches, the figure writers between figures); a second Ctrl-C
  ends the process at once with exit status 130, after a last action (the master flushes what
  it recorded). Python's default handler raises KeyboardInterrupt wherever the interpreter
  is: inside a pythonfmu FMU's code it becomes fmi2Fatal, inside a weakref callback of
  matplotlib it is printed as "Exception ignored" with a traceback and lost (the run then
  ended with status 0).
* SIGTERM (what batch schedulers, ``timeout``, Docker and Dask end work with) is Ctrl-C for
  the command line: :func:`terminate_as_interrupt` makes it raise :class:`Terminated` (a
  KeyboardInterrupt) where Python's default would kill the process outright, and a
  DeferredInterrupt then defers it like Ctrl-C; the command exits with
  :func:`interrupted_exit_status`, 143 after SIGTERM (130 after SIGINT).
* A signal at any moment of a command stops it with that status, also one after the run's
  last step: while the master closes the run (flushes its files, frees the blocks: the run's
  DeferredInterrupt is acted on after it is restored, ``master.simulate``), while the results
  are written, and while the console script cleans up before it exits (``cli.entry_point``).
  The run's files are then whole, those of the run up to where it was stopped, or of the
  whole run; its metrics.json says "interrupted at t = ..." when the run itself was stopped.
* :func:`exit_with_parent` (a sweep worker's initializer) makes a worker end when the process
  that started it dies, even by SIGKILL: ``prctl(PR_SET_PDEATHSIG)`` on Linux, and everywhere a
  daemon thread that polls the parent's pid.
"""

from __future__ import annotations

import math
import os
import signal
import sys
import threading
import time

#: Most communication steps one run may take: 10^9 steps are ~14 hours of the paper's loop at
#: its ~50 us per step; a step count beyond it is a typo (a step in the wrong unit), not a run.
MAX_STEPS: int = 10**9

#: how often the fallback thread of :func:`exit_with_parent` looks at its parent [s]
PARENT_POLL_SECONDS: float = 0.5

#: exit status after a second Ctrl-C (128 + SIGINT, as a shell reports a process it interrupted)
INTERRUPTED_EXIT_STATUS: int = 130

#: exit status after SIGTERM (128 + SIGTERM)
TERMINATED_EXIT_STATUS: int = 143

#: exit status of a worker whose parent died (the status of a SIGKILLed process is -9 anyway)
ORPHAN_EXIT_STATUS: int = 1

_PR_SET_PDEATHSIG = 1  # from <linux/prctl.h>


def check_step_count(step: float, span: float) -> None:
    """Raise ValueError if a run over ``span`` [s] with communication step ``step`` [s] needs
    more than :data:`MAX_STEPS` steps (the message names the step, the count and the limit)."""
    ratio = span / step
    if not ratio <= MAX_STEPS:  # also inf, for a span near the float maximum
        count = f"{ratio:.3g}" if math.isfinite(ratio) else "infinitely many"
        raise ValueError(f"step = {step!r} s is out of range: the run of {span!r} s would take "
                         f"{count} communication steps, more than the limit of {MAX_STEPS:.0e} "
                         f"(orchestration.master.interrupts.MAX_STEPS); use a step >= "
                         f"{span / MAX_STEPS:.3g} s")


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised as Ctrl-C is (:func:`terminate_as_interrupt`)."""


_last_signal = signal.SIGINT  # the signal that last asked this process to stop


def interrupted_exit_status() -> int:
    """The exit status of a command stopped by a signal: 128 + the signal that last asked this
    process to stop (130 for Ctrl-C, the default; 143 for SIGTERM)."""
    return 128 + int(_last_signal)


def _noted(signum: int) -> None:
    global _last_signal
    _last_signal = signal.Signals(signum)


def _raise_terminated(signum, frame):
    _noted(signum)
    raise Terminated


def terminate_as_interrupt() -> None:
    """SIGTERM raises :class:`Terminated` in the main thread from now on (the command line's
    setting; a DeferredInterrupt defers it then). No-op outside the main thread."""
    try:
        signal.signal(signal.SIGTERM, _raise_terminated)
    except ValueError:
        pass


class DeferredInterrupt:
    """Ctrl-C (SIGINT) sets ``requested``; :meth:`checkpoint` raises KeyboardInterrupt then. A
    second Ctrl-C calls ``before_exit`` (errors ignored: the interrupted code may have been
    using what it closes), says so on stderr and ends the process at once, status 130.
    SIGTERM does the same (:class:`Terminated`, status 143) where the process made it an
    interruption (:func:`terminate_as_interrupt`); else it keeps its handler.

    As a context manager (``with DeferredInterrupt() as interrupt:``) it installs itself and,
    leaving a block that ran to its end, raises the KeyboardInterrupt of a Ctrl-C not yet
    acted on. Installing it again only updates ``before_exit``. Outside the main thread it
    does nothing (signals are not delivered there)."""

    def __init__(self, before_exit=None):
        self.requested = False
        self.signum: int | None = None  # the first signal received
        self._before_exit = before_exit
        self._previous: dict[int, object] = {}

    def _handler(self, signum, frame):
        _noted(signum)
        if not self.requested:
            self.requested, self.signum = True, signum
            return
        try:
            if self._before_exit is not None:
                self._before_exit()
        except Exception:
            pass
        again = "interrupted again" if signum == signal.SIGINT else \
            f"{signal.Signals(signum).name} after an interruption"
        print(f"\n{again}: stopped at once (what was written so far is kept)",
              file=sys.stderr, flush=True)
        sys.stdout.flush()
        os._exit(128 + int(signum))

    def install(self, before_exit=None) -> None:
        if before_exit is not None:
            self._before_exit = before_exit
        if self._previous:
            return
        try:
            self._previous[signal.SIGINT] = signal.signal(signal.SIGINT, self._handler)
            if signal.getsignal(signal.SIGTERM) is _raise_terminated:
                self._previous[signal.SIGTERM] = signal.signal(signal.SIGTERM, self._handler)
        except ValueError:  # not the main thread
            self._previous = {}

    def restore(self) -> None:
        for signum, previous in self._previous.items():
            signal.signal(signum, previous)
        self._previous = {}

    def checkpoint(self) -> None:
        """Raise KeyboardInterrupt (Terminated after SIGTERM) if Ctrl-C was pressed (a safe
        place to stop)."""
        if self.requested:
            raise Terminated if self.signum == signal.SIGTERM else KeyboardInterrupt

    def __enter__(self) -> "DeferredInterrupt":
        self.install()
        return self

    def __exit__(self, kind, error, traceback) -> None:
        self.restore()
        if kind is None:
            self.checkpoint()


def exit_with_parent(parent_pid: int) -> None:
    """End this process when ``parent_pid``, the process that started it, dies: the kernel
    sends SIGKILL at once on Linux (PR_SET_PDEATHSIG), and a daemon thread checks os.getppid()
    every :data:`PARENT_POLL_SECONDS` everywhere (also covering a parent that died before the
    prctl call)."""
    if sys.platform.startswith("linux"):
        _set_parent_death_signal(signal.SIGKILL)
    threading.Thread(target=_watch_parent, args=(parent_pid,), name="exit-with-parent",
                     daemon=True).start()


def _set_parent_death_signal(signum: int) -> bool:
    """prctl(PR_SET_PDEATHSIG, signum) through libc; False where it is not available."""
    import ctypes

    try:
        libc = ctypes.CDLL(None, use_errno=True)
        return libc.prctl(_PR_SET_PDEATHSIG, int(signum), 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False


def _watch_parent(parent_pid: int) -> None:
    """Exit (without cleanup: the parent that would collect results is gone) once this
    process's parent is no longer ``parent_pid``: an orphan is re-parented to init or a
    subreaper."""
    while os.getppid() == parent_pid:
        time.sleep(PARENT_POLL_SECONDS)
    os._exit(ORPHAN_EXIT_STATUS)

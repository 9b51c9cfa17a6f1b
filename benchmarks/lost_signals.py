"""Exit statuses of runs sent SIGINT or SIGTERM at a random moment, with the CPUs kept busy.

tests/cli/test_fuzz.py::test_signals_at_any_moment_stop_cleanly sends a signal 0-2.5 s after the
output folder of `timoshenko-cosim run paper --stop-time 1000 --no-figures --quiet` appeared and
expects 130 (SIGINT) or 143 (SIGTERM). This starts the same command ``--runs`` times, with
``--burners`` busy processes beside it, sends the signal at a random delay in ``--delays`` after
the output folder appeared, and counts the exit statuses; a run that exits 0 lost its signal
(the 1000 s run takes minutes). With ``--trace`` each run's process notes when it enters each
phase of the run (loading and instantiating the blocks, the late-block check, the compiled
loop, closing the run, writing the results) and when the signal reached the master's handler,
so a lost signal is shown with the phase it came in.

A signal sent from outside lands in a phase in proportion to its wall time: the short phases
(the checks, the late-block check, closing the run) are rarely hit. ``--lines`` times the signal
by the run's own Python code instead: the process sends the signal to itself at its N-th line
event (``sys.settrace``, every line of every Python frame, the FMUs' own code included) after
the output folder was claimed (or from the first call of ``--from FUNCTION``), N uniform over
the line events of a short run (``--stop-time 0.2``, counted in a first run), or in
``--line-range``; the handler runs at the next line, so
each run tests one point of the code, and a lost signal is shown with the line it came at::

    python -m benchmarks.lost_signals --runs 40 --trace          # ~3 min
    python -m benchmarks.lost_signals --runs 20 --delays 0.2 0.6 --signal SIGTERM
    python -m benchmarks.lost_signals --lines --runs 100         # ~1 min
    python -m benchmarks.lost_signals --lines --from close_run --line-range 1 150 --runs 30

Status 1 on the last line when any run lost its signal (or ended otherwise than 130 / 143).
"""

from __future__ import annotations

import argparse
import os
import random
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from .common import DEFAULT_FMU_DIR, ROOT
from .fmpy_exits import burning_cpus

#: the run of the fuzz test's "long run": minutes of stepping after the signal
COMMAND = ["run", "paper", "--stop-time", "1000", "--no-figures", "--quiet"]
#: what each signal's interruption exits with (tests/cli/test_fuzz.py SIGNAL_STATUS)
EXPECTED = {"SIGINT": 130, "SIGTERM": 143}

#: the child with --trace: the CLI, with the phases of master.simulate and the interruption's
#: handler noting (phase, time.monotonic()) in the file $LOST_SIGNALS_TRACE as they begin
TRACED_CHILD = r"""
import os, sys, time
trace = open(os.environ["LOST_SIGNALS_TRACE"], "a", buffering=1)
def note(what):
    trace.write(f"{time.monotonic():.6f} {what}\n")
from orchestration import api, master, latency, stopping, kernel_recording
def noting(module, name, what):
    original = getattr(module, name)
    def wrapper(*args, **kwargs):
        note(what)
        return original(*args, **kwargs)
    setattr(module, name, wrapper)
noting(master, "checked_setup", "checks")
noting(master, "instantiate_blocks", "instantiation")
noting(latency, "warn_late_blocks", "late-block check")
noting(master, "observation_of", "observation")
noting(master, "executor_for", "executor")
noting(master, "step_through", "stepping")
noting(kernel_recording, "step_through_in_kernel", "stepping in the kernel")
noting(master, "close_run", "closing the run")
noting(api, "_summarise", "writing the results")
noting(stopping.DeferredInterrupt, "install", "install")
noting(stopping.DeferredInterrupt, "restore", "restore")
handler = stopping.DeferredInterrupt._handler
def traced_handler(self, signum, frame):
    note(f"handled {signum}")
    return handler(self, signum, frame)
stopping.DeferredInterrupt._handler = traced_handler
from orchestration.cli.main import entry_point
sys.argv = ["timoshenko-cosim", *sys.argv[1:]]
entry_point()
"""


#: the child with --lines: the CLI's entry point, sending itself $LOST_SIGNALS_NAME at its
#: $LOST_SIGNALS_LINE-th line event (0: none) from the first call of a function named
#: $LOST_SIGNALS_FROM on, the line it came at written to $LOST_SIGNALS_TRACE, the count of line
#: events to $LOST_SIGNALS_TRACE.count at exit
LINE_CHILD = r"""
import os, signal, sys
aim, note = int(os.environ["LOST_SIGNALS_LINE"]), os.environ["LOST_SIGNALS_TRACE"]
start = os.environ["LOST_SIGNALS_FROM"]
count, counting = [0], [False]
def tracer(frame, event, arg):
    if not counting[0] and event == "call" and frame.f_code.co_name == start:
        counting[0] = True
    if counting[0] and event == "line":
        count[0] += 1
        if count[0] == aim:
            with open(note, "w") as file:
                file.write(f"{frame.f_code.co_filename}:{frame.f_lineno} ({frame.f_code.co_name})")
            os.kill(os.getpid(), getattr(signal, os.environ["LOST_SIGNALS_NAME"]))
    return tracer
exiting = os._exit
def counted_exit(code):
    with open(note + ".count", "w") as file:
        file.write(str(count[0]))
    exiting(code)
os._exit = counted_exit
sys.settrace(tracer)
from orchestration.cli.main import entry_point
sys.argv = ["timoshenko-cosim", *sys.argv[1:]]
entry_point()
"""
#: the short run of --lines (every phase, ~0.3 million line events)
LINES_STOP_TIME = "0.2"


def run_at_line(fmu_dir: Path, scratch: Path, index: int, name: str, line: int,
                options: list[str], start: str = "run_folder") -> dict:
    """One short run sent signal ``name`` by itself at its ``line``-th line event (0: never)
    from the first call of a function named ``start`` on (the output folder's claim):
    its exit status, the line the signal came at and the run's count of line events."""
    run = scratch / f"line{index}"
    (run / "tmp").mkdir(parents=True)
    trace = run / "trace"
    env = {**os.environ, "TMPDIR": str(run / "tmp"), "MPLBACKEND": "Agg",
           "PYTHONDONTWRITEBYTECODE": "1", "LOST_SIGNALS_TRACE": str(trace),
           "LOST_SIGNALS_LINE": str(line), "LOST_SIGNALS_NAME": name,
           "LOST_SIGNALS_FROM": start}
    command = [*COMMAND, *options, "--fmu-dir", str(fmu_dir), "--out", str(run / "out")]
    command[command.index("--stop-time") + 1] = LINES_STOP_TIME
    done = subprocess.run([sys.executable, "-c", LINE_CHILD, *command], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=600)
    counted = trace.with_name("trace.count")
    return {"status": done.returncode, "stderr": done.stderr,
            "where": trace.read_text() if trace.exists() else None,
            "lines": int(counted.read_text()) if counted.exists() else None}


def run_signalled(fmu_dir: Path, scratch: Path, index: int, name: str, delay: float,
                  trace: bool, options: list[str], timeout: float) -> dict:
    """One run of COMMAND sent signal ``name`` ``delay`` s after its output folder appeared:
    its exit status, whether it had ended before, when the signal was sent (time.monotonic)
    and the traced phases [(time, phase)]."""
    run = scratch / str(index)
    out = run / "out"
    (run / "tmp").mkdir(parents=True)
    env = {**os.environ, "TMPDIR": str(run / "tmp"), "MPLBACKEND": "Agg",
           "PYTHONDONTWRITEBYTECODE": "1", "LOST_SIGNALS_TRACE": str(run / "trace")}
    argv = [*COMMAND, *options, "--fmu-dir", str(fmu_dir), "--out", str(out)]
    program = ["-c", TRACED_CHILD] if trace else ["-m", "orchestration.cli"]
    process = subprocess.Popen([sys.executable, *program, *argv], cwd=ROOT, env=env,
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                               stdin=subprocess.DEVNULL)
    deadline = time.monotonic() + timeout
    while not out.exists() and process.poll() is None and time.monotonic() < deadline:
        time.sleep(0.01)
    time.sleep(delay)
    ended_before = process.poll() is not None
    sent = time.monotonic()
    if not ended_before:
        process.send_signal(getattr(signal, name))
    try:
        _, stderr = process.communicate(timeout=timeout)
        status = process.returncode
    except subprocess.TimeoutExpired:
        process.kill()
        _, stderr = process.communicate()
        status = "timeout"
    phases = []
    if trace and (run / "trace").exists():
        for line in (run / "trace").read_text().splitlines():
            at, _, what = line.partition(" ")
            phases.append((float(at), what))
    return {"status": status, "ended_before": ended_before, "sent": sent, "phases": phases,
            "stderr": stderr, "delay": delay, "signal": name}


def phase_at(phases: list[tuple[float, str]], when: float) -> str:
    """The last phase (not the handler's, install's or restore's notes) begun before ``when``,
    with how long after its start."""
    begun = [(at, what) for at, what in phases
             if at <= when and what not in ("install", "restore") and
             not what.startswith("handled")]
    if not begun:
        return "before the checks"
    at, what = begun[-1]
    return f"{what} (+{(when - at) * 1e3:.0f} ms)"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.lost_signals",
                                     description=__doc__.split("\n\n")[0])
    parser.add_argument("--fmu-dir", type=Path, default=DEFAULT_FMU_DIR,
                        help="the project's FMUs (built there if missing)")
    parser.add_argument("--runs", type=int, default=40, help="runs (default 40)")
    parser.add_argument("--delays", type=float, nargs=2, default=(0.0, 2.5),
                        metavar=("LOW", "HIGH"),
                        help="the signal's delay after the output folder appeared, uniform "
                             "in [LOW, HIGH] s (default 0 2.5, the fuzz test's)")
    parser.add_argument("--signal", choices=[*EXPECTED, "both"], default="both",
                        help="the signal sent (default: either, at random)")
    parser.add_argument("--burners", type=int, default=os.cpu_count() or 1,
                        help="busy processes beside the runs (default: one per CPU)")
    parser.add_argument("--blocks", choices=["python", "native"], default="python")
    parser.add_argument("--trace", action="store_true",
                        help="note the phases of each run and where the signal came")
    parser.add_argument("--lines", action="store_true",
                        help="time the signal by the run's line events instead (module doc)")
    parser.add_argument("--line-range", type=int, nargs=2, metavar=("FIRST", "LAST"),
                        help="with --lines: N uniform in [FIRST, LAST] (default: the whole run)")
    parser.add_argument("--from", dest="start", default="run_folder", metavar="FUNCTION",
                        help="with --lines: count from the first call of a function of this "
                             "name (default run_folder: the output folder's claim), e.g. "
                             "close_run, warn_late_blocks, entry_point")
    parser.add_argument("--seed", type=int, default=None)
    parser.add_argument("--timeout", type=float, default=300.0,
                        help="seconds a run may take after its signal (default 300)")
    args = parser.parse_args(argv)
    from orchestration.api import ensure_fmus

    fmu_dir = ensure_fmus(args.fmu_dir)
    chance = random.Random(args.seed)
    options = ["--blocks", args.blocks] if args.blocks != "python" else []
    if args.lines:
        return lines_main(args, fmu_dir, chance, options)
    print(f"{args.runs} runs of timoshenko-cosim {' '.join(COMMAND + options)}, signal "
          f"{args.signal} {args.delays[0]}-{args.delays[1]} s after the output folder appeared, "
          f"{args.burners} busy processes; load average {os.getloadavg()[0]:.1f}")
    statuses: dict[object, int] = {}
    lost = odd = 0
    start = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="lost_signals_") as scratch, \
            burning_cpus(args.burners):
        for index in range(args.runs):
            name = args.signal if args.signal != "both" else chance.choice(sorted(EXPECTED))
            delay = chance.uniform(*args.delays)
            done = run_signalled(fmu_dir, Path(scratch), index, name, delay, args.trace,
                                 options, args.timeout)
            status = done["status"]
            statuses[status] = statuses.get(status, 0) + 1
            where = phase_at(done["phases"], done["sent"]) if args.trace else ""
            if done["ended_before"]:
                verdict = "ended before the signal"
            elif status == EXPECTED[name]:
                verdict = "ok"
            elif status == 0:
                lost += 1
                verdict = "LOST"
            else:
                odd += 1
                verdict = "UNEXPECTED"
            print(f"  run {index + 1:3d}: {name} after {delay:.3f} s, status {status}: {verdict}"
                  + (f"; sent during {where}" if where else ""), flush=True)
            if verdict != "ok" and args.trace:
                for at, what in done["phases"]:
                    print(f"      {(at - done['sent']) * 1e3:+9.1f} ms  {what}")
            if verdict in ("LOST", "UNEXPECTED"):
                print("      stderr: " + done["stderr"].strip()[-400:].replace("\n", "\n      "))
    print(f"{lost} of {args.runs} runs lost their signal, {odd} ended otherwise; statuses "
          + ", ".join(f"{s}: {n}" for s, n in sorted(statuses.items(), key=str))
          + f"; {time.perf_counter() - start:.0f} s, load average {os.getloadavg()[0]:.1f} "
          "at the end")
    return 1 if lost or odd else 0


def lines_main(args, fmu_dir: Path, chance: random.Random, options: list[str]) -> int:
    """--lines: the runs, each sent its signal at one line event (module docstring)."""
    lost = odd = 0
    statuses: dict[object, int] = {}
    with tempfile.TemporaryDirectory(prefix="lost_signals_") as scratch, \
            burning_cpus(args.burners):
        if args.line_range:
            first, last = args.line_range
        else:
            counted = run_at_line(fmu_dir, Path(scratch), 0, "SIGINT", 0, options, args.start)
            if counted["lines"] is None:
                print(f"the counting run failed: {counted['stderr'][-400:]}", file=sys.stderr)
                return 2
            first, last = 1, counted["lines"]
        print(f"{args.runs} short runs (--stop-time {LINES_STOP_TIME}), each sent its signal "
              f"at one line event in [{first}, {last}] from the first call of {args.start}")
        for index in range(1, args.runs + 1):
            name = args.signal if args.signal != "both" else chance.choice(sorted(EXPECTED))
            line = chance.randint(first, last)
            done = run_at_line(fmu_dir, Path(scratch), index, name, line, options, args.start)
            status = done["status"]
            statuses[status] = statuses.get(status, 0) + 1
            if done["where"] is None:
                continue  # the run ended before that line: nothing was sent
            if status == 0:
                lost += 1
            elif status != EXPECTED[name] or "Traceback" in done["stderr"]:
                odd += 1
            else:
                continue
            print(f"  {name} at line event {line}, {done['where']}: status {status}"
                  + (": LOST" if status == 0 else "; stderr: " + done["stderr"].strip()[-300:]),
                  flush=True)
    print(f"{lost} of {args.runs} runs lost their signal, {odd} ended otherwise (or with a "
          "traceback); statuses " + ", ".join(f"{s}: {n}" for s, n in
                                               sorted(statuses.items(), key=str)))
    return 1 if lost or odd else 0


if __name__ == "__main__":
    sys.exit(main())

"""Exit statuses of `fmpy simulate` of every project FMU, many runs, with the CPUs kept busy.

pythonfmu 0.7's library wrote into a freed block while the process exited (see
fmus/status_layer.c, release_at_exit), and glibc aborted the process now and then ("corrupted
double-linked list", status -6), more often under load: 5 of 8 runs of the README's free-arm
command on a loaded machine. This counts, for each FMU of a folder, the runs that exit 0 out of
``--runs``, with ``--burners`` busy processes beside them (default: one per CPU), and shows the
end of stderr of any other exit::

    python -m benchmarks.fmpy_exits                        # build/fmus, 50 runs each, ~12 min
    python -m benchmarks.fmpy_exits --runs 5 --fmu-dir DIR

The plant runs the README's free-arm command (10 s at 1 ms output), the actuator the README's
hysteresis command; the others run 1 s at their defaults. Status 1 on the last line when any
run did not exit 0. tests/fmus/test_fmpy_exits.py runs the same commands a few times.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from .common import ROOT

#: the commands' options after `fmpy simulate FMU` (the README's, for the arm and the actuator)
README_OPTIONS = {
    "TimoshenkoArm": ["--stop-time", "10", "--output-interval", "0.001"],
    "FaultyActuator": ["--input-file", str(ROOT / "examples" / "actuator_hysteresis.csv"),
                       "--stop-time", "6", "--output-interval", "0.01"],
}
OTHER_OPTIONS = ["--stop-time", "1"]
#: a busy process (pure Python: it holds one CPU and allocates nothing)
BURNER = "while True:\n    pass\n"


def fmpy_program() -> str:
    """The `fmpy` console script of this Python's environment (as with the venv active)."""
    script = Path(sys.executable).parent / "fmpy"
    return str(script) if script.exists() else "fmpy"


def simulate_command(fmu: Path, output: Path, stop_time: float | None = None) -> list[str]:
    """`fmpy simulate fmu ... --output-file output`, with the README's options for the arm and
    the actuator; ``stop_time`` shortens the run (a test's)."""
    options = list(README_OPTIONS.get(fmu.stem, OTHER_OPTIONS))
    if stop_time is not None:
        options[options.index("--stop-time") + 1] = repr(stop_time)
    return [fmpy_program(), "simulate", str(fmu), *options, "--output-file", str(output)]


@contextlib.contextmanager
def burning_cpus(count: int):
    """``count`` busy processes running while the block runs (killed at its end)."""
    burners = [subprocess.Popen([sys.executable, "-c", BURNER]) for _ in range(count)]
    try:
        yield burners
    finally:
        for burner in burners:
            burner.kill()
        for burner in burners:
            burner.wait()


def run_once(command: list[str], env: dict[str, str] | None = None,
             timeout: float = 600) -> subprocess.CompletedProcess:
    """One run of ``command``, its output captured."""
    return subprocess.run(command, capture_output=True, text=True, env=env, timeout=timeout)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.fmpy_exits",
                                     description=__doc__.split("\n\n")[0])
    parser.add_argument("--fmu-dir", type=Path, default=ROOT / "build" / "fmus",
                        help="the FMUs (every *.fmu; default build/fmus)")
    parser.add_argument("--runs", type=int, default=50, help="runs of each FMU (default 50)")
    parser.add_argument("--burners", type=int, default=os.cpu_count() or 1,
                        help="busy processes beside the runs (default: one per CPU)")
    args = parser.parse_args(argv)
    fmus = sorted(args.fmu_dir.glob("*.fmu"))
    if not fmus:
        print(f"no FMUs in {args.fmu_dir}: build them (timoshenko-cosim build --native)",
              file=sys.stderr)
        return 2
    print(f"{len(fmus)} FMUs in {args.fmu_dir}, {args.runs} runs each, {args.burners} busy "
          f"processes beside them; load average {os.getloadavg()[0]:.1f} at the start")
    failed = 0
    start = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="fmpy_exits_") as scratch, \
            burning_cpus(args.burners):
        for fmu in fmus:
            statuses: dict[int, int] = {}
            for run in range(args.runs):
                done = run_once(simulate_command(fmu, Path(scratch) / f"{fmu.stem}.csv"))
                statuses[done.returncode] = statuses.get(done.returncode, 0) + 1
                if done.returncode != 0:
                    failed += 1
                    print(f"  {fmu.name} run {run + 1}: exit status {done.returncode}: "
                          f"{done.stderr.strip()[-300:]}")
            print(f"{fmu.name:28s} exit 0 in {statuses.get(0, 0)} of {args.runs} runs"
                  + "".join(f", status {s}: {n}" for s, n in sorted(statuses.items()) if s))
        load = os.getloadavg()[0]
    print(f"{len(fmus) * args.runs - failed} of {len(fmus) * args.runs} runs exited 0 in "
          f"{time.perf_counter() - start:.0f} s; load average {load:.1f} at the end")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())

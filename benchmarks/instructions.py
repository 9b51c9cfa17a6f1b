"""Instruction counts of the paper's run under valgrind's callgrind: repeatable where wall times
drift (+-30 % on a shared 2-core machine), so a few-percent change is seen.

    python -m benchmarks.instructions                        # this checkout
    python -m benchmarks.instructions /path/to/old/checkout  # and another one, alternated

Each checkout needs its own environment in ``.venv`` (``pip install -e .``; the checkout's own
code is imported first, whatever the environment's install points at). For each, the
paper's closed loop runs in a fresh process for two lengths (``--short``, ``--long`` seconds of
simulated time at H = 1 ms); the difference of the two totals over the difference of the step
counts is the cost of one communication step (the FMUs' doSteps, the exchange, the recording
and the master's checks), and the short run's total less its steps is the fixed cost of a fresh
process (interpreter start, imports, reading the system, instantiating the FMUs). The paper's
10 s run costs fixed + 10000 x per step. This is for the pythonfmu blocks: a whole process's
count varies by a few million instructions from run to run, the native blocks' cost of ~500
steps (benchmarks.fmi_layer counts their run by function). Needs valgrind (Debian's package);
takes 1-2 minutes per checkout.
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

STEP = 1e-3
_RUN = ("import os, sys\n"
        "from orchestration import simulate_system\n"
        "native = {'blocks': 'native'} if sys.argv[3] == 'native' else {}  # older checkouts\n"
        "simulate_system('paper', stop_time=float(sys.argv[1]), figures=False,\n"
        "                fmu_dir=sys.argv[2], **native)\n"
        "os._exit(0)\n")
_COLLECTED = re.compile(r"Collected\s*:\s*(\d+)")


def instructions(checkout: Path, stop_time: float, fmu_dir: Path, cache: Path,
                 blocks: str = "python", keep: Path | None = None) -> int:
    """Instructions callgrind counts for one fresh process running the paper to ``stop_time``
    on ``blocks`` ("python" or "native"); callgrind's output copied to ``keep`` if given."""
    with tempfile.TemporaryDirectory(prefix="timoshenko_callgrind_") as folder:
        script = Path(folder) / "run.py"
        script.write_text(_RUN)
        command = ["valgrind", "--tool=callgrind", f"--callgrind-out-file={folder}/out",
                   str(checkout / ".venv" / "bin" / "python"), str(script), repr(stop_time),
                   str(fmu_dir), blocks]
        path = os.pathsep.join([str(checkout), *filter(None, [os.environ.get("PYTHONPATH")])])
        done = subprocess.run(command, cwd=checkout, capture_output=True, text=True,
                              env={**os.environ, "TIMOSHENKO_COSIM_CACHE": str(cache),
                                   "PYTHONPATH": path})
        if keep is not None and done.returncode == 0:
            shutil.copyfile(Path(folder) / "out", keep)
    found = _COLLECTED.search(done.stderr)
    if done.returncode != 0 or found is None:
        sys.exit(f"error: callgrind run failed in {checkout} (exit {done.returncode}):\n"
                 f"{done.stderr[-2000:]}")
    return int(found.group(1))


def build_and_cache(checkout: Path, warm_time: float,
                    blocks: str = "python") -> tuple[Path, Path]:
    """The checkout's FMUs built (with the native twins for ``blocks="native"``) and a cache of
    its own filled by one run of ``warm_time`` s (the extraction, the kernel): (FMU folder,
    cache folder)."""
    fmu_dir = checkout / "build" / "benchmark-fmus"
    native = ["--native"] if blocks == "native" else []
    subprocess.run([str(checkout / ".venv" / "bin" / "python"), "-m", "orchestration.cli",
                    "build", *native, "--out", str(fmu_dir)], cwd=checkout, check=True,
                   capture_output=True)
    cache = Path(tempfile.gettempdir()) / f"timoshenko_callgrind_cache_{os.getpid()}_{checkout.name}"
    instructions(checkout, warm_time, fmu_dir, cache, blocks)
    return fmu_dir, cache


def measure(checkout: Path, short: float, long: float) -> tuple[float, float]:
    """(fixed instructions of a fresh process, instructions per communication step)."""
    fmu_dir, cache = build_and_cache(checkout, short)
    totals = [instructions(checkout, t, fmu_dir, cache) for t in (short, long)]
    shutil.rmtree(cache, ignore_errors=True)
    steps = [round(t / STEP) for t in (short, long)]
    per_step = (totals[1] - totals[0]) / (steps[1] - steps[0])
    return totals[0] - steps[0] * per_step, per_step


def checkouts_parser(description: str, short: float, long: float) -> argparse.ArgumentParser:
    """The options of a callgrind benchmark: other checkouts, the --short and --long runs [s]."""
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("other", nargs="*", type=Path, help="other checkouts to compare")
    parser.add_argument("--short", type=float, default=short,
                        help=f"short run [s] (default {short:g})")
    parser.add_argument("--long", type=float, default=long, help=f"long run [s] (default {long:g})")
    return parser


def valgrind_missing() -> bool:
    """Whether valgrind is missing (then said on stderr)."""
    if shutil.which("valgrind") is not None:
        return False
    print("error: valgrind not found (apt-get install valgrind)", file=sys.stderr)
    return True


def main(argv: list[str] | None = None) -> int:
    args = checkouts_parser(__doc__.split("\n\n")[0], 0.2, 1.2).parse_args(argv)
    if valgrind_missing():
        return 2
    here = Path(__file__).resolve().parents[1]
    rows = []
    for checkout in [here, *[p.resolve() for p in args.other]]:
        fixed, per_step = measure(checkout, args.short, args.long)
        rows.append((checkout, fixed, per_step, fixed + 10000 * per_step))
        print(f"{checkout}: fixed {fixed / 1e6:.1f} M, per step {per_step / 1e3:.1f} k, "
              f"paper 10 s run {rows[-1][3] / 1e9:.3f} G instructions", flush=True)
    for checkout, fixed, per_step, total in rows[1:]:
        print(f"{here.name} / {checkout.name}: per step {rows[0][2] / per_step:.4f}, fixed "
              f"{rows[0][1] / fixed:.4f}, paper 10 s run {rows[0][3] / total:.4f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""The cost of taking the metrics over every communication step: this checkout
against another one (e.g. a worktree of main before the change), alternating.

    python -m benchmarks.metrics_cost OTHER_CHECKOUT [--rounds 7] [--repeat 5]

Each round runs, in one fresh process per checkout (the order swapped every round, so a slow
phase of the machine hits both), the paper's 10 s run ``--repeat`` times on the Python blocks
and on the C twins (``blocks="native"``), each a ``PreparedSystem.simulate`` into an output
folder (signals.csv and profiles.csv written, no figures) as ``run`` does; it records the
process CPU time of each run (``time.process_time``: less disturbed by other load than the
wall time). Per round and kind the ratio new/old of the medians; printed: the median ratio
over the rounds and its range. Each checkout uses its own FMU folder, built by its own code.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parents[1]

_SCRIPT = r"""
import json, sys, tempfile, time, warnings
from orchestration.api import prepare_system
from orchestration.system.builtin import builtin_system
fmu_dir, repeat = sys.argv[1], int(sys.argv[2])
out = {}
for kind, blocks, files in (("python", "python", True), ("native", "native", True),
                            ("native-memory", "native", False)):
    with prepare_system(builtin_system("paper", fmu_dir, 10.0), fmu_dir=fmu_dir,
                        blocks=blocks) as prepared, tempfile.TemporaryDirectory() as folder:
        where = dict(out_dir=folder, overwrite=True) if files else {}
        prepared.simulate(figures=False, **where)  # warm
        times = []
        for _ in range(repeat):
            started = time.process_time()
            prepared.simulate(figures=False, **where)
            times.append(time.process_time() - started)
        out[kind] = times
print(json.dumps(out))
"""


def _environment(checkout: Path) -> dict:
    env = dict(os.environ, PYTHONPATH=str(checkout))
    return env


def _build(checkout: Path, fmu_dir: Path) -> None:
    for extra in ([], ["--native"]):
        subprocess.run([sys.executable, "-m", "orchestration.cli", "build", *extra, "--out",
                        str(fmu_dir)], cwd=checkout, env=_environment(checkout), check=True,
                       capture_output=True)


def _measure(checkout: Path, fmu_dir: Path, repeat: int) -> dict:
    done = subprocess.run([sys.executable, "-c", _SCRIPT, str(fmu_dir), str(repeat)],
                          cwd=checkout, env=_environment(checkout), capture_output=True,
                          text=True, check=True, timeout=900)
    return json.loads(done.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("other", type=Path, help="the other checkout (the old code)")
    parser.add_argument("--rounds", type=int, default=7)
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args(argv)
    checkouts = {"old": args.other.resolve(), "new": HERE}
    with tempfile.TemporaryDirectory() as folder:
        fmu_dirs = {name: Path(folder) / f"fmus-{name}" for name in checkouts}
        for name, checkout in checkouts.items():
            _build(checkout, fmu_dirs[name])
        kinds = ("python", "native", "native-memory")
        ratios: dict[str, list[float]] = {kind: [] for kind in kinds}
        medians: dict[str, dict[str, list[float]]] = {n: {kind: [] for kind in kinds}
                                                      for n in checkouts}
        for round_ in range(args.rounds):
            order = ["old", "new"] if round_ % 2 == 0 else ["new", "old"]
            measured = {name: _measure(checkouts[name], fmu_dirs[name], args.repeat)
                        for name in order}
            for kind in ratios:
                old, new = (statistics.median(measured[n][kind]) for n in ("old", "new"))
                medians["old"][kind].append(old)
                medians["new"][kind].append(new)
                ratios[kind].append(new / old)
            print(f"round {round_ + 1}: " + ", ".join(
                f"{kind} {r[-1]:.3f}" for kind, r in ratios.items()), flush=True)
    for kind, values in ratios.items():
        print(f"{kind:>6} blocks: CPU time new/old = {statistics.median(values):.3f} "
              f"(range {min(values):.3f}-{max(values):.3f} over {len(values)} rounds; medians "
              f"old {statistics.median(medians['old'][kind]) * 1e3:.1f} ms, new "
              f"{statistics.median(medians['new'][kind]) * 1e3:.1f} ms per 10 s run)")
    return 0


if __name__ == "__main__":
    sys.exit(main())

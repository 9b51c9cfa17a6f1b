"""The cost of the late-block check (orchestration/master/latency.py) on the paper's 10 s run.

    python -m benchmarks.late_check [--rounds 7] [--fmu-dir build/benchmark-fmus]

In one process, on the Python blocks and on the C twins (``blocks="native"``): each round runs
the paper's run with the check and without it (``latency.warn_late_blocks`` made a no-op), the
order swapped every round, each a ``PreparedSystem.simulate`` without files, and records the
process CPU time of each run (``time.process_time``) and the time of the check itself (a clock
around ``warn_late_blocks``). Printed per kind: the medians, the ratio with/without of the
medians and the check's own median time and share of the run.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from benchmarks.common import build_fmus, median


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--rounds", type=int, default=7)
    parser.add_argument("--fmu-dir", type=Path, default=Path("build/benchmark-fmus"))
    args = parser.parse_args(argv)

    from orchestration.master import latency
    from orchestration.api import prepare_system
    from orchestration.system.builtin import builtin_system

    fmu_dir = build_fmus(args.fmu_dir)
    if not (fmu_dir / "TimoshenkoArmC.fmu").exists():
        from fmus.native import NATIVE_BLOCKS, build_native

        for name in NATIVE_BLOCKS:
            build_native(name, fmu_dir)
    check = latency.warn_late_blocks
    probe_times: list[float] = []

    def timed(blocks, connections):
        started = time.perf_counter()
        try:
            return check(blocks, connections)
        finally:
            probe_times.append(time.perf_counter() - started)

    for kind in ("python", "native"):
        cpu = {"with": [], "without": []}
        probe_times.clear()
        with prepare_system(builtin_system("paper", fmu_dir, 10.0), fmu_dir=fmu_dir,
                            blocks=kind) as prepared:
            prepared.simulate(figures=False)  # warm
            for round_ in range(args.rounds):
                for variant in (("with", "without") if round_ % 2 == 0 else ("without", "with")):
                    latency.warn_late_blocks = timed if variant == "with" else (
                        lambda blocks, connections: [])
                    started = time.process_time()
                    prepared.simulate(figures=False)
                    cpu[variant].append(time.process_time() - started)
            latency.warn_late_blocks = check
        with_, without = median(cpu["with"]), median(cpu["without"])
        probe = median(probe_times)
        print(f"{kind:7s} CPU with the check {with_:.4f} s, without {without:.4f} s, "
              f"ratio {with_ / without:.4f} (medians of {args.rounds}); the check itself "
              f"{probe * 1e3:.3f} ms = {probe / without:.2%} of the run")


if __name__ == "__main__":
    main()

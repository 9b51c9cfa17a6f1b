"""One memory measurement in a fresh interpreter (run by benchmarks.run, one case per process):

    python -m benchmarks.memory_case CASE --fmu-dir DIR --n-cells N --stop-time T [--tracemalloc]

CASE  imports   only the imports of the other cases (the interpreter's floor)
      oracle    fmus.oracle.run_closed_loop (record_every=10)
      minimal   the co-simulation recording plant.theta only
      signals   the co-simulation recording every signal, no profile   ("profiles off")
      all       the co-simulation recording everything (the default)    ("profiles on")

Prints one JSON line with the peak resident set size (Linux /proc/self/status VmHWM):
``rss_after_imports_bytes`` (VmRSS once everything is imported), then the high-water mark is
reset (``echo 5 > /proc/self/clear_refs``) and ``rss_peak_bytes`` is the peak during the run
(imports included, as they stay resident).  ``ru_maxrss_bytes`` (getrusage RUSAGE_SELF) is kept
for reference only: a child started by Python's subprocess inherits the *parent's* peak in
ru_maxrss (the kernel carries the high-water mark of the pre-exec image over), so it is not a
measure of the case when the parent is bigger.  With --tracemalloc: the peak of the Python
allocations traced from just before the run to its end (numpy buffers included; tracing slows
the run ~10x, so its wall time is not a timing).
"""

from __future__ import annotations

import argparse
import json
import resource
import sys
import time


def _maxrss_bytes() -> int:
    kib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return int(kib * (1 if sys.platform == "darwin" else 1024))


def _status_bytes(field: str) -> int | None:
    """VmRSS / VmHWM of this process [bytes] (Linux), None elsewhere."""
    try:
        with open("/proc/self/status") as status:
            for line in status:
                if line.startswith(field + ":"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return None


def _reset_peak() -> bool:
    try:
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")
        return True
    except OSError:
        return False


def signal_patterns(fmu_dir) -> list[str]:
    """fnmatch patterns naming every non-profile output of the paper system (profiles off)."""
    import re

    from fmpy import read_model_description

    from orchestration.system.builtin import builtin_system

    from benchmarks.steploop import PROFILE_MIN_ELEMENTS

    array = re.compile(r"^(?P<base>.+)\[(?P<index>\d+)\]$")
    patterns = []
    system = builtin_system("paper", fmu_dir)
    for component in system.components:
        md = read_model_description(str(system.fmu_path(component)))
        outputs = [v.name for v in md.modelVariables
                   if v.causality == "output" and v.type == "Real"]
        sizes: dict[str, int] = {}
        for name in outputs:
            match = array.match(name)
            if match:
                sizes[match["base"]] = sizes.get(match["base"], 0) + 1
        for name in outputs:
            match = array.match(name)
            if match is None or sizes[match["base"]] <= PROFILE_MIN_ELEMENTS:
                # fnmatch reads [..] as a character class: escape the brackets
                patterns.append(f"{component.name}." + name.replace("[", "[[]"))
    return patterns


def main(argv=None) -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("case", choices=("imports", "oracle", "minimal", "signals", "all"))
    parser.add_argument("--fmu-dir", required=True)
    parser.add_argument("--n-cells", type=int, default=160)
    parser.add_argument("--stop-time", type=float, default=10.0)
    parser.add_argument("--tracemalloc", action="store_true")
    args = parser.parse_args(argv)

    import numpy  # noqa: F401
    import fmpy  # noqa: F401

    from fmus.oracle import run_closed_loop
    from orchestration import simulate_system
    from orchestration.system.builtin import builtin_system

    record = {"minimal": ["plant.theta"], "all": None}.get(args.case)
    if args.case == "signals":
        record = signal_patterns(args.fmu_dir)
    out = {"case": args.case, "n_cells": args.n_cells, "stop_time": args.stop_time,
           "rss_after_imports_bytes": _status_bytes("VmRSS"),
           "peak_reset": _reset_peak()}
    if args.tracemalloc:
        import tracemalloc
        tracemalloc.start()
    started = time.perf_counter()
    if args.case == "oracle":
        rows = run_closed_loop(stop_time=args.stop_time, n_cells=args.n_cells, record_every=10)
        out["signals_bytes"] = int(rows.nbytes)
    elif args.case != "imports":
        system = builtin_system("paper", args.fmu_dir, args.stop_time)  # no rebuild check
        report = simulate_system(system, fmu_dir=args.fmu_dir, stop_time=args.stop_time,
                                 step=1e-3, output_interval=0.01, profile_interval=0.05,
                                 set={"plant.n_cells": args.n_cells}, record=record,
                                 figures=False)
        result = report.result
        out["signals_bytes"] = int(result.signals.nbytes)
        out["signal_columns"] = len(result.signals.dtype.names) - 1
        out["profiles_bytes"] = int(result.profiles.nbytes) if result.profiles is not None else 0
        out["profile_rows"] = int(len(result.profiles)) if result.profiles is not None else 0
        out["master_wall_s"] = result.wall_time
    out["wall_s"] = time.perf_counter() - started
    if args.tracemalloc:
        out["tracemalloc_peak_bytes"] = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
    out["rss_peak_bytes"] = _status_bytes("VmHWM")
    out["ru_maxrss_bytes"] = _maxrss_bytes()
    if out["rss_peak_bytes"] is None:  # not Linux: fall back on ru_maxrss
        out["rss_peak_bytes"] = out["ru_maxrss_bytes"]
        out["rss_after_imports_bytes"] = out["rss_after_imports_bytes"] or 0
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""How good ``--error-estimate`` is: its estimate of each run's coupling error against the true
error, measured against a converged reference (``benchmarks.accuracy``'s).

    python -m benchmarks.error_estimate                         # paper and baseline, 10 s
    python -m benchmarks.error_estimate --systems paper --stop-time 2

For each system (native blocks), in this one process: the Gauss-Seidel reference of
``benchmarks.accuracy`` (runs at 125 us ... on the 2 ms grid, Richardson-extrapolated), then,
for gauss-seidel and jacobi, held and with ``--extrapolation 1``, at H = 2, 1, 0.5, 0.25 ms,
a run with ``error_estimate`` (recorded on the same 2 ms grid) and per signal (theta, the tip
deflection): the estimate, the true error max |y_H - ref|, their ratio, and the ratio the
estimate would have with p = 2 (F = 4/3 instead of 2), and the companion's wall time against the
run's. Then what the option costs: the paper's 10 s run at 1 ms through ``simulate_system``
with and without ``error_estimate``, alternated ``--repeat`` times, pythonfmu blocks
(``--cost-blocks``), the ratio of the medians. Saved as JSON (``benchmarks/results/error_estimate.json`` or
``--json PATH``).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from benchmarks.accuracy import SIGNALS, TABLE_STEPS, VARIANTS, reference
from benchmarks.common import DEFAULT_FMU_DIR, RESULTS_DIR, environment, median
from benchmarks.native import native_fmus
from tests.support.convergence import common_grid, error_against

#: the factor of p = 2 (the order the estimate could assume instead of 1)
SECOND_ORDER_FACTOR = 4.0 / 3.0


def measure(fmu_dir: Path, system: str, stop_time: float, grid_step: float, runs: int) -> dict:
    """Every variant at every TABLE_STEP: estimate, true error and ratio per SIGNAL."""
    from orchestration import SimulationError, simulate_system
    from orchestration.results.error_estimate import FACTOR

    ref = reference(fmu_dir, system, "gauss-seidel", stop_time, grid_step, runs)
    out = {"reference_error": {name: ref[name].error_estimate for name in SIGNALS}, "rows": []}
    for variant, (algorithm, extrapolation) in VARIANTS.items():
        for h in TABLE_STEPS:
            row = {"variant": variant, "step_s": h}
            try:
                report = simulate_system(system, fmu_dir=fmu_dir, blocks="native", figures=False,
                                         step=h, stop_time=stop_time, algorithm=algorithm,
                                         extrapolation=extrapolation,
                                         output_interval=grid_step, error_estimate=True)
            except SimulationError as error:
                row["diverged"] = str(error).splitlines()[0]
                out["rows"].append(row)
                continue
            estimate = report.error_estimate
            if not estimate.available:
                row["missing"] = estimate.missing
                out["rows"].append(row)
                continue
            signals = report.result.signals
            common_grid([ref["time"], signals["time"]])
            row["companion_over_run"] = estimate.companion_wall_time / report.result.wall_time
            for name in SIGNALS:
                true = error_against(signals[name], ref[name].values, ref["time"])
                guess = estimate.signals[name]
                row[name] = {"estimate": guess.estimate, "estimate_at_s": guess.at_time,
                             "true": true.max_abs, "true_at_s": true.at_time,
                             "ratio": guess.estimate / true.max_abs,
                             "ratio_p2": guess.estimate / FACTOR * SECOND_ORDER_FACTOR
                             / true.max_abs}
            out["rows"].append(row)
    return out


def cost(fmu_dir: Path, blocks: str, repeat: int, stop_time: float) -> dict:
    """Wall times [s] of the paper's run with and without ``error_estimate``, alternated."""
    import time

    from orchestration import simulate_system

    walls = {False: [], True: []}
    for _ in range(repeat):
        for on in (False, True):
            started = time.perf_counter()
            simulate_system("paper", fmu_dir=fmu_dir, blocks=blocks, figures=False,
                            stop_time=stop_time, error_estimate=on)
            walls[on].append(time.perf_counter() - started)
    off, on = median(walls[False]), median(walls[True])
    return {"blocks": blocks, "without_s": off, "with_s": on, "ratio": on / off,
            "walls": {str(k): v for k, v in walls.items()}}


def print_rows(system: str, measured: dict) -> None:
    refs = ", ".join(f"{n} {e:.1e}" for n, e in measured["reference_error"].items())
    print(f"\n{system}: estimate / true error (reference good to {refs})")
    print(f"  {'algorithm':<30}{'H [ms]':>7}  {'theta est':>9} {'true':>9} {'ratio':>5} "
          f"{'(p=2)':>5}  {'tip est':>9} {'true':>9} {'ratio':>5} {'(p=2)':>5}  {'companion/run':>13}")
    for row in measured["rows"]:
        head = f"  {row['variant']:<30}{row['step_s'] * 1e3:>7g}"
        if "diverged" in row or "missing" in row:
            print(f"{head}  {row.get('diverged') or row['missing']}")
            continue
        cells = "  ".join(f"{row[n]['estimate']:9.2e} {row[n]['true']:9.2e} "
                          f"{row[n]['ratio']:5.2f} {row[n]['ratio_p2']:5.2f}" for n in SIGNALS)
        print(f"{head}  {cells}  {row['companion_over_run']:13.2f}")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--systems", nargs="+", default=["paper", "baseline"])
    parser.add_argument("--stop-time", type=float, default=10.0)
    parser.add_argument("--grid", type=float, default=TABLE_STEPS[0],
                        help="the recording grid [s] (default the coarsest step, 2 ms)")
    parser.add_argument("--reference-runs", type=int, default=6)
    parser.add_argument("--repeat", type=int, default=3, help="alternated rounds of the cost")
    parser.add_argument("--cost-blocks", choices=("python", "native"), default="python")
    parser.add_argument("--fmu-dir", type=Path, default=DEFAULT_FMU_DIR)
    parser.add_argument("--json", type=Path, default=RESULTS_DIR / "error_estimate.json")
    args = parser.parse_args(argv)
    fmu_dir = native_fmus(args.fmu_dir)
    results = {"environment": environment(), "stop_time_s": args.stop_time}
    for system in args.systems:
        results[system] = measure(fmu_dir, system, args.stop_time, args.grid, args.reference_runs)
        print_rows(system, results[system])
    results["cost"] = cost(fmu_dir, args.cost_blocks, args.repeat, args.stop_time)
    c = results["cost"]
    print(f"\ncost ({args.cost_blocks} blocks, paper, {args.stop_time:g} s at 1 ms, medians of "
          f"{args.repeat} alternated): {c['without_s']:.3f} s without, {c['with_s']:.3f} s with "
          f"--error-estimate: {c['ratio']:.2f}x")
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(results, indent=2) + "\n")
    print(f"\nsaved {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Sweep throughput: points per minute with 1 and 2 (or more) local worker processes, and
optionally on a Dask LocalCluster.

    python -m benchmarks.sweep_throughput                     # 8 points of 10 s, 1 and 2 workers
    python -m benchmarks.sweep_throughput --points 4 --stop-time 2 --workers 1 2 4 --dask
    python -m benchmarks.sweep_throughput --blocks native --points 120 --workers 2

Each measurement is a fresh sweep (empty output folder) of the paper's closed loop over a grid
of the tip-force effectiveness, timed end to end: worker start-up, every full co-simulation
through the FMUs and the row-by-row writing of the table (no figure). Printed and saved as JSON
(benchmarks/results/sweep_throughput.json, or --json PATH).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import tempfile
import time
from pathlib import Path

from benchmarks.common import DEFAULT_FMU_DIR, RESULTS_DIR, build_fmus, environment
from orchestration.sweep import parse_spec, read_table, run_sweep


def _spec(points: int, stop_time: float, blocks: str = "python"):
    values = [round(0.1 + 0.9 * i / max(points - 1, 1), 6) for i in range(points)]
    return parse_spec({"system": "paper", "stop_time": stop_time, "blocks": blocks,
                       "parameters": {"actuator.tip_force_effectiveness": values},
                       "set": {"actuator.tip_force_failure_time": min(1.0, stop_time / 2)}})


def measure(points: int, stop_time: float, fmu_dir: Path, workers: int | None = None,
            scheduler=None, blocks: str = "python") -> dict:
    spec = _spec(points, stop_time, blocks)
    out = Path(tempfile.mkdtemp(prefix="sweep-bench-"))
    try:
        start, cpu = time.perf_counter(), time.process_time()
        report = run_sweep(spec, out, fmu_dir=fmu_dir, workers=workers, scheduler=scheduler,
                           figures=False, progress=False)
        wall, cpu = time.perf_counter() - start, time.process_time() - cpu
        rows = read_table(report.table)
    finally:
        shutil.rmtree(out, ignore_errors=True)
    run_times = [r["wall_time_s"] for r in rows if r.get("wall_time_s") is not None]
    return {"workers": workers, "dask": scheduler is not None, "points": points,
            "stop_time_s": stop_time, "ok": report.ok, "failed": report.failed,
            "wall_time_s": wall, "points_per_minute": points / wall * 60.0,
            "median_run_wall_time_s": statistics.median(run_times) if run_times else None,
            # what the runs themselves take of the workers' time, and the parent's own CPU
            # (checks, the table, the pool): the rest is starting workers and waiting
            "runs_share_of_worker_time": (sum(run_times) / (wall * (workers or 1))
                                          if run_times else None),
            "parent_cpu_s": cpu,
            # other work on the machine slows the workers down: the 1-minute load after the run
            "load_average_1min_after": os.getloadavg()[0]}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--points", type=int, default=8, help="points per sweep (default 8)")
    parser.add_argument("--stop-time", type=float, default=10.0, help="simulated time [s] (10)")
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2],
                        help="local worker counts to measure (default 1 2)")
    parser.add_argument("--dask", action="store_true",
                        help="also measure a dask.distributed LocalCluster of the largest count")
    parser.add_argument("--blocks", choices=("python", "native"), default="python",
                        help="the block set of the runs (native: the C twins, built here)")
    parser.add_argument("--fmu-dir", type=Path, default=DEFAULT_FMU_DIR)
    parser.add_argument("--json", type=Path, default=RESULTS_DIR / "sweep_throughput.json")
    args = parser.parse_args(argv)

    if args.blocks == "native":
        from benchmarks.native import native_fmus

        fmu_dir = native_fmus(args.fmu_dir)
    else:
        fmu_dir = build_fmus(args.fmu_dir)
    env = environment()  # before the runs: its load average is the machine's, not ours
    results = []
    for workers in args.workers:
        result = measure(args.points, args.stop_time, fmu_dir, workers=workers,
                         blocks=args.blocks)
        results.append(result)
        print(f"{workers} worker(s): {result['points_per_minute']:6.1f} points/min "
              f"({result['points']} points of {args.stop_time:g} s in {result['wall_time_s']:.1f} s,"
              f" median run {result['median_run_wall_time_s']:.3f} s; the runs "
              f"{result['runs_share_of_worker_time']:.0%} of the workers' time, the parent "
              f"{result['parent_cpu_s']:.1f} s CPU)", flush=True)
    if args.dask:
        from distributed import LocalCluster

        n = max(args.workers)
        with LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                          dashboard_address=None) as cluster:
            result = measure(args.points, args.stop_time, fmu_dir,
                             scheduler=cluster.scheduler_address, blocks=args.blocks)
        result["workers"] = n
        results.append(result)
        print(f"dask LocalCluster, {n} worker(s): {result['points_per_minute']:6.1f} points/min "
              f"({result['wall_time_s']:.1f} s)", flush=True)
    base = results[0]["points_per_minute"]
    for result in results:
        result["speedup_vs_first"] = result["points_per_minute"] / base
    record = {"benchmark": "sweep_throughput", "environment": env,
              "settings": {"points": args.points, "stop_time_s": args.stop_time,
                           "blocks": args.blocks,
                           "cpus": os.cpu_count()},
              "results": results}
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(record, indent=2) + "\n")
    print(f"saved {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

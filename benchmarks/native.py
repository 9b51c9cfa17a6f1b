"""The native edition measured: the all-C loop against the pythonfmu loop and against the
monolithic C loop of the same cores, where the milliseconds go, and the scaling with N.

    python -m benchmarks.native                       # everything, ~1 min on 2 cores
    python -m benchmarks.native --only paper monolithic --repeat 9

Sections (all in this one process, pinned to one CPU with the monolithic runs it starts
(``--no-pin``: not), runs interleaved so that a slow phase of the machine hits both sides;
medians of ``--repeat`` runs, min-max shown):

* ``paper``: the paper's 10 s run (1 ms, N = 40, recording every 0.01 s / 0.05 s) through the
  project's master, ``blocks="native"`` (the C FMUs) beside the pythonfmu blocks: the master's
  ``wall_time`` (loading, instantiating, the steps, the recording) and the whole
  ``simulate_system`` call, the ratio pythonfmu / native, and theta(10 s) of both.
* ``monolithic``: ``benchmarks/native_monolithic.c`` (the cores coupled in one C loop, no FMI,
  the same schedule and recording) compiled with the native FMUs' flags: the physical limit,
  timed on warm runs (each round: a run, then the runs timed, in one process).
  The ratio native co-simulation / monolithic, on the wall time and on the loop alone (the
  co-simulation's 10 s run minus its 1-step run, i.e. without the setup), for runs alone
  (each loads its FMUs) and for runs of a prepared system (``api.prepare_system``: the FMUs
  loaded once; each run instantiates, initializes, steps, records and frees its blocks).
* ``profile``: the native run's milliseconds: setup (a 1-step run), the steps (a run that
  records only its ends), the recording (the rest), each block's FMI calls (``time_calls``).
* ``scaling``: the native plant with N = 40 ... 2560 cells at 1 ms in the paper's loop, and the
  monolithic loop at the same N: wall seconds per simulated second (the native run without its
  setup; the fastest of the runs), the Verlet substeps per step, the local growth exponent
  between neighbouring N and the fit over the grid.

``python -m benchmarks.sweep_throughput --blocks native`` measures sweeps of native runs.
Saved as JSON (``benchmarks/results/native.json`` or ``--json PATH``).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from benchmarks.common import (DEFAULT_FMU_DIR, RESULTS_DIR, ROOT, build_fmus, environment,
                               loglog_exponent, median, stats)

SECTIONS = ("paper", "monolithic", "profile", "scaling")
SCALING_CELLS = (40, 80, 160, 320, 640, 1280, 2560)
STOP_TIME, STEP = 10.0, 1e-3
#: monolithic runs timed per round, after a first one in the same process that is not
MONOLITHIC_WARM_RUNS = 2


def native_fmus(fmu_dir: Path) -> Path:
    """The pythonfmu FMUs and every native twin in ``fmu_dir`` (built when missing or old)."""
    from fmus.native import NATIVE_BLOCKS

    build_fmus(fmu_dir)
    twins = [fmu_dir / f"{identifier}.fmu" for identifier in NATIVE_BLOCKS]
    newest = max(p.stat().st_mtime for p in (ROOT / "native").rglob("*.[ch]"))
    if not all(t.is_file() and t.stat().st_mtime >= newest for t in twins):
        subprocess.run([sys.executable, "-m", "orchestration.cli", "build", "--native", "--out",
                        str(fmu_dir)], cwd=ROOT, check=True, capture_output=True)
    return fmu_dir


def paper_run(fmu_dir: Path, blocks: str, stop_time: float = STOP_TIME, prepared=None,
              **options) -> dict:
    """One run of the paper's loop: the master's wall time, the call's, theta at the end;
    through ``prepared`` (``api.prepare_system``: the FMUs loaded already) where given."""
    from orchestration.api import simulate_system
    from orchestration.system.builtin import builtin_system

    started, cpu = time.perf_counter(), time.process_time()
    if prepared is None:
        system = builtin_system("paper", fmu_dir, stop_time)
        report = simulate_system(system, fmu_dir=fmu_dir, blocks=blocks, figures=False,
                                 stop_time=stop_time, step=STEP, **options)
    else:
        report = prepared.simulate(figures=False, stop_time=stop_time, step=STEP, **options)
    return {"wall_s": report.result.wall_time, "call_s": time.perf_counter() - started,
            "cpu_s": time.process_time() - cpu,
            "theta_end": float(report.result.signals["plant.theta"][-1]), "report": report}


def section_paper(fmu_dir: Path, repeat: int) -> dict:
    runs = {"native": [], "python": []}
    for _ in range(repeat):
        for blocks in runs:
            runs[blocks].append(paper_run(fmu_dir, blocks))
    out = {blocks: {key: stats([r[key] for r in rs]) for key in ("wall_s", "call_s", "cpu_s")}
           for blocks, rs in runs.items()}
    for blocks in runs:
        out[blocks]["theta_end"] = runs[blocks][0]["theta_end"]
    native_wall, python_wall = out["native"]["wall_s"]["median"], out["python"]["wall_s"]["median"]
    out["ratio_python_over_native"] = python_wall / native_wall
    out["ratio_cpu"] = out["python"]["cpu_s"]["median"] / out["native"]["cpu_s"]["median"]
    out["theta_end_difference"] = abs(out["python"]["theta_end"] - out["native"]["theta_end"])
    return out


def monolithic_binary(out_dir: Path) -> Path:
    """benchmarks/native_monolithic.c and the cores compiled with the native FMUs' flags."""
    from fmus.native import CFLAGS

    flags = [f for f in CFLAGS if f not in ("-fPIC", "-shared") and not f.startswith("-fvis")]
    sources = [ROOT / "benchmarks" / "native_monolithic.c",
               *sorted((ROOT / "native").glob("*/*_core.c")),
               ROOT / "native" / "common" / "python_repr.c"]  # the cores' messages' repr
    includes = [f"-I{folder}" for folder in sorted({s.parent for s in sources[1:]})]
    binary = out_dir / "native_monolithic"
    subprocess.run(["gcc", *flags, *includes, "-o", str(binary), *map(str, sources), "-lm"],
                   check=True, capture_output=True, text=True)
    return binary


def monolithic_runs(binary: Path, repeat: int, stop_time: float = STOP_TIME, n_cells: int = 40,
                    law: int = 0) -> list[tuple[float, float]]:
    """(wall s, theta at the end) of ``repeat`` runs of the monolithic loop."""
    from fmus.actuator.backlash import PAPER_CHANNELS

    channels = [str(x) for c in PAPER_CHANNELS for x in (c.slope, c.right_crossing,
                                                          c.left_crossing, c.failure_time,
                                                          c.effectiveness)]
    done = subprocess.run([str(binary), str(repeat), repr(stop_time), repr(STEP), str(n_cells),
                           str(law), *channels], check=True, capture_output=True, text=True)
    return [(int(ns) * 1e-9, float(theta)) for ns, theta in
            (line.split() for line in done.stdout.splitlines())]


def section_monolithic(fmu_dir: Path, repeat: int) -> dict:
    """The monolithic loop against the native co-simulation, each run alone ("cold": loading
    the FMUs included) and through a prepared system ("prepared": the FMUs loaded once, each
    run instantiating, initializing, stepping, recording and freeing its blocks)."""
    from orchestration.api import prepare_system
    from orchestration.system.builtin import builtin_system

    with tempfile.TemporaryDirectory(prefix="native-monolithic-") as folder, \
            prepare_system(builtin_system("paper", fmu_dir), fmu_dir=fmu_dir,
                           blocks="native") as prepared:
        binary = monolithic_binary(Path(folder))
        paper_run(fmu_dir, "native", prepared=prepared)  # loads the FMUs
        mono = []
        runs: dict[str, list] = {"cold": [], "cold_setup": [], "prepared": [],
                                 "prepared_setup": []}
        for _ in range(repeat):
            # warm runs, as the co-simulation's are (runs of a long-lived process): the first
            # run of a new process pays its page faults and cold caches, 6-11 ms here
            mono += monolithic_runs(binary, 1 + MONOLITHIC_WARM_RUNS)[1:]
            for kind in ("cold", "prepared"):
                use = prepared if kind == "prepared" else None
                runs[kind].append(paper_run(fmu_dir, "native", prepared=use))
                runs[f"{kind}_setup"].append(
                    paper_run(fmu_dir, "native", stop_time=STEP, prepared=use)["wall_s"])
    mono_wall = stats([w for w, _ in mono])
    out = {"monolithic_wall_s": mono_wall, "theta_end_monolithic": mono[0][1]}
    for kind in ("cold", "prepared"):
        wall = stats([r["wall_s"] for r in runs[kind]])
        loop = stats([r["wall_s"] - s for r, s in zip(runs[kind], runs[f"{kind}_setup"])])
        out[kind] = {"wall_s": wall, "call_s": stats([r["call_s"] for r in runs[kind]]),
                     "setup_s": stats(runs[f"{kind}_setup"]), "loop_s": loop,
                     "ratio_over_monolithic": wall["median"] / mono_wall["median"],
                     "ratio_loop_over_monolithic": loop["median"] / mono_wall["median"],
                     "theta_end": runs[kind][0]["theta_end"]}
    return out


def section_profile(fmu_dir: Path, repeat: int) -> dict:
    """Where the native run's milliseconds go (medians over ``repeat`` runs of each kind): the
    setup (a 1-step run), the steps (a run recording only its first and last point), the
    recording (the default run less that), and each block's FMI calls (a ``time_calls`` run:
    a clock read around each call, which adds its own ~50 ns a call)."""
    kinds = {"total": {}, "setup": {"stop_time": STEP},
             "steps": {"output_interval": STOP_TIME, "profile_interval": STOP_TIME},
             "timed": {"time_calls": True}}
    walls: dict[str, list[float]] = {kind: [] for kind in kinds}
    calls: dict[str, list[float]] = {}
    for _ in range(repeat):
        for kind, options in kinds.items():
            run = paper_run(fmu_dir, "native", **options)
            walls[kind].append(run["wall_s"])
            if kind == "timed":
                sums: dict[str, float] = {}
                for component, call, seconds in run["report"].result.call_times:
                    key = f"{component} {call.split('[')[0]}"
                    sums[key] = sums.get(key, 0.0) + seconds
                for key, seconds in sums.items():
                    calls.setdefault(key, []).append(seconds)
    wall = {kind: median(values) for kind, values in walls.items()}
    fmu_calls = {key: median(v) for key, v in calls.items() if not key.startswith("master")}
    return {"wall_s": wall, "setup_s": wall["setup"], "steps_s": wall["steps"] - wall["setup"],
            "recording_s": wall["total"] - wall["steps"], "timed_fmu_calls_s": fmu_calls,
            "timed_fmu_calls_total_s": sum(fmu_calls.values()),
            "timed_python_recording_s": median(calls.get("master recording", [0.0]))}


def section_scaling(fmu_dir: Path, repeat: int, cells=SCALING_CELLS) -> dict:
    """Wall seconds per simulated second over N: the native loop without its setup, and the
    monolithic C loop; the fastest of ``repeat`` runs (the least disturbed by other load)."""
    from fmus.plant.arm import ArmModel, ArmParameters

    rows = []
    with tempfile.TemporaryDirectory(prefix="native-monolithic-") as folder:
        binary = monolithic_binary(Path(folder))
        for n in cells:
            stop_time = max(0.5, min(STOP_TIME, 10.0 * 40 / n))  # ~the same work per run
            options = {"set": {"plant.n_cells": n}}
            runs, setups = [], []
            for _ in range(repeat):
                runs.append(paper_run(fmu_dir, "native", stop_time, **options)["wall_s"])
                setups.append(paper_run(fmu_dir, "native", STEP, **options)["wall_s"])
            # the fastest run less the fastest setup (a difference of two disturbed runs
            # is not disturbed the less for being the smallest)
            loops = [(min(runs) - min(setups)) / (stop_time - STEP)]
            mono = [wall / stop_time for wall, _ in
                    monolithic_runs(binary, repeat, stop_time=stop_time, n_cells=n)]
            substeps = math.ceil(STEP / ArmModel(ArmParameters(), n).stable_step())
            rows.append({"n_cells": n, "stop_time_s": stop_time, "substeps_per_step": substeps,
                         "wall_per_simulated_s": stats(loops), "runs_s": runs,
                         "setups_s": setups,
                         "monolithic_per_simulated_s": stats(mono)})
    out = {"rows": rows}
    for key in ("wall_per_simulated_s", "monolithic_per_simulated_s"):
        costs = [r[key]["min"] for r in rows]
        for previous, row, cost in zip(rows, rows[1:], costs[1:]):
            growth = math.log(cost / previous[key]["min"])
            row.setdefault("local_exponent", {})[key] = growth / math.log(row["n_cells"]
                                                                          / previous["n_cells"])
        out[f"exponent_all_{key}"] = loglog_exponent([r["n_cells"] for r in rows], costs)
    return out


def _ms(value: float) -> str:
    return f"{value * 1e3:7.2f} ms"


def _range(entry: dict) -> str:
    return f"{_ms(entry['median'])} ({entry['min'] * 1e3:.1f}-{entry['max'] * 1e3:.1f})"


def report(results: dict) -> None:
    if "paper" in results:
        p = results["paper"]
        print("paper 10 s run, 1 ms, N = 40, through the project's master:")
        print(f"  native blocks    wall {_range(p['native']['wall_s'])}   whole call "
              f"{_ms(p['native']['call_s']['median'])}")
        print(f"  pythonfmu blocks wall {_range(p['python']['wall_s'])}   whole call "
              f"{_ms(p['python']['call_s']['median'])}")
        print(f"  pythonfmu / native: {p['ratio_python_over_native']:.1f}x wall, "
              f"{p['ratio_cpu']:.1f}x CPU; |theta_py - theta_c|(10 s) = "
              f"{p['theta_end_difference']:.2e} rad")
    if "monolithic" in results:
        m = results["monolithic"]
        print("monolithic C loop of the same cores (no FMI) against the native co-simulation:")
        print(f"  monolithic {_range(m['monolithic_wall_s'])}, theta(10 s) "
              f"{m['theta_end_monolithic']!r}")
        for kind, what in (("cold", "each run alone (loading its FMUs)"),
                           ("prepared", "a prepared system (FMUs loaded once)")):
            c = m[kind]
            print(f"  co-simulation, {what}: {_range(c['wall_s'])} = setup "
                  f"{_ms(c['setup_s']['median'])} + loop {_ms(c['loop_s']['median'])}; whole "
                  f"call {_ms(c['call_s']['median'])}")
            print(f"    / monolithic: {c['ratio_over_monolithic']:.2f}x (the loop alone "
                  f"{c['ratio_loop_over_monolithic']:.2f}x); theta(10 s) {c['theta_end']!r}")
    if "profile" in results:
        f = results["profile"]
        print(f"where the native run's {_ms(f['wall_s']['total'])} go: setup {_ms(f['setup_s'])}, "
              f"the steps {_ms(f['steps_s'])}, the recording (in the kernel) "
              f"{_ms(f['recording_s'])}")
        print(f"  a timed run ({_ms(f['wall_s']['timed'])}, the recording in Python "
              f"{_ms(f['timed_python_recording_s'])}): FMI calls in the loop "
              f"{_ms(f['timed_fmu_calls_total_s'])}")
        for key, seconds in sorted(f["timed_fmu_calls_s"].items(), key=lambda kv: -kv[1]):
            print(f"    {key:28s} {_ms(seconds)}")
    if "scaling" in results:
        s = results["scaling"]
        print("scaling with N (1 ms; ms of wall time per simulated s, fastest run; the native "
              "loop without its setup, the monolithic C loop; exponents from the previous N):")
        for row in s["rows"]:
            local = row.get("local_exponent", {})
            print(f"  N = {row['n_cells']:5d}: {row['substeps_per_step']:3d} substeps/step, "
                  f"native {row['wall_per_simulated_s']['min'] * 1e3:8.2f}"
                  + (f" (N^{local['wall_per_simulated_s']:.2f})" if local else " " * 9)
                  + f", monolithic {row['monolithic_per_simulated_s']['min'] * 1e3:8.2f}"
                  + (f" (N^{local['monolithic_per_simulated_s']:.2f})" if local else ""))
        print(f"  fit over all N: native ~ N^{s['exponent_all_wall_per_simulated_s']:.2f}, "
              f"monolithic ~ N^{s['exponent_all_monolithic_per_simulated_s']:.2f}")


def pin_to_one_cpu() -> int | None:
    """Pin this process, and so the monolithic runs it starts, to the lowest CPU it may use
    (None where it cannot): the co-simulation and the monolithic loop then run on the same CPU.
    Their ratio is the robust number: this machine's CPUs change speed by up to 1.7x between
    minutes and between the two CPUs (both sides slow down together when pinned; unpinned,
    the monolithic subprocess was measured at 6.4 or 10.4 ms within one minute)."""
    try:
        cpu = min(os.sched_getaffinity(0))
        os.sched_setaffinity(0, {cpu})
    except (AttributeError, OSError, ValueError):
        return None
    return cpu


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--only", nargs="+", choices=SECTIONS, default=list(SECTIONS))
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--fmu-dir", type=Path, default=DEFAULT_FMU_DIR)
    parser.add_argument("--json", type=Path, default=RESULTS_DIR / "native.json")
    parser.add_argument("--no-pin", action="store_true",
                        help="do not pin this process and the monolithic runs to one CPU")
    args = parser.parse_args(argv)
    pinned = None if args.no_pin else pin_to_one_cpu()
    fmu_dir = native_fmus(args.fmu_dir)
    record = {"benchmark": "native", "environment": environment(), "repeat": args.repeat,
              "pinned_cpu": pinned}
    paper_run(fmu_dir, "native")  # warm: the kernel, the extracted FMUs, the imports
    paper_run(fmu_dir, "python")
    sections = {"paper": section_paper, "monolithic": section_monolithic,
                "profile": section_profile, "scaling": section_scaling}
    for name in args.only:
        record[name] = sections[name](fmu_dir, args.repeat)
        report({name: record[name]})
    record["environment"]["load_average_end"] = list(os.getloadavg())
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(record, indent=2, default=str) + "\n")
    print(f"saved {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

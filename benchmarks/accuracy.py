"""The coupling error of today's master algorithms against a converged reference.

    python -m benchmarks.accuracy                         # paper and baseline, 10 s, ~20 s
    python -m benchmarks.accuracy --systems paper --stop-time 1 --repeat 1

For each system (native blocks: fine steps are cheap), in this one process:

* the reference: Gauss-Seidel runs at 0.25 ms / 2, / 4, ... (``--reference-runs``), recorded on
  the common grid of the coarsest step of the table (2 ms), Richardson-extrapolated removing
  the H and H^2 terms (``tests/support/convergence.py``); its own error estimate is the
  difference of the last two extrapolants. The same from Jacobi runs is a second reference, made
  independently: the two must agree to within their estimates.
* how the reference converges: per Richardson level, max |difference| of neighbouring entries
  (level 0: the runs themselves). A level that gains falls faster than the one below it.
* the table: for gauss-seidel and jacobi, each holding the exchanged values and with input
  extrapolation (``--extrapolation 1``), at H = 2, 1, 0.5, 0.25 ms, max |theta - theta_ref|
  [rad] and max |gamma_tip - ref| [m] (the plant's tip deflection gamma(s)), where each is
  largest, the observed order between neighbouring steps, and the wall time of the
  ``simulate_system`` call (median of ``--repeat``, the variants alternated); then how well
  each signal's reference is known (the larger of its estimate and the distance to Jacobi's)
  against the smallest error it measures.
* the sign changes per step of the sliding variables controller.varpi[1..3], whose sgn the
  baseline law samples at the communication points (``sign_switches``).

Saved as JSON (``benchmarks/results/accuracy.json`` or ``--json PATH``).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from benchmarks.common import DEFAULT_FMU_DIR, RESULTS_DIR, environment, median
from benchmarks.native import native_fmus
from tests.support.convergence import common_grid, error_against, observed_orders, richardson

#: the steps of the table [s], coarse first (each the previous / 2)
TABLE_STEPS = (2e-3, 1e-3, 5e-4, 2.5e-4)
ALGORITHM_NAMES = ("gauss-seidel", "jacobi")
#: the rows of the table: (algorithm, input extrapolation), by their name in it
VARIANTS = {**{name: (name, 0) for name in ALGORITHM_NAMES},
            **{f"{name} --extrapolation 1": (name, 1) for name in ALGORITHM_NAMES}}
#: the signals compared: the hub angle [rad] and the tip deflection gamma(s) [m]
SIGNALS = ("plant.theta", "plant.gamma_tip")
#: the steps [s] at which sign_switches counts the sliding variables' sign changes
CHATTER_STEPS = (1e-3, 2.5e-4, 6.25e-5)
#: the error terms the reference's Richardson levels remove: H (the zero-order hold), H^2
REFERENCE_ORDERS = (1, 2)


def run_signals(fmu_dir: Path, system: str, step: float, algorithm: str, stop_time: float,
                output_interval: float, extrapolation: int = 0) -> dict:
    """One native run: its recording times [s], the SIGNALS and the call's wall time [s]; or
    ``{"diverged": message}`` where the master stopped it."""
    from orchestration import SimulationError, simulate_system

    started = time.perf_counter()
    try:
        report = simulate_system(system, fmu_dir=fmu_dir, blocks="native", figures=False,
                                 step=step, stop_time=stop_time, algorithm=algorithm,
                                 output_interval=output_interval, extrapolation=extrapolation)
    except SimulationError as error:
        return {"diverged": str(error).splitlines()[0]}
    wall = time.perf_counter() - started
    signals = report.result.signals
    return {"time": np.asarray(signals["time"]), "wall_s": wall,
            **{name: np.asarray(signals[name]) for name in SIGNALS}}


def reference(fmu_dir: Path, system: str, algorithm: str, stop_time: float, grid_step: float,
              runs: int) -> dict:
    """The Richardson reference of every SIGNAL from ``runs`` runs at TABLE_STEPS[-1] / 2^k."""
    steps = [TABLE_STEPS[-1] / 2 ** k for k in range(1, runs + 1)]
    results = [run_signals(fmu_dir, system, h, algorithm, stop_time, grid_step) for h in steps]
    for h, r in zip(steps, results):
        if "diverged" in r:
            raise SystemExit(f"accuracy: the reference run of {system} with {algorithm} at "
                             f"H = {h:g} s diverged: {r['diverged']}")
    times = common_grid([r["time"] for r in results])
    return {"time": times, "steps": steps, "wall_s": sum(r["wall_s"] for r in results),
            **{name: richardson([r[name] for r in results], steps, REFERENCE_ORDERS)
               for name in SIGNALS}}


def table(fmu_dir: Path, system: str, ref: dict, stop_time: float, grid_step: float,
          repeat: int) -> dict:
    """Every variant (VARIANTS) at every TABLE_STEP against ``ref``: errors, orders, wall
    times."""
    walls = {(o, h): [] for o in VARIANTS for h in TABLE_STEPS}
    kept = {}
    for _ in range(repeat):
        for h in TABLE_STEPS:
            for variant, (algorithm, extrapolation) in VARIANTS.items():  # alternated, so
                run = run_signals(fmu_dir, system, h, algorithm, stop_time,  # that a slow
                                  grid_step, extrapolation)              # phase hits all
                kept[variant, h] = run
                if "wall_s" in run:
                    walls[variant, h].append(run["wall_s"])
    out = {}
    for algorithm in VARIANTS:
        rows = []
        for h in TABLE_STEPS:
            run = kept[algorithm, h]
            row = {"step_s": h}
            if "diverged" in run:
                row["diverged"] = run["diverged"]
            else:
                common_grid([ref["time"], run["time"]])
                for name in SIGNALS:
                    error = error_against(run[name], ref[name].values, ref["time"])
                    row[name] = {"max_abs": error.max_abs, "at_time_s": error.at_time}
                row["wall_s"] = median(walls[algorithm, h])
            rows.append(row)
        converged = [r for r in rows if "diverged" not in r]
        for name in SIGNALS:
            if len(converged) >= 2:
                orders = observed_orders([r["step_s"] for r in converged],
                                         [r[name]["max_abs"] for r in converged])
                for row, order in zip(converged[1:], orders):
                    row[name]["order"] = order
        out[algorithm] = rows
    return out


def sign_switches(fmu_dir: Path, system: str, stop_time: float) -> dict:
    """How often each controller.varpi[i] (the sliding variable whose sgn the baseline law
    samples) changes sign, per communication step after the first second, at CHATTER_STEPS:
    a share that does not fall with H is chattering at the step rate (a discrete sliding mode),
    whose error has no smooth expansion in H for Richardson to remove."""
    from orchestration import simulate_system

    out = {}
    for h in CHATTER_STEPS:
        signals = simulate_system(system, fmu_dir=fmu_dir, blocks="native", figures=False,
                                  step=h, stop_time=stop_time, output_interval=h,
                                  record=["controller.varpi*"], keep_in_memory=None).result.signals
        late = signals["time"] > min(1.0, stop_time / 2)  # after the start transient
        shares = []
        for name in signals.dtype.names[1:]:
            sign = np.sign(signals[name][late])
            shares.append(float(np.count_nonzero(sign[1:] != sign[:-1]) / max(sign.size - 1, 1)))
        out[h] = shares
    return out


def print_switches(system: str, switches: dict) -> None:
    print(f"\n{system}: sign changes of controller.varpi[1..3] per step after the start transient")
    for h, shares in switches.items():
        print(f"  H = {h * 1e6:7g} us: " + " ".join(f"{share:.3f}" for share in shares))


def print_reference(system: str, refs: dict) -> None:
    gs, jacobi = refs["gauss-seidel"], refs["jacobi"]
    print(f"\n{system}: reference from runs at H = "
          + ", ".join(f"{h * 1e6:g}" for h in gs["steps"]) + " us, levels removing H^"
          + ", H^".join(str(p) for p in REFERENCE_ORDERS)
          + f" (gauss-seidel {gs['wall_s']:.2f} s, jacobi {jacobi['wall_s']:.2f} s of runs)")
    for name in SIGNALS:
        estimate = gs[name].error_estimate
        apart = float(np.max(np.abs(gs[name].values - jacobi[name].values)))
        print(f"  {name}: error estimate {estimate:.2e} (jacobi's {jacobi[name].error_estimate:.2e});"
              f" gauss-seidel and jacobi references {apart:.2e} apart")
        for level, differences in enumerate(gs[name].level_differences):
            print(f"    level {level}: neighbours differ by "
                  + " ".join(f"{d:.2e}" for d in differences))


def reference_bound(refs: dict, name: str) -> float:
    """How well the Gauss-Seidel reference of ``name`` is known: the larger of its own error
    estimate and its distance to the reference made from Jacobi runs."""
    gs, jacobi = refs["gauss-seidel"][name], refs["jacobi"][name]
    return max(gs.error_estimate, float(np.max(np.abs(gs.values - jacobi.values))))


def print_bounds(rows: dict, bounds: dict) -> None:
    """Each signal's reference bound against the smallest error of the table measured with it:
    above 10 % of it, the table's errors and orders of that signal are not measured."""
    for name, bound in bounds.items():
        smallest = min(r[name]["max_abs"] for entries in rows.values() for r in entries
                       if "diverged" not in r)
        verdict = ("the reference is not converged enough to measure these errors"
                   if bound > 0.1 * smallest else "the errors are measured to within this")
        print(f"  {name}: reference good to {bound:.1e}, {100 * bound / smallest:.2g} % of the "
              f"smallest error: {verdict}")


def print_table(system: str, rows: dict) -> None:
    print(f"\n{system}: error against the gauss-seidel reference (max over the 2 ms grid)")
    print(f"  {'algorithm':<30}{'H [ms]':>7}  {'theta [rad]':>11} {'at [s]':>7} {'order':>5}"
          f"  {'gamma_tip [m]':>13} {'at [s]':>7} {'order':>5}  {'wall [s]':>8}")
    for algorithm, entries in rows.items():
        for row in entries:
            head = f"  {algorithm:<30}{row['step_s'] * 1e3:>7g}"
            if "diverged" in row:
                print(f"{head}  {row['diverged']}")
                continue
            cells = []
            for name in SIGNALS:
                e = row[name]
                order = f"{e['order']:5.2f}" if "order" in e else " " * 5
                cells.append(f"{e['max_abs']:.2e} {e['at_time_s']:7.3f} {order}")
            print(f"{head}  {cells[0]:>25}  {cells[1]:>27}  {row['wall_s']:8.4f}")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.accuracy",
                                     description=__doc__.split("\n\n")[0])
    parser.add_argument("--systems", nargs="+", default=["paper", "baseline"],
                        choices=["paper", "baseline"])
    parser.add_argument("--stop-time", type=float, default=10.0, help="[s] (default 10)")
    parser.add_argument("--reference-runs", type=int, default=6,
                        help="runs at 0.25 ms / 2 ... / 2^n for the reference (default 6: "
                             "down to 3.9 us)")
    parser.add_argument("--repeat", type=int, default=3, help="runs of each table entry timed")
    parser.add_argument("--fmu-dir", type=Path, default=DEFAULT_FMU_DIR)
    parser.add_argument("--json", type=Path, default=RESULTS_DIR / "accuracy.json")
    args = parser.parse_args(argv)
    if not args.stop_time > 0:
        parser.error(f"--stop-time {args.stop_time} must be > 0 s")
    if args.reference_runs < len(REFERENCE_ORDERS) + 2:
        parser.error(f"--reference-runs {args.reference_runs}: at least "
                     f"{len(REFERENCE_ORDERS) + 2} are needed (the levels and an estimate)")
    if args.repeat < 1:
        parser.error(f"--repeat {args.repeat} must be >= 1")
    fmu_dir = native_fmus(args.fmu_dir)
    grid_step = TABLE_STEPS[0]
    saved = {"environment": environment(), "stop_time_s": args.stop_time,
             "grid_step_s": grid_step, "systems": {}}
    for system in args.systems:
        refs = {o: reference(fmu_dir, system, o, args.stop_time, grid_step, args.reference_runs)
                for o in ALGORITHM_NAMES}
        print_reference(system, refs)
        rows = table(fmu_dir, system, refs["gauss-seidel"], args.stop_time, grid_step, args.repeat)
        print_table(system, rows)
        bounds = {name: reference_bound(refs, name) for name in SIGNALS}
        print_bounds(rows, bounds)
        switches = sign_switches(fmu_dir, system, args.stop_time)
        print_switches(system, switches)
        saved["systems"][system] = {
            "reference": {o: {"steps_s": r["steps"], **{
                name: {"error_estimate": r[name].error_estimate,
                       "level_differences": r[name].level_differences} for name in SIGNALS}}
                for o, r in refs.items()},
            "reference_bound": bounds,
            "table": rows,
            "sign_changes_per_step": {str(h): shares for h, shares in switches.items()}}
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(saved, indent=1))
    print(f"\nsaved {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

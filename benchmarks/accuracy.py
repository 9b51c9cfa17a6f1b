"""The coupling error of today's master algorithms against a converged reference.

    python -m benchmarks.accuracy                         # paper and baseline, 10 s, ~80 s
    python -m benchmarks.accuracy --systems paper --stop-time 1 --repeat 1
    python -m benchmarks.accuracy --systems paper --stop-time 0.1 \
        --set actuator.tip_force_no_backlash=1 --set ...   # every run with these parameters

For each system (native blocks: fine steps are cheap; every run with the ``--set`` overrides,
the reference's too), in this one process:

* the reference: Gauss-Seidel runs at 0.25 ms / 2, / 4, ... (``--reference-runs``), recorded on
  the common grid of the coarsest step of the table (2 ms), Richardson-extrapolated removing
  the H and H^2 terms (``tests/support/convergence.py``); its own error estimate is the
  difference of the last two extrapolants. The same from Jacobi runs is a second reference, made
  independently: the two must agree to within their estimates.
* how the reference converges: per Richardson level, max |difference| of neighbouring entries
  (level 0: the runs themselves). A level that gains falls faster than the one below it.
* the table: for every variant (VARIANTS: gauss-seidel and jacobi, holding the exchanged
  values, with input extrapolation ``--extrapolation 1``, with corrector passes
  ``--corrections K``, and with the plant's ``--set plant.min_substeps=k``), at H = 2, 1, 0.5,
  0.25 ms, max |theta - theta_ref| [rad] and max |gamma_tip - ref| [m] (the plant's tip
  deflection gamma(s)), where each is largest, the observed order between neighbouring steps,
  the same over the time before the actuators fail (up to the earliest failure time less
  PRE_FAULT_MARGIN: the jump's step and its neighbours left out), and the wall time of the
  ``simulate_system`` call (median of ``--repeat``, the variants alternated) with its ratio to
  plain gauss-seidel's at the same step in this run, the same ratio of the steps alone (each
  wall time less that of the variant's SETUP_STOP run, timed in the same rounds) and the ratio
  of the calls' CPU times (less sensitive to other processes on the machine); then
  how well each signal's reference is known (the larger of its estimate and the distance to
  Jacobi's) against the smallest error it measures.
* the corrector passes' targets at H = TARGET_STEP: which variants meet the errors
  (TARGET_ERRORS) and the cost (TARGET_WALL_RATIO x plain gauss-seidel's wall time).
* the sign changes per step of the sliding variables controller.varpi[1..3], whose sgn the
  baseline law samples at the communication points (``sign_switches``).

Saved as JSON (``benchmarks/results/accuracy.json`` or ``--json PATH``).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from benchmarks.common import DEFAULT_FMU_DIR, RESULTS_DIR, environment, median
from benchmarks.native import native_fmus
from tests.support.convergence import common_grid, error_against, observed_orders, richardson

#: the steps of the table [s], coarse first (each the previous / 2)
TABLE_STEPS = (2e-3, 1e-3, 5e-4, 2.5e-4)
ALGORITHM_NAMES = ("gauss-seidel", "jacobi")


@dataclass(frozen=True)
class Variant:
    """One row group of the table: a master algorithm, its input extrapolation and corrector
    passes (``RunOptions``), and parameter overrides ((name, value) pairs, as ``--set``)."""

    algorithm: str
    extrapolation: int = 0
    corrections: int = 0
    parameters: tuple = ()

    @property
    def name(self) -> str:
        """The variant as its command-line options."""
        return " ".join([self.algorithm]
                        + ([f"--extrapolation {self.extrapolation}"] if self.extrapolation else [])
                        + ([f"--corrections {self.corrections}"] if self.corrections else [])
                        + [f"--set {name}={value}" for name, value in self.parameters])


#: the variant every wall time is compared with
PLAIN = Variant("gauss-seidel")
#: the rows of the table, by their name in it
VARIANTS = {v.name: v for v in (
    PLAIN, Variant("jacobi"),
    *(Variant(name, extrapolation=1) for name in ALGORITHM_NAMES),
    *(Variant(name, corrections=k) for name in ALGORITHM_NAMES for k in (1, 2)),
    *(Variant(name, extrapolation=1, corrections=1) for name in ALGORITHM_NAMES),
    *(Variant("gauss-seidel", extrapolation=1, corrections=corrections,
              parameters=(("plant.min_substeps", k),)) for corrections in (0, 1) for k in (2, 4)),
    Variant("gauss-seidel", corrections=2, parameters=(("plant.min_substeps", 2),)))}
#: the short run [s] at TABLE_STEPS[-1] that times a variant's setup (loading, instantiating,
#: the first rows): a run's wall time less it is its steps' (the "loop ratio")
SETUP_STOP = 0.01
#: the window before the actuators fail ends this long [s] before the earliest failure time:
#: five of the coarsest steps, so that no step whose inputs straddle the jump is in it
PRE_FAULT_MARGIN = 5 * TABLE_STEPS[0]
#: the corrector passes' targets at H = TARGET_STEP [s]: max error per signal (its unit) over
#: the run
TARGET_STEP = 1e-3
TARGET_ERRORS = {"plant.theta": 1e-5, "plant.gamma_tip": 5e-5}
#: ... for at most this many times plain gauss-seidel's wall time (native, compiled stepping)
TARGET_WALL_RATIO = 2.5
#: the signals compared: the hub angle [rad] and the tip deflection gamma(s) [m]
SIGNALS = ("plant.theta", "plant.gamma_tip")
#: the steps [s] at which sign_switches counts the sliding variables' sign changes
CHATTER_STEPS = (1e-3, 2.5e-4, 6.25e-5)
#: the error terms the reference's Richardson levels remove: H (the zero-order hold), H^2
REFERENCE_ORDERS = (1, 2)


def run_signals(fmu_dir: Path, system: str, step: float, variant: Variant, stop_time: float,
                output_interval: float, base_set: tuple[str, ...] = ()) -> dict:
    """One native run of ``variant`` (after the ``NAME=VALUE`` overrides ``base_set``): its
    recording times [s], the SIGNALS, the call's wall and CPU time [s] and the earliest failure
    time of the actuators [s] (inf: none); or ``{"diverged": message}`` where the master
    stopped it."""
    from orchestration import SimulationError, simulate_system

    started, cpu = time.perf_counter(), time.process_time()
    try:
        report = simulate_system(system, fmu_dir=fmu_dir, blocks="native", figures=False,
                                 step=step, stop_time=stop_time, algorithm=variant.algorithm,
                                 output_interval=output_interval,
                                 extrapolation=variant.extrapolation,
                                 corrections=variant.corrections,
                                 set=[*base_set, *(f"{name}={value}"
                                                   for name, value in variant.parameters)])
    except SimulationError as error:
        return {"diverged": str(error).splitlines()[0]}
    wall, cpu = time.perf_counter() - started, time.process_time() - cpu
    signals = report.result.signals
    return {"time": np.asarray(signals["time"]), "wall_s": wall, "cpu_s": cpu,
            "failure_time_s": failure_time(report.result.parameters),
            **{name: np.asarray(signals[name]) for name in SIGNALS}}


def failure_time(parameters: dict[str, dict]) -> float:
    """The earliest ``*failure_time`` parameter [s] of the run's components (inf: none)."""
    return min((float(value) for values in parameters.values()
                for name, value in values.items() if name.endswith("failure_time")),
               default=math.inf)


def reference(fmu_dir: Path, system: str, algorithm: str, stop_time: float, grid_step: float,
              runs: int, base_set: tuple[str, ...] = ()) -> dict:
    """The Richardson reference of every SIGNAL from ``runs`` runs at TABLE_STEPS[-1] / 2^k."""
    steps = [TABLE_STEPS[-1] / 2 ** k for k in range(1, runs + 1)]
    results = [run_signals(fmu_dir, system, h, Variant(algorithm), stop_time, grid_step,
                           base_set) for h in steps]
    for h, r in zip(steps, results):
        if "diverged" in r:
            raise SystemExit(f"accuracy: the reference run of {system} with {algorithm} at "
                             f"H = {h:g} s diverged: {r['diverged']}")
    times = common_grid([r["time"] for r in results])
    return {"time": times, "steps": steps, "wall_s": sum(r["wall_s"] for r in results),
            **{name: richardson([r[name] for r in results], steps, REFERENCE_ORDERS)
               for name in SIGNALS}}


def table(fmu_dir: Path, system: str, ref: dict, stop_time: float, grid_step: float,
          repeat: int, base_set: tuple[str, ...] = ()) -> dict:
    """Every variant (VARIANTS) at every TABLE_STEP against ``ref``: errors over the run and
    before the fault, orders, wall and CPU times and their ratios to PLAIN's."""
    walls = {(v, h): [] for v in VARIANTS for h in TABLE_STEPS}
    cpus = {(v, h): [] for v in VARIANTS for h in TABLE_STEPS}
    setups = {v: [] for v in VARIANTS}
    kept = {}
    for _ in range(repeat):
        for name, variant in VARIANTS.items():
            run = run_signals(fmu_dir, system, TABLE_STEPS[-1], variant, SETUP_STOP, grid_step,
                              base_set)
            if "wall_s" in run:
                setups[name].append(run["wall_s"])
        for h in TABLE_STEPS:
            for name, variant in VARIANTS.items():  # alternated, so that a slow phase hits all
                run = run_signals(fmu_dir, system, h, variant, stop_time, grid_step, base_set)
                kept[name, h] = run
                if "wall_s" in run:
                    walls[name, h].append(run["wall_s"])
                    cpus[name, h].append(run["cpu_s"])
    out = {}
    for variant in VARIANTS:
        rows = []
        for h in TABLE_STEPS:
            run = kept[variant, h]
            row = {"step_s": h}
            if "diverged" in run:
                row["diverged"] = run["diverged"]
            else:
                common_grid([ref["time"], run["time"]])
                before = ref["time"] <= run["failure_time_s"] - PRE_FAULT_MARGIN
                for name in SIGNALS:
                    error = error_against(run[name], ref[name].values, ref["time"])
                    early = error_against(run[name][before], ref[name].values[before],
                                          ref["time"][before])
                    row[name] = {"max_abs": error.max_abs, "at_time_s": error.at_time,
                                 "before_fault": {"max_abs": early.max_abs,
                                                  "at_time_s": early.at_time,
                                                  "until_s": float(ref["time"][before][-1])}}
                row["wall_s"] = median(walls[variant, h])
                if walls[PLAIN.name, h]:
                    row["wall_ratio"] = row["wall_s"] / median(walls[PLAIN.name, h])
                    row["cpu_ratio"] = median(cpus[variant, h]) / median(cpus[PLAIN.name, h])
                    if setups[variant] and setups[PLAIN.name]:
                        row["loop_ratio"] = ((row["wall_s"] - median(setups[variant]))
                                             / (median(walls[PLAIN.name, h])
                                                - median(setups[PLAIN.name])))
            rows.append(row)
        converged = [r for r in rows if "diverged" not in r]
        for name in SIGNALS:
            if len(converged) >= 2:
                steps = [r["step_s"] for r in converged]
                for errors in (lambda r: r[name], lambda r: r[name]["before_fault"]):
                    orders = observed_orders(steps, [errors(r)["max_abs"] for r in converged])
                    for row, order in zip(converged[1:], orders):
                        errors(row)["order"] = order
        out[variant] = rows
    return out


def targets_met(rows: dict) -> dict:
    """variant -> {"met": bool, "why": text}: the corrector passes' targets at TARGET_STEP
    (the errors over the whole run, TARGET_ERRORS, and the wall-time ratio,
    TARGET_WALL_RATIO)."""
    out = {}
    for variant, entries in rows.items():
        row = next(r for r in entries if math.isclose(r["step_s"], TARGET_STEP))
        if "diverged" in row:
            out[variant] = {"met": False, "why": "diverges"}
            continue
        failed = [f"{name} {row[name]['max_abs']:.2e} > {limit:g}"
                  for name, limit in TARGET_ERRORS.items() if row[name]["max_abs"] > limit]
        if row.get("wall_ratio", math.inf) > TARGET_WALL_RATIO:
            failed.append(f"wall {row.get('wall_ratio', math.inf):.2f}x > {TARGET_WALL_RATIO:g}x")
        before = ", ".join(f"{name.split('.')[-1]} {row[name]['before_fault']['max_abs']:.2e}"
                           for name in TARGET_ERRORS)
        out[variant] = {"met": not failed, "why": ("; ".join(failed) or "all met")
                        + f" (before the fault: {before})"}
    return out


def print_targets(system: str, met: dict) -> None:
    print(f"\n{system}: the corrector passes' targets at H = {TARGET_STEP * 1e3:g} ms ("
          + ", ".join(f"max |{n.split('.')[-1]} - ref| <= {v:g}" for n, v in TARGET_ERRORS.items())
          + f", wall <= {TARGET_WALL_RATIO:g} x {PLAIN.name}'s)")
    for variant, verdict in met.items():
        print(f"  {variant:<62} {'met' if verdict['met'] else 'not met'}: {verdict['why']}")


def sign_switches(fmu_dir: Path, system: str, stop_time: float,
                  base_set: tuple[str, ...] = ()) -> dict:
    """How often each controller.varpi[i] (the sliding variable whose sgn the baseline law
    samples) changes sign, per communication step after the first second, at CHATTER_STEPS:
    a share that does not fall with H is chattering at the step rate (a discrete sliding mode),
    whose error has no smooth expansion in H for Richardson to remove."""
    from orchestration import simulate_system

    out = {}
    for h in CHATTER_STEPS:
        signals = simulate_system(system, fmu_dir=fmu_dir, blocks="native", figures=False,
                                  step=h, stop_time=stop_time, output_interval=h,
                                  set=list(base_set), record=["controller.varpi*"],
                                  keep_in_memory=None).result.signals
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
    until = next((r[SIGNALS[0]]["before_fault"]["until_s"] for entries in rows.values()
                  for r in entries if "diverged" not in r), math.nan)
    print(f"\n{system}: error against the gauss-seidel reference (max over the 2 ms grid: over "
          f"the run, and before the fault, t <= {until:g} s), wall time and its ratio to "
          f"{PLAIN.name}'s")
    print(f"  {'variant':<62}{'H [ms]':>6}  {'theta [rad]':>11} {'at [s]':>6} {'order':>5}"
          f" {'before':>8} {'order':>5}  {'gamma_tip [m]':>13} {'at [s]':>6} {'order':>5}"
          f" {'before':>8} {'order':>5}  {'wall [s]':>8} {'ratio':>5} {'loop':>5} {'cpu':>5}")
    for variant, entries in rows.items():
        for row in entries:
            head = f"  {variant:<62}{row['step_s'] * 1e3:>6g}"
            if "diverged" in row:
                print(f"{head}  {row['diverged'][:100]}")
                continue
            cells = []
            for name in SIGNALS:
                e, b = row[name], row[name]["before_fault"]
                order = f"{e['order']:5.2f}" if "order" in e else " " * 5
                early = f"{b['order']:5.2f}" if "order" in b else " " * 5
                cells.append(f"{e['max_abs']:.2e} {e['at_time_s']:6.3f} {order} "
                             f"{b['max_abs']:.2e} {early}")
            ratio = " ".join(f"{row[key]:5.2f}" if key in row else " " * 5
                             for key in ("wall_ratio", "loop_ratio", "cpu_ratio"))
            print(f"{head}  {cells[0]:>38}  {cells[1]:>40}  {row['wall_s']:8.4f} {ratio}")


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
    parser.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                        help="a parameter override of every run, the reference's too (repeatable)")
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
    base_set = tuple(args.set)
    saved["set"] = list(base_set)
    for system in args.systems:
        refs = {o: reference(fmu_dir, system, o, args.stop_time, grid_step, args.reference_runs,
                             base_set)
                for o in ALGORITHM_NAMES}
        print_reference(system, refs)
        rows = table(fmu_dir, system, refs["gauss-seidel"], args.stop_time, grid_step, args.repeat,
                     base_set)
        print_table(system, rows)
        bounds = {name: reference_bound(refs, name) for name in SIGNALS}
        print_bounds(rows, bounds)
        met = targets_met(rows)
        print_targets(system, met)
        switches = sign_switches(fmu_dir, system, args.stop_time, base_set)
        print_switches(system, switches)
        saved["systems"][system] = {
            "reference": {o: {"steps_s": r["steps"], **{
                name: {"error_estimate": r[name].error_estimate,
                       "level_differences": r[name].level_differences} for name in SIGNALS}}
                for o, r in refs.items()},
            "reference_bound": bounds,
            "table": rows,
            "targets": met,
            "sign_changes_per_step": {str(h): shares for h, shares in switches.items()}}
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(saved, indent=1))
    print(f"\nsaved {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""The plant's own time step in the paper's run: accuracy and cost of min_substeps.

    python -m benchmarks.plant_time_step [--min-substeps 1 2 4 8] [--step 1e-3] [--repeat 7]
                                         [--blocks native|python] [--against OLD_CHECKOUT]

The arm (TimoshenkoArm / TimoshenkoArmC) takes max(min_substeps, ceil(H / stable step)) Verlet
substeps per communication step H; at N = 40 and H = 1 ms the stability rule alone takes one.
The accuracy runs on the native blocks (``blocks="native"``, built with ``timoshenko-cosim build
--native``), which give the pythonfmu blocks' numbers bit for bit; the cost on ``--blocks``
(default native). Each through one prepared system.

* accuracy: the paper's 10 s run at H with each min_substeps, recorded every 1 ms, against a
  converged reference: the same system at H = 0.0625 ms with min_substeps = 16 (3.9 us
  substeps). Printed: max over time of |gamma_tip - ref| [m] and |theta - ref| [rad], over
  the run and over its last half (where the arm's phase error has grown), and the
  reference's own error estimate (its distance to the run at twice its step, and to the one at
  half its substeps count).
* cost: the wall time of each min_substeps's run at H (the master's ``wall_time``, recording
  every 10 ms as the paper's run does), ``--repeat`` rounds in which every value runs once in a
  rotating order (a slow phase of the machine hits them all); medians, min-max, and the ratio
  to min_substeps = 1 (the default), all measured in this one run.
* ``--against OLD_CHECKOUT`` (a checkout or ``git archive`` of another version, its ``fmus/``
  is enough): the default's cost in the core, ``ArmModel.advance`` of one 1 ms step at N = 40
  with the paper's disturbances (best of 7 x 2000 calls), in fresh processes of this checkout
  and of OLD_CHECKOUT, alternated ``--repeat`` times; medians and their ratio new/old.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from benchmarks.common import DEFAULT_FMU_DIR, ROOT, median
from benchmarks.native import native_fmus
from tests.support.convergence import common_grid, error_against

STOP_TIME = 10.0
REFERENCE_STEP = 6.25e-5
REFERENCE_MIN_SUBSTEPS = 16
#: the common recording grid of the accuracy runs and the reference [s]
GRID = 1e-3
SIGNALS = ("plant.gamma_tip", "plant.theta")


def recorded(paper, step: float, min_substeps: int) -> dict[str, np.ndarray]:
    """gamma_tip and theta of the paper's run at ``step`` [s], every GRID s."""
    report = paper.simulate(step=step, output_interval=GRID, figures=False, record=list(SIGNALS),
                            set={"plant.min_substeps": min_substeps})
    signals = report.result.signals
    return {name: np.asarray(signals[name]) for name in ("time", *SIGNALS)}


def max_errors(run: dict, reference: dict, after: float = 0.0) -> dict[str, float]:
    """max |run - reference| of each signal from ``after`` [s] on (on their common grid)."""
    times = common_grid([run["time"], reference["time"]])
    window = times >= after
    return {name: error_against(run[name][window], reference[name][window], times[window]).max_abs
            for name in SIGNALS}


def timed(paper, step: float, min_substeps: int) -> float:
    """The master's wall time [s] of one paper run (recording as the paper's run does)."""
    report = paper.simulate(step=step, figures=False, set={"plant.min_substeps": min_substeps})
    return report.result.wall_time


#: one process's timing of the core's default step [us] (run with PYTHONPATH = a checkout)
_CORE_STEP = """
import timeit
from fmus.plant import ArmModel, ArmParameters, paper_disturbances
model = ArmModel(ArmParameters(), 40)
model.set_paper_initial_state()
clock = [0.0]
def step():
    model.advance(clock[0], 1e-3, paper_disturbances)
    clock[0] += 1e-3
print(min(timeit.repeat(step, number=2000, repeat=7)) / 2000 * 1e6)
"""


def core_step_us(checkout: Path) -> float:
    """The core's default 1 ms step [us] with the fmus/ of ``checkout``, in a fresh process."""
    environment = {**os.environ, "PYTHONPATH": str(checkout)}
    done = subprocess.run([sys.executable, "-c", _CORE_STEP], env=environment, check=True,
                          capture_output=True, text=True, cwd=checkout)
    return float(done.stdout)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--min-substeps", type=int, nargs="+", default=[1, 2, 4, 8])
    parser.add_argument("--step", type=float, default=1e-3, help="communication step H [s]")
    parser.add_argument("--repeat", type=int, default=7, help="timing rounds")
    parser.add_argument("--blocks", choices=("native", "python"), default="native",
                        help="the blocks of the cost section")
    parser.add_argument("--fmu-dir", default=str(DEFAULT_FMU_DIR))
    parser.add_argument("--against", type=Path, metavar="OLD_CHECKOUT",
                        help="also time the core's default step against this checkout's")
    args = parser.parse_args(argv)
    from orchestration.api import prepare_system

    fmu_dir = native_fmus(Path(args.fmu_dir))
    values = args.min_substeps
    with prepare_system("paper", fmu_dir=fmu_dir, blocks="native", stop_time=STOP_TIME) as paper:
        started = time.perf_counter()
        reference = recorded(paper, REFERENCE_STEP, REFERENCE_MIN_SUBSTEPS)
        coarser = recorded(paper, 2 * REFERENCE_STEP, REFERENCE_MIN_SUBSTEPS)
        fewer = recorded(paper, REFERENCE_STEP, REFERENCE_MIN_SUBSTEPS // 2)
        print(f"reference: paper, native blocks, H = {REFERENCE_STEP * 1e3:g} ms, min_substeps = "
              f"{REFERENCE_MIN_SUBSTEPS} (substep {REFERENCE_STEP / REFERENCE_MIN_SUBSTEPS * 1e6:.2g}"
              f" us), {time.perf_counter() - started:.1f} s for it and its two checks")
        for label, other in ((f"H = {2 * REFERENCE_STEP * 1e3:g} ms", coarser),
                             (f"min_substeps = {REFERENCE_MIN_SUBSTEPS // 2}", fewer)):
            errors = max_errors(other, reference)
            print(f"  its distance to {label}: gamma_tip {errors['plant.gamma_tip']:.2e} m, "
                  f"theta {errors['plant.theta']:.2e} rad")
        print(f"\nH = {args.step * 1e3:g} ms, max over the {STOP_TIME:g} s run against the reference:")
        print(f"{'min_substeps':>12} {'substep ms':>10} {'gamma_tip m':>12} {'theta rad':>10} "
              f"{'last half: gamma_tip':>21} {'theta':>10}")
        for m in values:
            run = recorded(paper, args.step, m)
            whole, late = max_errors(run, reference), max_errors(run, reference, STOP_TIME / 2)
            print(f"{m:>12} {args.step / m * 1e3:>10.4g} {whole['plant.gamma_tip']:>12.3e} "
                  f"{whole['plant.theta']:>10.3e} {late['plant.gamma_tip']:>21.3e} "
                  f"{late['plant.theta']:>10.3e}")

    times = {m: [] for m in values}
    with prepare_system("paper", fmu_dir=fmu_dir, blocks=args.blocks, stop_time=STOP_TIME) as paper:
        timed(paper, args.step, values[0])   # a warm-up run, not counted
        for round_index in range(args.repeat):
            shift = round_index % len(values)
            for m in values[shift:] + values[:shift]:
                times[m].append(timed(paper, args.step, m))
    base = median(times[values[0]])
    print(f"\ncost: the master's wall time of the {STOP_TIME:g} s run at H = {args.step * 1e3:g} ms, "
          f"{args.blocks} blocks, {args.repeat} alternated rounds")
    print(f"{'min_substeps':>12} {'median ms':>10} {'min-max ms':>15} {'ratio':>7}")
    for m in values:
        runs = times[m]
        print(f"{m:>12} {median(runs) * 1e3:>10.2f} {min(runs) * 1e3:>7.2f}-{max(runs) * 1e3:<7.2f} "
              f"{median(runs) / base:>7.2f}")
    if args.against is not None:
        old_checkout = args.against.resolve()
        steps = {"new": [], "old": []}
        for _ in range(args.repeat):
            steps["old"].append(core_step_us(old_checkout))
            steps["new"].append(core_step_us(ROOT))
        print(f"\nthe core's default 1 ms step (N = 40), {args.repeat} alternated processes: "
              f"new {median(steps['new']):.2f} us ({min(steps['new']):.2f}-{max(steps['new']):.2f}), "
              f"old {median(steps['old']):.2f} us ({min(steps['old']):.2f}-{max(steps['old']):.2f}), "
              f"ratio new/old {median(steps['new']) / median(steps['old']):.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

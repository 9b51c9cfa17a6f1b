"""The largest stable communication step of each master variant, bisected: the numbers of
``orchestration/master/envelope.py``'s step-limit tables.

    python -m benchmarks.step_limits                     # the corrector variants, ~30 s
    python -m benchmarks.step_limits --with-plain        # also the held and extrapolated, ~1 min
    python -m benchmarks.step_limits --systems paper --variants "jacobi --corrections 1"

A variant is (algorithm, input extrapolation, corrector passes), named as on the command line.
For each system ("paper": the proposed law, "baseline") and variant, native blocks, runs of
STOP_TIME = 10 s at H = 10 s / n (so that every step divides the run), each recorded every step:

* stable = the run completes without leaving the envelope (no SimulationDiverged, no block
  failure), max |gamma_tip| over the run <= GAMMA_TIP_LIMIT (the start transient peaks at
  0.53 m at every stable step; a growing oscillation passes it) and the hub settled:
  max |theta - theta_d| over the last half <= SETTLED_LIMIT (the metric
  max_abs_error_last_half_rad; 2.2e-3 rad in the paper's 1 ms run). This is envelope.py's
  definition ("|gamma(s)| below 0.53 m and theta settled") written out. The boundary is sharp:
  at the largest stable step the peak is 0.53 m, at the next coarser one 0.6-0.67 m or the run
  leaves the envelope, a few steps 10 s / n coarser it leaves the envelope.
* bracketed from H = 1 ms: halved until stable, or doubled until not; then bisected on n until
  n and n - 1 differ: the largest stable H = 10 s / n, unstable at 10 s / (n - 1).
* bisection assumes one boundary: the steps BELOW_FACTORS x the limit are run too, and any of
  them unstable is printed (and saved) as "not monotone".

The held and extrapolated variants (``--with-plain``) check the method against the limits
measured before (envelope.STEP_LIMITS, EXTRAPOLATED_STEP_LIMITS). Saved as JSON
(``benchmarks/results/step_limits.json`` or ``--json PATH``).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

import numpy as np

from benchmarks.common import DEFAULT_FMU_DIR, RESULTS_DIR, environment
from benchmarks.native import native_fmus

#: the run's length [s]; its steps are STOP_TIME / n
STOP_TIME = 10.0
#: the bracket's first step [s]
FIRST_STEP = 1e-3
#: the finest step tried before a variant counts as unstable everywhere [s]
FINEST_STEP = 1e-5
#: |gamma_tip| bound of a stable run [m] (the start transient's peak: 0.53 m)
GAMMA_TIP_LIMIT = 0.6
#: max |theta - theta_d| over the last half of a stable run [rad]
SETTLED_LIMIT = 0.01
#: the steps below the limit, as its fractions, that must be stable too
BELOW_FACTORS = (0.95, 0.9, 0.75, 0.5)
ALGORITHM_NAMES = ("gauss-seidel", "jacobi")
#: (extrapolation, corrections) of the corrector variants and of extrapolation 2, with and
#: without a pass (envelope.CORRECTED_STEP_LIMITS)
CORRECTED = ((0, 1), (1, 1), (0, 2), (1, 2), (2, 0), (2, 1))
#: (extrapolation, corrections) of the variants measured before (--with-plain)
PLAIN = ((0, 0), (1, 0))


def variant_name(algorithm: str, extrapolation: int, corrections: int) -> str:
    """The variant as its command-line options."""
    return " ".join([algorithm] + ([f"--extrapolation {extrapolation}"] if extrapolation else [])
                    + ([f"--corrections {corrections}"] if corrections else []))


def variants(settings) -> dict[str, tuple[str, int, int]]:
    """name -> (algorithm, extrapolation, corrections) of the variants ``settings`` in order."""
    return {variant_name(a, e, c): (a, e, c) for a in ALGORITHM_NAMES for e, c in settings}


def probe(fmu_dir: Path, system: str, n: int, variant: tuple[str, int, int]) -> dict:
    """One run of ``system`` at H = STOP_TIME / n: {"n", "step_s", "stable", "why", "wall_s"}."""
    from orchestration import SimulationError, simulate_system

    algorithm, extrapolation, corrections = variant
    step = STOP_TIME / n
    started = time.perf_counter()
    out = {"n": n, "step_s": step}
    try:
        report = simulate_system(system, fmu_dir=fmu_dir, blocks="native", figures=False,
                                 step=step, stop_time=STOP_TIME, output_interval=step,
                                 algorithm=algorithm, extrapolation=extrapolation,
                                 corrections=corrections,
                                 record=["plant.gamma_tip", "plant.theta"],
                                 keep_in_memory=None)
    except SimulationError as error:
        out.update(stable=False, why=str(error).splitlines()[0])
    else:
        gamma_tip = float(np.max(np.abs(report.result.signals["plant.gamma_tip"])))
        settled = float(report.metrics["max_abs_error_last_half_rad"])
        out.update(stable=gamma_tip <= GAMMA_TIP_LIMIT and settled <= SETTLED_LIMIT,
                   why=f"max |gamma_tip| {gamma_tip:.3g} m, max |theta - theta_d| over the "
                       f"last half {settled:.2g} rad", max_abs_gamma_tip_m=gamma_tip,
                   max_abs_error_last_half_rad=settled)
    out["wall_s"] = time.perf_counter() - started
    return out


def bisect(fmu_dir: Path, system: str, variant: tuple[str, int, int]) -> dict:
    """The largest stable H = STOP_TIME / n of ``variant`` (the module docstring), every probe."""
    probes = []

    def stable(n: int) -> bool:
        probes.append(probe(fmu_dir, system, n, variant))
        return probes[-1]["stable"]

    n = round(STOP_TIME / FIRST_STEP)
    if stable(n):
        n_stable, n_unstable = n, n // 2
        while n_unstable >= 1 and stable(n_unstable):
            n_stable, n_unstable = n_unstable, n_unstable // 2
        if n_unstable < 1:
            return {"stable_everywhere": True, "probes": probes}
    else:
        n_unstable, n_stable = n, 2 * n
        while not stable(n_stable):
            if STOP_TIME / n_stable < FINEST_STEP:
                return {"unstable_everywhere": True, "probes": probes}
            n_unstable, n_stable = n_stable, 2 * n_stable
    while n_stable - n_unstable > 1:
        middle = (n_stable + n_unstable) // 2
        if stable(middle):
            n_stable = middle
        else:
            n_unstable = middle
    unstable_probe = next(p for p in probes if p["n"] == n_unstable)
    below = [probe(fmu_dir, system, math.ceil(n_stable / factor), variant)
             for factor in BELOW_FACTORS]
    probes += below
    return {"stable_s": STOP_TIME / n_stable, "n": n_stable, "unstable_s": STOP_TIME / n_unstable,
            "unstable_why": unstable_probe["why"],
            "not_monotone": [p for p in below if not p["stable"]], "probes": probes}


def rounded_down(value: float, digits: int = 2) -> float:
    """``value`` rounded down to ``digits`` significant digits (a limit must not promise more)."""
    scale = 10.0 ** (math.floor(math.log10(value)) - digits + 1)
    # through text: no 0.0024000000000000002
    return float(f"{math.floor(value / scale + 1e-9) * scale:.{digits}g}")


def describe(found: dict) -> str:
    if "stable_s" not in found:
        return "stable everywhere" if found.get("stable_everywhere") else "unstable everywhere"
    return (f"stable up to {found['stable_s'] * 1e3:.4g} ms (10 s / {found['n']}), unstable at "
            f"{found['unstable_s'] * 1e3:.4g} ms"
            + (" NOT MONOTONE" if found["not_monotone"] else ""))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.step_limits",
                                     description=__doc__.split("\n\n")[0])
    parser.add_argument("--systems", nargs="+", default=["paper", "baseline"],
                        choices=["paper", "baseline"])
    parser.add_argument("--with-plain", action="store_true",
                        help="also the held and extrapolated variants without corrections")
    parser.add_argument("--variants", nargs="+", metavar="NAME",
                        help="only these variants (by name, e.g. 'gauss-seidel --corrections 1')")
    parser.add_argument("--fmu-dir", type=Path, default=DEFAULT_FMU_DIR)
    parser.add_argument("--json", type=Path, default=RESULTS_DIR / "step_limits.json")
    args = parser.parse_args(argv)
    chosen = variants((PLAIN if args.with_plain else ()) + CORRECTED)
    if args.variants:
        unknown = [name for name in args.variants if name not in variants(PLAIN + CORRECTED)]
        if unknown:
            parser.error(f"--variants {', '.join(map(repr, unknown))}: unknown; known: "
                         + ", ".join(map(repr, variants(PLAIN + CORRECTED))))
        chosen = {name: v for name, v in variants(PLAIN + CORRECTED).items()
                  if name in args.variants}
    fmu_dir = native_fmus(args.fmu_dir)
    saved = {"environment": environment(), "stop_time_s": STOP_TIME,
             "gamma_tip_limit_m": GAMMA_TIP_LIMIT, "settled_limit_rad": SETTLED_LIMIT,
             "variants": {}}
    for name, variant in chosen.items():
        started = time.perf_counter()
        per_system = {system: bisect(fmu_dir, system, variant) for system in args.systems}
        limits = [found["stable_s"] for found in per_system.values() if "stable_s" in found]
        entry = {"systems": per_system}
        if len(limits) == len(per_system):
            entry["stable_s"] = rounded_down(min(limits))
        saved["variants"][name] = entry
        print(f"{name}: " + "; ".join(f"{system} {describe(found)}"
                                      for system, found in per_system.items())
              + (f"; both: H <= {entry['stable_s'] * 1e3:g} ms" if "stable_s" in entry else "")
              + f" ({time.perf_counter() - started:.0f} s)", flush=True)
        for system, found in per_system.items():
            if "unstable_why" in found:
                print(f"    {system} at {found['unstable_s'] * 1e3:.4g} ms: "
                      f"{found['unstable_why'][:110]}")
            for p in found.get("not_monotone", ()):
                print(f"    {system} NOT stable at {p['step_s'] * 1e3:.4g} ms below the limit: "
                      f"{p['why'][:100]}")
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(saved, indent=1))
    print(f"saved {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

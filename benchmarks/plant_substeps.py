"""Where the explicit scheme's N^2 shows: the plant core alone on fine grids.

    python -m benchmarks.plant_substeps [--cells 40 160 320 640 1280 2560 4000] [--step 1e-3]

For each N: the Verlet substeps one communication step of H needs (ceil(H / stable step), the
stable step ~ 1/N), the cost of one substep and of one communication step of
``ArmModel.advance_substeps`` (best of several timings), and the growth exponent of the step
cost between neighbouring N (cost ~ N^p). Substeps ~ N and work per substep ~ N give p -> 2 once
the arrays are long enough for numpy's per-call overhead not to dominate; the closed loop
(benchmarks.run, section 4) grows more slowly because its other costs do not depend on N.
"""

from __future__ import annotations

import argparse
import math
import sys
import timeit

from fmus.plant.arm import ArmModel, ArmParameters


def _no_force(t):
    return (0.0, 0.0, 0.0)


def measure(cells: list[int], step: float) -> list[dict]:
    rows = []
    for n in cells:
        model = ArmModel(ArmParameters(), n)
        model.set_paper_initial_state()
        substeps = math.ceil(step / model.stable_step())
        number = max(5, 4000 // n)
        one_substep = lambda: model.advance_substeps(0.0, step / substeps, 1, _no_force)  # noqa: E731
        substep_s = min(timeit.repeat(one_substep, number=number, repeat=5)) / number
        rows.append({"n_cells": n, "substeps": substeps, "substep_us": substep_s * 1e6,
                     "step_us": substeps * substep_s * 1e6})
    return rows


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cells", type=int, nargs="+", default=[40, 160, 320, 640, 1280, 2560, 4000])
    parser.add_argument("--step", type=float, default=1e-3, help="communication step H [s]")
    args = parser.parse_args(argv)
    rows = measure(sorted(args.cells), args.step)
    print(f"{'N':>6} {'substeps':>9} {'us/substep':>11} {'us/step':>9} {'exponent':>9}")
    previous = None
    for row in rows:
        exponent = ""
        if previous is not None:
            growth = (math.log(row["step_us"] / previous["step_us"])
                      / math.log(row["n_cells"] / previous["n_cells"]))
            exponent = f"{growth:.2f}"
        print(f"{row['n_cells']:>6} {row['substeps']:>9} {row['substep_us']:>11.1f} "
              f"{row['step_us']:>9.0f} {exponent:>9}")
        previous = row
    return 0


if __name__ == "__main__":
    sys.exit(main())

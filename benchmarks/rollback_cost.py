"""What a rollback costs: the pythonfmu blocks' FMU state, and runs with corrector passes.

    python -m benchmarks.rollback_cost [--repeat 5] [--against OLD_CHECKOUT]

* state: one rollback of each pythonfmu block's adapter, ``_get_fmu_state()`` then
  ``_set_fmu_state()`` on an initialized instance stepped once (what fmi2GetFMUstate and
  fmi2SetFMUstate do inside the FMU), best of 5 x 200 calls [us]; with ``--against
  OLD_CHECKOUT`` (a checkout with its ``fmus/``) the same in fresh processes of this checkout
  and of OLD_CHECKOUT, alternated ``--repeat`` times: medians and their ratio new/old.
* runs: the paper's 2 s run (default step 1 ms) with the pythonfmu blocks and with their
  native twins, without corrections, with ``--extrapolation 1 --corrections 1`` and with
  ``--corrections 2``, the variants alternated ``--repeat`` times; median wall times of the
  ``simulate_system`` call and their ratios to the plain run of the same blocks, measured in
  this one run.

Needs the FMUs built (``timoshenko-cosim build`` and ``build --native``, into build/fmus).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

from benchmarks.common import ROOT, median

FMU_DIR = ROOT / "build" / "fmus"
VARIANTS = {"plain": {}, "--extrapolation 1 --corrections 1": {"extrapolation": 1,
                                                                "corrections": 1},
            "--corrections 2": {"corrections": 2}}

#: run in a fresh process of a checkout (its fmus/ on sys.path): microseconds per rollback of
#: each block's adapter, as JSON on stdout
_STATE_PROBE = r"""
import json, sys, time
from fmus.plant.fmu import TimoshenkoArmSlave
from fmus.actuator.fmu import FaultyActuatorSlave
from fmus.controller.fmu import AdaptiveFTCSlave
out = {}
for cls in (TimoshenkoArmSlave, FaultyActuatorSlave, AdaptiveFTCSlave):
    slave = cls(instance_name="probe", resources=None, logger=None, visible=False)
    slave.setup_experiment(0.0, None, None)
    slave.enter_initialization_mode()
    slave.exit_initialization_mode()
    slave.do_step(0.0, 1e-3)
    best = float("inf")
    for _ in range(5):
        started = time.perf_counter()
        for _ in range(200):
            slave._set_fmu_state(slave._get_fmu_state())
        best = min(best, (time.perf_counter() - started) / 200)
    out[cls.__name__] = best * 1e6
print(json.dumps(out))
"""


def state_costs(checkout: Path) -> dict:
    """Microseconds per rollback of each block's adapter, in a fresh process of ``checkout``."""
    env = {**os.environ, "PYTHONPATH": str(checkout)}
    done = subprocess.run([sys.executable, "-c", _STATE_PROBE], env=env, cwd=checkout,
                          capture_output=True, text=True, check=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


def run_costs(repeat: int) -> dict:
    """blocks -> variant -> median wall time [s] of the paper's 2 s run."""
    from orchestration import simulate_system

    walls = {(blocks, v): [] for blocks in ("python", "native") for v in VARIANTS}
    for _ in range(repeat):
        for blocks in ("python", "native"):
            for variant, options in VARIANTS.items():
                started = time.perf_counter()
                simulate_system("paper", fmu_dir=FMU_DIR, blocks=blocks, figures=False,
                                stop_time=2.0, **options)
                walls[blocks, variant].append(time.perf_counter() - started)
    return {blocks: {v: median(walls[blocks, v]) for v in VARIANTS}
            for blocks in ("python", "native")}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--against", type=Path, default=None, metavar="OLD_CHECKOUT")
    args = parser.parse_args(argv)
    if args.against is not None:
        new, old = [], []
        for _ in range(args.repeat):  # alternated: a slow phase of the machine hits both
            new.append(state_costs(ROOT))
            old.append(state_costs(args.against))
        print("one rollback of the adapter (get + set state) [us], medians of "
              f"{args.repeat} alternated processes")
        for name in new[0]:
            a, b = median([r[name] for r in new]), median([r[name] for r in old])
            print(f"  {name:<22} new {a:9.1f}  old {b:9.1f}  new/old {a / b:.3f}")
    else:
        costs = state_costs(ROOT)
        print("one rollback of the adapter (get + set state) [us]")
        for name, us in costs.items():
            print(f"  {name:<22} {us:9.1f}")
    print(f"the paper's 2 s run, medians of {args.repeat} alternated rounds [s]")
    for blocks, walls in run_costs(args.repeat).items():
        plain = walls["plain"]
        for variant, wall in walls.items():
            print(f"  {blocks:<7} {variant:<36} {wall:7.3f}  x{wall / plain:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

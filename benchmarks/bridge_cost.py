"""What one FMI call costs: the same actuator as a pythonfmu FMU and as the native C FMU.

    python -m benchmarks.bridge_cost [--steps 20000] [--fmu-dir build/fmus]

Times setReal (3 commands) + getReal (3 outputs) + doStep per communication step on
``FaultyActuator`` (Python behind pythonfmu's C++ bridge) and ``FaultyActuatorC`` (no Python),
calling the FMU's C functions directly, and an empty setReal alone. The difference is the
price of the bridge per call, the floor under the co-simulation's FMI boundary cost.
"""

from __future__ import annotations

import argparse
import ctypes
import subprocess
import sys
import time
from pathlib import Path

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

from fmus.interface import CHANNEL_NAMES, COMMANDS


def _instance(path: Path):
    md = read_model_description(str(path))
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(path)),
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName="bench")
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    return fmu, {v.name: v.valueReference for v in md.modelVariables}


def per_step_us(path: Path, steps: int) -> tuple[float, float]:
    """(set+get+doStep, empty setReal) in microseconds per call group."""
    fmu, vr = _instance(path)
    get, set_, do_step = (fmu._functions[n] for n in ("fmi2GetReal", "fmi2SetReal", "fmi2DoStep"))
    outputs = (ctypes.c_uint * 3)(*(vr[n] for n in CHANNEL_NAMES))
    inputs = (ctypes.c_uint * 3)(*(vr[n] for n in COMMANDS))
    values, commands = (ctypes.c_double * 3)(), (ctypes.c_double * 3)(0.5, -0.2, 1.0)
    c = fmu.component
    start = time.perf_counter()
    t = 0.0
    for k in range(steps):
        set_(c, inputs, 3, commands)
        get(c, outputs, 3, values)
        do_step(c, t, 1e-3, 1)
        t = (k + 1) * 1e-3
    loop = (time.perf_counter() - start) / steps * 1e6
    start = time.perf_counter()
    for _ in range(steps):
        set_(c, inputs, 3, commands)
    empty_set = (time.perf_counter() - start) / steps * 1e6
    fmu.terminate()
    fmu.freeInstance()
    return loop, empty_set


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=20000)
    parser.add_argument("--fmu-dir", type=Path, default=Path("build/fmus"))
    args = parser.parse_args(argv)
    needed = [args.fmu_dir / "FaultyActuator.fmu", args.fmu_dir / "FaultyActuatorC.fmu"]
    if not all(p.is_file() for p in needed):
        subprocess.run([sys.executable, "-m", "orchestration.cli", "build", "FaultyActuator",
                        "FaultyActuatorC", "--out", str(args.fmu_dir)], check=True)
    python_loop, python_set = per_step_us(needed[0], args.steps)
    native_loop, native_set = per_step_us(needed[1], args.steps)
    print(f"set+get+doStep per step: pythonfmu {python_loop:.1f} us, C {native_loop:.1f} us "
          f"(ratio {python_loop / native_loop:.1f})")
    print(f"empty setReal of 3 values: pythonfmu {python_set:.2f} us, C {native_set:.2f} us; "
          f"bridge + adapter + Python core per call ~ {(python_loop - native_loop) / 3:.1f} us more")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Issue 24's measure: the cost of one exchanged value of an FMI 3.0 block in the master's
compiled step loop against an FMI 2.0 block's (the target: FMI 3.0 within 10 %).

    python -m benchmarks.fmi3_exchange                 # callgrind counts and alternated times
    python -m benchmarks.fmi3_exchange --no-callgrind  # the times only

The same C model (benchmarks/exchange_model.c: N Float64 inputs, N state outputs) is exported
as an FMI 2.0 and as an FMI 3.0 co-simulation FMU, for N = 8 and N = 64. A system of two
instances of one export, each one's outputs feeding the other's inputs (2 N values a step, one
fmi2GetReal/fmi3GetFloat64 and one Set of N values per block), runs with
``stepping="compiled"`` for two lengths at H = 1 ms, recording one signal once.

* callgrind (valgrind, as benchmarks.fmi_layer): the instructions of the kernel
  (orchestration/master/stepping.c, compiled with -g) and of the FMUs' own code, per step (the
  difference of the two lengths over that of their steps); per exchanged value the difference
  of N = 64 and N = 8 over the difference of their values (the per-step costs, the doSteps,
  cancel out). Repeatable to the instruction.
* wall clock: the CPU time (time.process_time) of the two lengths in this process, the FMI 2.0
  and the FMI 3.0 runs alternated, medians of --repeat; per value as above.
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
import zipfile
from pathlib import Path

from fmpy import platform, platform_tuple

from benchmarks.fmi_layer import debug_compiler, own_instructions
from benchmarks.instructions import valgrind_missing

ROOT = Path(__file__).resolve().parents[1]
MODEL = Path(__file__).with_name("exchange_model.c")
STEP = 1e-3
N_VALUES = (8, 64)
TOKEN = "{5c1e7d2a-3b4f-4e6a-9d8c-1f2e3a4b5c6d}"
_RUN = ("import os, sys\n"
        "sys.path.insert(0, sys.argv[4])\n"
        "from benchmarks.fmi3_exchange import run\n"
        "run(sys.argv[1], int(sys.argv[2]), float(sys.argv[3]))\n"
        "os._exit(0)\n")


def model_description(version: int, n: int) -> str:
    """The model description of the export ``version`` (2 or 3) of N = ``n`` values."""
    if version == 3:
        rows = [f'    <Float64 name="u_{i}" valueReference="{i}" causality="input" start="0"/>'
                for i in range(n)]
        rows += [f'    <Float64 name="y_{i}" valueReference="{n + i}" causality="output" '
                 'variability="continuous" initial="exact" start="0"/>' for i in range(n)]
        return "\n".join([
            '<?xml version="1.0" encoding="UTF-8"?>',
            f'<fmiModelDescription fmiVersion="3.0" modelName="Exchange" '
            f'instantiationToken="{TOKEN}">',
            '  <CoSimulation modelIdentifier="Exchange" '
            'canHandleVariableCommunicationStepSize="true"/>',
            "  <ModelVariables>", *rows, "  </ModelVariables>", "  <ModelStructure>",
            *(f'    <Output valueReference="{n + i}" dependencies=""/>' for i in range(n)),
            "  </ModelStructure>", "</fmiModelDescription>", ""])
    rows = [f'    <ScalarVariable name="u_{i}" valueReference="{i}" causality="input" '
            'variability="continuous"><Real start="0"/></ScalarVariable>' for i in range(n)]
    rows += [f'    <ScalarVariable name="y_{i}" valueReference="{n + i}" causality="output" '
             'variability="continuous" initial="exact"><Real start="0"/></ScalarVariable>'
             for i in range(n)]
    return "\n".join([
        '<?xml version="1.0" encoding="UTF-8"?>',
        f'<fmiModelDescription fmiVersion="2.0" modelName="Exchange" guid="{TOKEN}">',
        '  <CoSimulation modelIdentifier="Exchange" '
        'canHandleVariableCommunicationStepSize="true"/>',
        "  <ModelVariables>", *rows, "  </ModelVariables>", "  <ModelStructure>",
        "    <Outputs>",
        *(f'      <Unknown index="{n + i + 1}" dependencies=""/>' for i in range(n)),
        "    </Outputs>", "  </ModelStructure>", "</fmiModelDescription>", ""])


def build(folder: Path, version: int, n: int) -> Path:
    """The FMU of the export ``version`` of N = ``n`` values in ``folder``."""
    from tests.support.fmi3_harness import build_library

    out = folder / f"fmi{version}_{n}"
    out.mkdir(parents=True, exist_ok=True)
    defines = {"EXCHANGE_FMI": str(version), "EXCHANGE_N": str(n),
               "EXCHANGE_TOKEN": f'"{TOKEN}"'}
    library = build_library(MODEL, out / "Exchange.so", defines, version)
    fmu = out / "Exchange.fmu"
    with zipfile.ZipFile(fmu, "w") as archive:
        archive.writestr("modelDescription.xml", model_description(version, n))
        archive.write(library, f"binaries/{platform_tuple if version == 3 else platform}/"
                               "Exchange.so")
    return fmu


def system(fmu: str | Path, n: int):
    """Two instances of ``fmu``, each one's y_i feeding the other's u_i."""
    from orchestration.system.description import Component, Connection, SystemDescription

    connections = [Connection(a, f"y_{i}", b, f"u_{i}") for a, b in (("a", "b"), ("b", "a"))
                   for i in range(n)]
    return SystemDescription(name="exchange", start_time=0.0, stop_time=1.0,
                             base_dir=Path(fmu).parent,
                             components=[Component("a", str(fmu), {}),
                                         Component("b", str(fmu), {})],
                             connections=connections)


def run(fmu: str, n: int, stop_time: float):
    """One run of the system of ``fmu`` to ``stop_time`` in the compiled loop."""
    from orchestration.master.simulation import simulate

    result = simulate(system(fmu, n), stop_time=stop_time, step=STEP, stepping="compiled",
                      output_interval=stop_time, record=["a.y_0"], envelope="off")
    assert result.stepping == "compiled" and result.completed
    return result


def counted(fmu: Path, n: int, stop_time: float, cache: Path) -> int:
    """The kernel's and the FMUs' own instructions (callgrind) of one fresh process's run."""
    with tempfile.TemporaryDirectory(prefix="timoshenko_fmi3_exchange_") as folder:
        script, out = Path(folder) / "run.py", Path(folder) / "out"
        script.write_text(_RUN)
        done = subprocess.run(
            ["valgrind", "--tool=callgrind", f"--callgrind-out-file={out}", sys.executable,
             str(script), str(fmu), str(n), repr(stop_time), str(ROOT)],
            cwd=ROOT, capture_output=True, text=True,
            env={**os.environ, "TIMOSHENKO_COSIM_CACHE": str(cache)})
        if done.returncode != 0:
            sys.exit(f"error: callgrind run failed (exit {done.returncode}):\n"
                     f"{done.stderr[-2000:]}")
        return sum(own_instructions(out).values())


def per_value(per_step: dict) -> dict:
    """{version: the marginal cost of one exchanged value}: (cost(N = 64) - cost(N = 8)) over
    the difference of the values exchanged a step (2 N)."""
    low, high = N_VALUES
    return {v: (per_step[(v, high)] - per_step[(v, low)]) / (2 * (high - low)) for v in (2, 3)}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--short", type=float, default=0.5, help="short run [s] (default 0.5)")
    parser.add_argument("--long", type=float, default=2.5, help="long run [s] (default 2.5)")
    parser.add_argument("--timed-long", type=float, default=100.0,
                        help="long run of the timings [s] (default 100)")
    parser.add_argument("--repeat", type=int, default=5, help="timed runs each (default 5)")
    parser.add_argument("--no-callgrind", action="store_true", help="the timings only")
    args = parser.parse_args(argv)
    if not args.no_callgrind and valgrind_missing():
        return 2
    work = Path(tempfile.mkdtemp(prefix="timoshenko_fmi3_exchange_"))
    try:
        fmus = {(v, n): build(work / "fmus", v, n) for v in (2, 3) for n in N_VALUES}
        steps = round(args.long / STEP) - round(args.short / STEP)
        if not args.no_callgrind:
            os.environ["CC"] = debug_compiler(work)  # the kernel's lines named (stepping.c)
            cache = work / "cache"
            run(str(fmus[(2, N_VALUES[0])]), N_VALUES[0], 0.01)  # the kernel built once
            per_step = {}
            for n in N_VALUES:
                for v in (2, 3):  # alternated (callgrind counts repeat anyway)
                    short, long = (counted(fmus[(v, n)], n, t, cache)
                                   for t in (args.short, args.long))
                    per_step[(v, n)] = (long - short) / steps
                    print(f"FMI {v}.0, N = {n:2d}: {per_step[(v, n)]:8.1f} instructions a "
                          f"step (kernel + FMUs, {2 * n} values)", flush=True)
            values = per_value(per_step)
            print(f"per exchanged value: FMI 2.0 {values[2]:.2f}, FMI 3.0 {values[3]:.2f} "
                  f"instructions; FMI 3.0 / FMI 2.0 = {values[3] / values[2]:.3f}")
            for n in N_VALUES:
                print(f"per step at N = {n}: FMI 3.0 / FMI 2.0 = "
                      f"{per_step[(3, n)] / per_step[(2, n)]:.3f}")
        timed_steps = round(args.timed_long / STEP) - round(args.short / STEP)
        times: dict = {key: [] for key in fmus}
        for (v, n), fmu in fmus.items():  # warm: the kernel, the extraction, the checks
            run(str(fmu), n, args.short)
        for _ in range(args.repeat):
            for n in N_VALUES:
                for v in (2, 3):  # alternated: a slow phase of the machine hits both
                    spent = []
                    for t in (args.short, args.timed_long):
                        started = time.process_time()
                        run(str(fmus[(v, n)]), n, t)
                        spent.append(time.process_time() - started)
                    times[(v, n)].append((spent[1] - spent[0]) / timed_steps)
        medians = {key: statistics.median(values) for key, values in times.items()}
        for (v, n), value in sorted(medians.items(), key=lambda item: (item[0][1], item[0][0])):
            print(f"CPU time FMI {v}.0, N = {n:2d}: {value * 1e9:8.0f} ns a step "
                  f"(median of {args.repeat})")
        values = per_value(medians)
        print(f"CPU time per exchanged value: FMI 2.0 {values[2] * 1e9:.1f} ns, FMI 3.0 "
              f"{values[3] * 1e9:.1f} ns; FMI 3.0 / FMI 2.0 = {values[3] / values[2]:.3f}")
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())

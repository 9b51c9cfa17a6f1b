"""Issue 16's measure: the instructions the native co-simulation spends outside the cores per
communication step (the FMI layer of the C FMUs and the master's compiled step loop), counted
by valgrind's callgrind in the paper's run on ``blocks="native"``.

    python -m benchmarks.fmi_layer                        # this checkout
    python -m benchmarks.fmi_layer /path/to/old/checkout  # and another one

Per checkout (its own ``.venv``, as for benchmarks.instructions), the FMUs and the kernel
compiled with ``-g`` added (the line tables name each function's file; gcc's code is the same
with or without), the paper's native run for two lengths (``--short``, ``--long`` s at
H = 1 ms) in fresh processes; of each, every function's own instructions in the FMUs'
libraries and every instruction of orchestration/master/stepping.c (wherever callgrind attributes the
kernel's code: the body of a function ctypes calls is counted under libffi's), split into the
cores (the functions of native/*/*_core.c) and the rest: the FMI layer. The difference of the
two lengths over the difference of their steps is the cost of one communication step. The
cores' calls into libm (tanh, sin, ...) are in neither; the monolithic loop of the same cores
(benchmarks/native_monolithic.c) runs them with no FMI at all.
"""

from __future__ import annotations

import os
import re
import shlex
import shutil
import sys
import tempfile
from collections import defaultdict
from pathlib import Path

from benchmarks.instructions import (STEP, build_and_cache, checkouts_parser, instructions,
                                     valgrind_missing)

_FMU_LIBRARY = re.compile(r"/binaries/[^/]+/([^/]+)\.so$")
_CORE_FILE = re.compile(r"_core\.c$")
_KERNEL_FILE = "stepping.c"
_NAMED = re.compile(r"\((\d+)\)(?: (.*))?")


def own_instructions(out: Path) -> dict[tuple[str, str, bool], int]:
    """(library or "kernel", function, a core's) -> its own instructions in the callgrind output
    ``out`` (costs of calls excluded), for the FMUs' libraries and the kernel's code."""
    names: dict[str, dict[str, str]] = {"ob": {}, "fl": {}, "fn": {}}
    kinds = {"ob": "ob", "fl": "fl", "fi": "fl", "fe": "fl", "fn": "fn",
             "cob": "ob", "cfi": "fl", "cfl": "fl", "cfn": "fn"}
    costs: dict[tuple[str, str, bool], int] = defaultdict(int)
    current = {"ob": "", "fl": "", "fn": ""}
    line_file, skip_next = "", False
    for line in out.read_text(errors="replace").splitlines():
        key, equals, rest = line.partition("=")
        if equals and key in kinds:  # a (compressed) name: "(id) name" defines, "(id)" reuses
            match, table = _NAMED.match(rest), names[kinds[key]]
            if match is not None and match.group(2) is not None:
                table[match.group(1)] = match.group(2)
            name = rest if match is None else table.get(match.group(1), "")
            if key in current:
                current[key] = name
            if key in ("fl", "fi", "fe"):
                line_file = name
            continue
        if key == "calls" and equals:
            skip_next = True  # the next cost line is the call's inclusive cost
            continue
        if not line or not (line[0].isdigit() or line[0] in "+-*"):
            continue
        if skip_next:
            skip_next = False
            continue
        cost = int(line.split()[-1])
        library = _FMU_LIBRARY.search(current["ob"])
        if line_file.endswith(_KERNEL_FILE) and library is None:
            costs[("kernel", current["fn"], False)] += cost
        elif library is not None:
            costs[(library.group(1), current["fn"], bool(_CORE_FILE.search(current["fl"])))] += cost
    return costs


def layer_per_step(checkout: Path, short: float, long: float):
    """(FMI layer, cores) instructions per step, and the layer's functions per step, largest
    first."""
    fmu_dir, cache = build_and_cache(checkout, short, "native")
    counted = []
    with tempfile.TemporaryDirectory(prefix="timoshenko_fmi_layer_") as folder:
        for stop_time in (short, long):
            out = Path(folder) / f"{stop_time}.out"
            instructions(checkout, stop_time, fmu_dir, cache, "native", keep=out)
            counted.append(own_instructions(out))
    shutil.rmtree(cache, ignore_errors=True)
    steps = round(long / STEP) - round(short / STEP)
    per_step = {key: (counted[1].get(key, 0) - counted[0].get(key, 0)) / steps
                for key in counted[1]}
    layer = sum(v for (_, _, core), v in per_step.items() if not core)
    cores = sum(v for (_, _, core), v in per_step.items() if core)
    functions = sorted(((v, f"{lib}:{fn}") for (lib, fn, core), v in per_step.items()
                        if not core and v >= 1), reverse=True)
    return layer, cores, functions


def debug_compiler(folder: Path) -> str:
    """A C compiler command in ``folder``: $CC (or gcc) with -g added."""
    wrapper = folder / "cc-g"
    wrapper.write_text(f'#!/bin/sh\nexec {shlex.quote(os.environ.get("CC") or "gcc")} -g "$@"\n')
    wrapper.chmod(0o755)
    return str(wrapper)


def main(argv: list[str] | None = None) -> int:
    parser = checkouts_parser(__doc__.split("\n\n")[0], 1.0, 3.0)
    parser.add_argument("--top", type=int, default=12, help="functions listed (default 12)")
    args = parser.parse_args(argv)
    if valgrind_missing():
        return 2
    if not 0 < args.short < args.long:
        print(f"error: --short {args.short} and --long {args.long}: need 0 < short < long",
              file=sys.stderr)
        return 2
    here = Path(__file__).resolve().parents[1]
    rows = []
    tools = tempfile.TemporaryDirectory(prefix="timoshenko_fmi_layer_cc_")
    os.environ["CC"] = debug_compiler(Path(tools.name))  # the builds and the kernel's
    for checkout in [here, *[p.resolve() for p in args.other]]:
        layer, cores, functions = layer_per_step(checkout, args.short, args.long)
        rows.append(layer)
        print(f"{checkout}: per communication step {layer:.0f} instructions in the FMI layer "
              f"(FMUs + kernel, cores excluded), {cores:.0f} in the cores; paper 10 s run "
              f"{layer * 1e4 / 1e6:.1f} M + {cores * 1e4 / 1e6:.1f} M", flush=True)
        for per_step, name in functions[:args.top]:
            print(f"    {per_step:8.1f}  {name}")
    for checkout, layer in zip(args.other, rows[1:]):
        print(f"{here.name} / {checkout.name}: FMI layer per step {rows[0] / layer:.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

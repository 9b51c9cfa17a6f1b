"""The ``timoshenko-cosim build`` subcommand: the project's FMUs (and their native twins) built into a folder."""

from __future__ import annotations

import sys
from pathlib import Path

from ..system.defaults import FMU_DIR as DEFAULT_FMU_DIR
from .common import is_folder_or_new

NAME = "build"
HELP = "build the project's FMUs with pythonfmu"
DESCRIPTION = None


def add_arguments(parser) -> None:
    parser.add_argument("--out", type=Path, default=DEFAULT_FMU_DIR,
                        help="folder for the .fmu files (default: build/fmus)")
    parser.add_argument("fmu", nargs="*", help="model identifiers to build (default: all "
                        "pythonfmu FMUs; the native ones end in C, e.g. FaultyActuatorC)")
    parser.add_argument("--native", action="store_true",
                        help="also build the native FMUs, the blocks in C (gcc, no Python)")
    from fmus.c_toolchain import add_win64_argument

    add_win64_argument(parser)


def run(args) -> int:
    """The ``build`` subcommand."""
    from fmus.blocks import BLOCKS
    from fmus.build import build_fmu
    from fmus.native import (NATIVE_BLOCKS, NativeBuildError, build_native,
                             win64_compiler, win64_missing)

    names = list(args.fmu or BLOCKS)
    if args.native:
        names += [name for name in NATIVE_BLOCKS if name not in names]
    unknown = [name for name in names if name not in BLOCKS and name not in NATIVE_BLOCKS]
    if unknown:
        from ..system.suggest import unknown as unknown_name

        for name in unknown:
            print(f"error: build: {unknown_name(name, [*BLOCKS, *NATIVE_BLOCKS], 'FMU')}",
                  file=sys.stderr)
        return 2
    if not is_folder_or_new(args.out, "build"):
        return 2
    from ..files.atomic import describe_os_error
    from ..system.fmu_dir import record_builds

    if (any(name in NATIVE_BLOCKS for name in names) and args.win64 is None
            and win64_compiler() is None):
        print(f"note: {win64_missing()}")
    built = {}
    for name in names:
        try:
            if name in NATIVE_BLOCKS:
                twin = NATIVE_BLOCKS[name].python_identifier
                built[name] = build_native(name, args.out, python_fmu=built.get(twin),
                                           win64=args.win64)
            else:
                built[name] = build_fmu(name, args.out)
            record_builds(args.out, [built[name]])  # the project's own: a run may rebuild it
        except NativeBuildError as error:
            print(f"error: {error}", file=sys.stderr)
            return 1
        except OSError as error:  # a folder it may not write, a full disk: no file torn
            print(f"error: build: writing {name}.fmu into {args.out} failed: "
                  f"{describe_os_error(error)}", file=sys.stderr)
            return 1
        print(f"built {built[name]}")
    return 0

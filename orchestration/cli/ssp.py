"""The ``timoshenko-cosim ssp`` subcommand: the built-in systems written as SSP 1.0 archives and
``.ssd`` files."""

from __future__ import annotations

import sys
from pathlib import Path

from ..system.builtin import BUILTIN
from ..system.defaults import STOP_TIME
from .common import is_folder_or_new
from .options import add_fmu_dir_option
from .run_lengths import refused_lengths

NAME = "ssp"
HELP = "write the built-in systems as SSP 1.0 .ssp archives and .ssd files"
DESCRIPTION = None


def add_arguments(parser) -> None:
    parser.add_argument("system", nargs="*", help=f"{', '.join(BUILTIN)} (default: all)")
    parser.add_argument("--out", type=Path, default=Path("build/ssp"), help="folder (default build/ssp)")
    add_fmu_dir_option(parser)
    parser.add_argument("--stop-time", type=float, default=STOP_TIME)


def run(args) -> int:
    """The ``ssp`` subcommand."""
    refused = refused_lengths(args)
    if refused is not None:
        return refused
    from ..system.loading import ensure_fmus
    from ..system.ssp import write_ssd, write_ssp
    from ..system.builtin import builtin_system

    unknown = [name for name in args.system if name not in BUILTIN]
    if unknown:
        from ..system.suggest import unknown as unknown_name

        for name in unknown:
            print(f"error: ssp: {unknown_name(name, BUILTIN, 'system')}", file=sys.stderr)
        return 2
    if not is_folder_or_new(args.out, "ssp"):
        return 2
    fmu_dir = ensure_fmus(args.fmu_dir)
    try:
        for name in args.system or BUILTIN:
            system = builtin_system(name, fmu_dir, args.stop_time)
            print(f"wrote {write_ssp(system, args.out / f'{name}.ssp')}")
            print(f"wrote {write_ssd(system, args.out / f'{name}.ssd')}")
    except OSError as error:
        print(f"error: ssp: writing into {args.out} failed: {error}", file=sys.stderr)
        return 1
    return 0

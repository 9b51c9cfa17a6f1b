"""The ``timoshenko-cosim`` command line."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def _cmd_build(args) -> int:
    from fmus.build import RECIPES, build_fmu

    names = args.fmu or list(RECIPES)
    for name in names:
        path = build_fmu(name, args.out)
        print(f"built {path}")
    return 0


def make_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="timoshenko-cosim",
        description="Co-simulation of boundary fault-tolerant control of a flexible Timoshenko "
                    "arm: build the FMUs, run the paper's scenarios, compare controllers.")
    sub = parser.add_subparsers(dest="command", required=True)

    build = sub.add_parser("build", help="build the project's FMUs with pythonfmu")
    build.add_argument("--out", type=Path, default=Path("build/fmus"),
                       help="folder for the .fmu files (default: build/fmus)")
    build.add_argument("fmu", nargs="*", help="model identifiers to build (default: all)")
    build.set_defaults(func=_cmd_build)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = make_parser().parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())

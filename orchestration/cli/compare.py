"""The ``timoshenko-cosim compare`` subcommand: the proposed and the baseline control under the
same conditions."""

from __future__ import annotations

import sys
from pathlib import Path

from ..system.defaults import STOP_TIME
from .common import report_failure
from .options import add_run_options
from .run_lengths import refused_lengths
from .run_options import add_run_arguments, output_options, run_options

NAME = "compare"
HELP = "proposed vs baseline control under the same conditions"
DESCRIPTION = None


def add_arguments(parser) -> None:
    add_run_options(parser, with_system=False)
    add_run_arguments(parser, "algorithm", "extrapolation", "corrections", "rollback_fallback",
                      "tolerance", "max_halvings", "error_estimate")
    for side, system in (("proposed", "paper"), ("baseline", "baseline")):
        parser.add_argument(f"--set-{side}", action="append", default=[],
                            metavar="COMPONENT.PARAMETER=VALUE",
                            help=f"override a parameter of the {side} side ({system}) only, "
                                 "after --set (repeatable)")
    parser.add_argument("--replace", action="append", default=[],
                        metavar="[SIDE:]COMPONENT=PATH.fmu",
                        help="swap a block of one side (proposed, baseline) for another FMU, "
                             "as run --replace does (repeatable; without SIDE: both sides), "
                             "e.g. baseline:controller=MyLaw.fmu compares your law with the "
                             "paper's")
    parser.add_argument("--map", action="append", default=[],
                        metavar="[SIDE:]COMPONENT.NAME=VARIABLE",
                        help="the names of a replaced component of one side, as run --map "
                             "(repeatable; without SIDE: both sides)")
    for side in ("proposed", "baseline"):
        parser.add_argument(f"--replace-{side}", action="append", default=[],
                            metavar="COMPONENT=PATH.fmu",
                            help=f"--replace {side}:COMPONENT=PATH.fmu")
        parser.add_argument(f"--map-{side}", action="append", default=[],
                            metavar="COMPONENT.NAME=VARIABLE",
                            help=f"--map {side}:COMPONENT.NAME=VARIABLE")


def run(args) -> int:
    """The ``compare`` subcommand."""
    refused = refused_lengths(args)
    if refused is not None:
        return refused
    if args.stop_time is None:  # the built-in systems' 10 s
        args.stop_time = STOP_TIME
    from ..api import compare_systems
    from ..master.simulation import SimulationError
    from ..system.description import SystemDescriptionError
    from ..results.metrics import format_comparison
    from ..files.lock import OutputFolderError

    out = args.out or Path("results") / "compare"
    try:
        reports = compare_systems(out, fmu_dir=args.fmu_dir,
                                  set=args.set, set_proposed=args.set_proposed,
                                  set_baseline=args.set_baseline,
                                  options=run_options(args),
                                  output=output_options(args, None),
                                  replace=args.replace, replace_proposed=args.replace_proposed,
                                  replace_baseline=args.replace_baseline, map=args.map,
                                  map_proposed=args.map_proposed, map_baseline=args.map_baseline)
    except SimulationError as error:
        return report_failure(error)
    except (OutputFolderError, SystemDescriptionError, ValueError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    if not args.quiet:  # --quiet: the folder alone (the table is comparison.json)
        for side, report in reports.items():
            print(f"{side}: {report.label}")
        print(format_comparison({label: r.metrics for label, r in reports.items()}))
    print(f"figures and metrics in {out}/ (comparison.{args.figure_format}, comparison.json)")
    return 0

"""The ``timoshenko-cosim run`` subcommand: one system through its FMUs; results, figures, metrics."""

from __future__ import annotations

import errno
import sys
from pathlib import Path

from .common import report_failure
from .options import add_run_options, add_sandbox_options
from .run_lengths import refused_lengths
from .run_options import add_run_arguments, output_options, run_options

NAME = "run"
HELP = "run a system through the FMUs; write results, figures, metrics"
DESCRIPTION = None


def add_arguments(parser) -> None:
    add_run_options(parser)
    add_run_arguments(parser, "output_interval", "profile_interval", "algorithm")
    parser.add_argument("--replace", action="append", default=[], metavar="COMPONENT=PATH.fmu",
                        help="swap a block for another FMU (repeatable); connections into inputs "
                             "and bindings of parameters it does not have are dropped (a warning "
                             "lists them)")
    parser.add_argument("--map", action="append", default=[], metavar="COMPONENT.NAME=VARIABLE",
                        help="the system's connector or parameter NAME of a replaced COMPONENT is "
                             "the replacement's VARIABLE (repeatable), e.g. controller.theta=y_meas")
    add_run_arguments(parser, "figures")
    add_sandbox_options(parser)
    add_run_arguments(parser)  # the others: --stepping, and any new one at the end


def run(args) -> int:
    """The ``run`` subcommand."""
    refused = refused_lengths(args)
    if refused is not None:
        return refused
    from ..api import simulate_system
    from ..master.simulation import SimulationError
    from ..results.metrics import format_metrics
    from ..files.lock import OutputFolderError
    from ..files.sandbox import size_limit_bytes
    from ..system.description import SystemDescriptionError
    from ..master.stepping import SteppingUnavailable

    out = args.out or Path("results") / Path(str(args.system)).stem
    try:
        report = simulate_system(
            args.system, fmu_dir=args.fmu_dir, set=args.set, replace=args.replace, map=args.map,
            allow_external_fmus=args.allow_external_fmus,
            ssp_size_limit=size_limit_bytes(args.ssp_size_limit),
            options=run_options(args), output=output_options(args, out))
    except (SystemDescriptionError, SteppingUnavailable, OutputFolderError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    except SimulationError as error:
        if error.result is not None:
            _say_run_notes(error.result)
        print(f"partial results in {out}", file=sys.stderr)
        return report_failure(error)
    except ValueError as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    except OSError as error:  # writing the results after the run, e.g. on a full disk
        full = "the disk is full: " if error.errno == errno.ENOSPC else ""
        print(f"\nFAILED: writing the results into {out} failed: {full}{error}", file=sys.stderr)
        return 1
    if not args.quiet:  # --quiet: the folder alone (the notes and metrics are in metrics.json)
        _say_run_notes(report.result)
        if args.profile_interval is not None and not report.result.arm:
            print(f"note: --profile-interval {args.profile_interval:g} s is not used: this "
                  "system has no profiles (the arm's deflection and rotation arrays)",
                  file=sys.stderr)
        print(format_metrics(report.metrics, f"{report.label}: metrics"))
        if report.error_estimate is not None:
            print("\n".join(report.error_estimate.lines()))
    print(f"results, figures and metrics in {out}/")
    return 0


def _say_run_notes(result) -> None:
    """One line each on stdout: the inputs that ran at their start values, the block that
    ended the run (``SimulationResult.run_notes``, in metrics.json too)."""
    notes = result.run_notes()
    if "unfed_inputs" in notes:
        print("inputs fed by no connection and no value run at their start values: "
              + ", ".join(notes["unfed_inputs"]))
    if "no_rollback" in notes:
        print("blocks that cannot get and set their state kept the run to the prediction (no "
              "corrections, --rollback-fallback): " + ", ".join(notes["no_rollback"]))
    if "adaptive" in notes:
        counts = notes["adaptive"]
        print(f"error control: {counts['substeps']} sub-steps taken, {counts['rejected']} "
              f"rejected, {counts['forced']} taken at the finest above the tolerance; the "
              f"finest used H/2^{counts['finest_halvings']}")
    if "terminated" in notes:
        ended = notes["terminated"]
        print(f"{ended['component']} asked to end the simulation: the run ended at "
              f"t = {ended['time']:.6g} s")

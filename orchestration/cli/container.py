"""``timoshenko-cosim container``: a system as one FMU for tools that take one FMU
(``orchestration.export.container``)."""

from __future__ import annotations

import sys
from pathlib import Path

from ..system.builtin import BUILTIN
from ..system.defaults import BLOCK_SET, BLOCK_SETS, STEP
from .options import add_fmu_dir_option, add_sandbox_options
from .run_lengths import refused_lengths
from .run_options import add_run_arguments

NAME = "container"

HELP = "build a system (the closed loop) as one FMI 2.0 co-simulation FMU for other tools"
DESCRIPTION = ("Build a system's blocks and connections into one FMI 2.0 co-simulation FMU "
               "(an fmu-manipulation-toolbox container, the blocks stepped one after the "
               "other): every parameter exposed as COMPONENT.PARAMETER with the system's "
               "value as its start, every block output as COMPONENT.OUTPUT. docs/other-masters.md "
               "'One FMU for other tools'.")


def add_arguments(parser) -> None:
    parser.add_argument("system", nargs="?", default="paper",
                        help=f"built-in system ({', '.join(BUILTIN)}) or an .ssd/.ssp file "
                             "(default: paper)")
    parser.add_argument("--out", type=Path, default=None, metavar="FILE.fmu",
                        help="the container (default build/container/<system>.fmu); its stem "
                             "is the model identifier")
    parser.add_argument("--step", type=float, default=STEP,
                        help=f"communication step [s], the container's internal step and its "
                             f"DefaultExperiment's (default {STEP:g})")
    parser.add_argument("--stop-time", type=float, default=None,
                        help="the DefaultExperiment's stop time [s] (default: the system's)")
    parser.add_argument("--set", action="append", default=[], metavar="COMPONENT.PARAMETER=VALUE",
                        help="override a parameter's start value in the container (repeatable)")
    parser.add_argument("--replace", action="append", default=[], metavar="COMPONENT=PATH.fmu",
                        help="put another FMU in for a block (repeatable), as for run")
    parser.add_argument("--map", action="append", default=[], metavar="COMPONENT.NAME=VARIABLE",
                        help="names of a replaced block, as for run")
    parser.add_argument("--blocks", choices=BLOCK_SETS, default=BLOCK_SET,
                        help="python (default): the FMUs the system names; native: each "
                             "pythonfmu block on its C twin in --fmu-dir (a container with no "
                             "Python inside), before any --replace")
    add_run_arguments(parser, "extrapolation", "corrections")  # refused but 0: their
    # messages say why
    add_fmu_dir_option(parser)
    add_sandbox_options(parser)


def run(args) -> int:
    """The ``container`` subcommand."""
    refused = refused_lengths(args)
    if refused is not None:
        return refused
    import subprocess

    from ..export.container import ALGORITHM, make_container
    from ..master.envelope import STEP_LIMITS
    from ..files.sandbox import size_limit_bytes
    from ..system.description import SystemDescriptionError

    try:
        report = make_container(
            args.system, args.out, fmu_dir=args.fmu_dir, step=args.step,
            stop_time=args.stop_time, set=args.set, replace=args.replace, map=args.map, blocks=args.blocks,
            allow_external_fmus=args.allow_external_fmus,
            ssp_size_limit=size_limit_bytes(args.ssp_size_limit),
            extrapolation=args.extrapolation, corrections=args.corrections)
    except (SystemDescriptionError, ValueError) as error:
        print(f"error: container: {error}", file=sys.stderr)
        return 2
    except ImportError as error:
        print(f"error: container: {error.name or error}: not installed (pip install -e "
              f"'.[interop]' brings fmu-manipulation-toolbox)", file=sys.stderr)
        return 1
    except subprocess.CalledProcessError as error:  # ensure_fmus: the build failed
        print(f"error: container: building the FMUs into {args.fmu_dir} failed ({error})",
              file=sys.stderr)
        return 1
    except OSError as error:
        print(f"error: container: writing {args.out or 'the container'} failed: {error}",
              file=sys.stderr)
        return 1
    for note in report.notes:
        print(f"note: container builder: {note}", file=sys.stderr)
    content, limit = report.content, STEP_LIMITS[ALGORITHM]
    print(f"wrote {report.path}: {len(content.fmu_names)} blocks, {len(content.links)} links, "
          f"{len(content.inputs)} parameters and inputs, {len(content.outputs)} outputs, "
          f"{len(content.starts)} start values; DefaultExperiment {report.system.start_time:g} "
          f"to {report.stop_time:g} s, step {report.step:g} s")
    print(f"schedule: the blocks one after the other ({', '.join(content.fmu_names)}), each "
          f"on the outputs just produced; `timoshenko-cosim run --algorithm {ALGORITHM}` is the "
          f"same run")
    if not content.links:  # no loop: no step limit of the coupling
        return 0
    if report.step > limit.stable:
        print(f"warning: --step {report.step:g} s is above the step at which both built-in "
              f"loops are stable under this schedule, H <= {limit.stable:g} s ({limit.measured}); "
              f"the loop may diverge", file=sys.stderr)
    else:
        print(f"step {report.step:g} s: within H <= {limit.stable:g} s, where both built-in "
              f"loops are stable under this schedule ({limit.measured})")
    return 0

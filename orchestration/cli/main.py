"""The ``timoshenko-cosim`` command line: build, ssp, run, compare."""

from __future__ import annotations

import argparse
import errno
import math
import sys
from pathlib import Path

from ..system.defaults import (FMU_DIR as DEFAULT_FMU_DIR, OUTPUT_INTERVAL, PROFILE_INTERVAL,
                               STEP, STOP_TIME)
from ..system.fmu_dir import FMU_DIR_HELP
from ..files.sandbox import (add_sandbox_options)  # noqa: F401  (re-exported: cli.add_sandbox_options)
from .run_options import add_run_arguments, output_options, run_options


def _cmd_build(args) -> int:
    from fmus.blocks import BLOCKS
    from fmus.build import build_fmu
    from fmus.native import NATIVE_BLOCKS, NativeBuildError, build_native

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
    if not _is_folder_or_new(args.out, "build"):
        return 2
    from ..files.atomic import describe_os_error
    from ..system.fmu_dir import record_builds

    built = {}
    for name in names:
        try:
            if name in NATIVE_BLOCKS:
                twin = NATIVE_BLOCKS[name].python_identifier
                built[name] = build_native(name, args.out, python_fmu=built.get(twin))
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



def _cmd_new(args) -> int:
    from fmus.new import NewBlockError, new_block

    try:
        files = new_block(args.role, args.name, args.out)
    except NewBlockError as error:
        print(f"error: new: {error}", file=sys.stderr)
        return 2
    except OSError as error:
        print(f"error: new: writing {args.out or args.name} failed: {error}", file=sys.stderr)
        return 1
    folder = files[0].parent.parent
    for file in files:
        print(f"wrote {file}")
    print(f"next, in {folder}: edit {files[1].relative_to(folder)}, then `python -m pytest -q`, "
          f"`python make_fmu.py` (README.md there)")
    return 0


def _cmd_host_env(args) -> int:
    import os

    from ..export.masters import ecos_binary, format_host_env, host_env

    try:
        env = host_env()
    except RuntimeError as error:
        print(f"error: {error}", file=sys.stderr)
        return 1
    command = list(args.command)
    if command and command[0] == "--":
        command = command[1:]
    if not command:
        sys.stdout.write(format_host_env())
        return 0
    if command[0] == "ecos":  # the ecos binary inside the ecospy wheel
        try:
            command[0] = str(ecos_binary())
        except (ImportError, FileNotFoundError) as error:
            print(f"error: {error}", file=sys.stderr)
            return 1
    sys.stdout.flush()
    sys.stderr.flush()
    try:  # replace this process: the command's pid, signals and exit status are its own
        os.execvpe(command[0], command, {**os.environ, **env})
    except OSError as error:
        print(f"error: {command[0]}: {error}", file=sys.stderr)
        return 127


def _cmd_ssp(args) -> int:
    from ..system.loading import ensure_fmus
    from ..system.ssp import write_ssd, write_ssp
    from ..system.builtin import BUILTIN, builtin_system

    unknown = [name for name in args.system if name not in BUILTIN]
    if unknown:
        from ..system.suggest import unknown as unknown_name

        for name in unknown:
            print(f"error: ssp: {unknown_name(name, BUILTIN, 'system')}", file=sys.stderr)
        return 2
    if not _is_folder_or_new(args.out, "ssp"):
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


def _is_folder_or_new(out: Path, command: str) -> bool:
    """Whether --out can be a folder: one, or nothing yet below existing folders (else says so)."""
    from ..files.lock import file_in_the_way

    file = file_in_the_way(out)
    if file is not None:
        print(f"error: {command}: --out {out}: {file} is a file, not a folder", file=sys.stderr)
    return file is None


def _report_failure(error) -> int:
    from ..master.simulation import SimulationInterrupted

    interrupted = isinstance(error, SimulationInterrupted)
    print(f"\n{_stopped_by() if interrupted else 'FAILED'}: {error}", file=sys.stderr)
    if error.result is not None and len(error.result.signals):  # none if it failed at setup
        print(f"recorded up to t = {error.result.signals['time'][-1]:.6g} s "
              f"({len(error.result.signals)} rows)", file=sys.stderr)
    return _interrupted_status() if interrupted else 1


def _stopped_by() -> str:
    """How the command was stopped: 'interrupted' (Ctrl-C) or 'terminated (SIGTERM)'."""
    from ..master.interrupts import TERMINATED_EXIT_STATUS

    return "terminated (SIGTERM)" if _interrupted_status() == TERMINATED_EXIT_STATUS \
        else "interrupted"


def _interrupted_status() -> int:
    from ..master.interrupts import interrupted_exit_status

    return interrupted_exit_status()


def _cmd_run(args) -> int:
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
        return _report_failure(error)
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
    print(f"results, figures and metrics in {out}/")
    return 0


def _say_run_notes(result) -> None:
    """One line each on stdout: the inputs that ran at their start values, the block that
    ended the run (``SimulationResult.run_notes``, in metrics.json too)."""
    notes = result.run_notes()
    if "unfed_inputs" in notes:
        print("inputs fed by no connection and no value run at their start values: "
              + ", ".join(notes["unfed_inputs"]))
    if "terminated" in notes:
        ended = notes["terminated"]
        print(f"{ended['component']} asked to end the simulation: the run ended at "
              f"t = {ended['time']:.6g} s")


def _cmd_compare(args) -> int:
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
        return _report_failure(error)
    except (OutputFolderError, SystemDescriptionError, ValueError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    if not args.quiet:  # --quiet: the folder alone (the table is comparison.json)
        for side, report in reports.items():
            print(f"{side}: {report.label}")
        print(format_comparison({label: r.metrics for label, r in reports.items()}))
    print(f"figures and metrics in {out}/ (comparison.{args.figure_format}, comparison.json)")
    return 0


def _add_run_options(parser, with_system=True):
    if with_system:
        parser.add_argument("system", nargs="?", default="paper",
                            help="built-in system (paper, baseline, free), an .ssd/.ssp file or "
                                 "a lone .fmu (default: paper)")
    add_run_arguments(parser, "stop_time", "step")
    parser.add_argument("--set", action="append", default=[], metavar="COMPONENT.PARAMETER=VALUE",
                        help="override a parameter (repeatable), e.g. --set actuator.tip_force_effectiveness=0.1")
    parser.add_argument("--out", type=Path, default=None, help="output folder (default results/<system>)")
    parser.add_argument("--fmu-dir", type=Path, default=DEFAULT_FMU_DIR, help=FMU_DIR_HELP)
    parser.add_argument("--quiet", action="store_true",
                        help="nothing but errors, warnings and the output folder (no progress, "
                             "metrics or notes)")
    add_run_arguments(parser, "blocks", "envelope", "overwrite")
    from ..files.lock import add_wait_option
    from ..results.files import add_figure_format_option

    add_wait_option(parser)
    add_figure_format_option(parser)


#: the distributions whose versions --version prints after the project's (what a run depends on)
_VERSIONED = ("fmpy", "pythonfmu", "numpy", "scipy")


def version_text() -> str:
    """``timoshenko-cosim 0.1.0 (Python 3.11.7, fmpy 0.3.32, ...)``: the installed distribution's
    version (pyproject.toml's) and those of Python and :data:`_VERSIONED`."""
    import platform
    from importlib.metadata import PackageNotFoundError, version

    def installed(name: str) -> str:
        try:
            return version(name)
        except PackageNotFoundError:
            return "not installed"

    own = installed("timoshenko-cosim")
    if own == "not installed":
        own = "(not installed: pip install -e .)"
    return (f"timoshenko-cosim {own} (Python {platform.python_version()}, "
            + ", ".join(f"{name} {installed(name)}" for name in _VERSIONED) + ")")


class _VersionAction(argparse.Action):
    """--version: :func:`version_text` (looked up only when asked), then exit 0."""

    def __init__(self, option_strings, dest, **kwargs):
        super().__init__(option_strings, dest, nargs=0, default=argparse.SUPPRESS, **kwargs)

    def __call__(self, parser, namespace, values, option_string=None):
        print(version_text())
        parser.exit()


def make_parser() -> argparse.ArgumentParser:
    """The command line: one subcommand per step of the work, in the order --help lists them."""
    parser = argparse.ArgumentParser(
        prog="timoshenko-cosim",
        description="Co-simulation of boundary fault-tolerant control of a flexible Timoshenko "
                    "arm as FMI 2.0 FMUs: build them, run the paper's scenarios, compare controllers.")
    parser.add_argument("--version", action=_VersionAction,
                        help="print the version (and those of Python, fmpy, pythonfmu, numpy, "
                             "scipy) and exit")
    sub = parser.add_subparsers(dest="command", required=True)
    for add_parser in (_add_build_parser, _add_new_parser, _add_host_env_parser, _add_ssp_parser, _add_run_parser,
                       _add_compare_parser, _add_params_parser, _add_sweep_parser,
                       _add_figures_parser, _add_reproduce_parser, _add_container_parser):
        add_parser(sub)
    return parser


def _add_build_parser(sub) -> None:
    """``build``: the project's FMUs."""
    build = sub.add_parser("build", help="build the project's FMUs with pythonfmu")
    build.add_argument("--out", type=Path, default=DEFAULT_FMU_DIR,
                       help="folder for the .fmu files (default: build/fmus)")
    build.add_argument("fmu", nargs="*", help="model identifiers to build (default: all "
                       "pythonfmu FMUs; the native ones end in C, e.g. FaultyActuatorC)")
    build.add_argument("--native", action="store_true",
                       help="also build the native FMUs, the blocks in C (gcc, no Python)")
    build.set_defaults(func=_cmd_build)


def _add_new_parser(sub) -> None:
    """``new``: a block of one's own, as a package outside the repository."""
    new = sub.add_parser(
        "new", help="write a package for your own controller, actuator or plant: the law to "
                    "edit, the project's adapter, a test, the command that builds its FMU",
        description="Write a small package for a block of your own (README 'Your own "
                    "controller'): NAME/law.py to edit, the FMI adapter with the role's "
                    "interface, test_block.py (its FMU in the paper's loop) and make_fmu.py "
                    "(python make_fmu.py builds build/NAME.fmu, for run/compare --replace).")
    from fmus.roles import ROLES

    new.add_argument("role", choices=list(ROLES), help="the component it stands in for")
    new.add_argument("name", help="its model identifier, e.g. MyController")
    new.add_argument("--out", type=Path, default=None,
                     help="a new or empty folder (default: ./NAME)")
    new.set_defaults(func=_cmd_new)


def _add_host_env_parser(sub) -> None:
    """``host-env``: the environment a non-Python FMI host needs for the pythonfmu FMUs."""
    host = sub.add_parser(
        "host-env", help="print the environment a non-Python FMI host needs for the pythonfmu "
                         "FMUs (eval \"$(timoshenko-cosim host-env)\"), or run a command in it",
        description="Without a command: print export lines for LD_PRELOAD (libpython), PATH, "
                    "PYTHONHOME and PYTHONPATH. With one: run it in that environment; the command "
                    "'ecos' is the native ecos binary shipped in the ecospy wheel, e.g. "
                    "timoshenko-cosim host-env ecos simulate --path build/ssp/paper.ssp "
                    "--stepSize 0.0005 --stopTime 10")
    host.add_argument("command", nargs=argparse.REMAINDER, help="command and its arguments")
    host.set_defaults(func=_cmd_host_env)


def _add_ssp_parser(sub) -> None:
    """``ssp``: the built-in systems as SSP archives and .ssd files."""
    ssp = sub.add_parser("ssp", help="write the built-in systems as SSP 1.0 .ssp archives and .ssd files")
    ssp.add_argument("system", nargs="*", help="paper, baseline, free (default: all)")
    ssp.add_argument("--out", type=Path, default=Path("build/ssp"), help="folder (default build/ssp)")
    ssp.add_argument("--fmu-dir", type=Path, default=DEFAULT_FMU_DIR, help=FMU_DIR_HELP)
    ssp.add_argument("--stop-time", type=float, default=STOP_TIME)
    ssp.set_defaults(func=_cmd_ssp)


def _add_run_parser(sub) -> None:
    """``run``: one system through the FMUs."""
    run = sub.add_parser("run", help="run a system through the FMUs; write results, figures, metrics")
    _add_run_options(run)
    add_run_arguments(run, "output_interval", "profile_interval", "algorithm")
    run.add_argument("--replace", action="append", default=[], metavar="COMPONENT=PATH.fmu",
                     help="swap a block for another FMU (repeatable); connections into inputs "
                          "and bindings of parameters it does not have are dropped (a warning "
                          "lists them)")
    run.add_argument("--map", action="append", default=[], metavar="COMPONENT.NAME=VARIABLE",
                     help="the system's connector or parameter NAME of a replaced COMPONENT is "
                          "the replacement's VARIABLE (repeatable), e.g. controller.theta=y_meas")
    add_run_arguments(run, "figures")
    add_sandbox_options(run)
    add_run_arguments(run)  # the others: --stepping, and any new one at the end
    run.set_defaults(func=_cmd_run)


def _add_compare_parser(sub) -> None:
    """``compare``: proposed vs baseline control."""
    compare = sub.add_parser("compare", help="proposed vs baseline control under the same conditions")
    _add_run_options(compare, with_system=False)
    for side, system in (("proposed", "paper"), ("baseline", "baseline")):
        compare.add_argument(f"--set-{side}", action="append", default=[],
                             metavar="COMPONENT.PARAMETER=VALUE",
                             help=f"override a parameter of the {side} side ({system}) only, "
                                  "after --set (repeatable)")
    compare.add_argument("--replace", action="append", default=[],
                         metavar="[SIDE:]COMPONENT=PATH.fmu",
                         help="swap a block of one side (proposed, baseline) for another FMU, "
                              "as run --replace does (repeatable; without SIDE: both sides), "
                              "e.g. baseline:controller=MyLaw.fmu compares your law with the "
                              "paper's")
    compare.add_argument("--map", action="append", default=[],
                         metavar="[SIDE:]COMPONENT.NAME=VARIABLE",
                         help="the names of a replaced component of one side, as run --map "
                              "(repeatable; without SIDE: both sides)")
    for side in ("proposed", "baseline"):
        compare.add_argument(f"--replace-{side}", action="append", default=[],
                             metavar="COMPONENT=PATH.fmu",
                             help=f"--replace {side}:COMPONENT=PATH.fmu")
        compare.add_argument(f"--map-{side}", action="append", default=[],
                             metavar="COMPONENT.NAME=VARIABLE",
                             help=f"--map {side}:COMPONENT.NAME=VARIABLE")
    compare.set_defaults(func=_cmd_compare)


def _add_params_parser(sub) -> None:
    """``params``: the parameters of a system, a component or an FMU."""
    from . import params as _params

    params = sub.add_parser("params", help="list the parameters of a system, a component or an "
                                           "FMU: value, unit, range, description")
    _params.add_arguments(params)
    params.set_defaults(func=_params.command)


def _add_sweep_parser(sub) -> None:
    """``sweep``: a parameter sweep / Monte Carlo from a TOML SPEC."""
    from . import sweep as _sweep

    sweep = sub.add_parser("sweep", help="parameter sweep / Monte Carlo from a TOML SPEC, locally "
                                         "or on a Dask cluster; resumable results table")
    _sweep.add_arguments(sweep)
    sweep.set_defaults(func=_sweep.command)


def _add_figures_parser(sub) -> None:
    """``figures``: the figures redrawn from run or sweep folders, or runs compared."""
    from . import figures as _figures  # matplotlib is loaded only when it draws

    _figures.add_arguments(sub.add_parser("figures", help=_figures.HELP,
                                          description=_figures.__doc__.split("\n\n")[0]))


def _add_reproduce_parser(sub) -> None:
    """``reproduce``: the paper's Figs 4-8, the comparison and report.md."""
    from . import reproduce as _reproduce

    _reproduce.add_arguments(sub.add_parser("reproduce", help=_reproduce.HELP,
                                            description=_reproduce.DESCRIPTION))


def _add_container_parser(sub) -> None:
    """``container``: a system as one FMU."""
    from . import container as _container

    container = sub.add_parser("container", help=_container.HELP,
                               description=_container.DESCRIPTION)
    _container.add_arguments(container)
    container.set_defaults(func=_container.command)


def _one_line_warnings() -> None:
    """The project's own warnings (what --replace dropped, a repaired cache entry, the Python
    stepping fallback) as one 'warning: ...' line each on stderr, without a source line."""
    import warnings

    from ..system.replacement import ReplacementWarning

    default = warnings.showwarning
    package = Path(__file__).resolve().parents[1]  # orchestration/, all of its packages

    def show(message, category, filename, lineno, file=None, line=None):
        if issubclass(category, ReplacementWarning) or Path(filename).resolve().is_relative_to(package):
            print(f"warning: {message}", file=sys.stderr)
        else:
            default(message, category, filename, lineno, file, line)

    warnings.showwarning = show


def _bad_time(args) -> str | None:
    """The first time option given (--stop-time, --step, --output-interval,
    --profile-interval) that is not a finite time > 0 s, as a message; else None."""
    for option in ("stop_time", "step", "output_interval", "profile_interval"):
        value = getattr(args, option, None)
        if value is not None and not (math.isfinite(value) and value > 0):
            return f"--{option.replace('_', '-')} {value!r}: must be a finite time > 0 s"
    return None


#: the lengths of a run that must be whole numbers of steps, and their defaults (those of
#: ``run`` and ``compare`` with a built-in system follow --step when not given)
_LENGTH_DEFAULTS = {"stop_time": STOP_TIME, "output_interval": OUTPUT_INTERVAL,
                    "profile_interval": PROFILE_INTERVAL}


def _fit_to_step(args) -> str | None:
    """The stop time and the recording intervals on the grid of the step, or a message.

    Those given must be whole numbers of steps: else one message naming each that is not, with
    the values next to it that are, and the steps near --step that divide them all. Those not
    given, for ``run`` and ``compare`` of a built-in system, follow the step: set in ``args`` to
    the whole number of steps nearest their defaults, said once on stderr (not with --quiet).
    The stop time and the profile interval are fitted here for the built-in systems only: they
    start at 0 s and have the arm's profiles, a system file may not (the master checks them
    then); without --step, a built-in system's step is the default one, a system file's is its
    own."""
    from ..system.builtin import BUILTIN
    from ..master.timegrid import divides, nearest_whole_steps, steps_dividing, whole_steps_around

    builtin = args.command == "compare" or str(getattr(args, "system", "")) in BUILTIN
    step = getattr(args, "step", None)
    if step is None and not builtin:
        return None
    given_step = step is not None
    step = STEP if step is None else step
    names = tuple(_LENGTH_DEFAULTS) if builtin else ("output_interval",)
    given = {name: getattr(args, name) for name in names if getattr(args, name, None) is not None}
    follows = args.command in ("run", "compare") and builtin
    off = [name for name, value in given.items() if not divides(value, step)]
    if off:
        option = lambda name: f"--{name.replace('_', '-')}"  # noqa: E731
        step_text = f"--step {step:g} s" + ("" if given_step else " (the default)")
        listed = " and ".join(f"{option(n)} {given[n]:g} s" for n in off)
        nearby = " and ".join(f"{option(n)} " + " or ".join(f"{v:g}" for v in
                                                            whole_steps_around(given[n], step))
                              for n in off)
        steps = steps_dividing(list(given.values()), step)
        alternative = (f", or --step {' or '.join(f'{s:g}' for s in steps)} with "
                       f"{'them' if len(given) > 1 else 'it'}") if steps else ""
        return (f"{step_text} does not divide {listed} (each must be a whole number of "
                f"steps): {nearby} would work with it{alternative}")
    if not follows:
        return None
    moved = {}
    for name in names:
        if name in given:
            continue
        default = _LENGTH_DEFAULTS[name]
        if not divides(default, step):
            moved[name] = (default, nearest_whole_steps(default, step))
            setattr(args, name, moved[name][1])
    if moved and not getattr(args, "quiet", False):
        print(f"note: --step {step:g} s: " + ", ".join(
            f"{name.replace('_', ' ')} {new:g} s (default {old:g} s)"
            for name, (old, new) in moved.items())
            + ", the whole numbers of steps nearest the defaults", file=sys.stderr)
    return None


class _ReaderMayLeave:
    """stdout for a reader that may stop early (``timoshenko-cosim build | head -1``): once the
    pipe is closed, what is printed goes nowhere and the command goes on with its work (every
    FMU built, every file written) instead of ending in a BrokenPipeError."""

    def __init__(self, stream):
        self._stream = stream

    def _guarded(self, method, *args):
        import os

        try:
            return method(*args)
        except BrokenPipeError:  # later writes and the final flush must not fail either
            os.dup2(os.open(os.devnull, os.O_WRONLY), self._stream.fileno())
            return None

    def write(self, text):
        return self._guarded(self._stream.write, text)

    def flush(self):
        return self._guarded(self._stream.flush)

    def __getattr__(self, name):
        return getattr(self._stream, name)


def main(argv: list[str] | None = None) -> int:
    from ..master.interrupts import terminate_as_interrupt

    terminate_as_interrupt()  # SIGTERM (a scheduler, timeout, docker stop) stops as Ctrl-C does
    args = make_parser().parse_args(argv)
    _one_line_warnings()
    if args.command in ("run", "compare", "ssp", "container"):
        problem = _bad_time(args) or _fit_to_step(args)
        if problem:
            print(f"error: {args.command}: {problem}", file=sys.stderr)
            return 2
    if getattr(args, "stop_time", None) is None and args.command == "compare":
        args.stop_time = STOP_TIME
    from ..system import fmu_dir as fmudir

    announcing = fmudir.announce_builds
    fmudir.announce_builds = announcing and not getattr(args, "quiet", False)  # --quiet: nor
    try:                                                     # the FMUs built on the way
        return args.func(args)
    except KeyboardInterrupt:  # e.g. while waiting for an output folder (--wait-for-lock)
        print(f"\n{_stopped_by()}", file=sys.stderr)
        return _interrupted_status()
    finally:
        fmudir.announce_builds = announcing


def entry_point() -> None:
    """The console script: :func:`main`, then exit without interpreter teardown.

    pythonfmu 0.7's library writes into a block it has freed when a process exits, and glibc
    then aborts now and then ("corrupted double-linked list"), after every result is written.
    The project's FMUs prevent it (fmus/status_layer.c, release_at_exit); a pythonfmu FMU
    without that layer (built without a C compiler, or someone else's) does not. All files are
    closed by then; ending here keeps such an abort from turning a finished run into a failed
    command.
    """
    import os

    from ..fmi.cache import remove_held
    from ..system.ssp import remove_extractions
    from ..master.interrupts import DeferredInterrupt

    sys.stdout = _ReaderMayLeave(sys.stdout)
    exiting = DeferredInterrupt()
    try:
        code = main()
        exiting.install()  # a signal from here on: the clean-up below still runs
    except KeyboardInterrupt:  # after main's own handling: its work is done, but it was stopped
        exiting.install()
        exiting.requested = True
    remove_extractions()  # os._exit skips atexit
    remove_held()
    if exiting.requested:
        print(f"\n{_stopped_by()}", file=sys.stderr)
        code = _interrupted_status()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


if __name__ == "__main__":
    entry_point()

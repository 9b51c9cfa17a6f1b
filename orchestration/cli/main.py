"""The ``timoshenko-cosim`` command line: the parser of the subcommands in
:data:`~orchestration.cli.subcommands.SUBCOMMANDS`, and the console script around them."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .common import interrupted_status, stopped_by
from .subcommands import SUBCOMMANDS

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
    for subcommand in SUBCOMMANDS:
        subparser = sub.add_parser(subcommand.NAME, help=subcommand.HELP,
                                   description=subcommand.DESCRIPTION)
        subcommand.add_arguments(subparser)
        subparser.set_defaults(func=subcommand.run)
    return parser


def subcommand_parsers(parser: argparse.ArgumentParser | None = None) -> dict:
    """{name: parser} of the subcommands of ``parser`` (default: :func:`make_parser`'s), in the
    order of the registry."""
    parser = make_parser() if parser is None else parser
    return next(action.choices for action in parser._actions
                if isinstance(action, argparse._SubParsersAction))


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
    from ..system import fmu_dir as fmudir

    announcing = fmudir.announce_builds
    fmudir.announce_builds = announcing and not getattr(args, "quiet", False)  # --quiet: nor
    try:                                                     # the FMUs built on the way
        return args.func(args)
    except KeyboardInterrupt:  # e.g. while waiting for an output folder (--wait-for-lock)
        print(f"\n{stopped_by()}", file=sys.stderr)
        return interrupted_status()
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
        print(f"\n{stopped_by()}", file=sys.stderr)
        code = interrupted_status()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


if __name__ == "__main__":
    entry_point()

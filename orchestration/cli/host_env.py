"""The ``timoshenko-cosim host-env`` subcommand: the environment a non-Python FMI host needs for the
pythonfmu FMUs, printed or with a command run in it."""

from __future__ import annotations

import argparse
import sys

NAME = "host-env"
HELP = ("print the environment a non-Python FMI host needs for the pythonfmu "
                         "FMUs (eval \"$(timoshenko-cosim host-env)\"), or run a command in it")
DESCRIPTION = ("Without a command: print export lines for LD_PRELOAD (libpython), PATH, "
                    "PYTHONHOME and PYTHONPATH. With one: run it in that environment; the command "
                    "'ecos' is the native ecos binary shipped in the ecospy wheel, e.g. "
                    "timoshenko-cosim host-env ecos simulate --path build/ssp/paper.ssp "
                    "--stepSize 0.0005 --stopTime 10")


def add_arguments(parser) -> None:
    parser.add_argument("command", nargs=argparse.REMAINDER, help="command and its arguments")


def run(args) -> int:
    """The ``host-env`` subcommand."""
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

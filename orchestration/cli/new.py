"""The ``timoshenko-cosim new`` subcommand: a package for a block of one's own, outside the repository."""

from __future__ import annotations

import sys
from pathlib import Path

NAME = "new"
HELP = ("write a package for your own controller, actuator or plant: the law to "
                    "edit, the project's adapter, a test, the command that builds its FMU")
DESCRIPTION = ("Write a small package for a block of your own (docs/your-own-"
                    "controller.md): NAME/law.py to edit, the FMI adapter with the role's "
                    "interface, test_block.py (its FMU in the paper's loop) and make_fmu.py "
                    "(python make_fmu.py builds build/NAME.fmu, for run/compare --replace).")


def add_arguments(parser) -> None:
    from fmus.roles import ROLES

    parser.add_argument("role", choices=list(ROLES), help="the component it stands in for")
    parser.add_argument("name", help="its model identifier, e.g. MyController")
    parser.add_argument("--out", type=Path, default=None,
                        help="a new or empty folder (default: ./NAME)")


def run(args) -> int:
    """The ``new`` subcommand."""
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

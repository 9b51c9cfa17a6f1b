"""What the subcommands share: the check of an output folder, how a failed or stopped run is
reported, and the exit status of an interrupted command."""

from __future__ import annotations

import sys
from pathlib import Path


def is_folder_or_new(out: Path, command: str) -> bool:
    """Whether --out can be a folder: one, or nothing yet below existing folders (else says so)."""
    from ..files.lock import file_in_the_way

    file = file_in_the_way(out)
    if file is not None:
        print(f"error: {command}: --out {out}: {file} is a file, not a folder", file=sys.stderr)
    return file is None


def report_failure(error) -> int:
    from ..master.simulation import SimulationInterrupted

    interrupted = isinstance(error, SimulationInterrupted)
    print(f"\n{stopped_by() if interrupted else 'FAILED'}: {error}", file=sys.stderr)
    if error.result is not None and len(error.result.signals):  # none if it failed at setup
        print(f"recorded up to t = {error.result.signals['time'][-1]:.6g} s "
              f"({len(error.result.signals)} rows)", file=sys.stderr)
    return interrupted_status() if interrupted else 1


def stopped_by() -> str:
    """How the command was stopped: 'interrupted' (Ctrl-C) or 'terminated (SIGTERM)'."""
    from ..master.interrupts import TERMINATED_EXIT_STATUS

    return "terminated (SIGTERM)" if interrupted_status() == TERMINATED_EXIT_STATUS \
        else "interrupted"


def interrupted_status() -> int:
    from ..master.interrupts import interrupted_exit_status

    return interrupted_exit_status()

"""The processes a test looks at, from /proc (Linux): a process's children, whether one is
alive, a process-pool worker, or inside a run of the plant."""

from __future__ import annotations

from pathlib import Path


def children(pid: int) -> list[int]:
    """Pids whose parent is ``pid`` (from /proc/*/stat)."""
    found = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                stat = (entry / "stat").read_text()
            except OSError:
                continue
            if int(stat[stat.rindex(")") + 2:].split()[1]) == pid:
                found.append(int(entry.name))
    return found


def alive(pid: int) -> bool:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat[stat.rindex(")") + 2] != "Z"


def is_worker(pid: int) -> bool:
    """A process pool worker (not multiprocessing's resource tracker)."""
    try:
        return b"spawn_main" in Path(f"/proc/{pid}/cmdline").read_bytes()
    except OSError:
        return False


def simulating(pid: int) -> bool:
    """The worker has loaded the plant FMU's library: it is inside a point."""
    try:
        return "TimoshenkoArm" in Path(f"/proc/{pid}/maps").read_text()
    except OSError:
        return False

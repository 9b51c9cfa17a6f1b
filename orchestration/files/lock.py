"""One writer per output folder: an advisory lock on a file in the folder.

A run, a comparison or a sweep holds the lock of its output folder while it writes there, so
two of them never write into one folder at the same time. The lock is an ``fcntl.flock`` on
``.timoshenko-cosim.lock`` in the folder; the file holds the holder's PID, what it runs and its
command line (JSON), so that the one refused can name it. The operating system releases the
lock when the holder's process ends in any way, so a file left behind by a killed holder never
blocks; a holder that ends normally removes the file.

    with hold_folder(Path("results/paper"), task="run of paper"):
        ...                      # OutputFolderBusy if another process holds it
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import shlex
import sys
import time
from datetime import datetime, timezone
from pathlib import Path

LOCK_FILE = ".timoshenko-cosim.lock"
#: how long to wait for a holder that has the lock but has not written its name yet [s]
_HOLDER_WRITE_SECONDS = 0.5


class OutputFolderError(Exception):
    """The output folder cannot be written by this run (the message says why and what to do)."""


class OutputFolderBusy(OutputFolderError):
    """Another process holds the output folder (``holder``: its pid, task, command, since)."""

    def __init__(self, folder: Path, holder: dict | None):
        self.folder, self.holder = folder, holder or {}
        super().__init__(
            f"output folder {folder} is in use by {describe_holder(self.holder)}; wait for it "
            "to end, choose another output folder, or wait for it with --wait-for-lock "
            "(API: wait_for_lock=True)")


def describe_holder(holder: dict) -> str:
    """'process 1234 (run of paper: timoshenko-cosim run paper ..., since 08:01:02 UTC)'."""
    if not holder.get("pid"):
        return "another process (it has not written its name into the lock file)"
    what = ": ".join(str(holder[k]) for k in ("task", "command") if holder.get(k))
    since = f", since {holder['since']}" if holder.get("since") else ""
    return f"process {holder['pid']} ({what or 'unknown command'}{since})"


def _command_line() -> str:
    return shlex.join([Path(sys.argv[0]).name if sys.argv and sys.argv[0] else "python",
                       *sys.argv[1:]])


def _read_holder(fd: int) -> dict | None:
    """The holder's record from the lock file, waiting briefly for a holder that has just
    taken the lock and not written it yet; None if there is none."""
    deadline = time.monotonic() + _HOLDER_WRITE_SECONDS
    while True:
        try:
            holder = json.loads(os.pread(fd, 65536, 0).decode())
            if isinstance(holder, dict) and holder.get("pid"):
                return holder
        except (ValueError, UnicodeDecodeError):
            pass
        if time.monotonic() > deadline:
            return None
        time.sleep(0.02)


def read_holder(folder: Path | str) -> dict | None:
    """The record in the lock file of ``folder`` (pid, task, command, since) while its process
    is alive, else None. For information only: it does not touch the lock."""
    try:
        holder = json.loads((Path(folder) / LOCK_FILE).read_text())
        os.kill(int(holder["pid"]), 0)
    except (OSError, ValueError, KeyError, TypeError):
        return None
    return holder


def _is_current(fd: int, path: Path) -> bool:
    """Whether ``fd`` is still the file at ``path`` (a releasing holder removes the file; one
    that waited on the removed file must lock the new one)."""
    try:
        return os.path.samestat(os.fstat(fd), os.stat(path))
    except FileNotFoundError:
        return False


def _acquire(path: Path, wait: bool) -> int:
    announced = False
    while True:
        fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                holder = _read_holder(fd)
                if not wait:
                    raise OutputFolderBusy(path.parent, holder) from None
                if not announced:
                    print(f"waiting for {describe_holder(holder or {})} to release {path.parent} "
                          "...", file=sys.stderr, flush=True)
                    announced = True
                fcntl.flock(fd, fcntl.LOCK_EX)
            if _is_current(fd, path):
                return fd
        except BaseException:
            os.close(fd)
            raise
        os.close(fd)


def file_in_the_way(folder: Path) -> Path | None:
    """The file that keeps ``folder`` from being a folder: ``folder`` itself or the nearest of
    its parents that exists, when that is not a folder; None when nothing is in the way."""
    for path in (folder, *folder.parents):
        if path.exists():
            return None if path.is_dir() else path
    return None


@contextlib.contextmanager
def hold_folder(folder: Path | str, task: str = "", wait: bool = False):
    """Hold the lock of ``folder`` (created if missing) for the ``with`` block.

    task    what the holder runs, for the message of the one refused (e.g. "run of paper")
    wait    wait until the folder is free instead of raising :class:`OutputFolderBusy`
    """
    folder = Path(folder)
    path = folder / LOCK_FILE
    try:
        folder.mkdir(parents=True, exist_ok=True)
        fd = _acquire(path, wait)
    except OSError as error:
        file = file_in_the_way(folder)
        why = (f"{file} is a file, not a folder" if file is not None else
               f"cannot write there ({error.strerror or error})")
        raise OutputFolderError(f"output folder {folder}: {why}; give a folder this process "
                                "can write (--out)") from None
    try:
        record = {"pid": os.getpid(), "task": task, "command": _command_line(),
                  "since": datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M:%S UTC")}
        os.ftruncate(fd, 0)
        os.pwrite(fd, (json.dumps(record) + "\n").encode(), 0)
        yield folder
    finally:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(path)  # while still holding it: a waiter then sees a new file
        os.close(fd)  # releases the lock


__all__ = ["LOCK_FILE", "file_in_the_way", "OutputFolderBusy", "OutputFolderError", "describe_holder",
           "hold_folder", "read_holder"]

"""Files that appear whole or not at all: written beside their place, flushed to the disk, then
renamed onto it.

Every file a command of this project writes as a whole (system.ssp, metrics.json, figures,
report.md, built FMUs, sweep tables and manifests) goes through :func:`atomic_path` or
:func:`write_atomic`. A failure while writing (a full disk, a permission, Ctrl-C) leaves the
file of that name as it was, or absent, and no temporary file; only a process killed while it
writes leaves a temporary file (``.<name>.<pid>.partial``, hidden, never of a file's real name).

    with atomic_path(out / "system.ssp") as partial:
        with zipfile.ZipFile(partial, "w") as archive:
            ...
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import shutil
from pathlib import Path
from typing import Iterator

#: what a temporary file's name ends with (``.<name>.<pid>.partial``)
PARTIAL_SUFFIX = ".partial"


def partial_name(path: Path) -> Path:
    """The temporary file beside ``path`` that :func:`atomic_path` writes first."""
    return path.with_name(f".{path.name}.{os.getpid()}{PARTIAL_SUFFIX}")


@contextlib.contextmanager
def atomic_path(path: Path | str) -> Iterator[Path]:
    """A temporary path beside ``path`` for the ``with`` block to write; when the block ends
    normally it is flushed to the disk (fsync) and renamed to ``path`` (replacing a file there),
    else removed and the error goes on. The folder is created if missing."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    partial = partial_name(path)
    try:
        yield partial
        _sync(partial)
        os.replace(partial, path)
    except BaseException:
        with contextlib.suppress(OSError):
            partial.unlink()
        raise
    _sync_folder(path.parent)


def write_atomic(path: Path | str, data: str | bytes) -> Path:
    """Write ``data`` (text as UTF-8) to ``path`` whole or not at all; returns ``path``."""
    path = Path(path)
    with atomic_path(path) as partial:
        partial.write_bytes(data.encode() if isinstance(data, str) else data)
    return path


def copy_atomic(source: Path | str, path: Path | str) -> Path:
    """Copy the file ``source`` to ``path`` whole or not at all; returns ``path``."""
    path = Path(path)
    with atomic_path(path) as partial:
        shutil.copyfile(source, partial)
    return path


def file_digest(path: Path | str) -> dict:
    """{"size": bytes, "sha256": hex digest} of the file at ``path``."""
    sha = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            sha.update(block)
        size = handle.tell()
    return {"size": size, "sha256": sha.hexdigest()}


def describe_os_error(error: OSError) -> str:
    """An OSError as the end of a sentence: what failed on which file ("the disk is full" for
    ENOSPC), without the errno number."""
    import errno

    what = "the disk is full" if error.errno == errno.ENOSPC else (error.strerror or str(error))
    return f"{error.filename}: {what}" if error.filename else what


def _sync(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _sync_folder(folder: Path) -> None:
    """Flush the folder's entry of the renamed file (where the platform allows it)."""
    with contextlib.suppress(OSError):
        fd = os.open(folder, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


__all__ = ["PARTIAL_SUFFIX", "atomic_path", "copy_atomic", "describe_os_error", "file_digest",
           "partial_name", "write_atomic"]

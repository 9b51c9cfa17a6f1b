"""Manifests of the cache's entries: what an extracted FMU or the compiled kernel must hold.

A cached file that was truncated (a full disk, a killed copy) or deleted is mapped into the
process as it is: a truncated shared library kills it with SIGBUS, a missing entry module of a
pythonfmu FMU with SIGSEGV. Each entry is therefore written under a temporary name with a
manifest of its files (size, modification time, SHA-256) and renamed into place, and every use
checks it: sizes and modification times always, the hashes too where they cost under a
millisecond (an entry of at most :data:`HASH_EVERY_USE_BYTES`) or where the cheap check failed.
Files that are not in the manifest (``__pycache__`` written by the FMU's Python) are ignored.
"""

from __future__ import annotations

import fcntl
import json
import os
import shutil
from contextlib import contextmanager
from pathlib import Path
from stat import S_ISREG

from ..files.atomic import file_digest, write_atomic

#: the manifest's file name inside an entry folder
MANIFEST_FILE = ".timoshenko-cosim-manifest.json"
#: an entry this large or smaller is hashed on every use: SHA-256 runs at ~1.5 GB/s here,
#: so this is about 0.2 ms (an FMU of this project, ~750 kB in ~28 files, takes 1-2 ms)
HASH_EVERY_USE_BYTES = 256 * 1024
_VERSION = 1


def _sha256(path: Path) -> str:
    return file_digest(path)["sha256"]


def describe(files: dict[str, Path]) -> dict:
    """The manifest of ``files`` ({name in the manifest: its path}) as they are now."""
    entries = {}
    for name, path in sorted(files.items()):
        stat = path.stat()
        entries[name] = {"size": stat.st_size, "mtime_ns": stat.st_mtime_ns,
                         "sha256": _sha256(path)}
    return {"version": _VERSION, "files": entries}


def folder_files(folder: Path) -> dict[str, Path]:
    """The regular files below ``folder`` by relative POSIX name, the manifest left out."""
    files = {}
    for root, _, names in os.walk(folder):
        for name in names:
            path = Path(root, name)
            relative = path.relative_to(folder).as_posix()
            if relative != MANIFEST_FILE:
                files[relative] = path
    return files


def write_folder_manifest(folder: Path) -> None:
    """Write the manifest of every file below ``folder`` into it (before it is renamed into
    place, so the folder and its manifest appear together)."""
    write_json(folder / MANIFEST_FILE, describe(folder_files(folder)))


def write_json(path: Path, content: dict) -> None:
    """Write ``path`` whole or not at all (``orchestration.files.atomic``)."""
    write_atomic(path, json.dumps(content, indent=0))


def read(path: Path) -> dict | None:
    """The manifest at ``path``, None if it is missing or not one of this version."""
    try:
        content = json.loads(path.read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(content, dict) or content.get("version") != _VERSION \
            or not isinstance(content.get("files"), dict):
        return None
    return content


def damage(manifest: dict | None, base: Path, full: bool = False) -> str | None:
    """What is wrong with the files of ``manifest`` (names relative to ``base``), or None if
    they are intact. ``full``: hash them whatever their size."""
    if manifest is None:
        return "it has no manifest (written by another program or version, or not finished)"
    files = manifest["files"]
    try:
        total = sum(int(entry["size"]) for entry in files.values())
    except (TypeError, KeyError, ValueError):
        return "its manifest is malformed"
    cheap_ok = True
    for name, entry in files.items():
        try:
            stat = os.stat(os.path.join(base, name))
        except OSError:
            return f"{name} is missing"
        if not S_ISREG(stat.st_mode):
            return f"{name} is not a file"
        if stat.st_size != entry["size"]:
            return f"{name} has {stat.st_size} bytes, {entry['size']} expected"
        cheap_ok = cheap_ok and stat.st_mtime_ns == entry.get("mtime_ns")
    if full or not cheap_ok or total <= HASH_EVERY_USE_BYTES:
        for name, entry in files.items():
            if _sha256(base / name) != entry.get("sha256"):
                return f"{name} differs from the file that was written (SHA-256)"
    return None


def remove(entry: Path) -> None:
    """Remove a damaged entry, whatever it is (a folder, a file, a link): renamed aside first,
    so that it is gone at once and a process that maps its files keeps them."""
    aside = entry.with_name(f"{entry.name}.{os.getpid()}.damaged")
    os.rename(entry, aside)
    if aside.is_dir() and not aside.is_symlink():
        shutil.rmtree(aside, ignore_errors=True)
    else:
        aside.unlink(missing_ok=True)


@contextmanager
def locked(lock_file: Path):
    """Hold an exclusive lock on ``lock_file`` (created if needed): one process repairs or
    writes an entry while the others wait and then find it intact."""
    with open(lock_file, "a") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)

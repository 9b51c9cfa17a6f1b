"""The master's on-disk cache: the compiled step loop and extracted FMUs.

Extracting an FMU costs 4-7 ms here (and removing it again 1-2 ms); a sweep or a test session
runs the same three FMUs hundreds of times. Each FMU is therefore extracted once per version of
the file (its resolved path, size and modification time) into the cache and reused; FMI 2.0
treats the unzipped folder, and its ``resources`` in particular, as read-only. What no run
reads (``sources/``, ``documentation/``) is left in the archive.

Every extraction carries a manifest of its files (``manifest.py``) and is checked against it on
every use: a damaged one (a truncated library, a deleted module) or a foreign one (no manifest)
is extracted again, with one warning, instead of crashing the process that maps it.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import tempfile
import warnings
import zipfile
from pathlib import Path

from . import manifest


def cache_dir() -> Path:
    """$TIMOSHENKO_COSIM_CACHE, else $XDG_CACHE_HOME/timoshenko-cosim, else
    ~/.cache/timoshenko-cosim."""
    explicit = os.environ.get("TIMOSHENKO_COSIM_CACHE")
    if explicit:
        return Path(explicit)
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "timoshenko-cosim"


def extracted_fmu(path: Path | str) -> tuple[Path, bool]:
    """The folder holding the unzipped FMU ``path``, and whether it is a cached one (never to be
    removed by the caller) or a private temporary one (the caller removes it): the latter only
    where the cache cannot be written."""
    path = Path(path).resolve()
    stat = path.stat()
    key = hashlib.sha256(f"{path}\0{stat.st_size}\0{stat.st_mtime_ns}".encode()).hexdigest()[:20]
    target = cache_dir() / "fmus" / f"{path.stem}-{key}"
    if target.is_dir() and _damage(target) is None:
        return target, True
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        with manifest.locked(target.parent / _LOCK_FILE):
            _extract(path, target)
    except OSError:  # no writable cache: a private folder, as fmpy's extract would make
        return _private_copy(path), False
    return target, True


def _damage(folder: Path) -> str | None:
    """What is wrong with the extraction ``folder`` (None: intact)."""
    return manifest.damage(manifest.read(folder / manifest.MANIFEST_FILE), folder)


def _extract(path: Path, target: Path) -> None:
    """Extract ``path`` into ``target``, replacing a damaged extraction there (with a warning);
    called under the cache's lock, so a concurrent process waits and then finds it intact."""
    problem = _damage(target) if target.exists() else None
    if target.exists() and problem is None:
        return  # another process extracted it while this one waited
    # unzip beside the target with the manifest and rename: the folder appears complete
    staging = Path(tempfile.mkdtemp(prefix=target.name, suffix=".partial", dir=target.parent))
    try:
        _unzip(path, staging)
        manifest.write_folder_manifest(staging)
        if problem is not None:
            warnings.warn(f"the cached extraction {target} of {path} is damaged ({problem}): "
                          f"extracting it again", RuntimeWarning, stacklevel=3)
            manifest.remove(target)
        os.rename(staging, target)
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    _marker(target).write_text(str(path))
    _prune(target, path)


_LOCK_FILE = ".lock"


def _marker(folder: Path) -> Path:
    """The file beside an extraction naming the FMU it came from (by name, not with_suffix:
    an FMU called my.model.fmu must not collide with my.fmu)."""
    return folder.parent / (folder.name + _MARKER)


_MARKER = ".source"


def _prune(current: Path, source_of_current: Path) -> None:
    """Remove the extractions of FMU files that were rebuilt (same path, older version) or no
    longer exist (e.g. a finished test session's temporary folder)."""
    for marker in current.parent.glob("*" + _MARKER):
        folder = marker.parent / marker.name[:-len(_MARKER)]
        if folder == current:
            continue
        try:
            source = Path(marker.read_text())
        except OSError:  # another process pruned it first
            continue
        if source == source_of_current or not source.is_file():
            shutil.rmtree(folder, ignore_errors=True)
            marker.unlink(missing_ok=True)


#: folders of an FMU that no run reads (a source FMU's C code, its documentation): not
#: extracted, so that the check on every use has fewer files to look at (and to hash)
_NOT_RUN = ("sources/", "documentation/")


def _unzip(path: Path, folder: Path) -> None:
    with zipfile.ZipFile(path) as archive:
        archive.extractall(folder, [name for name in archive.namelist()
                                    if not name.startswith(_NOT_RUN)])


def _private_copy(path: Path) -> Path:
    folder = Path(tempfile.mkdtemp(prefix="timoshenko_fmu_"))
    _unzip(path, folder)
    return folder

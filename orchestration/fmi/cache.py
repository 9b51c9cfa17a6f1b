"""The master's on-disk cache: the compiled step loop and extracted FMUs.

Extracting an FMU costs 4-7 ms here (and removing it again 1-2 ms); a sweep or a test session
runs the same three FMUs hundreds of times. Each FMU is therefore extracted once per version of
the file (its resolved path, size and modification time) into the cache and reused; FMI 2.0
treats the unzipped folder, and its ``resources`` in particular, as read-only. What no run
reads (``sources/``, ``documentation/``) is left in the archive.

Every extraction carries a manifest of its files (``manifest.py``) and is checked against it on
every use: a damaged one (a truncated library, a deleted module) or a foreign one (no manifest)
is extracted again, with one warning, instead of crashing the process that maps it.

An entry is named by the hash of its FMU file's version alone, never by the file's name: the
folder an FMU runs from must be one pythonfmu 0.7 can use (:func:`unusable_characters`).

No FMU runs from the cache itself: :func:`held_folder` gives each process its own copy of an
entry (hard links, else copies) in a private temporary folder, checked against the entry's
manifest after it was made, that a concurrent ``rm -rf`` of the cache cannot pull from under
the process: a pythonfmu FMU reads its ``resources/`` on every ``fmi2Instantiate``, long after
its library was mapped. The copies live until the process ends (:func:`remove_held`, also
called at exit); those of a process that died are removed by the next one.
"""

from __future__ import annotations

import atexit
import hashlib
import os
import shutil
import string
import tempfile
import threading
import warnings
import zipfile
from pathlib import Path

from ..files.sandbox import remove_orphans
from ..system.description import SystemDescriptionError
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
    removed) or a private copy of this process (:func:`hold` keeps it until the process ends):
    the latter only where the cache cannot be written."""
    path = Path(path).resolve()
    target = cache_dir() / "fmus" / version_key(path)
    if target.is_dir() and _damage(target) is None:
        return target, True
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        with manifest.locked(target.parent / _LOCK_FILE):
            _extract(path, target)
    except OSError:  # no writable cache: a private folder, as fmpy's extract would make
        return _private_copy(path), False
    return target, True


def version_key(path: Path) -> str:
    """The name of the cache entry of the FMU file ``path`` (resolved) as it is now: a hash of
    its path, size and modification time (letters and digits only, whatever the file's name)."""
    stat = path.stat()
    return hashlib.sha256(f"{path}\0{stat.st_size}\0{stat.st_mtime_ns}".encode()).hexdigest()[:20]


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
    """Extract what a run reads of ``path`` into ``folder``, then check that every file is there
    with the archive's size (OSError if not): a folder emptied meanwhile (an ``rm -rf`` of the
    cache during the extraction) would otherwise get a manifest of what was left, and a
    pythonfmu FMU missing a module of its resources crashes fmi2Instantiate (SIGSEGV)."""
    with zipfile.ZipFile(path) as archive:
        members = [info for info in archive.infolist() if not info.filename.startswith(_NOT_RUN)]
        archive.extractall(folder, members)
    for info in members:
        if info.is_dir():
            continue
        target = folder / info.filename
        try:
            size = target.stat().st_size
        except OSError:
            size = None
        if size != info.file_size:
            raise OSError(f"extracting {path} into {folder}: {info.filename} "
                          f"{'is missing' if size is None else f'has {size} bytes'} "
                          f"({info.file_size} in the archive): the folder changed meanwhile")


def _private_copy(path: Path) -> Path:
    folder = _new_private_folder()
    _unzip(path, folder)
    manifest.write_folder_manifest(folder)
    return folder


# ---------------------------------------------------------------- where an FMU can run
#: the characters pythonfmu 0.7 finds its ``resources/`` by: fmpy passes the folder as a file
#: URI (``Path.as_uri``, every other character %-escaped) and pythonfmu strips ``file://`` and
#: decodes ``%20`` only, so any other escaped character (é, +, @, ...) names a folder that does
#: not exist; it then calls a class it never found (SIGSEGV in fmi2Instantiate)
URI_SAFE = frozenset(string.ascii_letters + string.digits + "-_.~/ ")


def unusable_characters(folder: Path | str) -> str:
    """The characters of ``folder`` (absolute) that a pythonfmu FMU cannot have in the folder
    it runs from, in order and each once ("" if there are none)."""
    return "".join(dict.fromkeys(c for c in str(folder) if c not in URI_SAFE))


class UnusableFolder(SystemDescriptionError):
    """No folder this process may write has a path the pythonfmu FMUs can run from."""

    def __init__(self, message: str):
        super().__init__([message], what="where the FMUs run")


#: + "<pid>-": the private folders of this project's FMU copies (mkdtemp adds no "-")
_PREFIX = "timoshenko-fmu-"
_HELD: dict[str, Path] = {}  # version_key of an FMU file -> this process's copy
_MADE: list[Path] = []  # every private folder this process made (removed at its end)
_HELD_LOCK = threading.Lock()
_warned_fallback: set[str] = set()
#: where the copies go when the temporary folder has characters pythonfmu cannot use
FALLBACK_TEMPORARY = Path("/tmp")


def temporary_root() -> Path:
    """The folder of this process's private FMU copies: the temporary folder ($TMPDIR), else
    /tmp (with one warning) where that has characters pythonfmu cannot use; UnusableFolder if
    neither will do."""
    preferred = Path(tempfile.gettempdir()).resolve()
    bad = unusable_characters(preferred)
    if not bad:
        return preferred
    fallback = FALLBACK_TEMPORARY
    if fallback.is_dir() and os.access(fallback, os.W_OK | os.X_OK) \
            and not unusable_characters(fallback.resolve()):
        if str(preferred) not in _warned_fallback:
            _warned_fallback.add(str(preferred))
            warnings.warn(f"the temporary folder {preferred} has characters the pythonfmu FMUs "
                          f"cannot run from ({bad!r}): they run from copies in {fallback} instead "
                          f"(set TMPDIR to a folder of ASCII letters, digits, - _ . ~ and spaces "
                          f"to use it)", RuntimeWarning, stacklevel=4)
        return fallback
    raise UnusableFolder(
        f"the FMUs run from copies in the temporary folder {preferred}, whose path has "
        f"characters pythonfmu FMUs cannot use ({bad!r}), and {fallback} cannot be used "
        f"instead: set TMPDIR to a writable folder whose path has only ASCII letters, digits, "
        f"- _ . ~ and spaces (e.g. TMPDIR=/var/tmp)")


def _new_private_folder() -> Path:
    """A new folder of this process for one FMU copy (mode 0700), in :func:`temporary_root`;
    the folders of processes that died are removed first."""
    root = temporary_root()
    remove_orphans(root, _PREFIX)
    folder = Path(tempfile.mkdtemp(prefix=f"{_PREFIX}{os.getpid()}-", dir=root))
    with _HELD_LOCK:
        _MADE.append(folder)
    return folder


def held(path: Path | str) -> Path | None:
    """The folder this process already runs the FMU ``path`` (its current version) from, if
    it is still intact; else None (then :func:`hold` one)."""
    key = version_key(Path(path).resolve())
    with _HELD_LOCK:
        folder = _HELD.get(key)
    return folder if folder is not None and _damage(folder) is None else None


def hold(path: Path | str, entry: Path, cached: bool) -> Path:
    """The folder this process runs the FMU ``path`` from, for as long as it runs: its own copy
    of the checked cache entry ``entry`` (``cached``; else ``entry`` is a private copy already
    and is kept as it is), checked against the entry's manifest once made (OSError if the
    cache changed meanwhile); found again by :func:`held` for the same version of the file."""
    key = version_key(Path(path).resolve())
    if cached:
        folder = _new_private_folder()
        try:
            _link_or_copy(entry, folder)
            problem = _damage(folder)
            if problem is not None:
                raise OSError(f"the cached extraction {entry} changed while this process "
                              f"copied it ({problem})")
        except BaseException:
            shutil.rmtree(folder, ignore_errors=True)
            raise
    else:
        folder = entry
    with _HELD_LOCK:
        _HELD[key] = folder
    return folder


def _link_or_copy(entry: Path, held: Path) -> None:
    """The files of the manifest of ``entry`` (and the manifest) into ``held``: hard links
    where the file system allows them, else copies keeping the modification times."""
    content = manifest.read(entry / manifest.MANIFEST_FILE)
    if content is None:
        raise OSError(f"the cached extraction {entry} lost its manifest")
    for name in [manifest.MANIFEST_FILE, *content["files"]]:
        source, target = entry / name, held / name
        target.parent.mkdir(parents=True, exist_ok=True)
        try:
            os.link(source, target)
        except OSError:  # another file system (EXDEV), or links not allowed
            shutil.copy2(source, target)


def remove_held() -> None:
    """Remove this process's FMU copies (at its end: a library stays mapped while it runs)."""
    with _HELD_LOCK:
        folders = _MADE[:]
        _MADE.clear()
        _HELD.clear()
    for folder in folders:
        if folder.name.startswith(f"{_PREFIX}{os.getpid()}-"):  # not a forked parent's
            shutil.rmtree(folder, ignore_errors=True)


atexit.register(remove_held)

"""The Python code that the pythonfmu FMUs of this process run: one module cache for all.

pythonfmu 0.7 runs every pythonfmu FMU of a process in the host's interpreter: its loader puts
the FMU's ``resources/`` folder first on ``sys.path``, imports the entry module named in
``resources/slavemodule.txt`` (a module of that name already imported is reused as it is) and
takes the FMU's class from that module. Two FMUs whose ``resources/`` hold a top-level module or
package of the same name with different code therefore share whichever was imported first: the
second silently runs the first one's code. This project's builder names each FMU's modules by a
hash of their code (``fmus/build.py``), so its FMU versions never collide; a foreign pythonfmu FMU
(or one built by an older version of this project) may.

:func:`claim_python_modules` keeps a registry of this process, {top-level module name: (digest
of its code, FMU file)}, and refuses, before the FMU is instantiated, an FMU that brings a module
whose name is taken by different code: registered by another FMU, or already imported by the
host from elsewhere. Identical code under one name (the same FMU at two paths) is accepted, and
so is a module of this project's builder (named by a hash of its code) that was imported from an
extraction since deleted (``fmpy.simulate_fmu`` of the same FMU in this process); a module of
another name whose file is gone cannot be compared and is refused.
"""

from __future__ import annotations

import hashlib
import os
import re
import sys
import threading
from importlib.machinery import all_suffixes
from pathlib import Path

from ..system.description import SystemDescriptionError
from ..system.model_description import SLAVE_MODULE_FILE

__all__ = ["claim_python_modules", "python_modules", "SHARED_RUNTIME"]

#: packages that every pythonfmu FMU embeds and shares by design: the first copy imported serves
#: all of them (as does the host's own pythonfmu, a different file of the same package)
SHARED_RUNTIME = frozenset({"pythonfmu"})

#: the names this project's builder gives an FMU's modules (fmus/build.py): the entry module
#: ``<identifier>_<digest>`` and the bundle ``_<identifier>_<digest>_bundle``, the digest a hash of
#: the code; such a name stands for its code where the code itself is gone from disk
CODE_NAMED = re.compile(r"\w+_[0-9a-f]{12}(_bundle)?")

# longest first: "x.cpython-311-x86_64-linux-gnu.so" is module x, not "x.cpython-311-...-gnu"
_MODULE_SUFFIXES = sorted(all_suffixes(), key=len, reverse=True)

_lock = threading.Lock()
_claimed: dict[str, tuple[str, Path]] = {}   # module name -> (code digest, FMU file)
_modules_of: dict[str, dict[str, str]] = {}  # resources folder -> {module name: code digest}


def python_modules(resources: Path | str) -> dict[str, str]:
    """{top-level module name: digest of its code} of the extracted FMU folder ``resources``
    (``<unzip dir>/resources``); empty if it is not a pythonfmu FMU. Hashed once per folder in
    this process: an extraction folder is one version of one FMU file (``cache.py``), read-only."""
    key = str(resources)
    if key not in _modules_of:
        _modules_of[key] = _scan(Path(resources))
    return _modules_of[key]


def claim_python_modules(fmu: Path | str, unzip_dir: Path | str) -> None:
    """Register the top-level Python modules of the pythonfmu FMU ``fmu`` (extracted into
    ``unzip_dir``) for this process, or raise :class:`SystemDescriptionError` naming both files
    if one of them is taken by different code. Call it before the FMU is instantiated."""
    modules = python_modules(os.path.join(unzip_dir, "resources"))
    if modules:
        _import_host_runtime()
    fmu = Path(os.path.abspath(fmu))  # normalised for the messages, without the cost of resolve()
    with _lock:
        problems = [problem for name, digest in modules.items()
                    if (problem := _conflict(name, digest, fmu)) is not None]
        if problems:
            raise SystemDescriptionError(problems, what="Python code of the pythonfmu FMUs")
        for name, digest in modules.items():
            _claimed.setdefault(name, (digest, fmu))


def _import_host_runtime() -> None:
    """Import the host's installed pythonfmu before the first pythonfmu FMU loads: that FMU's
    loader puts its ``resources/`` first on ``sys.path``, so an ``import pythonfmu`` after it
    would give the FMU's embedded copy, which lacks the builder's binaries, and every FMU this
    process then builds (``fmus.build``) would have no binary."""
    import pythonfmu  # noqa: F401  (the installed package, while no FMU's folder is on sys.path)


def _conflict(name: str, digest: str, fmu: Path) -> str | None:
    """Why ``fmu``'s module ``name`` with code ``digest`` cannot be loaded here, or None."""
    if name in _claimed:
        other_digest, other = _claimed[name]
        if other_digest == digest:
            return None
        return (f"{fmu}: its Python module {name!r} differs from the module of that name in "
                f"{other}, which this process loads first; pythonfmu keeps one module cache per "
                f"process, so this FMU would run the other one's code. Run the two in separate "
                f"processes, or rebuild one so that its module names are its own (this "
                f"project's `timoshenko-cosim build` names them by a hash of their code)")
    loaded = sys.modules.get(name)
    if loaded is None:
        return None
    origin = _origin(loaded)
    if origin is not None and origin.exists():
        if _digest([origin]) == digest:
            return None
        where = f"from {origin}"
    elif origin is not None and CODE_NAMED.fullmatch(name):
        return None  # a deleted extraction (fmpy.simulate_fmu's): its name is its code's hash
    else:
        where = (f"from {origin}, which is no longer there to compare" if origin is not None
                 else "(not from a file that could be compared)")
    return (f"{fmu}: its Python module {name!r} is already imported in this process {where}, "
            f"other code that pythonfmu would use instead of the FMU's. Run the FMU in a "
            f"separate process, or rename the module that the host imports")


def _origin(module) -> Path | None:
    """The file or package folder ``module`` was imported from (None if none is known)."""
    file = getattr(module, "__file__", None)
    if not file:
        return None
    path = Path(file)
    return path.parent if path.stem == "__init__" else path


def _scan(resources: Path) -> dict[str, str]:
    if not (resources / SLAVE_MODULE_FILE).is_file():
        return {}
    entries: dict[str, list[Path]] = {}
    for entry in sorted(resources.iterdir()):
        name = _module_name(entry)
        if name is not None and name not in SHARED_RUNTIME:
            entries.setdefault(name, []).append(entry)
    entry_module = (resources / SLAVE_MODULE_FILE).read_text().strip()
    if entry_module and entry_module not in entries:  # its file is missing: pythonfmu fails
        entries[entry_module] = []
    return {name: _digest(paths) for name, paths in entries.items()}


def _module_name(entry: Path) -> str | None:
    """The name under which ``entry`` (in a folder on sys.path) is importable, or None: a module
    file, or a folder holding Python files (a package, or a namespace package)."""
    if entry.name == "__pycache__":
        return None
    if entry.is_dir():
        is_code = any(_module_suffix(f.name) for f in entry.rglob("*") if f.is_file())
        return entry.name if is_code and entry.name.isidentifier() else None
    suffix = _module_suffix(entry.name)
    stem = entry.name[:-len(suffix)] if suffix else ""
    return stem if stem.isidentifier() else None


def _module_suffix(filename: str) -> str | None:
    return next((s for s in _MODULE_SUFFIXES if filename.endswith(s)), None)


def _digest(paths: list[Path]) -> str:
    """SHA-256 of the files at ``paths`` (module files or package folders; byte-compiled caches
    left out): relative names and contents, in sorted order."""
    digest = hashlib.sha256()
    for path in paths:
        files = [path] if path.is_file() else sorted(
            f for f in path.rglob("*")
            if f.is_file() and "__pycache__" not in f.relative_to(path).parts)
        for file in files:
            content = file.read_bytes()
            relative = file.relative_to(path.parent).as_posix()
            digest.update(f"\0{relative}\0{len(content)}\0".encode())
            digest.update(content)
    return digest.hexdigest()

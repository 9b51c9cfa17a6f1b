"""Which implementation of the blocks runs: the system's own FMUs or their native C twins.

Every pythonfmu block of the project has a native twin: the same block in C99 (``native/``),
its model identifier the Python block's plus ``"C"`` (``TimoshenkoArm`` -> ``TimoshenkoArmC``),
its interface identical (names, value references, units, start values), as
``timoshenko-cosim build --native`` writes them beside the Python FMUs. The orchestration knows
the twins by that rule only (:func:`native_twin`; tests/native/test_native_loop.py checks it against
the build's registry of native blocks).

``--blocks native`` (API ``blocks="native"``, SPEC ``blocks = "native"``) runs every component
whose FMU has Python inside (a pythonfmu FMU) on its twin, ``<fmu_dir>/<identifier>C.fmu``; a
component whose FMU has no Python inside (already native, or another tool's export) runs as it
is. ``--blocks python`` (the default) runs the FMUs the system names: for the built-in systems
the pythonfmu blocks. ``--replace`` applies after either, so a mix is ``--blocks native
--replace plant=build/fmus/TimoshenkoArm.fmu`` or the Python system with some C twins replaced
in.
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import os
import re
import zipfile
from pathlib import Path

from .checks import archive_files, read_description
from .defaults import BLOCK_SETS
from .description import SystemDescription, SystemDescriptionError

#: a native twin's model identifier is its Python block's plus this
TWIN_SUFFIX = "C"

def native_twin(model_identifier: str) -> str:
    """The model identifier of the native twin of the block ``model_identifier``."""
    return model_identifier + TWIN_SUFFIX


def check_block_set(blocks: str) -> str:
    """``blocks`` if it is one of :data:`BLOCK_SETS`, else ValueError naming the choices."""
    if blocks not in BLOCK_SETS:
        raise ValueError(f"blocks = {blocks!r} is not a block set; expected one of "
                         f"{', '.join(BLOCK_SETS)} (python: the FMUs the system names, native: "
                         "their C twins)")
    return blocks


def with_blocks(system: SystemDescription, blocks: str, fmu_dir: Path | str,
                replaced=()) -> SystemDescription:
    """``system`` with its pythonfmu components on their native twins in ``fmu_dir`` for
    ``blocks == "native"`` (as it is for "python"), except the ``replaced`` components (names:
    ``--replace`` swaps them anyway); SystemDescriptionError listing every twin that is not
    built or not of its block's version (:func:`stale_twin`), with the command that builds them."""
    if check_block_set(blocks) == "python":
        return system
    fmu_dir = Path(fmu_dir)
    components, missing = [], []
    checkout = _checkout_sources()
    for component in system.components:
        path = system.fmu_path(component)
        # native already, replaced, or not there (the checks say so): as it is
        if component.name in replaced or not _has_python_inside(path):
            components.append(component)
            continue
        identifier = model_identifier(path)
        twin = fmu_dir / f"{native_twin(identifier)}.fmu"
        if not twin.is_file():
            missing.append(f"component {component.name!r} ({identifier}): its native twin "
                           f"{twin} is not built (timoshenko-cosim build --native --out "
                           f"{fmu_dir} builds it)")
        elif (stale := stale_twin(path, twin, checkout)) is not None:
            missing.append(f"component {component.name!r} ({identifier}): its native twin "
                           f"{twin} {stale}: it was built from another version of the block "
                           f"(timoshenko-cosim build --native --out {fmu_dir} rebuilds it, or "
                           "names the C code that does not mirror the block yet)")
        components.append(dataclasses.replace(component, source=str(twin.resolve())))
    if missing:
        raise SystemDescriptionError(missing, what=f"--blocks native for {system.name!r}")
    return dataclasses.replace(system, components=components)


#: what of a variable a twin must have as its Python block has it (fmpy's ModelVariable)
_INTERFACE_FIELDS = ("name", "valueReference", "type", "causality", "variability", "initial",
                     "start", "unit", "min", "max", "description")
#: the C sources of the project's twins, where this is a source checkout
_NATIVE_SOURCES = Path(__file__).resolve().parents[2] / "native"
#: a pythonfmu FMU of this project's build names its entry module by its code's digest
#: (fmus/build.py; python_modules.CODE_NAMED): the block's version
_CODE_DIGEST = "[0-9a-f]{12}"
_CODE_NAMED_ENTRY = re.compile(rf"(\w+)_({_CODE_DIGEST})")


def stale_twin(python_fmu: Path, twin: Path, checkout: tuple | None = None) -> str | None:
    """Why the native ``twin`` does not stand for ``python_fmu``, or None: a variable differs
    (its start value, unit, range, ...); the twin mirrors another version of the block (its
    model description's ``version``, the code digest of the Python block its C code mirrors,
    fmus/native.py, is not the digest in ``python_fmu``'s entry module ``<identifier>_<digest>``);
    or its C sources (its ``sources/``) are not those in native/, where this is a source checkout.
    Contents only, never file times: a file copied, checked out, or edited and reverted is the
    version it holds. A twin of another version would run the old block silently. ``checkout``:
    native/'s files (:func:`_checkout_sources`), listed here if not given."""
    checkout = _checkout_sources() if checkout is None else checkout
    block, native = os.stat(python_fmu), os.stat(twin)
    return _stale_twin(os.path.abspath(python_fmu), block.st_mtime_ns, block.st_size,
                       os.path.abspath(twin), native.st_mtime_ns, native.st_size, checkout)


@functools.lru_cache(maxsize=32)
def _stale_twin(python_fmu: str, block_mtime_ns: int, block_size: int, twin: str,
                twin_mtime_ns: int, twin_size: int, checkout: tuple) -> str | None:
    """:func:`stale_twin` once per version of the two files and of native/ (two stats per
    twin and every run, not a dozen)."""
    ours, theirs = _interface(python_fmu), _interface(twin)
    if ours != theirs:
        if len(ours) != len(theirs):
            return f"has {len(theirs)} variables where the block has {len(ours)}"
        name, field, mine, other = next(
            (a[0], f, x, y) for a, b in zip(ours, theirs)
            for f, x, y in zip(_INTERFACE_FIELDS, a, b) if x != y)
        return f"differs from the block in variable {name!r}: {field} {other!r}, not {mine!r}"
    identifier = model_identifier(python_fmu)
    entry = archive_files(python_fmu)[1] or ""
    named = _CODE_NAMED_ENTRY.fullmatch(entry)
    if named is None or named.group(1) != identifier:
        return (f"cannot be known to mirror {python_fmu}: that FMU records no version of "
                f"{identifier} (its entry module {entry!r} is not {identifier}_<code digest>, as "
                "timoshenko-cosim build names it)")
    block_version, twin_version = named.group(2), read_description(twin).version
    if twin_version != block_version:
        if not re.fullmatch(_CODE_DIGEST, twin_version or ""):
            return (f"records no version of {identifier} that it mirrors (its model description's "
                    f"version is {twin_version!r}, not a code digest: an older build), and the "
                    f"block is version {block_version} ({python_fmu})")
        return (f"mirrors {identifier} version {twin_version}, not the block's version "
                f"{block_version} ({python_fmu})")
    return _other_sources(twin, checkout)


def _interface(path: Path) -> tuple:
    status = os.stat(path)
    return _interface_of(os.path.abspath(path), status.st_mtime_ns, status.st_size)


@functools.lru_cache(maxsize=32)
def _interface_of(path: str, mtime_ns: int, size: int) -> tuple:
    return tuple(tuple(getattr(v, f) for f in _INTERFACE_FIELDS)
                 for v in read_description(path).modelVariables)


def _other_sources(twin: Path, checkout: tuple | None = None) -> str | None:
    """Why the C sources ``twin`` ships are not native/'s (a file of its ``sources/`` is not
    there, or holds other bytes), or None; None outside a source checkout. ``checkout``: native/'s
    files as :func:`_checkout_sources` lists them (listed here if not given). The generated
    description header is the model description's, which the interface check compares."""
    checkout = _checkout_sources() if checkout is None else checkout
    if not checkout:
        return None
    here = _digests_of(checkout)
    for name, digest in _shipped_sources(twin).items():
        candidates = here.get(name, ())
        if not candidates:
            return f"was built from a C source {name} that {_NATIVE_SOURCES} no longer has"
        if all(digest != other for _, other in candidates):
            return (f"was built from other C sources than those in {_NATIVE_SOURCES}: its "
                    f"{name} differs from {' and '.join(path for path, _ in candidates)}")
    return None


def _checkout_sources() -> tuple:
    """(name, path, mtime_ns, size) of every .c and .h file under native/, sorted; () outside a
    source checkout. One scandir per folder and a stat per file (~20 files, tens of us: every
    native run), so that their contents are hashed again only when a file changed."""
    found, folders = [], [str(_NATIVE_SOURCES)]
    while folders:
        try:
            entries = os.scandir(folders.pop())
        except OSError:  # no checkout (an installed package), or a folder gone meanwhile
            continue
        with entries:
            for entry in entries:
                if entry.is_dir():
                    folders.append(entry.path)
                elif entry.name.endswith((".c", ".h")):
                    status = entry.stat()
                    found.append((entry.name, entry.path, status.st_mtime_ns, status.st_size))
    return tuple(sorted(found))


@functools.lru_cache(maxsize=8)
def _digests_of(checkout: tuple) -> dict[str, list[tuple[str, str]]]:
    """file name -> [(path, SHA-256 of its bytes)] of the files ``checkout`` lists."""
    digests: dict[str, list[tuple[str, str]]] = {}
    for name, path, _, _ in checkout:
        try:
            with open(path, "rb") as file:
                digest = hashlib.sha256(file.read()).hexdigest()
        except OSError:  # removed since it was listed: no file to mirror
            continue
        digests.setdefault(name, []).append((path, digest))
    return digests


def _shipped_sources(twin: Path) -> dict[str, str]:
    status = os.stat(twin)
    return _shipped_sources_of(os.path.abspath(twin), status.st_mtime_ns, status.st_size)


@functools.lru_cache(maxsize=32)
def _shipped_sources_of(path: str, mtime_ns: int, size: int) -> dict[str, str]:
    """{file name: SHA-256} of the hand-written C sources in the twin's ``sources/``."""
    generated = f"{model_identifier(path)}_description.h"
    with zipfile.ZipFile(path) as archive:
        return {Path(member).name: hashlib.sha256(archive.read(member)).hexdigest()
                for member in archive.namelist()
                if member.startswith("sources/") and member.endswith((".c", ".h"))
                and Path(member).name != generated}


def blocks_that_ran(system: SystemDescription) -> dict[str, str]:
    """component -> the model identifier of its FMU (what a run's label records)."""
    return {c.name: model_identifier(system.fmu_path(c)) for c in system.components}


def model_identifier(path: Path | str) -> str:
    """The co-simulation model identifier of the FMU at ``path`` ("" if it cannot be read:
    the system's checks report why)."""
    try:
        return read_description(path).coSimulation.modelIdentifier
    except Exception:  # missing, a corrupt archive, no co-simulation: the checks report it
        return ""


def _has_python_inside(path: Path | str) -> bool:
    try:
        return archive_files(path)[1] is not None
    except (OSError, zipfile.BadZipFile):
        return False


__all__ = ["BLOCK_SETS", "TWIN_SUFFIX", "blocks_that_ran", "check_block_set", "model_identifier",
           "native_twin", "stale_twin", "with_blocks"]

"""Which implementation of the blocks runs: the system's own FMUs or their native C twins.

Every pythonfmu block of the project has a native twin: the same block in C99 (``native/``),
its model identifier the Python block's plus ``"C"`` (``TimoshenkoArm`` -> ``TimoshenkoArmC``),
its interface identical (names, value references, units, start values), as
``timoshenko-cosim build --native`` writes them beside the Python FMUs. The orchestration knows
the twins by that rule only (:func:`native_twin`; tests/test_native_loop.py checks it against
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
import os
import zipfile
from pathlib import Path

from .checks import archive_files, read_description
from .defaults import BLOCK_SETS
from .ssp import SystemDescription, SystemDescriptionError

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
    built, with the command that builds them."""
    if check_block_set(blocks) == "python":
        return system
    fmu_dir = Path(fmu_dir)
    components, missing = [], []
    newest_source = _newest_source()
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
        elif (stale := stale_twin(path, twin, newest_source)) is not None:
            missing.append(f"component {component.name!r} ({identifier}): its native twin "
                           f"{twin} {stale}: it was built from another version of the block "
                           f"(timoshenko-cosim build --native --out {fmu_dir} rebuilds it)")
        components.append(dataclasses.replace(component, source=str(twin.resolve())))
    if missing:
        raise SystemDescriptionError(missing, what=f"--blocks native for {system.name!r}")
    return dataclasses.replace(system, components=components)


#: what of a variable a twin must have as its Python block has it (fmpy's ModelVariable)
_INTERFACE_FIELDS = ("name", "valueReference", "type", "causality", "variability", "initial",
                     "start", "unit", "min", "max", "description")
#: the C sources of the project's twins, where this is a source checkout
_NATIVE_SOURCES = Path(__file__).resolve().parents[1] / "native"


def stale_twin(python_fmu: Path, twin: Path, newest_source: int | None = None) -> str | None:
    """Why the native ``twin`` does not stand for ``python_fmu`` (a variable, its start value,
    unit, range, ... differs, or it is older than the C sources in native/: ``newest_source``,
    their newest modification time in ns, found here if not given), or None. A twin built
    before its block changed would run the old block silently."""
    ours, theirs = _interface(python_fmu), _interface(twin)
    if ours != theirs:
        if len(ours) != len(theirs):
            return f"has {len(theirs)} variables where the block has {len(ours)}"
        name, field, mine, other = next(
            (a[0], f, x, y) for a, b in zip(ours, theirs)
            for f, x, y in zip(_INTERFACE_FIELDS, a, b) if x != y)
        return f"differs from the block in variable {name!r}: {field} {other!r}, not {mine!r}"
    newest = _newest_source() if newest_source is None else newest_source
    if newest > twin.stat().st_mtime_ns:
        return f"is older than the C sources in {_NATIVE_SOURCES}"
    return None


def _interface(path: Path) -> tuple:
    status = os.stat(path)
    return _interface_of(os.path.abspath(path), status.st_mtime_ns, status.st_size)


@functools.lru_cache(maxsize=32)
def _interface_of(path: str, mtime_ns: int, size: int) -> tuple:
    return tuple(tuple(getattr(v, f) for f in _INTERFACE_FIELDS)
                 for v in read_description(path).modelVariables)


def _newest_source() -> int:
    """The newest modification time [ns] of native/'s .c and .h files (0 outside a checkout);
    os.walk, 2.5x faster than Path.rglob here (80 against 200 us, every native run)."""
    return max((os.stat(os.path.join(folder, name)).st_mtime_ns
                for folder, _, names in os.walk(_NATIVE_SOURCES)
                for name in names if name.endswith((".c", ".h"))), default=0)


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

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

from .defaults import BLOCK_SETS
from .ssp import SystemDescription, SystemDescriptionError

#: a native twin's model identifier is its Python block's plus this
TWIN_SUFFIX = "C"

#: the member of a pythonfmu FMU that names its Python entry module (``python_modules.py``)
_PYTHON_INSIDE = "resources/slavemodule.txt"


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
        components.append(dataclasses.replace(component, source=str(twin.resolve())))
    if missing:
        raise SystemDescriptionError(missing, what=f"--blocks native for {system.name!r}")
    return dataclasses.replace(system, components=components)


def blocks_that_ran(system: SystemDescription) -> dict[str, str]:
    """component -> the model identifier of its FMU (what a run's label records)."""
    return {c.name: model_identifier(system.fmu_path(c)) for c in system.components}


def model_identifier(path: Path | str) -> str:
    """The co-simulation model identifier of the FMU at ``path`` ("" if it cannot be read:
    the system's checks report why)."""
    return _cached(path, _identifier_of)


def _has_python_inside(path: Path | str) -> bool:
    return _cached(path, _python_inside) is True


def _cached(path: Path | str, read):
    """``read(path)`` once per version of the file (size and modification time)."""
    try:
        status = os.stat(path)
    except OSError:
        return None
    return _read_once(read, os.path.abspath(path), status.st_mtime_ns, status.st_size)


@functools.lru_cache(maxsize=256)
def _read_once(read, path: str, mtime_ns: int, size: int):
    return read(path)


def _python_inside(path: str) -> bool:
    try:
        with zipfile.ZipFile(path) as archive:
            return _PYTHON_INSIDE in archive.namelist()
    except (OSError, zipfile.BadZipFile):
        return False


def _identifier_of(path: str) -> str:
    from fmpy import read_model_description

    try:
        return read_model_description(path, validate=False).coSimulation.modelIdentifier
    except Exception:  # a corrupt archive, no co-simulation: the checks report it
        return ""


__all__ = ["BLOCK_SETS", "TWIN_SUFFIX", "blocks_that_ran", "check_block_set", "model_identifier",
           "native_twin", "with_blocks"]

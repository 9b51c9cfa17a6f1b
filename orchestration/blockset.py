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
           "native_twin", "with_blocks"]

"""A system loaded for a run: a built-in one by name (its FMUs built first when missing), an
.ssd or .ssp file, a lone .fmu, or a :class:`~orchestration.system.ssp.SystemDescription` as given.

:func:`loaded_system` is the one that a ``with`` block holds: an .ssp's extraction is removed at
its end. The Python API, the sweep (its checks and its figures), the container and the command
line all load systems here; it knows nothing of runs.
"""

from __future__ import annotations

import contextlib
from pathlib import Path

from . import fmu_dir as fmudir
from .builtin import BUILTIN, builtin_system, fmu_system, unknown_system
from .defaults import FMU_DIR as DEFAULT_FMU_DIR, STOP_TIME
from .description import SystemDescription, SystemDescriptionError
from .ssp import opened_system, read_system


def ensure_fmus(fmu_dir: Path | str = DEFAULT_FMU_DIR) -> Path:
    """Build the project's FMUs missing from ``fmu_dir`` (and rebuild its own builds there that
    are older than the sources in ``fmus/``); an FMU there that the project's build did not
    write is used as it is, never replaced (``orchestration.system.fmu_dir``)."""
    return fmudir.ensure_fmus(fmu_dir)


def load_system(system: str | Path | SystemDescription, fmu_dir: Path | str = DEFAULT_FMU_DIR,
                stop_time: float = STOP_TIME, **reading) -> SystemDescription:
    """A built-in system by name (building missing FMUs), an .ssd/.ssp path (``reading``:
    ``allow_external_fmus``, ``ssp_size_limit`` of :func:`read_system`), a lone .fmu
    (``systems.fmu_system``), or as given."""
    if isinstance(system, SystemDescription):
        return system
    if str(system) in BUILTIN:
        return builtin_system(str(system), ensure_fmus(fmu_dir), stop_time)
    _require_file(system)
    if _is_fmu(system):
        return fmu_system(system)
    return read_system(system, **reading)


def _is_fmu(system: str | Path) -> bool:
    """Whether a system file is a lone FMU (by its suffix, as FMI names them)."""
    return Path(system).suffix.lower() == ".fmu"


def _require_file(system: str | Path) -> None:
    if not Path(system).is_file():
        raise SystemDescriptionError([unknown_system(system)])


@contextlib.contextmanager
def loaded_system(system: str | Path | SystemDescription, fmu_dir: Path | str = DEFAULT_FMU_DIR,
                  stop_time: float = STOP_TIME, **reading):
    """:func:`load_system` for a ``with`` block: an .ssp's extraction is removed at its end."""
    if isinstance(system, SystemDescription) or str(system) in BUILTIN or (
            _is_fmu(system) and Path(system).is_file()):
        yield load_system(system, fmu_dir, stop_time)
    else:
        _require_file(system)
        with opened_system(system, **reading) as read:
            yield read

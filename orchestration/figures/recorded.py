"""A run read back from its folder, for redrawing its figures as the run drew them: the
signals and profiles (``signals.csv``, ``profiles.csv``), the label (the ``run`` field of
``metrics.json``, else the folder's name), the parameters and profile positions (from the
recorded system, ``system.ssp``; ``system.ssd`` of older runs; else the figures' defaults)."""

from __future__ import annotations

import json
import re
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..results.files import _OLD_SYSTEM_FILE, METRICS_FILE, PROFILES_FILE, SIGNALS_FILE, SYSTEM_FILE

#: an element of an output array, ``gamma[3]`` (as the recorder groups them into profiles)
_ELEMENT = re.compile(r"^(?P<base>.+)\[(?P<index>\d+)\]$")


class NotARunFolder(ValueError):
    """A folder without a run's signals.csv (with the folder and what is missing)."""


class RunFileUnreadable(ValueError):
    """A run's CSV file that cannot be read: torn, damaged or not readable (the file, why)."""


@dataclass
class RecordedRun:
    """What :func:`~orchestration.figures.result_run_figures` takes from a SimulationResult,
    read from a run's folder by :func:`read_run`."""

    system: str                     # the run's label: the figures' title prefix
    signals: np.ndarray
    profiles: np.ndarray | None
    parameters: dict = field(default_factory=dict)         # component -> {name: value}
    profile_positions: dict = field(default_factory=dict)  # profile column -> indices j
    #: column -> (unit, factor, offset, problem) of the columns the figures label with a unit,
    #: from the recorded blocks' declared units (``metrics.documented_units``)
    units: dict = field(default_factory=dict)
    #: whether the recorded system has the arm (``orchestration.system.arm``); None: no recorded
    #: system (the figures its columns can make)
    arm: bool | None = None


def load_run(run_dir) -> tuple[np.ndarray, np.ndarray | None]:
    """(signals, profiles) read from ``run_dir``/signals.csv and profiles.csv (None if absent);
    RunFileUnreadable for one that cannot be read."""
    run_dir = Path(run_dir)
    profiles_path = run_dir / PROFILES_FILE
    return (_read_csv(run_dir / SIGNALS_FILE),
            _read_csv(profiles_path) if profiles_path.exists() else None)


def _read_csv(path: Path) -> np.ndarray:
    """The table in the CSV file ``path`` as a structured array, or RunFileUnreadable saying why
    not: read by ``fmpy.util.read_csv`` (a profile's values in one cell, separated by spaces),
    or, where a String output's column is in it (its value quoted), by :func:`_read_text_csv`."""
    from fmpy.util import read_csv

    from ..files.atomic import describe_os_error

    try:
        with open(path, newline="") as file:
            file.readline()
            has_text = '"' in file.readline()
        return _read_text_csv(path) if has_text else read_csv(str(path))
    except OSError as error:
        raise RunFileUnreadable(f"{path} cannot be read: {describe_os_error(error)}") from None
    except (ValueError, IndexError, TypeError) as error:  # a torn row, one of another width
        raise RunFileUnreadable(f"{path} is not a table of whole rows (torn or damaged: "
                                f"{str(error).rstrip('.')}); rerun the run that wrote it") from None


def _read_text_csv(path: Path) -> np.ndarray:
    """A signals.csv with String columns: a number unquoted (float64), a text quoted (a column
    of Python strings, as ``SimulationResult.signals`` has it); ValueError for a torn row."""
    import csv

    with open(path, newline="") as file:
        # QUOTE_NONNUMERIC: an unquoted field is read as a float, a quoted one as text
        names, *rows = csv.reader(file, quoting=csv.QUOTE_NONNUMERIC)
    widths = sorted({len(row) for row in rows} - {len(names)})
    if widths:
        raise ValueError(f"rows of {widths} fields under {len(names)} names")
    dtype = [(str(name), object if isinstance(value, str) else np.float64)
             for name, value in zip(names, rows[0])]
    return np.array([tuple(row) for row in rows], dtype=dtype)


def read_run(run_dir) -> RecordedRun:
    """The run recorded in ``run_dir`` (NotARunFolder without its signals.csv). The parameters
    are under the system's names (a ``--map``ped replacement's mapped back, as the run's own
    figures had them); a recorded system that cannot be read is a warning, and the figures'
    defaults apply (theta_d = pi/3, s = 1 m, profile elements 0..N)."""
    run_dir = Path(run_dir)
    if not (run_dir / SIGNALS_FILE).is_file():
        what = "no such folder" if not run_dir.is_dir() else f"not a run folder (no {SIGNALS_FILE})"
        raise NotARunFolder(f"{run_dir}: {what}")
    signals, profiles = load_run(run_dir)
    record = _run_record(run_dir)
    parameters, positions, units, arm = _recorded_system(
        run_dir, record.get("overrides", {}).get("map", {}), signals.dtype.names or ())
    return RecordedRun(str(record.get("label", run_dir.name)), signals, profiles, parameters,
                       {c: p for c, p in positions.items()
                        if profiles is not None and c in (profiles.dtype.names or ())}, units,
                       arm)


def _run_record(run_dir: Path) -> dict:
    """The ``run`` field of the folder's metrics.json ({} without one)."""
    try:
        record = json.loads((run_dir / METRICS_FILE).read_text()).get("run")
    except (OSError, ValueError, AttributeError):
        return {}
    return record if isinstance(record, dict) else {}


def _recorded_system(run_dir: Path, renames: dict, columns) -> tuple[dict, dict, dict, bool | None]:
    """(parameters under the system's names, profile column -> element indices, the units of
    the signal ``columns`` as :func:`~orchestration.results.metrics.documented_units` gives them,
    whether it has the arm) of the folder's recorded system; ({}, {}, {}, None) without one."""
    from ..system.arm import system_has_arm
    from ..system.checks import load_model_descriptions
    from ..results.metrics import documented_units
    from ..system.overrides import parse_map
    from ..system.description import SystemDescriptionError
    from ..system.ssp import opened_system

    path = next((run_dir / name for name in (SYSTEM_FILE, _OLD_SYSTEM_FILE)
                 if (run_dir / name).is_file()), None)
    if path is None:
        return {}, {}, {}, None
    try:  # nothing runs: an older run's .ssd may name the FMUs' folder
        with opened_system(path, allow_external_fmus=True) as system:
            back = {component: {own: name for name, own in names.items()}
                    for component, names in parse_map(renames).items()}
            parameters = {c.name: {back.get(c.name, {}).get(n, n): v
                                   for n, v in c.parameters.items()} for c in system.components}
            descriptions, _ = load_model_descriptions(system)
            units = documented_units(columns, descriptions, system.units)
    except (SystemDescriptionError, ValueError, OSError) as error:
        warnings.warn(f"{path}: not read ({error}); the figures take theta_d = pi/3, s = 1 m")
        return {}, {}, {}, None
    return parameters, _profile_positions(descriptions), units, system_has_arm(descriptions)


def _profile_positions(descriptions: dict) -> dict:
    """component.base -> the sorted element indices j of its Real output array base[j]."""
    positions: dict[str, list[int]] = {}
    for component, md in descriptions.items():
        for variable in md.modelVariables:
            match = _ELEMENT.match(variable.name)
            if match and variable.causality == "output" and variable.type == "Real":
                positions.setdefault(f"{component}.{match['base']}", []).append(
                    int(match["index"]))
    return {column: np.array(sorted(indices)) for column, indices in positions.items()}

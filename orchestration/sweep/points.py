"""The points of a sweep, their ids and the runs (:class:`Task`) a worker is given."""

from __future__ import annotations

import functools
import hashlib
import itertools
import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..system import defaults
from ..system.builtin import BUILTIN, unknown_system
from .errors import SweepSpecError
from ..master.options import RunOptions
from .spec import RUN_KEYS, SweepSpec, output_interval_of, run_times

DEFAULT_FMU_DIR = defaults.FMU_DIR
#: the run options a point's id has always named in its own way (:func:`point_id`); any other
#: SPEC run option is in the id where it is not the default
_NAMED_IN_THE_ID = ("stop_time", "step", "output_interval", "algorithm", "envelope", "blocks")


def _unit_sample(method: str, size: int, dimension: int, seed: int) -> np.ndarray:
    if method == "random":
        return np.random.default_rng(seed).random((size, dimension))
    from scipy.stats import qmc

    try:
        sampler = qmc.LatinHypercube(d=dimension, rng=np.random.default_rng(seed))
    except TypeError:  # scipy < 1.15
        sampler = qmc.LatinHypercube(d=dimension, seed=np.random.default_rng(seed))
    return sampler.random(size)


def generate_points(spec: SweepSpec) -> list[dict]:
    """The points of the SPEC, in order: one {parameter: value} dict each."""
    names = spec.parameter_names
    if spec.method == "grid":
        axes = [p.grid_values() for p in spec.parameters]
        return [dict(zip(names, combination)) for combination in itertools.product(*axes)]
    unit = _unit_sample(spec.method, spec.size, len(spec.parameters), spec.seed)
    return [{p.name: p.from_unit(float(u)) for p, u in zip(spec.parameters, row)} for row in unit]


def _system_key(system: str, base_dir: Path) -> tuple[str, str]:
    """(identity for the point id, reference a worker can load) of a SPEC's system entry."""
    if system in BUILTIN:
        return system, system
    path = Path(system)
    if not path.is_absolute():
        path = base_dir / path
    if not path.is_file():
        raise SweepSpecError(f"{unknown_system(system)} (no file {path})")
    digest = hashlib.sha256(path.read_bytes()).hexdigest()[:16]
    return f"file:{digest}", str(path.resolve())


def point_id(system_key: str, spec: SweepSpec, values: dict) -> str:
    """A stable id of one run: the system, the base settings, the fixed overrides and the point."""
    stop_time, step = run_times(spec, system_key)  # a file's key is its content's digest
    identity = {"system": system_key, "stop_time": stop_time, "step": step,
                "output_interval": output_interval_of(spec, system_key),
                "ordering": spec.options.algorithm,  # the id's name: the ids stay as they were
                "set": spec.fixed, "point": values}
    if spec.replace or spec.map:  # only then: the ids of sweeps without them stay as they were
        identity["replace"] = {name: _file_digest(path) for name, path in spec.replace.items()}
        identity["map"] = spec.map
    if spec.envelope is not None:  # likewise: a row's status depends on the envelope
        identity["envelope"] = spec.envelope
    if spec.blocks != defaults.BLOCK_SET:  # likewise: the C plant agrees to round-off only
        identity["blocks"] = spec.blocks
    default = RunOptions()
    for key in RUN_KEYS:
        if key not in _NAMED_IN_THE_ID and getattr(spec.options, key) != getattr(default, key):
            identity[key] = getattr(spec.options, key)
    text = json.dumps(identity, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _file_digest(path: str) -> str:
    """The content hash of a replacement FMU, read once per version of the file."""
    status = os.stat(path)
    return _content_digest(path, status.st_mtime_ns, status.st_size)


@functools.lru_cache(maxsize=None)
def _content_digest(path: str, mtime_ns: int, size: int) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()[:16]


@dataclass(frozen=True)
class Task:
    """One run of a sweep, a point for one system: all a worker needs (plain values, so that
    it pickles for the process pool and Dask)."""

    point_id: str                    # the row's id (:func:`point_id`)
    index: int                       # the point's position in the SPEC's order
    system: str                      # the SPEC's entry for the system (the row's system)
    reference: str                   # what the worker loads: a built-in name or a file path
    values: dict                     # the point: "component.parameter" -> value
    fixed: dict                      # the SPEC's [set]
    fmu_dir: str                     # the project's FMUs (absolute path)
    replace: dict                    # [replace]: component -> absolute FMU path
    map: dict                        # [map]: "component.name" -> the replacement's name
    reading: dict                    # allow_external_fmus, ssp_size_limit [bytes]
    #: the run's options: the SPEC's, with this system's stop time, step and output interval
    #: (stop_time, step None: the system file's own)
    options: RunOptions

    stop_time = property(lambda self: self.options.stop_time)  # [s]
    step = property(lambda self: self.options.step)  # [s]
    output_interval = property(lambda self: self.options.output_interval)  # [s]

def make_tasks(spec: SweepSpec, fmu_dir: Path | str = DEFAULT_FMU_DIR) -> list[Task]:
    """Every run of the sweep (each point for each system), a :class:`Task` each; duplicate
    points (e.g. repeated choices of a sample) are run once."""
    fmu_dir = str(Path(fmu_dir).resolve())
    systems = [(label, *_system_key(label, spec.base_dir)) for label in spec.systems]
    tasks, seen = [], set()
    for index, values in enumerate(generate_points(spec)):
        for label, key, reference in systems:
            pid = point_id(key, spec, values)
            if pid in seen:
                continue
            seen.add(pid)
            tasks.append(Task(
                point_id=pid, index=index, system=label, reference=reference, values=values,
                fixed=dict(spec.fixed), fmu_dir=fmu_dir, replace=dict(spec.replace),
                map=dict(spec.map), reading=dict(spec.reading),
                options=spec.options.replaced(
                    **dict(zip(("stop_time", "step"), run_times(spec, label))),
                    output_interval=output_interval_of(spec, label))))
    return tasks


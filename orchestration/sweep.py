"""Parameter sweeps and Monte Carlo studies: many full co-simulations, one results table.

A sweep is described by a TOML file (the SPEC)::

    name = "effectiveness_grid"        # optional (default: the file's stem)
    systems = ["paper", "baseline"]    # or  system = "paper"; .ssd/.ssp paths are relative to the SPEC
    stop_time = 10.0                   # [s]; also step (1e-3), output_interval (0.01), ordering
    method = "grid"                    # "grid", "random" or "latin-hypercube"
    # size = 64                        # number of points (random, latin-hypercube)
    # seed = 1                         # sampling seed (random, latin-hypercube)

    [set]                              # fixed overrides for every point, COMPONENT.PARAMETER = value
    "actuator.tip_moment_effectiveness" = 0.5

    [replace]                          # optional: swap a block's FMU (path relative to the SPEC)
    controller = "MyController.fmu"
    [map]                              # optional: the system's names on a replaced block
    "controller.theta" = "y_meas"      #   (as --replace / --map of timoshenko-cosim run)
    [envelope]                         # optional: when a run counts as diverged (as --envelope)
    "plant.theta" = 0.5                #   a bound [SI]; envelope = "off" switches it off

    [parameters]                       # what varies, COMPONENT.PARAMETER = ...
    "actuator.tip_force_effectiveness" = [0.1, 0.3, 1.0]            # values (grid axis / choices)
    "actuator.hub_torque_effectiveness" = { low = 0.1, high = 1.0, num = 4 }  # grid: num values
    "controller.k1" = { low = 20, high = 200, scale = "log" }       # sampled range (random/LHS)

    [figure]
    metric = "max_abs_error_last_half_rad"   # or a list of metrics: one figure each
    x = "actuator.tip_force_effectiveness"   # defaults: the first two parameters
    y = "actuator.hub_torque_effectiveness"

Keys with dots or brackets must be quoted ("controller.phi[1]"); unquoted dotted keys
(``actuator.tip_force_effectiveness = [...]``) and sub-tables (``[parameters.actuator]``) are
accepted too. A parameter entry is a list of values, ``{values = [...]}``, or a range
``{low, high}`` with optional ``scale = "linear" | "log"``, ``integer = true`` and, for a grid,
``num``. In a grid every parameter needs a finite set of values (list or ``num``); the grid is
their Cartesian product, the first parameter varying slowest. In a random or Latin-hypercube
sample (``scipy.stats.qmc``) ranges are sampled uniformly (log-uniformly with ``scale = "log"``)
and a list is sampled as equally likely choices.

Every point is run for every system, each a full co-simulation through the FMUs
(:func:`orchestration.api.simulate_system`); a row of the results table (``results.csv`` in the
output folder) holds the point's id, its index, the system, the parameter values, the status
(``ok`` / ``failed`` / ``diverged``), the error of a failed or diverged run and the orchestration's metrics summary
(:func:`orchestration.metrics.compute_metrics`). Rows are appended (and flushed) as runs finish;
a point's id hashes the system, the base settings, the fixed overrides and the point's values, so
rerunning the same SPEC into the same folder skips every point already in the table: an
interrupted sweep resumes. When every point is done the table is rewritten in point order.
Before any point runs, the SPEC is checked against its systems (names, values and declared
ranges, the step rules, the metrics: :mod:`orchestration.sweep_checks`); a problem stops it.

Runners: local worker processes (the default, one per core, ``workers=N``; each process its
own FMU instances, since all pythonfmu FMUs of a process share one interpreter), or an existing
Dask distributed cluster (``scheduler="tcp://host:8786"``): its workers need this package and
the FMUs at the same path as here (a shared file system), and run one point at a time per
process (start them with ``--nthreads 1``).
"""

from __future__ import annotations

import csv
import functools
import hashlib
import io
import itertools
import json
import math
import os
import sys
import threading
import time
import tomllib
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import algorithm, defaults
from .outlock import OutputFolderError, add_wait_option, hold_folder
from .runfiles import add_figure_format_option
from .stopping import DeferredInterrupt, exit_with_parent
from .systems import BUILTIN, unknown_system

DEFAULT_FMU_DIR = Path("build/fmus")
DEFAULT_METRIC = "max_abs_error_last_half_rad"
METHODS = ("grid", "random", "latin-hypercube")
RESULTS_FILE = "results.csv"
#: columns of every row before the parameter values and after them (then the metrics)
ID_COLUMNS = ("point_id", "index", "system")
STATUS_COLUMNS = ("status", "error", "error_block", "error_time_s")
#: the statuses of a finished run's row (a run that did not finish gets no row); a failed or
#: diverged point counts as done (--retry-failed reruns both), a diverged one left the envelope
#: (orchestration.envelope)
STATUSES = ("ok", "failed", "diverged")
#: the statuses whose rows carry the run's metrics
STATUSES_WITH_METRICS = ("ok",)
#: metrics that depend on the machine, not on the point (left out when tables are compared)
TIMING_COLUMNS = ("wall_time_s", "real_time_factor")
#: a local worker process is replaced after this many points (bounds any slow leak)
MAX_TASKS_PER_CHILD = 100
#: a point whose worker process died this many times is recorded as failed
MAX_CRASHES = 2
#: the profile recording interval of a point's run: the master's default, a whole number of
#: steps near 0.05 s (the profiles are not in a row; a fixed 0.05 s would refuse most steps)
PROFILE_INTERVAL = None
#: how long a sweep waits for a Dask scheduler to answer [s] (--scheduler-timeout)
SCHEDULER_TIMEOUT = 10.0

_TOP_KEYS = {"name", "system", "systems", "stop_time", "step", "output_interval", "ordering",
             "method", "size", "seed", "set", "parameters", "figure", "sweep", "description",
             "replace", "map", "envelope", "allow_external_fmus", "ssp_size_limit"}
_RANGE_KEYS = {"values", "low", "high", "num", "scale", "integer"}


class SweepSpecError(ValueError):
    """The SPEC cannot be used (with the reason)."""


class SweepRunnerError(RuntimeError):
    """The sweep's runner cannot start: the Dask scheduler does not answer, or dask is missing."""


# ------------------------------------------------------------------------------------ the SPEC

@dataclass
class Parameter:
    """One varied COMPONENT.PARAMETER: discrete ``values`` or a range ``low``..``high``."""

    name: str
    values: list | None = None
    low: float | None = None
    high: float | None = None
    num: int | None = None
    scale: str = "linear"
    integer: bool = False

    def grid_values(self) -> list:
        if self.values is not None:
            return list(self.values)
        if self.num is None:
            raise SweepSpecError(f"parameter {self.name}: a grid needs a list of values or 'num' "
                                 "with low/high")
        if self.scale == "log":
            values = np.geomspace(self.low, self.high, self.num)
        else:
            values = np.linspace(self.low, self.high, self.num)
        return [self._convert(v) for v in values]

    def from_unit(self, u: float):
        """The value at quantile ``u`` in [0, 1) of the parameter's distribution."""
        if self.values is not None:
            return self.values[min(int(u * len(self.values)), len(self.values) - 1)]
        if self.scale == "log":
            value = math.exp(math.log(self.low) + u * (math.log(self.high) - math.log(self.low)))
        else:
            value = self.low + u * (self.high - self.low)
        return self._convert(value)

    def _convert(self, value):
        if self.integer:
            return int(round(float(value)))
        # 12 significant digits: ids stay stable under last-bit differences between platforms
        return float(f"{float(value):.12g}")


@dataclass
class SweepSpec:
    """A parsed SPEC (see the module docstring)."""

    name: str
    systems: list[str]
    parameters: list[Parameter]
    method: str = "grid"
    size: int | None = None
    seed: int | None = None
    stop_time: float = defaults.STOP_TIME
    step: float = defaults.STEP
    output_interval: float | None = defaults.OUTPUT_INTERVAL
    ordering: str = defaults.ORDERING
    fixed: dict = field(default_factory=dict)
    replace: dict = field(default_factory=dict)   # component -> absolute FMU path
    map: dict = field(default_factory=dict)       # "component.name" -> the replacement's name
    envelope: dict | str | None = None            # orchestration.envelope setting (None: defaults)
    reading: dict = field(default_factory=dict)   # allow_external_fmus, ssp_size_limit [bytes]
    metrics: list[str] = field(default_factory=lambda: [DEFAULT_METRIC])
    figure_x: str | None = None
    figure_y: str | None = None
    description: str = ""
    base_dir: Path = field(default_factory=Path.cwd)
    text: str = ""

    @property
    def parameter_names(self) -> list[str]:
        return [p.name for p in self.parameters]


def _flatten(table: dict, section: str) -> dict:
    """{"actuator": {"x": 1}} -> {"actuator.x": 1}; range tables ({low, high, ...}) are leaves.
    A name given twice (``"plant.M" = ...`` and ``plant.M = ...`` or a ``[section.plant]``
    table: different keys to TOML) is an error naming both spellings."""
    if not isinstance(table, dict):
        raise SweepSpecError(f"SPEC: {section} = {table!r}: expected a table [{section}] of "
                             "\"component.name\" = ... entries")
    flat, spelled = {}, {}
    for path, value in _leaves(table):
        name = ".".join(path)
        spelling = ".".join(f'"{key}"' if "." in key or "[" in key else key for key in path)
        if len(path) > 1:
            spelling += f" (a dotted key or a [{section}.{path[0]}] table)"
        if name in flat:
            raise SweepSpecError(f"SPEC: [{section}] {name} is given twice, as {spelled[name]} "
                                 f"and as {spelling}: give it once")
        flat[name], spelled[name] = value, spelling
    return flat


def _leaves(table: dict, path: tuple = ()):
    """(key path, value) of every entry of nested tables; range tables are entries."""
    for key, value in table.items():
        if isinstance(value, dict) and not (set(value) & _RANGE_KEYS):
            yield from _leaves(value, (*path, key))
        else:
            yield (*path, key), value


def _check_name(name: str, where: str) -> None:
    if "." not in name or name.startswith(".") or name.endswith("."):
        raise SweepSpecError(f"{where} {name!r}: expected COMPONENT.PARAMETER (e.g. plant.EI)")


def _scalar(value, where: str):
    if isinstance(value, bool) or isinstance(value, (int, float, str)):
        return value
    raise SweepSpecError(f"{where}: expected a number, boolean or string, got {value!r}")


def _parameter(name: str, entry) -> Parameter:
    _check_name(name, "parameter")
    if isinstance(entry, list):
        entry = {"values": entry}
    if not isinstance(entry, dict):
        raise SweepSpecError(f"parameter {name}: expected a list of values or a table "
                             f"{{low, high, ...}}, got {entry!r}")
    unknown = set(entry) - _RANGE_KEYS
    if unknown:
        raise SweepSpecError(f"parameter {name}: unknown key(s) {sorted(unknown)} "
                             f"(known: {sorted(_RANGE_KEYS)})")
    scale = entry.get("scale", "linear")
    if scale not in ("linear", "log"):
        raise SweepSpecError(f"parameter {name}: scale must be 'linear' or 'log', got {scale!r}")
    if "values" in entry:
        values = entry["values"]
        if not isinstance(values, list) or not values:
            raise SweepSpecError(f"parameter {name}: 'values' must be a non-empty list")
        if set(entry) - {"values"}:
            raise SweepSpecError(f"parameter {name}: give either values or low/high, not both")
        return Parameter(name, values=[_scalar(v, f"parameter {name}") for v in values])
    if "low" not in entry or "high" not in entry:
        raise SweepSpecError(f"parameter {name}: a range needs both 'low' and 'high'")
    low, high = entry["low"], entry["high"]
    if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in (low, high)):
        raise SweepSpecError(f"parameter {name}: low and high must be numbers")
    if not high > low:
        raise SweepSpecError(f"parameter {name}: high ({high}) must exceed low ({low})")
    if scale == "log" and low <= 0:
        raise SweepSpecError(f"parameter {name}: a log scale needs low > 0")
    num = entry.get("num")
    if num is not None and (not isinstance(num, int) or isinstance(num, bool) or num < 1):
        raise SweepSpecError(f"parameter {name}: num must be a positive integer")
    return Parameter(name, low=float(low), high=float(high), num=num, scale=scale,
                     integer=bool(entry.get("integer", False)))


def parse_spec(source: str | Path | dict, base_dir: Path | str | None = None) -> SweepSpec:
    """A SPEC from a TOML file path, TOML text or an already-parsed dict."""
    text, name = "", "sweep"
    if isinstance(source, dict):
        data = source
        base = Path(base_dir) if base_dir is not None else Path.cwd()
    else:
        path = Path(source) if not (isinstance(source, str) and "\n" in source) else None
        if path is not None:
            if not path.is_file():
                raise SweepSpecError(f"no such SPEC file: {path}")
            try:
                text, name = path.read_text(), path.stem
            except UnicodeDecodeError as error:
                raise SweepSpecError(f"SPEC {path}: not UTF-8 text (TOML): {error}") from None
            base = Path(base_dir) if base_dir is not None else path.resolve().parent
        else:
            text = str(source)
            base = Path(base_dir) if base_dir is not None else Path.cwd()
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as error:
            raise SweepSpecError(f"SPEC {path or '(text)'}: not valid TOML: {error}") from None
    data = dict(data)
    if isinstance(data.get("sweep"), dict):  # the settings may also sit in a [sweep] table
        data = {**data.pop("sweep"), **data}
    unknown = set(data) - _TOP_KEYS
    if unknown:
        raise SweepSpecError(f"SPEC: unknown key(s) {sorted(unknown)} (known: {sorted(_TOP_KEYS)})")

    if "system" in data and "systems" in data:
        raise SweepSpecError("SPEC: give 'system' or 'systems', not both")
    systems = data.get("systems", data.get("system", "paper"))
    systems = [systems] if isinstance(systems, str) else list(systems)
    if not systems or not all(isinstance(s, str) for s in systems):
        raise SweepSpecError("SPEC: 'systems' must be a non-empty list of names or paths")
    if len(set(systems)) != len(systems):
        raise SweepSpecError(f"SPEC: a system is listed twice in {systems}")

    method = data.get("method", "grid")
    if method not in METHODS:
        raise SweepSpecError(f"SPEC: method must be one of {METHODS}, got {method!r}")
    raw_parameters = _flatten(data.get("parameters", {}), "parameters")
    if not raw_parameters:
        raise SweepSpecError("SPEC: [parameters] is empty: nothing to vary")
    parameters = [_parameter(n, e) for n, e in raw_parameters.items()]
    fixed = {}
    for key, value in _flatten(data.get("set", {}), "set").items():
        _check_name(key, "set")
        fixed[key] = _scalar(value, f"set {key}")
    both = set(fixed) & set(raw_parameters)
    if both:
        raise SweepSpecError(f"SPEC: {sorted(both)} both fixed in [set] and varied in [parameters]")

    replace, renames = _replacements(data, base)

    size, seed = data.get("size"), data.get("seed")
    if method == "grid":
        if size is not None:
            raise SweepSpecError("SPEC: 'size' is for random/latin-hypercube; a grid's size is "
                                 "the product of its axes")
        for p in parameters:
            p.grid_values()  # raises for ranges without num
    else:
        if not isinstance(size, int) or isinstance(size, bool) or size < 1:
            raise SweepSpecError(f"SPEC: method {method!r} needs 'size', a positive integer")
        if seed is None:
            raise SweepSpecError(f"SPEC: method {method!r} needs a 'seed' (so that the sample, "
                                 "and resuming it, is reproducible)")
        if not isinstance(seed, int) or isinstance(seed, bool):
            raise SweepSpecError("SPEC: 'seed' must be an integer")

    figure = data.get("figure", {})
    if not isinstance(figure, dict) or set(figure) - {"metric", "x", "y"}:
        raise SweepSpecError("SPEC: [figure] takes metric, x and y")
    metrics = figure.get("metric", DEFAULT_METRIC)
    metrics = [metrics] if isinstance(metrics, str) else list(metrics)
    names = [p.name for p in parameters]
    for axis in ("x", "y"):
        if figure.get(axis) is not None and figure[axis] not in names:
            raise SweepSpecError(f"SPEC: [figure] {axis} = {figure[axis]!r} is not a varied "
                                 f"parameter ({names})")

    def number(key, default, allow_none=False):
        value = data.get(key, default)
        if value is None and allow_none:
            return None
        if not isinstance(value, (int, float)) or isinstance(value, bool) or not value > 0:
            raise SweepSpecError(f"SPEC: {key} must be a positive number, got {value!r}")
        return float(value)

    ordering = data.get("ordering", defaults.ORDERING)
    if ordering not in algorithm.names():
        raise SweepSpecError(f"SPEC: ordering must be {' or '.join(map(repr, algorithm.names()))}, "
                             f"got {ordering!r}")
    return SweepSpec(
        name=str(data.get("name", name)), systems=systems, parameters=parameters, method=method,
        size=size, seed=seed, stop_time=number("stop_time", defaults.STOP_TIME),
        step=number("step", defaults.STEP),
        output_interval=number("output_interval", defaults.OUTPUT_INTERVAL, allow_none=True),
        ordering=ordering,
        fixed=fixed, replace=replace, map=renames, envelope=_envelope(data),
        reading=_reading(data),
        metrics=metrics, figure_x=figure.get("x"),
        figure_y=figure.get("y"), description=str(data.get("description", "")), base_dir=base.resolve(), text=text)


def _reading(data: dict) -> dict:
    """How the SPEC's system files are read: allow_external_fmus = true, ssp_size_limit [MB]
    (README 'Security'); not part of the point id (they only refuse or allow a run)."""
    from .sandbox import size_limit_bytes

    allow = data.get("allow_external_fmus", False)
    limit = data.get("ssp_size_limit")
    if not isinstance(allow, bool):
        raise SweepSpecError(f"SPEC: allow_external_fmus must be true or false, got {allow!r}")
    if limit is not None and (isinstance(limit, bool) or not isinstance(limit, (int, float))
                              or not limit > 0):
        raise SweepSpecError(f"SPEC: ssp_size_limit must be a positive number of MB, got {limit!r}")
    return {"allow_external_fmus": allow, "ssp_size_limit": size_limit_bytes(limit)}


def _envelope(data: dict) -> dict | str | None:
    """The SPEC's envelope: absent (the default bounds), "off", or a [envelope] table of
    "component.variable" = bound, checked as the master will read it."""
    from .envelope import Envelope

    setting = data.get("envelope")
    if setting is None:
        return None
    setting = _flatten(setting, "envelope") if isinstance(setting, dict) else setting
    if not (isinstance(setting, dict) or (isinstance(setting, str) and setting == "off")):
        raise SweepSpecError(f"SPEC: envelope = {setting!r}: expected \"off\" or a table "
                             "[envelope] of \"component.variable\" = bound")
    try:
        Envelope.from_setting(setting)
    except ValueError as error:
        raise SweepSpecError(f"SPEC: [envelope]: {error}") from None
    return setting


def _replacements(data: dict, base: Path) -> tuple[dict, dict]:
    """The SPEC's [replace] (component = FMU path, relative to the SPEC) and [map] tables."""
    replace, renames = data.get("replace", {}), _flatten(data.get("map", {}), "map")
    if not isinstance(replace, dict) or not all(isinstance(v, str) for v in replace.values()):
        raise SweepSpecError("SPEC: [replace] takes COMPONENT = \"path/to/Block.fmu\"")
    paths = {name: (base / path).resolve() for name, path in replace.items()}
    for name, path in paths.items():
        if not path.is_file():
            raise SweepSpecError(f"SPEC: [replace] {name} = {replace[name]!r}: no such file "
                                 f"({path})")
    for key, value in renames.items():
        _check_name(key, "map")
        if not isinstance(value, str):
            raise SweepSpecError(f"SPEC: [map] {key} = {value!r}: expected the replacement's "
                                 "variable name (a string)")
    return {name: str(path) for name, path in paths.items()}, renames


# ------------------------------------------------------------------------------------- points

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
    identity = {"system": system_key, "stop_time": spec.stop_time, "step": spec.step,
                "output_interval": spec.output_interval, "ordering": spec.ordering,
                "set": spec.fixed, "point": values}
    if spec.replace or spec.map:  # only then: the ids of sweeps without them stay as they were
        identity["replace"] = {name: _file_digest(path) for name, path in spec.replace.items()}
        identity["map"] = spec.map
    if spec.envelope is not None:  # likewise: a row's status depends on the envelope
        identity["envelope"] = spec.envelope
    text = json.dumps(identity, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _file_digest(path: str) -> str:
    """The content hash of a replacement FMU, read once per version of the file."""
    status = os.stat(path)
    return _content_digest(path, status.st_mtime_ns, status.st_size)


@functools.lru_cache(maxsize=None)
def _content_digest(path: str, mtime_ns: int, size: int) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()[:16]


def make_tasks(spec: SweepSpec, fmu_dir: Path | str = DEFAULT_FMU_DIR) -> list[dict]:
    """Every run of the sweep (each point for each system), a picklable dict each; duplicate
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
            tasks.append({"point_id": pid, "index": index, "system": label, "reference": reference,
                          "values": values, "fixed": dict(spec.fixed), "fmu_dir": fmu_dir,
                          "replace": dict(spec.replace), "map": dict(spec.map),
                          "envelope": spec.envelope, "reading": dict(spec.reading),
                          "stop_time": spec.stop_time, "step": spec.step,
                          "output_interval": spec.output_interval, "ordering": spec.ordering})
    return tasks


# ------------------------------------------------------------------------------ running a point

_RUN_LOCK = threading.Lock()  # one simulation at a time per process (threaded Dask workers)


def _failed_row(task: dict, error: BaseException | str, block=None, at=None) -> dict:
    message = error if isinstance(error, str) else f"{type(error).__name__}: {error}"
    return {**_row_start(task), "status": "failed", "error": " ".join(str(message).split()),
            "error_block": block, "error_time_s": at}


def _row_start(task: dict) -> dict:
    return {"point_id": task["point_id"], "index": task["index"], "system": task["system"],
            **task["values"]}


def run_point(task: dict) -> dict:
    """Run one point (in a worker process) and return its row; never raises for a failed run."""
    import warnings

    from .api import simulate_system
    from .master import SimulationDiverged, SimulationError, SimulationInterrupted
    from .replacement import ReplacementWarning
    from .systems import builtin_system

    with _RUN_LOCK, warnings.catch_warnings(), np.errstate(all="ignore"):
        # a diverging loop overflows inside the FMUs (same interpreter); the row records it
        warnings.simplefilter("ignore", RuntimeWarning)
        warnings.simplefilter("ignore", ReplacementWarning)  # shown once, by run_sweep
        try:
            # the parent made sure the FMUs are built: a worker never rebuilds them (that would
            # race with the other workers loading them)
            system = (builtin_system(task["reference"], task["fmu_dir"], task["stop_time"])
                      if task["reference"] in BUILTIN else task["reference"])
            report = simulate_system(
                system, fmu_dir=task["fmu_dir"], stop_time=task["stop_time"],
                step=task["step"], output_interval=task["output_interval"],
                profile_interval=PROFILE_INTERVAL,
                ordering=task["ordering"], set={**task["fixed"], **task["values"]},
                replace=task.get("replace"), map=task.get("map"),
                envelope=task.get("envelope"), figures=False, out_dir=None, progress=False,
                **task.get("reading", {}))
        except SimulationInterrupted as error:
            return {**_row_start(task), "status": "interrupted", "error": str(error)}
        except SimulationDiverged as error:
            return {**_failed_row(task, error, error.block, error.time), "status": "diverged"}
        except SimulationError as error:
            return _failed_row(task, error, error.block, error.time)
        except Exception as error:  # bad parameter/system: SystemDescriptionError, ValueError
            return _failed_row(task, error)
    return {**_row_start(task), "status": "ok", "error": None, "error_block": None,
            "error_time_s": None, **report.metrics}


def _worker_init(parent_pid: int) -> None:
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent handles Ctrl-C
    exit_with_parent(parent_pid)  # a parent killed by SIGKILL must not leave workers running


# ------------------------------------------------------------------------------ results table

def _cell(value) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(value)
    return str(value)


def _metric_columns(header: list[str]) -> list[str]:
    """The metric columns of a table's header: those after the status columns."""
    if STATUS_COLUMNS[-1] not in header:
        return []
    return header[header.index(STATUS_COLUMNS[-1]) + 1:]


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _is_complete(row: dict, metrics: list[str]) -> bool:
    """Whether a row read back is a whole finished run's: every column present (a torn line
    has fewer), a point id, a known status and, for a status with metrics, at least one
    metric and every metric given a number (the metrics of another system may be empty)."""
    if None in row or None in row.values() or not row.get("point_id"):
        return False
    if row.get("status") not in STATUSES:
        return False
    if row["status"] not in STATUSES_WITH_METRICS:
        return True
    values = [row[m] for m in metrics if row[m] != ""]
    return bool(values) and all(_is_number(v) for v in values)


class ResultsTable:
    """The results CSV: read at start (for resuming), appended row by row (flushed and synced),
    rewritten when a row brings new columns and, at the end, in point order."""

    def __init__(self, path: Path | str, leading: list[str], repair: bool = True):
        """``repair``: rewrite the file without its torn or malformed lines (only by the
        holder of the output folder: a reader must not rewrite a table being appended to)."""
        self.path = Path(path)
        self.columns: list[str] = list(leading)
        self.rows: dict[str, dict[str, str]] = {}  # point_id -> row (strings, as on disk)
        self._dirty = False
        if self.path.is_file():
            self._load(repair)

    def _load(self, repair: bool) -> None:
        with open(self.path, newline="") as handle:
            text = handle.read()
        if text and not text.endswith("\n"):  # a row cut short by a kill: drop it
            text = text[: text.rfind("\n") + 1]
            self._dirty = True
        reader = csv.DictReader(io.StringIO(text, newline=""))
        header = reader.fieldnames or []
        metrics = _metric_columns(header)
        for row in reader:
            if not _is_complete(row, metrics):
                self._dirty = True  # a torn or malformed line: run again, not kept
                continue
            self.rows[row["point_id"]] = row
        self.columns = list(dict.fromkeys([*self.columns, *header]))
        if self._dirty and repair:
            self.rewrite(list(self.rows.values()))

    def done(self, retry_failed: bool = False) -> set[str]:
        return {pid for pid, row in self.rows.items()
                if row["status"] == "ok" or (row["status"] in STATUSES and not retry_failed)}

    def append(self, row: dict) -> None:
        row = {k: _cell(v) for k, v in row.items()}
        new = [k for k in row if k not in self.columns]
        replacing = row["point_id"] in self.rows
        self.rows[row["point_id"]] = row
        if new or replacing or not self.path.is_file():
            self.columns += new
            self.rewrite(list(self.rows.values()))
            return
        line = io.StringIO(newline="")
        csv.DictWriter(line, self.columns, lineterminator="\n").writerow(row)
        data = line.getvalue().encode()
        # one write of the whole line: a kill leaves at most a torn last line (no newline)
        fd = os.open(self.path, os.O_WRONLY | os.O_APPEND)
        try:
            written = os.write(fd, data)
            if written < len(data):  # only on a full disk or a signal; the rest follows
                os.write(fd, data[written:])
            os.fsync(fd)
        finally:
            os.close(fd)

    def rewrite(self, rows: list[dict]) -> None:
        """Replace the file atomically with ``rows`` (every column of the table)."""
        self.path.parent.mkdir(parents=True, exist_ok=True)
        temporary = self.path.with_name(self.path.name + ".tmp")
        with open(temporary, "w", newline="") as handle:
            writer = csv.DictWriter(handle, self.columns, restval="", lineterminator="\n")
            writer.writeheader()
            for row in rows:
                writer.writerow({k: row.get(k, "") for k in self.columns})
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(temporary, self.path)

    def finalize(self, tasks: list[dict]) -> int:
        """Rewrite in the SPEC's point order (index refreshed); rows of points that are not in
        this SPEC are kept after them. Returns how many such rows there are."""
        order = {t["point_id"]: (t["index"], position) for position, t in enumerate(tasks)}
        current = [dict(self.rows[pid], index=str(order[pid][0]))
                   for pid in sorted(order, key=order.get) if pid in self.rows]
        others = [row for pid, row in self.rows.items() if pid not in order]
        for row in current:
            self.rows[row["point_id"]] = row
        self.rewrite(current + others)
        return len(others)


def read_table(path: Path | str) -> list[dict]:
    """A results table as a list of dicts: numbers as floats, empty cells as None."""
    rows = []
    with open(path, newline="") as handle:
        for row in csv.DictReader(handle):
            converted = {}
            for key, text in row.items():
                if text == "" or text is None:
                    converted[key] = None
                elif key in ("point_id", "system", "status", "error", "error_block"):
                    converted[key] = text
                else:
                    try:
                        converted[key] = float(text) if key != "index" else int(text)
                    except ValueError:
                        converted[key] = text
            rows.append(converted)
    return rows


# ------------------------------------------------------------------------------------ runners

class _Progress:
    def __init__(self, total: int, skipped: int, name: str, enabled: bool):
        self.ok = self.failed = self.diverged = 0
        self.start = time.perf_counter()
        self.bar = None
        if enabled:
            from tqdm import tqdm

            self.bar = tqdm(total=total, unit="pt", desc=name, dynamic_ncols=True, file=sys.stderr,
                            bar_format="{desc}: {percentage:3.0f}%|{bar}| {n_fmt}/{total_fmt} "
                                       "[{elapsed}<{remaining}{postfix}]")
            if skipped:
                self.bar.write(f"{name}: {skipped} run(s) already in the table, skipped",
                               file=sys.stderr)
            self._postfix()

    def _postfix(self):
        elapsed = time.perf_counter() - self.start
        rate = (self.ok + self.failed + self.diverged) / elapsed * 60 if elapsed > 0 else 0.0
        self.bar.set_postfix_str(f"ok={self.ok} failed={self.failed} diverged={self.diverged} "
                                 f"{rate:.1f} pt/min",
                                 refresh=False)

    def update(self, row: dict):
        if row["status"] == "ok":
            self.ok += 1
        elif row["status"] == "diverged":
            self.diverged += 1
        else:
            self.failed += 1
        if self.bar is not None:
            self._postfix()
            self.bar.update(1)

    def close(self):
        if self.bar is not None:
            self.bar.close()


def _run_local(tasks: list[dict], on_row, workers: int) -> None:
    import multiprocessing
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
    from concurrent.futures.process import BrokenProcessPool

    queue = deque(tasks)
    crashes: dict[str, int] = {}
    context = multiprocessing.get_context("spawn")
    while queue:
        pool = ProcessPoolExecutor(max_workers=workers, mp_context=context,
                                   initializer=_worker_init, initargs=(os.getpid(),),
                                   max_tasks_per_child=MAX_TASKS_PER_CHILD)
        running: dict = {}
        broken = False
        try:
            while queue or running:
                while queue and len(running) < 2 * workers and not broken:
                    task = queue.popleft()
                    running[pool.submit(run_point, task)] = task
                done, _ = wait(running, return_when=FIRST_COMPLETED)
                for future in done:
                    task = running.pop(future)
                    try:
                        on_row(future.result())
                    except BrokenProcessPool:
                        broken = True
                        crashes[task["point_id"]] = crashes.get(task["point_id"], 0) + 1
                        if crashes[task["point_id"]] >= MAX_CRASHES:
                            on_row(_failed_row(task, f"the worker process died{_death(pool)} "
                                                     f"{MAX_CRASHES} times running this point"))
                        else:
                            queue.appendleft(task)
                if broken and not running:
                    break  # a new pool for the rest
        except BaseException:
            for process in list(getattr(pool, "_processes", {}).values()):
                process.terminate()  # Ctrl-C: do not wait for the points in flight
            pool.shutdown(wait=False, cancel_futures=True)
            raise
        pool.shutdown(wait=True)


def _death(pool) -> str:
    """How a worker of the broken ``pool`` died, e.g. " (killed by SIGBUS)", or "" if unknown;
    the workers the pool stopped itself (SIGTERM) after the death are passed over."""
    import signal
    from multiprocessing.connection import wait
    from time import monotonic, sleep

    processes = list((getattr(pool, "_processes", None) or {}).values())
    # the pool may see the dead worker's pipe close before the worker has ended (a core dump)
    ended = set(wait([p.sentinel for p in processes], timeout=5)) if processes else set()
    for process in processes:
        code = process.exitcode
        deadline = monotonic() + 5
        while code is None and process.sentinel in ended and monotonic() < deadline:
            sleep(0.01)  # the pool's thread may be reaping it
            code = process.exitcode
        if code is None or code == 0 or code == -signal.SIGTERM:
            continue
        if code > 0:
            return f" (exit status {code})"
        try:
            return f" (killed by {signal.Signals(-code).name})"
        except ValueError:
            return f" (killed by signal {-code})"
    return ""


def _run_dask(tasks: list[dict], on_row, scheduler) -> None:
    """Run the tasks on the Dask scheduler (an address, connected here, or a Client)."""
    distributed = _distributed()
    own = not isinstance(scheduler, distributed.Client)
    client = connect_scheduler(scheduler) if own else scheduler
    as_completed = distributed.as_completed
    futures = {}
    try:
        for task in tasks:
            future = client.submit(run_point, task, key=f"timoshenko-sweep-{task['point_id']}",
                                   pure=False)
            futures[future.key] = (future, task)
        for future in as_completed([f for f, _ in futures.values()]):
            task = futures[future.key][1]
            try:
                row = future.result()
            except Exception as error:  # e.g. KilledWorker: the worker died on this point
                row = _failed_row(task, error)
            on_row(row)
    except BaseException:
        client.cancel([f for f, _ in futures.values()])
        raise
    finally:
        if own:
            client.close()


def _distributed():
    try:
        import dask.distributed
    except ImportError:
        raise SweepRunnerError("--scheduler needs dask.distributed: pip install "
                               "'dask[distributed]' (or the project's [dask] extra)") from None
    return dask.distributed


def connect_scheduler(address: str, timeout: float = SCHEDULER_TIMEOUT, announce: bool = False):
    """A Client of the Dask scheduler at ``address``, or SweepRunnerError after ``timeout`` s;
    ``announce``: say on stderr that it waits."""
    if not (isinstance(timeout, (int, float)) and math.isfinite(timeout) and timeout > 0):
        raise SweepRunnerError(f"--scheduler-timeout {timeout!r}: must be a finite time > 0 s")
    client_class = _distributed().Client
    if announce:
        print(f"connecting to the Dask scheduler at {address} (waiting up to {timeout:g} s) ...",
              file=sys.stderr)
    try:
        return client_class(address, timeout=timeout)
    except (OSError, ValueError, TypeError) as error:  # no answer in time; a malformed address
        raise SweepRunnerError(f"--scheduler {address}: no Dask scheduler answered there "
                               f"({error}); start one (dask scheduler) or correct the address, "
                               "or give --scheduler-timeout SECONDS for a slow one") from None


# ------------------------------------------------------------------------------------ the sweep

@dataclass
class SweepReport:
    """What :func:`run_sweep` did."""

    spec: SweepSpec
    out_dir: Path
    table: Path
    total: int
    skipped: int
    ok: int
    failed: int
    interrupted: bool = False
    figures: list[Path] = field(default_factory=list)
    wall_time_s: float = 0.0
    diverged: int = 0

    @property
    def complete(self) -> bool:
        return not self.interrupted


def run_sweep(spec: SweepSpec | str | Path, out_dir: Path | str | None = None, *,
              fmu_dir: Path | str = DEFAULT_FMU_DIR, workers: int | None = None,
              scheduler=None, retry_failed: bool = False, max_runs: int | None = None,
              figures: bool = True, progress: bool = True,
              wait_for_lock: bool = False, figure_format: str = "png",
              scheduler_timeout: float = SCHEDULER_TIMEOUT) -> SweepReport:
    """Run (or resume) a sweep; rows go to ``out_dir/results.csv`` as runs finish.

    spec          a :class:`SweepSpec` or a SPEC path
    out_dir       output folder (default results/sweeps/<spec name>)
    fmu_dir       the project's FMUs for the built-in systems (built here once if missing)
    workers       local worker processes (default: one per core)
    scheduler     address of a Dask distributed scheduler (or a ``dask.distributed.Client``)
                  to run the points on instead of local processes
    retry_failed  run the points recorded as failed or diverged again
    max_runs      run at most this many of the missing runs, then stop (as an interruption)
    figures       write the figure(s) of the SPEC's metric(s) when the sweep is complete
    figure_format their file format: png, pdf or svg (orchestration.runfiles.FIGURE_FORMATS)
    wait_for_lock wait while another process writes into out_dir (else OutputFolderBusy)
    scheduler_timeout  how long to wait for the scheduler to answer [s] (else SweepRunnerError)
    Before anything runs, the SPEC is checked against its systems (SweepSpecError lists every
    problem: orchestration.sweep_checks).
    Ctrl-C stops the sweep (KeyboardInterrupt propagates); rerun to resume.
    """
    if not isinstance(spec, SweepSpec):
        spec = parse_spec(spec)
    out = Path(out_dir) if out_dir is not None else Path("results") / "sweeps" / spec.name
    fmu_dir = Path(fmu_dir).resolve()
    check_against_systems(spec, fmu_dir)
    with hold_folder(out, task=f"sweep {spec.name}", wait=wait_for_lock):
        return _run_sweep(spec, out, fmu_dir, workers, scheduler, retry_failed, max_runs,
                          figures, progress, scheduler_timeout, figure_format)


def _run_sweep(spec: SweepSpec, out: Path, fmu_dir: Path, workers, scheduler,
               retry_failed: bool, max_runs: int | None, figures: bool, progress: bool,
               scheduler_timeout: float, figure_format: str = "png") -> SweepReport:
    """:func:`run_sweep` in its held output folder, the SPEC checked."""
    tasks = make_tasks(spec, fmu_dir)
    if spec.text:
        (out / "spec.toml").write_text(spec.text)
    table = ResultsTable(out / RESULTS_FILE,
                         [*ID_COLUMNS, *spec.parameter_names, *STATUS_COLUMNS])
    done = table.done(retry_failed)
    todo = [t for t in tasks if t["point_id"] not in done]
    skipped = len(tasks) - len(todo)
    if max_runs is not None:
        todo = todo[:max_runs]
    client = None  # connected before anything is shown or run: an unreachable one stops here
    if todo and isinstance(scheduler, str):
        client = connect_scheduler(scheduler, scheduler_timeout, announce=progress)
    bar = _Progress(len(todo), skipped, spec.name, progress)
    lock = threading.Lock()

    def on_row(row: dict) -> None:
        if row.get("status") not in STATUSES:
            return  # an interrupted run: not recorded, resumed later
        with lock:
            table.append(row)
            bar.update(row)

    start = time.perf_counter()
    interrupted = False
    try:
        if todo:
            if scheduler is not None:
                _run_dask(todo, on_row, client or scheduler)
            else:
                _run_local(todo, on_row, max(1, min(workers or os.cpu_count() or 1, len(todo))))
    except KeyboardInterrupt:
        interrupted = True
        raise
    finally:
        bar.close()
        if client is not None:
            client.close()
        elapsed = time.perf_counter() - start
        remaining = sum(1 for t in tasks if t["point_id"] not in table.done(retry_failed=False))
        report = SweepReport(spec, out, table.path, len(tasks), skipped, bar.ok, bar.failed,
                             interrupted or remaining > 0, wall_time_s=elapsed,
                             diverged=bar.diverged)
        if not report.interrupted:
            kept = table.finalize(tasks)
            if kept and progress:
                print(f"{spec.name}: {kept} row(s) of points not in this SPEC kept at the end of "
                      f"{table.path}", file=sys.stderr)
        _write_manifest(report, workers, scheduler, remaining)
    if figures and report.complete:
        from .figures import write_sweep_figures

        report.figures = write_sweep_figures(spec, table.path, out, fmu_dir=fmu_dir,
                                             figure_format=figure_format)
    return report


def check_against_systems(spec: SweepSpec, fmu_dir: Path) -> None:
    """Build the project's FMUs if the SPEC's built-in systems need them, then check the SPEC
    against its systems (orchestration.sweep_checks): SweepSpecError before any point runs.
    A replacement's ReplacementWarning is shown here once, not by every run."""
    if any(s in BUILTIN for s in spec.systems):
        from .api import ensure_fmus

        ensure_fmus(fmu_dir)
    from .sweep_checks import check_spec

    check_spec(spec, fmu_dir)


def _write_manifest(report: SweepReport, workers, scheduler, remaining: int) -> None:
    runner = (f"dask {scheduler}" if isinstance(scheduler, str) else
              "dask" if scheduler is not None else f"local, {workers or os.cpu_count()} workers")
    manifest = {"name": report.spec.name, "systems": report.spec.systems,
                "parameters": report.spec.parameter_names, "method": report.spec.method,
                "runs": report.total, "remaining": remaining, "skipped_at_start": report.skipped,
                "ok_this_session": report.ok, "failed_this_session": report.failed,
                "diverged_this_session": report.diverged,
                "wall_time_s": report.wall_time_s, "runner": runner,
                "table": report.table.name}
    (report.out_dir / "sweep.json").write_text(json.dumps(manifest, indent=2) + "\n")


def format_summary(report: SweepReport) -> str:
    state = "interrupted" if report.interrupted else "complete"
    return (f"{report.spec.name}: {state}: {report.total} run(s) ({len(report.spec.systems)} "
            f"system(s)); this session {report.ok} ok, {report.failed} failed, "
            f"{report.diverged} diverged, "
            f"{report.skipped} already done; {report.wall_time_s:.1f} s\n"
            f"table: {report.table}")


# ------------------------------------------------------------------------------ command line

def add_arguments(parser) -> None:
    parser.add_argument("spec", type=Path, help="the sweep's TOML SPEC (see examples/sweeps/)")
    parser.add_argument("--out", type=Path, default=None,
                        help="output folder (default results/sweeps/<spec name>); rerun into the "
                             "same folder to resume")
    parser.add_argument("--workers", type=int, default=None,
                        help="local worker processes (default: one per core)")
    parser.add_argument("--scheduler", default=None, metavar="ADDRESS",
                        help="run on an existing Dask distributed cluster (e.g. tcp://host:8786)")
    parser.add_argument("--scheduler-timeout", type=float, default=SCHEDULER_TIMEOUT,
                        metavar="SECONDS", help="how long to wait for the scheduler to answer "
                                                f"(default {SCHEDULER_TIMEOUT:g} s)")
    parser.add_argument("--fmu-dir", type=Path, default=DEFAULT_FMU_DIR,
                        help="folder of the project's FMUs (built if missing)")
    parser.add_argument("--retry-failed", action="store_true",
                        help="run failed and diverged points again")
    parser.add_argument("--metric", action="append", default=None,
                        help="metric of the figure (repeatable; default: the SPEC's)")
    parser.add_argument("--no-figures", action="store_true", help="skip the figure(s)")
    parser.add_argument("--figures-only", action="store_true",
                        help="only redraw the figure(s) from the existing table")
    parser.add_argument("--dry-run", action="store_true",
                        help="list the points and how many are already done; run nothing")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    add_wait_option(parser)
    add_figure_format_option(parser)


def _check_table_metrics(spec: SweepSpec, table: Path) -> None:
    """--figures-only: every metric to draw is a metric column of the table (SweepSpecError)."""
    from .suggest import unknown

    metrics = _metric_columns(ResultsTable(table, [], repair=False).columns)
    problems = [unknown(m, metrics, "metric") for m in spec.metrics if m not in metrics]
    if problems:
        raise SweepSpecError(f"{table}: " + "; ".join(problems))


def command(args) -> int:
    """The ``sweep`` subcommand."""
    try:
        spec = parse_spec(args.spec)
        if args.metric:
            spec.metrics = args.metric
        out = args.out or Path("results") / "sweeps" / spec.name
        if args.figures_only:
            table = out / RESULTS_FILE
            if not table.is_file():
                print(f"error: no results table {table}", file=sys.stderr)
                return 2
            _check_table_metrics(spec, table)
            from .figures import write_sweep_figures

            with hold_folder(out, task=f"figures of sweep {spec.name}", wait=args.wait_for_lock):
                written = write_sweep_figures(spec, table, out, fmu_dir=args.fmu_dir,
                                              figure_format=args.figure_format)
            for path in written:
                print(f"wrote {path}")
            return 0
        if args.dry_run:
            check_against_systems(spec, Path(args.fmu_dir).resolve())
            tasks = make_tasks(spec, args.fmu_dir)
            table = ResultsTable(out / RESULTS_FILE, list(ID_COLUMNS), repair=False)
            done = table.done(args.retry_failed)
            for t in tasks:
                mark = "done" if t["point_id"] in done else "todo"
                values = ", ".join(f"{k}={v}" for k, v in t["values"].items())
                print(f"{t['index']:5d} {t['system']:<10} {t['point_id']} {mark}  {values}")
            print(f"{len(tasks)} run(s), {sum(t['point_id'] in done for t in tasks)} done")
            return 0
        report = run_sweep(spec, out, fmu_dir=args.fmu_dir, workers=args.workers,
                           scheduler=args.scheduler, retry_failed=args.retry_failed,
                           figures=not args.no_figures, progress=not args.quiet,
                           wait_for_lock=args.wait_for_lock, figure_format=args.figure_format,
                           scheduler_timeout=args.scheduler_timeout)
    except (SweepSpecError, SweepRunnerError, OutputFolderError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 2
    except OSError as error:  # writing the table or the figures, e.g. on a full disk
        print(f"\nFAILED: writing the sweep's files failed: {error}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("\ninterrupted: the finished runs are in the table; rerun the same command to "
              "resume", file=sys.stderr)
        return 130
    print(format_summary(report))
    for path in report.figures:
        print(f"figure: {path}")
    return 0 if report.complete else 1


__all__ = ["Parameter", "SweepSpec", "SweepSpecError", "SweepReport", "parse_spec",
           "generate_points", "make_tasks", "point_id", "run_point", "run_sweep", "read_table",
           "ResultsTable"]

"""The SPEC of a sweep (the TOML format: :mod:`orchestration.sweep`), parsed into a
:class:`SweepSpec`; every key is checked as it is read (:class:`SweepSpecError`). Checks against
the systems' model descriptions: :mod:`orchestration.sweep.checks`."""

from __future__ import annotations

import dataclasses
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

from ..master import algorithms as algorithm
from ..master.options import ALIASES, RunOptions
from ..system import defaults
from .errors import SweepSpecError
from .parameters import _RANGE_KEYS, Parameter, _check_name, _parameter, _scalar

DEFAULT_METRIC = "max_abs_error_last_half_rad"
METHODS = ("grid", "random", "latin-hypercube")
#: the SPEC's keys that are run options: the RunOptions fields marked for the sweep
RUN_KEYS = tuple(f.name for f in dataclasses.fields(RunOptions) if f.metadata["sweep"])
_TOP_KEYS = {"name", "system", "systems", "method", "size", "seed", "set", "parameters",
             "figure", "sweep", "description", "replace", "map", "allow_external_fmus",
             "ssp_size_limit", *RUN_KEYS, *(old for old, new in ALIASES.items() if new in RUN_KEYS)}


@dataclass
class SweepSpec:
    """A parsed SPEC (see the module docstring)."""

    name: str
    systems: list[str]
    parameters: list[Parameter]
    method: str = "grid"
    size: int | None = None
    seed: int | None = None
    #: the runs' options (RUN_KEYS): stop_time and step None: the system's (run_times)
    options: RunOptions = field(default_factory=RunOptions)
    output_interval_given: bool = True            # False: the default, fitted to the step
    fixed: dict = field(default_factory=dict)
    replace: dict = field(default_factory=dict)   # component -> absolute FMU path
    map: dict = field(default_factory=dict)       # "component.name" -> the replacement's name
    reading: dict = field(default_factory=dict)   # allow_external_fmus, ssp_size_limit [bytes]
    metrics: list[str] = field(default_factory=lambda: [DEFAULT_METRIC])
    metrics_given: bool = True                    # False: the default, figure_metrics
    figure_x: str | None = None
    figure_y: str | None = None
    description: str = ""
    base_dir: Path = field(default_factory=Path.cwd)
    text: str = ""

    @property
    def parameter_names(self) -> list[str]:
        return [p.name for p in self.parameters]

    # the run options as the SPEC names them (read-only: they are ``options``'s)
    stop_time = property(lambda self: self.options.stop_time)
    step = property(lambda self: self.options.step)
    output_interval = property(lambda self: self.options.output_interval)
    algorithm = property(lambda self: self.options.algorithm)
    ordering = algorithm  # the SPEC key's former name
    blocks = property(lambda self: self.options.blocks)
    envelope = property(lambda self: self.options.envelope)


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



def parse_spec(source: str | Path | dict, base_dir: Path | str | None = None) -> SweepSpec:
    """A SPEC from a TOML file path, TOML text or an already-parsed dict."""
    data, text, name, base = _load(source, base_dir)
    data = _top_level(data)
    systems = _systems(data)
    method = _method(data)
    parameters, fixed = _parameters(data)
    replace, renames = _replacements(data, base)
    size, seed = _sample_size(data, method, parameters)
    metrics, figure = _figure(data, parameters)
    return SweepSpec(
        name=str(data.get("name", name)), systems=systems, parameters=parameters, method=method,
        size=size, seed=seed, options=_run_options(data),
        output_interval_given="output_interval" in data,
        fixed=fixed, replace=replace, map=renames,
        reading=_reading(data),
        metrics=metrics, metrics_given="metric" in figure, figure_x=figure.get("x"),
        figure_y=figure.get("y"), description=str(data.get("description", "")), base_dir=base.resolve(), text=text)


def _load(source: str | Path | dict, base_dir: Path | str | None) -> tuple[dict, str, str, Path]:
    """The SPEC's table, its TOML text ("" for a dict), its default name and the folder its
    paths are relative to (``base_dir``, else the SPEC file's folder, else the working one)."""
    text, name = "", "sweep"
    if isinstance(source, dict):
        return source, text, name, Path(base_dir) if base_dir is not None else Path.cwd()
    path = Path(source) if not (isinstance(source, str) and "\n" in source) else None
    if path is not None:
        text, name = _read_text(path), path.stem
        base = Path(base_dir) if base_dir is not None else path.resolve().parent
    else:
        text = str(source)
        base = Path(base_dir) if base_dir is not None else Path.cwd()
    try:
        return tomllib.loads(text), text, name, base
    except tomllib.TOMLDecodeError as error:
        raise SweepSpecError(f"SPEC {path or '(text)'}: not valid TOML: {error}") from None


def _read_text(path: Path) -> str:
    """The text of the SPEC file ``path``."""
    if not path.is_file():
        raise SweepSpecError(f"no such SPEC file: {path}")
    try:
        return path.read_text()
    except UnicodeDecodeError as error:
        raise SweepSpecError(f"SPEC {path}: not UTF-8 text (TOML): {error}") from None


def _top_level(data: dict) -> dict:
    """The SPEC's settings, a [sweep] table's merged in (the top level wins); unknown keys
    refused."""
    data = dict(data)
    if isinstance(data.get("sweep"), dict):  # the settings may also sit in a [sweep] table
        data = {**data.pop("sweep"), **data}
    unknown = set(data) - _TOP_KEYS
    if unknown:
        raise SweepSpecError(f"SPEC: unknown key(s) {sorted(unknown)} (known: {sorted(_TOP_KEYS)})")
    return data


def _systems(data: dict) -> list[str]:
    """The systems swept: 'system' or 'systems' (default: the paper's)."""
    if "system" in data and "systems" in data:
        raise SweepSpecError("SPEC: give 'system' or 'systems', not both")
    systems = data.get("systems", data.get("system", "paper"))
    systems = [systems] if isinstance(systems, str) else list(systems)
    if not systems or not all(isinstance(s, str) for s in systems):
        raise SweepSpecError("SPEC: 'systems' must be a non-empty list of names or paths")
    if len(set(systems)) != len(systems):
        raise SweepSpecError(f"SPEC: a system is listed twice in {systems}")
    return systems


def _method(data: dict) -> str:
    """The sampling method, one of :data:`METHODS` (default: grid)."""
    method = data.get("method", "grid")
    if method not in METHODS:
        raise SweepSpecError(f"SPEC: method must be one of {METHODS}, got {method!r}")
    return method


def _parameters(data: dict) -> tuple[list[Parameter], dict]:
    """The varied [parameters] and the fixed [set] values ({"component.name": value})."""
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
    return parameters, fixed


def _sample_size(data: dict, method: str,
                 parameters: list[Parameter]) -> tuple[int | None, int | None]:
    """The 'size' and 'seed' of a random or Latin-hypercube sample (a grid takes neither)."""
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
    return size, seed


def _figure(data: dict, parameters: list[Parameter]) -> tuple[list[str], dict]:
    """The metrics and the [figure] table (metric, x and y: varied parameters)."""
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
    return metrics, figure


def _run_options(data: dict) -> RunOptions:
    """The SPEC's run options (:data:`RUN_KEYS`): each key read by its reader of
    :data:`_READERS` (the SPEC's own message), any other as the TOML gives it; all checked by
    RunOptions (SweepSpecError with its message). Absent: RunOptions' default, but stop_time
    and step None (the system's: :func:`run_times`)."""
    values = {key: _READERS[key](data) if key in _READERS else data[key]
              for key in RUN_KEYS if key in _READERS or key in data}
    try:
        return RunOptions(**values)
    except ValueError as error:
        raise SweepSpecError(f"SPEC: {error}") from None


def _algorithm(data: dict) -> str:
    """The master algorithm, ``algorithm`` (or its former name ``ordering``), a name of
    ``orchestration.master.algorithms.ALGORITHMS`` (default: defaults.ALGORITHM)."""
    given = [key for key in ("algorithm", "ordering") if key in data]
    if len(given) > 1:
        raise SweepSpecError("SPEC: give 'algorithm' or its former name 'ordering', not both")
    key = given[0] if given else "algorithm"
    value = data.get(key, defaults.ALGORITHM)
    if value not in algorithm.names():
        raise SweepSpecError(f"SPEC: {key} must be {' or '.join(map(repr, algorithm.names()))}, "
                             f"got {value!r}")
    return value


def _blocks(data: dict) -> str:
    """The block set (``orchestration.system.block_sets``; default: defaults.BLOCK_SET)."""
    blocks = data.get("blocks", defaults.BLOCK_SET)
    if blocks not in defaults.BLOCK_SETS:
        raise SweepSpecError(f"SPEC: blocks must be {' or '.join(map(repr, defaults.BLOCK_SETS))}, "
                             f"got {blocks!r}")
    return blocks


def figure_metrics(spec: SweepSpec, available) -> list[str]:
    """The metrics the sweep's figures show: the SPEC's ([figure] metric, ``--metric``); by
    default the arm's DEFAULT_METRIC where the runs compute it (among ``available``), none for
    systems without the arm (their generic metrics: docs/results-and-figures.md "Metrics")."""
    if spec.metrics_given:
        return list(spec.metrics)
    return [metric for metric in spec.metrics if metric in set(available)]


def run_times(spec: SweepSpec, system: str) -> tuple[float | None, float | None]:
    """(stop time, step) [s] of the runs of ``system`` (a SPEC's entry): the SPEC's, else the
    built-in systems' defaults (10 s, 1 ms; the 10 s at a SPEC's step that does not divide it
    the whole number of steps nearest it, as ``run --step`` has it); None for a system file's:
    its own default experiment's then (``api.simulate_system``)."""
    from ..system.builtin import BUILTIN
    from ..master.timegrid import divides, nearest_whole_steps

    builtin = system in BUILTIN
    step = spec.step if spec.step is not None else defaults.STEP if builtin else None
    stop_time = spec.stop_time
    if stop_time is None and builtin:
        stop_time = defaults.STOP_TIME if divides(defaults.STOP_TIME, step) else \
            nearest_whole_steps(defaults.STOP_TIME, step)
    return stop_time, step


def output_interval_of(spec: SweepSpec, system: str) -> float | None:
    """The signal recording interval [s] of the runs of ``system``: the SPEC's; not given, the
    default 10 ms, for a built-in system at a SPEC step that does not divide it the whole
    number of steps nearest it (a system file's runs record every step then:
    ``api.output_interval_for``)."""
    from ..system.builtin import BUILTIN
    from ..master.timegrid import divides, nearest_whole_steps

    interval = spec.output_interval
    if spec.output_interval_given or system not in BUILTIN or interval is None:
        return interval
    step = run_times(spec, system)[1]
    return interval if divides(interval, step) else nearest_whole_steps(interval, step)


def fitted_to_step(spec: SweepSpec) -> list[str]:
    """What a SPEC that sets only its step had moved to whole steps (``run_times``,
    :func:`output_interval_of`), one entry per built-in system, for a note; empty if nothing."""
    from ..system.builtin import BUILTIN

    notes = []
    for system in spec.systems:
        if system not in BUILTIN:
            continue
        moved = []
        stop_time, interval = run_times(spec, system)[0], output_interval_of(spec, system)
        if spec.stop_time is None and stop_time != defaults.STOP_TIME:
            moved.append(f"stop time {stop_time:g} s (default {defaults.STOP_TIME:g} s)")
        if interval != spec.output_interval:
            moved.append(f"output interval {interval:g} s (default {spec.output_interval:g} s)")
        if moved:
            notes.append(f"system {system!r}: " + ", ".join(moved))
    return notes


def _positive(data: dict, key: str, default, allow_none: bool = False) -> float | None:
    """The time ``key`` [s], a positive number (or None where ``allow_none``)."""
    value = data.get(key, default)
    if value is None and allow_none:
        return None
    if not isinstance(value, (int, float)) or isinstance(value, bool) or not value > 0:
        raise SweepSpecError(f"SPEC: {key} must be a positive number, got {value!r}")
    return float(value)


def _reading(data: dict) -> dict:
    """How the SPEC's system files are read: allow_external_fmus = true, ssp_size_limit [MB]
    (docs/troubleshooting.md 'Security'); not part of the point id (they only refuse or allow a run)."""
    from ..files.sandbox import size_limit_bytes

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
    from ..master.envelope import Envelope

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


#: the SPEC's own readers of run options (their messages name the SPEC key)
_READERS = {
    "stop_time": lambda data: _positive(data, "stop_time", None, allow_none=True),
    "step": lambda data: _positive(data, "step", None, allow_none=True),
    "output_interval": lambda data: _positive(data, "output_interval", defaults.OUTPUT_INTERVAL,
                                              allow_none=True),
    "algorithm": _algorithm, "blocks": _blocks, "envelope": _envelope}

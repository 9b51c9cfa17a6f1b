"""A sweep SPEC checked against its systems before any point runs.

A SPEC that parses can still make every point fail (a misspelt parameter, a value the block
refuses, a step the stop time is no multiple of) or draw a figure of a metric no run has. Each
of those is found here, from the FMUs' model descriptions, the master's own step rules and the
metrics the runs compute, and all of them are reported in one
:class:`~orchestration.sweep.SweepSpecError` before anything runs:

* every ``[set]`` and ``[parameters]`` name is a component of every system, and a parameter
  (or input) its FMU declares (after ``[replace]`` and ``[map]``), with "did you mean";
* every value (each value of a list or grid, ``low`` and ``high`` of a sampled range) has the
  variable's type and lies in its declared min/max;
* the stop time is a whole number of steps and the output interval too
  (:func:`orchestration.master.simulation.step_counts`, the rules the master applies);
* every metric of ``[figure]`` / ``--metric`` is one the runs of some system compute.

The measured step stability limits (``envelope.STEP_LIMITS``) are not applied: they hold for the
paper's gains, which a sweep varies; a run beyond them that diverges gets its ``diverged`` row,
as ``timoshenko-cosim run`` runs such a step and names the limit when it diverges.
"""

from __future__ import annotations

import numpy as np

from ..api import output_interval_for
from ..master.simulation import default_step, default_stop_time, step_counts
from ..results.metrics import compute_metrics
from ..system.block_sets import with_blocks
from ..system.builtin import BUILTIN
from ..system.checks import binding_problem, check_system, load_model_descriptions
from ..system.defaults import STOP_TIME
from ..system.description import SystemDescription, SystemDescriptionError
from ..system.loading import loaded_system
from ..system.overrides import parse_map, split_assignments
from ..system.replacement import rename_parameters, replace_components
from ..system.suggest import listing, suggestion, unknown
from .errors import SweepSpecError
from .points import _system_key
from .runners import PROFILE_INTERVAL
from .spec import SweepSpec, figure_metrics, output_interval_of, run_times


def check_spec(spec: SweepSpec, fmu_dir) -> None:
    """Raise SweepSpecError listing every problem of ``spec`` with its systems (module
    docstring); the FMUs of the built-in systems must be in ``fmu_dir``. A replacement's
    ReplacementWarning is shown here, once."""
    problems: list[str] = []
    metrics: set[str] = set()
    for label in spec.systems:
        found, computed = _system_problems(spec, label, fmu_dir)
        problems += [f"system {label!r}: {problem}" for problem in found]
        metrics |= computed
    if metrics:  # else the systems could not be read: already reported
        problems += [f"[figure] metric / --metric: {unknown(m, sorted(metrics), 'metric')}"
                     for m in figure_metrics(spec, metrics) if m not in metrics]
    problems = list(dict.fromkeys(problems))
    if problems:
        raise SweepSpecError(f"SPEC {spec.name!r} cannot run (nothing was run): "
                             f"{len(problems)} problem(s):\n  - " + "\n  - ".join(problems))


def _system_problems(spec: SweepSpec, label: str, fmu_dir) -> tuple[list[str], set[str]]:
    """(problems of the SPEC with system ``label``, the metrics its runs compute)."""
    reference = label if label in BUILTIN else _system_key(label, spec.base_dir)[1]
    try:
        stop_time = run_times(spec, label)[0]
        with loaded_system(reference, fmu_dir, stop_time or STOP_TIME, **spec.reading) as loaded:
            loaded = with_blocks(loaded, spec.blocks, fmu_dir, replaced=spec.replace)
            system = replace_components(loaded, spec.replace, spec.map, _overrides(spec))
            descriptions, problems = load_model_descriptions(system)
            if problems:
                return problems, set()
            problems += check_system(system, descriptions)
            problems += _timing_problems(spec, label, system)
            problems += _value_problems(spec, system, descriptions)
            return problems, _metric_names(descriptions)
    except (SystemDescriptionError, ValueError) as error:
        return [str(error)], set()


def _overrides(spec: SweepSpec) -> dict[str, dict]:
    """The values a point sets ([set] and each parameter's first value), in the replacements'
    names, as run_point gives them to the master."""
    first = {p.name: _checked_values(spec, p)[0] for p in spec.parameters}
    return rename_parameters(split_assignments({**spec.fixed, **first}), parse_map(spec.map))


def _timing_problems(spec: SweepSpec, label: str, system: SystemDescription) -> list[str]:
    stop_time, step = run_times(spec, label)
    step = default_step(system) if step is None else step
    try:  # the arguments run_point gives the master, a system file's defaults filled in
        step_counts(system.start_time,
                    default_stop_time(system) if stop_time is None else stop_time,
                    step, output_interval_for(label, output_interval_of(spec, label), step),
                    PROFILE_INTERVAL)
    except ValueError as error:
        return [f"{error} (SPEC stop_time, step, output_interval)"]
    return []


def _checked_values(spec: SweepSpec, parameter) -> list:
    """The values of ``parameter`` the points can take, or the ends of its sampled range."""
    if parameter.values is not None:
        return list(parameter.values)
    if spec.method == "grid":
        return parameter.grid_values()
    return [parameter.from_unit(0.0), parameter.from_unit(1.0)]


def _value_problems(spec: SweepSpec, system: SystemDescription, descriptions: dict) -> list[str]:
    renames = parse_map(spec.map)
    entries = [("[set]", name, value) for name, value in spec.fixed.items()]
    entries += [("[parameters]", p.name, value) for p in spec.parameters
                for value in _checked_values(spec, p)]
    components = [c.name for c in system.components]
    tables = {name: {v.name: v for v in md.modelVariables} for name, md in descriptions.items()}
    problems = []
    for section, name, value in entries:
        component, variable = name.split(".", 1)
        if component not in descriptions:
            problems.append(f"{section} {name}: no component {component!r}; "
                            f"{suggestion(component, components)}components: "
                            f"{listing(components)}")
            continue
        variable = renames.get(component, {}).get(variable, variable)
        problem = binding_problem(component, descriptions[component], variable, value,
                                  tables[component])
        if problem is not None:
            problems.append(f"{section} {problem.removeprefix('parameter ')}")
    return problems


def _metric_names(descriptions: dict) -> set[str]:
    """The metrics a run of these blocks computes: compute_metrics (the one source) over
    signals with a column for each of their Real outputs."""
    columns = [f"{name}.{v.name}" for name, md in descriptions.items()
               for v in md.modelVariables if v.causality == "output" and v.type == "Real"]
    signals = np.zeros(2, dtype=[("time", float)] + [(c, float) for c in columns])
    signals["time"] = [0.0, 1.0]
    return set(compute_metrics(signals, wall_time=1.0))

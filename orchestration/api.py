"""The Python API: run a system from a script, as the command line does.

    from orchestration import simulate_system
    run = simulate_system("paper", stop_time=10.0, out_dir="results/paper",
                          set={"actuator.tip_force_effectiveness": 0.1})
    print(run.metrics["max_abs_error_last_half_rad"])
    theta = run.result.signals["plant.theta"]
"""

from __future__ import annotations

import contextlib
import dataclasses
from dataclasses import dataclass, field
from pathlib import Path

from .files.atomic import describe_os_error, write_atomic
from .files.lock import hold_folder
from .files.sandbox import DEFAULT_SIZE_LIMIT
from .fmi.block import LoadedBlocks
from .master.interrupts import DeferredInterrupt
from .master.options import OutputOptions, RunOptions, describe, refuse_unknown, split_options
from .master.simulation import (SimulationError, SimulationResult, default_step,
                                default_stop_time, simulate)
from .master.stepping import SteppingUnavailable
from .master.timegrid import step_count
from .results.error_estimate import (CouplingErrorEstimate, estimate_coupling_error, first_line,
                                     missing_estimate)
from .results.files import METRICS_FILE, PROFILES_FILE, SIGNALS_FILE, SYSTEM_FILE, run_folder
from .results.label import RunLabel, assignment_texts, comparison_title, run_label
from .results.metrics import format_metrics, theta_desired, write_metrics
from .system.block_sets import blocks_that_ran, with_blocks
from .system.builtin import BUILTIN, builtin_system
from .system.defaults import BLOCK_SET, FMU_DIR as DEFAULT_FMU_DIR, OUTPUT_INTERVAL, STOP_TIME
from .system.description import SystemDescription, SystemDescriptionError
# ensure_fmus, load_system, loaded_system: re-exported (api's names)
from .system.loading import ensure_fmus, load_system, loaded_system  # noqa: F401
# parse_value, split_assignments, parse_replacements, parse_map: re-exported (api's names)
from .system.overrides import (parse_map, parse_replacements, parse_value, split_assignments)  # noqa: F401
# replace_components: swap component FMUs, adapting the system to them (also for interop)
from .system.replacement import rename_parameters, replace_components
from .system.ssp import read_system, write_ssp


@dataclass
class RunReport:
    """A finished (or failed) run: the result, its metrics, the files written and what ran
    (``label``: the system and its overrides, ``orchestration.results.label``)."""

    result: SimulationResult
    metrics: dict
    files: list[Path] = field(default_factory=list)
    label: RunLabel | None = None
    #: what the metrics could not take as it is (``SimulationResult.metrics_notes``)
    notes: list[str] = field(default_factory=list)
    #: with ``error_estimate``: the run's coupling error estimate, or why it has none
    #: (``orchestration.results.error_estimate``); None without the option
    error_estimate: CouplingErrorEstimate | None = None


def simulate_system(system: str | Path | SystemDescription = "paper", *,
                    fmu_dir: Path | str = DEFAULT_FMU_DIR, set: dict | list | None = None,
                    replace: dict | list | None = None, map: dict | list | None = None,
                    allow_external_fmus: bool = False, ssp_size_limit: int = DEFAULT_SIZE_LIMIT,
                    options: RunOptions | None = None, output: OutputOptions | None = None,
                    **keywords) -> RunReport:
    """Run a system and summarise it.

    system            "paper" (default), "baseline", "free", an .ssd/.ssp path, a lone .fmu, or
                      a SystemDescription
    fmu_dir           where the built-in systems find the project's FMUs (built if missing)
    set               parameter overrides {"component.parameter": value}
    replace           component FMU replacements {"component": "path.fmu"}; connections into
                      inputs and bindings of parameters a replacement lacks are dropped (one
                      ReplacementWarning lists them), orchestration.system.replacement
    map               names of replaced components: {"controller.theta": "y_meas"} (the
                      system's connector or parameter theta is the replacement's y_meas; also
                      applies to ``set``)
    allow_external_fmus  run FMUs a system file names outside its folder / archive (absolute
                      or '..' sources; else SystemDescriptionError, ``orchestration.files.sandbox``)
    ssp_size_limit    at most this many bytes extracted from an .ssp (declared and actual)
    options           the run's :class:`~orchestration.master.options.RunOptions`
    output            what it writes, and where: :class:`~orchestration.master.options.OutputOptions`

    Or the fields of ``options`` and ``output`` as flat keywords, which build them (a field
    given both ways is a TypeError; ``ordering=`` is ``algorithm``'s former name); the fields
    are listed at the end.
    On a block failure, raises SimulationError (its ``result`` and the files keep what was
    recorded; metrics.json then describes the partial run). out_dir ends up holding this run's
    result files only (a previous run's are removed first) and the user's other files. A run
    that leaves the envelope raises the subclass SimulationDiverged.
    """
    options, output, unknown = split_options("simulate_system", keywords, options, output)
    refuse_unknown("simulate_system", unknown)
    overrides = _overrides(set, parse_map(map))  # a malformed --set before the system is read
    with prepare_system(system, fmu_dir=fmu_dir, stop_time=options.stop_time, replace=replace,
                        map=map, allow_external_fmus=allow_external_fmus,
                        ssp_size_limit=ssp_size_limit, blocks=options.blocks) as prepared:
        return prepared._run(overrides, set, options, output)


simulate_system.__doc__ = (simulate_system.__doc__ or "") + describe(RunOptions, OutputOptions)


def _overrides(set: dict | list | None, renames: dict[str, dict[str, str]]) -> dict[str, dict]:
    """``set`` as {component: {parameter: value}}, in the replacements' names (``map``)."""
    return rename_parameters(split_assignments(set), renames)


def prepare_system(system: str | Path | SystemDescription = "paper", *,
                   fmu_dir: Path | str = DEFAULT_FMU_DIR, stop_time: float | None = None,
                   replace: dict | list | None = None, map: dict | list | None = None,
                   allow_external_fmus: bool = False, ssp_size_limit: int = DEFAULT_SIZE_LIMIT,
                   blocks: str = BLOCK_SET) -> "PreparedSystem":
    """A system read and its blocks chosen once, for many runs in this process: its
    :meth:`PreparedSystem.simulate` takes the options of :func:`simulate_system` that a run can
    vary (``set``, the RunOptions but ``blocks``, the OutputOptions) and gives the same
    RunReport, while the FMUs stay loaded and the system's checks done from one run to the next
    (``orchestration.fmi.block``). Every run instantiates its blocks afresh: runs do not share state.

        with prepare_system("paper", blocks="native") as paper:
            for effectiveness in (1.0, 0.5, 0.1):
                run = paper.simulate(set={"actuator.tip_force_effectiveness": effectiveness})

    The arguments are :func:`simulate_system`'s (``stop_time``: the system's default for the
    runs that give none). Close it (or use ``with``) to unload the FMUs and remove an .ssp's
    extraction. One run at a time."""
    return PreparedSystem(system, fmu_dir=fmu_dir, stop_time=stop_time, replace=replace,
                          map=map, allow_external_fmus=allow_external_fmus,
                          ssp_size_limit=ssp_size_limit, blocks=blocks)


class PreparedSystemClosed(RuntimeError):
    """A run asked of a :class:`PreparedSystem` after its :meth:`~PreparedSystem.close`."""


class PreparedSystem:
    """What :func:`prepare_system` returns."""

    def __init__(self, system, *, fmu_dir, stop_time, replace, map, allow_external_fmus,
                 ssp_size_limit, blocks):
        self._closed = False
        self._system, self._blocks_choice = system, blocks
        self._replace, self._map, self._renames = replace, map, parse_map(map)
        self._stack = contextlib.ExitStack()
        try:
            # an .ssp's extraction lives as long as this object (removed however it ends)
            read = self._stack.enter_context(loaded_system(
                system, fmu_dir, stop_time or STOP_TIME, allow_external_fmus=allow_external_fmus,
                ssp_size_limit=ssp_size_limit))
            self._loaded = with_blocks(read, blocks, fmu_dir, replaced=parse_replacements(replace))
            self._blocks = self._stack.enter_context(LoadedBlocks())
        except BaseException:
            self._stack.close()
            raise

    def simulate(self, *, set: dict | list | None = None, options: RunOptions | None = None,
                 output: OutputOptions | None = None, **keywords) -> RunReport:
        """One run, as :func:`simulate_system` with the same options does it
        (PreparedSystemClosed after :meth:`close`; ValueError for ``blocks`` other than those
        the system was prepared with)."""
        self._check_open()
        options, output, unknown = split_options(
            "simulate", keywords, options, output, base=RunOptions(blocks=self._blocks_choice))
        refuse_unknown("simulate", unknown)
        if options.blocks != self._blocks_choice:
            raise ValueError(f"blocks = {options.blocks!r}: the system was prepared with "
                             f"blocks {self._blocks_choice!r} (prepare_system(..., "
                             f"blocks={options.blocks!r}) for those)")
        return self._run(_overrides(set, self._renames), set, options, output)

    def _run(self, overrides: dict[str, dict], set, options: RunOptions,
             output: OutputOptions) -> RunReport:
        self._check_open()
        loaded, renames = self._loaded, self._renames
        description = replace_components(loaded, self._replace, self._map, overrides)
        step = default_step(loaded) if options.step is None else options.step  # the given wins
        options = options.replaced(
            step=step, output_interval=output_interval_for(self._system, options.output_interval,
                                                           step))
        label = _label(self._system, loaded, options, set=set, replace=self._replace,
                       map=self._map, components=blocks_that_ran(description))
        out = Path(output.out_dir) if output.out_dir is not None else None
        with run_folder(out, overwrite=output.overwrite, wait=output.wait_for_lock,
                        task=f"run of {description.name}"):
            # theta_d of the metrics, under the system's names (a replacement's --map undone)
            named = _in_system_names({c.name: {**c.parameters, **overrides.get(c.name, {})}
                                      for c in description.components}, renames, loaded)
            inputs = dict(parameters=overrides, loaded=self._blocks, theta_d=theta_desired(named))
            result = _simulate_keeping_failure(description, loaded, renames, label, out,
                                               options, **inputs)
            estimate = (_error_estimate(description, options, result, inputs)
                        if options.error_estimate else None)
            return _summarise(result, loaded, renames, label, out, output.figures, description,
                              output.figure_format, estimate)

    def _check_open(self) -> None:
        if self._closed:  # its FMUs are unloaded, an .ssp's extraction removed: never reloaded
            raise PreparedSystemClosed(
                f"the prepared system is closed (system {_system_name(self._system)}): "
                "prepare_system() it again for more runs")

    def close(self) -> None:
        """Unload the FMUs and remove an .ssp's extraction; a later run raises
        PreparedSystemClosed. Closing again does nothing."""
        self._closed = True
        self._stack.close()

    def __enter__(self) -> "PreparedSystem":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def output_interval_for(system, output_interval: float | None, step: float) -> float | None:
    """The recording interval of a run: as given, but the default OUTPUT_INTERVAL (the arm's
    10 ms) for a system file whose step it is not a whole number of is every step (None):
    the default is not an option a foreign system's user must set (docs/other-fmus.md
    "Running other FMUs"). The built-in systems keep their rule (the interval must be whole steps)."""
    if output_interval != OUTPUT_INTERVAL or _system_name(system) in BUILTIN:
        return output_interval
    try:
        step_count("output_interval", output_interval, step)
    except ValueError:
        return None
    return output_interval


def _label(system: str | Path | SystemDescription, loaded: SystemDescription,
           options: RunOptions, **overrides) -> RunLabel:
    """The label of a run of ``system`` (``loaded``: as read) with these options (its step
    the one that runs) and overrides (``orchestration.results.label``)."""
    return run_label(_system_name(system), options, default_step=default_step(loaded),
                     system_stop_time=STOP_TIME if str(system) in BUILTIN else default_stop_time(loaded),
                     **overrides)


def _simulate_keeping_failure(description: SystemDescription, as_read: SystemDescription,
                              renames: dict[str, dict[str, str]], label: RunLabel,
                              out: Path | None, options: RunOptions, **inputs) -> SimulationResult:
    """``simulate`` the system into ``out``; a failed run's partial result is written there
    (without figures) before its SimulationError goes on."""
    try:
        return simulate(description, options, out_dir=out, **inputs)
    except SimulationError as error:
        if out is not None and error.result is not None and len(error.result.signals):
            named = _in_system_names(error.result.parameters, renames, as_read)
            estimate = None
            if options.error_estimate:  # metrics.json says why there is none
                estimate = missing_estimate(error.result.step, "the run did not finish: "
                                            + first_line(str(error)), error.result.arm)
            try:
                _write_outputs(error.result, out, figures=False, named=named, label=label,
                               estimate=estimate)
            except OSError:  # e.g. the disk is full: the run's own error says what failed
                pass
        raise


def _error_estimate(description: SystemDescription, options: RunOptions,
                    result: SimulationResult, inputs: dict) -> CouplingErrorEstimate:
    """The coupling error estimate of the finished run ``result`` (``options.error_estimate``,
    ``orchestration.results.error_estimate``): a companion run of ``description`` with the
    same options and ``inputs`` at half the step, recorded on the run's grid, without files;
    a companion that fails leaves the run as it is and the estimate says why it is missing."""
    step = result.step
    if result.terminated is not None:
        ended = result.terminated
        return missing_estimate(step, f"the run ended early: {ended['component']} asked to end "
                                f"the simulation at t = {ended['time']:.6g} s", result.arm)
    companion = options.replaced(
        step=step / 2, error_estimate=False, time_calls=False,
        # the run's recording grid: every step of the run where it records every step
        output_interval=step if options.output_interval is None else options.output_interval)
    try:
        companion_result = simulate(description, companion, **inputs)
    except SimulationError as error:  # the block, the time and why are its first line
        return missing_estimate(step, f"the companion run at H/2 = {step / 2:g} s did not "
                                f"finish: {first_line(str(error))}", result.arm)
    except (ValueError, SystemDescriptionError, SteppingUnavailable) as error:
        # refused before it ran (a setting at the companion's step): the run's results stand
        return missing_estimate(step, f"the companion run at H/2 = {step / 2:g} s was refused: "
                                f"{first_line(str(error))}", result.arm)
    if companion_result.terminated is not None:
        ended = companion_result.terminated
        return missing_estimate(step, f"the companion run at H/2 = {step / 2:g} s ended early: "
                                f"{ended['component']} asked to end the simulation at "
                                f"t = {ended['time']:.6g} s", result.arm)
    return estimate_coupling_error(result.signals, companion_result.signals, step,
                                   _real_columns(description, result.signals), result.units,
                                   result.arm, companion_result.wall_time)


def _real_columns(description: SystemDescription, signals) -> list[str]:
    """The columns of ``signals`` ("component.variable") that are Real outputs (FMI 3.0:
    Float32, Float64) in the model descriptions of ``description``'s components."""
    from .system.checks import load_model_descriptions

    descriptions, _ = load_model_descriptions(description)
    real = {f"{component}.{v.name}" for component, md in descriptions.items()
            for v in md.modelVariables if v.type in ("Real", "Float32", "Float64")}
    return [c for c in signals.dtype.names if c != "time" and c in real]


def _summarise(result: SimulationResult, loaded: SystemDescription,
               renames: dict[str, dict[str, str]], label: RunLabel, out: Path | None,
               figures: bool, description: SystemDescription, figure_format: str,
               estimate: CouplingErrorEstimate | None = None) -> RunReport:
    """A finished run's metrics (from its parameters under the system's names) and its files
    written into ``out`` (none without one); ``estimate``: its coupling error estimate."""
    named = _in_system_names(result.parameters, renames, loaded)
    metrics = dict(result.metrics)  # over every communication point (master.simulate)
    files = [] if out is None else _write_outputs(result, out, figures, metrics, description,
                                                  named, label, figure_format, estimate)
    return RunReport(result, metrics, files, label, list(result.metrics_notes), estimate)


def _system_name(system: str | Path | SystemDescription) -> str:
    """The system part of a run's label: a built-in name or a file as given, else its name."""
    return system.name if isinstance(system, SystemDescription) else str(system)


def _in_system_names(applied: dict[str, dict], renames: dict[str, dict[str, str]],
                     system: SystemDescription) -> dict[str, dict]:
    """The run's parameter values under the system's names, for the metrics and figures (which
    look up ``theta_d`` and ``arm_length``): a replacement's renamed parameters (``--map``)
    mapped back, over the system's own bindings, which stand for what a replacement dropped."""
    named = {}
    for component in system.components:
        back = {own: name for name, own in renames.get(component.name, {}).items()}
        values = applied.get(component.name, {})
        named[component.name] = {**component.parameters,
                                 **{back.get(name, name): v for name, v in values.items()}}
    return named


def _write_outputs(result: SimulationResult, out: Path, figures: bool, metrics=None,
                   description: SystemDescription | None = None,
                   named: dict[str, dict] | None = None,
                   label: RunLabel | None = None, figure_format: str = "png",
                   estimate: CouplingErrorEstimate | None = None) -> list[Path]:
    """Write the run's files, each whole or not at all (``orchestration.files.atomic``), metrics.json
    last: marked ``failed`` for a failed run (``metrics`` None: computed here from the partial
    result) and when writing system.ssp or a figure failed (that error then goes on).
    ``named``: the run's parameters under the system's names (default ``result.parameters``);
    ``label``: what ran (in metrics.json, the recorded system's description and the figure
    titles; default: the system's name); ``estimate``: the run's coupling error estimate
    (metrics.json's section ``coupling_error_estimate``)."""
    label = label or RunLabel(result.system)
    named = result.parameters if named is None else named
    files = [out / SIGNALS_FILE]
    if result.profiles is not None:
        files.append(out / PROFILES_FILE)
    if metrics is None:
        metrics = {**result.metrics, "failed": result.error}
    if result.metrics_notes:
        metrics = {**metrics, "notes": list(result.metrics_notes)}
    metrics = {**metrics, **result.run_notes()}  # unfed inputs, a termination request
    if estimate is not None:
        metrics = {**metrics, "coupling_error_estimate": estimate.record()}
    stopped, writing = None, SYSTEM_FILE
    try:
        with DeferredInterrupt():  # Ctrl-C: KeyboardInterrupt after these files, not in them
            if description is not None:
                files.append(write_ssp(_system_that_ran(result, description, label),
                                       out / SYSTEM_FILE, compress_fmus=False,
                                       master=label.settings))
            if figures:
                from .figures import result_figures

                writing = "the figures"
                files += result_figures(result, out, title_prefix=label.text,
                                        parameters=named, figure_format=figure_format)
    except KeyboardInterrupt as interrupt:  # raised once the files above are whole
        stopped = interrupt
    except Exception as error:  # metrics.json says the folder is incomplete, and why
        with contextlib.suppress(OSError):  # the disk may be full: the first error goes on
            write_metrics({**metrics, "failed": _writing_failed(error, writing, metrics),
                           "run": label.record()}, out / METRICS_FILE)
        raise
    files.append(write_metrics({**metrics, "run": label.record()}, out / METRICS_FILE))
    if stopped is not None:
        raise stopped
    return files


def _writing_failed(error: Exception, writing: str, metrics: dict) -> str:
    """The ``failed`` entry of a run whose file(s) ``writing`` could not be written."""
    what = (f"writing the results failed: {writing}: "
            f"{describe_os_error(error) if isinstance(error, OSError) else error}")
    return f"{metrics['failed']}; {what}" if metrics.get("failed") else what


def _system_that_ran(result: SimulationResult, description: SystemDescription,
                     label: RunLabel) -> SystemDescription:
    """The system as it ran (the values applied, up to the last recorded time): system.ssp."""
    return SystemDescription(
        name=description.name, description=label.describe(description.description),
        components=[type(c)(c.name, str(description.fmu_path(c)), result.parameters[c.name])
                    for c in description.components],
        connections=description.connections, start_time=description.start_time,
        stop_time=float(result.signals["time"][-1]), base_dir=description.base_dir,
        units=description.units,
        # the step that ran, for a system that states its own (the arm's systems do not)
        step=result.step if description.step is not None else None)


#: the sides of a comparison: label -> built-in system
COMPARED = {"proposed": "paper", "baseline": "baseline"}


def compare_systems(out_dir: Path | str | None = None, *, fmu_dir: Path | str = DEFAULT_FMU_DIR,
                    set: dict | list | None = None, set_proposed: dict | list | None = None,
                    set_baseline: dict | list | None = None, replace: list | None = None,
                    replace_proposed: dict | list | None = None,
                    replace_baseline: dict | list | None = None, map: list | None = None,
                    map_proposed: dict | list | None = None,
                    map_baseline: dict | list | None = None,
                    options: RunOptions | None = None, output: OutputOptions | None = None,
                    **keywords) -> dict[str, RunReport]:
    """The proposed (paper) and baseline loops under the same conditions; with ``out_dir``,
    each run's files in a subfolder plus comparison.<figure_format> (png, pdf, svg) and
    comparison.json; ``options`` (RunOptions: default stop time 10 s) and ``output``
    (OutputOptions but ``out_dir``) or their fields as flat keywords, as in
    :func:`simulate_system`, for both sides. ``set`` applies
    to both sides and must name parameters both have (else ValueError); ``set_proposed`` and
    ``set_baseline`` to one side, after ``set``. ``out_dir`` and the subfolders are held as in
    :func:`simulate_system` (``overwrite``, ``wait_for_lock``), and both runs judged by the
    same ``envelope`` (as there), on the same ``blocks`` ("python" or "native").

    replace  ["SIDE:COMPONENT=PATH.fmu", ...]: a side's component swapped for another FMU, as
             ``simulate_system``'s ``replace`` (an entry without ``SIDE:`` on both sides), e.g.
             ["baseline:controller=MyLaw.fmu"] compares one's own law with the paper's;
             ``replace_proposed`` / ``replace_baseline``: one side's, without the prefix
    map      ["SIDE:COMPONENT.NAME=VARIABLE", ...] and ``map_proposed`` / ``map_baseline``: the
             replacements' names, as ``simulate_system``'s ``map``
    Every side's replacements are checked before either side runs (SystemDescriptionError
    naming the side)."""
    import contextlib
    import json

    from .system.overrides import split_sides

    options, output, unknown = split_options("compare_systems", keywords, options, output,
                                             base=RunOptions(stop_time=STOP_TIME))
    refuse_unknown("compare_systems", unknown)
    if output.out_dir is not None:
        raise ValueError(f"output.out_dir = {output.out_dir!r}: compare_systems takes its "
                         "folder as out_dir (each side's files go into a subfolder)")
    stop_time, blocks = options.stop_time or STOP_TIME, options.blocks
    common = assignment_texts(set)
    _refuse_one_sided(common, fmu_dir, stop_time)
    per_side = {"proposed": assignment_texts(set_proposed),
                "baseline": assignment_texts(set_baseline)}
    replaced = _sided(split_sides(replace, COMPARED, "--replace"),
                      {"proposed": replace_proposed, "baseline": replace_baseline})
    mapped = _sided(split_sides(map, COMPARED, "--map"),
                    {"proposed": map_proposed, "baseline": map_baseline})
    for label, name in COMPARED.items():
        _check_side(label, name, fmu_dir, stop_time, blocks, replaced[label], mapped[label],
                    common + per_side[label])
    reports = {}
    with (hold_folder(out_dir, "comparison", output.wait_for_lock) if out_dir is not None
          else contextlib.nullcontext()):
        for label, name in COMPARED.items():
            sub = Path(out_dir) / label if out_dir is not None else None
            reports[label] = simulate_system(name, fmu_dir=fmu_dir, set=common + per_side[label],
                                             replace=replaced[label] or None,
                                             map=mapped[label] or None, options=options,
                                             output=dataclasses.replace(output, out_dir=sub))
        if out_dir is not None:
            from .figures import comparison_figure
            from .figures.runs import in_documented_units

            out = Path(out_dir)
            with DeferredInterrupt():  # Ctrl-C: KeyboardInterrupt after the figure
                comparison_figure({label: in_documented_units(r.result.signals, r.result.units)
                                   for label, r in reports.items()},
                                  out / f"comparison.{output.figure_format}",
                                  theta_d=theta_desired(reports["proposed"].result.parameters),
                                  title=comparison_title({k: r.label for k, r in reports.items()}))
            # each side as in its metrics.json: the metrics and what ran
            write_atomic(out / "comparison.json", json.dumps(
                {label: {**r.metrics, "run": r.label.record()} for label, r in reports.items()},
                indent=2) + "\n")
    return reports


def _sided(common: dict[str, list[str]], own: dict[str, dict | list | None]) -> dict[str, list]:
    """Each side's entries: the common ones (``split_sides``), then its own option's."""
    return {side: entries + assignment_texts(own[side]) for side, entries in common.items()}


def _check_side(label: str, name: str, fmu_dir, stop_time: float, blocks: str, replace: list,
                map: list, settings: list) -> None:
    """The ``label`` side's system adapted to its replacements as its run will adapt it, so a
    replacement that cannot run is refused before either side runs (SystemDescriptionError
    naming the side; ValueError for a malformed entry, as ``run`` gives it)."""
    import warnings

    from .system.replacement import ReplacementWarning

    if not replace and not map:
        return
    overrides = _overrides(settings, parse_map(map))
    system = with_blocks(builtin_system(name, ensure_fmus(fmu_dir), stop_time), blocks, fmu_dir,
                         replaced=parse_replacements(replace))
    with warnings.catch_warnings():  # the run itself says what it drops
        warnings.simplefilter("ignore", ReplacementWarning)
        try:
            replace_components(system, replace, map, overrides)
        except SystemDescriptionError as error:
            raise SystemDescriptionError(error.problems, what=f"compare: the {label} side "
                                         f"({name}) cannot run with the replacement(s)") from None


def _refuse_one_sided(common: list[str], fmu_dir, stop_time: float) -> None:
    """ValueError for a common ``--set`` entry that names a variable only one side of the
    comparison has (the per-side option sets it); other entries are the run's checks' business."""
    from .system.checks import load_model_descriptions

    entries = [(text, *text.partition("=")[0].split(".", 1)) for text in common
               if "." in text.partition("=")[0]]
    if not entries:
        return
    variables = {}
    for side, name in COMPARED.items():
        descriptions, _ = load_model_descriptions(builtin_system(name, ensure_fmus(fmu_dir),
                                                                 stop_time))
        variables[side] = {(component, v.name) for component, md in descriptions.items()
                           for v in md.modelVariables}
    for text, component, parameter in entries:
        having = [side for side in COMPARED if (component, parameter) in variables[side]]
        if len(having) == 1:
            lacking = next(side for side in COMPARED if side not in having)
            raise ValueError(
                f"--set {text}: only the {having[0]} side ({COMPARED[having[0]]}) has "
                f"{component}.{parameter}, the {lacking} side ({COMPARED[lacking]}) does not; "
                f"to set it on the {having[0]} side alone, use --set-{having[0]} {text} "
                f"(API: set_{having[0]}=)")


__all__ = ["OutputOptions", "PreparedSystem", "PreparedSystemClosed", "RunOptions", "RunReport", "simulate_system", "compare_systems", "ensure_fmus", "format_metrics"]

"""The co-simulation master: FMI 2.0 co-simulation FMUs coupled through fmpy's FMU2Slave API.

The master knows the blocks only through their model descriptions and the system description.
At every communication point t_k = t_0 + k*H it exchanges the connected values, records, then
calls ``fmi2DoStep`` on every block. The order of the exchange is the master algorithm's
(the option ``algorithm``: a name of the registry ``orchestration.master.algorithms.ALGORITHMS``,
where each says what it does). The default, Gauss-Seidel, exchanges in the dependency order read
from the model descriptions, so direct-feedthrough blocks (controller, actuator) see the current
values within one step, and reports an algebraic loop before anything runs; Jacobi reads every
output first, so each direct feedthrough adds one step of delay.

:func:`simulate` goes through named steps: the settings (:func:`run_settings`), the effective
system (:func:`effective_system`), its checks and schedule (:func:`checked_setup`), the
instantiation (:func:`instantiate_blocks`), the loop (:func:`executor_for`,
:func:`step_through`) and the error report (:func:`failure_report`).

Between two recording points the steps are run by an executor of ``orchestration.master.stepping``:
a compiled C loop where gcc is at hand (no Python or ctypes between the FMI calls), else the
same plan in Python; both make the same calls with the same arguments (bit-identical runs).

A block that returns an error (or a non-finite value) stops the run with a
:class:`SimulationError` naming the block, the time and the FMU's log; everything recorded up to
then is kept (and, with an output folder, already on disk). Ctrl-C does the same. A run whose
signals leave the envelope of meaningful values (``orchestration.master.envelope``: checked at the
recording points and after each stretch of steps) stops the same way with
:class:`SimulationDiverged`, naming the signal, its value, the time, the bound and the likely
cause. A block that asks to end the simulation (``fmi2DoStep`` returns fmi2Discard with
fmi2Terminated true, ``fmi3DoStep`` sets terminateSimulation: :func:`termination_request`)
ends the run normally at that time.
"""

from __future__ import annotations

import contextlib
import math
import time as wallclock
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from fmpy.fmi1 import FMICallException

from ..fmi.block import Block, LoadedBlocks
from ..results.metrics import Observation, documented_units, observed_signals, theta_desired
from ..system.arm import system_has_arm
from ..system.checks import (binding_problem, checked_model_descriptions, component_description,
                             unfed_inputs)
from ..system.defaults import PROFILE_INTERVAL, STEP, STOP_TIME
from ..system.description import SystemDescription, SystemDescriptionError
from ..system.fmi3_description import element_connections, is_fmi3
from ..system.suggest import listing, suggestion
from ..system.units import connection_maps
from . import algorithms as algorithm, kernel_recording, latency
from .envelope import Envelope, Monitor, OutsideEnvelope, likely_cause
from .error_control import Adaptive, Tolerance
from .interrupts import DeferredInterrupt, check_step_count
from .options import RunOptions, describe, refuse_unknown, split_options
from .recording import Recorder, RecordingFailure, RecordingWriteError, records_profiles
from .stepping import (VALUE_KINDS, Batch, NonFiniteOutput, Plan, RecordingCallFailure,
                       StepFailure, SteppingUnavailable, executor, value_kind)
from .timegrid import step_count

#: the status of a termination request's do-step (fmi2Discard; an FMI 3.0 block's too)
_DISCARD = 2
#: an output array with more elements than this is a spatial profile, recorded at its own interval
PROFILE_MIN_ELEMENTS = 4
#: most steps run between two looks at Ctrl-C and the progress bar
_MAX_STRETCH = 100
#: the options of a run of :func:`simulate` given as flat keywords: the RunOptions defaults,
#: but the master records every step and about every PROFILE_INTERVAL unless told otherwise
MASTER_OPTIONS = RunOptions(output_interval=None, profile_interval=None)


class SimulationError(RuntimeError):
    """A run stopped early.

    block     name of the component that failed (None for an interruption)
    time      communication point at which it failed [s]
    messages  the block's FMU log (status, category, text)
    result    the :class:`SimulationResult` recorded up to the failure
    """

    def __init__(self, message, block=None, time=None, messages=(), result=None):
        super().__init__(message)
        self.block, self.time, self.messages, self.result = block, time, list(messages), result


class SimulationInterrupted(SimulationError):
    """The run was interrupted (Ctrl-C); ``result`` holds what was recorded."""


class SimulationDiverged(SimulationError):
    """The run left the envelope of meaningful values (``orchestration.master.envelope``).

    signal  "component.variable" that left it, ``value`` its value at ``time`` [s]
    bound   the envelope.Bound it left (``bound.rule`` says why it is a bound)
    cause   the likely cause (the step against the ordering's measured stability limit)
    """

    def __init__(self, message, signal, value, bound, cause, **kwargs):
        super().__init__(message, **kwargs)
        self.signal, self.value, self.bound, self.cause = signal, value, bound, cause


#: the likely cause of a divergence in a system without the arm (the step limits are the arm's)
_GENERIC_CAUSE = ("no step limit is measured for this system (the master's are the arm's): "
                  "suspect the communication step, the parameters or a block")


def _diverged(violation: OutsideEnvelope, ordering: str, step: float, failure: str = "",
              arm: bool = True, extrapolation: int = 0,
              corrections: int = 0) -> SimulationDiverged:
    cause = likely_cause(ordering, step, extrapolation, corrections) if arm else _GENERIC_CAUSE
    block = violation.signal.split(".", 1)[0]
    return SimulationDiverged(f"diverged: {violation}\nlikely cause: {cause}{failure}",
                              violation.signal, violation.value, violation.bound, cause,
                              block=block, time=violation.time)


@dataclass
class SimulationResult:
    """What a run recorded.

    signals    structured array: ``time`` and one column ``component.variable`` per recorded output
    profiles   structured array: ``time`` and one array column ``component.base`` per profile
               (e.g. ``plant.gamma`` of shape (N+1,)), or None
    profile_positions  base -> index array of the profile elements (e.g. j of gamma[j])
    parameters component -> parameter values applied (the system's bindings and overrides)
    stepping   the executor that ran the steps: "compiled" or "python"
    call_times with ``time_calls``: (component, call, seconds) of each FMI call of the steps
               (e.g. ("plant", "fmi2GetReal[11]", 0.08)), and ("master", "recording", s)
    metrics    the metrics (docs/results-and-figures.md "Metrics", ``orchestration.results.metrics``) over every
               communication point that ran, not only the recorded rows; ``metrics_notes``
               what they could not take as it is (a unit that cannot be converted, an early stop)
    units      column -> (unit, factor, offset, problem) of the columns in a documented unit
               (``metrics.documented_units``: rad, m, N, N.m): unit = factor * value + offset
               (``problem``: why the block's unit cannot be converted to it); for the figures
    rows       signal rows recorded (all in signals.csv); ``signals`` holds every
               ``signals_every``-th of them and the last (``recording.KeptRows``), as
               ``profiles`` every ``profiles_every``-th profile row
    unfed_inputs  "component.input = start" of every input no connection feeds and the system
               gives no value: it ran at its declared start value
    terminated  None, or {"component": ..., "time": t} when a block asked to end the run
               (``termination_request``: FMI 2.0 and 3.0): the run ended
               normally at t, its rows and metrics up to there
    arm        whether the system has the arm (``orchestration.system.arm``): the arm's metrics and
               figures, else the generic ones
    no_rollback  the components that cannot get and set their state, where a run with
               corrections fell back to the prediction only (``RunOptions.rollback_fallback``)
    adaptive   with a tolerance: the error control's counts (``stepping.Adaptive.counts``):
               sub-steps taken, rejected, forced (at the finest, above the tolerance), the
               most halvings used
    """

    system: str
    step: float
    ordering: str
    signals: np.ndarray
    profiles: np.ndarray | None
    profile_positions: dict[str, np.ndarray] = field(default_factory=dict)
    parameters: dict[str, dict] = field(default_factory=dict)
    wall_time: float = 0.0
    steps: int = 0
    error: str | None = None
    stepping: str | None = None
    call_times: list = field(default_factory=list)
    metrics: dict = field(default_factory=dict)
    metrics_notes: list = field(default_factory=list)
    units: dict = field(default_factory=dict)
    rows: int = 0
    signals_every: int = 1
    profiles_every: int = 1
    unfed_inputs: list = field(default_factory=list)
    terminated: dict | None = None
    arm: bool = True
    no_rollback: list = field(default_factory=list)
    adaptive: dict | None = None

    @property
    def completed(self) -> bool:
        return self.error is None

    def run_notes(self) -> dict:
        """What metrics.json says of the run beyond its metrics (docs/other-fmus.md "Running other FMUs"):
        ``unfed_inputs`` ("component.input = start" of the inputs that ran at their start
        value), ``terminated`` ({"component", "time"}: the block that asked to end the run,
        and when), ``no_rollback`` (the blocks that kept a run with corrections to its
        prediction) and ``adaptive`` (the error control's counts), each only where there is
        one."""
        notes = {}
        if self.unfed_inputs:
            notes["unfed_inputs"] = list(self.unfed_inputs)
        if self.no_rollback:
            notes["no_rollback"] = list(self.no_rollback)
        if self.adaptive is not None:
            notes["adaptive"] = dict(self.adaptive)
        if self.terminated is not None:
            notes["terminated"] = dict(self.terminated)
        return notes


@dataclass(frozen=True)
class RunSettings:
    """A run's checked settings (:func:`run_settings`).

    start_time, stop_time, step   the time grid t_k = start_time + k * step [s]
    n_steps                       number of communication steps to stop_time
    output_every, profile_every   steps between two recorded signal rows / profiles
    ordering                      the master algorithm (``orchestration.master.algorithms``)
    initial_exchange, stepping    as given to :func:`simulate`
    extrapolation                 the input extrapolation (``RunOptions.extrapolation``)
    corrections                   the corrector passes per step (``RunOptions.corrections``)
    rollback_fallback             without corrections where a block cannot roll back
                                  (``RunOptions.rollback_fallback``)
    tolerance, max_halvings       error-controlled sub-steps (``RunOptions.tolerance``)
    """

    start_time: float
    stop_time: float
    step: float
    n_steps: int
    output_every: int
    profile_every: int
    ordering: str
    initial_exchange: str | None
    stepping: str
    extrapolation: int = 0
    corrections: int = 0
    rollback_fallback: bool = False
    tolerance: float | None = None
    max_halvings: int = 0


def default_step(system: SystemDescription) -> float:
    """The communication step [s] of a run that names none: the system's default experiment's
    (an .ssd's OSP annotation, a lone FMU's stepSize), else :data:`defaults.STEP`."""
    return STEP if system.step is None else float(system.step)


def default_stop_time(system: SystemDescription) -> float:
    """The end time [s] of a run that names none: the system's (an .ssd's or a lone FMU's
    DefaultExperiment stopTime, the built-in systems' 10 s), else :data:`defaults.STOP_TIME`
    after its start time."""
    return system.start_time + STOP_TIME if system.stop_time is None else system.stop_time


def run_settings(system: SystemDescription, options: RunOptions, initial_exchange: str | None,
                 profiles: bool = True) -> RunSettings:
    """The settings of :func:`simulate` (``options`` checked as they were made) on the
    system's time grid, the intervals as step counts; ValueError naming the first setting that
    is out of range, its value and what is allowed. ``profiles``: whether the run records
    profiles (else ``profile_interval`` is not used)."""
    if initial_exchange not in (None, "none", *algorithm.names()):
        raise ValueError(f"initial_exchange = {initial_exchange!r}; allowed: None, 'none', "
                         f"{', '.join(repr(o) for o in algorithm.names())}")
    start_time = system.start_time
    stop_time = default_stop_time(system) if options.stop_time is None else options.stop_time
    step = default_step(system) if options.step is None else options.step
    n_steps, output_every, profile_every = step_counts(start_time, stop_time, step,
                                                       options.output_interval,
                                                       options.profile_interval, profiles)
    return RunSettings(start_time, stop_time, step, n_steps, output_every, profile_every,
                       options.algorithm, initial_exchange, options.stepping,
                       options.extrapolation, options.corrections, options.rollback_fallback,
                       options.tolerance, options.max_halvings)


def step_counts(start_time: float, stop_time: float | None, step: float,
                output_interval: float | None, profile_interval: float | None,
                profiles: bool = True) -> tuple[int, int, int]:
    """The master's step rules (those of :func:`run_settings`): (communication steps of the run,
    steps between two signal recordings, between two profile recordings) for a run from
    ``start_time`` to ``stop_time`` with communication step ``step`` and the recording intervals
    [s] (None: every step, about every PROFILE_INTERVAL); ValueError naming the rule broken.
    Without ``profiles`` (a system that records none) the profile interval is not checked: the
    steps between two profile recordings are those between two signal recordings."""
    if not (isinstance(step, (int, float)) and math.isfinite(step) and step > 0):
        raise ValueError(f"step = {step!r} s is out of range: must be a finite number > 0")
    if stop_time is None or not (stop_time > start_time):
        raise ValueError(f"stop_time = {stop_time!r} s must be greater than the start time "
                         f"{start_time} s")
    check_step_count(step, stop_time - start_time)
    n_steps = step_count("stop_time - start_time", stop_time, step, start_time)
    output_every = 1 if output_interval is None else step_count("output_interval",
                                                                output_interval, step)
    if not profiles:
        return n_steps, output_every, output_every
    profile_every = (max(1, round(PROFILE_INTERVAL / step)) if profile_interval is None
                     else step_count("profile_interval", profile_interval, step))
    return n_steps, output_every, profile_every


def effective_system(system: SystemDescription, stop_time: float,
                     parameters: dict[str, dict] | None):
    """(the system that runs, component -> parameter values applied): the system's bindings
    with ``parameters`` over them, and ``stop_time``; SystemDescriptionError for an override
    of a component the system does not have."""
    applied = {c.name: dict(c.parameters) for c in system.components}
    for comp, values in (parameters or {}).items():
        if comp not in applied:
            raise SystemDescriptionError([f"--set {comp}.*: no component {comp!r} in the system; "
                                          f"{suggestion(comp, applied)}components: "
                                          f"{listing(applied)}"])
        applied[comp].update(values)
    components = [type(c)(c.name, c.source, applied[c.name]) for c in system.components]
    effective = SystemDescription(
        name=system.name, description=system.description, start_time=system.start_time,
        stop_time=stop_time, base_dir=system.base_dir,
        connections=_element_connections(system, components), units=system.units,
        components=components)
    return effective, applied


def _element_connections(system: SystemDescription, components) -> list:
    """The system's connections, a whole FMI 3.0 array's as one per element
    (``fmi3_description.element_connections``)."""
    read = {}
    for component in components:
        try:
            read[component.name] = component_description(system.fmu_path(component),
                                                          component.parameters)
        except Exception:  # no such FMU, or not readable: the checks say so
            read[component.name] = None
    if not any(map(is_fmi3, read.values())):  # only FMI 2.0: the connections as they are
        return system.connections
    return element_connections(system.connections, read.get)


@dataclass
class RunSetup:
    """What the checks of the system give the run (:func:`checked_setup`).

    descriptions  component -> fmpy model description, checked against the system
    maps          (component, input) -> (factor, offset) of its connection (``units``)
    bounds        signal -> envelope Bound
    schedule      the master algorithm's :class:`~orchestration.master.algorithms.Schedule`
    initial       the exchange at the start time (``initial_exchange``)
    unfed         the inputs that run at their start value (``checks.unfed_inputs``)
    arm           whether the system has the arm (``orchestration.system.arm``): its profiles, bounds,
                  metrics; else none of them, the generic ones
    corrections   the corrector passes that run (``RunSettings.corrections``, or 0 where a
                  block cannot roll back and the run falls back: ``no_rollback``)
    no_rollback   the components that cannot get and set their state, where the run fell back
    """

    descriptions: dict
    maps: dict
    bounds: dict
    schedule: algorithm.Schedule
    initial: list
    unfed: list = field(default_factory=list)
    arm: bool = True
    corrections: int = 0
    no_rollback: list = field(default_factory=list)


def checked_setup(effective: SystemDescription, applied: dict[str, dict],
                  settings: RunSettings, envelope) -> RunSetup:
    """The model descriptions checked against ``effective`` (SystemDescriptionError listing
    every problem), its connections' maps, the envelope's bounds and the schedules. What was
    checked for the same system before in this process is not checked again
    (:func:`_checked_structure`)."""
    descriptions, maps, schedules = _checked_structure(effective)
    fmi3 = [name for name, md in descriptions.items() if str(md.fmiVersion).startswith("3.")]
    if settings.extrapolation and fmi3:
        raise SystemDescriptionError(
            [f"component {name!r} is an FMI 3.0 FMU: its inputs are not extrapolated; run "
             f"it with extrapolation = 0 (the default)" for name in fmi3],
            what=f"extrapolation = {settings.extrapolation} in system {effective.name!r}")
    corrections, no_rollback = rollback_check(effective, descriptions, settings, fmi3)
    bounds = Envelope.from_setting(envelope).bounds(descriptions, applied)
    schedule = _schedule(schedules, settings.ordering, effective, descriptions)
    if settings.tolerance is not None and corrections:
        try:  # a pattern that matches no exchanged Real output: said before anything runs
            Tolerance.from_setting(settings.tolerance).scales(real_outputs(
                schedule, {name: {v.name: v for v in md.modelVariables}
                           for name, md in descriptions.items()}))
        except ValueError as error:
            raise SystemDescriptionError([str(error)], what=f"system {effective.name!r} "
                                                            f"cannot run") from None
    initial = schedule.exchange  # the same slots: they follow the connections
    if settings.initial_exchange == "none":
        initial = []
    elif settings.initial_exchange not in (None, settings.ordering):
        initial = _schedule(schedules, settings.initial_exchange, effective, descriptions).exchange
    return RunSetup(descriptions, maps, bounds, schedule, initial,
                    unfed_inputs(effective, descriptions), system_has_arm(descriptions),
                    corrections, no_rollback)


def real_outputs(schedule: algorithm.Schedule, variables: dict[str, dict]) -> dict[int, str]:
    """slot -> "component.variable" of every connected Real output of ``schedule`` (each read
    into its slot by the exchange), what an error control's tolerance may name
    (``variables``: component -> its variables by name)."""
    return {slot: f"{component}.{name}"
            for (component, name), slot in schedule.slots.of_output.items()
            if value_kind(variables[component][name]) == "Real"}


def rollback_check(effective: SystemDescription, descriptions: dict, settings: RunSettings,
                   fmi3: list[str]) -> tuple[int, list[str]]:
    """(the corrector passes that run, the components that cannot roll back) of a run with
    ``settings.corrections``: every block must get and set its FMU state (its model
    description's canGetAndSetFMUstate) and be an FMI 2.0 one; SystemDescriptionError naming
    each that is not, unless ``settings.rollback_fallback`` (then no corrections, and the
    components that cannot roll back for the run's notes). FMI 3.0 blocks are always refused."""
    if not settings.corrections:
        return 0, []
    what = f"corrections = {settings.corrections} in system {effective.name!r}"
    if fmi3:
        raise SystemDescriptionError(
            [f"component {name!r} is an FMI 3.0 FMU: the master rolls back FMI 2.0 blocks "
             f"only; run it with corrections = 0 (the default)" for name in fmi3], what=what)
    unable = [name for name, md in descriptions.items()
              if not getattr(md.coSimulation, "canGetAndSetFMUstate", False)]
    if unable and not settings.rollback_fallback:
        raise SystemDescriptionError(
            [f"component {name!r} cannot roll back: its model description says "
             f"canGetAndSetFMUstate=\"false\" (or nothing); run with corrections = 0, or with "
             f"--rollback-fallback to run the prediction only" for name in unable], what=what)
    return (0 if unable else settings.corrections), unable


def _schedule(schedules: dict, ordering: str, effective: SystemDescription, descriptions: dict):
    if ordering not in schedules:
        schedules[ordering] = algorithm.named(ordering).schedule(effective, descriptions)
    return schedules[ordering]


#: the systems checked in this process (:func:`_checked_structure`), the most recent last
_CHECKED: dict = {}
_CHECKED_KEPT = 32


def _checked_structure(effective: SystemDescription) -> tuple[dict, dict, dict]:
    """(the model descriptions, the connections' maps, a memo of the schedules by ordering) of
    ``effective``, checked as ``checked_model_descriptions`` does. The checks are a function of
    the system's components, FMU files and the names they bind, its connections and units
    (:func:`_structure_key`), the versions of the FMU files and the bindings' values: they are
    remembered for the first four, and a later run of the same system checks only the bindings
    it has not checked before, each exactly as the full check does
    (``checks.binding_problem``); a changed FMU file checks everything again."""
    key = _structure_key(effective)
    memo = _CHECKED.pop(key, None)
    if memo is None or not _same_descriptions(effective, memo[0]):
        descriptions = checked_model_descriptions(effective)
        memo = (descriptions, connection_maps(effective, descriptions)[0], {},
                _bindings(effective))
    else:
        descriptions, checked = memo[0], memo[3]
        new = _bindings(effective) - checked
        problems = [p for comp, name, _, value in sorted(new, key=repr)
                    if (p := binding_problem(comp, descriptions[comp], name, value)) is not None]
        if problems:
            _CHECKED[key] = memo
            raise SystemDescriptionError(problems, what=f"system {effective.name!r} cannot run")
        checked |= new
    _CHECKED[key] = memo
    while len(_CHECKED) > _CHECKED_KEPT:
        _CHECKED.pop(next(iter(_CHECKED)))
    return memo[:3]


def _structure_key(effective: SystemDescription) -> tuple:
    """What the checks see of a system apart from its bindings' values: its components, FMU
    files and the names they bind, its connections and units."""
    return (effective.name, str(effective.base_dir),
            tuple((c.name, c.source, tuple(sorted(c.parameters))) for c in effective.components),
            tuple(map(repr, effective.connections)), repr(effective.units))


def _same_descriptions(effective: SystemDescription, descriptions: dict) -> bool:
    """Whether every component's FMU file is the version ``descriptions`` were read from."""
    return all(component_description(effective.fmu_path(c), c.parameters)
               is descriptions.get(c.name) for c in effective.components)


def _bindings(effective: SystemDescription) -> set:
    """Every binding as (component, name, type of the value, value): a value is checked once
    per type (1 and 1.0 and True check differently)."""
    return {(c.name, name, type(value).__name__,
             tuple(value) if isinstance(value, list) else value)  # an FMI 3.0 array's values
            for c in effective.components for name, value in c.parameters.items()}


class _Run:
    """What a run has built so far, for its loop and its error report."""

    def __init__(self, settings: RunSettings):
        self.settings = settings
        self.blocks: dict[str, Block] = {}
        self.recorder: Recorder | None = None
        self.monitor: Monitor | None = None
        self.observation: Observation | None = None
        self.time = settings.start_time  # the last communication point reached [s]
        self.current: Block | None = None  # the block being called, for error messages
        self.loading: str | None = None  # the component whose FMU is being loaded
        self.stepping: str | None = None
        self.arm = True  # the system has the arm (RunSetup.arm)
        self.call_times: list = []
        self.terminated: dict | None = None  # the termination request that ended the run
        self.adaptive = None  # the plan's error-controlled sub-steps (stepping.Adaptive)
        self.corrections = settings.corrections  # those that run (none where it falls back)
        self.started = wallclock.perf_counter()


def profile_min_elements(arm: bool):
    """The recorder's ``min_profile``: output arrays of more elements are profiles in a system
    with the arm (``orchestration.system.arm``); in any other, every element is a signal column."""
    return PROFILE_MIN_ELEMENTS if arm else math.inf


def instantiate_blocks(run: _Run, effective: SystemDescription, descriptions: dict,
                       applied: dict[str, dict], record, out_dir, loaded: LoadedBlocks,
                       keep_in_memory: int | None = None, arm: bool = True) -> None:
    """Load every block's FMU (or take it loaded from ``loaded``), make the recorder (profiles
    only with the ``arm``), then instantiate and initialize each block with its parameter values
    at the start time."""
    for component in effective.components:
        run.loading = component.name  # extracting and loading its FMU, for error messages
        run.blocks[component.name] = loaded.block(component.name, effective.fmu_path(component),
                                                  descriptions[component.name])
    run.loading = None
    run.recorder = Recorder(run.blocks, record, profile_min_elements(arm), out_dir,
                            keep_in_memory)
    t0 = run.settings.start_time
    for name, block in run.blocks.items():
        run.current = block
        block.instantiate()
        block.initialize(t0, run.settings.stop_time, applied[name])
        _check_log(block, t0)


def plan_of(schedule: algorithm.Schedule, initial: list, blocks: dict, maps: dict,
            t0: float, step: float, observation: Observation | None = None,
            extrapolation: int = 0, corrections: int = 0,
            tolerance: float | None = None, max_halvings: int = 0) -> Plan:
    """The executor's plan of a master algorithm's ``schedule`` on ``blocks`` (component ->
    Block): its exchange and ``initial`` (the exchange at t0) as fmi2Get/Set<Kind> batches
    (an entry's variables in one call per value kind, Real first, each kind in the entry's
    order), ``maps`` ((component, input) -> (factor, offset)) on the set batches, the step
    order.

    ``extrapolation`` 1: the plan's ``extrapolate`` batches set every Real input its
    extrapolated value before the doSteps from t_k, k >= 1 (``stepping``); the exchange at
    t_k still sets the values of t_k where an output read later in it depends on them (so
    what it passes on, records and observes is the values of t_k, as without extrapolation),
    and leaves the other Real sets to the extrapolation: no input is set twice there.

    ``corrections`` K >= 1: the plan's ``correct`` batches set every connected Real input its
    mean over the step in each of the K corrector passes (``stepping``); ``tolerance``: each
    step in error-controlled sub-steps of at least H / 2^max_halvings (``stepping.Adaptive``,
    judged over the Real outputs' slots)."""
    if extrapolation and schedule.shape != "exchange-then-step":
        raise ValueError(f"extrapolation = {extrapolation}: the {schedule.shape} loop holds its "
                         f"values (only the exchange-then-step loop extrapolates)")
    if corrections and schedule.shape != "exchange-then-step":
        raise ValueError(f"corrections = {corrections}: the {schedule.shape} loop steps each "
                         f"block once (only the exchange-then-step loop corrects)")

    def batches(spec, leave=frozenset(), extrapolated=False, kinds=None, corrected=False):
        """The batches of ``spec`` without the Real sets of the (component, input)s
        ``leave``; ``kinds``: only these value kinds."""
        made = []
        for comp, kind, items in spec:
            variables = blocks[comp].variables
            for value_kind, group in _by_value_kind(items, variables,
                                                    getattr(blocks[comp], "call_type", None)):
                if kinds is not None and value_kind not in kinds:
                    continue
                if kind == "set" and value_kind == "Real":
                    group = [item for item in group if (comp, item[0]) not in leave]
                if group:
                    made.append(Batch(blocks[comp], kind, [v for v, _ in group],
                                      [s for _, s in group],
                                      [maps.get((comp, v)) for v, _ in group] if kind == "set"
                                      else None, value_kind, extrapolated, corrected))
        return made

    leave, extrapolate = frozenset(), []
    if extrapolation:
        sets = [entry for entry in schedule.exchange if entry[1] == "set"]
        read_later = algorithm.inputs_read_later(
            schedule.exchange, {name: block.md for name, block in blocks.items()})
        leave = frozenset((comp, v) for comp, _, items in sets for v, _ in items
                          if (comp, v) not in read_later)
        extrapolate = batches(sets, extrapolated=extrapolation, kinds=("Real",))
    correct = []
    if corrections:
        correct = batches([entry for entry in schedule.exchange if entry[1] == "set"],
                          kinds=("Real",), corrected=True)
    exchange = batches(schedule.exchange, leave)
    if initial is schedule.exchange:  # at t0 every input is set its value: one point only
        initial_batches = exchange if not leave else batches(initial)
    else:
        initial_batches = batches(initial)
    adaptive = None
    if tolerance is not None and corrections:
        outputs = real_outputs(schedule, {name: block.variables for name, block in blocks.items()})
        adaptive = Adaptive(Tolerance.from_setting(tolerance).scales(outputs), max_halvings)
    return Plan(exchange, initial_batches, [blocks[name] for name in schedule.step_order],
                len(schedule.slots.of_output), t0, step, schedule.shape, observation,
                extrapolate, corrections, correct, adaptive)


def _by_value_kind(items: list, variables: dict, call_type=None) -> list:
    """The (variable, slot) ``items`` of one exchange entry as [(value kind, items of it)],
    in VALUE_KINDS order (all Real: the entry as it is); ``call_type``: an FMI 3.0 block's
    (``Fmi3Block.call_type``): each kind's items split by the type of their fmi3 call, in
    first-use order (one call a batch, as an FMI 2.0 block's)."""
    kinds = [value_kind(variables[v]) for v, _ in items]
    if call_type is None and all(kind == "Real" for kind in kinds):
        return [("Real", items)]
    grouped = [(kind, [item for item, k in zip(items, kinds) if k == kind])
               for kind in VALUE_KINDS if kind in kinds]
    if call_type is None:
        return grouped
    split = []
    for kind, group in grouped:
        types = list(dict.fromkeys(call_type(v) for v, _ in group))
        split += [(kind, [item for item in group if call_type(item[0]) == t]) for t in types]
    return split


def observation_of(run: _Run, effective: SystemDescription, descriptions: dict,
                   theta_d: float) -> Observation:
    """The accumulators of the metrics over every communication point of the run: its signals
    among the recorded ones, each converted from its block's declared unit (the arm's metrics,
    else the generic ones: ``metrics.observed_signals``)."""
    settings = run.settings
    columns = run.recorder.signal_columns
    signals, generic = observed_signals(columns, theta_d, descriptions, effective.units)
    observation = Observation(signals, settings.start_time, settings.step, settings.n_steps,
                              generic)
    observation.units = documented_units(columns, descriptions, effective.units)
    return observation


def executor_for(run: _Run, setup: RunSetup, time_calls: bool):
    """The executor of the schedule on the instantiated blocks (``orchestration.master.stepping``),
    and the run's envelope monitor over its value store."""
    settings = run.settings
    plan = plan_of(setup.schedule, setup.initial, run.blocks, setup.maps, settings.start_time,
                   settings.step, run.observation, settings.extrapolation, setup.corrections,
                   settings.tolerance, settings.max_halvings)
    loop = executor(plan, settings.stepping, timed=time_calls)
    run.stepping = loop.name
    run.adaptive = plan.adaptive
    slot_of = setup.schedule.slots.of_output
    slot_names = [None] * len(slot_of)
    for (comp, var), slot in slot_of.items():
        slot_names[slot] = f"{comp}.{var}"
    run.monitor = Monitor(setup.bounds, loop.store, slot_names, run.recorder.signal_columns)
    run.current = None  # from here on, failures name their block themselves
    return loop


def step_through(run: _Run, loop, progress: bool, time_calls: bool,
                 interrupt: DeferredInterrupt) -> None:
    """The loop: record and check at each recording point, then let the executor run the
    steps to the next one (at most _MAX_STRETCH, so Ctrl-C and the progress bar are seen in
    time); ``run.time`` follows the communication points."""
    bar = _progress_bar(run.settings.n_steps, progress)
    interrupt.install(before_exit=run.recorder.close)  # a 2nd Ctrl-C: flush, exit 130
    recording = [0]  # [ns] of recording and checks, for the call times
    try:  # however the steps end (the last one, a termination request, a failure):
        if kernel_recording.applicable(run, loop, time_calls, _MAX_STRETCH):  # the same, faster
            kernel_recording.step_through_in_kernel(run, loop, bar, interrupt)
        else:
            _step_in_python(run, loop, bar, time_calls, interrupt, recording)
    finally:  # the bar closed and the calls timed up to there
        if bar is not None:
            bar.close()
        if time_calls:
            run.call_times = loop.call_times() + [("master", "recording", recording[0] * 1e-9)]


def _step_in_python(run: _Run, loop, bar, time_calls: bool, interrupt: DeferredInterrupt,
                    recording: list) -> None:
    """:func:`step_through`'s loop with the recording in Python (``recording[0]``: the ns
    spent recording and checking, added to as it goes)."""
    settings, recorder, monitor = run.settings, run.recorder, run.monitor
    t0, step, n_steps = settings.start_time, settings.step, settings.n_steps
    output_every, profile_every = settings.output_every, settings.profile_every
    # error control: each step up to 2^max_halvings sub-steps, so fewer steps between two
    # looks at Ctrl-C (a stretch of at most ~_MAX_STRETCH of the finest sub-steps, >= 1 step)
    stretch = _MAX_STRETCH if run.adaptive is None else max(
        1, _MAX_STRETCH >> run.adaptive.max_halvings)
    k = 0
    loop.exchange(0)
    while True:
        time = run.time = t0 + k * step
        started_recording = wallclock.perf_counter_ns() if time_calls else 0
        row = None
        if k % output_every == 0 or k == n_steps:
            row = recorder.record_signals(time)
        monitor.check(time, row)
        if k % profile_every == 0 or k == n_steps:
            recorder.record_profiles(time)
        if time_calls:
            recording[0] += wallclock.perf_counter_ns() - started_recording
        if k == n_steps:
            break
        if interrupt.requested:
            raise KeyboardInterrupt
        k_next = min(n_steps, k + stretch, k + output_every - k % output_every,
                     k + profile_every - k % profile_every)
        loop.advance(k, k_next)
        if bar is not None:
            bar.update(k_next - k)
        k = k_next


def termination_request(error: BaseException, run: _Run) -> dict | None:
    """{"component", "time"} when ``error`` is a block's request to end the run: its do-step
    from t_k returned discard and the block says it asked to end the simulation
    (``termination_requested``: FMI 2.0 fmi2GetBooleanStatus(fmi2Terminated), 4.2.3; FMI 3.0
    fmi3DoStep's terminateSimulation, which the FMI 3.0 block reports as a discard); the run
    then ends normally at t_k (``run.time``), with what was recorded up to there. None for
    anything else: a discard without the request (or an FMU that cannot say) stays a failure."""
    if not (isinstance(error, StepFailure) and error.status == _DISCARD
            and error.function == getattr(error.block, "do_step_name", "fmi2DoStep")):
        return None
    asked = getattr(error.block, "termination_requested", None)
    if asked is None or not asked():
        return None
    settings = run.settings
    run.time = settings.start_time + error.k * settings.step
    return {"component": error.block.name, "time": run.time}


def failure_report(error: BaseException, run: _Run, effective: SystemDescription,
                   descriptions: dict) -> SimulationError:
    """The SimulationError (or SimulationInterrupted, SimulationDiverged) for what stopped the
    run: Ctrl-C, a signal outside the envelope, a block's failing call or non-finite output
    (diverged when the run was outside its envelope already), a full disk, any other error
    of a block (named with its model identifier and FMU log)."""
    settings = run.settings
    if isinstance(error, KeyboardInterrupt):
        return SimulationInterrupted(f"interrupted at t = {run.time:.6g} s", time=run.time)
    if isinstance(error, OutsideEnvelope):
        return _diverged(error, settings.ordering, settings.step, arm=run.arm,
                         extrapolation=settings.extrapolation, corrections=run.corrections)
    if isinstance(error, RecordingCallFailure):  # reading the metrics' values
        run.time = settings.start_time + error.k * settings.step
        failure = FMICallException(function=error.function, status=error.status)
        error = RecordingFailure(error.block, failure)
    if isinstance(error, (StepFailure, NonFiniteOutput, RecordingFailure)):
        return _block_failure(error, run)
    if isinstance(error, RecordingWriteError):  # a full disk: the CSV files end with whole rows
        return SimulationError(str(error), time=run.time)
    current, time = run.current, run.time
    if current is None and run.loading is not None:  # before its FMU was loaded: no log yet
        identifier = descriptions[run.loading].coSimulation.modelIdentifier
        return SimulationError(
            f"block {run.loading!r} ({identifier}): loading its FMU "
            f"{effective.fmu_path(effective.component(run.loading))} failed: {error}",
            block=run.loading, time=time)
    if current is not None:  # instantiating or initializing it: name its file too
        return SimulationError(
            f"block {current.name!r} ({current.md.coSimulation.modelIdentifier}, FMU "
            f"{current.path}) failed at t = {time:.6g} s: {error}\n"
            f"FMU log:\n{current.log_text()}",
            block=current.name, time=time, messages=current.messages)
    # no block was being called: the master's own code
    return SimulationError(f"the master failed at t = {time:.6g} s: "
                           f"{type(error).__name__}: {error}", time=time)


def _block_failure(error, run: _Run) -> SimulationError:
    """A block's failing call, non-finite output or failed read while recording; the run's
    time moves to the failing step's."""
    block, settings = error.block, run.settings
    identifier = block.md.coSimulation.modelIdentifier
    if isinstance(error, NonFiniteOutput):
        run.time = settings.start_time + error.k * settings.step
        what = f"returned {error.name} = {error.value} at t = {run.time:.6g} s"
    elif isinstance(error, StepFailure):
        run.time = settings.start_time + error.k * settings.step
        what = (f"failed at t = {run.time:.6g} s: "
                f"{FMICallException(function=error.function, status=error.status)}")
    else:  # reading the recorded outputs at the current time
        what = f"failed at t = {run.time:.6g} s while recording: {error.cause}"
    failure = SimulationError(
        f"block {block.name!r} ({identifier}) {what}\nFMU log:\n{block.log_text()}",
        block=block.name, time=run.time, messages=block.messages)
    # a block that fails on the values of a run already out of its envelope: diverged
    violation = run.monitor.explain(
        f"{block.name}.{error.name}" if isinstance(error, NonFiniteOutput) else None,
        getattr(error, "value", None), run.time) if run.monitor is not None else None
    if violation is not None:
        return _diverged(violation, settings.ordering, settings.step, f"\nthen {failure}",
                         arm=run.arm, extrapolation=settings.extrapolation,
                         corrections=run.corrections)
    return failure


def close_run(run: _Run, failure: SimulationError | None,
              loaded: LoadedBlocks) -> SimulationError | None:
    """Close the recorder (flushing the CSV files) and free every block's instance (after a
    failure, close every block of ``loaded``: the next run loads afresh); the run's failure, or
    the last rows' write error where there is none (never over another one)."""
    if run.recorder is not None:
        unwritten = run.recorder.close()
        if unwritten is not None and failure is None:
            failure = SimulationError(str(unwritten), time=run.time)
    if failure is None:
        loaded.release_all()
    else:
        loaded.forget_all()
    return failure


def run_result(system: SystemDescription, run: _Run, applied: dict[str, dict],
               failure: SimulationError | None) -> SimulationResult:
    """What the run recorded, up to where it stopped."""
    recorder, settings = run.recorder, run.settings
    # a block that failed before the recorder existed (loading its FMU): no rows, as any
    # failure before the first recording point
    signals, profiles, positions = (recorder.arrays() if recorder is not None else
                                    (np.zeros(0, dtype=[("time", float)]), None, {}))
    wall_time = wallclock.perf_counter() - run.started
    metrics, notes = (run.observation.metrics(wall_time) if run.observation is not None
                      else ({}, []))
    units = run.observation.units if run.observation is not None else {}
    return SimulationResult(
        system=system.name, step=settings.step, ordering=settings.ordering, signals=signals,
        profiles=profiles, profile_positions=positions, parameters=applied,
        wall_time=wall_time,
        steps=round((run.time - settings.start_time) / settings.step),
        error=str(failure) if failure is not None else None, stepping=run.stepping,
        call_times=run.call_times, metrics=metrics, metrics_notes=notes, units=units,
        rows=recorder.rows if recorder is not None else 0,
        signals_every=recorder.signals_every if recorder is not None else 1,
        profiles_every=recorder.profiles_every if recorder is not None else 1,
        terminated=run.terminated, arm=run.arm,
        adaptive=run.adaptive.counts() if run.adaptive is not None else None)


def simulate(system: SystemDescription, options: RunOptions | None = None, *,
             parameters: dict[str, dict] | None = None, out_dir: Path | str | None = None,
             initial_exchange: str | None = None, loaded: LoadedBlocks | None = None,
             theta_d: float | None = None, **run_options) -> SimulationResult:
    """Run ``system`` from its start time to ``stop_time`` with communication step ``step``.

    ``options``: the run's :class:`~orchestration.master.options.RunOptions`; or its fields
    as flat keywords (``ordering=``: ``algorithm``), over :data:`MASTER_OPTIONS` (every step
    recorded by default), not both for one field (TypeError). ``blocks`` is not the master's:
    the system names the FMUs that run (``orchestration.system.block_sets``).

    The master's own arguments:

    parameters        component -> {variable: value}, applied after the system's own bindings
    out_dir           folder where signals.csv / profiles.csv are written as the run goes
    initial_exchange  the exchange at the start time only: None (default) as ``algorithm``;
                      "gauss-seidel": in dependency order, so every input starts consistent
                      (what libcosim and ecos reach by iterating their exchange while
                      initializing); "none": no exchange, every input keeps its start value for
                      the first step (fmpy.ssp). Used to compare with those masters.
    loaded            :class:`~orchestration.fmi.block.LoadedBlocks` that keep the FMUs loaded
                      for the next run of this process (None: loaded for this run only); one
                      run at a time. (The system's checks are remembered for every run of the
                      process: :func:`checked_setup`.)
    theta_d           the hub angle's set point of the metrics [rad] (``result.metrics``;
                      None: the run's ``theta_d`` parameter, else pi/3)

    What the options do here: ``profile_interval`` is used only by a system with the arm
    (``orchestration.system.arm``); ``stepping``'s executors give bit-identical results
    (``result.stepping`` says which ran); ``time_calls`` reads a clock around each call (~50 ns
    each in the compiled loop); ``keep_in_memory``: past it ``result.signals`` and
    ``.profiles`` hold every 2nd, 4th, ... row and the last (``result.signals_every``, a
    RuntimeWarning says so), the files in ``out_dir`` and the metrics every row; a run that
    leaves the ``envelope`` raises SimulationDiverged.
    """
    options, _, unknown = split_options("simulate", run_options, options, base=MASTER_OPTIONS,
                                        takes_output=False)
    refuse_unknown("simulate", unknown)
    record, progress, time_calls = options.record, options.progress, options.time_calls
    with contextlib.ExitStack() as stack:
        if loaded is None:
            loaded = stack.enter_context(LoadedBlocks())  # for this run only
        stack.enter_context(loaded.one_run())
        settings = run_settings(system, options, initial_exchange, profiles=False)
        effective, applied = effective_system(system, settings.stop_time, parameters)
        setup = checked_setup(effective, applied, settings, options.envelope)
        if setup.arm and records_profiles(setup.descriptions, record, PROFILE_MIN_ELEMENTS):
            settings = run_settings(system, options, initial_exchange)  # and its profiles
        run, failure, interrupt = _Run(settings), None, DeferredInterrupt()
        run.arm = setup.arm
        run.corrections = setup.corrections
        interrupt.install()  # from here, Ctrl-C/SIGTERM wait for a safe point (not in an FMU)
        try:
            instantiate_blocks(run, effective, setup.descriptions, applied, record, out_dir,
                               loaded, options.keep_in_memory, setup.arm)
            latency.warn_late_blocks(run.blocks, effective.connections)  # a lag: warned once
            run.observation = observation_of(
                run, effective, setup.descriptions,
                theta_desired(applied) if theta_d is None else float(theta_d))
            loop = executor_for(run, setup, time_calls)
            step_through(run, loop, progress, time_calls, interrupt)
            if interrupt.requested:  # at the very end: the run is whole, but it was stopped
                raise KeyboardInterrupt
        except (SystemDescriptionError, SteppingUnavailable):
            interrupt.restore()
            loaded.forget_all()
            raise
        except (KeyboardInterrupt, Exception) as error:  # the block, the time, what was recorded
            run.terminated = termination_request(error, run)
            if run.terminated is None:
                failure = failure_report(error, run, effective, setup.descriptions)
        finally:
            try:
                failure = close_run(run, failure, loaded)  # the last rows flushed whole
            finally:
                interrupt.restore()
        if failure is None and interrupt.requested:  # noted while the run closed: stopped too
            failure = failure_report(KeyboardInterrupt(), run, effective, setup.descriptions)
        result = run_result(system, run, applied, failure)
        result.unfed_inputs = list(setup.unfed)
        result.no_rollback = list(setup.no_rollback)
    if failure is not None:
        failure.result = result
        raise failure
    return result


simulate.__doc__ = (simulate.__doc__ or "") + describe(RunOptions)  # None under python -OO


def _check_log(block: Block, t: float) -> None:
    """An instance that logged an error during initialization cannot run: stop now."""
    errors = [m for s, _, m in block.messages if s in ("error", "fatal")]
    if errors:
        raise RuntimeError(f"initialization failed: {errors[0]}")


def _progress_bar(total: int, enabled: bool):
    if not enabled:
        return None
    from tqdm import tqdm

    return tqdm(total=total, unit="step", delay=1.0, mininterval=0.5, leave=False)

"""The co-simulation master: FMI 2.0 co-simulation FMUs coupled through fmpy's FMU2Slave API.

The master knows the blocks only through their model descriptions and the system description.
At every communication point t_k = t_0 + k*H it exchanges the connected values, records, then
calls ``fmi2DoStep`` on every block:

* ``gauss-seidel`` (default): values are exchanged in the dependency order read from the model
  descriptions (``<Outputs>`` dependencies): an output is read only after every input it depends
  on directly has been set at t_k, so direct-feedthrough blocks (controller, actuator) see the
  current values: measurements -> controller -> actuator -> plant within one step. A cycle of
  direct dependencies is an algebraic loop and is reported before anything runs.
* ``jacobi``: every connected output is read first, then every input set: each direct
  feedthrough adds one step of delay, as in masters that step all blocks in parallel.

Between two recording points the steps are run by an executor of ``orchestration.stepping``:
a compiled C loop where gcc is at hand (no Python or ctypes between the FMI calls), else the
same plan in Python; both make the same calls with the same arguments (bit-identical runs).

A block that returns an error (or a non-finite value) stops the run with a
:class:`SimulationError` naming the block, the time and the FMU's log; everything recorded up to
then is kept (and, with an output folder, already on disk). Ctrl-C does the same. A run whose
signals leave the envelope of meaningful values (``orchestration.envelope``: checked at the
recording points and after each stretch of steps) stops the same way with
:class:`SimulationDiverged`, naming the signal, its value, the time, the bound and the likely
cause.
"""

from __future__ import annotations

import math
import shutil
import time as wallclock
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                       fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)
from fmpy import calloc, free

from .cache import extracted_fmu
from .checks import checked_model_descriptions
from .python_modules import claim_python_modules
from .envelope import Envelope, Monitor, OutsideEnvelope, likely_cause
from .recording import Recorder, RecordingFailure, RecordingWriteError
from .ssp import SystemDescription, SystemDescriptionError
from .stopping import DeferredInterrupt, check_step_count
from .suggest import listing, suggestion
from .stepping import (EXECUTORS, NonFiniteOutput, Plan, RealBatch, StepFailure,
                       SteppingUnavailable, executor)
from .units import connection_maps

ORDERINGS = ("gauss-seidel", "jacobi")
_STATUS = ["ok", "warning", "discard", "error", "fatal", "pending"]
#: an output array with more elements than this is a spatial profile, recorded at its own interval
PROFILE_MIN_ELEMENTS = 4
#: most steps run between two looks at Ctrl-C and the progress bar
_MAX_STRETCH = 100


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
    """The run left the envelope of meaningful values (``orchestration.envelope``).

    signal  "component.variable" that left it, ``value`` its value at ``time`` [s]
    bound   the envelope.Bound it left (``bound.rule`` says why it is a bound)
    cause   the likely cause (the step against the ordering's measured stability limit)
    """

    def __init__(self, message, signal, value, bound, cause, **kwargs):
        super().__init__(message, **kwargs)
        self.signal, self.value, self.bound, self.cause = signal, value, bound, cause


def _diverged(violation: OutsideEnvelope, ordering: str, step: float,
              failure: str = "") -> SimulationDiverged:
    cause = likely_cause(ordering, step)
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

    @property
    def completed(self) -> bool:
        return self.error is None


class Block:
    """One instantiated FMU and its log."""

    def __init__(self, name: str, path: Path, md):
        self.name, self.path, self.md = name, path, md
        self.variables = {v.name: v for v in md.modelVariables}
        self.messages: list[tuple[str, str, str]] = []
        unzip_dir, self._cached = extracted_fmu(path)
        self.unzip_dir = str(unzip_dir)
        try:  # before anything loads: pythonfmu's FMUs share one module cache per process
            claim_python_modules(path, unzip_dir)
        except SystemDescriptionError:
            if not self._cached:
                shutil.rmtree(unzip_dir, ignore_errors=True)
            raise
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=self.unzip_dir,
                             modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
        self._callbacks = fmi2CallbackFunctions()
        self._logger = fmi2CallbackLoggerTYPE(self._log)  # referenced: the FMU calls it later
        self._callbacks.logger = self._logger
        self._callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        self._callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        self.instantiated = False

    def _log(self, env, instance, status, category, message):
        self.messages.append((_STATUS[status] if 0 <= status < len(_STATUS) else str(status),
                              (category or b"").decode("utf-8", "replace"),
                              (message or b"").decode("utf-8", "replace")))

    def instantiate(self):
        self.fmu.instantiate(callbacks=self._callbacks, loggingOn=True)
        self.instantiated = True

    def log_text(self) -> str:
        return "\n".join(f"[{s}] {m}" for s, _, m in self.messages if s != "ok") or "(no log message)"

    def set_value(self, name: str, value) -> None:
        variable = self.variables[name]
        vr = [variable.valueReference]
        if variable.type == "Real":
            self.fmu.setReal(vr, [float(value)])
        elif variable.type in ("Integer", "Enumeration"):
            self.fmu.setInteger(vr, [int(value)])
        elif variable.type == "Boolean":
            self.fmu.setBoolean(vr, [bool(value)])
        else:
            self.fmu.setString(vr, [str(value)])

    def close(self):
        if self.instantiated:
            try:
                self.fmu.terminate()
            except Exception:
                pass  # a failed instance may refuse to terminate; free it anyway
            try:
                self.fmu.freeInstance()
            except Exception:
                pass
            self.instantiated = False
        if not self._cached:
            shutil.rmtree(self.unzip_dir, ignore_errors=True)


def _dependencies(md) -> dict[str, set[str]]:
    """output name -> names of the inputs it depends on directly (all inputs when undeclared)."""
    inputs = {v.name for v in md.modelVariables if v.causality == "input"}
    result = {}
    for unknown in md.outputs:
        if unknown.dependencies is None:
            result[unknown.variable.name] = set(inputs)
        else:
            result[unknown.variable.name] = {d.name for d in unknown.dependencies if d.name in inputs}
    return result


def exchange_schedule(system: SystemDescription, descriptions: dict, ordering: str):
    """The order of the value exchange at a communication point.

    Returns (schedule, slot_of_output) where schedule is a list of (component, "get"|"set",
    [(variable, slot)]) and every connected output has one slot. Raises
    SystemDescriptionError for an algebraic loop (Gauss-Seidel only).
    """
    order = [c.name for c in system.components]
    slot_of: dict[tuple[str, str], int] = {}
    for c in system.connections:
        slot_of.setdefault((c.start_element, c.start_connector), len(slot_of))
    source_of = {(c.end_element, c.end_connector): slot_of[(c.start_element, c.start_connector)]
                 for c in system.connections}

    if ordering == "jacobi":
        schedule = []
        for name in order:
            outs = [(var, slot) for (comp, var), slot in slot_of.items() if comp == name]
            if outs:
                schedule.append((name, "get", outs))
        for name in order:
            ins = [(var, slot) for (comp, var), slot in source_of.items() if comp == name]
            if ins:
                schedule.append((name, "set", ins))
        return schedule, slot_of

    # Variable graph: output -> the inputs it feeds; input -> the connected outputs of the same
    # block that depend on it directly.
    dependencies = {name: _dependencies(md) for name, md in descriptions.items()}
    nodes = [("get", k) for k in slot_of] + [("set", k) for k in source_of]
    successors = {node: [] for node in nodes}
    for c in system.connections:
        successors[("get", (c.start_element, c.start_connector))].append(
            ("set", (c.end_element, c.end_connector)))
    for (comp, var) in source_of:
        for (out_comp, out_var) in slot_of:
            if out_comp == comp and var in dependencies[comp].get(out_var, ()):
                successors[("set", (comp, var))].append(("get", (out_comp, out_var)))

    # Kahn's algorithm; among ready nodes keep to the current block and kind to batch the calls.
    indegree = {node: 0 for node in nodes}
    for node in nodes:
        for succ in successors[node]:
            indegree[succ] += 1
    ready = [node for node in nodes if indegree[node] == 0]
    sequence = []
    rank = {name: i for i, name in enumerate(order)}
    while ready:
        last = sequence[-1] if sequence else None
        def priority(node):
            same = last is not None and node[0] == last[0] and node[1][0] == last[1][0]
            return (not same, node[0] != "get", rank[node[1][0]])
        ready.sort(key=priority)
        node = ready.pop(0)
        sequence.append(node)
        for succ in successors[node]:
            indegree[succ] -= 1
            if indegree[succ] == 0:
                ready.append(succ)
    if len(sequence) < len(nodes):
        raise SystemDescriptionError([_describe_loop(successors, set(nodes) - set(sequence))],
                                     what=f"system {system.name!r} has an algebraic loop")
    schedule = []
    for kind, (comp, var) in sequence:
        slot = slot_of[(comp, var)] if kind == "get" else source_of[(comp, var)]
        if schedule and schedule[-1][0] == comp and schedule[-1][1] == kind:
            schedule[-1][2].append((var, slot))
        else:
            schedule.append((comp, kind, [(var, slot)]))
    return schedule, slot_of


def _describe_loop(successors, remaining) -> str:
    """A readable cycle through the nodes Kahn's algorithm could not schedule: each of them has
    a predecessor among them, so walking predecessors must close a cycle."""
    predecessors = {node: [p for p in remaining if node in successors[p]] for node in remaining}
    path, seen, node = [], set(), sorted(remaining)[0]
    while node not in seen:
        seen.add(node)
        path.append(node)
        node = predecessors[node][0]
    cycle = path[path.index(node):][::-1]
    cycle.append(cycle[0])
    return "direct-feedthrough cycle: " + " -> ".join(f"{c}.{v}" for _, (c, v) in cycle)


def _interval_steps(name: str, interval: float | None, step: float, default: int) -> int:
    if interval is None:
        return default
    if not (isinstance(interval, (int, float)) and math.isfinite(interval) and interval > 0):
        raise ValueError(f"{name} = {interval!r} s must be a positive integer multiple of the "
                         f"communication step {step!r} s")
    ratio = interval / step
    k = round(ratio)
    if not (interval > 0 and k >= 1 and abs(ratio - k) <= 1e-9 * max(1.0, ratio)):
        raise ValueError(f"{name} = {interval!r} s must be a positive integer multiple of the "
                         f"communication step {step!r} s")
    return k


def step_counts(start_time: float, stop_time: float | None, step: float,
                output_interval: float | None, profile_interval: float | None
                ) -> tuple[int, int, int]:
    """The master's step rules: (communication steps of the run, steps between two signal
    recordings, between two profile recordings) for a run from ``start_time`` to ``stop_time``
    with communication step ``step`` and the recording intervals [s] (None: every step, about
    every 0.05 s); raises ValueError naming the rule a setting breaks."""
    if not (isinstance(step, (int, float)) and math.isfinite(step) and step > 0):
        raise ValueError(f"step = {step!r} s is out of range: must be a finite number > 0")
    if stop_time is None or not (stop_time > start_time):
        raise ValueError(f"stop_time = {stop_time!r} s must be greater than the start time "
                         f"{start_time} s")
    check_step_count(step, stop_time - start_time)
    ratio = (stop_time - start_time) / step
    n_steps = round(ratio)
    if abs(ratio - n_steps) > 1e-6 * max(1.0, ratio):
        raise ValueError(f"stop_time - start_time = {stop_time - start_time!r} s must be an "
                         f"integer multiple of step = {step!r} s")
    output_every = _interval_steps("output_interval", output_interval, step, 1)
    profile_every = _interval_steps("profile_interval", profile_interval, step,
                                    max(1, round(0.05 / step)))
    return n_steps, output_every, profile_every


def simulate(system: SystemDescription, stop_time: float | None = None, step: float = 1e-3,
             output_interval: float | None = None, profile_interval: float | None = None,
             ordering: str = "gauss-seidel", record: list[str] | None = None,
             parameters: dict[str, dict] | None = None, out_dir: Path | str | None = None,
             progress: bool = False, initial_exchange: str | None = None,
             stepping: str = "auto", time_calls: bool = False,
             envelope=None) -> SimulationResult:
    """Run ``system`` from its start time to ``stop_time`` with communication step ``step``.

    stop_time         end of the run [s] (default: the system's stop time)
    step              fixed communication step H [s]
    output_interval   recording interval of the signals [s], a multiple of H (default H)
    profile_interval  recording interval of the profiles [s], a multiple of H (default 0.05 s or H)
    ordering          "gauss-seidel" (default) or "jacobi"
    record            fnmatch patterns of "component.variable" outputs to record (default: all)
    parameters        component -> {variable: value}, applied after the system's own bindings
    out_dir           folder where signals.csv / profiles.csv are written as the run goes
    progress          show a progress bar (it appears only for runs longer than a second)
    initial_exchange  the exchange at the start time only: None (default) as ``ordering``;
                      "gauss-seidel": in dependency order, so every input starts consistent
                      (what libcosim and ecos reach by iterating their exchange while
                      initializing); "none": no exchange, every input keeps its start value for
                      the first step (fmpy.ssp). Used to compare with those masters.
    stepping          the executor of the steps between recording points (orchestration.stepping):
                      "compiled" (a C loop, built with gcc on first use), "python", or "auto"
                      (default: compiled where it builds, else Python); the results are
                      bit-identical, the compiled loop is faster (``result.stepping`` says which ran)
    time_calls        time every FMI call of the steps and the recording: ``result.call_times``
                      (a clock read around each call, ~50 ns each in the compiled loop)
    envelope          when the run counts as diverged (``orchestration.envelope.Envelope``):
                      None (default bounds), "off", {"plant.theta": 0.5, ...} or
                      ["plant.theta=0.5", ...]; a diverged run raises SimulationDiverged
    """
    if initial_exchange not in (None, "none", *ORDERINGS):
        raise ValueError(f"initial_exchange = {initial_exchange!r}; allowed: None, 'none', "
                         f"{', '.join(repr(o) for o in ORDERINGS)}")
    if stepping not in EXECUTORS:
        raise ValueError(f"stepping = {stepping!r}; allowed: {', '.join(EXECUTORS)}")
    if ordering not in ORDERINGS:
        raise ValueError(f"ordering = {ordering!r}; allowed: {', '.join(ORDERINGS)}")
    stop_time = system.stop_time if stop_time is None else stop_time
    n_steps, output_every, profile_every = step_counts(system.start_time, stop_time, step,
                                                       output_interval, profile_interval)

    applied = {c.name: dict(c.parameters) for c in system.components}
    for comp, values in (parameters or {}).items():
        if comp not in applied:
            raise SystemDescriptionError([f"--set {comp}.*: no component {comp!r} in the system; "
                                          f"{suggestion(comp, applied)}components: "
                                          f"{listing(applied)}"])
        applied[comp].update(values)
    effective = SystemDescription(
        name=system.name, description=system.description, start_time=system.start_time,
        stop_time=stop_time, base_dir=system.base_dir, connections=system.connections,
        units=system.units,
        components=[type(c)(c.name, c.source, applied[c.name]) for c in system.components])
    descriptions = checked_model_descriptions(effective)
    maps, _ = connection_maps(effective, descriptions)  # (input) -> (factor, offset); checked
    bounds = Envelope.from_setting(envelope).bounds(descriptions, applied)
    schedule_spec, slot_of = exchange_schedule(effective, descriptions, ordering)
    initial_spec = schedule_spec  # the exchange at t0 (same slots: they follow the connections)
    if initial_exchange == "none":
        initial_spec = []
    elif initial_exchange is not None and initial_exchange != ordering:
        initial_spec, _ = exchange_schedule(effective, descriptions, initial_exchange)

    blocks: dict[str, Block] = {}
    recorder = None
    t0 = system.start_time
    time = t0
    failure = None
    started = wallclock.perf_counter()
    current = None  # the block being called, for error messages
    loading = None  # the component whose FMU is being loaded, for error messages
    stepping_used = None
    monitor = None
    call_times = []
    interrupt = DeferredInterrupt()
    try:
        for component in effective.components:
            loading = component.name  # extracting and loading its FMU, for error messages
            blocks[component.name] = Block(component.name, effective.fmu_path(component),
                                           descriptions[component.name])
        loading = None
        recorder = Recorder(blocks, record, PROFILE_MIN_ELEMENTS, out_dir)
        for name, block in blocks.items():
            current = block
            block.instantiate()
            block.fmu.setupExperiment(startTime=t0, stopTime=stop_time)
            for variable, value in applied[name].items():
                block.set_value(variable, value)
            block.fmu.enterInitializationMode()
            block.fmu.exitInitializationMode()
            _check_log(block, t0)

        def batches(spec):
            return [RealBatch(blocks[comp], kind, [v for v, _ in items], [s for _, s in items],
                              [maps.get((comp, v)) for v, _ in items] if kind == "set" else None)
                    for comp, kind, items in spec]

        schedule = batches(schedule_spec)
        initial_schedule = schedule if initial_spec is schedule_spec else batches(initial_spec)
        loop = executor(Plan(schedule, initial_schedule, blocks.values(), len(slot_of), t0, step),
                        stepping, timed=time_calls)
        recording_ns = 0
        stepping_used = loop.name
        slot_names = [None] * len(slot_of)
        for (comp, var), slot in slot_of.items():
            slot_names[slot] = f"{comp}.{var}"
        monitor = Monitor(bounds, loop.store, slot_names, recorder.signal_columns)
        current = None  # from here on, failures name their block themselves
        bar = _progress_bar(n_steps, progress)
        interrupt.install(before_exit=recorder.close)  # a 2nd Ctrl-C: flush, exit 130
        k = 0
        loop.exchange(0)
        while True:
            time = t0 + k * step
            started_recording = wallclock.perf_counter_ns() if time_calls else 0
            row = None
            if k % output_every == 0 or k == n_steps:
                row = recorder.record_signals(time)
            monitor.check(time, row)
            if k % profile_every == 0 or k == n_steps:
                recorder.record_profiles(time)
            if time_calls:
                recording_ns += wallclock.perf_counter_ns() - started_recording
            if k == n_steps:
                break
            if interrupt.requested:
                raise KeyboardInterrupt
            # run to the next recording point (at most _MAX_STRETCH steps, so Ctrl-C and the
            # progress bar are seen in time)
            k_next = min(n_steps, k + _MAX_STRETCH, k + output_every - k % output_every,
                         k + profile_every - k % profile_every)
            loop.advance(k, k_next)
            if bar is not None:
                bar.update(k_next - k)
            k = k_next
        if bar is not None:
            bar.close()
        if time_calls:
            call_times = loop.call_times() + [("master", "recording", recording_ns * 1e-9)]
    except KeyboardInterrupt:
        failure = SimulationInterrupted(f"interrupted at t = {time:.6g} s", time=time)
    except OutsideEnvelope as violation:
        failure = _diverged(violation, ordering, step)
    except (StepFailure, NonFiniteOutput, RecordingFailure) as error:
        block = error.block
        identifier = block.md.coSimulation.modelIdentifier
        if isinstance(error, NonFiniteOutput):
            time = t0 + error.k * step
            what = f"returned {error.name} = {error.value} at t = {time:.6g} s"
        elif isinstance(error, StepFailure):
            time = t0 + error.k * step
            what = (f"failed at t = {time:.6g} s: "
                    f"{FMICallException(function=error.function, status=error.status)}")
        else:  # reading the recorded outputs at the current time
            what = f"failed at t = {time:.6g} s while recording: {error.cause}"
        failure = SimulationError(
            f"block {block.name!r} ({identifier}) {what}\nFMU log:\n{block.log_text()}",
            block=block.name, time=time, messages=block.messages)
        # a block that fails on the values of a run already out of its envelope: diverged
        violation = monitor.explain(
            f"{block.name}.{error.name}" if isinstance(error, NonFiniteOutput) else None,
            getattr(error, "value", None), time) if monitor is not None else None
        if violation is not None:
            failure = _diverged(violation, ordering, step, f"\nthen {failure}")
    except RecordingWriteError as error:  # a full disk: the CSV files end with whole rows
        failure = SimulationError(str(error), time=time)
    except Exception as error:  # an FMICallException or anything else: the block failed
        if isinstance(error, (SystemDescriptionError, SteppingUnavailable)):
            raise
        if current is None and loading is not None:  # before its FMU was loaded: no log yet
            identifier = descriptions[loading].coSimulation.modelIdentifier
            failure = SimulationError(
                f"block {loading!r} ({identifier}): loading its FMU "
                f"{effective.fmu_path(effective.component(loading))} failed: {error}",
                block=loading, time=time)
        elif current is not None:  # instantiating or initializing it: name its file too
            failure = SimulationError(
                f"block {current.name!r} ({current.md.coSimulation.modelIdentifier}, FMU "
                f"{current.path}) failed at t = {time:.6g} s: {error}\n"
                f"FMU log:\n{current.log_text()}",
                block=current.name, time=time, messages=current.messages)
        else:  # no block was being called: the master's own code
            failure = SimulationError(f"the master failed at t = {time:.6g} s: "
                                      f"{type(error).__name__}: {error}", time=time)
    finally:
        interrupt.restore()
        if recorder is not None:
            unwritten = recorder.close()  # the last rows' write error, never over another one
            if unwritten is not None and failure is None:
                failure = SimulationError(str(unwritten), time=time)
        for block in blocks.values():
            block.close()

    # a block that failed before the recorder existed (loading its FMU): no rows, as any
    # failure before the first recording point
    signals, profiles, positions = (recorder.arrays() if recorder is not None else
                                    (np.zeros(0, dtype=[("time", float)]), None, {}))
    result = SimulationResult(
        system=system.name, step=step, ordering=ordering, signals=signals, profiles=profiles,
        profile_positions=positions, parameters=applied,
        wall_time=wallclock.perf_counter() - started, steps=round((time - t0) / step),
        error=str(failure) if failure is not None else None, stepping=stepping_used,
        call_times=call_times)
    if failure is not None:
        failure.result = result
        raise failure
    return result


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

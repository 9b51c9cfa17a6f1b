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

A block that returns an error (or a non-finite value) stops the run with a
:class:`SimulationError` naming the block, the time and the FMU's log; everything recorded up to
then is kept (and, with an output folder, already on disk). Ctrl-C does the same.
"""

from __future__ import annotations

import ctypes
import math
import shutil
import signal
import time as wallclock
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from fmpy import extract
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                       fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)
from fmpy import calloc, free

from .checks import checked_model_descriptions
from .recording import Recorder
from .ssp import SystemDescription, SystemDescriptionError

ORDERINGS = ("gauss-seidel", "jacobi")
_STATUS = ["ok", "warning", "discard", "error", "fatal", "pending"]
#: an output array with more elements than this is a spatial profile, recorded at its own interval
PROFILE_MIN_ELEMENTS = 4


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


@dataclass
class SimulationResult:
    """What a run recorded.

    signals    structured array: ``time`` and one column ``component.variable`` per recorded output
    profiles   structured array: ``time`` and one array column ``component.base`` per profile
               (e.g. ``plant.gamma`` of shape (N+1,)), or None
    profile_positions  base -> index array of the profile elements (e.g. j of gamma[j])
    parameters component -> parameter values applied (the system's bindings and overrides)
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

    @property
    def completed(self) -> bool:
        return self.error is None


class Block:
    """One instantiated FMU and its log."""

    def __init__(self, name: str, path: Path, md):
        self.name, self.path, self.md = name, path, md
        self.variables = {v.name: v for v in md.modelVariables}
        self.messages: list[tuple[str, str, str]] = []
        self.unzip_dir = extract(str(path))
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
        shutil.rmtree(self.unzip_dir, ignore_errors=True)


def _raw_function(fmu: FMU2Slave, name: str):
    """The FMU's C function ``name`` called directly (fmpy's own wrapper adds call logging we do
    not use to every call of the hot loop); the status is checked by the caller.

    It is bound through ``ctypes.PyDLL``, which keeps the GIL during the call: a pythonfmu FMU
    re-acquires the GIL at once to run its Python code, and a released-then-reacquired GIL
    costs about 1 us per call (measured), 9 calls per step. A native FMU does not care.
    """
    functions = getattr(fmu, "_functions", None)
    if not functions or name not in functions:
        return getattr(fmu, name)  # fallback: fmpy's wrapper raises on error itself
    try:
        function = getattr(ctypes.PyDLL(None, handle=fmu.dll._handle), name)
    except (AttributeError, OSError):
        return functions[name]
    function.argtypes, function.restype = functions[name].argtypes, functions[name].restype
    return function


class _RealBatch:
    """One getReal or setReal call of a schedule, with preallocated ctypes arrays."""

    def __init__(self, block: Block, kind: str, names: list[str], slots: list[int]):
        self.block, self.kind, self.names, self.slots = block, kind, names, slots
        n = len(names)
        self.n = n
        self.vrs = (ctypes.c_uint * n)(*[block.variables[x].valueReference for x in names])
        self.values = (ctypes.c_double * n)()
        self.function_name = "fmi2GetReal" if kind == "get" else "fmi2SetReal"
        self.function = _raw_function(block.fmu, self.function_name)

    def get(self, store: list):
        values = self.values
        status = self.function(self.block.fmu.component, self.vrs, self.n, values)
        if status > 1:
            raise FMICallException(function=self.function_name, status=status)
        received = values[:]
        if not math.isfinite(sum(received)):  # NaN and inf propagate through the sum
            for name, value in zip(self.names, received):
                if not math.isfinite(value):
                    raise _NonFinite(self.block, name, value)
        for slot, value in zip(self.slots, received):
            store[slot] = value

    def set(self, store: list):
        values = self.values
        for i, slot in enumerate(self.slots):
            values[i] = store[slot]
        status = self.function(self.block.fmu.component, self.vrs, self.n, values)
        if status > 1:
            raise FMICallException(function=self.function_name, status=status)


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
    ratio = interval / step
    k = round(ratio)
    if not (interval > 0 and k >= 1 and abs(ratio - k) <= 1e-9 * max(1.0, ratio)):
        raise ValueError(f"{name} = {interval!r} s must be a positive integer multiple of the "
                         f"communication step {step!r} s")
    return k


def simulate(system: SystemDescription, stop_time: float | None = None, step: float = 1e-3,
             output_interval: float | None = None, profile_interval: float | None = None,
             ordering: str = "gauss-seidel", record: list[str] | None = None,
             parameters: dict[str, dict] | None = None, out_dir: Path | str | None = None,
             progress: bool = False, initial_exchange: str | None = None) -> SimulationResult:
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
    """
    if initial_exchange not in (None, "none", *ORDERINGS):
        raise ValueError(f"initial_exchange = {initial_exchange!r}; allowed: None, 'none', "
                         f"{', '.join(repr(o) for o in ORDERINGS)}")
    if ordering not in ORDERINGS:
        raise ValueError(f"ordering = {ordering!r}; allowed: {', '.join(ORDERINGS)}")
    if not (isinstance(step, (int, float)) and math.isfinite(step) and step > 0):
        raise ValueError(f"step = {step!r} s is out of range: must be a finite number > 0")
    stop_time = system.stop_time if stop_time is None else stop_time
    if stop_time is None or not (stop_time > system.start_time):
        raise ValueError(f"stop_time = {stop_time!r} s must be greater than the start time "
                         f"{system.start_time} s")
    ratio = (stop_time - system.start_time) / step
    n_steps = round(ratio)
    if abs(ratio - n_steps) > 1e-6 * max(1.0, ratio):
        raise ValueError(f"stop_time - start_time = {stop_time - system.start_time!r} s must be an "
                         f"integer multiple of step = {step!r} s")
    output_every = _interval_steps("output_interval", output_interval, step, 1)
    profile_every = _interval_steps("profile_interval", profile_interval, step,
                                    max(1, round(0.05 / step)))

    applied = {c.name: dict(c.parameters) for c in system.components}
    for comp, values in (parameters or {}).items():
        if comp not in applied:
            raise SystemDescriptionError([f"--set {comp}.*: no component {comp!r} in the system"])
        applied[comp].update(values)
    effective = SystemDescription(
        name=system.name, description=system.description, start_time=system.start_time,
        stop_time=stop_time, base_dir=system.base_dir, connections=system.connections,
        components=[type(c)(c.name, c.source, applied[c.name]) for c in system.components])
    descriptions = checked_model_descriptions(effective)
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
    interrupt = _InterruptFlag()
    try:
        for component in effective.components:
            blocks[component.name] = Block(component.name, effective.fmu_path(component),
                                           descriptions[component.name])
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
            return [_RealBatch(blocks[comp], kind, [v for v, _ in items], [s for _, s in items])
                    for comp, kind, items in spec]

        schedule = batches(schedule_spec)
        initial_schedule = schedule if initial_spec is schedule_spec else batches(initial_spec)
        store = [0.0] * len(slot_of)
        steppers = [(block, _raw_function(block.fmu, "fmi2DoStep")) for block in blocks.values()]
        bar = _progress_bar(n_steps, progress)
        interrupt.install()
        for k in range(n_steps + 1):
            time = t0 + k * step
            for batch in (initial_schedule if k == 0 else schedule):
                current = batch.block
                if batch.kind == "get":
                    batch.get(store)
                else:
                    batch.set(store)
            if k % output_every == 0 or k == n_steps:
                recorder.record_signals(time)
            if k % profile_every == 0 or k == n_steps:
                recorder.record_profiles(time)
            if k == n_steps:
                break
            # t_{k+1} - t_k is exact, so an FMU's own clock (t_k + step) lands on t_{k+1}
            # exactly: no drift of the time grid, no off-by-one-ulp event (e.g. the failure time)
            step_size = (t0 + (k + 1) * step) - time
            for block, do_step in steppers:
                current = block
                status = do_step(block.fmu.component, time, step_size, 1)
                if status > 1:
                    raise FMICallException(function="fmi2DoStep", status=status)
            if interrupt.requested:
                raise KeyboardInterrupt
            if bar is not None and k % 100 == 99:
                bar.update(100)
        if bar is not None:
            bar.close()
    except KeyboardInterrupt:
        failure = SimulationInterrupted(f"interrupted at t = {time:.6g} s", time=time)
    except _NonFinite as error:
        failure = SimulationError(
            f"block {error.block.name!r} ({error.block.md.coSimulation.modelIdentifier}) returned "
            f"{error.name} = {error.value} at t = {time:.6g} s\nFMU log:\n{error.block.log_text()}",
            block=error.block.name, time=time, messages=error.block.messages)
    except Exception as error:  # an FMICallException or anything else: the block failed
        if isinstance(error, SystemDescriptionError):
            raise
        name = current.name if current is not None else None
        log = current.log_text() if current is not None else ""
        identifier = current.md.coSimulation.modelIdentifier if current is not None else "?"
        failure = SimulationError(
            f"block {name!r} ({identifier}) failed at t = {time:.6g} s: {error}\nFMU log:\n{log}",
            block=name, time=time, messages=current.messages if current is not None else ())
    finally:
        interrupt.restore()
        if recorder is not None:
            recorder.close()
        for block in blocks.values():
            block.close()

    signals, profiles, positions = recorder.arrays() if recorder is not None else (None, None, {})
    result = SimulationResult(
        system=system.name, step=step, ordering=ordering, signals=signals, profiles=profiles,
        profile_positions=positions, parameters=applied,
        wall_time=wallclock.perf_counter() - started, steps=round((time - t0) / step),
        error=str(failure) if failure is not None else None)
    if failure is not None:
        failure.result = result
        raise failure
    return result


class _InterruptFlag:
    """Ctrl-C sets a flag that the loop checks after each step. The default handler would
    raise KeyboardInterrupt wherever the interpreter is, often inside a pythonfmu FMU's own
    Python code, which turns it into fmi2Fatal and leaves the FMU unusable."""

    def __init__(self):
        self.requested = False
        self._previous = None

    def _handler(self, signum, frame):
        self.requested = True

    def install(self):
        try:
            self._previous = signal.signal(signal.SIGINT, self._handler)
        except ValueError:  # not the main thread: Ctrl-C cannot reach this loop anyway
            self._previous = None

    def restore(self):
        if self._previous is not None:
            signal.signal(signal.SIGINT, self._previous)
            self._previous = None


class _NonFinite(Exception):
    def __init__(self, block, name, value):
        self.block, self.name, self.value = block, name, value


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

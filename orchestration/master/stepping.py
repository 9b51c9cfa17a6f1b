"""The master's fixed-step loop between two recording points, in two interchangeable executors.

The master builds one *plan* - the exchange schedule as batches of ``fmi2GetReal`` /
``fmi2SetReal`` calls on value slots (or of another value kind's ``fmi2Get/Set<Kind>``, one kind
a batch: :data:`VALUE_KINDS`; an FMI 3.0 block's ``fmi3Get/Set<Type>``, one type a batch,
``fmi3_block``), and the ``fmi2DoStep`` (``fmi3DoStep``) of every block - and asks an executor to

* ``exchange(k)``: make the exchange of the communication point t_k (the start's own schedule
  at k = 0), and
* ``advance(k_begin, k_end)``: for k in [k_begin, k_end): with input extrapolation and k >= 1
  the extrapolated sets (``Plan.extrapolate``), ``fmi2DoStep`` every block from t_k by
  h_k = (t_0 + (k+1) H) - t_k, then the exchange at t_{k+1}.

Two executors do exactly the same calls with the same arithmetic, so they give bit-identical runs:

* :class:`CompiledExecutor` runs the loop in C (``stepping.c``, compiled with gcc on first use
  and cached): no Python and no ctypes between the FMI calls. Per step that saves the ctypes
  cost of every call (~1.5 us each, 9 calls per step in the paper's loop) and the Python loop.
* :class:`PythonExecutor` runs it with ctypes calls from Python, where no compiler is at hand.

A plan of the other shape, "sequential" (``algorithm.Sequential``: per block its sets, its
doStep, its gets, one block after the other), runs in :class:`SequentialExecutor`, in Python
only.

With input extrapolation (``RunOptions.extrapolation`` = 1, ``simulation.plan_of``) the
exchange at t_k is made as without it, so every value it passes on through a direct
feedthrough, records and observes is the value of t_k; then, before the doSteps from t_k, every
Real input is set the line through its values u_(k-1) and u_k taken at the step's midpoint,
u_k + (u_k - u_(k-1)) / 2 (:data:`EXTRAPOLATION_AHEAD`; the exchange leaves out the sets that
nothing read after them depends on, so these are set once). A block holds its input constant
over the step, and the midpoint value of a linear input is its mean over the step: the input's
integral over the step is right to O(H^2) instead of O(H) (u_k is right only at the step's
start), and the coupling becomes second order in H. At t_0 there is one point only: the first
step holds; the slots' values after the exchange at t_0 are the first u_(k-1). Integer, Boolean
and String values are held (a line through them means nothing). Both executors do it with the
same operations, as every other set.

A call that returns a status worse than ``fmi2Warning`` raises :class:`StepFailure`, a non-finite
output :class:`NonFiniteOutput`; both say which block, which call and which step.
"""

from __future__ import annotations

import ctypes
import hashlib
import math
import os
import shutil
import subprocess
import sys
import tempfile
import warnings
import weakref
from dataclasses import dataclass
from time import perf_counter_ns as wallclock_ns
from pathlib import Path

import numpy as np

from ..fmi import manifest
from ..fmi.cache import cache_dir
from ..system.defaults import STEPPINGS
from .algorithms import output_dependencies
from .error_control import GROW_BELOW, Adaptive

SOURCE = Path(__file__).with_name("stepping.c")
# no -Werror: a newer gcc's new warning must not turn the fallback on for everyone
CFLAGS = ["-O2", "-std=c99", "-fPIC", "-shared", "-Wall", "-Wextra", "-ffp-contract=off"]

_GET_REAL, _SET_REAL, _GET_TYPED, _SET_TYPED, _GET_FMI3, _SET_FMI3 = 0, 1, 2, 3, 4, 5
_SET_EXTRAPOLATED = 6  # a Real set of extrapolated values (stepping.c COSIM_SET_EXTRAPOLATED)
_SET_CORRECTED = 7  # a Real set of the values' means over the step (stepping.c COSIM_SET_CORRECTED)
#: where the corrector's held input lies between its values at the step's start and end: the
#: middle, the trapezoid rule's mean of a linear input over the step (the module docstring)
CORRECTION_WEIGHT = 0.5
#: the FMU-state functions of a rollback, in the order of the call times (``_call_times``)
STATE_FUNCTIONS = ("fmi2GetFMUstate", "fmi2SetFMUstate", "fmi2FreeFMUstate")
#: where in the step [t_k, t_k + H] the extrapolated input is taken, as a fraction of H past
#: t_k: the midpoint, where a linear input equals its mean over the step (the module docstring)
EXTRAPOLATION_AHEAD = 0.5
#: input extrapolation 2: the mean over [t_k, t_k + H] of the parabola through u_(k-2),
#: u_(k-1), u_k is (w0 u_k + w1 u_(k-1) + w2 u_(k-2)) / w3 (the integral of its Lagrange
#: basis over the step: the Adams-Bashforth 3 weights); at k = 1 it takes the line's midpoint
EXTRAPOLATION_MEAN_2 = (23.0, -16.0, 5.0, 12.0)
#: an FMI 3.0 call's type as the kernel names it (stepping.c COSIM_FMI3_*)
FMI3_TYPE_CODES = {name: code for code, name in enumerate(
    ("Float64", "Float32", "Int8", "UInt8", "Int16", "UInt16", "Int32", "UInt32", "Int64",
     "UInt64", "Boolean", "String"))}
#: an FMI 3.0 do-step's outcome in the kernel (stepping.c COSIM_STEP_*)
_STEP_TERMINATE = 1
_PHASE_EXCHANGE, _PHASE_DO_STEP, _PHASE_RECORD, _PHASE_OBSERVE, _PHASE_EXTRAPOLATE = 1, 2, 3, 4, 5
_PHASE_STATE, _PHASE_CORRECT = 6, 7  # a rollback's FMU-state call; a corrected set


class SteppingUnavailable(RuntimeError):
    """The compiled executor cannot be used here (no compiler, no FMI headers, no raw C
    functions on a block); the message says why."""


class StepFailure(Exception):
    """An FMI call of the loop returned ``status`` (2 discard, 3 error, 4 fatal) at step k."""

    def __init__(self, block, function: str, status: int, k: int):
        super().__init__(f"{function} returned status {status}")
        self.block, self.function, self.status, self.k = block, function, status, k


class RecordingCallFailure(Exception):
    """The fmi2GetReal of ``block`` that records its outputs (or reads them for the metrics)
    returned ``status`` at step k."""

    def __init__(self, block, status: int, k: int, function: str = "fmi2GetReal"):
        super().__init__(f"{function} returned status {status}")
        self.block, self.status, self.k, self.function = block, status, k, function


class NonFiniteOutput(Exception):
    """``block`` returned the non-finite ``value`` for output ``name`` at step k."""

    def __init__(self, block, name: str, value: float, k: int):
        super().__init__(f"{name} = {value}")
        self.block, self.name, self.value, self.k = block, name, value, k


# ---------------------------------------------------------------------------------- the plan
def raw_function(fmu, name: str):
    """The FMU's C function ``name``, called directly (fmpy's own wrapper adds call logging we do
    not use to every call of the hot loop); the status is checked by the caller.

    It is bound through ``ctypes.PyDLL``, which keeps the GIL during the call: a pythonfmu FMU
    re-acquires the GIL at once to run its Python code, and a released-then-reacquired GIL
    costs about 1 us per call (measured), 9 calls per step. A native FMU does not care.
    Returns None when the FMU object exposes no C functions (then use its own methods).
    """
    functions = getattr(fmu, "_functions", None)
    if not functions or name not in functions:
        return None
    raw = fmu.__dict__.setdefault("_raw_functions", {})  # made once per loaded FMU
    if name not in raw:
        try:
            function = getattr(ctypes.PyDLL(None, handle=fmu.dll._handle), name)
        except (AttributeError, OSError):
            function = functions[name]
        else:
            function.argtypes, function.restype = functions[name].argtypes, functions[name].restype
        raw[name] = function
    return raw[name]


@dataclass(frozen=True)
class ValueKind:
    """What one kind of value is to the exchange: the FMI functions that get and set it, the C
    type of their value arrays, and its code in the kernel (``stepping.c`` COSIM_KIND_*).

    Numbers (every kind but String) live in the float64 value store: an FMI 2.0 Integer
    (int32) and a Boolean (0 or 1) are exact there. Strings live in a store of their own,
    copied out of the FMU (its pointer is valid only until its next call). An FMI 3.0 kind is
    one more entry here (its functions, its C type) and one more case in the kernel.
    """

    name: str
    code: int
    get: str
    set: str
    c_type: type

    @property
    def numeric(self) -> bool:
        return self.c_type is not ctypes.c_char_p


#: the FMI 2.0 value kinds by the master's name (an Enumeration is exchanged as an Integer)
VALUE_KINDS = {kind.name: kind for kind in (
    ValueKind("Real", 0, "fmi2GetReal", "fmi2SetReal", ctypes.c_double),
    ValueKind("Integer", 1, "fmi2GetInteger", "fmi2SetInteger", ctypes.c_int),
    ValueKind("Boolean", 2, "fmi2GetBoolean", "fmi2SetBoolean", ctypes.c_int),
    ValueKind("String", 3, "fmi2GetString", "fmi2SetString", ctypes.c_char_p))}


def value_kind(variable) -> str:
    """The value kind (:data:`VALUE_KINDS`) of a model description's variable."""
    return "Integer" if variable.type == "Enumeration" else variable.type


class Batch:
    """One fmi2Get<Kind> or fmi2Set<Kind> call of the exchange schedule on a block: every
    variable of a batch has its one value kind.

    block       the master's block (``name``, ``variables`` by name, ``fmu`` an fmpy FMU2Slave)
    kind        "get" (outputs into the value slots) or "set" (slots into inputs)
    names       the block's variables, in call order
    slots       the value slot of each variable
    maps        "set" only: per variable None, or the (factor, offset) of its connection: the
                input gets factor * slot + offset (a transformation or unit conversion, see
                ``units.py``; Real values only)
    value_kind  the name of its :class:`ValueKind` (default "Real")
    extrapolated  "set" of Real values only, the extrapolation's order: 1, at k >= 1 it sets
                each value extrapolated to the step's midpoint from the slot's value at the
                previous point, ``last``, which it then updates (``start_extrapolation`` fills
                it after the exchange at t_0); 2, at k >= 2 the parabola's mean over the step
                (:data:`EXTRAPOLATION_MEAN_2`, ``last`` holding the two previous points, the
                newer first), at k = 1 the line's midpoint

    ``transformed`` lists (index, factor, offset) of the mapped variables, None when there is
    none: an unmapped value is copied without arithmetic, so a batch without maps does exactly
    what it did before maps existed.
    """

    def __init__(self, block, kind: str, names: list[str], slots: list[int], maps=None,
                 value_kind: str = "Real", extrapolated: int = 0, corrected: bool = False):
        self.block, self.kind, self.names, self.slots = block, kind, list(names), list(slots)
        n = len(names)
        self.n = n
        self.value_kind = VALUE_KINDS[value_kind]
        self.vrs = (ctypes.c_uint * n)(*[block.variables[x].valueReference for x in names])
        self.values = (self.value_kind.c_type * n)()
        self.function_name = self.value_kind.get if kind == "get" else self.value_kind.set
        self.function = raw_function(block.fmu, self.function_name)
        access = getattr(block, "batch_access", None)  # an FMI 3.0 block: its typed calls
        if access is not None:  # on float64 values for the numbers (``fmi3_block``)
            self.function_name, self.function = access(kind, self.names)
            if self.value_kind.numeric:
                self.values = (ctypes.c_double * n)()
        if maps is not None and kind != "set":
            raise ValueError("only a set batch maps its values")
        self.transformed = [(i, float(m[0]), float(m[1])) for i, m in enumerate(maps or ())
                            if m is not None] or None
        if self.transformed is not None and value_kind != "Real":
            raise ValueError(f"only Real values are mapped, not {value_kind}")
        if extrapolated and (kind != "set" or value_kind != "Real" or access is not None):
            raise ValueError(f"only an FMI 2.0 set of Real values is extrapolated, not a "
                             f"{kind} of {value_kind} values of block {block.name!r}")
        if corrected and (extrapolated or kind != "set" or value_kind != "Real"
                          or access is not None):
            raise ValueError(f"only an FMI 2.0 set of Real values is corrected, not a "
                             f"{kind} of {value_kind} values of block {block.name!r}")
        # the slots' values at the previous point(s) (shared with the kernel's struct)
        self.order = int(extrapolated)
        if self.order not in (0, 1, 2):
            raise ValueError(f"extrapolated = {extrapolated!r}: an order 0, 1 or 2")
        self.last = (ctypes.c_double * (n * self.order))() if self.order else None
        self.corrected = corrected

    def start_extrapolation(self, store) -> None:
        """The slots' values in ``store`` after the exchange at t_0 as the previous point's."""
        for i, slot in enumerate(self.slots):
            for j in range(self.order):
                self.last[j * self.n + i] = store[slot]

    def call(self, store, k: int, strings=None, start=None) -> None:
        """The call at step k on ``store`` (indexable by slot; ``strings``: the String
        values by slot, for a String batch; ``start``: a corrected set's slot values at the
        step's start, the store's then being those at its end)."""
        if self.value_kind.code:
            return self._call_typed(store, k, strings)
        values, component = self.values, self.block.fmu.component
        if self.kind == "get":
            status = self.function(component, self.vrs, self.n, values)
            if status > 1:
                raise StepFailure(self.block, self.function_name, status, k)
            received = values[:]
            if not math.isfinite(sum(received)):  # NaN and inf propagate through the sum
                for name, value in zip(self.names, received):
                    if not math.isfinite(value):
                        raise NonFiniteOutput(self.block, name, value, k)
            for slot, value in zip(self.slots, received):
                store[slot] = value
        else:
            last = self.last
            if self.corrected:  # the mean over the step, as stepping.c: no FMA
                for i, slot in enumerate(self.slots):
                    values[i] = CORRECTION_WEIGHT * (start[slot] + store[slot])
            elif last is not None and self.order == 2 and k > 1:  # as stepping.c: no FMA
                w0, w1, w2, w3 = EXTRAPOLATION_MEAN_2
                n = self.n
                for i, slot in enumerate(self.slots):
                    value = store[slot]
                    values[i] = (w0 * value + w1 * last[i] + w2 * last[n + i]) / w3
                    last[n + i] = last[i]
                    last[i] = value
            elif last is not None and k > 0:  # (t_0: one point only) as stepping.c: no FMA
                n, older = self.n, self.order == 2
                for i, slot in enumerate(self.slots):
                    value = store[slot]
                    values[i] = value + EXTRAPOLATION_AHEAD * (value - last[i])
                    if older:
                        last[n + i] = last[i]
                    last[i] = value
            else:
                for i, slot in enumerate(self.slots):
                    values[i] = store[slot]
            if self.transformed is not None:  # the same operations as stepping.c: no FMA
                for i, factor, offset in self.transformed:
                    values[i] = factor * values[i] + offset
            status = self.function(component, self.vrs, self.n, values)
            if status > 1:
                raise StepFailure(self.block, self.function_name, status, k)

    def _call_typed(self, store, k: int, strings) -> None:
        """:meth:`call` of an Integer, Boolean or String batch: as stepping.c's typed_call (a
        Boolean is 1.0 or 0.0 in the store, any non-zero value of it true)."""
        values, component, code = self.values, self.block.fmu.component, self.value_kind.code
        if self.kind == "get":
            status = self.function(component, self.vrs, self.n, values)
            if status > 1:
                raise StepFailure(self.block, self.function_name, status, k)
            received = values[:]  # a String's bytes copied: the FMU's pointer is short-lived
            if code == 3:
                for slot, value in zip(self.slots, received):
                    strings[slot] = value if value is not None else b""
            else:
                for slot, value in zip(self.slots, received):
                    store[slot] = float(value != 0) if code == 2 else float(value)
        else:
            for i, slot in enumerate(self.slots):
                values[i] = (strings[slot] if code == 3 else
                             int(store[slot] != 0.0) if code == 2 else int(store[slot]))
            status = self.function(component, self.vrs, self.n, values)
            if status > 1:
                raise StepFailure(self.block, self.function_name, status, k)


#: a batch of Real values (a :class:`Batch` of its default kind)
RealBatch = Batch


class Plan:
    """What one communication step does: the exchange schedules and the blocks to step.

    schedule          Batch list of the exchange at every t_k, k >= 1
    initial_schedule  Batch list of the exchange at t_0
    blocks            the blocks, in the order their fmi2DoStep is called
    n_slots           number of value slots (one per connected output)
    t0, step          start time and communication step H [s]
    shape             the loop (``algorithm.Schedule.shape``): "exchange-then-step", or
                      "sequential" (:class:`SequentialExecutor`)
    observation       None, or the metrics' ``metrics.Observation``: the executor adds the
                      values of its signals at every communication point t_k, k >= 0, after
                      the exchange there (:func:`observed_sources`)
    extrapolate       the extrapolated set batches (``Batch.extrapolated``) called before the
                      doSteps from t_k, k >= 1 (input extrapolation; empty: every value held)
    corrections       corrector passes per step (``RunOptions.corrections``; 0: none)
    correct           the corrected set batches (``Batch.corrected``) of a corrector pass: every
                      connected Real input, after the rollback to t_k
    adaptive          None, or the error control of each step (``error_control.Adaptive``:
                      sub-steps, corrections >= 1, held predictions)
    """

    def __init__(self, schedule, initial_schedule, blocks, n_slots: int, t0: float, step: float,
                 shape: str = "exchange-then-step", observation=None, extrapolate=(),
                 corrections: int = 0, correct=(), adaptive: Adaptive | None = None):
        self.schedule, self.initial_schedule = list(schedule), list(initial_schedule)
        self.blocks, self.n_slots, self.t0, self.step = list(blocks), n_slots, t0, step
        self.shape = shape
        self.observation = observation
        self.extrapolate = list(extrapolate)
        self.corrections, self.correct = int(corrections), list(correct)
        self.adaptive = adaptive
        if adaptive is not None and (not self.corrections or self.extrapolate):
            raise ValueError("error-controlled sub-steps need corrector passes and held "
                             "predictions (corrections >= 1, extrapolation 0)")
        if (self.extrapolate or self.corrections) and shape != "exchange-then-step":
            raise ValueError(f"the {shape} loop neither extrapolates its inputs nor corrects "
                             f"its steps")

    def start_extrapolation(self, store) -> None:
        """After the exchange at t_0: its values are the extrapolation's first previous ones."""
        for batch in self.extrapolate:
            batch.start_extrapolation(store)


class Sources:
    """Where the observed signals' values are after an exchange (:func:`observed_sources`):
    ``sources`` per signal a store slot (>= 0) or the tap value -1 - s; ``taps`` the
    fmi2GetReal batches (RealBatch, slots: indices into ``tap_values``) that read the others."""

    def __init__(self, sources: list[int], taps: list, n_tap_values: int):
        self.sources, self.taps, self.n_tap_values = sources, taps, n_tap_values


def observed_sources(columns: list[str], schedule: list, blocks: dict,
                     gets_last: bool = False) -> Sources:
    """The sources of the signals ``columns`` ("component.variable") after the exchange
    ``schedule`` (Batch list): a value's slot in the store where no input it depends on
    (the model description's output dependencies, all inputs where undeclared) is set after
    the exchange's last read of it (the block's output is then the one a recording reads after
    the exchange: the same value); ``gets_last``: every read comes after its block's sets (the
    sequential loop). Every other signal gets a tap: one more fmi2GetReal per block and point
    (a signal no connection reads, a direct feedthrough read before the jacobi exchange sets
    its inputs)."""
    last_get = {}
    for i, batch in enumerate(schedule):
        if batch.kind == "get":
            for name, slot in zip(batch.names, batch.slots):
                last_get[(batch.block.name, name)] = (i, slot)

    def set_later(component: str, variable: str, after: int) -> bool:
        block = blocks[component]
        depends = output_dependencies(block.md).get(variable)
        return any(batch.kind == "set" and batch.block.name == component
                   and (depends is None or set(batch.names) & depends)
                   for batch in schedule[after + 1:])

    sources, tapped, n_taps = [], {}, 0
    for column in columns:
        component, _, variable = column.partition(".")
        got = last_get.get((component, variable))
        if got is not None and (gets_last or not set_later(component, variable, got[0])):
            sources.append(got[1])
        else:  # one tap per block (an FMI 3.0 block's: per type, one call each)
            call_type = getattr(blocks[component], "call_type", None)
            key = (component, call_type(variable) if call_type is not None else None)
            tapped.setdefault(key, []).append((variable, n_taps))
            sources.append(-1 - n_taps)
            n_taps += 1
    taps = [RealBatch(blocks[component], "get", [v for v, _ in items], [i for _, i in items])
            for (component, _), items in tapped.items()]
    return Sources(sources, taps, n_taps)


class _PythonObserver:
    """The executor's observation in Python: per point the taps read, the values handed to
    the observation's ``metrics.Accumulator``."""

    def __init__(self, plan: Plan, gets_last: bool):
        blocks = {block.name: block for block in plan.blocks}
        columns = plan.observation.columns
        self.at_start = observed_sources(columns, plan.initial_schedule, blocks)
        self.at_steps = observed_sources(columns, plan.schedule, blocks, gets_last)
        self.accumulator = plan.observation.accumulator()

    def observe(self, k: int, store) -> None:
        sources = self.at_start if k == 0 else self.at_steps
        values = [0.0] * sources.n_tap_values
        for tap in sources.taps:
            status = tap.function(tap.block.fmu.component, tap.vrs, tap.n, tap.values)
            if status > 1:
                raise RecordingCallFailure(tap.block, status, k)
            for slot, value in zip(tap.slots, tap.values[:]):
                values[slot] = value
        self.accumulator.observe(k, [store[s] if s >= 0 else values[-1 - s]
                                     for s in sources.sources])


# ---------------------------------------------------------------------------------- executors
def do_step_function(block):
    """The block's do-step as ``fmi2DoStep`` is called (instance, t, h, noSetPrior) -> status:
    its raw fmi2DoStep, or an FMI 3.0 block's own (``fmi3_block``)."""
    own = getattr(block, "do_step_function", None)
    return own() if own is not None else raw_function(block.fmu, "fmi2DoStep")


def do_step_name(block) -> str:
    """The name of the block's do-step function, for errors and call times: fmi2DoStep, or an
    FMI 3.0 block's fmi3DoStep."""
    return getattr(block, "do_step_name", "fmi2DoStep")


class PythonExecutor:
    """The loop in Python, one ctypes call per FMI call."""

    name = "python"

    def __init__(self, plan: Plan, timed: bool = False):
        self.plan = plan
        self.store = [0.0] * plan.n_slots
        self.strings = [b""] * plan.n_slots  # the String slots' values (bytes)
        missing = [b for b in plan.schedule + plan.initial_schedule if b.function is None]
        if missing:
            raise SteppingUnavailable(f"block {missing[0].block.name!r} exposes no C functions")
        self._steppers = [(block, do_step_function(block)) for block in plan.blocks]
        n_calls = len(plan.schedule) + len(plan.blocks)
        self._call_ns = [0] * _call_count(plan) if timed else None
        self._indexed_schedule = list(enumerate(plan.schedule))  # (index for the call times, batch)
        self._indexed_extrapolate = list(enumerate(plan.extrapolate, n_calls))
        n_calls += len(plan.extrapolate)
        self._indexed_correct = list(enumerate(plan.correct, n_calls))
        self._state_calls = n_calls + len(plan.correct)  # the first FMU-state call's time
        self._start = [0.0] * plan.n_slots  # the slots' values at the step's start (corrector)
        self._rollback = [_state_functions(block) for block in plan.blocks] \
            if plan.corrections else []
        self._observer = (_PythonObserver(plan, gets_last=plan.shape == "sequential")
                          if plan.observation is not None else None)

    def exchange(self, k: int) -> None:
        for batch in (self.plan.initial_schedule if k == 0 else self.plan.schedule):
            batch.call(self.store, k, self.strings)
        if k == 0:
            self.plan.start_extrapolation(self.store)
        if self._observer is not None:
            self._observer.observe(k, self.store)

    def advance(self, k_begin: int, k_end: int) -> None:
        t0, step, n_blocks = self.plan.t0, self.plan.step, len(self._steppers)
        exchange, observer = self._indexed_schedule, self._observer
        extrapolate = self._indexed_extrapolate
        corrections = self.plan.corrections
        for k in range(k_begin, k_end):
            time = t0 + k * step
            # t_{k+1} - t_k is exact, so an FMU's own clock (t_k + step) lands on t_{k+1}
            # exactly: no drift of the time grid, no off-by-one-ulp event (e.g. the failure time)
            step_size = (t0 + (k + 1) * step) - time
            if self.plan.adaptive is not None:
                self._adaptive_step(k, time, t0 + (k + 1) * step)
            elif corrections:
                self._corrected_step(k, time, step_size)
            else:
                if extrapolate and k > 0:  # the inputs for [t_k, t_k+1] (t_0: held, one point)
                    self._calls(extrapolate, k)
                for s in range(n_blocks):
                    self._do_step(s, k, time, step_size)
                self._calls(exchange, k + 1)
            if observer is not None:
                observer.observe(k + 1, self.store)

    def _adaptive_step(self, k: int, time: float, next_time: float) -> None:
        """The step from t_k = ``time`` to t_k+1 = ``next_time`` in error-controlled sub-steps
        (``error_control``), each a corrected step judged by its error ratio."""
        adaptive, step = self.plan.adaptive, self.plan.step
        most = adaptive.max_halvings
        end, position, level = 1 << most, 0, adaptive.level
        while position < end:
            size = 1 << (most - level)
            begin = time if position == 0 else time + (position * step) / end
            after = next_time if position + size == end else time + ((position + size) * step) / end
            try:
                ratio = self._corrected_step(k, begin, after - begin, level < most)
            except StepFailure:
                adaptive.level = level  # as the kernel leaves it
                raise
            if ratio is None:  # rejected: halve it
                level += 1
                adaptive.rejected += 1
                adaptive.finest = max(adaptive.finest, level)
                continue
            position += size
            adaptive.substeps += 1
            if not ratio <= 1.0:
                adaptive.forced += 1
            elif ratio < GROW_BELOW and level > 0 and position % (2 * size) == 0:
                level -= 1
        adaptive.level = level

    def _corrected_step(self, k: int, time: float, step_size: float, may_reject: bool = False):
        """The step from t_k with corrector passes (the module docstring): every block's state
        saved, the prediction (held or extrapolated inputs) stepped and exchanged at t_k+1,
        then per pass every block rolled back, its Real inputs set their means over the step,
        stepped and exchanged again; the states freed after the last pass (or a failure).
        With error control (``Plan.adaptive``): the error ratio of the step, or None where
        ``may_reject`` and it is above the tolerance (then the blocks are rolled back to t_k
        and the values of t_k restored before the states are freed)."""
        states = [ctypes.c_void_p() for _ in self._rollback]
        start, store = self._start, self.store
        adaptive = self.plan.adaptive
        ratio = None
        stepped = False
        try:
            for s, state in enumerate(states):
                self._state_call(s, 0, k, ctypes.byref(state))
            start[:] = store
            if self._indexed_extrapolate and k > 0:
                self._calls(self._indexed_extrapolate, k)
            for s in range(len(self._steppers)):
                self._do_step(s, k, time, step_size)
            self._calls(self._indexed_schedule, k + 1)
            if adaptive is not None:
                predicted = list(store)
            for _ in range(self.plan.corrections):
                for s, state in enumerate(states):
                    self._state_call(s, 1, k, state)
                self._calls(self._indexed_correct, k, start)
                for s in range(len(self._steppers)):
                    self._do_step(s, k, time, step_size)
                self._calls(self._indexed_schedule, k + 1)
            if adaptive is not None:
                ratio = adaptive.ratio(store, predicted)
                if may_reject and not ratio <= 1.0:
                    for s, state in enumerate(states):
                        self._state_call(s, 1, k, state)
                    store[:] = start
                    ratio = None
            stepped = True
        finally:  # as stepping.c: after a failure the frees report nothing over it
            failure = None
            for s, state in enumerate(states):
                if state.value is not None:
                    try:
                        self._state_call(s, 2, k, ctypes.byref(state), raising=stepped)
                    except StepFailure as error:
                        failure, stepped = error, False
            if failure is not None:
                raise failure
        return ratio

    def _state_call(self, s: int, which: int, k: int, argument, raising: bool = True) -> None:
        """The s-th block's FMU-state call ``STATE_FUNCTIONS[which]`` (get, set, free) on
        ``argument``, timed if asked; StepFailure for a status worse than fmi2Warning (a
        free's only when ``raising``: freeing after a failure must not hide it)."""
        call_ns = self._call_ns
        started = wallclock_ns() if call_ns is not None else 0
        block = self.plan.blocks[s]
        status = self._rollback[s][which](block.fmu.component, argument)
        if call_ns is not None:
            call_ns[self._state_calls + which * len(self._steppers) + s] += \
                wallclock_ns() - started
        if status > 1 and raising:
            raise StepFailure(block, STATE_FUNCTIONS[which], status, k)

    def _calls(self, batches, k: int, start=None) -> None:
        """The (schedule index, batch) pairs ``batches`` at step k, timed if asked (``start``:
        the step's start values of a corrected set)."""
        call_ns = self._call_ns
        for b, batch in batches:
            started = wallclock_ns() if call_ns is not None else 0
            batch.call(self.store, k, self.strings, start)
            if call_ns is not None:
                call_ns[b] += wallclock_ns() - started

    def _do_step(self, s: int, k: int, time: float, step_size: float) -> None:
        """The s-th block's fmi2DoStep from t_k = ``time`` [s], timed if asked; StepFailure
        for a status worse than fmi2Warning."""
        block, do_step = self._steppers[s]
        call_ns = self._call_ns
        started = wallclock_ns() if call_ns is not None else 0
        status = do_step(block.fmu.component, time, step_size, 1)
        if call_ns is not None:
            call_ns[len(self.plan.schedule) + s] += wallclock_ns() - started
        if status > 1:
            raise StepFailure(block, do_step_name(block), status, k)

    def call_times(self) -> list[tuple[str, str, float]]:
        return _call_times(self.plan, self._call_ns)


class SequentialExecutor(PythonExecutor):
    """The loop of the sequential schedule (``algorithm.Sequential``), in Python: per step,
    each block in turn gets its inputs set, steps, and has its outputs read, so the next block
    steps on them. The compiled loop has the other shape only."""

    name = "python"

    def __init__(self, plan: Plan, timed: bool = False):
        super().__init__(plan, timed)
        indexed = self._indexed_schedule
        # per block: (its stepper's index, its set batches, its get batches), with each
        # batch's index in the schedule for the call times
        self._stages = [(s, [(b, x) for b, x in indexed if x.block is block and x.kind == "set"],
                         [(b, x) for b, x in indexed if x.block is block and x.kind == "get"])
                        for s, block in enumerate(plan.blocks)]

    def exchange(self, k: int) -> None:
        """The start's reads (k = 0); later exchanges are part of each block's stage."""
        if k == 0:
            super().exchange(0)

    def advance(self, k_begin: int, k_end: int) -> None:
        t0, step, observer = self.plan.t0, self.plan.step, self._observer
        for k in range(k_begin, k_end):
            time = t0 + k * step
            step_size = (t0 + (k + 1) * step) - time  # as PythonExecutor: no drift
            for s, sets, gets in self._stages:
                self._calls(sets, k)
                self._do_step(s, k, time, step_size)
                self._calls(gets, k + 1)
            if observer is not None:
                observer.observe(k + 1, self.store)



def _state_functions(block) -> list:
    """The block's raw fmi2GetFMUstate, fmi2SetFMUstate and fmi2FreeFMUstate
    (:data:`STATE_FUNCTIONS`); SteppingUnavailable where it has none."""
    functions = [raw_function(block.fmu, name) for name in STATE_FUNCTIONS]
    if None in functions:
        raise SteppingUnavailable(f"block {block.name!r} exposes no FMU-state functions")
    return functions


def _call_count(plan: Plan) -> int:
    """The calls of the steps :func:`_call_times` lists."""
    rollback = len(STATE_FUNCTIONS) * len(plan.blocks) if plan.corrections else 0
    return (len(plan.schedule) + len(plan.blocks) + len(plan.extrapolate) + len(plan.correct)
            + rollback)


def _call_times(plan: Plan, call_ns) -> list[tuple[str, str, float]]:
    """(component, call, seconds) of every call of the steps so far, in loop order (empty when
    the executor was not timed); the exchange at t_0 is not included."""
    if call_ns is None:
        return []
    calls = [(b.block.name, f"{b.function_name}[{b.n}]") for b in plan.schedule]
    calls += [(block.name, do_step_name(block)) for block in plan.blocks]
    calls += [(b.block.name, f"{b.function_name}[{b.n}] extrapolated") for b in plan.extrapolate]
    calls += [(b.block.name, f"{b.function_name}[{b.n}] corrected") for b in plan.correct]
    if plan.corrections:
        calls += [(block.name, name) for name in STATE_FUNCTIONS for block in plan.blocks]
    return [(name, call, call_ns[i] * 1e-9) for i, (name, call) in enumerate(calls)]


class _Batch(ctypes.Structure):
    _fields_ = [("kind", ctypes.c_int), ("component", ctypes.c_void_p),
                ("function", ctypes.c_void_p), ("n", ctypes.c_size_t),
                ("vrs", ctypes.POINTER(ctypes.c_uint)), ("slots", ctypes.POINTER(ctypes.c_int)),
                ("values", ctypes.POINTER(ctypes.c_double)), ("n_transformed", ctypes.c_size_t),
                ("transformed", ctypes.POINTER(ctypes.c_int)),
                ("factors", ctypes.POINTER(ctypes.c_double)),
                ("offsets", ctypes.POINTER(ctypes.c_double)),
                ("value_kind", ctypes.c_int), ("typed", ctypes.c_void_p),
                ("strings", ctypes.c_void_p), ("n_vrs", ctypes.c_size_t),
                ("n_values", ctypes.c_size_t), ("places", ctypes.POINTER(ctypes.c_int)),
                ("refused", ctypes.POINTER(ctypes.c_int)),
                ("last", ctypes.POINTER(ctypes.c_double)), ("ahead", ctypes.c_double),
                ("start", ctypes.POINTER(ctypes.c_double)),
                ("weights", ctypes.POINTER(ctypes.c_double))]

#: EXTRAPOLATION_MEAN_2 for the kernel's extrapolated sets of order 2
_MEAN_2 = (ctypes.c_double * 4)(*EXTRAPOLATION_MEAN_2)


def _fmi3_structs(batch, get: bool, slots: list[int], transformed=None, strings=None,
                  shared: dict | None = None) -> list:
    """The kernel's cosim_batch structs of ``batch`` (a :class:`Batch` or a recording's reader
    of an FMI 3.0 block: its ``block``, ``names``): [(struct, the positions in ``batch.names``
    it serves, what it keeps alive)], one fmi3Get/Set<Type> per type (``Fmi3Block.
    kernel_calls``); ``slots`` per name its slot (or column); ``transformed`` the set's maps
    (index, factor, offset); ``shared``: per (block, array) the names of the set that sets it
    in part, so that no two sets keep different values of one array (SteppingUnavailable)."""
    block = batch.block
    made = []
    for call in block.kernel_calls("get" if get else "set", batch.names):
        positions = call["positions"]
        if not get and shared is not None:
            for vr in call["partial"]:
                owner = shared.setdefault((block.name, vr), tuple(batch.names))
                if owner != tuple(batch.names):
                    raise SteppingUnavailable(
                        f"block {block.name!r}: two exchange calls set parts of one FMI 3.0 "
                        "array: the Python stepping runs it")
        from ..fmi.fmi3_block import C_TYPES  # (fmpy.fmi3 is imported only for FMI 3.0 systems)

        typed = (C_TYPES[call["type"]] * max(1, call["n_values"]))(*call["start"])
        vrs = (ctypes.c_uint * len(call["vrs"]))(*call["vrs"])
        # Float64 scalars: no typed buffer (NULL places), the call on doubles as a Real one's
        scalars = (call["type"] == "Float64" and call["n_values"] == len(positions)
                   == len(call["vrs"]) and call["places"] == list(range(len(positions))))
        places = (ctypes.c_int * len(positions))(*call["places"])
        own_slots = (ctypes.c_int * len(positions))(*[slots[i] for i in positions])
        scratch = (ctypes.c_double * max(1, len(positions)))()
        refused = ctypes.c_int(-1)
        maps = [(positions.index(i), f, o) for i, f, o in (transformed or []) if i in positions]
        m = len(maps)
        indices = (ctypes.c_int * m)(*[t[0] for t in maps]) if m else None
        factors = (ctypes.c_double * m)(*[t[1] for t in maps]) if m else None
        offsets = (ctypes.c_double * m)(*[t[2] for t in maps]) if m else None
        struct = _Batch(
            _GET_FMI3 if get else _SET_FMI3, block.fmu.component, _address(block, call["function"]),
            len(positions), ctypes.cast(vrs, ctypes.POINTER(ctypes.c_uint)),
            ctypes.cast(own_slots, ctypes.POINTER(ctypes.c_int)),
            ctypes.cast(scratch, ctypes.POINTER(ctypes.c_double)), m,
            _pointer(indices, ctypes.c_int), _pointer(factors, ctypes.c_double),
            _pointer(offsets, ctypes.c_double), FMI3_TYPE_CODES[call["type"]],
            ctypes.cast(typed, ctypes.c_void_p).value,
            None if strings is None else ctypes.cast(strings, ctypes.c_void_p).value,
            len(call["vrs"]), call["n_values"],
            _pointer(None if scalars else places, ctypes.c_int), ctypes.pointer(refused))
        made.append((struct, positions, {"keep": [typed, vrs, places, own_slots, scratch,
                                                   indices, factors, offsets, call["start"]],
                                          "refused": refused, "typed": typed,
                                          "scratch": scratch, "function": call["function"],
                                          "places": call["places"], "positions": positions}))
    return made


def _fmi3_refusal(block, kind: str, names: list[str], served: dict) -> None:
    """The log line of the value the kernel refused in an FMI 3.0 call (``served``: its
    _fmi3_structs entry), as the Python executor writes it (``Fmi3Block.refused_message``)."""
    j = served["refused"].value
    if j < 0:
        return
    name = names[served["positions"][j]]
    value = (served["typed"][served["places"][j]] if kind == "get"
             else int(served["scratch"][j]))
    block.messages.append(("error", "master",
                           block.refused_message(kind, served["function"], name, value)))


def _batch_struct(batch, get: bool, function: int, slots, m=0, indices=None, factors=None,
                  offsets=None, strings=None, last=None, start=None, order=1) -> "_Batch":
    """The kernel's cosim_batch of ``batch`` (a :class:`Batch`, or a recording's reader with
    its ``value_kind``, ``vrs``, ``values``), a get or a set: ``function`` the address of its
    FMI function,
    ``slots`` the slot (or column) array, the maps, ``strings`` the String store, ``last``
    an extrapolated set's values at the previous point (``Batch.last``; None: it holds),
    ``start`` a corrected set's store of the step's start values (``Batch.corrected``),
    ``order`` an extrapolated set's (2: the parabola's weights, :data:`EXTRAPOLATION_MEAN_2`)."""
    real = batch.value_kind.code == 0
    kind = (_GET_REAL if get else _SET_REAL) if real else (_GET_TYPED if get else _SET_TYPED)
    if last is not None:
        kind = _SET_EXTRAPOLATED
    if start is not None:
        kind = _SET_CORRECTED
    return _Batch(kind, batch.block.fmu.component,
                  function, batch.n, ctypes.cast(batch.vrs, ctypes.POINTER(ctypes.c_uint)),
                  ctypes.cast(slots, ctypes.POINTER(ctypes.c_int)),
                  ctypes.cast(batch.values, ctypes.POINTER(ctypes.c_double)) if real
                  else _pointer(None, ctypes.c_double), m,
                  _pointer(indices, ctypes.c_int), _pointer(factors, ctypes.c_double),
                  _pointer(offsets, ctypes.c_double), batch.value_kind.code,
                  None if real else ctypes.cast(batch.values, ctypes.c_void_p).value,
                  None if strings is None else ctypes.cast(strings, ctypes.c_void_p).value,
                  0, 0, None, None, _pointer(last, ctypes.c_double),
                  CORRECTION_WEIGHT if start is not None else EXTRAPOLATION_AHEAD,
                  _pointer(start, ctypes.c_double),
                  _pointer(_MEAN_2 if last is not None and order == 2 else None, ctypes.c_double))


class _Stepper(ctypes.Structure):
    _fields_ = [("component", ctypes.c_void_p), ("do_step", ctypes.c_void_p),
                ("fmi3", ctypes.c_int), ("get_state", ctypes.c_void_p),
                ("set_state", ctypes.c_void_p), ("free_state", ctypes.c_void_p)]


class _Correction(ctypes.Structure):
    _fields_ = [("batches", ctypes.POINTER(_Batch)), ("n_batches", ctypes.c_int),
                ("corrections", ctypes.c_int), ("start", ctypes.POINTER(ctypes.c_double)),
                ("n_slots", ctypes.c_size_t), ("states", ctypes.POINTER(ctypes.c_void_p)),
                ("n_scales", ctypes.c_int), ("scale_slots", ctypes.POINTER(ctypes.c_int)),
                ("scale_a", ctypes.POINTER(ctypes.c_double)),
                ("scale_b", ctypes.POINTER(ctypes.c_double)),
                ("predicted", ctypes.POINTER(ctypes.c_double)), ("max_halvings", ctypes.c_int),
                ("level", ctypes.c_int), ("grow_below", ctypes.c_double),
                ("substeps", ctypes.c_longlong), ("rejected", ctypes.c_longlong),
                ("forced", ctypes.c_longlong), ("finest", ctypes.c_int)]


class _Outcome(ctypes.Structure):
    _fields_ = [("step", ctypes.c_longlong), ("phase", ctypes.c_int), ("index", ctypes.c_int),
                ("status", ctypes.c_int), ("element", ctypes.c_int), ("value", ctypes.c_double)]


class _Recording(ctypes.Structure):
    _fields_ = [("every", ctypes.c_longlong), ("k_last", ctypes.c_longlong),
                ("batches", ctypes.POINTER(_Batch)), ("n_batches", ctypes.c_int),
                ("width", ctypes.c_size_t), ("rows", ctypes.POINTER(ctypes.c_double)),
                ("capacity", ctypes.c_longlong), ("filled", ctypes.c_longlong),
                ("low", ctypes.POINTER(ctypes.c_double)), ("high", ctypes.POINTER(ctypes.c_double))]


class _Sources(ctypes.Structure):
    _fields_ = [("sources", ctypes.POINTER(ctypes.c_int)), ("taps", ctypes.POINTER(_Batch)),
                ("n_taps", ctypes.c_int), ("tap_values", ctypes.POINTER(ctypes.c_double))]


class _Observer(ctypes.Structure):
    _fields_ = [("n", ctypes.c_int), ("at_start", _Sources), ("at_steps", _Sources),
                ("factors", ctypes.POINTER(ctypes.c_double)),
                ("offsets", ctypes.POINTER(ctypes.c_double)),
                ("centres", ctypes.POINTER(ctypes.c_double)),
                ("t0", ctypes.c_double), ("step", ctypes.c_double),
                ("k_after", ctypes.c_longlong), ("k_half", ctypes.c_longlong),
                ("acc", ctypes.POINTER(ctypes.c_double)),
                ("points", ctypes.POINTER(ctypes.c_longlong))]


class KernelRecording:
    """The rows one recorder fills in the kernel (``cosim_recording``): at every ``every``-th
    communication point and at ``k_last``, [t_k, the values of ``readers`` in order], each
    reader (``block``, ``vrs``, ``n``, ``values`` as recording.py's) one fmi2GetReal; up to
    ``capacity`` rows per stretch (``rows``, a numpy array). ``bounds``: None, or (low, high)
    float64 arrays of the values' bounds: a row outside them ends the stretch after it."""

    def __init__(self, readers, every: int, k_last: int, capacity: int, bounds=None):

        self.readers = list(readers)
        width = 1 + sum(reader.n for reader in self.readers)
        self.rows = np.zeros((capacity, width))
        keep, made = [], []
        self.owners = []  # per struct: the index of its reader (an FMI 3.0 reader: a call a type)
        column = 1
        for i, reader in enumerate(self.readers):
            if not reader.value_kind.numeric:
                raise ValueError(f"the kernel records numbers only, not {reader.value_kind.name}")
            if getattr(reader.block, "kernel_calls", None) is not None:
                for struct, _, kept in _fmi3_structs(reader, True,
                                                     list(range(column, column + reader.n))):
                    made.append(struct)
                    keep.append(kept)
                    self.owners.append(i)
                column += reader.n
                continue
            columns = (ctypes.c_int * reader.n)(*range(column, column + reader.n))
            column += reader.n
            keep.append(columns)
            made.append(_batch_struct(reader, True,
                                      _address(reader.block, reader.value_kind.get), columns))
            self.owners.append(i)
        structs = (_Batch * max(1, len(made)))(*made)
        self._keep, self._batches = keep, structs
        if bounds is not None:
            self._bounds = [np.ascontiguousarray(b, dtype=np.float64) for b in bounds]
            assert all(len(b) == width - 1 for b in self._bounds), "a bound per value"
            low, high = (b.ctypes.data_as(ctypes.POINTER(ctypes.c_double)) for b in self._bounds)
        else:
            low = high = _pointer(None, ctypes.c_double)
        self.struct = _Recording(every, k_last, structs, len(made), width,
                                 self.rows.ctypes.data_as(ctypes.POINTER(ctypes.c_double)),
                                 capacity, 0, low, high)

    def taken(self):
        """The rows filled since the last call (a copy), and the buffer emptied."""
        filled = int(self.struct.filled)
        self.struct.filled = 0
        return self.rows[:filled].copy()


class CompiledExecutor:
    """The loop in C: one ctypes call per stretch of steps between two recording points."""

    name = "compiled"

    def __init__(self, plan: Plan, timed: bool = False):
        self.plan = plan
        library = load_kernel()
        self._exchange_c, self._advance_c = library.cosim_exchange, library.cosim_advance
        self._record_c, self._advance_recording_c = (library.cosim_record,
                                                     library.cosim_advance_recording)
        self.store = (ctypes.c_double * max(1, plan.n_slots))()
        # the String slots' values: copies the kernel makes (malloc), freed with the executor
        self.strings = (ctypes.c_void_p * max(1, plan.n_slots))()
        weakref.finalize(self, library.cosim_free_strings, self.strings, len(self.strings))
        self._fmi3 = {}  # id of an FMI 3.0 batch -> its kernel struct's entry (shared)
        self._partial_sets: dict = {}  # (block, FMI 3.0 array) -> the names of its one set
        self._schedule, self._schedule_n = self._batches(plan.schedule)
        self._initial, self._initial_n = self._batches(plan.initial_schedule)
        self._extrapolate, self._extrapolate_n = self._batches(plan.extrapolate)
        rollback = bool(plan.corrections)
        self._steppers = (_Stepper * len(plan.blocks))(
            *[_Stepper(block.fmu.component, _address(block, do_step_name(block)),
                       int(do_step_name(block) == "fmi3DoStep"),
                       *[_address(block, name) if rollback else None
                         for name in STATE_FUNCTIONS]) for block in plan.blocks])
        self._correction = self._correction_struct(plan) if rollback else None
        self._outcome = _Outcome()
        self._call_ns = (ctypes.c_longlong * max(1, _call_count(plan)))() if timed else None
        self._observe_c = library.cosim_observe
        self._observer, self._sources = self._observer_struct(plan)

    def _observer_struct(self, plan: Plan):
        """The plan's observation as a cosim_observer (None: no observation), and its
        sources at the start and at the steps."""
        observation = plan.observation
        if observation is None:
            return None, ()
        blocks = {block.name: block for block in plan.blocks}
        found = (observed_sources(observation.columns, plan.initial_schedule, blocks),
                 observed_sources(observation.columns, plan.schedule, blocks))
        keep, parts = [observation], []
        for sources in found:
            indices = (ctypes.c_int * max(1, len(sources.sources)))(*sources.sources)
            taps, _ = self._batches(sources.taps)
            values = (ctypes.c_double * max(1, sources.n_tap_values))()
            keep += [indices, taps, values]
            parts.append(_Sources(ctypes.cast(indices, ctypes.POINTER(ctypes.c_int)),
                                  ctypes.cast(taps, ctypes.POINTER(_Batch)), len(sources.taps),
                                  ctypes.cast(values, ctypes.POINTER(ctypes.c_double))))

        def doubles(array):
            return array.ctypes.data_as(ctypes.POINTER(ctypes.c_double))

        struct = _Observer(len(observation.signals), parts[0], parts[1],
                           doubles(observation.factors), doubles(observation.offsets),
                           doubles(observation.centres), observation.t0, observation.step,
                           observation.k_after, observation.k_half, doubles(observation.acc),
                           observation.points.ctypes.data_as(ctypes.POINTER(ctypes.c_longlong)))
        struct._keep = keep  # the arrays it points to live as long as it
        return struct, found

    def _observer_pointer(self):
        return ctypes.byref(self._observer) if self._observer is not None else None

    def _correction_struct(self, plan: Plan) -> "_Correction":
        """The plan's corrector passes as a cosim_correction: its corrected sets on the start
        store, a state per block (NULL between steps: each step frees its own)."""
        self._start = (ctypes.c_double * max(1, plan.n_slots))()
        structs, n = self._batches(plan.correct, start=self._start)
        self._states = (ctypes.c_void_p * max(1, len(plan.blocks)))()
        struct = _Correction(ctypes.cast(structs, ctypes.POINTER(_Batch)), n, plan.corrections,
                             ctypes.cast(self._start, ctypes.POINTER(ctypes.c_double)),
                             plan.n_slots, ctypes.cast(self._states,
                                                       ctypes.POINTER(ctypes.c_void_p)))
        keep = [structs]
        adaptive = plan.adaptive
        if adaptive is not None:  # the kernel runs the control; its counts come back here
            m = max(1, len(adaptive.scales))
            slots = (ctypes.c_int * m)(*[slot for slot, _, _ in adaptive.scales])
            a = (ctypes.c_double * m)(*[x for _, x, _ in adaptive.scales])
            b = (ctypes.c_double * m)(*[x for _, _, x in adaptive.scales])
            predicted = (ctypes.c_double * max(1, plan.n_slots))()
            keep += [slots, a, b, predicted]
            struct.n_scales = len(adaptive.scales)
            struct.scale_slots = ctypes.cast(slots, ctypes.POINTER(ctypes.c_int))
            struct.scale_a = ctypes.cast(a, ctypes.POINTER(ctypes.c_double))
            struct.scale_b = ctypes.cast(b, ctypes.POINTER(ctypes.c_double))
            struct.predicted = ctypes.cast(predicted, ctypes.POINTER(ctypes.c_double))
            struct.max_halvings, struct.level = adaptive.max_halvings, adaptive.level
            struct.grow_below = GROW_BELOW
        struct._keep = keep
        return struct

    def _sync_adaptive(self) -> None:
        """The kernel's counts and level of the error control into the plan's Adaptive."""
        adaptive, struct = self.plan.adaptive, self._correction
        if adaptive is not None and struct is not None:
            adaptive.level = struct.level
            adaptive.substeps, adaptive.rejected = int(struct.substeps), int(struct.rejected)
            adaptive.forced, adaptive.finest = int(struct.forced), int(struct.finest)

    def _correction_pointer(self):
        return ctypes.byref(self._correction) if self._correction is not None else None

    def call_times(self) -> list[tuple[str, str, float]]:
        return _call_times(self.plan, self._call_ns)

    def _batches(self, schedule, start=None):
        """The kernel's cosim_batch array of ``schedule`` and its length (``start``: the
        corrected sets' store of the step's start values)."""
        keep = []  # the slot arrays must live as long as the structs that point to them
        structs = (_Batch * max(1, len(schedule)))()
        for i, batch in enumerate(schedule):
            if getattr(batch.block, "kernel_calls", None) is not None:  # an FMI 3.0 block
                structs[i] = self._fmi3_struct(batch)
                continue
            slots = (ctypes.c_int * batch.n)(*batch.slots)
            transformed = batch.transformed or []
            m = len(transformed)
            indices = (ctypes.c_int * m)(*[t[0] for t in transformed]) if m else None
            factors = (ctypes.c_double * m)(*[t[1] for t in transformed]) if m else None
            offsets = (ctypes.c_double * m)(*[t[2] for t in transformed]) if m else None
            keep += [slots, indices, factors, offsets]
            structs[i] = _batch_struct(batch, batch.kind == "get",
                                       _address(batch.block, batch.function_name), slots, m,
                                       indices, factors, offsets, self.strings, batch.last,
                                       start if batch.corrected else None, batch.order)
        structs._keep = keep
        return structs, len(schedule)

    def _fmi3_struct(self, batch) -> "_Batch":
        """The one cosim_batch of an FMI 3.0 block's batch (one type a batch: ``master.
        plan_of``), the same for the same batch in the start's and the steps' schedules (its
        values of an array it sets in part are the block's, kept between calls)."""
        entry = self._fmi3.get(id(batch))
        if entry is None:
            made = _fmi3_structs(batch, batch.kind == "get", batch.slots, batch.transformed,
                                 self.strings, self._partial_sets)
            if len(made) != 1:
                raise SteppingUnavailable(f"block {batch.block.name!r}: a batch of several "
                                          "FMI 3.0 types")
            struct, positions, kept = made[0]
            entry = self._fmi3[id(batch)] = (batch, struct, kept)
        return entry[1]

    def exchange(self, k: int) -> None:
        structs, n = (self._initial, self._initial_n) if k == 0 else (self._schedule, self._schedule_n)
        if self._exchange_c(structs, n, self.store, k, ctypes.byref(self._outcome), None):
            self._raise(self.plan.initial_schedule if k == 0 else self.plan.schedule)
        if k == 0:
            self.plan.start_extrapolation(self.store)
        if self._observer is not None and self._observe_c(
                ctypes.byref(self._observer), self.store, k, ctypes.byref(self._outcome)):
            self._raise(())

    def advance(self, k_begin: int, k_end: int) -> None:
        plan = self.plan
        failed = self._advance_c(self._schedule, self._schedule_n, self._steppers,
                                 len(plan.blocks), self._extrapolate, self._extrapolate_n,
                                 self._correction_pointer(), self.store, plan.t0, plan.step,
                                 k_begin, k_end, self._observer_pointer(),
                                 ctypes.byref(self._outcome), self._call_ns)
        self._sync_adaptive()
        if failed:
            self._raise(plan.schedule)  # advance exchanges at t_{k+1}, k+1 >= 1

    def record(self, k: int, recordings: list[KernelRecording]) -> int | None:
        """The rows of ``recordings`` due at t_k; k if a row is outside its bounds, else None."""
        structs = self._recording_structs(recordings)
        return self._recorded(self._record_c(structs, len(recordings), self.plan.t0,
                                             self.plan.step, k, ctypes.byref(self._outcome)),
                              recordings)

    def advance_recording(self, k_begin: int, k_end: int,
                          recordings: list[KernelRecording]) -> int | None:
        """:meth:`advance`, and after the exchange at each t_{k+1} the rows of ``recordings``
        due there (untimed); stops after a row outside its bounds and returns its k (None:
        ran to k_end)."""
        plan = self.plan
        structs = self._recording_structs(recordings)
        returned = self._advance_recording_c(
            self._schedule, self._schedule_n, self._steppers, len(plan.blocks),
            self._extrapolate, self._extrapolate_n, self._correction_pointer(), self.store,
            plan.t0, plan.step, k_begin, k_end, structs, len(recordings),
            self._observer_pointer(), ctypes.byref(self._outcome))
        self._sync_adaptive()
        return self._recorded(returned, recordings)

    def _recorded(self, returned: int, recordings) -> int | None:
        if returned == 2:
            return int(self._outcome.step)
        if returned:
            self._raise(self.plan.schedule, recordings)
        return None

    def _recording_structs(self, recordings):
        key = tuple(id(r) for r in recordings)
        if getattr(self, "_structs_key", None) != key:  # the recordings' structs, in one array
            self._structs_key, self._structs = key, (_Recording * max(1, len(recordings)))()
            for i, recording in enumerate(recordings):
                self._structs[i] = recording.struct
            for i, recording in enumerate(recordings):  # the array's copy is the live one
                recording.struct = self._structs[i]
        return self._structs

    def _raise(self, schedule, recordings=()):
        outcome = self._outcome
        k = int(outcome.step)
        if outcome.phase == _PHASE_OBSERVE:
            tap = self._sources[0 if k == 0 else 1].taps[outcome.index]
            raise RecordingCallFailure(tap.block, outcome.status, k)
        if outcome.phase == _PHASE_RECORD:
            recording = recordings[outcome.index]
            if outcome.element < 0:
                raise RuntimeError(f"the kernel's recording buffer is full at step {k}")
            reader = recording.readers[recording.owners[outcome.element]]
            kept = recording._keep[outcome.element]
            if isinstance(kept, dict):  # an FMI 3.0 call: a value it refused, logged
                _fmi3_refusal(reader.block, "get", reader.names, kept)
            raise RecordingCallFailure(reader.block, outcome.status, k,
                                       kept["function"] if isinstance(kept, dict)
                                       else reader.value_kind.get)
        if outcome.phase == _PHASE_STATE:
            block = self.plan.blocks[outcome.index]
            raise StepFailure(block, STATE_FUNCTIONS[outcome.element], outcome.status, k)
        if outcome.phase == _PHASE_EXTRAPOLATE:
            schedule = self.plan.extrapolate  # (a set: its failed status below)
        elif outcome.phase == _PHASE_CORRECT:
            schedule = self.plan.correct
        elif outcome.phase == _PHASE_DO_STEP:
            block = self.plan.blocks[outcome.index]
            if outcome.element > 0 and hasattr(block, "kernel_step_outcome"):
                plan = self.plan
                time = plan.t0 + k * plan.step
                block.kernel_step_outcome(outcome.element, time,
                                          (plan.t0 + (k + 1) * plan.step) - time, outcome.value)
            raise StepFailure(block, do_step_name(block), outcome.status, k)
        batch = schedule[outcome.index]
        if outcome.element >= 0:
            raise NonFiniteOutput(batch.block, batch.names[outcome.element], outcome.value, k)
        entry = self._fmi3.get(id(batch))
        if entry is not None:
            _fmi3_refusal(batch.block, batch.kind, batch.names, entry[2])
        raise StepFailure(batch.block, batch.function_name, outcome.status, k)


def _pointer(array, c_type):
    """``array`` as a C pointer, NULL for None."""
    return ctypes.cast(array, ctypes.POINTER(c_type)) if array is not None else ctypes.POINTER(c_type)()


def _address(block, name: str) -> int:
    """The address of the block's C function ``name``."""
    dll = getattr(block.fmu, "dll", None)
    if dll is None:
        raise SteppingUnavailable(f"block {block.name!r} exposes no C functions")
    return ctypes.cast(getattr(dll, name), ctypes.c_void_p).value


def executor(plan: Plan, choice: str = "auto", timed: bool = False):
    """The executor for ``plan``: "compiled", "python", or "auto" (compiled where it can be
    built and loaded, else Python). "compiled" raises SteppingUnavailable when it cannot.
    ``timed``: time every call of advance() (``call_times()``), at ~50 ns a call."""
    if choice not in STEPPINGS:
        raise ValueError(f"stepping = {choice!r}; allowed: {', '.join(STEPPINGS)}")
    if plan.shape == "sequential":
        if choice == "compiled":
            raise SteppingUnavailable("stepping = 'compiled': the sequential ordering runs in "
                                      "the Python stepping only (use auto or python)")
        return SequentialExecutor(plan, timed)
    if choice == "python":
        return PythonExecutor(plan, timed)
    try:
        return CompiledExecutor(plan, timed)
    except SteppingUnavailable as error:
        if choice == "compiled":
            raise
        global _fallback_warned
        if not _fallback_warned:
            _fallback_warned = True
            warnings.warn(f"compiled stepping unavailable, the master steps in Python (same "
                          f"results, slower): {error}", RuntimeWarning, stacklevel=2)
        return PythonExecutor(plan, timed)


_fallback_warned = False


# ---------------------------------------------------------------------------------- the kernel
#: the kernels loaded in this process, by path and by (compiler, source mtime_ns, size)
_loaded: dict = {}


def _fmi_headers() -> Path:
    import fmpy

    for candidate in sorted(Path(fmpy.__file__).parent.rglob("fmi2FunctionTypes.h")):
        if (candidate.parent / "fmi2TypesPlatform.h").is_file():
            return candidate.parent
    raise SteppingUnavailable(f"no fmi2FunctionTypes.h under {Path(fmpy.__file__).parent}")


def kernel_path(cc: str | None = None) -> Path:
    """The compiled kernel, built on first use (gcc, or $CC) and cached under :func:`cache_dir`
    by a hash of the source, the flags and the compiler name, with a manifest beside it; a
    kernel that does not match its manifest (truncated, replaced, not a file) is rebuilt with a
    warning instead of being loaded."""
    cc = cc or os.environ.get("CC") or "gcc"
    source = SOURCE.read_bytes() if SOURCE.is_file() else None
    if source is None:
        raise SteppingUnavailable(f"kernel source {SOURCE} is missing")
    digest = hashlib.sha256(source + " ".join(CFLAGS + [cc, sys.platform]).encode()).hexdigest()
    library = cache_dir() / f"stepping-{digest[:16]}.so"
    if _kernel_damage(library) is None:
        return library
    if shutil.which(cc) is None:
        raise SteppingUnavailable(f"C compiler {cc!r} not found (install gcc, or set CC)")
    headers = _fmi_headers()
    try:
        library.parent.mkdir(parents=True, exist_ok=True)
        with manifest.locked(library.parent / ".stepping.lock"):
            _build_kernel(cc, headers, library)
    except OSError as error:
        raise SteppingUnavailable(f"cannot write the kernel into {library.parent}: {error} "
                                  "(set TIMOSHENKO_COSIM_CACHE to a writable folder)") from None
    return library


def _kernel_manifest(library: Path) -> Path:
    return library.with_name(library.name + ".manifest.json")


def _kernel_damage(library: Path) -> str | None:
    """What is wrong with the cached kernel ``library`` (None: intact); the kernel is small,
    so it is hashed on every use."""
    return manifest.damage(manifest.read(_kernel_manifest(library)), library.parent)


def _build_kernel(cc: str, headers: Path, library: Path) -> None:
    """Compile the kernel into ``library`` and write its manifest, replacing a damaged one
    (with a warning); called under the cache's lock, so a concurrent process (a sweep's
    workers) waits and then finds it intact."""
    exists = os.path.lexists(library)
    problem = _kernel_damage(library) if exists else None
    if exists and problem is None:
        return
    fd, partial = tempfile.mkstemp(prefix=library.stem, suffix=".so.partial", dir=library.parent)
    os.close(fd)
    command = [cc, *CFLAGS, f"-I{headers}", "-o", partial, str(SOURCE), "-lm"]
    completed = subprocess.run(command, capture_output=True, text=True)
    if completed.returncode != 0:
        Path(partial).unlink(missing_ok=True)
        raise SteppingUnavailable(f"compiling {SOURCE.name} failed:\n$ {' '.join(command)}\n"
                                  f"{completed.stdout}{completed.stderr}")
    if problem is not None:
        warnings.warn(f"the cached stepping kernel {library} is damaged ({problem}): "
                      f"rebuilt it", RuntimeWarning, stacklevel=4)
    if exists:
        manifest.remove(library)
    os.replace(partial, library)
    manifest.write_json(_kernel_manifest(library), manifest.describe({library.name: library}))


def load_kernel() -> ctypes.CDLL:
    """The kernel library, bound through ``ctypes.PyDLL`` (the GIL stays held: a pythonfmu FMU
    called from the kernel takes it again at once, cheaply), its struct layout checked."""
    cc = os.environ.get("CC") or "gcc"
    try:  # loaded in this process already from this version of the source: in memory, as built
        status = SOURCE.stat()
        version = (cc, status.st_mtime_ns, status.st_size)
    except OSError:
        version = None
    if version is not None and version in _loaded:
        return _loaded[version]
    path = str(kernel_path(cc))
    if path in _loaded:
        if version is not None:
            _loaded[version] = _loaded[path]
        return _loaded[path]
    try:
        library = ctypes.PyDLL(path)
    except OSError as error:
        raise SteppingUnavailable(f"cannot load {path}: {error}") from None
    library.cosim_struct_size.argtypes, library.cosim_struct_size.restype = [ctypes.c_int], ctypes.c_size_t
    for which, struct in enumerate((_Batch, _Stepper, _Outcome, _Recording, _Observer,
                                    _Correction)):
        if library.cosim_struct_size(which) != ctypes.sizeof(struct):
            raise SteppingUnavailable(f"{path}: struct {struct.__name__} has "
                                      f"{library.cosim_struct_size(which)} bytes in C, "
                                      f"{ctypes.sizeof(struct)} in ctypes")
    library.cosim_free_strings.argtypes = [ctypes.c_void_p, ctypes.c_size_t]
    library.cosim_free_strings.restype = None
    library.cosim_exchange.argtypes = [ctypes.POINTER(_Batch), ctypes.c_int,
                                       ctypes.POINTER(ctypes.c_double), ctypes.c_longlong,
                                       ctypes.POINTER(_Outcome), ctypes.POINTER(ctypes.c_longlong)]
    library.cosim_exchange.restype = ctypes.c_int
    library.cosim_advance.argtypes = [ctypes.POINTER(_Batch), ctypes.c_int,
                                      ctypes.POINTER(_Stepper), ctypes.c_int,
                                      ctypes.POINTER(_Batch), ctypes.c_int,
                                      ctypes.POINTER(_Correction),
                                      ctypes.POINTER(ctypes.c_double), ctypes.c_double,
                                      ctypes.c_double, ctypes.c_longlong, ctypes.c_longlong,
                                      ctypes.POINTER(_Observer), ctypes.POINTER(_Outcome),
                                      ctypes.POINTER(ctypes.c_longlong)]
    library.cosim_advance.restype = ctypes.c_int
    library.cosim_observe.argtypes = [ctypes.POINTER(_Observer), ctypes.POINTER(ctypes.c_double),
                                      ctypes.c_longlong, ctypes.POINTER(_Outcome)]
    library.cosim_observe.restype = ctypes.c_int
    library.cosim_record.argtypes = [ctypes.POINTER(_Recording), ctypes.c_int, ctypes.c_double,
                                     ctypes.c_double, ctypes.c_longlong, ctypes.POINTER(_Outcome)]
    library.cosim_record.restype = ctypes.c_int
    library.cosim_advance_recording.argtypes = [
        ctypes.POINTER(_Batch), ctypes.c_int, ctypes.POINTER(_Stepper), ctypes.c_int,
        ctypes.POINTER(_Batch), ctypes.c_int, ctypes.POINTER(_Correction),
        ctypes.POINTER(ctypes.c_double), ctypes.c_double, ctypes.c_double, ctypes.c_longlong,
        ctypes.c_longlong, ctypes.POINTER(_Recording), ctypes.c_int, ctypes.POINTER(_Observer),
        ctypes.POINTER(_Outcome)]
    library.cosim_advance_recording.restype = ctypes.c_int
    _loaded[path] = library
    if version is not None:
        _loaded[version] = library
    return library

"""The FMI 2.0 co-simulation adapter shared by the project's FMUs.

Every FMU class of the project derives from :class:`CoSimulationSlave`, a thin layer over
pythonfmu's ``Fmi2Slave`` that adds what pythonfmu 0.7 leaves out and what the project's
standards ask for:

* variables carry ``unit``, ``min``, ``max`` and a description; ``<UnitDefinitions>`` are written;
* ``<ModelStructure>`` declares ``<Outputs>`` with their direct input dependencies and the
  ``<InitialUnknowns>``, so ``fmpy validate`` passes and a master can order the blocks;
* the model description is reproducible: no generation date, and a GUID derived from the
  model description's content (building twice from the same sources gives the same file);
* errors never escape into the pythonfmu C wrapper (where any Python exception becomes
  ``fmi2Fatal``): bad parameters, NaN inputs and failures inside a step are logged with status
  ``fmi2Error`` (category ``logStatusError``); the FMU's binary, fmus/status_layer.c, passes
  such messages to the host whatever ``loggingOn`` is and makes the call that logged one
  return ``fmi2Error`` (bad parameters: ``fmi2ExitInitializationMode``; a NaN input: its
  ``fmi2SetReal``); a failure inside a step makes that ``fmi2DoStep`` return ``fmi2Discard``
  with ``fmi2Terminated`` set, and so does every later step of a failed instance;
* a call on a valueReference of another type (``fmi2SetBoolean`` on a Real, ...) is refused
  with no effect, as the C twins do: logged, the call returns ``fmi2Error``;
* the FMU state (get/set/serialize) covers the physics core's full internal state; serialized
  it is data only (``state_format``: magic, version, model identifier, GUID, CRC-32), and bytes
  that are not a state of this FMU are refused, never run;
* the FMI 2.0 co-simulation state machine is followed (``states.py``): a call not allowed in
  the current state is refused, logged at error level naming the call and the state, and has
  no effect: nothing changes (a getter returns NaN / 0 / False / "", doStep ``fmi2Discard``);
* the per-step calls cost little: parameters are kept by name, inputs and outputs in lists in
  declaration order, and each valueReference list a master reads or sets gets a plan, made
  once (a read of consecutive outputs is one slice, a set of consecutive inputs one slice
  assignment).

Subclasses declare their variables with :meth:`add_parameter`, :meth:`add_input` and
:meth:`add_output` and implement :meth:`build_core`, :meth:`compute_outputs`,
:meth:`advance` and :meth:`core_state` / :meth:`restore_core_state`.
"""

from __future__ import annotations

import hashlib
import math
import uuid
from operator import itemgetter
from pathlib import Path
from xml.etree.ElementTree import Element, ParseError, SubElement, iterparse, tostring

from pythonfmu import (Boolean, DefaultExperiment, Fmi2Causality, Fmi2Slave, Fmi2Variability,
                       Integer, Real, String)
from pythonfmu.enums import Fmi2Initial, Fmi2Status

from ..interface import PAPER_EXPERIMENT
from . import state_format
from .states import (ERROR, INITIALIZATION_MODE, INSTANTIATED, STEP_MODE, TERMINATED,
                     refusal)
from .units import UNITS

_NAN = float("nan")

#: how many valueReference lists a slave keeps a read or write plan for (a master uses a few;
#: the cap only bounds the memory if one asks for ever new lists)
_MAX_PLANS = 256

#: the read plan of a list that is not all outputs (an input, a parameter, an unknown
#: valueReference): no groups to bring up to date first, the values are read one by one
_READ_ONE_BY_ONE = ((), None)


class CoSimulationSlave(Fmi2Slave):
    """Base class of the project's co-simulation FMUs (see the module docstring)."""

    author = "timoshenko-cosim"
    version = "0.1.0"
    default_experiment = DefaultExperiment(**PAPER_EXPERIMENT)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._meta: dict[str, dict] = {}
        self._parameter_names: list[str] = []
        self._input_names: list[str] = []
        self._output_names: list[str] = []
        self._parameters: dict[str, object] = {}   # parameter values by name
        self._inputs: list[float] = []     # input values, in declaration order
        self._outputs: list[float] = []    # output values, in declaration order
        self._output_groups: list[str] = []    # the group of each output, same order
        self._group_span: dict[str, slice] = {}    # group -> its outputs' slice of _outputs
        self._parameter_vrs: set[int] = set()
        self._core_stale = True      # parameters changed since the core was built
        self._fresh: set[str] = set()    # output groups computed for the current inputs/state
        self._input_dependent_groups: set[str] = set()
        # vr -> (name, "parameter" / "input" / "output", position in _inputs or _outputs)
        self._real_table: dict[int, tuple[str, str, int | None]] = {}
        self._read_plans: dict[tuple, tuple] = {}    # vrs -> (groups, reader): see get_real
        self._write_plans: dict[tuple, slice | None] = {}    # vrs -> slice: see set_real
        self._failure: str | None = None
        self._time = 0.0
        self._identity: tuple[str, str] | None = None    # see _state_identity
        # the FMI state (states.py), checked by every call; _phase is the state before ERROR,
        # to which fmi2SetFMUstate returns
        self._state = self._phase = INSTANTIATED

    # ------------------------------------------------------------------ declarations
    def _declare(self, name, causality, variability, unit, description, start=None,
                 minimum=None, maximum=None, initial=None, depends_on=None, kind=Real,
                 group=None):
        if kind is Real and unit not in UNITS:
            raise KeyError(f"unit {unit!r} of variable {name!r} is not in fmus._fmi.units.UNITS")
        self._meta[name] = dict(unit=unit if kind is Real else None, min=minimum, max=maximum,
                                depends_on=depends_on)
        if causality == Fmi2Causality.output:
            role, position = "output", len(self._outputs)
            span = self._group_span.get(group)
            if span is not None and span.stop != position:
                raise ValueError(f"output {name!r}: the outputs of group {group!r} must be "
                                 "declared one after the other")
            self._group_span[group] = slice(position if span is None else span.start,
                                            position + 1)
            self._outputs.append(_NAN)
            self._output_groups.append(group)
            if depends_on:
                self._input_dependent_groups.add(group)
            getter = lambda: self._output_value(position)  # noqa: E731
            setter = None
        elif causality == Fmi2Causality.input:
            role, position = "input", len(self._inputs)
            self._inputs.append(float(start))
            getter = lambda: self._inputs[position]  # noqa: E731
            setter = lambda value: self._set_value(name, value, float, position)  # noqa: E731
        else:
            role, position = "parameter", None
            convert = {Real: float, Integer: int, Boolean: bool}[kind]
            self._parameters[name] = convert(start)
            getter = lambda: self._parameters[name]  # noqa: E731
            setter = lambda value: self._set_value(name, value, convert)  # noqa: E731
        variable = kind(name, start=start, causality=causality, variability=variability,
                        description=description, initial=initial, getter=getter, setter=setter)
        self.register_variable(variable, nested=False)
        if kind is Real:
            self._real_table[variable.value_reference] = (name, role, position)
        return variable

    def add_parameter(self, name: str, start, unit: str | None, description: str,
                      minimum: float | None = None, maximum: float | None = None,
                      kind=Real) -> None:
        """Declare a fixed parameter (set before initialization; validated by the core).

        kind  pythonfmu's ``Real``, ``Integer`` or ``Boolean`` (units only on Real, as in FMI 2.0)
        """
        variable = self._declare(name, Fmi2Causality.parameter, Fmi2Variability.fixed, unit,
                                 description, start, minimum, maximum, Fmi2Initial.exact,
                                 kind=kind)
        self._parameter_names.append(name)
        self._parameter_vrs.add(variable.value_reference)

    def add_input(self, name: str, start: float, unit: str, description: str,
                  minimum: float | None = None, maximum: float | None = None) -> None:
        """Declare a continuous real input (the hooks get the inputs as a list in declaration
        order)."""
        self._declare(name, Fmi2Causality.input, Fmi2Variability.continuous, unit,
                      description, start, minimum, maximum)
        self._input_names.append(name)

    def add_output(self, name: str, unit: str, description: str, depends_on=(),
                   minimum: float | None = None, maximum: float | None = None,
                   group: str = "outputs") -> None:
        """Declare a continuous real output.

        depends_on  the inputs it depends on directly (at the same communication point)
        group       outputs computed together by one :meth:`compute_outputs` call, only when
                    one of them is read (so costly diagnostics cost nothing unless recorded);
                    the outputs of a group are declared one after the other
        """
        self._declare(name, Fmi2Causality.output, Fmi2Variability.continuous, unit, description,
                      None, minimum, maximum, Fmi2Initial.calculated, tuple(depends_on),
                      group=group)
        self._output_names.append(name)

    # ------------------------------------------------------------------ hooks for subclasses
    def build_core(self, parameters: dict[str, object]) -> None:
        """Validate the parameters (values by name) and (re)build the physics core. Raise
        ValueError on bad input."""
        raise NotImplementedError

    def compute_outputs(self, time: float, inputs: list[float], group: str):
        """The values of the outputs of ``group``, in their declaration order, from the core's
        state and the current ``inputs`` (in declaration order; no state change)."""
        raise NotImplementedError

    def advance(self, time: float, step_size: float, inputs: list[float]) -> None:
        """Advance the core from ``time`` by ``step_size`` with the current ``inputs`` (in
        declaration order)."""
        raise NotImplementedError

    def core_state(self):
        """A copy of everything in the core that evolves, as a flat sequence of floats."""
        raise NotImplementedError

    def restore_core_state(self, state) -> None:
        raise NotImplementedError

    # ------------------------------------------------------------------ error handling
    def _fail(self, message: str) -> None:
        """Record a failure: logged now with status error; the next doStep returns discard."""
        if self._failure is None:
            self._failure = message
        self.log(message, Fmi2Status.error)

    def _set_value(self, name: str, value, convert=float, input_position=None) -> None:
        """The typed setter of a parameter, or of the input at ``input_position``."""
        try:
            value = convert(value)
        except (TypeError, ValueError, OverflowError):
            self._fail(f"{self.instance_name}: {name} = {value!r} is not a valid {convert.__name__}")
            return
        if convert is float and not math.isfinite(value):
            self._reject_non_finite(name, value)
        if input_position is None:
            self._parameters[name] = value
        else:
            self._inputs[input_position] = value

    def _reject_non_finite(self, name: str, value: float) -> None:
        self._fail(f"{self.instance_name}: {name} = {value} is not a finite number "
                   f"(t = {self._time:.9g} s); allowed: any finite real")

    def _reject_output(self, name: str) -> None:
        self._fail(f"{self.instance_name}: {name} is an output and cannot be set")

    def _accept_parameter(self, name: str) -> bool:
        """A parameter may be set before initialization (the core is rebuilt lazily); after
        it, fixed parameters are frozen: the set is refused and logged."""
        if self._phase >= STEP_MODE:
            self._fail(f"{self.instance_name}: {name} is a fixed parameter: it can only be set "
                       "before initialization")
            return False
        self._core_stale = True
        return True

    def _ensure_core(self) -> bool:
        if self._core_stale:
            try:
                self.build_core(self._parameters)
            except ValueError as error:
                self._fail(f"{self.instance_name}: invalid parameter: {error}")
                return False
            except Exception as error:  # never let an exception reach the C wrapper
                self._fail(f"{self.instance_name}: building the model failed: "
                           f"{type(error).__name__}: {error}")
                return False
            self._core_stale = False
            self._fresh.clear()
        return True

    def _refresh(self, group: str) -> None:
        """Compute the outputs of ``group`` for the current inputs and state, if possible."""
        if self._failure is None and self._ensure_core():
            try:
                values = self.compute_outputs(self._time, self._inputs, group)
                span = self._group_span[group]
                if len(values) != span.stop - span.start:  # would shift the outputs after it
                    raise RuntimeError(f"{len(values)} values for the "
                                       f"{span.stop - span.start} outputs of group {group!r}")
                self._outputs[span] = values
                self._fresh.add(group)
            except ValueError as error:
                self._fail(f"{self.instance_name}: t = {self._time:.9g} s: {error}")
            except Exception as error:
                self._fail(f"{self.instance_name}: computing the outputs failed at "
                           f"t = {self._time:.9g} s: {type(error).__name__}: {error}")

    def _output_value(self, position: int) -> float:
        group = self._output_groups[position]
        if group not in self._fresh:
            self._refresh(group)
        return self._outputs[position]

    def _inputs_changed(self) -> None:
        if self._core_stale:
            self._fresh.clear()
        else:  # outputs that do not depend on inputs stay valid until the next step
            self._fresh -= self._input_dependent_groups

    # ------------------------------------------------------------------ FMI entry points
    def get_real(self, vrs):
        # The hot path of every communication step. A master reads the same few lists every
        # step: each list's plan, made once, names the output groups to bring up to date and
        # picks the values out of _outputs (one slice for consecutive outputs).
        if self._state == INSTANTIATED:
            return self._refuse_in_state("fmi2GetReal", [_NAN] * len(vrs))
        key = tuple(vrs)
        try:
            groups, read = self._read_plans[key]
        except KeyError:
            groups, read = self._plan_read(key)
        if read is None:
            return self._get_real_one_by_one(vrs)
        fresh = self._fresh
        for group in groups:
            if group not in fresh:
                self._refresh(group)
        return read(self._outputs)

    def _plan_read(self, vrs: tuple) -> tuple:
        """(the groups of the outputs ``vrs``, in the order they are first read; a function of
        _outputs that returns their values), or _READ_ONE_BY_ONE when ``vrs`` is not all outputs."""
        positions = self._positions(vrs, "output")
        if not positions:
            plan = _READ_ONE_BY_ONE
        else:
            groups = tuple(dict.fromkeys(self._output_groups[p] for p in positions))
            span = _as_slice(positions)
            if span is not None:
                plan = (groups, itemgetter(span))
            else:
                pick = itemgetter(*positions)  # at least two positions: returns a tuple
                plan = (groups, lambda outputs: list(pick(outputs)))
        if len(self._read_plans) < _MAX_PLANS:
            self._read_plans[vrs] = plan
        return plan

    def _get_real_one_by_one(self, vrs):
        """get_real of any list: outputs, inputs and parameters, each output group brought up
        to date when first read; an unknown valueReference is refused."""
        table, parameters, inputs = self._real_table, self._parameters, self._inputs
        outputs, output_groups, fresh = self._outputs, self._output_groups, self._fresh
        result = []
        try:
            for vr in vrs:
                name, role, position = table[vr]
                if role == "output":
                    group = output_groups[position]
                    if group not in fresh:
                        self._refresh(group)
                    result.append(outputs[position])
                elif role == "input":
                    result.append(inputs[position])
                else:
                    result.append(parameters[name])
        except KeyError as error:
            return self._refuse_variable("fmi2GetReal", error.args[0], Real, [_NAN] * len(vrs))
        return result

    def set_real(self, vrs, values):
        # The hot path of every communication step: a list of consecutive inputs with finite
        # values is one slice assignment; anything else is checked value by value.
        if self._state > STEP_MODE:  # terminated or error
            return self._refuse_in_state("fmi2SetReal")
        key = tuple(vrs)
        try:
            span = self._write_plans[key]
        except KeyError:
            span = self._plan_write(key)
        if span is not None and len(values) == len(key):
            total = sum(values, 0.0)
            if total - total == 0.0:  # all finite: NaN and inf propagate into the sum
                self._inputs[span] = values
                self._inputs_changed()
                return
        self._set_real_one_by_one(vrs, values)

    def _plan_write(self, vrs: tuple) -> slice | None:
        """The slice of _inputs that ``vrs`` are, if they are consecutive inputs; else None."""
        positions = self._positions(vrs, "input")
        span = _as_slice(positions) if positions else None
        if len(self._write_plans) < _MAX_PLANS:
            self._write_plans[vrs] = span
        return span

    def _set_real_one_by_one(self, vrs, values):
        """set_real of any list: a NaN or infinite value is logged (and stored), outputs,
        unknown valueReferences and frozen parameters are refused, the others set."""
        table, inputs = self._real_table, self._inputs
        for vr, value in zip(vrs, values):
            entry = table.get(vr)
            if entry is None:
                self._refuse_variable("fmi2SetReal", vr, Real)
                continue
            name, role, position = entry
            if role == "output":
                self._reject_output(name)
                continue
            if value - value != 0.0:  # NaN or infinite
                self._reject_non_finite(name, value)
            if role == "input":
                inputs[position] = value
            elif self._accept_parameter(name):
                self._parameters[name] = value
        self._inputs_changed()

    def _positions(self, vrs, role: str) -> list[int] | None:
        """The positions in _inputs or _outputs of ``vrs`` if all are Real variables of
        ``role`` ("input" or "output"), else None."""
        positions = []
        for vr in vrs:
            entry = self._real_table.get(vr)
            if entry is None or entry[1] != role:
                return None
            positions.append(entry[2])
        return positions

    def set_integer(self, vrs, values):
        self._set_values(vrs, values, Integer, "fmi2SetInteger")

    def set_boolean(self, vrs, values):
        self._set_values(vrs, values, Boolean, "fmi2SetBoolean")

    def set_string(self, vrs, values):
        self._set_values(vrs, values, String, "fmi2SetString")

    def get_integer(self, vrs):
        return self._get_typed(vrs, Integer, int, 0, "fmi2GetInteger")

    def get_boolean(self, vrs):
        return self._get_typed(vrs, Boolean, bool, False, "fmi2GetBoolean")

    def get_string(self, vrs):
        return self._get_typed(vrs, String, str, "", "fmi2GetString")

    def _get_typed(self, vrs, kind, convert, default, call):
        """Values of non-Real variables; a valueReference of another type (or of none) is
        refused, never raised."""
        if self._state == INSTANTIATED:
            return self._refuse_in_state(call, [default] * len(vrs))
        result = []
        for vr in vrs:
            variable = self.vars.get(vr)
            if type(variable) is not kind:
                return self._refuse_variable(call, vr, kind, [default] * len(vrs))
            result.append(convert(variable.getter()))
        return result

    def _refuse_variable(self, call: str, vr, kind, result=None):
        """``vr`` is not the valueReference of a variable of type ``kind`` (pythonfmu's Real,
        Integer, Boolean or String), the only type ``call`` reads or sets: logged at error
        level (the call returns fmi2Error, see fmus/status_layer.c) and refused with no effect,
        as the C twins do; ``result`` is returned."""
        article = "an" if kind is Integer else "a"
        self.log(f"{self.instance_name}: {call}: {vr} is not the value reference of {article} "
                 f"{kind.__name__} variable", Fmi2Status.error)
        return result

    def _refuse(self, call: str, reason: str, result=None):
        """A call the FMU cannot serve: logged as an error (the next doStep discards), and a
        harmless result returned, since pythonfmu turns any exception into fmi2Fatal and, when
        the instance is freed after that, a crash of the host process."""
        self._fail(f"{self.instance_name}: {call}: {reason}")
        return result

    def _refuse_in_state(self, call: str, result=None):
        """``call`` is not allowed in the current state: logged at error level and refused with
        no effect (the state, every value and the failure record stay as they were: the
        instance goes on as if the call had not been made); ``result`` is returned."""
        self.log(f"{self.instance_name}: {refusal(call, self._state)}", Fmi2Status.error)
        return result

    def _allowed(self, call: str, states) -> bool:
        """Whether ``call`` may run in the current state (one of ``states``); refused if not."""
        if self._state in states:
            return True
        self._refuse_in_state(call)
        return False

    def _set_values(self, vrs, values, kind, call):
        """Set parameters of type ``kind`` (pythonfmu's Integer, Boolean or String); a
        valueReference of another type is refused. A parameter change rebuilds the core
        lazily."""
        if self._state > STEP_MODE:  # terminated or error
            return self._refuse_in_state(call)
        for vr, value in zip(vrs, values):
            variable = self.vars.get(vr)
            if type(variable) is not kind:  # e.g. fmi2SetBoolean on M would set M = 1.0
                self._refuse_variable(call, vr, kind)
                continue
            if variable.setter is None:
                self._reject_output(variable.name)
                continue
            if vr in self._parameter_vrs and not self._accept_parameter(variable.name):
                continue
            variable.setter(value)
        self._fresh.clear()

    def setup_experiment(self, start_time, stop_time, tolerance):
        if self._allowed("fmi2SetupExperiment", (INSTANTIATED,)):
            self._time = float(start_time)

    def enter_initialization_mode(self):
        if self._allowed("fmi2EnterInitializationMode", (INSTANTIATED,)):
            self._state = self._phase = INITIALIZATION_MODE

    def exit_initialization_mode(self):
        if self._allowed("fmi2ExitInitializationMode", (INITIALIZATION_MODE,)):
            if self._ensure_core():
                self._state = self._phase = STEP_MODE
            else:  # logged: this call returns fmi2Error; only terminate, reset, a state, ...
                self._state = ERROR

    def terminate(self):
        # ERROR: a failure was reported by fmi2Discard, after which the standard allows it
        if self._allowed("fmi2Terminate", (STEP_MODE, ERROR)):
            self._state = self._phase = TERMINATED

    def do_step(self, current_time, step_size):
        if self._state != STEP_MODE:
            self._refuse_in_state("fmi2DoStep")
            return False
        if not step_size > 0.0:
            self._fail(f"{self.instance_name}: communication step size = {step_size!r} s at "
                       f"t = {current_time:.9g} s is out of range: must be > 0")
        if self._failure is None and self._ensure_core():
            try:
                self.advance(current_time, step_size, self._inputs)
                self._time = current_time + step_size
                self._fresh.clear()
                return True
            except Exception as error:
                self._fail(f"{self.instance_name}: doStep from t = {current_time:.9g} s "
                           f"(step {step_size:.9g} s) failed: {error}")
        self.log(f"{self.instance_name}: cannot continue: {self._failure}", Fmi2Status.error)
        self._state = ERROR  # reported: from now on the standard's state after a failed step
        return False

    # ------------------------------------------------------------------ FMU state
    # In memory a state is a dict (_STATE_KEYS); serialized, the bytes of fmus/_fmi/state_format
    # (never a pickle: a crafted state must not run code). pythonfmu 0.7 calls the (de)serializer
    # on the class, not the instance, and turns an exception into fmi2Fatal: bytes that do not
    # decode become a _RefusedState, which fmi2SetFMUstate refuses (logged at error level, the
    # FMU's state unchanged, the next doStep discards).
    def _get_fmu_state(self):
        model_identifier, guid = self._state_identity()
        return {
            "model_identifier": model_identifier,
            "guid": guid,
            "parameters": dict(self._parameters),
            "inputs": list(self._inputs),
            "time": self._time,
            "failure": self._failure,
            "core": None if self._core_stale else self.core_state(),
        }

    def _set_fmu_state(self, state):
        problem = self._state_problem(state)
        if problem is not None:
            self._refuse("fmi2SetFMUstate", f"state refused, the FMU's state is unchanged: {problem}")
            return
        previous = self._get_fmu_state()
        try:
            self._apply_fmu_state(state)
            self._state = self._phase  # out of error; a failure restored discards the next doStep
        except Exception as error:  # a core that rejects the values: back to where it was
            try:
                self._apply_fmu_state(previous)
            except Exception:  # never let an exception reach the C wrapper
                self._core_stale = True
            self._refuse("fmi2SetFMUstate", "state refused, the FMU's state is unchanged: its "
                         f"parameters or core state do not fit: {type(error).__name__}: {error}")

    def _apply_fmu_state(self, state) -> None:
        # the same parameters on a live core: its state restored into it, not a core built
        # anew (the arm's grid costs ~1 ms; a master rolling back every step sets it often)
        keep_core = (not self._core_stale and state["core"] is not None
                     and state["parameters"] == self._parameters)
        self._parameters = dict(state["parameters"])
        self._inputs = list(state["inputs"])
        self._time = state["time"]
        self._failure = state["failure"]
        self._core_stale = True
        self._fresh.clear()
        if state["core"] is not None:
            if not keep_core:
                self.build_core(self._parameters)  # raises on bad parameters: the caller restores
            self._core_stale = False
            self.restore_core_state(state["core"])

    def _state_problem(self, state) -> str | None:
        """Why ``state`` cannot be applied to this instance, or None if it can."""
        if isinstance(state, _RefusedState):
            return f"fmi2DeSerializeFMUstate could not read it: {state.reason}"
        if not isinstance(state, dict) or set(state) != _STATE_KEYS:
            return "not a state of this FMU"
        own = self._state_identity()
        theirs = (state["model_identifier"], state["guid"])
        if theirs != own:
            return (f"it is a state of {theirs[0]} with GUID {theirs[1]!r}; this FMU is "
                    f"{own[0]} with GUID {own[1]!r}")
        parameters = state["parameters"]
        if not isinstance(parameters, dict) or set(parameters) != set(self._parameters):
            return "its parameters are not this FMU's parameters"
        for name, value in parameters.items():
            if _kind(value) is not _kind(self._parameters[name]):
                return (f"parameter {name} = {value!r} is not a "
                        f"{_kind(self._parameters[name]).__name__}")
        inputs = state["inputs"]
        if (not isinstance(inputs, list) or len(inputs) != len(self._inputs)
                or not all(_kind(value) is float for value in inputs)):
            return f"inputs must be {len(self._inputs)} floats"
        if _kind(state["time"]) is not float or not math.isfinite(state["time"]):
            return f"time = {state['time']!r} is not a finite float"
        if state["failure"] is not None and not isinstance(state["failure"], str):
            return "failure must be text or none"
        return None    # the core checks its own state (restore_core_state)

    def _state_identity(self) -> tuple[str, str]:
        """(model identifier, GUID) of this FMU, from its modelDescription.xml (beside the
        resources folder pythonfmu was given); outside an extracted FMU, (class name, "")."""
        if self._identity is None:
            self._identity = _identity_from_description(self.resources, type(self).__name__)
        return self._identity

    @staticmethod
    def _fmu_state_to_bytes(state) -> bytes:
        # called by pythonfmu on the class: nothing to log to. A refused state (or one that
        # cannot be encoded, which _get_fmu_state never makes) serializes to no bytes, which
        # fmi2DeSerializeFMUstate refuses in turn.
        if isinstance(state, dict) and set(state) == _STATE_KEYS:
            fields = {"time": state["time"], "failure": state["failure"],
                      "inputs": state["inputs"], "core": state["core"]}
            fields.update((_PARAMETER + name, value) for name, value in state["parameters"].items())
            try:
                return state_format.encode(state["model_identifier"], state["guid"], fields)
            except (state_format.StateFormatError, TypeError, ValueError):
                pass
        return b""

    @staticmethod
    def _fmu_state_from_bytes(data: bytes):
        # called by pythonfmu on the class; must never raise (that would be fmi2Fatal)
        try:
            decoded = state_format.decode(data)
            fields = dict(decoded.fields)
            parameters = {name[len(_PARAMETER):]: fields.pop(name) for name in list(fields)
                          if name.startswith(_PARAMETER)}
            if set(fields) != {"time", "failure", "inputs", "core"}:
                return _RefusedState(f"fields {sorted(fields)}: must be core, failure, inputs, "
                                     f"time and {_PARAMETER}<name> for each parameter")
            return dict(fields, parameters=parameters, model_identifier=decoded.model_identifier,
                        guid=decoded.guid)
        except state_format.StateFormatError as error:
            return _RefusedState(str(error))
        except Exception as error:
            return _RefusedState(f"{type(error).__name__}: {error}")

    # ------------------------------------------------------------------ model description
    def to_xml(self, model_options=dict()) -> Element:
        # pythonfmu reads the start values through get_real, which FMI 2.0 refuses before
        # initialization: the build reads them as in initialization mode
        state, self._state = self._state, INITIALIZATION_MODE
        try:
            root = super().to_xml(model_options)
        finally:
            self._state = state
        root.attrib.pop("generationDateAndTime", None)

        variables = list(self.vars.values())
        index_of = {v.name: i + 1 for i, v in enumerate(variables)}
        by_name = {v.name: v for v in variables}
        for element in root.find("ModelVariables"):
            meta = self._meta.get(element.get("name"))
            if meta is None:
                continue
            typed = element[0]  # the <Real>, <Integer> or <Boolean> child
            if typed.tag == "Real" and typed.get("start") is not None:
                # the shortest literal that reads back as the default exactly (pythonfmu's 16
                # digits miss some doubles, e.g. pi/3 + 0.1, by an ulp)
                typed.set("start", repr(float(by_name[element.get("name")].start)))
            if meta["unit"] is not None:
                typed.set("unit", meta["unit"])
            for key in ("min", "max"):
                if meta[key] is not None:
                    typed.set(key, f"{meta[key]:.16g}" if typed.tag == "Real" else str(int(meta[key])))

        # UnitDefinitions follow CoSimulation in the schema's element order.
        used_units = sorted({m["unit"] for m in self._meta.values() if m["unit"] is not None})
        unit_definitions = Element("UnitDefinitions")
        for name in used_units:
            unit = SubElement(unit_definitions, "Unit", name=name)
            SubElement(unit, "BaseUnit", {k: str(v) for k, v in UNITS[name].items()})
        position = list(root).index(root.find("CoSimulation")) + 1
        root.insert(position, unit_definitions)

        structure = root.find("ModelStructure")
        for child in list(structure):
            structure.remove(child)
        outputs = [n for n in self._output_names]
        if outputs:
            outputs_node = SubElement(structure, "Outputs")
            for name in outputs:
                depends_on = self._meta[name]["depends_on"]
                attrib = {"index": str(index_of[name]),
                          "dependencies": " ".join(str(index_of[d]) for d in depends_on)}
                if depends_on:
                    attrib["dependenciesKind"] = " ".join("dependent" for _ in depends_on)
                SubElement(outputs_node, "Unknown", attrib)
            initial_node = SubElement(structure, "InitialUnknowns")
            for name in outputs:
                SubElement(initial_node, "Unknown", {"index": str(index_of[name])})

        # Reproducible GUID: a hash of the description itself (with the GUID blanked).
        root.set("guid", "")
        digest = hashlib.sha256(tostring(root, "UTF-8")).hexdigest()
        root.set("guid", "{%s}" % uuid.UUID(digest[:32]))
        return root


_STATE_KEYS = frozenset({"model_identifier", "guid", "parameters", "inputs", "time", "failure",
                         "core"})
_PARAMETER = "parameters/"    # the serialized field name of a parameter: this prefix and its name


def _kind(value):
    """bool, int or float: the kind of a parameter, input or time value; None for anything else."""
    for kind in (bool, int, float):
        if isinstance(value, kind):
            return kind
    return None


class _RefusedState:
    """What fmi2DeSerializeFMUstate gives for bytes it cannot read: fmi2SetFMUstate refuses it."""

    def __init__(self, reason: str):
        self.reason = reason


def _identity_from_description(resources: str | None, fallback_identifier: str) -> tuple[str, str]:
    """(CoSimulation modelIdentifier, guid) of ``<resources>/../modelDescription.xml``, or
    (``fallback_identifier``, "") if there is none or it cannot be read."""
    if resources:
        try:
            guid = None
            path = Path(resources).parent / "modelDescription.xml"
            for _, element in iterparse(path, events=("start",)):
                if guid is None:
                    guid = element.get("guid", "")
                if element.tag == "CoSimulation":
                    return element.get("modelIdentifier", fallback_identifier), guid
        except (OSError, ParseError):
            pass
    return fallback_identifier, ""


def _as_slice(positions: list[int]) -> slice | None:
    """The slice that ``positions`` (not empty) cover if they are consecutive and ascending."""
    first = positions[0]
    if positions == list(range(first, first + len(positions))):
        return slice(first, first + len(positions))
    return None

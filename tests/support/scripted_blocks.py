"""Stand-in blocks for the master's executors and algorithms, shared by their tests: FMUs with
C-callable fmi2GetReal/SetReal/DoStep that log every call, and a three-block loop of them."""

from __future__ import annotations

import ctypes
from types import SimpleNamespace

from orchestration.master.stepping import SteppingUnavailable, load_kernel
from orchestration.system.description import Component, Connection, SystemDescription

try:
    load_kernel()
    HAVE_KERNEL = True
except SteppingUnavailable:
    HAVE_KERNEL = False

_GET = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_void_p, ctypes.POINTER(ctypes.c_uint),
                        ctypes.c_size_t, ctypes.POINTER(ctypes.c_double))
_SET = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_void_p, ctypes.POINTER(ctypes.c_uint),
                        ctypes.c_size_t, ctypes.POINTER(ctypes.c_double))
_STEP = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_void_p, ctypes.c_double, ctypes.c_double,
                         ctypes.c_int)


class ScriptedBlock:
    """A stand-in FMU with C-callable fmi2GetReal/SetReal/DoStep that logs every call.

    Its outputs (valueReferences 0..n_out-1) are ``gain * (steps taken) + input sum``; it
    returns ``status`` from the doStep numbered ``fail_step`` and NaN from the get after
    ``nan_after`` steps (only for output ``nan_only`` where given).
    """

    def __init__(self, name, handle, log, n_out=1, n_in=1, gain=1.0, fail_step=None,
                 status=3, nan_after=None, nan_only=None):
        self.name, self.log, self.gain = name, log, gain
        self.steps, self.inputs = 0, [0.0] * n_in
        self.fail_step, self.status, self.nan_after = fail_step, status, nan_after
        self.nan_only = nan_only
        self.variables = {
            **{f"y{i}": SimpleNamespace(valueReference=i, type="Real") for i in range(n_out)},
            **{f"u{i}": SimpleNamespace(valueReference=100 + i, type="Real") for i in range(n_in)}}
        callbacks = dict(fmi2GetReal=_GET(self._get), fmi2SetReal=_SET(self._set),
                         fmi2DoStep=_STEP(self._step))
        # no _handle on the "dll": raw_function falls back to the callbacks themselves
        self.fmu = SimpleNamespace(component=handle, _functions=callbacks,
                                   dll=SimpleNamespace(**callbacks))
        self.md = SimpleNamespace(coSimulation=SimpleNamespace(modelIdentifier=name))

    def _get(self, component, vrs, n, values):
        nan = self.nan_after is not None and self.steps >= self.nan_after
        for i in range(n):
            values[i] = (float("nan") if nan and self.nan_only in (None, vrs[i])
                         else self.gain * self.steps + sum(self.inputs) + vrs[i])
        self.log.append((self.name, "get", tuple(vrs[i] for i in range(n))))
        return 0

    def _set(self, component, vrs, n, values):
        for i in range(n):
            self.inputs[vrs[i] - 100] = values[i]
        self.log.append((self.name, "set", tuple(values[i] for i in range(n))))
        return 0

    def _step(self, component, time, step_size, no_prior):
        self.log.append((self.name, "doStep", time, step_size))
        self.steps += 1
        if self.fail_step is not None and self.steps == self.fail_step:
            return self.status
        return 1 if self.steps % 3 == 0 else 0  # a warning now and then: not a failure


class EchoBlock(ScriptedBlock):
    """A ScriptedBlock (C-callable fmi2GetReal/SetReal/DoStep that log
    every call) with one input u0 and one output y0 = the steps taken (``counter``) or y0 = u0
    (a direct feedthrough)."""

    def __init__(self, name, handle, log, counter):
        super().__init__(name, handle, log)
        self.counter = counter

    def _get(self, component, vrs, n, values):
        values[0] = float(self.steps) if self.counter else self.inputs[0]
        return 0


_GET_STATE = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_void_p, ctypes.POINTER(ctypes.c_void_p))
_SET_STATE = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_void_p, ctypes.c_void_p)


class RollingEcho(EchoBlock):
    """An EchoBlock that gets, sets and frees its state (steps taken and inputs) through
    C-callable fmi2Get/Set/FreeFMUstate, logging each; its fmi2SetFMUstate returns
    ``refuse_set`` (a status) at its first call where given."""

    def __init__(self, *args, refuse_set=None):
        super().__init__(*args)
        self.saved, self.refuse_set = {}, refuse_set
        self._callbacks = dict(fmi2GetFMUstate=_GET_STATE(self._get_state),
                               fmi2SetFMUstate=_SET_STATE(self._set_state),
                               fmi2FreeFMUstate=_GET_STATE(self._free_state))
        self.fmu._functions.update(self._callbacks)
        for name, function in self._callbacks.items():
            setattr(self.fmu.dll, name, function)

    def _get_state(self, component, state):
        handle = len(self.saved) + 1 + 100 * len(self.log)  # a fresh non-NULL handle
        self.saved[handle] = (self.steps, list(self.inputs))
        state[0] = handle
        self.log.append((self.name, "getState"))
        return 0

    def _set_state(self, component, state):
        self.log.append((self.name, "setState"))
        if self.refuse_set is not None:
            return self.refuse_set
        self.steps, inputs = self.saved[state]
        self.inputs = list(inputs)
        return 0

    def _free_state(self, component, state):
        del self.saved[state[0]]
        state[0] = None
        self.log.append((self.name, "freeState"))
        return 0


class IntegratingEcho(RollingEcho):
    """A RollingEcho whose output y0 = x integrates its input over each step, x += h * u0
    (the input held over the step, as an FMU's is): a predicted and a corrected step differ
    where the input changes, as a plant's state does. Its state is (x, steps, inputs)."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.x = 0.0

    def _get(self, component, vrs, n, values):
        values[0] = self.x
        return 0

    def _step(self, component, time, step_size, no_prior):
        self.x += step_size * self.inputs[0]
        return super()._step(component, time, step_size, no_prior)

    def _get_state(self, component, state):
        status = super()._get_state(component, state)
        self.saved[state[0]] = (self.saved[state[0]], self.x)
        return status

    def _set_state(self, component, state):
        if self.refuse_set is None:
            saved, self.x = self.saved[state]
            self.log.append((self.name, "setState"))
            self.steps, self.inputs = saved[0], list(saved[1])
            return 0
        return super()._set_state(component, state)


def _model_description(feedthrough: bool):
    """What the algorithms read of a model description: the variables' causalities and the
    outputs' direct dependencies."""
    u = SimpleNamespace(name="u0", causality="input")
    y = SimpleNamespace(name="y0", causality="output")
    return SimpleNamespace(modelVariables=[u, y], outputs=[
        SimpleNamespace(variable=y, dependencies=[u] if feedthrough else [])])


def echo_loop():
    """plant.y0 -> controller.u0, controller.y0 -> actuator.u0, actuator.y0 -> plant.u0"""
    names = ("plant", "controller", "actuator")
    system = SystemDescription(
        name="echo", components=[Component(name, f"{name}.fmu") for name in names],
        connections=[Connection(a, "y0", b, "u0") for a, b in zip(names, names[1:] + names[:1])])
    descriptions = {name: _model_description(feedthrough=name != "plant") for name in names}
    return system, descriptions

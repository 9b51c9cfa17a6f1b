"""A small FMI 2.0 co-simulation test harness over fmpy's ``FMU2Slave``.

    with FMUInstance(fmu_path) as fmu:
        fmu.set({"tip_force_slope": 2.0})         # typed by the model description
        fmu.initialize(start_time=0.0)             # setup + enter + exit initialization
        fmu.set({"tip_force_command": 1.0})
        tau, = fmu.get(["tip_force"])
        fmu.do_step(0.0, 0.01)
        state = fmu.get_state(); ...; fmu.set_state(state); fmu.free_state(state)
        fmu.messages                               # [(status, category, text), ...]

Each FMU file is extracted once per process (the unzipped folders are shared by every
instance of it). Instances are created with ``loggingOn=True`` and a logger that collects
the FMU's messages; pythonfmu delivers messages only to instances created that way.
"""

from __future__ import annotations

import atexit
import itertools
import os
import shutil
from ctypes import byref
from pathlib import Path

from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (FMU2Slave, fmi2Terminated, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                       fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)
from fmpy import calloc, free

__all__ = ["FMUInstance", "FMICallException", "model_description", "started", "entered",
           "refused_then_discards", "STATUS_DISCARD", "STATUS_ERROR"]

STATUS_DISCARD = 2
STATUS_ERROR = 3

_extracted: dict[str, tuple[str, object]] = {}   # fmu path -> (unzip dir, model description)
_instance_counter = itertools.count(1)


def _cleanup():
    for unzipdir, _ in _extracted.values():
        shutil.rmtree(unzipdir, ignore_errors=True)


atexit.register(_cleanup)


def _extract(fmu_path) -> tuple[str, object]:
    key = str(Path(fmu_path).resolve())
    if key not in _extracted:
        _extracted[key] = (extract(key), read_model_description(key))
    return _extracted[key]


def model_description(fmu_path):
    """The (cached) fmpy model description of ``fmu_path``."""
    return _extract(fmu_path)[1]


class FMUInstance:
    """One co-simulation instance of an FMU, with typed name-based access and collected logs."""

    def __init__(self, fmu_path, instance_name: str | None = None, logging_on: bool = True):
        self.path = Path(fmu_path)
        unzipdir, self.md = _extract(fmu_path)
        self.variables = {v.name: v for v in self.md.modelVariables}
        self.messages: list[tuple[int, str, str]] = []
        self.name = instance_name or f"{self.md.coSimulation.modelIdentifier}_{next(_instance_counter)}"

        def logger(_env, _instance, status, category, message):
            self.messages.append((status, (category or b"").decode(errors="replace"),
                                  (message or b"").decode(errors="replace")))

        # the ctypes objects must stay alive as long as the instance: keep references
        self._callbacks = fmi2CallbackFunctions()
        self._callbacks.logger = fmi2CallbackLoggerTYPE(logger)
        self._callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        self._callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        try:  # formats printf-style messages natively, as fmpy.simulation does
            from fmpy.logging import addLoggerProxy
            addLoggerProxy(byref(self._callbacks))
        except Exception:  # pragma: no cover - the raw message still arrives
            pass

        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=unzipdir,
                             modelIdentifier=self.md.coSimulation.modelIdentifier,
                             instanceName=self.name)
        self.fmu.instantiate(callbacks=self._callbacks, loggingOn=logging_on)
        self._alive = True
        self._initialized = False    # fmi2ExitInitializationMode returned fmi2OK

    # ------------------------------------------------------------------ values by name
    def _by_type(self, names):
        groups: dict[str, list] = {}
        for position, name in enumerate(names):
            variable = self.variables[name]
            groups.setdefault(variable.type, []).append((position, variable.valueReference))
        return groups

    def set(self, values: dict) -> None:
        """Set variables by name; the type (Real/Integer/Boolean) comes from the model description."""
        names = list(values)
        setters = {"Real": (self.fmu.setReal, float), "Integer": (self.fmu.setInteger, int),
                   "Boolean": (self.fmu.setBoolean, bool)}
        for kind, entries in self._by_type(names).items():
            setter, convert = setters[kind]
            setter([vr for _, vr in entries], [convert(values[names[p]]) for p, _ in entries])

    def get(self, names) -> list:
        """Values of the variables ``names`` (a list, in the same order)."""
        names = list(names)
        result = [None] * len(names)
        getters = {"Real": self.fmu.getReal, "Integer": self.fmu.getInteger,
                   "Boolean": self.fmu.getBoolean}
        for kind, entries in self._by_type(names).items():
            for (position, _), value in zip(entries, getters[kind]([vr for _, vr in entries])):
                result[position] = value
        return result

    # ------------------------------------------------------------------ life cycle
    def setup(self, start_time: float = 0.0, stop_time: float | None = None) -> None:
        self.fmu.setupExperiment(startTime=start_time, stopTime=stop_time)

    def enter_initialization(self) -> None:
        self.fmu.enterInitializationMode()

    def exit_initialization(self) -> None:
        self.fmu.exitInitializationMode()
        self._initialized = True

    def initialize(self, start_time: float = 0.0, parameters: dict | None = None) -> None:
        """setupExperiment, enterInitializationMode, set ``parameters``, exitInitializationMode."""
        self.setup(start_time)
        self.enter_initialization()
        if parameters:
            self.set(parameters)
        self.exit_initialization()

    def do_step(self, t: float, h: float) -> None:
        """fmi2DoStep; raises FMICallException (``.status``) on discard/error/fatal."""
        self.fmu.doStep(t, h)

    def get_state(self):
        return self.fmu.getFMUstate()

    def set_state(self, state) -> None:
        self.fmu.setFMUstate(state)

    def free_state(self, state) -> None:
        self.fmu.freeFMUstate(state)

    def serialize(self, state) -> bytes:
        return self.fmu.serializeFMUstate(state)

    def deserialize(self, data: bytes):
        return self.fmu.deSerializeFMUstate(data)

    def errors(self) -> list[str]:
        """Texts of the collected messages with status error (or worse)."""
        return [text for status, _, text in self.messages if status >= STATUS_ERROR]

    def terminate(self) -> None:
        self.fmu.terminate()

    def free(self) -> None:
        if self._alive:
            self._alive = False
            self.fmu.freeInstance()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        try:  # FMI 2.0 allows fmi2Terminate after initialization only, and not after an error
            if exc[0] is None and self._alive and self._initialized and not self.errors():
                self.terminate()
        finally:
            self.free()
        return False



def entered(fmu, start_time: float = 0.0) -> FMUInstance:
    """A new instance of ``fmu`` in initialization mode (set up at ``start_time``)."""
    instance = FMUInstance(fmu)
    instance.setup(start_time)
    instance.enter_initialization()
    return instance


def refused_then_discards(instance, call, t: float, h: float) -> list[tuple[str, str]]:
    """``call()`` fails with fmi2Error (a bad value refused by the call that applies it), and
    every later fmi2DoStep is discarded with fmi2Terminated; the (category, text) of the
    instance's error messages."""
    import pytest

    with pytest.raises(FMICallException) as failure:
        call()
    assert failure.value.status == STATUS_ERROR, failure.value
    for _ in range(2):  # it stays failed: no step is taken
        with pytest.raises(FMICallException) as step:
            instance.do_step(t, h)
        assert step.value.status == STATUS_DISCARD
    assert instance.fmu.getBooleanStatus(fmi2Terminated)
    errors = [(category, text) for status, category, text in instance.messages
              if status == STATUS_ERROR]
    assert errors and all(category == "logStatusError" for category, _ in errors), errors
    return errors


def started(fmu, parameters: dict | None = None, start_time: float = 0.0) -> FMUInstance:
    """A new instance of ``fmu``, initialised at ``start_time`` with ``parameters`` set."""
    instance = FMUInstance(fmu)
    instance.initialize(start_time, parameters)
    return instance

# pythonfmu 0.7's library writes into a block it has freed when a process exits, and glibc then
# aborts now and then, after the work is done and the output written ("corrupted double-linked
# list", exit status -6). The project's FMUs prevent it (fmus/status_layer.c, release_at_exit;
# tests/fmus/test_fmpy_exits.py); pythonfmu FMUs without that layer, which some tests build, do not.
# The processes that tests start therefore end without interpreter teardown: what they are
# tested for has already happened, and an abort in teardown must not masquerade as a failed test.
_WITHOUT_TEARDOWN = (
    "import os, runpy, sys\n"
    "sys.argv = sys.argv[1:]\n"
    "code = 0\n"
    "try:\n"
    "    runpy.run_module(sys.argv[0], run_name='__main__', alter_sys=True)\n"
    "except SystemExit as exit:\n"
    "    code = exit.code if isinstance(exit.code, int) else (0 if exit.code is None else 1)\n"
    "sys.stdout.flush(); sys.stderr.flush()\n"
    "os._exit(code)\n"
)


def private_env(tmp_path: Path) -> dict[str, str]:
    """This process's environment with a cache and a $TMPDIR of the test's own, below
    ``tmp_path``, for a command run in a subprocess."""
    (tmp_path / "tmp").mkdir(exist_ok=True)
    return {**os.environ, "TIMOSHENKO_COSIM_CACHE": str(tmp_path / "cache"),
            "TMPDIR": str(tmp_path / "tmp")}


def module_command(module: str, *arguments) -> list[str]:
    """``python -m module arguments...``, ending without interpreter teardown (see above)."""
    import sys

    return [sys.executable, "-c", _WITHOUT_TEARDOWN, module, *map(str, arguments)]

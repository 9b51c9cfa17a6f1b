"""A block of the master: one FMU loaded through fmpy, instantiated for a run, and its log; and
:class:`LoadedBlocks`, the blocks a process keeps loaded from one run to the next.

Loading a block (finding its extraction in the cache and checking it against its manifest, this
process's copy of it (``cache.hold``), the check of its library (``sharedlib``), ``dlopen``,
binding ~45 FMI functions) costs 0.5-1 ms a block; a native 10 s paper run steps in
~9 ms. A script or a sweep worker that runs the same system many times loads each FMU once:
every run instantiates its blocks afresh (``fmi2Instantiate``, the parameters, initialization)
and frees its instances at its end, so no state of an instance outlives its run; what stays is
the library and its bindings (the checks of a system are remembered by ``master.checked_setup``
for every run of the process).
"""

from __future__ import annotations

import contextlib
from pathlib import Path

from fmpy import calloc, free, platform
from fmpy.fmi2 import (fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                       fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, fmi2Terminated)

from .cache import extracted_fmu, held, hold
from .python_modules import claim_python_modules
from .sharedlib import DamagedLibrary, check_libraries  # noqa: F401  (DamagedLibrary re-exported)
from .slave import FMU2FastSlave

_STATUS = ["ok", "warning", "discard", "error", "fatal", "pending"]
#: how a value is given to fmi2Set<Type> (any other type: fmi2SetString of its str)
_CONVERT = {"Real": float, "Integer": int, "Boolean": bool}


def load_block(name: str, path: Path, md):
    """The block of component ``name`` on the FMU ``path`` of model description ``md``: a
    :class:`Block` for FMI 2.0, an ``fmi3_block.Fmi3Block`` for FMI 3.0."""
    if str(md.fmiVersion).startswith("3."):
        from .fmi3_block import Fmi3Block

        return Fmi3Block(name, path, md)
    return Block(name, path, md)


class Block:
    """One FMU loaded (its library and FMI functions), instantiated by :meth:`instantiate`
    for a run, and the log of its current instance (``messages``)."""

    fmi_version = "2.0"
    do_step_name = "fmi2DoStep"

    def __init__(self, name: str, path: Path, md):
        self.name, self.path, self.md = name, path, md
        self.variables = {v.name: v for v in md.modelVariables}
        self.messages: list[tuple[str, str, str]] = []
        unzip_dir = held(path)  # this process's own copy, made once per version of the file
        if unzip_dir is None:
            unzip_dir = hold(path, *extracted_fmu(path))
        self.unzip_dir = str(unzip_dir)
        check_libraries(Path(unzip_dir, "binaries", platform), platform)
        # before anything loads: pythonfmu's FMUs share one module cache per process
        claim_python_modules(path, unzip_dir)
        self.fmu = FMU2FastSlave(guid=md.guid, unzipDirectory=self.unzip_dir,
                                 modelIdentifier=md.coSimulation.modelIdentifier,
                                 instanceName=name)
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
        """A new instance (``fmi2Instantiate``), with a log of its own."""
        self.messages = []
        self.fmu.instantiate(callbacks=self._callbacks, loggingOn=True)
        self.instantiated = True

    def initialize(self, start_time: float, stop_time: float, values: dict) -> None:
        """``fmi2SetupExperiment`` from ``start_time`` to ``stop_time`` [s], ``values`` set
        (:meth:`set_values`), ``fmi2EnterInitializationMode``, ``fmi2ExitInitializationMode``."""
        self.fmu.setupExperiment(startTime=start_time, stopTime=stop_time)
        self.set_values(values)
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()

    def termination_requested(self) -> bool:
        """Whether the FMU asked to end the simulation: after an fmi2DoStep that returned
        fmi2Discard, fmi2GetBooleanStatus(fmi2Terminated) (FMI 2.0 4.2.3); False where the FMU
        cannot say."""
        try:
            return bool(self.fmu.getBooleanStatus(fmi2Terminated))
        except Exception:  # fmi2GetBooleanStatus not supported (or failing): no request
            return False

    def log_text(self) -> str:
        return "\n".join(f"[{s}] {m}" for s, _, m in self.messages if s != "ok") or "(no log message)"

    def set_values(self, values: dict) -> None:
        """Set ``values`` (variable name -> value): one fmi2Set<Type> call per type, in the
        order of ``values`` within a type."""
        by_type: dict[str, tuple[list, list]] = {}
        for name, value in values.items():
            variable = self.variables[name]
            kind = "Integer" if variable.type == "Enumeration" else variable.type
            vrs, converted = by_type.setdefault(kind, ([], []))
            vrs.append(variable.valueReference)
            converted.append(_CONVERT.get(kind, str)(value))
        for kind, (vrs, converted) in by_type.items():
            getattr(self.fmu, f"set{kind}")(vrs, converted)

    def release(self) -> None:
        """Terminate and free the instance (if any); the library stays loaded."""
        if self.instantiated:
            try:
                self.fmu.terminate()
            except Exception:
                pass  # a failed instance may refuse to terminate; free it anyway
            try:
                self.fmu.fmi2FreeInstance(self.fmu.component)
            except Exception:
                pass
            self.instantiated = False

    def close(self) -> None:
        """:meth:`release`, then unload the library (its folder stays this process's until it
        ends: ``cache.hold``)."""
        self.release()
        try:
            self.fmu.freeLibrary()
        except Exception:
            pass


class LoadedBlocks:
    """The blocks of the runs of one process, kept loaded between them (``master.simulate``'s
    ``loaded``); one run at a time.

    ``block(name, path, md)`` gives the loaded block of component ``name`` on the FMU ``path``
    whose model description is ``md`` (as ``descriptions.read_description`` gives it: the same
    object while the file is unchanged), loading it the first time and again when the file changed.
    After a failed run every block is closed (:meth:`forget_all`): the next run loads afresh.
    """

    def __init__(self):
        self._blocks: dict[tuple[str, str], Block] = {}
        self.running = False

    def block(self, name: str, path: Path, md) -> Block:
        key = (name, str(path))
        block = self._blocks.get(key)
        if block is not None and block.md is md:
            return block
        if block is not None:  # the FMU file changed since: its new version
            del self._blocks[key]
            block.close()
        block = load_block(name, path, md)
        self._blocks[key] = block
        return block

    @contextlib.contextmanager
    def one_run(self):
        """The span of a run on these blocks: RuntimeError if another run is in its span."""
        if self.running:
            raise RuntimeError("these LoadedBlocks are running another run: one run at a time")
        self.running = True
        try:
            yield self
        finally:
            self.running = False

    def release_all(self) -> None:
        """Free every instance; the libraries stay loaded for the next run."""
        for block in self._blocks.values():
            block.release()

    def forget_all(self) -> None:
        """Close every block (after a failed run, and at the end)."""
        blocks, self._blocks = list(self._blocks.values()), {}
        for block in blocks:
            block.close()

    close = forget_all

    def __enter__(self) -> "LoadedBlocks":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

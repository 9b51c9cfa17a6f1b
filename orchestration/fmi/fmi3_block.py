"""A block of the master on an FMI 3.0 co-simulation FMU (fmpy's ``FMU3Slave``): the same
methods the master and the Python executor call on an FMI 2.0 :class:`~orchestration.fmi.block.Block`,
on the view of its model description (``fmi3_description``: element variables ``x[i]``, the
master's kinds).

* instantiated with ``eventModeUsed`` and ``earlyReturnAllowed`` false (no event mode, no
  intermediate update: the FMU steps from communication point to communication point);
* initialized with its structural parameters set in configuration mode first, then its other
  values, then ``fmi3EnterInitializationMode`` / ``fmi3ExitInitializationMode``;
* its exchange calls (:meth:`Fmi3Block.batch_access`) are the typed ``fmi3Get<Type>`` /
  ``fmi3Set<Type>`` of the variables' FMI 3.0 types with whole arrays (an input array's other
  elements keep their last value), converted to and from the master's float64 slots;
* its ``fmi3DoStep`` (:meth:`Fmi3Block.do_step_function`) checks ``lastSuccessfulTime`` (it
  must be the communication point asked for) and reports ``terminateSimulation`` as a discard
  with :meth:`Fmi3Block.termination_requested` true, which ends the run normally as an FMI 2.0
  block's fmi2Discard with fmi2Terminated does (``master.termination_request``).
"""

from __future__ import annotations

import ctypes
from pathlib import Path

from fmpy import platform_tuple
from fmpy.fmi3 import FMU3Slave

from ..system import fmi3_description
from ..system.fmi3_description import INTEGER_RANGES
from .cache import extracted_fmu, held, hold
from .python_modules import claim_python_modules
from .sharedlib import check_libraries

_STATUS = ["ok", "warning", "discard", "error", "fatal"]
#: FMI 3.0 type -> the C type of its value arrays
C_TYPES = {"Float64": ctypes.c_double, "Float32": ctypes.c_float, "Int8": ctypes.c_int8,
           "UInt8": ctypes.c_uint8, "Int16": ctypes.c_int16, "UInt16": ctypes.c_uint16,
           "Int32": ctypes.c_int32, "UInt32": ctypes.c_uint32, "Int64": ctypes.c_int64,
           "UInt64": ctypes.c_uint64, "Boolean": ctypes.c_bool, "String": ctypes.c_char_p,
           "Enumeration": ctypes.c_int64}
#: the largest magnitude up to which a float64 holds every integer
_FLOAT64_EXACT = 2**53
#: the relative difference of lastSuccessfulTime from the communication point tolerated
_TIME_TOLERANCE = 1e-12


def _function_type(fmi_type: str) -> str:
    """The type name of the FMI 3.0 functions of ``fmi_type`` (an Enumeration is an Int64)."""
    return "Int64" if fmi_type == "Enumeration" else fmi_type


def _convert(fmi_type: str, value):
    """A master value (or a binding's) as the C array of ``fmi_type`` takes it."""
    if fmi_type in ("Float64", "Float32"):
        return float(value)
    if fmi_type == "Boolean":
        return bool(value) if not isinstance(value, str) else value.strip().lower() in ("true", "1")
    if fmi_type == "String":
        return str(value).encode("utf-8")
    return int(value)


class Fmi3Block:
    """One FMI 3.0 FMU loaded, instantiated by :meth:`instantiate` for a run, and the log of
    its current instance (``messages``), as :class:`~orchestration.fmi.block.Block` is for FMI 2.0."""

    fmi_version = "3.0"
    do_step_name = "fmi3DoStep"

    def __init__(self, name: str, path: Path, md):
        self.name, self.path, self.md = name, path, md
        self.layout = fmi3_description.layout(md)
        self.variables = {v.name: v for v in md.modelVariables}
        self.messages: list[tuple[str, str, str]] = []
        unzip_dir = held(path)
        if unzip_dir is None:
            unzip_dir = hold(path, *extracted_fmu(path))
        self.unzip_dir = str(unzip_dir)
        check_libraries(Path(unzip_dir, "binaries", platform_tuple), platform_tuple)
        claim_python_modules(path, unzip_dir)
        self.fmu = FMU3Slave(guid=md.instantiationToken, unzipDirectory=self.unzip_dir,
                             modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
        self._logger = self._log  # fmpy keeps the ctypes callback on the FMU object
        self.instantiated = False
        self._array_values: dict[int, list] = {}
        self._terminate = False  # the last fmi3DoStep's terminateSimulation

    def _log(self, environment, status, category, message):
        self.messages.append((_STATUS[status] if 0 <= status < len(_STATUS) else str(status),
                              (category or b"").decode("utf-8", "replace"),
                              (message or b"").decode("utf-8", "replace")))

    def instantiate(self):
        """A new instance (``fmi3InstantiateCoSimulation``: no event mode, no early return)."""
        self.messages = []
        self.fmu.instantiate(visible=False, loggingOn=True, eventModeUsed=False,
                             earlyReturnAllowed=False, logMessage=self._logger)
        self.instantiated = True
        self._terminate = False
        self._array_values = {}
        for base, (_, names) in self.layout.arrays.items():
            variable = self.layout.elements[names[0]].variable
            self._array_values[variable.valueReference] = [
                _convert(variable.type, self.variables[n].start)
                if self.variables[n].start is not None else _convert(variable.type, 0)
                for n in names]

    def initialize(self, start_time: float, stop_time: float, values: dict) -> None:
        """Set ``values`` (name -> value: the structural parameters in configuration mode, then
        the others) and initialize at ``start_time`` (``fmi3EnterInitializationMode`` with the
        stop time, ``fmi3ExitInitializationMode``)."""
        structural = {n: v for n, v in values.items() if n in self.layout.structural}
        if structural:
            self.fmu.fmi3EnterConfigurationMode(self.fmu.component)
            self.set_values(structural)
            self.fmu.fmi3ExitConfigurationMode(self.fmu.component)
        self.set_values({n: v for n, v in values.items() if n not in structural})
        self.fmu.enterInitializationMode(startTime=start_time, stopTime=stop_time)
        self.fmu.exitInitializationMode()
        self._read_arrays()

    def _read_arrays(self) -> None:
        """The arrays' values as the FMU has them after initialization (an exchange sets whole
        arrays: the elements it does not feed keep these), where it can give them."""
        for _, names in self.layout.arrays.values():
            element = self.layout.elements[names[0]]
            if element.fmi_type == "String":
                continue
            fmi_type = _function_type(element.fmi_type)
            vr = element.variable.valueReference
            vrs = (ctypes.c_uint32 * 1)(vr)
            array = (C_TYPES[fmi_type] * element.size)()
            status = self.fmu._functions[f"fmi3Get{fmi_type}"](self.fmu.component, vrs, 1, array,
                                                               element.size)
            if status <= 1:
                self._array_values[vr] = list(array)

    def termination_requested(self) -> bool:
        """Whether the FMU asked to end the simulation: terminateSimulation of its last
        fmi3DoStep (which the block reported as a discard, :meth:`do_step_function`)."""
        return self._terminate

    def log_text(self) -> str:
        return "\n".join(f"[{s}] {m}" for s, _, m in self.messages if s != "ok") or "(no log message)"

    # ------------------------------------------------------------------ values
    def set_values(self, values: dict) -> None:
        """Set ``values`` (view name, or an array's name with a list of all its elements, ->
        value): one fmi3Set<Type> call per FMI 3.0 type, whole arrays."""
        by_type: dict[str, tuple[list, list]] = {}
        for name, value in values.items():
            if name in self.layout.arrays:
                names = self.layout.arrays[name][1]
                items = list(zip(names, value))
            else:
                items = [(name, value)]
            for element_name, element_value in items:
                element = self.layout.elements[element_name]
                vr = element.variable.valueReference
                if element.size > 1:
                    self._array_values[vr][element.index] = _convert(element.fmi_type,
                                                                     element_value)
                    converted = None
                else:
                    converted = _convert(element.fmi_type, element_value)
                vrs, given = by_type.setdefault(_function_type(element.fmi_type), ([], []))
                if converted is not None:
                    vrs.append(vr)
                    given.append(converted)
                elif vr not in vrs:
                    vrs.append(vr)
                    given.append(None)  # the whole array, filled below
        for fmi_type, (vrs, given) in by_type.items():
            flat = []
            for vr, value in zip(vrs, given):
                flat += self._array_values[vr] if value is None else [value]
            array_vrs = (ctypes.c_uint32 * len(vrs))(*vrs)
            array = (C_TYPES[fmi_type] * len(flat))(*flat)
            getattr(self.fmu, f"fmi3Set{fmi_type}")(self.fmu.component, array_vrs, len(vrs),
                                                    array, len(flat))

    def call_type(self, name: str) -> str:
        """The type of the fmi3Get/Set functions of the view's variable ``name`` (Float64 ...
        String; an Enumeration's Int64): the exchange makes one call per block and type."""
        return _function_type(self.layout.elements[name].fmi_type)

    def _groups(self, names: list[str]):
        """({function type: [(vr, size)] in first-use order}, per name (function type, its
        index in that type's values)): the calls that get or set ``names``, whole arrays."""
        groups: dict[str, list] = {}
        places = []
        for name in names:
            element = self.layout.elements[name]
            fmi_type = _function_type(element.fmi_type)
            members = groups.setdefault(fmi_type, [])
            vr = element.variable.valueReference
            offset = 0
            for member_vr, size in members:
                if member_vr == vr:
                    break
                offset += size
            else:
                members.append((vr, element.size))
            places.append((fmi_type, offset + element.index))
        return groups, places

    def kernel_calls(self, kind: str, names: list[str]) -> list[dict]:
        """The fmi3Get/Set<Type> calls of ``names`` as the compiled loop makes them
        (``stepping._fmi3_structs``), one per type in first-use order: "type", "function"
        (its name), "positions" (the indices in ``names`` it serves), "vrs" (one per scalar
        or whole array), "n_values", "places" (per position its index in the call's values),
        "start" (the values a set starts from: an array's elements it does not set keep
        them), "partial" (the arrays it sets only some elements of)."""
        groups, places = self._groups(names)
        calls = []
        for fmi_type, members in groups.items():
            positions = [i for i, (t, _) in enumerate(places) if t == fmi_type]
            start = []
            for vr, size in members:
                start += self._array_values[vr] if size > 1 else [_convert(fmi_type, 0)
                                                                  if fmi_type != "String"
                                                                  else b""]
            covered: dict[int, int] = {}
            for i in positions:
                element = self.layout.elements[names[i]]
                if element.size > 1:
                    covered[element.variable.valueReference] = covered.get(
                        element.variable.valueReference, 0) + 1
            partial = [vr for vr, size in members if size > 1 and covered.get(vr, 0) < size]
            calls.append({"type": fmi_type,
                          "function": ("fmi3Get" if kind == "get" else "fmi3Set") + fmi_type,
                          "positions": positions, "vrs": [vr for vr, _ in members],
                          "n_values": sum(size for _, size in members),
                          "places": [places[i][1] for i in positions], "start": start,
                          "partial": partial})
        return calls

    def refused_message(self, kind: str, function_name: str, name: str, value) -> str:
        """The log line of a value the master refused in a call (:meth:`batch_access`)."""
        if kind == "get":
            why = "beyond 2^53, which the master's float64 values cannot hold exactly (not " \
                  "rounded: refused)"
        else:
            fmi_type = self.call_type(name)
            low, high = INTEGER_RANGES[fmi_type]
            why = f"outside the range {low}..{high} of its type {fmi_type}"
        return f"{function_name}: {name} = {value}: {why}"

    def batch_access(self, kind: str, names: list[str]):
        """(function name, function(instance, vrs, n, values) -> status) of one exchange call
        (or a recording's read) of the view's variables ``names``, all of one value kind
        (``stepping.VALUE_KINDS``): ``kind`` "get" reads them into ``values``, "set" sets them
        from it. ``values`` is a float64 array for the numbers (Real, Integer, Enumeration,
        Boolean as 1.0/0.0: the FMI 2.0 value kinds' store), a char* array for Strings; the
        FMI 2.0 block's fmi2Get/Set<Kind> have that signature (``stepping.Batch``). One
        fmi3Get/Set<Type> per FMI 3.0 type, of the whole arrays the elements belong to.

        A float64 holds every integer of up to 2^53 exactly: an Int64/UInt64 value beyond
        that is not rounded, the call fails (status error, the variable and value in the
        block's log). An integer set outside its type's range (e.g. 300 into an Int8) fails
        the same way, where C would wrap it."""
        groups, places = self._groups(names)
        if "String" in groups and len(groups) > 1:
            raise ValueError(f"block {self.name!r}: one call of Strings and numbers: {names}")
        calls = []
        for fmi_type, members in groups.items():
            n_values = sum(size for _, size in members)
            vrs = (ctypes.c_uint32 * len(members))(*[vr for vr, _ in members])
            buffer = (C_TYPES[fmi_type] * n_values)()
            prefix = "fmi3Get" if kind == "get" else "fmi3Set"
            function = self.fmu._functions[prefix + fmi_type]
            calls.append((fmi_type, function, vrs, len(members), buffer, n_values, members))
        buffers = {call[0]: call[4] for call in calls}
        # a float64 slot into an integer or Boolean array: converted, the integers checked
        converters = {t: (None if t in ("Float64", "Float32", "String") else
                          (lambda x: x != 0.0) if t == "Boolean" else int) for t in groups}
        limits = [INTEGER_RANGES.get(t) for t, _ in places]
        exact = [t in ("Int64", "UInt64") for t, _ in places]
        where = [(buffers[t], i) for t, i in places]
        setters = [(buffers[t], i, converters[t]) for t, i in places]
        function_name = ("fmi3Get" if kind == "get" else "fmi3Set") + "/".join(groups)
        wide = any(exact)

        def refuse(j, value):  # (self.messages: the current instance's log)
            called = ("fmi3Get" if kind == "get" else "fmi3Set") + places[j][0]
            self.messages.append(("error", "master",
                                  self.refused_message(kind, called, names[j], value)))
            return 3

        if kind == "get":
            def access(instance, _vrs, _n, values):
                for fmi_type, function, vrs, n_vrs, buffer, n_values, _ in calls:
                    status = function(instance, vrs, n_vrs, buffer, n_values)
                    if status > 1:
                        access.failed = "fmi3Get" + fmi_type
                        return status
                for j, (buffer, i) in enumerate(where):
                    value = buffer[i]
                    if wide and exact[j] and abs(value) > _FLOAT64_EXACT:
                        access.failed = "fmi3Get" + places[j][0]
                        return refuse(j, value)
                    values[j] = value
                return 0
        else:
            def access(instance, _vrs, _n, values):
                array_values = self._array_values  # the current instance's
                for _, _, _, _, buffer, _, members in calls:
                    offset = 0
                    for vr, size in members:  # the arrays' other elements as last set
                        if size > 1:
                            buffer[offset:offset + size] = array_values[vr]
                        offset += size
                for j, (buffer, i, convert) in enumerate(setters):
                    value = values[j] if convert is None else convert(values[j])
                    limit = limits[j]
                    if limit is not None and not limit[0] <= value <= limit[1]:
                        return refuse(j, value)
                    buffer[i] = value
                for _, function, vrs, n_vrs, buffer, n_values, members in calls:
                    offset = 0
                    for vr, size in members:
                        if size > 1:
                            array_values[vr][:] = buffer[offset:offset + size]
                        offset += size
                    status = function(instance, vrs, n_vrs, buffer, n_values)
                    if status > 1:
                        return status
                return 0
        return function_name, access

    # ------------------------------------------------------------------ stepping
    def do_step_function(self):
        """function(instance, t, h, noSetFMUStatePriorToCurrentPoint) -> status: the block's
        ``fmi3DoStep``, as the FMI 2.0 block's ``fmi2DoStep`` is called
        (``stepping.PythonExecutor``). ``terminateSimulation`` (with ok, warning or discard) is
        reported as a discard, :meth:`termination_requested` true: the FMI 2.0 form of the
        request (``master.termination_request``); a step that reports success but a ``lastSuccessfulTime``
        other than t + h, or an early return the master did not allow, is an error (status 3,
        the reason in the block's log)."""
        do_step = self.fmu._functions["fmi3DoStep"]
        event, terminate = ctypes.c_bool(), ctypes.c_bool()
        early, reached = ctypes.c_bool(), ctypes.c_double()
        pointers = (ctypes.byref(event), ctypes.byref(terminate), ctypes.byref(early),
                    ctypes.byref(reached))

        def step(instance, time, step_size, no_set_prior):
            status = do_step(instance, time, step_size, no_set_prior, *pointers)
            if terminate.value and status <= 2:
                self._terminate = True
                return 2
            if status > 1:
                return status
            target = time + step_size
            if early.value or abs(reached.value - target) > _TIME_TOLERANCE * max(1.0, abs(target)):
                self.messages.append(("error", "master", self.step_problem(
                    time, step_size, reached.value, early.value)))
                return 3
            return status

        return step

    def step_problem(self, time: float, step_size: float, reached: float, early: bool) -> str:
        """The log line of a successful fmi3DoStep from ``time`` by ``step_size`` [s] that
        returned early or reached ``reached`` [s], not the communication point."""
        target = time + step_size
        return (f"fmi3DoStep from t = {time!r} s by {step_size!r} s returned fmi3OK with "
                f"lastSuccessfulTime = {reached!r} s"
                + (" and earlyReturn, which the master did not allow" if early
                   else f", not the communication point {target!r} s"))

    def kernel_step_outcome(self, why: int, time: float, step_size: float,
                            reached: float) -> None:
        """What the compiled loop's fmi3DoStep said (stepping.c COSIM_STEP_*: 1 terminate, 2
        early return, 3 another time), recorded as :meth:`do_step_function` records it."""
        if why == 1:
            self._terminate = True
        elif why in (2, 3):
            self.messages.append(("error", "master",
                                  self.step_problem(time, step_size, reached, why == 2)))

    # ------------------------------------------------------------------ end
    def release(self) -> None:
        """Terminate and free the instance (if any); the library stays loaded."""
        if self.instantiated:
            try:
                self.fmu.terminate()
            except Exception:
                pass  # a failed instance may refuse to terminate; free it anyway
            try:
                self.fmu.fmi3FreeInstance(self.fmu.component)
            except Exception:
                pass
            self.instantiated = False

    def close(self) -> None:
        """:meth:`release`, then unload the library."""
        self.release()
        try:
            self.fmu.freeLibrary()
        except Exception:
            pass

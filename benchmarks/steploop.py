"""Instrumented loops for the per-step cost split.

``fmi_loop``   the paper's closed loop on fmpy's FMU2Slave, written as a minimal Python master
               (Gauss-Seidel order as the project's master: plant measurements -> controller ->
               actuator -> plant tau, then doStep of each block; recording of every output at
               the output interval and of the profiles at the profile interval), optionally with
               a perf_counter_ns timer around every FMI call.  The value arrays are shared
               between the blocks (zero copy) and no finiteness check is made: with
               ``timed=False`` it is a lower bound for what a Python master on fmpy can cost.
``core_loop``  the physics cores alone (the oracle's loop) with a timer around every call.

Both only use public names: orchestration.system.builtin.builtin_system, the interface's names
(fmus.interface), fmpy, and the cores' classes.
"""

from __future__ import annotations

import ctypes
import re
import shutil
import time
from pathlib import Path

_ARRAY = re.compile(r"^(?P<base>.+)\[(?P<index>\d+)\]$")
PROFILE_MIN_ELEMENTS = 4  # as the master: an output array with more elements is a profile

#: the call classes timed in fmi_loop, in loop order
FMI_CALLS = ("plant.getReal", "controller.setReal", "controller.getReal", "actuator.setReal",
             "actuator.getReal", "plant.setReal", "plant.doStep", "controller.doStep",
             "actuator.doStep", "recording")
#: the call classes timed in core_loop
CORE_CALLS = ("plant.measurements", "controller.evaluate", "actuator.evaluate",
              "controller.do_step", "actuator.commit", "plant.advance")


class _Instance:
    """One extracted and initialised FMU with fmpy's FMU2Slave."""

    def __init__(self, name: str, path: Path, parameters: dict, start: float, stop: float):
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import FMU2Slave

        md = read_model_description(str(path))
        self.name = name
        self.variables = {v.name: v for v in md.modelVariables}
        self.unzip_dir = extract(str(path))
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=self.unzip_dir,
                             modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
        self.fmu.instantiate(loggingOn=False)
        self.fmu.setupExperiment(startTime=start, stopTime=stop)
        for variable, value in parameters.items():
            v = self.variables[variable]
            vr = [v.valueReference]
            if v.type == "Real":
                self.fmu.setReal(vr, [float(value)])
            elif v.type in ("Integer", "Enumeration"):
                self.fmu.setInteger(vr, [int(value)])
            elif v.type == "Boolean":
                self.fmu.setBoolean(vr, [bool(value)])
            else:
                self.fmu.setString(vr, [str(value)])
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()
        # recorded outputs, split as the master's recorder does
        outputs = [v for v in md.modelVariables if v.causality == "output" and v.type == "Real"]
        groups: dict[str, list] = {}
        for v in outputs:
            match = _ARRAY.match(v.name)
            if match:
                groups.setdefault(match["base"], []).append(v.name)
        in_profile = {n for items in groups.values() if len(items) > PROFILE_MIN_ELEMENTS
                      for n in items}
        self.signal_names = [v.name for v in outputs if v.name not in in_profile]
        self.profile_names = [v.name for v in outputs if v.name in in_profile]

    def vrs(self, names):
        return (ctypes.c_uint * len(names))(*[self.variables[n].valueReference for n in names])

    def close(self):
        try:
            self.fmu.terminate()
            self.fmu.freeInstance()
        finally:
            shutil.rmtree(self.unzip_dir, ignore_errors=True)


def _timer_bias_ns(samples: int = 20000) -> float:
    """Mean reading of an empty timed section (subtracted from every timed call)."""
    ns = time.perf_counter_ns
    total = 0
    for _ in range(samples):
        a = ns()
        b = ns()
        total += b - a
    return total / samples


def fmi_loop(fmu_dir, n_cells: int | None = None, stop_time: float = 10.0, step: float = 1e-3,
             output_interval: float = 0.01, profile_interval: float = 0.05,
             record_profiles: bool = True, timed: bool = True) -> dict:
    """Run the paper's loop on fmpy directly; returns wall times [s], per-call totals [s]
    (``timed``), the number of steps and the final hub angle (to check it matches the master)."""
    from fmus.interface import CHANNEL_NAMES as CHANNELS, COMMANDS, MEASUREMENT_NAMES as MEASUREMENTS
    from orchestration.system.builtin import builtin_system

    system = builtin_system("paper", fmu_dir, stop_time)
    comps = {c.name: c for c in system.components}
    started = time.perf_counter()
    instances = {}
    try:
        for name in ("plant", "controller", "actuator"):
            c = comps[name]
            parameters = dict(c.parameters)
            if name == "plant" and n_cells is not None:
                parameters["n_cells"] = int(n_cells)
            instances[name] = _Instance(name, system.fmu_path(c), parameters,
                                        system.start_time, stop_time)
        setup = time.perf_counter() - started
        plant, ctrl, act = instances["plant"], instances["controller"], instances["actuator"]
        # shared value arrays: the plant writes the measurements the controller reads, etc.
        meas = (ctypes.c_double * len(MEASUREMENTS))()
        cmd = (ctypes.c_double * len(COMMANDS))()
        tau = (ctypes.c_double * len(CHANNELS))()
        p_meas, c_meas = plant.vrs(MEASUREMENTS), ctrl.vrs(MEASUREMENTS)
        c_cmd, a_cmd = ctrl.vrs(COMMANDS), act.vrs(COMMANDS)
        a_tau, p_tau = act.vrs(CHANNELS), plant.vrs(CHANNELS)
        n_meas, n_cmd, n_tau = len(MEASUREMENTS), len(COMMANDS), len(CHANNELS)
        readers = []   # (fmu, vrs, n, buffer) for the signals, then the profiles
        for inst in (plant, ctrl, act):
            readers.append((inst.fmu, inst.vrs(inst.signal_names), len(inst.signal_names),
                            (ctypes.c_double * len(inst.signal_names))()))
        profile_readers = []
        if record_profiles:
            for inst in (plant, ctrl, act):
                if inst.profile_names:
                    profile_readers.append((inst.fmu, inst.vrs(inst.profile_names),
                                            len(inst.profile_names),
                                            (ctypes.c_double * len(inst.profile_names))()))
        output_every = max(1, round(output_interval / step))
        profile_every = max(1, round(profile_interval / step))
        n_steps = round(stop_time / step)
        pf, cf, af = plant.fmu, ctrl.fmu, act.fmu
        pc, cc, ac = pf.component, cf.component, af.component
        p_get, p_set, p_step = pf.fmi2GetReal, pf.fmi2SetReal, pf.fmi2DoStep
        c_get, c_set, c_step = cf.fmi2GetReal, cf.fmi2SetReal, cf.fmi2DoStep
        a_get, a_set, a_step = af.fmi2GetReal, af.fmi2SetReal, af.fmi2DoStep
        rows, profile_rows = [], []

        def record_signals(t):
            row = [t]
            for fmu, vrs, n, buf in readers:
                fmu.fmi2GetReal(fmu.component, vrs, n, buf)
                row += buf
            rows.append(row)

        def record_profiles(t):
            values = []
            for fmu, vrs, n, buf in profile_readers:
                fmu.fmi2GetReal(fmu.component, vrs, n, buf)
                values += buf
            profile_rows.append((t, values))

        loop_started = time.perf_counter()
        totals = [0] * len(FMI_CALLS)
        if timed:
            ns = time.perf_counter_ns
            for k in range(n_steps + 1):
                t = k * step
                t0 = ns()
                p_get(pc, p_meas, n_meas, meas)
                t1 = ns()
                c_set(cc, c_meas, n_meas, meas)
                t2 = ns()
                c_get(cc, c_cmd, n_cmd, cmd)
                t3 = ns()
                a_set(ac, a_cmd, n_cmd, cmd)
                t4 = ns()
                a_get(ac, a_tau, n_tau, tau)
                t5 = ns()
                p_set(pc, p_tau, n_tau, tau)
                t6 = ns()
                if k % output_every == 0 or k == n_steps:
                    record_signals(t)
                if profile_readers and (k % profile_every == 0 or k == n_steps):
                    record_profiles(t)
                t7 = ns()
                if k == n_steps:
                    totals[9] += t7 - t6
                    break
                h = (k + 1) * step - t
                p_step(pc, t, h, 1)
                t8 = ns()
                c_step(cc, t, h, 1)
                t9 = ns()
                a_step(ac, t, h, 1)
                t10 = ns()
                totals[0] += t1 - t0
                totals[1] += t2 - t1
                totals[2] += t3 - t2
                totals[3] += t4 - t3
                totals[4] += t5 - t4
                totals[5] += t6 - t5
                totals[9] += t7 - t6
                totals[6] += t8 - t7
                totals[7] += t9 - t8
                totals[8] += t10 - t9
        else:
            for k in range(n_steps + 1):
                t = k * step
                p_get(pc, p_meas, n_meas, meas)
                c_set(cc, c_meas, n_meas, meas)
                c_get(cc, c_cmd, n_cmd, cmd)
                a_set(ac, a_cmd, n_cmd, cmd)
                a_get(ac, a_tau, n_tau, tau)
                p_set(pc, p_tau, n_tau, tau)
                if k % output_every == 0 or k == n_steps:
                    record_signals(t)
                if profile_readers and (k % profile_every == 0 or k == n_steps):
                    record_profiles(t)
                if k == n_steps:
                    break
                h = (k + 1) * step - t
                p_step(pc, t, h, 1)
                c_step(cc, t, h, 1)
                a_step(ac, t, h, 1)
        loop = time.perf_counter() - loop_started
        theta_index = 1 + plant.signal_names.index("theta")
        final_theta = rows[-1][theta_index]
        theta_rows = [r[theta_index] for r in rows]
    finally:
        for inst in instances.values():
            inst.close()
    wall = time.perf_counter() - started
    result = {"wall_s": wall, "setup_s": setup, "loop_s": loop, "steps": n_steps,
              "final_theta": final_theta, "theta": theta_rows}
    if timed:
        bias = _timer_bias_ns()
        # every call class is read n_steps times (recording and the gets/sets once more at the end)
        result["calls_s"] = {name: max(0.0, (total - bias * n_steps) * 1e-9)
                             for name, total in zip(FMI_CALLS, totals)}
        result["timer_bias_ns"] = bias
    return result


def core_loop(n_cells: int | None = None, stop_time: float = 10.0, step: float = 1e-3) -> dict:
    """The oracle's loop over the physics cores (paper scenario) with a timer around each call."""
    from fmus.actuator.backlash import PAPER_CHANNELS, FaultyActuatorModel
    from fmus.controller.laws import AdaptiveFTCLaw
    from fmus.plant.arm import DEFAULT_CELLS, ArmModel, ArmParameters, paper_disturbances
    import numpy as np

    n_cells = DEFAULT_CELLS if n_cells is None else n_cells
    started = time.perf_counter()
    plant = ArmModel(ArmParameters(), n_cells)
    plant.set_paper_initial_state()
    actuator = FaultyActuatorModel(PAPER_CHANNELS)
    law = AdaptiveFTCLaw()
    buffer = np.zeros(11)
    n_steps = round(stop_time / step)
    ns = time.perf_counter_ns
    totals = [0] * len(CORE_CALLS)
    theta = []
    for k in range(n_steps + 1):
        t = k * step
        t0 = ns()
        plant.measurement_vector(buffer)
        m = buffer.tolist()
        t1 = ns()
        u, _ = law.evaluate(t, m)
        t2 = ns()
        tau, _, _ = actuator.evaluate(t, u)
        t3 = ns()
        if k % 10 == 0:
            theta.append(m[0])
        if k == n_steps:
            break
        h = (k + 1) * step - t
        t4 = ns()
        law.do_step(t, h, m)
        t5 = ns()
        actuator.commit(t, u)
        t6 = ns()
        f1, f2, f3 = tau[0] + 0.0, tau[1] + 0.0, tau[2] + 0.0

        def forces(time_, f1=f1, f2=f2, f3=f3):
            d1, d2, d3 = paper_disturbances(time_)
            return (f1 + d1, f2 + d2, f3 + d3)
        t7 = ns()
        plant.advance(t, h, forces)
        t8 = ns()
        totals[0] += t1 - t0
        totals[1] += t2 - t1
        totals[2] += t3 - t2
        totals[3] += t5 - t4
        totals[4] += t6 - t5
        totals[5] += t8 - t7
    wall = time.perf_counter() - started
    bias = _timer_bias_ns()
    return {"wall_s": wall, "steps": n_steps, "theta": theta,
            "calls_s": {name: max(0.0, (total - bias * n_steps) * 1e-9)
                        for name, total in zip(CORE_CALLS, totals)}}

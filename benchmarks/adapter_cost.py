"""What the Python FMU adapters cost per FMI call, measured without FMI.

    python -m benchmarks.adapter_cost [--steps 2000] [--repeat 7] [--json PATH]

Instantiates ``TimoshenkoArmSlave``, ``AdaptiveFTCSlave`` and ``FaultyActuatorSlave`` directly (no
pythonfmu bridge, no ctypes) and runs the paper's closed loop through their slave methods in the
master's order per communication step: plant get_real (11 measurements), controller set_real (11)
/ get_real (3 commands), actuator set_real (3) / get_real (3 tau), plant set_real (3), then
do_step of plant, controller and actuator. Each call gets a fresh list of valueReferences, as
pythonfmu's bridge builds one per call. Next to it the same physics cores run alone (the oracle's
loop: ``measurement_vector``, ``evaluate``, ``do_step``, ``commit``, ``advance``).

Printed per call: adapter and core in us (timer around each call, timer bias removed), and the
adapter overhead = adapter - core; per step: the untimed 9-call loop (with the making of its 6
valueReference lists) against the untimed core loop. Every number is the median over
``--repeat`` runs of ``--steps`` steps. Extra lines: a second plant get_real of the 11
measurements (already computed) and a plant set_real of 3 values alone. Each run also checks
that the adapters and the cores end on the same hub angle, bit for bit.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time

from fmus.actuator.backlash import PAPER_CHANNELS, FaultyActuatorModel
from fmus.actuator.fmu import FaultyActuatorSlave
from fmus.controller.fmu import AdaptiveFTCSlave
from fmus.controller.laws import AdaptiveFTCLaw
from fmus.interface import CHANNEL_NAMES, COMMANDS, MEASUREMENT_NAMES
from fmus.plant.arm import DEFAULT_CELLS, ArmModel, ArmParameters, paper_disturbances
from fmus.plant.fmu import TimoshenkoArmSlave

STEP = 1e-3

#: the adapter calls of one communication step, in the master's order
CALLS = ("plant.getReal", "controller.setReal", "controller.getReal", "actuator.setReal",
         "actuator.getReal", "plant.setReal", "plant.doStep", "controller.doStep",
         "actuator.doStep")
#: the core call behind each adapter call (setReal only stores: no core call)
CORE_OF = {"plant.getReal": "measurement_vector", "controller.getReal": "law.evaluate",
           "actuator.getReal": "actuator.evaluate", "plant.doStep": "plant.advance",
           "controller.doStep": "law.do_step", "actuator.doStep": "actuator.commit"}
EXTRA = ("plant.getReal (computed)", "plant.setReal alone")


def _slave(cls):
    slave = cls(instance_name="bench", resources="/tmp", logger=None, visible=False)
    slave.setup_experiment(0.0, None, None)
    slave.enter_initialization_mode()
    slave.exit_initialization_mode()
    return slave


def _vrs(slave, names):
    vr_of = {variable.name: vr for vr, variable in slave.vars.items()}
    return [vr_of[name] for name in names]


def _timer_bias_ns(samples: int = 20000) -> float:
    ns = time.perf_counter_ns
    total = 0
    for _ in range(samples):
        a = ns()
        total += ns() - a
    return total / samples


def adapter_loop(steps: int, timed: bool) -> tuple[list[int], float, float]:
    """(per-call totals [ns] if ``timed``, loop wall time [s], final hub angle)."""
    plant, ctrl, act = (_slave(c) for c in (TimoshenkoArmSlave, AdaptiveFTCSlave,
                                            FaultyActuatorSlave))
    p_meas, p_tau = _vrs(plant, MEASUREMENT_NAMES), _vrs(plant, CHANNEL_NAMES)
    c_meas, c_cmd = _vrs(ctrl, MEASUREMENT_NAMES), _vrs(ctrl, COMMANDS)
    a_cmd, a_tau = _vrs(act, COMMANDS), _vrs(act, CHANNEL_NAMES)
    p_get, p_set, p_step = plant.get_real, plant.set_real, plant.do_step
    c_get, c_set, c_step = ctrl.get_real, ctrl.set_real, ctrl.do_step
    a_get, a_set, a_step = act.get_real, act.set_real, act.do_step
    exchange = [(p_get, p_meas), (c_set, c_meas), (c_get, c_cmd), (a_set, a_cmd),
                (a_get, a_tau), (p_set, p_tau)]  # the first six CALLS, in their order
    totals = [0] * len(CALLS)
    ns = time.perf_counter_ns
    started = time.perf_counter()
    for k in range(steps):
        t = k * STEP
        h = (k + 1) * STEP - t
        if timed:
            # gets and sets alternate: each get's values feed the set after it
            for i, (call, vrs) in enumerate(exchange):
                vrs = vrs[:]
                if i % 2 == 0:
                    t0 = ns()
                    values = call(vrs)
                    t1 = ns()
                else:
                    t0 = ns()
                    call(vrs, values)
                    t1 = ns()
                totals[i] += t1 - t0
            t0 = ns()
            p_step(t, h)
            t1 = ns()
            c_step(t, h)
            t2 = ns()
            a_step(t, h)
            t3 = ns()
            totals[6] += t1 - t0
            totals[7] += t2 - t1
            totals[8] += t3 - t2
        else:
            meas = p_get(p_meas[:])
            c_set(c_meas[:], meas)
            cmd = c_get(c_cmd[:])
            a_set(a_cmd[:], cmd)
            tau = a_get(a_tau[:])
            p_set(p_tau[:], tau)
            p_step(t, h)
            c_step(t, h)
            a_step(t, h)
    wall = time.perf_counter() - started
    return totals, wall, p_get(p_meas[:])[0]


def core_loop(steps: int, timed: bool) -> tuple[list[int], float, float]:
    """The same loop over the physics cores alone (the oracle's), totals in CALLS order."""
    import numpy as np

    plant = ArmModel(ArmParameters(), DEFAULT_CELLS)
    plant.set_paper_initial_state()
    law = AdaptiveFTCLaw()
    actuator = FaultyActuatorModel(PAPER_CHANNELS)
    buffer = np.zeros(len(MEASUREMENT_NAMES))
    totals = [0] * len(CALLS)
    ns = time.perf_counter_ns
    started = time.perf_counter()
    for k in range(steps):
        t = k * STEP
        h = (k + 1) * STEP - t
        if timed:
            t0 = ns()
            plant.measurement_vector(buffer)
            t1 = ns()
            m = buffer.tolist()
            t2 = ns()
            u, _ = law.evaluate(t, m)
            t3 = ns()
            tau, _, _ = actuator.evaluate(t, u)
            t4 = ns()
        else:
            plant.measurement_vector(buffer)
            m = buffer.tolist()
            u, _ = law.evaluate(t, m)
            tau, _, _ = actuator.evaluate(t, u)
        # the plant adds its external disturbance inputs (0 here) before the paper's d(t)
        f1, f2, f3 = tau[0] + 0.0, tau[1] + 0.0, tau[2] + 0.0

        def forces(time_, f1=f1, f2=f2, f3=f3):
            d1, d2, d3 = paper_disturbances(time_)
            return (f1 + d1, f2 + d2, f3 + d3)
        if timed:
            t5 = ns()
            plant.advance(t, h, forces)
            t6 = ns()
            law.do_step(t, h, m)
            t7 = ns()
            actuator.commit(t, u)
            t8 = ns()
            totals[0] += t1 - t0
            totals[2] += t3 - t2
            totals[4] += t4 - t3
            totals[6] += t6 - t5
            totals[7] += t7 - t6
            totals[8] += t8 - t7
        else:
            plant.advance(t, h, forces)
            law.do_step(t, h, m)
            actuator.commit(t, u)
    wall = time.perf_counter() - started
    plant.measurement_vector(buffer)
    return totals, wall, float(buffer[0])


def extra_calls(steps: int) -> list[int]:
    """Totals [ns] of a second get_real of the 11 measurements and of a set_real of 3 tau."""
    plant = _slave(TimoshenkoArmSlave)
    p_meas, p_tau = _vrs(plant, MEASUREMENT_NAMES), _vrs(plant, CHANNEL_NAMES)
    tau = [0.1, -0.2, 0.3]
    plant.get_real(p_meas[:])
    totals = [0, 0]
    ns = time.perf_counter_ns
    for _ in range(steps):
        vrs = p_meas[:]
        t0 = ns()
        plant.get_real(vrs)
        t1 = ns()
        totals[0] += t1 - t0
    for _ in range(steps):
        vrs = p_tau[:]
        t0 = ns()
        plant.set_real(vrs, tau)
        t1 = ns()
        totals[1] += t1 - t0
    return totals


def measure(steps: int, repeat: int) -> dict:
    bias = _timer_bias_ns()
    per_call = {name: [] for name in CALLS}
    per_core = {name: [] for name in CORE_OF}
    extra = {name: [] for name in EXTRA}
    step_adapter, step_core = [], []
    for _ in range(repeat):
        # adapter and core interleaved, so that a slow phase of the machine hits both
        totals, _, theta_adapter = adapter_loop(steps, timed=True)
        for name, total in zip(CALLS, totals):
            per_call[name].append(total / steps - bias)
        totals, _, theta_core = core_loop(steps, timed=True)
        for name, total in zip(CALLS, totals):
            if name in CORE_OF:
                per_core[name].append(total / steps - bias)
        if theta_adapter != theta_core:
            raise RuntimeError(f"adapter and core loops differ: theta {theta_adapter!r} != "
                               f"{theta_core!r}")
        step_adapter.append(adapter_loop(steps, timed=False)[1] / steps * 1e9)
        step_core.append(core_loop(steps, timed=False)[1] / steps * 1e9)
        for name, total in zip(EXTRA, extra_calls(steps)):
            extra[name].append(total / steps - bias)
    us = lambda samples: statistics.median(samples) / 1000.0  # noqa: E731
    calls = {}
    for name in CALLS:
        adapter = us(per_call[name])
        core = us(per_core[name]) if name in CORE_OF else 0.0
        calls[name] = {"adapter_us": adapter, "core_us": core, "overhead_us": adapter - core}
    adapter, core = us(step_adapter), us(step_core)
    return {"steps": steps, "repeat": repeat, "calls": calls,
            "step": {"adapter_us": adapter, "core_us": core, "overhead_us": adapter - core},
            "extra_us": {name: us(samples) for name, samples in extra.items()}}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=2000)
    parser.add_argument("--repeat", type=int, default=7)
    parser.add_argument("--json", type=str, default=None, help="also write the numbers here")
    args = parser.parse_args(argv)
    result = measure(args.steps, args.repeat)
    print(f"medians of {args.repeat} runs of {args.steps} steps, us per call")
    print(f"{'call':26s} {'adapter':>8s} {'core':>8s} {'overhead':>9s}   core call")
    for name, row in result["calls"].items():
        print(f"{name:26s} {row['adapter_us']:8.2f} {row['core_us']:8.2f} "
              f"{row['overhead_us']:9.2f}   {CORE_OF.get(name, '-')}")
    overhead = sum(row["overhead_us"] for row in result["calls"].values())
    print(f"{'sum of the 9 calls':26s} {'':8s} {'':8s} {overhead:9.2f}")
    step = result["step"]
    print(f"{'untimed step (9 calls)':26s} {step['adapter_us']:8.2f} {step['core_us']:8.2f} "
          f"{step['overhead_us']:9.2f}   the oracle's loop")
    for name, value in result["extra_us"].items():
        print(f"{name:26s} {value:8.2f}")
    if args.json:
        with open(args.json, "w") as handle:
            json.dump(result, handle, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())

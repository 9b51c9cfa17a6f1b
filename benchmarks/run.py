"""The benchmark suite: ``python -m benchmarks.run [--repeat 3] [--quick]
[--json benchmarks/results/latest.json] [--compare OLD.json] [--tracemalloc]``.

Measured in one run, medians of ``--repeat`` runs (see benchmarks/README.md):

1. the paper's 10 s closed loop through the FMUs with the project's master (default N and step):
   wall time and real-time factor;
2. the same loop with the in-process oracle (no FMI): co-simulation / oracle and the FMI
   boundary cost per communication step;
3. the per-step cost split (a timer around every FMI call of a minimal fmpy loop, the physics
   cores alone, and the project's master with less recording);
4. scaling with the grid N = 10 ... 320: wall time per simulated second and its exponent in N;
5. peak memory (ru_maxrss of a fresh process per case), profiles recorded vs not.

Results are saved as JSON; ``--compare OLD.json`` prints new/old per entry.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
import traceback
from pathlib import Path

from .common import (DEFAULT_FMU_DIR, RESULTS_DIR, ROOT, build_fmus, environment,
                     loglog_exponent, median, run_subprocess_json, source_hash, stats)

FULL = {
    "repeat": 3,
    "paper_stop": 10.0,           # the paper's run
    "recording_stop": 10.0,       # master with less recording
    "split_stop": 10.0,           # instrumented loops
    "scaling_n": (10, 20, 40, 80, 160, 320),
    "scaling_stop": {10: 4.0, 20: 4.0, 40: 4.0, 80: 4.0, 160: 2.0, 320: 2.0},
    "fit_min_n": 80,              # exponent fitted over N >= this
    "memory_n": 160,
    "memory_stop": 10.0,
    "memory_cases": ("imports", "oracle", "minimal", "signals", "all"),
}
QUICK = {
    "repeat": 1,
    "paper_stop": 1.0,
    "recording_stop": 0.5,
    "split_stop": 0.5,
    "scaling_n": (20, 80, 320),
    "scaling_stop": {20: 0.2, 80: 0.2, 320: 0.2},
    "fit_min_n": 80,
    "memory_n": 160,
    "memory_stop": 0.5,
    "memory_cases": ("signals", "all"),
}
STEP = 1e-3
OUTPUT_INTERVAL = 0.01
PROFILE_INTERVAL = 0.05
TARGET_BOUNDARY_US = 40.0
AIM_BOUNDARY_US = 20.0


# ---------------------------------------------------------------------------- measurements
def _master(fmu_dir, stop_time, n_cells=None, record=None, stepping="auto", time_calls=False):
    """One run of the project's master; returns (result, wall seconds of the whole API call,
    CPU seconds of this process during the call). ``stepping`` as in simulate_system."""
    from orchestration import simulate_system
    from orchestration.system.builtin import builtin_system

    # the built-in "paper" system as a SystemDescription: simulate_system("paper") would rebuild
    # the FMUs whenever fmus/ changes, i.e. change the code under test in the middle of a suite
    system = builtin_system("paper", fmu_dir, stop_time)
    cpu = time.process_time()
    started = time.perf_counter()
    report = simulate_system(system, fmu_dir=fmu_dir, stop_time=stop_time, step=STEP,
                             output_interval=OUTPUT_INTERVAL, profile_interval=PROFILE_INTERVAL,
                             set={"plant.n_cells": n_cells} if n_cells is not None else None,
                             record=record, figures=False, stepping=stepping,
                             time_calls=time_calls)
    return report.result, time.perf_counter() - started, time.process_time() - cpu


def _oracle(stop_time, n_cells):
    from fmus.oracle import run_closed_loop

    cpu = time.process_time()
    started = time.perf_counter()
    rows = run_closed_loop(stop_time=stop_time, step=STEP, controller="adaptive",
                           n_cells=n_cells, record_every=round(OUTPUT_INTERVAL / STEP))
    return rows, time.perf_counter() - started, time.process_time() - cpu


def default_cells() -> int:
    from fmus.plant.arm import DEFAULT_CELLS

    return int(DEFAULT_CELLS)


def warm_up(fmu_dir):
    """Load everything once (the first FMU load of a process is slower)."""
    from .steploop import core_loop, fmi_loop

    _master(fmu_dir, 0.1)
    _oracle(0.1, default_cells())
    fmi_loop(fmu_dir, stop_time=0.1, timed=False)
    core_loop(stop_time=0.1)


def _cold_run(fmu_dir, stop_time) -> float:
    """wall_time_s of the paper's run as ``timoshenko-cosim run`` does it, in a fresh process
    (first load of the FMUs' code included; no figures)."""
    import subprocess
    import tempfile

    with tempfile.TemporaryDirectory(prefix="bench_cold_") as out:
        subprocess.run([sys.executable, "-m", "orchestration.cli", "run", "paper", "--fmu-dir",
                        str(fmu_dir), "--stop-time", str(stop_time), "--out", out,
                        "--no-figures", "--quiet"], check=True, capture_output=True)
        return json.loads((Path(out) / "metrics.json").read_text())["wall_time_s"]


def measure_paper(cfg, fmu_dir) -> dict:
    import numpy as np

    from fmus.oracle import COLUMNS as oracle_columns

    n = default_cells()
    stop = cfg["paper_stop"]
    cosim, calls, oracle, steps = [], [], [], None
    cosim_cpu, oracle_cpu, python_stepping, same_recording, cold = [], [], [], [], []
    max_diff = 0.0
    stepping = None
    for _ in range(cfg["repeat"]):   # interleaved, so slow phases of the machine hit all
        result, call, cpu = _master(fmu_dir, stop)
        stepping = result.stepping
        rows, wall, ocpu = _oracle(stop, n)
        python_stepping.append(_master(fmu_dir, stop, stepping="python")[0].wall_time)
        # what the oracle records (its 12 signals every 0.01 s, no profiles, no diagnostics)
        same_recording.append(_master(fmu_dir, stop, record=list(oracle_columns))[0].wall_time)
        cold.append(_cold_run(fmu_dir, stop))
        cosim.append(result.wall_time)
        calls.append(call)
        oracle.append(wall)
        cosim_cpu.append(cpu)
        oracle_cpu.append(ocpu)
        steps = result.steps
        if len(rows) == len(result.signals):
            max_diff = max(max_diff, float(np.max(np.abs(rows["plant.theta"]
                                                         - result.signals["plant.theta"]))))
        else:
            max_diff = float("nan")
    c, o, cp, cs = median(cosim), median(oracle), median(python_stepping), median(same_recording)
    cc, oc = median(cosim_cpu), median(oracle_cpu)
    setup = median([_master(fmu_dir, STEP)[0].wall_time for _ in range(cfg["repeat"])])
    return {
        "cosim_call_cpu_s": stats(cosim_cpu), "oracle_cpu_s": stats(oracle_cpu),
        "ratio_cosim_oracle_cpu": cc / oc, "boundary_cpu_us_per_step": (cc - oc) / steps * 1e6,
        "n_cells": n, "stop_time": stop, "step": STEP, "steps": steps,
        "cosim_setup_s": setup,
        "boundary_us_per_step_without_setup": (c - setup - o) / steps * 1e6,
        "cosim_wall_s": stats(cosim), "cosim_call_s": stats(calls), "oracle_wall_s": stats(oracle),
        "cosim_rtf": stop / c, "oracle_rtf": stop / o, "ratio_cosim_oracle": c / o,
        "boundary_us_per_step": (c - o) / steps * 1e6,
        "cosim_us_per_step": c / steps * 1e6, "oracle_us_per_step": o / steps * 1e6,
        "max_abs_theta_difference_rad": max_diff,
        "stepping": stepping, "python_stepping_wall_s": stats(python_stepping),
        "python_stepping_boundary_us_per_step": (cp - o) / steps * 1e6,
        "same_recording_wall_s": stats(same_recording),
        "same_recording_boundary_us_per_step": (cs - o) / steps * 1e6,
        "cold_process_wall_s": stats(cold),
    }


def measure_recording(cfg, fmu_dir) -> dict:
    """The master with everything recorded (default), every signal but no profile, and
    plant.theta only."""
    from .memory_case import signal_patterns

    stop = cfg["recording_stop"]
    variants = {"all": None, "signals": signal_patterns(fmu_dir), "theta_only": ["plant.theta"]}
    walls = {name: [] for name in variants}
    cpus = {name: [] for name in variants}
    steps = None
    for _ in range(cfg["repeat"]):
        for name, record in variants.items():
            result, _, cpu = _master(fmu_dir, stop, record=record)
            walls[name].append(result.wall_time)
            cpus[name].append(cpu)
            steps = result.steps
    out = {"stop_time": stop, "steps": steps}
    for name, values in walls.items():
        out[f"{name}_wall_s"] = stats(values)
    m = {name: median(values) for name, values in walls.items()}
    out["recording_us_per_step"] = (m["all"] - m["theta_only"]) / steps * 1e6
    out["profile_recording_us_per_step"] = (m["all"] - m["signals"]) / steps * 1e6
    m = {name: median(values) for name, values in cpus.items()}
    for name, values in cpus.items():
        out[f"{name}_cpu_s"] = stats(values)
    out["recording_cpu_us_per_step"] = (m["all"] - m["theta_only"]) / steps * 1e6
    out["profile_recording_cpu_us_per_step"] = (m["all"] - m["signals"]) / steps * 1e6
    return out


def measure_split(cfg, fmu_dir) -> dict:
    from .steploop import CORE_CALLS, FMI_CALLS, core_loop, fmi_loop

    stop = cfg["split_stop"]
    timed, untimed, cores, master, master_setup, master_calls = [], [], [], [], [], []
    for _ in range(cfg["repeat"]):
        # the project's master with a clock around each call inside its own (compiled) loop
        master_calls.append(_master(fmu_dir, stop, time_calls=True)[0])
        timed.append(fmi_loop(fmu_dir, stop_time=stop, step=STEP, timed=True))
        untimed.append(fmi_loop(fmu_dir, stop_time=stop, step=STEP, timed=False))
        cores.append(core_loop(stop_time=stop, step=STEP))
        result, _, _ = _master(fmu_dir, stop)
        master.append(result.wall_time)
        master_setup.append(_master(fmu_dir, STEP)[0].wall_time)  # setup + 1 step
    steps = timed[0]["steps"]
    us = lambda seconds: seconds / steps * 1e6  # noqa: E731
    fmi_calls = {name: us(median([r["calls_s"][name] for r in timed])) for name in FMI_CALLS}
    in_master = {name: us(median([_master_call_seconds(r)[name] for r in master_calls]))
                 for name in FMI_CALLS}
    core_calls = {name: us(median([r["calls_s"][name] for r in cores])) for name in CORE_CALLS}
    setup = median([r["setup_s"] for r in untimed])
    minimal_loop = us(median([r["loop_s"] for r in untimed]))
    master_loop = us(median(master) - median(master_setup))
    timed_sum = sum(fmi_calls.values())
    by_block = {
        "plant": fmi_calls["plant.getReal"] + fmi_calls["plant.setReal"] + fmi_calls["plant.doStep"],
        "controller": (fmi_calls["controller.setReal"] + fmi_calls["controller.getReal"]
                       + fmi_calls["controller.doStep"]),
        "actuator": (fmi_calls["actuator.setReal"] + fmi_calls["actuator.getReal"]
                     + fmi_calls["actuator.doStep"]),
    }
    by_block_core = {
        "plant": core_calls["plant.measurements"] + core_calls["plant.advance"],
        "controller": core_calls["controller.evaluate"] + core_calls["controller.do_step"],
        "actuator": core_calls["actuator.evaluate"] + core_calls["actuator.commit"],
    }
    get_set = sum(v for k, v in fmi_calls.items() if k.endswith(("getReal", "setReal")))
    do_steps = sum(v for k, v in fmi_calls.items() if k.endswith("doStep"))
    same = all(r["final_theta"] == timed[0]["final_theta"] for r in timed + untimed)
    return {
        "stop_time": stop, "steps": steps, "n_cells": default_cells(),
        "fmi_call_us": fmi_calls, "core_call_us": core_calls, "master_call_us": in_master,
        "master_stepping": master_calls[0].stepping,
        "by_block_fmi_us": by_block, "by_block_core_us": by_block_core,
        "get_set_us": get_set, "do_step_us": do_steps, "recording_us": fmi_calls["recording"],
        "timed_calls_sum_us": timed_sum,
        "minimal_loop_us": minimal_loop,
        "core_loop_us": us(median([r["wall_s"] for r in cores])),
        "core_calls_sum_us": sum(core_calls.values()),
        "setup_s": setup, "master_setup_s": median(master_setup),
        "master_loop_us": master_loop,
        "master_overhead_us": master_loop - minimal_loop,
        "master_wall_s": stats(master),
        "timer_bias_ns": median([r["timer_bias_ns"] for r in timed]),
        "loops_agree": bool(same),
    }


def _master_call_seconds(result) -> dict:
    """FMI_CALLS name -> seconds from a master result's call_times ("plant", "fmi2GetReal[11]"
    -> "plant.getReal"; the recording -> "recording")."""
    out = {}
    for component, call, seconds in result.call_times:
        if component == "master":
            name = call
        else:
            kind = call.split("[")[0].removeprefix("fmi2")
            name = f"{component}.{kind[0].lower()}{kind[1:]}"
        out[name] = out.get(name, 0.0) + seconds
    return out


def measure_scaling(cfg, fmu_dir) -> dict:
    per_n = {}
    for n in cfg["scaling_n"]:
        stop = cfg["scaling_stop"][n]
        cosim, oracle, cosim_1, oracle_1, steps = [], [], [], [], None
        ccpu, ocpu, ccpu_1, ocpu_1 = [], [], [], []
        for _ in range(cfg["repeat"]):
            result, _, cpu = _master(fmu_dir, stop, n_cells=n)
            _, wall, o_cpu = _oracle(stop, n)
            cosim.append(result.wall_time)
            oracle.append(wall)
            ccpu.append(cpu)
            ocpu.append(o_cpu)
            steps = result.steps
            short, _, cpu = _master(fmu_dir, STEP, n_cells=n)  # setup + 1 step
            cosim_1.append(short.wall_time)
            ccpu_1.append(cpu)
            _, wall, o_cpu = _oracle(STEP, n)
            oracle_1.append(wall)
            ocpu_1.append(o_cpu)
        c, o = median(cosim), median(oracle)
        c1, o1 = median(cosim_1), median(oracle_1)
        cpu_c = (median(ccpu) - median(ccpu_1)) / (stop - STEP)
        cpu_o = (median(ocpu) - median(ocpu_1)) / (stop - STEP)
        per_n[n] = {"stop_time": stop, "steps": steps,
                    "cosim_s_per_sim_s": c / stop, "oracle_s_per_sim_s": o / stop,
                    # marginal cost: the run minus a 1-step run (setup), per simulated second
                    "cosim_marginal_s_per_sim_s": (c - c1) / (stop - STEP),
                    "oracle_marginal_s_per_sim_s": (o - o1) / (stop - STEP),
                    "cosim_setup_s": c1, "oracle_setup_s": o1,
                    "ratio_cosim_oracle": c / o, "boundary_us_per_step": (c - o) / steps * 1e6,
                    "boundary_marginal_us_per_step": ((c - c1) - (o - o1)) / (steps - 1) * 1e6,
                    "cosim_cpu_marginal_s_per_sim_s": cpu_c, "oracle_cpu_marginal_s_per_sim_s": cpu_o,
                    "boundary_cpu_us_per_step": (cpu_c - cpu_o) * STEP * 1e6,
                    "cosim_wall_s": stats(cosim), "oracle_wall_s": stats(oracle)}
    big = [n for n in cfg["scaling_n"] if n >= cfg["fit_min_n"]]
    ns = list(cfg["scaling_n"])
    fit = {}
    for what in ("cosim", "oracle"):
        for label, key in (("", f"{what}_s_per_sim_s"),
                           ("marginal_", f"{what}_marginal_s_per_sim_s"),
                           ("cpu_", f"{what}_cpu_marginal_s_per_sim_s")):
            values = [per_n[n][key] for n in big]
            if all(v > 0 for v in values):
                fit[f"{what}_{label}exponent"] = loglog_exponent(big, values)
            values = [per_n[n][key] for n in ns]
            if all(v > 0 for v in values):
                fit[f"{what}_{label}exponent_all_n"] = loglog_exponent(ns, values)
    boundary = [per_n[n]["boundary_marginal_us_per_step"] for n in big]
    if all(b > 0 for b in boundary):
        fit["boundary_marginal_exponent"] = loglog_exponent(big, boundary)
    boundary = [per_n[n]["boundary_cpu_us_per_step"] for n in big]
    if all(b > 0 for b in boundary):
        fit["boundary_cpu_exponent"] = loglog_exponent(big, boundary)
    return {"per_n": {str(n): v for n, v in per_n.items()}, "fit_n": big, **fit}


def measure_memory(cfg, fmu_dir, tracemalloc: bool) -> dict:
    cases = {}
    base = ["-m", "benchmarks.memory_case"]
    common = ["--fmu-dir", str(fmu_dir), "--n-cells", str(cfg["memory_n"]),
              "--stop-time", str(cfg["memory_stop"])]
    for case in cfg["memory_cases"]:
        cases[case] = run_subprocess_json(base + [case] + common)
    if tracemalloc:
        for case in ("signals", "all"):
            traced = run_subprocess_json(base + [case] + common + ["--tracemalloc"])
            cases[case]["tracemalloc_peak_bytes"] = traced["tracemalloc_peak_bytes"]
    out = {"n_cells": cfg["memory_n"], "stop_time": cfg["memory_stop"], "cases": cases,
           "measure": "VmHWM (peak resident set) of a fresh process per case, reset after the "
                      "imports; whole process incl. interpreter, numpy, FMU binaries; "
                      "ru_maxrss is not used: a subprocess inherits its parent's peak in it"}
    if "signals" in cases and "all" in cases:
        on, off = cases["all"], cases["signals"]
        out["profiles_on_minus_off_rss_bytes"] = on["rss_peak_bytes"] - on["rss_after_imports_bytes"] - (
            off["rss_peak_bytes"] - off["rss_after_imports_bytes"])
        if "tracemalloc_peak_bytes" in on:
            out["profiles_on_minus_off_traced_bytes"] = (on["tracemalloc_peak_bytes"]
                                                         - off["tracemalloc_peak_bytes"])
    return out


# ---------------------------------------------------------------------------- entries
def entries(results: dict) -> dict:
    """The flat list of numbers a later run is compared with: name -> value, unit, better."""
    e = {}

    def put(name, value, unit, better="lower"):
        if value is not None:
            e[name] = {"value": float(value), "unit": unit, "better": better}

    p = results.get("paper")
    if p:
        put("paper.cosim_wall_s", p["cosim_wall_s"]["median"], "s")
        put("paper.cosim_rtf", p["cosim_rtf"], "sim s / wall s", "higher")
        put("paper.oracle_wall_s", p["oracle_wall_s"]["median"], "s")
        put("paper.ratio_cosim_oracle", p["ratio_cosim_oracle"], "1")
        put("paper.boundary_us_per_step", p["boundary_us_per_step"], "us")
        put("paper.boundary_us_per_step_without_setup", p["boundary_us_per_step_without_setup"],
            "us")
        put("paper.cosim_setup_s", p["cosim_setup_s"], "s")
        put("paper.ratio_cosim_oracle_cpu", p["ratio_cosim_oracle_cpu"], "1")
        put("paper.boundary_cpu_us_per_step", p["boundary_cpu_us_per_step"], "us")
        if "python_stepping_wall_s" in p:
            put("paper.python_stepping_wall_s", p["python_stepping_wall_s"]["median"], "s")
            put("paper.python_stepping_boundary_us_per_step",
                p["python_stepping_boundary_us_per_step"], "us")
        if "cold_process_wall_s" in p:
            put("paper.cold_process_wall_s", p["cold_process_wall_s"]["median"], "s")
        if "same_recording_wall_s" in p:
            put("paper.same_recording_wall_s", p["same_recording_wall_s"]["median"], "s")
            put("paper.same_recording_boundary_us_per_step",
                p["same_recording_boundary_us_per_step"], "us")
    r = results.get("recording")
    if r:
        for name in ("all", "signals", "theta_only"):
            put(f"recording.{name}_us_per_step", r[f"{name}_wall_s"]["median"] / r["steps"] * 1e6,
                "us")
    s = results.get("split")
    if s:
        for name, value in s["fmi_call_us"].items():
            put(f"split.fmi.{name}_us", value, "us")
        for name, value in s["core_call_us"].items():
            put(f"split.core.{name}_us", value, "us")
        put("split.minimal_loop_us", s["minimal_loop_us"], "us")
        put("split.master_loop_us", s["master_loop_us"], "us")
        put("split.master_overhead_us", s["master_overhead_us"], "us")
        put("split.core_loop_us", s["core_loop_us"], "us")
    sc = results.get("scaling")
    if sc:
        for n, v in sc["per_n"].items():
            put(f"scaling.N{n}.cosim_s_per_sim_s", v["cosim_s_per_sim_s"], "s/s")
            put(f"scaling.N{n}.oracle_s_per_sim_s", v["oracle_s_per_sim_s"], "s/s")
            put(f"scaling.N{n}.cosim_marginal_s_per_sim_s", v["cosim_marginal_s_per_sim_s"], "s/s")
            put(f"scaling.N{n}.oracle_marginal_s_per_sim_s", v["oracle_marginal_s_per_sim_s"],
                "s/s")
            put(f"scaling.N{n}.boundary_marginal_us_per_step", v["boundary_marginal_us_per_step"],
                "us")
            put(f"scaling.N{n}.cosim_cpu_s_per_sim_s", v["cosim_cpu_marginal_s_per_sim_s"], "s/s")
            put(f"scaling.N{n}.oracle_cpu_s_per_sim_s", v["oracle_cpu_marginal_s_per_sim_s"], "s/s")
        for key in ("cosim_exponent", "oracle_exponent", "cosim_marginal_exponent",
                    "oracle_marginal_exponent", "cosim_cpu_exponent", "oracle_cpu_exponent"):
            put(f"scaling.{key}", sc.get(key), "1", None)
    m = results.get("memory")
    if m:
        for case, v in m["cases"].items():
            put(f"memory.{case}.rss_peak_MiB", v["rss_peak_bytes"] / 2**20, "MiB")
            if "tracemalloc_peak_bytes" in v:
                put(f"memory.{case}.traced_peak_MiB", v["tracemalloc_peak_bytes"] / 2**20, "MiB")
    return e


# ---------------------------------------------------------------------------- printing
def _table(rows, header=None) -> str:
    rows = [header] + rows if header else rows
    widths = [max(len(str(r[i])) for r in rows) for i in range(len(rows[0]))]
    lines = []
    for j, r in enumerate(rows):
        cells = [str(c).ljust(w) if i == 0 else str(c).rjust(w) for i, (c, w) in
                 enumerate(zip(r, widths))]
        lines.append("  ".join(cells).rstrip())
        if header and j == 0:
            lines.append("  ".join("-" * w for w in widths))
    return "\n".join(lines)


def _f(x, digits=3):
    return "-" if x is None else f"{x:.{digits}g}" if abs(x) < 1000 else f"{x:.0f}"


def _spread(s):
    return f"{s['median']:.3f} ({s['min']:.3f}-{s['max']:.3f})"


def report(results: dict, cfg: dict) -> str:
    out = []
    env = results["environment"]
    out.append(f"benchmarks.run ({results['mode']}, medians of {cfg['repeat']} run(s); "
               f"source {env['source_hash']}; {env['cpus']} CPU {env['processor']}; "
               f"load {env['load_average_start'][0]:.2f} -> {env['load_average_end'][0]:.2f})")
    p = results.get("paper")
    if p:
        verdict = ("meets the target" if p["boundary_us_per_step"] <= AIM_BOUNDARY_US else
                   "within the target" if p["boundary_us_per_step"] <= TARGET_BOUNDARY_US
                   else "ABOVE the target")
        out += ["", f"1-2. The paper's closed loop: {p['stop_time']:g} s, step {p['step']:g} s, "
                f"N = {p['n_cells']}, {p['steps']} steps",
                _table([
                    [f"co-simulation (master, FMUs; {p.get('stepping') or '?'} stepping)",
                     _spread(p["cosim_wall_s"]),
                     f"{p['cosim_rtf']:.2f}", f"{p['cosim_us_per_step']:.1f}"],
                    *([["same, Python stepping", _spread(p["python_stepping_wall_s"]),
                        f"{p['stop_time'] / p['python_stepping_wall_s']['median']:.2f}",
                        f"{p['python_stepping_wall_s']['median'] / p['steps'] * 1e6:.1f}"]]
                      if "python_stepping_wall_s" in p else []),
                    *([["same, recording only the oracle's 12 signals",
                        _spread(p["same_recording_wall_s"]),
                        f"{p['stop_time'] / p['same_recording_wall_s']['median']:.2f}",
                        f"{p['same_recording_wall_s']['median'] / p['steps'] * 1e6:.1f}"]]
                      if "same_recording_wall_s" in p else []),
                    *([["same, first run of a fresh process (timoshenko-cosim run)",
                        _spread(p["cold_process_wall_s"]),
                        f"{p['stop_time'] / p['cold_process_wall_s']['median']:.2f}",
                        f"{p['cold_process_wall_s']['median'] / p['steps'] * 1e6:.1f}"]]
                      if "cold_process_wall_s" in p else []),
                    ["oracle (same cores, no FMI)", _spread(p["oracle_wall_s"]),
                     f"{p['oracle_rtf']:.2f}", f"{p['oracle_us_per_step']:.1f}"],
                ], ["", "wall s (min-max)", "real-time factor", "us/step"]),
                f"co-simulation / oracle = {p['ratio_cosim_oracle']:.2f}; FMI boundary cost "
                f"(cosim - oracle)/steps = {p['boundary_us_per_step']:.1f} us/step "
                f"(target <= {TARGET_BOUNDARY_US:g}, aim {AIM_BOUNDARY_US:g}: {verdict})"
                + (f"; with Python stepping {p['python_stepping_boundary_us_per_step']:.1f} us/step"
                   if "python_stepping_boundary_us_per_step" in p else "")
                + (f"; recording what the oracle records "
                   f"{p['same_recording_boundary_us_per_step']:.1f} us/step"
                   if "same_recording_boundary_us_per_step" in p else ""),
                f"setup (a 1-step run: extract, instantiate, initialise) {p['cosim_setup_s'] * 1e3:.0f} ms; "
                f"without it the boundary costs {p['boundary_us_per_step_without_setup']:.1f} us/step",
                f"CPU time of this process (robust to other load): cosim call "
                f"{p['cosim_call_cpu_s']['median']:.3f} s, oracle {p['oracle_cpu_s']['median']:.3f} s, "
                f"ratio {p['ratio_cosim_oracle_cpu']:.2f}, boundary {p['boundary_cpu_us_per_step']:.1f} us/step",
                f"whole simulate_system call (incl. reading/checking the model descriptions): "
                f"{p['cosim_call_s']['median']:.3f} s; |theta_cosim - theta_oracle| max = "
                f"{p['max_abs_theta_difference_rad']:.2g} rad",
                "real-time factor = simulated s / wall s (> 1: faster than real time)"]
    s = results.get("split")
    if s:
        f, c = s["fmi_call_us"], s["core_call_us"]
        in_master = s.get("master_call_us", {})
        rows = [
            ["plant doStep", f["plant.doStep"], c["plant.advance"], "advance"],
            ["plant getReal 11 measurements", f["plant.getReal"], c["plant.measurements"],
             "measurement_vector"],
            ["plant setReal tau", f["plant.setReal"], None, ""],
            ["controller setReal 11", f["controller.setReal"], None, ""],
            ["controller getReal 3 commands", f["controller.getReal"], c["controller.evaluate"],
             "evaluate"],
            ["controller doStep", f["controller.doStep"], c["controller.do_step"], "do_step"],
            ["actuator setReal 3", f["actuator.setReal"], None, ""],
            ["actuator getReal 3", f["actuator.getReal"], c["actuator.evaluate"], "evaluate"],
            ["actuator doStep", f["actuator.doStep"], c["actuator.commit"], "commit"],
            ["recording (amortised)", f["recording"], None, ""],
        ]
        keys = ["plant.doStep", "plant.getReal", "plant.setReal", "controller.setReal",
                "controller.getReal", "controller.doStep", "actuator.setReal", "actuator.getReal",
                "actuator.doStep", "recording"]
        table = []
        for key, (name, a, b, core) in zip(keys, rows):
            m = in_master.get(key)
            table.append([name, _f(a), _f(b), _f(a - b) if b is not None else _f(a), core,
                          _f(m) if m is not None else "-",
                          (_f(m - b) if b is not None else _f(m)) if m is not None else "-"])
        master_sum = sum(in_master.values()) if in_master else None
        table.append(["sum", _f(s["timed_calls_sum_us"]), _f(s["core_calls_sum_us"]),
                      _f(s["timed_calls_sum_us"] - s["core_calls_sum_us"]), "",
                      _f(master_sum) if master_sum is not None else "-",
                      _f(master_sum - s["core_calls_sum_us"]) if master_sum is not None else "-"])
        out += ["", f"3. Per-step cost split, us per communication step (N = {s['n_cells']}, "
                f"{s['stop_time']:g} s, timer bias {s['timer_bias_ns']:.0f} ns/call removed)",
                _table(table, ["call", "minimal loop", "core alone", "FMI layer", "core call",
                               f"in the master ({s.get('master_stepping') or '?'})",
                               "FMI layer there"]),
                "minimal loop: fmpy's FMU2Slave driven from Python, a timer around each call; "
                "in the master: the project's master (time_calls=True), timed inside its own "
                "loop; FMI layer = call - core alone"]
        blocks = [[name, _f(s["by_block_fmi_us"][name]), _f(s["by_block_core_us"][name]),
                   _f(s["by_block_fmi_us"][name] - s["by_block_core_us"][name])]
                  for name in ("plant", "controller", "actuator")]
        out += ["", _table(blocks + [
            ["all getReal/setReal of the exchange", _f(s["get_set_us"]), "", ""],
            ["all doStep", _f(s["do_step_us"]), "", ""],
            ["recording", _f(s["recording_us"]), "", ""],
        ], ["by block / by kind", "via FMI", "core alone", "FMI layer"])]
        out += ["", _table([
            ["physics cores alone (oracle loop, timed)", _f(s["core_loop_us"])],
            ["minimal fmpy loop (untimed, loop only)", _f(s["minimal_loop_us"])],
            ["project master (wall - a 1-step run)", _f(s["master_loop_us"])],
            ["  master - minimal loop (< 0: the master's compiled stepping is faster)",
             _f(s["master_overhead_us"])],
            ["setup of the minimal loop (read, extract, instantiate, init) [ms]",
             _f(s["setup_s"] * 1e3)],
            ["setup of the master (a 1-step run) [ms]", _f(s["master_setup_s"] * 1e3)],
        ], ["loop", "us/step"])]
        if not s["loops_agree"]:
            out.append("WARNING: the instrumented loops did not reproduce the same final theta")
    r = results.get("recording")
    if r:
        out += ["", f"   master with less recording ({r['stop_time']:g} s, N default):",
                _table([
                    ["everything (default: signals every 0.01 s, profiles every 0.05 s)",
                     _spread(r["all_wall_s"])],
                    ["every signal, no profile", _spread(r["signals_wall_s"])],
                    ["plant.theta only", _spread(r["theta_only_wall_s"])],
                ], ["record", "wall s"]),
                f"   recording costs {r['recording_us_per_step']:.1f} us/step "
                f"(of which profiles {r['profile_recording_us_per_step']:.1f}); in CPU time "
                f"{r['recording_cpu_us_per_step']:.1f} (profiles {r['profile_recording_cpu_us_per_step']:.1f})"]
    sc = results.get("scaling")
    if sc:
        rows = []
        for n, v in sc["per_n"].items():
            rows.append([n, f"{v['stop_time']:g}", f"{v['cosim_s_per_sim_s']:.3f}",
                         f"{v['cosim_marginal_s_per_sim_s']:.3f}",
                         f"{v['oracle_s_per_sim_s']:.3f}", f"{v['ratio_cosim_oracle']:.2f}",
                         f"{v['boundary_marginal_us_per_step']:.1f}",
                         f"{v['cosim_cpu_marginal_s_per_sim_s']:.3f}",
                         f"{v['oracle_cpu_marginal_s_per_sim_s']:.3f}",
                         f"{v['boundary_cpu_us_per_step']:.1f}",
                         f"{v['cosim_setup_s'] * 1e3:.0f}"])

        def exponent(key):
            return f"N^{sc[key]:.2f}" if key in sc else "n/a"
        out += ["", f"4. Scaling with the grid (step {STEP:g} s; wall s per simulated s)",
                _table(rows, ["N", "sim s", "cosim", "cosim marginal", "oracle",
                              "cosim/oracle", "boundary us/step", "CPU cosim", "CPU oracle",
                              "CPU boundary us/step", "cosim setup ms"]),
                f"growth exponent, log-log fit over N = {', '.join(map(str, sc['fit_n']))}: "
                f"cosim {exponent('cosim_exponent')} (marginal {exponent('cosim_marginal_exponent')}), "
                f"oracle {exponent('oracle_exponent')}, "
                f"FMI boundary {exponent('boundary_marginal_exponent')}",
                f"same fit on CPU time (marginal): cosim {exponent('cosim_cpu_exponent')}, "
                f"oracle {exponent('oracle_cpu_exponent')}, FMI boundary "
                f"{exponent('boundary_cpu_exponent')}",
                f"over all N: cosim {exponent('cosim_exponent_all_n')}, "
                f"oracle {exponent('oracle_exponent_all_n')}; CPU: cosim "
                f"{exponent('cosim_cpu_exponent_all_n')}, oracle {exponent('oracle_cpu_exponent_all_n')}",
                "marginal = (run - a 1-step run) / (sim s - 1 step): the cost without the setup; "
                "boundary = marginal cosim - marginal oracle, per step; CPU = the same with the "
                "process's CPU time"]
    m = results.get("memory")
    if m:
        labels = {"imports": "imports only", "oracle": "oracle",
                  "minimal": "cosim, plant.theta only", "signals": "cosim, profiles off",
                  "all": "cosim, profiles on (default)"}
        rows = []
        for case, v in m["cases"].items():
            rows.append([labels[case], f"{v['rss_peak_bytes'] / 2**20:.1f}",
                         f"{(v['rss_peak_bytes'] - v['rss_after_imports_bytes']) / 2**20:.1f}",
                         f"{v['tracemalloc_peak_bytes'] / 2**20:.2f}"
                         if "tracemalloc_peak_bytes" in v else "-",
                         f"{(v.get('signals_bytes', 0) + v.get('profiles_bytes', 0)) / 1024:.0f}"])
        out += ["", f"5. Peak memory, fresh process per case (N = {m['n_cells']}, "
                f"{m['stop_time']:g} s; peak resident set VmHWM of the whole process, reset after the "
                f"imports)",
                _table(rows, ["case", "peak RSS MiB", "run adds MiB", "traced peak MiB",
                              "result KiB"])]
        if "profiles_on_minus_off_rss_bytes" in m:
            line = (f"profiles on - off: {m['profiles_on_minus_off_rss_bytes'] / 2**20:+.2f} MiB "
                    f"peak RSS increment")
            if "profiles_on_minus_off_traced_bytes" in m:
                line += (f", {m['profiles_on_minus_off_traced_bytes'] / 2**20:+.2f} MiB traced "
                         f"Python allocations")
            out.append(line + " (profiles are 2 x 41 points, every 0.05 s)")
    if env.get("source_hash_end", env["source_hash"]) != env["source_hash"]:
        out += ["", f"WARNING: fmus/ or orchestration/ changed during the run "
                f"({env['source_hash']} -> {env['source_hash_end']}): the FMUs were built from "
                f"the first, the oracle, the master and the memory cases may mix both"]
    for section, error in results.get("errors", {}).items():
        out += ["", f"FAILED section {section}: {error.splitlines()[-1] if error else ''}"]
    return "\n".join(out)


def compare(new: dict, old: dict) -> str:
    rows = []
    a, b = new.get("entries", {}), old.get("entries", {})
    for name in list(a) + [n for n in b if n not in a]:
        if name not in a or name not in b:
            rows.append([name, _f(b[name]["value"]) if name in b else "-",
                         _f(a[name]["value"]) if name in a else "-", "-", ""])
            continue
        nv, ov = a[name]["value"], b[name]["value"]
        ratio = nv / ov if ov else float("nan")
        better = a[name].get("better")
        verdict = ""
        if better in ("lower", "higher") and ov and abs(nv - ov) > 0.05 * abs(ov):
            # by the difference, not the ratio: some entries (master - minimal loop) are < 0
            improved = nv < ov if better == "lower" else nv > ov
            verdict = "better" if improved else "worse"
        rows.append([name, _f(ov, 4), _f(nv, 4), f"{ratio:.3f}", verdict])
    head = (f"compare: new {new['environment']['source_hash']} ({new['mode']}, "
            f"{new['environment']['date']}) / old {old['environment']['source_hash']} "
            f"({old['mode']}, {old['environment']['date']})")
    if new["mode"] != old["mode"]:
        head += "\nWARNING: different modes: the ratios compare different run lengths"
    return head + "\n" + _table(rows, ["entry", "old", "new", "new/old", "(>5 %)"])


# ---------------------------------------------------------------------------- main
def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.run", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeat", type=int, default=None,
                        help="runs per measurement, medians reported (default 3; 1 with --quick)")
    parser.add_argument("--quick", action="store_true", help="smoke run of a few seconds")
    parser.add_argument("--json", type=Path, default=RESULTS_DIR / "latest.json",
                        help="where to save the results (default benchmarks/results/latest.json)")
    parser.add_argument("--compare", type=Path, default=None, metavar="OLD.json",
                        help="print new/old of every entry against an earlier results file")
    parser.add_argument("--fmu-dir", type=Path, default=DEFAULT_FMU_DIR,
                        help=f"FMU folder, built when missing or stale (default "
                             f"{DEFAULT_FMU_DIR.relative_to(ROOT)})")
    parser.add_argument("--tracemalloc", action="store_true",
                        help="also trace the Python allocations of the profiles on/off memory "
                             "cases (slow: ~10x the run time)")
    parser.add_argument("--only", nargs="+", default=None,
                        choices=("paper", "split", "recording", "scaling", "memory"),
                        help="run only these sections")
    args = parser.parse_args(argv)
    cfg = dict(QUICK if args.quick else FULL)
    if args.repeat is not None:
        if args.repeat < 1:
            parser.error("--repeat must be >= 1")
        cfg["repeat"] = args.repeat
    old = json.loads(args.compare.read_text()) if args.compare is not None else None

    os.chdir(ROOT)
    started = time.perf_counter()
    env = environment()
    fmu_dir = build_fmus(args.fmu_dir.resolve())
    results = {"suite": "benchmarks.run", "format": 1, "mode": "quick" if args.quick else "full",
               "environment": env,
               "config": {k: (v if not isinstance(v, dict) else {str(a): b for a, b in v.items()})
                          for k, v in cfg.items()}, "errors": {}}
    warm_up(fmu_dir)
    sections = [("paper", lambda: measure_paper(cfg, fmu_dir)),
                ("split", lambda: measure_split(cfg, fmu_dir)),
                ("recording", lambda: measure_recording(cfg, fmu_dir)),
                ("scaling", lambda: measure_scaling(cfg, fmu_dir)),
                ("memory", lambda: measure_memory(cfg, fmu_dir, args.tracemalloc))]
    for name, run in sections:
        if args.only and name not in args.only:
            continue
        t = time.perf_counter()
        print(f"[{name}] ...", file=sys.stderr, flush=True)
        try:
            results[name] = run()
        except Exception:
            results["errors"][name] = traceback.format_exc()
            print(results["errors"][name], file=sys.stderr)
        print(f"[{name}] {time.perf_counter() - t:.1f} s", file=sys.stderr, flush=True)
    env["load_average_end"] = list(os.getloadavg())
    env["source_hash_end"] = source_hash()
    results["suite_seconds"] = time.perf_counter() - started
    results["entries"] = entries(results)

    print(report(results, cfg))
    if args.quick:
        print("\n(quick mode: single short runs, the timings are a smoke test, not measurements)")
    print(f"\n(suite took {results['suite_seconds']:.0f} s)")
    if args.json:
        path = args.json if args.json.is_absolute() else ROOT / args.json
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(results, indent=1) + "\n")
        print(f"saved {path.relative_to(ROOT) if path.is_relative_to(ROOT) else path}")
    if old is not None:
        print()
        print(compare(results, old))
    return 1 if results["errors"] else 0


if __name__ == "__main__":
    sys.exit(main())

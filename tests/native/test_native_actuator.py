"""The native (C) actuator FMU FaultyActuatorC against the Python FaultyActuator.

The C FMU stands for a block exported by a third-party tool: same interface (fmus/interface.py),
no Python inside. Built by ``timoshenko-cosim build --native`` (gcc and fmpy's FMI 2.0 headers).
Swapped in for the Python actuator it must give the same outputs to 1e-12 on the actuator
issue's hysteresis-loop and failure cases, and the same paper closed loop to round-off.
Expected values are also checked against the formulas of fmus/actuator/README.md, written out here.
"""

from __future__ import annotations

import math
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.util import read_csv
from fmpy.validation import validate_fmu

from fmi_harness import FMICallException, FMUInstance
from fmus.interface import CHANNEL_NAMES as CHANNELS, COMMANDS
from fmus.native import win64_compiler

ROOT = Path(__file__).resolve().parents[2]
HYSTERESIS_CSV = ROOT / "examples" / "actuator_hysteresis.csv"
IDEALS = tuple(f"{c}_ideal" for c in CHANNELS)
EFFECTIVENESS = ("effectiveness[1]", "effectiveness[2]", "effectiveness[3]")
OUTPUTS = [*CHANNELS, *IDEALS, *EFFECTIVENESS]
OMEGA, A_R, A_L, T_F, VARSIGMA = 1.5, (0.5, 0.1, 0.3), (-0.3, -0.1, -0.3), 1.0, (0.2, 0.5, 0.3)

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="the native FMU needs gcc")


@pytest.fixture(scope="module")
def fmus(fmu_dir, tmp_path_factory) -> dict[str, Path]:
    """The Python actuator and the C one, built by `timoshenko-cosim build` (its default: with
    the win64 DLL where the mingw-w64 compiler is found)."""
    out = tmp_path_factory.mktemp("native")
    subprocess.run([sys.executable, "-m", "orchestration.cli", "build", "--out", str(out),
                    "FaultyActuator", "FaultyActuatorC"], check=True, cwd=ROOT, capture_output=True)
    return {"python": fmu_dir / "FaultyActuator.fmu", "c": out / "FaultyActuatorC.fmu",
            "python_same_build": out / "FaultyActuator.fmu"}


def play(v, u, omega, a_r, a_l):
    """fmus/actuator/README.md: v_k = min(max(v_{k-1}, omega*(u_k - A_r)), omega*(u_k - A_l))."""
    return min(max(v, omega * (u - a_r)), omega * (u - a_l))


# ------------------------------------------------------------------ the FMU itself
def test_valid_and_native_only(fmus, tmp_path):
    fmu = fmus["c"]
    assert validate_fmu(str(fmu)) == []
    with zipfile.ZipFile(fmu) as archive:
        names = archive.namelist()
        windows = ["binaries/win64/FaultyActuatorC.dll"] if win64_compiler() else []
        assert [n for n in names if not n.startswith("sources/")] == [
            "modelDescription.xml", "binaries/linux64/FaultyActuatorC.so", *windows]  # no Python code
        assert {n.rsplit(".", 1)[-1] for n in names if n.startswith("sources/")} == {"c", "h"}
        library = tmp_path / "FaultyActuatorC.so"
        library.write_bytes(archive.read("binaries/linux64/FaultyActuatorC.so"))
    linked = subprocess.run(["ldd", str(library)], capture_output=True, text=True).stdout
    assert "libpython" not in linked and "libc.so" in linked
    if shutil.which("nm"):
        undefined = subprocess.run(["nm", "-D", "--undefined-only", str(library)],
                                   capture_output=True, text=True, check=True).stdout
        assert not [line for line in undefined.splitlines() if " Py" in line or " _Py" in line]


def test_same_interface_as_the_python_actuator(fmus):
    c, py = (read_model_description(str(fmus[k])) for k in ("c", "python_same_build"))
    assert c.coSimulation.modelIdentifier == "FaultyActuatorC" != py.coSimulation.modelIdentifier
    assert c.guid != py.guid and c.modelName == "FaultyActuatorC"
    assert c.coSimulation.needsExecutionTool is False

    def variables(md):
        return [(v.name, v.valueReference, v.type, v.causality, v.variability, v.initial,
                 v.start, v.unit, v.min, v.max, v.description) for v in md.modelVariables]

    assert variables(c) == variables(py)
    assert [(o.variable.name, [d.name for d in o.dependencies]) for o in c.outputs] == \
        [(o.variable.name, [d.name for d in o.dependencies]) for o in py.outputs]
    assert [u.name for u in c.unitDefinitions] == [u.name for u in py.unitDefinitions]
    assert (c.defaultExperiment.stopTime, c.defaultExperiment.stepSize) == \
        (py.defaultExperiment.stopTime, py.defaultExperiment.stepSize)
    for flag in ("canGetAndSetFMUstate", "canSerializeFMUstate",
                 "canHandleVariableCommunicationStepSize"):
        assert getattr(c.coSimulation, flag) == getattr(py.coSimulation, flag)


# ------------------------------------------------------------------ the actuator issue's cases
def _simulate(fmu, **kwargs):
    return simulate_fmu(str(fmu), output=[*COMMANDS, *OUTPUTS], **kwargs)


def test_hysteresis_loop_same_as_python(fmus):
    """The example sinusoid (6 s, 0.01 s) through fmpy: outputs agree to 1e-12 (measured: 0,
    bit-identical), and v follows the discrete play operator with the paper's crossings."""
    inputs = read_csv(str(HYSTERESIS_CSV))
    results = {k: _simulate(fmus[k], stop_time=6.0, output_interval=0.01, input=inputs)
               for k in ("python", "c")}
    for name in OUTPUTS:
        np.testing.assert_allclose(results["c"][name], results["python"][name], rtol=0, atol=1e-12)
    c = results["c"]
    for i, command in enumerate(COMMANDS):
        v, expected = 0.0, []
        for u in c[command]:
            v = play(v, u, OMEGA, A_R[i], A_L[i])
            expected.append(v)
        np.testing.assert_allclose(c[IDEALS[i]], expected, rtol=0, atol=1e-12)
        assert c[IDEALS[i]].max() == pytest.approx(OMEGA * (2.0 - A_R[i]), abs=1e-12)
        assert c[IDEALS[i]].min() == pytest.approx(OMEGA * (-2.0 - A_L[i]), abs=1e-12)
        np.testing.assert_array_equal(c[EFFECTIVENESS[i]], np.where(c["time"] < T_F, 1.0, VARSIGMA[i]))
        np.testing.assert_allclose(c[CHANNELS[i]], c[EFFECTIVENESS[i]] * c[IDEALS[i]], rtol=1e-15, atol=0)


def test_changed_parameters_same_as_python(fmus):
    """Start values of slope and crossings (a band not around 0 in channel 3)."""
    t = np.arange(0, 601) * 0.005
    u = np.round(2.0 * np.sin(np.pi * t), 12)
    signals = np.array(list(zip(t, u, u, u)), dtype=[("time", float)] + [(c, float) for c in COMMANDS])
    start = {"tip_force_slope": 2.0, "tip_force_right_crossing": 0.4, "tip_force_left_crossing": -0.6,
             "hub_torque_right_crossing": 1.1, "hub_torque_left_crossing": 0.2}
    results = {k: _simulate(fmus[k], stop_time=3.0, output_interval=0.005, input=signals,
                            start_values=start) for k in ("python", "c")}
    for name in OUTPUTS:
        np.testing.assert_allclose(results["c"][name], results["python"][name], rtol=0, atol=1e-12)
    assert results["c"]["hub_torque_ideal"][0] == pytest.approx(OMEGA * (0.0 - 0.2))


def _run_constant(fmu, parameters, commands, h, n):
    rows = []
    with FMUInstance(fmu) as instance:
        instance.initialize(0.0, parameters)
        instance.set(dict(zip(COMMANDS, commands)))
        for k in range(n + 1):
            rows.append(instance.get(OUTPUTS))
            if k < n:
                instance.do_step(k * h, h)
    return np.array(rows)


@pytest.mark.parametrize("parameters, commands, h, n", [
    ({}, (2.0, -1.0, 1.5), 0.125, 16),                                 # the paper's jump at 1 s
    ({"tip_force_ramp_duration": 0.5, "tip_moment_healthy": True,       # ramp, healthy, own t_f,
      "hub_torque_failure_time": 0.25, "hub_torque_effectiveness": 0.8,  # no backlash
      "hub_torque_no_backlash": True}, (2.0, 1.0, 0.1), 0.0625, 40),
], ids=["jump", "ramp-healthy-no-backlash"])
def test_failure_cases_same_as_python(fmus, parameters, commands, h, n):
    c = _run_constant(fmus["c"], parameters, commands, h, n)
    python = _run_constant(fmus["python"], parameters, commands, h, n)
    np.testing.assert_allclose(c, python, rtol=0, atol=1e-12)
    times = np.arange(n + 1) * h
    if not parameters:
        for i in range(3):
            v = play(0.0, commands[i], OMEGA, A_R[i], A_L[i])
            np.testing.assert_array_equal(c[:, 6 + i], np.where(times < T_F, 1.0, VARSIGMA[i]))
            np.testing.assert_array_equal(c[:, 3 + i], v)
    else:
        ramp = np.where(times < 1.0, 1.0, np.where(times < 1.5, 1.0 - 0.8 * (times - 1.0) / 0.5, 0.2))
        np.testing.assert_allclose(c[:, 6], ramp, rtol=0, atol=1e-14)
        np.testing.assert_array_equal(c[:, 7], 1.0)
        np.testing.assert_array_equal(c[:, 8], np.where(times < 0.25, 1.0, 0.8))
        np.testing.assert_allclose(c[:, 5], OMEGA * 0.1, rtol=0, atol=1e-15)


def test_memory_commits_once_per_step_and_rollback(fmus):
    """Reading and setting twice do not advance the memory; the FMU state (also serialized)
    rolls back bit-identically."""
    with FMUInstance(fmus["c"]) as instance:
        instance.initialize(0.0)
        instance.set({c: 2.0 for c in COMMANDS})
        first = instance.get(IDEALS)
        assert instance.get(IDEALS) == first
        instance.set({c: 0.0 for c in COMMANDS})
        instance.set({c: 2.0 for c in COMMANDS})
        assert instance.get(IDEALS) == first
        instance.do_step(0.0, 0.1)
        instance.set({c: 1.2 for c in COMMANDS})   # against the committed memory B(2.0)
        held = instance.get(IDEALS)
        assert held == [play(play(0.0, 2.0, OMEGA, a_r, a_l), 1.2, OMEGA, a_r, a_l)
                        for a_r, a_l in zip(A_R, A_L)]
        state = instance.deserialize(instance.serialize(instance.get_state()))
        trace = []
        for k, u in enumerate((-1.5, 0.7, 2.5)):
            instance.set({c: u for c in COMMANDS})
            instance.do_step(0.1 * (k + 1), 0.5)
            trace.append(instance.get(OUTPUTS))
        instance.set_state(state)
        instance.set({c: 1.2 for c in COMMANDS})
        assert instance.get(IDEALS) == held
        again = []
        for k, u in enumerate((-1.5, 0.7, 2.5)):
            instance.set({c: u for c in COMMANDS})
            instance.do_step(0.1 * (k + 1), 0.5)
            again.append(instance.get(OUTPUTS))
        assert again == trace
        instance.free_state(state)


@pytest.mark.parametrize("parameters, name", [
    ({"tip_force_effectiveness": 1.5}, "tip_force_effectiveness"),
    ({"tip_moment_slope": 0.0}, "tip_moment_slope"),
    ({"hub_torque_right_crossing": -0.5}, "hub_torque_right_crossing"),
    ({"tip_force_ramp_duration": -1.0}, "tip_force_ramp_duration"),
    ({"tip_moment_failure_time": math.nan}, "tip_moment_failure_time"),
])
def test_bad_parameter_is_an_error_naming_it(fmus, parameters, name):
    with FMUInstance(fmus["c"]) as instance:
        with pytest.raises(FMICallException):
            instance.initialize(0.0, parameters)
        assert any(name in text for _, _, text in instance.messages), instance.messages


def test_nan_command_is_an_error_naming_it(fmus):
    with FMUInstance(fmus["c"]) as instance:
        instance.initialize(0.0)
        with pytest.raises(FMICallException):
            instance.set({"tip_moment_command": math.nan})
        assert any("tip_moment_command" in text for _, _, text in instance.messages)


# ------------------------------------------------------------------ the paper's closed loop
@pytest.mark.slow
def test_paper_closed_loop_with_the_c_actuator(fmu_dir, fmus):
    """`--replace actuator=FaultyActuatorC.fmu`: the paper's 10 s run (default Gauss-Seidel,
    1 ms) gives the same actuator outputs to 1e-12 and the same trajectory to round-off
    (measured: bit-identical)."""
    from orchestration.api import simulate_system

    runs = {}
    for key, replace in (("python", None), ("c", {"actuator": str(fmus["c"])})):
        report = simulate_system("paper", fmu_dir=fmu_dir, stop_time=10.0, step=1e-3,
                                 replace=replace, figures=False, output_interval=1e-3,
                                 profile_interval=0.05)
        runs[key] = report.result
    python, c = runs["python"].signals, runs["c"].signals
    assert python.dtype.names == c.dtype.names and len(python) == 10001
    for name in python.dtype.names:
        scale = max(1.0, float(np.max(np.abs(python[name]))))
        tolerance = 1e-12 if name.startswith("actuator.") else 1e-12 * scale
        np.testing.assert_allclose(c[name], python[name], rtol=0, atol=tolerance, err_msg=name)
    # the failure is there: tau drops to varsigma*v at 1 s
    after = python["time"] >= 1.0
    for i, channel in enumerate(CHANNELS):
        np.testing.assert_allclose(c[f"actuator.{channel}"][after],
                                   VARSIGMA[i] * c[f"actuator.{channel}_ideal"][after], rtol=1e-15, atol=0)
    for base in runs["python"].profiles.dtype.names:
        np.testing.assert_allclose(runs["c"].profiles[base], runs["python"].profiles[base],
                                   rtol=0, atol=1e-12)

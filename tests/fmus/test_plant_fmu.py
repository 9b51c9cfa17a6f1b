"""FMU-level tests of the TimoshenkoArm co-simulation FMU (model: fmus/plant/README.md).

The FMU is a black box loaded through fmpy (its CLI, ``simulate_fmu`` and the FMU2Slave
harness of ``fmi_harness``). The interface (names, SI units) is written out here from the
published interface, the expectations from the plant's model and the paper's Section 4:
conservation of the energy output for a free arm,
the energy identity dE/dt = boundary power, the clamp, the initial state and its energy,
second-order convergence in space. Nothing is read back from the project's code.
"""

from __future__ import annotations

import math
import re
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import simulate_fmu
from fmpy.fmi2 import fmi2Terminated
from fmpy.util import read_csv
from fmpy.validation import validate_fmu

from fmi_harness import (STATUS_DISCARD, FMICallException, entered,
                         refused_then_discards,
                         model_description, module_command, started)

ROOT = Path(__file__).resolve().parents[2]
TESTS = Path(__file__).resolve().parent

# ------------------------------------------------------------------ the published interface
INPUTS = {
    "tip_force": "N", "tip_moment": "N.m", "hub_torque": "N.m",
    "tip_force_disturbance": "N", "tip_moment_disturbance": "N.m", "hub_torque_disturbance": "N.m",
}
MEASUREMENTS = {
    "theta": "rad", "theta_dot": "rad/s", "gamma_tip": "m", "gamma_tip_dot": "m/s",
    "gamma_slope_tip": "1", "gamma_slope_tip_dot": "1/s", "alpha_tip": "rad",
    "alpha_tip_dot": "rad/s", "alpha_slope_tip": "rad/m", "alpha_slope_tip_dot": "rad/(m.s)",
    "x_tip_dot": "m/s",
}
PROFILE_POINTS = 41          # PROFILE_CELLS + 1, fixed when the FMU is built
GAMMA = tuple(f"gamma[{j}]" for j in range(PROFILE_POINTS))
ALPHA = tuple(f"alpha[{j}]" for j in range(PROFILE_POINTS))
OUTPUTS = {**MEASUREMENTS, "energy": "J", "boundary_power": "W",
           **{name: "m" for name in GAMMA}, **{name: "rad" for name in ALPHA}}
ALL_OUTPUTS = tuple(OUTPUTS)
# physical parameters (the paper's Section 4) as the FMU names them, with their units and paper values
PHYSICAL = {"EI": ("N.m2", 10.0), "arm_length": ("m", 1.0), "I_rho": ("kg.m", 1.0),
            "J": ("kg.m2", 0.1), "M": ("kg", 2.0), "rho": ("kg/m", 1.0), "K": ("N", 2.0),
            "I_h": ("kg.m2", 1.0)}
# SI base-unit exponents (kg, m, s, rad) of every unit above
SI = {"N": dict(kg=1, m=1, s=-2), "N.m": dict(kg=1, m=2, s=-2), "rad": dict(rad=1),
      "rad/s": dict(rad=1, s=-1), "m": dict(m=1), "m/s": dict(m=1, s=-1), "1": {},
      "1/s": dict(s=-1), "rad/m": dict(rad=1, m=-1), "rad/(m.s)": dict(rad=1, m=-1, s=-1),
      "J": dict(kg=1, m=2, s=-2), "W": dict(kg=1, m=2, s=-3), "N.m2": dict(kg=1, m=3, s=-2),
      "kg.m": dict(kg=1, m=1), "kg.m2": dict(kg=1, m=2), "kg": dict(kg=1),
      "kg/m": dict(kg=1, m=-1)}

# the paper's initial state (the paper's Section 4): gamma = alpha = p/(2s), at rest, theta = pi/3 + 0.1
THETA0 = math.pi / 3 + 0.1
# its energy, continuum value: 1/2 EI int alpha'^2 + 1/2 K int (gamma' - alpha)^2
#   = 1/2*10*(1/2)^2 + 1/2*2*int_0^1 (1/2 - p/2)^2 dp = 5/4 + 1/12 = 4/3 J
E0_CONTINUUM = 4.0 / 3.0

CONSTANT_INPUTS = {"tip_force": 0.7, "tip_moment": -0.4, "hub_torque": 0.5}


@pytest.fixture(scope="module")
def fmu(fmu_dir) -> Path:
    return fmu_dir / "TimoshenkoArm.fmu"



def run_steps(instance, n, h, names, inputs=None, k0=0):
    """Read ``names`` at every communication point of n steps of h from t = k0*h (n + 1 rows);
    ``inputs(k)`` (a dict) is set before the reading at point k."""
    rows = []
    for k in range(k0, k0 + n + 1):
        if inputs is not None:
            instance.set(inputs(k))
        rows.append(instance.get(names))
        if k < k0 + n:
            instance.do_step(k * h, h)
    return np.array(rows)


def trapezoid_work(power, h):
    """Cumulative trapezoid integral of uniformly sampled power, starting at 0."""
    return np.concatenate([[0.0], np.cumsum(0.5 * h * (power[1:] + power[:-1]))])


# ------------------------------------------------------------------ 1. model description
def test_model_description_interface_units_and_structure(fmu):
    assert validate_fmu(str(fmu)) == []
    md = model_description(fmu)
    assert md.fmiVersion == "2.0" and md.coSimulation.modelIdentifier == "TimoshenkoArm"
    assert md.coSimulation.canGetAndSetFMUstate is True
    assert md.coSimulation.canSerializeFMUstate is True

    for variable in md.modelVariables:
        assert variable.description, f"{variable.name} has no description"
        if variable.type == "Real":
            assert variable.unit, f"{variable.name} has no unit"
    by_name = {v.name: v for v in md.modelVariables}

    inputs = {v.name: v.unit for v in md.modelVariables if v.causality == "input"}
    outputs = {v.name: v.unit for v in md.modelVariables if v.causality == "output"}
    assert inputs == INPUTS
    assert outputs == OUTPUTS
    assert all(by_name[n].type == "Real" for n in (*INPUTS, *OUTPUTS))

    # units are declared with their SI base units
    definitions = {u.name: u.baseUnit for u in md.unitDefinitions}
    used = {v.unit for v in md.modelVariables if v.type == "Real"}
    assert used <= set(definitions)
    for name in used & set(SI):
        base = definitions[name]
        exponents = {k: getattr(base, k, 0) or 0 for k in ("kg", "m", "s", "A", "K", "mol", "cd", "rad")}
        assert {k: v for k, v in exponents.items() if v} == SI[name], name
        assert float(base.factor) == 1.0 and float(base.offset) == 0.0, name

    # physical parameters: units, paper defaults, declared bounds
    for name, (unit, paper_value) in PHYSICAL.items():
        variable = by_name[name]
        assert variable.causality == "parameter" and variable.variability == "fixed"
        assert variable.unit == unit
        assert float(variable.start) == paper_value
        assert variable.min is not None and float(variable.min) >= 0.0, name
        assert float(variable.start) > float(variable.min)
        if variable.max is not None:
            assert float(variable.max) > float(variable.start)
    cells = by_name["n_cells"]
    assert cells.type == "Integer" and cells.causality == "parameter"
    assert int(cells.start) == PROFILE_POINTS - 1
    assert int(cells.min) == 2 and cells.max is not None and int(cells.max) >= 80
    # min_substeps: at least one substep per step (the stability rule alone), as many as the
    # plant takes at most
    substeps = by_name["min_substeps"]
    assert substeps.type == "Integer" and substeps.causality == "parameter"
    assert int(substeps.start) == 1 and int(substeps.min) == 1 and int(substeps.max) == 100_000
    assert by_name["paper_disturbances"].type == "Boolean"
    assert by_name["paper_disturbances"].start in ("true", True)

    # direct dependencies: only boundary_power sees the inputs at the same instant
    dependencies = {o.variable.name: {d.name for d in o.dependencies} for o in md.outputs}
    assert set(dependencies) == set(OUTPUTS)
    assert dependencies.pop("boundary_power") == set(INPUTS)
    for name, depends in dependencies.items():
        assert depends == set(), f"{name} declares a direct dependency on {depends}"


# ------------------------------------------------------------------ 2. reproducible build
def test_building_twice_gives_the_same_model_description(tmp_path):
    descriptions = []
    for folder in ("first", "second"):
        out = tmp_path / folder
        subprocess.run([sys.executable, "-m", "orchestration.cli", "build", "TimoshenkoArm",
                        "--out", str(out)], check=True, cwd=ROOT, capture_output=True)
        with zipfile.ZipFile(out / "TimoshenkoArm.fmu") as archive:
            descriptions.append(archive.read("modelDescription.xml"))
    assert descriptions[0] == descriptions[1]
    assert b"generationDateAndTime" not in descriptions[0]


# ------------------------------------------------------------------ 3. free vibration
def check_free_vibration_run(result, disturbances):
    """Checks of a 1 s run at 1 ms of the paper's initial state with tau = 0."""
    h = 1e-3
    assert len(result) == 1001
    np.testing.assert_allclose(result["time"], np.arange(1001) * h, rtol=0, atol=1e-12)
    # clamp, tip, initial state (paper eq. 3, Section 4)
    assert np.all(result["gamma[0]"] == 0.0) and np.all(result["alpha[0]"] == 0.0)
    np.testing.assert_array_equal(result["gamma[40]"], result["gamma_tip"])
    np.testing.assert_array_equal(result["alpha[40]"], result["alpha_tip"])
    assert result["theta"][0] == pytest.approx(THETA0, abs=1e-15)
    p = np.arange(PROFILE_POINTS) / (PROFILE_POINTS - 1)
    for name in ("gamma", "alpha"):
        initial = np.array([result[f"{name}[{j}]"][0] for j in range(PROFILE_POINTS)])
        np.testing.assert_allclose(initial, p / 2, rtol=0, atol=1e-14)
    for name in ("theta_dot", "gamma_tip_dot", "alpha_tip_dot", "x_tip_dot"):
        assert result[name][0] == 0.0
    # x_t(s) = s*theta_t + gamma_t(s)
    np.testing.assert_allclose(result["x_tip_dot"], result["theta_dot"] + result["gamma_tip_dot"],
                               rtol=0, atol=1e-12)
    energy = result["energy"]
    assert energy[0] == pytest.approx(E0_CONTINUUM, abs=1e-4)   # O(h^2) discretisation error
    assert np.all(np.isfinite(energy)) and np.all(energy > 0.0)
    if not disturbances:
        # measured: max |E - E0|/E0 = 2.0e-5 (Verlet, N = 40, H = 1 ms); a non-symplectic or
        # first-order integrator, or an energy output of another quantity, fails this
        assert np.all(result["boundary_power"] == 0.0)
        assert np.max(np.abs(energy - energy[0])) / energy[0] < 1e-4
        # and the arm really moves (the energy is not trivially constant)
        assert np.ptp(result["gamma_tip"]) > 0.1 and np.ptp(result["theta"]) > 0.05
    else:
        # measured: |E - E0 - int P| <= 2.7e-5 J while E - E0 reaches 0.095 J
        work = trapezoid_work(result["boundary_power"], h)
        assert np.max(np.abs(energy - energy[0])) > 0.05
        assert np.max(np.abs(energy - energy[0] - work)) < 1e-4


def test_fmpy_cli_free_vibration(fmu, tmp_path):
    """The README's free-vibration example: `fmpy simulate` of the plant alone."""
    out = tmp_path / "free_vibration.csv"
    subprocess.run(module_command("fmpy", "simulate", fmu, "--stop-time", "1",
                                  "--output-interval", "0.001", "--output-file", out),
                   check=True, cwd=tmp_path, capture_output=True)
    cli = read_csv(str(out))
    assert set(cli.dtype.names) == {"time", *OUTPUTS}
    check_free_vibration_run(cli, disturbances=True)
    # simulate_fmu gives the same numbers (the CSV holds exact float reprs)
    api = simulate_fmu(str(fmu), stop_time=1.0, output_interval=1e-3)
    for name in OUTPUTS:
        np.testing.assert_array_equal(api[name], cli[name], err_msg=name)


def test_simulate_fmu_free_arm_conserves_energy(fmu):
    result = simulate_fmu(str(fmu), stop_time=1.0, output_interval=1e-3,
                          start_values={"paper_disturbances": False})
    check_free_vibration_run(result, disturbances=False)


# ------------------------------------------------------------------ 4. energy identity
def energy_mismatch(fmu, h, stop_time=1.0):
    """max |E(t) - E(0) - trapezoid(boundary_power)| and max |E - E0| with constant tau."""
    with started(fmu) as instance:
        instance.set(CONSTANT_INPUTS)
        rows = run_steps(instance, int(round(stop_time / h)), h, ["energy", "boundary_power"])
        assert instance.errors() == []
    energy, power = rows[:, 0], rows[:, 1]
    work = trapezoid_work(power, h)
    return np.max(np.abs(energy - energy[0] - work)), np.max(np.abs(energy - energy[0]))


def test_energy_identity_converges_at_second_order(fmu):
    steps = (2e-3, 1e-3, 5e-4)
    results = [energy_mismatch(fmu, h) for h in steps]
    mismatches = [m for m, _ in results]
    # measured (1 s, N = 40): 1.05e-4, 2.62e-5, 6.55e-6 J (ratios 4.000, 4.001) while
    # |E - E0| reaches 0.667 J
    for _, change in results:
        assert change > 0.3
    assert mismatches[1] < 5e-5
    for coarse, fine in zip(mismatches, mismatches[1:]):
        assert 3.5 < coarse / fine < 4.5, mismatches


def test_external_disturbances_add_to_the_inputs(fmu):
    names = ["theta", "gamma_tip", "alpha_slope_tip", "energy", "boundary_power"]
    with started(fmu) as instance:
        instance.set({"tip_force": 0.75, "tip_moment": -0.5, "hub_torque": 0.25})
        direct = run_steps(instance, 200, 1e-3, names)
    with started(fmu) as instance:
        instance.set({"tip_force": 0.5, "tip_force_disturbance": 0.25,
                      "tip_moment": -0.25, "tip_moment_disturbance": -0.25,
                      "hub_torque": 0.5, "hub_torque_disturbance": -0.25})
        split = run_steps(instance, 200, 1e-3, names)
    with started(fmu) as instance:
        unforced = run_steps(instance, 200, 1e-3, names)
    np.testing.assert_array_equal(split, direct)
    assert np.max(np.abs(direct[-1] - unforced[-1])) > 1e-3


# ------------------------------------------------------------------ 5. rollback
def varying_inputs(k):
    return {"tip_force": math.sin(0.011 * k), "tip_moment": 0.2 * math.cos(0.017 * k),
            "hub_torque": 0.3 * math.sin(0.005 * k + 1.0), "tip_force_disturbance": 0.05}


ROLLBACK_NAMES = list(ALL_OUTPUTS)


@pytest.mark.parametrize("serialized", [False, True], ids=["state", "serialized"])
def test_rollback_is_bit_identical(fmu, serialized):
    h = 1e-3
    with started(fmu) as instance:
        run_steps(instance, 2000, h, ["theta"], varying_inputs)                  # to t = 2 s
        at_snapshot = instance.get(ROLLBACK_NAMES)
        state = instance.get_state()
        first = run_steps(instance, 1000, h, ROLLBACK_NAMES, varying_inputs, k0=2000)  # to 3 s
        assert not np.array_equal(first[0], first[-1])
        if serialized:
            data = instance.serialize(state)
            instance.free_state(state)
            state = instance.deserialize(data)
        instance.set_state(state)
        assert instance.get(ROLLBACK_NAMES) == at_snapshot
        second = run_steps(instance, 1000, h, ROLLBACK_NAMES, varying_inputs, k0=2000)
        instance.free_state(state)
        assert instance.errors() == []
    np.testing.assert_array_equal(second, first)
    if serialized:   # a fresh instance continues identically from the serialized state
        with started(fmu) as other:
            restored = other.deserialize(data)
            other.set_state(restored)
            other.free_state(restored)
            third = run_steps(other, 1000, h, ROLLBACK_NAMES, varying_inputs, k0=2000)
            assert other.errors() == []
        np.testing.assert_array_equal(third, first)


# ------------------------------------------------------------------ 6. bad input
POSITIVE = r"(>\s*0\b|\(0,)"
BAD_PARAMETERS = [
    pytest.param({"EI": 0.0}, "EI", POSITIVE, id="EI=0"),
    pytest.param({"K": -2.0}, "K", POSITIVE, id="K=-2"),
    pytest.param({"rho": 0.0}, "rho", POSITIVE, id="rho=0"),
    pytest.param({"I_rho": -1.0}, "I_rho", POSITIVE, id="I_rho=-1"),
    pytest.param({"M": 0.0}, "M", POSITIVE, id="M=0"),
    pytest.param({"J": -0.1}, "J", POSITIVE, id="J=-0.1"),
    pytest.param({"I_h": 0.0}, "I_h", POSITIVE, id="I_h=0"),
    pytest.param({"arm_length": 0.0}, "arm_length", POSITIVE, id="arm_length=0"),
    pytest.param({"arm_length": -1.0}, "arm_length", POSITIVE, id="arm_length=-1"),
    pytest.param({"EI": math.nan}, "EI", r"finite", id="EI=nan"),
    pytest.param({"n_cells": 1}, "n_cells", r"(\[2,|>=\s*2\b)", id="n_cells=1"),
    pytest.param({"n_cells": -5}, "n_cells", r"(\[2,|>=\s*2\b)", id="n_cells=-5"),
    pytest.param({"min_substeps": 0}, "min_substeps", r"\[1, 100000\]", id="min_substeps=0"),
    pytest.param({"min_substeps": 100_001}, "min_substeps", r"\[1, 100000\]",
                 id="min_substeps=100001"),
]


def names_variable(name, text):
    return re.search(rf"(?<![\w.\[]){re.escape(name)}\s*=", text) is not None


def assert_refused_with_message(instance, call, t, h, name, allowed):
    """``call`` (the one that applies a bad value) fails with fmi2Error, with a message naming
    the variable and what is allowed, whatever loggingOn; no step is taken after it."""
    errors = refused_then_discards(instance, call, t, h)
    assert any(names_variable(name, text) and re.search(allowed, text) for _, text in errors), errors


def assert_new_instance_works(fmu):
    with started(fmu) as instance:
        rows = run_steps(instance, 10, 1e-3, ["theta", "energy", "gamma_tip"])
        assert np.all(np.isfinite(rows)) and rows[0][0] == pytest.approx(THETA0)
        assert instance.errors() == []


@pytest.mark.parametrize("parameters, name, allowed", BAD_PARAMETERS)
def test_bad_parameter_fails_initialization_and_names_it(fmu, parameters, name, allowed):
    instance = entered(fmu)
    try:
        def apply():  # a NaN is refused by its setter, any other bad value by the exit
            instance.set(parameters)
            instance.exit_initialization()
        assert_refused_with_message(instance, apply, 0.0, 1e-3, name, allowed)
    finally:
        instance.free()
    assert_new_instance_works(fmu)


@pytest.mark.parametrize("name, value", [("tip_force", math.nan), ("hub_torque_disturbance", math.inf),
                                         ("tip_moment", -math.inf)])
def test_non_finite_input_is_refused_and_named(fmu, name, value):
    instance = started(fmu)
    try:
        run_steps(instance, 5, 1e-3, ["theta"])
        assert instance.errors() == []
        assert_refused_with_message(instance, lambda: instance.set({name: value}), 5e-3, 1e-3,
                                    name, r"finite")
        assert any("t = " in text for text in instance.errors())
    finally:
        instance.free()
    assert_new_instance_works(fmu)


@pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning")
def test_blow_up_is_an_error_naming_the_time(fmu):
    """A torque of 1e308 N.m overflows the state within a few hundred 1 ms steps."""
    h = 1e-3
    instance = started(fmu)
    try:
        instance.set({"hub_torque": 1e308})
        last, failed_at = None, None
        for k in range(2000):
            last = instance.get(list(ALL_OUTPUTS))
            try:
                instance.do_step(k * h, h)
            except FMICallException as error:
                assert error.status == STATUS_DISCARD
                failed_at = k * h
                break
        assert failed_at is not None, "the overflowing state was never reported"
        assert instance.fmu.getBooleanStatus(fmi2Terminated)
        errors = instance.errors()
        assert errors and any("t = " in text for text in errors), instance.messages
        # the garbage state never surfaces: outputs are NaN or the last good point's values
        after = instance.get(list(ALL_OUTPUTS))
        for name, value, good in zip(ALL_OUTPUTS, after, last):
            assert math.isnan(value) or value == good, (name, value, good)
        with pytest.raises(FMICallException) as again:
            instance.do_step(failed_at, h)
        assert again.value.status == STATUS_DISCARD
    finally:
        instance.free()
    assert_new_instance_works(fmu)


# ------------------------------------------------------------------ 7. several instances
# same N as the default instance: per-size shared work arrays would collide
OTHER_PLANT = {"EI": 5.0, "M": 1.0, "rho": 1.5, "paper_disturbances": False,
               "theta_initial": 0.3, "gamma_tip_initial": 0.1}
SOLO_NAMES = ["theta", "theta_dot", "gamma_tip", "alpha_slope_tip_dot", "energy", "gamma[13]"]
ACTUATOR_NAMES = ["tip_force", "tip_moment", "hub_torque", "tip_force_ideal", "effectiveness[1]"]


def other_inputs(k):
    return {"hub_torque": 0.4 * math.cos(0.013 * k), "tip_moment": 0.1}


def actuator_commands(k):
    return {"tip_force_command": 2.0 * math.sin(0.07 * k), "tip_moment_command": math.cos(0.05 * k),
            "hub_torque_command": 1.5 * math.sin(0.03 * k + 0.5)}


class Stepper:
    """An instance advanced one communication step at a time (for interleaving)."""

    def __init__(self, fmu, parameters, inputs, names, h):
        self.instance = started(fmu, parameters)
        self.inputs, self.names, self.h, self.k, self.rows = inputs, names, h, 0, []

    def step(self):
        if self.inputs is not None:
            self.instance.set(self.inputs(self.k))
        self.rows.append(self.instance.get(self.names))
        self.instance.do_step(self.k * self.h, self.h)
        self.k += 1

    def finish(self):
        self.rows.append(self.instance.get(self.names))
        assert self.instance.errors() == []
        self.instance.terminate()
        self.instance.free()
        return np.array(self.rows)


def solo(fmu, kind, n, h):
    """One block run alone (all in one instance)."""
    if kind == "plant":
        stepper = Stepper(fmu, None, varying_inputs, SOLO_NAMES, h)
    elif kind == "other":
        stepper = Stepper(fmu, OTHER_PLANT, other_inputs, SOLO_NAMES, h)
    else:
        stepper = Stepper(fmu, None, actuator_commands, ACTUATOR_NAMES, h)
    for _ in range(n):
        stepper.step()
    return stepper.finish()


def solo_in_subprocess(fmu, kind, n, h, out):
    """Start ``solo`` in a fresh Python process (the block alone in its process)."""
    code = ("import os, sys, numpy as np; sys.path[:0] = [sys.argv[1], os.path.join(sys.argv[1], os.pardir, \"support\")]; import test_plant_fmu as t; "
            "np.save(sys.argv[6], t.solo(sys.argv[2], sys.argv[3], int(sys.argv[4]), float(sys.argv[5]))); "
            "os._exit(0)")  # no interpreter teardown: see fmi_harness.module_command
    return subprocess.Popen([sys.executable, "-c", code, str(TESTS), str(fmu), kind, str(n), repr(h),
                             str(out)], cwd=TESTS, stdout=subprocess.PIPE, stderr=subprocess.PIPE)


def test_two_plant_instances_are_independent(fmu):
    n, h = 500, 2e-3
    a = Stepper(fmu, None, varying_inputs, SOLO_NAMES, h)
    b = Stepper(fmu, OTHER_PLANT, other_inputs, SOLO_NAMES, h)
    for k in range(n):
        a.step()
        b.step()
        if k % 7 == 3:   # uneven interleaving
            a.instance.get(["energy"])
    together_a, together_b = a.finish(), b.finish()
    alone_a, alone_b = solo(fmu, "plant", n, h), solo(fmu, "other", n, h)
    np.testing.assert_array_equal(together_a, alone_a)
    np.testing.assert_array_equal(together_b, alone_b)
    assert not np.allclose(together_a, together_b)


def test_plant_and_actuator_in_one_process_do_not_collide(fmu, fmu_dir, tmp_path):
    actuator = fmu_dir / "FaultyActuator.fmu"
    n, h = 300, 5e-3          # across the actuator's failure time 1 s
    jobs = {kind: (path, tmp_path / f"{kind}.npy") for kind, path in
            (("plant", fmu), ("actuator", actuator))}
    processes = {kind: solo_in_subprocess(path, kind, n, h, out) for kind, (path, out) in jobs.items()}
    plant = Stepper(fmu, None, varying_inputs, SOLO_NAMES, h)
    act = Stepper(actuator, None, actuator_commands, ACTUATOR_NAMES, h)
    for _ in range(n):
        act.step()
        plant.step()
    together_act = act.finish()
    plant.step()                         # the plant keeps working after the actuator is freed
    together_plant = plant.finish()
    for kind, process in processes.items():
        _, stderr = process.communicate(timeout=60)
        assert process.returncode == 0, stderr.decode(errors="replace")
    alone_plant, alone_act = (np.load(jobs[k][1]) for k in ("plant", "actuator"))
    np.testing.assert_array_equal(together_plant[:-1], alone_plant)
    np.testing.assert_array_equal(together_act, alone_act)
    assert np.any(together_act[:, 4] < 1.0)   # the actuator's failure was reached


# ------------------------------------------------------------------ 8. other grids
def profile_run(fmu, n_cells, stop_time=1.0, h=1e-3):
    with started(fmu, {"n_cells": n_cells}) as instance:
        names = ["theta", "gamma_tip", "alpha_tip", *GAMMA, *ALPHA]
        rows = run_steps(instance, int(round(stop_time / h)), h, names)
        assert instance.errors() == []
    return rows[-1], rows


def test_other_grids_interpolated_profiles_and_convergence(fmu):
    runs = {n: profile_run(fmu, n) for n in (20, 40, 80)}
    p = np.arange(PROFILE_POINTS) / (PROFILE_POINTS - 1)
    theta = {}
    for n, (final, rows) in runs.items():
        assert np.all(np.isfinite(rows))
        gamma = rows[:, 3:3 + PROFILE_POINTS]
        alpha = rows[:, 3 + PROFILE_POINTS:]
        assert gamma.shape[1] == alpha.shape[1] == PROFILE_POINTS
        # clamp and tip at every point in time; the linear initial shape exactly
        assert np.all(gamma[:, 0] == 0.0) and np.all(alpha[:, 0] == 0.0)
        np.testing.assert_array_equal(gamma[:, -1], rows[:, 1])
        np.testing.assert_array_equal(alpha[:, -1], rows[:, 2])
        np.testing.assert_allclose(gamma[0], p / 2, rtol=0, atol=1e-14)
        np.testing.assert_allclose(alpha[0], p / 2, rtol=0, atol=1e-14)
        theta[n] = final[0]
        # at N = 20 the points j*s/40 with odd j are midpoints of cells: linear interpolation
        midpoint_gap = np.max(np.abs(gamma[:, 1:-1:2] - 0.5 * (gamma[:, 0:-2:2] + gamma[:, 2::2])))
        if n == 20:
            assert midpoint_gap < 1e-14
        else:  # nodal values of a curved profile are not midpoints of their neighbours
            assert midpoint_gap > 1e-6
    # the profiles agree between grids (measured max differences at t = 1 s: 4.9e-3 for
    # N = 20, 4.0e-3 for N = 80; the paper's incompatible initial shape launches fronts, so
    # pointwise profiles converge slowly) and N really changed the computation
    g40 = runs[40][0][3:]
    for n in (20, 80):
        difference = np.max(np.abs(runs[n][0][3:] - g40))
        assert 1e-7 < difference < 2e-2, (n, difference)
    # theta(1 s) converges at second order: measured differences 1.27e-5, 3.27e-6 (ratio 3.9)
    d_coarse, d_fine = abs(theta[20] - theta[40]), abs(theta[40] - theta[80])
    assert d_coarse < 1e-4
    assert 3.0 < d_coarse / d_fine < 5.0, (d_coarse, d_fine)


# ------------------------------------------------------------------ 9. the arm's own time step
def free_tip_run(fmu, parameters, n_steps=250, h=1e-3):
    """theta and gamma(s) after n_steps of h, free arm (no disturbances, no inputs)."""
    with started(fmu, {"paper_disturbances": False, **parameters}) as instance:
        rows = run_steps(instance, n_steps, h, ["theta", "gamma_tip"])
        assert instance.errors() == []
    return rows


def test_min_substeps_converges_at_second_order_in_the_substep(fmu):
    """At a fixed H = 1 ms, min_substeps = 1, 2, 4, 8 halve the arm's Verlet substep (the
    stability rule alone takes one at N = 40): the differences between successive runs of
    theta and gamma(s) at t = 0.25 s shrink 4x (second order in the substep); nothing set is
    min_substeps = 1."""
    runs = {m: free_tip_run(fmu, {"min_substeps": m}) for m in (1, 2, 4, 8)}
    np.testing.assert_array_equal(free_tip_run(fmu, {}), runs[1])
    final = np.array([runs[m][-1] for m in (1, 2, 4, 8)])
    differences = np.abs(np.diff(final, axis=0))
    assert np.all(differences > 1e-11)                         # the parameter changed the run
    ratios = differences[:-1] / differences[1:]
    assert np.all((ratios > 3.6) & (ratios < 4.4)), ratios

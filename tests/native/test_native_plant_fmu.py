"""The native (C) plant FMU TimoshenkoArmC against the Python TimoshenkoArm.

Built by ``timoshenko-cosim build`` (gcc and fmpy's FMI 2.0 headers). The Python plant FMU is
the expectation: the two cores do the same IEEE operations in the same order at every N (the
Python one uses no BLAS), so swapped in with ``--replace`` the C plant gives the paper's, the
baseline's and the free run bit for bit, and stepped side by side over the same inputs its
state and outputs are the Python FMU's bit for bit. Its FMU state restores bit-identically;
bad parameters and NaN inputs are fmi2Error with a message naming them; instances of
different n_cells share a process.
"""

from __future__ import annotations

import math
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.validation import validate_fmu

from fmi_harness import FMICallException, FMUInstance
from fmus._fmi import state_format
from fmus.interface import CHANNEL_NAMES, MEASUREMENT_NAMES
from fmus.plant import ArmInitialState, ArmModel, ArmParameters, paper_disturbances

ROOT = Path(__file__).resolve().parents[2]
INPUTS = [*CHANNEL_NAMES, *(f"{c}_disturbance" for c in CHANNEL_NAMES)]
PROFILE_POINTS = 41
OUTPUTS = [*MEASUREMENT_NAMES, "energy", "boundary_power",
           *(f"gamma[{j}]" for j in range(PROFILE_POINTS)), *(f"alpha[{j}]" for j in range(PROFILE_POINTS))]
STEP = 1e-3

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="the native FMU needs gcc")


@pytest.fixture(scope="module")
def fmus(tmp_path_factory) -> dict[str, Path]:
    """The Python plant and the C one, built by `timoshenko-cosim build`."""
    out = tmp_path_factory.mktemp("native_plant")
    subprocess.run([sys.executable, "-m", "orchestration.cli", "build", "--out", str(out),
                    "TimoshenkoArm", "TimoshenkoArmC"], check=True, cwd=ROOT, capture_output=True)
    return {"python": out / "TimoshenkoArm.fmu", "c": out / "TimoshenkoArmC.fmu"}


def random_inputs(n_steps: int, seed: int) -> list[dict[str, float]]:
    rng = np.random.default_rng(seed)
    return [dict(zip(INPUTS, values)) for values in rng.uniform(-3.0, 3.0, (n_steps, len(INPUTS)))]


def stepped(instance: FMUInstance, inputs, start: float = 0.0) -> np.ndarray:
    """The outputs after setting each row of inputs and stepping (one row per step)."""
    rows = []
    for k, values in enumerate(inputs):
        instance.set(values)
        instance.do_step(start + k * STEP, STEP)
        rows.append(instance.get(OUTPUTS))
    return np.array(rows)


# ------------------------------------------------------------------ the FMU
def test_valid_with_the_python_plants_interface(fmus):
    assert validate_fmu(str(fmus["c"])) == []
    c, python = (read_model_description(str(fmus[key])) for key in ("c", "python"))
    assert c.coSimulation.modelIdentifier == "TimoshenkoArmC" and c.guid != python.guid

    def variables(md):
        return [(v.name, v.valueReference, v.type, v.causality, v.variability, v.initial,
                 v.start, v.unit, v.min, v.max, v.description) for v in md.modelVariables]

    assert variables(c) == variables(python)


@pytest.mark.parametrize("n_cells, min_substeps", [(160, 1), (40, 1), (25, 1), (40, 3), (160, 2)])
def test_stepped_beside_the_python_fmu(fmus, n_cells, min_substeps):
    """Same parameters, initial state and inputs, paper disturbances on: every output bit for
    bit (160: the stencil force, 40 and 25: the banded one; 25: the profiles interpolated onto
    the 41 points, as numpy.interp; min_substeps > 1: more substeps than the stability rule's
    one)."""
    parameters = {"n_cells": n_cells, "min_substeps": min_substeps, "EI": 7.0, "K": 3.0, "M": 1.2, "theta_initial": 0.3,
                  "gamma_tip_initial": -0.2, "alpha_tip_initial": 0.4}
    inputs = random_inputs(150, n_cells)
    records = []
    for key in ("python", "c"):
        with FMUInstance(fmus[key]) as instance:
            instance.initialize(0.0, parameters)
            records.append(stepped(instance, inputs))
    python, c = records
    for k, name in enumerate(OUTPUTS):
        np.testing.assert_array_equal(c[:, k], python[:, k], err_msg=name)
    assert python.tobytes() == c.tobytes()


def test_defaults_are_the_python_plants(fmus):
    """Nothing set: the C FMU's parameters are the start values of the model description, the
    Python FMU's its own defaults; both runs are bit-identical only if each start literal is
    the default exactly (e.g. theta_initial = pi/3 + 0.1, which 16 significant digits miss by
    one ulp)."""
    inputs = random_inputs(30, 6)
    records = []
    for key in ("python", "c"):
        with FMUInstance(fmus[key]) as instance:
            instance.initialize(0.0, {})
            records.append(stepped(instance, inputs))
    assert records[0].tobytes() == records[1].tobytes()


# ------------------------------------------------------------------ the paper's and the free run
def _signals(fmu_dir: Path, system: str, replace, stop_time: float, n_cells: int):
    from orchestration.api import simulate_system

    report = simulate_system(system, fmu_dir=fmu_dir, stop_time=stop_time, step=STEP,
                             replace=replace, set={"plant.n_cells": n_cells}, figures=False)
    return report.result.signals, report.result.profiles


@pytest.mark.parametrize("stop_time, n_cells", [(1.0, 40), (0.5, 160),
                                                pytest.param(10.0, 40, marks=pytest.mark.slow)])
@pytest.mark.parametrize("system", ["paper", "free", "baseline"])
def test_runs_equal_the_python_plants(fmu_dir, fmus, system, stop_time, n_cells):
    """`run <system> --replace plant=TimoshenkoArmC.fmu` against the Python plant: every
    recorded signal and profile bit for bit (40 cells: the banded force, 160: the stencil)."""
    python, c = (_signals(fmu_dir, system, replace, stop_time, n_cells)
                 for replace in (None, {"plant": str(fmus["c"])}))
    for recorded_python, recorded_c in zip(python, c):
        assert recorded_python.dtype.names == recorded_c.dtype.names
        for name in recorded_python.dtype.names:
            np.testing.assert_array_equal(recorded_c[name], recorded_python[name], err_msg=name)
        assert recorded_python.tobytes() == recorded_c.tobytes()


# ------------------------------------------------------------------ FMU state
@pytest.fixture
def arm(fmus):
    with FMUInstance(fmus["c"]) as instance:
        instance.initialize(0.0, {"n_cells": 57})
        yield instance


def test_get_set_state_round_trip(arm):
    inputs = random_inputs(60, 1)
    stepped(arm, inputs[:30])
    state = arm.get_state()
    first = stepped(arm, inputs[30:], start=0.03)
    arm.set_state(state)
    again = stepped(arm, inputs[30:], start=0.03)
    arm.free_state(state)
    assert first.tobytes() == again.tobytes()


def test_serialized_state_continues_in_a_new_instance(fmus, arm):
    inputs = random_inputs(60, 2)
    stepped(arm, inputs[:30])
    state = arm.get_state()
    data = arm.serialize(state)
    arm.free_state(state)
    fields = state_format.decode(data).fields
    assert len(fields["core"]) == 2 * (2 * 57 + 1) and len(fields["acceleration"]) == 2 * 57 + 1
    expected = stepped(arm, inputs[30:], start=0.03)
    with FMUInstance(fmus["c"]) as other:
        other.initialize(0.0, {"n_cells": 57})
        restored = other.deserialize(data)
        other.set_state(restored)
        other.free_state(restored)
        assert other.get(["n_cells"]) == [57]
        assert stepped(other, inputs[30:], start=0.03).tobytes() == expected.tobytes()


@pytest.mark.parametrize("key", ["python", "c"])
def test_a_restored_state_keeps_its_min_substeps(fmus, key):
    """A state saved with min_substeps = 3 and restored into an instance of the default 1
    brings its parameter along: the continuation is the saved instance's, not a 1-substep one."""
    inputs = random_inputs(40, 4)
    with FMUInstance(fmus[key]) as saved:
        saved.initialize(0.0, {"min_substeps": 3})
        stepped(saved, inputs[:20])
        state = saved.get_state()
        data = saved.serialize(state)
        saved.free_state(state)
        expected = stepped(saved, inputs[20:], start=0.02)
    with FMUInstance(fmus[key]) as other:
        other.initialize(0.0, {})
        default_run = stepped(other, inputs)
        restored = other.deserialize(data)
        other.set_state(restored)
        other.free_state(restored)
        assert other.get(["min_substeps"]) == [3]
        assert stepped(other, inputs[20:], start=0.02).tobytes() == expected.tobytes()
    assert not np.array_equal(default_run[20:], expected)   # the parameter mattered


@pytest.mark.parametrize("n_cells", [40, 160])
def test_serialized_core_is_the_python_fmus(fmus, n_cells):
    """The state vector y = [q, v] of both FMUs after the same steps is the same, field "core"
    of both serialized states."""
    cores = []
    for key in ("python", "c"):
        with FMUInstance(fmus[key]) as instance:
            instance.initialize(0.0, {"n_cells": n_cells})
            stepped(instance, random_inputs(20, 3))
            state = instance.get_state()
            cores.append(state_format.decode(instance.serialize(state)).fields["core"])
            instance.free_state(state)
    assert np.array(cores[0]).tobytes() == np.array(cores[1]).tobytes()


@pytest.mark.parametrize("field, index, says", [
    ("acceleration", 5, "acceleration[5] = "), ("stepper", 0, "stepper v[0] = "),
    ("core", 3, "acceleration[")])
def test_tampered_state_is_refused(arm, field, index, says):
    """A core whose caches are not its state's (or a state with altered coordinates) is refused
    with a message naming the entry; the instance keeps its own state."""
    stepped(arm, random_inputs(10, 4))
    state = arm.get_state()
    decoded = state_format.decode(arm.serialize(state))
    arm.free_state(state)
    fields = dict(decoded.fields)
    fields[field] = list(fields[field])
    fields[field][index] += 0.25
    data = state_format.encode(decoded.model_identifier, decoded.guid, fields)
    before = arm.get(OUTPUTS)
    with pytest.raises(FMICallException):
        arm.deserialize(data)
    assert any("fmi2DeSerializeFMUstate" in text and says in text for text in arm.errors()), arm.errors()
    assert arm.get(OUTPUTS) == before


# ------------------------------------------------------------------ bad input
@pytest.mark.parametrize("name, value, says", [
    ("EI", 0.0, "EI = 0 is out of range: must be > 0 (the model description's range)"),
    ("K", -2.0, "K = -2 is out of range"),
    ("arm_length", math.inf, "arm_length"),
    ("theta_initial", math.nan, "theta_initial"),
    ("n_cells", 1, "n_cells = 1"),
    ("n_cells", 4001, "n_cells = 4001"),
    ("min_substeps", 0, "min_substeps = 0 is out of range: must be in [1, 100000]"),
    ("min_substeps", 100_001, "min_substeps = 100001"),
])
def test_bad_parameter_is_an_error_naming_it(fmus, name, value, says):
    with FMUInstance(fmus["c"]) as instance:
        with pytest.raises(FMICallException):
            instance.initialize(0.0, {name: value})
        assert any(says in text for text in instance.errors()), instance.messages


@pytest.mark.parametrize("name", INPUTS)
def test_nan_input_is_an_error_naming_it(arm, name):
    with pytest.raises(FMICallException):
        arm.set({name: math.nan})
    assert any(name in text and "nan" in text.lower() for text in arm.errors()), arm.messages


def test_a_step_needing_too_many_substeps_is_an_error(arm):
    with pytest.raises(FMICallException) as raised:
        arm.do_step(0.0, 1e3)
    assert raised.value.status == 3   # fmi2Error
    assert any("H = 1000.0 s is out of range" in text and "MAX_SUBSTEPS" in text
               for text in arm.errors()), arm.messages


def test_overflowing_forces_are_a_discarded_step(arm):
    """Finite inputs whose sum overflows: the state becomes non-finite, the step is discarded."""
    arm.set({"tip_force": 1e308, "tip_force_disturbance": 1e308})
    with pytest.raises(FMICallException) as raised:
        arm.do_step(0.0, STEP)
    assert raised.value.status == 2   # fmi2Discard
    assert any(status == 2 and "arm state became non-finite" in text
               for status, _, text in arm.messages), arm.messages


# ------------------------------------------------------------------ many instances
def test_two_instances_of_different_n_cells_in_one_process(fmus):
    """Interleaved steps of a 40-cell and a 333-cell instance, each equal to its own Python core
    bit for bit (40: the banded force, 333: the stencil)."""
    inputs = random_inputs(40, 5)
    cores = {40: ArmModel(ArmParameters(), 40), 333: ArmModel(ArmParameters(), 333)}
    for core in cores.values():
        core.set_paper_initial_state(ArmInitialState())
    with FMUInstance(fmus["c"]) as small, FMUInstance(fmus["c"]) as large:
        instances = {40: small, 333: large}
        for n, instance in instances.items():
            instance.initialize(0.0, {"n_cells": n})
        for k, values in enumerate(inputs):
            for n, instance in instances.items():
                instance.set(values)
                instance.do_step(k * STEP, STEP)
                held = [values[c] + values[f"{c}_disturbance"] for c in CHANNEL_NAMES]
                def forces(t, held=held):
                    d = paper_disturbances(t)
                    return (held[0] + d[0], held[1] + d[1], held[2] + d[2])
                cores[n].advance(k * STEP, STEP, forces)
        for n, instance in instances.items():
            expected = np.empty(len(MEASUREMENT_NAMES))
            cores[n].measurement_vector(expected)
            got = np.array(instance.get(MEASUREMENT_NAMES))
            np.testing.assert_array_equal(got, expected)
            assert got.tobytes() == expected.tobytes()

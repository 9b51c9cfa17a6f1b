"""The native controller FMUs AdaptiveFTCC and BaselineControllerC against their Python twins
AdaptiveFTC and BaselineController (fmus/controller), as black boxes through fmpy.

The C core does the same IEEE operations in the same order as the Python laws, so everything
must be bit-identical: the paper's and the baseline's closed loops with the controller replaced
(every signal at every communication point), the outputs under the same inputs in every
derivative mode, through rollbacks and serialized states. The C layer's own checks (declared
ranges, NaN at the set call, state machine) are tested for every native block in
tests/native/test_native_layer.py; here: what the controller core adds (the strict > 0 of the design
values, the held-sample times of modes 1/2, the RK4 sub-step limit, the state's content) and
the interface.
"""

from __future__ import annotations

import math
import re
import shutil

import numpy as np
import pytest
from fmpy import read_model_description

from fmi_harness import STATUS_DISCARD, STATUS_ERROR, FMICallException, FMUInstance, started
from orchestration.api import simulate_system

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="the native FMUs need gcc")

TWINS = {"AdaptiveFTCC": "AdaptiveFTC", "BaselineControllerC": "BaselineController"}
SYSTEMS = {"paper": "AdaptiveFTCC", "baseline": "BaselineControllerC"}
MEASUREMENTS = ("theta", "theta_dot", "gamma_tip", "gamma_tip_dot", "gamma_slope_tip",
                "gamma_slope_tip_dot", "alpha_tip", "alpha_tip_dot", "alpha_slope_tip",
                "alpha_slope_tip_dot", "x_tip_dot")


#: what a variable of the model description declares (fmpy's attribute names)
VARIABLE_ATTRIBUTES = ("name", "valueReference", "type", "causality", "variability", "initial",
                       "start", "unit", "min", "max", "description")


def _pair(native_dir, fmu_dir, identifier):
    return native_dir / f"{identifier}.fmu", fmu_dir / f"{TWINS[identifier]}.fmu"


def _outputs(fmu) -> list[str]:
    return [v.name for v in read_model_description(str(fmu)).modelVariables
            if v.causality == "output"]


# ------------------------------------------------------------------ the interface
@pytest.mark.parametrize("identifier", TWINS)
def test_same_interface_as_the_python_twin(native_dir, fmu_dir, identifier):
    c, py = (read_model_description(str(f)) for f in _pair(native_dir, fmu_dir, identifier))
    assert c.coSimulation.modelIdentifier == identifier and c.guid != py.guid
    assert c.coSimulation.needsExecutionTool is False

    for ours, theirs in zip(c.modelVariables, py.modelVariables, strict=True):
        assert [getattr(ours, a) for a in VARIABLE_ATTRIBUTES] == \
            [getattr(theirs, a) for a in VARIABLE_ATTRIBUTES]
    for ours, theirs in zip(c.outputs, py.outputs, strict=True):
        assert ours.variable.name == theirs.variable.name
        assert [d.name for d in ours.dependencies] == [d.name for d in theirs.dependencies]


# ------------------------------------------------------------------ the closed loops
def _run(system, fmu_dir, stop_time, replace=None, mode=0):
    return simulate_system(system, fmu_dir=fmu_dir, stop_time=stop_time, output_interval=1e-3,
                           figures=False, replace=replace,
                           set={"controller.derivative_mode": mode} if mode else None).result


def _max_differences(a, b) -> dict[str, float]:
    assert a.signals.dtype.names == b.signals.dtype.names and len(a.signals) == len(b.signals)
    return {name: float(np.max(np.abs(a.signals[name] - b.signals[name])))
            for name in a.signals.dtype.names}


@pytest.mark.parametrize("system, stop_time, mode", [
    ("paper", 2.0, 0), ("baseline", 2.0, 0),
    pytest.param("paper", 10.0, 0, marks=pytest.mark.slow),
    pytest.param("baseline", 10.0, 0, marks=pytest.mark.slow),
    pytest.param("paper", 10.0, 2, marks=pytest.mark.slow),
    pytest.param("baseline", 10.0, 1, marks=pytest.mark.slow)])
def test_closed_loop_bit_identical_to_python(native_dir, fmu_dir, system, stop_time, mode):
    """`run paper|baseline --replace controller=<C FMU>` against the Python controller, every
    signal at each of the 1 ms communication points (and the profiles): bit-identical."""
    fmu = native_dir / f"{SYSTEMS[system]}.fmu"
    python = _run(system, fmu_dir, stop_time, mode=mode)
    native = _run(system, fmu_dir, stop_time, {"controller": str(fmu)}, mode=mode)
    assert len(native.signals) == round(stop_time / 1e-3) + 1
    assert {n: d for n, d in _max_differences(python, native).items() if d != 0.0} == {}
    assert native.signals.tobytes() == python.signals.tobytes()
    assert native.profiles.tobytes() == python.profiles.tobytes()
    # the run is the controlled one: the hub angle approaches theta_d
    theta = native.signals["plant.theta"]
    assert abs(theta[-1] - math.pi / 3) < abs(theta[0] - math.pi / 3)


# ------------------------------------------------------------------ same inputs, same outputs
def _measurements(rng, k, h) -> dict[str, float]:
    """Smooth random-phase signals at step k (positions move, so modes 1/2 see rates)."""
    t = k * h
    return {name: 0.3 * math.sin((1.0 + 0.37 * j) * t + rng_phase) + (1.0 if j == 0 else 0.0)
            for j, (name, rng_phase) in enumerate(zip(MEASUREMENTS, rng))}


def _drive(instance, phases, k0, k1, h, outputs):
    out = []
    for k in range(k0, k1):
        instance.set(_measurements(phases, k, h))
        out.append(instance.get(outputs))
        instance.do_step(k * h, h)
    return np.array(out)


PARAMETERS = {"AdaptiveFTCC": {"phi[1]": 0.4, "varphi[3]": 1.2, "qhat_initial[2]": 1.7,
                               "Qhat_initial[1]": 0.3, "omega": 1.2, "k": 12.5, "theta_d": 0.9},
              "BaselineControllerC": {"varrho[2]": 0.25, "K": 3.0, "k3": 120.0, "theta_d": 1.1}}


@pytest.mark.parametrize("identifier", TWINS)
@pytest.mark.parametrize("mode", [0, 1, 2])
def test_outputs_bit_identical_through_rollback_and_serialized_state(native_dir, fmu_dir,
                                                                     identifier, mode):
    """The same inputs into the C FMU and its Python twin (changed parameters, a varying step):
    the same outputs bit for bit; a rollback (fmi2GetFMUstate/SetFMUstate) and a serialized
    state restored into a fresh instance repeat them exactly."""
    c_fmu, py_fmu = _pair(native_dir, fmu_dir, identifier)
    outputs = _outputs(c_fmu)
    parameters = dict(PARAMETERS[identifier], derivative_mode=mode)
    phases = np.random.default_rng(16 + mode).uniform(0.0, 2 * math.pi, len(MEASUREMENTS))
    h = 0.02
    with started(c_fmu, parameters) as c, started(py_fmu, parameters) as py:
        first = {key: _drive(inst, phases, 0, 15, h, outputs) for key, inst in
                 (("c", c), ("py", py))}
        assert first["c"].tobytes() == first["py"].tobytes()
        state = c.get_state()
        data = c.serialize(state)
        later = _drive(c, phases, 15, 40, h, outputs)
        assert later.tobytes() == _drive(py, phases, 15, 40, h, outputs).tobytes()
        c.set_state(state)
        c.free_state(state)
        assert _drive(c, phases, 15, 40, h, outputs).tobytes() == later.tobytes()
        assert c.errors() == [] and py.errors() == []
    assert not np.array_equal(later[0], later[-1])          # the outputs do move
    with started(c_fmu, parameters) as fresh:
        restored = fresh.deserialize(data)
        fresh.set_state(restored)
        fresh.free_state(restored)
        assert _drive(fresh, phases, 15, 40, h, outputs).tobytes() == later.tobytes()


@pytest.mark.parametrize("identifier", TWINS)
def test_default_parameters_bit_identical(native_dir, fmu_dir, identifier):
    """Nothing set: the C FMU starts from the declared start values, the Python one from its
    own defaults; they agree exactly (theta_d = pi/3 was one ulp off in the declared start)."""
    c_fmu, py_fmu = _pair(native_dir, fmu_dir, identifier)
    outputs = _outputs(c_fmu)
    phases = np.linspace(0.0, 3.0, len(MEASUREMENTS))
    with started(c_fmu) as c, started(py_fmu) as py:
        assert _drive(c, phases, 0, 20, 1e-3, outputs).tobytes() == \
            _drive(py, phases, 0, 20, 1e-3, outputs).tobytes()


# ------------------------------------------------------------------ what the core refuses
CORE_RULES = [   # (block, parameter, value)
    ("AdaptiveFTCC", "omega", 0.0),
    ("AdaptiveFTCC", "EI", 0.0),
    ("AdaptiveFTCC", "arm_length", 0.0),
    ("BaselineControllerC", "K", 0.0),
    ("BaselineControllerC", "I_h", 0.0),
]


@pytest.mark.parametrize("identifier, name, value", CORE_RULES)
def test_core_rules_give_fmi2error_naming_the_parameter(native_dir, fmu_dir, identifier, name,
                                                        value):
    """A design value of 0 is outside the declared open bound > 0 (fmus/interface.py,
    ABOVE_ZERO) as the core's rule says: fmi2Error at fmi2ExitInitializationMode, logged with
    the call, the parameter, its value and the allowed range, in both twins (the C layer's
    declared-range check speaks first, the core's own > 0 stays behind it)."""
    c_fmu, py_fmu = _pair(native_dir, fmu_dir, identifier)
    expected = re.compile(rf"invalid parameter: {re.escape(name)} = 0(\.0)? is out of range: "
                          r"must be > 0 \(")
    with FMUInstance(c_fmu) as instance:
        with pytest.raises(FMICallException) as raised:
            instance.initialize(0.0, {name: value})
        assert raised.value.status == STATUS_ERROR
        assert any("fmi2ExitInitializationMode" in text and expected.search(text)
                   for text in instance.errors()), instance.errors()
    with FMUInstance(py_fmu) as twin:   # the Python FMU says it too, at the same call
        with pytest.raises(FMICallException) as raised:
            twin.initialize(0.0, {name: value})
        assert raised.value.status == STATUS_ERROR
        assert any(expected.search(text) for text in twin.errors()), twin.errors()


STEP_FAILURES = [   # (block, parameters, the steps (t, H) up to the one refused, its message)
    ("AdaptiveFTCC", {"derivative_mode": 1}, [(0.0, 0.01), (0.01, 0.01), (0.005, 0.01)],
     "t = 0.005 is outside the allowed range: later than the newest held sample time 0.01"),
    ("BaselineControllerC", {"derivative_mode": 2}, [(0.0, 0.01), (0.01, 0.01), (0.01, 0.01)],
     "t = 0.01 is outside the allowed range: later than the newest held sample time 0.01"),
    ("AdaptiveFTCC", {"phi[2]": 1.0}, [(0.0, 0.01), (0.01, 1e5)],
     "H = 100000.0 s is out of range: the adaptive law (largest rate max(phi, varphi) = 1.0 "
     "1/s) needs 1000000 RK4 sub-steps, more than the 100000 allowed per step (MAX_SUBSTEPS); "
     "use a communication step <= 10000 s"),
]


@pytest.mark.parametrize("identifier, parameters, steps, expected", STEP_FAILURES)
def test_a_step_the_law_cannot_take_is_discarded_as_by_the_twin(native_dir, fmu_dir, identifier,
                                                                parameters, steps, expected):
    """A step from a time not later than the held sample (modes 1/2, no rollback) or one
    needing more RK4 sub-steps than allowed: fmi2Discard (the master may roll back and retry,
    with a smaller step) with the Python core's message, as the Python twin; a further step
    is refused."""
    statuses = {}
    for key, fmu in zip(("c", "python"), _pair(native_dir, fmu_dir, identifier)):
        with started(fmu, parameters) as instance:
            for t, h in steps[:-1]:
                instance.do_step(t, h)
            with pytest.raises(FMICallException) as raised:
                instance.do_step(*steps[-1])
            statuses[key] = raised.value.status
            assert any(expected in text for _, _, text in instance.messages), instance.messages
            with pytest.raises(FMICallException):
                instance.do_step(steps[-1][0], 1e-3)
    assert statuses == {"c": STATUS_DISCARD, "python": STATUS_DISCARD}

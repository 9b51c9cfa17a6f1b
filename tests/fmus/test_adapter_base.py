"""The adapter base's read and write plans (fmus/_fmi/slave.py): a valueReference list read or
set again takes a cached fast path, which must give exactly what reading or setting the
variables one at a time gives, and refuse exactly what that refuses, with the same messages.

Most tests drive a small slave directly in Python (no FMU build); the last one goes through a
built FMU and fmpy."""

from __future__ import annotations

import math

import pytest

from fmus._fmi.slave import CoSimulationSlave
from fmus.interface import CHANNEL_NAMES, COMMANDS


class _ScalingSlave(CoSimulationSlave):
    """Outputs gain*a, gain*b (group "direct", depend on the inputs) and gain*steps (group
    "state"); records which groups it computed."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.add_parameter("gain", 2.0, "1", "gain")
        self.add_input("a", 0.0, "1", "input a")
        self.add_input("b", 0.0, "1", "input b")
        self.add_output("scaled_a", "1", "gain * a", depends_on=["a"], group="direct")
        self.add_output("scaled_b", "1", "gain * b", depends_on=["b"], group="direct")
        self.add_output("scaled_steps", "1", "gain * steps taken", group="state")
        self.computed: list[str] = []

    def build_core(self, parameters):
        if parameters["gain"] < 0.0:
            raise ValueError(f"gain = {parameters['gain']} is out of range: must be >= 0")
        self.gain = parameters["gain"]
        self.steps = 0

    def compute_outputs(self, time, inputs, group):
        self.computed.append(group)
        if group == "direct":
            return [self.gain * inputs[0], self.gain * inputs[1]]
        return [self.gain * self.steps]

    def advance(self, time, step_size, inputs):
        self.steps += 1

    def core_state(self):
        return self.steps

    def restore_core_state(self, state):
        self.steps = state


def _slave(cls=_ScalingSlave, initialize=True):
    slave = cls(instance_name="test", resources=None, logger=None, visible=False)
    slave.setup_experiment(0.0, None, None)
    slave.enter_initialization_mode()
    if initialize:
        slave.exit_initialization_mode()
    vr = {variable.name: reference for reference, variable in slave.vars.items()}
    return slave, vr


def _errors(slave) -> list[str]:
    return [entry.msg for entry in slave.log_queue]


OUTPUTS = ["scaled_a", "scaled_b", "scaled_steps"]


def test_a_planned_read_follows_parameters_inputs_and_steps():
    slave, vr = _slave(initialize=False)
    outputs = [vr[n] for n in OUTPUTS]
    assert slave.get_real(outputs) == [0.0, 0.0, 0.0]
    slave.set_real([vr["a"], vr["b"]], [1.0, 2.0])
    assert slave.get_real(outputs) == [2.0, 4.0, 0.0]
    slave.set_real([vr["gain"]], [3.0])            # before initialization: the core is rebuilt
    assert slave.get_real(outputs) == [3.0, 6.0, 0.0]
    slave.exit_initialization_mode()
    slave.computed.clear()
    slave.set_real([vr["a"], vr["b"]], [-1.0, 0.5])
    assert slave.get_real(outputs) == [-3.0, 1.5, 0.0]
    assert slave.computed == ["direct"]            # "state" does not depend on the inputs
    assert slave.do_step(0.0, 0.1)
    assert slave.get_real(outputs) == [-3.0, 1.5, 3.0]
    assert slave.computed == ["direct", "direct", "state"]
    assert slave.get_real(outputs) == [-3.0, 1.5, 3.0]
    assert slave.computed == ["direct", "direct", "state"]  # nothing changed: nothing computed
    assert _errors(slave) == []


@pytest.mark.parametrize("names", [
    ["scaled_a", "scaled_b", "scaled_steps"],   # consecutive outputs: one slice
    ["scaled_b"],
    ["scaled_steps", "scaled_a"],               # not in declaration order
    ["scaled_b", "scaled_b", "scaled_a"],       # repeated
    ["a", "scaled_a", "gain", "b", "scaled_steps"],   # inputs, parameters and outputs mixed
    [],
])
def test_any_list_reads_what_reading_one_variable_at_a_time_reads(names):
    slave, vr = _slave()
    slave.set_real([vr["a"], vr["b"]], [0.25, -4.0])
    slave.do_step(0.0, 0.1)
    one_at_a_time = [slave.get_real([vr[n]])[0] for n in names]
    for _ in range(2):  # the second read takes the cached plan
        assert slave.get_real([vr[n] for n in names]) == one_at_a_time
    assert _errors(slave) == []


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_a_planned_set_still_rejects_non_finite_values(bad):
    slave, vr = _slave()
    inputs = [vr["a"], vr["b"]]
    slave.set_real(inputs, [1.0, 2.0])             # plans the list
    slave.set_real(inputs, [3.0, bad])
    assert _errors(slave) == [f"test: b = {bad} is not a finite number (t = 0 s); "
                              "allowed: any finite real"]
    assert slave.get_real(inputs)[0] == 3.0        # the finite value is set, as ever
    assert not slave.do_step(0.0, 0.1)             # and the step is refused


def test_finite_values_whose_sum_overflows_are_set():
    slave, vr = _slave()
    slave.set_real([vr["a"], vr["b"]], [1e308, 1e308])
    assert slave.get_real([vr["a"], vr["b"]]) == [1e308, 1e308]
    assert _errors(slave) == []


def test_repeated_inputs_in_a_set_are_set_in_order():
    slave, vr = _slave()
    slave.set_real([vr["a"], vr["a"]], [1.0, 2.0])
    assert slave.get_real([vr["a"]]) == [2.0]
    assert _errors(slave) == []


def test_an_unknown_value_reference_is_refused_next_to_planned_lists():
    slave, vr = _slave()
    outputs, inputs = [vr["scaled_a"], vr["scaled_b"]], [vr["a"], vr["b"]]
    slave.set_real(inputs, [1.0, 2.0])
    assert slave.get_real(outputs) == [2.0, 4.0]   # both lists planned
    result = slave.get_real(outputs + [999])
    assert len(result) == 3 and all(value != value for value in result)
    slave.set_real([vr["a"], 999], [5.0, 6.0])
    assert _errors(slave) == ["test: fmi2GetReal: 999 is not the value reference of a Real variable",
                              "test: fmi2SetReal: 999 is not the value reference of a Real variable"]
    assert slave.get_real([vr["a"]]) == [5.0]
    assert slave.do_step(0.0, 0.1)   # refused calls have no effect, as in the C twins


def test_outputs_and_frozen_parameters_in_a_set_are_refused():
    slave, vr = _slave()
    slave.set_real([vr["a"], vr["b"]], [1.0, 2.0])
    slave.set_real([vr["a"], vr["scaled_a"], vr["gain"]], [7.0, 8.0, 9.0])
    assert _errors(slave) == [
        "test: scaled_a is an output and cannot be set",
        "test: gain is a fixed parameter: it can only be set before initialization"]
    assert slave.get_real([vr["a"], vr["gain"]]) == [7.0, 2.0]


def test_the_fmu_state_restores_the_inputs():
    slave, vr = _slave()
    inputs, outputs = [vr["a"], vr["b"]], [vr[n] for n in OUTPUTS]
    slave.set_real(inputs, [1.0, 2.0])
    slave.do_step(0.0, 0.1)
    state = slave._fmu_state_from_bytes(slave._fmu_state_to_bytes(slave._get_fmu_state()))
    expected = slave.get_real(outputs)
    slave.set_real(inputs, [5.0, 6.0])
    slave.do_step(0.1, 0.1)
    slave._set_fmu_state(state)
    assert slave.get_real(inputs) == [1.0, 2.0]
    assert slave.get_real(outputs) == expected
    assert _errors(slave) == []


def test_the_outputs_of_a_group_are_declared_together():
    class Interleaved(_ScalingSlave):
        def __init__(self, **kwargs):
            super().__init__(**kwargs)
            self.add_output("late", "1", "declared after another group", group="direct")

    with pytest.raises(ValueError, match="outputs of group 'direct' must be declared one after"):
        _slave(Interleaved)


def test_a_group_computed_with_a_wrong_count_is_an_error_not_a_shift():
    class Short(_ScalingSlave):
        def compute_outputs(self, time, inputs, group):
            return [1.0]

    slave, vr = _slave(Short)
    result = slave.get_real([vr["scaled_a"], vr["scaled_b"], vr["scaled_steps"]])
    assert len(result) == 3 and all(value != value for value in result)
    assert _errors(slave) == ["test: computing the outputs failed at t = 0 s: RuntimeError: "
                              "1 values for the 2 outputs of group 'direct'"]
    assert not slave.do_step(0.0, 0.1)


def test_a_built_fmu_refuses_an_unknown_value_reference_after_planned_calls(fmu_dir):
    from fmpy.fmi1 import FMICallException

    from fmi_harness import FMUInstance

    with FMUInstance(fmu_dir / "FaultyActuator.fmu") as fmu:
        fmu.initialize()
        vr = {name: variable.valueReference for name, variable in fmu.variables.items()}
        commands = [vr[c] for c in COMMANDS]
        outputs = [vr[c] for c in CHANNEL_NAMES]
        fmu.fmu.setReal(commands, [0.5, -0.5, 1.0])
        planned = fmu.fmu.getReal(outputs)
        assert fmu.get(["tip_force_command", "tip_force", "hub_torque_ideal"]) == [
            0.5, planned[0], fmu.get(["hub_torque_ideal"])[0]]
        with pytest.raises(FMICallException) as info:
            fmu.fmu.getReal(outputs + [10**6])
        assert info.value.status == 3
        assert fmu.errors() == [f"{fmu.name}: fmi2GetReal: 1000000 is not the value reference "
                                "of a Real variable"]
        fmu.do_step(0.0, 1e-3)   # the refusal had no effect
        assert fmu.fmu.getReal(outputs) == planned


def test_the_model_description_start_is_the_small_slave_start_exactly():
    """pythonfmu writes a Real start with 16 significant digits, which is not every double
    (pi/3 came out as 1.047197551196598, one ulp off): to_xml writes the exact value."""
    slave = _ScalingSlave(instance_name="s", resources=None)
    slave.add_parameter("third", math.pi / 3, "1", "pi/3")
    starts = {v.get("name"): v[0].get("start") for v in slave.to_xml().find("ModelVariables")}
    assert float(starts["third"]) == math.pi / 3
    assert float(starts["gain"]) == 2.0 and float(starts["a"]) == 0.0


@pytest.mark.parametrize("identifier", ["AdaptiveFTC", "BaselineController", "TimoshenkoArm",
                                        "FaultyActuator"])
def test_every_real_start_is_the_value_the_fmu_starts_with(fmu_dir, identifier):
    """A master that sets the declared start values (or a native twin generated from them) gets
    the FMU's own start values exactly: as fmi2GetReal reads them in initialization mode."""
    from fmi_harness import FMUInstance

    with FMUInstance(fmu_dir / f"{identifier}.fmu") as fmu:
        names = [name for name, v in fmu.variables.items()
                 if v.type == "Real" and v.causality in ("parameter", "input")]
        fmu.setup(0.0)
        fmu.enter_initialization()
        assert fmu.get(names) == [float(fmu.variables[name].start) for name in names]

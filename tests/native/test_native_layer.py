"""The generic C layer (native/common: block.h, fmi2_block.c) for every registered native block:
what it adds to a block's own code, checked against the model description it was generated
from and against the block's Python twin."""

from __future__ import annotations

import math
import shutil

import pytest
from fmpy import read_model_description

from fmi_harness import STATUS_DISCARD, STATUS_ERROR, FMICallException, FMUInstance
from fmus._fmi.state_format import decode
from fmus.native import NATIVE_BLOCKS
from native_fmus import NATIVE

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="the native FMUs need gcc")


def _variables(fmu_or_instance, causality, types=("Real",)):
    md = getattr(fmu_or_instance, "md", None) or read_model_description(str(fmu_or_instance))
    return [v for v in md.modelVariables if v.causality == causality and v.type in types]


@pytest.mark.parametrize("identifier", NATIVE)
def test_declared_ranges_are_refused_naming_parameter_value_and_range(native_dir, identifier):
    """Every min/max the Python twin declares is enforced (the generated header carries them):
    just beyond it, fmi2ExitInitializationMode fails with a message naming the parameter, the
    value and the declared bound (a min of the smallest positive double, fmus/interface.py's
    ABOVE_ZERO: the open bound "> 0")."""
    fmu = native_dir / f"{identifier}.fmu"
    cases = []
    for v in _variables(fmu, "parameter", ("Real", "Integer")):
        convert = int if v.type == "Integer" else float
        if v.min is not None:
            cases.append((v.name, convert(v.min) - 1, convert(v.min)))
        if v.max is not None:
            cases.append((v.name, convert(v.max) + 1, convert(v.max)))
    assert cases, f"{identifier} declares no range"
    for name, value, bound in cases:
        with FMUInstance(fmu) as instance:
            with pytest.raises(FMICallException) as raised:
                instance.initialize(0.0, {name: value})
            assert raised.value.status == STATUS_ERROR
            text = " ".join(instance.errors())
            shown = ("> 0", "(0, ") if bound == math.nextafter(0.0, 1.0) else (f"{bound:.15g}",)
            assert f"{name} = {value:.15g}" in text and any(s in text for s in shown), (name, text)


@pytest.mark.parametrize("identifier", NATIVE)
def test_a_non_finite_real_is_refused_at_the_set_call(native_dir, identifier):
    """NaN or inf for a Real parameter or input: fmi2Error at the set itself, naming the
    variable (the Python twin refuses it there too); the instance is in the error state."""
    fmu = native_dir / f"{identifier}.fmu"
    names = [v.name for v in _variables(fmu, "parameter") + _variables(fmu, "input")]
    for name, value in zip(names, [math.nan, math.inf, -math.inf] * len(names)):
        with FMUInstance(fmu) as instance:
            instance.setup(0.0)
            instance.enter_initialization()
            with pytest.raises(FMICallException):
                instance.set({name: value})
            assert any(f"{name} = " in text and "not a finite number" in text
                       for text in instance.errors()), (name, instance.errors())
            with pytest.raises(FMICallException):
                instance.exit_initialization()   # error state: nothing but reset/free


@pytest.mark.parametrize("identifier", NATIVE)
def test_an_output_not_computed_before_a_failure_reads_nan_as_in_the_python_twin(
        native_dir, fmu_dir, identifier):
    """After a refused input (the error state), an output the block had not computed reads NaN,
    as every output of the Python twin does there: never a number the block did not compute
    (the C layer's buffer held 0.0). One computed before the failure keeps its value."""
    twin = fmu_dir / f"{NATIVE_BLOCKS[identifier].python_identifier}.fmu"
    for fmu in (native_dir / f"{identifier}.fmu", twin):
        outputs = [v.name for v in _variables(fmu, "output")]
        first_input = _variables(fmu, "input")[0].name
        with FMUInstance(fmu) as instance:
            instance.initialize(0.0)
            try:
                instance.set({first_input: math.nan})
            except FMICallException:
                pass  # the C twin refuses it at the call; the Python twin logs and stores it
            assert instance.errors(), fmu.name
            values = instance.get(outputs)
        assert all(math.isnan(x) for x in values), (fmu.name, dict(zip(outputs, values)))
    with FMUInstance(native_dir / f"{identifier}.fmu") as instance:
        instance.initialize(0.0)
        computed = instance.get(outputs)
        with pytest.raises(FMICallException):
            instance.set({first_input: math.nan})
        assert instance.get(outputs) == computed


@pytest.mark.parametrize("identifier", NATIVE)
def test_a_step_of_no_size_is_refused_as_by_the_python_twin(native_dir, fmu_dir, identifier):
    twin = fmu_dir / f"{NATIVE_BLOCKS[identifier].python_identifier}.fmu"
    statuses = {}
    for key, fmu in (("c", native_dir / f"{identifier}.fmu"), ("python", twin)):
        with FMUInstance(fmu) as instance:
            instance.initialize(0.0)
            with pytest.raises(FMICallException) as raised:
                instance.do_step(0.0, 0.0)
            statuses[key] = raised.value.status
            assert any("> 0" in text for text in instance.errors()), instance.errors()
    assert statuses == {"c": STATUS_ERROR, "python": STATUS_DISCARD}


def _drive(instance, inputs, offset, steps, h=1e-3):
    """Set every input to offset + k*h at step k, step; the outputs after each step."""
    rows = []
    for k in range(steps):
        instance.set({name: offset + 0.25 * math.sin(k * 0.05) for name in inputs})
        instance.do_step(k * h, h)
        rows.append(instance.get(instance.outputs))
    return rows


@pytest.mark.parametrize("identifier", NATIVE)
def test_instances_in_one_process_are_independent(native_dir, identifier):
    """Two instances stepped alternately give what each gives alone (no global state)."""
    fmu = native_dir / f"{identifier}.fmu"
    alone, together = {}, {"a": [], "b": []}
    instances = {}
    for key, offset in (("a", 0.1), ("b", -0.3)):
        with FMUInstance(fmu) as instance:
            instance.outputs = [v.name for v in _variables(instance, "output")]
            inputs = [v.name for v in _variables(instance, "input")]
            instance.initialize(0.0)
            alone[key] = _drive(instance, inputs, offset, 50)
    try:
        for key in ("a", "b"):
            instances[key] = FMUInstance(fmu)
            instances[key].outputs = [v.name for v in _variables(instances[key], "output")]
            instances[key].initialize(0.0)
        for k in range(50):
            for key, offset in (("a", 0.1), ("b", -0.3)):
                instance = instances[key]
                inputs = [v.name for v in _variables(instance, "input")]
                instance.set({name: offset + 0.25 * math.sin(k * 0.05) for name in inputs})
                instance.do_step(k * 1e-3, 1e-3)
                together[key].append(instance.get(instance.outputs))
    finally:
        for instance in instances.values():
            instance.free()
    assert together == alone and alone["a"] != alone["b"]


@pytest.mark.parametrize("identifier", NATIVE)
def test_serialized_state_has_the_layout_of_state_format(native_dir, identifier):
    """The C state decodes with the Python reader (fmus/_fmi/state_format.py): every parameter
    as parameters/<name> with its value and type, the Real inputs, time, phase and failed; and
    it rolls back exactly."""
    with FMUInstance(native_dir / f"{identifier}.fmu") as instance:
        inputs = [v.name for v in _variables(instance, "input")]
        instance.outputs = [v.name for v in _variables(instance, "output")]
        instance.initialize(0.0)
        _drive(instance, inputs, 0.2, 10)
        data = instance.serialize(instance.get_state())
        state = decode(data)
        assert (state.model_identifier, state.guid) == (identifier, instance.md.guid)
        for v in _variables(instance, "parameter", ("Real", "Integer", "Boolean")):
            value = state.fields[f"parameters/{v.name}"]
            assert type(value) is {"Real": float, "Integer": int, "Boolean": bool}[v.type]
            assert value == instance.get([v.name])[0]
        assert state.fields["inputs"] == instance.get(inputs)
        assert (state.fields["time"], state.fields["phase"], state.fields["failed"]) == (9 * 1e-3 + 1e-3, 2, False)
        after = _drive(instance, inputs, -0.4, 5)
        instance.set_state(instance.deserialize(data))
        assert _drive(instance, inputs, -0.4, 5) == after

"""FMI 3.0 co-simulation FMUs in the master (``orchestration.system.fmi3_description``,
``orchestration.fmi.fmi3_block``), on ``tests/data/fmi3_types/Fmi3Types.c`` built here with gcc:
every type the master exchanges, an array sized by a structural parameter, a termination
request at a known time, a wrong lastSuccessfulTime; and the refusals (Binary, Clock,
Scheduled Execution, the compiled stepping).

Every expectation is the FMU's documented arithmetic (Fmi3Types.c's header), evaluated here.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys

import numpy as np
import pytest

from orchestration.api import parse_value, simulate_system
from orchestration.cli.params import fmu_rows
from orchestration.master.simulation import SimulationError, simulate
from orchestration.master.stepping import SteppingUnavailable
from orchestration.system.checks import read_description
from orchestration.system.description import (Component, Connection, SystemDescription,
                                              SystemDescriptionError)
from orchestration.system.ssp import read_system, write_ssd
from fmi3_harness import DATA, ROOT, build_library, package

IDENTIFIER = "Fmi3Types"
TOKEN = "{8c4e810f-3df3-4a00-8276-176fa3c9f003}"
SOURCE = DATA / "fmi3_types" / f"{IDENTIFIER}.c"
INTEGERS = ["Int8", "UInt8", "Int16", "UInt16", "Int32", "UInt32", "Int64", "UInt64"]
PREFIXES = ["i8", "u8", "i16", "u16", "i32", "u32", "i64", "u64"]
STEP, STOP = 0.1, 1.0

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None,
                                reason="the FMI 3.0 test FMUs need gcc")


def model_description(extra: str = "", co_simulation: bool = True, n_start: int = 3,
                      u_unit: str = "m", u_size: str = '<Dimension valueReference="1"/>',
                      experiment: str = "") -> str:
    """Fmi3Types' modelDescription.xml (the value references of Fmi3Types.c); ``extra``: more
    variables; ``co_simulation`` False: Scheduled Execution only; ``experiment``: the
    attributes of a DefaultExperiment (none where empty)."""
    integers = "\n".join(
        f'    <{t} name="{p}_in" valueReference="{7 + i}" causality="input" start="{i + 1}"/>\n'
        f'    <{t} name="{p}_out" valueReference="{15 + i}" causality="output"/>'
        for i, (t, p) in enumerate(zip(INTEGERS, PREFIXES)))
    interface = (f'  <CoSimulation modelIdentifier="{IDENTIFIER}" '
                 'canHandleVariableCommunicationStepSize="true" canGetAndSetFMUState="true"/>'
                 if co_simulation else
                 f'  <ScheduledExecution modelIdentifier="{IDENTIFIER}"/>')
    outputs = [(3, "2"), (6, "5"), *((15 + i, str(7 + i)) for i in range(8)), (24, "23"),
               (26, "25"), (28, " ".join(str(v) for v in [*range(7, 15), 23, 25])), (30, ""),
               (33, "32")]
    return "\n".join([
        '<?xml version="1.0" encoding="UTF-8"?>',
        f'<fmiModelDescription fmiVersion="3.0" modelName="{IDENTIFIER}" '
        f'instantiationToken="{TOKEN}" generationTool="tests/fmi/test_fmi3.py" '
        'variableNamingConvention="structured">',
        interface,
        *([f"  <DefaultExperiment {experiment}/>"] if experiment else []),
        '  <UnitDefinitions><Unit name="m"><BaseUnit m="1"/></Unit>'
        '<Unit name="mm"><BaseUnit m="1" factor="0.001"/></Unit></UnitDefinitions>',
        '  <TypeDefinitions><EnumerationType name="Mode"><Item name="off" value="0"/>'
        '<Item name="on" value="1"/><Item name="auto" value="2"/></EnumerationType>'
        '</TypeDefinitions>',
        "  <ModelVariables>",
        '    <Float64 name="time" valueReference="0" causality="independent" variability="continuous"/>',
        f'    <UInt64 name="n" valueReference="1" causality="structuralParameter" variability="fixed" start="{n_start}" min="1" max="16"/>',
        f'    <Float64 name="u" valueReference="2" causality="input" unit="{u_unit}" start="1 2 3">{u_size}</Float64>',
        '    <Float64 name="y" valueReference="3" causality="output" unit="m"><Dimension valueReference="1"/></Float64>',
        '    <Float64 name="gain" valueReference="4" causality="parameter" variability="fixed" start="2" min="0" max="10"/>',
        '    <Float32 name="x32_in" valueReference="5" causality="input" start="0.5"/>',
        '    <Float32 name="x32_out" valueReference="6" causality="output"/>',
        integers,
        '    <Boolean name="b_in" valueReference="23" causality="input" start="false"/>',
        '    <Boolean name="b_out" valueReference="24" causality="output"/>',
        '    <Enumeration name="e_in" valueReference="25" declaredType="Mode" causality="input" start="1"/>',
        '    <Enumeration name="e_out" valueReference="26" declaredType="Mode" causality="output"/>',
        '    <String name="label" valueReference="27" causality="parameter" variability="fixed"><Start value="abc"/></String>',
        '    <Float64 name="checksum" valueReference="28" causality="output" nominal="1e11"/>',
        '    <Float64 name="stop_at" valueReference="29" causality="parameter" variability="fixed" start="1e300"/>',
        '    <Float64 name="steps" valueReference="30" causality="output"/>',
        '    <Boolean name="late" valueReference="31" causality="parameter" variability="fixed" start="false"/>',
        '    <String name="s_in" valueReference="32" causality="input"><Start value="x"/></String>',
        '    <String name="s_out" valueReference="33" causality="output"/>',
        extra,
        "  </ModelVariables>",
        "  <ModelStructure>",
        *(f'    <Output valueReference="{vr}" dependencies="{d}"/>' for vr, d in outputs),
        "  </ModelStructure>",
        "</fmiModelDescription>", ""])


@pytest.fixture(scope="module")
def library(tmp_path_factory):
    out = tmp_path_factory.mktemp("fmi3") / f"{IDENTIFIER}.so"
    return build_library(SOURCE, out, {"FMU_TOKEN": f'"{TOKEN}"'})


@pytest.fixture(scope="module")
def make(library, tmp_path_factory):
    folder = tmp_path_factory.mktemp("fmi3_variants")

    def made(label: str, **options):
        return package(folder / label, IDENTIFIER, model_description(**options), library)

    return made


@pytest.fixture(scope="module")
def fmu(make):
    return make("plain")


def inputs_fed(name: str, source: str = "a") -> list[Connection]:
    """Connections feeding every input of ``name`` from the same-named outputs of ``source``
    (the outputs of a Fmi3Types computed from its inputs)."""
    pairs = [("y", "u"), ("x32_out", "x32_in"), *((f"{p}_out", f"{p}_in") for p in PREFIXES),
             ("b_out", "b_in"), ("e_out", "e_in"), ("s_out", "s_in")]
    return [Connection(source, out, name, into) for out, into in pairs]


def chain(fmu, a_parameters=None, b_parameters=None, tmp_path=None) -> SystemDescription:
    """Two Fmi3Types: b's inputs fed by a's outputs (whole arrays), a's bound to constants."""
    a = {"u": [1.0, 2.0, 3.0], "x32_in": 0.25, **{f"{p}_in": i + 1 for i, p in enumerate(PREFIXES)},
         "b_in": False, "e_in": 1, "s_in": "x", **(a_parameters or {})}
    return SystemDescription(
        name="fmi3chain", start_time=0.0, stop_time=STOP, base_dir=fmu.parent,
        components=[Component("a", str(fmu), a), Component("b", str(fmu), b_parameters or {})],
        connections=inputs_fed("b"))


# ------------------------------------------------------------------ the view
def test_the_view_maps_types_and_expands_arrays_row_major(fmu, make):
    md = read_description(fmu)
    variables = {v.name: v for v in md.modelVariables}
    assert [variables[f"u[{i}]"].start for i in range(3)] == ["1", "2", "3"]
    assert "u" not in variables and variables["y[2]"].causality == "output"
    assert variables["y[0]"].unit == "m" and variables["gain"].max == "10"
    assert {variables[f"{p}_in"].type for p in PREFIXES} == {"Integer"}
    assert variables["x32_in"].type == variables["y[0]"].type == "Real"
    assert (variables["b_in"].type, variables["e_in"].type, variables["label"].type) == (
        "Boolean", "Enumeration", "String")
    assert variables["n"].causality == "parameter"
    # dependencies per element: y[i] depends on every u[j]
    deps = {u.variable.name: {d.name for d in u.dependencies} for u in md.outputs}
    assert deps["y[1]"] == {"u[0]", "u[1]", "u[2]"}
    # the sizes follow the structural parameter's start
    five = {v.name for v in read_description(make("five", n_start=5)).modelVariables}
    assert "u[4]" in five and "u[5]" not in five


def test_params_lists_an_fmi3_fmus_parameters(fmu):
    rows = {row.name: row for row in fmu_rows(fmu)}
    assert rows["gain"].type == "Real" and rows["gain"].max == 10.0
    assert "n" in rows and "label" in rows and "stop_at" in rows


# ------------------------------------------------------------------ running
def test_two_fmi3_blocks_exchange_every_type(fmu):
    """b's outputs are a's outputs through b's arithmetic: y_b = gain^2 u_a, x32 through two
    float multiplications, every integer + 2, the Boolean negated twice, the enumeration kept."""
    system = chain(fmu, {"label": "hello"}, {"gain": 3.0})
    result = simulate(system, step=STEP, stepping="auto")
    assert result.stepping == "compiled"  # auto: the compiled loop runs FMI 3.0 blocks too
    signals = result.signals
    assert len(signals) == round(STOP / STEP) + 1
    for i, u in enumerate((1.0, 2.0, 3.0)):
        assert np.all(signals[f"a.y[{i}]"] == 2.0 * u)
        assert np.all(signals[f"b.y[{i}]"] == 3.0 * (2.0 * u))
    x32 = np.float32(3.0) * (np.float32(3.0) * np.float32(0.25))
    assert np.all(signals["b.x32_out"] == float(x32))
    # b's integer inputs are a's outputs (in + 1): its checksum says what it received
    received = [(i + 1) + 1 for i in range(8)]
    expected = (sum(v * 10.0 ** i for i, v in enumerate(received)) + 1e9 * 1.0  # b_in = !False
                + 1e10 * 1 + 1e11 * 3)  # e_in = 1, its own label "abc"
    assert np.all(signals["b.checksum"] == expected)
    a_expected = (sum((i + 1) * 10.0 ** i for i in range(8)) + 1e10 * 1 + 1e11 * 5)
    assert np.all(signals["a.checksum"] == a_expected)
    np.testing.assert_array_equal(signals["a.steps"], np.arange(len(signals), dtype=float))


def same_runs(system, **options):
    """The run of ``system`` in the Python and in the compiled stepping: every signal the same
    exactly (Strings too), the same metrics but the wall time's; the compiled result."""
    python = simulate(system, stepping="python", **options)
    compiled = simulate(system, stepping="compiled", **options)
    assert (python.stepping, compiled.stepping) == ("python", "compiled")
    assert python.signals.dtype.names == compiled.signals.dtype.names
    for name in python.signals.dtype.names:
        assert list(python.signals[name]) == list(compiled.signals[name]), name
    timing = ("wall_time_s", "real_time_factor")
    assert ({k: v for k, v in python.metrics.items() if k not in timing}
            == {k: v for k, v in compiled.metrics.items() if k not in timing})
    assert python.terminated == compiled.terminated and python.steps == compiled.steps
    return compiled


#: every output but the Strings (so the kernel records the rows itself)
NUMBERS = ["a.[!s]*", "b.[!s]*"]


@pytest.mark.parametrize("a, b, record", [
    ({"label": "hello"}, {"gain": 3.0}, None),  # every type, whole arrays
    ({"label": "hello"}, {"gain": 3.0}, NUMBERS),
    ({"stop_at": 0.5}, {}, NUMBERS),  # a termination request
    ({"i64_in": 2**53 - 2}, {"x32_in": 0.1}, NUMBERS)])  # 2^53 exactly
def test_the_compiled_stepping_runs_fmi3_blocks_as_the_python_one(fmu, a, b, record):
    result = same_runs(chain(fmu, a, b), step=STEP, envelope="off", record=record)
    assert result.rows > 1 and ("a.s_out" in result.signals.dtype.names) == (record is None)


def test_the_compiled_stepping_fails_fmi3_blocks_as_the_python_one(fmu):
    """The same failures, the same messages: a wrong lastSuccessfulTime, an Int64 beyond 2^53
    (exchanged and recorded)."""
    recorded_only = chain(fmu, {"i64_in": 2**60})  # a.i64_out read by the recording alone
    recorded_only.connections = [c for c in recorded_only.connections
                                 if c.start_connector != "i64_out"]
    for system, record in ((chain(fmu, b_parameters={"late": True}), None),
                           (chain(fmu, {"i64_in": 2**60}), None),
                           (recorded_only, ["a.i64_out"])):
        messages = []
        for stepping in ("python", "compiled"):
            with pytest.raises(SimulationError) as info:
                simulate(system, step=STEP, stepping=stepping, envelope="off", record=record)
            messages.append(str(info.value))
        assert messages[0] == messages[1]
        assert "lastSuccessfulTime" in messages[0] or f"i64_out = {2**60 + 1}" in messages[0]


def test_arrays_element_wise_and_set_as_a_list(fmu):
    system = chain(fmu)
    system.connections = [c for c in system.connections if c.start_connector != "y"]
    system.connections += [Connection("a", "y[2]", "b", "u[0]")]  # one element
    # b.u[1], b.u[2] keep the values of the list; u[0] comes from a.y[2] = 2 * 3
    system.component("b").parameters["u"] = parse_value("[0.5, 7, -1.5]")
    signals = simulate(system, step=STEP).signals
    np.testing.assert_array_equal(signals["b.y[0]"], 2.0 * 6.0)
    np.testing.assert_array_equal(signals["b.y[1]"], 2.0 * 7.0)
    np.testing.assert_array_equal(signals["b.y[2]"], 2.0 * -1.5)


def test_a_structural_parameter_resizes_its_arrays(fmu):
    system = chain(fmu, {"n": 5, "u": [1.0, 2.0, 3.0, 4.0, 5.0]}, {"n": 5})
    signals = simulate(system, step=STEP).signals
    assert "b.y[4]" in signals.dtype.names and "b.y[5]" not in signals.dtype.names
    np.testing.assert_array_equal(signals["b.y[4]"], 2.0 * (2.0 * 5.0))
    # a mismatch of shapes is refused by name
    with pytest.raises(SystemDescriptionError, match="array of shape 5 connects only"):
        simulate(chain(fmu, {"n": 5, "u": [1.0] * 5}), step=STEP)


def test_kinds_convert_and_units_are_converted_on_connections(fmu, make):
    """A Float32 output feeds a Float64 input, an Int16 output an Int64 input; a connection
    from y [m] into u [mm] multiplies by 1000; an element set by its own name."""
    # b's unconnected inputs bound to their start values (the rule of unfed inputs is part 2's)
    b_inputs = {"u[2]": 0.125, "x32_in": 0.5, "b_in": False, "e_in": 1,
                **{f"{p}_in": i + 1 for i, p in enumerate(PREFIXES) if p != "i64"}}
    system = chain(fmu, {"i16_in": -300}, b_inputs)
    system.components[1] = Component("b", str(make("millimetres", u_unit="mm")),
                                     system.component("b").parameters)
    system.connections = [Connection("a", "y[0]", "b", "u[0]"),
                          Connection("a", "x32_out", "b", "u[1]"),
                          Connection("a", "i16_out", "b", "i64_in")]
    signals = simulate(system, step=STEP).signals
    np.testing.assert_array_equal(signals["b.y[0]"], 2.0 * (1000.0 * (2.0 * 1.0)))
    np.testing.assert_array_equal(signals["b.y[1]"], 2.0 * float(np.float32(3.0) * np.float32(0.25)))
    np.testing.assert_array_equal(signals["b.y[2]"], 2.0 * 0.125)
    # b's checksum: its i64_in (10^6) is a's i16_out = -300 + 1; its other integers at start
    starts = [i + 1 for i in range(8)]
    starts[6] = -299
    expected = sum(v * 10.0 ** i for i, v in enumerate(starts)) + 1e10 * 1 + 1e11 * 3
    np.testing.assert_array_equal(signals["b.checksum"], expected)
    # an Int16 into a Float64 is refused
    system.connections.append(Connection("a", "i16_out", "b", "u[2]"))
    with pytest.raises(SystemDescriptionError, match="type Integer does not match type Real"):
        simulate(system, step=STEP)


def test_an_array_sized_by_a_variable_is_refused(make):
    fmu = make("sized_by_gain", u_size='<Dimension valueReference="4"/>')
    with pytest.raises(SystemDescriptionError, match="'gain', which is no structural parameter"):
        simulate(chain(fmu), step=STEP)


def test_bindings_are_checked_against_the_fmi3_declarations(fmu):
    with pytest.raises(SystemDescriptionError) as info:
        simulate(chain(fmu, {"gain": 11.0, "u": [1.0, 2.0]}), step=STEP)
    message = str(info.value)
    assert "a.gain = 11.0 is out of range" in message
    assert "u is an array of shape 3: give a list of its 3 values" in message


def test_a_termination_request_ends_the_run_normally_at_its_time(fmu, tmp_path):
    system = chain(fmu, {"stop_at": 0.5})
    report = simulate_system(system, step=STEP, output_interval=STEP, profile_interval=STEP,
                             out_dir=tmp_path,
                             figures=False)
    result = report.result
    assert result.completed and result.terminated == {"component": "a", "time": 0.5}
    np.testing.assert_allclose(result.signals["time"], np.arange(6) * STEP, rtol=0, atol=1e-12)
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert metrics["terminated"] == {"component": "a", "time": 0.5}


def test_a_wrong_last_successful_time_fails_the_block(fmu):
    with pytest.raises(SimulationError) as info:
        simulate(chain(fmu, b_parameters={"late": True}), step=STEP)
    message = str(info.value)
    assert "block 'b'" in message and "lastSuccessfulTime = 0.0 s" in message
    assert "not the communication point 0.1 s" in message


def test_an_fmi3_system_written_to_an_ssd_runs_the_same(fmu, tmp_path):
    """write_ssd states the whole-array connection and the list binding element by element
    (SSP 1.0 connects and binds scalars); read back, it runs the same."""
    system = chain(fmu, {"u": [1.5, -2.0, 4.0]})
    path = write_ssd(system, tmp_path / "chain.ssd")
    again = read_system(path, allow_external_fmus=True)
    assert {c.end_connector for c in again.connections} >= {"u[0]", "u[1]", "u[2]"}
    assert again.component("a").parameters["u[1]"] == -2.0
    first, second = simulate(system, step=STEP).signals, simulate(again, step=STEP).signals
    assert first.dtype.names == second.dtype.names
    for name in first.dtype.names:
        np.testing.assert_array_equal(first[name], second[name])
    np.testing.assert_array_equal(second["b.y[1]"], 2.0 * (2.0 * -2.0))


def test_an_unfed_fmi3_input_runs_at_its_start_value(fmu):
    """b.i64_in and b.b_in fed by nothing: they run at their declared starts (7, false),
    reported once as FMI 2.0's are (main's rule of unfed inputs applies to FMI 3.0 blocks)."""
    system = chain(fmu)
    system.connections = [c for c in system.connections if c.end_connector not in
                          ("i64_in", "b_in")]
    result = simulate(system, step=STEP)
    assert result.unfed_inputs == ["b.i64_in = 7", "b.b_in = False"]
    received = [(i + 1) + 1 for i in range(8)]
    received[6] = 7  # i64_in at its start
    expected = sum(v * 10.0 ** i for i, v in enumerate(received)) + 1e10 * 1 + 1e11 * 3
    np.testing.assert_array_equal(result.signals["b.checksum"], expected)


def test_a_lone_fmi3_fmu_runs_on_its_default_experiment(make, tmp_path):
    """`run X.fmu` of an FMI 3.0 FMU: its DefaultExperiment's stop time and step, its inputs at
    their starts (u = 1 2 3, y = gain u), the generic metrics of its Real outputs."""
    from orchestration.cli.main import main

    fmu = make("alone", experiment='startTime="0" stopTime="0.4" stepSize="0.05"')
    out = tmp_path / "alone"
    assert main(["run", str(fmu), "--out", str(out), "--quiet", "--no-figures"]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["run"]["settings"]["step_s"] == 0.05
    assert metrics["run"]["settings"]["stop_time_s"] == 0.4
    assert metrics[f"final.{IDENTIFIER}.y[2]"] == 2.0 * 3.0
    assert metrics[f"max.{IDENTIFIER}.steps"] == 0.4 / 0.05
    assert f"{IDENTIFIER}.u[0] = '1'" not in metrics["unfed_inputs"]  # starts as values
    assert f"{IDENTIFIER}.u[0] = 1.0" in metrics["unfed_inputs"]


def test_fmi2_and_fmi3_termination_requests_end_the_run_alike(fmu, tmp_path):
    """One mechanism: an FMI 3.0 terminateSimulation is a discard with the request, as FMI
    2.0's fmi2Discard + fmi2Terminated: the same result and the same failure-free end."""
    result = simulate(chain(fmu, b_parameters={"stop_at": 0.3}), step=STEP)
    assert result.completed and result.terminated == {"component": "b", "time": 3 * STEP}
    assert result.steps == 3 and result.signals["time"][-1] == 3 * STEP
    assert result.run_notes() == {"terminated": {"component": "b", "time": 3 * STEP}}


# ------------------------------------------------------------------ every kind of value
def test_every_fmi3_kind_is_recorded_in_signals_csv(fmu, tmp_path):
    """Integer (every width), Boolean, Enumeration and String outputs are signals.csv columns
    as FMI 2.0's are (an integer as an integer, a Boolean 1/0, a String quoted), in
    result.signals as numbers and strings."""
    report = simulate_system(chain(fmu), stop_time=0.2, step=STEP, output_interval=STEP,
                             out_dir=tmp_path, figures=False)
    texts = {"a.s_out", "b.s_out"}
    columns = read_signals(tmp_path / "signals.csv", texts)
    for i, p in enumerate(PREFIXES):
        assert columns[f"a.{p}_out"] == [(i + 1) + 1.0] * 3  # in + 1
        assert columns[f"b.{p}_out"] == [(i + 1) + 2.0] * 3  # fed a's, + 1
    assert columns["a.b_out"] == [1.0] * 3 and columns["b.b_out"] == [0.0] * 3  # !False, !!False
    assert columns["a.e_out"] == columns["b.e_out"] == [1.0] * 3
    assert columns["a.s_out"] == ["abcx"] * 3  # label + s_in
    assert columns["b.s_out"] == ["abcabcx"] * 3  # fed a's s_out
    lines = (tmp_path / "signals.csv").read_text().splitlines()
    header = [name.strip('"') for name in lines[0].split(",")]
    cells = lines[1].split(",")
    assert cells[header.index("a.i8_out")] == "2" and cells[header.index("a.b_out")] == "1"
    assert cells[header.index("b.s_out")] == '"abcabcx"'
    signals = report.result.signals
    assert signals["b.u64_out"][0] == 10.0 and signals["b.s_out"][-1] == "abcabcx"


def test_strings_cross_between_fmi2_and_fmi3_blocks(fmu, tmp_path):
    """An FMI 2.0 String output feeds an FMI 3.0 String input and back: TypesAll's y_str =
    prefix + u_str ("> " + "hello"), Fmi3Types' s_out = label + s_in."""
    import fmi2_types as T

    fmi2 = T.package(T.build_library(tmp_path), tmp_path / "fmi2" / "TypesAll.fmu")
    system = SystemDescription(
        name="mixed", start_time=0.0, stop_time=0.3, base_dir=tmp_path,
        components=[Component("t1", str(fmi2), dict(T.STARTS)), Component("a", str(fmu), {}),
                    Component("t2", str(fmi2), {k: v for k, v in T.STARTS.items()
                                                if k != "u_str"})],
        connections=[Connection("t1", "y_str", "a", "s_in"),
                     Connection("a", "s_out", "t2", "u_str"),
                     Connection("t1", "y_int", "a", "i64_in"),  # Int32 -> Int64 widens
                     Connection("a", "i8_out", "t2", "u_int")])  # Int8 -> Int32 widens
    signals = simulate(system, step=STEP).signals
    assert list(signals["a.s_out"]) == ["abc> hello"] * 4
    assert list(signals["t2.y_str"]) == ["> abc> hello"] * 4
    assert np.all(signals["a.i64_out"] == (3 + 1) + 1)  # t1's u_int + offset, + 1
    assert np.all(signals["t2.y_int"] == (1 + 1) + 1)  # a's i8_in start + 1, + offset


def test_a_float64_output_feeds_a_float32_input_rounded_to_nearest(fmu):
    """a.y[0] = 0.1 * 1 (Float64) into b.x32_in (Float32): set as float32(0.1), as C converts;
    b.x32_out = 3f * that, in float arithmetic."""
    system = chain(fmu, {"gain": 0.1})
    system.connections = [c for c in system.connections if c.end_connector != "x32_in"]
    system.connections.append(Connection("a", "y[0]", "b", "x32_in"))
    signals = simulate(system, step=STEP, stop_time=0.2).signals
    assert np.all(signals["b.x32_out"] == float(np.float32(3.0) * np.float32(0.1 * 1.0)))


def test_a_narrowing_integer_connection_is_refused_by_name(fmu):
    system = chain(fmu)
    system.connections = [c for c in system.connections if c.end_connector != "i8_in"]
    system.connections.append(Connection("a", "i64_out", "b", "i8_in"))
    with pytest.raises(SystemDescriptionError) as info:
        simulate(system, step=STEP)
    assert ("a.i64_out -> b.i8_in" in str(info.value) or "i8_in" in str(info.value))
    assert "Int64 (-9223372036854775808..9223372036854775807) does not fit in Int8 (-128..127)" \
        in str(info.value)
    with pytest.raises(SystemDescriptionError, match=r"a.i8_in = 300 is out of the range "
                                                     r"-128..127 of its type Int8"):
        simulate(chain(fmu, {"i8_in": 300}), step=STEP)


def test_int64_values_travel_exactly_up_to_2_53_and_are_refused_beyond(fmu):
    """a.i64_in = 2^53 - 2: a.i64_out = 2^53 - 1 and b.i64_out = 2^53 exactly (float64 holds
    them); 2^60 is not rounded: the run fails, naming the variable, the value and why."""
    big = 2**53 - 2  # (the checksum outgrows its envelope: off)
    signals = simulate(chain(fmu, {"i64_in": big}), step=STEP, stop_time=0.2,
                       envelope="off").signals
    assert np.all(signals["a.i64_out"] == float(big + 1))
    assert np.all(signals["b.i64_out"] == float(big + 2))
    with pytest.raises(SimulationError) as info:
        simulate(chain(fmu, {"i64_in": 2**60}), step=STEP, stop_time=0.2, envelope="off")
    message = str(info.value)
    assert f"i64_out = {2**60 + 1}" in message and "beyond 2^53" in message
    assert "block 'a'" in message or "a:" in message


def test_a_divergence_outside_the_arm_names_no_arm_step_limit(fmu):
    """b.checksum (nominal 1e11) outgrows its envelope with i64_in = 2^50: the likely cause is
    not the arm's measured step limit (the paper's gains) in a system without the arm."""
    with pytest.raises(SimulationError) as info:
        simulate(chain(fmu, {"i64_in": 2**50}), step=STEP, stop_time=0.2)
    message = str(info.value)
    assert "diverged: b.checksum" in message or "diverged: a.checksum" in message
    assert "paper's gains" not in message and "no step limit is measured" in message


# ------------------------------------------------------------------ refusals
@pytest.mark.parametrize("extra, named", [
    ('<Binary name="blob" valueReference="40" causality="parameter" variability="fixed"/>',
     "variable 'blob' is of type Binary"),
    ('<Clock name="tick" valueReference="41" causality="input" intervalVariability="triggered"/>',
     "variable 'tick' is of type Clock: a Clock needs event mode")])
def test_binary_and_clock_are_refused_by_name(make, extra, named, tmp_path):
    fmu = make(f"refused{len(extra)}", extra="    " + extra)
    with pytest.raises(SystemDescriptionError, match=named):
        simulate(chain(fmu), step=STEP)


def test_scheduled_execution_is_refused_by_name(make):
    fmu = make("scheduled", co_simulation=False)
    with pytest.raises(SystemDescriptionError, match="Scheduled Execution only"):
        simulate(chain(fmu), step=STEP)


def read_signals(path, texts=()) -> dict:
    """signals.csv as {column: [cell, ...]}: the columns ``texts`` (Strings) as text, the
    others as floats."""
    import csv

    with open(path, newline="") as file:
        header, *rows = list(csv.reader(file))
    return {name: [cell if name in texts else float(cell) for cell in column]
            for name, column in zip(header, zip(*rows))}


def test_the_cli_runs_an_fmi3_system_sets_an_array_and_ends_on_request(fmu, tmp_path):
    shutil.copy(fmu, tmp_path / fmu.name)
    system = chain(tmp_path / fmu.name)
    path = write_ssd(system, tmp_path / "chain.ssd")
    out = tmp_path / "out"
    done = subprocess.run([sys.executable, "-m", "orchestration.cli", "run", str(path),
                           "--step", "0.05", "--output-interval", "0.05", "--stop-time", "0.5",
                           "--no-figures", "--out", str(out),  # not --quiet: its notes
                           "--set", "a.u=[4, 5, 6]", "--set", "a.gain=0.5",
                           "--set", "b.stop_at=0.2"],
                          cwd=ROOT, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert "Traceback" not in done.stderr
    assert "b asked to end the simulation: the run ended at t = 0.2 s" in done.stdout
    signals = read_signals(out / "signals.csv", {"a.s_out", "b.s_out"})
    np.testing.assert_allclose(signals["time"], [0.0, 0.05, 0.1, 0.15, 0.2], atol=1e-12)
    for i, u in enumerate((4.0, 5.0, 6.0)):
        np.testing.assert_array_equal(signals[f"a.y[{i}]"], 0.5 * u)
        np.testing.assert_array_equal(signals[f"b.y[{i}]"], 2.0 * (0.5 * u))
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["terminated"]["component"] == "b"
    assert abs(metrics["terminated"]["time"] - 0.2) < 1e-12


def test_the_test_fmu_gets_and_sets_its_state(fmu, tmp_path):
    """The FMU itself (through fmpy): a state saved after 3 steps and restored after 5 more
    brings its step count back to 3."""
    from fmpy import extract
    from fmpy.fmi3 import FMU3Slave

    md = read_description(fmu)
    slave = FMU3Slave(guid=TOKEN, unzipDirectory=extract(fmu, str(tmp_path / "x")),
                      modelIdentifier=IDENTIFIER, instanceName="s")
    slave.instantiate()
    slave.enterInitializationMode()
    slave.exitInitializationMode()
    steps = [md.modelVariables[i].valueReference for i, v in enumerate(md.modelVariables)
             if v.name == "steps"]
    for k in range(3):
        slave.doStep(k * 0.1, 0.1)
    state = slave.getFMUState()
    for k in range(3, 8):
        slave.doStep(k * 0.1, 0.1)
    assert slave.getFloat64(steps) == [8.0]
    slave.setFMUState(state)
    assert slave.getFloat64(steps) == [3.0]
    slave.freeFMUState(state)
    slave.terminate()
    slave.freeInstance()
    slave.freeLibrary()


def test_an_fmi3_enumeration_feeds_an_fmi2_one_only_where_its_items_fit(library, tmp_path):
    """An FMI 3.0 Enumeration is an Int64, an FMI 2.0 one an Int32: Fmi3Types' e_out (items 0,
    1, 2) feeds TypesAll's u_enum (y_enum = u_enum, the value 1 of a's e_in start); with an
    item of value 2^32 the connection is refused by name, where C would wrap the value."""
    import fmi2_types as T

    fmi2 = T.package(T.build_library(tmp_path), tmp_path / "fmi2" / "TypesAll.fmu")

    def mixed(fmi3_fmu):
        return SystemDescription(
            name="enums", start_time=0.0, stop_time=0.2, base_dir=tmp_path,
            components=[Component("a", str(fmi3_fmu), {}),
                        Component("t", str(fmi2), {k: v for k, v in T.STARTS.items()
                                                   if k != "u_enum"})],
            connections=[Connection("a", "e_out", "t", "u_enum")])

    fits = package(tmp_path / "fits", IDENTIFIER, model_description(), library)
    assert np.all(simulate(mixed(fits), step=STEP).signals["t.y_enum"] == 1)
    wide = model_description().replace('<Item name="auto" value="2"/>',
                                       f'<Item name="auto" value="{2**32}"/>')
    with pytest.raises(SystemDescriptionError) as info:
        simulate(mixed(package(tmp_path / "wide", IDENTIFIER, wide, library)), step=STEP)
    assert ("a.e_out -> t.u_enum: the Enumeration values 0..4294967296 (its items' values) do "
            "not fit in the Int32 of an FMI 2.0 Enumeration (-2147483648..2147483647)") \
        in str(info.value)


def test_the_container_refuses_an_fmi3_component_by_name(fmu, tmp_path, capsys):
    """`timoshenko-cosim container` builds an FMI 2.0 container of FMI 2.0 FMUs: a system with
    FMI 3.0 components is refused naming each, before the builder runs (which said only that
    the array port y[0] does not exist)."""
    from orchestration.cli.main import main

    shutil.copy(fmu, tmp_path / fmu.name)
    ssd = write_ssd(chain(tmp_path / fmu.name), tmp_path / "chain.ssd")
    assert main(["container", str(ssd), "--out", str(tmp_path / "chain.fmu")]) == 2
    error = capsys.readouterr().err
    for component in ("a", "b"):
        assert (f"component {component!r} ({fmu.name}) is an FMI 3.0 FMU; this command builds "
                "an FMI 2.0 container of FMI 2.0 co-simulation FMUs only") in error
    assert not (tmp_path / "chain.fmu").exists()

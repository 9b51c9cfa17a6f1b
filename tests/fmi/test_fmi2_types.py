"""Integer, Boolean, String and Enumeration values in the master: recorded (signals.csv columns),
connected (same type), settable, in both executors, with the FMI 2.0 C test FMU of every type
(tests/support/fmi2_types.py, tests/data/fmi2_types/TypesAll.c).

The expected values are the FMU's equations on its start values (TypesAll.c's header):
y_real = gain * u_real, y_int = u_int + offset, y_bool = not u_bool, y_str = prefix + u_str,
y_enum = u_enum, steps = the doSteps done, clock = the time reached.
"""

from __future__ import annotations

import csv
import subprocess
import sys

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

import fmi2_types as T
from orchestration import SystemDescriptionError, simulate
from orchestration.system.ssp import write_ssd

STEPPINGS = T.STEPPINGS
pytestmark = T.needs_gcc
STEP = 0.01


@pytest.fixture(scope="module")
def fmu(tmp_path_factory):
    return T.built_fmu(tmp_path_factory.mktemp("types"))


def expected_chain(n_rows: int, gain=2.0, u_real=1.5, u_int=3, offset=1, u_bool=True,
                   u_str="hello", prefix="> ", u_enum=2) -> dict:
    """The chain a -> b's recorded columns at every row (a's inputs at the given values)."""
    t = np.arange(n_rows) * STEP
    a = {"y_real": gain * u_real, "y_int": u_int + offset, "y_bool": float(not u_bool),
         "y_str": prefix + u_str, "y_enum": u_enum}
    b = {"y_real": 2.0 * a["y_real"], "y_int": a["y_int"] + 1, "y_bool": float(not a["y_bool"]),
         "y_str": "> " + a["y_str"], "y_enum": a["y_enum"]}
    columns = {}
    for name, values in (("a", a), ("b", b)):
        columns.update({f"{name}.{k}": [v] * n_rows for k, v in values.items()})
        columns[f"{name}.steps"] = list(np.arange(n_rows, dtype=float))
        columns[f"{name}.clock"] = list(t)
    return columns


@pytest.mark.parametrize("stepping", STEPPINGS)
def test_every_type_is_recorded_and_connected(fmu, tmp_path, stepping):
    result = simulate(T.chain(fmu, parameters={"a": T.STARTS}), stop_time=0.05, step=STEP,
                      stepping=stepping, out_dir=tmp_path)
    assert result.stepping == stepping
    expected = expected_chain(6)
    assert set(result.signals.dtype.names) == {"time", *expected}
    for column, values in expected.items():
        got = list(result.signals[column])
        if column.endswith(("clock",)):
            np.testing.assert_allclose(got, values, rtol=0, atol=1e-12, err_msg=column)
        else:
            assert got == values, column
    # the file: an Integer or Enumeration as an integer, a Boolean as 0/1, a String quoted
    with open(tmp_path / "signals.csv", newline="") as file:
        rows = list(csv.DictReader(file))
    assert len(rows) == 6
    last = rows[-1]
    assert (last["a.y_int"], last["b.y_int"], last["a.steps"]) == ("4", "5", "5")
    assert (last["a.y_bool"], last["b.y_bool"], last["a.y_enum"]) == ("0", "1", "2")
    assert (last["a.y_str"], last["b.y_str"]) == ("> hello", "> > hello")
    assert '"> > hello"' in (tmp_path / "signals.csv").read_text().splitlines()[1]


def test_set_reaches_every_type_and_both_executors_agree(fmu):
    values = {"u_real": 0.25, "gain": -4.0, "u_int": -7, "offset": 100, "u_bool": False,
              "u_str": 'quote " and, comma', "prefix": "", "u_enum": 3}
    runs = [simulate(T.chain(fmu, parameters={"a": {**T.STARTS, **values}}), stop_time=0.03,
                     step=STEP, stepping=stepping) for stepping in STEPPINGS]
    expected = expected_chain(4, **values)
    for result in runs:
        for column, want in expected.items():
            if not column.endswith("clock"):
                assert list(result.signals[column]) == want, column
    for column in runs[0].signals.dtype.names:
        assert list(runs[0].signals[column]) == list(runs[-1].signals[column]), column


@pytest.mark.skipif(len(STEPPINGS) < 2, reason="the C kernel cannot be built here")
def test_the_kernel_records_the_numbers_of_every_kind(fmu, tmp_path):
    """No String recorded: the compiled loop records the rows itself (kernel_recording), the
    Integer, Boolean and Enumeration values converted as the Python recorder converts them."""
    record = ["*.y_real", "*.y_int", "*.steps", "*.y_bool", "*.y_enum"]
    runs = {stepping: simulate(T.chain(fmu, parameters={"a": T.STARTS}), stop_time=0.05,
                               step=STEP, stepping=stepping, record=record,
                               output_interval=2 * STEP)
            for stepping in STEPPINGS}
    expected = expected_chain(6)
    for result in runs.values():
        assert list(result.signals["time"]) == [0.0, 0.02, 0.04, 0.05]
        for column in result.signals.dtype.names[1:]:
            assert list(result.signals[column]) == [expected[column][k] for k in (0, 2, 4, 5)]
    assert runs["python"].signals.tobytes() == runs["compiled"].signals.tobytes()


def test_a_connection_of_different_types_is_refused(fmu):
    system = T.system(fmu, ("a", "b"), [("a", "y_int", "b", "u_real"),
                                        ("a", "y_enum", "b", "u_int"),
                                        ("a", "y_bool", "b", "u_bool")],
                      parameters={"a": T.STARTS, "b": {"u_str": "", "u_enum": 1}})
    with pytest.raises(SystemDescriptionError) as info:
        simulate(system, stop_time=0.02, step=STEP)
    text = str(info.value)
    assert "a.y_int -> b.u_real: type Integer does not match type Real" in text
    assert "a.y_enum -> b.u_int: type Enumeration does not match type Integer" in text
    assert "u_bool" not in text and "2 problem(s)" in text


def test_cli_sets_every_type_and_records_it(fmu, tmp_path):
    local = tmp_path / fmu.name  # beside the .ssd: a system runs the FMUs of its folder
    local.write_bytes(fmu.read_bytes())
    ssd = write_ssd(T.system(local, ("a",), parameters={"a": T.STARTS}),
                    tmp_path / "types.ssd")
    out = tmp_path / "out"
    done = subprocess.run(
        [sys.executable, "-m", "orchestration.cli", "run", str(ssd), "--stop-time", "0.02",
         "--step", "0.01", "--output-interval", "0.01", "--no-figures", "--quiet",
         "--out", str(out), "--set", "a.u_int=41", "--set", "a.u_bool=false",
         "--set", "a.u_str=abc", "--set", "a.u_enum=1"],
        capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert "Traceback" not in done.stderr
    with open(out / "signals.csv", newline="") as file:
        last = list(csv.DictReader(file))[-1]
    assert (last["a.y_int"], last["a.y_bool"], last["a.y_str"], last["a.y_enum"]) == (
        "42", "1", "> abc", "1")


def test_the_test_fmu_gets_and_sets_its_state(fmu, tmp_path):
    """TypesAll's FMU state (canGetAndSetFMUstate): a state got after 2 steps and set after 5
    takes it back to 2 steps."""
    md = read_model_description(str(fmu))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    slave = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(fmu), str(tmp_path / "x")),
                      modelIdentifier=T.IDENTIFIER, instanceName="s")
    slave.instantiate()
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.exitInitializationMode()
    for k in range(2):
        slave.doStep(k * STEP, STEP)
    state = slave.getFMUState()
    serialized = slave.serializeFMUState(state)
    for k in range(2, 5):
        slave.doStep(k * STEP, STEP)
    assert slave.getInteger([vr["steps"]]) == [5]
    slave.setFMUState(state)
    assert slave.getInteger([vr["steps"]]) == [2]
    assert slave.getReal([vr["clock"]]) == [2 * STEP]
    slave.setFMUState(slave.deserializeFMUState(serialized))
    assert slave.getInteger([vr["steps"]]) == [2]
    slave.freeFMUState(state)
    slave.terminate()
    slave.freeInstance()


def test_the_generic_figure_draws_the_numbers_and_leaves_the_text(fmu, tmp_path):
    """A lone FMU of every type run with its figures: outputs.png has a curve for each numeric
    output (Real, Integer, Enumeration, Boolean) and none for the String, both from the run and
    redrawn from its folder (where the String column is read back as text)."""
    from orchestration.cli.main import main
    from orchestration.figures.outputs import outputs_figure
    from orchestration.figures.recorded import read_run

    out = tmp_path / "out"
    assert main(["run", str(fmu), "--stop-time", "0.05", "--step", "0.01", "--quiet",
                 "--out", str(out)]) == 0
    assert (out / "outputs.png").is_file()
    numeric = {"y_real", "clock", "y_int", "steps", "y_enum", "y_bool"}
    figure = outputs_figure(read_run(out).signals)
    (panel,) = figure.axes
    drawn = {text.get_text().split(" [")[0] for text in panel.get_legend().get_texts()}
    assert drawn == numeric
    (out / "outputs.png").unlink()
    assert main(["figures", str(out)]) == 0
    assert (out / "outputs.png").is_file()

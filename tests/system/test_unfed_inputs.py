"""Inputs that no connection feeds and the system gives no value run at their declared start
value (FMI 2.0 requires one of every input): the run says once which (stdout, metrics.json,
``result.unfed_inputs``); an input without a start value is refused before anything runs.
With the FMI 2.0 C test FMU of every type (tests/support/fmi2_types.py)."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

import fmi2_types as T
from orchestration import SystemDescriptionError, simulate
from orchestration.api import simulate_system
from orchestration.system.ssp import write_ssd

pytestmark = T.needs_gcc
#: the inputs of TypesAll and their start values, in model order (TypesAll.c defaults)
STARTS = [(name, start) for name, _, causality, start in T.VARIABLES if causality == "input"]


@pytest.fixture(scope="module")
def library(tmp_path_factory):
    return T.build_library(tmp_path_factory.mktemp("types"))


@pytest.fixture(scope="module")
def fmu(library, tmp_path_factory):
    return T.package(library, tmp_path_factory.mktemp("fmu") / "TypesAll.fmu")


def test_a_lone_fmu_runs_on_its_start_values(fmu, tmp_path):
    report = simulate_system(T.system(fmu, ("a",)), stop_time=0.02, step=0.01,
                             output_interval=0.01, profile_interval=0.01, figures=False,
                             out_dir=tmp_path)
    result = report.result
    assert result.completed
    assert result.unfed_inputs == [f"a.{name} = {start!r}" for name, start in STARTS]
    last = result.signals[-1]
    assert last["a.y_real"] == 2.0 * 1.5 and last["a.y_int"] == 3 + 1
    assert last["a.y_bool"] == 0.0 and last["a.y_str"] == "> hello" and last["a.y_enum"] == 2
    written = json.loads((tmp_path / "metrics.json").read_text())
    assert written["unfed_inputs"] == result.unfed_inputs


def test_only_the_inputs_nothing_feeds_are_listed(fmu):
    system = T.chain(fmu, parameters={"b": {"u_real": 0.5}})
    system.connections = [c for c in system.connections if c.end_connector != "u_real"]
    result = simulate(system, stop_time=0.01, step=0.01)
    # a: nothing feeds it; b: only u_real is not connected, and the system binds it
    assert result.unfed_inputs == [f"a.{name} = {start!r}" for name, start in STARTS]
    assert result.signals["b.y_real"][-1] == 2.0 * 0.5


def test_an_input_without_a_start_value_is_refused(library, tmp_path):
    fmu = T.package(library, tmp_path / "no_start" / "TypesAll.fmu", no_start=("u_int",))
    with pytest.raises(SystemDescriptionError) as info:
        simulate(T.system(fmu, ("a",)), stop_time=0.02, step=0.01)
    text = str(info.value)
    assert "input a.u_int is not connected" in text and "no start value" in text
    assert "--set a.u_int=VALUE" in text and "1 problem(s)" in text
    # a value from the system feeds it as well as a start value would
    result = simulate(T.system(fmu, ("a",), parameters={"a": {"u_int": 9}}), stop_time=0.01,
                      step=0.01)
    assert result.signals["a.y_int"][-1] == 10
    assert "a.u_int" not in " ".join(result.unfed_inputs)


def test_cli_says_it_once_on_stdout(fmu, tmp_path):
    local = tmp_path / fmu.name
    local.write_bytes(fmu.read_bytes())
    ssd = write_ssd(T.system(local, ("a",)), tmp_path / "lone.ssd")
    done = subprocess.run(
        [sys.executable, "-m", "orchestration.cli", "run", str(ssd), "--stop-time", "0.02",
         "--step", "0.01", "--output-interval", "0.01", "--no-figures",
         "--out", str(tmp_path / "out")], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    lines = [line for line in done.stdout.splitlines() if "start value" in line]
    assert len(lines) == 1
    for name, start in STARTS:
        assert f"a.{name} = {start!r}" in lines[0]

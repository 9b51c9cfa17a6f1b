"""A termination request (fmi2DoStep returns fmi2Discard and fmi2GetBooleanStatus(fmi2Terminated)
is true) ends the run normally at that time: the rows up to there, the metrics of what ran,
``result.terminated`` and metrics.json naming the block and the time, exit 0. A discard without
the request stays a failure. With the FMI 2.0 C test FMU of every type (tests/support/fmi2_types.py),
whose doStep from t >= stop_at asks to end (and from t >= discard_at just discards)."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

import fmi2_types as T
from orchestration import simulate
from orchestration.api import simulate_system
from orchestration.master.simulation import SimulationError
from orchestration.system.ssp import write_ssd

STEPPINGS = T.STEPPINGS
pytestmark = T.needs_gcc
STEP = 0.01


@pytest.fixture(scope="module")
def fmu(tmp_path_factory):
    return T.built_fmu(tmp_path_factory.mktemp("types"))


def real_pair(fmu, **a):
    """a.y_real -> b.u_real, every other input bound (only Real values exchanged)."""
    return T.system(fmu, ("a", "b"), [("a", "y_real", "b", "u_real")],
                    parameters={"a": {**T.STARTS, **a},
                                "b": {k: v for k, v in T.STARTS.items() if k != "u_real"}})


# every stepping, the Python recorder and the compiled loop recording in the kernel
@pytest.mark.parametrize("stepping, record", [(s, None) for s in STEPPINGS]
                         + [(s, ["*.y_real", "*.clock"]) for s in STEPPINGS[1:]])
def test_a_termination_request_ends_the_run_normally_at_its_time(fmu, stepping, record):
    # b steps after a (component order), so a's request comes before b's step from 0.05
    result = simulate(real_pair(fmu, stop_at=0.05), stop_time=0.1, step=STEP,
                      stepping=stepping, record=record)
    assert result.completed and result.stepping == stepping
    assert result.terminated == {"component": "a", "time": 0.05}
    assert list(result.signals["time"]) == [k * STEP for k in range(6)]
    assert max(abs(result.signals["a.clock"] - result.signals["time"])) < 1e-12
    assert result.steps == 5
    assert result.metrics["simulated_time_s"] == 0.05


def test_metrics_json_and_the_cli_say_who_ended_it_and_when(fmu, tmp_path):
    local = tmp_path / fmu.name
    local.write_bytes(fmu.read_bytes())
    ssd = write_ssd(T.system(local, ("a",), parameters={"a": {**T.STARTS, "stop_at": 0.03}}),
                    tmp_path / "ends.ssd")
    out = tmp_path / "out"
    done = subprocess.run(
        [sys.executable, "-m", "orchestration.cli", "run", str(ssd), "--stop-time", "0.1",
         "--step", "0.01", "--output-interval", "0.01", "--no-figures",
         "--out", str(out)], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert "a asked to end the simulation" in done.stdout and "t = 0.03 s" in done.stdout
    written = json.loads((out / "metrics.json").read_text())
    assert written["terminated"] == {"component": "a", "time": 0.03}
    assert "failed" not in written or written["failed"] is None
    assert (out / "signals.csv").read_text().splitlines()[-1].startswith("0.03,")


@pytest.mark.parametrize("stepping", STEPPINGS)
def test_a_discard_without_the_request_stays_a_failure(fmu, stepping):
    with pytest.raises(SimulationError) as info:
        simulate_system(real_pair(fmu, discard_at=0.05), stop_time=0.1,
                        step=STEP, output_interval=STEP, profile_interval=STEP,
                        stepping=stepping, figures=False)
    error = info.value
    assert error.block == "a" and error.time == 0.05
    assert "fmi2DoStep" in str(error)
    assert error.result.terminated is None
    assert list(error.result.signals["time"]) == [k * STEP for k in range(6)]


@pytest.mark.parametrize("stepping", STEPPINGS)
def test_a_terminated_run_keeps_its_call_times(fmu, stepping):
    """time_calls: the calls of the steps that ran are timed up to the request, as for a run
    that reaches its stop time (each block's doStep, the master's recording)."""
    result = simulate(real_pair(fmu, stop_at=0.05), stop_time=0.1, step=STEP,
                      stepping=stepping, time_calls=True)
    assert result.terminated == {"component": "a", "time": 0.05}
    timed = {(component, call.split("[")[0]) for component, call, _ in result.call_times}
    assert {("a", "fmi2DoStep"), ("b", "fmi2DoStep"), ("master", "recording")} <= timed
    assert all(seconds >= 0 for _, _, seconds in result.call_times)

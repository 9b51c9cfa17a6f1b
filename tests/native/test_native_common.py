"""The generic C layer (native/common) on its own, through a probe block that uses what the
real blocks use between them (tests/native_host/probe_block.c: Integer, Real and Boolean
parameters, a state whose size is a parameter, two output groups, a discarded and a failed
step), driven by the C host. Expected values from the probe's formula, written out here; the
serialized states are read and written by the Python format (fmus/_fmi/state_format.py), a
second implementation."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import pytest

from fmus._fmi.state_format import decode, encode
from fmus.native import NATIVE, fmi_headers
from native_host import SANITIZE, SANITIZER_ENV, Plan, build_host, run_host

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="the probe needs gcc")
PROBE = Path(__file__).resolve().parents[1] / "support" / "native_host" / "probe_block.c"
GUID = "{5e0b1a5e-0000-4000-8000-000000000001}"
N, GAIN, NEGATE, X, Y, STEPS = range(6)     # the probe's value references


def _probe_library(folder: Path, sanitize: bool) -> Path:
    library = folder / ("probe-sanitized.so" if sanitize else "probe.so")
    common = NATIVE / "common"
    subprocess.run(["gcc", "-std=c99", "-Wall", "-Wextra", "-Werror", "-ffp-contract=off",
                    *(SANITIZE if sanitize else ["-O2"]), "-shared", "-fPIC", "-fvisibility=hidden",
                    f"-I{fmi_headers()}", f"-I{common}", "-o", str(library),
                    str(common / "fmi2_block.c"), str(common / "state_format.c"), str(PROBE), "-lm"],
                   check=True, capture_output=True, text=True)
    return library


def probe_y(x, gain, negate, history):
    """y = (negate ? -1 : 1) * gain * x + sum of the history."""
    return (-1.0 if negate else 1.0) * gain * x + sum(history)


def _first_plan(library: Path, state: Path) -> Plan:
    plan = Plan()
    plan.add("load", "P", library, GUID, "P")
    plan.add("setup", "P", 0.0).add("enter", "P")
    plan.add("set_integer", "P", N, 4).add("set_boolean", "P", NEGATE, 1).add("set_real", "P", GAIN, 1.5)
    plan.add("exit", "P")
    plan.add("get_integer", "P", N).add("get_boolean", "P", NEGATE)
    plan.add("set_real", "P", X, 1.0).add("get_real", "P", Y, STEPS)      # 1: nothing pushed yet
    plan.add("step", "P", 0.0, 0.1).add("get_real", "P", Y, STEPS)         # 2: [1]
    plan.add("set_real", "P", X, 2.0).add("get_real", "P", Y, STEPS)      # 3: feedthrough
    for k in range(1, 5):
        plan.add("step", "P", 0.1 * k, 0.1)
    plan.add("get_real", "P", Y, STEPS)                                    # 4: ring [2, 2, 2, 2]
    plan.add("save", "P").add("write", "P", state)
    plan.add("load", "Q", library, GUID, "Q").add("setup", "Q", 0.0).add("enter", "Q").add("exit", "Q")
    plan.add("restore", "Q", "P").add("get_real", "Q", Y, STEPS).add("get_integer", "Q", N)  # 5
    plan.add("set_real", "P", X, 200.0).add("step", "P", 0.5, 0.1, expect="discard")
    plan.add("get_real", "P", Y, STEPS)                                    # 6: still readable
    plan.add("step", "P", 0.5, 0.1, expect="error").add("terminate", "P")  # step failed
    plan.add("set_real", "Q", X, -200.0).add("step", "Q", 0.5, 0.1, expect="error")
    plan.add("terminate", "Q", expect="error").add("reset", "Q")           # error: reset only
    plan.add("load", "R", library, GUID, "R").add("setup", "R", 0.0).add("enter", "R")
    plan.add("set_integer", "R", N, 0).add("exit", "R", expect="error")
    return plan


def _run_first(host: Path, library: Path, tmp_path: Path, env=None):
    state = tmp_path / "p.state"
    run = run_host(host, _first_plan(library, state).write(tmp_path / "plan"), env=env)
    assert run.returncode == 0, run.stdout + run.stderr[-3000:]
    return run, state


def test_parameters_outputs_groups_and_state_of_variable_size(tmp_path):
    host, library = build_host(tmp_path), _probe_library(tmp_path, sanitize=False)
    run, state = _run_first(host, library, tmp_path)
    reals = run.rows("get_real")
    assert run.rows("get_integer") == [[4.0], [4.0]] and run.rows("get_boolean") == [[1.0]]
    assert reals[0] == [probe_y(1.0, 1.5, True, []), 0.0]
    assert reals[1] == [probe_y(1.0, 1.5, True, [1.0]), 1.0]
    assert reals[2] == [probe_y(2.0, 1.5, True, [1.0]), 1.0]
    assert reals[3] == [probe_y(2.0, 1.5, True, [2.0] * 4), 5.0]
    assert reals[4] == reals[3]             # Q took P's state: n = 4 where Q was created with 3
    assert reals[5] == reals[3]             # the discarded step changed nothing
    errors = [line for line in run.stderr.splitlines() if " error: " in line or " discard: " in line]
    assert any("P discard: P: fmi2DoStep: x = 200" in line for line in errors), errors
    assert any("fmi2DoStep is not allowed in state step failed" in line for line in errors), errors
    assert any("fmi2Terminate is not allowed in state error" in line for line in errors), errors
    assert any("n = 0 is out of range: must be in [1, 1000]" in line for line in errors), errors
    # the state P wrote, read by the Python format
    decoded = decode(state.read_bytes())
    assert (decoded.model_identifier, decoded.guid) == ("ProbeBlock", GUID)
    assert decoded.fields == {
        "parameters/n": 4, "parameters/gain": 1.5, "parameters/negate": True, "inputs": [2.0],
        "core/history": [2.0] * 4, "core/steps": [5.0], "time": 0.5, "phase": 2, "failed": False}


def _crafted(fields: dict, **changes) -> bytes:
    return encode("ProbeBlock", GUID, {**fields, **changes})


def test_states_written_by_the_python_format_are_read_or_refused(tmp_path):
    """States encoded by state_format.py: a consistent one of another size is taken (y from
    it), inconsistent ones are refused with the reason and change nothing."""
    host, library = build_host(tmp_path), _probe_library(tmp_path, sanitize=False)
    _, state = _run_first(host, library, tmp_path)
    fields = decode(state.read_bytes()).fields
    cases = {
        "good": (_crafted(fields, **{"parameters/n": 2, "core/history": [7.0, 8.0],
                                     "core/steps": [3.0]}), "ok", None),
        "count": (_crafted(fields, **{"parameters/n": 2}), "error", "core/history"),
        "range": (_crafted(fields, **{"parameters/n": 5000, "core/history": [0.0] * 5000}),
                  "error", "n = 5000 is out of range"),
        "check_state": (_crafted(fields, **{"core/steps": [0.5]}), "error", "core/steps = 0.5"),
        "field": (_crafted({**fields, "extra": 1.0}), "error", "fields"),
        "model": (encode("Other", GUID, fields), "error", "of model Other"),
    }
    plan = Plan().add("load", "S", library, GUID, "S").add("setup", "S", 0.0)
    plan.add("enter", "S").add("exit", "S")
    for name, (data, expect, _) in cases.items():
        (tmp_path / name).write_bytes(data)
        plan.add("read", "S", tmp_path / name).add("restore", "S", expect=expect)
        plan.add("get_real", "S", Y, STEPS).add("get_integer", "S", N)
    run = run_host(host, plan.write(tmp_path / "crafted-plan"))
    assert run.returncode == 0, run.stdout + run.stderr[-3000:]
    good = probe_y(2.0, 1.5, True, [7.0, 8.0])
    assert run.rows("get_real") == [[good, 3.0]] * len(cases)       # refusals changed nothing
    assert run.rows("get_integer") == [[2.0]] * len(cases)
    for name, (_, expect, reason) in cases.items():
        if reason:
            assert any("fmi2DeSerializeFMUstate" in line and reason in line
                       for line in run.stderr.splitlines()), (name, run.stderr)


def test_a_real_get_or_set_off_the_fast_path_is_refused_or_recomputed(tmp_path):
    """fmi2GetReal / fmi2SetReal beside their per-value-reference fast paths: a value reference
    that is no Real, out of range, an output or a fixed parameter is refused naming it (and the
    values before it in the call are taken, one by one, as the standard's element-wise set);
    an input set again to its own value gives the same outputs, a new value the feedthrough
    output (y) recomputed and the state-only one (steps) as it was."""
    host, library = build_host(tmp_path), _probe_library(tmp_path, sanitize=False)
    plan = Plan().add("load", "P", library, GUID, "P").add("setup", "P", 0.0).add("enter", "P")
    plan.add("set_real", "P", N, 2.0, expect="error")                  # an Integer
    plan.add("exit", "P").add("set_real", "P", X, 1.0).add("step", "P", 0.0, 0.1)
    plan.add("get_real", "P", N, expect="error").add("get_real", "P", 99, expect="error")
    plan.add("set_real", "P", X, 3.0, Y, 1.0, expect="error")          # x taken, then y refused
    plan.add("set_real", "P", GAIN, 1.0, expect="error")               # fixed after exit
    plan.add("get_real", "P", X, Y, STEPS)                             # 1: x = 3 taken
    plan.add("set_real", "P", X, 3.0).add("get_real", "P", Y, STEPS)   # 2: the same value
    plan.add("set_real", "P", X, -4.0).add("get_real", "P", Y, STEPS)  # 3: recomputed
    run = run_host(host, plan.write(tmp_path / "plan"))
    assert run.returncode == 0, run.stdout + run.stderr[-3000:]
    reals = run.rows("get_real")
    assert reals[0] == [3.0, probe_y(3.0, 2.0, False, [1.0]), 1.0]
    assert reals[1] == reals[0][1:]
    assert reals[2] == [probe_y(-4.0, 2.0, False, [1.0]), 1.0]
    errors = "\n".join(line for line in run.stderr.splitlines() if " error: " in line)
    for refusal in ("fmi2SetReal: 0 is not the value reference of a Real variable",
                    "fmi2GetReal: 0 is not the value reference of a Real variable",
                    "fmi2GetReal: 99 is not the value reference of a Real variable",
                    "fmi2SetReal: y is an output and cannot be set",
                    "fmi2SetReal: gain is a fixed parameter"):
        assert refusal in errors, (refusal, errors)


@pytest.mark.slow
def test_the_probe_under_sanitizers_reports_nothing(tmp_path):
    host, library = build_host(tmp_path, sanitize=True), _probe_library(tmp_path, sanitize=True)
    run, _ = _run_first(host, library, tmp_path, env={"PATH": "/usr/bin:/bin", **SANITIZER_ENV})
    assert run.sanitizer_reports() == [] and len(run.rows("get_real")) == 6

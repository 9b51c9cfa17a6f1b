"""Every native FMU in a C host with no Python and no XML (tests/native_host/host.c): it runs
under `env -i` with the same results as through fmpy, refuses the bad inputs (NaN input,
out-of-range parameter, wrong call order, damaged or forged serialized state, a wrong GUID)
with the FMI status the plan expects, keeps two instances apart, and compiled with
-fsanitize=address,undefined it runs all of that without a report. Parametrized over
fmus/native.py's registry."""

from __future__ import annotations

import math
import shutil
import subprocess

import pytest

from fmi_harness import FMUInstance
from fmus.native import NATIVE_BLOCKS
from native_fmus import NATIVE
from native_host import (SANITIZER_ENV, Block, Plan, build_host, paper_plan, run_host,
                         sanitized_library, shipped_library)

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="the host needs gcc")
H = 1e-3
STEPS = 100
ROLLBACK_STEPS = 3


@pytest.fixture(scope="module")
def hosts(tmp_path_factory) -> dict:
    folder = tmp_path_factory.mktemp("native_host")
    return {"plain": build_host(folder), "sanitized": build_host(folder, sanitize=True)}


def _inputs(block: Block, k: int) -> dict:
    """Step k's inputs: each Real input's start plus a slow sinusoid of its own."""
    return {v.name: float(v.start or 0.0) + 0.5 * math.sin(0.02 * (j + 1) * k)
            for j, v in enumerate(block.named("input"))}


def _standalone_plan(block: Block) -> Plan:
    """Initialize, STEPS steps with inputs (outputs read after each), then a rollback: save,
    ROLLBACK_STEPS steps, restore, the same steps again."""
    plan, outputs = Plan(), block.vrs(block.named("output"))
    block.load(plan, "A")
    for call in ("setup A 0", "enter A", "exit A"):
        plan.add(*call.split())
    for k in range(STEPS + ROLLBACK_STEPS):
        if k == STEPS:
            plan.add("save", "A")
        block.set(plan, "A", _inputs(block, k))
        plan.add("step", "A", k * H, H)
        plan.add("get_real", "A", *outputs)
    plan.add("restore", "A")
    for k in range(STEPS, STEPS + ROLLBACK_STEPS):
        block.set(plan, "A", _inputs(block, k))
        plan.add("step", "A", k * H, H)
        plan.add("get_real", "A", *outputs)
    plan.add("free", "A")
    return plan


def _through_fmpy(block: Block) -> list[list[float]]:
    """The standalone plan's steps through fmpy in this process: the expected rows."""
    names = [v.name for v in block.named("output")]
    rows = []
    with FMUInstance(block.fmu) as instance:
        instance.initialize(0.0)
        for k in range(STEPS + ROLLBACK_STEPS):
            instance.set(_inputs(block, k))
            instance.do_step(k * H, H)
            rows.append(instance.get(names))
    return rows + rows[STEPS:]


@pytest.mark.parametrize("identifier", NATIVE)
def test_runs_with_no_python_and_no_environment(native_dir, hosts, identifier, tmp_path):
    block = Block(native_dir / f"{identifier}.fmu", shipped_library(native_dir / f"{identifier}.fmu", tmp_path))
    run = run_host(hosts["plain"], _standalone_plan(block).write(tmp_path / "plan"), clean_env=True)
    assert run.returncode == 0, run.stdout + run.stderr
    assert run.rows("get_real") == _through_fmpy(block)
    linked = subprocess.run(["ldd", str(hosts["plain"])], capture_output=True, text=True).stdout
    assert "libpython" not in linked


def _range_case(block: Block):
    """A Real/Integer parameter with a declared bound and a value beyond it, or None."""
    for v in block.named("parameter", ("Real", "Integer")):
        convert = int if v.type == "Integer" else float
        if v.min is not None:
            return v, convert(v.min) - 1
        if v.max is not None:
            return v, convert(v.max) + 1
    return None


def _bad_input_plan(block: Block, state_size: int) -> tuple[Plan, list[str]]:
    """The bad-input cases with the status each must get; and the names the log must give."""
    plan, said = Plan(), []
    output = block.named("output")[0].valueReference
    parameter = block.named("parameter")[0]
    block.load(plan, "A", expect="null", guid="{00000000-0000-0000-0000-000000000000}")
    block.load(plan, "A")
    plan.add("get_real", "A", output, expect="error")       # wrong call order: not initialized
    plan.add("step", "A", 0.0, H, expect="error")
    plan.add("exit", "A", expect="error")
    plan.add("setup", "A", 0.0).add("enter", "A").add("setup", "A", 0.0, expect="error")
    case = _range_case(block)
    if case is not None:                                    # out-of-range parameter
        block.set(plan, "A", {case[0].name: case[1]})
        plan.add("exit", "A", expect="error")
        plan.add("step", "A", 0.0, H, expect="error")       # the error state
        said.append(case[0].name)
        plan.add("reset", "A").add("setup", "A", 0.0).add("enter", "A")
    plan.add("exit", "A")
    block.set(plan, "A", {parameter.name: parameter.start}, expect="error")   # fixed now
    plan.add("set_real", "A", output, 1.0, expect="error")  # an output
    plan.add("get_real", "A", 10 ** 6, expect="error")      # no such variable
    plan.add("set_integer", "A", parameter.valueReference, 1, expect="error")  # wrong type
    plan.add("step", "A", 0.0, 0.0, expect="error")         # no step size
    plan.add("step", "A", 0.0, H)
    block.load(plan, "B")                                   # two instances at once
    plan.add("setup", "B", 0.0).add("enter", "B").add("exit", "B")
    plan.add("save", "A").add("restore", "B", "A").add("step", "B", H, H).add("step", "A", H, H)
    for damage in (["damage", "A", 20, 0x40], ["damage", "A", -1, 1], ["damage", "A", 0, 0x10],
                   ["truncate", "A", state_size // 2], ["truncate", "A", 3]):
        plan.add("save", "A").add(*damage).add("restore", "A", expect="error")
    for offset in range(16, state_size - 4, max(1, (state_size - 20) // 40)):   # forged: resealed
        plan.add("save", "A").add("damage", "A", offset, 0xA5).add("reseal", "A")
        plan.add("restore", "A", expect="any")
    plan.add("reset", "A").add("setup", "A", 0.0).add("enter", "A").add("exit", "A")
    for v in block.named("input")[:1]:                      # a NaN input
        plan.add("set_real", "A", v.valueReference, math.nan, expect="error")
        plan.add("step", "A", 0.0, H, expect="error")
        said.append(v.name)
    plan.add("free", "A").add("free", "B")
    return plan, said


def _state_size(block: Block) -> int:
    with FMUInstance(block.fmu) as instance:
        instance.initialize(0.0)
        instance.do_step(0.0, H)
        return len(instance.serialize(instance.get_state()))


def _check_bad_inputs(host, block: Block, tmp_path, env=None) -> None:
    plan, said = _bad_input_plan(block, _state_size(block))
    run = run_host(host, plan.write(tmp_path / "bad-plan"), env=env)
    assert run.returncode == 0, run.stdout + run.stderr[-3000:]
    errors = [line for line in run.stderr.splitlines() if line.startswith("log A error: ")]
    for name in said:
        assert any(name in line for line in errors), (name, errors)
    assert any("is not allowed in state instantiated" in line for line in errors)
    assert any("GUID" in line for line in run.stderr.splitlines())
    return run


@pytest.mark.parametrize("identifier", NATIVE)
def test_bad_inputs_are_refused_in_a_c_host(native_dir, hosts, identifier, tmp_path):
    fmu = native_dir / f"{identifier}.fmu"
    _check_bad_inputs(hosts["plain"], Block(fmu, shipped_library(fmu, tmp_path)), tmp_path)


@pytest.mark.slow
@pytest.mark.parametrize("identifier", NATIVE)
def test_sanitizers_report_nothing(native_dir, hosts, identifier, tmp_path):
    """The sources and the host compiled with -fsanitize=address,undefined: the bad inputs and
    a run with a rollback, without a report (and the run gives the unsanitized results)."""
    fmu = native_dir / f"{identifier}.fmu"
    block = Block(fmu, sanitized_library(fmu, tmp_path))
    env = {"PATH": "/usr/bin:/bin", **SANITIZER_ENV}
    run = _check_bad_inputs(hosts["sanitized"], block, tmp_path, env=env)
    assert run.sanitizer_reports() == []
    run = run_host(hosts["sanitized"], _standalone_plan(block).write(tmp_path / "plan"), env=env)
    assert run.returncode == 0 and run.sanitizer_reports() == [], run.stderr[-3000:]
    assert run.rows("get_real") == _through_fmpy(Block(fmu, block.library))


def _native_twin(python_identifier: str):
    return next((block for block in NATIVE_BLOCKS.values()
                 if block.python_identifier == python_identifier), None)


def _paper_plan(blocks: dict, steps: int) -> Plan:
    """The paper's closed loop (native_host.paper_plan) as a host plan; the plant's outputs recorded."""
    plan = paper_plan(blocks)
    plan.add("record", "plant", *blocks["plant"].vrs(blocks["plant"].named("output")))
    return plan.add("loop", 0.0, H, steps)


@pytest.mark.slow
def test_paper_closed_loop_in_the_sanitized_host(native_dir, hosts, tmp_path):
    """plant -> controller -> actuator, all native, 1 s at 1 ms in the sanitized host: no
    report, and the same trajectory as the plain host with the shipped binaries."""
    from orchestration.system.builtin import SYSTEMS

    twins = {component: _native_twin(identifier)
             for component, identifier in SYSTEMS["paper"].components.items()}
    if None in twins.values():
        pytest.skip("the paper loop needs a native block for each of "
                    f"{', '.join(SYSTEMS['paper'].components.values())} in fmus/native.py")
    runs = {}
    for kind, library in (("sanitized", sanitized_library), ("plain", shipped_library)):
        blocks = {}
        for component, twin in twins.items():
            fmu = native_dir / f"{twin.model_identifier}.fmu"
            (tmp_path / kind / component).mkdir(parents=True)
            blocks[component] = Block(fmu, library(fmu, tmp_path / kind / component))
        env = {"PATH": "/usr/bin:/bin", **SANITIZER_ENV}
        runs[kind] = run_host(hosts[kind], _paper_plan(blocks, 1000).write(tmp_path / f"{kind}-plan"),
                              env=env)
        assert runs[kind].returncode == 0, runs[kind].stdout[-2000:] + runs[kind].stderr[-3000:]
    assert runs["sanitized"].sanitizer_reports() == []
    records = runs["plain"].rows("record")
    assert len(records) == 1000 and all(math.isfinite(x) for row in records for x in row)
    assert runs["sanitized"].rows("record") == records

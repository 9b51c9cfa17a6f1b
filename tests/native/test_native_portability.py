"""Every native FMU (fmus/native.py's registry) runs with no environment variables at all in
three FMI hosts this project did not write: fmpy, libcosim (libcosimpy) and the ecos binary
(only the folder of its own libtbb given). Each run is a fresh process under an empty
environment and gives what the FMU gives through fmpy in this process (exactly; the ecos CSV
to its 6 decimals). Inputs: constant, each its start value plus 0.3*(j + 1), set before the
first step; the step 2^-7 s (exact in libcosim's nanosecond clock and in ecos's t += h)."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description

from fmi_harness import FMUInstance
from native_fmus import NATIVE
from orchestration.export import masters as interop

pytestmark = pytest.mark.interop
STEP = 2.0 ** -7
STEPS = 256              # 2 s: past the actuator's failure at 1 s


def _interface(fmu: Path) -> tuple[dict[str, tuple[int, float]], list[tuple[str, int]]]:
    """(Real input name -> (value reference, constant value), [(output name, value reference)])."""
    md = read_model_description(str(fmu))
    inputs = {v.name: (v.valueReference, float(v.start or 0.0) + 0.3 * (j + 1))
              for j, v in enumerate(x for x in md.modelVariables if x.causality == "input")}
    outputs = [(v.name, v.valueReference) for v in md.modelVariables if v.causality == "output"]
    return inputs, outputs


def _reference(fmu: Path) -> dict[str, list[float]]:
    """The outputs after each step, through fmpy in this process."""
    inputs, outputs = _interface(fmu)
    names = [name for name, _ in outputs]
    rows = []
    with FMUInstance(fmu) as instance:
        instance.initialize(0.0)
        instance.set({name: value for name, (_, value) in inputs.items()})
        for k in range(STEPS):
            instance.do_step(k * STEP, STEP)
            rows.append(instance.get(names))
    return {name: [row[i] for row in rows] for i, name in enumerate(names)}


_FMPY = """
import json, sys
import numpy as np
from fmpy import simulate_fmu
fmu, inputs, outputs, step, steps = json.loads(sys.argv[1])
signals = np.array([(0.0, *inputs.values()), (step * steps, *inputs.values())],
                   dtype=[("time", float)] + [(name, float) for name in inputs])
result = simulate_fmu(fmu, stop_time=step * steps, step_size=step, output_interval=step,
                      input=signals, output=outputs)
print(json.dumps({name: result[name][1:].tolist() for name in outputs}))
"""

_LIBCOSIM = """
import json, sys
from libcosimpy.CosimExecution import CosimExecution
from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
from libcosimpy.CosimObserver import CosimObserver
from libcosimpy.CosimSlave import CosimLocalSlave
fmu, inputs, outputs, step, steps = json.loads(sys.argv[1])
log_output_level(CosimLogLevel.ERROR)
execution = CosimExecution.from_step_size(step_size=round(step * 1e9))
slave = execution.add_local_slave(CosimLocalSlave(fmu_path=fmu, instance_name="instance"))
for reference, value in inputs.values():
    assert execution.real_initial_value(slave, reference, value)
observer = CosimObserver.create_last_value()
execution.add_observer(observer)
columns = {name: [] for name, _ in outputs}
for _ in range(steps):
    assert execution.step()
    for (name, _), value in zip(outputs, observer.last_real_values(slave, [r for _, r in outputs])):
        columns[name].append(value)
print(json.dumps(columns))
"""


def _in_empty_environment(script: str, argument) -> dict[str, list[float]]:
    """``python -c script json(argument)`` with no environment variables at all."""
    done = subprocess.run([sys.executable, "-c", textwrap.dedent(script), json.dumps(argument)],
                          env={}, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stdout[-2000:] + done.stderr[-3000:]
    return json.loads(done.stdout.splitlines()[-1])


def _assert_equal(result: dict, expected: dict, atol: float = 0.0) -> None:
    assert set(result) == set(expected)
    for name in expected:
        np.testing.assert_allclose(result[name], expected[name], rtol=0, atol=atol, err_msg=name)


@pytest.mark.parametrize("identifier", NATIVE)
def test_in_fmpy_with_no_environment(native_dir, identifier):
    fmu = native_dir / f"{identifier}.fmu"
    inputs, outputs = _interface(fmu)
    result = _in_empty_environment(_FMPY, [str(fmu), {n: v for n, (_, v) in inputs.items()},
                                           [n for n, _ in outputs], STEP, STEPS])
    _assert_equal(result, _reference(fmu))


@pytest.mark.parametrize("identifier", NATIVE)
def test_in_libcosim_with_no_environment(native_dir, identifier):
    pytest.importorskip("libcosimpy")
    fmu = native_dir / f"{identifier}.fmu"
    inputs, outputs = _interface(fmu)
    result = _in_empty_environment(_LIBCOSIM, [str(fmu), {n: [r, v] for n, (r, v) in inputs.items()},
                                               outputs, STEP, STEPS])
    _assert_equal(result, _reference(fmu))


@pytest.mark.parametrize("identifier", NATIVE)
def test_in_the_ecos_binary_with_only_its_libtbb(native_dir, identifier, tmp_path, ecospy):
    """`env -i LD_LIBRARY_PATH=<libtbb's folder> ecos simulate X.fmu`: no libpython mapped."""
    if interop.tbb_library() is None:
        pytest.skip("the ecos binary needs libtbb.so.12 (the interop extra's tbb wheel)")
    fmu = native_dir / f"{identifier}.fmu"
    inputs, outputs = _interface(fmu)
    names = [f"instance.{name}" for name, _ in outputs]
    actions = [(0.0, f"instance.{name}", value) for name, (_, value) in inputs.items()]
    command = interop.ecos_simulate_command(fmu, STEP, STEPS * STEP, tmp_path, names, actions)
    env = interop.tbb_environment({})
    assert set(env) == {"LD_LIBRARY_PATH"}
    # the maps are sampled while ecos runs: a quick run can end between two samples before its
    # FMU is seen mapped, so a run is repeated until one was seen (libpython in none of them)
    for _attempt in range(8):
        process = subprocess.Popen(command, cwd=tmp_path, env=env, stdout=subprocess.PIPE,
                                   stderr=subprocess.STDOUT, text=True)
        maps = _mapped_while_running(process)
        log = process.communicate()[0]
        assert process.returncode == 0, log
        assert "libpython" not in maps
        if f"{identifier}.so" in maps:
            break
    assert f"{identifier}.so" in maps, f"{identifier}.so was never seen mapped in 8 runs"
    table = interop.read_ecos_result(tmp_path, fmu, STEP, STEPS * STEP, names)
    result = {name: table[f"instance.{name}"].tolist() for name, _ in outputs}
    _assert_equal(result, _reference(fmu), atol=5.1e-7)     # its CSV's 6 decimals


def _mapped_while_running(process) -> str:
    """Everything /proc/<pid>/maps listed while ``process`` ran."""
    seen = ""
    while process.poll() is None:
        try:
            seen += Path(f"/proc/{process.pid}/maps").read_text()
        except OSError:
            break
    return seen

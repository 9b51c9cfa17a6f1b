"""The shipped SSP systems and FMUs in FMI masters this project did not write.

Masters (``pip install -e '.[interop]'``; its tbb wheel has the libtbb.so.12 that ecos links):
libcosim (libcosimpy), ecos through its Python API (ecospy) and its native ``ecos`` binary,
and fmpy's SSP runner (fmpy.ssp). Each third-party run happens in its own Python process
(``orchestration.export.masters.run_isolated``). The reference is the project's master on the same
.ssp file, in Jacobi mode with the master's own start convention (``INITIAL_EXCHANGE``).

Stated tolerances (README, "What to expect"; measured values in brackets, 2 s, h = 0.5 ms):

* same step, Jacobi, same start, same failure instant: theta to 1e-12 rad [7e-15], every
  compared signal to 1e-9 of its range [8e-11]; the ecos binary's CSV has 6 decimals: 2e-6
  absolute [5e-7];
* ecos and fmpy.ssp add h to their clock: 2000 additions of 0.5 ms give 1 - 5e-14 < t_f, so the
  failure arrives one step late (t_f + h). Against the reference with t_f exactly: theta within
  0.02*h rad [4.2e-6 at h = 0.5 ms, 2.1e-6 at 0.25 ms]; against a reference whose t_f sits
  half a step later (same failure step): the tight tolerance above;
* against the project's default (Gauss-Seidel) run: theta within 0.8*h rad for a consistent
  start [2.7e-4 at 0.5 ms, 1.3e-4 at 0.25 ms], 4*h for fmpy.ssp's zero start [1.3e-3, 6.4e-4],
  and halving the step shrinks the difference by at least 0.6 [0.50].
"""

from __future__ import annotations

import glob as globlib
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from fmus.interface import CHANNEL_NAMES as CHANNELS, MEASUREMENT_NAMES as MEASUREMENTS
from orchestration.export import masters as interop

pytestmark = pytest.mark.interop

ROOT = Path(__file__).resolve().parents[2]
STEP = 5e-4
STOP = 2.0          # covers the failure at t_f = 1 s
T_F = 1.0
#: outputs that depend on the state only (a master's direct-feedthrough outputs are sampled at
#: its own point of the exchange, so commands and tau are compared through the plant's response)
COMPARED = ([f"plant.{m}" for m in MEASUREMENTS] + [f"controller.qhat[{i}]" for i in (1, 2, 3)]
            + [f"controller.Qhat[{i}]" for i in (1, 2, 3)])
EFFECTIVENESS = [f"actuator.effectiveness[{i}]" for i in (1, 2, 3)]
VARIABLES = COMPARED + EFFECTIVENESS


# ------------------------------------------------------------------ availability
def _missing(reason: str):
    """Skip without the extra; in CI (CI=true) the interop tests must run: fail instead."""
    if os.environ.get("CI", "").lower() in ("1", "true", "yes"):
        pytest.fail(f"{reason} - CI must install: pip install -e '.[interop]'", pytrace=False)
    pytest.skip(reason)


def _require(master: str) -> None:
    import importlib.util

    module = {"libcosim": "libcosimpy", "ecospy": "ecospy", "ecos-cli": "ecospy",
              "fmpy.ssp": "fmpy.ssp"}[master]
    try:
        spec = importlib.util.find_spec(module.split(".")[0])
    except (ImportError, ValueError):
        spec = None
    if spec is None:
        _missing(f"{module} is not installed (pip install -e '.[interop]')")
    if master == "ecos-cli":
        binary = interop.ecos_binary()
        linked = subprocess.run(["ldd", str(binary)], capture_output=True, text=True,
                                env={**os.environ, **interop.host_env()}).stdout
        if "not found" in linked:
            _missing(f"the ecos binary misses shared libraries (the interop extra installs "
                     f"libtbb.so.12 with PyPI's tbb):\n{linked}")


MASTERS = ["libcosim", "ecospy", "ecos-cli", "fmpy.ssp"]


# ------------------------------------------------------------------ fixtures
@pytest.fixture(scope="module")
def ssp_dir(fmu_dir, tmp_path_factory) -> Path:
    """The shipped systems, written by `timoshenko-cosim ssp` (default 10 s experiment)."""
    out = tmp_path_factory.mktemp("ssp")
    subprocess.run([sys.executable, "-m", "orchestration.cli", "ssp", "--fmu-dir", str(fmu_dir),
                    "--out", str(out)], check=True, cwd=ROOT, capture_output=True)
    return out


@pytest.fixture(scope="module")
def reference(ssp_dir):
    """The project's master on paper.ssp, cached: reference(step, initial_exchange,
    ordering="jacobi", failure_time=T_F)."""
    cache = {}

    def run(step, initial_exchange=None, ordering="jacobi", failure_time=T_F):
        key = (step, initial_exchange, ordering, failure_time)
        if key not in cache:
            parameters = None
            if failure_time != T_F:
                parameters = {"actuator": {f"{c}_failure_time": failure_time for c in CHANNELS}}
            cache[key] = interop.project_reference(
                ssp_dir / "paper.ssp", step, STOP, VARIABLES, ordering=ordering,
                initial_exchange=initial_exchange, parameters=parameters)
        return cache[key]
    return run


@pytest.fixture(scope="module")
def third_party():
    """Runs of the third-party masters, cached: third_party(master, ssp, step, stop)."""
    cache = {}

    def run(master, ssp, step=STEP, stop=STOP, variables=tuple(VARIABLES)):
        key = (master, str(ssp), step, stop, tuple(variables))
        if key not in cache:
            _require(master)
            cache[key] = interop.run_isolated(master, ssp, step, stop, list(variables))
        return cache[key]
    return run


def failure_instant(table) -> float:
    """The first communication point where the master reports effectiveness[1] < 1."""
    late = table["actuator.effectiveness[1]"] < 1.0
    assert late.any(), "no failure in the run"
    return float(table["time"][np.argmax(late)])


def relative_differences(a, b, names=COMPARED) -> dict[str, float]:
    """name -> max |a - b| / max |b| (the signal's range)."""
    return {n: float(np.max(np.abs(a[n] - b[n])) / max(1e-300, np.max(np.abs(b[n])))) for n in names}


def assert_tight(a, b, csv_decimals=False, rows=slice(None)):
    a, b = a[rows], b[rows]
    if csv_decimals:  # the ecos binary's CSV: 6 decimals
        for name in COMPARED:
            np.testing.assert_allclose(a[name], b[name], rtol=0, atol=2e-6, err_msg=name)
        return
    np.testing.assert_allclose(a["plant.theta"], b["plant.theta"], rtol=0, atol=1e-12)
    worst = max((d, n) for n, d in relative_differences(a, b).items())
    assert worst[0] <= 1e-9, f"{worst[1]} differs by {worst[0]:.3g} of its range"


# ------------------------------------------------------------------ 1. the paper's run, same step
@pytest.mark.slow
@pytest.mark.parametrize("master", MASTERS)
def test_paper_matches_project_jacobi_at_the_same_step(master, ssp_dir, reference, third_party):
    """paper.ssp as shipped, 2 s at 0.5 ms (Jacobi is unstable at 1 ms for this loop)."""
    result = third_party(master, ssp_dir / "paper.ssp")
    init = interop.INITIAL_EXCHANGE[master]
    exact = reference(STEP, init)
    assert len(result) == len(exact) == round(STOP / STEP)
    np.testing.assert_allclose(result["time"], exact["time"], rtol=0, atol=1e-12)
    csv = master == "ecos-cli"

    # before the failure: the same run, to round-off
    assert_tight(result, exact, csv, rows=exact["time"] < T_F)

    # the failure: at t_f (integer-nanosecond clock) or one step late (t += h clocks)
    instant = failure_instant(result)
    if master == "libcosim":
        assert instant == T_F
    else:
        assert instant in (T_F, T_F + STEP)
    for name, varsigma in zip(EFFECTIVENESS, (0.2, 0.5, 0.3)):
        np.testing.assert_array_equal(result[name], np.where(result["time"] < instant, 1.0, varsigma))

    # the whole run against the reference that fails at the same step: to round-off
    same_failure = exact if instant == T_F else reference(STEP, init, failure_time=T_F + STEP / 2)
    assert failure_instant(same_failure) == instant
    assert_tight(result, same_failure, csv)

    # the whole run against the reference with t_f exactly: the stated looser tolerance
    np.testing.assert_allclose(result["plant.theta"], exact["plant.theta"], rtol=0,
                               atol=0.02 * STEP + (2e-6 if csv else 0.0))


@pytest.mark.slow
@pytest.mark.parametrize("master", ["libcosim", "ecospy", "fmpy.ssp"])
def test_ssp_parameter_bindings_reach_the_fmus(master, fmu_dir, tmp_path_factory, third_party):
    """A system whose bindings differ from the FMUs' start values (a Boolean among them): each
    master applies them (ecos needs the one parameter-set name the project's ssd uses)."""
    from orchestration.system.ssp import write_ssp
    from orchestration.system.builtin import builtin_system

    ssp = tmp_path_factory.getbasetemp() / "variant.ssp"
    if not ssp.is_file():
        system = builtin_system("paper", fmu_dir, 0.05)
        system.component("plant").parameters.update(theta_initial=1.3, paper_disturbances=False)
        system.component("controller").parameters.update(k2=120.0)
        system.component("actuator").parameters.update(
            tip_force_failure_time=0.01025, hub_torque_effectiveness=0.6, tip_moment_healthy=True,
            hub_torque_failure_time=0.01025)  # off the grid: no clock ambiguity
        write_ssp(system, ssp)
    variables = ["plant.theta", "controller.qhat[3]", *EFFECTIVENESS]
    result = third_party(master, ssp, STEP, 0.05, tuple(variables))
    expected = interop.project_reference(ssp, STEP, 0.05, variables,
                                         initial_exchange=interop.INITIAL_EXCHANGE[master])
    assert result["plant.theta"][0] == pytest.approx(1.3, abs=1e-3)
    assert result["actuator.effectiveness[2]"][-1] == 1.0       # healthy
    assert result["actuator.effectiveness[3]"][-1] == 0.6
    for name in variables:
        np.testing.assert_allclose(result[name], expected[name], rtol=0, atol=1e-12, err_msg=name)


# ------------------------------------------------------------------ 2. against Gauss-Seidel
@pytest.mark.slow
@pytest.mark.parametrize("master", MASTERS)
def test_paper_against_project_default_shrinks_with_the_step(master, ssp_dir, reference, third_party):
    """Against the project's default Gauss-Seidel run at 0.5 ms and 0.25 ms: first order in h."""
    bound = 4.0 if interop.INITIAL_EXCHANGE[master] == "none" else 0.8
    differences = []
    for step in (STEP, STEP / 2):
        result = third_party(master, ssp_dir / "paper.ssp", step)
        default = reference(step, None, "gauss-seidel")
        difference = float(np.max(np.abs(result["plant.theta"] - default["plant.theta"])))
        assert difference <= bound * step, f"h = {step}: |theta - theta_GS| = {difference:.3g}"
        differences.append(difference)
    assert differences[1] <= 0.6 * differences[0], differences


# ------------------------------------------------------------------ 3. inside the native ecos binary
def _ecos_scenario(step, n):
    """The hysteresis example's sinusoid 2 sin(pi t / 2) as ecos scenario actions, one per step."""
    t = np.arange(n) * step
    u = np.round(2.0 * np.sin(np.pi * t / 2.0), 12)
    actions = [(tk, f"instance.{c}_command", uk) for tk, uk in zip(t, u) for c in CHANNELS]
    return u, actions


def _watch_maps(process, patterns, interval=0.02) -> set[str]:
    """The patterns seen in /proc/<pid>/maps while ``process`` runs."""
    seen = set()
    maps = Path(f"/proc/{process.pid}/maps")
    while process.poll() is None:
        try:
            text = maps.read_text()
        except (OSError, ProcessLookupError):
            break
        seen |= {p for p in patterns if p in text}
        time.sleep(interval)
    return seen


@pytest.mark.slow
@pytest.mark.parametrize("which", ["python", "c"])
def test_actuator_fmu_inside_the_native_ecos_binary(which, fmu_dir, tmp_path, native_fmu):
    """The Python actuator through the documented command (`timoshenko-cosim host-env ecos
    simulate ...`), the C one with a clean environment and no libpython in the process: both
    trace the play operator and the failure (6-decimal CSV)."""
    _require("ecos-cli")
    fmu = fmu_dir / "FaultyActuator.fmu" if which == "python" else native_fmu
    step, n = 1.0 / 64.0, 128                       # 2 s, exact binary times
    u, actions = _ecos_scenario(step, n)
    outputs = [f"instance.{c}{s}" for c in CHANNELS for s in ("", "_ideal")] + \
              [f"instance.effectiveness[{i}]" for i in (1, 2, 3)]
    if which == "python":
        launcher = [sys.executable, "-m", "orchestration.cli", "host-env", "ecos"]
        env = dict(os.environ)
    else:
        launcher = None
        env = {"PATH": "/usr/bin:/bin", "HOME": os.environ.get("HOME", "/tmp"),
               **interop.tbb_environment({})}
    command = interop.ecos_simulate_command(fmu, step, n * step, tmp_path, outputs, actions,
                                            rtf=4.0, launcher=launcher)
    process = subprocess.Popen(command, cwd=tmp_path, env=env, stdout=subprocess.PIPE,
                               stderr=subprocess.STDOUT, text=True)
    seen = _watch_maps(process, ("libpython", f"{fmu.stem}.so"))
    log = process.communicate()[0]
    assert process.returncode == 0, log
    assert f"{fmu.stem}.so" in seen, f"the FMU's library was never mapped: {seen}\n{log}"
    if which == "c":
        assert "libpython" not in seen
    else:
        assert "libpython" in seen
    result = interop.read_ecos_result(tmp_path, fmu, step, n * step, outputs)
    for i, (channel, a_r, a_l, varsigma) in enumerate(zip(CHANNELS, (0.5, 0.1, 0.3),
                                                          (-0.3, -0.1, -0.3), (0.2, 0.5, 0.3))):
        v, expected = 0.0, []
        for uk in u:   # row k+1 shows the memory after the step with command u_k
            v = min(max(v, 1.5 * (uk - a_r)), 1.5 * (uk - a_l))
            expected.append(v)
        eff = np.where(result["time"] < 1.0, 1.0, varsigma)
        np.testing.assert_allclose(result[f"instance.{channel}_ideal"], expected, rtol=0, atol=1e-6)
        np.testing.assert_array_equal(result[f"instance.effectiveness[{i + 1}]"], eff)
        np.testing.assert_allclose(result[f"instance.{channel}"], eff * np.array(expected),
                                   rtol=0, atol=1e-6)


def test_pythonfmu_fmu_needs_the_host_env_in_a_native_host(fmu_dir, tmp_path):
    """Negative control: without `host-env` the ecos binary cannot run a pythonfmu FMU."""
    _require("ecos-cli")
    command = interop.ecos_simulate_command(fmu_dir / "FaultyActuator.fmu", 0.125, 0.5, tmp_path)
    completed = subprocess.run(command, cwd=tmp_path, capture_output=True, text=True,
                               env={"PATH": "/usr/bin:/bin", "HOME": os.environ.get("HOME", "/tmp")})
    assert completed.returncode != 0


@pytest.fixture(scope="module")
def native_fmu(fmu_dir, tmp_path_factory) -> Path:
    if shutil.which("gcc") is None:
        _missing("gcc is needed for the native FMU")
    out = tmp_path_factory.mktemp("native_interop")
    subprocess.run([sys.executable, "-m", "fmus.native", "--out", str(out), "--python-fmu",
                    str(fmu_dir / "FaultyActuator.fmu")], check=True, cwd=ROOT, capture_output=True)
    return out / "FaultyActuatorC.fmu"


@pytest.mark.slow
def test_paper_with_the_c_actuator_in_the_ecos_binary(ssp_dir, fmu_dir, native_fmu, tmp_path,
                                                      reference):
    """The paper's loop with the C actuator swapped in, run by the ecos binary: the same
    trajectory as the project's master with the Python actuator (same failure step)."""
    _require("ecos-cli")
    from orchestration.system.ssp import read_system, write_ssp

    system = read_system(ssp_dir / "paper.ssp")
    system.component("actuator").source = str(native_fmu)
    ssp = write_ssp(system, tmp_path / "paper_c.ssp")
    result = interop.run_ecos_cli(ssp, STEP, STOP, VARIABLES,
                                  launcher=[sys.executable, "-m", "orchestration.cli", "host-env", "ecos"])
    same_failure = reference(STEP, "gauss-seidel", failure_time=T_F + STEP / 2)
    assert failure_instant(result) == failure_instant(same_failure)
    assert_tight(result, same_failure, csv_decimals=True)


def test_host_env_command_prints_the_variables():
    completed = subprocess.run([sys.executable, "-m", "orchestration.cli", "host-env"],
                               capture_output=True, text=True, check=True, cwd=ROOT)
    lines = dict(line.removeprefix("export ").split("=", 1) for line in completed.stdout.splitlines())
    expected = {"LD_PRELOAD", "PATH", "PYTHONHOME", "PYTHONPATH"}
    if interop.tbb_library() is not None:  # the ecos binary finds the tbb wheel's libtbb there
        expected.add("LD_LIBRARY_PATH")
        folder = lines["LD_LIBRARY_PATH"].split("$")[0]
        assert (Path(folder) / "libtbb.so.12").is_file()
    assert set(lines) == expected
    library = lines["LD_PRELOAD"].split("$")[0]
    assert Path(library).is_file() and "libpython" in Path(library).name
    assert lines["PATH"].startswith(str(Path(sys.executable).parent))
    assert Path(lines["PYTHONHOME"]).is_dir()
    assert any(globlib.glob(str(Path(p) / "numpy")) for p in lines["PYTHONPATH"].split(os.pathsep))

"""`timoshenko-cosim container` (orchestration/export/container.py): a system as one FMU.

Independent expectations: the blocks' own model descriptions (what the container must expose,
with which units, descriptions and start values: the system's bindings), the schedule written
out by hand on stand-in blocks, a second implementation of that schedule (the project's master
with ``ordering="sequential"``, against fmu-manipulation-toolbox's C runtime inside the
container), the C actuator as the Python actuator's twin, and third-party masters.
"""

from __future__ import annotations

import glob
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from lxml import etree

from orchestration.cli.main import main
from orchestration.export.container import make_container
from orchestration.master import algorithms as algorithm
from orchestration.master.simulation import plan_of, simulate
from orchestration.master.stepping import SequentialExecutor, SteppingUnavailable, executor
from orchestration.system.builtin import builtin_system
from orchestration.system.description import (Component, Connection, LinearTransformation,
                                              SystemDescription)
from orchestration.system.ssp import write_ssd
from scripted_blocks import EchoBlock, echo_loop

pytest.importorskip("fmu_manipulation_toolbox", reason="pip install -e '.[interop]'")

ROOT = Path(__file__).resolve().parents[2]
H = 1e-3
#: past the actuators' failure at 1 s
STOP = 1.2
COMPARED = ["plant.theta", "plant.gamma_tip", "plant.alpha_tip", "controller.hub_torque_command",
            "controller.qhat[3]", "actuator.tip_force", "actuator.tip_moment", "actuator.hub_torque"]


# ---------------------------------------------------------------------- the schedule by hand
class LoggedEcho(EchoBlock):
    """An EchoBlock (tests/support/scripted_blocks.py) that logs its gets too."""

    def _get(self, component, vrs, n, values):
        super()._get(component, vrs, n, values)
        self.log.append((self.name, "get", values[0]))
        return 0


def test_sequential_steps_each_block_on_the_outputs_just_produced():
    """plant (counts its steps) -> controller -> actuator (pass their input on) -> plant: per
    step each block is set, stepped and read in turn, so the controller and the actuator see
    the plant's count after its doStep of the same step, and the plant the actuator's of the
    step before; at the start the same sweep without doSteps."""
    system, descriptions = echo_loop()
    schedule = algorithm.named("sequential").schedule(system, descriptions)
    log = []
    blocks = {c.name: LoggedEcho(c.name, i + 1, log, counter=c.name == "plant")
              for i, c in enumerate(system.components)}
    loop = executor(plan_of(schedule, schedule.exchange, blocks, {}, 0.0, 0.1), "python")
    assert isinstance(loop, SequentialExecutor)
    loop.exchange(0)
    start = list(log)
    assert [e[:2] for e in start] == [("plant", "set"), ("plant", "get"), ("controller", "set"),
                                     ("controller", "get"), ("actuator", "set"), ("actuator", "get")]
    loop.advance(0, 2)
    loop.advance(2, 4)
    steps = log[len(start):]
    per_step = [(b, kind) for b in ("plant", "controller", "actuator")
                for kind in ("set", "doStep", "get")]
    assert [e[:2] for e in steps] == per_step * 4
    plant_in = [e[2][0] for e in steps if e[:2] == ("plant", "set")]
    controller_in = [e[2][0] for e in steps if e[:2] == ("controller", "set")]
    assert controller_in == [1.0, 2.0, 3.0, 4.0]     # the count after the plant's doStep
    assert plant_in == [0.0, 1.0, 2.0, 3.0]          # through the actuator, one step later
    assert [e[2:] for e in steps if e[1] == "doStep"][::3] == [
        (0.0, 0.1), (0.1, 0.1), (0.2, 0.1 * 3 - 0.2), (0.1 * 3, 0.4 - 0.1 * 3)]


def test_sequential_refuses_the_compiled_stepping_by_name():
    system, descriptions = echo_loop()
    schedule = algorithm.named("sequential").schedule(system, descriptions)
    blocks = {c.name: EchoBlock(c.name, i + 1, [], counter=False)
              for i, c in enumerate(system.components)}
    plan = plan_of(schedule, schedule.exchange, blocks, {}, 0.0, 0.1)
    with pytest.raises(SteppingUnavailable, match="sequential ordering runs in the Python"):
        executor(plan, "compiled")
    assert isinstance(executor(plan, "auto"), SequentialExecutor)


# ---------------------------------------------------------------------- the container
@pytest.fixture(scope="module")
def paper_container(fmu_dir, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("container") / "paper_loop.fmu"
    assert main(["container", "paper", "--out", str(out), "--fmu-dir", str(fmu_dir)]) == 0
    return out


def _variables(root) -> dict:
    return {v.get("name"): v for v in root.iter("ScalarVariable")}


def _model_description(fmu: Path):
    with zipfile.ZipFile(fmu) as archive:
        return etree.fromstring(archive.read("modelDescription.xml"))


@pytest.mark.slow
def test_the_container_validates_and_exposes_every_block_variable(paper_container, fmu_dir):
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(paper_container)) == []
    root = _model_description(paper_container)
    exposed = _variables(root)
    system = builtin_system("paper", fmu_dir)
    units = {u.get("name") for u in root.iter("Unit")}
    fed = {(c.end_element, c.end_connector) for c in system.connections}
    for component in system.components:
        block = _variables(_model_description(system.fmu_path(component)))
        bindings = component.parameters
        for name, variable in block.items():
            causality = variable.get("causality")
            mine = exposed.get(f"{component.name}.{name}")
            if causality not in ("parameter", "output", "input") or (component.name, name) in fed:
                assert mine is None, f"{component.name}.{name} is exposed"
                continue
            assert mine is not None, f"{component.name}.{name} is not exposed"
            assert mine.get("causality") == causality
            assert mine.get("description") == variable.get("description")
            assert mine[0].tag == variable[0].tag
            assert mine[0].get("unit") == variable[0].get("unit")
            if variable[0].get("unit") is not None:
                assert variable[0].get("unit") in units
            if causality == "parameter":
                assert (mine[0].get("min"), mine[0].get("max")) == (variable[0].get("min"),
                                                                    variable[0].get("max"))
                expected = bindings.get(name, variable[0].get("start"))
                assert _typed(mine[0].get("start"), mine[0].tag) == _typed(expected, mine[0].tag)
    experiment = root.find("DefaultExperiment")
    assert {k: float(v) for k, v in experiment.attrib.items()} == {
        "startTime": 0.0, "stopTime": 10.0, "stepSize": H}


def _typed(value, tag):
    if tag == "Boolean":
        return value if isinstance(value, bool) else value == "true"
    return float(value) if tag == "Real" else int(value)


def _fmpy_run(fmu: Path, stop=STOP, start_values=None):
    from fmpy import simulate_fmu

    return simulate_fmu(str(fmu), stop_time=stop, output_interval=H, output=COMPARED,
                        start_values=start_values or {}, logger=lambda *args: None)


def _project_run(fmu_dir, ordering, stop=STOP, parameters=None, replace=None):
    from orchestration.system.replacement import replace_components

    system = replace_components(builtin_system("paper", fmu_dir), replace)
    return simulate(system, stop_time=stop, step=H, output_interval=H, ordering=ordering,
                    parameters=parameters, record=[glob.escape(n) for n in COMPARED]).signals


def _largest_difference(a, b) -> dict:
    assert len(a) == len(b) and np.array_equal(a["time"], b["time"])
    return {name: float(np.max(np.abs(a[name] - b[name])) / max(1.0, np.max(np.abs(b[name]))))
            for name in COMPARED}


@pytest.mark.slow
def test_fmpy_simulate_of_the_container_is_the_projects_sequential_run(paper_container, fmu_dir):
    """To round-off against the master's sequential schedule; the default Gauss-Seidel run
    is another schedule, 1e-5 rad away, which the comparison must tell apart."""
    container = _fmpy_run(paper_container)
    same = _largest_difference(container, _project_run(fmu_dir, "sequential"))
    assert max(same.values()) < 1e-9, same
    other = _largest_difference(container, _project_run(fmu_dir, "gauss-seidel"))
    assert other["plant.theta"] > 1e-6, other


@pytest.mark.slow
def test_a_start_value_changes_the_run_as_the_same_set_does(paper_container, fmu_dir):
    start = {"actuator.tip_force_effectiveness": 0.1, "controller.k1": 40.0}
    container = _fmpy_run(paper_container, start_values=start)
    as_set = _project_run(fmu_dir, "sequential", parameters={
        "actuator": {"tip_force_effectiveness": 0.1}, "controller": {"k1": 40.0}})
    assert max(_largest_difference(container, as_set).values()) < 1e-9
    unchanged = _largest_difference(container, _fmpy_run(paper_container))
    assert unchanged["actuator.tip_force"] > 1e-3 and unchanged["plant.theta"] > 1e-6


@pytest.mark.slow
def test_set_and_bindings_go_into_the_container(fmu_dir, tmp_path):
    """--set of an input no connection feeds (the hub disturbance) and of a parameter, built
    in: the container's own default run is the master's run with the same overrides."""
    out = tmp_path / "disturbed.fmu"
    make_container("paper", out, fmu_dir=fmu_dir, set=["plant.hub_torque_disturbance=0.5",
                                                       "controller.k1=40"])
    overrides = {"plant": {"hub_torque_disturbance": 0.5}, "controller": {"k1": 40}}
    assert max(_largest_difference(_fmpy_run(out, stop=0.3), _project_run(
        fmu_dir, "sequential", stop=0.3, parameters=overrides)).values()) < 1e-9


@pytest.fixture(scope="module")
def native_actuator(fmu_dir, tmp_path_factory) -> Path:
    if shutil.which("gcc") is None:
        pytest.skip("gcc is needed for the C actuator")
    out = tmp_path_factory.mktemp("native_container")
    subprocess.run([sys.executable, "-m", "fmus.native", "--out", str(out), "--python-fmu",
                    str(fmu_dir / "FaultyActuator.fmu")], check=True, cwd=ROOT, capture_output=True)
    return out / "FaultyActuatorC.fmu"


@pytest.mark.slow
def test_a_container_with_the_c_actuator_is_the_python_one(paper_container, native_actuator,
                                                           fmu_dir, tmp_path):
    from fmpy.validation import validate_fmu

    out = tmp_path / "c_actuator.fmu"
    assert main(["container", "--replace", f"actuator={native_actuator}", "--out", str(out),
                 "--fmu-dir", str(fmu_dir)]) == 0
    assert validate_fmu(str(out)) == []
    with zipfile.ZipFile(out) as archive:
        inside = [n for n in archive.namelist() if n.endswith("/FaultyActuatorC.so")]
    assert inside, "the C actuator's library is not in the container"
    c_run, python_run = _fmpy_run(out), _fmpy_run(paper_container)
    for name in COMPARED:
        np.testing.assert_array_equal(c_run[name], python_run[name], err_msg=name)


# ---------------------------------------------------------------------- bad input
def test_bad_input_exits_2_naming_it(fmu_dir, tmp_path, capsys):
    common = ["--fmu-dir", str(fmu_dir)]
    cases = [
        (["--out", str(tmp_path / "loop.zip")], "must be a .fmu file"),
        (["--out", str(tmp_path / "9 loop.fmu")], "model identifier"),
        (["--out", str(tmp_path)], "must be a .fmu file"),
        (["--out", str(fmu_dir / "TimoshenkoArm.fmu")], "is one of the system's FMUs"),
        (["--set", "plant.Mx=3", "--out", str(tmp_path / "a.fmu")], "did you mean 'M'"),
        (["--set", "plant.M=-1", "--out", str(tmp_path / "a.fmu")], "plant.M"),
        (["--step", "0.003", "--out", str(tmp_path / "a.fmu")], "multiple of the communication step"),
        (["--step", "-1"], "--step -1.0: must be a finite time > 0 s"),
        (["--replace", "actuator=missing.fmu", "--out", str(tmp_path / "a.fmu")], "missing.fmu"),
    ]
    for options, message in cases:
        assert main(["container", *options, *common]) == 2, options
        err = capsys.readouterr().err
        assert message in err and "Traceback" not in err, (options, err)
    assert not list(tmp_path.glob("*.fmu"))


def test_a_connection_that_changes_its_value_is_refused(fmu_dir, tmp_path, capsys):
    system = builtin_system("paper", fmu_dir)
    first = system.connections[0]
    system.connections[0] = Connection(first.start_element, first.start_connector,
                                       first.end_element, first.end_connector,
                                       LinearTransformation(2.0, 0.0))
    ssd = write_ssd(system, tmp_path / "scaled.ssd")
    assert main(["container", str(ssd), "--allow-external-fmus",
                 "--out", str(tmp_path / "scaled.fmu")]) == 2
    err = capsys.readouterr().err
    assert f"connection {first}: changes the value (end = 2.0 * start + 0.0" in err


# ---------------------------------------------------------------------- other masters
@pytest.mark.interop
@pytest.mark.slow
def test_libcosim_and_the_ecos_binary_run_the_container(paper_container, tmp_path, ecospy):
    """libcosim (the container as the one component of an .ssp) to round-off, the ecos binary
    (the .fmu itself, in `timoshenko-cosim host-env`: pythonfmu FMUs are inside) to its CSV's
    6 decimals, against fmpy's run of the same container."""
    from orchestration.export import masters as interop
    from orchestration.system.ssp import write_ssp

    pytest.importorskip("libcosimpy")
    stop, names = 0.5, ["plant.theta", "actuator.tip_force", "controller.qhat[3]"]
    expected = _fmpy_run(paper_container, stop=stop)[1:]
    ssp = write_ssp(SystemDescription("one", [Component("loop", str(paper_container))], []),
                    tmp_path / "one.ssp")
    libcosim = interop.run_isolated("libcosim", ssp, H, stop, [f"loop.{n}" for n in names])
    ecos = interop.run_ecos_cli(paper_container, H, stop, [f"instance.{n}" for n in names],
                                launcher=[sys.executable, "-m", "orchestration.cli", "host-env",
                                          "ecos"], env=dict(os.environ))
    for name in names:
        np.testing.assert_allclose(libcosim[f"loop.{name}"], expected[name], rtol=0, atol=1e-12)
        np.testing.assert_allclose(ecos[f"instance.{name}"], expected[name], rtol=0, atol=6e-7)


def test_a_step_above_the_measured_limit_builds_with_a_warning(fmu_dir, tmp_path, capsys):
    """The loop's limit under this schedule (envelope.STEP_LIMITS) is named; a system without
    connections (the free arm) has no coupling to destabilize: no warning."""
    from orchestration.master.envelope import STEP_LIMITS

    limit = STEP_LIMITS["sequential"].stable
    assert main(["container", "--step", "0.0025", "--out", str(tmp_path / "coarse.fmu"),
                 "--fmu-dir", str(fmu_dir)]) == 0
    err = capsys.readouterr().err
    assert "--step 0.0025 s is above" in err and f"H <= {limit:g} s" in err
    assert main(["container", "free", "--step", "0.005", "--out", str(tmp_path / "free.fmu"),
                 "--fmu-dir", str(fmu_dir)]) == 0
    assert "warning" not in capsys.readouterr().err
    assert (tmp_path / "coarse.fmu").is_file() and (tmp_path / "free.fmu").is_file()


def test_a_refusal_of_the_builder_is_bad_input_with_its_reason(fmu_dir, tmp_path, capsys,
                                                               monkeypatch):
    from fmu_manipulation_toolbox.container.builder import FMUContainer
    from fmu_manipulation_toolbox.container.errors import FMUContainerError

    def refuse(self, *args):
        raise FMUContainerError("Cannot link a -> b: types differ")

    monkeypatch.setattr(FMUContainer, "add_link", refuse)
    out = tmp_path / "refused.fmu"
    assert main(["container", "--out", str(out), "--fmu-dir", str(fmu_dir)]) == 2
    err = capsys.readouterr().err
    assert "the container builder refused system 'paper'" in err
    assert "Cannot link a -> b: types differ" in err and "Traceback" not in err
    assert not out.exists() and not list(tmp_path.iterdir())


@pytest.mark.slow
@pytest.mark.parametrize("system, stable, stable_stop, unstable, unstable_stop", [
    ("paper", 3.2e-3, 10.0, 3.3e-3, 0.33), ("baseline", 2.4e-3, 9.6, 2.5e-3, 1.0)])
def test_the_measured_step_limits_of_the_sequential_schedule(fmu_dir, system, stable, stable_stop,
                                                             unstable, unstable_stop):
    """What envelope.STEP_LIMITS["sequential"] (and the README) says, run: the last stable
    step holds the hub near theta_d, the next one diverges."""
    from orchestration.master.envelope import STEP_LIMITS
    from orchestration.master.simulation import SimulationDiverged

    assert f"{stable * 1e3:g} ms and diverges at {unstable * 1e3:g} ms" in \
        STEP_LIMITS["sequential"].measured
    loop = builtin_system(system, fmu_dir)
    held = simulate(loop, stop_time=stable_stop, step=stable, output_interval=None,
                    ordering="sequential", record=["plant.theta"]).signals
    assert abs(held["plant.theta"][-1] - np.pi / 3) < 0.01
    with pytest.raises(SimulationDiverged):
        simulate(loop, stop_time=unstable_stop, step=unstable, output_interval=None,
                 ordering="sequential", record=["plant.theta"])


@pytest.mark.slow
def test_an_all_native_container_has_no_python_inside_and_runs_with_no_environment(
        fmu_dir, native_dir, tmp_path):
    """--blocks native: the C twins inside, no Python code or libpython; fmpy runs it in a
    process with an empty environment, and it is the master's sequential run of the same
    native blocks to round-off."""
    both = tmp_path / "fmus"
    both.mkdir()
    for fmu in [*fmu_dir.glob("*.fmu"), *native_dir.glob("*.fmu")]:
        (both / fmu.name).symlink_to(fmu)
    out = tmp_path / "native_loop.fmu"
    assert main(["container", "paper", "--blocks", "native", "--out", str(out),
                 "--fmu-dir", str(both)]) == 0
    with zipfile.ZipFile(out) as archive:
        names = archive.namelist()
        libraries = {n: archive.read(n) for n in names if n.endswith(".so")}
    # no Python code, no pythonfmu block (its resources name the module to load), no library
    # that links libpython
    assert not [n for n in names if n.endswith((".py", ".pyc", "slavemodule.txt"))], names
    for name, data in libraries.items():
        library = tmp_path / Path(name).name
        library.write_bytes(data)
        linked = subprocess.run(["ldd", str(library)], capture_output=True, text=True).stdout
        assert "libpython" not in linked, (name, linked)
    assert {Path(n).name for n in names if n.endswith(".so") and "resources/" in n} == {
        "TimoshenkoArmC.so", "AdaptiveFTCC.so", "FaultyActuatorC.so"}
    result = tmp_path / "run.npy"
    script = ("import sys, numpy as np; from fmpy import simulate_fmu; "
              f"np.save(sys.argv[2], simulate_fmu(sys.argv[1], stop_time={STOP}, "
              f"output_interval={H}, output={COMPARED!r}, logger=lambda *a: None))")
    done = subprocess.run([sys.executable, "-c", script, str(out), str(result)], env={},
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    from orchestration.system.block_sets import with_blocks

    system = with_blocks(builtin_system("paper", both), "native", both)
    master = simulate(system, stop_time=STOP, step=H, output_interval=H, ordering="sequential",
                      record=[glob.escape(n) for n in COMPARED]).signals
    assert max(_largest_difference(np.load(result), master).values()) < 1e-9


@pytest.mark.slow
def test_a_bad_parameter_inside_the_container_fails_initialization_naming_it(paper_container):
    """The container gives its embedded FMUs its own logger and loggingOn: the plant's refusal
    must still reach the host, naming the parameter, and fail fmi2ExitInitializationMode."""
    from fmpy import simulate_fmu
    from fmpy.fmi1 import FMICallException

    messages = []
    with pytest.raises(FMICallException) as failure:
        simulate_fmu(str(paper_container), stop_time=0.01, start_values={"plant.M": -1.0},
                     debug_logging=False, logger=lambda *args: messages.append(args[2:]))
    assert (failure.value.function, failure.value.status) == ("fmi2ExitInitializationMode", 3)
    assert any(status == 3 and b"M = -1.0 is out of range: must be > 0" in text
               for status, _, text in messages), messages

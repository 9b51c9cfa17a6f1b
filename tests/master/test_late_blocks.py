"""The late-block check (orchestration/master/latency.py): a plain pythonfmu ``Fmi2Slave`` controller,
which computes its commands only in do_step while its model description says they depend on all
its inputs, is warned about once and is one step late; the project's blocks, their C twins and a
foreign C FMU with direct feedthrough are not warned about, and the check changes no value."""

from __future__ import annotations

import hashlib
import math
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pytest

from fmus.interface import COMMANDS, MEASUREMENT_NAMES
from orchestration.api import simulate_system
from orchestration.master.latency import LateOutputsWarning
from orchestration.master.simulation import simulate

from foreign_msd import build_fmu as build_foreign_fmu, build_system as build_foreign_msd, needs_gcc

#: the plain controller's hub gain [N.m/rad] and set point [rad]: u3 = -KP (theta - THETA_D)
KP, THETA_D = 300.0, math.pi / 3
STOP_TIME = 0.005

#: a controller as the obvious route writes it: pythonfmu's Fmi2Slave, every output set in do_step
_PLAIN = '''
import math
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


class {identifier}(Fmi2Slave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        for name in {inputs!r}:
            setattr(self, name, 0.0)
            self.register_variable(Real(name, causality=Fmi2Causality.input,
                                        variability=Fmi2Variability.continuous))
        for name in {outputs!r}:
            setattr(self, name, 0.0)
            self.register_variable(Real(name, causality=Fmi2Causality.output,
                                        variability=Fmi2Variability.continuous))

    def do_step(self, current_time, step_size):
        self.hub_torque_command = -{kp!r} * (self.theta - {theta_d!r})
        return True
'''


def build_plain_controller(out: Path) -> Path:
    """The plain pythonfmu controller's FMU in ``out``; its module named by a hash of its code
    (all pythonfmu FMUs of a process share one module cache). Built in a process of its own:
    in this one, pythonfmu may be the copy an FMU loaded already brought, without the builder's
    binaries."""
    text = _PLAIN.format(identifier="PlainPD", inputs=MEASUREMENT_NAMES, outputs=COMMANDS,
                         kp=KP, theta_d=THETA_D)
    script = out / f"PlainPD_{hashlib.sha256(text.encode()).hexdigest()[:12]}.py"
    script.write_text(text)
    done = subprocess.run([sys.executable, "-c", "import sys; from pythonfmu.builder import "
                           "FmuBuilder; print(FmuBuilder.build_FMU(sys.argv[1], dest=sys.argv[2]))",
                           str(script), str(out)], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    return Path(done.stdout.strip().splitlines()[-1])


def _late_warnings(caught) -> list[str]:
    return [str(w.message) for w in caught if issubclass(w.category, LateOutputsWarning)]


def test_a_plain_pythonfmu_controller_is_warned_about_once_and_is_one_step_late(fmu_dir,
                                                                                tmp_path):
    fmu = build_plain_controller(tmp_path)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        run = simulate_system("paper", fmu_dir=fmu_dir, stop_time=STOP_TIME, figures=False,
                              output_interval=1e-3, replace={"controller": fmu})
    late = _late_warnings(caught)
    assert len(late) == 1, late
    assert "block 'controller' (PlainPD" in late[0] and "one step late" in late[0]
    assert "hub_torque_command" in late[0] and "FMI 2.0's default" in late[0]
    assert "timoshenko-cosim new" in late[0]   # the fix
    signals = run.result.signals
    # what the warning says: u3(0) is the start value, u3(t_k) the law at theta(t_{k-1})
    u3, theta = signals["controller.hub_torque_command"], signals["plant.theta"]
    assert u3[0] == 0.0
    assert u3[1] == pytest.approx(-KP * (theta[0] - THETA_D), rel=1e-12)
    assert u3[1] == pytest.approx(-30.0, rel=1e-9)   # the paper's initial error is 0.1 rad


def test_the_warning_is_one_line_of_the_command_line(fmu_dir, tmp_path, capsys):
    from orchestration.cli.main import main

    fmu = build_plain_controller(tmp_path)
    status = main(["run", "paper", "--fmu-dir", str(fmu_dir), "--stop-time", "0.01",
                   "--replace", f"controller={fmu}", "--no-figures", "--quiet",
                   "--out", str(tmp_path / "run")])
    assert status == 0
    lines = [line for line in capsys.readouterr().err.splitlines() if "one step late" in line]
    assert len(lines) == 1 and lines[0].startswith("warning: block 'controller'")


@pytest.mark.parametrize("system", ["paper", "baseline"])
def test_the_projects_blocks_are_not_warned_about(fmu_dir, system):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        simulate_system(system, fmu_dir=fmu_dir, stop_time=STOP_TIME, figures=False)
    assert _late_warnings(caught) == []


@needs_gcc
@pytest.mark.parametrize("system", ["paper", "baseline"])
def test_the_c_twins_are_not_warned_about(fmu_dir, native_dir, tmp_path, system):
    # the Python FMUs and their twins linked into one folder: a run on native_dir itself would
    # build the Python FMUs into the session's folder of twins
    for fmu in [*fmu_dir.glob("*.fmu"), *native_dir.glob("*.fmu")]:
        (tmp_path / fmu.name).symlink_to(fmu)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        run = simulate_system(system, fmu_dir=tmp_path, stop_time=STOP_TIME, figures=False,
                              blocks="native")
    assert _late_warnings(caught) == []
    assert run.result.completed
    assert set(run.label.record()["components"].values()) >= {"TimoshenkoArmC", "FaultyActuatorC"}


@needs_gcc
def test_a_foreign_c_controller_with_direct_feedthrough_is_not_warned_about(tmp_path):
    from orchestration.system.ssp import read_system

    system = read_system(build_foreign_msd(tmp_path))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        simulate(system, stop_time=0.05)
    assert _late_warnings(caught) == []


@needs_gcc
def test_a_foreign_c_controller_computing_in_do_step_is_warned_about(tmp_path):
    """The same C controller with its outputs computed only in fmi2DoStep (LATE_OUTPUTS), its
    model description unchanged (u depends on y): warned about, and the run is another one."""
    from orchestration.system.ssp import read_system

    system = read_system(build_foreign_msd(tmp_path))
    on_time = simulate(system, stop_time=0.05).signals
    build_foreign_fmu("PIController", tmp_path, defines=("LATE_OUTPUTS",))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        late = simulate(read_system(tmp_path / "system.ssd"), stop_time=0.05).signals
    messages = _late_warnings(caught)
    assert len(messages) == 1 and "(PIController, " in messages[0], messages
    assert "as its model description declares" in messages[0]
    force = next(c for c in late.dtype.names if c.endswith(".u"))
    assert not np.array_equal(on_time[force], late[force])   # the lag changes the run


def test_the_check_changes_no_value(fmu_dir, monkeypatch):
    """The probe moves the inputs and sets them back before the first exchange: the run is the
    run without it, bit for bit (the executors, --blocks native and the paper's 10 s run:
    docs/your-own-controller.md "Your own controller")."""
    from orchestration.master import latency

    probed = simulate_system("paper", fmu_dir=fmu_dir, stop_time=0.02, figures=False)
    monkeypatch.setattr(latency, "warn_late_blocks", lambda blocks, connections: [])
    plain = simulate_system("paper", fmu_dir=fmu_dir, stop_time=0.02, figures=False)
    for column in plain.result.signals.dtype.names:
        assert np.array_equal(probed.result.signals[column], plain.result.signals[column]), column

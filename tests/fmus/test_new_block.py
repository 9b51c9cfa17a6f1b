"""docs/your-own-controller.md "Your own controller": `timoshenko-cosim new ROLE NAME` writes a package outside the
repository that builds into an FMU with its one command, drops in with `compare --replace` and
passes its own test there; and `compare --replace` parses and refuses as `run --replace` does."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from fmus.new import NewBlockError, new_block
from fmus.roles import ROLES
from orchestration.cli.main import main
from orchestration.system.replacement import split_sides

#: the paper's initial hub error theta(0) - theta_d [rad] and the template's hub gain [N.m/rad]
INITIAL_ERROR, KP = 0.1, 300.0


def _read_signals(path: Path) -> np.ndarray:
    from fmpy.util import read_csv

    return read_csv(path)


def _make_fmu(package: Path, out: Path) -> Path:
    """The package's one build command, run in its own folder (outside the repository)."""
    done = subprocess.run([sys.executable, "make_fmu.py", "--out", str(out)], cwd=package,
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    return Path(done.stdout.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def my_controller(tmp_path_factory) -> tuple[Path, Path]:
    """(the package of `new controller MyPD`, its FMU built by `python make_fmu.py`)."""
    package = tmp_path_factory.mktemp("outside") / "MyPD"
    assert main(["new", "controller", "MyPD", "--out", str(package)]) == 0
    return package, _make_fmu(package, tmp_path_factory.mktemp("built"))


def test_the_package_has_the_roles_interface(my_controller):
    import zipfile
    from xml.etree import ElementTree

    from orchestration.master.algorithms import output_dependencies
    from fmpy import read_model_description

    package, fmu = my_controller
    assert sorted(p.name for p in package.iterdir()) == ["README.md", "make_fmu.py", "my_pd",
                                                         "test_block.py"]
    assert sorted(p.name for p in (package / "my_pd").iterdir()) == [
        "__init__.py", "fmu.py", "law.py", "role.py"]
    md = read_model_description(str(fmu))
    assert md.coSimulation.modelIdentifier == "MyPD"
    variables = {v.name: v for v in md.modelVariables}
    role = ROLES["controller"]
    for name, unit, _ in role.inputs:
        assert variables[name].causality == "input" and variables[name].unit == unit, name
    for name, unit, _ in role.outputs:
        assert variables[name].causality == "output" and variables[name].unit == unit, name
    inputs = {name for name, _, _ in role.inputs}
    assert output_dependencies(md) == {name: inputs for name, _, _ in role.outputs}
    with zipfile.ZipFile(fmu) as archive:
        ElementTree.fromstring(archive.read("modelDescription.xml"))   # well-formed
    readme = (package / "README.md").read_text()
    assert all(f"`{name}`" in readme for name, _, _ in role.inputs + role.outputs)
    assert "compare --replace baseline:controller=build/MyPD.fmu" in readme


@pytest.mark.slow
def test_compare_replace_swaps_it_in_and_u3_at_t0_is_its_law(my_controller, fmu_dir, tmp_path,
                                                            capsys):
    _, fmu = my_controller
    out = tmp_path / "compare"
    status = main(["compare", "--fmu-dir", str(fmu_dir), "--stop-time", "0.01", "--quiet",
                   "--replace", f"baseline:controller={fmu}", "--out", str(out)])
    captured = capsys.readouterr()
    assert status == 0, captured.err
    assert "one step late" not in captured.err
    mine = _read_signals(out / "baseline" / "signals.csv")
    paper = _read_signals(out / "proposed" / "signals.csv")
    theta_d = math.pi / 3
    assert mine["plant.theta"][0] - theta_d == pytest.approx(INITIAL_ERROR, rel=1e-12)
    # the PD law at t = 0: -kp (theta(0) - theta_d), at rest; the paper's law gives the same
    assert mine["controller.hub_torque_command"][0] == pytest.approx(-KP * INITIAL_ERROR,
                                                                     rel=1e-12)
    assert mine["controller.hub_torque_command"][0] == pytest.approx(-30.0, rel=1e-12)
    assert paper["controller.hub_torque_command"][0] == pytest.approx(-30.0, rel=1e-12)
    assert np.all(mine["controller.tip_force_command"] == 0.0)
    record = json.loads((out / "comparison.json").read_text())
    assert record["baseline"]["run"]["overrides"]["replace"] == {"controller": str(fmu)}
    assert record["baseline"]["run"]["components"]["controller"] == "MyPD"
    assert record["proposed"]["run"]["overrides"]["replace"] == {}


@pytest.mark.slow
@pytest.mark.parametrize("role", list(ROLES))
def test_the_generated_package_passes_its_own_test_outside_the_repository(role, fmu_dir,
                                                                          tmp_path):
    package = tmp_path / "mine"
    new_block(role, f"My{role.title()}", package)
    # the project's FMUs where its test finds them, so the test does not build them again
    (package / "build").mkdir()
    (package / "build" / "fmus").symlink_to(fmu_dir)
    done = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider"],
                          cwd=package, capture_output=True, text=True)
    assert done.returncode == 0, done.stdout + done.stderr
    assert "1 passed" in done.stdout


@pytest.mark.parametrize("role, name, out, expected", [
    ("robot", "X", None, "role 'robot': allowed: controller, actuator, plant"),
    ("controller", "9lives", None, "NAME '9lives' is not a valid model identifier"),
    ("controller", "AdaptiveFTCC", None, "is the name of one of the project's FMUs"),
    ("controller", "Json", None, "its package name 'json' is a Python module already"),
    ("controller", "MyPD", "busy", "not empty"),
])
def test_new_refuses_what_it_cannot_write(tmp_path, role, name, out, expected):
    if out == "busy":
        (tmp_path / "busy").mkdir()
        (tmp_path / "busy" / "notes.txt").write_text("mine")
    with pytest.raises(NewBlockError, match=expected.replace("(", r"\(")):
        new_block(role, name, tmp_path / (out or name))
    assert not (tmp_path / name).exists()


def test_new_on_the_command_line_says_the_problem_in_one_line(tmp_path, capsys):
    assert main(["new", "controller", "9lives", "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error: new: NAME '9lives'") and "Traceback" not in err


def test_sides_of_compare_entries():
    sides = ("proposed", "baseline")
    assert split_sides(["baseline:controller=a.fmu", "actuator=b.fmu"], sides, "--replace") == {
        "proposed": ["actuator=b.fmu"], "baseline": ["controller=a.fmu", "actuator=b.fmu"]}
    # a colon in the path is the path's
    assert split_sides(["controller=C:/x.fmu"], sides, "--replace")["proposed"] == \
        ["controller=C:/x.fmu"]
    with pytest.raises(ValueError, match="no side 'moon'.*proposed, baseline"):
        split_sides(["moon:controller=a.fmu"], sides, "--replace")
    with pytest.raises(ValueError, match=r"'baseline:controller': expected \[SIDE:\]COMPONENT="):
        split_sides(["baseline:controller"], sides, "--replace")


@pytest.mark.parametrize("option, expected", [
    (["--replace", "moon:controller=x.fmu"], "error: --replace 'moon:controller=x.fmu': no side"),
    (["--replace", "baseline:controller"], "error: --replace 'baseline:controller': expected"),
    (["--replace-baseline", "contr=x.fmu"],
     "error: compare: the baseline side (baseline) cannot run with the replacement(s)"),
    (["--map", "baseline:controller.theta=y"],
     "error: compare: the baseline side (baseline) cannot run with the replacement(s)"),
])
def test_compare_refuses_a_bad_replacement_before_either_side_runs(fmu_dir, tmp_path, capsys,
                                                                  option, expected):
    out = tmp_path / "compare"
    status = main(["compare", "--fmu-dir", str(fmu_dir), "--stop-time", "0.01", "--quiet",
                   "--out", str(out), *option])
    err = capsys.readouterr().err
    assert status == 2 and err.startswith(expected), err
    assert not (out / "proposed").exists()


def test_run_and_compare_parse_a_replacement_alike(fmu_dir, tmp_path, capsys):
    """The same malformed entry: the same sentence, but for compare's [SIDE:]."""
    main(["run", "paper", "--fmu-dir", str(fmu_dir), "--replace", "controller",
          "--out", str(tmp_path / "r")])
    run_error = capsys.readouterr().err
    main(["compare", "--fmu-dir", str(fmu_dir), "--replace", "controller",
          "--out", str(tmp_path / "c")])
    compare_error = capsys.readouterr().err
    assert run_error.startswith("error: --replace 'controller': expected COMPONENT=PATH.fmu")
    assert compare_error.startswith(
        "error: --replace 'controller': expected [SIDE:]COMPONENT=PATH.fmu")

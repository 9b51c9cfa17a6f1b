"""--replace with a block that does not match the system name for name.

``tests/data/ForeignBaseline.c`` is the baseline control of eqs 67-69 as a small C FMU, built
here with gcc against fmpy's FMI 2.0 headers, that reads only the 9 measurements the law uses,
calls the hub angle ``y_meas`` and its parameters ``Kp``, ``Kp1``..``Kp4``, ``varrho1``..3,
``theta_ref``, with defaults that are not the paper's. Swapped into the ``baseline`` system with
a rename map it must give the project's BaselineController trajectory to round-off (the same
IEEE operations in the same order: max |theta difference| < 1e-12 over 0.5 s, in fact 0).
Variants of its model description (same binary) give the failures: an unfed input without a
start value, a missing output another block reads, a unit mismatch; bad map entries.
"""

from __future__ import annotations

import math
import shutil
import subprocess
import sys
import warnings
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy.validation import validate_fmu

from fmus.controller.laws import BaselineLaw, ControllerGains, DesignModel, MEASUREMENT_NAMES
from fmus.interface import COMMANDS
from fmus.native import fmi_headers
from orchestration.api import simulate_system
from orchestration.sweep import SweepSpecError, make_tasks, parse_spec, run_point, run_sweep
from orchestration.system.builtin import builtin_system
from orchestration.system.description import SystemDescriptionError
from orchestration.system.replacement import ReplacementWarning
from foreign_baseline import FULL_MAP, PARAMETER_MAP, VARIABLES

ROOT = Path(__file__).resolve().parents[2]
SOURCE = ROOT / "tests" / "support" / "data" / "ForeignBaseline.c"
IDENTIFIER = "ForeignBaseline"
GUID = "{5d0c6f7e-2b1a-4c39-9e84-7f3a1b2c4d5e}"
STOP = 0.5

#: the measurements the baseline law does not use
UNUSED = ("gamma_tip", "gamma_tip_dot")

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None,
                                reason="the foreign C controller FMU needs gcc")


def model_description(variables) -> str:
    """An FMI 2.0 co-simulation modelDescription.xml for ``variables`` (value reference = row)."""
    units = sorted({unit for _, _, unit, _ in variables})
    rows = []
    for vr, (name, causality, unit, start) in enumerate(variables):
        variability, initial = (("fixed", "exact") if causality == "parameter"
                                else ("continuous", "calculated" if causality == "output" else None))
        attributes = f' initial="{initial}"' if initial else ""
        value = f' start="{start!r}"' if start is not None else ""
        rows.append(f'    <ScalarVariable name="{name}" valueReference="{vr}" causality="{causality}"'
                    f' variability="{variability}"{attributes}><Real unit="{unit}"{value}/>'
                    "</ScalarVariable>")
    inputs = " ".join(str(i + 1) for i, v in enumerate(variables) if v[1] == "input")
    outputs = [i + 1 for i, v in enumerate(variables) if v[1] == "output"]
    return "\n".join([
        '<?xml version="1.0" encoding="UTF-8"?>',
        f'<fmiModelDescription fmiVersion="2.0" modelName="{IDENTIFIER}" guid="{GUID}" '
        'generationTool="tests/system/test_replace_foreign.py" variableNamingConvention="structured">',
        f'  <CoSimulation modelIdentifier="{IDENTIFIER}" canHandleVariableCommunicationStepSize="true"/>',
        "  <UnitDefinitions>", *(f'    <Unit name="{u}"/>' for u in units), "  </UnitDefinitions>",
        "  <ModelVariables>", *rows, "  </ModelVariables>",
        "  <ModelStructure>", "    <Outputs>",
        *(f'      <Unknown index="{i}" dependencies="{inputs}"/>' for i in outputs),
        "    </Outputs>", "    <InitialUnknowns>",
        *(f'      <Unknown index="{i}" dependencies="{inputs}"/>' for i in outputs),
        "    </InitialUnknowns>", "  </ModelStructure>", "</fmiModelDescription>", ""])


@pytest.fixture(scope="module")
def library(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("foreign") / f"{IDENTIFIER}.so"
    command = ["gcc", "-O2", "-std=c99", "-fPIC", "-shared", "-Wall", "-Wextra", "-Werror",
               "-ffp-contract=off", f"-I{fmi_headers()}", f'-DFMU_GUID="{GUID}"', "-o", str(out),
               str(SOURCE), "-lm"]
    subprocess.run(command, check=True, capture_output=True, text=True)
    return out


@pytest.fixture(scope="module")
def package(library, tmp_path_factory):
    """package(label, variables=VARIABLES) -> an FMU of the compiled controller with that
    model description."""
    folder = tmp_path_factory.mktemp("variants")

    def make(label: str, variables=VARIABLES) -> Path:
        fmu = folder / label / f"{IDENTIFIER}.fmu"
        fmu.parent.mkdir()
        with zipfile.ZipFile(fmu, "w") as archive:
            archive.writestr("modelDescription.xml", model_description(variables))
            archive.write(library, f"binaries/linux64/{IDENTIFIER}.so")
        return fmu

    return make


@pytest.fixture(scope="module")
def foreign(package) -> Path:
    return package("foreign")


@pytest.fixture(scope="module")
def reference(fmu_dir):
    """The baseline system with the project's BaselineController."""
    return simulate_system("baseline", fmu_dir=fmu_dir, stop_time=STOP, output_interval=1e-3,
                           figures=False).result.signals


def run(fmu_dir, fmu, **options):
    """A baseline run with the controller replaced by ``fmu``: (signals, ReplacementWarnings)."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        signals = simulate_system("baseline", fmu_dir=fmu_dir, stop_time=STOP,
                                  output_interval=1e-3, figures=False,
                                  replace={"controller": fmu}, **options).result.signals
    return signals, [w for w in caught if issubclass(w.category, ReplacementWarning)]


def variant(**changes):
    """VARIABLES with rows changed: name -> (name, causality, unit, start) or None (removed)."""
    rows = [changes.get(v[0], v) for v in VARIABLES]
    return [r for r in rows if r is not None]


def cli(*arguments, cwd):
    done = subprocess.run([sys.executable, "-m", "orchestration.cli", "run", "baseline",
                           "--stop-time", "0.01", "--no-figures", "--quiet", "--out",
                           str(Path(cwd) / "out"), *arguments],
                          cwd=ROOT, capture_output=True, text=True)
    assert "Traceback" not in done.stderr, done.stderr
    return done


# ------------------------------------------------------------------ the FMU itself
def test_the_foreign_controller_is_a_valid_fmu(foreign):
    assert validate_fmu(str(foreign)) == []


# ------------------------------------------------------------------ adapting to it
def test_with_the_map_it_runs_the_baseline_trajectory_to_round_off(fmu_dir, foreign, reference,
                                                                    tmp_path):
    signals, caught = run(fmu_dir, foreign, map=FULL_MAP, out_dir=tmp_path)
    assert len(signals) == len(reference) == round(STOP / 1e-3) + 1
    theta_difference = np.max(np.abs(signals["plant.theta"] - reference["plant.theta"]))
    assert theta_difference < 1e-12
    for name in COMMANDS:
        np.testing.assert_array_equal(signals[f"controller.{name}"], reference[f"controller.{name}"])
    assert np.max(np.abs(signals["plant.gamma_tip"] - reference["plant.gamma_tip"])) < 1e-12
    # the only thing dropped: the two measurements it does not read
    assert len(caught) == 1
    message = str(caught[0].message)
    for name in UNUSED:
        assert f"plant.{name} -> controller.{name}" in message
    assert "controller.k" not in message and "varrho" not in message
    # system.ssp states the adapted system: run as it is, it gives the same run, no warning
    with warnings.catch_warnings():
        warnings.simplefilter("error", ReplacementWarning)
        again = simulate_system(tmp_path / "system.ssp", stop_time=STOP, output_interval=1e-3,
                                figures=False).result.signals
    np.testing.assert_array_equal(again["plant.theta"], signals["plant.theta"])


def test_dropped_items_are_listed_in_one_warning_and_its_own_defaults_apply(fmu_dir, foreign):
    signals, caught = run(fmu_dir, foreign, map={"controller.theta": "y_meas"})
    assert len(caught) == 1
    message = str(caught[0].message)
    for name in UNUSED:
        assert f"plant.{name} -> controller.{name}" in message
    for name in PARAMETER_MAP:
        assert name in message
    # its own defaults: the commands at t = 0 are the law with the FMU's start values, evaluated
    # independently at the plant's measurements of t = 0
    own = {name: start for name, causality, _, start in VARIABLES if causality == "parameter"}
    law = BaselineLaw(ControllerGains(k=own["Kp"], k1=own["Kp1"], k2=own["Kp2"], k3=own["Kp3"],
                                      k4=own["Kp4"], varrho=(own["varrho1"], own["varrho2"],
                                                             own["varrho3"])),
                      DesignModel(K=own["K_design"], M=own["M_design"], EI=own["EI_design"],
                                  J=own["J_design"], I_h=own["Ih_design"]),
                      theta_d=own["theta_ref"])
    commands, _ = law.evaluate(0.0, [float(signals[f"plant.{m}"][0]) for m in MEASUREMENT_NAMES])
    for name, expected in zip(COMMANDS,
                              commands):
        assert math.isclose(signals[f"controller.{name}"][0], expected, rel_tol=1e-14)


def test_set_reaches_its_own_names_and_the_mapped_ones(fmu_dir, foreign, reference):
    paper = builtin_system("baseline", fmu_dir).component("controller").parameters
    own = {f"controller.{new}": paper[old.split(".", 1)[1]] for old, new in PARAMETER_MAP.items()}
    by_own_names, _ = run(fmu_dir, foreign, map={"controller.theta": "y_meas"}, set=own)
    np.testing.assert_array_equal(by_own_names["plant.theta"], reference["plant.theta"])
    # a --set in the system's name goes through the map as the bindings do
    changed, _ = run(fmu_dir, foreign, map=FULL_MAP, set={"controller.k3": 250.0})
    again, _ = run(fmu_dir, foreign, map={"controller.theta": "y_meas"},
                   set={**own, "controller.Kp3": 250.0})
    np.testing.assert_array_equal(changed["plant.theta"], again["plant.theta"])
    assert np.max(np.abs(changed["plant.theta"] - reference["plant.theta"])) > 1e-6


def test_an_unreplaced_component_keeps_the_strict_checks(fmu_dir, foreign):
    system = builtin_system("baseline", fmu_dir, stop_time=STOP)
    system.component("plant").parameters["no_such_parameter"] = 1.0
    with pytest.raises(SystemDescriptionError) as info:
        simulate_system(system, replace={"controller": foreign}, map=FULL_MAP, figures=False)
    assert "parameter plant.no_such_parameter" in str(info.value)
    with pytest.raises(SystemDescriptionError) as info:
        simulate_system("baseline", fmu_dir=fmu_dir, stop_time=STOP, figures=False,
                        replace={"controller": foreign}, map={**FULL_MAP, "plant.theta": "x"})
    assert "component 'plant' is not replaced" in str(info.value)


def test_a_sweep_spec_takes_replace_and_map(fmu_dir, foreign, reference, tmp_path):
    base = {"system": "baseline", "stop_time": STOP, "output_interval": 1e-3,
            "parameters": {"plant.M": [2.0]}}
    (tmp_path / foreign.name).write_bytes(foreign.read_bytes())  # relative to the SPEC
    spec = parse_spec({**base, "replace": {"controller": foreign.name}, "map": FULL_MAP},
                      base_dir=tmp_path)
    assert spec.replace == {"controller": str(tmp_path / foreign.name)} and spec.map == FULL_MAP
    (task,) = make_tasks(spec, fmu_dir)
    row = run_point(task)
    assert row["status"] == "ok", row["error"]
    expected = simulate_system("baseline", fmu_dir=fmu_dir, stop_time=STOP, figures=False,
                               output_interval=1e-3).metrics
    assert row["max_abs_error_rad"] == expected["max_abs_error_rad"]
    # the replacement and the map are part of the point's identity
    (plain,) = make_tasks(parse_spec(base, base_dir=tmp_path), fmu_dir)
    assert plain.point_id != task.point_id
    with pytest.raises(SweepSpecError, match="no such file"):
        parse_spec({**base, "replace": {"controller": "nowhere.fmu"}}, base_dir=tmp_path)
    # a replacement that cannot run stops the sweep before any run, with the checks' message
    bad = parse_spec({**base, "replace": {"controller": foreign.name},
                      "map": {"controller.theta": "y_mea"}}, base_dir=tmp_path)
    with pytest.raises(SweepSpecError, match="did you mean 'y_meas'"):
        run_sweep(bad, tmp_path / "bad", fmu_dir=fmu_dir, workers=1, progress=False)
    assert not (tmp_path / "bad" / "results.csv").exists()


# ------------------------------------------------------------------ the command line
def test_cli_lists_what_it_dropped_on_one_line(fmu_dir, foreign, tmp_path):
    done = cli("--fmu-dir", str(fmu_dir), "--replace", f"controller={foreign}",
               "--map", "controller.theta=y_meas", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    lines = [line for line in done.stderr.splitlines() if line.startswith("warning:")]
    assert len(lines) == 1 and "plant.gamma_tip -> controller.gamma_tip" in lines[0]
    assert "controller.varrho[1]" in lines[0] and "controller.theta_d" in lines[0]


def test_cli_unfed_input_without_start_value_fails_naming_it(fmu_dir, package, tmp_path):
    fmu = package("no_start", variant(y_meas=("y_meas", "input", "rad", None)))
    done = cli("--fmu-dir", str(fmu_dir), "--replace", f"controller={fmu}", cwd=tmp_path)
    assert done.returncode == 2, done.stderr
    assert "input controller.y_meas" in done.stderr and "no start value" in done.stderr
    assert "theta" in done.stderr.split("input controller.y_meas", 1)[1]  # the dropped connector
    # a value from --set feeds it as well as a start value would
    with pytest.warns(ReplacementWarning, match="plant.theta -> controller.theta"):
        signals = simulate_system("baseline", fmu_dir=fmu_dir, stop_time=0.01, figures=False,
                                  output_interval=1e-3, replace={"controller": fmu},
                                  set={"controller.y_meas": 0.25}).result.signals
    assert len(signals) == 11


def test_cli_missing_needed_output_fails_naming_it(fmu_dir, package, tmp_path):
    fmu = package("no_u3", variant(hub_torque_command=("u3", "output", "N.m", None)))
    done = cli("--fmu-dir", str(fmu_dir), "--replace", f"controller={fmu}",
               "--map", "controller.theta=y_meas", cwd=tmp_path)
    assert done.returncode == 2, done.stderr
    assert "controller.hub_torque_command -> actuator.hub_torque_command" in done.stderr
    assert "its outputs: tip_force_command, tip_moment_command, u3" in done.stderr
    assert "did you mean" not in done.stderr  # not the outputs already connected
    # mapped, the output is found
    with pytest.warns(ReplacementWarning):
        report = simulate_system("baseline", fmu_dir=fmu_dir, stop_time=0.01, figures=False,
                                 replace={"controller": fmu},
                                 map={**FULL_MAP, "controller.hub_torque_command": "u3"})
    assert report.result.completed and "controller.u3" in report.result.signals.dtype.names
    assert "1 problem(s)" in done.stderr


def test_cli_unit_mismatch_fails_naming_it(fmu_dir, package, tmp_path):
    fmu = package("degrees", variant(y_meas=("y_meas", "input", "deg", 0.0)))
    done = cli("--fmu-dir", str(fmu_dir), "--replace", f"controller={fmu}",
               "--map", "controller.theta=y_meas", cwd=tmp_path)
    assert done.returncode == 2, done.stderr
    # the unit 'deg' declares no BaseUnit here, so no conversion from 'rad' is known
    assert "plant.theta -> controller.y_meas: unit 'deg' has no BaseUnit" in done.stderr
    assert "1 problem(s)" in done.stderr


def test_cli_causality_mismatch_fails_naming_it(fmu_dir, foreign, tmp_path):
    done = cli("--fmu-dir", str(fmu_dir), "--replace", f"controller={foreign}",
               "--map", "controller.theta=Kp", cwd=tmp_path)
    assert done.returncode == 2, done.stderr
    assert "controller.Kp has causality 'parameter', must be 'input'" in done.stderr


def test_cli_bad_map_entries_get_suggestions(fmu_dir, foreign, tmp_path):
    done = cli("--fmu-dir", str(fmu_dir), "--replace", f"controller={foreign}",
               "--map", "controller.thetaa=y_meas", "--map", "controller.theta=y_mea",
               cwd=tmp_path)
    assert done.returncode == 2, done.stderr
    assert "2 problem(s)" in done.stderr
    wrong_connector, wrong_variable = (line for line in done.stderr.splitlines() if "--map" in line)
    assert "no connector or parameter 'thetaa'" in wrong_connector
    assert "did you mean 'theta' or" in wrong_connector
    assert "connectors: alpha_slope_tip, " in wrong_connector  # the valid names, listed
    assert f"{IDENTIFIER} has no variable 'y_mea'" in wrong_variable
    assert "did you mean 'y_meas'?" in wrong_variable
    assert "its variables: " in wrong_variable and "Kp1" in wrong_variable
    malformed = cli("--fmu-dir", str(fmu_dir), "--replace", f"controller={foreign}",
                    "--map", "controller.theta", cwd=tmp_path)
    assert malformed.returncode == 2 and "expected COMPONENT.NAME=VARIABLE" in malformed.stderr


def test_metrics_judge_theta_against_the_set_point_the_replacement_runs(fmu_dir, foreign):
    """theta_d reaches the foreign block as theta_ref through the map: the metrics must measure
    the error against that set point (the controller's), not against a default."""
    set_point = 1.2
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ReplacementWarning)
        report = simulate_system("baseline", fmu_dir=fmu_dir, stop_time=STOP,
                                 output_interval=1e-3, figures=False,
                                 replace={"controller": foreign}, map=FULL_MAP,
                                 set={"controller.theta_d": set_point})
    assert report.result.parameters["controller"]["theta_ref"] == set_point
    theta = report.result.signals["plant.theta"]
    assert math.isclose(report.metrics["final_abs_error_rad"], abs(theta[-1] - set_point),
                        rel_tol=1e-12)
    assert math.isclose(report.metrics["max_abs_error_rad"],
                        float(np.max(np.abs(theta - set_point))), rel_tol=1e-12)

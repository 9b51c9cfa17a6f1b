"""The loop test of FMI 3.0: ``tests/data/fmi3_baseline/Fmi3Baseline.c``, the baseline control
of eqs 67-69 as an FMI 3.0 C FMU (the FMI 3.0 twin of tests/data/ForeignBaseline.c: its names,
its defaults, its arithmetic), swapped with ``--replace`` into the built-in ``baseline``
system of FMI 2.0 blocks, gives the trajectory of the project's BaselineController (an
independent implementation, in Python) and of the FMI 2.0 ForeignBaseline to round-off (the
same IEEE operations: in fact equal); in a sweep and through system.ssp too.
"""

from __future__ import annotations

import shutil
import warnings

import numpy as np
import pytest

from fmus.interface import COMMANDS
from orchestration.api import simulate_system
from orchestration.sweep import make_tasks, parse_spec, run_point
from orchestration.system.replacement import ReplacementWarning
from fmi3_harness import DATA, build_library, package
from foreign_baseline import FULL_MAP, VARIABLES

IDENTIFIER = "Fmi3Baseline"
TOKEN = "{0b6f3a52-6d0e-4a8e-9b53-3f1c2a7d9e41}"
SOURCE = DATA / "fmi3_baseline" / f"{IDENTIFIER}.c"
STOP = 0.5

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None,
                                reason="the FMI 3.0 controller FMU needs gcc")


def model_description() -> str:
    """An FMI 3.0 co-simulation modelDescription.xml of VARIABLES (value reference = row) and
    the independent variable ``time`` after them."""
    units = sorted({unit for _, _, unit, _ in VARIABLES})
    rows = []
    for vr, (name, causality, unit, start) in enumerate(VARIABLES):
        variability = "fixed" if causality == "parameter" else "continuous"
        value = f' start="{start!r}"' if start is not None else ""
        rows.append(f'    <Float64 name="{name}" valueReference="{vr}" causality="{causality}" '
                    f'variability="{variability}" unit="{unit}"{value}/>')
    inputs = " ".join(str(vr) for vr, v in enumerate(VARIABLES) if v[1] == "input")
    outputs = [vr for vr, v in enumerate(VARIABLES) if v[1] == "output"]
    return "\n".join([
        '<?xml version="1.0" encoding="UTF-8"?>',
        f'<fmiModelDescription fmiVersion="3.0" modelName="{IDENTIFIER}" '
        f'instantiationToken="{TOKEN}" generationTool="tests/master/test_fmi3_loop.py">',
        f'  <CoSimulation modelIdentifier="{IDENTIFIER}" '
        'canHandleVariableCommunicationStepSize="true"/>',
        "  <UnitDefinitions>", *(f'    <Unit name="{u}"/>' for u in units), "  </UnitDefinitions>",
        "  <ModelVariables>", *rows,
        f'    <Float64 name="time" valueReference="{len(VARIABLES)}" causality="independent" '
        'variability="continuous"/>',
        "  </ModelVariables>",
        "  <ModelStructure>",
        *(f'    <Output valueReference="{vr}" dependencies="{inputs}"/>' for vr in outputs),
        "  </ModelStructure>", "</fmiModelDescription>", ""])


@pytest.fixture(scope="module")
def controller(tmp_path_factory):
    folder = tmp_path_factory.mktemp("fmi3_baseline")
    library = build_library(SOURCE, folder / f"{IDENTIFIER}.so", {"FMU_TOKEN": f'"{TOKEN}"'})
    return package(folder / "fmu", IDENTIFIER, model_description(), library)


def run(fmu_dir, stop_time=STOP, **options):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ReplacementWarning)  # the 2 unused measurements
        return simulate_system("baseline", fmu_dir=fmu_dir, stop_time=stop_time,
                               output_interval=1e-3, figures=False, **options)


def test_the_fmi3_controller_gives_the_baseline_trajectory(fmu_dir, controller, tmp_path):
    reference = run(fmu_dir).result
    swapped = run(fmu_dir, replace={"controller": controller}, map=FULL_MAP, out_dir=tmp_path)
    result = swapped.result
    assert result.stepping == "compiled"  # auto: the compiled loop runs FMI 3.0 blocks too
    signals = result.signals
    assert len(signals) == len(reference.signals) == round(STOP / 1e-3) + 1
    for name in ("plant.theta", "plant.gamma_tip", "plant.x_tip_dot"):
        assert np.max(np.abs(signals[name] - reference.signals[name])) < 1e-12, name
    for name in COMMANDS:
        np.testing.assert_array_equal(signals[f"controller.{name}"],
                                      reference.signals[f"controller.{name}"])
    assert abs(swapped.metrics["max_abs_error_rad"] - reference.metrics["max_abs_error_rad"]) < 1e-12
    # system.ssp names the FMI 3.0 FMU: run as it is, the same run
    again = simulate_system(tmp_path / "system.ssp", stop_time=STOP, output_interval=1e-3,
                            figures=False).result.signals
    np.testing.assert_array_equal(again["plant.theta"], signals["plant.theta"])


def test_both_executors_run_the_fmi3_controller_alike(fmu_dir, controller):
    """The FMI 3.0 controller mixed with FMI 2.0 blocks, in the Python and the compiled
    stepping: every signal and metric the same exactly."""
    results = [run(fmu_dir, replace={"controller": controller}, map=FULL_MAP,
                   stepping=stepping, stop_time=0.1).result for stepping in ("python", "compiled")]
    assert [r.stepping for r in results] == ["python", "compiled"]
    python, compiled = (r.signals for r in results)
    assert python.dtype.names == compiled.dtype.names
    for name in python.dtype.names:
        np.testing.assert_array_equal(python[name], compiled[name], err_msg=name)
    timing = ("wall_time_s", "real_time_factor")
    assert ({k: v for k, v in results[0].metrics.items() if k not in timing}
            == {k: v for k, v in results[1].metrics.items() if k not in timing})


def test_the_fmi3_controller_in_a_sweep(fmu_dir, controller, tmp_path):
    shutil.copy(controller, tmp_path / controller.name)
    spec = parse_spec({"system": "baseline", "stop_time": 0.1, "output_interval": 1e-3,
                       "parameters": {"controller.k3": [250.0]},
                       "replace": {"controller": controller.name}, "map": FULL_MAP},
                      base_dir=tmp_path)
    (task,) = make_tasks(spec, fmu_dir)
    row = run_point(task)
    assert row["status"] == "ok", row["error"]
    direct = simulate_system("baseline", fmu_dir=fmu_dir, stop_time=0.1, output_interval=1e-3,
                             figures=False, set={"controller.k3": 250.0})
    assert abs(row["max_abs_error_rad"] - direct.metrics["max_abs_error_rad"]) < 1e-12


def test_a_late_fmi3_controller_is_warned_about_and_a_prompt_one_is_not(fmu_dir, controller,
                                                                        tmp_path):
    """The late-block check on FMI 3.0 blocks (orchestration.master.latency): Fmi3Baseline built with
    LATE_OUTPUTS computes its commands in fmi3DoStep only, so at t = 0 they are its start
    values (0) where the law's hub torque is not (theta(0) != theta_d), and one step later
    what the law gave at t = 0: it is warned about; the prompt build is not."""
    from orchestration.master.latency import LateOutputsWarning

    late_library = build_library(SOURCE, tmp_path / f"{IDENTIFIER}.so",
                                 {"FMU_TOKEN": f'"{TOKEN}"', "LATE_OUTPUTS": "1"})
    late = package(tmp_path / "late", IDENTIFIER, model_description(), late_library)
    runs = {}
    for name, fmu in (("prompt", controller), ("late", late)):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", LateOutputsWarning)
            runs[name] = simulate_system("baseline", fmu_dir=fmu_dir, stop_time=0.01,
                                         output_interval=1e-3, figures=False,
                                         replace={"controller": fmu}, map=FULL_MAP).result
        runs[name + " warnings"] = [str(w.message) for w in caught
                                    if issubclass(w.category, LateOutputsWarning)]
    assert runs["prompt warnings"] == []
    (message,) = runs["late warnings"]
    assert "'controller'" in message and "one step late" in message
    # the lag itself: the late build's commands at t = 0 are its start values, the prompt
    # build's the law's; one step later the late one gives what the prompt one gave at t = 0
    prompt, late_signals = runs["prompt"].signals, runs["late"].signals
    assert late_signals["controller.hub_torque_command"][0] == 0.0
    assert prompt["controller.hub_torque_command"][0] != 0.0
    assert late_signals["controller.hub_torque_command"][1] == \
        prompt["controller.hub_torque_command"][0]


def test_extrapolation_is_refused_with_an_fmi3_block_by_name(fmu_dir, controller):
    """Input extrapolation (docs/numerics.md 'Input extrapolation') is FMI 2.0 sets only: a
    system with an FMI 3.0 block is refused before anything runs, naming the block."""
    from orchestration.system.description import SystemDescriptionError

    with pytest.raises(SystemDescriptionError) as error:
        run(fmu_dir, replace={"controller": controller}, map=FULL_MAP, extrapolation=1,
            stop_time=0.01)
    assert "extrapolation = 1 in system" in str(error.value)
    assert "component 'controller' is an FMI 3.0 FMU: its inputs are not extrapolated" in \
        str(error.value)

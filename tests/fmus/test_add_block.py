"""docs/extending.md "A block", followed once: a sensor that passes the plant's measurements on
unchanged (its package tests/data/sensor, a registry line, a system entry with the sensor between
plant and controller). A pass-through changes nothing, so the paper's loop with it runs bit for
bit as without it, and the sensor's outputs are the plant's measurements."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from fmus.interface import MEASUREMENT_NAMES
from orchestration.master.simulation import simulate
from orchestration.system.builtin import SYSTEMS, BuiltinSystem, builtin_system

ROOT = Path(__file__).resolve().parents[2]
SENSOR = Path(__file__).resolve().parents[1] / "support" / "data" / "sensor"
STOP_TIME = 1.5  # past the actuator failure at 1 s

# step 2, the registry line (here beside the registry instead of in fmus/blocks.py), and the
# build, in a subprocess: the build imports the bundle, which the test must load fresh as an FMU
_BUILD = f'''
import sys
from fmus.blocks import BLOCKS, Block
from fmus.build import build_fmu
blocks = {{**BLOCKS, "SensorPassThrough": Block({str(SENSOR)!r}, "SensorPassThroughSlave", "sensor")}}
print(build_fmu("SensorPassThrough", sys.argv[1], blocks=blocks))
'''

#: step 3, the system entry: the paper's, with the sensor between plant and controller
SENSED = BuiltinSystem(
    "The paper's loop with an exact sensor between plant and controller",
    {"plant": "TimoshenkoArm", "sensor": "SensorPassThrough", "controller": "AdaptiveFTC",
     "actuator": "FaultyActuator"},
    ("plant", "sensor", "controller", "actuator", "plant"),
    SYSTEMS["paper"].bindings,
    {"sensor": {f"{name}_measured": name for name in MEASUREMENT_NAMES}})


@pytest.fixture(scope="module")
def fmus_with_sensor(fmu_dir, tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("fmus_with_sensor")
    for fmu in fmu_dir.glob("*.fmu"):
        shutil.copy2(fmu, folder)
    done = subprocess.run([sys.executable, "-c", _BUILD, str(folder)], cwd=ROOT,
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    return folder


def test_the_sensor_sits_between_plant_and_controller(fmus_with_sensor, monkeypatch):
    monkeypatch.setitem(SYSTEMS, "sensed", SENSED)
    links = {}
    for c in builtin_system("sensed", fmus_with_sensor).connections:
        links.setdefault((c.start_element, c.end_element), []).append(
            (c.start_connector, c.end_connector))
    assert links[("plant", "sensor")] == [(m, m) for m in MEASUREMENT_NAMES]
    assert links[("sensor", "controller")] == [(f"{m}_measured", m) for m in MEASUREMENT_NAMES]
    assert set(links) == {("plant", "sensor"), ("sensor", "controller"),
                          ("controller", "actuator"), ("actuator", "plant")}


@pytest.mark.slow
def test_the_paper_run_with_a_pass_through_sensor_is_the_run_without_it(fmus_with_sensor,
                                                                       monkeypatch):
    monkeypatch.setitem(SYSTEMS, "sensed", SENSED)
    plain = simulate(builtin_system("paper", fmus_with_sensor, STOP_TIME)).signals
    sensed = simulate(builtin_system("sensed", fmus_with_sensor, STOP_TIME)).signals
    assert len(plain) == STOP_TIME / 1e-3 + 1 and len(sensed) == len(plain)
    for column in plain.dtype.names:
        assert np.array_equal(sensed[column], plain[column]), column
    for name in MEASUREMENT_NAMES:
        assert np.array_equal(sensed[f"sensor.{name}_measured"], plain[f"plant.{name}"]), name

"""Helpers for the tests of every native FMU (fmus/native.py's registry): the registry as
pytest parameters, unpacking and repacking an FMU, and a standalone fmpy run with inputs."""

from __future__ import annotations

import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
from fmpy import read_model_description, simulate_fmu

from fmus.native import NATIVE_BLOCKS

ROOT = Path(__file__).resolve().parents[2]

#: every registered native block, as pytest parameters
NATIVE = tuple(NATIVE_BLOCKS)


def unpack(fmu: Path, folder: Path) -> Path:
    with zipfile.ZipFile(fmu) as archive:
        archive.extractall(folder)
    return folder


def repack(folder: Path, fmu: Path) -> Path:
    with zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as archive:
        for path in sorted(folder.rglob("*")):
            if path.is_file():
                archive.write(path, path.relative_to(folder).as_posix())
    return fmu


def input_signals(fmu: Path, stop_time: float, step: float) -> np.ndarray | None:
    """Each Real input: its start value plus a sinusoid of amplitude 1 and a frequency of its
    own (0.5 Hz, 1 Hz, ...), sampled at the communication points; None without inputs."""
    inputs = [v for v in read_model_description(str(fmu)).modelVariables if v.causality == "input"]
    if not inputs:
        return None
    t = np.arange(round(stop_time / step) + 1) * step
    columns = [t] + [float(v.start or 0.0) + np.sin(np.pi * (k + 1) * t)
                     for k, v in enumerate(inputs)]
    return np.array(list(zip(*columns)), dtype=[("time", float)] + [(v.name, float) for v in inputs])


def standalone_run(fmu: Path, stop_time: float = 2.0) -> np.ndarray:
    """fmpy.simulate_fmu of ``fmu`` alone at its default step with input_signals; every output."""
    md = read_model_description(str(fmu))
    step = float(md.defaultExperiment.stepSize)
    outputs = [v.name for v in md.modelVariables if v.causality == "output"]
    return simulate_fmu(str(fmu), stop_time=stop_time, step_size=step, output_interval=step,
                        input=input_signals(fmu, stop_time, step), output=outputs)


def run_native_paper(fmus: Path, out: Path) -> subprocess.CompletedProcess:
    """`timoshenko-cosim run paper --blocks native` for 10 ms from the FMU folder ``fmus``."""
    return subprocess.run([sys.executable, "-m", "orchestration.cli", "run", "paper", "--blocks",
                           "native", "--fmu-dir", str(fmus), "--out", str(out), "--quiet",
                           "--no-figures", "--stop-time", "0.01"], cwd=ROOT, capture_output=True,
                          text=True)

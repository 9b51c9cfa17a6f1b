"""The Python plant's results do not depend on the CPU's BLAS kernel.

The same 1 s runs (the paper's closed loop through the oracle, and the free arm: state,
measurements, energy and the blow-up detector's balance after every step) in two processes,
one with OpenBLAS's oldest x86-64 kernel (``OPENBLAS_CORETYPE=Prescott``: no AVX, other
summation orders and no fused multiply-adds in dot and matrix-vector products) and one with
the default kernel, are bit-identical. A BLAS product computed beside them shows that the
kernels differ (else the test is skipped: this numpy does not switch kernels).
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]

RUNS = r"""
import sys
import numpy as np
from fmus.oracle import run_closed_loop
from fmus.plant import ArmModel, ArmParameters, paper_disturbances

loop = run_closed_loop(1.0)
model = ArmModel(ArmParameters())
measurements = np.empty(11)
free = []
for k in range(1000):
    model.advance(k * 1e-3, 1e-3, paper_disturbances)
    model.measurement_vector(measurements)
    free.append(np.concatenate([model.get_state_vector(), measurements,
                                [model.energy(), *model.energy_balance()]]))
rng = np.random.default_rng(0)
blas = rng.standard_normal((81, 81)).dot(rng.standard_normal(81))
np.savez(sys.argv[1], loop=loop, free=np.array(free), blas=blas)
"""


def _runs(tmp_path: Path, coretype: str | None) -> dict:
    env = {key: value for key, value in os.environ.items() if key != "OPENBLAS_CORETYPE"}
    if coretype is not None:
        env["OPENBLAS_CORETYPE"] = coretype
    out = tmp_path / f"{coretype or 'default'}.npz"
    return {"process": subprocess.Popen([sys.executable, "-c", RUNS, str(out)], cwd=ROOT, env=env,
                                        stderr=subprocess.PIPE, text=True), "out": out}


def test_the_python_plant_is_the_same_on_every_blas_kernel(tmp_path):
    started = [_runs(tmp_path, coretype) for coretype in ("Prescott", None)]
    for run in started:
        _, stderr = run["process"].communicate(timeout=120)
        assert run["process"].returncode == 0, stderr
    prescott, default = (np.load(run["out"]) for run in started)
    if np.array_equal(prescott["blas"], default["blas"]):
        pytest.skip("OPENBLAS_CORETYPE=Prescott computes this numpy's BLAS products as the "
                    "default kernel does: nothing to compare")
    assert prescott["loop"].dtype == default["loop"].dtype
    for name in default["loop"].dtype.names:
        np.testing.assert_array_equal(prescott["loop"][name], default["loop"][name], err_msg=name)
    np.testing.assert_array_equal(prescott["free"], default["free"])
    assert prescott["loop"].tobytes() == default["loop"].tobytes()
    assert prescott["free"].tobytes() == default["free"].tobytes()

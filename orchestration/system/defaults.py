"""The orchestration's defaults and choices, in one place.

The command line, the Python API, the sweep SPEC and the master take their defaults from here;
the choices of ``--algorithm`` (``--ordering``) come from the registry of master algorithms
(``orchestration.master.algorithms.ALGORITHMS``), those of ``--stepping`` are :data:`STEPPINGS`.
"""

from __future__ import annotations

import math
from pathlib import Path

#: end of a run [s]: the paper's 10 s scenario (Section 4); a system file's own stop time wins
STOP_TIME: float = 10.0

#: communication step H [s], from the step-convergence study (docs/numerics.md "Numerical choices")
STEP: float = 1e-3

#: signal recording interval [s] of ``run``, the API and a sweep (the master's own default: H)
OUTPUT_INTERVAL: float = 0.01

#: profile recording interval [s] (gamma, alpha along the arm); the master's default too
PROFILE_INTERVAL: float = 0.05

#: the master algorithm a run uses unless told otherwise (a name of the registry
#: ``orchestration.master.algorithms.ALGORITHMS``)
ALGORITHM: str = "gauss-seidel"

#: the executors of the steps (``orchestration.master.stepping``) and the default among them
STEPPINGS: tuple[str, ...] = ("auto", "compiled", "python")
STEPPING: str = "auto"

#: the master's input extrapolation (``orchestration.master.stepping``): 0 holds each exchanged
#: value over a step (zero-order hold), 1 extrapolates each Real input linearly, 2 by the
#: parabola through its last three values; the default 0
EXTRAPOLATIONS: tuple[int, ...] = (0, 1, 2)
EXTRAPOLATION: int = 0

#: the corrector passes of iterative coupling (``orchestration.master.stepping``): after the
#: step from t_k, every block rolled back to t_k and stepped again on each Real input's mean over
#: the step, this many times; 0 (the default) steps once. Up to MAX_CORRECTIONS.
CORRECTIONS: int = 0
MAX_CORRECTIONS: int = 10

#: error-controlled stepping (``RunOptions.tolerance``): each communication step H is crossed
#: in sub-steps H / 2^m, m <= this many halvings by default (H / 256: 3.9 us at 1 ms), at most
#: MAX_HALVINGS (H / 4096; the master looks at Ctrl-C every ~100 of the finest sub-steps)
HALVINGS: int = 8
MAX_HALVINGS: int = 12

#: the block sets (``orchestration.system.block_sets``): the FMUs the system names ("python"), or their
#: native C twins ("native"); and the default among them
BLOCK_SETS: tuple[str, ...] = ("python", "native")
BLOCK_SET: str = "python"

#: the desired hub angle theta_d [rad] of the paper's controllers (Section 4), bound in the
#: built-in systems; the metrics measure the hub error from it when no component states its own
THETA_D: float = math.pi / 3

#: where the built-in systems find the project's FMUs (and ``build`` writes them)
FMU_DIR: Path = Path("build/fmus")

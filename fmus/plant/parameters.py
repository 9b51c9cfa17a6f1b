"""The arm's parameters, its initial state and the paper's disturbances (the paper's Section 4).

The dataclasses here are the one source of the paper's values: the FMU declares its parameters
from their defaults and from :data:`PARAMETER_TABLE` / :data:`INITIAL_TABLE`, which give each
field's unit and its description with the paper's symbol (the core's error messages use them
too). Field names are the FMU's parameter names.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

from .. import _checks

#: name -> (unit, description with the paper's symbol) of every ArmParameters field; each must
#: be finite and > 0
PARAMETER_TABLE: dict[str, tuple[str, str]] = {
    "EI": ("N.m2", "bending stiffness EI"),
    "arm_length": ("m", "arm length s"),
    "I_rho": ("kg.m", "rotary inertia per unit length I_rho"),
    "J": ("kg.m2", "tip payload rotary inertia J"),
    "M": ("kg", "tip payload mass M"),
    "rho": ("kg/m", "mass per unit length rho"),
    "K": ("N", "shear stiffness K = c*B*R"),
    "I_h": ("kg.m2", "hub inertia I_h"),
}

#: name -> (unit, description) of every ArmInitialState field; each must be finite
INITIAL_TABLE: dict[str, tuple[str, str]] = {
    "theta_initial": ("rad", "initial hub angle theta(0)"),
    "theta_dot_initial": ("rad/s", "initial hub angular velocity theta_t(0)"),
    "gamma_tip_initial": ("m", "initial deflection shape gamma(p,0) = gamma_tip_initial*p/s"),
    "alpha_tip_initial": ("rad", "initial rotation shape alpha(p,0) = alpha_tip_initial*p/s"),
}

#: Default number of cells N of the spatial grid (h = s/N).
#:
#: Chosen from the convergence study (README.md, "Measured accuracy"): at N = 40 the first six
#: natural frequencies are within 0.23 % of the continuum values (first twelve within 1.3 %);
#: in the paper's free-vibration run (1 s, exact in time) theta and gamma(s) are within 4e-6 rad
#: and 4e-5 m of the grid limit, over the 10 s run with the paper's disturbances within 2.1e-4 rad
#: and 4.9e-4 m (0.1 % of gamma's amplitude).  One 1 ms communication step is a single Verlet
#: substep (stable step 7.1 ms) and costs ~9-10 us.  N = 20 is 4x less accurate for about the
#: same cost; N = 80 is 4x more accurate but ~40 % more expensive per step.  The quantity still
#: visibly off at N = 40 is the 31.12 rad/s mode (30.73 rad/s), which matters for the
#: near-resonance with the 10*pi rad/s disturbance; use N >= 160 if that beat must be
#: reproduced within ~10 %.
DEFAULT_CELLS: int = 40

#: Largest accepted number of cells (memory / time guard; stable step ~ 1/N).
MAX_CELLS: int = 4000


@dataclass(frozen=True)
class ArmParameters:
    """Physical parameters of the arm; defaults are the paper's Section 4 (units and meanings:
    :data:`PARAMETER_TABLE`)."""

    EI: float = 10.0
    arm_length: float = 1.0
    I_rho: float = 1.0
    J: float = 0.1
    M: float = 2.0
    rho: float = 1.0
    K: float = 2.0
    I_h: float = 1.0

    def validate(self) -> None:
        """Raise ValueError (naming the parameter, its value and the allowed range) if any
        parameter is not a finite number > 0 (NaN is rejected)."""
        for field in fields(self):
            unit, description = PARAMETER_TABLE[field.name]
            _checks.positive(field.name, getattr(self, field.name), f" ({description} [{unit}])")


@dataclass(frozen=True)
class ArmInitialState:
    """The initial state of the paper's Section 4, at rest: gamma(p,0) = gamma_tip_initial*p/s,
    alpha(p,0) = alpha_tip_initial*p/s, theta(0) = theta_initial (units: :data:`INITIAL_TABLE`)."""

    theta_initial: float = math.pi / 3 + 0.1
    theta_dot_initial: float = 0.0
    gamma_tip_initial: float = 0.5
    alpha_tip_initial: float = 0.5

    def validate(self) -> None:
        """Raise ValueError naming the first entry that is not a finite number."""
        for field in fields(self):
            _checks.finite(field.name, getattr(self, field.name))


def paper_disturbances(t: float) -> tuple[float, float, float]:
    """The paper's disturbances (d1 [N], d2 [N.m], d3 [N.m]) at time t [s]:
    d1 = d2 = (sin(10 pi t) + cos(3 pi t))/4, d3 = cos(3 pi t)."""
    c3 = math.cos(3.0 * math.pi * t)
    d12 = 0.25 * (math.sin(10.0 * math.pi * t) + c3)
    return d12, d12, c3


def validate_cells(n_cells) -> int:
    """``n_cells`` as an int in [2, MAX_CELLS]; ValueError naming it otherwise."""
    message = (f"n_cells = {n_cells!r} is out of range: must be an integer in "
               f"[2, {MAX_CELLS}] (number of cells of the spatial grid)")
    if isinstance(n_cells, bool):
        raise ValueError(message)
    try:
        n = int(n_cells)
    except (TypeError, ValueError, OverflowError):
        raise ValueError(message) from None
    if n != n_cells or not (2 <= n <= MAX_CELLS):
        raise ValueError(message)
    return n

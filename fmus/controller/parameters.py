"""The controllers' parameters: gains, design model and the laws' arguments (paper Section 4).

The dataclasses and constants here are the one source of the paper's values in the controller
block: the FMUs declare their parameters from their defaults and from the description tables
below (unit and description with the paper's symbol of each), and the names are the FMU
parameter names (a per-channel triple ``phi`` is the FMU's ``phi[1]``..``phi[3]``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .. import _checks
from .. import interface as _interface

#: the units of the three channels (tip force, tip moment, hub torque): fmus/interface.py
CHANNEL_UNITS: tuple[str, ...] = tuple(unit for _, unit, _ in _interface.CHANNELS)

#: the allowed texts of the messages ("allowed range" as the FMU's min/max state it)
NONNEGATIVE = " (allowed range [0, inf))"
POSITIVE = " (allowed range (0, inf))"
ANY_FINITE = "a finite real number (allowed range (-inf, inf))"

#: name -> (unit, description) of the scalar gains (ControllerGains fields; finite, >= 0)
GAIN_TABLE: dict[str, tuple[str, str]] = {
    "k": ("N.s/m", "gain k on varpi1 (tip force channel)"),
    "k1": ("N.m.s", "gain k1 on varpi2 (tip moment channel)"),
    "k2": ("N.m.s", "gain k2 on varpi3 (hub channel)"),
    "k3": ("N.m", "gain k3 on the hub angle error e = theta - theta_d, per rad"),
    "k4": ("N.m.s", "gain k4 on the hub rate theta_t, per rad"),
}

#: name -> (units of channels 1..3, description of channel {i}, minimum) of the per-channel
#: parameters: ControllerGains' triples (finite, >= 0) and the initial estimates (finite)
CHANNEL_TABLE: dict[str, tuple[tuple[str, ...], str, float | None]] = {
    "phi": (("1/s",) * 3, "leakage phi_{i} of the adaptive law (34) (>= 0)", 0.0),
    "varphi": (("1/s",) * 3, "leakage varphi_{i} of the adaptive law (35) (>= 0)", 0.0),
    "varrho": (CHANNEL_UNITS, "disturbance bound varrho_{i} of the sgn term (>= 0)", 0.0),
    "qhat_initial": (("1",) * 3, "initial estimate qhat_{i}(0) of 1/varsigma_{i}", None),
    "Qhat_initial": (CHANNEL_UNITS, "initial estimate Qhat_{i}m(0) of the composite-disturbance "
                                    "bound", None),
}

#: name -> (unit, description) of the design values (DesignModel fields; finite, > 0)
DESIGN_TABLE: dict[str, tuple[str, str]] = {
    "omega": ("1", "design value of the backlash slope omega"),
    "K": ("N", "design value of the shear stiffness K"),
    "M": ("kg", "design value of the tip payload mass M"),
    "EI": ("N.m2", "design value of the bending stiffness EI"),
    "J": ("kg.m2", "design value of the tip payload inertia J"),
    "I_h": ("kg.m2", "design value of the hub inertia I_h"),
    "arm_length": ("m", "design value of the arm length s (x_t(s) = s*theta_t + gamma_t(s) "
                        "when rates are estimated)"),
}

#: (unit, description) of the desired hub angle theta_d
THETA_D_ENTRY = ("rad", "desired hub angle theta_d")

#: Desired hub angle theta_d of the paper's scenario [rad].
THETA_D_DEFAULT = math.pi / 3

#: Initial estimates of the paper's Section 4: qhat_i(0) = 1 (no fault assumed) [1],
#: Qhat_im(0) = 0 [N, N.m, N.m].
QHAT_INITIAL_DEFAULT = (1.0, 1.0, 1.0)
QHAT_BOUND_INITIAL_DEFAULT = (0.0, 0.0, 0.0)

#: the derivative modes of Remark 3 (0: measured rates, 1, 2: backward differences)
DERIVATIVE_MODES = (0, 1, 2)


def nonnegative(name: str, value) -> float:
    """``value`` as a float; ValueError unless finite and >= 0."""
    return _checks.nonnegative(name, value, NONNEGATIVE)


def positive(name: str, value) -> float:
    """``value`` as a float; ValueError unless finite and > 0."""
    return _checks.positive(name, value, POSITIVE)


def finite(name: str, value) -> float:
    """``value`` as a float; ValueError unless finite."""
    return _checks.finite(name, value, ANY_FINITE)


@dataclass(frozen=True, slots=True)
class ControllerGains:
    """Gains of both laws (paper Section 4 defaults; units: GAIN_TABLE, CHANNEL_TABLE).  All
    must be finite and >= 0.

    k, k1, k2, k3, k4: feedback gains (units make each term a force/moment).
    phi, varphi: per-channel leakage rates of the adaptive laws (34), (35) (AdaptiveFTC only).
    varrho: per-channel disturbance bounds of the baseline's sgn term (BaselineController only).
    """

    k: float = 30.0
    k1: float = 55.0
    k2: float = 150.0
    k3: float = 300.0
    k4: float = 1.0
    phi: tuple[float, float, float] = (0.001, 0.001, 0.001)
    varphi: tuple[float, float, float] = (0.001, 0.001, 0.001)
    varrho: tuple[float, float, float] = (0.5, 0.5, 1.0)

    def __post_init__(self):
        self.validate()

    def validate(self) -> None:
        """Raise ValueError naming the first bad parameter; normalises values to floats."""
        for name in GAIN_TABLE:
            object.__setattr__(self, name, nonnegative(name, getattr(self, name)))
        for name in ("phi", "varphi", "varrho"):
            object.__setattr__(self, name, _checks.triple(name, getattr(self, name), nonnegative))


@dataclass(frozen=True, slots=True)
class DesignModel:
    """The controller's own copies of the plant/actuator values (defaults = the paper's plant
    and actuator slope; units: DESIGN_TABLE).

    They may differ from the plant's to study model mismatch.  All must be finite and > 0.
    arm_length (s) is used only for x_tip_dot = s*theta_dot + gamma_tip_dot in derivative
    modes 1, 2.
    """

    omega: float = 1.5
    K: float = 2.0
    M: float = 2.0
    EI: float = 10.0
    J: float = 0.1
    I_h: float = 1.0
    arm_length: float = 1.0

    def __post_init__(self):
        self.validate()

    def validate(self) -> None:
        """Raise ValueError naming the first bad parameter; normalises values to floats."""
        for name in DESIGN_TABLE:
            object.__setattr__(self, name, positive(name, getattr(self, name)))

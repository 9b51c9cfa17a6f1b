"""Control-law core of the two boundary controllers of the flexible Timoshenko arm.

Paper: Zhao, Liu, He, Hong, Li, "Boundary adaptive fault-tolerant control for a flexible
Timoshenko arm with backlash-like hysteresis", Automatica 2021.  Binding spec: fmus/controller/README.md.

* ``AdaptiveFTCLaw``: the proposed boundary adaptive fault-tolerant control, eqs (28)-(35).
* ``BaselineLaw``: the comparison law of He et al. 2018, eqs (67)-(69), no adaptive state.

Paper symbols, said once here (field and variable names below use them):

* ``varpi_i``   auxiliary (sliding-type) signals of eqs (28)-(29), i = 1, 2, 3;
* ``k, k1..k4`` feedback gains (``k`` on varpi1, ``k1`` on varpi2, ``k2`` on varpi3,
  ``k3`` on the hub angle error e, ``k4`` on the hub rate theta_t);
* ``qhat_i``    estimate of q_i = 1/varsigma_i, the inverse actuator effectiveness [1];
* ``Qhat_im``   estimate of the bound Q_im of the composite disturbance Q_i [N, N.m, N.m];
* ``phi_i``, ``varphi_i``  sigma-modification (leakage) rates of the adaptive laws (34), (35)
  [1/s];
* ``varrho_i``  disturbance bounds of the baseline's switching term [N, N.m, N.m];
* ``omega``     slope of the actuator's backlash [1] (design value, the controller's copy).

Co-simulation protocol (what the FMU adapter does):

* at a communication point t_k the master sets the measurements and reads the commands:
  ``evaluate(t_k, m)`` returns them from the measurements and the CURRENT state; pure;
* ``do_step(t_k, H, m)`` advances the state from t_k to t_k + H with the measurements held at
  their t_k values (zero-order hold), and (derivative modes 1, 2) commits the position sample
  of t_k to the backward-difference estimator;
* ``get_state`` / ``set_state`` give an exact rollback as a flat list of floats.

Hot path: these are 3-channel scalar formulas, written in plain Python float math (faster
than numpy for this size; per-call costs are in README.md).
"""

from __future__ import annotations

import math
from typing import Sequence

from .. import _checks
from .. import interface as _interface
from .derivatives import BackwardDifferenceEstimator
from .parameters import (ANY_FINITE, DERIVATIVE_MODES, QHAT_BOUND_INITIAL_DEFAULT,
                         QHAT_INITIAL_DEFAULT, THETA_D_DEFAULT, ControllerGains, DesignModel,
                         finite, positive)

__all__ = [
    "MEASUREMENT_NAMES",
    "POSITION_NAMES",
    "THETA_D_DEFAULT",
    "QHAT_INITIAL_DEFAULT",
    "QHAT_BOUND_INITIAL_DEFAULT",
    "RK4_MAX_LEAKAGE_STEP",
    "MAX_SUBSTEPS",
    "ControllerGains",
    "DesignModel",
    "BackwardDifferenceEstimator",
    "sliding_variables",
    "model_based_terms",
    "auxiliary_function",
    "adaptive_law_rates",
    "AdaptiveFTCLaw",
    "BaselineLaw",
]

#: Plant outputs the controllers read, in this order: the published interface
#: (fmus/interface.py, with their units).
MEASUREMENT_NAMES: tuple[str, ...] = _interface.MEASUREMENT_NAMES

#: The position signals whose rates the controller estimates itself in derivative modes 1, 2.
POSITION_NAMES: tuple[str, ...] = (
    "theta",
    "gamma_tip",
    "gamma_slope_tip",
    "alpha_tip",
    "alpha_slope_tip",
)

# indices into MEASUREMENT_NAMES
_THETA, _THETA_DOT, _GAMMA, _GAMMA_DOT, _GAMMA_SLOPE, _GAMMA_SLOPE_DOT = range(6)
_ALPHA, _ALPHA_DOT, _ALPHA_SLOPE, _ALPHA_SLOPE_DOT, _X_TIP_DOT = range(6, 11)

#: Accuracy bound of the RK4 update of the adaptive states: a sub-step h satisfies
#: h * max_i(phi_i, varphi_i) <= this (see ``AdaptiveFTCLaw.substep_count``).
RK4_MAX_LEAKAGE_STEP = 0.1

#: Most RK4 sub-steps one do_step may take (about 0.3 s of work here): a larger step is
#: refused, so that one call cannot run for minutes where Ctrl-C cannot reach it.
MAX_SUBSTEPS = 100_000

_ADAPTIVE_STATE_NAMES = ("qhat[1]", "qhat[2]", "qhat[3]", "Qhat[1]", "Qhat[2]", "Qhat[3]")


# ----------------------------------------------------------------------------------------
# the formulas both laws share
# ----------------------------------------------------------------------------------------
def sliding_variables(m: Sequence[float], theta_d: float) -> tuple[float, float, float]:
    """varpi1..3 of eqs (28)-(29) from the measurements ``m`` (MEASUREMENT_NAMES order).

    varpi1 = x_t(s) - alpha(s) + gamma'(s) [m/s]; varpi2 = alpha_t(s) + alpha'(s) [1/s];
    varpi3 = e + theta_t with e = theta - theta_d [rad/s].
    """
    e = m[_THETA] - theta_d
    return (
        m[_X_TIP_DOT] - m[_ALPHA] + m[_GAMMA_SLOPE],
        m[_ALPHA_DOT] + m[_ALPHA_SLOPE],
        e + m[_THETA_DOT],
    )


def model_based_terms(
    m: Sequence[float],
    theta_d: float,
    varpi: Sequence[float],
    gains: ControllerGains,
    design: DesignModel,
) -> tuple[float, float, float]:
    """The model-based part of the brackets of eqs (31)-(33), identical to (67)-(69) without
    their sgn term [N, N.m, N.m]:

    b1 = -K[alpha(s) - gamma'(s)] + M[alpha_t(s) - gamma_t'(s)] - k varpi1
    b2 = -k1 varpi2 + EI alpha'(s) - J alpha_t'(s)
    b3 = -k2 varpi3 - k3 e - I_h theta_t - k4 theta_t
    """
    e = m[_THETA] - theta_d
    theta_dot = m[_THETA_DOT]
    return (
        -design.K * (m[_ALPHA] - m[_GAMMA_SLOPE])
        + design.M * (m[_ALPHA_DOT] - m[_GAMMA_SLOPE_DOT])
        - gains.k * varpi[0],
        -gains.k1 * varpi[1] + design.EI * m[_ALPHA_SLOPE] - design.J * m[_ALPHA_SLOPE_DOT],
        -gains.k2 * varpi[2] - gains.k3 * e - design.I_h * theta_dot - gains.k4 * theta_dot,
    )


def auxiliary_function(
    bracket_i: float, tanh_varpi_i: float, Qhat_im: float, omega: float
) -> float:
    """f_i of eqs (31)-(33): (b_i - tanh(varpi_i) Qhat_im) / omega, with b_i from
    ``model_based_terms`` and ``tanh_varpi_i`` = tanh(varpi_i) computed once by the caller."""
    return (bracket_i - tanh_varpi_i * Qhat_im) / omega


def adaptive_law_rates(
    qhat_i: float,
    Qhat_im: float,
    varpi_i: float,
    tanh_varpi_i: float,
    bracket_i: float,
    omega: float,
    phi_i: float,
    varphi_i: float,
) -> tuple[float, float]:
    """(d qhat_i/dt, d Qhat_im/dt) of eqs (34)-(35) at held measurements
    (``tanh_varpi_i`` = tanh(varpi_i), ``bracket_i`` = b_i of ``model_based_terms``).

    (34) d qhat_i/dt  = -varpi_i omega f_i - phi_i qhat_i
    (35) d Qhat_im/dt = varpi_i tanh(varpi_i) - varphi_i Qhat_im   (varphi_i; the
         paper prints phi_i in (35), a typo: varphi_i is listed among its parameters)
    """
    f_i = auxiliary_function(bracket_i, tanh_varpi_i, Qhat_im, omega)
    return (
        -varpi_i * omega * f_i - phi_i * qhat_i,
        varpi_i * tanh_varpi_i - varphi_i * Qhat_im,
    )


def _sgn(x: float) -> float:
    """numpy.sign convention: -1, 0 or 1 (sgn(0) = 0)."""
    return float((x > 0.0) - (x < 0.0))


# ----------------------------------------------------------------------------------------
# the laws
# ----------------------------------------------------------------------------------------
class _BoundaryLaw:
    """What both laws share: parameters, measurement checks, derivative mode (Remark 3)."""

    def __init__(self, gains, design, theta_d, derivative_mode):
        if gains is None:
            gains = ControllerGains()
        if design is None:
            design = DesignModel()
        if not isinstance(gains, ControllerGains):
            raise ValueError(f"gains = {gains!r} must be a ControllerGains")
        if not isinstance(design, DesignModel):
            raise ValueError(f"design = {design!r} must be a DesignModel")
        gains.validate()
        design.validate()
        if isinstance(derivative_mode, bool) or derivative_mode not in DERIVATIVE_MODES:
            raise ValueError(
                f"derivative_mode = {derivative_mode!r} is outside the allowed range {{0, 1, 2}}"
                " (0: measured rates, 1: first-order, 2: second-order backward differences)"
            )
        self.gains = gains
        self.design = design
        self.theta_d = finite("theta_d", theta_d)
        self.derivative_mode = int(derivative_mode)
        self._cache_key = None
        self._cache = None
        self._estimator = (
            BackwardDifferenceEstimator(self.derivative_mode, len(POSITION_NAMES))
            if self.derivative_mode
            else None
        )

    def _effective_measurements(self, t, measurements):
        """(checked measurements with rates estimated in modes 1/2, positions or None)."""
        t = float(t)
        if not math.isfinite(t):
            finite("t", t)
        m = _checks.finite_vector(MEASUREMENT_NAMES, measurements, "measurement", ANY_FINITE)
        est = self._estimator
        if est is None:
            return t, m, None
        positions = [m[_THETA], m[_GAMMA], m[_GAMMA_SLOPE], m[_ALPHA], m[_ALPHA_SLOPE]]
        theta_dot, gamma_dot, gamma_slope_dot, alpha_dot, alpha_slope_dot = est.estimate(
            t, positions
        )
        m[_THETA_DOT] = theta_dot
        m[_GAMMA_DOT] = gamma_dot
        m[_GAMMA_SLOPE_DOT] = gamma_slope_dot
        m[_ALPHA_DOT] = alpha_dot
        m[_ALPHA_SLOPE_DOT] = alpha_slope_dot
        m[_X_TIP_DOT] = self.design.arm_length * theta_dot + gamma_dot
        return t, m, positions

    def _evaluated(self, t, measurements):
        """(t, m, positions, varpi, bracket) at ``t`` for ``measurements``, cached: within one
        communication step the commands are read and the state advanced at the same inputs."""
        key = (t, *measurements)
        if key == self._cache_key:
            return self._cache
        t, m, positions = self._effective_measurements(t, measurements)
        varpi, bracket = self._terms(m)
        self._cache = (t, m, positions, varpi, bracket)
        self._cache_key = key
        return self._cache

    def _terms(self, m):
        varpi = sliding_variables(m, self.theta_d)
        return varpi, model_based_terms(m, self.theta_d, varpi, self.gains, self.design)

    @staticmethod
    def _check_step(H) -> float:
        if H.__class__ is float and 0.0 < H < math.inf:   # the per-step case, checked inline
            return H
        return positive("H", H)

    def _estimator_state(self) -> list[float]:
        return self._estimator.get_state() if self._estimator is not None else []

    def _estimator_state_size(self) -> int:
        return self._estimator.state_size() if self._estimator is not None else 0

    def _sized_state(self, s: Sequence[float]) -> list[float]:
        """``s`` as a list, checked to have the length get_state() gives in this mode."""
        s = list(s)
        if len(s) != self.state_size():
            raise ValueError(
                f"state: expected {self.state_size()} floats for derivative_mode "
                f"{self.derivative_mode}; got {len(s)}"
            )
        return s


class AdaptiveFTCLaw(_BoundaryLaw):
    """Proposed boundary adaptive fault-tolerant control, eqs (28)-(35).

    Commands u_i = qhat_i f_i [N, N.m, N.m] (30); state (qhat_i, Qhat_im), i = 1..3, updated
    by (34)-(35) with classical RK4 at the measurements held over the step (see do_step).
    Initial estimates (fmus/controller/README.md): qhat_i(0) = 1 (no fault assumed), Qhat_im(0) = 0.
    derivative_mode: 0 uses the measured rates, 1/2 estimates them by backward differences
    of the positions (Remark 3; ``BackwardDifferenceEstimator``).
    """

    def __init__(
        self,
        gains: ControllerGains | None = None,
        design: DesignModel | None = None,
        theta_d: float = THETA_D_DEFAULT,
        qhat_initial: Sequence[float] = QHAT_INITIAL_DEFAULT,
        Qhat_initial: Sequence[float] = QHAT_BOUND_INITIAL_DEFAULT,
        derivative_mode: int = 0,
    ):
        super().__init__(gains, design, theta_d, derivative_mode)
        self._qhat = list(_checks.triple("qhat_initial", qhat_initial, finite))
        self._Qhat = list(_checks.triple("Qhat_initial", Qhat_initial, finite))
        self._max_leakage = max(self.gains.phi + self.gains.varphi)

    @property
    def qhat(self) -> list[float]:
        """Current estimates qhat_1..3 of 1/varsigma_i [1] (a copy)."""
        return list(self._qhat)

    @property
    def Qhat(self) -> list[float]:
        """Current estimates Qhat_1m..3m of the composite-disturbance bounds (a copy)."""
        return list(self._Qhat)

    def evaluate(self, t: float, measurements: Sequence[float]) -> tuple[list[float], list[float]]:
        """(commands u_1..3, varpi_1..3) at time t [s] from the measurements (in
        MEASUREMENT_NAMES order; rate entries ignored in modes 1/2) and the current state;
        pure."""
        _, _, _, varpi, bracket = self._evaluated(t, measurements)
        omega = self.design.omega
        qhat, Qhat = self._qhat, self._Qhat
        commands = [
            qhat[i] * auxiliary_function(bracket[i], math.tanh(varpi[i]), Qhat[i], omega)
            for i in range(3)
        ]
        return commands, list(varpi)

    def substep_count(self, H: float) -> int:
        """Number of equal RK4 sub-steps do_step uses for a step H [s]:
        ceil(H * max_i(phi_i, varphi_i) / RK4_MAX_LEAKAGE_STEP), at least 1.

        With the measurements held, (34)-(35) are linear with eigenvalues -phi_i, -varphi_i;
        RK4 is stable for h*lambda < 2.78, and h*lambda <= 0.1 keeps its relative error per
        unit time below ~1e-6.  With the paper's 0.001 this allows H up to 100 s.
        Raises ValueError if that needs more than :data:`MAX_SUBSTEPS`.
        """
        x = self._check_step(H) * self._max_leakage / RK4_MAX_LEAKAGE_STEP
        if x > MAX_SUBSTEPS:
            needed = math.ceil(x) if math.isfinite(x) else x
            largest = MAX_SUBSTEPS * RK4_MAX_LEAKAGE_STEP / self._max_leakage
            raise ValueError(f"H = {H!r} s is out of range: the adaptive law (largest rate "
                             f"max(phi, varphi) = {self._max_leakage!r} 1/s) needs {needed} RK4 "
                             f"sub-steps, more than the {MAX_SUBSTEPS} allowed per step "
                             f"(MAX_SUBSTEPS); use a communication step <= {largest:.6g} s")
        return max(1, math.ceil(x))

    def do_step(self, t: float, H: float, measurements: Sequence[float]) -> None:
        """Advance (qhat, Qhat) from t to t + H [s] with the measurements held at their values
        at t (zero-order hold) by classical RK4 (order 4) in ``substep_count(H)`` equal
        sub-steps; in modes 1/2 then hold the position sample of t."""
        H = self._check_step(H)
        n = self.substep_count(H)  # before anything changes: a refused step leaves no trace
        t, _, positions, varpi, bracket = self._evaluated(t, measurements)
        h = H / n
        half = 0.5 * h
        sixth = h / 6.0
        omega = self.design.omega
        phi, varphi = self.gains.phi, self.gains.varphi
        rates = adaptive_law_rates
        for i in range(3):
            q, Q = self._qhat[i], self._Qhat[i]
            w, b, ph, vph = varpi[i], bracket[i], phi[i], varphi[i]
            th = math.tanh(w)
            for _ in range(n):
                dq1, dQ1 = rates(q, Q, w, th, b, omega, ph, vph)
                dq2, dQ2 = rates(q + half * dq1, Q + half * dQ1, w, th, b, omega, ph, vph)
                dq3, dQ3 = rates(q + half * dq2, Q + half * dQ2, w, th, b, omega, ph, vph)
                dq4, dQ4 = rates(q + h * dq3, Q + h * dQ3, w, th, b, omega, ph, vph)
                q += sixth * (dq1 + 2.0 * dq2 + 2.0 * dq3 + dq4)
                Q += sixth * (dQ1 + 2.0 * dQ2 + 2.0 * dQ3 + dQ4)
            self._qhat[i], self._Qhat[i] = q, Q
        if positions is not None:
            self._estimator.commit(t, positions)
            self._cache_key = None  # the held samples changed

    def state_size(self) -> int:
        """Length of get_state(): 6 (+ 1 + order*6 held-sample floats in modes 1/2)."""
        return 6 + self._estimator_state_size()

    def get_state(self) -> list[float]:
        """Flat list [qhat_1..3, Qhat_1m..3m, estimator state...] for exact rollback."""
        return self._qhat + self._Qhat + self._estimator_state()

    def set_state(self, s: Sequence[float]) -> None:
        """Restore a list from get_state() exactly (same derivative mode)."""
        s = self._sized_state(s)
        self._cache_key = None
        adaptive = _checks.finite_vector(_ADAPTIVE_STATE_NAMES, s[:6], "state", ANY_FINITE)
        qhat, Qhat = adaptive[:3], adaptive[3:]
        if self._estimator is not None:
            self._estimator.set_state(s[6:])
        self._qhat, self._Qhat = qhat, Qhat


class BaselineLaw(_BoundaryLaw):
    """Comparison law of He et al. 2018, eqs (67)-(69), driving the actuator directly:

    u_i = b_i - sgn(varpi_i) varrho_i [N, N.m, N.m] (b_i the shared model-based terms,
    sgn(0) = 0).  No adaptive state; in modes 1/2 the held samples are its state.
    Uses gains k..k4 and varrho; ignores phi, varphi and design.omega.
    """

    def __init__(
        self,
        gains: ControllerGains | None = None,
        design: DesignModel | None = None,
        theta_d: float = THETA_D_DEFAULT,
        derivative_mode: int = 0,
    ):
        super().__init__(gains, design, theta_d, derivative_mode)

    def evaluate(self, t: float, measurements: Sequence[float]) -> tuple[list[float], list[float]]:
        """(commands u_1..3, varpi_1..3) at time t [s]; pure."""
        _, _, _, varpi, bracket = self._evaluated(t, measurements)
        varrho = self.gains.varrho
        commands = [bracket[i] - _sgn(varpi[i]) * varrho[i] for i in range(3)]
        return commands, list(varpi)

    def do_step(self, t: float, H: float, measurements: Sequence[float]) -> None:
        """Nothing to integrate; in modes 1/2 hold the position sample of t."""
        self._check_step(H)
        t, _, positions, _, _ = self._evaluated(t, measurements)
        if positions is not None:
            self._estimator.commit(t, positions)
            self._cache_key = None  # the held samples changed

    def state_size(self) -> int:
        """Length of get_state(): 0 in mode 0, 1 + order*6 in modes 1/2."""
        return self._estimator_state_size()

    def get_state(self) -> list[float]:
        """Flat list of the estimator's state (empty in mode 0)."""
        return self._estimator_state()

    def set_state(self, s: Sequence[float]) -> None:
        """Restore a list from get_state() exactly."""
        s = self._sized_state(s)
        self._cache_key = None
        if self._estimator is not None:
            self._estimator.set_state(s)

"""Physics core of the flexible Timoshenko arm (paper eqs 1-6; model in fmus/plant/README.md).

Plain numpy; no FMI code here (the FMU adapter wraps :class:`ArmModel` through the
:class:`PlantCore` protocol).

Model (x = p*theta + gamma is the absolute transverse displacement)::

    rho*x_tt + K*alpha' - K*gamma'' = 0,   I_rho*alpha_tt - K*(gamma' - alpha) - EI*alpha'' = 0
    alpha(0) = gamma(0) = 0
    M*x_tt(s)       = K*alpha(s) - K*gamma'(s) + F1        (F1 = tau1 + d1, tip force)
    J*alpha_tt(s)   = -EI*alpha'(s)             + F2        (F2 = tau2 + d2, tip moment)
    I_h*theta_tt    = K*(gamma(s) - int_0^s alpha) + F3     (F3 = tau3 + d3, hub torque)

:class:`ArmModel` joins two parts along their seam: the spatial discretisation
(:mod:`.discretisation`: masses, stiffness, strains, measurement maps) and the time stepper
(:mod:`.stepper`: velocity Verlet, its stability rule and blow-up detector, and the state).
The parameters, the paper's initial state and disturbances are in :mod:`.parameters`.
"""

from __future__ import annotations

import math
from typing import Callable, Protocol, runtime_checkable

import numpy as np

from .. import _checks
from .discretisation import MEASUREMENT_NAMES, ArmDiscretisation
from .parameters import (DEFAULT_CELLS, INITIAL_TABLE, MAX_CELLS, PARAMETER_TABLE,
                         ArmInitialState, ArmParameters, paper_disturbances, validate_cells)
from .stepper import (DEFAULT_MIN_SUBSTEPS, ENERGY_BALANCE_LIMIT, MAX_SUBSTEPS, STABILITY_SAFETY,
                      ArmDivergedError, VerletStepper, validate_min_substeps)

__all__ = [
    "ArmParameters",
    "ArmInitialState",
    "ArmModel",
    "ArmDivergedError",
    "PlantCore",
    "paper_disturbances",
    "PARAMETER_TABLE",
    "INITIAL_TABLE",
    "DEFAULT_CELLS",
    "MAX_CELLS",
    "MEASUREMENT_NAMES",
    "STABILITY_SAFETY",
    "ENERGY_BALANCE_LIMIT",
    "MAX_SUBSTEPS",
    "DEFAULT_MIN_SUBSTEPS",
]

#: forces(t) -> (F1 [N], F2 [N.m], F3 [N.m]), the total generalised boundary forces tau + d
Forces = Callable[[float], tuple[float, float, float]]


@runtime_checkable
class PlantCore(Protocol):
    """What the plant's FMU adapter needs of a physics core (:class:`ArmModel` is one)."""

    nodes: np.ndarray

    def set_paper_initial_state(self, initial: ArmInitialState = ...) -> None: ...

    def measurement_vector(self, out: np.ndarray) -> None: ...

    def energy(self) -> float: ...

    def boundary_power(self, forces_now: tuple[float, float, float]) -> float: ...

    def profiles(self) -> tuple[np.ndarray, np.ndarray]: ...

    def advance(self, t0: float, H: float, forces: Forces) -> None: ...

    def get_state_vector(self) -> np.ndarray: ...

    def set_state_vector(self, y) -> None: ...


class ArmModel:
    """Semi-discrete Timoshenko arm with a velocity-Verlet time stepper.

    params        the physical parameters (validated here)
    n_cells       the number of cells N of the uniform grid, 2 <= N <= MAX_CELLS
    min_substeps  the fewest Verlet substeps per communication step, 1 <= n <= MAX_SUBSTEPS
                  (advance takes more when the stability rule needs them)

    Attributes: ``nodes`` (node positions p_j = j*s/N [m], shape (N+1,)), ``n_cells`` N,
    ``n_dof`` 2N+1, ``min_substeps``, ``discretisation`` and ``stepper`` (the two parts).
    """

    def __init__(self, params: ArmParameters, n_cells: int = DEFAULT_CELLS,
                 min_substeps: int = DEFAULT_MIN_SUBSTEPS):
        if not isinstance(params, ArmParameters):
            raise ValueError(f"params = {params!r} is out of range: must be an ArmParameters")
        params.validate()
        n_cells = validate_cells(n_cells)
        min_substeps = validate_min_substeps(min_substeps)   # before the costly grid
        self.discretisation = grid = ArmDiscretisation(params, n_cells)
        self.stepper = stepper = VerletStepper(grid, min_substeps)
        self.params = params
        self.min_substeps = stepper.min_substeps
        self.n_cells = grid.n_cells
        self.n_dof = grid.n_dof
        self.nodes = grid.nodes
        self._y, self._q, self._v = stepper.y, stepper.q, stepper.v
        self._measurement_vector = grid.measurement_vector
        # the per-step calls go straight to the stepper (no forwarding call)
        self.advance = stepper.advance
        self.advance_substeps = stepper.advance_substeps
        self.set_paper_initial_state()

    # ------------------------------------------------------------------ discretisation
    def stiffness_matrix(self):
        """K_stiff, the Hessian of V in the coordinates q, as a scipy.sparse CSR matrix."""
        return self.discretisation.stiffness_matrix()

    def mass_diagonal(self) -> np.ndarray:
        """Diagonal of the mass matrix in the coordinates q [kg.m2 for theta/alpha, kg for x]."""
        return self.discretisation.mass.copy()

    def omega_max_bound(self) -> float:
        """Gershgorin upper bound of the largest natural frequency of the discretisation [rad/s]."""
        return math.sqrt(self.discretisation.omega2_bound)

    def potential_energy(self) -> float:
        """Discrete strain energy V [J] = sum_c h*(EI/2 kappa_c^2 + K/2 sigma_c^2)."""
        return self.discretisation.potential_energy(self._q)

    def kinetic_energy(self) -> float:
        """Discrete kinetic energy T [J] = 1/2 sum_i m_i qdot_i^2."""
        return self.discretisation.kinetic_energy(self._v)

    def energy(self) -> float:
        """Discrete total energy E = T + V [J] (the continuum energy E with nodal trapezoid
        quadrature for the inertia terms and midpoint quadrature for the strain terms), summed
        as one: it equals kinetic_energy() + potential_energy() to round-off."""
        return self.discretisation.energy(self._y)

    def boundary_power(self, forces_now) -> float:
        """Power of the boundary forces [W]: x_t(s)*F1 + alpha_t(s)*F2 + theta_t*F3, where
        forces_now = (F1 [N], F2 [N.m], F3 [N.m]) are the total generalised forces tau + d."""
        return self.discretisation.boundary_power(self._v, forces_now)

    def energy_balance(self) -> tuple[float, float]:
        """(E - E0 - W, E0 + sum |dW|) [J] since the last set_state / set_state_vector
        (:meth:`.stepper.VerletStepper.energy_balance`)."""
        return self.stepper.energy_balance()

    # ------------------------------------------------------------------ outputs
    def measurement_vector(self, out: np.ndarray) -> None:
        """Write the 11 boundary measurements (order of MEASUREMENT_NAMES) into ``out``
        (a preallocated float array of shape (11,)): theta [rad], theta_dot [rad/s],
        gamma(s) [m], gamma_t(s) [m/s], gamma'(s) [1], gamma_t'(s) [1/s], alpha(s) [rad],
        alpha_t(s) [rad/s], alpha'(s) [rad/m], alpha_t'(s) [rad/(m.s)], x_t(s) [m/s].
        Tip slopes use the second-order one-sided difference (3w_N - 4w_{N-1} + w_{N-2})/(2h)."""
        self._measurement_vector(self._y, out)

    def measurements(self) -> dict[str, float]:
        """The boundary measurements as a dict (keys MEASUREMENT_NAMES, units as in
        measurement_vector)."""
        out = np.empty(len(MEASUREMENT_NAMES))
        self.measurement_vector(out)
        return dict(zip(MEASUREMENT_NAMES, out.tolist()))

    def profile_vector(self, out: np.ndarray) -> None:
        """Write [gamma_0..gamma_N (m), alpha_0..alpha_N (rad)] into the preallocated array
        ``out`` of shape (2N+2,) (fast path of profiles())."""
        self.discretisation.profile_vector(self._q, out)

    def profiles(self) -> tuple[np.ndarray, np.ndarray]:
        """New arrays (gamma [m], alpha [rad]) at the N+1 nodes (index 0 = clamp = 0)."""
        return self.discretisation.profiles(self._q)

    # ------------------------------------------------------------------ state
    def set_state(self, theta, theta_dot, gamma, alpha, gamma_dot, alpha_dot) -> None:
        """Set the state from the hub angle theta [rad], rate theta_dot [rad/s] and nodal arrays
        (shape (N+1,), index 0 = clamp, must be 0) gamma [m], alpha [rad], gamma_dot [m/s],
        alpha_dot [rad/s]."""
        n = self.n_cells
        th = _checks.finite("theta", theta)
        thd = _checks.finite("theta_dot", theta_dot)
        arrays = []
        for name, arr in (("gamma", gamma), ("alpha", alpha),
                          ("gamma_dot", gamma_dot), ("alpha_dot", alpha_dot)):
            a = np.asarray(arr, dtype=float)
            if a.shape != (n + 1,):
                raise ValueError(f"{name} has shape {a.shape}: must have shape ({n + 1},) "
                                 f"(nodal values at p_j = j*s/N, j = 0..{n})")
            if not np.all(np.isfinite(a)):
                raise ValueError(f"{name} contains non-finite values: must be finite")
            if a[0] != 0.0:
                raise _checks.out_of_range(f"{name}[0]", float(a[0]), "0 (clamped end p = 0)")
            arrays.append(a)
        self.discretisation.generalised_coordinates(th, thd, *arrays, self._q, self._v)
        self.stepper.refresh()

    def set_paper_initial_state(self, initial: ArmInitialState = ArmInitialState()) -> None:
        """The paper's initial state (Section 4, default) or another of its shape: gamma =
        gamma_tip_initial*p/s [m], alpha = alpha_tip_initial*p/s [rad], gamma_t = alpha_t = 0,
        theta = theta_initial [rad], theta_t = theta_dot_initial [rad/s]."""
        initial.validate()
        ratio = self.nodes / self.discretisation.length
        zeros = np.zeros(self.n_cells + 1)
        self.set_state(initial.theta_initial, initial.theta_dot_initial,
                       initial.gamma_tip_initial * ratio, initial.alpha_tip_initial * ratio,
                       zeros, zeros)

    def get_state_vector(self) -> np.ndarray:
        """Copy of the full internal state y = [q, qdot] (layout in :mod:`.stepper`).
        The cached quantities (the internal-force acceleration, the boundary velocities) are
        deterministic functions of y and are recomputed by set_state_vector into the same
        buffers, so a restore followed by advance continues bit-identically; the energy
        balance of the blow-up detector restarts from the restored state (E0 = its energy)."""
        return self._y.copy()

    def set_state_vector(self, y) -> None:
        """Restore a state vector obtained from get_state_vector (or any finite y of the same
        layout, shape (2*(2N+1),))."""
        a = np.asarray(y, dtype=float)
        if a.shape != self._y.shape:
            raise ValueError(f"state vector has shape {a.shape}: must have shape {self._y.shape}")
        if not np.all(np.isfinite(a)):
            raise ValueError("state vector contains non-finite values: must be finite")
        self._y[:] = a
        self.stepper.refresh()

    # ------------------------------------------------------------------ dynamics
    def stable_step(self) -> float:
        """Largest Verlet substep used by advance [s]: 0.9 * 2/omega_bound, omega_bound the
        Gershgorin bound of the discretisation's largest natural frequency."""
        return self.stepper.stable_step

    def rhs(self, t: float, y, forces: Forces) -> np.ndarray:
        """Right-hand side f(t, y) of the semi-discrete ODE y' = f(t, y) (same layout as the
        state vector; forces(t) -> (F1 [N], F2 [N.m], F3 [N.m]) total boundary forces)."""
        grid = self.discretisation
        nd = self.n_dof
        y = np.asarray(y, dtype=float)
        out = np.empty(2 * nd)
        out[:nd] = y[nd:]
        acc = out[nd:]
        grid.accel(np.ascontiguousarray(y[:nd]), acc)
        f1, f2, f3 = forces(t)
        acc[0] += f3 * grid.inv_I_h
        acc[grid.i_xN] += f1 * grid.inv_m_xN
        acc[grid.i_aN] += f2 * grid.inv_m_aN
        return out

"""Physics core of the flexible Timoshenko arm (paper eqs 1-6; model in fmus/plant/README.md).

Plain numpy; no FMI code here (the FMU adapter wraps :class:`ArmModel`).

Model (x = p*theta + gamma is the absolute transverse displacement)::

    rho*x_tt + K*alpha' - K*gamma'' = 0,   I_rho*alpha_tt - K*(gamma' - alpha) - EI*alpha'' = 0
    alpha(0) = gamma(0) = 0
    M*x_tt(s)       = K*alpha(s) - K*gamma'(s) + F1        (F1 = tau1 + d1, tip force)
    J*alpha_tt(s)   = -EI*alpha'(s)             + F2        (F2 = tau2 + d2, tip moment)
    I_h*theta_tt    = K*(gamma(s) - int_0^s alpha) + F3     (F3 = tau3 + d3, hub torque)

Discretisation (Lagrangian, derived from a discrete energy; see README.md):
nodes p_j = j*h, h = s/N.  Generalised coordinates

    q = [theta, x_1 .. x_N, alpha_1 .. alpha_N]          (x_j = p_j*theta + gamma_j)

with the clamp gamma_0 = alpha_0 = 0 (x_0 = 0) eliminated.  The mass matrix is diagonal in
these coordinates (nodal trapezoid masses, half a cell lumped into the tip payload)::

    T = 1/2 I_h thetadot^2 + 1/2 sum_j w_j (rho xdot_j^2 + I_rho alphadot_j^2)
        + 1/2 M xdot_N^2 + 1/2 J alphadot_N^2,            w_j = h (j < N), w_N = h/2
    V = sum_cells h [EI/2 kappa_c^2 + K/2 sigma_c^2],
        kappa_c = (alpha_c - alpha_{c-1})/h,
        sigma_c = (gamma_c - gamma_{c-1})/h - (alpha_c + alpha_{c-1})/2

(one-point shear quadrature = the locking-free linear Timoshenko element).  The equations of
motion are m_i qddot_i = -dV/dq_i + generalised boundary forces (F1 on x_N, F2 on alpha_N, F3
on theta); dV/dtheta = -K*(gamma_N - trapezoid(alpha)) reproduces eq. (6) with the trapezoid
rule.  The semi-discrete system conserves the discrete energy E = T + V exactly, and
dE/dt = xdot_N*F1 + alphadot_N*F2 + thetadot*F3, the discrete analogue of the continuum energy identity.

Time integration: velocity (Stormer-) Verlet, explicit because the mass is diagonal,
symplectic, second order.  :meth:`ArmModel.advance` subdivides a communication step into
``ceil(H / stable_step())`` equal substeps; the stable step is ``0.9 * 2 / omega_bound`` where
``omega_bound**2`` is the Gershgorin bound of ``M^-1/2 K_stiff M^-1/2`` (a rigorous upper bound
of the largest squared natural frequency of the discretisation).

State vector layout (``get_state_vector`` / ``set_state_vector`` / ``rhs``), n_dof = 2N+1::

    y = [theta, x_1..x_N, alpha_1..alpha_N, thetadot, xdot_1..xdot_N, alphadot_1..alphadot_N]

Units: SI throughout (m, rad, s, kg, N, N.m).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from .. import interface as _interface

__all__ = [
    "ArmParameters",
    "ArmModel",
    "ArmDivergedError",
    "paper_disturbances",
    "DEFAULT_CELLS",
    "MAX_CELLS",
    "MEASUREMENT_NAMES",
    "STABILITY_SAFETY",
    "ENERGY_BALANCE_LIMIT",
    "MAX_SUBSTEPS",
]

#: Default number of cells N of the spatial grid (h = s/N).
#:
#: Chosen from the convergence study (README.md, "Measured accuracy"): at N = 40 the first six
#: natural frequencies are within 0.23 % of the continuum values (first twelve within 1.3 %);
#: in the paper's free-vibration run (1 s, exact in time) theta and gamma(s) are within 4e-6 rad
#: and 4e-5 m of the grid limit, over the 10 s run with the paper's disturbances within 2.1e-4 rad
#: and 4.9e-4 m (0.1 % of gamma's amplitude).  One 1 ms communication step is a single Verlet
#: substep (stable step 7.1 ms) and costs ~9-10 us.  N = 20 is 4x less accurate for about the
#: same cost; N = 80 is 4x more accurate but ~40 % more expensive per step and doubles the
#: number of profile outputs.  The quantity still visibly off at N = 40 is the 31.12 rad/s mode
#: (30.73 rad/s), which matters for the near-resonance with the 10*pi rad/s disturbance; use
#: N >= 160 if that beat must be reproduced within ~10 %.
DEFAULT_CELLS: int = 40

#: Largest accepted number of cells (memory / time guard; stable step ~ 1/N).
MAX_CELLS: int = 4000

#: Safety factor applied to the Verlet stability limit 2/omega_max.
STABILITY_SAFETY: float = 0.9

#: The blow-up detector of advance: ArmDivergedError when the discrete energy balance
#: |E - E0 - W| exceeds this many times the energy scale E0 + sum |dW| (W the work of the
#: boundary forces since the last set_state, sum |dW| the energy they moved in or out).
#:
#: Why 10 (README.md, "Blow-up detector"): velocity Verlet conserves the modified energy
#: E~ = E - (dt^2/8) |M^-1 K q|_M^2 exactly, up to the boundary work (the trapezoid rule of
#: F.v over the kicks) and a term in F^2 dt^2, and 0 <= E - E~ <= r E with
#: r = (omega_max dt / 2)^2 <= 0.81 at the 0.9 safety factor. So at any stable substep the
#: ratio stays below r/(1 - r) + r <= 5.1, even with all the energy in the highest grid mode
#: (measured 4.2 there, at dt = stable_step()); the limit is twice that. On the paper's, the
#: baseline and the free 10 s runs the ratio is at most 1.9e-5, on random forces (N = 40..1280,
#: substeps up to 0.94 of the stable step) at most 2.6e-3: 4000 times below the limit. Beyond
#: the stability limit E grows geometrically while the scale grows like sqrt(E): at
#: 1.01 x 2/omega_max the detector fires after 64 substeps (the state overflows after 2500),
#: at 3 x after 32 (the first check; overflow after 200).
ENERGY_BALANCE_LIMIT: float = 10.0

#: Most Verlet substeps one advance() may take: a communication step needing more is refused
#: (ValueError naming the count and the stable step) instead of running uninterruptibly, since
#: a host sees Ctrl-C only between doSteps. 10^5 substeps cost ~0.4 s at N = 40 and ~6 s at
#: MAX_CELLS; the paper's 1 ms step needs one substep at N = 40, 15 at MAX_CELLS.
MAX_SUBSTEPS: int = 100_000

#: the energy balance is checked every this many substeps (computing E costs ~2 us at N = 40;
#: the work W is accumulated at every kick)
_BALANCE_CHECK_SUBSTEPS = 32

#: names (and order) of the boundary measurements: the published interface (fmus/interface.py)
MEASUREMENT_NAMES: tuple[str, ...] = _interface.MEASUREMENT_NAMES

# Dense internal-force matrix up to this many degrees of freedom (one BLAS matvec is much
# cheaper than the ~15 numpy calls of the stencil for small N); the stencil beyond.
_DENSE_MAX_DOF = 241

_PARAMETER_DESCRIPTIONS = {
    "EI": "bending stiffness, N.m2",
    "length": "arm length s, m",
    "I_rho": "rotary inertia per unit length, kg.m",
    "J": "tip payload rotary inertia, kg.m2",
    "M": "tip payload mass, kg",
    "rho": "mass per unit length, kg/m",
    "K": "shear stiffness, N",
    "I_h": "hub inertia, kg.m2",
}


class ArmDivergedError(RuntimeError):
    """The arm's time integration blew up: the state became non-finite (numerical blow-up or
    non-finite input forces), or its energy left the balance with the boundary work
    (:data:`ENERGY_BALANCE_LIMIT`)."""


def _check_positive(name: str, value, description: str) -> float:
    """Return ``float(value)`` or raise ValueError naming the parameter, value and range."""
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ValueError(
            f"{name} = {value!r} is out of range: must be a finite number > 0 ({description})"
        ) from None
    if not (number > 0.0) or not math.isfinite(number):
        raise ValueError(
            f"{name} = {number!r} is out of range: must be finite and > 0 ({description})"
        )
    return number


@dataclass(frozen=True)
class ArmParameters:
    """Physical parameters of the arm; defaults are the paper's Section 4.

    Field names that match the paper's symbols are kept as the paper writes them:
    EI [N.m2] bending stiffness, I_rho [kg.m] rotary inertia per unit length, J [kg.m2] tip
    payload rotary inertia, M [kg] tip payload mass, rho [kg/m] mass per unit length, K [N]
    shear stiffness, I_h [kg.m2] hub inertia.  ``length`` [m] is the paper's s.
    """

    EI: float = 10.0
    length: float = 1.0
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
            _check_positive(field.name, getattr(self, field.name),
                            _PARAMETER_DESCRIPTIONS[field.name])


def paper_disturbances(t: float) -> tuple[float, float, float]:
    """The paper's disturbances (d1 [N], d2 [N.m], d3 [N.m]) at time t [s]:
    d1 = d2 = (sin(10 pi t) + cos(3 pi t))/4, d3 = cos(3 pi t)."""
    c3 = math.cos(3.0 * math.pi * t)
    d12 = 0.25 * (math.sin(10.0 * math.pi * t) + c3)
    return d12, d12, c3


def _validate_cells(n_cells) -> int:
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


class ArmModel:
    """Semi-discrete Timoshenko arm with a velocity-Verlet time stepper.

    Parameters
    ----------
    params : ArmParameters
        Physical parameters (validated here).
    n_cells : int
        Number of cells N of the uniform grid, 2 <= N <= MAX_CELLS.

    Attributes
    ----------
    nodes : ndarray, shape (N+1,)
        Node positions p_j = j*s/N [m].
    n_cells : int
        N.
    n_dof : int
        Number of generalised coordinates, 2N+1.
    """

    def __init__(self, params: ArmParameters, n_cells: int = DEFAULT_CELLS):
        if not isinstance(params, ArmParameters):
            raise ValueError(f"params = {params!r} is out of range: must be an ArmParameters")
        params.validate()
        n = _validate_cells(n_cells)
        self.params = params
        self.n_cells = n
        self.n_dof = 2 * n + 1
        self._EI = float(params.EI)
        self._K = float(params.K)
        self._s = float(params.length)
        self._h = self._s / n
        self.nodes = np.arange(n + 1) * self._h
        self.nodes[-1] = self._s
        self.nodes.flags.writeable = False

        h = self._h
        nd = self.n_dof
        # indices of the boundary coordinates
        self._i_theta = 0
        self._i_xN = n
        self._i_aN = 2 * n

        # diagonal mass [kg for x, kg.m2 for theta and alpha]
        mass = np.empty(nd)
        mass[0] = params.I_h
        mass[1:n] = params.rho * h
        mass[n] = 0.5 * params.rho * h + params.M
        mass[n + 1:2 * n] = params.I_rho * h
        mass[2 * n] = 0.5 * params.I_rho * h + params.J
        self._mass = mass
        self._inv_mass = 1.0 / mass
        # Python floats: the kicks multiply them with floats (numpy scalars are slower)
        self._inv_I_h = 1.0 / float(mass[0])
        self._inv_m_xN = 1.0 / float(mass[n])
        self._inv_m_aN = 1.0 / float(mass[2 * n])

        # stiffness (unique COO triplets) and the stability bound
        rows, cols, vals = self._assemble_stiffness()
        self._K_rows, self._K_cols, self._K_vals = rows, cols, vals
        inv_sqrt_m = 1.0 / np.sqrt(mass)
        row_sums = np.zeros(nd)
        np.add.at(row_sums, rows, np.abs(vals) * inv_sqrt_m[cols])
        self._omega2_bound = float(np.max(row_sums * inv_sqrt_m))
        self._stable_step = STABILITY_SAFETY * 2.0 / math.sqrt(self._omega2_bound)

        # work arrays (state y = [q, v]; q and v are views)
        self._y = np.zeros(2 * nd)
        self._q = self._y[:nd]
        self._v = self._y[nd:]
        self._acc = np.zeros(nd)      # cached internal-force acceleration at the current q
        self._tmp = np.zeros(nd)
        self._ones = np.ones(2 * nd)  # y.dot(ones) = sum(y) via BLAS: cheap finiteness check
        # energy balance of the blow-up detector (reset by every set_state*)
        self._energy_reference = 0.0   # E0 [J]
        self._work = 0.0               # W, work of the boundary forces since then [J]
        self._work_moved = 0.0         # sum |dW| over the steps [J]
        self._unchecked_substeps = 0
        self._boundary_velocity = (0.0, 0.0, 0.0)   # (v[0], v[N], v[2N]) as floats, see advance
        self._gam = np.zeros(n + 1)   # nodal gamma, index 0 = clamp
        self._alp = np.zeros(n + 1)   # nodal alpha, index 0 = clamp
        self._sig = np.zeros(n + 1)   # shear strain of cell c at [c-1]; [N] = 0 (padding)
        self._kap = np.zeros(n + 1)   # curvature of cell c at [c-1]; [N] = 0 (padding)
        self._cell = np.zeros(n)
        self._p_inner = np.ascontiguousarray(self.nodes[1:])

        if nd <= _DENSE_MAX_DOF:
            dense = np.zeros((nd, nd))
            dense[rows, cols] = -vals * self._inv_mass[rows]
            self._acc_matrix = dense
            self._accel = self._accel_dense
            self._strain_matrix = self._build_strain_matrix()
            self._strain = np.zeros(2 * n)
        else:
            self._acc_matrix = None
            self._accel = self._accel_stencil
            self._strain_matrix = None

        # linear measurement map: measurement_vector = C @ y
        self._meas_matrix = self._build_measurement_matrix()

        self.set_paper_initial_state()

    # ------------------------------------------------------------------ assembly
    def _assemble_stiffness(self):
        """Unique COO triplets (rows, cols, values) of the stiffness matrix K_stiff in the
        coordinates q (Hessian of V), assembled cell by cell from the strain operators:
        K_stiff = sum_c h*(EI b_c b_c^T + K s_c s_c^T), kappa_c = b_c.q, sigma_c = s_c.q."""
        n, h, EI, K = self.n_cells, self._h, self._EI, self._K
        nd = self.n_dof
        r_list, c_list, v_list = [], [], []
        for c in range(1, n + 1):
            # sigma_c = (x_c - x_{c-1})/h - theta*(p_c - p_{c-1})/h - (a_c + a_{c-1})/2
            dofs = [0, c, n + c]
            s_vec = [-1.0, 1.0 / h, -0.5]
            b_dofs = [n + c]
            b_vec = [1.0 / h]
            if c > 1:
                dofs += [c - 1, n + c - 1]
                s_vec += [-1.0 / h, -0.5]
                b_dofs.append(n + c - 1)
                b_vec.append(-1.0 / h)
            s_arr = np.array(s_vec)
            blk = h * K * np.outer(s_arr, s_arr)
            di = np.array(dofs)
            r_list.append(np.repeat(di, len(di)))
            c_list.append(np.tile(di, len(di)))
            v_list.append(blk.ravel())
            b_arr = np.array(b_vec)
            bi = np.array(b_dofs)
            r_list.append(np.repeat(bi, len(bi)))
            c_list.append(np.tile(bi, len(bi)))
            v_list.append((h * EI * np.outer(b_arr, b_arr)).ravel())
        rows = np.concatenate(r_list)
        cols = np.concatenate(c_list)
        vals = np.concatenate(v_list)
        key = rows * nd + cols
        uniq, inverse = np.unique(key, return_inverse=True)
        summed = np.bincount(inverse, weights=vals)
        return uniq // nd, uniq % nd, summed

    def _build_strain_matrix(self) -> np.ndarray:
        """Dense B (2N x n_dof) with V = |B q|^2 / 2: rows sqrt(h*EI)*kappa_c, sqrt(h*K)*sigma_c."""
        n, h = self.n_cells, self._h
        cells = np.arange(1, n + 1)
        kappa = np.zeros((n, self.n_dof))
        kappa[cells - 1, n + cells] = 1.0 / h
        kappa[cells[1:] - 1, n + cells[1:] - 1] = -1.0 / h
        sigma = np.zeros((n, self.n_dof))
        sigma[:, 0] = -1.0                      # -(p_c - p_{c-1})/h * theta
        sigma[cells - 1, cells] = 1.0 / h
        sigma[cells[1:] - 1, cells[1:] - 1] = -1.0 / h
        sigma[cells - 1, n + cells] = -0.5
        sigma[cells[1:] - 1, n + cells[1:] - 1] = -0.5
        return np.vstack([math.sqrt(h * self._EI) * kappa, math.sqrt(h * self._K) * sigma])

    def stiffness_matrix(self):
        """K_stiff, the Hessian of V in the coordinates q, as a scipy.sparse CSR matrix
        (scipy imported lazily; not used by the time stepper)."""
        import scipy.sparse as sparse
        nd = self.n_dof
        return sparse.csr_matrix((self._K_vals, (self._K_rows, self._K_cols)), shape=(nd, nd))

    def mass_diagonal(self) -> np.ndarray:
        """Diagonal of the mass matrix in the coordinates q [kg.m2 for theta/alpha, kg for x]."""
        return self._mass.copy()

    def omega_max_bound(self) -> float:
        """Gershgorin upper bound of the largest natural frequency of the discretisation [rad/s]."""
        return math.sqrt(self._omega2_bound)

    def _build_measurement_matrix(self) -> np.ndarray:
        n, nd, h, s = self.n_cells, self.n_dof, self._h, self._s
        C = np.zeros((len(MEASUREMENT_NAMES), 2 * nd))

        def slope(row, first, offset, theta_coeff):
            # (3 w_N - 4 w_{N-1} + w_{N-2})/(2h) on w = coordinate - p*theta (x-part) or alpha
            for k, coeff in ((0, 3.0), (1, -4.0), (2, 1.0)):
                j = n - k
                if j >= 1:
                    C[row, offset + first + j - 1] += coeff / (2.0 * h)
            C[row, offset] += theta_coeff  # exact slope of p*theta is theta

        C[0, 0] = 1.0                         # theta
        C[1, nd] = 1.0                        # theta_dot
        C[2, n] = 1.0; C[2, 0] = -s           # gamma_tip = x_N - s*theta
        C[3, nd + n] = 1.0; C[3, nd] = -s     # gamma_tip_dot
        slope(4, 1, 0, -1.0)                  # gamma'(s) = x-stencil - theta
        slope(5, 1, nd, -1.0)                 # gamma_t'(s)
        C[6, 2 * n] = 1.0                     # alpha_tip
        C[7, nd + 2 * n] = 1.0                # alpha_tip_dot
        slope(8, n + 1, 0, 0.0)               # alpha'(s)
        slope(9, n + 1, nd, 0.0)              # alpha_t'(s)
        C[10, nd + n] = 1.0                   # x_tip_dot
        return C

    # ------------------------------------------------------------------ forces
    def _accel_dense(self, q: np.ndarray, out: np.ndarray) -> None:
        """out = M^-1 * (-K_stiff q) with the precomputed dense matrix (small N)."""
        self._acc_matrix.dot(q, out=out)

    def _strains(self, q: np.ndarray) -> None:
        """Fill self._gam, self._alp (nodal) and self._sig, self._kap (per cell) from q."""
        n, h = self.n_cells, self._h
        gam, alp, sig, kap, cell = self._gam, self._alp, self._sig, self._kap, self._cell
        np.multiply(self._p_inner, -q[0], out=gam[1:])
        gam[1:] += q[1:n + 1]
        alp[1:] = q[n + 1:]
        s_ = sig[:n]
        np.subtract(gam[1:], gam[:-1], out=s_)
        s_ *= 1.0 / h
        np.add(alp[1:], alp[:-1], out=cell)
        cell *= 0.5
        s_ -= cell
        k_ = kap[:n]
        np.subtract(alp[1:], alp[:-1], out=k_)
        k_ *= 1.0 / h

    def _accel_stencil(self, q: np.ndarray, out: np.ndarray) -> None:
        """out = M^-1 * (-dV/dq), vectorised stencil (used for large N)."""
        n, h, EI, K = self.n_cells, self._h, self._EI, self._K
        self._strains(q)
        gam, alp, sig, kap = self._gam, self._alp, self._sig, self._kap
        fx = out[1:n + 1]
        fa = out[n + 1:]
        # -dV/dx_j = K*(sigma_{j+1} - sigma_j)    (sigma_{N+1} = 0)
        np.subtract(sig[1:], sig[:-1], out=fx)
        fx *= K
        # -dV/dalpha_j = EI*(kappa_{j+1} - kappa_j) + h*K/2*(sigma_j + sigma_{j+1})
        np.add(sig[1:], sig[:-1], out=fa)
        fa *= 0.5 * h * K
        np.subtract(kap[1:], kap[:-1], out=self._cell)
        self._cell *= EI
        fa += self._cell
        # -dV/dtheta = K*(gamma_N - trapezoid integral of alpha)   (eq. 6)
        out[0] = K * (gam[n] - h * (float(alp[1:n].sum()) + 0.5 * alp[n]))
        out *= self._inv_mass

    def potential_energy(self) -> float:
        """Discrete strain energy V [J] = sum_c h*(EI/2 kappa_c^2 + K/2 sigma_c^2) (computed from
        the cell strains, not from the force operator)."""
        if self._strain_matrix is None:
            return self._potential_energy_stencil()
        strain = self._strain
        self._strain_matrix.dot(self._q, out=strain)
        return 0.5 * float(strain.dot(strain))

    def _potential_energy_stencil(self) -> float:
        self._strains(self._q)
        n, h = self.n_cells, self._h
        sig, kap = self._sig[:n], self._kap[:n]
        return 0.5 * h * (self._EI * float(kap @ kap) + self._K * float(sig @ sig))

    def kinetic_energy(self) -> float:
        """Discrete kinetic energy T [J] = 1/2 sum_i m_i qdot_i^2."""
        tmp = self._tmp
        np.multiply(self._v, self._v, out=tmp)
        return 0.5 * float(tmp.dot(self._mass))

    def energy(self) -> float:
        """Discrete total energy E = T + V [J] (the continuum energy E with nodal trapezoid quadrature for
        the inertia terms and midpoint quadrature for the strain terms)."""
        return self.kinetic_energy() + self.potential_energy()

    def boundary_power(self, forces_now) -> float:
        """Power of the boundary forces [W]: x_t(s)*F1 + alpha_t(s)*F2 + theta_t*F3, where
        forces_now = (F1 [N], F2 [N.m], F3 [N.m]) are the total generalised forces tau + d."""
        f1, f2, f3 = forces_now
        v = self._v
        return float(v[self._i_xN]) * f1 + float(v[self._i_aN]) * f2 + float(v[0]) * f3

    def _energy_from_cache(self) -> float:
        """E = T + V [J] from the cached internal acceleration (V = -q.M acc / 2, as
        acc = -M^-1 K q): two products and two dots, cheaper than energy()."""
        tmp, mass = self._tmp, self._mass
        np.multiply(self._v, mass, out=tmp)
        twice_kinetic = tmp.dot(self._v)
        np.multiply(self._q, mass, out=tmp)
        return 0.5 * float(twice_kinetic - tmp.dot(self._acc))

    def energy_balance(self) -> tuple[float, float]:
        """(E - E0 - W, E0 + sum |dW|) [J] since the last set_state / set_state_vector: the
        mismatch of the discrete energy balance dE/dt = boundary power (W its work, accumulated
        at the Verlet kicks by the trapezoid rule) and the energy scale it is judged against
        (:data:`ENERGY_BALANCE_LIMIT`)."""
        mismatch = self._energy_from_cache() - self._energy_reference - self._work
        return mismatch, self._energy_reference + self._work_moved

    # ------------------------------------------------------------------ state
    def _refresh_cache(self) -> None:
        self._accel(self._q, self._acc)
        v = self._v
        self._boundary_velocity = (v.item(0), v.item(self._i_xN), v.item(self._i_aN))
        self._energy_reference = self._energy_from_cache()
        self._work = self._work_moved = 0.0
        self._unchecked_substeps = 0

    def set_state(self, theta, theta_dot, gamma, alpha, gamma_dot, alpha_dot) -> None:
        """Set the state from the hub angle theta [rad], rate theta_dot [rad/s] and nodal arrays
        (shape (N+1,), index 0 = clamp, must be 0) gamma [m], alpha [rad], gamma_dot [m/s],
        alpha_dot [rad/s]."""
        n = self.n_cells
        th = self._finite_scalar("theta", theta)
        thd = self._finite_scalar("theta_dot", theta_dot)
        arrays = {}
        for name, arr in (("gamma", gamma), ("alpha", alpha),
                          ("gamma_dot", gamma_dot), ("alpha_dot", alpha_dot)):
            a = np.asarray(arr, dtype=float)
            if a.shape != (n + 1,):
                raise ValueError(f"{name} has shape {a.shape}: must have shape ({n + 1},) "
                                 f"(nodal values at p_j = j*s/N, j = 0..{n})")
            if not np.all(np.isfinite(a)):
                raise ValueError(f"{name} contains non-finite values: must be finite")
            if a[0] != 0.0:
                raise ValueError(f"{name}[0] = {float(a[0])!r} is out of range: must be 0 "
                                 f"(clamped end p = 0)")
            arrays[name] = a
        p = self._p_inner
        q, v = self._q, self._v
        q[0] = th
        q[1:n + 1] = p * th + arrays["gamma"][1:]
        q[n + 1:] = arrays["alpha"][1:]
        v[0] = thd
        v[1:n + 1] = p * thd + arrays["gamma_dot"][1:]
        v[n + 1:] = arrays["alpha_dot"][1:]
        self._refresh_cache()

    @staticmethod
    def _finite_scalar(name, value) -> float:
        try:
            x = float(value)
        except (TypeError, ValueError):
            raise ValueError(f"{name} = {value!r} is out of range: must be a finite number") from None
        if not math.isfinite(x):
            raise ValueError(f"{name} = {x!r} is out of range: must be finite")
        return x

    def set_paper_initial_state(self, theta0: float = math.pi / 3 + 0.1, theta_dot0: float = 0.0,
                                gamma_tip0: float = 0.5, alpha_tip0: float = 0.5) -> None:
        """The paper's initial state (Section 4): gamma = gamma_tip0*p/s [m],
        alpha = alpha_tip0*p/s [rad], gamma_t = alpha_t = 0, theta = theta0 [rad],
        theta_t = theta_dot0 [rad/s]."""
        g0 = self._finite_scalar("gamma_tip0", gamma_tip0)
        a0 = self._finite_scalar("alpha_tip0", alpha_tip0)
        ratio = self.nodes / self._s
        zeros = np.zeros(self.n_cells + 1)
        self.set_state(theta0, theta_dot0, g0 * ratio, a0 * ratio, zeros, zeros)

    def get_state_vector(self) -> np.ndarray:
        """Copy of the full internal state y = [q, qdot] (layout in the module docstring).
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
        self._refresh_cache()

    # ------------------------------------------------------------------ dynamics
    def stable_step(self) -> float:
        """Largest Verlet substep used by advance [s]: 0.9 * 2/omega_bound, omega_bound the
        Gershgorin bound of the discretisation's largest natural frequency."""
        return self._stable_step

    def rhs(self, t: float, y, forces) -> np.ndarray:
        """Right-hand side f(t, y) of the semi-discrete ODE y' = f(t, y) (same layout as the
        state vector; forces(t) -> (F1 [N], F2 [N.m], F3 [N.m]) total boundary forces)."""
        nd = self.n_dof
        y = np.asarray(y, dtype=float)
        out = np.empty(2 * nd)
        out[:nd] = y[nd:]
        acc = out[nd:]
        self._accel(np.ascontiguousarray(y[:nd]), acc)
        f1, f2, f3 = forces(t)
        acc[0] += f3 * self._inv_I_h
        acc[self._i_xN] += f1 * self._inv_m_xN
        acc[self._i_aN] += f2 * self._inv_m_aN
        return out

    def advance(self, t0: float, H: float, forces) -> None:
        """Advance the state from t0 to t0 + H [s] with ceil(H / stable_step()) equal velocity-
        Verlet substeps.  forces(t) -> (F1 [N], F2 [N.m], F3 [N.m]), the total generalised
        boundary forces tau + d, is evaluated at every kick time (t0, the substep ends).
        Raises ValueError (nothing advanced) if that needs more than :data:`MAX_SUBSTEPS`
        substeps, ArmDivergedError if the state becomes non-finite or the energy leaves its
        balance with the boundary work (:data:`ENERGY_BALANCE_LIMIT`)."""
        if not math.isfinite(t0):
            raise ValueError(f"t0 = {t0!r} is out of range: must be finite (start time, s)")
        if not (H >= 0.0) or H == math.inf:
            raise ValueError(f"H = {H!r} is out of range: must be finite and >= 0 "
                             f"(communication step, s)")
        if H == 0.0:
            return
        ratio = H / self._stable_step  # may overflow to inf for H near the float maximum
        if ratio > MAX_SUBSTEPS:
            needed = math.ceil(ratio) if math.isfinite(ratio) else ratio
            raise ValueError(f"H = {H!r} s is out of range: it needs {needed} substeps of "
                             f"the stable step {self._stable_step!r} s, more than the "
                             f"{MAX_SUBSTEPS} allowed per step (MAX_SUBSTEPS); use a "
                             f"communication step <= {MAX_SUBSTEPS * self._stable_step:.6g} s")
        self.advance_substeps(t0, H, math.ceil(ratio), forces)

    def advance_substeps(self, t0: float, H: float, n_substeps: int, forces) -> None:
        """Advance from t0 to t0 + H with exactly n_substeps equal Verlet substeps, without the
        stability rule (for convergence studies; advance() is the safe entry point). The
        blow-up detector of advance runs here too: a substep above the stability limit raises
        ArmDivergedError within a few dozen substeps, long before the state overflows."""
        n = n_substeps
        dt = H / n
        hdt = 0.5 * dt
        q, v, acc, tmp = self._q, self._v, self._acc, self._tmp
        accel = self._accel
        iN, iaN = self._i_xN, self._i_aN
        inv_Ih, inv_mx, inv_ma = self._inv_I_h, self._inv_m_xN, self._inv_m_aN
        velocity = v.item
        f1, f2, f3 = forces(t0)
        # boundary velocities (hub, tip x, tip alpha) as floats: the kicks update them one by
        # one, and the energy balance sums the power F.v over the kicks. power * hdt is the
        # work: the trapezoid rule on the full-step velocities (an inner merged kick counts
        # F_k.(v before + v after), twice the full-step velocity's power)
        th, xN, aN = self._boundary_velocity
        power = f1 * xN + f2 * aN + f3 * th
        # first half kick (internal acceleration cached from the previous step)
        np.multiply(acc, hdt, out=tmp)
        v += tmp
        th = velocity(0) + hdt * inv_Ih * f3
        v[0] = th
        xN = velocity(iN) + hdt * inv_mx * f1
        v[iN] = xN
        aN = velocity(iaN) + hdt * inv_ma * f2
        v[iaN] = aN
        for k in range(1, n + 1):
            np.multiply(v, dt, out=tmp)                     # drift
            q += tmp
            accel(q, acc)
            if k < n:
                f1, f2, f3 = forces(t0 + k * dt)
                c = dt                                      # merged half kicks
                power += f1 * xN + f2 * aN + f3 * th
            else:
                f1, f2, f3 = forces(t0 + H)
                c = hdt
            np.multiply(acc, c, out=tmp)
            v += tmp
            th = velocity(0) + c * inv_Ih * f3
            v[0] = th
            xN = velocity(iN) + c * inv_mx * f1
            v[iN] = xN
            aN = velocity(iaN) + c * inv_ma * f2
            v[iaN] = aN
            power += f1 * xN + f2 * aN + f3 * th
        self._boundary_velocity = (th, xN, aN)
        if not math.isfinite(self._y.dot(self._ones)):
            raise ArmDivergedError(
                f"arm state became non-finite (numerical blow-up or non-finite forces) "
                f"during the step from t = {t0!r} s to t = {t0 + H!r} s "
                f"({n} substeps of {dt!r} s; stable step {self._stable_step!r} s)")
        work = hdt * power
        self._work += work
        self._work_moved += abs(work)
        self._unchecked_substeps += n
        if self._unchecked_substeps >= _BALANCE_CHECK_SUBSTEPS:
            self._check_energy_balance(t0, H, dt)

    def _check_energy_balance(self, t0: float, H: float, dt: float) -> None:
        """Raise ArmDivergedError if the energy balance exceeds ENERGY_BALANCE_LIMIT."""
        self._unchecked_substeps = 0
        mismatch, scale = self.energy_balance()
        if abs(mismatch) > ENERGY_BALANCE_LIMIT * scale:
            raise ArmDivergedError(
                f"numerical blow-up of the arm's time integration during the step from "
                f"t = {t0!r} s to t = {t0 + H!r} s: its energy left the balance with the work "
                f"of the boundary forces, |E - E0 - W| = {abs(mismatch):.3g} J > "
                f"{ENERGY_BALANCE_LIMIT:g} x the energy scale E0 + sum|dW| = {scale:.3g} J "
                f"(substeps of {dt!r} s; the stable step is {self._stable_step!r} s)")

    # ------------------------------------------------------------------ outputs
    def measurement_vector(self, out: np.ndarray) -> None:
        """Write the 11 boundary measurements (order of MEASUREMENT_NAMES) into ``out``
        (a preallocated float array of shape (11,)): theta [rad], theta_dot [rad/s],
        gamma(s) [m], gamma_t(s) [m/s], gamma'(s) [1], gamma_t'(s) [1/s], alpha(s) [rad],
        alpha_t(s) [rad/s], alpha'(s) [rad/m], alpha_t'(s) [rad/(m.s)], x_t(s) [m/s].
        Tip slopes use the second-order one-sided difference (3w_N - 4w_{N-1} + w_{N-2})/(2h)."""
        self._meas_matrix.dot(self._y, out=out)

    def measurements(self) -> dict[str, float]:
        """The boundary measurements as a dict (keys MEASUREMENT_NAMES, units as in
        measurement_vector)."""
        out = np.empty(len(MEASUREMENT_NAMES))
        self.measurement_vector(out)
        return dict(zip(MEASUREMENT_NAMES, out.tolist()))

    def profile_vector(self, out: np.ndarray) -> None:
        """Write [gamma_0..gamma_N (m), alpha_0..alpha_N (rad)] into the preallocated array
        ``out`` of shape (2N+2,) (fast path of profiles())."""
        n = self.n_cells
        q = self._q
        out[0] = 0.0
        np.multiply(self._p_inner, -q[0], out=out[1:n + 1])
        out[1:n + 1] += q[1:n + 1]
        out[n + 1] = 0.0
        out[n + 2:] = q[n + 1:]

    def profiles(self) -> tuple[np.ndarray, np.ndarray]:
        """New arrays (gamma [m], alpha [rad]) at the N+1 nodes (index 0 = clamp = 0)."""
        n = self.n_cells
        q = self._q
        gamma = np.zeros(n + 1)
        alpha = np.zeros(n + 1)
        gamma[1:] = q[1:n + 1] - self._p_inner * q[0]
        alpha[1:] = q[n + 1:]
        return gamma, alpha

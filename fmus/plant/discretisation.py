"""The arm's spatial discretisation: masses, stiffness, strains and measurement maps.

Lagrangian, from a discrete energy (model and derivation in README.md). Nodes p_j = j*h,
h = s/N; generalised coordinates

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
dE/dt = xdot_N*F1 + alphadot_N*F2 + thetadot*F3, the discrete analogue of the continuum energy
identity.

Everything here is a function of a given q or v (the state lives in the time stepper,
:mod:`.stepper`); the work arrays are private to the discretisation. Units: SI.
"""

from __future__ import annotations

import math

import numpy as np

from .. import interface as _interface
from .parameters import ArmParameters

#: names (and order) of the boundary measurements: the published interface (fmus/interface.py)
MEASUREMENT_NAMES: tuple[str, ...] = _interface.MEASUREMENT_NAMES

# Dense internal-force matrix up to this many degrees of freedom (one BLAS matvec is much
# cheaper than the ~15 numpy calls of the stencil for small N); the stencil beyond.
_DENSE_MAX_DOF = 241


class ArmDiscretisation:
    """The semi-discrete arm of ``params`` on ``n_cells`` cells (both validated by the caller).

    Attributes: ``nodes`` (N+1 node positions [m], read-only), ``n_cells`` N, ``n_dof`` 2N+1,
    ``mass`` / ``inv_mass`` (the diagonal mass [kg for x, kg.m2 for theta and alpha] and its
    inverse), ``inv_I_h``, ``inv_m_xN``, ``inv_m_aN`` (the boundary coordinates' inverse masses
    as Python floats, which the kicks multiply with floats faster than numpy scalars),
    ``i_xN`` = N, ``i_aN`` = 2N (the tip coordinates' indices), ``omega2_bound`` (Gershgorin
    bound of the largest squared natural frequency [1/s^2]), ``accel(q, out)`` (the internal-force
    acceleration) and ``measurement_matrix`` (measurements = C @ [q, v]).
    """

    def __init__(self, params: ArmParameters, n_cells: int):
        n = n_cells
        self.params = params
        self.n_cells = n
        self.n_dof = nd = 2 * n + 1
        self._EI = float(params.EI)
        self._K = float(params.K)
        self.length = float(params.arm_length)
        self.h = h = self.length / n
        self.nodes = np.arange(n + 1) * h
        self.nodes[-1] = self.length
        self.nodes.flags.writeable = False
        self.i_xN = n
        self.i_aN = 2 * n

        mass = np.empty(nd)
        mass[0] = params.I_h
        mass[1:n] = params.rho * h
        mass[n] = 0.5 * params.rho * h + params.M
        mass[n + 1:2 * n] = params.I_rho * h
        mass[2 * n] = 0.5 * params.I_rho * h + params.J
        self.mass = mass
        self.inv_mass = 1.0 / mass
        self.inv_I_h = 1.0 / float(mass[0])
        self.inv_m_xN = 1.0 / float(mass[n])
        self.inv_m_aN = 1.0 / float(mass[2 * n])

        # stiffness (unique COO triplets) and the stability bound
        rows, cols, vals = self._assemble_stiffness()
        self._K_rows, self._K_cols, self._K_vals = rows, cols, vals
        inv_sqrt_m = 1.0 / np.sqrt(mass)
        row_sums = np.zeros(nd)
        np.add.at(row_sums, rows, np.abs(vals) * inv_sqrt_m[cols])
        self.omega2_bound = float(np.max(row_sums * inv_sqrt_m))

        self._tmp = np.zeros(nd)
        self._gam = np.zeros(n + 1)   # nodal gamma, index 0 = clamp
        self._alp = np.zeros(n + 1)   # nodal alpha, index 0 = clamp
        self._sig = np.zeros(n + 1)   # shear strain of cell c at [c-1]; [N] = 0 (padding)
        self._kap = np.zeros(n + 1)   # curvature of cell c at [c-1]; [N] = 0 (padding)
        self._cell = np.zeros(n)
        self._p_inner = np.ascontiguousarray(self.nodes[1:])

        if nd <= _DENSE_MAX_DOF:
            dense = np.zeros((nd, nd))
            dense[rows, cols] = -vals * self.inv_mass[rows]
            self.acc_matrix = dense
            self.accel = self.accel_dense
            self._strain_matrix = self._build_strain_matrix()
            self._strain = np.zeros(2 * n)
        else:
            self.acc_matrix = None
            self.accel = self.accel_stencil
            self._strain_matrix = None
        self.measurement_matrix = self._build_measurement_matrix()

    # ------------------------------------------------------------------ assembly
    def _assemble_stiffness(self):
        """Unique COO triplets (rows, cols, values) of the stiffness matrix K_stiff in the
        coordinates q (Hessian of V), assembled cell by cell from the strain operators:
        K_stiff = sum_c h*(EI b_c b_c^T + K s_c s_c^T), kappa_c = b_c.q, sigma_c = s_c.q."""
        n, h, EI, K = self.n_cells, self.h, self._EI, self._K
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
            for indices, vector, stiffness in ((dofs, s_vec, K), (b_dofs, b_vec, EI)):
                arr, di = np.array(vector), np.array(indices)
                r_list.append(np.repeat(di, len(di)))
                c_list.append(np.tile(di, len(di)))
                v_list.append((h * stiffness * np.outer(arr, arr)).ravel())
        rows = np.concatenate(r_list)
        cols = np.concatenate(c_list)
        vals = np.concatenate(v_list)
        key = rows * nd + cols
        uniq, inverse = np.unique(key, return_inverse=True)
        summed = np.bincount(inverse, weights=vals)
        return uniq // nd, uniq % nd, summed

    def _build_strain_matrix(self) -> np.ndarray:
        """Dense B (2N x n_dof) with V = |B q|^2 / 2: rows sqrt(h*EI)*kappa_c, sqrt(h*K)*sigma_c."""
        n, h = self.n_cells, self.h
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

    def _build_measurement_matrix(self) -> np.ndarray:
        """C (11 x 2 n_dof): the measurements (MEASUREMENT_NAMES order) = C @ [q, v]."""
        n, nd, h, s = self.n_cells, self.n_dof, self.h, self.length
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

    def stiffness_matrix(self):
        """K_stiff, the Hessian of V in the coordinates q, as a scipy.sparse CSR matrix
        (scipy imported lazily; not used by the time stepper)."""
        import scipy.sparse as sparse
        nd = self.n_dof
        return sparse.csr_matrix((self._K_vals, (self._K_rows, self._K_cols)), shape=(nd, nd))

    # ------------------------------------------------------------------ forces
    def accel_dense(self, q: np.ndarray, out: np.ndarray) -> None:
        """out = M^-1 * (-K_stiff q) with the precomputed dense matrix (small N)."""
        self.acc_matrix.dot(q, out=out)

    def _strains(self, q: np.ndarray) -> None:
        """Fill self._gam, self._alp (nodal) and self._sig, self._kap (per cell) from q."""
        n, h = self.n_cells, self.h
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

    def accel_stencil(self, q: np.ndarray, out: np.ndarray) -> None:
        """out = M^-1 * (-dV/dq), vectorised stencil (used for large N)."""
        n, h, EI, K = self.n_cells, self.h, self._EI, self._K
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
        out *= self.inv_mass

    # ------------------------------------------------------------------ energies
    def potential_energy(self, q: np.ndarray) -> float:
        """Discrete strain energy V [J] = sum_c h*(EI/2 kappa_c^2 + K/2 sigma_c^2) at q (from the
        cell strains, not from the force operator)."""
        if self._strain_matrix is None:
            return self.potential_energy_stencil(q)
        strain = self._strain
        self._strain_matrix.dot(q, out=strain)
        return 0.5 * float(strain.dot(strain))

    def potential_energy_stencil(self, q: np.ndarray) -> float:
        """V [J] at q from the stencil's cell strains (the large-N path of potential_energy)."""
        self._strains(q)
        n, h = self.n_cells, self.h
        sig, kap = self._sig[:n], self._kap[:n]
        return 0.5 * h * (self._EI * float(kap @ kap) + self._K * float(sig @ sig))

    def kinetic_energy(self, v: np.ndarray) -> float:
        """Discrete kinetic energy T [J] = 1/2 sum_i m_i qdot_i^2 at the velocities v."""
        tmp = self._tmp
        np.multiply(v, v, out=tmp)
        return 0.5 * float(tmp.dot(self.mass))

    def boundary_power(self, v: np.ndarray, forces_now) -> float:
        """Power of the boundary forces [W]: x_t(s)*F1 + alpha_t(s)*F2 + theta_t*F3 at the
        velocities v, forces_now = (F1 [N], F2 [N.m], F3 [N.m]) the total forces tau + d."""
        f1, f2, f3 = forces_now
        return float(v[self.i_xN]) * f1 + float(v[self.i_aN]) * f2 + float(v[0]) * f3

    # ------------------------------------------------------------------ profiles
    def profile_vector(self, q: np.ndarray, out: np.ndarray) -> None:
        """Write [gamma_0..gamma_N (m), alpha_0..alpha_N (rad)] at q into ``out`` (shape
        (2N+2,))."""
        n = self.n_cells
        out[0] = 0.0
        np.multiply(self._p_inner, -q[0], out=out[1:n + 1])
        out[1:n + 1] += q[1:n + 1]
        out[n + 1] = 0.0
        out[n + 2:] = q[n + 1:]

    def profiles(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """New arrays (gamma [m], alpha [rad]) at the N+1 nodes at q (index 0 = clamp = 0)."""
        n = self.n_cells
        gamma = np.zeros(n + 1)
        alpha = np.zeros(n + 1)
        gamma[1:] = q[1:n + 1] - self._p_inner * q[0]
        alpha[1:] = q[n + 1:]
        return gamma, alpha

    def generalised_coordinates(self, theta: float, theta_dot: float, gamma, alpha, gamma_dot,
                                alpha_dot, q: np.ndarray, v: np.ndarray) -> None:
        """Write q and v of the hub angle/rate and the nodal arrays (index 0, the clamp,
        left out)."""
        n, p = self.n_cells, self._p_inner
        q[0] = theta
        q[1:n + 1] = p * theta + gamma[1:]
        q[n + 1:] = alpha[1:]
        v[0] = theta_dot
        v[1:n + 1] = p * theta_dot + gamma_dot[1:]
        v[n + 1:] = alpha_dot[1:]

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

No BLAS reaches the state or an output: every sum is in an order the code pins (numpy's
elementwise operations are exactly rounded; ``np.add.reduce`` of a contiguous 1-D float64
array is numpy's pairwise sum; an axis-0 reduce of a C-contiguous (k, m) array, m > 1, adds
the k rows one after another, from 0), so the results do not depend on the CPU's BLAS kernel
and the C core (native/plant/arm_core.c) repeats them bit for bit.
"""

from __future__ import annotations

import math

import numpy as np

from .. import interface as _interface
from .gather import GatherTable
from .parameters import ArmParameters

#: names (and order) of the boundary measurements: the published interface (fmus/interface.py)
MEASUREMENT_NAMES: tuple[str, ...] = _interface.MEASUREMENT_NAMES

# The step's internal force is the banded gather (accel_banded) up to this many degrees of
# freedom (N <= 120: 5 numpy calls against the stencil's ~15), the stencil (accel_stencil)
# beyond (fewer operations per node: 24 us against 40 us at N = 2560). Both pin their sums; the
# C core switches at the same n_dof (ARM_BAND_MAX_DOF). The dense matrix acc_matrix, a
# reference for the tests, is built in the same range.
_BAND_MAX_DOF = 241

#: the internal force of row i = 1..2N (x_j or alpha_j, j = i or i - N) sums BAND_WIDTH terms,
#: its stiffness row's columns theta, x_{j-1}, x_j, x_{j+1}, alpha_{j-1}, alpha_j, alpha_{j+1}
#: in this order (native/plant/arm_core.c: the same table)
BAND_WIDTH = 7
#: a strain row sums STRAIN_WIDTH terms: sigma_c over theta, x_{c-1}, x_c, alpha_{c-1},
#: alpha_c; kappa_c over alpha_{c-1}, alpha_c (then two zero terms)
STRAIN_WIDTH = 5
#: a measurement sums MEASUREMENT_WIDTH terms (a tip slope: w_{N-2}, w_{N-1}, w_N, theta)
MEASUREMENT_WIDTH = 4


class ArmDiscretisation:
    """The semi-discrete arm of ``params`` on ``n_cells`` cells (both validated by the caller).

    Attributes: ``nodes`` (N+1 node positions [m], read-only), ``n_cells`` N, ``n_dof`` 2N+1,
    ``mass`` / ``inv_mass`` (the diagonal mass [kg for x, kg.m2 for theta and alpha] and its
    inverse), ``inv_I_h``, ``inv_m_xN``, ``inv_m_aN`` (the boundary coordinates' inverse masses
    as Python floats, which the kicks multiply with floats faster than numpy scalars),
    ``i_xN`` = N, ``i_aN`` = 2N (the tip coordinates' indices), ``omega2_bound`` (Gershgorin
    bound of the largest squared natural frequency [1/s^2]) and ``accel(q, out)`` (the
    internal-force acceleration: :meth:`accel_banded` for n_dof <= 241, else
    :meth:`accel_stencil`).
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

        if nd <= _BAND_MAX_DOF:
            dense = np.zeros((nd, nd))
            dense[rows, cols] = -vals * self.inv_mass[rows]
            self.acc_matrix = dense
            self.accel = self.accel_banded
        else:
            self.acc_matrix = None
            self.accel = self.accel_stencil
        self._build_gather_tables()

    def _build_gather_tables(self) -> None:
        """The gather tables of the force, the strains, the energy and the measurements, and
        their work arrays."""
        n, nd = self.n_cells, self.n_dof
        self._hub_row, self._band = self._band_tables()
        self._hub_terms = np.zeros(nd)
        self._strain_rows = self._strain_table()
        self._strain = np.zeros(2 * n)
        # E = |z|^2 / 2, z = [sqrt(m_i) v_i, B q]: the kinetic rows (on y), then the strains
        kinetic = GatherTable(np.arange(nd, 2 * nd)[None, :], np.sqrt(self.mass)[None, :])
        self._energy_rows = kinetic.stacked(self._strain_rows)
        self._energy_terms = np.zeros(self._energy_rows.rows)
        self._measurements = self._measurement_table()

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

    def _band_tables(self) -> tuple[np.ndarray, GatherTable]:
        """The internal force M^-1 (-K_stiff q): the hub row (n_dof coefficients; row 0 couples
        to every alpha) and rows 1..2N as a gather table of the BAND_WIDTH order; a term off
        the grid (x_0, alpha_0, x_{N+1}, alpha_{N+1}) has coefficient 0 on column i."""
        n, nd = self.n_cells, self.n_dof
        rows, cols, vals = self._K_rows, self._K_cols, self._K_vals
        coefficient = -vals * self.inv_mass[rows]
        hub_row = np.zeros(nd)
        hub_row[cols[rows == 0]] = coefficient[rows == 0]
        columns = np.tile(np.arange(1, nd), (BAND_WIDTH, 1))
        coefficients = np.zeros((BAND_WIDTH, 2 * n))
        band = rows > 0
        r, c = rows[band], cols[band]
        j = np.where(r <= n, r, r - n)
        term = np.where(c == 0, 0, np.where(c <= n, c - j + 2, c - n - j + 5))
        columns[term, r - 1] = c
        coefficients[term, r - 1] = coefficient[band]
        return hub_row, GatherTable(columns, coefficients)

    def _strain_table(self) -> GatherTable:
        """B q = [sqrt(h EI) kappa_1..kappa_N, sqrt(h K) sigma_1..sigma_N] (V = |B q|^2 / 2) as
        a gather table of the STRAIN_WIDTH order; the terms off the grid (alpha_0, x_0) and
        kappa's padding have coefficient 0 on column 0."""
        n, h = self.n_cells, self.h
        inv_h = 1.0 / h
        bending, shear = math.sqrt(h * self._EI), math.sqrt(h * self._K)
        columns = np.zeros((STRAIN_WIDTH, 2 * n), dtype=np.intp)
        coefficients = np.zeros((STRAIN_WIDTH, 2 * n))
        c = np.arange(1, n + 1)
        inner = c > 1                    # cells with a left node off the clamp
        kappa, sigma = c - 1, n + c - 1  # their rows
        columns[0, kappa[inner]] = n + c[inner] - 1
        coefficients[0, kappa[inner]] = bending * -inv_h
        columns[1, kappa] = n + c
        coefficients[1, kappa] = bending * inv_h
        coefficients[0, sigma] = -shear  # -(p_c - p_{c-1})/h * theta
        columns[1, sigma[inner]] = c[inner] - 1
        coefficients[1, sigma[inner]] = shear * -inv_h
        columns[2, sigma] = c
        coefficients[2, sigma] = shear * inv_h
        columns[3, sigma[inner]] = n + c[inner] - 1
        coefficients[3, sigma[inner]] = shear * -0.5
        columns[4, sigma] = n + c
        coefficients[4, sigma] = shear * -0.5
        return GatherTable(columns, coefficients)

    def _measurement_table(self) -> GatherTable:
        """The measurements (MEASUREMENT_NAMES order) of y = [q, v] as a gather table: theta,
        gamma(s) = x_N - s theta, the tip slopes (3 w_N - 4 w_{N-1} + w_{N-2})/(2h) as
        w_{N-2}/(2h) - 4 w_{N-1}/(2h) + 3 w_N/(2h) (gamma's on x, minus the slope theta of
        p*theta), the tip values, and their rates. At N = 2, w_0 is the clamp's 0: coefficient
        0 (on column 0 or nd)."""
        n, nd, s = self.n_cells, self.n_dof, self.length
        two_h = 2.0 * self.h
        far, mid, tip = (1.0 / two_h if n > 2 else 0.0), -4.0 / two_h, 3.0 / two_h

        def slope(last, rate):   # w = y[rate + ...], w_N at y[rate + last]
            return [(rate + (last - 2 if n > 2 else 0), far), (rate + last - 1, mid), (rate + last, tip)]

        rows = []
        for rate in (0, nd):     # the values, then their rates (interleaved as the names are)
            rows.append([(rate, 1.0)])                                   # theta
            rows.append([(rate + n, 1.0), (rate, -s)])                   # gamma(s)
            rows.append(slope(n, rate) + [(rate, -1.0)])                 # gamma'(s)
            rows.append([(rate + 2 * n, 1.0)])                           # alpha(s)
            rows.append(slope(2 * n, rate))                              # alpha'(s)
        order = [0, 5, 1, 6, 2, 7, 3, 8, 4, 9]                           # theta, theta_dot, ...
        rows = [rows[i] for i in order] + [[(nd + n, 1.0)]]              # x_t(s)
        columns = np.zeros((MEASUREMENT_WIDTH, len(rows)), dtype=np.intp)
        coefficients = np.zeros((MEASUREMENT_WIDTH, len(rows)))
        for i, terms in enumerate(rows):
            for k, (column, coefficient) in enumerate(terms):
                columns[k, i], coefficients[k, i] = column, coefficient
        return GatherTable(columns, coefficients)

    def stiffness_matrix(self):
        """K_stiff, the Hessian of V in the coordinates q, as a scipy.sparse CSR matrix
        (scipy imported lazily; not used by the time stepper)."""
        import scipy.sparse as sparse
        nd = self.n_dof
        return sparse.csr_matrix((self._K_vals, (self._K_rows, self._K_cols)), shape=(nd, nd))

    # ------------------------------------------------------------------ forces
    def accel_banded(self, q: np.ndarray, out: np.ndarray) -> None:
        """out = M^-1 * (-K_stiff q), the step's internal force for n_dof <= 241: the hub row as
        numpy's pairwise sum of its n_dof products, rows 1..2N by the gather tables, each the
        sum of its BAND_WIDTH products in their order (one axis-0 reduce)."""
        terms = self._hub_terms
        np.multiply(self._hub_row, q, terms)
        hub = np.add.reduce(terms)
        self._band.apply(q, out[1:])
        out[0] = hub

    def accel_dense(self, q: np.ndarray, out: np.ndarray) -> None:
        """out = M^-1 * (-K_stiff q) by the dense matrix (N <= 120): a BLAS product, whose
        summation order is the BLAS kernel's (a reference for the tests, not used in a step)."""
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
        """out = M^-1 * (-dV/dq), vectorised stencil of the equations of motion (README.md), the
        step's internal force for n_dof > 241: the force of accel_banded, summed otherwise (the
        trapezoid's sum is numpy's pairwise sum)."""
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
        cell strains B q of the strain table, not from the force operator): |B q|^2 / 2, numpy's
        pairwise sum of the squares."""
        strain = self._strain
        self._strain_rows.apply(q, strain)
        strain *= strain
        return 0.5 * float(np.add.reduce(strain))

    def energy(self, y: np.ndarray) -> float:
        """Discrete total energy E = T + V [J] of the state y = [q, v], in one gather:
        |z|^2 / 2 with z = [sqrt(m_i) v_i, B q] (numpy's pairwise sum of the squares)."""
        terms = self._energy_terms
        self._energy_rows.apply(y, terms)
        terms *= terms
        return 0.5 * float(np.add.reduce(terms))

    def potential_energy_stencil(self, q: np.ndarray) -> float:
        """V [J] at q from the stencil's cell strains, summed by BLAS (a reference for the tests)."""
        self._strains(q)
        n, h = self.n_cells, self.h
        sig, kap = self._sig[:n], self._kap[:n]
        return 0.5 * h * (self._EI * float(kap @ kap) + self._K * float(sig @ sig))

    def kinetic_energy(self, v: np.ndarray) -> float:
        """Discrete kinetic energy T [J] = 1/2 sum_i m_i qdot_i^2 at the velocities v (numpy's
        pairwise sum of (v_i v_i) m_i)."""
        tmp = self._tmp
        np.multiply(v, v, out=tmp)
        tmp *= self.mass
        return 0.5 * float(np.add.reduce(tmp))

    def measurement_vector(self, y: np.ndarray, out: np.ndarray) -> None:
        """Write the 11 boundary measurements (MEASUREMENT_NAMES order, units in
        ArmModel.measurement_vector) of the state y = [q, v] into ``out`` (the measurement
        table: at most MEASUREMENT_WIDTH terms each, in a pinned order)."""
        self._measurements.apply(y, out)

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

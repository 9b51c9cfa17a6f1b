"""The arm's time stepper: velocity (Stormer-) Verlet with a stability rule and a blow-up detector.

Explicit because the mass is diagonal, symplectic, second order. :meth:`VerletStepper.advance`
subdivides a communication step into ``max(min_substeps, ceil(H / stable_step()))`` equal
substeps. ``min_substeps`` (1 by default) bounds the plant's own time error: the substep is at
most H / min_substeps. The stable step is ``0.9 * 2 / omega_bound`` where ``omega_bound**2`` is
the Gershgorin bound of ``M^-1/2 K_stiff M^-1/2`` (a rigorous upper bound of the largest squared
natural frequency of the discretisation, :class:`~.discretisation.ArmDiscretisation`).

The stepper owns the state vector ``y = [q, qdot]``, n_dof = 2N+1::

    y = [theta, x_1..x_N, alpha_1..alpha_N, thetadot, xdot_1..xdot_N, alphadot_1..alphadot_N]

Units: SI throughout (m, rad, s, kg, N, N.m).
"""

from __future__ import annotations

import math

import numpy as np

from .discretisation import ArmDiscretisation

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

#: The fewest Verlet substeps advance() takes per communication step by default: 1, only the
#: stability rule subdivides (at N = 40 and H = 1 ms one substep, the plant's time error at its
#: largest).
DEFAULT_MIN_SUBSTEPS: int = 1

#: the energy balance is checked every this many substeps (computing E costs ~2 us at N = 40;
#: the work W is accumulated at every kick)
_BALANCE_CHECK_SUBSTEPS = 32


def validate_min_substeps(min_substeps) -> int:
    """``min_substeps`` as an int in [1, MAX_SUBSTEPS]; ValueError naming it otherwise."""
    message = (f"min_substeps = {min_substeps!r} is out of range: must be an integer in "
               f"[1, {MAX_SUBSTEPS}] (fewest Verlet substeps per communication step)")
    if isinstance(min_substeps, bool):
        raise ValueError(message)
    try:
        n = int(min_substeps)
    except (TypeError, ValueError, OverflowError):
        raise ValueError(message) from None
    if n != min_substeps or not (1 <= n <= MAX_SUBSTEPS):
        raise ValueError(message)
    return n


class ArmDivergedError(RuntimeError):
    """The arm's time integration blew up: the state became non-finite (numerical blow-up or
    non-finite input forces), or its energy left the balance with the boundary work
    (:data:`ENERGY_BALANCE_LIMIT`)."""


class VerletStepper:
    """Velocity-Verlet time stepping of the state of ``discretisation`` (initially zero), with
    at least ``min_substeps`` substeps per :meth:`advance` (1 to MAX_SUBSTEPS)."""

    def __init__(self, discretisation: ArmDiscretisation,
                 min_substeps: int = DEFAULT_MIN_SUBSTEPS):
        self.min_substeps = validate_min_substeps(min_substeps)
        self.discretisation = grid = discretisation
        nd = grid.n_dof
        self.stable_step = STABILITY_SAFETY * 2.0 / math.sqrt(grid.omega2_bound)
        self.y = np.zeros(2 * nd)      # state y = [q, v]; q and v are views
        self.q = self.y[:nd]
        self.v = self.y[nd:]
        self._acc = np.zeros(nd)       # cached internal-force acceleration at the current q
        self._tmp = np.zeros(nd)
        # energy balance of the blow-up detector (reset by every refresh)
        self._energy_reference = 0.0   # E0 [J]
        self._work = 0.0               # W, work of the boundary forces since then [J]
        self._work_moved = 0.0         # sum |dW| over the steps [J]
        self._unchecked_substeps = 0
        self._boundary_velocity = (0.0, 0.0, 0.0)   # (v[0], v[N], v[2N]) as floats, see advance

    def refresh(self) -> None:
        """Recompute the caches from y after it was written (and restart the energy balance)."""
        grid = self.discretisation
        grid.accel(self.q, self._acc)
        v = self.v
        self._boundary_velocity = (v.item(0), v.item(grid.i_xN), v.item(grid.i_aN))
        self._energy_reference = self._energy_from_cache()
        self._work = self._work_moved = 0.0
        self._unchecked_substeps = 0

    def _energy_from_cache(self) -> float:
        """E = T + V [J] from the cached internal acceleration (V = -q.M acc / 2, as
        acc = -M^-1 K q), cheaper than a full energy: T as kinetic_energy, q.M acc as numpy's
        pairwise sum of (q_i m_i) acc_i."""
        grid, tmp = self.discretisation, self._tmp
        np.multiply(self.q, grid.mass, out=tmp)
        tmp *= self._acc
        return grid.kinetic_energy(self.v) - 0.5 * float(np.add.reduce(tmp))

    def energy_balance(self) -> tuple[float, float]:
        """(E - E0 - W, E0 + sum |dW|) [J] since the last refresh: the mismatch of the discrete
        energy balance dE/dt = boundary power (W its work, accumulated at the Verlet kicks by
        the trapezoid rule) and the energy scale it is judged against
        (:data:`ENERGY_BALANCE_LIMIT`)."""
        mismatch = self._energy_from_cache() - self._energy_reference - self._work
        return mismatch, self._energy_reference + self._work_moved

    def advance(self, t0: float, H: float, forces) -> None:
        """Advance the state from t0 to t0 + H [s] with max(min_substeps, ceil(H / stable_step))
        equal velocity-Verlet substeps.  forces(t) -> (F1 [N], F2 [N.m], F3 [N.m]), the total generalised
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
        ratio = H / self.stable_step  # may overflow to inf for H near the float maximum
        if ratio > MAX_SUBSTEPS:
            needed = math.ceil(ratio) if math.isfinite(ratio) else ratio
            raise ValueError(f"H = {H!r} s is out of range: it needs {needed} substeps of "
                             f"the stable step {self.stable_step!r} s, more than the "
                             f"{MAX_SUBSTEPS} allowed per step (MAX_SUBSTEPS); use a "
                             f"communication step <= {MAX_SUBSTEPS * self.stable_step:.6g} s")
        # at least one substep: a subnormal H makes ratio 0
        self.advance_substeps(t0, H, max(self.min_substeps, math.ceil(ratio)), forces)

    def advance_substeps(self, t0: float, H: float, n_substeps: int, forces) -> None:
        """Advance from t0 to t0 + H with exactly n_substeps equal Verlet substeps, without the
        stability rule (for convergence studies; advance() is the safe entry point). The
        blow-up detector of advance runs here too: a substep above the stability limit raises
        ArmDivergedError within a few dozen substeps, long before the state overflows."""
        n = n_substeps
        dt = H / n
        hdt = 0.5 * dt
        grid = self.discretisation
        q, v, acc, tmp = self.q, self.v, self._acc, self._tmp
        accel = grid.accel
        iN, iaN = grid.i_xN, grid.i_aN
        inv_Ih, inv_mx, inv_ma = grid.inv_I_h, grid.inv_m_xN, grid.inv_m_aN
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
        if not math.isfinite(np.add.reduce(self.y)):   # NaN and inf propagate into the sum
            raise ArmDivergedError(
                f"arm state became non-finite (numerical blow-up or non-finite forces) "
                f"during the step from t = {t0!r} s to t = {t0 + H!r} s "
                f"({n} substeps of {dt!r} s; stable step {self.stable_step!r} s)")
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
                f"(substeps of {dt!r} s; the stable step is {self.stable_step!r} s)")

"""Physics tests of the Timoshenko arm core (fmus.plant).

Every assertion compares against an expectation that does not come from the code under test:
exact identities (energy balance, eq. 6 with the trapezoid rule, exactness of the tip-slope
stencil on quadratics), analytic values (continuum natural frequencies from an independent
shooting solution of eqs 1-6, the static Timoshenko cantilever), or convergence orders.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg as sl
import scipy.optimize as so
from scipy.integrate import solve_ivp

from fmus.plant import (DEFAULT_CELLS, ENERGY_BALANCE_LIMIT, MAX_CELLS, MAX_SUBSTEPS,
                        MEASUREMENT_NAMES, ArmDivergedError, ArmInitialState, ArmModel,
                        ArmParameters, PlantCore, paper_disturbances)

PARAMS = ArmParameters()


def no_forces(t):
    return (0.0, 0.0, 0.0)


def observed_order(errors, ratio=2.0):
    errors = np.asarray(errors, dtype=float)
    return np.log(errors[:-1] / errors[1:]) / math.log(ratio)


# --------------------------------------------------------------------------- helpers
def exact_free_solution(model: ArmModel, y0: np.ndarray, t: float) -> np.ndarray:
    """Exact solution of the *semi-discrete* free system at time t by modal superposition
    (eigh of M^-1/2 K M^-1/2 built from stiffness_matrix/mass_diagonal).  No time error, so it
    isolates the spatial error and serves as the reference for the time-convergence test."""
    nd = model.n_dof
    stiff = model.stiffness_matrix().toarray()
    mh = np.sqrt(model.mass_diagonal())
    lam, phi = sl.eigh(stiff / mh[:, None] / mh[None, :])
    w = np.sqrt(np.maximum(lam, 0.0))
    u0 = phi.T @ (mh * y0[:nd])
    u1 = phi.T @ (mh * y0[nd:])
    rigid = w < 1e-6
    safe_w = np.where(rigid, 1.0, w)
    sinc = np.where(rigid, t, np.sin(w * t) / safe_w)
    ut = np.cos(w * t) * u0 + sinc * u1
    vt = -w * np.sin(w * t) * u0 + np.cos(w * t) * u1
    return np.concatenate([(phi @ ut) / mh, (phi @ vt) / mh])


def discrete_frequencies(model: ArmModel) -> np.ndarray:
    """All natural frequencies [rad/s] of the discretisation: K v = w^2 M v (M diagonal)."""
    stiff = model.stiffness_matrix().toarray()
    mh = 1.0 / np.sqrt(model.mass_diagonal())
    lam = sl.eigvalsh(stiff * mh[:, None] * mh[None, :])
    return np.sqrt(np.abs(lam))


def _continuum_determinant(w: float, P: ArmParameters) -> float:
    """Characteristic determinant of the continuum eigenproblem of eqs 1-6 (free arm) at w.

    Modal ansatz gamma = G(p) e^{iwt}, alpha = A(p) e^{iwt}, theta = T e^{iwt}:
        G'' = A' - rho w^2/K (p T + G),     A'' = (-I_rho w^2 A - K (G' - A))/EI
    integrated exactly from the clamp (G = A = 0) with a matrix exponential on the augmented
    state [G, G', A, A', pT, T, int_0^p A]; the three unknowns G'(0), A'(0), T must satisfy the
    tip force, tip moment and hub equations (4)-(6)."""
    EI, K, rho, Ir = P.EI, P.K, P.rho, P.I_rho
    M, J, Ih, s = P.M, P.J, P.I_h, P.arm_length
    w2 = w * w
    L = np.zeros((7, 7))
    L[0, 1] = 1.0
    L[1, 3] = 1.0
    L[1, 4] = -rho * w2 / K
    L[1, 0] = -rho * w2 / K
    L[2, 3] = 1.0
    L[3, 2] = (K - Ir * w2) / EI
    L[3, 1] = -K / EI
    L[4, 5] = 1.0
    L[6, 2] = 1.0
    E = sl.expm(L * s)
    rows = []
    for k in (1, 3, 5):
        G, Gp, A, Ap, pT, T, IA = E[:, k]
        rows.append([-M * w2 * (pT + G) - K * A + K * Gp,   # (4)
                     -J * w2 * A + EI * Ap,                 # (5)
                     -Ih * w2 * T - K * (G - IA)])          # (6)
    return float(np.linalg.det(np.array(rows)))


def continuum_frequencies(P: ArmParameters, w_max: float = 33.0) -> np.ndarray:
    grid = np.arange(0.05, w_max, 0.01)
    det = np.array([_continuum_determinant(w, P) for w in grid])
    roots = [so.brentq(_continuum_determinant, grid[i], grid[i + 1], args=(P,), xtol=1e-13)
             for i in range(len(grid) - 1) if np.sign(det[i]) != np.sign(det[i + 1])]
    return np.array(roots)


MODEL_MD_FREQUENCIES = np.array([1.629, 4.348, 4.991, 8.963, 13.38, 13.70, 17.81, 22.24,
                                 22.92, 26.68, 31.12, 32.29])


@pytest.fixture(scope="module")
def continuum():
    return continuum_frequencies(PARAMS)


def paper_model(n_cells: int) -> ArmModel:
    model = ArmModel(PARAMS, n_cells)
    model.set_paper_initial_state()
    return model


# --------------------------------------------------------------------------- 0. structure
def test_internal_forces_are_minus_gradient_of_discrete_energy():
    """-dV/dq from central differences of potential_energy (exact for a quadratic V) equals
    M * acceleration, for both the dense path and the stencil path."""
    model = ArmModel(PARAMS, 6)
    rng = np.random.default_rng(1)
    q = rng.standard_normal(model.n_dof)
    y = np.concatenate([q, np.zeros(model.n_dof)])
    model.set_state_vector(y)
    eps = 1e-3
    grad = np.empty(model.n_dof)
    for i in range(model.n_dof):
        yp, ym = y.copy(), y.copy()
        yp[i] += eps
        ym[i] -= eps
        model.set_state_vector(yp)
        vp = model.potential_energy()
        model.set_state_vector(ym)
        grad[i] = (vp - model.potential_energy()) / (2 * eps)
    force = model.rhs(0.0, y, no_forces)[model.n_dof:] * model.mass_diagonal()
    np.testing.assert_allclose(force, -grad, rtol=1e-8, atol=1e-8 * np.abs(grad).max())
    stencil = np.empty(model.n_dof)
    model.discretisation.accel_stencil(q, stencil)
    dense = np.empty(model.n_dof)
    model.discretisation.accel_dense(q, dense)
    np.testing.assert_allclose(stencil, dense, rtol=1e-12, atol=1e-12 * np.abs(dense).max())
    model.set_state_vector(y)
    assert model.potential_energy() == pytest.approx(
        model.discretisation.potential_energy_stencil(model.get_state_vector()[:model.n_dof]),
        rel=1e-13)


def test_stencil_path_matches_stiffness_matrix_for_large_n():
    model = ArmModel(PARAMS, 300)           # beyond the dense threshold
    assert model.discretisation.acc_matrix is None
    q = np.random.default_rng(2).standard_normal(model.n_dof)
    expected = -(model.stiffness_matrix() @ q) / model.mass_diagonal()
    out = np.empty(model.n_dof)
    model.discretisation.accel_stencil(q, out)
    np.testing.assert_allclose(out, expected, rtol=1e-10, atol=1e-10 * np.abs(expected).max())


def test_hub_equation_is_eq6_with_trapezoid_rule():
    model = ArmModel(PARAMS, 17)
    p = model.nodes
    gamma = 0.3 * np.sin(2.0 * p) * p
    alpha = 0.2 * p ** 2 - 0.1 * p ** 3
    z = np.zeros_like(p)
    model.set_state(0.4, 0.0, gamma, alpha, z, z)
    F3 = 0.37
    acc = model.rhs(0.0, model.get_state_vector(), lambda t: (0.0, 0.0, F3))
    h = p[1] - p[0]
    trapz = h * (alpha[1:-1].sum() + 0.5 * (alpha[0] + alpha[-1]))
    expected = (PARAMS.K * (gamma[-1] - trapz) + F3) / PARAMS.I_h
    assert acc[model.n_dof] == pytest.approx(expected, rel=1e-13)


def test_measurements_tip_slopes_exact_on_quadratics():
    """The one-sided second-order stencil is exact for quadratic profiles."""
    model = ArmModel(PARAMS, 12)
    s = PARAMS.arm_length
    p = model.nodes
    cg, ca, dg, da = 0.21, -0.13, 0.05, 0.4
    theta, theta_dot = 0.7, -0.3
    model.set_state(theta, theta_dot, cg * p ** 2, ca * p ** 2 + 0.1 * p, dg * p ** 2, da * p ** 2)
    m = model.measurements()
    assert tuple(m) == MEASUREMENT_NAMES
    expected = {
        "theta": theta, "theta_dot": theta_dot,
        "gamma_tip": cg * s ** 2, "gamma_tip_dot": dg * s ** 2,
        "gamma_slope_tip": 2 * cg * s, "gamma_slope_tip_dot": 2 * dg * s,
        "alpha_tip": ca * s ** 2 + 0.1 * s, "alpha_tip_dot": da * s ** 2,
        "alpha_slope_tip": 2 * ca * s + 0.1, "alpha_slope_tip_dot": 2 * da * s,
        "x_tip_dot": s * theta_dot + dg * s ** 2,
    }
    for key, value in expected.items():
        assert m[key] == pytest.approx(value, rel=1e-12, abs=1e-13), key
    out = np.empty(len(MEASUREMENT_NAMES))
    model.measurement_vector(out)
    np.testing.assert_array_equal(out, np.array([m[k] for k in MEASUREMENT_NAMES]))
    gamma, alpha = model.profiles()
    np.testing.assert_allclose(gamma, cg * p ** 2, atol=1e-14)
    np.testing.assert_allclose(alpha, ca * p ** 2 + 0.1 * p, atol=1e-14)
    both = np.empty(2 * len(p))
    model.profile_vector(both)
    np.testing.assert_array_equal(both, np.concatenate([gamma, alpha]))


def test_paper_initial_state():
    model = ArmModel(PARAMS, 10)
    gamma, alpha = model.profiles()
    np.testing.assert_allclose(gamma, model.nodes / 2.0, atol=1e-15)
    np.testing.assert_allclose(alpha, model.nodes / 2.0, atol=1e-15)
    m = model.measurements()
    assert m["theta"] == pytest.approx(math.pi / 3 + 0.1, rel=1e-15)
    assert m["theta_dot"] == 0.0 and m["x_tip_dot"] == 0.0 and m["alpha_tip_dot"] == 0.0


def test_paper_disturbances():
    for t in (0.0, 0.013, 0.5, 1.7):
        d1, d2, d3 = paper_disturbances(t)
        assert d1 == d2 == pytest.approx((math.sin(10 * math.pi * t) + math.cos(3 * math.pi * t)) / 4)
        assert d3 == pytest.approx(math.cos(3 * math.pi * t))


# --------------------------------------------------------------------------- 1. energy
def test_semi_discrete_energy_conserved_free_arm():
    model = paper_model(20)
    y0 = model.get_state_vector()
    e0 = model.energy()
    sol = solve_ivp(lambda t, y: model.rhs(t, y, no_forces), (0.0, 10.0), y0,
                    method="DOP853", rtol=1e-12, atol=1e-12)
    assert sol.success
    model.set_state_vector(sol.y[:, -1])
    assert abs(model.energy() - e0) / e0 < 1e-8


def test_semi_discrete_energy_balance_with_forcing():
    """dE/dt = boundary power exactly in semi-discrete form: integrate W' = P alongside."""
    model = paper_model(16)
    nd2 = 2 * model.n_dof

    def forces(t):
        d1, d2, d3 = paper_disturbances(t)
        return d1 + 0.3, d2 - 0.2, d3 + 0.5

    def rhs(t, z):
        model_y = z[:nd2]
        model.set_state_vector(model_y)
        power = model.boundary_power(forces(t))
        return np.append(model.rhs(t, model_y, forces), power)

    y0 = model.get_state_vector()
    e0 = model.energy()
    sol = solve_ivp(rhs, (0.0, 3.0), np.append(y0, 0.0), method="DOP853", rtol=1e-12, atol=1e-12)
    assert sol.success
    model.set_state_vector(sol.y[:nd2, -1])
    work = sol.y[nd2, -1]
    gain = model.energy() - e0
    assert abs(gain) > 0.1                     # the forcing does change E substantially
    assert abs(gain - work) < 1e-8 * max(1.0, abs(gain))


def _verlet_energy_history(model, H, T, forces=no_forces):
    n = int(round(T / H))
    e = np.empty(n + 1)
    power = np.empty(n + 1)
    e[0] = model.energy()
    power[0] = model.boundary_power(forces(0.0))
    for k in range(n):
        model.advance(k * H, H, forces)
        e[k + 1] = model.energy()
        power[k + 1] = model.boundary_power(forces((k + 1) * H))
    return e, power


def test_verlet_energy_bounded_no_drift_second_order():
    errors = []
    for H in (1e-3, 5e-4):
        model = paper_model(20)
        assert H < model.stable_step()          # one substep per step: the step is H
        e, _ = _verlet_energy_history(model, H, 10.0)
        rel = np.abs(e - e[0]) / e[0]
        per_second = int(round(1.0 / H))
        first, last = rel[:per_second + 1].max(), rel[-per_second - 1:].max()
        assert 0.5 < last / first < 1.5, (first, last)     # bounded, no secular drift
        errors.append(rel.max())
    assert errors[0] < 1e-4
    ratio = errors[0] / errors[1]
    assert 3.6 < ratio < 4.4, ratio                           # order 2 in the step


def test_verlet_energy_balance_with_forcing_converges():
    def forces(t):
        d1, d2, d3 = paper_disturbances(t)
        return d1 + 0.3, d2 - 0.2, d3 + 0.5

    discrepancies = []
    for H in (2e-3, 1e-3, 5e-4):
        model = paper_model(20)
        e, power = _verlet_energy_history(model, H, 5.0, forces)
        work = np.concatenate([[0.0], np.cumsum(0.5 * H * (power[1:] + power[:-1]))])
        assert np.abs(e - e[0]).max() > 1.0
        discrepancies.append(np.abs(e - e[0] - work).max())
    assert discrepancies[-1] < 1e-5
    orders = observed_order(discrepancies)
    assert np.all((orders > 1.8) & (orders < 2.2)), orders


# --------------------------------------------------------------------------- 2. convergence
def test_space_convergence_theta_and_tip_deflection_paper_case():
    """Paper's initial state, free arm, t = 1 s, exact in time (modal solution of the
    semi-discrete system), reference = Richardson extrapolation of N = 160, 320.

    The paper's initial shape violates the compatibility conditions at both ends (fronts
    travel), which degrades the pointwise convergence of tip *slopes*; theta and gamma(s) are
    unaffected (observed orders 1.9-2.0 from N = 10), so this case measures the true order."""
    values = {}
    out = np.empty(len(MEASUREMENT_NAMES))
    for n in (10, 20, 40, 80, 160, 320):
        model = paper_model(n)
        model.set_state_vector(exact_free_solution(model, model.get_state_vector(), 1.0))
        model.measurement_vector(out)
        values[n] = out[[0, 2]].copy()          # theta, gamma_tip
    reference = (4.0 * values[320] - values[160]) / 3.0
    errors = np.array([np.abs(values[n] - reference) for n in (10, 20, 40, 80)])
    for k, name in enumerate(("theta", "gamma_tip")):
        orders = observed_order(errors[:, k])
        assert np.all((orders > 1.6) & (orders < 2.6)), (name, orders)
    assert errors[2, 0] < 1e-5 and errors[2, 1] < 1e-4     # N = 40


@pytest.mark.slow
def test_space_convergence_tip_slopes_smooth_compatible_case():
    """With a smooth initial shape that satisfies the end conditions (sin^6, at rest) the tip
    slopes gamma'(s), alpha'(s) that the controller uses converge at second order too
    (asymptotic from N ~ 80; reference: Richardson of N = 320, 640)."""
    values = {}
    out = np.empty(len(MEASUREMENT_NAMES))
    for n in (80, 160, 320, 640):
        model = ArmModel(PARAMS, n)
        bump = np.sin(np.pi * model.nodes / PARAMS.arm_length) ** 6
        z = np.zeros_like(bump)
        model.set_state(0.1, 0.0, 0.1 * bump, 0.2 * bump, z, z)
        model.set_state_vector(exact_free_solution(model, model.get_state_vector(), 1.0))
        model.measurement_vector(out)
        values[n] = out[[4, 8]].copy()          # gamma_slope_tip, alpha_slope_tip
    reference = (4.0 * values[640] - values[320]) / 3.0
    errors = np.array([np.abs(values[n] - reference) for n in (80, 160, 320)])
    for k, name in enumerate(("gamma_slope_tip", "alpha_slope_tip")):
        orders = observed_order(errors[:, k])
        assert np.all((orders > 1.6) & (orders < 2.6)), (name, orders)


def test_time_convergence_second_order():
    """Verlet vs the exact semi-discrete solution (N = 20) at t = 1 s."""
    model = paper_model(20)
    y0 = model.get_state_vector()
    exact = exact_free_solution(model, y0, 1.0)
    errors = []
    for n_sub in (250, 500, 1000, 2000):
        model.set_state_vector(y0)
        model.advance_substeps(0.0, 1.0, n_sub, no_forces)
        y = model.get_state_vector()
        errors.append([abs(y[0] - exact[0]),                         # theta
                       abs((y[20] - y[0]) - (exact[20] - exact[0])),  # gamma(s) = x_N - s*theta
                       np.abs(y - exact).max()])
    errors = np.array(errors)
    for k in range(3):
        orders = observed_order(errors[:, k])
        assert np.all((orders > 1.9) & (orders < 2.1)), (k, orders)
    # at the co-simulation step (1 ms) the time error is far below the space error at N = 20
    assert errors[2, 0] < 1e-6


def test_min_substeps_converges_at_second_order_in_the_substep():
    """At a fixed communication step (1 ms, N = 40: one substep by the stability rule alone),
    min_substeps = 1, 2, 4, 8 halve the Verlet substep: theta, gamma(s) and the whole state
    after 0.25 s converge at order 2 to the exact semi-discrete solution."""
    model = paper_model(DEFAULT_CELLS)
    y0 = model.get_state_vector()
    exact = exact_free_solution(model, y0, 0.25)
    n = DEFAULT_CELLS
    assert math.ceil(1e-3 / model.stable_step()) == 1
    errors = []
    for min_substeps in (1, 2, 4, 8):
        model = ArmModel(PARAMS, n, min_substeps)
        model.set_state_vector(y0)
        for k in range(250):
            model.advance(k * 1e-3, 1e-3, no_forces)
        y = model.get_state_vector()
        errors.append([abs(y[0] - exact[0]),                         # theta
                       abs((y[n] - y[0]) - (exact[n] - exact[0])),    # gamma(s) = x_N - s*theta
                       np.abs(y - exact).max()])
    errors = np.array(errors)
    for k in range(3):
        orders = observed_order(errors[:, k])
        assert np.all((orders > 1.9) & (orders < 2.1)), (k, orders)


def _paper_forces(t):
    return paper_disturbances(t)


@pytest.mark.parametrize("H, min_substeps, substeps", [
    (1e-3, 1, 1), (1e-3, 4, 4), (0.1, 1, 15), (0.1, 4, 15), (0.1, 20, 20)])
def test_advance_takes_min_substeps_unless_stability_needs_more(H, min_substeps, substeps):
    """advance(H) is advance_substeps(H, max(min_substeps, ceil(H / stable step))), bit for
    bit (N = 40: the stable step is 7.1 ms, so H = 0.1 s needs 15); the default is the
    stability rule alone."""
    model, reference = ArmModel(PARAMS, 40, min_substeps), paper_model(40)
    model.set_paper_initial_state()
    assert math.ceil(H / model.stable_step()) == (15 if H == 0.1 else 1)   # the stability rule
    for k in range(3):
        model.advance(k * H, H, _paper_forces)
        reference.advance_substeps(k * H, H, substeps, _paper_forces)
    assert model.get_state_vector().tobytes() == reference.get_state_vector().tobytes()
    assert ArmModel(PARAMS, 40).min_substeps == 1


def test_a_subnormal_step_takes_one_substep():
    """A step so short that H / stable step rounds to 0 (a soft arm: stable step 478 s) still
    takes one substep (it divided by zero)."""
    soft = ArmParameters(EI=1e-6, K=1e-6)
    model, reference = ArmModel(soft, 2), ArmModel(soft, 2)
    assert 5e-324 / model.stable_step() == 0.0
    model.advance(0.0, 5e-324, _paper_forces)
    reference.advance_substeps(0.0, 5e-324, 1, _paper_forces)
    assert model.get_state_vector().tobytes() == reference.get_state_vector().tobytes()


# --------------------------------------------------------------------------- 3. analytic
def test_continuum_frequencies_match_model_md(continuum):
    assert continuum.shape == MODEL_MD_FREQUENCIES.shape
    np.testing.assert_allclose(continuum, MODEL_MD_FREQUENCIES, atol=0.006)


def test_natural_frequencies_converge_second_order(continuum):
    errors = []
    for n in (10, 20, 40, 80):
        w = discrete_frequencies(ArmModel(PARAMS, n))
        assert w[0] < 1e-4                         # rigid hub mode
        errors.append(np.abs(w[1:7] - continuum[:6]) / continuum[:6])
    errors = np.array(errors)
    for k in range(6):
        orders = observed_order(errors[:, k])
        assert np.all((orders > 1.9) & (orders < 2.1)), (k, orders)
    default = np.abs(discrete_frequencies(ArmModel(PARAMS, DEFAULT_CELLS))[1:7]
                     - continuum[:6]) / continuum[:6]
    assert default.max() < 3e-3


def test_static_tip_deflection_timoshenko_cantilever():
    """Hub held (theta = 0), constant tip force F: gamma(s) -> F s^3/(3EI) + F s/K at order 2.
    For this element the error is exactly the trapezoid error of int alpha:
    -F s h^2/(12 EI); alpha(s) = F s^2/(2EI) is nodally exact."""
    F, s, EI, K = 0.7, PARAMS.arm_length, PARAMS.EI, PARAMS.K
    exact = F * s ** 3 / (3 * EI) + F * s / K
    errors = []
    for n in (4, 8, 16, 32):
        model = ArmModel(PARAMS, n)
        stiff = model.stiffness_matrix().toarray()[1:, 1:]      # theta held
        load = np.zeros(model.n_dof - 1)
        load[n - 1] = F                                         # force on x_N
        u = np.linalg.solve(stiff, load)
        h = s / n
        assert u[-1] == pytest.approx(F * s ** 2 / (2 * EI), rel=1e-12)
        assert u[n - 1] - exact == pytest.approx(-F * s * h ** 2 / (12 * EI), rel=1e-8)
        errors.append(abs(u[n - 1] - exact))
    assert np.all(np.abs(observed_order(errors) - 2.0) < 0.01)


# --------------------------------------------------------------------------- stability
@pytest.mark.parametrize("n", [2, 3, 7, 40, 150])
def test_gershgorin_bound_is_above_true_omega_max(n):
    model = ArmModel(PARAMS, n)
    omega_max = discrete_frequencies(model).max()
    bound = model.omega_max_bound()
    assert bound >= omega_max
    assert bound < 1.3 * omega_max               # and not uselessly pessimistic
    assert model.stable_step() == pytest.approx(0.9 * 2.0 / bound)


def test_large_communication_step_stays_stable():
    """advance() subdivides H = 0.1 s (> 10 stable steps at N = 40): energy stays bounded."""
    model = paper_model(40)
    assert math.ceil(0.1 / model.stable_step()) > 10
    e0 = model.energy()
    for k in range(100):
        model.advance(0.1 * k, 0.1, no_forces)
    assert abs(model.energy() - e0) / e0 < 0.05


# --------------------------------------------------------------------------- 4. validation
@pytest.mark.parametrize("name", ["EI", "K", "rho", "I_rho", "M", "J", "I_h", "arm_length"])
@pytest.mark.parametrize("bad", [0.0, -1.0, float("nan"), float("inf")])
def test_invalid_parameters_rejected(name, bad):
    params = ArmParameters(**{name: bad})
    with pytest.raises(ValueError) as info:
        ArmModel(params, 10)
    message = str(info.value)
    assert message.startswith(f"{name} = {bad!r} is not a number" if math.isnan(bad)
                              else f"{name} = {bad!r} is out of range")
    assert "> 0" in message
    with pytest.raises(ValueError, match=name):
        params.validate()


def test_default_parameters_valid():
    ArmParameters().validate()
    assert ArmParameters() == ArmParameters(EI=10.0, arm_length=1.0, I_rho=1.0, J=0.1, M=2.0,
                                            rho=1.0, K=2.0, I_h=1.0)


@pytest.mark.parametrize("bad", [1, 0, -3, 2.5, float("nan"), MAX_CELLS + 1, "20", True])
def test_invalid_cell_count_rejected(bad):
    with pytest.raises(ValueError, match=r"n_cells = .* is out of range: must be an integer in \[2, "):
        ArmModel(PARAMS, bad)


@pytest.mark.parametrize("bad", [0, -3, 2.5, float("nan"), float("inf"), MAX_SUBSTEPS + 1, "4",
                                 True, None])
def test_invalid_min_substeps_rejected(bad):
    with pytest.raises(ValueError, match=r"min_substeps = .* is out of range: must be an integer "
                                         rf"in \[1, {MAX_SUBSTEPS}\] \(fewest Verlet substeps"):
        ArmModel(PARAMS, 10, bad)


def test_invalid_state_rejected():
    model = ArmModel(PARAMS, 8)
    good = np.zeros(9)
    bad0 = good.copy()
    bad0[0] = 1e-3
    with pytest.raises(ValueError, match=r"gamma\[0\] = 0.001 is out of range: must be 0"):
        model.set_state(0.0, 0.0, bad0, good, good, good)
    with pytest.raises(ValueError, match="alpha_dot has shape"):
        model.set_state(0.0, 0.0, good, good, good, np.zeros(8))
    with pytest.raises(ValueError, match="theta = nan"):
        model.set_state(float("nan"), 0.0, good, good, good, good)
    with pytest.raises(ValueError, match="H = -0.001 is out of range"):
        model.advance(0.0, -1e-3, no_forces)
    with pytest.raises(ValueError, match="H = nan is out of range"):
        model.advance(0.0, float("nan"), no_forces)


@pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning",
                            "ignore:invalid value encountered:RuntimeWarning")
def test_unstable_substep_raises_diverged_error_naming_time():
    model = paper_model(20)
    dt = 3.0 * model.stable_step()                # bypass the substep rule
    with pytest.raises(ArmDivergedError, match=r"t = [0-9.e+-]+ s") as info:
        for k in range(10000):
            model.advance_substeps(k * dt, dt, 1, no_forces)
    assert isinstance(info.value, RuntimeError)
    assert f"t = {k * dt!r} s to t = {k * dt + dt!r} s" in str(info.value)


@pytest.mark.filterwarnings("ignore:invalid value encountered:RuntimeWarning")
def test_non_finite_force_raises_diverged_error():
    model = paper_model(20)
    with pytest.raises(ArmDivergedError, match=r"from t = 0.25 s to t = 0.251 s"):
        model.advance(0.25, 1e-3, lambda t: (math.inf, 0.0, 0.0))
    model = paper_model(20)
    with pytest.raises(ArmDivergedError, match=r"from t = 2.0 s to t = 2.5 s"):
        model.advance(2.0, 0.5, lambda t: (0.0, math.nan if t > 2.2 else 0.0, 0.0))


# ------------------------------------------------------------ 4b. the blow-up detector
def _top_mode(model: ArmModel):
    """(omega_max [rad/s], mode shape in q) of the discretisation, from scipy's eigh."""
    stiff = model.stiffness_matrix().toarray()
    w2, vectors = sl.eigh(stiff, np.diag(model.mass_diagonal()))
    return math.sqrt(w2[-1]), vectors[:, -1]


def _modified_energy(model: ArmModel, dt: float) -> float:
    """Verlet's conserved energy E - (dt^2/8) a.M a, a = -M^-1 K q, from the stiffness matrix."""
    mass = model.mass_diagonal()
    a = -(model.stiffness_matrix() @ model.get_state_vector()[:model.n_dof]) / mass
    return model.energy() - dt * dt / 8.0 * float(a @ (mass * a))


@pytest.mark.parametrize("n_substeps", [1, 7, 50])
def test_energy_balance_work_is_verlets_exact_work(n_substeps):
    """Velocity Verlet with forces F(t) satisfies exactly (derived by hand from the kicks and
    the drift): E~(t1) - E~(t0) = W + dt^2/8 (|F(t0)|^2_{M^-1} - |F(t1)|^2_{M^-1}), W the
    trapezoid rule of F.v on the full-step velocities, E~ Verlet's modified energy. The work
    the detector accumulates must satisfy it to round-off."""
    model = paper_model(20)
    mass = model.mass_diagonal()
    n = model.n_cells

    def forces(t):
        return (3 * math.sin(7 * t) + 1, 2 * math.cos(5 * t), 4 * math.sin(3 * t + 1))

    def force_norm(t):
        f1, f2, f3 = forces(t)
        return f1 * f1 / mass[n] + f2 * f2 / mass[2 * n] + f3 * f3 / mass[0]

    t0, H = 0.3, 0.02
    dt = H / n_substeps
    e0, energy0 = _modified_energy(model, dt), model.energy()
    model.advance_substeps(t0, H, n_substeps, forces)
    mismatch, scale = model.energy_balance()
    work = model.energy() - energy0 - mismatch
    expected = dt * dt / 8.0 * (force_norm(t0) - force_norm(t0 + H))
    # round-off: energy() sums strains, the balance uses q.K q; both ~1e-14 J apart here
    assert _modified_energy(model, dt) - e0 - work == pytest.approx(expected, abs=1e-13)
    assert scale == pytest.approx(energy0 + abs(work), rel=1e-12)


@pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning",
                            "ignore:invalid value encountered:RuntimeWarning")
@pytest.mark.parametrize("factor", [1.01, 3.0])
def test_blow_up_detector_fires_on_an_unstable_substep_long_before_overflow(factor):
    """Substeps just above Verlet's limit 2/omega_max grow the highest mode geometrically;
    the energy balance flags it while the state is still finite (the state itself overflows
    only after ~2500 substeps at 1.01x, ~200 at 3x)."""
    model = paper_model(40)
    omega_max, _ = _top_mode(model)
    dt = factor * 2.0 / omega_max
    with pytest.raises(ArmDivergedError, match="energy left the balance") as info:
        for k in range(3000):
            model.advance_substeps(k * dt, dt, 1, paper_disturbances)
    assert k < 150, k
    assert np.all(np.isfinite(model.get_state_vector()))
    message = str(info.value)
    assert f"from t = {k * dt!r} s to t = {k * dt + dt!r} s" in message
    assert f"the stable step is {model.stable_step()!r} s" in message


def test_blow_up_detector_silent_at_the_stable_step_with_all_energy_in_the_top_mode():
    """The worst case of a stable run: at dt = stable_step() Verlet's energy of the highest
    mode oscillates by r/(1 - r), r = (omega_max dt/2)^2 (0 <= E - E~ <= r V); the ratio
    |E - E0 - W| / scale must reach that and stay below the limit."""
    model = ArmModel(PARAMS, 40)
    omega_max, shape = _top_mode(model)
    dt = model.stable_step()
    r = (omega_max * dt / 2.0) ** 2
    y = np.zeros(2 * model.n_dof)
    y[model.n_dof:] = shape                    # all kinetic: E0 = E~, later E up to E~/(1-r)
    model.set_state_vector(y)
    worst = 0.0
    for k in range(3000):
        model.advance_substeps(k * dt, dt, 1, no_forces)
        mismatch, scale = model.energy_balance()
        worst = max(worst, abs(mismatch) / scale)
    assert 0.9 * r / (1 - r) < worst <= r / (1 - r) * (1 + 1e-9)
    assert worst < ENERGY_BALANCE_LIMIT


def test_blow_up_detector_silent_on_the_closed_loops_and_random_forces():
    """On the paper's, the baseline and the free run (the cores coupled as the FMUs are) and on
    random forces, the balance stays within Verlet's bound r/(1-r) + r of the step used
    (r = (omega_bound dt/2)^2, omega_bound >= omega_max): the detector never fires."""
    from fmus import oracle
    from fmus.plant.stepper import VerletStepper

    worst = {}
    advance = VerletStepper.advance

    def tracked(label):
        def advance_and_track(self, t0, H, forces):
            advance(self, t0, H, forces)
            mismatch, scale = self.energy_balance()
            worst[label] = max(worst.get(label, 0.0), abs(mismatch) / scale)
        return advance_and_track

    for label, controller in (("paper", "adaptive"), ("baseline", "baseline"), ("free", "none")):
        VerletStepper.advance = tracked(label)
        try:
            oracle.run_closed_loop(10.0, 1e-3, controller, record_every=1000)
        finally:
            VerletStepper.advance = advance
    rng = np.random.default_rng(7)
    VerletStepper.advance = tracked("random")
    try:
        model = paper_model(40)
        H = 0.05                                 # 8 substeps of 0.94 x the stable step
        for k in range(200):
            held = tuple(10.0 * rng.standard_normal(3))
            model.advance(k * H, H, lambda t, held=held: held)
    finally:
        VerletStepper.advance = advance
    model = ArmModel(PARAMS, 40)
    for label, dt in (("paper", 1e-3), ("baseline", 1e-3), ("free", 1e-3),
                      ("random", H / math.ceil(H / model.stable_step()))):
        r = (model.omega_max_bound() * dt / 2.0) ** 2
        assert worst[label] < r / (1 - r) + r, (label, worst[label], r)
        assert worst[label] < 1e-3 * ENERGY_BALANCE_LIMIT, (label, worst[label])


# --------------------------------------------------------------------------- 5. rollback
@pytest.mark.parametrize("n", [DEFAULT_CELLS, 150])      # dense and stencil force paths
def test_rollback_is_bit_identical(n):
    model = paper_model(n)
    H = 1e-3
    for k in range(50):
        model.advance(k * H, H, paper_disturbances)
    saved = model.get_state_vector()
    outputs = []
    for attempt in range(2):
        model.set_state_vector(saved)
        trace = []
        for k in range(50, 80):
            model.advance(k * H, H, paper_disturbances)
            out = np.empty(len(MEASUREMENT_NAMES))
            model.measurement_vector(out)
            trace.append(np.concatenate([model.get_state_vector(), out]))
        outputs.append(np.array(trace))
        # do something unrelated in between to disturb every work buffer
        model.set_paper_initial_state(ArmInitialState(theta_initial=0.0, gamma_tip_initial=0.1))
        model.advance(0.0, 0.037, lambda t: (1.0, -2.0, 3.0))
    assert np.array_equal(outputs[0], outputs[1])


def test_the_arm_model_is_what_the_adapter_types_against():
    """ArmModel offers every member of the PlantCore protocol (the FMU adapter's view of it),
    its per-step advance straight from the time stepper."""
    model = ArmModel(PARAMS, 10)
    assert isinstance(model, PlantCore)
    assert model.advance.__self__ is model.stepper

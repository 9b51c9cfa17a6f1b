"""Tests of the control-law core (fmus/controller): eqs (28)-(35), (67)-(69), Remark 3.

Expectations are independent of the implementation: the paper's formulas written out again
here, the closed-form solution of (34)-(35) at held inputs, known derivatives of smooth signals.
"""

from __future__ import annotations

import contextlib
import math
import re

import numpy as np
import pytest

from fmus.controller import (MEASUREMENT_NAMES, POSITION_NAMES, AdaptiveFTCLaw,
                             BackwardDifferenceEstimator, BaselineLaw, ControllerGains, DesignModel)

PAPER_GAINS = dict(k=30.0, k1=55.0, k2=150.0, k3=300.0, k4=1.0)
PAPER_DESIGN = dict(omega=1.5, K=2.0, M=2.0, EI=10.0, J=0.1, I_h=1.0, arm_length=1.0)


# ---------------------------------------------------------------------------------------
# second implementation of the paper's formulas (written from the paper, not from laws.py)
# ---------------------------------------------------------------------------------------
def paper_varpi(x, theta_d):
    """eqs (28)-(29); x: dict of measurements."""
    e = x["theta"] - theta_d
    varpi1 = x["x_tip_dot"] - x["alpha_tip"] + x["gamma_slope_tip"]
    varpi2 = x["alpha_tip_dot"] + x["alpha_slope_tip"]
    varpi3 = e + x["theta_dot"]
    return np.array([varpi1, varpi2, varpi3]), e


def paper_adaptive_commands(x, g, d, theta_d, qhat, Qhat):
    """eqs (30)-(33)."""
    w, e = paper_varpi(x, theta_d)
    K, M, EI, J, I_h, omega = d["K"], d["M"], d["EI"], d["J"], d["I_h"], d["omega"]
    f1 = (1 / omega) * (
        -K * (x["alpha_tip"] - x["gamma_slope_tip"])
        + M * (x["alpha_tip_dot"] - x["gamma_slope_tip_dot"])
        - g["k"] * w[0]
        - np.tanh(w[0]) * Qhat[0]
    )
    f2 = (1 / omega) * (
        -g["k1"] * w[1] + EI * x["alpha_slope_tip"] - J * x["alpha_slope_tip_dot"]
        - np.tanh(w[1]) * Qhat[1]
    )
    f3 = (1 / omega) * (
        -g["k2"] * w[2] - g["k3"] * e - I_h * x["theta_dot"] - g["k4"] * x["theta_dot"]
        - np.tanh(w[2]) * Qhat[2]
    )
    f = np.array([f1, f2, f3])
    return np.asarray(qhat) * f, w, f


def paper_baseline_commands(x, g, d, theta_d, varrho):
    """eqs (67)-(69)."""
    w, e = paper_varpi(x, theta_d)
    K, M, EI, J, I_h = d["K"], d["M"], d["EI"], d["J"], d["I_h"]
    tau1 = (-g["k"] * w[0] - K * (x["alpha_tip"] - x["gamma_slope_tip"])
            + M * (x["alpha_tip_dot"] - x["gamma_slope_tip_dot"]) - np.sign(w[0]) * varrho[0])
    tau2 = (-g["k1"] * w[1] + EI * x["alpha_slope_tip"] - J * x["alpha_slope_tip_dot"]
            - np.sign(w[1]) * varrho[1])
    tau3 = (-g["k2"] * w[2] - g["k3"] * e - I_h * x["theta_dot"] - g["k4"] * x["theta_dot"]
            - np.sign(w[2]) * varrho[2])
    return np.array([tau1, tau2, tau3]), w


def as_vector(x):
    return [x[n] for n in MEASUREMENT_NAMES]


def random_measurements(rng, scale=1.0):
    return {n: float(rng.normal(scale=scale)) for n in MEASUREMENT_NAMES}


def random_case(rng):
    g = {n: float(rng.uniform(0.1, 400.0)) for n in PAPER_GAINS}
    d = {n: float(rng.uniform(0.05, 20.0)) for n in PAPER_DESIGN}
    return g, d


def close(a, b, rtol=1e-12):
    a, b = np.asarray(a, float), np.asarray(b, float)
    return np.allclose(a, b, rtol=rtol, atol=rtol * max(1.0, float(np.max(np.abs(b)))))


# ---------------------------------------------------------------------------------------
# 1. commands equal eqs (28)-(33) and (67)-(69)
# ---------------------------------------------------------------------------------------
def test_defaults_are_the_papers():
    g, d = ControllerGains(), DesignModel()
    assert (g.k, g.k1, g.k2, g.k3, g.k4) == (30, 55, 150, 300, 1)
    assert g.phi == g.varphi == (0.001,) * 3 and g.varrho == (0.5, 0.5, 1.0)
    assert (d.omega, d.K, d.M, d.EI, d.J, d.I_h, d.arm_length) == (1.5, 2, 2, 10, 0.1, 1, 1)
    law = AdaptiveFTCLaw()
    assert law.qhat == [1.0] * 3 and law.Qhat == [0.0] * 3
    assert law.theta_d == math.pi / 3
    assert len(MEASUREMENT_NAMES) == 11 and len(POSITION_NAMES) == 5


@pytest.mark.parametrize("seed", range(12))
def test_adaptive_commands_match_eqs_28_to_33(seed):
    rng = np.random.default_rng(seed)
    if seed == 0:
        g, d = dict(PAPER_GAINS), dict(PAPER_DESIGN)
        qhat, Qhat = [1.0, 1.0, 1.0], [0.0, 0.0, 0.0]
    else:
        g, d = random_case(rng)
        qhat, Qhat = list(rng.uniform(0.5, 6, 3)), list(rng.uniform(-2, 5, 3))
    theta_d = float(rng.uniform(-2, 2)) if seed else math.pi / 3
    x = random_measurements(rng, scale=[1.0, 0.1, 3.0][seed % 3])
    law = AdaptiveFTCLaw(ControllerGains(**g), DesignModel(**d), theta_d, qhat, Qhat)
    u, varpi = law.evaluate(0.0, as_vector(x))
    u_ref, w_ref, _ = paper_adaptive_commands(x, g, d, theta_d, qhat, Qhat)
    assert close(varpi, w_ref)
    assert close(u, u_ref)
    assert len(u) == 3 and all(isinstance(v, float) for v in u)


@pytest.mark.parametrize("seed", range(12))
def test_baseline_commands_match_eqs_67_to_69(seed):
    rng = np.random.default_rng(100 + seed)
    g, d = (dict(PAPER_GAINS), dict(PAPER_DESIGN)) if seed == 0 else random_case(rng)
    varrho = (0.5, 0.5, 1.0) if seed == 0 else tuple(rng.uniform(0, 3, 3))
    theta_d = math.pi / 3
    x = random_measurements(rng)
    law = BaselineLaw(ControllerGains(**g, varrho=varrho), DesignModel(**d), theta_d)
    u, varpi = law.evaluate(0.0, as_vector(x))
    u_ref, w_ref = paper_baseline_commands(x, g, d, theta_d, varrho)
    assert close(varpi, w_ref)
    assert close(u, u_ref)


def test_baseline_sgn_of_zero_is_zero():
    # every varpi_i exactly 0 (exact binary fractions), so u_i is the model-based part only
    x = dict.fromkeys(MEASUREMENT_NAMES, 0.0)
    x.update(alpha_tip=0.5, gamma_slope_tip=0.25, x_tip_dot=0.25,      # varpi1 = 0
             alpha_tip_dot=-0.75, alpha_slope_tip=0.75,                  # varpi2 = 0
             theta=1.5, theta_dot=-0.5)                                  # varpi3 = 0 (theta_d=1)
    law = BaselineLaw(theta_d=1.0)
    u, varpi = law.evaluate(0.0, as_vector(x))
    assert varpi == [0.0, 0.0, 0.0]
    u_ref, _ = paper_baseline_commands(x, PAPER_GAINS, PAPER_DESIGN, 1.0, (0.5, 0.5, 1.0))
    assert close(u, u_ref)
    # and a sign flip of varpi moves u by exactly 2 varrho
    x2 = dict(x, x_tip_dot=0.25 + 2**-20)
    u2, w2 = law.evaluate(0.0, as_vector(x2))
    assert w2[0] > 0
    u2_ref, _ = paper_baseline_commands(x2, PAPER_GAINS, PAPER_DESIGN, 1.0, (0.5, 0.5, 1.0))
    assert close(u2, u2_ref)


def test_controllers_use_their_design_model_not_fixed_values():
    rng = np.random.default_rng(7)
    x = random_measurements(rng)
    d = dict(PAPER_DESIGN, K=3.0, M=0.7, EI=12.0, J=0.3, I_h=2.5, omega=0.9)
    law = AdaptiveFTCLaw(design=DesignModel(**d))
    u, _ = law.evaluate(0.0, as_vector(x))
    u_ref, _, _ = paper_adaptive_commands(x, PAPER_GAINS, d, math.pi / 3, [1] * 3, [0] * 3)
    assert close(u, u_ref)


# ---------------------------------------------------------------------------------------
# 2. adaptive laws (34)-(35) against their closed-form solution at held inputs
# ---------------------------------------------------------------------------------------
def closed_form_estimates(t, varpi, bracket_terms, q0, Q0, phi, varphi):
    """Exact solution of (34)-(35) with varpi_i and b_i constant, phi_i != varphi_i.

    Q' = c - varphi Q,            c = varpi tanh(varpi)
    q' = -phi q + A + G Q(t),     A = -varpi b,  G = varpi tanh(varpi)   (omega f = b - tanh Q)
    """
    q, Q = [], []
    for i in range(3):
        w, b, ph, vph = varpi[i], bracket_terms[i], phi[i], varphi[i]
        G = w * math.tanh(w)
        A = -w * b
        Q_inf = G / vph
        Qt = Q_inf + (Q0[i] - Q_inf) * math.exp(-vph * t)
        C = G * (Q0[i] - Q_inf) / (ph - vph)
        qt = (q0[i] * math.exp(-ph * t) + (A + G * Q_inf) / ph * (1 - math.exp(-ph * t))
              + C * (math.exp(-vph * t) - math.exp(-ph * t)))
        q.append(qt)
        Q.append(Qt)
    return q, Q


def held_input_setup(phi, varphi, seed=3):
    rng = np.random.default_rng(seed)
    x = random_measurements(rng, scale=0.3)
    gains = ControllerGains(phi=phi, varphi=varphi)
    q0, Q0 = [1.3, 0.8, 2.0], [0.4, -0.2, 1.1]
    # b_i of the paper: omega f_i with Qhat = 0
    _, w, f = paper_adaptive_commands(x, PAPER_GAINS, PAPER_DESIGN, math.pi / 3,
                                      [1, 1, 1], [0, 0, 0])
    bracket = f * PAPER_DESIGN["omega"]
    return x, gains, q0, Q0, w, bracket


def run_constant(gains, x, q0, Q0, H, n_steps):
    law = AdaptiveFTCLaw(gains, qhat_initial=q0, Qhat_initial=Q0)
    m = as_vector(x)
    for n in range(n_steps):
        law.do_step(n * H, H, m)
    return law


def test_adaptive_states_converge_at_rk4_order_to_closed_form():
    phi, varphi = (0.7, 1.3, 2.1), (1.9, 0.4, 1.1)
    x, gains, q0, Q0, w, b = held_input_setup(phi, varphi)
    T = 1.0
    q_ex, Q_ex = closed_form_estimates(T, w, b, q0, Q0, phi, varphi)
    errors = []
    for n_steps in (32, 64, 128, 256):
        H = T / n_steps
        law = run_constant(gains, x, q0, Q0, H, n_steps)
        assert law.substep_count(H) == 1  # the order is the scheme's, not the sub-stepping's
        errors.append(max(np.max(np.abs(np.subtract(law.qhat, q_ex))),
                          np.max(np.abs(np.subtract(law.Qhat, Q_ex)))))
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all(np.abs(orders - 4.0) < 0.3), (errors, orders)
    assert errors[-1] < 1e-8


def test_substeps_keep_large_steps_accurate():
    phi, varphi = (0.7, 1.3, 2.1), (1.9, 0.4, 1.1)
    x, gains, q0, Q0, w, b = held_input_setup(phi, varphi, seed=5)
    law = AdaptiveFTCLaw(gains, qhat_initial=q0, Qhat_initial=Q0)
    assert law.substep_count(1.0) == math.ceil(2.1 / 0.1)
    assert law.substep_count(1e-3) == 1
    law.do_step(0.0, 1.0, as_vector(x))   # one communication step of 1 s
    q_ex, Q_ex = closed_form_estimates(1.0, w, b, q0, Q0, phi, varphi)
    scale = max(map(abs, q_ex + Q_ex))
    assert close(law.qhat, q_ex, rtol=1e-6 * scale) and close(law.Qhat, Q_ex, rtol=1e-6 * scale)


def test_a_step_needing_too_many_substeps_is_refused_and_changes_nothing():
    """At the paper's rates (0.001 1/s) one sub-step covers 100 s: a step of 1e9 s would need
    1e7 RK4 sub-steps (minutes of work where Ctrl-C cannot reach); it is refused at once."""
    from fmus.controller.laws import MAX_SUBSTEPS, RK4_MAX_LEAKAGE_STEP

    x, gains, q0, Q0, w, b = held_input_setup((0.001,) * 3, (0.001,) * 3, seed=3)
    law = AdaptiveFTCLaw(gains, qhat_initial=q0, Qhat_initial=Q0)
    largest = MAX_SUBSTEPS * RK4_MAX_LEAKAGE_STEP / 0.001
    assert law.substep_count(largest) == MAX_SUBSTEPS
    before = law.get_state()
    needed = math.ceil(1e9 * 0.001 / RK4_MAX_LEAKAGE_STEP)
    expected = rf"needs {needed} RK4 sub-steps.*<= {re.escape(f'{largest:g}')} s"
    with pytest.raises(ValueError, match=expected):
        law.do_step(0.0, 1e9, as_vector(x))
    assert law.get_state() == before


def test_paper_gains_follow_closed_form():
    x, gains, q0, Q0, w, b = held_input_setup((0.001,) * 3, (0.001,) * 3, seed=11)
    gains = ControllerGains(phi=(0.001, 0.002, 0.003), varphi=(0.0015, 0.001, 0.004))
    law = run_constant(gains, x, q0, Q0, 1e-3, 2000)
    q_ex, Q_ex = closed_form_estimates(2.0, w, b, q0, Q0, gains.phi, gains.varphi)
    assert close(law.qhat, q_ex, rtol=1e-10) and close(law.Qhat, Q_ex, rtol=1e-10)


def test_evaluate_is_pure_and_do_step_uses_values_at_start_of_step():
    rng = np.random.default_rng(2)
    x = as_vector(random_measurements(rng))
    law = AdaptiveFTCLaw(qhat_initial=(1.5, 2.0, 0.7), Qhat_initial=(0.1, 0.2, 0.3))
    s0 = law.get_state()
    u_a = law.evaluate(0.0, x)
    u_b = law.evaluate(0.0, x)
    assert u_a == u_b and law.get_state() == s0
    law.do_step(0.0, 0.01, x)
    # commands now use the updated estimates: u_i = qhat_i f_i with the new qhat, Qhat
    u, _ = law.evaluate(0.01, x)
    u_ref, _, _ = paper_adaptive_commands(dict(zip(MEASUREMENT_NAMES, x)), PAPER_GAINS,
                                          PAPER_DESIGN, math.pi / 3, law.qhat, law.Qhat)
    assert close(u, u_ref) and law.get_state() != s0


# ---------------------------------------------------------------------------------------
# 3. backward-difference estimator (Remark 3)
# ---------------------------------------------------------------------------------------
FREQS = np.array([1.0, 2.3, 0.7, 3.1, 1.7])
PHASES = np.array([0.1, -0.4, 1.2, 0.5, 2.0])


def signal(t):
    return list(np.sin(FREQS * t + PHASES))


def signal_rate(t):
    return FREQS * np.cos(FREQS * t + PHASES)


def estimate_error(order, h, ratios):
    """Error of the estimate at t* = 1 after samples spaced h*ratios (last ratio = newest)."""
    t_star = 1.0
    steps = np.array(ratios) * h
    times = t_star - np.cumsum(steps[::-1])[::-1]   # earlier sample times, oldest first
    est = BackwardDifferenceEstimator(order)
    for t in times:
        est.commit(float(t), signal(float(t)))
    return float(np.max(np.abs(np.array(est.estimate(t_star, signal(t_star)))
                               - signal_rate(t_star))))


@pytest.mark.parametrize("order", [1, 2])
@pytest.mark.parametrize("ratios", [(1.0, 1.0, 1.0), (1.0, 0.6, 1.4), (1.0, 1.7, 0.5)],
                         ids=["uniform", "nonuniform-a", "nonuniform-b"])
def test_backward_difference_order(order, ratios):
    hs = [0.02, 0.01, 0.005, 0.0025]
    errors = [estimate_error(order, h, ratios) for h in hs]
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all(np.abs(orders - order) < 0.3), (errors, orders)


def test_backward_difference_exact_on_polynomials_nonuniform():
    # order 1 is exact for lines, order 2 (non-uniform 3-point formula) for parabolas
    times = [0.0, 0.3, 0.35]
    t_now = 0.8
    line = lambda t: [2.0 * t - 1.0] * 5                                   # noqa: E731
    parab = lambda t: [3.0 * t * t - t + 0.5, -t * t, t, 1.0, 2 * t * t]   # noqa: E731
    parab_rate = [6.0 * t_now - 1.0, -2.0 * t_now, 1.0, 0.0, 4 * t_now]
    e1, e2 = BackwardDifferenceEstimator(1), BackwardDifferenceEstimator(2)
    for t in times:
        e1.commit(t, line(t))
        e2.commit(t, parab(t))
    assert close(e1.estimate(t_now, line(t_now)), [2.0] * 5)
    assert close(e2.estimate(t_now, parab(t_now)), parab_rate)


def test_estimator_start_up_and_purity():
    e2 = BackwardDifferenceEstimator(2)
    assert e2.estimate(0.0, [1.0, 2, 3, 4, 5]) == [0.0] * 5      # no history: at rest
    e2.commit(0.0, [1.0, 2, 3, 4, 5])
    # one sample: first order
    assert close(e2.estimate(0.5, [2.0, 2, 3, 4, 4]), [2.0, 0, 0, 0, -2.0])
    s = e2.get_state()
    assert e2.estimate(0.5, [2.0, 2, 3, 4, 4]) == e2.estimate(0.5, [2.0, 2, 3, 4, 4])
    assert e2.get_state() == s                                    # estimate is pure
    with pytest.raises(ValueError, match=r"t = 0\.0"):
        e2.commit(0.0, [0.0] * 5)                                 # not later than the held one
    with pytest.raises(ValueError, match="order"):
        BackwardDifferenceEstimator(3)


@pytest.mark.parametrize("mode", [1, 2])
def test_law_uses_estimated_rates_in_modes_1_and_2(mode):
    rng = np.random.default_rng(20 + mode)
    d = dict(PAPER_DESIGN, arm_length=1.3)
    law = AdaptiveFTCLaw(design=DesignModel(**d), derivative_mode=mode)
    mode0 = AdaptiveFTCLaw(design=DesignModel(**d))
    times = [0.0, 0.01, 0.025, 0.03]
    samples = [random_measurements(rng) for _ in times]
    for n, t in enumerate(times):
        x = samples[n]
        # reference rates from the held position samples (order-1 at start-up)
        if n == 0:
            rates = {p: 0.0 for p in POSITION_NAMES}
        elif n == 1 or mode == 1:
            h = t - times[n - 1]
            rates = {p: (x[p] - samples[n - 1][p]) / h for p in POSITION_NAMES}
        else:
            t0, t1 = times[n - 2], times[n - 1]
            h1, h2 = t1 - t0, t - t1
            rates = {p: (samples[n - 2][p] * h2 / (h1 * (h1 + h2))
                         - samples[n - 1][p] * (h1 + h2) / (h1 * h2)
                         + x[p] * (h1 + 2 * h2) / (h2 * (h1 + h2))) for p in POSITION_NAMES}
        x_est = dict(x, theta_dot=rates["theta"], gamma_tip_dot=rates["gamma_tip"],
                     gamma_slope_tip_dot=rates["gamma_slope_tip"],
                     alpha_tip_dot=rates["alpha_tip"],
                     alpha_slope_tip_dot=rates["alpha_slope_tip"])
        x_est["x_tip_dot"] = d["arm_length"] * x_est["theta_dot"] + x_est["gamma_tip_dot"]
        u, w = law.evaluate(t, as_vector(x))   # its velocity entries are ignored
        u_ref, w_ref, _ = paper_adaptive_commands(x_est, PAPER_GAINS, d, math.pi / 3,
                                                  law.qhat, law.Qhat)
        assert close(w, w_ref, 1e-10) and close(u, u_ref, 1e-10)
        # the adaptive update uses the same estimated rates
        mode0.set_state(law.get_state()[:6])
        H = 0.005
        law.do_step(t, H, as_vector(x))
        mode0.do_step(t, H, as_vector(x_est))
        assert close(law.get_state()[:6], mode0.get_state(), 1e-10)


# ---------------------------------------------------------------------------------------
# 4. rollback
# ---------------------------------------------------------------------------------------
_no_error = contextlib.nullcontext


def drive(law, ts, hs, xs, start, stop):
    out = []
    for n in range(start, stop):
        u, w = law.evaluate(ts[n], xs[n])
        law.do_step(ts[n], hs[n], xs[n])
        extra = (law.qhat + law.Qhat) if isinstance(law, AdaptiveFTCLaw) else []
        out.append((u, w, extra))
    return out


@pytest.mark.parametrize("kind,mode", [("adaptive", 0), ("adaptive", 1), ("adaptive", 2),
                                       ("baseline", 1), ("baseline", 2)])
def test_rollback_is_bit_exact(kind, mode):
    rng = np.random.default_rng(40 + mode)
    gains = ControllerGains(phi=(0.3, 0.2, 0.1), varphi=(0.05, 0.4, 0.2))
    make = (lambda: AdaptiveFTCLaw(gains, derivative_mode=mode)) if kind == "adaptive" \
        else (lambda: BaselineLaw(gains, derivative_mode=mode))
    hs = list(rng.uniform(0.001, 0.01, 12))
    ts = list(np.concatenate([[0.0], np.cumsum(hs)[:-1]]))
    xs = [as_vector(random_measurements(rng)) for _ in hs]
    law = make()
    drive(law, ts, hs, xs, 0, 5)
    saved = law.get_state()
    assert all(type(v) is float for v in saved) and len(saved) == law.state_size()
    first = drive(law, ts, hs, xs, 5, 12)
    law.set_state(saved)
    assert drive(law, ts, hs, xs, 5, 12) == first
    fresh = make()                      # the state alone is enough: a new object resumes too
    fresh.set_state(saved)
    assert drive(fresh, ts, hs, xs, 5, 12) == first
    # and without the saved state the continuation differs (the test can fail)
    assert drive(make(), ts, hs, xs, 5, 12) != first
    # a rolled-back law may not go back in time without set_state
    with pytest.raises(ValueError, match="t = ") if mode else _no_error():
        law.do_step(ts[5], hs[5], xs[5])


def test_set_state_rejects_wrong_length():
    with pytest.raises(ValueError, match="state"):
        AdaptiveFTCLaw(derivative_mode=2).set_state([0.0] * 6)


@pytest.mark.parametrize("kind", ["adaptive", "baseline"])
@pytest.mark.parametrize("entry, value, name", [
    (1, float("nan"), "state[1] (time of held sample 1)"),
    (1, float("inf"), "state[1] (time of held sample 1)"),
    (4, float("nan"), "state[4] (held sample 1, value 3)"),
    (7, float("-inf"), "state[7] (time of held sample 2)"),
    (12, float("nan"), "state[12] (held sample 2, value 5)"),
    (7, 0.5, "state[7] (time of held sample 2)"),     # not later than sample 1 (t = 0.5)
    (7, 0.25, "state[7] (time of held sample 2)"),
])
def test_set_state_rejects_bad_held_samples(kind, entry, value, name):
    """Held samples must have finite times, later for the newer, and finite values: otherwise
    the estimate divides by a zero or NaN spacing (a ZeroDivisionError or NaN rates later)."""
    law = AdaptiveFTCLaw(derivative_mode=2) if kind == "adaptive" else BaselineLaw(derivative_mode=2)
    offset = 6 if kind == "adaptive" else 0
    held = [2.0, 0.5, 1.0, 2.0, 3.0, 4.0, 5.0, 0.75, 1.0, 2.0, 3.0, 4.0, 5.0]
    law.set_state([1.0] * offset + held)          # a good state is taken
    good = law.get_state()
    bad = list(held)
    bad[entry] = value
    with pytest.raises(ValueError) as ei:
        law.set_state([1.0] * offset + bad)
    assert_names(ei, name, value)
    assert law.get_state() == good                # refused: nothing changed
    # the slots past the sample count are not samples: anything goes there
    unused = [1.0, 0.5, 1.0, 2.0, 3.0, 4.0, 5.0, float("nan"), *[float("nan")] * 5]
    law.set_state([1.0] * offset + unused)


# ---------------------------------------------------------------------------------------
# 5. bad parameters and inputs
# ---------------------------------------------------------------------------------------
def assert_names(excinfo, name, value):
    msg = str(excinfo.value)
    assert re.search(r"(?<!\w)" + re.escape(name) + r"(?!\w)", msg), msg
    assert str(value) in msg and "allowed" in msg, msg


@pytest.mark.parametrize("name", ["k", "k1", "k2", "k3", "k4"])
@pytest.mark.parametrize("value", [-1.0, float("nan"), float("inf")])
def test_bad_scalar_gain(name, value):
    with pytest.raises(ValueError) as ei:
        ControllerGains(**{name: value})
    assert_names(ei, name, value)


@pytest.mark.parametrize("name", ["phi", "varphi", "varrho"])
def test_bad_channel_gain(name):
    with pytest.raises(ValueError) as ei:
        ControllerGains(**{name: (0.1, -0.5, 0.1)})
    assert_names(ei, f"{name}[2]", -0.5)
    with pytest.raises(ValueError) as ei:
        ControllerGains(**{name: (0.1, 0.1, float("nan"))})
    assert_names(ei, f"{name}[3]", "nan")
    with pytest.raises(ValueError, match=name):
        ControllerGains(**{name: (0.1, 0.1)})


@pytest.mark.parametrize("name", list(PAPER_DESIGN))
@pytest.mark.parametrize("value", [0.0, -2.0, float("nan")])
def test_bad_design_model(name, value):
    with pytest.raises(ValueError) as ei:
        DesignModel(**{name: value})
    assert_names(ei, name, value)
    assert "(0, inf)" in str(ei.value)


def test_zero_gains_allowed():
    ControllerGains(k=0.0, phi=(0, 0, 0), varrho=(0, 0, 0))


def test_bad_law_arguments():
    with pytest.raises(ValueError) as ei:
        AdaptiveFTCLaw(theta_d=float("nan"))
    assert_names(ei, "theta_d", "nan")
    with pytest.raises(ValueError) as ei:
        AdaptiveFTCLaw(qhat_initial=(1.0, float("inf"), 1.0))
    assert_names(ei, "qhat_initial[2]", "inf")
    with pytest.raises(ValueError) as ei:
        AdaptiveFTCLaw(Qhat_initial=(0.0, 0.0, float("nan")))
    assert_names(ei, "Qhat_initial[3]", "nan")
    for cls in (AdaptiveFTCLaw, BaselineLaw):
        with pytest.raises(ValueError) as ei:
            cls(derivative_mode=3)
        assert_names(ei, "derivative_mode", 3)
        law = cls()
        x = [0.0] * 11
        for H in (0.0, -1e-3, float("nan")):
            with pytest.raises(ValueError) as ei:
                law.do_step(0.0, H, x)
            assert_names(ei, "H", H)
        with pytest.raises(ValueError) as ei:
            law.evaluate(float("nan"), x)
        assert_names(ei, "t", "nan")
        with pytest.raises(ValueError, match="11"):
            law.evaluate(0.0, x[:10])


@pytest.mark.parametrize("mode", [0, 2])
@pytest.mark.parametrize("cls", [AdaptiveFTCLaw, BaselineLaw])
@pytest.mark.parametrize("index", range(11))
@pytest.mark.parametrize("bad", [float("nan"), float("inf"), float("-inf")])
def test_non_finite_measurement_named(mode, cls, index, bad):
    law = cls(derivative_mode=mode)
    x = [0.1] * 11
    x[index] = bad
    s0 = law.get_state()
    for call in (lambda: law.evaluate(0.0, x), lambda: law.do_step(0.0, 0.01, x)):
        with pytest.raises(ValueError) as ei:
            call()
        assert_names(ei, MEASUREMENT_NAMES[index], bad)
    assert law.get_state() == s0     # a rejected step changes nothing

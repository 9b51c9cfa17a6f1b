"""FMU-level tests of the AdaptiveFTC (eqs 28-35) and BaselineController (eqs 67-69) FMUs.

The FMUs are loaded as black boxes through fmpy. The control laws, the closed-form solution of
the adaptive laws (34)-(35) and the true derivatives of the test signals are written out here
from the controller README (fmus/controller/README.md) and fmus/interface.py; nothing is taken from the project's code.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from fmpy import simulate_fmu
from fmpy.validation import validate_fmu

from fmi_harness import (entered,
                         refused_then_discards,
                         model_description, started)

# fmus/interface.py: the plant outputs the controllers read, with their SI units
MEASUREMENTS = {
    "theta": "rad", "theta_dot": "rad/s", "gamma_tip": "m", "gamma_tip_dot": "m/s",
    "gamma_slope_tip": "1", "gamma_slope_tip_dot": "1/s", "alpha_tip": "rad",
    "alpha_tip_dot": "rad/s", "alpha_slope_tip": "rad/m", "alpha_slope_tip_dot": "rad/(m.s)",
    "x_tip_dot": "m/s",
}
NAMES = tuple(MEASUREMENTS)
COMMANDS = ("tip_force_command", "tip_moment_command", "hub_torque_command")
COMMAND_UNITS = ("N", "N.m", "N.m")
VARPI = ("varpi[1]", "varpi[2]", "varpi[3]")
QHAT = ("qhat[1]", "qhat[2]", "qhat[3]")
BIG_QHAT = ("Qhat[1]", "Qhat[2]", "Qhat[3]")
# the measurements each command uses in eqs 28-33 / 67-69 (derivative_mode 0)
USED_BY = {
    COMMANDS[0]: {"x_tip_dot", "alpha_tip", "gamma_slope_tip", "alpha_tip_dot", "gamma_slope_tip_dot"},
    COMMANDS[1]: {"alpha_tip_dot", "alpha_slope_tip", "alpha_slope_tip_dot"},
    COMMANDS[2]: {"theta", "theta_dot"},
}

# the paper's Section 4 design
PAPER = dict(k=30.0, k1=55.0, k2=150.0, k3=300.0, k4=1.0, omega=1.5, K=2.0, M=2.0, EI=10.0,
             J=0.1, I_h=1.0, theta_d=math.pi / 3, varrho=(0.5, 0.5, 1.0))
CONTROLLERS = ("AdaptiveFTC", "BaselineController")


@pytest.fixture(scope="module", params=CONTROLLERS)
def controller(request, fmu_dir):
    """(model identifier, FMU path) of each controller."""
    return request.param, fmu_dir / f"{request.param}.fmu"


@pytest.fixture(scope="module")
def adaptive(fmu_dir) -> Path:
    return fmu_dir / "AdaptiveFTC.fmu"


@pytest.fixture(scope="module")
def baseline(fmu_dir) -> Path:
    return fmu_dir / "BaselineController.fmu"



# ------------------------------------------------------------------ the laws, written out
def brackets(m, p):
    """varpi (28)-(29) and the model-based brackets of (31)-(33) / (67)-(69) without the
    tanh/sgn terms."""
    e = m["theta"] - p["theta_d"]
    varpi1 = m["x_tip_dot"] - m["alpha_tip"] + m["gamma_slope_tip"]
    varpi2 = m["alpha_tip_dot"] + m["alpha_slope_tip"]
    varpi3 = e + m["theta_dot"]
    b1 = (-p["K"] * (m["alpha_tip"] - m["gamma_slope_tip"])
          + p["M"] * (m["alpha_tip_dot"] - m["gamma_slope_tip_dot"]) - p["k"] * varpi1)
    b2 = -p["k1"] * varpi2 + p["EI"] * m["alpha_slope_tip"] - p["J"] * m["alpha_slope_tip_dot"]
    b3 = -p["k2"] * varpi3 - p["k3"] * e - p["I_h"] * m["theta_dot"] - p["k4"] * m["theta_dot"]
    return (varpi1, varpi2, varpi3), (b1, b2, b3)


def adaptive_law(m, p, qhat, Qhat):
    """u_i = qhat_i f_i, f_i = (b_i - tanh(varpi_i) Qhat_im)/omega (eqs 30-33); also varpi."""
    varpi, b = brackets(m, p)
    f = [(b[i] - math.tanh(varpi[i]) * Qhat[i]) / p["omega"] for i in range(3)]
    return [qhat[i] * f[i] for i in range(3)], list(varpi)


def baseline_law(m, p):
    """law_i = b_i - sgn(varpi_i) varrho_i (eqs 67-69); also varpi."""
    varpi, b = brackets(m, p)
    sgn = lambda x: (x > 0) - (x < 0)  # noqa: E731
    return [b[i] - sgn(varpi[i]) * p["varrho"][i] for i in range(3)], list(varpi)


def fmu_parameters(p, identifier, qhat0=None, Qhat0=None, extra=None):
    """FMU parameter values of the design ``p`` (names as in the model description)."""
    values = {name: p[name] for name in ("k", "k1", "k2", "k3", "k4", "K", "M", "EI", "J", "I_h",
                                         "theta_d")}
    if identifier == "AdaptiveFTC":
        values["omega"] = p["omega"]
        for i in range(3):
            if qhat0 is not None:
                values[f"qhat_initial[{i + 1}]"] = qhat0[i]
            if Qhat0 is not None:
                values[f"Qhat_initial[{i + 1}]"] = Qhat0[i]
    else:
        values.update({f"varrho[{i + 1}]": p["varrho"][i] for i in range(3)})
    values.update(extra or {})
    return values


def random_design(rng):
    p = {name: float(rng.uniform(0.1, 100.0)) for name in ("k", "k1", "k2", "k3", "k4")}
    p.update({name: float(rng.uniform(0.1, 10.0)) for name in ("omega", "K", "M", "EI", "J", "I_h")})
    p["theta_d"] = float(rng.uniform(-1.0, 2.0))
    p["varrho"] = tuple(float(x) for x in rng.uniform(0.0, 3.0, 3))
    return p


def random_measurements(rng):
    return dict(zip(NAMES, (float(x) for x in rng.normal(0.0, 0.6, len(NAMES)))))


# ------------------------------------------------------------------ 1. model description
def test_model_description_valid_documented_and_dependencies(controller):
    identifier, fmu = controller
    assert validate_fmu(str(fmu)) == []
    md = model_description(fmu)
    by_name = {v.name: v for v in md.modelVariables}
    for variable in md.modelVariables:
        assert variable.description, f"{variable.name} has no description"
        if variable.type == "Real":
            assert variable.unit, f"{variable.name} has no unit"
    inputs = {v.name for v in md.modelVariables if v.causality == "input"}
    assert inputs == set(NAMES)
    for name, unit in MEASUREMENTS.items():
        assert by_name[name].unit == unit, name
    for name, unit in zip(COMMANDS, COMMAND_UNITS):
        assert by_name[name].causality == "output" and by_name[name].unit == unit

    dependencies = {o.variable.name: {d.name for d in o.dependencies} for o in md.outputs}
    expected_outputs = {*COMMANDS, *VARPI}
    if identifier == "AdaptiveFTC":
        expected_outputs |= {*QHAT, *BIG_QHAT}
        for name in (*QHAT, *BIG_QHAT):
            assert dependencies[name] == set(), name
    assert set(dependencies) == expected_outputs
    for name in (*COMMANDS, *VARPI):
        assert dependencies[name] <= set(NAMES)
    for command, used in USED_BY.items():
        assert used <= dependencies[command], command
    assert {"x_tip_dot", "alpha_tip", "gamma_slope_tip"} <= dependencies["varpi[1]"]
    assert {"alpha_tip_dot", "alpha_slope_tip"} <= dependencies["varpi[2]"]
    assert {"theta", "theta_dot"} <= dependencies["varpi[3]"]


# ------------------------------------------------------------------ 2. the laws at a point
def assert_close(actual, expected, scale=1.0):
    np.testing.assert_allclose(actual, expected, rtol=1e-12, atol=1e-12 * scale)


@pytest.mark.parametrize("seed", [0, 11, 12, 13], ids=["paper", "random1", "random2", "random3"])
def test_adaptive_commands_are_eqs_28_to_33(adaptive, seed):
    rng = np.random.default_rng(seed)
    p = PAPER if seed == 0 else random_design(rng)
    cases = [(None, None, (1.0, 1.0, 1.0), (0.0, 0.0, 0.0))]
    q0, Q0 = tuple(rng.uniform(0.5, 5.0, 3)), tuple(rng.uniform(0.0, 3.0, 3))
    cases.append((q0, Q0, q0, Q0))
    for qhat0, Qhat0, qhat, Qhat in cases:
        with started(adaptive, fmu_parameters(p, "AdaptiveFTC", qhat0, Qhat0)) as instance:
            assert instance.get([*QHAT, *BIG_QHAT]) == [*qhat, *Qhat]
            for _ in range(4):  # several measurement vectors at the same communication point
                m = random_measurements(rng)
                instance.set(m)
                commands, varpi = adaptive_law(m, p, qhat, Qhat)
                out = instance.get([*COMMANDS, *VARPI])
                assert_close(out[:3], commands, scale=max(map(abs, commands)))
                assert_close(out[3:], varpi)
            # after a step: the same law with the FMU's current estimates
            instance.do_step(0.0, 0.01)
            m = random_measurements(rng)
            instance.set(m)
            estimates = instance.get([*QHAT, *BIG_QHAT])
            assert estimates != [*qhat, *Qhat]
            commands, _ = adaptive_law(m, p, estimates[:3], estimates[3:])
            assert_close(instance.get(COMMANDS), commands, scale=max(map(abs, commands)))


@pytest.mark.parametrize("seed", [0, 21, 22, 23], ids=["paper", "random1", "random2", "random3"])
def test_baseline_commands_are_eqs_67_to_69(baseline, seed):
    rng = np.random.default_rng(seed)
    p = PAPER if seed == 0 else random_design(rng)
    with started(baseline, fmu_parameters(p, "BaselineController")) as instance:
        for k in range(6):
            m = random_measurements(rng)
            instance.set(m)
            commands, varpi = baseline_law(m, p)
            out = instance.get([*COMMANDS, *VARPI])
            assert_close(out[:3], commands, scale=max(map(abs, commands)))
            assert_close(out[3:], varpi)
            instance.do_step(0.01 * k, 0.01)


def test_baseline_sgn_of_zero_is_zero(baseline):
    """sgn(0) = 0 (the project's documented convention; the paper leaves sgn(0) open):
    at rest on target every varpi is 0 and the sgn terms vanish."""
    m = dict.fromkeys(NAMES, 0.0)
    m["theta"] = PAPER["theta_d"]
    with started(baseline) as instance:
        instance.set(m)
        assert instance.get([*COMMANDS, *VARPI]) == [0.0] * 6


# ------------------------------------------------------------------ 3. adaptive laws (34)-(35)
def closed_form(t, m, p, phi, varphi, q0, Q0):
    """Exact solution of (34)-(35) with the measurements held: per channel, with
    varpi = w, tanh(w) = th and the bracket b constant,
    Qhat' = w th - varphi Qhat,  qhat' = -w (b - th Qhat) - phi qhat."""
    varpi, b = brackets(m, p)
    q, Q = [], []
    for i in range(3):
        w, th, ph, vph = varpi[i], math.tanh(varpi[i]), phi[i], varphi[i]
        Q_inf = w * th / vph
        Q.append(Q_inf + (Q0[i] - Q_inf) * math.exp(-vph * t))
        c0 = -w * b[i] + w * th * Q_inf
        c1 = w * th * (Q0[i] - Q_inf)
        # int_0^t exp(-ph (t - tau)) exp(-vph tau) dtau (limit t exp(-ph t) for ph = vph)
        G = (t * math.exp(-ph * t) if ph == vph
             else (math.exp(-vph * t) - math.exp(-ph * t)) / (ph - vph))
        q.append(q0[i] * math.exp(-ph * t) - c0 / ph * math.expm1(-ph * t) + c1 * G)
    return q, Q


def run_held(fmu, parameters, m, h, n):
    """qhat/Qhat at t = 0, h, ..., n h with the measurements held at m."""
    with started(fmu, parameters) as instance:
        instance.set(m)
        rows = [instance.get([*QHAT, *BIG_QHAT])]
        for k in range(n):
            instance.do_step(k * h, h)
            rows.append(instance.get([*QHAT, *BIG_QHAT]))
    return np.array(rows)


def adaptive_errors(fmu, m, phi, varphi, q0, Q0, h, T):
    n = round(T / h)
    parameters = fmu_parameters(PAPER, "AdaptiveFTC", q0, Q0, {
        **{f"phi[{i + 1}]": phi[i] for i in range(3)},
        **{f"varphi[{i + 1}]": varphi[i] for i in range(3)}})
    rows = run_held(fmu, parameters, m, h, n)
    exact = np.array([np.concatenate(closed_form(k * h, m, PAPER, phi, varphi, q0, Q0))
                      for k in range(n + 1)])
    return np.max(np.abs(rows - exact), axis=0), np.max(np.abs(exact), axis=0)


M_HELD = dict(zip(NAMES, (1.2, 0.3, 0.05, -0.1, 0.2, 0.4, -0.15, 0.25, 0.3, -0.2, 0.6)))


def test_adaptive_states_follow_the_closed_form_at_fourth_order(adaptive):
    phi, varphi = (0.7, 1.3, 2.1), (1.9, 0.4, 1.1)
    q0, Q0 = (1.0, 1.5, 0.8), (0.2, 0.0, 0.5)
    coarse, scale = adaptive_errors(adaptive, M_HELD, phi, varphi, q0, Q0, 1 / 32, 1.0)
    fine, _ = adaptive_errors(adaptive, M_HELD, phi, varphi, q0, Q0, 1 / 64, 1.0)
    assert np.all(fine <= 1e-7 * np.maximum(scale, 1.0)), (fine, scale)
    ratio = coarse / fine
    assert np.all((ratio > 12.0) & (ratio < 20.0)), ratio   # RK4: 2^4 = 16


def test_adaptive_states_with_paper_leakage(adaptive):
    q0, Q0 = (1.0, 1.0, 1.0), (0.0, 0.0, 0.0)
    error, scale = adaptive_errors(adaptive, M_HELD, (0.001,) * 3, (0.001,) * 3, q0, Q0, 0.01, 2.0)
    assert np.all(error <= 1e-10 * np.maximum(scale, 1.0)), (error, scale)
    assert np.all(scale[:3] > 1.5)  # the estimates really moved


# ------------------------------------------------------------------ 4. derivative modes 1, 2
S = 1.3  # design arm length s: x_t(s) = s theta_t + gamma_t(s)

SIGNALS = {  # position: (f(t), f'(t))
    "theta": (lambda t: math.sin(t), lambda t: math.cos(t)),
    "gamma_tip": (lambda t: 0.1 * math.sin(1.3 * t + 0.2), lambda t: 0.13 * math.cos(1.3 * t + 0.2)),
    "gamma_slope_tip": (lambda t: 0.2 * math.cos(0.7 * t), lambda t: -0.14 * math.sin(0.7 * t)),
    "alpha_tip": (lambda t: 0.1 * math.sin(2 * t + 1), lambda t: 0.2 * math.cos(2 * t + 1)),
    "alpha_slope_tip": (lambda t: 0.5 * math.sin(1.7 * t + 0.5),
                        lambda t: 0.85 * math.cos(1.7 * t + 0.5)),
}


def positions_with_wrong_rates(t):
    m = {name: f(t) for name, (f, _) in SIGNALS.items()}
    m.update({name: 0.0 for name in NAMES if name not in SIGNALS})  # every rate input wrong
    return m


def true_measurements(t):
    m = {name: f(t) for name, (f, _) in SIGNALS.items()}
    m.update({f"{name}_dot": df(t) for name, (_, df) in SIGNALS.items()})
    m["x_tip_dot"] = S * m["theta_dot"] + m["gamma_tip_dot"]
    return m


def estimation_error(fmu, identifier, mode, h, t_end=1.0):
    """max_i |u_i(FMU, estimated rates) - u_i(true rates)| at t_end; for AdaptiveFTC both with
    the FMU's current estimates and divided by |qhat_i| (qhat_i itself depends on the step size
    through the zero-order hold of (34), at first order, which is not what is measured here)."""
    parameters = fmu_parameters(PAPER, identifier, extra={"derivative_mode": mode, "arm_length": S})
    n = round(t_end / h)
    with started(fmu, parameters) as instance:
        for k in range(n):
            instance.set(positions_with_wrong_rates(k * h))
            instance.get(COMMANDS)
            instance.do_step(k * h, h)
        instance.set(positions_with_wrong_rates(n * h))
        commands = instance.get(COMMANDS)
        if identifier == "AdaptiveFTC":
            estimates = instance.get([*QHAT, *BIG_QHAT])
            expected, _ = adaptive_law(true_measurements(t_end), PAPER, estimates[:3], estimates[3:])
            scale = [abs(q) for q in estimates[:3]]
        else:
            expected, _ = baseline_law(true_measurements(t_end), PAPER)
            scale = [1.0, 1.0, 1.0]
    return max(abs(a - b) / s for a, b, s in zip(commands, expected, scale))


@pytest.mark.parametrize("mode, order", [(1, 1), (2, 2)])
def test_derivative_modes_converge_at_their_order(controller, mode, order):
    identifier, fmu = controller
    errors = [estimation_error(fmu, identifier, mode, h) for h in (1 / 32, 1 / 64, 1 / 128)]
    ratios = [errors[0] / errors[1], errors[1] / errors[2]]
    assert errors[2] < (1.0 if order == 1 else 5e-3), errors   # mode 0 with these inputs: > 50
    for ratio in ratios:
        assert 0.8 * 2**order < ratio < 1.25 * 2**order, (errors, ratios)


def test_mode_0_uses_the_rate_inputs(controller):
    """Control: with the wrong (zero) rate inputs, mode 0 is far from the true-rate law."""
    identifier, fmu = controller
    assert estimation_error(fmu, identifier, 0, 1 / 32) > 1.0


# ------------------------------------------------------------------ 5. rollback
def measurements_at(k):
    return {name: 0.4 * math.sin(0.3 * k + j) + (math.pi / 3 if name == "theta" else 0.0)
            for j, name in enumerate(NAMES)}


def run_from(instance, k0, k1, h, outputs):
    out = []
    for k in range(k0, k1):
        instance.set(measurements_at(k))
        out.append(instance.get(outputs))
        instance.do_step(k * h, h)
    return out


ROLLBACK_CASES = [("AdaptiveFTC", 0), ("AdaptiveFTC", 2), ("BaselineController", 2),
                  ("BaselineController", 1)]


@pytest.mark.parametrize("serialized", [False, True], ids=["state", "serialized"])
@pytest.mark.parametrize("identifier, mode", ROLLBACK_CASES)
def test_rollback_is_bit_identical(fmu_dir, identifier, mode, serialized):
    fmu = fmu_dir / f"{identifier}.fmu"
    outputs = [*COMMANDS, *VARPI] + ([*QHAT, *BIG_QHAT] if identifier == "AdaptiveFTC" else [])
    parameters = {"derivative_mode": mode}
    h = 0.05
    with started(fmu, parameters) as instance:
        run_from(instance, 0, 10, h, outputs)
        at_snapshot = instance.get(outputs)
        state = instance.get_state()
        first = run_from(instance, 10, 30, h, outputs)
        if serialized:
            data = instance.serialize(state)
            instance.free_state(state)
            state = instance.deserialize(data)
        instance.set_state(state)
        instance.free_state(state)
        # the measurements of the snapshot are part of the state: same outputs straight away
        assert instance.get(outputs) == at_snapshot
        second = run_from(instance, 10, 30, h, outputs)
        assert instance.errors() == []
    assert second == first
    assert first[0] != first[-1]
    if serialized:  # a fresh (default-parameter) instance continues identically
        with started(fmu) as other:
            restored = other.deserialize(data)
            other.set_state(restored)
            other.free_state(restored)
            assert run_from(other, 10, 30, h, outputs) == first


def test_rollback_restores_the_held_samples(adaptive):
    """Mode 2: the estimate right after a rollback uses the samples held at the snapshot, not
    those committed later (a missed restore changes the commands, or fails: t not later than
    the newest held sample)."""
    h = 0.05
    with started(adaptive, {"derivative_mode": 2}) as instance:
        run_from(instance, 0, 10, h, COMMANDS)
        state = instance.get_state()
        instance.set(measurements_at(10))
        reference = instance.get(COMMANDS)
        run_from(instance, 10, 13, h, COMMANDS)
        instance.set_state(state)
        instance.free_state(state)
        instance.set(measurements_at(10))
        assert instance.get(COMMANDS) == reference
        instance.do_step(10 * h, h)
        assert instance.errors() == []


# ------------------------------------------------------------------ 6. bad parameters
BAD = [
    ("AdaptiveFTC", {"k": -1.0}, "k", "[0, inf)"),
    ("AdaptiveFTC", {"k3": -0.5}, "k3", "[0, inf)"),
    ("AdaptiveFTC", {"phi[2]": -0.1}, "phi[2]", "[0, inf)"),
    ("AdaptiveFTC", {"varphi[3]": -1.0}, "varphi[3]", "[0, inf)"),
    ("AdaptiveFTC", {"omega": 0.0}, "omega", "(0, inf)"),
    ("AdaptiveFTC", {"omega": -1.5}, "omega", "(0, inf)"),
    ("AdaptiveFTC", {"EI": 0.0}, "EI", "(0, inf)"),
    ("AdaptiveFTC", {"derivative_mode": 3}, "derivative_mode", "{0, 1, 2}"),
    ("BaselineController", {"k1": -2.0}, "k1", "[0, inf)"),
    ("BaselineController", {"k4": -1e-3}, "k4", "[0, inf)"),
    ("BaselineController", {"varrho[1]": -0.5}, "varrho[1]", "[0, inf)"),
    ("BaselineController", {"I_h": -1.0}, "I_h", "(0, inf)"),
    ("BaselineController", {"derivative_mode": 3}, "derivative_mode", "{0, 1, 2}"),
    ("BaselineController", {"derivative_mode": -1}, "derivative_mode", "{0, 1, 2}"),
]


def assert_refused_with_message(instance, call, t, name, allowed):
    """``call`` (the one that applies a bad value) fails with fmi2Error, with a message naming
    the variable and what is allowed, whatever loggingOn; no step is taken after it."""
    errors = refused_then_discards(instance, call, t, 0.01)
    assert any(f"{name} = " in text and allowed in text for _, text in errors), errors


def assert_new_instance_works(fmu, identifier):
    with started(fmu) as instance:
        m = random_measurements(np.random.default_rng(3))
        instance.set(m)
        law = (adaptive_law(m, PAPER, (1, 1, 1), (0, 0, 0)) if identifier == "AdaptiveFTC"
               else baseline_law(m, PAPER))[0]
        np.testing.assert_allclose(instance.get(COMMANDS), law, rtol=1e-12)
        instance.do_step(0.0, 0.01)
        assert instance.errors() == []


@pytest.mark.parametrize("identifier, parameters, name, allowed", BAD,
                         ids=[f"{i}-{n}={list(p.values())[0]}" for i, p, n, _ in BAD])
def test_bad_parameter_fails_initialization_and_names_it(fmu_dir, identifier, parameters, name,
                                                         allowed):
    fmu = fmu_dir / f"{identifier}.fmu"
    instance = entered(fmu)
    try:
        def apply():  # a NaN is refused by its setter, any other bad value by the exit
            instance.set(parameters)
            instance.exit_initialization()
        assert_refused_with_message(instance, apply, 0.0, name, allowed)
    finally:
        instance.free()
    assert_new_instance_works(fmu, identifier)


@pytest.mark.parametrize("name", ["alpha_slope_tip", "x_tip_dot", "gamma_tip"])
def test_nan_measurement_is_refused_and_named(controller, name):
    identifier, fmu = controller
    instance = started(fmu)
    try:
        instance.set(measurements_at(0))
        instance.do_step(0.0, 0.01)
        assert_refused_with_message(instance, lambda: instance.set({name: math.nan}), 0.01, name,
                                    "finite")
    finally:
        instance.free()
    assert_new_instance_works(fmu, identifier)


# ------------------------------------------------------------------ 7. fmpy.simulate_fmu
def measurement_input(t):
    columns = {name: 0.3 * np.sin((1.0 + 0.2 * j) * t + j) for j, name in enumerate(NAMES)}
    columns["theta"] = columns["theta"] + math.pi / 3 + 0.1
    return np.array(list(zip(t, *(columns[n] for n in NAMES))),
                    dtype=[("time", float)] + [(n, float) for n in NAMES])


def test_simulate_fmu_alone(controller):
    identifier, fmu = controller
    signals = measurement_input(np.linspace(0.0, 2.0, 201))
    expected_outputs = [*COMMANDS, *VARPI] + ([*QHAT, *BIG_QHAT] if identifier == "AdaptiveFTC" else [])
    result = simulate_fmu(str(fmu), stop_time=2.0, output_interval=0.01, input=signals)
    assert set(result.dtype.names) == {"time", *expected_outputs}
    assert len(result) == 201
    for name in expected_outputs:
        assert np.all(np.isfinite(result[name])), name

    # recorded together with the inputs, each row satisfies the law
    result = simulate_fmu(str(fmu), stop_time=2.0, output_interval=0.01, input=signals,
                          output=[*expected_outputs, *NAMES])
    for row in result:
        m = {name: float(row[name]) for name in NAMES}
        if identifier == "AdaptiveFTC":
            law, varpi = adaptive_law(m, PAPER, [row[n] for n in QHAT], [row[n] for n in BIG_QHAT])
        else:
            law, varpi = baseline_law(m, PAPER)
        np.testing.assert_allclose([row[n] for n in COMMANDS], law, rtol=1e-11, atol=1e-11)
        np.testing.assert_allclose([row[n] for n in VARPI], varpi, rtol=1e-12, atol=1e-12)
    if identifier == "AdaptiveFTC":
        first = result[0]
        assert [first[n] for n in (*QHAT, *BIG_QHAT)] == [1, 1, 1, 0, 0, 0]
        assert np.all(np.stack([result[n] for n in BIG_QHAT]) >= 0.0)   # (35) from Qhat(0) = 0
        assert np.any(np.stack([result[n] for n in QHAT]) != 1.0)

"""FMU-level tests of the FaultyActuator co-simulation FMU (fmus/actuator/README.md and fmus/interface.py).

The FMU is loaded as a black box through fmpy. Every expected value comes from the paper's
parameters (the paper's Section 4) and the formulas of fmus/actuator/README.md, written out here; none is read
back from the project's code.
"""

from __future__ import annotations

import math
import subprocess
from pathlib import Path

import numpy as np
import pytest
from fmpy import simulate_fmu
from fmpy.util import read_csv
from fmpy.validation import validate_fmu

from fmi_harness import (entered,
                         refused_then_discards,
                         model_description, module_command, started)

ROOT = Path(__file__).resolve().parents[2]
HYSTERESIS_CSV = ROOT / "examples" / "actuator_hysteresis.csv"

# The paper's actuators (Section 4), channel i = 1, 2, 3
CHANNELS = ("tip_force", "tip_moment", "hub_torque")
UNITS = ("N", "N.m", "N.m")
COMMANDS = tuple(f"{c}_command" for c in CHANNELS)
IDEALS = tuple(f"{c}_ideal" for c in CHANNELS)
EFFECTIVENESS = ("effectiveness[1]", "effectiveness[2]", "effectiveness[3]")
OMEGA = 1.5
A_R = (0.5, 0.1, 0.3)
A_L = (-0.3, -0.1, -0.3)
T_F = 1.0
VARSIGMA = (0.2, 0.5, 0.3)


@pytest.fixture(scope="module")
def fmu(fmu_dir) -> Path:
    return fmu_dir / "FaultyActuator.fmu"



def play(v, u, omega, a_r, a_l):
    """fmus/actuator/README.md: v_k = min(max(v_{k-1}, omega*(u_k - A_r)), omega*(u_k - A_l))."""
    return min(max(v, omega * (u - a_r)), omega * (u - a_l))


def sinusoid_loop(u, amplitude, omega, a_r, a_l):
    """Analytic backlash response to a sampled sinusoid that starts at rest at u = 0, rises
    first and has its extremes +-amplitude among the samples (the closed form of the play
    operator on monotone pieces): 0 until u = A_r, then the rising branch omega*(u - A_r) up to
    omega*(U - A_r); from the peak min(omega*(U - A_r), omega*(u - A_l)); from the trough
    max(omega*(-U - A_l), omega*(u - A_r))."""
    peak, trough = omega * (amplitude - a_r), omega * (-amplitude - a_l)
    phase, out = "first rise", []
    for x in u:
        if phase == "first rise":
            out.append(max(0.0, omega * (x - a_r)))
        elif phase == "fall":
            out.append(min(peak, omega * (x - a_l)))
        else:
            out.append(max(trough, omega * (x - a_r)))
        if x == amplitude:
            phase = "fall"
        elif x == -amplitude:
            phase = "rise"
    return np.array(out)


# ------------------------------------------------------------------ 1. model description
def test_model_description_valid_documented_and_dependencies(fmu):
    assert validate_fmu(str(fmu)) == []
    md = model_description(fmu)
    for variable in md.modelVariables:
        assert variable.description, f"{variable.name} has no description"
        if variable.type == "Real":
            assert variable.unit, f"{variable.name} has no unit"
    by_name = {v.name: v for v in md.modelVariables}
    for command, channel, ideal, unit in zip(COMMANDS, CHANNELS, IDEALS, UNITS):
        assert by_name[command].causality == "input" and by_name[command].unit == unit
        for name in (channel, ideal):
            assert by_name[name].causality == "output" and by_name[name].unit == unit
    for name in EFFECTIVENESS:
        assert by_name[name].causality == "output" and by_name[name].unit == "1"

    dependencies = {o.variable.name: [d.name for d in o.dependencies] for o in md.outputs}
    expected = {name: [command] for names in (CHANNELS, IDEALS)
                for name, command in zip(names, COMMANDS)}
    expected.update({name: [] for name in EFFECTIVENESS})
    assert dependencies == expected


# ------------------------------------------------------------------ 2. the hysteresis loop
def check_loop(time, u, v, tau, eff, amplitude, omega, a_r, a_l, varsigma, t_f):
    """The recorded (u, v) pairs trace the analytic loop, with its corner values; tau = eff*v."""
    assert np.max(np.abs(u)) == amplitude  # the input really arrived, peaks included
    np.testing.assert_allclose(v, sinusoid_loop(u, amplitude, omega, a_r, a_l), rtol=0, atol=1e-12)
    # corners: omega*(U - A_r) at the peak, omega*(-U - A_l) at the trough
    assert v.max() == pytest.approx(omega * (amplitude - a_r), abs=1e-12)
    assert v.min() == pytest.approx(omega * (-amplitude - a_l), abs=1e-12)
    # from rest, v = 0 until u reaches A_r
    first_peak = int(np.argmax(u == amplitude))
    rising = slice(0, first_peak + 1)
    assert np.all(v[rising][u[rising] <= a_r] == 0.0)
    assert np.all(v[rising][u[rising] > a_r + 1e-12] > 0.0)
    # flat for A_r - A_l after the peak: the plateau ends within one input sample of U - (A_r - A_l)
    trough = first_peak + int(np.argmax(u[first_peak:] == -amplitude))
    fall_u, fall_v = u[first_peak:trough + 1], v[first_peak:trough + 1]
    plateau_u = fall_u[np.isclose(fall_v, omega * (amplitude - a_r), rtol=0, atol=1e-12)]
    du = np.max(np.abs(np.diff(u)))
    assert 0.0 <= plateau_u.min() - (amplitude - (a_r - a_l)) <= du + 1e-12
    assert np.all(fall_v[fall_u < amplitude - (a_r - a_l) - 1e-12] < omega * (amplitude - a_r))
    # failure: tau = v before t_f, varsigma*v from t_f on
    np.testing.assert_array_equal(eff, np.where(time < t_f, 1.0, varsigma))
    np.testing.assert_allclose(tau, eff * v, rtol=1e-15, atol=0)


def test_fmpy_cli_traces_the_backlash_loop(fmu, tmp_path):
    out = tmp_path / "hysteresis.csv"
    variables = [*COMMANDS, *IDEALS, *CHANNELS, *EFFECTIVENESS]
    subprocess.run(module_command("fmpy", "simulate", fmu,
                    "--input-file", str(HYSTERESIS_CSV), "--stop-time", "6",
                    "--output-interval", "0.01", "--output-variables", *variables,
                    "--output-file", out), check=True, cwd=tmp_path, capture_output=True)
    result = read_csv(str(out))
    assert len(result) == 601
    for i in range(3):
        check_loop(result["time"], result[COMMANDS[i]], result[IDEALS[i]], result[CHANNELS[i]],
                   result[EFFECTIVENESS[i]], 2.0, OMEGA, A_R[i], A_L[i], VARSIGMA[i], T_F)


@pytest.mark.parametrize("start_values, omega, a_r, a_l", [
    ({}, OMEGA, A_R, A_L),
    ({"tip_force_slope": 2.0, "tip_force_right_crossing": 0.4, "tip_force_left_crossing": -0.6,
      "hub_torque_right_crossing": 1.1, "hub_torque_left_crossing": 0.2},
     (2.0, OMEGA, OMEGA), (0.4, A_R[1], 1.1), (-0.6, A_L[1], 0.2)),
], ids=["paper", "changed"])
def test_simulate_fmu_traces_the_backlash_loop(fmu, start_values, omega, a_r, a_l):
    omega = omega if isinstance(omega, tuple) else (omega,) * 3
    t = np.arange(0, 601) * 0.005                      # 3 s, period 2 s, peaks on the grid
    u = np.round(2.0 * np.sin(np.pi * t), 12)
    signals = np.array(list(zip(t, u, u, u)),
                       dtype=[("time", float)] + [(c, float) for c in COMMANDS])
    result = simulate_fmu(str(fmu), stop_time=3.0, output_interval=0.005, input=signals,
                          start_values=start_values,
                          output=[*COMMANDS, *IDEALS, *CHANNELS, *EFFECTIVENESS])
    for i in range(3):
        if a_l[i] > 0.0:  # band not around 0: from rest v first jumps onto the upper edge
            u_i, v_i = result[COMMANDS[i]], result[IDEALS[i]]
            expected, v = [], 0.0
            for x in u_i:
                v = play(v, x, omega[i], a_r[i], a_l[i])
                expected.append(v)
            assert v_i[0] == pytest.approx(omega[i] * (0.0 - a_l[i]))
            np.testing.assert_allclose(v_i, expected, rtol=0, atol=1e-12)
            assert v_i.max() == pytest.approx(omega[i] * (2.0 - a_r[i]))
            assert v_i.min() == pytest.approx(omega[i] * (-2.0 - a_l[i]))
            continue
        check_loop(result["time"], result[COMMANDS[i]], result[IDEALS[i]], result[CHANNELS[i]],
                   result[EFFECTIVENESS[i]], 2.0, omega[i], a_r[i], a_l[i], VARSIGMA[i], T_F)


def test_example_csv_is_the_documented_sinusoid():
    data = read_csv(str(HYSTERESIS_CSV))
    assert data.dtype.names == ("time", *COMMANDS)
    np.testing.assert_allclose(data["time"], np.arange(601) * 0.01, atol=1e-12)
    for command in COMMANDS:
        np.testing.assert_allclose(data[command], 2.0 * np.sin(np.pi * data["time"] / 2), atol=1e-11)
        assert data[command].max() == 2.0 and data[command].min() == -2.0


# ------------------------------------------------------------------ 3. failure profile
def run_constant(instance, commands, h, n):
    """Constant commands, n steps of h; returns (t, tau, v, eff) at every communication point."""
    rows = []
    instance.set(dict(zip(COMMANDS, commands)))
    for k in range(n + 1):
        values = instance.get([*CHANNELS, *IDEALS, *EFFECTIVENESS])
        rows.append((k * h, values[0:3], values[3:6], values[6:9]))
        if k < n:
            instance.do_step(k * h, h)
    return rows


def test_failure_jump_at_failure_time(fmu):
    commands = (2.0, -1.0, 1.5)
    expected_v = [play(0.0, u, OMEGA, a_r, a_l) for u, a_r, a_l in zip(commands, A_R, A_L)]
    assert all(v != 0.0 for v in expected_v)
    with started(fmu) as instance:
        for t, tau, v, eff in run_constant(instance, commands, 0.125, 16):  # t = 0 .. 2 s
            assert v == expected_v
            for i in range(3):
                if t < T_F:
                    assert eff[i] == 1.0 and tau[i] == v[i]
                else:
                    assert eff[i] == VARSIGMA[i] and tau[i] == VARSIGMA[i] * v[i]


def test_failure_ramp_healthy_no_backlash_and_own_failure_times(fmu):
    parameters = {
        "tip_force_ramp_duration": 0.5,          # 1 -> 0.2 linearly over [1, 1.5]
        "tip_moment_healthy": True,              # never fails
        "hub_torque_failure_time": 0.25, "hub_torque_effectiveness": 0.8,
        "hub_torque_no_backlash": True,          # v = omega*u
    }
    h = 0.0625
    with started(fmu, parameters) as instance:
        rows = run_constant(instance, (2.0, 1.0, 0.1), h, 40)   # t = 0 .. 2.5 s
    for t, tau, v, eff in rows:
        ramp = 1.0 if t < 1.0 else (1.0 + (0.2 - 1.0) * (t - 1.0) / 0.5 if t < 1.5 else 0.2)
        assert eff[0] == pytest.approx(ramp, abs=1e-14)
        assert tau[0] == pytest.approx(ramp * v[0], abs=1e-14)
        assert eff[1] == 1.0 and tau[1] == v[1]
        assert eff[2] == (1.0 if t < 0.25 else 0.8)
        assert v[2] == pytest.approx(OMEGA * 0.1, abs=1e-15)   # 0.1 < A_r: backlash would give 0
        assert tau[2] == pytest.approx(eff[2] * v[2], abs=1e-15)
    assert [row[3][0] for row in rows if row[0] in (1.125, 1.25, 1.375)] == pytest.approx([0.8, 0.6, 0.4])


def test_no_backlash_follows_reversals_exactly(fmu):
    commands = [0.3, -0.2, 0.05, 1.7, 1.6, -2.0, 0.0]
    with started(fmu, {f"{c}_no_backlash": True for c in CHANNELS}) as instance:
        for k, u in enumerate(commands):
            instance.set({c: u for c in COMMANDS})
            assert instance.get(IDEALS) == pytest.approx([OMEGA * u] * 3, abs=1e-15)
            instance.do_step(k * 0.1, 0.1)


# ------------------------------------------------------------------ 4. memory: once per step
def test_reading_twice_and_setting_twice_do_not_advance_the_memory(fmu):
    with started(fmu) as instance:
        instance.set({c: 2.0 for c in COMMANDS})
        first = instance.get([*CHANNELS, *IDEALS])
        assert instance.get([*CHANNELS, *IDEALS]) == first
        instance.set({c: 2.0 for c in COMMANDS})          # the same command set again
        assert instance.get([*CHANNELS, *IDEALS]) == first
        assert first[3:] == [play(0.0, 2.0, OMEGA, a_r, a_l) for a_r, a_l in zip(A_R, A_L)]
        # set again at the same point: only the last command counts, the memory is still 0
        instance.set({c: 0.0 for c in COMMANDS})
        assert instance.get(IDEALS) == [0.0, 0.0, 0.0]
        instance.do_step(0.0, 0.01)
        # had u = 2 been committed, v would now be omega*(0 - A_l) > 0
        assert instance.get(IDEALS) == [0.0, 0.0, 0.0]
        # now commit u = 2 once, then go back inside the band: v holds the committed value
        instance.set({c: 2.0 for c in COMMANDS})
        instance.get(IDEALS)
        instance.do_step(0.01, 0.01)
        after = instance.get(IDEALS)
        assert after == instance.get(IDEALS)
        assert after == [OMEGA * (2.0 - a_r) for a_r in A_R]
        instance.set({c: 1.9 for c in COMMANDS})
        assert instance.get(IDEALS) == after


def run_sequence(fmu, commands, steps):
    """v after setting each command vector at t_k and stepping by steps[k]."""
    with started(fmu) as instance:
        t, out = 0.0, []
        for u, h in zip(commands, steps):
            instance.set(dict(zip(COMMANDS, u)))
            out.append(instance.get(IDEALS))
            instance.do_step(t, h)
            t += h
        out.append(instance.get(IDEALS))
    return out


def test_rate_independence_and_the_discrete_play_operator(fmu):
    rng = np.random.default_rng(7)
    commands = np.cumsum(rng.normal(0.0, 0.4, size=(60, 3)), axis=0).tolist()
    uniform_small = run_sequence(fmu, commands, [1e-3] * 60)
    uniform_large = run_sequence(fmu, commands, [0.37] * 60)
    variable = run_sequence(fmu, commands, rng.uniform(1e-5, 2.0, 60).tolist())
    assert uniform_small == uniform_large == variable
    v, expected = [0.0, 0.0, 0.0], []
    for u in commands:
        v = [play(v[i], u[i], OMEGA, A_R[i], A_L[i]) for i in range(3)]
        expected.append(v)
    np.testing.assert_allclose(uniform_small[:-1], expected, rtol=0, atol=1e-12)
    assert uniform_small[-1] == uniform_small[-2]   # read again with the last command: v_k


@pytest.mark.parametrize("steps", [[1e-6] * 5, [0.5] * 5, [3.0, 1e-4, 0.25, 7.0, 1e-3]])
def test_constant_command_keeps_v_constant(fmu, steps):
    out = run_sequence(fmu, [(1.7, -0.9, 0.35)] * len(steps), steps)
    expected = [OMEGA * (1.7 - A_R[0]), OMEGA * (-0.9 - A_L[1]), OMEGA * (0.35 - A_R[2])]
    for v in out:
        assert v == pytest.approx(expected, abs=1e-15)
    assert all(v == out[0] for v in out)


# ------------------------------------------------------------------ 5. rollback
def commands_at(k):
    return {COMMANDS[0]: 2.0 * math.sin(0.7 * k), COMMANDS[1]: 0.3 * math.cos(1.3 * k),
            COMMANDS[2]: 1.2 * math.sin(0.4 * k + 1.0)}


def run_from(instance, k0, k1, h):
    out = []
    for k in range(k0, k1):
        instance.set(commands_at(k))
        out.append(instance.get([*CHANNELS, *IDEALS, *EFFECTIVENESS]))
        instance.do_step(k * h, h)
    return out


@pytest.mark.parametrize("serialized", [False, True], ids=["state", "serialized"])
def test_rollback_is_bit_identical(fmu, serialized):
    h = 0.05
    with started(fmu) as instance:
        run_from(instance, 0, 12, h)                         # to t = 0.6 s
        at_snapshot = instance.get([*IDEALS, *EFFECTIVENESS])
        state = instance.get_state()
        first = run_from(instance, 12, 40, h)                # across t_f = 1 s, to 2 s
        assert first[0] != first[-1]
        if serialized:
            data = instance.serialize(state)
            instance.free_state(state)
            state = instance.deserialize(data)
        instance.set_state(state)
        assert instance.get([*IDEALS, *EFFECTIVENESS]) == at_snapshot   # memory and time back
        second = run_from(instance, 12, 40, h)
        instance.free_state(state)
    assert second == first
    if serialized:   # a fresh instance continues identically from the serialized state
        with started(fmu) as other:
            restored = other.deserialize(data)
            other.set_state(restored)
            other.free_state(restored)
            assert run_from(other, 12, 40, h) == first


# ------------------------------------------------------------------ 6. bad parameters
BAD_PARAMETERS = [
    ({"tip_force_slope": 0.0}, "tip_force_slope", "> 0"),
    ({"tip_moment_slope": -1.5}, "tip_moment_slope", "> 0"),
    ({"tip_force_right_crossing": -0.4}, "tip_force_right_crossing", "greater than tip_force_left_crossing"),
    ({"tip_moment_right_crossing": -0.1}, "tip_moment_right_crossing", "greater than tip_moment_left_crossing"),
    ({"hub_torque_effectiveness": 0.0}, "hub_torque_effectiveness", "(0, 1]"),
    ({"tip_force_effectiveness": 1.5}, "tip_force_effectiveness", "(0, 1]"),
    ({"tip_moment_effectiveness": -0.2}, "tip_moment_effectiveness", "(0, 1]"),
    ({"hub_torque_failure_time": -1.0}, "hub_torque_failure_time", ">= 0"),
    ({"tip_force_ramp_duration": -0.5}, "tip_force_ramp_duration", ">= 0"),
    ({"tip_moment_slope": math.nan}, "tip_moment_slope", "finite"),
]


def assert_refused_with_message(instance, call, t, name, allowed):
    """``call`` (the one that applies a bad value) fails with fmi2Error, with a message naming
    the variable and what is allowed, whatever loggingOn; no step is taken after it."""
    errors = refused_then_discards(instance, call, t, 0.01)
    assert any(f"{name} = " in text and allowed in text for _, text in errors), errors


def assert_new_instance_works(fmu):
    with started(fmu) as instance:
        instance.set({COMMANDS[0]: 2.0})
        assert instance.get([IDEALS[0]]) == [OMEGA * (2.0 - A_R[0])]
        instance.do_step(0.0, 0.01)
        assert instance.errors() == []


@pytest.mark.parametrize("parameters, name, allowed", BAD_PARAMETERS,
                         ids=[f"{n}={list(p.values())[0]}" for p, n, _ in BAD_PARAMETERS])
def test_bad_parameter_fails_initialization_and_names_it(fmu, parameters, name, allowed):
    instance = entered(fmu)
    try:
        def apply():  # a NaN is refused by its setter, any other bad value by the exit
            instance.set(parameters)
            instance.exit_initialization()
        assert_refused_with_message(instance, apply, 0.0, name, allowed)
    finally:
        instance.free()
    assert_new_instance_works(fmu)


def test_nan_command_is_refused_and_named(fmu):
    instance = started(fmu)
    try:
        instance.set({COMMANDS[0]: 1.0})
        instance.do_step(0.0, 0.01)
        assert_refused_with_message(instance, lambda: instance.set({COMMANDS[1]: math.nan}),
                                    0.01, COMMANDS[1], "finite")
    finally:
        instance.free()
    assert_new_instance_works(fmu)

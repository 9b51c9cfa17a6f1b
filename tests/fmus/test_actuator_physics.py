"""Physics of the FaultyActuator core (fmus/actuator/backlash.py) against independent expectations.

The expectations are analytic (branches and corner values of the backlash loop, the failure
profile); nothing here is a number copied from the code's output.
"""

import dataclasses
import math
import re

import numpy as np
import pytest

from fmus.actuator import (CHANNEL_NAMES, PAPER_CHANNELS, ChannelParameters, FaultyActuatorModel,
                           effectiveness_at, play_operator)

OMEGA = 1.5
A_R = (0.5, 0.1, 0.3)
A_L = (-0.3, -0.1, -0.3)
VARSIGMA = (0.2, 0.5, 0.3)
T_F = 1.0


def channel(**overrides) -> ChannelParameters:
    """A valid channel (the paper's tip force) with some fields overridden."""
    base = dict(slope=OMEGA, right_crossing=0.5, left_crossing=-0.3, failure_time=T_F, effectiveness=0.2)
    base.update(overrides)
    return ChannelParameters(**base)


def three(**overrides) -> FaultyActuatorModel:
    return FaultyActuatorModel([channel(**overrides)] * 3)


def test_paper_channels_are_section_4():
    assert CHANNEL_NAMES == ("tip_force", "tip_moment", "hub_torque")
    for c, a_r, a_l, s in zip(PAPER_CHANNELS, A_R, A_L, VARSIGMA):
        assert (c.slope, c.right_crossing, c.left_crossing, c.failure_time, c.effectiveness) == (
            OMEGA, a_r, a_l, T_F, s)
        assert (c.ramp_duration, c.healthy, c.no_backlash) == (0.0, False, False)
        c.validate()


# --------------------------------------------------------------------------------------------
# 1. The hysteresis loop of a slow sinusoid
# --------------------------------------------------------------------------------------------

def expected_loop(u, quarter, amplitude, a_r, a_l):
    """Analytic play-operator output for u = U sin(2 pi k / (4 quarter)) from v = 0, A_l < 0 < A_r.

    First rise: 0 until u reaches A_r, then the rising branch omega (u - A_r).
    Falling from the peak U: held at omega (U - A_r) until u = U - (A_r - A_l), then the falling
    branch omega (u - A_l). Rising from the trough -U: held at omega (-U - A_l) until
    u = -U + (A_r - A_l), then the rising branch.
    """
    width = a_r - a_l
    out = np.empty_like(u)
    for k, uk in enumerate(u):
        phase = k % (4 * quarter)
        if k <= quarter:                                    # first rise from rest
            out[k] = 0.0 if uk <= a_r else OMEGA * (uk - a_r)
        elif quarter <= phase <= 3 * quarter:               # falling from the peak
            out[k] = OMEGA * (amplitude - a_r) if uk >= amplitude - width else OMEGA * (uk - a_l)
        else:                                               # rising from the trough
            out[k] = OMEGA * (-amplitude - a_l) if uk <= -amplitude + width else OMEGA * (uk - a_r)
    return out


@pytest.mark.parametrize("index", range(3))
def test_slow_sinusoid_traces_the_backlash_loop(index):
    a_r, a_l = A_R[index], A_L[index]
    amplitude, quarter, periods = 2.0, 2000, 2
    k = np.arange(4 * quarter * periods + 1)
    u = amplitude * np.sin(2.0 * np.pi * k / (4 * quarter))
    u[quarter::2 * quarter] = np.where(np.arange(u[quarter::2 * quarter].size) % 2 == 0, amplitude, -amplitude)
    dt = 1e-3
    model = FaultyActuatorModel(PAPER_CHANNELS)
    v = np.empty_like(u)
    for j, uj in enumerate(u):
        commands = [0.0, 0.0, 0.0]
        commands[index] = float(uj)
        _, ideal, _ = model.evaluate(j * dt, commands)
        model.commit(j * dt, commands)
        v[j] = ideal[index]
        assert model.get_state()[index] == v[j]     # commit stores what evaluate showed

    np.testing.assert_allclose(v, expected_loop(u, quarter, amplitude, a_r, a_l), rtol=0, atol=1e-12)

    # Corner values, read off directly.
    width = a_r - a_l
    du = amplitude * 2 * np.pi / (4 * quarter)              # largest change of u per sample
    peak, trough = quarter, 3 * quarter
    top, bottom = OMEGA * (amplitude - a_r), OMEGA * (-amplitude - a_l)
    assert v[0] == 0.0
    assert v[peak] == pytest.approx(top, abs=1e-14)
    assert v[trough] == pytest.approx(bottom, abs=1e-14)
    # the flat segment after the peak spans u in [U - (A_r - A_l), U]
    flat_top = np.flatnonzero(np.abs(v[peak:trough + 1] - top) < 1e-12) + peak
    assert flat_top[0] == peak and np.all(np.diff(flat_top) == 1)
    assert u[flat_top[-1]] == pytest.approx(amplitude - width, abs=du)
    assert u[flat_top[-1] + 1] < amplitude - width
    # the flat segment after the trough spans u in [-U, -U + (A_r - A_l)]
    second_peak = peak + 4 * quarter
    flat_bottom = np.flatnonzero(np.abs(v[trough:second_peak + 1] - bottom) < 1e-12) + trough
    assert flat_bottom[0] == trough and np.all(np.diff(flat_bottom) == 1)
    assert u[flat_bottom[-1]] == pytest.approx(-amplitude + width, abs=du)
    assert u[flat_bottom[-1] + 1] > -amplitude + width
    # the first flat part at rest lasts until u = A_r
    first_move = np.flatnonzero(v[:peak] != 0.0)[0]
    assert u[first_move - 1] <= a_r < u[first_move]
    # on the branches the slope dv/du is omega; inside the flats it is 0
    rising = slice(first_move + 1, peak)
    np.testing.assert_allclose(np.diff(v[rising]) / np.diff(u[rising]), OMEGA, rtol=1e-6)
    # band invariant everywhere: omega (u - A_r) <= v <= omega (u - A_l)
    assert np.all(v >= OMEGA * (u - a_r) - 1e-12) and np.all(v <= OMEGA * (u - a_l) + 1e-12)
    # the second period repeats the first loop exactly (a closed loop)
    period = 4 * quarter
    np.testing.assert_allclose(v[peak + period:], v[peak:peak + period + 1 - quarter], atol=1e-12)


def test_first_output_is_the_operator_from_rest_even_outside_the_band():
    # Both crossings positive: at u = 0 the band [omega*(0 - 0.7), omega*(0 - 0.2)] lies below
    # v = 0, so the left edge pushes v down to -omega*0.2 at the very first sample.
    model = FaultyActuatorModel([channel(right_crossing=0.7, left_crossing=0.2)] * 3)
    _, v, _ = model.evaluate(0.0, [0.0, 1.0, 0.45])
    assert v == pytest.approx([-OMEGA * 0.2, OMEGA * (1.0 - 0.7), 0.0], abs=1e-15)


def test_play_operator_step_matches_its_definition():
    rng = np.random.default_rng(7)
    for _ in range(2000):
        v_prev, u = rng.normal(scale=2.0, size=2)
        a_l = rng.normal()
        a_r = a_l + rng.uniform(0.01, 1.0)
        w = rng.uniform(0.1, 3.0)
        lower, upper = w * (u - a_r), w * (u - a_l)
        expected = lower if v_prev < lower else upper if v_prev > upper else v_prev
        assert play_operator(v_prev, u, w, a_r, a_l) == expected


# --------------------------------------------------------------------------------------------
# 2. Effectiveness
# --------------------------------------------------------------------------------------------

def test_failure_jump_at_t_f():
    model = FaultyActuatorModel(PAPER_CHANNELS)
    commands = [3.0, -2.0, 1.5]                       # beyond the band: v = omega (u - A_r) or (u - A_l)
    v_expected = [OMEGA * (3.0 - 0.5), OMEGA * (-2.0 + 0.1), OMEGA * (1.5 - 0.3)]
    for t in (0.0, 0.5, math.nextafter(T_F, -math.inf)):
        tau, v, eff = model.evaluate(t, commands)
        assert eff == [1.0, 1.0, 1.0]
        assert tau == v
        assert v == pytest.approx(v_expected, rel=1e-15)
    for t in (T_F, math.nextafter(T_F, math.inf), 1.5, 10.0, 1e6):
        tau, v, eff = model.evaluate(t, commands)
        assert eff == list(VARSIGMA)
        assert [ti / vi for ti, vi in zip(tau, v)] == pytest.approx(VARSIGMA, rel=1e-15)
        assert v == pytest.approx(v_expected, rel=1e-15)   # the failure does not touch v
    for c, s in zip(PAPER_CHANNELS, VARSIGMA):
        assert effectiveness_at(c, math.nextafter(T_F, -math.inf)) == 1.0
        assert effectiveness_at(c, T_F) == s


def test_failure_ramp_is_linear():
    ramp, s = 0.4, 0.3
    c = channel(failure_time=2.0, effectiveness=s, ramp_duration=ramp)
    model = FaultyActuatorModel([c] * 3)
    expected = {1.9: 1.0, 2.0: 1.0, 2.1: 1.0 - 0.25 * (1 - s), 2.2: (1.0 + s) / 2, 2.3: 1.0 - 0.75 * (1 - s),
                2.4: s, 2.5: s, 100.0: s}
    for t, e in expected.items():
        assert effectiveness_at(c, t) == pytest.approx(e, abs=1e-14)
        tau, v, eff = model.evaluate(t, [5.0, 5.0, 5.0])
        assert eff == pytest.approx([e] * 3, abs=1e-14)
        assert tau == pytest.approx([e * OMEGA * (5.0 - 0.5)] * 3, rel=1e-14)
    assert effectiveness_at(c, 2.4 + 1e-9) == s       # exactly varsigma once the ramp is over


def test_healthy_channel_keeps_effectiveness_one():
    model = FaultyActuatorModel([channel(healthy=True), PAPER_CHANNELS[1], channel(healthy=True, ramp_duration=1.0)])
    for t in (0.0, 1.0, 1.5, 50.0):
        tau, v, eff = model.evaluate(t, [2.0, 2.0, 2.0])
        assert eff[0] == 1.0 and eff[2] == 1.0 and tau[0] == v[0] and tau[2] == v[2]
        assert eff[1] == (1.0 if t < 1.0 else 0.5)


def test_ideal_channel_has_no_backlash():
    # Crossings validated but ignored: v = omega*u for any command sequence, in both directions.
    model = FaultyActuatorModel([channel(no_backlash=True, slope=2.5), PAPER_CHANNELS[1], channel(no_backlash=True)])
    rng = np.random.default_rng(3)
    for k, u in enumerate(rng.normal(scale=0.2, size=200)):     # mostly inside the real band
        t = 0.01 * k
        tau, v, eff = model.evaluate(t, [u, u, u])
        assert v[0] == 2.5 * u and v[2] == OMEGA * u
        assert tau[2] == (1.0 if t < T_F else 0.2) * (OMEGA * u)   # the failure still applies
        model.commit(t, [u, u, u])


# --------------------------------------------------------------------------------------------
# 3. Memory: reversals inside the band, constant commands, evaluate is pure
# --------------------------------------------------------------------------------------------

def test_reversal_inside_the_band_keeps_v():
    model = FaultyActuatorModel(PAPER_CHANNELS)
    model.commit(0.0, [2.0, 2.0, 2.0])                    # on the rising branch: v = omega (2 - A_r)
    held = [OMEGA * (2.0 - a_r) for a_r in A_R]
    assert model.get_state() == pytest.approx(held, rel=1e-15)
    state = model.get_state()
    # wander back and forth inside [2 - (A_r - A_l), 2] for each channel (narrowest: 0.2)
    for k, back in enumerate([0.05, 0.19, 0.0, 0.1, 0.199, 0.02]):
        model.commit(0.1 * k, [2.0 - back] * 3)
        assert model.get_state() == state
    # one step past the left edge moves it onto the falling branch of the narrowest band
    model.commit(1.0, [2.0 - 0.25] * 3)
    v = model.get_state()
    assert v[0] == state[0] and v[2] == state[2]
    assert v[1] == pytest.approx(OMEGA * (1.75 - A_L[1]), rel=1e-15)


@pytest.mark.parametrize("u", [0.0, 0.2, -0.25, 1.7, -3.0])
def test_constant_command_any_steps(u):
    rng = np.random.default_rng(11)
    times = np.cumsum(np.concatenate([[0.0], rng.exponential(0.05, size=200), [1e-9, 3.0, 1e-12]]))
    model = FaultyActuatorModel(PAPER_CHANNELS)
    # from rest v = 0 unless u is beyond a crossing: then the band edge
    first = [OMEGA * (u - a_r) if u > a_r else OMEGA * (u - a_l) if u < a_l else 0.0 for a_r, a_l in zip(A_R, A_L)]
    for t in times:
        _, v, _ = model.evaluate(float(t), [u] * 3)
        assert v == pytest.approx(first, abs=1e-15)
        model.commit(float(t), [u] * 3)
        assert model.get_state() == v


def test_evaluate_never_changes_the_memory():
    model = FaultyActuatorModel(PAPER_CHANNELS)
    model.commit(0.0, [1.0, -1.0, 0.5])
    before = model.get_state()
    for u in ([9.0, 9.0, 9.0], [-9.0, -9.0, -9.0], [0.0, 0.0, 0.0]):
        model.evaluate(0.1, u)                            # the master tries several commands
        assert model.get_state() == before
    out1 = model.evaluate(0.1, [1.4, -0.6, 0.9])
    out2 = model.evaluate(0.1, [1.4, -0.6, 0.9])
    assert out1 == out2
    model.commit(0.1, [1.4, -0.6, 0.9])                   # only the last command counts
    expected = [play_operator(v0, u, OMEGA, a_r, a_l) for v0, u, a_r, a_l in zip(before, [1.4, -0.6, 0.9], A_R, A_L)]
    assert model.get_state() == expected == out1[1]
    with pytest.raises(ValueError):
        model.commit(0.2, [0.0, float("nan"), 0.0])       # a rejected commit changes nothing
    assert model.get_state() == expected


def test_reset_restores_rest():
    model = FaultyActuatorModel(PAPER_CHANNELS)
    model.commit(0.0, [3.0, 3.0, 3.0])
    model.reset()
    assert model.get_state() == [0.0, 0.0, 0.0]


# --------------------------------------------------------------------------------------------
# 4. Rollback
# --------------------------------------------------------------------------------------------

def test_get_set_state_rollback_is_bit_exact():
    rng = np.random.default_rng(5)
    commands = rng.normal(scale=1.0, size=(400, 3)).cumsum(axis=0) * 0.1
    times = np.arange(400) * 0.005                        # crosses t_f = 1 s
    model = FaultyActuatorModel([PAPER_CHANNELS[0], dataclasses.replace(PAPER_CHANNELS[1], ramp_duration=0.3),
                                 PAPER_CHANNELS[2]])

    def run(start, stop):
        outputs = []
        for t, u in zip(times[start:stop], commands[start:stop]):
            outputs.append(model.evaluate(t, u))
            model.commit(t, u)
        return outputs, model.get_state()

    run(0, 150)
    snapshot = model.get_state()
    first, end_first = run(150, 400)
    model.set_state(snapshot)
    second, end_second = run(150, 400)
    assert first == second and end_first == end_second   # lists of floats: bit-for-bit
    assert any(a != b for a, b in zip(snapshot, end_first))

    fresh = FaultyActuatorModel(model.channels)
    fresh.set_state(snapshot)
    model.set_state(snapshot)
    assert fresh.evaluate(times[150], commands[150]) == model.evaluate(times[150], commands[150])


@pytest.mark.parametrize("state, pattern", [
    ([0.0, 0.0], "state has 2 values: must have 3"),
    ([0.0, float("nan"), 0.0], r"state\[1\] \(tip_moment memory v\) = nan"),
    ([0.0, 0.0, float("inf")], r"state\[2\] \(hub_torque memory v\) = inf"),
])
def test_set_state_rejects_bad_state(state, pattern):
    model = FaultyActuatorModel(PAPER_CHANNELS)
    with pytest.raises(ValueError, match=pattern):
        model.set_state(state)
    assert model.get_state() == [0.0, 0.0, 0.0]


# --------------------------------------------------------------------------------------------
# 5. Bad parameters and inputs
# --------------------------------------------------------------------------------------------

NAN = float("nan")


@pytest.mark.parametrize("overrides, pattern", [
    (dict(slope=0.0), r"slope = 0\.0 is out of range: must be > 0"),
    (dict(slope=-1.5), r"slope = -1\.5 is out of range: must be > 0"),
    (dict(slope=NAN), r"slope = nan is not a number: must be finite and > 0"),
    (dict(slope=math.inf), r"slope = inf is out of range: must be finite and > 0"),
    (dict(right_crossing=0.1, left_crossing=0.2),
     r"right_crossing = 0\.1 must be greater than {p}left_crossing = 0\.2 \(backlash crossings A_r > A_l\)"),
    (dict(right_crossing=0.2, left_crossing=0.2), r"right_crossing = 0\.2 must be greater than {p}left_crossing = 0\.2"),
    (dict(right_crossing=NAN), r"right_crossing = nan is not a number: must be a finite number greater than left_crossing"),
    (dict(left_crossing=NAN), r"left_crossing = nan is not a number: must be a finite number less than right_crossing"),
    (dict(effectiveness=1.5), r"effectiveness = 1\.5 is out of range: must be in \(0, 1\]"),
    (dict(effectiveness=0.0), r"effectiveness = 0\.0 is out of range: must be in \(0, 1\]"),
    (dict(effectiveness=-0.2), r"effectiveness = -0\.2 is out of range: must be in \(0, 1\]"),
    (dict(effectiveness=NAN), r"effectiveness = nan is not a number: must be in \(0, 1\]"),
    (dict(failure_time=-0.1), r"failure_time = -0\.1 is out of range: must be >= 0 s"),
    (dict(failure_time=NAN), r"failure_time = nan is not a number: must be finite and >= 0 s"),
    (dict(ramp_duration=-1.0), r"ramp_duration = -1\.0 is out of range: must be >= 0 s"),
    (dict(ramp_duration=NAN), r"ramp_duration = nan is not a number: must be finite and >= 0 s"),
    (dict(slope="steep"), r"slope = 'steep' is not a real number"),
    (dict(healthy="yes"), r"healthy = 'yes' is not a bool"),
    (dict(effectiveness=True), r"effectiveness = True is a bool: must be a real number"),
    (dict(failure_time=math.inf), r"failure_time = inf is out of range: must be finite and >= 0 s"),
])
def test_bad_parameters_raise_naming_parameter_and_range(overrides, pattern):
    bad = channel(**overrides)
    with pytest.raises(ValueError, match="^tip_force_" + pattern.replace("{p}", "tip_force_")):
        bad.validate("tip_force")
    with pytest.raises(ValueError, match="^" + pattern.replace("{p}", "")):
        bad.validate()
    # the model validates every channel and names the one at fault
    with pytest.raises(ValueError, match="^hub_torque_" + pattern.replace("{p}", "hub_torque_")):
        FaultyActuatorModel([PAPER_CHANNELS[0], PAPER_CHANNELS[1], bad])


def test_edge_values_are_accepted():
    channel(effectiveness=1.0, failure_time=0.0, ramp_duration=0.0).validate()
    channel(right_crossing=0.2, left_crossing=0.1999).validate()
    FaultyActuatorModel([channel(healthy=np.bool_(True))] * 3)


@pytest.mark.parametrize("t, commands, pattern", [
    (0.0, [0.0, NAN, 0.0], r"^tip_moment_command = nan is not a number: must be a finite number"),
    (0.0, [math.inf, 0.0, 0.0], r"^tip_force_command = inf is out of range: must be a finite number"),
    (0.0, [0.0, 0.0, -math.inf], r"^hub_torque_command = -inf is out of range"),
    (0.0, [0.0, "x", 0.0], r"^tip_moment_command = 'x' is not a real number"),
    (0.0, [0.0, 0.0], r"^commands has 2 values: must have 3 \(tip_force_command, tip_moment_command, hub_torque_command\)"),
    (NAN, [0.0, 0.0, 0.0], r"^t = nan is not a number"),
])
def test_bad_commands_raise_naming_the_command(t, commands, pattern):
    model = FaultyActuatorModel(PAPER_CHANNELS)
    with pytest.raises(ValueError, match=pattern):
        model.evaluate(t, commands)
    with pytest.raises(ValueError, match=pattern):
        model.commit(t, commands)
    assert model.get_state() == [0.0, 0.0, 0.0]


def test_numpy_commands_give_python_floats():
    model = FaultyActuatorModel(PAPER_CHANNELS)
    tau, v, eff = model.evaluate(np.float64(1.0), np.array([1.0, 2.0, 3.0]))
    assert all(type(x) is float for x in tau + v + eff)

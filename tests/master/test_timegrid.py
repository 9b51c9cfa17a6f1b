"""The one rule that a time is a whole number of communication steps (orchestration/master/timegrid.py),
on the edge cases of binary floating point and through the master, which refuses a run off the
grid before anything loads.

Independent expectation: the exact decimal quotients (10 / 0.001 = 10000, 0.3 / 0.1 = 3,
(1/3) / (1/30) = 10, 0.05 / 0.0007 = 71.43, not whole), written down by hand.
"""

from __future__ import annotations

import pytest

from orchestration import simulate
from orchestration.master.timegrid import (MULTIPLE_RTOL, divides, nearest_whole_steps, step_count,
                                           steps_dividing, whole_steps_around)
from orchestration.system.description import Component, SystemDescription


@pytest.mark.parametrize("end, step, start, steps", [
    (10.0, 1e-3, 0.0, 10000),
    (0.3, 0.1, 0.0, 3),             # 2.9999999999999996 in binary
    (1 / 3, 1 / 30, 0.0, 10),
    (0.25 + 7 * 0.1, 0.1, 0.25, 7),  # a computed stop time after a start time
    (1e6 + 0.3, 0.1, 1e6, 3),       # the subtraction's rounding at a late start: 3 + 4.7e-10
    (1.0, 1e-9, 0.0, 10**9),        # the longest run stopping.MAX_STEPS allows
])
def test_lengths_on_the_grid_count_their_steps(end, step, start, steps):
    assert step_count("stop_time - start_time", end, step, start) == steps


@pytest.mark.parametrize("end, step", [
    (0.05, 0.0007),                 # 71.43 steps
    (0.3 + 1e-8, 0.1),              # 3.0000001 steps: inside the old tolerance of 1e-6
    (1.0 + 5e-10, 1e-9),            # 10^9 + 0.5 steps
    (0.0, 0.1), (-0.3, 0.1),        # no positive number of steps
    (5e-4, 1e-3),                   # half a step rounds to 0 or 1: refused either way
    (float("inf"), 0.1), (float("nan"), 0.1),
])
def test_lengths_off_the_grid_are_refused_naming_the_length(end, step):
    with pytest.raises(ValueError, match=r"output_interval = .* s must be a positive integer "
                                         r"multiple of the communication step"):
        step_count("output_interval", end, step)


def test_the_tolerance_is_far_above_rounding_and_far_below_a_step():
    assert 1e3 * 2.0**-53 < MULTIPLE_RTOL < 1e-9


def _one_block(stop_time=None):
    """A system that nothing loads: the settings are refused first."""
    return SystemDescription(name="one", components=[Component("plant", "/nowhere/plant.fmu")],
                             connections=[], stop_time=stop_time)


@pytest.mark.parametrize("options, named", [
    (dict(stop_time=0.3 + 1e-8, step=0.1), "stop_time - start_time"),
    (dict(stop_time=0.01, step=1e-3, output_interval=1e-3 * (2e9 + 0.5)), "output_interval"),
])
def test_the_master_refuses_times_off_the_grid_before_loading(options, named):
    with pytest.raises(ValueError, match=f"^{named} = .* multiple of the communication step"):
        simulate(_one_block(), **options)


def test_the_profile_interval_is_refused_off_the_grid_where_there_are_profiles(fmu_dir):
    """Only a system with the arm records profiles (orchestration.system.arm): its model descriptions
    say so, and the interval is refused before any FMU is loaded (tests/system/test_foreign_system.py:
    a system without profiles does not use it)."""
    from orchestration.system.builtin import builtin_system

    with pytest.raises(ValueError, match="^profile_interval = .* multiple of the communication"):
        simulate(builtin_system("free", fmu_dir), stop_time=0.01, step=1e-3,
                 profile_interval=2.5e-3)


@pytest.mark.parametrize("length, step, nearest, around", [
    (0.01, 0.003, 0.009, [0.009, 0.012]),   # 3.33 steps
    (0.05, 0.003, 0.051, [0.048, 0.051]),   # 16.67 steps
    (10.0, 0.003, 9.999, [9.999, 10.002]),  # 3333.33 steps
    (0.01, 0.004, 0.008, [0.008, 0.012]),   # 2.5 steps: round half to even, 2
    (0.001, 0.003, 0.003, [0.003]),         # shorter than a step: one step
])
def test_the_whole_numbers_of_steps_near_a_length(length, step, nearest, around):
    """Written down by hand; each is printed as typed (3 x 0.003 is 0.009, not 0.009000...1)."""
    assert nearest_whole_steps(length, step) == nearest
    assert whole_steps_around(length, step) == around
    assert all(divides(value, step) for value in [nearest, *around])
    assert not divides(length, step)


@pytest.mark.parametrize("lengths, step, steps", [
    ([10.0, 0.01], 0.003, [0.0025, 0.005]),   # 4000 and 4, 2000 and 2 steps
    ([0.0125], 0.001, [0.000625, 0.00125]),   # 20 and 10 steps
    ([10.0, 0.0123], 0.001, [0.0001]),        # nothing above 1 ms divides both
])
def test_the_steps_near_a_step_that_divide_every_length(lengths, step, steps):
    assert steps_dividing(lengths, step) == steps
    assert all(divides(length, s) for s in steps for length in lengths)

"""The rule that a length of time is a whole number of communication steps.

A run's span (stop time - start time) and its recording intervals must be integer multiples of
the communication step H: the master steps on the grid t_k = t_0 + k H and records on it.
:func:`step_count` is the one place that decides it, for the master and the interop runners.
"""

from __future__ import annotations

import math

#: how far from a whole number (end - start) / H may be, relative to (|start| + |end|) / H,
#: and still count as one. The quotient of times typed in decimal carries the rounding of each
#: time to binary (2**-53 relative), of the subtraction (2**-53 of |start| + |end|) and of the
#: division: a few times 1.1e-16 of that scale. 1e-12 leaves a margin of ~1000 for times that
#: were computed (t_0 + n H, a sweep's grid) and still refuses any length off the grid by more
#: than 1e-12 of its number of steps: for the longest run (10^9 steps, stopping.MAX_STEPS) a
#: stop time 1e-3 H off; a tolerance relative to the quotient alone (1e-6, 1e-9 before) would
#: accept any stop time for runs beyond 10^6 or 10^9 steps.
MULTIPLE_RTOL: float = 1e-12


def step_count(what: str, end: float, step: float, start: float = 0.0) -> int:
    """The number n >= 1 of communication steps ``step`` [s] from ``start`` to ``end`` [s];
    ValueError naming ``what`` (e.g. "stop_time - start_time", "output_interval") and its
    value when (end - start) / step is not a whole number within :data:`MULTIPLE_RTOL`."""
    length = end - start
    ratio = length / step
    n = round(ratio) if math.isfinite(ratio) else 0
    scale = (abs(start) + abs(end)) / step
    if n < 1 or not abs(ratio - n) <= MULTIPLE_RTOL * max(1.0, scale):
        raise ValueError(f"{what} = {length!r} s must be a positive integer multiple of the "
                         f"communication step {step!r} s")
    return n


def divides(length: float, step: float, start: float = 0.0) -> bool:
    """Whether ``length`` [s] (from ``start``) is a whole number of ``step`` [s] steps, by the
    rule of :func:`step_count`."""
    try:
        step_count("length", start + length, step, start)
    except ValueError:
        return False
    return True


def _short(value: float) -> float:
    """``value`` in 12 significant digits: 3 x 0.003 s is 0.009 s, not 0.009000000000000001 s."""
    return float(f"{value:.12g}")


def nearest_whole_steps(length: float, step: float) -> float:
    """The length [s] of the whole number of ``step`` [s] steps (at least one) nearest
    ``length`` [s]."""
    return _short(max(1, round(length / step)) * step)


def whole_steps_around(length: float, step: float) -> list[float]:
    """The lengths [s] of whole numbers of ``step`` steps just below and just above ``length``
    [s] (only the one above when ``length`` is shorter than one step)."""
    below = math.floor(length / step)
    return [_short(n * step) for n in (below, below + 1) if n >= 1]


def steps_dividing(lengths: list[float], step: float, tries: int = 200) -> list[float]:
    """Steps [s] near ``step`` that divide every one of ``lengths`` [s]: the nearest one below
    ``step`` and the nearest above, of 3 significant digits where one is found among the
    ``tries`` nearest divisions of the shortest length, else of 6 (what one types); an empty
    list when neither is found."""
    shortest = min(lengths)
    around = shortest / step
    found = []
    for candidates in (range(math.ceil(around), math.ceil(around) + tries),      # below step
                       range(math.floor(around), max(0, math.floor(around) - tries), -1)):
        for digits in (3, 6):
            hits = (float(f"{shortest / n:.{digits}g}") for n in candidates if n >= 1)
            hit = next((c for c in hits if c != step
                        and all(divides(length, c) for length in lengths)), None)
            if hit is not None:
                found.append(hit)
                break
    return sorted(set(found))

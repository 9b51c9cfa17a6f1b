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

"""Timing of the actuator hot path: ``python -m benchmarks.actuator_core`` (from the repo root).

Compares :meth:`FaultyActuatorModel.evaluate`/``commit`` (Python floats) with a vectorised
numpy version of the same evaluation for 3 channels, and times a 10,000-step loop.
Not used by the FMU.
"""

from __future__ import annotations

import math
import timeit

import numpy as np

from fmus.actuator.backlash import PAPER_CHANNELS, FaultyActuatorModel


class _NumpyEvaluate:
    """The same evaluation with numpy arrays (reference for the timing only)."""

    def __init__(self, channels):
        self.slope = np.array([c.slope for c in channels])
        self.right = np.array([c.right_crossing for c in channels])
        self.left = np.array([c.left_crossing for c in channels])
        self.t_fail = np.array([c.failure_time for c in channels])
        self.ramp = np.array([c.ramp_duration for c in channels])
        self.eff = np.array([c.effectiveness for c in channels])
        self.memory = np.zeros(len(channels))

    def evaluate(self, t, commands):
        u = np.asarray(commands, dtype=float)
        if not np.all(np.isfinite(u)):
            raise ValueError("non-finite command")
        v = np.minimum(np.maximum(self.memory, self.slope * (u - self.right)), self.slope * (u - self.left))
        fraction = np.clip((t - self.t_fail) / np.where(self.ramp > 0, self.ramp, 1.0), 0.0, 1.0)
        fraction = np.where(self.ramp > 0, fraction, (t >= self.t_fail).astype(float))
        e = np.where(t < self.t_fail, 1.0, 1.0 + (self.eff - 1.0) * fraction)
        return (e * v).tolist(), v.tolist(), e.tolist()


def main(number: int = 200_000) -> None:
    model = FaultyActuatorModel(PAPER_CHANNELS)
    reference = _NumpyEvaluate(PAPER_CHANNELS)
    commands = [1.0, 0.2, -0.7]
    array = np.array(commands)

    def per_call(stmt, n=number):
        return min(timeit.repeat(stmt, number=n, repeat=5)) / n * 1e6

    print(f"evaluate, list of floats, t < t_f : {per_call(lambda: model.evaluate(0.5, commands)):.2f} us")
    print(f"evaluate, list of floats, t > t_f : {per_call(lambda: model.evaluate(1.5, commands)):.2f} us")
    print(f"evaluate, numpy array commands    : {per_call(lambda: model.evaluate(1.5, array)):.2f} us")
    print(f"commit, list of floats            : {per_call(lambda: model.commit(1.5, commands)):.2f} us")
    print(f"numpy-vectorised evaluate         : {per_call(lambda: reference.evaluate(1.5, commands), number // 10):.2f} us")

    def loop():
        m = FaultyActuatorModel(PAPER_CHANNELS)
        for k in range(10_000):
            t = k * 1e-3
            u = [math.sin(t), 0.5 * math.cos(3 * t), -math.sin(2 * t)]
            m.evaluate(t, u)
            m.commit(t, u)

    seconds = min(timeit.repeat(loop, number=1, repeat=3))
    print(f"10,000 x (evaluate + commit), incl. building the commands: {seconds * 1e3:.1f} ms")


if __name__ == "__main__":
    main()

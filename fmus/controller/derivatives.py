"""Backward-difference estimation of signal rates (the paper's Remark 3).

A sampled controller that measures only positions estimates their time derivatives from the
samples it has held.  ``BackwardDifferenceEstimator`` follows the same evaluate/commit protocol
as the laws:

* ``estimate(t, values)`` returns the derivative at ``t`` from the held samples plus the
  current ``values``; it changes nothing (pure), so a master may call it any number of times;
* ``commit(t, values)`` stores the sample ``(t, values)``; the adapter calls it once per doStep.

Formulas (``v`` the current values at ``t``, held samples ``(t_b, v_b)`` newest and
``(t_a, v_a)`` before it):

* order 1: ``(v - v_b) / (t - t_b)``;
* order 2, the three-point backward formula for non-uniform spacing, with
  ``h1 = t_b - t_a`` and ``h2 = t - t_b``::

      v' ~ h2/(h1 (h1+h2)) v_a - (h1+h2)/(h1 h2) v_b + (h1 + 2 h2)/(h2 (h1+h2)) v

  (exact for quadratics; for ``h1 = h2 = h`` it is ``(v_a - 4 v_b + 3 v) / (2h)``).

Start-up: with no held sample the estimate is 0 (the arm starts at rest, the paper's Section 4:
gamma_t = alpha_t = theta_t = 0); with one held sample the order-2 estimator uses order 1.
"""

from __future__ import annotations

from typing import Sequence

from .. import _checks
from .parameters import ANY_FINITE

_ALLOWED_COUNTS = (0.0, 1.0, 2.0)


class BackwardDifferenceEstimator:
    """Backward-difference derivative of ``width`` signals, order 1 or 2 (units: [value]/s)."""

    __slots__ = ("order", "width", "_times", "_values", "_count")

    def __init__(self, order: int, width: int = 5):
        if isinstance(order, bool) or order not in (1, 2):
            raise ValueError(f"order = {order!r} is outside the allowed range {{1, 2}}")
        if isinstance(width, bool) or not isinstance(width, int) or width < 1:
            raise ValueError(f"width = {width!r} is outside the allowed range: an integer >= 1")
        self.order = order
        self.width = width
        # held samples, oldest first; only the first _count entries are valid
        self._times = [0.0] * order
        self._values = [[0.0] * width for _ in range(order)]
        self._count = 0

    # -- protocol -----------------------------------------------------------------------
    def estimate(self, t: float, values: Sequence[float]) -> list[float]:
        """Derivative of ``values`` at time ``t`` [s]; pure.  ``t`` must exceed the newest
        held sample time (ValueError otherwise)."""
        count = self._count
        if len(values) != self.width:
            raise ValueError(f"values: expected {self.width} entries, got {len(values)}")
        if count == 0:
            return [0.0] * self.width
        t_b = self._times[count - 1]
        h2 = t - t_b
        if not h2 > 0.0:
            raise ValueError(
                f"t = {t!r} is outside the allowed range: later than the newest held sample "
                f"time {t_b!r}"
            )
        v_b = self._values[count - 1]
        if count == 1 or self.order == 1:
            inv_h = 1.0 / h2
            return [(v - vb) * inv_h for v, vb in zip(values, v_b)]
        h1 = t_b - self._times[0]
        v_a = self._values[0]
        h12 = h1 + h2
        c_a = h2 / (h1 * h12)
        c_b = -h12 / (h1 * h2)
        c_now = (h1 + 2.0 * h2) / (h2 * h12)
        return [c_a * va + c_b * vb + c_now * v for v, vb, va in zip(values, v_b, v_a)]

    def commit(self, t: float, values: Sequence[float]) -> None:
        """Hold the sample ``(t, values)``; ``t`` must exceed the newest held sample time."""
        if len(values) != self.width:
            raise ValueError(f"values: expected {self.width} entries, got {len(values)}")
        count = self._count
        if count and not t > self._times[count - 1]:
            raise ValueError(
                f"t = {t!r} is outside the allowed range: later than the newest held sample "
                f"time {self._times[count - 1]!r}"
            )
        sample = [float(v) for v in values]
        if count < self.order:
            self._times[count] = float(t)
            self._values[count] = sample
            self._count = count + 1
        else:  # shift: drop the oldest
            self._times = self._times[1:] + [float(t)]
            self._values = self._values[1:] + [sample]

    # -- rollback -----------------------------------------------------------------------
    def state_size(self) -> int:
        """Length of ``get_state()``: 1 + order * (1 + width)."""
        return 1 + self.order * (1 + self.width)

    def get_state(self) -> list[float]:
        """Flat list ``[count, t_1, v_1..., t_2, v_2...]`` (oldest sample first)."""
        state = [float(self._count)]
        for t, vals in zip(self._times, self._values):
            state.append(t)
            state.extend(vals)
        return state

    def set_state(self, s: Sequence[float]) -> None:
        """Restore a list from ``get_state()`` exactly."""
        s = list(s)
        if len(s) != self.state_size():
            raise ValueError(
                f"state: expected {self.state_size()} floats for order {self.order}, "
                f"width {self.width}; got {len(s)}"
            )
        count = _checks.real("state[0] (sample count)", s[0])
        if count not in _ALLOWED_COUNTS[: self.order + 1]:
            raise ValueError(
                f"state[0] (sample count) = {count!r} is outside the allowed range "
                f"{{0..{self.order}}}"
            )
        stride = 1 + self.width
        times = [float(t) for t in s[1::stride]]
        values = [
            list(map(float, s[2 + j * stride: 1 + (j + 1) * stride])) for j in range(self.order)
        ]
        self._check_samples(int(count), times, values)
        self._count = int(count)
        self._times = times
        self._values = values

    def _check_samples(self, count: int, times: list[float], values: list[list[float]]) -> None:
        """The held samples of a state (the first ``count``): finite times, the newer later,
        finite values; ValueError naming the entry of ``get_state()`` otherwise."""
        stride = 1 + self.width
        for j in range(count):
            position = 1 + j * stride
            _checks.finite(f"state[{position}] (time of held sample {j + 1})", times[j],
                           ANY_FINITE)
            for k, value in enumerate(values[j]):
                _checks.finite(f"state[{position + 1 + k}] (held sample {j + 1}, value {k + 1})",
                               value, ANY_FINITE)
            if j and not times[j] > times[j - 1]:
                raise ValueError(
                    f"state[{position}] (time of held sample {j + 1}) = {times[j]!r} is outside "
                    f"the allowed range: later than the time of held sample {j}, {times[j - 1]!r}")

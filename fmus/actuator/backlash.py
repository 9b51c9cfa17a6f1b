"""Physics core of the faulty actuator: partial loss of effectiveness plus backlash.

Paper (Zhao et al., Automatica 2021), eqs 7-9, as documented in fmus/actuator/README.md. Per channel i
(tip force, tip moment, hub torque)::

    tau_i = varsigma_i(t) * v_i,        v_i = B_i(u_i)

* ``u_i``: the controller's command (input of the actuator).
* ``v_i``: output of the backlash (play) operator B_i, the paper's "ideal control input"
  (what a healthy actuator would deliver), in the channel's unit: N for ``tip_force``,
  N.m for ``tip_moment`` and ``hub_torque``.
* ``tau_i``: the force/torque actually applied to the arm, same unit as ``v_i``.
* ``varsigma_i(t)``: the effectiveness, 1 while healthy, ``varsigma_i`` in (0, 1] after the
  failure time ``t_f``.

The play operator with slope ``omega`` and crossings ``A_r > A_l`` keeps ``v`` inside the band
``omega*(u - A_r) <= v <= omega*(u - A_l)``; ``v`` moves only when pushed by a band edge. For an
input held constant between sample instants its exact discrete form is::

    v_k = min(max(v_{k-1}, omega*(u_k - A_r)), omega*(u_k - A_l)),    v_{-1} = 0.

Co-simulation protocol: :meth:`FaultyActuatorModel.evaluate` is pure (it applies B to the
current command against the committed memory ``v_{k-1}`` and changes nothing);
:meth:`FaultyActuatorModel.commit` advances the memory exactly once per communication step.

Plain Python floats are used in the hot path: for three channels they are several times faster
than numpy (``python -m benchmarks.actuator_core``; figures in ``README.md``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

from .. import _checks
from .. import interface as _interface

__all__ = [
    "CHANNEL_NAMES",
    "PARAMETER_TABLE",
    "ChannelParameters",
    "FaultyActuatorModel",
    "PAPER_CHANNELS",
    "effectiveness_at",
    "play_operator",
]

#: Names of the three channels, in the order of the paper's i = 1, 2, 3 (fmus/interface.py).
CHANNEL_NAMES: tuple[str, ...] = _interface.CHANNEL_NAMES

#: field -> (unit, description of channel {i} with the paper's symbol, minimum, maximum) of
#: every ChannelParameters field, in the FMU's order (its parameters are <channel>_<field>);
#: unit None: the channel's unit (fmus/interface.py); the Booleans have none
PARAMETER_TABLE: dict[str, tuple[str | None, str, float | None, float | None]] = {
    "slope": ("1", "backlash slope omega of channel {i} (> 0)", _interface.ABOVE_ZERO, None),
    "right_crossing": (None, "backlash right crossing A_r{i} (> left crossing)", None, None),
    "left_crossing": (None, "backlash left crossing A_l{i} (< right crossing)", None, None),
    "failure_time": ("s", "failure time t_f of channel {i} (>= 0)", 0.0, None),
    "effectiveness": ("1", "remaining effectiveness varsigma_{i} after the failure, in (0, 1]",
                      _interface.ABOVE_ZERO, 1.0),
    "ramp_duration": ("s", "duration of a linear ramp of the effectiveness from 1 to "
                           "varsigma_{i} starting at t_f, not in the paper (0 = the paper's "
                           "jump) (>= 0)", 0.0, None),
    "healthy": (None, "channel {i} never fails: varsigma_{i}(t) = 1 for all t (not in the "
                      "paper)", None, None),
    "no_backlash": (None, "channel {i} has no backlash (an ideal actuator): v{i} = omega*u{i} "
                          "(not in the paper)", None, None),
}

_INF = math.inf


@dataclass(frozen=True, kw_only=True)
class ChannelParameters:
    """Parameters of one actuator channel (all keyword-only; units and ranges:
    :data:`PARAMETER_TABLE`). Construction does not validate; :meth:`validate` does (and
    :class:`FaultyActuatorModel` calls it for every channel).

    slope           backlash slope ``omega`` > 0 [unit of tau per unit of command]; paper: 1.5
    right_crossing  ``A_r`` [command unit]: where the rising branch ``v = omega*(u - A_r)``
                    crosses v = 0
    left_crossing   ``A_l`` [command unit] < ``A_r``: where the falling branch
                    ``v = omega*(u - A_l)`` crosses v = 0; the band width in u is ``A_r - A_l``
    failure_time    ``t_f`` [s] >= 0: the effectiveness leaves 1 at this instant; paper: 1 s
    effectiveness   ``varsigma`` in (0, 1]: fraction of ``v`` delivered after the failure
                    (1 - varsigma is the loss of effectiveness)
    ramp_duration   [s] >= 0, an extension beyond the paper: the effectiveness goes linearly
                    from 1 at ``t_f`` to ``varsigma`` at ``t_f + ramp_duration``; 0 (default)
                    is the paper's jump
    healthy         no failure at all: effectiveness 1 for all t (``failure_time``,
                    ``effectiveness`` and ``ramp_duration`` are still validated but have no
                    effect)
    no_backlash     no backlash: ``v = omega*u``, i.e. the band of zero width at
                    ``A_r = A_l = 0`` (the crossings are still validated but ignored); the
                    failure still applies unless ``healthy``
    """

    slope: float = 1.5
    right_crossing: float
    left_crossing: float
    failure_time: float = 1.0
    effectiveness: float
    ramp_duration: float = 0.0
    healthy: bool = False
    no_backlash: bool = False

    def validate(self, channel_name: str = "") -> None:
        """Raise ValueError naming the offending parameter, its value and the allowed range.

        ``channel_name`` (e.g. ``"tip_force"``) prefixes the parameter names in the messages as
        the FMU names them, as in ``"tip_force_effectiveness = 1.5 is out of range: must be in
        (0, 1]"``.
        """
        prefix = f"{channel_name}_" if channel_name else ""
        _checks.positive(prefix + "slope", self.slope, " (backlash slope omega)")

        right_name, left_name = prefix + "right_crossing", prefix + "left_crossing"
        right = _checks.finite(
            right_name, self.right_crossing,
            "a finite number greater than left_crossing (backlash crossings A_r > A_l)")
        left = _checks.finite(
            left_name, self.left_crossing,
            "a finite number less than right_crossing (backlash crossings A_r > A_l)")
        if not right > left:
            raise ValueError(f"{right_name} = {right!r} must be greater than {left_name} = "
                             f"{left!r} (backlash crossings A_r > A_l)")

        _checks.nonnegative(prefix + "failure_time", self.failure_time, " s (failure time t_f)")
        name = prefix + "effectiveness"
        allowed = "in (0, 1] (effectiveness varsigma after the failure)"
        effectiveness = _checks.real(name, self.effectiveness, allowed)
        if not 0.0 < effectiveness <= 1.0:
            raise _checks.out_of_range(name, effectiveness, allowed)
        _checks.nonnegative(prefix + "ramp_duration", self.ramp_duration,
                            " s (failure ramp duration)")
        _checks.flag(prefix + "healthy", self.healthy)
        _checks.flag(prefix + "no_backlash", self.no_backlash)


#: The paper's Section 4 actuators, in the order of :data:`CHANNEL_NAMES`.
PAPER_CHANNELS: tuple[ChannelParameters, ChannelParameters, ChannelParameters] = (
    ChannelParameters(slope=1.5, right_crossing=0.5, left_crossing=-0.3, failure_time=1.0, effectiveness=0.2),
    ChannelParameters(slope=1.5, right_crossing=0.1, left_crossing=-0.1, failure_time=1.0, effectiveness=0.5),
    ChannelParameters(slope=1.5, right_crossing=0.3, left_crossing=-0.3, failure_time=1.0, effectiveness=0.3),
)


def play_operator(v_previous: float, u: float, slope: float, right_crossing: float, left_crossing: float) -> float:
    """One step of the discrete play operator (exact for u held between sample instants).

    Returns ``min(max(v_previous, slope*(u - right_crossing)), slope*(u - left_crossing))``:
    ``v_previous`` [tau unit] is the memory, ``u`` the command [command unit]. No validation
    (this is the hot-path formula; :class:`FaultyActuatorModel` validates).
    """
    lower = slope * (u - right_crossing)
    upper = slope * (u - left_crossing)
    v = v_previous
    if v < lower:
        v = lower
    if v > upper:
        v = upper
    return v


def effectiveness_at(channel: ChannelParameters, t: float) -> float:
    """Effectiveness ``varsigma_i(t)`` [1] of ``channel`` at time ``t`` [s].

    1 for ``t < t_f`` (and always if ``healthy``); with ``ramp_duration`` T > 0 it falls
    linearly from 1 at ``t_f`` to ``varsigma`` at ``t_f + T``; ``varsigma`` from then on
    (from ``t_f`` itself when T = 0).
    """
    t = _checks.finite("t", t, "a finite time in s")
    if channel.healthy or t < channel.failure_time:
        return 1.0
    if t >= channel.failure_time + channel.ramp_duration:
        return float(channel.effectiveness)
    fraction = (t - channel.failure_time) / channel.ramp_duration
    return 1.0 + (channel.effectiveness - 1.0) * fraction


class FaultyActuatorModel:
    """The actuator's channels with their backlash memories ``v_{k-1}`` (initially 0).

    ``evaluate(t, u)`` is pure: ``tau, v, effectiveness`` at time ``t`` for commands ``u``
    against the committed memory. ``commit(t, u)`` advances the memory to ``B(u; v_{k-1})``;
    the FMU adapter calls it exactly once per communication step (in doStep).
    """

    def __init__(self, channels: Sequence[ChannelParameters]):
        channels = tuple(channels)
        if not channels:
            raise ValueError("channels = () is empty: must hold at least one ChannelParameters")
        if len(channels) == len(CHANNEL_NAMES):
            names = CHANNEL_NAMES
        else:
            names = tuple(f"channel_{i + 1}" for i in range(len(channels)))
        for name, channel in zip(names, channels):
            if not isinstance(channel, ChannelParameters):
                raise ValueError(f"{name} = {channel!r} is not a ChannelParameters")
            channel.validate(name)
        self.channels: tuple[ChannelParameters, ...] = channels
        self.channel_names: tuple[str, ...] = names
        self._command_names = tuple(name + "_command" for name in names)
        # Hot-path constants per channel: (slope, A_r, A_l, t_f, end of ramp, varsigma, ramp).
        # no_backlash -> A_r = A_l = 0 (the zero-width band: v = slope*u exactly);
        # healthy -> t_f = inf (t < t_f always: effectiveness 1).
        self._constants = tuple(
            (
                float(c.slope),
                0.0 if c.no_backlash else float(c.right_crossing),
                0.0 if c.no_backlash else float(c.left_crossing),
                _INF if c.healthy else float(c.failure_time),
                _INF if c.healthy else float(c.failure_time) + float(c.ramp_duration),
                float(c.effectiveness),
                float(c.ramp_duration),
            )
            for c in channels
        )
        self._band_constants = tuple(constants[:3] for constants in self._constants)
        self._memory = [0.0] * len(channels)

    # -- checks ----------------------------------------------------------------------------
    def _input_error(self, t, commands) -> ValueError:
        """The ValueError that names the bad time or command (slow path only)."""
        try:
            _checks.finite("t", t, "a finite time in s")
            try:
                commands = list(commands)
            except TypeError:
                return ValueError(
                    f"commands = {commands!r} is not a sequence of {len(self._constants)} numbers"
                )
            if len(commands) != len(self._constants):
                return ValueError(
                    f"commands has {len(commands)} values: must have {len(self._constants)} "
                    f"({', '.join(self._command_names)})"
                )
            for name, u in zip(self._command_names, commands):
                _checks.finite(name, u, "a finite number")
        except ValueError as error:
            return error
        return ValueError(f"commands = {commands!r} are invalid")  # pragma: no cover

    # -- the protocol ----------------------------------------------------------------------
    def evaluate(self, t: float, commands: Sequence[float]) -> tuple[list[float], list[float], list[float]]:
        """Outputs at time ``t`` [s] for ``commands`` (one per channel), without changing state.

        Returns ``(tau, v, effectiveness)``: the delivered force/torque ``tau_i``, the backlash
        output ``v_i = B_i(u_i; v_{k-1})`` and ``varsigma_i(t)``, each a list of floats.
        A NaN/inf command raises ValueError naming it (e.g. ``tip_force_command``).
        """
        tau, ideal, effectiveness = [], [], []
        try:
            t = float(t)
            if not t - t == 0.0 or len(commands) != len(self._constants):  # t - t: NaN for NaN/inf
                raise ValueError
            for (slope, right, left, t_fail, t_end, eff, ramp), v, u in zip(
                self._constants, self._memory, commands
            ):
                u = float(u)
                if not u - u == 0.0:
                    raise ValueError
                lower = slope * (u - right)
                upper = slope * (u - left)
                if v < lower:
                    v = lower
                if v > upper:
                    v = upper
                if t < t_fail:
                    e = 1.0
                elif t >= t_end:
                    e = eff
                else:
                    e = 1.0 + (eff - 1.0) * ((t - t_fail) / ramp)
                tau.append(e * v)
                ideal.append(v)
                effectiveness.append(e)
        except (TypeError, ValueError):
            raise self._input_error(t, commands) from None
        return tau, ideal, effectiveness

    def commit(self, t: float, commands: Sequence[float]) -> None:
        """Advance the memory once: ``v_k = B(u_k; v_{k-1})`` for every channel.

        The same evaluation as :meth:`evaluate` (so outputs and memory can never disagree);
        all commands are checked before the memory changes.
        """
        _, self._memory, _ = self.evaluate(t, commands)

    def get_state(self) -> list[float]:
        """A copy of the memory ``[v_{k-1}, ...]`` (one float per channel) for exact rollback."""
        return list(self._memory)

    def set_state(self, state: Sequence[float]) -> None:
        """Restore a memory from :meth:`get_state` (any finite value per channel is valid)."""
        try:
            values = list(state)
        except TypeError:
            raise ValueError(f"state = {state!r} is not a sequence of {len(self._memory)} numbers") from None
        if len(values) != len(self._memory):
            raise ValueError(f"state has {len(values)} values: must have {len(self._memory)} (one per channel)")
        self._memory = [
            _checks.finite(f"state[{i}] ({name} memory v)", v)
            for i, (name, v) in enumerate(zip(self.channel_names, values))
        ]

    def reset(self) -> None:
        """Back to the initial memory ``v_{-1} = 0`` for every channel."""
        self._memory = [0.0] * len(self._memory)

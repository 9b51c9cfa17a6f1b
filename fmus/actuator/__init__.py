"""FaultyActuator: partial loss of effectiveness plus backlash hysteresis (paper eqs 7-9).

The physics core lives in :mod:`.backlash`; ``fmu.py`` (the FMI adapter) is built on it.
"""

from .backlash import (
    CHANNEL_NAMES,
    PAPER_CHANNELS,
    ChannelParameters,
    FaultyActuatorModel,
    effectiveness_at,
    play_operator,
)

__all__ = [
    "CHANNEL_NAMES",
    "PAPER_CHANNELS",
    "ChannelParameters",
    "FaultyActuatorModel",
    "effectiveness_at",
    "play_operator",
]

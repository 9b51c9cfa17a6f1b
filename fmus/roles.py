"""The interface of each role of the paper's loop, from the published tables (fmus/interface.py):
what a block must offer to drop in for the project's. ``timoshenko-cosim new ROLE NAME``
(fmus/new.py) writes a block of it. Plain data. (Not in interface.py, which every FMU bundles: a
change there is a new version of every block and of what their C twins mirror.)
"""

from typing import NamedTuple

from .interface import CHANNELS, COMMANDS, MEASUREMENTS


class Role(NamedTuple):
    """The interface of one role of the paper's loop (plant -> controller -> actuator -> plant).

    inputs, outputs  (name, unit, description) of what it reads and what it gives, the names
                     the connections join
    feedthrough      whether its outputs depend directly on its inputs (at the same
                     communication point): then they must be computed from the inputs as set,
                     when they are read
    """

    inputs: tuple
    outputs: tuple
    feedthrough: bool


#: role -> its interface: what a block must offer to drop in for the project's (``timoshenko-cosim
#: new ROLE NAME`` writes a block of it); the project's blocks have these and more
ROLES = {
    "controller": Role(
        tuple((name, unit, f"measured {text}") for name, unit, text in MEASUREMENTS),
        tuple((command, unit, f"command u{symbol[-1]} to the {channel} actuator")
              for (channel, unit, symbol), command in zip(CHANNELS, COMMANDS)),
        True),
    "actuator": Role(
        tuple((command, unit, f"command u{symbol[-1]} from the controller")
              for (_, unit, symbol), command in zip(CHANNELS, COMMANDS)),
        tuple((channel, unit, f"actuator output {symbol}, applied to the arm")
              for channel, unit, symbol in CHANNELS),
        True),
    "plant": Role(
        tuple((channel, unit, f"boundary control {symbol} (actuator output)")
              for channel, unit, symbol in CHANNELS),
        MEASUREMENTS,
        False),
}

"""FaultyActuator: partial loss of effectiveness plus backlash hysteresis (paper eqs 7-9).

The physics core lives in :mod:`.backlash`; ``fmu.py`` (the FMI adapter) is built on it.
"""

from .backlash import *  # noqa: F401,F403 - the core's public names, listed once there
from .backlash import __all__

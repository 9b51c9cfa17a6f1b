"""Control-law core of the AdaptiveFTC and BaselineController FMUs (plain Python, no FMI).

See README.md in this folder and ``laws.py``.
"""

from .laws import *  # noqa: F401,F403 - the core's public names, listed once there
from .laws import __all__

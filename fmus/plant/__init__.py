"""Physics core of the flexible Timoshenko arm plant (no FMI code; see README.md)."""

from .arm import *  # noqa: F401,F403 - the core's public names, listed once there
from .arm import __all__

"""Physics core of the flexible Timoshenko arm plant (no FMI code; see README.md)."""

from .arm import (
    DEFAULT_CELLS,
    MAX_CELLS,
    MEASUREMENT_NAMES,
    STABILITY_SAFETY,
    ArmDivergedError,
    ArmModel,
    ArmParameters,
    paper_disturbances,
)

__all__ = [
    "ArmParameters",
    "ArmModel",
    "ArmDivergedError",
    "paper_disturbances",
    "DEFAULT_CELLS",
    "MAX_CELLS",
    "MEASUREMENT_NAMES",
    "STABILITY_SAFETY",
]

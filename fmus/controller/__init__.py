"""Control-law core of the AdaptiveFTC and BaselineController FMUs (plain Python, no FMI).

See README.md in this folder and ``laws.py``.
"""

from .laws import (
    MEASUREMENT_NAMES,
    POSITION_NAMES,
    RK4_MAX_LEAKAGE_STEP,
    THETA_DESIRED_DEFAULT,
    AdaptiveFTCLaw,
    BackwardDifferenceEstimator,
    BaselineLaw,
    ControllerGains,
    DesignModel,
    adaptive_law_rates,
    auxiliary_function,
    model_based_terms,
    sliding_variables,
)

__all__ = [
    "MEASUREMENT_NAMES",
    "POSITION_NAMES",
    "RK4_MAX_LEAKAGE_STEP",
    "THETA_DESIRED_DEFAULT",
    "AdaptiveFTCLaw",
    "BackwardDifferenceEstimator",
    "BaselineLaw",
    "ControllerGains",
    "DesignModel",
    "adaptive_law_rates",
    "auxiliary_function",
    "model_based_terms",
    "sliding_variables",
]

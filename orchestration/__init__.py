"""Orchestration of the Timoshenko-arm co-simulation: system descriptions (SSP 1.0), the
fmpy-based master, results, metrics and figures.

The master knows the blocks only through their model descriptions and the system description.
"""

from .api import RunReport, compare_systems, simulate_system
from .master import (SimulationDiverged, SimulationError, SimulationInterrupted, SimulationResult,
                     simulate)
from .ssp import SystemDescription, SystemDescriptionError, read_system, write_ssd, write_ssp

__all__ = ["RunReport", "SimulationDiverged", "SimulationError", "SimulationInterrupted",
           "SimulationResult", "SystemDescription", "SystemDescriptionError", "compare_systems", "read_system",
           "simulate", "simulate_system", "write_ssd", "write_ssp"]

"""Orchestration of the Timoshenko-arm co-simulation: system descriptions (SSP 1.0), the
fmpy-based master, results, metrics and figures.

The master knows the blocks only through their model descriptions and the system description.
"""

from .api import PreparedSystem, RunReport, compare_systems, prepare_system, simulate_system
from .master.options import OutputOptions, RunOptions
from .master.simulation import (SimulationDiverged, SimulationError, SimulationInterrupted,
                                SimulationResult, simulate)
from .system.description import SystemDescription, SystemDescriptionError
from .system.ssp import read_system, write_ssd, write_ssp

__all__ = ["OutputOptions", "PreparedSystem", "RunOptions", "RunReport", "SimulationDiverged", "SimulationError", "SimulationInterrupted",
           "SimulationResult", "SystemDescription", "SystemDescriptionError", "compare_systems", "prepare_system", "read_system",
           "simulate", "simulate_system", "write_ssd", "write_ssp"]

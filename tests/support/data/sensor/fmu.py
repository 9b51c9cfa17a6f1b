"""FMI 2.0 co-simulation adapter of a sensor that passes the plant's measurements on unchanged.

Its inputs are the measurements under their published names (fmus/interface.py), its outputs
the same values as ``<name>_measured`` (direct feedthrough, declared); no state, no parameters.
"""

from __future__ import annotations

from .._fmi.slave import CoSimulationSlave
from ..interface import MEASUREMENTS


class SensorPassThroughSlave(CoSimulationSlave):
    """The measurements in, the same values out."""

    description = "An exact sensor: every boundary measurement of the arm, passed on unchanged"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        for name, unit, text in MEASUREMENTS:
            self.add_input(name, 0.0, unit, f"{text}, from the plant [{unit}]")
        for name, unit, text in MEASUREMENTS:
            self.add_output(f"{name}_measured", unit, f"{text}, as measured [{unit}]",
                            depends_on=[name])

    def build_core(self, parameters):
        pass

    def compute_outputs(self, time, inputs, group):
        return list(inputs)

    def advance(self, time, step_size, inputs):
        pass

    def core_state(self):
        return ()

    def restore_core_state(self, state):
        pass

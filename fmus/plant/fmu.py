"""FMI 2.0 co-simulation adapter of the Timoshenko arm (model identifier ``TimoshenkoArm``).

A thin layer over :class:`.arm.ArmModel`: variables and names exactly as fmus/interface.py. The
paper's disturbances d1-d3 are built in (parameter ``paper_disturbances``, on by default); the
external disturbance inputs add to them; the actuator outputs tau are held constant over each
communication step (zero-order hold), the disturbances are evaluated inside the step.

The profile outputs ``gamma[j]``, ``alpha[j]`` sit at p_j = j*s/P for the P + 1 = PROFILE_CELLS + 1
points fixed when the FMU is built (an FMI 2.0 model description has a fixed variable list),
whatever the grid: with ``n_cells`` = PROFILE_CELLS they are the nodal values, for another N the
piecewise-linear interpolant of the nodal values at those points.
"""

from __future__ import annotations

from dataclasses import asdict

import numpy as np
from pythonfmu import Boolean, Integer

from ..interface import ABOVE_ZERO, CHANNELS, MEASUREMENTS
from .._fmi.slave import CoSimulationSlave
from .arm import (DEFAULT_CELLS, DEFAULT_MIN_SUBSTEPS, INITIAL_TABLE, MAX_CELLS, MAX_SUBSTEPS,
                  PARAMETER_TABLE, ArmInitialState, ArmModel, ArmParameters, PlantCore,
                  paper_disturbances)

#: the number P of intervals of the recorded profiles (P + 1 points gamma[0..P], alpha[0..P]):
#: part of the interface, chosen equal to the default grid so that the paper's run records
#: the nodal values
PROFILE_CELLS = 40

#: (name, unit, description) of the control inputs tau and the external disturbances d
INPUTS = tuple(
    [(name, unit, f"boundary control {symbol} (actuator output)") for name, unit, symbol in CHANNELS]
    + [(f"{name}_disturbance", unit, f"external disturbance, added to the built-in d{i}")
       for i, (name, unit, _) in enumerate(CHANNELS, start=1)])


class TimoshenkoArmSlave(CoSimulationSlave):
    """Flexible Timoshenko arm with hub and tip payload, the paper's eqs 1-6."""

    description = ("Flexible Timoshenko arm (hub angle, deflection, shear rotation, tip payload), "
                   "eqs 1-6 of Zhao et al., Automatica 2021; energy-consistent finite differences "
                   "with Stormer-Verlet sub-stepping")

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        for name, default in asdict(ArmParameters()).items():
            unit, text = PARAMETER_TABLE[name]
            self.add_parameter(name, default, unit, f"{text} (> 0) [{unit}]",
                               minimum=ABOVE_ZERO)
        self.add_parameter("n_cells", DEFAULT_CELLS, None,
                           "number N of finite-difference cells (structural: changes accuracy "
                           "and cost, not the interface)", minimum=2, maximum=MAX_CELLS,
                           kind=Integer)
        self.add_parameter("min_substeps", DEFAULT_MIN_SUBSTEPS, None,
                           "fewest Verlet substeps per communication step H (more when the "
                           "stability limit needs them): the arm's time step is at most "
                           "H/min_substeps",
                           minimum=1, maximum=MAX_SUBSTEPS, kind=Integer)
        self.add_parameter("paper_disturbances", True, None,
                           "apply the paper's disturbances d1 = d2 = (sin(10 pi t)+cos(3 pi t))/4 "
                           "[N, N.m], d3 = cos(3 pi t) [N.m]", kind=Boolean)
        for name, default in asdict(ArmInitialState()).items():
            unit, text = INITIAL_TABLE[name]
            self.add_parameter(name, default, unit, f"{text} [{unit}]")
        for name, unit, text in INPUTS:
            self.add_input(name, 0.0, unit, f"{text} [{unit}]")
        input_names = [name for name, _, _ in INPUTS]
        for name, unit, text in MEASUREMENTS:
            self.add_output(name, unit, f"{text} [{unit}]", group="measurements")
        self.add_output("energy", "J", "discrete total energy E of the arm [J]", minimum=0.0,
                        group="energy")
        self.add_output("boundary_power", "W",
                        "power of the boundary forces x_t(s)*(d1+tau1) + alpha_t(s)*(d2+tau2) + "
                        "theta_t*(d3+tau3) = dE/dt [W]", depends_on=input_names, group="power")
        for j in range(PROFILE_CELLS + 1):
            self.add_output(f"gamma[{j}]", "m", f"deflection gamma(p_{j}, t), p_{j} = {j}*s/{PROFILE_CELLS} [m]",
                            group="profiles")
        for j in range(PROFILE_CELLS + 1):
            self.add_output(f"alpha[{j}]", "rad", f"rotation alpha(p_{j}, t), p_{j} = {j}*s/{PROFILE_CELLS} [rad]",
                            group="profiles")
        self._model: PlantCore | None = None
        self._measurement_buffer = np.zeros(len(MEASUREMENTS))

    # ------------------------------------------------------------------ core hooks
    def build_core(self, values):
        params = ArmParameters(**{name: values[name] for name in PARAMETER_TABLE})
        model = ArmModel(params, int(values["n_cells"]), int(values["min_substeps"]))
        model.set_paper_initial_state(
            ArmInitialState(**{name: values[name] for name in INITIAL_TABLE}))
        self._model = model
        self._profile_points = np.linspace(0.0, params.arm_length, PROFILE_CELLS + 1)
        self._paper_disturbances = bool(values["paper_disturbances"])

    def _force_function(self, inputs):
        """Generalised boundary forces f(t) = tau + external d (held over the step) + paper d(t)."""
        tau1, tau2, tau3, external1, external2, external3 = inputs  # the order of INPUTS
        held = (tau1 + external1, tau2 + external2, tau3 + external3)
        if not self._paper_disturbances:
            return lambda t: held
        f1, f2, f3 = held

        def forces(t):
            d1, d2, d3 = paper_disturbances(t)
            return (f1 + d1, f2 + d2, f3 + d3)
        return forces

    def compute_outputs(self, time, inputs, group):
        model = self._model
        if group == "measurements":
            model.measurement_vector(self._measurement_buffer)
            return self._measurement_buffer.tolist()
        if group == "energy":
            return [model.energy()]
        if group == "power":
            return [model.boundary_power(self._force_function(inputs)(time))]
        gamma, alpha = model.profiles()
        if len(gamma) != PROFILE_CELLS + 1:
            gamma = np.interp(self._profile_points, model.nodes, gamma)
            alpha = np.interp(self._profile_points, model.nodes, alpha)
        return gamma.tolist() + alpha.tolist()

    def advance(self, time, step_size, inputs):
        self._model.advance(time, step_size, self._force_function(inputs))

    def core_state(self):
        return self._model.get_state_vector().copy()

    def restore_core_state(self, state):
        self._model.set_state_vector(np.array(state, dtype=float))

"""FMI 2.0 co-simulation adapter of the Timoshenko arm (model identifier ``TimoshenkoArm``).

A thin layer over :class:`.arm.ArmModel`: variables and names exactly as fmus/interface.py. The
paper's disturbances d1-d3 are built in (parameter ``paper_disturbances``, on by default); the
external disturbance inputs add to them; the actuator outputs tau are held constant over each
communication step (zero-order hold), the disturbances are evaluated inside the step.

The profile outputs ``gamma[j]``, ``alpha[j]`` sit at p_j = j*s/P for the P + 1 = DEFAULT_CELLS + 1
points fixed when the FMU is built: an FMI 2.0 model description has a fixed variable list. With
``n_cells`` = DEFAULT_CELLS they are the nodal values; for another N they are the piecewise-linear
interpolant of the nodal values at those points.
"""

from __future__ import annotations

import math

import numpy as np
from pythonfmu import Boolean, DefaultExperiment, Integer

from ..interface import CHANNELS, MEASUREMENTS
from .._fmi.slave import CoSimulationSlave
from .arm import DEFAULT_CELLS, ArmModel, ArmParameters, paper_disturbances

PROFILE_CELLS = DEFAULT_CELLS

#: (name, unit, description) of the control inputs tau and the external disturbances d
INPUTS = tuple(
    [(name, unit, f"boundary control {symbol} (actuator output)") for name, unit, symbol in CHANNELS]
    + [(f"{name}_disturbance", unit, f"external disturbance, added to the built-in d{i}")
       for i, (name, unit, _) in enumerate(CHANNELS, start=1)])

#: (name, default, unit, description) of the physical parameters (the paper's Section 4)
PHYSICAL = (
    ("EI", 10.0, "N.m2", "bending stiffness EI"),
    ("arm_length", 1.0, "m", "arm length s"),
    ("I_rho", 1.0, "kg.m", "rotary inertia per unit length I_rho"),
    ("J", 0.1, "kg.m2", "tip payload rotary inertia J"),
    ("M", 2.0, "kg", "tip payload mass M"),
    ("rho", 1.0, "kg/m", "mass per unit length rho"),
    ("K", 2.0, "N", "shear stiffness K = c*B*R"),
    ("I_h", 1.0, "kg.m2", "hub inertia I_h"),
)

INITIAL = (
    ("theta_initial", math.pi / 3 + 0.1, "rad", "initial hub angle theta(0)"),
    ("theta_dot_initial", 0.0, "rad/s", "initial hub angular velocity theta_t(0)"),
    ("gamma_tip_initial", 0.5, "m", "initial deflection shape gamma(p,0) = gamma_tip_initial*p/s"),
    ("alpha_tip_initial", 0.5, "rad", "initial rotation shape alpha(p,0) = alpha_tip_initial*p/s"),
)


class TimoshenkoArmSlave(CoSimulationSlave):
    """Flexible Timoshenko arm with hub and tip payload, the paper's eqs 1-6."""

    description = ("Flexible Timoshenko arm (hub angle, deflection, shear rotation, tip payload), "
                   "eqs 1-6 of Zhao et al., Automatica 2021; energy-consistent finite differences "
                   "with Stormer-Verlet sub-stepping")
    author = "timoshenko-cosim"
    version = "0.1.0"
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=10.0, step_size=1e-3)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        for name, default, unit, text in PHYSICAL:
            self.add_parameter(name, default, unit, f"{text} (> 0) [{unit}]", minimum=0.0)
        self.add_parameter("n_cells", DEFAULT_CELLS, None,
                           "number N of finite-difference cells (structural: changes accuracy "
                           "and cost, not the interface)", minimum=2, maximum=4000, kind=Integer)
        self.add_parameter("paper_disturbances", True, None,
                           "apply the paper's disturbances d1 = d2 = (sin(10 pi t)+cos(3 pi t))/4 "
                           "[N, N.m], d3 = cos(3 pi t) [N.m]", kind=Boolean)
        for name, default, unit, text in INITIAL:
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
        self._model: ArmModel | None = None
        self._measurement_buffer = np.zeros(len(MEASUREMENTS))

    # ------------------------------------------------------------------ core hooks
    def build_core(self, values):
        params = ArmParameters(
            EI=values["EI"], length=values["arm_length"], I_rho=values["I_rho"], J=values["J"],
            M=values["M"], rho=values["rho"], K=values["K"], I_h=values["I_h"])
        try:
            params.validate()
        except ValueError as error:  # the core says "length"; the FMU variable is arm_length
            message = str(error)
            raise ValueError("arm_" + message if message.startswith("length ") else message) from None
        for name, _, _, _ in INITIAL:
            if not math.isfinite(values[name]):
                raise ValueError(f"{name} = {values[name]} is out of range: must be finite")
        model = ArmModel(params, int(values["n_cells"]))
        model.set_paper_initial_state(theta0=values["theta_initial"],
                                      theta_dot0=values["theta_dot_initial"],
                                      gamma_tip0=values["gamma_tip_initial"],
                                      alpha_tip0=values["alpha_tip_initial"])
        self._model = model
        self._profile_points = np.linspace(0.0, params.length, PROFILE_CELLS + 1)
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

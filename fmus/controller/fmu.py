"""FMI 2.0 co-simulation adapters of the two boundary controllers.

* ``AdaptiveFTC``: the paper's boundary adaptive fault-tolerant control, eqs 28-35
  (:class:`.laws.AdaptiveFTCLaw`);
* ``BaselineController``: the comparison law of eqs 67-69 (:class:`.laws.BaselineLaw`).

Thin layers over the laws, interface exactly as fmus/interface.py. The commands (and varpi) at a
communication point are the law evaluated at the measurements set at that point (direct
feedthrough, declared); ``fmi2DoStep`` advances the adaptive states and commits the held samples
of the derivative estimator (parameter ``derivative_mode``, the paper's Remark 3).
"""

from __future__ import annotations

import math

from pythonfmu import DefaultExperiment, Integer

from ..interface import CHANNELS, COMMANDS, MEASUREMENT_NAMES, MEASUREMENTS
from .._fmi.slave import CoSimulationSlave
from .laws import AdaptiveFTCLaw, BaselineLaw, ControllerGains, DesignModel

_GAINS = (
    ("k", 30.0, "N.s/m", "gain k on varpi1 (tip force channel)"),
    ("k1", 55.0, "N.m.s", "gain k1 on varpi2 (tip moment channel)"),
    ("k2", 150.0, "N.m.s", "gain k2 on varpi3 (hub channel)"),
    ("k3", 300.0, "N.m", "gain k3 on the hub angle error e = theta - theta_d, per rad"),
    ("k4", 1.0, "N.m.s", "gain k4 on the hub rate theta_t, per rad"),
)

_DESIGN = (
    ("omega", 1.5, "1", "design value of the backlash slope omega"),
    ("K", 2.0, "N", "design value of the shear stiffness K"),
    ("M", 2.0, "kg", "design value of the tip payload mass M"),
    ("EI", 10.0, "N.m2", "design value of the bending stiffness EI"),
    ("J", 0.1, "kg.m2", "design value of the tip payload inertia J"),
    ("I_h", 1.0, "kg.m2", "design value of the hub inertia I_h"),
    ("arm_length", 1.0, "m", "design value of the arm length s (x_t(s) = s*theta_t + gamma_t(s) "
                              "when rates are estimated)"),
)

_QHAT_UNITS = [unit for _, unit, _ in CHANNELS]


class _BoundaryControllerSlave(CoSimulationSlave):
    """What both controller FMUs share: measurements in, commands and varpi out, gains,
    design model, theta_d and the derivative mode."""

    author = "timoshenko-cosim"
    version = "0.1.0"
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=10.0, step_size=1e-3)

    def _declare_common(self):
        for name, default, unit, text in _GAINS:
            self.add_parameter(name, default, unit, f"{text} (>= 0) [{unit}]", minimum=0.0)

    def _declare_design_and_signals(self, skip=()):
        self._design_names = [name for name, _, _, _ in _DESIGN if name not in skip]
        for name, default, unit, text in _DESIGN:
            if name in skip:
                continue
            self.add_parameter(name, default, unit, f"{text} (> 0) [{unit}]", minimum=0.0)
        self.add_parameter("theta_d", math.pi / 3, "rad", "desired hub angle theta_d [rad]")
        self.add_parameter("derivative_mode", 0, None,
                           "source of the time derivatives (Remark 3): 0 = the measured rate "
                           "inputs, 1 = first-order, 2 = second-order backward differences of the "
                           "position inputs", minimum=0, maximum=2, kind=Integer)
        # the only inputs: the law's measurement vector is the inputs list as it is
        for name, unit, text in MEASUREMENTS:
            self.add_input(name, 0.0, unit, f"measured {text} [{unit}]")
        for (channel, unit, symbol), command in zip(CHANNELS, COMMANDS):
            self.add_output(command, unit, f"command u{symbol[-1]} to the {channel} actuator [{unit}]",
                            depends_on=MEASUREMENT_NAMES)
        for i in range(1, 4):
            self.add_output(f"varpi[{i}]", "1", f"auxiliary signal varpi{i} of eqs 28-29 (mixed "
                            "units: m/s, rad/s, rad + rad/s) [1]", depends_on=MEASUREMENT_NAMES)
        self._law = None

    def _gains(self, values, **extra):
        return ControllerGains(**{name: values[name] for name, _, _, _ in _GAINS}, **extra)

    def _design(self, values):
        return DesignModel(**{name: values[name] for name in self._design_names})

    def compute_outputs(self, time, inputs, group):
        commands, varpi = self._law.evaluate(time, inputs)
        return commands + varpi

    def advance(self, time, step_size, inputs):
        self._law.do_step(time, step_size, inputs)

    def core_state(self):
        return self._law.get_state()

    def restore_core_state(self, state):
        self._law.set_state(state)


class AdaptiveFTCSlave(_BoundaryControllerSlave):
    """The paper's boundary adaptive fault-tolerant controller, eqs 28-35."""

    description = ("Boundary adaptive fault-tolerant control of a flexible Timoshenko arm, eqs 28-35 "
                   "of Zhao et al., Automatica 2021, with adaptive estimates qhat_i of 1/varsigma_i "
                   "and Qhat_im of the composite-disturbance bounds (RK4 over each step)")

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._declare_common()
        for i in range(1, 4):
            self.add_parameter(f"phi[{i}]", 0.001, "1/s",
                               f"leakage phi_{i} of the adaptive law (34) (>= 0) [1/s]", minimum=0.0)
        for i in range(1, 4):
            self.add_parameter(f"varphi[{i}]", 0.001, "1/s",
                               f"leakage varphi_{i} of the adaptive law (35) (>= 0) [1/s]", minimum=0.0)
        for i in range(1, 4):
            self.add_parameter(f"qhat_initial[{i}]", 1.0, "1",
                               f"initial estimate qhat_{i}(0) of 1/varsigma_{i} [1]")
        for i, unit in enumerate(_QHAT_UNITS, start=1):
            self.add_parameter(f"Qhat_initial[{i}]", 0.0, unit,
                               f"initial estimate Qhat_{i}m(0) of the composite-disturbance bound [{unit}]")
        self._declare_design_and_signals()
        for i in range(1, 4):
            self.add_output(f"qhat[{i}]", "1", f"adaptive estimate qhat_{i} of 1/varsigma_{i} [1]",
                            group="estimates")
        for i, unit in enumerate(_QHAT_UNITS, start=1):
            self.add_output(f"Qhat[{i}]", unit,
                            f"adaptive estimate Qhat_{i}m of the composite-disturbance bound [{unit}]",
                            group="estimates")

    def build_core(self, values):
        triple = lambda name: tuple(values[f"{name}[{i}]"] for i in range(1, 4))  # noqa: E731
        self._law = AdaptiveFTCLaw(
            self._gains(values, phi=triple("phi"), varphi=triple("varphi")), self._design(values),
            theta_desired=values["theta_d"], qhat0=triple("qhat_initial"),
            Qhat0=triple("Qhat_initial"), derivative_mode=int(values["derivative_mode"]))

    def compute_outputs(self, time, inputs, group):
        if group == "estimates":
            return self._law.qhat + self._law.Qhat
        return super().compute_outputs(time, inputs, group)


class BaselineControllerSlave(_BoundaryControllerSlave):
    """The comparison controller of eqs 67-69 (He et al. 2018), designed for an ideal actuator."""

    description = ("Baseline boundary control of a flexible Timoshenko arm, eqs 67-69 of Zhao et al., "
                   "Automatica 2021 (He et al. 2018), designed for an ideal actuator")

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._declare_common()
        for i, (value, unit) in enumerate(zip((0.5, 0.5, 1.0), _QHAT_UNITS), start=1):
            self.add_parameter(f"varrho[{i}]", value, unit,
                               f"disturbance bound varrho_{i} of the sgn term (>= 0) [{unit}]", minimum=0.0)
        self._declare_design_and_signals(skip=("omega",))  # eqs 67-69 do not use omega

    def build_core(self, values):
        self._law = BaselineLaw(
            self._gains(values, varrho=tuple(values[f"varrho[{i}]"] for i in range(1, 4))),
            self._design(values), theta_desired=values["theta_d"],
            derivative_mode=int(values["derivative_mode"]))

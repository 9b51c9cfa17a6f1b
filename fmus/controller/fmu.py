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

from dataclasses import asdict

from pythonfmu import Integer

from ..interface import ABOVE_ZERO, CHANNELS, COMMANDS, MEASUREMENT_NAMES, MEASUREMENTS
from .._fmi.slave import CoSimulationSlave
from .laws import AdaptiveFTCLaw, BaselineLaw
from .parameters import (CHANNEL_TABLE, CHANNEL_UNITS, DERIVATIVE_MODES, DESIGN_TABLE, GAIN_TABLE,
                         QHAT_BOUND_INITIAL_DEFAULT, QHAT_INITIAL_DEFAULT, THETA_D_DEFAULT,
                         THETA_D_ENTRY, ControllerGains, DesignModel)

#: the start values of the per-channel parameters, by CHANNEL_TABLE name
_CHANNEL_DEFAULTS = {**{name: value for name, value in asdict(ControllerGains()).items()
                        if name in CHANNEL_TABLE},
                     "qhat_initial": QHAT_INITIAL_DEFAULT, "Qhat_initial": QHAT_BOUND_INITIAL_DEFAULT}


def _triple(values, name: str) -> tuple:
    """The FMU parameters ``name[1]``..``name[3]`` as the core's triple."""
    return tuple(values[f"{name}[{i}]"] for i in range(1, 4))


class _BoundaryControllerSlave(CoSimulationSlave):
    """What both controller FMUs share: measurements in, commands and varpi out, gains,
    design model, theta_d and the derivative mode."""

    def _declare_gains(self, *channel_parameters):
        """The scalar gains, then the per-channel ``channel_parameters`` (CHANNEL_TABLE)."""
        gains = ControllerGains()
        for name, (unit, text) in GAIN_TABLE.items():
            self.add_parameter(name, getattr(gains, name), unit, f"{text} (>= 0) [{unit}]",
                               minimum=0.0)
        for name in channel_parameters:
            units, text, minimum = CHANNEL_TABLE[name]
            for i, (unit, default) in enumerate(zip(units, _CHANNEL_DEFAULTS[name]), start=1):
                self.add_parameter(f"{name}[{i}]", default, unit,
                                   f"{text.format(i=i)} [{unit}]", minimum=minimum)

    def _declare_design_and_signals(self, skip=()):
        self._design_names = [name for name in DESIGN_TABLE if name not in skip]
        design = DesignModel()
        for name in self._design_names:
            unit, text = DESIGN_TABLE[name]
            self.add_parameter(name, getattr(design, name), unit, f"{text} (> 0) [{unit}]",
                               minimum=ABOVE_ZERO)
        unit, text = THETA_D_ENTRY
        self.add_parameter("theta_d", THETA_D_DEFAULT, unit, f"{text} [{unit}]")
        self.add_parameter("derivative_mode", DERIVATIVE_MODES[0], None,
                           "source of the time derivatives (Remark 3): 0 = the measured rate "
                           "inputs, 1 = first-order, 2 = second-order backward differences of the "
                           "position inputs", minimum=min(DERIVATIVE_MODES),
                           maximum=max(DERIVATIVE_MODES), kind=Integer)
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

    def _gains(self, values, *channel_parameters):
        return ControllerGains(**{name: values[name] for name in GAIN_TABLE},
                               **{name: _triple(values, name) for name in channel_parameters})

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
        self._declare_gains("phi", "varphi", "qhat_initial", "Qhat_initial")
        self._declare_design_and_signals()
        for i in range(1, 4):
            self.add_output(f"qhat[{i}]", "1", f"adaptive estimate qhat_{i} of 1/varsigma_{i} [1]",
                            group="estimates")
        for i, unit in enumerate(CHANNEL_UNITS, start=1):
            self.add_output(f"Qhat[{i}]", unit,
                            f"adaptive estimate Qhat_{i}m of the composite-disturbance bound [{unit}]",
                            group="estimates")

    def build_core(self, values):
        self._law = AdaptiveFTCLaw(
            self._gains(values, "phi", "varphi"), self._design(values), theta_d=values["theta_d"],
            qhat_initial=_triple(values, "qhat_initial"),
            Qhat_initial=_triple(values, "Qhat_initial"),
            derivative_mode=int(values["derivative_mode"]))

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
        self._declare_gains("varrho")
        self._declare_design_and_signals(skip=("omega",))  # eqs 67-69 do not use omega

    def build_core(self, values):
        self._law = BaselineLaw(self._gains(values, "varrho"), self._design(values),
                                theta_d=values["theta_d"],
                                derivative_mode=int(values["derivative_mode"]))

"""FMI 2.0 co-simulation adapter of the faulty actuator (model identifier ``FaultyActuator``).

A thin layer over :class:`.backlash.FaultyActuatorModel`, interface exactly as fmus/interface.py.
The outputs at a communication point are the play operator applied to the command set at that
point against the committed memory (direct feedthrough, declared); ``fmi2DoStep`` commits the
memory exactly once per communication step, whatever its size.
"""

from __future__ import annotations

from pythonfmu import Boolean

from ..interface import CHANNELS
from .._fmi.slave import CoSimulationSlave
from .backlash import (CHANNEL_NAMES, PAPER_CHANNELS, PARAMETER_TABLE, ChannelParameters,
                       FaultyActuatorModel)

#: channel -> unit of its command, its output tau and its ideal input v
_UNITS = {name: unit for name, unit, _ in CHANNELS}


class FaultyActuatorSlave(CoSimulationSlave):
    """Three actuators: backlash (play operator) followed by a partial loss of effectiveness."""

    description = ("Three actuator channels (tip force, tip moment, hub torque), each a backlash "
                   "play operator followed by partial loss of effectiveness, eqs 7-9 of Zhao et al., "
                   "Automatica 2021")

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        for i, (channel, paper) in enumerate(zip(CHANNEL_NAMES, PAPER_CHANNELS), start=1):
            for field, (unit, text, minimum, maximum) in PARAMETER_TABLE.items():
                default, text = getattr(paper, field), text.format(i=i)
                if isinstance(default, bool):
                    self.add_parameter(f"{channel}_{field}", default, None, text, kind=Boolean)
                    continue
                unit = unit or _UNITS[channel]
                self.add_parameter(f"{channel}_{field}", default, unit, f"{text} [{unit}]",
                                   minimum=minimum, maximum=maximum)
        # the only inputs: the core's command vector is the inputs list as it is
        for i, channel in enumerate(CHANNEL_NAMES, start=1):
            unit = _UNITS[channel]
            self.add_input(f"{channel}_command", 0.0, unit,
                           f"command u{i} from the controller [{unit}]")
        for i, channel in enumerate(CHANNEL_NAMES, start=1):
            unit = _UNITS[channel]
            self.add_output(channel, unit, f"actuator output tau{i} = varsigma_{i}(t)*v{i} [{unit}]",
                            depends_on=[f"{channel}_command"])
        for i, channel in enumerate(CHANNEL_NAMES, start=1):
            unit = _UNITS[channel]
            self.add_output(f"{channel}_ideal", unit,
                            f"backlash output v{i} = B(u{i}), the ideal control input before the "
                            f"failure [{unit}]", depends_on=[f"{channel}_command"])
        for i in range(1, 4):
            # in the group of tau and v: one evaluate gives all three, so a recorder reading
            # everything after the exchange costs no second evaluation
            self.add_output(f"effectiveness[{i}]", "1", f"effectiveness varsigma_{i}(t) [1]",
                            minimum=0.0, maximum=1.0)
        self._model: FaultyActuatorModel | None = None

    def build_core(self, values):
        self._model = FaultyActuatorModel([
            ChannelParameters(**{field: values[f"{channel}_{field}"] for field in PARAMETER_TABLE})
            for channel in CHANNEL_NAMES])

    def compute_outputs(self, time, inputs, group):
        tau, ideal, effectiveness = self._model.evaluate(time, inputs)
        return tau + ideal + effectiveness

    def advance(self, time, step_size, inputs):
        self._model.commit(time, inputs)

    def core_state(self):
        return self._model.get_state()

    def restore_core_state(self, state):
        self._model.set_state(state)

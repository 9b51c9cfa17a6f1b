"""FMI 2.0 co-simulation adapter of the faulty actuator (model identifier ``FaultyActuator``).

A thin layer over :class:`.backlash.FaultyActuatorModel`, interface exactly as fmus/interface.py.
The outputs at a communication point are the play operator applied to the command set at that
point against the committed memory (direct feedthrough, declared); ``fmi2DoStep`` commits the
memory exactly once per communication step, whatever its size.
"""

from __future__ import annotations

from pythonfmu import Boolean, DefaultExperiment

from ..interface import CHANNELS
from .._fmi.slave import CoSimulationSlave
from .backlash import CHANNEL_NAMES, PAPER_CHANNELS, ChannelParameters, FaultyActuatorModel

#: channel -> unit of its command, its output tau and its ideal input v
_UNITS = {name: unit for name, unit, _ in CHANNELS}


class FaultyActuatorSlave(CoSimulationSlave):
    """Three actuators: backlash (play operator) followed by a partial loss of effectiveness."""

    description = ("Three actuator channels (tip force, tip moment, hub torque), each a backlash "
                   "play operator followed by partial loss of effectiveness, eqs 7-9 of Zhao et al., "
                   "Automatica 2021")
    author = "timoshenko-cosim"
    version = "0.1.0"
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=10.0, step_size=1e-3)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        for i, (channel, paper) in enumerate(zip(CHANNEL_NAMES, PAPER_CHANNELS), start=1):
            unit = _UNITS[channel]
            self.add_parameter(f"{channel}_slope", paper.slope, "1",
                               f"backlash slope omega of channel {i} (> 0) [1]", minimum=0.0)
            self.add_parameter(f"{channel}_right_crossing", paper.right_crossing, unit,
                               f"backlash right crossing A_r{i} (> left crossing) [{unit}]")
            self.add_parameter(f"{channel}_left_crossing", paper.left_crossing, unit,
                               f"backlash left crossing A_l{i} (< right crossing) [{unit}]")
            self.add_parameter(f"{channel}_failure_time", paper.failure_time, "s",
                               f"failure time t_f of channel {i} (>= 0) [s]", minimum=0.0)
            self.add_parameter(f"{channel}_effectiveness", paper.effectiveness, "1",
                               f"remaining effectiveness varsigma_{i} after the failure, in (0, 1] [1]",
                               minimum=0.0, maximum=1.0)
            self.add_parameter(f"{channel}_ramp_duration", paper.ramp_duration, "s",
                               f"duration of a linear ramp of the effectiveness from 1 to varsigma_{i} "
                               "starting at t_f, not in the paper (0 = the paper's jump) (>= 0) [s]",
                               minimum=0.0)
            self.add_parameter(f"{channel}_healthy", False, None,
                               f"channel {i} never fails: varsigma_{i}(t) = 1 for all t (not in the "
                               "paper)", kind=Boolean)
            self.add_parameter(f"{channel}_no_backlash", False, None,
                               f"channel {i} has no backlash (an ideal actuator): v{i} = omega*u{i} "
                               "(not in the paper)", kind=Boolean)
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
        channels = [
            ChannelParameters(
                slope=values[f"{c}_slope"], right_crossing=values[f"{c}_right_crossing"],
                left_crossing=values[f"{c}_left_crossing"],
                failure_time=values[f"{c}_failure_time"],
                effectiveness=values[f"{c}_effectiveness"],
                ramp_duration=values[f"{c}_ramp_duration"],
                healthy=bool(values[f"{c}_healthy"]), ideal=bool(values[f"{c}_no_backlash"]))
            for c in CHANNEL_NAMES
        ]
        try:
            self._model = FaultyActuatorModel(channels)
        except ValueError as error:
            # The core names parameters channel.parameter; the FMU's are channel_parameter.
            message = str(error).replace(".ideal", ".no_backlash")
            for channel in CHANNEL_NAMES:
                message = message.replace(f"{channel}.", f"{channel}_")
            raise ValueError(message) from None

    def compute_outputs(self, time, inputs, group):
        tau, ideal, effectiveness = self._model.evaluate(time, inputs)
        return tau + ideal + effectiveness

    def advance(self, time, step_size, inputs):
        self._model.commit(time, inputs)

    def core_state(self):
        return self._model.get_state()

    def restore_core_state(self, state):
        self._model.set_state(state)

"""The published block interface: variable names, SI units, descriptions.

A third-party FMU that offers these names and units drops in for a block; connections are
name to name. Every adapter of the project declares its interface variables from these tables,
and the physics cores order their measurement vectors by them. Plain data: no FMI in here.
"""

import math

#: the declared minimum of a parameter that must be > 0: the smallest positive double. FMI's
#: min is inclusive; for a double, x >= ABOVE_ZERO is exactly x > 0, so a master that checks
#: the declared range refuses 0 as the block does (shown as "> 0" by the orchestration)
ABOVE_ZERO: float = math.nextafter(0.0, 1.0)

#: (name, unit, description) of the plant's boundary measurements, in ArmModel order
MEASUREMENTS = (
    ("theta", "rad", "hub angle theta(t)"),
    ("theta_dot", "rad/s", "hub angular velocity theta_t(t)"),
    ("gamma_tip", "m", "tip deflection gamma(s,t)"),
    ("gamma_tip_dot", "m/s", "tip deflection rate gamma_t(s,t)"),
    ("gamma_slope_tip", "1", "tip deflection slope gamma'(s,t)"),
    ("gamma_slope_tip_dot", "1/s", "rate of the tip deflection slope gamma_t'(s,t)"),
    ("alpha_tip", "rad", "tip cross-section rotation alpha(s,t)"),
    ("alpha_tip_dot", "rad/s", "tip rotation rate alpha_t(s,t)"),
    ("alpha_slope_tip", "rad/m", "tip rotation slope alpha'(s,t)"),
    ("alpha_slope_tip_dot", "rad/(m.s)", "rate of the tip rotation slope alpha_t'(s,t)"),
    ("x_tip_dot", "m/s", "tip velocity x_t(s,t) = s*theta_t + gamma_t(s,t)"),
)

#: the measurement names alone, in that order
MEASUREMENT_NAMES = tuple(name for name, _, _ in MEASUREMENTS)

#: (name, unit, paper symbol) of the three boundary actuation channels, i = 1, 2, 3
CHANNELS = (
    ("tip_force", "N", "tau1"),
    ("tip_moment", "N.m", "tau2"),
    ("hub_torque", "N.m", "tau3"),
)

#: the channel names alone, in that order: the actuator's outputs tau_i = the plant's inputs
CHANNEL_NAMES = tuple(name for name, _, _ in CHANNELS)

#: names of the controller's commands u_i = the actuator's inputs
COMMANDS = tuple(f"{name}_command" for name in CHANNEL_NAMES)

#: the paper's run (Section 4): start and stop time [s] and communication step [s], every
#: FMU's DefaultExperiment
PAPER_EXPERIMENT = {"start_time": 0.0, "stop_time": 10.0, "step_size": 1e-3}

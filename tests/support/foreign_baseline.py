"""The foreign baseline controller's interface (``tests/support/data/ForeignBaseline.c``, the
baseline control of eqs 67-69 as a small C FMU of another tool's names): its variables and the
map from the baseline system's names to its own, shared by the FMI 2.0 and FMI 3.0 tests."""

from __future__ import annotations

#: (name, causality, unit, start) in value-reference order: the enum of tests/support/data/baseline_law.h
VARIABLES = [
    ("Kp", "parameter", "N.s/m", 20.0), ("Kp1", "parameter", "N.m.s", 40.0),
    ("Kp2", "parameter", "N.m.s", 100.0), ("Kp3", "parameter", "N.m", 200.0),
    ("Kp4", "parameter", "N.m.s", 2.0), ("varrho1", "parameter", "N", 0.25),
    ("varrho2", "parameter", "N.m", 0.25), ("varrho3", "parameter", "N.m", 0.5),
    ("theta_ref", "parameter", "rad", 1.0), ("K_design", "parameter", "N", 2.0),
    ("M_design", "parameter", "kg", 2.0), ("EI_design", "parameter", "N.m2", 10.0),
    ("J_design", "parameter", "kg.m2", 0.1), ("Ih_design", "parameter", "kg.m2", 1.0),
    ("y_meas", "input", "rad", 0.0), ("theta_dot", "input", "rad/s", 0.0),
    ("gamma_slope_tip", "input", "1", 0.0), ("gamma_slope_tip_dot", "input", "1/s", 0.0),
    ("alpha_tip", "input", "rad", 0.0), ("alpha_tip_dot", "input", "rad/s", 0.0),
    ("alpha_slope_tip", "input", "rad/m", 0.0),
    ("alpha_slope_tip_dot", "input", "rad/(m.s)", 0.0), ("x_tip_dot", "input", "m/s", 0.0),
    ("tip_force_command", "output", "N", None), ("tip_moment_command", "output", "N.m", None),
    ("hub_torque_command", "output", "N.m", None),
]
#: the baseline system's names -> the foreign block's
PARAMETER_MAP = {"controller.k": "Kp", "controller.k1": "Kp1", "controller.k2": "Kp2",
                 "controller.k3": "Kp3", "controller.k4": "Kp4", "controller.theta_d": "theta_ref",
                 **{f"controller.varrho[{i}]": f"varrho{i}" for i in (1, 2, 3)}}
FULL_MAP = {"controller.theta": "y_meas", **PARAMETER_MAP}

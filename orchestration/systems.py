"""The built-in systems: the paper's closed loop, the baseline loop and the free arm.

Each is a :class:`~orchestration.ssp.SystemDescription` over the FMUs in a folder (by model
identifier), with the paper's Section 4 values written out as parameter bindings so that the
``.ssd`` states the whole scenario (the paper's Section 4), and connections name to name (fmus/interface.py).
"""

from __future__ import annotations

from pathlib import Path

from .defaults import STOP_TIME, THETA_D
from .ssp import Component, Connection, SystemDescription
from .suggest import listing, suggestion

#: the plant's boundary measurements the controllers read (fmus/interface.py)
MEASUREMENTS = ("theta", "theta_dot", "gamma_tip", "gamma_tip_dot", "gamma_slope_tip",
                "gamma_slope_tip_dot", "alpha_tip", "alpha_tip_dot", "alpha_slope_tip",
                "alpha_slope_tip_dot", "x_tip_dot")
CHANNELS = ("tip_force", "tip_moment", "hub_torque")
COMMANDS = tuple(f"{c}_command" for c in CHANNELS)
DISTURBANCE_INPUTS = tuple(f"{c}_disturbance" for c in CHANNELS)

PAPER_PLANT = {
    "EI": 10.0, "arm_length": 1.0, "I_rho": 1.0, "J": 0.1, "M": 2.0, "rho": 1.0, "K": 2.0,
    "I_h": 1.0, "theta_initial": THETA_D + 0.1, "theta_dot_initial": 0.0,
    "gamma_tip_initial": 0.5, "alpha_tip_initial": 0.5, "paper_disturbances": True,
    # no external disturbance beyond the paper's built-in d1-d3
    **{name: 0.0 for name in DISTURBANCE_INPUTS},
}

PAPER_ACTUATOR = {}
for _channel, _right, _left, _eff in zip(CHANNELS, (0.5, 0.1, 0.3), (-0.3, -0.1, -0.3),
                                         (0.2, 0.5, 0.3)):
    PAPER_ACTUATOR.update({
        f"{_channel}_slope": 1.5, f"{_channel}_right_crossing": _right,
        f"{_channel}_left_crossing": _left, f"{_channel}_failure_time": 1.0,
        f"{_channel}_effectiveness": _eff,
    })

_GAINS = {"k": 30.0, "k1": 55.0, "k2": 150.0, "k3": 300.0, "k4": 1.0, "theta_d": THETA_D}
PAPER_ADAPTIVE = {**_GAINS, **{f"phi[{i}]": 0.001 for i in (1, 2, 3)},
                  **{f"varphi[{i}]": 0.001 for i in (1, 2, 3)}, "omega": 1.5}
PAPER_BASELINE = {**_GAINS, "varrho[1]": 0.5, "varrho[2]": 0.5, "varrho[3]": 1.0}

#: model identifier of each block's FMU in a build folder
FMU_FILES = {"plant": "TimoshenkoArm.fmu", "actuator": "FaultyActuator.fmu",
             "AdaptiveFTC": "AdaptiveFTC.fmu", "BaselineController": "BaselineController.fmu"}


def _loop_connections() -> list[Connection]:
    return ([Connection("plant", m, "controller", m) for m in MEASUREMENTS]
            + [Connection("controller", c, "actuator", c) for c in COMMANDS]
            + [Connection("actuator", c, "plant", c) for c in CHANNELS])


def closed_loop(fmu_dir: Path | str, controller: str = "AdaptiveFTC",
                name: str = "paper", stop_time: float = STOP_TIME) -> SystemDescription:
    """plant -> controller -> actuator -> plant with the paper's values.

    controller  "AdaptiveFTC" (the paper's proposed law) or "BaselineController" (eqs 67-69)
    """
    fmu_dir = Path(fmu_dir).resolve()
    controller_parameters = PAPER_ADAPTIVE if controller == "AdaptiveFTC" else PAPER_BASELINE
    what = ("the proposed boundary adaptive fault-tolerant control" if controller == "AdaptiveFTC"
            else "the baseline control of eqs 67-69")
    return SystemDescription(
        name=name,
        description=(f"Flexible Timoshenko arm under {what}, through actuators with backlash "
                     "that lose 80/50/70 % of their effectiveness at 1 s (Zhao et al., "
                     "Automatica 2021, Section 4)"),
        components=[
            Component("plant", str(fmu_dir / FMU_FILES["plant"]), dict(PAPER_PLANT)),
            Component("controller", str(fmu_dir / FMU_FILES[controller]), dict(controller_parameters)),
            Component("actuator", str(fmu_dir / FMU_FILES["actuator"]), dict(PAPER_ACTUATOR)),
        ],
        connections=_loop_connections(),
        stop_time=stop_time, base_dir=fmu_dir)


def free_arm(fmu_dir: Path | str, stop_time: float = STOP_TIME) -> SystemDescription:
    """The arm without control (tau = 0), with the paper's disturbances: Fig. 4."""
    fmu_dir = Path(fmu_dir).resolve()
    parameters = dict(PAPER_PLANT)
    parameters.update({name: 0.0 for name in CHANNELS})
    return SystemDescription(
        name="free",
        description="Free vibration of the flexible Timoshenko arm: no control, the paper's "
                    "disturbances (Zhao et al., Automatica 2021, Fig. 4)",
        components=[Component("plant", str(fmu_dir / FMU_FILES["plant"]), parameters)],
        connections=[], stop_time=stop_time, base_dir=fmu_dir)


def builtin_system(name: str, fmu_dir: Path | str, stop_time: float = STOP_TIME) -> SystemDescription:
    """A built-in system by name: ``paper``, ``baseline`` or ``free``."""
    if name == "paper":
        return closed_loop(fmu_dir, "AdaptiveFTC", "paper", stop_time)
    if name == "baseline":
        return closed_loop(fmu_dir, "BaselineController", "baseline", stop_time)
    if name == "free":
        return free_arm(fmu_dir, stop_time)
    raise ValueError(f"system = {name!r} is not a built-in system; built-in: {', '.join(BUILTIN)}")


BUILTIN = ("paper", "baseline", "free")


def unknown_system(reference) -> str:
    """The message for a system argument that is neither a built-in system nor a file."""
    return (f"system {str(reference)!r} is neither a built-in system nor an existing file; "
            f"{suggestion(reference, BUILTIN)}built-in systems: {listing(BUILTIN, sort=False)}")

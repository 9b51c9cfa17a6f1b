"""The oracle: the three physics cores coupled directly in one in-process loop, without FMI.

It follows the same sampled-data protocol as the co-simulation master in Gauss-Seidel order
(at t_k: measurements -> control law -> actuator, then every block advances to t_k + H with its
inputs held), so with the same step it must reproduce the co-simulation to round-off: any
difference is a defect of the FMI layer. Run with a much smaller ``step`` it approximates the
continuously coupled closed loop that the co-simulation converges to as its step shrinks.
"""

from __future__ import annotations

import numpy as np

from .actuator.backlash import PAPER_CHANNELS, FaultyActuatorModel
from .controller.laws import (THETA_D_DEFAULT, AdaptiveFTCLaw, BaselineLaw, ControllerGains,
                              DesignModel)
from .interface import PAPER_EXPERIMENT
from .plant.arm import (DEFAULT_CELLS, DEFAULT_MIN_SUBSTEPS, ArmModel, ArmParameters,
                        paper_disturbances)

#: recorded columns, named as the co-simulation's (component.variable)
COLUMNS = ("plant.theta", "plant.gamma_tip", "plant.alpha_tip",
           "controller.tip_force_command", "controller.tip_moment_command",
           "controller.hub_torque_command", "actuator.tip_force", "actuator.tip_moment",
           "actuator.hub_torque", "actuator.tip_force_ideal", "actuator.tip_moment_ideal",
           "actuator.hub_torque_ideal")


def run_closed_loop(stop_time: float = PAPER_EXPERIMENT["stop_time"],
                    step: float = PAPER_EXPERIMENT["step_size"], controller: str = "adaptive",
                    n_cells: int = DEFAULT_CELLS, arm: ArmParameters | None = None,
                    channels=PAPER_CHANNELS, gains: ControllerGains | None = None,
                    design: DesignModel | None = None, theta_d: float = THETA_D_DEFAULT,
                    disturbances: bool = True, record_every: int = 1,
                    min_substeps: int = DEFAULT_MIN_SUBSTEPS) -> np.ndarray:
    """Simulate the closed loop (defaults: the paper's scenario) and return a structured array
    with ``time`` and :data:`COLUMNS`, sampled every ``record_every`` steps and at the end.

    controller  "adaptive" (eqs 28-35), "baseline" (eqs 67-69) or "none" (free arm, tau = 0)
    step        coupling step H [s]; the arm sub-steps inside it as the FMU does, at least
                ``min_substeps`` times (the FMU's parameter of that name)
    """
    n_steps = round(stop_time / step)
    if abs(n_steps * step - stop_time) > 1e-9 * max(1.0, stop_time):
        raise ValueError(f"stop_time = {stop_time!r} s must be an integer multiple of step = {step!r} s")
    plant = ArmModel(arm or ArmParameters(), n_cells, min_substeps)
    plant.set_paper_initial_state()
    actuator = FaultyActuatorModel(channels)
    if controller == "adaptive":
        law = AdaptiveFTCLaw(gains, design, theta_d)
    elif controller == "baseline":
        law = BaselineLaw(gains, design, theta_d)
    elif controller == "none":
        law = None
    else:
        raise ValueError(f"controller = {controller!r}; allowed: adaptive, baseline, none")

    buffer = np.zeros(11)
    rows = []
    zero = [0.0, 0.0, 0.0]
    for k in range(n_steps + 1):
        t = k * step
        plant.measurement_vector(buffer)
        m = buffer.tolist()
        if law is not None:
            u, _ = law.evaluate(t, m)
            tau, v, _ = actuator.evaluate(t, u)
        else:
            u, tau, v = zero, zero, zero
        if k % record_every == 0 or k == n_steps:
            rows.append((t, m[0], m[2], m[6], *u, *tau, *v))
        if k == n_steps:
            break
        if law is not None:
            law.do_step(t, (k + 1) * step - t, m)
            actuator.commit(t, u)
        # the plant FMU adds its external disturbance inputs (0 here) before the paper's d(t)
        f1, f2, f3 = tau[0] + 0.0, tau[1] + 0.0, tau[2] + 0.0
        if disturbances:
            def forces(time, f1=f1, f2=f2, f3=f3):
                d1, d2, d3 = paper_disturbances(time)
                return (f1 + d1, f2 + d2, f3 + d3)
        else:
            def forces(time, held=(f1, f2, f3)):
                return held
        plant.advance(t, (k + 1) * step - t, forces)  # exact t_{k+1} - t_k, as the master
    return np.array(rows, dtype=[("time", float)] + [(c, float) for c in COLUMNS])

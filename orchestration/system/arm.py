"""What makes a system the arm's: the one test behind every arm-only behaviour.

The profiles and their interval, the arm's envelope bounds (``gamma_tip <= arm_length``, the
hub error), the arm's metrics and figures apply to a system that has the arm's signals: a
component with the outputs :data:`ARM_SIGNALS` (the plant's hub angle ``theta`` and tip
deflection ``gamma_tip``, fmus/interface.py). Any other system gets the generic envelope, the
generic metrics and the generic figure (docs/other-fmus.md "Running other FMUs").
"""

from __future__ import annotations

#: the outputs of one component that make a system the arm's (the hub angle theta [rad], the
#: tip deflection gamma(s) [m])
ARM_SIGNALS = ("theta", "gamma_tip")


def has_arm(names) -> bool:
    """Whether ``names`` ("component.variable" of a system's outputs or of recorded columns)
    hold every one of :data:`ARM_SIGNALS` on one component."""
    found: dict[str, set] = {}
    for name in names:
        component, _, variable = str(name).partition(".")
        if variable in ARM_SIGNALS:
            found.setdefault(component, set()).add(variable)
    return any(len(variables) == len(ARM_SIGNALS) for variables in found.values())


def output_names(descriptions: dict) -> list[str]:
    """"component.variable" of every output of ``descriptions`` (component -> fmpy model
    description)."""
    return [f"{component}.{v.name}" for component, md in descriptions.items()
            for v in md.modelVariables if v.causality == "output"]


def system_has_arm(descriptions: dict) -> bool:
    """:func:`has_arm` of the outputs of a system's blocks."""
    return has_arm(output_names(descriptions))

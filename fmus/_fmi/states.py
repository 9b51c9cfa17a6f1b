"""The FMI 2.0 co-simulation state machine of the project's pythonfmu FMUs.

The states and, for each FMI call that pythonfmu 0.7 passes on to Python, the states it is
allowed in (FMI 2.0 standard, section 4.2.4, the table of allowed calls for co-simulation).
pythonfmu handles the other calls itself: fmi2Reset makes a new Python instance (which starts
``instantiated``), fmi2Get/Set/Free/SerializeFMUstate are allowed in every state of an instance,
and fmi2SetDebugLogging, fmi2CancelStep and the status calls never reach Python.

A failure is logged at error level, which fmus/status_layer.c turns into fmi2Error of the
call that logged it; a failed fmi2ExitInitializationMode puts the instance in ``error``, and
so does the fmi2Discard of the next fmi2DoStep after any other failure (the standard's
stepFailed for a slave that cannot continue): values can still be read and the instance
terminated, reset or set to an earlier FMU state, nothing else.
"""

from __future__ import annotations

INSTANTIATED, INITIALIZATION_MODE, STEP_MODE, TERMINATED, ERROR = range(5)

#: the name of each state, by its number
STATE_NAMES = ("instantiated", "initialization mode", "step mode", "terminated", "error")

_GETTERS = frozenset({INITIALIZATION_MODE, STEP_MODE, TERMINATED, ERROR})
_SETTERS = frozenset({INSTANTIATED, INITIALIZATION_MODE, STEP_MODE})

#: FMI call -> the states it is allowed in
ALLOWED: dict[str, frozenset[int]] = {
    "fmi2SetupExperiment": frozenset({INSTANTIATED}),
    "fmi2EnterInitializationMode": frozenset({INSTANTIATED}),
    "fmi2ExitInitializationMode": frozenset({INITIALIZATION_MODE}),
    "fmi2DoStep": frozenset({STEP_MODE}),
    "fmi2Terminate": frozenset({STEP_MODE, ERROR}),
    **{f"fmi2Get{kind}": _GETTERS for kind in ("Real", "Integer", "Boolean", "String")},
    **{f"fmi2Set{kind}": _SETTERS for kind in ("Real", "Integer", "Boolean", "String")},
}


def refusal(call: str, state: int) -> str:
    """The message for ``call`` refused in ``state``: names both and where it is allowed."""
    allowed = ", ".join(STATE_NAMES[s] for s in sorted(ALLOWED[call]))
    return (f"{call} is not allowed in state {STATE_NAMES[state]} (FMI 2.0 co-simulation "
            f"state machine; allowed in: {allowed}); the call had no effect")

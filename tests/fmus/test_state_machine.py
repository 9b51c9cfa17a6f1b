"""The FMUs follow the FMI 2.0 co-simulation state machine.

Every call that depends on the state is made in every state the FMUs can be in, through fmpy's
``FMU2Slave``, and checked against the table of allowed calls of the FMI 2.0 standard
(section 4.2.4, co-simulation), written out below from the standard. An allowed call succeeds
without an error message; a call the table does not allow is refused with a message at error
level naming the call and the state, and has no effect: the serialized FMU state (time, inputs,
parameters, the model's state, the failure record and, for the C FMU, the phase) and every
readable value are what they were before, and the same call is refused again (the state did
not move). Refused means ``fmi2Error``, but for a pythonfmu FMU's doStep: ``fmi2Discard`` (the
only failure status pythonfmu's wrapper gives a Python call; fmus/status_layer.c turns the
error message of any other call into its ``fmi2Error``).
"""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from fmi_harness import STATUS_DISCARD, STATUS_ERROR, FMICallException, FMUInstance
from fmus.blocks import BLOCKS
from native_fmus import NATIVE

STEP = 1e-3
STATUS_OK = 0

# ------------------------------------------------------------------ the standard's table
#: the co-simulation states of FMI 2.0 that these FMUs reach (no stepInProgress or
#: stepCanceled: doStep is synchronous)
STATES = ("instantiated", "initializationMode", "stepComplete", "stepFailed", "terminated",
          "error")
_ANY = frozenset(STATES)
#: FMI 2.0, section 4.2.4, "table of allowed calls" for co-simulation: call -> states
STANDARD = {
    "fmi2SetupExperiment": {"instantiated"},
    "fmi2EnterInitializationMode": {"instantiated"},
    "fmi2ExitInitializationMode": {"initializationMode"},
    "fmi2DoStep": {"stepComplete"},
    "fmi2Terminate": {"stepComplete", "stepFailed"},
    "fmi2Reset": _ANY,
    "fmi2GetReal": {"initializationMode", "stepComplete", "stepFailed", "terminated", "error"},
    "fmi2SetReal": {"instantiated", "initializationMode", "stepComplete"},
    "fmi2GetFMUstate+fmi2SetFMUstate": _ANY,
}
#: the name an FMU gives the state in its messages (both report a failure as "error")
SAID = {"instantiated": "instantiated", "initializationMode": "initialization mode",
        "stepComplete": "step mode", "stepFailed": "error", "terminated": "terminated",
        "error": "error"}

PYTHON_FMUS = tuple(BLOCKS)


# ------------------------------------------------------------------ driving an instance
def _status(call) -> tuple[int, object]:
    try:
        return STATUS_OK, call()
    except FMICallException as error:
        return error.status, None


class _Case:
    """One instance of an FMU, brought into a state of the table."""

    def __init__(self, path: Path, native: bool):
        self.instance = FMUInstance(path)
        self.native = native
        variables = self.instance.md.modelVariables
        self.reals = [v.valueReference for v in variables if v.type == "Real"]
        self.input = next(v for v in variables if v.causality == "input")
        self.time = 0.0

    def reach(self, state: str) -> None:
        fmu = self.instance.fmu
        if state == "instantiated":
            return
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        if state == "initializationMode":
            return
        fmu.exitInitializationMode()
        fmu.doStep(0.0, STEP)       # a state the instance has moved into
        self.time = STEP
        if state == "terminated":
            fmu.terminate()
        elif state in ("stepFailed", "error"):
            # a non-finite input: fmi2Error at once; the C FMU is then in error, a pythonfmu
            # FMU's next doStep returns fmi2Discard (stepFailed)
            status, _ = _status(lambda: fmu.setReal([self.input.valueReference], [math.nan]))
            assert status == STATUS_ERROR
            if not self.native:
                status, _ = _status(lambda: fmu.doStep(self.time, STEP))
                assert status == STATUS_DISCARD
        assert self.instance.errors() == [] or state in ("stepFailed", "error"), \
            self.instance.messages

    def call(self, name: str):
        fmu = self.instance.fmu
        calls = {
            "fmi2SetupExperiment": lambda: fmu.setupExperiment(startTime=0.0),
            "fmi2EnterInitializationMode": fmu.enterInitializationMode,
            "fmi2ExitInitializationMode": fmu.exitInitializationMode,
            "fmi2DoStep": lambda: fmu.doStep(self.time, STEP),
            "fmi2Terminate": fmu.terminate,
            "fmi2Reset": fmu.reset,
            "fmi2GetReal": lambda: fmu.getReal(self.reals),
            "fmi2SetReal": lambda: fmu.setReal([self.input.valueReference], [0.375]),
            "fmi2GetFMUstate+fmi2SetFMUstate": lambda: fmu.setFMUstate(fmu.getFMUstate()),
        }
        return _status(calls[name])

    def snapshot(self, state: str):
        """The serialized FMU state, and every Real value where the standard lets them be read."""
        values = None
        if "fmi2GetReal" in _allowed_calls(state):  # first: a read may build the model lazily
            values = [repr(v) for v in self.instance.fmu.getReal(self.reals)]  # NaN == NaN
        state_handle = self.instance.get_state()
        data = bytes(self.instance.serialize(state_handle))
        self.instance.free_state(state_handle)
        return data, values

    def new_errors(self, since: int) -> list[str]:
        return [text for status, _, text in self.instance.messages[since:] if status >= STATUS_ERROR]


def _allowed_calls(state: str) -> set[str]:
    return {call for call, states in STANDARD.items() if state in states}


def _refused_status(native: bool, call: str) -> int:
    return STATUS_DISCARD if call == "fmi2DoStep" and not native else STATUS_ERROR


def check(path: Path, native: bool, state: str, call: str) -> None:
    case = _Case(path, native)
    try:
        case.reach(state)
        before = case.snapshot(state)
        since = len(case.instance.messages)
        status, result = case.call(call)
        errors = case.new_errors(since)
        if state in STANDARD[call]:
            assert (status, errors) == (STATUS_OK, []), f"{call} in {state}: allowed"
            return
        assert status == _refused_status(native, call), f"{call} in {state}: refused"
        assert any(call in text and f"state {SAID[state]}" in text for text in errors), errors
        assert case.snapshot(state) == before, f"{call} in {state} had an effect"
        since = len(case.instance.messages)
        status, _ = case.call(call)
        assert status == _refused_status(native, call) and case.new_errors(since), \
            f"{call} in {state} is allowed after it was refused once: the state moved"
    finally:
        case.instance.free()


CASES = [(state, call) for state in STATES for call in STANDARD]


# a pythonfmu FMU reports a failure by fmi2Discard (stepFailed), the C FMU by fmi2Error (error)
@pytest.mark.parametrize("state, call", [c for c in CASES if c[0] != "error"])
@pytest.mark.parametrize("identifier", PYTHON_FMUS)
def test_pythonfmu_fmus_follow_the_table(fmu_dir, identifier, state, call):
    check(fmu_dir / f"{identifier}.fmu", False, state, call)


@pytest.mark.parametrize("state, call", [c for c in CASES if c[0] != "stepFailed"])
@pytest.mark.parametrize("identifier", NATIVE)
def test_native_fmus_follow_the_table(native_dir, identifier, state, call):
    """Every native FMU of fmus/native.py's registry (the common layer's state machine)."""
    check(native_dir / f"{identifier}.fmu", True, state, call)


def test_refused_step_does_not_advance_and_initialization_still_works(fmu_dir):
    """doStep right after instantiation and inside initialization mode is refused; the
    instance then initializes and steps exactly like one that was never asked (the actuator's
    committed backlash memory and failure ramp are compared through its outputs)."""
    path = fmu_dir / "FaultyActuator.fmu"
    outputs = ["tip_force", "tip_force_ideal", "effectiveness[1]"]

    def run(misuse: bool):
        with FMUInstance(path) as instance:
            if misuse:
                with pytest.raises(FMICallException):
                    instance.do_step(0.0, 0.5)
            instance.setup(0.0)
            instance.enter_initialization()
            if misuse:
                with pytest.raises(FMICallException):
                    instance.do_step(0.0, 0.5)
            instance.exit_initialization()
            trace = []
            for k, command in enumerate((2.0, 0.5, -1.0)):
                instance.set({"tip_force_command": command})
                instance.do_step(0.5 * k, 0.5)
                trace.append(instance.get(outputs))
            return trace, instance.errors()

    clean, clean_errors = run(False)
    misused, misuse_errors = run(True)
    assert misused == clean
    assert clean_errors == []
    assert len(misuse_errors) == 2, misuse_errors
    assert "fmi2DoStep" in misuse_errors[0] and "state instantiated" in misuse_errors[0]
    assert "fmi2DoStep" in misuse_errors[1] and "state initialization mode" in misuse_errors[1]


def test_rollback_out_of_the_error_state(fmu_dir):
    """After a failed step (stepFailed: only reading, terminating, resetting or setting a state
    allowed) fmi2SetFMUstate to a state before the failure returns to step mode."""
    with FMUInstance(fmu_dir / "FaultyActuator.fmu") as instance:
        instance.initialize(0.0)
        saved = instance.get_state()
        with pytest.raises(FMICallException) as refused:
            instance.set({"tip_force_command": math.nan})
        assert refused.value.status == STATUS_ERROR
        with pytest.raises(FMICallException) as failed:
            instance.do_step(0.0, STEP)
        assert failed.value.status == STATUS_DISCARD
        with pytest.raises(FMICallException):
            instance.set({"tip_force_command": 1.0})      # refused: stepFailed
        assert any("fmi2SetReal is not allowed in state error" in e for e in instance.errors())
        instance.set_state(saved)
        instance.free_state(saved)
        instance.set({"tip_force_command": 1.0})
        instance.do_step(0.0, STEP)                        # step mode again
        assert instance.get(["tip_force_command"]) == [1.0]
        instance.messages.clear()                          # the harness terminates: no errors

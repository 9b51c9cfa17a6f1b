"""What the tests of serialized FMU states share: a state serialized from a fresh instance,
the Real inputs of an FMU, and the script of a host process that sets hostile state bytes
(the tests of the state format and the fuzz test of state bytes both run it)."""

from __future__ import annotations

from pathlib import Path

from fmi_harness import FMUInstance, model_description


def real_inputs(fmu: Path) -> list[str]:
    """The names of the Real inputs of the FMU file ``fmu``."""
    return [v.name for v in model_description(fmu).modelVariables
            if v.causality == "input" and v.type == "Real"]


def serialized_state(fmu: Path) -> bytes:
    """The serialized FMU state of a fresh, initialized instance of ``fmu``."""
    with FMUInstance(fmu) as instance:
        instance.initialize(0.0)
        state = instance.get_state()
        data = instance.serialize(state)
        instance.free_state(state)
    return data


# The hostile cases, each on a fresh instance in one subprocess per FMU. For each case the
# subprocess reports what the FMU did; a crash of the host shows as the subprocess's status.
HOSTILE_SCRIPT = r'''
import json, os, sys
sys.path[:0] = [sys.argv[1], sys.argv[2]]
from fmi_harness import FMICallException, FMUInstance
fmu, cases = sys.argv[3], json.loads(open(sys.argv[4]).read())
inputs = json.loads(sys.argv[5])
report = {}
for case, hex_data in cases.items():
    with FMUInstance(fmu) as instance:
        instance.initialize(0.0)
        instance.set({name: 0.05 for name in inputs})
        instance.do_step(0.0, 1e-3)
        outputs = [v.name for v in instance.md.modelVariables if v.causality == "output"]
        before = instance.get(outputs)
        result = {"deserialize": "ok", "set": "not called"}
        try:
            state = instance.deserialize(bytes.fromhex(hex_data))
            try:
                instance.set_state(state)
                result["set"] = "ok"
            except FMICallException as error:
                result["set"] = error.status
            instance.free_state(state)
        except FMICallException as error:
            result["deserialize"] = error.status
        result["unchanged"] = instance.get(outputs) == before
        try:
            instance.do_step(1e-3, 1e-3)
            result["next_step"] = "ok"
        except FMICallException as error:
            result["next_step"] = error.status
        result["errors"] = instance.errors()
    report[case] = result
print(json.dumps(report))
sys.stdout.flush()
os._exit(0)
'''

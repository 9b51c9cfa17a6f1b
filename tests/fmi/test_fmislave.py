"""orchestration.fmi.slave: fmpy's FMU2Slave with its function table inspected once per process
gives every instance fmpy's own table (names, argument names and types, result types)."""

from __future__ import annotations

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

from orchestration.fmi.slave import FMU2FastSlave


def _table(slave) -> dict:
    return {name: (tuple(f.argnames), tuple(f.argtypes), f.restype)
            for name, f in slave._functions.items()}


def test_every_instance_gets_fmpys_own_function_table(fmu_dir, tmp_path):
    fmu = fmu_dir / "FaultyActuator.fmu"
    md = read_model_description(str(fmu), validate=False)
    unzipped = extract(str(fmu), str(tmp_path / "x"))
    make = dict(guid=md.guid, unzipDirectory=unzipped,
                modelIdentifier=md.coSimulation.modelIdentifier)
    reference = _table(FMU2Slave(**make))
    assert len(reference) > 30 and "fmi2DoStep" in reference
    first, second = FMU2FastSlave(**make), FMU2FastSlave(**make)
    assert _table(first) == reference == _table(second)
    # each instance's functions are its own library's, bound as fmpy binds them
    assert second._functions["fmi2DoStep"] is getattr(second.dll, "fmi2DoStep")

"""SSP files (orchestration/system/ssp.py): a system written as .ssp and .ssd runs the same, broken
files are reported."""

from __future__ import annotations

import zipfile

import numpy as np
import pytest

from orchestration import SystemDescriptionError, simulate
from orchestration.system.builtin import builtin_system
from orchestration.system.ssp import read_system, write_ssd, write_ssp


def test_ssp_round_trip_runs_the_same(fmu_dir, tmp_path):
    system = builtin_system("baseline", fmu_dir, stop_time=0.5)
    direct = simulate(system, stop_time=0.5).signals
    for path in (write_ssp(system, tmp_path / "baseline.ssp"), write_ssd(system, tmp_path / "baseline.ssd")):
        # the .ssd names the FMUs in their folder, outside its own
        again = simulate(read_system(path, allow_external_fmus=True), stop_time=0.5).signals
        np.testing.assert_array_equal(again["plant.theta"], direct["plant.theta"])
    with zipfile.ZipFile(tmp_path / "baseline.ssp") as archive:
        assert {"SystemStructure.ssd", "resources/TimoshenkoArm.fmu"} <= set(archive.namelist())


def test_bad_ssp_files_are_reported(tmp_path):
    broken = tmp_path / "broken.ssd"
    broken.write_text("<ssd:SystemStructureDescription")
    with pytest.raises(SystemDescriptionError, match="not well-formed"):
        read_system(broken)
    invalid = tmp_path / "invalid.ssd"
    invalid.write_text('<?xml version="1.0"?><ssd:SystemStructureDescription '
                       'xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription" '
                       'version="1.0" name="x"/>')
    with pytest.raises(SystemDescriptionError, match="SSP 1.0 schema"):
        read_system(invalid)
    with pytest.raises(SystemDescriptionError, match="does not exist"):
        read_system(tmp_path / "absent.ssp")

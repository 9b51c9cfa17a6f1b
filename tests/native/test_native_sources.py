"""Every native FMU is a source FMU: ``sources/`` ships every .c/.h it is compiled
from, the generated header with the GUID baked in, listed in ``<SourceFiles>``; compiled from
those sources alone (plain gcc, and fmpy's own build path) it gives the same results as the
shipped binary, and ``fmpy validate`` reports nothing. Parametrized over fmus/native.py's
registry, so every registered block is covered."""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.validation import validate_fmu

from fmus.native import NATIVE_BLOCKS, c_name, fmi_headers
from native_fmus import NATIVE, repack, standalone_run, unpack

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="the native FMUs need gcc")


@pytest.mark.parametrize("identifier", NATIVE)
def test_fmpy_validate_reports_nothing(native_dir, identifier):
    fmu = native_dir / f"{identifier}.fmu"
    assert validate_fmu(str(fmu)) == []
    done = subprocess.run([sys.executable, "-m", "fmpy", "validate", str(fmu)],
                          capture_output=True, text=True)
    assert done.returncode == 0 and "No problems found" in done.stdout, done.stdout + done.stderr


@pytest.mark.parametrize("identifier", NATIVE)
def test_sources_are_complete_and_listed(native_dir, identifier):
    fmu = native_dir / f"{identifier}.fmu"
    md = read_model_description(str(fmu))
    with zipfile.ZipFile(fmu) as archive:
        shipped = {name[len("sources/"):] for name in archive.namelist() if name.startswith("sources/")}
        header = archive.read(f"sources/{identifier}_description.h").decode()
    block = NATIVE_BLOCKS[identifier]
    assert shipped == {p.name for p in block.source_paths()} | {f"{identifier}_description.h"}
    listed = md.buildConfigurations[0].sourceFileSets[0].sourceFiles
    assert sorted(listed) == sorted(name for name in shipped if name.endswith(".c"))
    # the GUID and every value reference, by name, as the model description has them
    assert f'#define FMU_GUID "{md.guid}"' in header
    declared = dict(re.findall(r"^    VR_(\w+) = (\d+),$", header, re.M))
    assert declared == {c_name(v.name): str(v.valueReference) for v in md.modelVariables}


def _compiled_with_gcc(fmu: Path, folder: Path) -> Path:
    """The FMU with its binary replaced by one compiled from its sources/ alone (no -D)."""
    unpacked = unpack(fmu, folder / "unpacked")
    identifier = read_model_description(str(fmu)).coSimulation.modelIdentifier
    library = unpacked / "binaries" / "linux64" / f"{identifier}.so"
    library.unlink()
    sources = sorted((unpacked / "sources").glob("*.c"))
    subprocess.run(["gcc", "-std=c99", "-O2", "-ffp-contract=off", "-shared", "-fPIC",
                    "-Wall", "-Wextra", "-Werror", f"-I{fmi_headers()}", "-o", str(library),
                    *map(str, sources), "-lm"], check=True, capture_output=True, text=True)
    return repack(unpacked, folder / f"{identifier}.fmu")


def _assert_same_results(rebuilt: Path, shipped: Path) -> None:
    again, reference = standalone_run(rebuilt), standalone_run(shipped)
    assert again.dtype.names == reference.dtype.names and len(reference) > 100
    varying = [name for name in reference.dtype.names[1:] if np.ptp(reference[name]) > 0.0]
    assert varying, "no output varies: the comparison could not fail"
    for name in reference.dtype.names:
        np.testing.assert_array_equal(again[name], reference[name], err_msg=name)


@pytest.mark.parametrize("identifier", NATIVE)
def test_sources_compiled_with_plain_gcc_give_the_same_results(native_dir, identifier, tmp_path):
    shipped = native_dir / f"{identifier}.fmu"
    _assert_same_results(_compiled_with_gcc(shipped, tmp_path), shipped)


@pytest.mark.slow
@pytest.mark.parametrize("identifier", NATIVE)
def test_sources_compiled_by_fmpy_give_the_same_results(native_dir, identifier, tmp_path):
    """fmpy's own build path (cmake over the <SourceFiles>, as `fmpy compile` does), with
    -ffp-contract=off as the README says for platforms with fused multiply-add."""
    from fmpy.build import build_platform_binary

    if shutil.which("cmake") is None:
        pytest.skip("fmpy's build needs cmake")
    shipped = native_dir / f"{identifier}.fmu"
    unpacked = unpack(shipped, tmp_path / "unpacked")
    library = unpacked / "binaries" / "linux64" / f"{identifier}.so"
    library.unlink()
    (tmp_path / "build").mkdir()
    build_platform_binary(unpacked, build_dir=tmp_path / "build",
                          cmake_options={"CMAKE_C_FLAGS:STRING": "-ffp-contract=off"})
    assert library.is_file()
    _assert_same_results(repack(unpacked, tmp_path / f"{identifier}.fmu"), shipped)

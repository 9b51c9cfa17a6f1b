"""Shared fixtures: the project's FMUs, built once per test session from the sources."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def fmu_dir(tmp_path_factory) -> Path:
    """A folder with every FMU of the project, built by `timoshenko-cosim build` in a
    subprocess (the build imports the bundles; the tests must load the FMUs fresh)."""
    out = tmp_path_factory.mktemp("fmus")
    done = subprocess.run([sys.executable, "-m", "orchestration.cli", "build", "--out", str(out)],
                          cwd=ROOT, capture_output=True, text=True)
    if done.returncode:
        pytest.fail(f"building the FMUs failed:\n{done.stdout}\n{done.stderr}", pytrace=False)
    return out


@pytest.fixture(scope="session")
def native_dir(fmu_dir, tmp_path_factory) -> Path:
    """A folder with every native FMU of fmus/native.py's registry, built from the Python twins
    in fmu_dir (`python -m fmus.native`); skipped without gcc. Linux binaries only (--no-win64:
    the cross build would add ~4 s to every session; tests/native/test_native_win64.py builds
    its own)."""
    import shutil

    from fmus.native import NATIVE_BLOCKS

    if shutil.which("gcc") is None:
        pytest.skip("the native FMUs need gcc")
    out = tmp_path_factory.mktemp("native_fmus")
    twins = [arg for block in NATIVE_BLOCKS.values()
             for arg in ("--python-fmu", str(fmu_dir / f"{block.python_identifier}.fmu"))]
    done = subprocess.run([sys.executable, "-m", "fmus.native", "--no-win64", "--out", str(out),
                           *twins],
                          cwd=ROOT, capture_output=True, text=True)
    if done.returncode:
        pytest.fail(f"building the native FMUs failed:\n{done.stdout}\n{done.stderr}", pytrace=False)
    return out


@pytest.fixture(scope="session")
def twin_fmu_dir(fmu_dir, native_dir, tmp_path_factory) -> Path:
    """The project's FMUs with their native twins beside them: the --fmu-dir of a run with
    ``blocks="native"`` (not native_dir itself: the run would build the missing Python FMUs
    into the session's folder)."""
    import shutil

    out = tmp_path_factory.mktemp("twin_fmus")
    for fmu in [*fmu_dir.glob("*.fmu"), *native_dir.glob("*.fmu")]:
        shutil.copy2(fmu, out / fmu.name)
    return out


@pytest.fixture
def ecospy():
    """The ecospy module, loaded as the project loads it (interop.import_ecospy: the tbb wheel's
    libtbb.so.12 first); skipped with the reason where it is not installed or cannot load
    (pytest.importorskip lets the loader's OSError out: a missing libtbb.so.12 failed the test)."""
    from orchestration.export import masters as interop

    try:
        return interop.import_ecospy()
    except ImportError as error:
        pytest.skip(str(error))


# pythonfmu 0.7's library writes into a freed block at exit, and glibc then aborts now and then
# (see fmi_harness.module_command; the project's FMUs prevent it, tests/fmus/test_fmpy_exits.py, but
# the tests also load pythonfmu FMUs without the status layer). The test session therefore ends
# without interpreter teardown, with pytest's own exit status.
_session_status: list[int] = []


def pytest_sessionfinish(session, exitstatus):
    _session_status.append(int(exitstatus))


@pytest.hookimpl(trylast=True)
def pytest_unconfigure(config):
    if _session_status:
        import os

        if "orchestration.system.ssp" in sys.modules:  # what read_system extracted: atexit won't run
            sys.modules["orchestration.system.ssp"].remove_extractions()
        if "orchestration.fmi.cache" in sys.modules:  # the FMU copies of this process: the same
            sys.modules["orchestration.fmi.cache"].remove_held()
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(_session_status[-1])

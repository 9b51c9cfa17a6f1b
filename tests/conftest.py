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
    subprocess.run([sys.executable, "-m", "orchestration.cli", "build", "--out", str(out)],
                   check=True, cwd=ROOT, capture_output=True)
    return out

"""The folder of the project's FMUs (orchestration/system/fmu_dir.py, ``--fmu-dir``): a file the project
did not write there is never replaced, only what is missing is built, the project's own stale
builds are rebuilt (a user's modified TimoshenkoArm.fmu was once replaced by a build of the
unmodified plant, and the run exited 0)."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from orchestration.api import ensure_fmus
from orchestration.system import fmu_dir as fmudir
from orchestration.system.builtin import model_identifiers

ROOT = Path(__file__).resolve().parents[2]
USERS_FMU = b"PK\x05\x06" + bytes(18)  # an empty zip: the user's own file, whatever it holds


def _age(path: Path) -> None:
    """Make ``path`` older than every source in fmus/ (the time rule's 'stale')."""
    os.utime(path, (1_000_000, 1_000_000))


def _copy_builds(source: Path, folder: Path, names) -> None:
    """``names`` of the session's build, with the manifest's entries of them (as `build` wrote)."""
    folder.mkdir(exist_ok=True)
    for name in names:
        shutil.copy2(source / f"{name}.fmu", folder / f"{name}.fmu")
    fmudir.record_builds(folder, [folder / f"{name}.fmu" for name in names])


@pytest.mark.slow
def test_a_users_fmu_is_never_replaced_and_only_the_missing_are_built(tmp_path, capfd,
                                                                      monkeypatch):
    monkeypatch.setattr(fmudir, "_NOTED", set())
    folder = tmp_path / "mine"
    folder.mkdir()
    users = folder / "TimoshenkoArm.fmu"
    users.write_bytes(USERS_FMU)
    _age(users)  # older than the sources: today's rule rebuilt every FMU over it
    assert ensure_fmus(folder) == folder
    assert users.read_bytes() == USERS_FMU
    others = [i for i in model_identifiers() if i != "TimoshenkoArm"]
    assert others and all((folder / f"{i}.fmu").is_file() for i in others)
    built = fmudir.own_builds(folder)
    assert sorted(built) == sorted(f"{i}.fmu" for i in others)  # the user's is not the project's
    err = capfd.readouterr().err
    assert f"note: using {users} as it is" in err and err.count("note:") == 1
    assert "TimoshenkoArm" not in err.split("building into", 1)[1].split("\n", 1)[0]
    # again: nothing to build, the note not repeated (once per process)
    times = {i: (folder / f"{i}.fmu").stat().st_mtime_ns for i in others}
    ensure_fmus(folder)
    assert capfd.readouterr().err == ""
    assert {i: (folder / f"{i}.fmu").stat().st_mtime_ns for i in others} == times
    assert users.read_bytes() == USERS_FMU


@pytest.mark.slow
def test_the_projects_own_stale_build_is_rebuilt_a_changed_one_is_not(fmu_dir, tmp_path, capfd,
                                                                      monkeypatch):
    monkeypatch.setattr(fmudir, "_NOTED", set())
    folder = tmp_path / "fmus"
    _copy_builds(fmu_dir, folder, model_identifiers())
    own, changed = folder / "FaultyActuator.fmu", folder / "AdaptiveFTC.fmu"
    with open(changed, "ab") as handle:  # the user changed the project's build afterwards
        handle.write(b"\0")
    kept = changed.read_bytes()
    _age(own)
    _age(changed)
    ensure_fmus(folder)
    err = capfd.readouterr().err
    assert "FaultyActuator (older than the sources)" in err
    assert own.stat().st_mtime >= fmudir.newest_source_time()  # rebuilt
    assert fmudir.is_own_build(own, fmudir.own_builds(folder))
    assert changed.read_bytes() == kept and f"note: using {changed} as it is" in err


def test_the_help_says_what_happens_in_the_fmu_folder():
    done = subprocess.run([sys.executable, "-m", "orchestration.cli", "run", "--help"], cwd=ROOT,
                          capture_output=True, text=True, timeout=60)
    text = " ".join(done.stdout.split())
    assert "the missing ones are built there" in text
    assert "never replaced" in text

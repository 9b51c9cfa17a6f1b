"""Runs whatever characters the paths have: the cache root, the temporary folder, the FMU
files' names and folders, an .ssp's members.

pythonfmu 0.7 finds its ``resources/`` from the file URI fmpy gives it by stripping
``file://`` and decoding ``%20`` only: in a folder with any other %-escaped character (é, +, @)
it calls a class it never found and the process dies by SIGSEGV in fmi2Instantiate. The old code
ran the FMUs from the cache, in entries named after the FMU file: every case below killed it.
Each runs in a fresh process; its signals must be byte for byte those of the same run in plain
ASCII folders (a path cannot change a number).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from fmi_harness import module_command

ROOT = Path(__file__).resolve().parents[2]
ODD = "josé+ü @x"  # an accent, an umlaut, a plus, an at and a space
STOP = "0.02"


def _run(tmp_path: Path, name: str, cache: Path, tmp: Path, *arguments,
         fmu_dir: Path) -> tuple[subprocess.CompletedProcess, Path]:
    tmp.mkdir(parents=True, exist_ok=True)
    out = tmp_path / "out" / name
    env = {**os.environ, "TIMOSHENKO_COSIM_CACHE": str(cache), "TMPDIR": str(tmp)}
    env.pop("PYTHONWARNINGS", None)
    done = subprocess.run(
        module_command("orchestration.cli", "run", *arguments, "--stop-time", STOP,
                       "--fmu-dir", fmu_dir, "--out", out, "--quiet", "--no-figures"),
        cwd=ROOT, env=env, capture_output=True, text=True, timeout=180)
    return done, out


@pytest.fixture(scope="module")
def plain(fmu_dir, tmp_path_factory) -> bytes:
    """signals.csv of the paper run in ASCII folders: what every other run must give."""
    base = tmp_path_factory.mktemp("plain")
    done, out = _run(base, "plain", base / "cache", base / "tmp", "paper", fmu_dir=fmu_dir)
    assert done.returncode == 0, done.stderr
    return (out / "signals.csv").read_bytes()


def _assert_same_run(done: subprocess.CompletedProcess, out: Path, plain: bytes) -> None:
    assert done.returncode == 0, (done.returncode, done.stderr[-3000:])
    assert "Traceback" not in done.stderr
    assert (out / "signals.csv").read_bytes() == plain


def test_a_cache_root_with_odd_characters(fmu_dir, tmp_path, plain):
    """A home folder like /home/josé: the cache under it (the old code: SIGSEGV)."""
    done, out = _run(tmp_path, "cache", tmp_path / ODD / ".cache" / "timoshenko-cosim",
                     tmp_path / "tmp", "paper", fmu_dir=fmu_dir)
    _assert_same_run(done, out, plain)
    assert "warning" not in done.stderr  # nothing to say: the FMUs never run from the cache
    entries = [p.name for p in (tmp_path / ODD / ".cache/timoshenko-cosim/fmus").iterdir()
               if p.is_dir()]
    assert len(entries) == 3 and all(name.isascii() and name.isalnum() for name in entries)


def test_fmu_files_with_odd_names_in_odd_folders(fmu_dir, tmp_path, plain):
    """--fmu-dir in an odd folder and a replacement FMU with an odd name (the old code named
    the cache entry after the file: SIGSEGV)."""
    odd_dir = tmp_path / f"fmus {ODD}"
    shutil.copytree(fmu_dir, odd_dir)
    replacement = odd_dir / "Aktör+1.fmu"
    shutil.copy(fmu_dir / "FaultyActuator.fmu", replacement)
    done, out = _run(tmp_path, "names", tmp_path / "cache", tmp_path / "tmp", "paper",
                     "--replace", f"actuator={replacement}", fmu_dir=odd_dir)
    _assert_same_run(done, out, plain)


def test_fmu_files_named_with_uri_characters_run_and_rerun(fmu_dir, tmp_path, plain):
    """An FMU file named 'Act[1]%20.fmu': the run's system.ssp stores it under a name a
    component source (xs:anyURI) can hold, and reruns as it ran (the old writer used the file's
    name: the run ended with exit 2 after its rows, 'not a valid value of xs:anyURI')."""
    replacement = tmp_path / "Act[1]%20 #x.fmu"
    shutil.copy(fmu_dir / "FaultyActuator.fmu", replacement)
    done, out = _run(tmp_path, "uri", tmp_path / "cache", tmp_path / "tmp", "paper",
                     "--replace", f"actuator={replacement}", fmu_dir=fmu_dir)
    _assert_same_run(done, out, plain)
    again, rerun = _run(tmp_path, "rerun", tmp_path / "cache", tmp_path / "tmp",
                        str(out / "system.ssp"), fmu_dir=fmu_dir)
    _assert_same_run(again, rerun, plain)


def test_an_odd_temporary_folder_falls_back_to_tmp_with_one_warning(fmu_dir, tmp_path, plain):
    """$TMPDIR and the cache both odd: the FMUs run from copies in /tmp, said once."""
    done, out = _run(tmp_path, "tmpdir", tmp_path / ODD / "cache", tmp_path / ODD / "tmp",
                     "paper", fmu_dir=fmu_dir)
    _assert_same_run(done, out, plain)
    (line,) = [line for line in done.stderr.splitlines() if "temporary folder" in line]
    assert line.startswith("warning: ") and str(tmp_path / ODD / "tmp") in line
    assert "/tmp instead" in line and "TMPDIR" in line


def test_a_cache_that_cannot_be_written_and_an_odd_temporary_folder(fmu_dir, tmp_path, plain):
    """No writable cache (its root is a file): private copies, in /tmp (the old code unzipped
    them into $TMPDIR: SIGSEGV)."""
    (tmp_path / "cache-file").write_text("not a folder")
    done, out = _run(tmp_path, "private", tmp_path / "cache-file", tmp_path / ODD / "tmp",
                     "paper", fmu_dir=fmu_dir)
    _assert_same_run(done, out, plain)


def test_an_ssp_with_odd_member_names_read_in_an_odd_temporary_folder(fmu_dir, tmp_path, plain):
    """The .ssp is extracted into $TMPDIR (odd) and its FMUs have odd names."""
    from orchestration.system.ssp import write_ssp
    from orchestration.system.builtin import builtin_system

    odd_dir = tmp_path / f"system {ODD}"
    odd_dir.mkdir()
    for fmu in fmu_dir.glob("*.fmu"):
        shutil.copy(fmu, odd_dir / f"{fmu.stem}-ñ+.fmu")
    system = builtin_system("paper", fmu_dir, float(STOP))
    for component in system.components:
        component.source = str(odd_dir / f"{Path(component.source).stem}-ñ+.fmu")
    archive = write_ssp(system, odd_dir / "päper.ssp")
    done, out = _run(tmp_path, "ssp", tmp_path / "cache", tmp_path / ODD / "tmp", str(archive),
                     fmu_dir=fmu_dir)
    _assert_same_run(done, out, plain)


_NOWHERE = """
import sys
from pathlib import Path
import orchestration.fmi.cache as cache
from orchestration.cli.main import main

cache.FALLBACK_TEMPORARY = Path(sys.argv[1])  # as if /tmp were odd too
sys.exit(main(sys.argv[2:]))
"""


def test_nowhere_to_run_from_is_refused_with_the_fix(fmu_dir, tmp_path):
    """$TMPDIR odd and no usable fallback: exit 2, a sentence naming the folder and the fix."""
    odd_tmp = tmp_path / ODD / "tmp"
    odd_tmp.mkdir(parents=True)
    env = {**os.environ, "TIMOSHENKO_COSIM_CACHE": str(tmp_path / "cache"),
           "TMPDIR": str(odd_tmp)}
    done = subprocess.run(
        [sys.executable, "-c", _NOWHERE, str(tmp_path / ODD / "fallback"), "run", "paper",
         "--stop-time", STOP, "--fmu-dir", str(fmu_dir), "--out", str(tmp_path / "out"),
         "--quiet", "--no-figures"], cwd=ROOT, env=env, capture_output=True, text=True,
        timeout=120)
    assert done.returncode == 2, (done.returncode, done.stderr)
    assert "Traceback" not in done.stderr
    assert str(odd_tmp) in done.stderr and "set TMPDIR to a writable folder" in done.stderr
    assert "'é+ü@'" in done.stderr  # the characters that are the problem (not the space)


def test_unusable_characters_are_those_the_uri_escapes_but_space():
    from pathlib import PurePosixPath

    from orchestration.fmi.cache import unusable_characters

    plain = "/home/a-b_c.d~e/f g/0123"
    assert unusable_characters(plain) == ""
    assert PurePosixPath(plain).as_uri()[len("file://"):].replace("%20", " ") == plain
    for odd in "é+@%#:,;=()'!$&ü\u00a0":
        path = f"/home/x{odd}y"
        assert unusable_characters(path) == odd
        assert PurePosixPath(path).as_uri()[len("file://"):].replace("%20", " ") != path

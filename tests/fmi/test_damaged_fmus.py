"""An FMU's library is checked before it is loaded, and what was checked is what runs.

A replacement FMU (``--replace``) whose shared library is truncated killed the host with SIGBUS
(its segments were mapped past the end of the file); a run whose cache was removed while it ran
died with SIGSEGV (a pythonfmu FMU reads its ``resources/`` on every ``fmi2Instantiate``). Every
case runs in a fresh process whose exit status and output are checked: the old code ended by a
signal.
"""

from __future__ import annotations

import signal
import struct
import subprocess
import sys
from pathlib import Path

import pytest

from fmi_harness import module_command, private_env
from native_fmus import repack, unpack
from orchestration.fmi.sharedlib import library_damage

ROOT = Path(__file__).resolve().parents[2]
LIBRARY = "binaries/linux64/FaultyActuator.so"

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="ELF libraries")


def _damaged_actuator(fmu_dir: Path, tmp_path: Path, damage) -> Path:
    """FaultyActuator.fmu with ``damage(library path)`` done to its library, as a new FMU."""
    folder = unpack(fmu_dir / "FaultyActuator.fmu", tmp_path / "unpacked")
    damage(folder / LIBRARY)
    return repack(folder, tmp_path / "Broken.fmu")


def _truncate_to(fraction: float):
    def damage(library: Path) -> None:
        size = library.stat().st_size
        with open(library, "r+b") as file:
            file.truncate(int(size * fraction))
    return damage


def _run_replaced(fmu_dir: Path, tmp_path: Path, replacement: Path) -> subprocess.CompletedProcess:
    return subprocess.run(
        module_command("orchestration.cli", "run", "paper", "--stop-time", "0.02",
                       "--fmu-dir", fmu_dir, "--replace", f"actuator={replacement}",
                       "--out", tmp_path / "out", "--quiet", "--no-figures"),
        cwd=ROOT, env=private_env(tmp_path), capture_output=True, text=True, timeout=120)


@pytest.mark.parametrize("fraction", [0.6, 0.98])
def test_a_replacement_with_a_truncated_library_is_named_not_mapped(fmu_dir, tmp_path, fraction):
    """Cut in the middle of its segments (the old code: SIGBUS) or only in its section headers
    at the end: either way the run fails naming the block, the FMU file and what is wrong."""
    broken = _damaged_actuator(fmu_dir, tmp_path, _truncate_to(fraction))
    done = _run_replaced(fmu_dir, tmp_path, broken)
    assert done.returncode == 1, (done.returncode, done.stderr)
    assert "Traceback" not in done.stderr
    assert "block 'actuator' (FaultyActuator)" in done.stderr, done.stderr
    assert str(broken) in done.stderr
    assert "binaries/linux64/FaultyActuator.so is damaged: it is truncated" in done.stderr


def test_a_library_the_fmus_library_loads_is_checked_too(fmu_dir, tmp_path):
    """The project's pythonfmu FMUs: the status layer is the FMU's library and loads
    pythonfmu's from beside it; a truncated one of those is named too (the layer's dlopen would
    map it as it is: SIGBUS)."""
    def damage(library: Path) -> None:
        beside = library.with_name("libpythonfmu-export.so")
        if not beside.is_file():
            pytest.skip("built without the status layer (no C compiler)")
        _truncate_to(0.6)(beside)
    broken = _damaged_actuator(fmu_dir, tmp_path, damage)
    done = _run_replaced(fmu_dir, tmp_path, broken)
    assert done.returncode == 1 and "Traceback" not in done.stderr, done.stderr
    assert "binaries/linux64/libpythonfmu-export.so is damaged: it is truncated" in done.stderr


def test_a_replacement_whose_library_is_not_elf_is_named(fmu_dir, tmp_path):
    broken = _damaged_actuator(fmu_dir, tmp_path, lambda p: p.write_bytes(b"MZ" + b"\0" * 300))
    done = _run_replaced(fmu_dir, tmp_path, broken)
    assert done.returncode == 1 and "Traceback" not in done.stderr, done.stderr
    assert "FaultyActuator.so is damaged: it is not an ELF shared library (302 bytes)" \
        in done.stderr


def _elf_copy(tmp_path: Path, fmu_dir: Path) -> Path:
    folder = unpack(fmu_dir / "FaultyActuator.fmu", tmp_path / "whole")
    return folder / LIBRARY


def test_library_check_reads_the_headers_against_the_file_size(fmu_dir, tmp_path):
    """The check's verdicts against headers written here: the whole library passes; every
    truncation of it fails (the section header table is at its end); a program header table
    beyond the end, a non-shared-object type and another machine are named."""
    library = _elf_copy(tmp_path, fmu_dir)
    whole = library.read_bytes()
    assert library_damage(library) is None
    for size in (0, 10, 40, 64, 200, len(whole) // 2, len(whole) - 1):
        library.write_bytes(whole[:size])
        assert library_damage(library) is not None, size
    phoff = struct.unpack_from("<Q", whole, 32)[0]
    assert phoff == 64  # the table right after the header, as gcc writes it

    def patched(offset: int, fmt: str, value) -> bytes:
        data = bytearray(whole)
        struct.pack_into(fmt, data, offset, value)
        return bytes(data)

    library.write_bytes(patched(32, "<Q", len(whole)))            # e_phoff past the end
    assert "program headers end at byte" in library_damage(library)
    library.write_bytes(patched(16, "<H", 2))                      # ET_EXEC
    assert library_damage(library) == "it is not a shared object (ELF type 2)"
    library.write_bytes(patched(18, "<H", 183))                    # EM_AARCH64
    assert "built for machine 183" in library_damage(library)
    # a segment whose file size reaches one byte past the end of the file
    data = bytearray(whole)
    struct.pack_into("<Q", data, 64 + 8, len(whole) - 1)          # segment 0: p_offset
    struct.pack_into("<Q", data, 64 + 32, 2)                       # p_filesz
    library.write_bytes(bytes(data))
    assert f"segment 0 (type 0x{struct.unpack_from('<I', whole, 64)[0]:x}) ends at byte " \
           f"{len(whole) + 1}" in library_damage(library)


_RUN_REMOVE_RUN = """
import shutil, sys
from orchestration.api import prepare_system
from orchestration.fmi.cache import cache_dir
from orchestration.system.builtin import builtin_system

fmu_dir = sys.argv[1]
with prepare_system(builtin_system("paper", fmu_dir, 0.02), fmu_dir=fmu_dir) as prepared:
    first = prepared.simulate(step=1e-3)
    shutil.rmtree(cache_dir())               # e.g. rm -rf ~/.cache/timoshenko-cosim meanwhile
    second = prepared.simulate(step=1e-3)    # every block instantiated again
    assert (first.result.signals == second.result.signals).all()
print("same rows", len(second.result.signals))
"""


def test_removing_the_cache_between_two_runs_of_loaded_fmus(fmu_dir, tmp_path):
    """The old code ran the FMUs from the cache: the second run's fmi2Instantiate of the
    pythonfmu blocks read their deleted resources/ and crashed (SIGSEGV)."""
    done = subprocess.run([sys.executable, "-c", _RUN_REMOVE_RUN, str(fmu_dir)], cwd=ROOT,
                          env=private_env(tmp_path), capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, (done.returncode, done.stderr[-3000:])
    assert "same rows 3" in done.stdout  # 0, 10 and 20 ms
    assert not (tmp_path / "cache").exists()


_CONCURRENT_REMOVAL = """
import os, shutil, sys, threading
from orchestration.api import simulate_system
from orchestration.fmi.cache import cache_dir

fmu_dir = sys.argv[1]
stop = threading.Event()

def remove_again_and_again():
    while not stop.is_set():
        shutil.rmtree(cache_dir() / "fmus", ignore_errors=True)

remover = threading.Thread(target=remove_again_and_again, daemon=True)
remover.start()
results, failures = 0, []
for _ in range(12):
    try:
        simulate_system("paper", fmu_dir=fmu_dir, stop_time=0.01, step=1e-3, out_dir=None)
        results += 1
    except Exception as error:
        failures.append(f"{type(error).__name__}: {error}")
stop.set()
print("runs", results, "failures", len(failures))
for failure in failures:
    print("failure:", failure.splitlines()[0])
"""


@pytest.mark.slow
def test_runs_while_the_cache_is_removed_again_and_again_do_not_crash(fmu_dir, tmp_path):
    """A thread removes the cache's extractions in a loop while the process runs twelve times
    (each run extracts, checks, copies and loads its FMUs afresh): every run either succeeds
    or fails with a sentence; none kills the process."""
    done = subprocess.run([sys.executable, "-c", _CONCURRENT_REMOVAL, str(fmu_dir)], cwd=ROOT,
                          env=private_env(tmp_path), capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, (done.returncode, done.stderr[-3000:])
    assert "Traceback" not in done.stderr
    runs = int(done.stdout.split()[1])
    assert runs >= 1, done.stdout
    for line in done.stdout.splitlines()[1:]:
        assert line.startswith("failure: ") and "changed while" in line or "loading" in line, line


def test_private_copies_are_removed_when_the_process_ends(fmu_dir, tmp_path):
    env = private_env(tmp_path)
    done = subprocess.run(
        module_command("orchestration.cli", "run", "paper", "--stop-time", "0.01", "--fmu-dir",
                       fmu_dir, "--out", tmp_path / "out", "--quiet", "--no-figures"),
        cwd=ROOT, env=env, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert list((tmp_path / "tmp").iterdir()) == []
    # a process killed while it ran leaves its copies; the next process removes them
    killed = subprocess.Popen(
        [sys.executable, "-c", "import sys, os, signal\n"
         "from orchestration.api import prepare_system\n"
         "p = prepare_system('paper', fmu_dir=sys.argv[1])\n"
         "p.simulate(stop_time=0.01, step=1e-3, figures=False)\n"
         "print('loaded', flush=True)\n"
         "os.kill(os.getpid(), signal.SIGKILL)\n", str(fmu_dir)],
        cwd=ROOT, env=env, stdout=subprocess.PIPE, text=True)
    killed.communicate(timeout=120)
    assert killed.returncode == -signal.SIGKILL
    left = list((tmp_path / "tmp").glob("timoshenko-fmu-*"))
    assert left, "the killed process had no copies"
    done = subprocess.run(
        module_command("orchestration.cli", "run", "paper", "--stop-time", "0.01", "--fmu-dir",
                       fmu_dir, "--out", tmp_path / "out2", "--quiet", "--no-figures"),
        cwd=ROOT, env=env, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert not any(path.exists() for path in left)

"""The cache repairs itself: a damaged extraction or kernel is rebuilt with one warning.

The old code mapped a truncated library and crashed the process (SIGBUS, SIGSEGV), so every
damage is followed by a run in a fresh process whose exit code and output are checked.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from multiprocessing import get_context
from pathlib import Path

import pytest

from orchestration.fmi import manifest
from orchestration.sweep import runners as sweep_runners

ROOT = Path(__file__).resolve().parents[2]


def _run(fmu_dir: Path, cache: Path, out: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "TIMOSHENKO_COSIM_CACHE": str(cache)}
    env.pop("PYTHONWARNINGS", None)
    return subprocess.run(
        [sys.executable, "-m", "orchestration.cli", "run", "paper", "--stop-time", "0.02",
         "--fmu-dir", str(fmu_dir), "--out", str(out), "--quiet", "--no-figures",
         "--overwrite", "--stepping", "compiled"],
        cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)


@pytest.fixture
def warm_cache(fmu_dir, tmp_path):
    """A cache filled by one run (which must not warn: nothing is damaged yet)."""
    cache = tmp_path / "cache"
    done = _run(fmu_dir, cache, tmp_path / "out")
    assert done.returncode == 0, done.stderr
    assert "damaged" not in done.stderr
    return cache


def _extraction(cache: Path, identifier: str) -> Path:
    """The cache entry (named by a hash) of the FMU file ``identifier``.fmu, by its marker."""
    (folder,) = [marker.with_suffix("") for marker in (cache / "fmus").glob("*.source")
                 if Path(marker.read_text()).name == f"{identifier}.fmu"]
    return folder


def _kernel(cache: Path) -> Path:
    (library,) = cache.glob("stepping-*.so")
    return library


def _truncate(path: Path, size: int) -> None:
    with open(path, "r+b") as file:
        file.truncate(size)


def _assert_repaired(fmu_dir: Path, cache: Path, out: Path, what: str) -> None:
    """The next run succeeds with one warning naming ``what``; the one after has none."""
    done = _run(fmu_dir, cache, out)
    assert done.returncode == 0, f"exit {done.returncode}:\n{done.stderr}"
    assert done.stderr.count("is damaged") == 1, done.stderr
    assert what in done.stderr
    assert "Traceback" not in done.stderr
    # the CLI says it in one line of its own, not as a Python warning with its source line
    (line,) = [line for line in done.stderr.splitlines() if "is damaged" in line]
    assert line.startswith("warning: ") and "RuntimeWarning" not in done.stderr, done.stderr
    again = _run(fmu_dir, cache, out)
    assert again.returncode == 0 and "damaged" not in again.stderr, again.stderr


def test_truncated_fmu_library_is_extracted_again(fmu_dir, warm_cache, tmp_path):
    library = _extraction(warm_cache, "TimoshenkoArm") / "binaries/linux64/TimoshenkoArm.so"
    size = library.stat().st_size
    _truncate(library, 4096)
    _assert_repaired(fmu_dir, warm_cache, tmp_path / "out", "TimoshenkoArm.so has 4096 bytes")
    assert library.stat().st_size == size


def test_deleted_entry_module_is_extracted_again(fmu_dir, warm_cache, tmp_path):
    resources = _extraction(warm_cache, "FaultyActuator") / "resources"
    entry = resources / ((resources / "slavemodule.txt").read_text().strip() + ".py")
    entry.unlink()
    _assert_repaired(fmu_dir, warm_cache, tmp_path / "out", f"{entry.name} is missing")
    assert entry.is_file()


def test_truncated_kernel_is_rebuilt(fmu_dir, warm_cache, tmp_path):
    library = _kernel(warm_cache)
    size = library.stat().st_size
    _truncate(library, size // 2)  # its headers intact: the old code mapped it (SIGBUS)
    _assert_repaired(fmu_dir, warm_cache, tmp_path / "out",
                     f"stepping kernel {library} is damaged ({library.name} has {size // 2} bytes")
    assert library.stat().st_size == size


def test_kernel_path_that_is_a_folder_is_rebuilt(fmu_dir, warm_cache, tmp_path):
    library = _kernel(warm_cache)
    library.unlink()
    library.mkdir()
    (library / "something").write_text("not a library")
    _assert_repaired(fmu_dir, warm_cache, tmp_path / "out", "is not a file")
    assert library.is_file()


def test_same_size_and_time_but_other_bytes_is_found_by_the_hash(tmp_path):
    """A change that keeps size and modification time is caught by the hash: on every use for
    a small entry, or when asked for (``full``) for a large one."""
    small, large = tmp_path / "small.bin", tmp_path / "large.bin"
    small.write_bytes(b"\x01" * 1000)
    large.write_bytes(b"\x01" * (manifest.HASH_EVERY_USE_BYTES + 1))
    for path in (small, large):
        described = manifest.describe({path.name: path})
        assert manifest.damage(described, tmp_path) is None
        stat = path.stat()
        with open(path, "r+b") as file:
            file.write(b"\x02")
        os.utime(path, ns=(stat.st_atime_ns, stat.st_mtime_ns))
        assert manifest.damage(described, tmp_path, full=True) is not None
        found = manifest.damage(described, tmp_path)
        if path is small:
            assert found == f"{path.name} differs from the file that was written (SHA-256)"
        else:
            assert found is None  # only sizes and times on every use: too large to hash
        path.touch()  # a new time: the cheap check fails, so the hash is computed
        assert manifest.damage(described, tmp_path) is not None


def test_an_extraction_without_manifest_is_replaced(fmu_dir, tmp_path, monkeypatch):
    """A foreign entry (an older version's extraction, no manifest) is extracted again."""
    from orchestration.fmi import cache

    monkeypatch.setenv("TIMOSHENKO_COSIM_CACHE", str(tmp_path / "cache"))
    fmu = fmu_dir / "AdaptiveFTC.fmu"
    folder, cached = cache.extracted_fmu(fmu)
    assert cached and cache.extracted_fmu(fmu) == (folder, True)
    (folder / manifest.MANIFEST_FILE).unlink()
    with pytest.warns(RuntimeWarning, match="has no manifest"):
        assert cache.extracted_fmu(fmu) == (folder, True)
    assert (folder / manifest.MANIFEST_FILE).is_file()
    assert manifest.damage(manifest.read(folder / manifest.MANIFEST_FILE), folder, True) is None
    assert not list(folder.parent.glob("*.damaged")) and not list(folder.parent.glob("*.partial"))


def test_a_dead_worker_is_named_by_its_signal():
    """The sweep's message for a dead worker names the signal that killed it."""
    pool = ProcessPoolExecutor(max_workers=1, mp_context=get_context("spawn"))
    try:
        with pytest.raises(BrokenProcessPool):
            pool.submit(os.abort).result(timeout=120)
        assert sweep_runners._death(pool) == f" (killed by {signal.SIGABRT.name})", pool._processes
    finally:
        pool.shutdown(wait=True)


def test_concurrent_runs_repair_once(fmu_dir, warm_cache, tmp_path):
    """Two runs that find the same damaged entry: one repairs it (one warning), the other
    waits for the cache's lock and then uses the repaired entry."""
    library = _extraction(warm_cache, "AdaptiveFTC") / "binaries/linux64/AdaptiveFTC.so"
    _truncate(library, library.stat().st_size // 2)
    env = {**os.environ, "TIMOSHENKO_COSIM_CACHE": str(warm_cache)}
    runs = [subprocess.Popen(
        [sys.executable, "-m", "orchestration.cli", "run", "paper", "--stop-time", "0.02",
         "--fmu-dir", str(fmu_dir), "--out", str(tmp_path / f"out{i}"), "--quiet",
         "--no-figures"], cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
        text=True) for i in range(2)]
    errors = [run.communicate(timeout=300)[1] for run in runs]
    assert [run.returncode for run in runs] == [0, 0], errors
    assert sum(e.count("is damaged") for e in errors) == 1, errors

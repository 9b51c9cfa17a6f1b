"""The master's cache of extracted FMUs (orchestration/fmi/cache.py)."""

from __future__ import annotations

import os
import zipfile

from orchestration.fmi.cache import extracted_fmu


def _fake_fmu(path, text):
    with zipfile.ZipFile(path, "w") as archive:
        archive.writestr("modelDescription.xml", text)
        archive.writestr("resources/data.txt", text)
    return path


def test_an_fmu_is_extracted_once_and_reused(tmp_path, monkeypatch):
    monkeypatch.setenv("TIMOSHENKO_COSIM_CACHE", str(tmp_path / "cache"))
    fmu = _fake_fmu(tmp_path / "A.fmu", "one")
    first, cached = extracted_fmu(fmu)
    assert cached and (first / "resources" / "data.txt").read_text() == "one"
    again, _ = extracted_fmu(fmu)
    assert again == first


def test_a_rebuilt_fmu_replaces_its_old_extraction(tmp_path, monkeypatch):
    monkeypatch.setenv("TIMOSHENKO_COSIM_CACHE", str(tmp_path / "cache"))
    fmu = _fake_fmu(tmp_path / "A.fmu", "one")
    old, _ = extracted_fmu(fmu)
    other = _fake_fmu(tmp_path / "B.fmu", "other")
    kept, _ = extracted_fmu(other)
    _fake_fmu(fmu, "two")
    stat = fmu.stat()
    os.utime(fmu, ns=(stat.st_atime_ns, stat.st_mtime_ns + 10**9))  # a later build
    new, _ = extracted_fmu(fmu)
    assert new != old and not old.exists()
    assert (new / "resources" / "data.txt").read_text() == "two"
    assert kept.is_dir()  # another FMU's extraction stays


def test_extractions_of_deleted_fmus_are_pruned(tmp_path, monkeypatch):
    monkeypatch.setenv("TIMOSHENKO_COSIM_CACHE", str(tmp_path / "cache"))
    gone = _fake_fmu(tmp_path / "Gone.fmu", "x")
    stale, _ = extracted_fmu(gone)
    gone.unlink()
    extracted_fmu(_fake_fmu(tmp_path / "New.fmu", "y"))
    assert not stale.exists()


def test_without_a_writable_cache_the_copy_is_private(tmp_path, monkeypatch):
    blocker = tmp_path / "file-not-folder"
    blocker.write_text("")
    monkeypatch.setenv("TIMOSHENKO_COSIM_CACHE", str(blocker / "cache"))
    folder, cached = extracted_fmu(_fake_fmu(tmp_path / "A.fmu", "one"))
    assert not cached and (folder / "modelDescription.xml").read_text() == "one"


def test_fmu_names_with_dots_keep_their_own_extractions(tmp_path, monkeypatch):
    monkeypatch.setenv("TIMOSHENKO_COSIM_CACHE", str(tmp_path / "cache"))
    plain, _ = extracted_fmu(_fake_fmu(tmp_path / "my.fmu", "plain"))
    dotted, _ = extracted_fmu(_fake_fmu(tmp_path / "my.model.fmu", "dotted"))
    assert plain != dotted and plain.is_dir() and dotted.is_dir()
    assert (plain / "resources" / "data.txt").read_text() == "plain"
    assert (dotted / "resources" / "data.txt").read_text() == "dotted"


def test_a_rebuilt_fmu_with_dots_in_its_name_replaces_its_old_extraction(tmp_path, monkeypatch):
    monkeypatch.setenv("TIMOSHENKO_COSIM_CACHE", str(tmp_path / "cache"))
    fmu = _fake_fmu(tmp_path / "my.model.fmu", "one")
    old, _ = extracted_fmu(fmu)
    _fake_fmu(fmu, "two")
    stat = fmu.stat()
    os.utime(fmu, ns=(stat.st_atime_ns, stat.st_mtime_ns + 10**9))
    new, _ = extracted_fmu(fmu)
    assert new != old and not old.exists() and new.is_dir()


def test_a_marker_pruned_by_another_process_meanwhile_is_passed_over(tmp_path, monkeypatch):
    """Concurrent sweep workers prune the same cache: a marker listed by one and removed by
    another before it is read must not fail the first one's run."""
    from pathlib import Path

    monkeypatch.setenv("TIMOSHENKO_COSIM_CACHE", str(tmp_path / "cache"))
    extracted_fmu(_fake_fmu(tmp_path / "A.fmu", "one"))
    real_read_text = Path.read_text

    def gone(path, *args, **kwargs):
        if path.name.endswith(".source"):
            raise FileNotFoundError(2, "No such file or directory", str(path))
        return real_read_text(path, *args, **kwargs)

    monkeypatch.setattr(Path, "read_text", gone)
    folder, cached = extracted_fmu(_fake_fmu(tmp_path / "B.fmu", "two"))
    monkeypatch.undo()
    assert cached and (folder / "resources" / "data.txt").read_text() == "two"

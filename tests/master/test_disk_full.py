"""A full disk is an error, not a torn file: the CSV files end with a whole row, exit 1 with a
message that says the disk is full and where, no traceback."""

from __future__ import annotations

import errno
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from fmpy.util import read_csv

from orchestration.cli import main as cli
from orchestration.master import recording

ROOT = Path(__file__).resolve().parents[2]
OUTPUT_INTERVAL = 0.01  # [s] the CLI's default: signals.csv has a row every 10 ms


def _assert_whole_rows(signals: Path) -> int:
    """signals.csv parses, ends with a newline, and its rows are the run's first ones without a
    gap (t = 0, 0.01, ...); returns their number."""
    content = signals.read_bytes()
    assert content.endswith(b"\n")
    table = read_csv(str(signals))
    assert len(table) == content.count(b"\n") - 1 > 0
    np.testing.assert_allclose(table["time"], np.arange(len(table)) * OUTPUT_INTERVAL,
                               rtol=0, atol=1e-12)
    return len(table)


class _FillingDisk:
    """Stands for ``os`` in the recorder: its CSV files take ``capacity`` bytes in all, the write
    that crosses it is partial (as on a real disk), the next raises ENOSPC."""

    def __init__(self, capacity: int):
        self.capacity, self.accepted, self.filled_by = capacity, {}, None

    def __getattr__(self, name):
        return getattr(os, name)

    def write(self, fd: int, data) -> int:
        path = os.readlink(f"/proc/self/fd/{fd}")
        room = self.capacity - sum(len(v) for v in self.accepted.values())
        if room < len(data) and self.filled_by is None:
            self.filled_by = path
        if room <= 0:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        accepted = bytes(data[:room])
        self.accepted[path] = self.accepted.get(path, b"") + accepted
        return os.write(fd, accepted)


@pytest.mark.parametrize("flush_seconds", [0.0, 0.5], ids=["during-the-run", "at-close"])
def test_full_disk_ends_the_run_with_whole_rows(fmu_dir, tmp_path, monkeypatch, capsys,
                                                flush_seconds):
    disk = _FillingDisk(capacity=20_000)
    monkeypatch.setattr(recording, "os", disk)
    monkeypatch.setattr(recording, "_FLUSH_SECONDS", flush_seconds)
    out = tmp_path / "run"
    code = cli.main(["run", "paper", "--stop-time", "0.5", "--fmu-dir", str(fmu_dir),
                     "--out", str(out), "--quiet", "--no-figures"])
    captured = capsys.readouterr()
    assert code == 1, captured.err
    assert "Traceback" not in captured.err + captured.out
    filled = Path(disk.filled_by)
    rows = filled.read_bytes().count(b"\n") - 1  # after the header
    assert (f"FAILED: the disk is full: cannot write {filled}; it ends with its last complete "
            f"row ({rows} rows recorded there)") in captured.err
    _assert_whole_rows(out / "signals.csv")
    for path, written in disk.accepted.items():  # what the disk took, cut to its last whole row
        assert Path(path).read_bytes() == written[:written.rfind(b"\n") + 1]
    written = disk.accepted[str(filled)]
    assert len(written) > len(filled.read_bytes())  # a row was torn, and cut away


def _can_mount_tmpfs() -> bool:
    if shutil.which("unshare") is None or os.geteuid() != 0:
        return False
    probe = subprocess.run(["unshare", "-m", "sh", "-c", "mount -t tmpfs -o size=64k tmpfs /mnt"],
                           capture_output=True)
    return probe.returncode == 0


@pytest.mark.skipif(not _can_mount_tmpfs(), reason="needs root and unshare to mount a tmpfs")
def test_a_real_full_tmpfs(fmu_dir, tmp_path):
    """A 64 kB tmpfs in a private mount namespace, filled by a 3 s run (~220 kB of CSV)."""
    mount, kept = tmp_path / "small-disk", tmp_path / "kept"
    mount.mkdir()
    kept.mkdir()
    run = mount / "run"
    script = (f'mount -t tmpfs -o size=64k tmpfs "{mount}" || exit 99\n'
              f'"{sys.executable}" -m orchestration.cli run paper --stop-time 3 '
              f'--fmu-dir "{fmu_dir}" --out "{run}" --quiet --no-figures\n'
              f'code=$?\ncp -r "{run}/." "{kept}/"\nexit $code\n')
    env = {**os.environ,
           "TIMOSHENKO_COSIM_CACHE": os.environ.get("TIMOSHENKO_COSIM_CACHE",
                                                    str(tmp_path / "cache"))}
    done = subprocess.run(["unshare", "-m", "sh", "-c", script], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 1, done.stderr
    assert "Traceback" not in done.stderr + done.stdout
    assert "FAILED: the disk is full: cannot write " in done.stderr
    assert str(run) in done.stderr
    rows = _assert_whole_rows(kept / "signals.csv")
    assert rows < 301  # cut short: a whole run has 301 rows
    assert (kept / "profiles.csv").read_bytes().endswith(b"\n")
    assert not [p.name for p in kept.iterdir() if p.name.endswith((".tmp", ".partial"))]


# ----------------------------------------- every file a command writes: whole or not at all

def _disk_full_after(limit: int):
    """A write method that writes ``limit`` bytes of its data, then raises ENOSPC (a disk that
    fills mid-write)."""
    def write(handle, data, *args, **kwargs):
        handle.write(bytes(data[:limit]) if isinstance(data, (bytes, bytearray, memoryview))
                     else data[:limit])
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
    return write


def _fails_mid_write(original):
    """zipfile.ZipFile.write that stores its entry's first half, then raises ENOSPC."""
    def write(self, filename, arcname=None, *args, **kwargs):
        data = Path(filename).read_bytes()
        self.writestr(str(arcname or Path(filename).name) + ".torn", data[:len(data) // 2])
        self.fp.flush()
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
    return write


def test_a_full_disk_while_writing_system_ssp_leaves_no_torn_file(fmu_dir, tmp_path,
                                                                  monkeypatch, capsys):
    import zipfile

    out = tmp_path / "run"
    monkeypatch.setattr(zipfile.ZipFile, "write", _fails_mid_write(zipfile.ZipFile.write))
    code = cli.main(["run", "paper", "--stop-time", "0.05", "--fmu-dir", str(fmu_dir),
                     "--out", str(out), "--quiet", "--no-figures"])
    captured = capsys.readouterr()
    assert code == 1 and "the disk is full" in captured.err, captured.err
    assert "Traceback" not in captured.err + captured.out
    assert not (out / "system.ssp").exists()  # not torn under its real name
    assert not [p.name for p in out.iterdir() if "partial" in p.name or p.suffix == ".tmp"]
    metrics = json.loads((out / "metrics.json").read_text())  # written last, and says so
    assert "writing the results failed" in metrics["failed"] and "system.ssp" in metrics["failed"]
    _assert_whole_rows(out / "signals.csv")


@pytest.mark.slow
def test_a_full_disk_while_drawing_leaves_no_torn_figure(fmu_dir, tmp_path, monkeypatch):
    from matplotlib.figure import Figure

    from orchestration.api import simulate_system

    out = tmp_path / "run"
    original = Figure.savefig

    def savefig(self, path, **kwargs):
        if Path(path).name.startswith(("theta", ".theta")):
            with open(path, "wb") as handle:
                _disk_full_after(100)(handle, b"\x89PNG" + bytes(1000))
        return original(self, path, **kwargs)

    monkeypatch.setattr(Figure, "savefig", savefig)
    with pytest.raises(OSError, match="No space left"):
        simulate_system("paper", fmu_dir=fmu_dir, stop_time=0.05, out_dir=out)
    assert not (out / "theta.png").exists()
    assert not [p.name for p in out.iterdir() if "partial" in p.name]
    assert "writing the results failed" in json.loads((out / "metrics.json").read_text())["failed"]


def test_a_full_disk_while_writing_the_report_keeps_the_previous_one(tmp_path, monkeypatch):
    from types import SimpleNamespace

    from orchestration.cli import reproduce

    report = tmp_path / "report.md"
    report.write_text("the previous report\n")
    monkeypatch.setattr(reproduce, "report_rows", lambda _: [("5", "q", "claim", "1.0")])
    run = SimpleNamespace(result=SimpleNamespace(signals={"time": np.array([0.0, 1.0])}))
    done = reproduce.Reproduction(tmp_path, {"paper": run})
    for method in ("write_text", "write_bytes"):
        monkeypatch.setattr(Path, method, lambda self, data, *a, **k: _disk_full_after(50)(
            open(self, "w" if isinstance(data, str) else "wb"), data))
    with pytest.raises(OSError):
        reproduce.write_report(done, report)
    assert report.read_text() == "the previous report\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["report.md"]


def _python(code: str, *args) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", code, *map(str, args)], cwd=ROOT,
                          capture_output=True, text=True, timeout=300)


_BUILD_ON_A_FILLING_DISK = """
import errno, os, sys, zipfile
from pathlib import Path
original = zipfile.ZipFile.write
def write(self, filename, arcname=None, *args, **kwargs):
    if sys.argv[2] in Path(str(self.filename)).name and str(arcname).startswith(sys.argv[3]):
        self.fp.write(b"torn" * 1000)
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
    return original(self, filename, arcname, *args, **kwargs)
zipfile.ZipFile.write = write
from orchestration.cli.main import main
sys.exit(main(["build", "--out", sys.argv[1], *sys.argv[4:]]))
"""


@pytest.mark.slow
def test_a_full_disk_while_building_leaves_no_torn_fmu(tmp_path):
    """ENOSPC while an FMU is zipped (pythonfmu's build; the native build): exit 1 with a
    sentence, no file under the FMU's name, no .partial."""
    out = tmp_path / "fmus"
    done = _python(_BUILD_ON_A_FILLING_DISK, out, "FaultyActuator", "resources",
                   "FaultyActuator")
    assert done.returncode == 1, done.stderr
    assert "Traceback" not in done.stderr
    assert "error: build: writing FaultyActuator.fmu" in done.stderr
    assert "the disk is full" in done.stderr
    assert [p.name for p in out.iterdir() if not p.name.startswith(".timoshenko-cosim")] == []
    if shutil.which("gcc") is None:
        return
    native = _python(_BUILD_ON_A_FILLING_DISK, out, "FaultyActuatorC", "binaries",
                     "FaultyActuator", "FaultyActuatorC")
    assert native.returncode == 1, native.stderr
    assert "Traceback" not in native.stderr and "the disk is full" in native.stderr
    assert sorted(p.name for p in out.iterdir()
                  if not p.name.startswith(".timoshenko-cosim")) == ["FaultyActuator.fmu"]


def test_build_into_a_folder_it_may_not_write_is_a_sentence(tmp_path):
    """PermissionError (here made so: the tests may run as root) as a sentence, exit 1."""
    code = ("import sys, pathlib\n"
            "original = pathlib.Path.mkdir\n"
            "def mkdir(self, *a, **k):\n"
            "    if self == pathlib.Path(sys.argv[1]):\n"
            "        raise PermissionError(13, 'Permission denied', str(self))\n"
            "    return original(self, *a, **k)\n"
            "pathlib.Path.mkdir = mkdir\n"
            "from orchestration.cli.main import main\n"
            "sys.exit(main(['build', '--out', sys.argv[1], 'FaultyActuator']))\n")
    done = _python(code, tmp_path / "locked")
    assert done.returncode == 1, done.stderr
    assert "Traceback" not in done.stderr
    assert f"{tmp_path / 'locked'}: Permission denied" in done.stderr


def test_figures_of_a_torn_csv_is_a_sentence(fmu_dir, tmp_path, capsys):
    from orchestration.api import simulate_system

    out = tmp_path / "run"
    simulate_system("paper", fmu_dir=fmu_dir, stop_time=0.05, out_dir=out, figures=False)
    content = (out / "signals.csv").read_bytes()
    (out / "signals.csv").write_bytes(content[:len(content) // 2 + 7])  # a row cut short
    code = cli.main(["figures", str(out)])
    captured = capsys.readouterr()
    assert code == 2, captured.err
    assert "Traceback" not in captured.err
    assert f"{out / 'signals.csv'} is not a table of whole rows" in captured.err

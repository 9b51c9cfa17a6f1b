"""A full disk is an error, not a torn file: the CSV files end with a whole row, exit 1 with a
message that says the disk is full and where, no traceback."""

from __future__ import annotations

import errno
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from fmpy.util import read_csv

from orchestration import cli, recording

ROOT = Path(__file__).resolve().parents[1]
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
    assert not list(kept.glob("*.tmp"))

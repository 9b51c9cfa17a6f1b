"""SIGTERM (batch schedulers, ``timeout``, ``docker stop``, Dask) stops a command as Ctrl-C
does: the rows recorded so far kept whole, metrics.json marked interrupted, exit status 143,
no traceback; a second SIGTERM ends it at once; a sweep stops its workers and resumes.

The old code let SIGTERM kill the process outright (status -15, no metrics.json): every test
here runs the command in a fresh process and sends the signal there.
"""

from __future__ import annotations

import csv
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from fmi_harness import module_command, private_env
from orchestration.master.interrupts import DeferredInterrupt, Terminated, terminate_as_interrupt

ROOT = Path(__file__).resolve().parents[2]
TRACEBACK = "Traceback (most recent call last)"

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="POSIX signals")


def _start(tmp_path: Path, *arguments, new_session: bool = False) -> subprocess.Popen:
    return subprocess.Popen(module_command("orchestration.cli", *arguments), cwd=ROOT,
                            env=private_env(tmp_path), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=new_session)


def _wait_for_rows(process: subprocess.Popen, table: Path, rows: int, timeout: float = 60):
    """Until ``table`` (a CSV file the process writes) has ``rows`` data rows."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and process.poll() is None:
        if table.exists() and table.read_text().count("\n") > rows:
            return
        time.sleep(0.02)
    process.kill()
    raise AssertionError(f"{table} got no {rows} rows: {process.communicate()}")


def _whole_rows(path: Path) -> list[list[str]]:
    """The CSV rows of ``path``, each checked whole (every column, a final newline)."""
    text = path.read_text()
    assert text.endswith("\n"), text[-200:]
    rows = list(csv.reader(text.splitlines()))
    assert all(len(row) == len(rows[0]) for row in rows), "a torn row"
    return rows


def test_sigterm_mid_run_keeps_the_rows_and_marks_the_metrics(fmu_dir, tmp_path):
    out = tmp_path / "out"
    process = _start(tmp_path, "run", "paper", "--stop-time", "1000", "--fmu-dir", fmu_dir,
                     "--out", out, "--quiet", "--no-figures")
    _wait_for_rows(process, out / "signals.csv", 20)
    process.send_signal(signal.SIGTERM)
    _, stderr = process.communicate(timeout=30)
    assert process.returncode == 143, (process.returncode, stderr)
    assert TRACEBACK not in stderr
    assert "terminated (SIGTERM): interrupted at t = " in stderr
    header, *rows = _whole_rows(out / "signals.csv")
    times = [float(row[header.index("time")]) for row in rows]
    # every output interval (10 ms) from 0 to where it stopped, none missing
    assert times == pytest.approx([0.01 * k for k in range(len(times))], abs=1e-9)
    assert 20 <= len(rows) and times[-1] < 1000
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["failed"] == f"interrupted at t = {times[-1]:.6g} s"
    assert math.isfinite(metrics["rms_error_rad"])


@pytest.mark.slow
def test_a_second_sigterm_ends_a_long_step_at_once(fmu_dir, tmp_path):
    """A doStep of 5 s at 4000 cells takes seconds: the first SIGTERM alone would wait for
    it (as Ctrl-C does), the second ends the process at once with what was recorded. (The
    Python stepping: the compiled kernel hands over the rows of up to 100 steps at once, so
    the first rows would appear only when this run ends.)"""
    out = tmp_path / "out"
    process = _start(tmp_path, "run", "free", "--step", "5", "--stop-time", "30",
                     "--output-interval", "5", "--profile-interval", "5", "--set",
                     "plant.n_cells=4000", "--fmu-dir", fmu_dir, "--out", out, "--quiet",
                     "--no-figures", "--stepping", "python")  # rows written as they come
    _wait_for_rows(process, out / "signals.csv", 1)
    time.sleep(0.5)  # inside a doStep (6 of 5 s each: a loaded machine never sees the end)
    assert process.poll() is None, "the run ended before the signals"
    process.send_signal(signal.SIGTERM)
    time.sleep(0.2)
    process.send_signal(signal.SIGTERM)
    second = time.monotonic()
    try:
        _, stderr = process.communicate(timeout=10)
    finally:
        process.kill()
    assert time.monotonic() - second < 2.0
    assert process.returncode == 143, (process.returncode, stderr)
    assert TRACEBACK not in stderr and "SIGTERM after an interruption" in stderr
    header, *rows = _whole_rows(out / "signals.csv")
    times = [float(row[0]) for row in rows]
    assert times and times == [5.0 * k for k in range(len(times))] and times[-1] < 30.0


def test_sigterm_while_waiting_for_the_output_folder(fmu_dir, tmp_path):
    """Before any run (waiting for another process's folder): exit 143, a sentence."""
    from orchestration.files.lock import hold_folder

    out = tmp_path / "out"
    with hold_folder(out, "a test", wait=False):
        process = _start(tmp_path, "run", "paper", "--stop-time", "0.01", "--fmu-dir", fmu_dir,
                         "--out", out, "--quiet", "--no-figures", "--wait-for-lock")
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and "waiting" not in _peek(process):
            time.sleep(0.05)
        process.send_signal(signal.SIGTERM)
        _, stderr = process.communicate(timeout=30)
    assert process.returncode == 143, (process.returncode, stderr)
    assert TRACEBACK not in stderr and "terminated (SIGTERM)" in stderr


def _peek(process: subprocess.Popen) -> str:
    """What the process wrote to stderr so far (non-blocking)."""
    os.set_blocking(process.stderr.fileno(), False)
    try:
        chunk = process.stderr.read() or ""
    except (OSError, TypeError):
        chunk = ""
    process._peeked = getattr(process, "_peeked", "") + chunk
    return process._peeked


_SPEC = 'system = "paper"\nstop_time = 0.3\n[parameters]\n"controller.k1" = [{}]\n'


@pytest.mark.slow
@pytest.mark.parametrize("whole_group", [False, True], ids=["parent", "process-group"])
def test_sigterm_stops_a_sweep_which_then_resumes(fmu_dir, tmp_path, whole_group):
    """SIGTERM to the sweep's process (docker stop) or to its whole process group (timeout, a
    batch scheduler): exit 143, the finished points in the table, no worker left; the same
    command again runs only the missing points."""
    values = [20.0 + k for k in range(12)]
    spec = tmp_path / "spec.toml"
    spec.write_text(_SPEC.format(", ".join(map(repr, values))))
    out = tmp_path / "out"
    arguments = ("sweep", spec, "--out", out, "--fmu-dir", fmu_dir, "--workers", "2",
                 "--quiet", "--no-figures")
    process = _start(tmp_path, *arguments, new_session=True)
    _wait_for_rows(process, out / "results.csv", 1, timeout=120)
    from processes import children, is_worker

    workers = [pid for pid in children(process.pid) if is_worker(pid)]
    if whole_group:
        os.killpg(process.pid, signal.SIGTERM)
    else:
        process.send_signal(signal.SIGTERM)
    _, stderr = process.communicate(timeout=60)
    assert process.returncode == 143, (process.returncode, stderr)
    assert TRACEBACK not in stderr and "terminated (SIGTERM)" in stderr
    assert "rerun the same command to resume" in stderr
    deadline = time.monotonic() + 5
    while time.monotonic() < deadline and any(Path(f"/proc/{p}").exists() for p in workers):
        time.sleep(0.05)
    assert not [p for p in workers if Path(f"/proc/{p}/stat").exists()
                and Path(f"/proc/{p}/stat").read_text().split(") ")[1][0] != "Z"]
    header, *done_rows = _whole_rows(out / "results.csv")
    assert 1 <= len(done_rows) < len(values)
    assert json.loads((out / "sweep.json").read_text())["remaining"] == len(values) - len(done_rows)
    again = subprocess.run(module_command("orchestration.cli",  # its summary: no --quiet
                                          *[a for a in arguments if a != "--quiet"]), cwd=ROOT,
                           env=private_env(tmp_path), capture_output=True, text=True, timeout=300)
    assert again.returncode == 0, again.stderr
    header, *rows = _whole_rows(out / "results.csv")
    column = header.index("controller.k1")
    assert sorted(float(row[column]) for row in rows) == values  # each point once
    assert all(row[header.index("status")] == "ok" for row in rows)
    assert f"{len(done_rows)} already done" in again.stdout


def test_sigterm_is_deferred_only_where_the_process_made_it_an_interruption():
    """A script that did not ask keeps SIGTERM's own handler inside a DeferredInterrupt; after
    terminate_as_interrupt it is deferred like Ctrl-C and raised as Terminated, and the
    handlers are restored after the block."""
    previous = signal.getsignal(signal.SIGTERM)
    try:
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
        with DeferredInterrupt():
            assert signal.getsignal(signal.SIGTERM) is signal.SIG_DFL
        terminate_as_interrupt()
        installed = signal.getsignal(signal.SIGTERM)
        with pytest.raises(Terminated):
            with DeferredInterrupt() as interrupt:
                os.kill(os.getpid(), signal.SIGTERM)
                time.sleep(0.01)
                assert interrupt.requested and interrupt.signum == signal.SIGTERM
        assert signal.getsignal(signal.SIGTERM) is installed
        with pytest.raises(Terminated):  # outside a deferral: raised where it arrives
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(0.1)
    finally:
        signal.signal(signal.SIGTERM, previous)

"""Output folders (orchestration/files/lock.py, orchestration/results/files.py): one writer at a time,
a run's files never mixed with another run's, the user's files never replaced unasked."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from fmpy.util import read_csv

from orchestration.api import simulate_system
from orchestration.files.lock import LOCK_FILE, OutputFolderBusy, hold_folder, read_holder
from orchestration.results.files import (ARM_FIGURES, FIGURE_FILES, MANIFEST_FILE, PREVIOUS_FOLDER, UserFilesInTheWay, run_folder)
from orchestration.sweep import read_table, run_sweep
from orchestration.system.description import SystemDescriptionError

ROOT = Path(__file__).resolve().parents[2]
CLI = [sys.executable, "-m", "orchestration.cli"]
SWEEP_SPEC = """
system = "paper"
stop_time = 0.3
[parameters]
"actuator.tip_force_effectiveness" = [0.2, 1.0]
"""


def _run_command(fmu_dir, out, *options) -> list[str]:
    return [*CLI, "run", "paper", "--fmu-dir", str(fmu_dir), "--out", str(out), "--quiet",
            *options]


def _wait_until(condition, what: str, seconds: float = 60.0) -> None:
    deadline = time.monotonic() + seconds
    while not condition():
        if time.monotonic() > deadline:
            pytest.fail(f"timed out waiting until {what}")
        time.sleep(0.01)


def _files(folder: Path) -> dict[str, bytes]:
    """Every file below ``folder`` (but the lock) and its content."""
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*"))
            if p.is_file() and p.name != LOCK_FILE}


def _lock_holder_pid(folder: Path) -> int | None:
    """The pid in the folder's lock file, read as a user would (no lock taken)."""
    try:
        return json.loads((folder / LOCK_FILE).read_text())["pid"]
    except (OSError, ValueError, KeyError):
        return None


# ------------------------------------------------------------------------------- the lock

def test_the_lock_names_its_holder_and_goes_with_it(tmp_path):
    folder = tmp_path / "out"
    with hold_folder(folder, task="run of paper"):
        assert read_holder(folder)["pid"] == os.getpid()
        with pytest.raises(OutputFolderBusy) as refused:  # another open file: flock refuses
            with hold_folder(folder, task="second"):
                pass
        assert refused.value.holder["pid"] == os.getpid()
        assert f"process {os.getpid()} (run of paper: " in str(refused.value)
        assert "--wait-for-lock" in str(refused.value)
    assert not (folder / LOCK_FILE).exists() and read_holder(folder) is None
    with hold_folder(folder):
        pass


def test_a_killed_holder_never_blocks(tmp_path):
    folder = tmp_path / "out"
    holder = subprocess.Popen(
        [sys.executable, "-c", "import sys, time; from orchestration.files.lock import hold_folder\n"
         "with hold_folder(sys.argv[1], task='sleeper'):\n    time.sleep(120)", str(folder)],
        cwd=ROOT)
    try:
        _wait_until(lambda: _lock_holder_pid(folder) == holder.pid, "the child holds the lock")
        with pytest.raises(OutputFolderBusy, match=f"process {holder.pid} \\(sleeper"):
            with hold_folder(folder):
                pass
    finally:
        holder.kill()
        holder.wait()
    assert (folder / LOCK_FILE).exists()  # left behind by the killed holder: stale
    assert read_holder(folder) is None
    with hold_folder(folder, task="next"):
        assert read_holder(folder)["task"] == "next"


def test_waiting_for_the_lock(tmp_path, capfd):
    folder = tmp_path / "out"
    acquired = threading.Event()

    def second():
        with hold_folder(folder, wait=True):
            acquired.set()

    with hold_folder(folder, task="first"):
        thread = threading.Thread(target=second)
        thread.start()
        time.sleep(0.5)
        assert not acquired.is_set()
    thread.join(10)
    assert acquired.is_set()
    assert f"waiting for process {os.getpid()} (first" in capfd.readouterr().err


def test_a_folder_that_cannot_be_made_is_a_clear_error(fmu_dir, tmp_path):
    (tmp_path / "file").write_text("")
    done = subprocess.run(_run_command(fmu_dir, tmp_path / "file" / "out", "--stop-time", "0.1"),
                          cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert done.returncode == 2 and "Traceback" not in done.stderr
    assert (f"output folder {tmp_path / 'file' / 'out'}: {tmp_path / 'file'} is a file, not a "
            "folder") in done.stderr


# ------------------------------------------------------------------------ runs and sweeps

def test_a_second_run_into_a_busy_folder_exits_2_naming_the_first(fmu_dir, tmp_path):
    out = tmp_path / "out"
    first = subprocess.Popen(_run_command(fmu_dir, out, "--stop-time", "5", "--no-figures"),
                             cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        _wait_until(lambda: _lock_holder_pid(out) == first.pid or first.poll() is not None,
                    "the first run holds the output folder")
        first.send_signal(signal.SIGSTOP)  # so that it certainly holds it while the second tries
        assert first.poll() is None, "the first run ended before it held the output folder"
        second = subprocess.run(_run_command(fmu_dir, out, "--stop-time", "0.2"), cwd=ROOT,
                                capture_output=True, text=True, timeout=120)
        assert second.returncode == 2, second.stderr
        assert f"in use by process {first.pid} (run of paper: " in second.stderr
        assert "--wait-for-lock" in second.stderr and "Traceback" not in second.stderr
    finally:
        first.send_signal(signal.SIGCONT)
    _, stderr = first.communicate(timeout=120)
    assert first.returncode == 0, stderr
    signals = read_csv(str(out / "signals.csv"))
    assert len(signals) == 501 and signals["time"][-1] == pytest.approx(5.0)
    assert not list(out.glob("*.png"))  # the second run wrote nothing


def test_run_waits_for_the_folder_when_asked(fmu_dir, tmp_path):
    out = tmp_path / "out"
    log = tmp_path / "stderr.txt"
    with hold_folder(out, task="test"), open(log, "w") as stderr:
        waiting = subprocess.Popen(
            _run_command(fmu_dir, out, "--stop-time", "0.2", "--no-figures", "--wait-for-lock"),
            cwd=ROOT, stdout=subprocess.DEVNULL, stderr=stderr, text=True)
        _wait_until(lambda: "waiting for process" in log.read_text() or waiting.poll() is not None,
                    "the run waits")
        assert waiting.poll() is None, log.read_text()
        assert f"waiting for process {os.getpid()} (test" in log.read_text()
        assert not (out / "signals.csv").exists()
    assert waiting.wait(timeout=120) == 0, log.read_text()
    assert read_csv(str(out / "signals.csv"))["time"][-1] == pytest.approx(0.2)


def test_api_run_into_a_held_folder_raises(fmu_dir, tmp_path):
    with hold_folder(tmp_path, task="test"):
        with pytest.raises(OutputFolderBusy) as refused:
            simulate_system("paper", fmu_dir=fmu_dir, stop_time=0.1, out_dir=tmp_path)
    assert refused.value.holder["pid"] == os.getpid()
    assert not (tmp_path / "signals.csv").exists()


def test_a_second_sweep_into_a_busy_folder_exits_2_naming_the_first(fmu_dir, tmp_path):
    spec = tmp_path / "spec.toml"
    spec.write_text(SWEEP_SPEC)
    out = tmp_path / "sweep"
    command = [*CLI, "sweep", str(spec), "--out", str(out), "--fmu-dir", str(fmu_dir),
               "--workers", "1", "--quiet", "--no-figures"]
    first = subprocess.Popen(command, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                             text=True)
    try:
        _wait_until(lambda: _lock_holder_pid(out) == first.pid or first.poll() is not None,
                    "the first sweep holds the output folder")
        first.send_signal(signal.SIGSTOP)
        assert first.poll() is None, "the first sweep ended before it held the output folder"
        second = subprocess.run(command, cwd=ROOT, capture_output=True, text=True, timeout=120)
        assert second.returncode == 2, second.stderr
        assert f"in use by process {first.pid} (sweep spec: " in second.stderr
    finally:
        first.send_signal(signal.SIGCONT)
    _, stderr = first.communicate(timeout=300)
    assert first.returncode == 0, stderr
    rows = read_table(out / "results.csv")
    assert [(r["index"], r["status"]) for r in rows] == [(0, "ok"), (1, "ok")]
    assert all(r["max_abs_error_last_half_rad"] is not None for r in rows)
    # the API refuses the same way
    with hold_folder(out, task="test"):
        with pytest.raises(OutputFolderBusy, match=f"process {os.getpid()} \\(test"):
            run_sweep(spec, out, fmu_dir=fmu_dir, progress=False)
    assert read_table(out / "results.csv") == rows


# ------------------------------------------------------------------- a run's files only

@pytest.mark.slow
def test_a_run_leaves_no_file_of_the_previous_run(fmu_dir, tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "notes.txt").write_text("the user's own file\n")
    simulate_system("paper", fmu_dir=fmu_dir, stop_time=0.1, out_dir=out, figures=True)
    assert sorted(p.name for p in out.glob("*.png")) == sorted(FIGURE_FILES[k] for k in ARM_FIGURES)
    # a run without figures: none of the old run's figures stays beside its CSV
    rerun = subprocess.run(_run_command(fmu_dir, out, "--stop-time", "0.2", "--no-figures"),
                           cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert rerun.returncode == 0, rerun.stderr
    assert not list(out.glob("*.png"))
    assert read_csv(str(out / "signals.csv"))["time"][-1] == pytest.approx(0.2)
    assert json.loads((out / "metrics.json").read_text())["simulated_time_s"] == pytest.approx(0.2)
    # a run refused by its checks leaves the one before as it was (a typo in --set once
    # destroyed the previous results)
    before = _files(out)
    with pytest.raises(SystemDescriptionError, match="no_such_parameter"):
        simulate_system("paper", fmu_dir=fmu_dir, stop_time=0.1, out_dir=out,
                        set={"plant.no_such_parameter": 1.0})
    assert _files(out) == before
    assert (out / "notes.txt").read_text() == "the user's own file\n"


def test_a_killed_runs_files_are_still_the_projects(fmu_dir, tmp_path):
    out = tmp_path / "out"
    killed = subprocess.Popen(_run_command(fmu_dir, out, "--stop-time", "600", "--no-figures"),
                              cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    csv = out / "signals.csv"
    _wait_until(lambda: (csv.is_file() and csv.stat().st_size > 20000) or killed.poll() is not None,
                "the run has recorded some rows")
    killed.kill()
    killed.wait()
    assert csv.is_file()
    simulate_system("paper", fmu_dir=fmu_dir, stop_time=0.1, out_dir=out, figures=False)
    assert read_csv(str(csv))["time"][-1] == pytest.approx(0.1)


def test_the_users_metrics_json_is_kept_unless_overwrite(fmu_dir, tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "metrics.json").write_text('{"mine": 1}\n')
    command = _run_command(fmu_dir, out, "--stop-time", "0.1", "--no-figures")
    refused = subprocess.run(command, cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert refused.returncode == 2, refused.stderr
    assert "metrics.json" in refused.stderr and "--overwrite" in refused.stderr
    assert "Traceback" not in refused.stderr
    assert (out / "metrics.json").read_text() == '{"mine": 1}\n'
    assert not (out / "signals.csv").exists()  # refused before it wrote anything
    replaced = subprocess.run(command + ["--overwrite"], cwd=ROOT, capture_output=True, text=True,
                              timeout=120)
    assert replaced.returncode == 0, replaced.stderr
    assert json.loads((out / "metrics.json").read_text())["simulated_time_s"] == pytest.approx(0.1)


def test_a_run_file_changed_by_the_user_is_theirs(fmu_dir, tmp_path):
    simulate_system("paper", fmu_dir=fmu_dir, stop_time=0.1, out_dir=tmp_path, figures=False)
    with open(tmp_path / "signals.csv", "a") as handle:
        handle.write("# my note\n")
    kept = (tmp_path / "signals.csv").read_text()
    with pytest.raises(UserFilesInTheWay) as refused:
        simulate_system("paper", fmu_dir=fmu_dir, stop_time=0.1, out_dir=tmp_path, figures=False)
    assert refused.value.names == ["signals.csv"]
    assert (tmp_path / "signals.csv").read_text() == kept
    simulate_system("paper", fmu_dir=fmu_dir, stop_time=0.1, out_dir=tmp_path, figures=False,
                    overwrite=True)
    assert read_csv(str(tmp_path / "signals.csv"))["time"][-1] == pytest.approx(0.1)


@pytest.mark.slow
def test_figures_redrawn_into_a_run_folder_stay_the_projects(fmu_dir, tmp_path):
    from orchestration import figures

    simulate_system("paper", fmu_dir=fmu_dir, stop_time=0.1, out_dir=tmp_path, figures=False)
    assert figures.main([str(tmp_path)]) == 0
    assert (tmp_path / FIGURE_FILES["theta"]).is_file()
    simulate_system("paper", fmu_dir=fmu_dir, stop_time=0.1, out_dir=tmp_path, figures=False)
    assert not list(tmp_path.glob("*.png"))


def test_run_folder_records_what_the_run_left(tmp_path):
    """The manifest lists the run's files with their sizes; a file written after it is not."""
    with run_folder(tmp_path, task="test"):
        (tmp_path / "signals.csv").write_text('"time"\n0.0\n')
    manifest = json.loads((tmp_path / MANIFEST_FILE).read_text())["files"]
    assert list(manifest) == ["signals.csv"] and manifest["signals.csv"]["size"] == 11
    (tmp_path / "theta.png").write_bytes(b"not ours")
    with pytest.raises(UserFilesInTheWay, match="theta.png"):
        with run_folder(tmp_path):
            pass
    assert (tmp_path / "signals.csv").is_file()  # nothing cleared when refused


# ------------------------------------------- the previous results give way only to new ones

def _previous_run(folder: Path) -> dict[str, bytes]:
    """A run's files written through run_folder (as a run writes them); returns the folder."""
    with run_folder(folder, task="test"):
        (folder / "signals.csv").write_text('"time"\n0.0\n0.01\n')
        (folder / "theta.png").write_bytes(b"\x89PNG previous")
    (folder / "notes.txt").write_text("the user's own file\n")
    return _files(folder)


def test_a_run_refused_by_its_checks_leaves_the_previous_results(tmp_path):
    before = _previous_run(tmp_path)
    with pytest.raises(ValueError, match="did you mean"):
        with run_folder(tmp_path, task="test"):
            raise ValueError("--set controller.kk1: did you mean k1")  # before it wrote a file
    assert _files(tmp_path) == before
    with run_folder(tmp_path):  # and they are still the project's: the next run replaces them
        (tmp_path / "signals.csv").write_text('"time"\n0.0\n')
    assert not (tmp_path / "theta.png").exists()
    assert (tmp_path / "notes.txt").is_file()


def test_a_run_that_started_replaces_the_previous_results_also_when_it_fails(tmp_path):
    _previous_run(tmp_path)
    with pytest.raises(RuntimeError):
        with run_folder(tmp_path, task="test"):
            (tmp_path / "signals.csv").write_text('"time"\n0.0\n')  # its rows up to the failure
            raise RuntimeError("the plant failed at t = 0.01 s")
    assert (tmp_path / "signals.csv").read_text() == '"time"\n0.0\n'
    assert not (tmp_path / "theta.png").exists()  # nothing of the previous run beside it
    assert sorted(p.name for p in tmp_path.iterdir()) == [MANIFEST_FILE, "notes.txt",
                                                          "signals.csv"]


def test_a_run_killed_before_it_wrote_leaves_the_previous_results(tmp_path):
    before = _previous_run(tmp_path)
    script = ("import os, sys\nfrom orchestration.results.files import run_folder\n"
              "with run_folder(sys.argv[1], task='killed'):\n    os._exit(9)\n")
    killed = subprocess.run([sys.executable, "-c", script, str(tmp_path)], cwd=ROOT, timeout=60)
    assert killed.returncode == 9
    assert (tmp_path / PREVIOUS_FOLDER).is_dir()  # killed while they were moved aside
    with run_folder(tmp_path, task="next"):  # the next claim puts them back first
        pass
    assert _files(tmp_path) == before


@pytest.mark.slow
def test_a_typo_in_set_keeps_the_previous_run(fmu_dir, tmp_path):
    """A misspelt --set, by the command line: the second run is refused (exit 2), R keeps the
    first run's signals, metrics and system as they were."""
    out = tmp_path / "R"
    first = subprocess.run(_run_command(fmu_dir, out, "--stop-time", "0.05", "--no-figures"),
                           cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert first.returncode == 0, first.stderr
    before = _files(out)
    assert {"signals.csv", "metrics.json", "system.ssp"} <= set(before)
    typo = subprocess.run(_run_command(fmu_dir, out, "--stop-time", "0.05", "--no-figures",
                                       "--set", "controller.kk1=3"),
                          cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert typo.returncode == 2 and "kk1" in typo.stderr, typo.stderr
    assert _files(out) == before


def test_reproduce_refuses_to_replace_the_users_report(fmu_dir, tmp_path):
    """reproduce's folder follows a run folder's rules (it once replaced a
    user's report.md without a word); --overwrite replaces it as for a run (run_folder's rule)."""
    out = tmp_path / "paper-figures"
    out.mkdir()
    (out / "report.md").write_text("my own report\n")
    command = [*CLI, "reproduce", "--out", str(out), "--fmu-dir", str(fmu_dir), "--quiet",
               "--stop-time", "0.02"]
    refused = subprocess.run(command, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert refused.returncode == 2, refused.stderr
    assert "report.md" in refused.stderr and "--overwrite" in refused.stderr
    assert (out / "report.md").read_text() == "my own report\n"
    assert not (out / "paper").exists()  # refused before anything ran

"""``timoshenko-cosim run`` (orchestration/cli/main.py) in a subprocess: overrides recorded, bad
input exit 2, Ctrl-C exit 130 with what was recorded kept."""

from __future__ import annotations

import subprocess
import sys

from fmpy.util import read_csv

from orchestration.system.ssp import read_system


def test_cli_run_and_errors(fmu_dir, tmp_path):
    command = [sys.executable, "-m", "orchestration.cli", "run", "paper", "--fmu-dir", str(fmu_dir),
               "--stop-time", "0.2", "--out", str(tmp_path / "run"), "--no-figures",
               "--set", "controller.k=25", "--set", "plant.paper_disturbances=false"]
    done = subprocess.run(command, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert "max_abs_error_rad" in done.stdout
    ssd = read_system(tmp_path / "run" / "system.ssp")
    assert ssd.component("controller").parameters["k"] == 25
    assert ssd.component("plant").parameters["paper_disturbances"] is False
    bad = subprocess.run(command[:-4] + ["--set", "plant.no_such_parameter=1"],
                         capture_output=True, text=True)
    assert bad.returncode == 2 and "has no variable 'no_such_parameter'" in bad.stderr


def test_ctrl_c_stops_the_run_and_keeps_what_was_recorded(fmu_dir, tmp_path):
    import signal
    import time

    out = tmp_path / "interrupted"
    process = subprocess.Popen(
        [sys.executable, "-m", "orchestration.cli", "run", "paper", "--fmu-dir", str(fmu_dir),
         "--stop-time", "600", "--out", str(out), "--no-figures", "--quiet"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:  # wait until the run has recorded a few rows
        csv = out / "signals.csv"
        if csv.is_file() and csv.stat().st_size > 20000:
            break
        time.sleep(0.2)
    process.send_signal(signal.SIGINT)
    _, stderr = process.communicate(timeout=60)
    assert process.returncode == 130, stderr
    assert "interrupted" in stderr
    on_disk = read_csv(out / "signals.csv")
    assert len(on_disk) > 10 and on_disk["time"][-1] < 600

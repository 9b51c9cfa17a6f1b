"""Every run can be stopped: a plant step too long to interrupt is refused,
absurd step counts are refused before the run, a second Ctrl-C ends a run at once with what
was recorded, Ctrl-C while the figures are drawn exits 130 without a traceback, and sweep
workers die with their parent."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from fmpy.util import read_csv

from fmi_harness import STATUS_DISCARD, STATUS_ERROR, FMICallException, module_command, started
from fmus.plant.arm import MAX_SUBSTEPS, ArmModel, ArmParameters
from processes import alive, children, is_worker, simulating
from orchestration.master.interrupts import MAX_STEPS, DeferredInterrupt, check_step_count

ROOT = Path(__file__).resolve().parents[2]


def _model(n_cells: int = 40) -> ArmModel:
    model = ArmModel(ArmParameters(), n_cells)
    model.set_paper_initial_state()
    return model


def _cli(*arguments) -> list[str]:
    return module_command("orchestration.cli", *arguments)


# ------------------------------------------------------------------------- plant sub-steps

def test_core_refuses_a_step_needing_too_many_substeps_at_once():
    model = _model()
    stable = model.stable_step()
    H = (MAX_SUBSTEPS + 1.5) * stable  # needs MAX_SUBSTEPS + 2 substeps
    before = model.get_state_vector().copy()
    started_at = time.perf_counter()
    with pytest.raises(ValueError) as refused:
        model.advance(0.0, H, lambda t: (0.0, 0.0, 0.0))
    assert time.perf_counter() - started_at < 0.05  # refused, not run
    message = str(refused.value)
    assert f"needs {MAX_SUBSTEPS + 2} substeps" in message
    assert repr(stable) in message and str(MAX_SUBSTEPS) in message
    np.testing.assert_array_equal(model.get_state_vector(), before)  # nothing advanced


def test_core_still_takes_a_step_just_inside_the_bound():
    model = _model()
    model.advance(0.0, 0.999 * MAX_SUBSTEPS * model.stable_step(), lambda t: (0.0, 0.0, 0.0))
    assert np.all(np.isfinite(model.get_state_vector()))


def test_fmu_discards_a_step_needing_too_many_substeps_with_the_message(fmu_dir):
    stable = _model().stable_step()  # the FMU's default grid is the core's default
    H = 1000.0
    with started(fmu_dir / "TimoshenkoArm.fmu") as instance:
        started_at = time.perf_counter()
        with pytest.raises(FMICallException) as failure:
            instance.do_step(0.0, H)
        assert time.perf_counter() - started_at < 1.0
        assert failure.value.status == STATUS_DISCARD
        errors = [text for status, _, text in instance.messages if status == STATUS_ERROR]
    assert any(f"needs {math.ceil(H / stable)} substeps" in text and repr(stable) in text
               for text in errors), errors


# ------------------------------------------------------------------------- step count

def test_step_count_limit_names_the_step_the_count_and_the_limit():
    check_step_count(1e-8, 10.0)  # exactly 10^9 steps: allowed
    with pytest.raises(ValueError) as refused:
        check_step_count(1e-300, 10.0)
    message = str(refused.value)
    assert "1e-300" in message and "1e+301" in message and f"{MAX_STEPS:.0e}" in message
    with pytest.raises(ValueError, match="infinitely many"):
        check_step_count(1e-300, 1e300)


def test_run_with_an_absurd_step_exits_2_at_once(fmu_dir, tmp_path):
    started_at = time.monotonic()
    done = subprocess.run(_cli("run", "free", "--step", "1e-300", "--fmu-dir", fmu_dir,
                               "--out", tmp_path / "out", "--quiet", "--no-figures"),
                          cwd=ROOT, capture_output=True, text=True, timeout=20)
    assert done.returncode == 2, done.stderr
    assert time.monotonic() - started_at < 10
    assert "step = 1e-300" in done.stderr and "1e+301" in done.stderr
    assert "Traceback" not in done.stderr


# ------------------------------------------------------------------------- Ctrl-C

def test_second_ctrl_c_ends_a_long_step_at_once_keeping_the_rows(fmu_dir, tmp_path):
    """Each doStep of 5 s at 4000 cells takes ~70000 substeps (seconds): the first Ctrl-C
    alone would wait for it, the second ends the process at once."""
    out = tmp_path / "out"
    process = subprocess.Popen(
        _cli("run", "free", "--step", "5", "--stop-time", "10", "--output-interval", "5",
             "--profile-interval", "5", "--set", "plant.n_cells=4000", "--fmu-dir", fmu_dir,
             "--out", out, "--quiet", "--no-figures"),
        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    signals_csv = out / "signals.csv"
    deadline = time.monotonic() + 15
    while not (signals_csv.exists() and simulating(process.pid)) and process.poll() is None \
            and time.monotonic() < deadline:
        time.sleep(0.02)
    time.sleep(1.0)  # initialised (well under a second), inside the first doStep
    assert process.poll() is None, process.communicate()
    process.send_signal(signal.SIGINT)
    time.sleep(0.2)
    process.send_signal(signal.SIGINT)
    second = time.monotonic()
    try:
        _, stderr = process.communicate(timeout=10)
    finally:
        process.kill()
    assert time.monotonic() - second < 2.0
    assert process.returncode == 130, stderr
    assert "Traceback" not in stderr
    rows = read_csv(signals_csv)
    assert rows["time"][0] == 0.0 and len(rows) < 3  # the start, not the end (t = 10 s)
    assert rows["plant.theta"][0] == pytest.approx(math.pi / 3 + 0.1)  # the paper's theta(0)


_FIGURE_INTERRUPTED = """
import os, signal, sys
import orchestration.figures as figures

drawn = figures.result_figures


class Finalised:
    def __del__(self):  # like matplotlib's weakref callbacks: an exception here is only printed
        os.kill(os.getpid(), signal.SIGINT)
        sum(range(100000))  # the handler runs here, inside the finaliser


def result_figures(*args, **kwargs):
    files = drawn(*args, **kwargs)
    Finalised()
    return files


figures.result_figures = result_figures
from orchestration.cli.main import main

code = main(sys.argv[1:])
sys.stdout.flush(); sys.stderr.flush()
os._exit(code)
"""


@pytest.mark.slow
def test_ctrl_c_while_figures_are_drawn_exits_130_without_traceback(fmu_dir, tmp_path):
    """SIGINT lands inside a finaliser during the figures (as it does in matplotlib's weakref
    callbacks): the default handler's KeyboardInterrupt there was printed with a traceback and
    lost, and the run exited 0."""
    out = tmp_path / "out"
    done = subprocess.run([sys.executable, "-c", _FIGURE_INTERRUPTED, "run", "free",
                           "--stop-time", "0.2", "--fmu-dir", str(fmu_dir), "--out", str(out),
                           "--quiet"], cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert done.returncode == 130, done.stdout + done.stderr
    assert "Traceback" not in done.stderr and "KeyboardInterrupt" not in done.stderr
    rows = read_csv(out / "signals.csv")  # the data is kept
    assert rows["time"][-1] == pytest.approx(0.2)
    assert (out / "metrics.json").is_file() and (out / "theta.png").is_file()


_CLOSING_INTERRUPTED = """
import os, signal, sys
import orchestration.master.simulation as master

closed = master.close_run


def close_run(*args, **kwargs):  # the signal arrives while the run's blocks are being freed
    os.kill(os.getpid(), getattr(signal, os.environ["THE_SIGNAL"]))
    sum(range(100000))  # the handler runs here, after the run's last check of the flag
    return closed(*args, **kwargs)


master.close_run = close_run
from orchestration.cli.main import main

code = main(sys.argv[1:])
sys.stdout.flush(); sys.stderr.flush()
os._exit(code)
"""


@pytest.mark.parametrize("name, status", [("SIGINT", 130), ("SIGTERM", 143)])
def test_signal_while_the_run_closes_its_blocks_stops_the_command(fmu_dir, tmp_path, name,
                                                                   status):
    """A signal after the last step, while the master closes the run (flushes its files, frees
    the blocks): the run's DeferredInterrupt noted it and was then restored without acting on
    it, and the command exited 0 as if never stopped. Now it exits 130 / 143 as the signal says,
    with every row recorded and metrics.json marked interrupted."""
    out = tmp_path / "out"
    done = subprocess.run([sys.executable, "-c", _CLOSING_INTERRUPTED, "run", "paper",
                           "--stop-time", "0.05", "--no-figures", "--fmu-dir", str(fmu_dir),
                           "--out", str(out), "--quiet"], cwd=ROOT, capture_output=True,
                          text=True, timeout=60, env={**os.environ, "THE_SIGNAL": name})
    assert done.returncode == status, done.stdout + done.stderr
    assert "Traceback" not in done.stderr
    rows = read_csv(out / "signals.csv")  # the whole run: its last step was taken
    assert rows["time"][-1] == pytest.approx(0.05)
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["failed"].startswith("interrupted at t = 0.05 s"), metrics["failed"]


_EXIT_INTERRUPTED = """
import os, signal, sys
import orchestration.system.ssp as ssp

removed = ssp.remove_extractions


def remove_extractions():  # the signal arrives while the command cleans up before it exits
    os.kill(os.getpid(), getattr(signal, os.environ["THE_SIGNAL"]))
    sum(range(100000))  # the handler runs here, after main() returned
    removed()


ssp.remove_extractions = remove_extractions
from orchestration.cli.main import entry_point

entry_point()
"""


@pytest.mark.parametrize("name, status", [("SIGINT", 130), ("SIGTERM", 143)])
def test_signal_while_the_command_exits_stops_it_without_traceback(fmu_dir, tmp_path, name,
                                                                   status):
    """A signal after the command's work, while the console script cleans up before it exits:
    the default handler's KeyboardInterrupt escaped with a traceback (the process then died
    by the signal). Now the command exits 130 / 143 as the signal says, and says so; the
    run's files are those of the finished run."""
    out = tmp_path / "out"
    done = subprocess.run([sys.executable, "-c", _EXIT_INTERRUPTED, "run", "paper",
                           "--stop-time", "0.05", "--no-figures", "--fmu-dir", str(fmu_dir),
                           "--out", str(out), "--quiet"], cwd=ROOT, capture_output=True,
                          text=True, timeout=60, env={**os.environ, "THE_SIGNAL": name})
    assert done.returncode == status, done.stdout + done.stderr
    assert "Traceback" not in done.stderr, done.stderr
    assert ("terminated (SIGTERM)" if name == "SIGTERM" else "interrupted") in done.stderr
    assert read_csv(out / "signals.csv")["time"][-1] == pytest.approx(0.05)
    assert json.loads((out / "metrics.json").read_text()).get("failed") is None  # it finished


def test_deferred_interrupt_acts_after_its_block_and_restores_the_handler():
    events = []

    class Finalised:
        def __del__(self):
            os.kill(os.getpid(), signal.SIGINT)
            sum(range(100000))
            events.append("finaliser ran to its end")

    previous = signal.getsignal(signal.SIGINT)
    with pytest.raises(KeyboardInterrupt):
        with DeferredInterrupt() as interrupt:
            Finalised()
            events.append("block ran to its end")
            assert interrupt.requested
    assert events == ["finaliser ran to its end", "block ran to its end"]
    assert signal.getsignal(signal.SIGINT) is previous


# ------------------------------------------------------------------------- sweep workers

@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_sweep_workers_exit_when_their_parent_is_killed(fmu_dir, tmp_path):
    spec = tmp_path / "slow.toml"
    spec.write_text('system = "free"\nstop_time = 10.0\n'
                    '[parameters]\n"plant.n_cells" = [4000, 3999]\n')
    parent = subprocess.Popen(_cli("sweep", spec, "--out", tmp_path / "out", "--fmu-dir", fmu_dir,
                                   "--workers", "2", "--quiet", "--no-figures"),
                              cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 15
        workers = []
        while time.monotonic() < deadline and parent.poll() is None:
            workers = [p for p in children(parent.pid) if is_worker(p)]
            if any(simulating(p) for p in workers):
                break
            time.sleep(0.05)
        assert any(simulating(p) for p in workers), "no worker started a point"
        os.kill(parent.pid, signal.SIGKILL)
        parent.wait(timeout=5)
        deadline = time.monotonic() + 4
        while time.monotonic() < deadline and any(alive(p) for p in workers):
            time.sleep(0.05)
        left = [p for p in workers if alive(p)]
    finally:
        parent.kill()
    for pid in left:
        os.kill(pid, signal.SIGKILL)
    assert not left, f"workers {left} outlived their parent"


_ORPHANED = """
import subprocess, sys, time
watcher = ("import os, threading, time\\n"
           "from orchestration.master.interrupts import _watch_parent\\n"
           "threading.Thread(target=_watch_parent, args=(os.getppid(),), daemon=True).start()\\n"
           "time.sleep(30)\\n")
child = subprocess.Popen([sys.executable, "-c", watcher])
time.sleep(1.5)  # the watcher is running, its parent alive: it must stay
print(child.pid, child.poll() is None, flush=True)
"""


@pytest.mark.slow
@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_parent_watch_thread_alone_ends_an_orphan(tmp_path):
    """The portable fallback without prctl: a process whose parent exits is gone within a
    poll or two of the thread, and not before."""
    done = subprocess.run([sys.executable, "-c", _ORPHANED], cwd=ROOT, capture_output=True,
                          text=True, timeout=20)
    pid, alive_with_parent = done.stdout.split()
    pid = int(pid)
    deadline = time.monotonic() + 3
    while time.monotonic() < deadline and alive(pid):
        time.sleep(0.05)
    orphan_left = alive(pid)
    if orphan_left:
        os.kill(pid, signal.SIGKILL)
    assert alive_with_parent == "True" and not orphan_left

"""One --step change, one command.

The stop time and the recording intervals must be whole numbers of steps. Those the user did
not set follow --step (the whole number of steps nearest each default, said once); those set
off the grid are one message naming each of them, the values next to them that work with the
step, and the steps near it that work with them. Before, `run paper --step 0.003` took three
errors in a row (stop time, then output interval, then profile interval), one per command.
"""

from __future__ import annotations

import csv
import re

import pytest

from orchestration.cli.main import main
from orchestration.master.timegrid import divides


def _rows(path):
    with open(path, newline="") as handle:
        return list(csv.DictReader(handle))


def test_a_step_change_alone_runs_with_the_recording_intervals_on_its_grid(fmu_dir, tmp_path,
                                                                          capsys):
    out = tmp_path / "run"
    status = main(["run", "paper", "--step", "0.003", "--stop-time", "0.027", "--no-figures",
                   "--fmu-dir", str(fmu_dir), "--out", str(out)])
    err = capsys.readouterr().err
    assert status == 0, err
    # 0.01 s is 3.33 steps of 3 ms: 3 steps; 0.05 s is 16.67: 17 steps
    assert err.count("note:") == 1
    assert ("output interval 0.009 s (default 0.01 s), profile interval 0.051 s "
            "(default 0.05 s)") in err
    times = [float(row["time"]) for row in _rows(out / "signals.csv")]
    assert times == pytest.approx([0.009 * k for k in range(4)], abs=1e-12)


def test_the_default_stop_time_follows_the_step_too_and_quiet_says_nothing(fmu_dir, tmp_path,
                                                                           capsys, monkeypatch):
    """--step 0.0007 with the default 10 s (14285.7 steps): 10.0002 s, 14286 steps; only the
    argument handling runs (the master is replaced by what checks the times it gets)."""
    from orchestration import api

    seen = {}

    def fake_simulate_system(system, *, options, **arguments):
        seen.update(vars(options))  # the RunOptions the command line made
        raise ValueError("stop here")

    monkeypatch.setattr(api, "simulate_system", fake_simulate_system)
    status = main(["run", "paper", "--step", "0.0007", "--quiet", "--fmu-dir", str(fmu_dir),
                   "--out", str(tmp_path / "run")])
    assert status == 2 and capsys.readouterr().err == "error: stop here\n"
    assert seen["stop_time"] == 10.0002 and seen["step"] == 0.0007
    assert all(divides(seen[name], 0.0007)
               for name in ("stop_time", "output_interval", "profile_interval"))


def test_an_impossible_combination_is_one_message_with_values_that_work(tmp_path, capsys):
    status = main(["run", "paper", "--step", "0.003", "--stop-time", "10", "--output-interval",
                   "0.01", "--profile-interval", "0.05", "--out", str(tmp_path / "run")])
    err = capsys.readouterr().err
    assert status == 2
    assert err.count("\n") == 1 and err.startswith("error: run: --step 0.003 s does not divide "
                                                   "--stop-time 10 s and --output-interval "
                                                   "0.01 s and --profile-interval 0.05 s")
    # each value it offers works: with the step, or (the steps) with every given length
    offered = dict(re.findall(r"(--[a-z-]+) ([0-9.]+(?: or [0-9.]+)*)", err.split(": ", 2)[2]))
    for option, length in (("--stop-time", 10), ("--output-interval", 0.01),
                           ("--profile-interval", 0.05)):
        values = [float(v) for v in offered[option].split(" or ")]
        assert len(values) == 2 and values[0] < length < values[1]
        assert all(divides(v, 0.003) for v in values)
    steps = [float(v) for v in offered["--step"].split(" or ")]
    assert steps and all(divides(length, s) for s in steps for length in (10, 0.01, 0.05))

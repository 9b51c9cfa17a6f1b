"""A process that hosted the project's pythonfmu FMUs exits cleanly, with status 0.

pythonfmu 0.7's library cannot be unloaded, and at exit it tears down in the wrong order: the
C++ destructor of its global ``shared_ptr<PyState>`` frees the PyState's block, then its
``__attribute__((destructor))`` assigns to the destroyed pointer and decrements a count inside
the freed block. glibc then aborted the README's `fmpy simulate build/fmus/TimoshenkoArm.fmu ...`
now and then ("corrupted double-linked list", exit status -6; 5 of 8 runs on a loaded machine).
The status layer (fmus/status_layer.c, release_at_exit) releases the PyState first.

Whether glibc notices the stray write depends on the heap's layout, so a plain run cannot show
it on demand: valgrind's memcheck sees the write into the freed block in every run of the old
layer (the first test). The second runs `fmpy simulate` of each pythonfmu FMU with the CPUs
busy; benchmarks/fmpy_exits.py runs it 50 times for every project FMU.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys

import pytest

from benchmarks.fmpy_exits import burning_cpus, run_once, simulate_command
from fmi_harness import private_env

PYTHON_FMUS = ("TimoshenkoArm", "FaultyActuator", "AdaptiveFTC", "BaselineController")

# a host that instantiates, steps and frees one FMU, then exits as fmpy simulate does: through
# the interpreter's teardown and exit()'s handlers
HOST = """
import sys
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
path = sys.argv[1]
description = read_model_description(path)
slave = FMU2Slave(guid=description.guid, unzipDirectory=extract(path), instanceName="host",
                  modelIdentifier=description.coSimulation.modelIdentifier)
slave.instantiate()
slave.setupExperiment(startTime=0.0)
slave.enterInitializationMode()
slave.exitInitializationMode()
slave.doStep(0.0, 1e-3)
slave.terminate()
slave.freeInstance()
"""


@pytest.mark.slow
def test_exit_touches_no_freed_memory_under_valgrind(fmu_dir, tmp_path):
    """memcheck reports no access to a freed block (the old layer: "Invalid read of size 4 at
    finalizePythonInterpreter ... inside a block of size 128 free'd" in every run)."""
    if shutil.which("valgrind") is None:
        pytest.skip("needs valgrind (apt-get install valgrind)")
    env = {**private_env(tmp_path), "PYTHONMALLOC": "malloc"}  # every Python block to malloc
    done = subprocess.run(["valgrind", "--error-limit=no", "--num-callers=20", sys.executable,
                           "-c", HOST, str(fmu_dir / "TimoshenkoArm.fmu")],
                          capture_output=True, text=True, env=env, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    assert "ERROR SUMMARY" in done.stderr  # valgrind ran the host to its end
    records = re.split(r"^==\d+== *$", done.stderr, flags=re.M)  # memcheck's error records
    freed = [record for record in records if "free'd" in record]
    assert not freed, "\n".join(freed)[:4000]


@pytest.mark.slow
def test_fmpy_simulate_of_each_python_fmu_exits_0_with_the_cpus_busy(fmu_dir, tmp_path):
    env = private_env(tmp_path)
    failures = []
    with burning_cpus(os.cpu_count() or 1):
        for name in PYTHON_FMUS:
            for run in range(2):
                output = tmp_path / f"{name}.csv"
                done = run_once(simulate_command(fmu_dir / f"{name}.fmu", output, stop_time=0.05),
                                env=env)
                if done.returncode != 0 or not output.is_file():
                    failures.append(f"{name} run {run + 1}: exit status {done.returncode}: "
                                    f"{done.stderr.strip()[-300:]}")
                output.unlink(missing_ok=True)
    assert not failures, "\n".join(failures)

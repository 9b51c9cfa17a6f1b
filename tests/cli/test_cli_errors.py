"""Every error of the command line is a sentence, never a traceback.

One table: each bad command line, the exit status it must end with (2: bad input, nothing
ran; 1: a run that failed) and words its message must contain (the bad thing named, the valid
names or the fix). Most run in this process through ``orchestration.cli.main.main``; the ones that
connect to a Dask scheduler or load a broken FMU run the console's module in a subprocess.
"""

from __future__ import annotations

import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

from orchestration.cli.main import main

ROOT = Path(__file__).resolve().parents[2]
TRACEBACK = "Traceback"
SHORT = ["--stop-time", "0.02", "--quiet", "--out", "{out}"]

SPECS = {  # name -> SPEC text (system "paper", short runs)
    "mass": '"plant.mass" = [1.0, 2.0]\n',
    "ghost": '"ghost.M" = [1.0, 2.0]\n',
    "step": '"plant.M" = [1.0, 2.0]\n',
    "twice": '"plant.M" = [1.0, 2.0]\nplant.M = [3.0]\n',
    "good": '"plant.M" = [1.0, 2.0]\n',
}
SPEC_SETTINGS = {"step": "step = 0.0007\n"}


def spec_text(name: str) -> str:
    return (f'name = "{name}"\nsystem = "paper"\nstop_time = 0.05\n{SPEC_SETTINGS.get(name, "")}'
            f'method = "grid"\n[parameters]\n{SPECS[name]}')


def _run(*argv):
    return ["run", "paper", "--fmu-dir", "{fmus}", *SHORT, *argv]


def _compare(*argv):
    return ["compare", "--fmu-dir", "{fmus}", "--quiet", "--out", "{out}", *argv]


def _sweep(name, *argv):
    return ["sweep", f"{{spec:{name}}}", "--fmu-dir", "{fmus}", "--quiet", "--out", "{out}",
            "--workers", "1", *argv]


# (argv, exit status, words of the message, in this process)
CASES = {
    # a parameter value outside the range the block declares: refused before the run
    "set-M-negative": (_run("--set", "plant.M=-1"), 2,
                       "plant.M = -1 is out of range: TimoshenkoArm declares M > 0 kg", True),
    "set-effectiveness-2": (_run("--set", "actuator.tip_force_effectiveness=2"), 2,
                            "tip_force_effectiveness = 2 is out of range: FaultyActuator "
                            "declares 0 < tip_force_effectiveness <= 1", True),
    # the open bound > 0 of what the blocks accept (declared min: the smallest positive double)
    "set-effectiveness-0": (_run("--set", "actuator.tip_force_effectiveness=0"), 2,
                            "tip_force_effectiveness = 0 is out of range: FaultyActuator "
                            "declares 0 < tip_force_effectiveness <= 1", True),
    "set-n_cells-1": (_run("--set", "plant.n_cells=1"), 2,
                      "plant.n_cells = 1 is out of range: TimoshenkoArm declares "
                      "2 <= n_cells <= 4000", True),
    "set-M-zero": (_run("--set", "plant.M=0"), 2,
                   "plant.M = 0 is out of range: TimoshenkoArm declares M > 0 kg", True),
    # inside every declared range but refused by the block (A_r > A_l): a failed run
    "set-crossings-crossed": (_run("--set", "actuator.tip_force_right_crossing=-0.5"), 1,
                              "FAILED: block 'actuator' (FaultyActuator", True),
    "set-unknown-component": (_run("--set", "plnt.M=2"), 2,
                              "no component 'plnt' in the system; did you mean 'plant'? "
                              "components: actuator, controller, plant", True),
    "stop-time-inf": (["run", "paper", "--stop-time", "inf", "--out", "{out}"], 2,
                      "--stop-time inf: must be a finite time > 0 s", True),
    "step-zero": (_run("--step", "0"), 2, "--step 0.0: must be a finite time > 0 s", True),
    "stop-time-not-whole-steps": (["run", "paper", "--stop-time", "0.0205", "--out", "{out}"], 2,
                                  "--step 0.001 s (the default) does not divide --stop-time "
                                  "0.0205 s (each must be a whole number of steps): --stop-time "
                                  "0.02 or 0.021 would work with it", True),
    "compare-stop-time-not-whole-steps": (["compare", "--stop-time", "0.0205", "--out", "{out}"],
                                          2, "does not divide --stop-time 0.0205 s", True),
    "output-interval-not-whole-steps": (_run("--output-interval", "0.0015"), 2,
                                        "does not divide --output-interval 0.0015 s (each must "
                                        "be a whole number of steps): --output-interval 0.001 or "
                                        "0.002 would work with it", True),
    "output-interval-nan": (_run("--output-interval", "nan"), 2,
                            "--output-interval nan: must be a finite time > 0 s", True),
    "unknown-system": (["run", "papr", "--stop-time", "0.02", "--out", "{out}"], 2,
                       "system 'papr' is neither a built-in system nor an existing file; "
                       "did you mean 'paper'?", True),
    "out-is-a-file": (["run", "paper", "--fmu-dir", "{fmus}", "--stop-time", "0.02",
                       "--quiet", "--out", "{file}"], 2,
                      "output folder {file}: {file} is a file, not a folder", True),
    "out-below-a-file": (["run", "paper", "--fmu-dir", "{fmus}", "--stop-time", "0.02",
                          "--quiet", "--out", "{file}/sub"], 2,
                         "output folder {file}/sub: {file} is a file, not a folder", True),
    "out-unwritable": (["run", "paper", "--fmu-dir", "{fmus}", "--stop-time", "0.02",
                        "--quiet", "--out", "/proc/timoshenko-cosim-test"], 2,
                       "output folder /proc/timoshenko-cosim-test: cannot write there", True),
    "replace-unknown-component": (_run("--replace", "foo={fmus}/FaultyActuator.fmu"), 2,
                                  "no component 'foo' in system 'paper'; components: "
                                  "actuator, controller, plant", True),
    "replace-without-equals": (_run("--replace", "actuator"), 2,
                               "--replace 'actuator': expected COMPONENT=PATH.fmu", True),
    "replace-fmu-without-binaries": (_run("--replace", "actuator={nobin}"), 2,
                                     "component 'actuator': {nobin} has no binary for this "
                                     "platform", True),
    # in a fresh process: without the check, pythonfmu crashes the process (SIGSEGV)
    "replace-fmu-without-python-code": (_run("--replace", "actuator={nocode}"), 2,
                                        "{nocode} is a pythonfmu FMU without its Python code",
                                        False),
    # in a fresh process: this one may have imported the bundle from the intact FMU
    "instantiation-fails": (_run("--replace", "actuator={nobundle}"), 1,
                            "FAILED: block 'actuator' (FaultyActuator, FMU {nobundle}) failed at "
                            "t = 0 s: Failed to instantiate", False),
    "compare-stop-time-0": (_compare("--stop-time", "0"), 2,
                            "compare: --stop-time 0.0: must be a finite time > 0 s", True),
    "compare-set-unknown-parameter": (_compare("--stop-time", "0.02", "--set", "plant.mass=2"),
                                      2, "TimoshenkoArm has no variable 'mass'; its parameters: "
                                         "EI, I_h, I_rho, J, K, M,", True),
    "build-unknown-model": (["build", "NoSuchModel", "--out", "{out}"], 2,
                            "unknown FMU 'NoSuchModel'; known: TimoshenkoArm", True),
    "build-typo": (["build", "TimoshenkoArn", "--out", "{out}"], 2,
                   "did you mean 'TimoshenkoArm' or 'TimoshenkoArmC'?", True),
    "ssp-unknown-system": (["ssp", "nosuch", "--out", "{out}"], 2,
                           "unknown system 'nosuch'; known: paper, baseline, free", True),
    "ssp-typo": (["ssp", "papr", "--out", "{out}"], 2, "did you mean 'paper'?", True),
    "sweep-unknown-parameter": (_sweep("mass"), 2,
                                "[parameters] plant.mass: TimoshenkoArm has no variable 'mass'",
                                True),
    "sweep-unknown-component": (_sweep("ghost"), 2, "[parameters] ghost.M: no component "
                                                    "'ghost'", True),
    "sweep-step-rule": (_sweep("step"), 2, "stop_time - start_time = 0.05 s must be a positive "
                                           "integer multiple of the communication step "
                                           "0.0007 s", True),
    "sweep-parameter-twice": (_sweep("twice"), 2, "plant.M is given twice", True),
    "sweep-metric-typo": (_sweep("good", "--metric", "max_abs_eror"), 2,
                          "unknown metric 'max_abs_eror'; did you mean", True),
    "sweep-dead-scheduler": (_sweep("good", "--scheduler", "tcp://127.0.0.1:1",
                                    "--scheduler-timeout", "1"), 2,
                             "--scheduler tcp://127.0.0.1:1: no Dask scheduler answered", False),
    "sweep-malformed-scheduler": (_sweep("good", "--scheduler", "nonsense"), 2,
                                  "--scheduler nonsense: no Dask scheduler answered", False),
}


#: broken copies of the project's actuator FMU: {placeholder: files left out (name prefixes)}
BROKEN = {
    "{nobin}": ("binaries/",),
    "{nocode}": ("resources/",),  # pythonfmu 0.7 would crash the process instantiating it
    # the entry module without the code bundle it imports: fmi2Instantiate fails
    "{nobundle}": ("resources/_faultyactuator_",),
}


@pytest.fixture(scope="module")
def broken_fmus(fmu_dir, tmp_path_factory) -> dict[str, Path]:
    made = {}
    for place, left_out in BROKEN.items():
        path = tmp_path_factory.mktemp(place.strip("{}")) / "FaultyActuator.fmu"
        with zipfile.ZipFile(fmu_dir / "FaultyActuator.fmu") as source, \
                zipfile.ZipFile(path, "w") as target:
            kept = [i for i in source.infolist() if not i.filename.startswith(left_out)]
            assert len(kept) < len(source.infolist())
            for item in kept:
                target.writestr(item, source.read(item))
        made[place] = path
    return made


@pytest.mark.parametrize("case", list(CASES))
def test_a_bad_command_line_gets_one_message_and_its_exit_status(case, fmu_dir, broken_fmus,
                                                                 tmp_path, capsys):
    argv, status, words, in_process = CASES[case]
    places = {"{fmus}": str(fmu_dir), "{out}": str(tmp_path / "out"),
              "{file}": str(tmp_path / "afile"),
              **{place: str(path) for place, path in broken_fmus.items()}}
    (tmp_path / "afile").write_text("not a folder\n")
    for name in SPECS:
        (tmp_path / f"{name}.toml").write_text(spec_text(name))
        places[f"{{spec:{name}}}"] = str(tmp_path / f"{name}.toml")

    def filled(text: str) -> str:
        for place, value in places.items():
            text = text.replace(place, value)
        return text

    argv, words = [filled(a) for a in argv], filled(words)
    if in_process:
        code = main(argv)  # an exception escaping it is the traceback the console would print
        stderr = capsys.readouterr().err
    else:
        done = subprocess.run([sys.executable, "-m", "orchestration.cli", *argv], cwd=tmp_path,
                              capture_output=True, text=True, timeout=120,
                              env={**os.environ, "PYTHONPATH": str(ROOT)})
        code, stderr = done.returncode, done.stderr
    assert TRACEBACK not in stderr, stderr
    assert code == status, stderr
    assert words in stderr, stderr


def test_a_reader_that_stops_early_changes_neither_the_work_nor_the_status(fmu_dir, tmp_path):
    """`timoshenko-cosim ssp | head -1`: the pipe closes before the first line; every file is
    still written, the status is 0 and nothing (no BrokenPipeError) is printed."""
    out = tmp_path / "ssp"
    process = subprocess.Popen([sys.executable, "-m", "orchestration.cli", "ssp", "--out",
                                str(out), "--fmu-dir", str(fmu_dir)], cwd=tmp_path,
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                               env={**os.environ, "PYTHONPATH": str(ROOT)})
    process.stdout.close()  # no reader left: every write gets EPIPE
    err = process.stderr.read()
    assert process.wait() == 0, err
    assert TRACEBACK not in err and "BrokenPipe" not in err, err
    assert sorted(p.name for p in out.iterdir()) == sorted(
        f"{name}.{kind}" for name in ("paper", "baseline", "free") for kind in ("ssp", "ssd"))

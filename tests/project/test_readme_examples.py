"""The examples of the README and of the docs/ pages run as written, from a checkout, and
write only below results/.

The shell lines of README.md's and docs/*.md's code blocks (indented, or fenced as sh or without a language)
that run the simulation itself, `timoshenko-cosim run ...`, `fmpy simulate ...` and the
`timoshenko-cosim container ...` they simulate (and the `mkdir` before them), run one after the
other in a scratch checkout: `examples/` of this
repository, `build/fmus` with the session's FMUs (and the native ones where gcc is found), the
commands found on PATH as after `. .venv/bin/activate`. The Python API examples
(docs/python-api.md) run too. The
other examples (builds, sweeps, third-party masters, benchmarks) are long or need extras: they
are run by hand (see the issue's report), and their code is tested elsewhere.
"""

from __future__ import annotations

import csv
import json
import os
import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
README = ROOT / "README.md"
#: the README, then the site's pages: each page's `mkdir` comes before the lines that need it
DOCUMENTS = [README, *sorted((ROOT / "docs").glob("*.md"))]
PYTHON_API = ROOT / "docs" / "python-api.md"
# files the README says stand for the reader's own: a line naming one is not run
PLACEHOLDERS = ("MyBaseline.fmu", "build/foreign_msd/")  # the latter: built by a python line
SHELL_OPERATORS = {"&&", "||", "|", ";", ">", ">>", "<", "&"}


def code_lines(text: str) -> list[str]:
    """The lines of the Markdown text's shell code blocks, continuations joined, '$ ' dropped."""
    lines, fence = [], None
    for line in text.splitlines():
        stripped = line.strip()
        if stripped.startswith("```"):
            fence = None if fence is not None else stripped[3:].strip()
            continue
        if fence is not None:
            if fence in ("", "sh", "bash", "console"):
                lines.append(line)
        elif line.startswith("    "):
            lines.append(line[4:])
    joined, pending = [], ""
    for line in lines:
        if line.rstrip().endswith("\\"):
            pending += line.rstrip()[:-1] + " "
            continue
        command = (pending + line).strip()
        pending = ""
        joined.append(command[2:] if command.startswith("$ ") else command)
    return joined


def simulation_commands(text: str) -> list[list[str]]:
    """The runnable `timoshenko-cosim run`, `fmpy simulate` and `mkdir` lines, as argv."""
    commands = []
    for line in code_lines(text):
        try:
            argv = shlex.split(line, comments=True)
        except ValueError:
            continue
        if not argv or SHELL_OPERATORS & set(argv) or any(p in line for p in PLACEHOLDERS):
            continue
        if any(a.startswith("[") for a in argv):  # a synopsis: [OPTIONAL] arguments
            continue
        if argv[0] == "mkdir" or argv[:2] in (["timoshenko-cosim", "run"], ["fmpy", "simulate"],
                                              ["timoshenko-cosim", "container"]):
            commands.append(argv)
    return commands


def _option(argv: list[str], name: str, default=None):
    return argv[argv.index(name) + 1] if name in argv else default


def test_code_lines_finds_indented_fenced_and_continued_commands():
    text = ("Intro\n\n    # a comment\n    fmpy simulate A.fmu \\\n        --stop-time 1\n\n"
            "```sh\n$ timoshenko-cosim run paper --out results/x   # why\n```\n"
            "```toml\nstop_time = 1\n```\n"
            "    timoshenko-cosim run [paper|free] --stop-time T\n"
            "    timoshenko-cosim run baseline --replace controller=MyBaseline.fmu\n"
            "    mkdir -p results && cd results\n")
    assert simulation_commands(text) == [
        ["fmpy", "simulate", "A.fmu", "--stop-time", "1"],
        ["timoshenko-cosim", "run", "paper", "--out", "results/x"]]


@pytest.fixture(scope="module")
def checkout(fmu_dir, tmp_path_factory) -> Path:
    """A scratch folder laid out as a checkout after the Quick start's build."""
    folder = tmp_path_factory.mktemp("checkout")
    (folder / "examples").symlink_to(ROOT / "examples")
    fmus = folder / "build" / "fmus"
    fmus.mkdir(parents=True)
    for fmu in fmu_dir.glob("*.fmu"):
        (fmus / fmu.name).symlink_to(fmu)
    if shutil.which("gcc"):  # the native twins (their Python twins are the session's)
        from fmus.native import NATIVE_BLOCKS

        subprocess.run([sys.executable, "-m", "orchestration.cli", "build", "--out", str(fmus),
                        *NATIVE_BLOCKS], cwd=ROOT, check=True, capture_output=True)
    return folder


def _environment() -> dict[str, str]:
    """This Python's scripts first on PATH, as with the venv active."""
    bin_dir = str(Path(sys.executable).parent)
    return {**os.environ, "PATH": bin_dir + os.pathsep + os.environ.get("PATH", "")}


def _problems(argv: list[str], done: subprocess.CompletedProcess, folder: Path,
              top_before: set[str]) -> list[str]:
    """What is wrong with one example's run (empty: nothing)."""
    problems = []
    if done.returncode != 0:
        problems.append(f"exit status {done.returncode}")
    if "Traceback" in done.stderr:
        problems.append("a traceback")
    new_top = sorted(set(os.listdir(folder)) - top_before - {"results"})
    if new_top:
        problems.append(f"wrote {new_top} into the checkout's top folder")
    if argv[:2] == ["fmpy", "simulate"]:
        output = _option(argv, "--output-file")
        if output is None:
            problems.append("fmpy simulate without --output-file writes no result")
        elif not (folder / output).is_file():
            problems.append(f"no {output}")
        else:
            with open(folder / output, newline="") as handle:
                last = list(csv.reader(handle))[-1]
            if float(last[0]) != pytest.approx(float(_option(argv, "--stop-time", "1"))):
                problems.append(f"{output} ends at t = {last[0]}, not at --stop-time")
    if argv[:2] == ["timoshenko-cosim", "run"] and done.returncode == 0:
        out = folder / _option(argv, "--out", f"results/{argv[2]}")
        if not (out / "metrics.json").is_file():
            problems.append(f"no {out.relative_to(folder)}/metrics.json")
    return problems


@pytest.mark.slow
def test_documented_simulation_commands_run_as_written(checkout):
    commands = [argv for document in DOCUMENTS for argv in simulation_commands(document.read_text())]
    programs = {tuple(argv[:2]) for argv in commands}
    assert {("timoshenko-cosim", "run"), ("fmpy", "simulate")} <= programs, commands
    failures = []
    for argv in commands:
        needs = [a.split("=", 1)[-1] for a in argv if "build/fmus/" in a]
        if any(not (checkout / path).exists() for path in needs):
            continue  # the C actuator where gcc is missing
        top_before = set(os.listdir(checkout))
        done = subprocess.run(argv, cwd=checkout, env=_environment(), capture_output=True,
                              text=True, timeout=300)
        problems = _problems(argv, done, checkout, top_before)
        if problems:
            failures.append(f"{shlex.join(argv)}\n  {'; '.join(problems)}\n"
                            f"  stderr: {done.stderr[-600:]}")
    assert not failures, "documented examples that do not run as written:\n" + "\n".join(failures)


@pytest.mark.slow
def test_python_api_example_runs(checkout):
    """The first ```python block of docs/python-api.md (a 10 s run into results/faulty)."""
    section = PYTHON_API.read_text()
    example = re.search(r"```python\n(.*?)```", section, re.S).group(1)
    top_before = set(os.listdir(checkout))
    done = subprocess.run([sys.executable, "-c", example], cwd=checkout, env=_environment(),
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert set(os.listdir(checkout)) - top_before <= {"results"}
    out = re.search(r'out_dir="([^"]+)"', example).group(1)
    metrics = json.loads((checkout / out / "metrics.json").read_text())
    # the example's printed number is the metric it names
    assert float(done.stdout.split()[-1]) == pytest.approx(metrics["max_abs_error_last_half_rad"])


@pytest.mark.slow
def test_prepared_system_example_runs(checkout):
    """The second ```python block of docs/python-api.md: three runs of a prepared native paper
    system, each printing its fault level and its metric; the fault levels take effect."""
    if not shutil.which("gcc"):
        pytest.skip("the example runs the native blocks, which need gcc")
    section = PYTHON_API.read_text()
    example = re.findall(r"```python\n(.*?)```", section, re.S)[1]
    assert "prepare_system" in example
    done = subprocess.run([sys.executable, "-c", example], cwd=checkout, env=_environment(),
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    rows = [line.split() for line in done.stdout.splitlines()]
    assert [float(r[0]) for r in rows] == [1.0, 0.5, 0.1]
    errors = [float(r[1]) for r in rows]
    assert all(0 < e < 0.1 for e in errors) and len(set(errors)) == 3

"""Property-based fuzzing of what the project reads from outside.

Three generators (hypothesis):

- argument lists for every ``timoshenko-cosim`` subcommand (the registry's,
  ``orchestration.cli.subcommands``) with valid and invalid options and values (0, -1, nan, inf, 1e-300, 1e300, huge
  integers, empty strings, unknown names, well- and ill-formed ``--set``/``--replace``/
  ``--map``/``--envelope`` entries and sweep SPECs, paths that do not exist or are files or
  folders);
- mutations of the paper's ``.ssd`` (elements and attributes removed, duplicated, retyped or
  given odd values, with lxml), run through ``timoshenko-cosim run``;
- FMU-state byte strings (random, mutations of a real serialized state, with and without a
  repaired checksum) through fmpy's deserialize, set and doStep on the four pythonfmu FMUs.

For every example: the exit status is 0, 1, 2 or 130 (a state host: 0), no Python traceback is
printed, no signal ended the process, and nothing was written outside the run's output folder,
the cache (``$TIMOSHENKO_COSIM_CACHE``) and the temporary folder (``$TMPDIR``), all pointed into
the test's folder: each CLI example runs in a fresh empty working folder that must stay empty,
the rest of the test's folder (the input files, the FMUs) must not change, nor may the
repository's tracked tree (``git status --porcelain`` before and after the module). Runs are
kept short: every ``run``/``compare`` gets a small ``--stop-time`` unless the example is about
the stop time (then its odd values are refused or short).

The default profile is bounded (about a minute on two cores, derandomized, so CI sees the same
examples every time); ``TIMOSHENKO_FUZZ=long`` runs ten times as many random examples
(``TIMOSHENKO_FUZZ=long python -m pytest tests/cli/test_fuzz.py``).
"""

from __future__ import annotations

import copy
import json
import math
import os
import pickle
import shutil
import struct
import subprocess
import sys
import zlib
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, Phase, given, settings, strategies as st  # noqa: E402

from fmus.blocks import BLOCKS  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
TESTS = Path(__file__).resolve().parents[1] / "support"  # the helpers a subprocess imports
PYTHON_FMUS = tuple(BLOCKS)
ALLOWED_STATUS = {0, 1, 2, 130}
TRACEBACK = "Traceback (most recent call last)"
PARALLEL = 2          # CLI examples run at once (the machine's cores)
RUN_TIMEOUT = 180     # s; a hang fails the example

_LONG = os.environ.get("TIMOSHENKO_FUZZ", "") == "long"


def _fuzz_settings(batches: int):
    """``batches`` examples (each a batch of CLI runs in parallel); the long profile 10x, random."""
    return settings(max_examples=batches * (10 if _LONG else 1), deadline=None,
                    derandomize=not _LONG, database=None, print_blob=True,
                    phases=list(Phase) if _LONG else [Phase.explicit, Phase.generate],
                    suppress_health_check=list(HealthCheck))


# ------------------------------------------------------------------ the watched folder
class Workspace:
    """The test's folder: inputs/ (watched), cache/, runs/<n>/{cwd,out,tmp}."""

    def __init__(self, root: Path, fmu_dir: Path):
        self.root, self.fmu_dir = root, fmu_dir
        self.inputs, self.cache = root / "inputs", root / "cache"
        self.counter = 0
        for folder in (self.inputs, self.cache, root / "runs"):
            folder.mkdir()

    def new_run(self) -> Path:
        self.counter += 1
        run = self.root / "runs" / str(self.counter)
        for name in ("cwd", "out", "tmp"):
            (run / name).mkdir(parents=True)
        return run

    def env(self, run: Path) -> dict[str, str]:
        return {**os.environ, "TIMOSHENKO_COSIM_CACHE": str(self.cache),
                "TMPDIR": str(run / "tmp"), "MPLCONFIGDIR": str(self.cache / "matplotlib"),
                "MPLBACKEND": "Agg", "PYTHONDONTWRITEBYTECODE": "1"}

    def snapshot(self) -> dict[str, tuple]:
        """Every file and folder outside the allowed ones, with size and mtime."""
        seen = {}
        for top in (self.root, self.fmu_dir):
            for folder, dirs, files in os.walk(top):
                here = Path(folder)
                if here in (self.cache, self.root / "runs"):   # runs: checked by _check
                    dirs[:] = []
                    continue
                for name in files + dirs:
                    path = here / name
                    info = path.lstat()
                    seen[str(path)] = (info.st_size, info.st_mtime_ns) if name in files else ()
        return seen


def _git_status() -> str:
    done = subprocess.run(["git", "status", "--porcelain", "--untracked-files=all"], cwd=ROOT,
                          capture_output=True, text=True)
    return done.stdout if done.returncode == 0 else "(no git)"


@pytest.fixture(scope="module")
def workspace(fmu_dir, tmp_path_factory):
    """The watched folder with the input files the generators name; the repository's tracked
    tree is checked before and after the whole module."""
    before = _git_status()
    ws = Workspace(tmp_path_factory.mktemp("fuzz"), fmu_dir)
    from orchestration.system.ssp import write_ssd, write_ssp
    from orchestration.system.builtin import builtin_system

    system_dir = ws.inputs / "system"
    system_dir.mkdir()
    for fmu in fmu_dir.glob("*.fmu"):
        shutil.copy(fmu, system_dir / fmu.name)
    paper = builtin_system("paper", system_dir, 0.05)
    write_ssd(paper, system_dir / "paper.ssd")
    write_ssp(paper, ws.inputs / "paper.ssp")
    (ws.inputs / "notes.txt").write_text("not an FMU, not a system, not a SPEC\n")
    (ws.inputs / "folder.fmu").mkdir()
    (ws.inputs / "empty.ssp").write_bytes(b"")
    yield ws
    assert _git_status() == before, "the fuzzed runs changed the repository's tree"


# ------------------------------------------------------------------ one CLI example
def _run_cli(ws: Workspace, argv_of) -> tuple[list[str], subprocess.CompletedProcess, Path]:
    """``argv_of(run)`` (the example's arguments, given its folder) run as timoshenko-cosim."""
    run = ws.new_run()
    argv = [str(a) for a in argv_of(run)]
    try:
        done = subprocess.run([sys.executable, "-m", "orchestration.cli", *argv], cwd=run / "cwd",
                              env=ws.env(run), capture_output=True, text=True,
                              timeout=RUN_TIMEOUT, stdin=subprocess.DEVNULL)
    except subprocess.TimeoutExpired as error:
        done = subprocess.CompletedProcess(error.cmd, "timeout", str(error.stdout),
                                           str(error.stderr))
    return argv, done, run


def _check(argv, done, run: Path, allowed=ALLOWED_STATUS) -> None:
    shown = f"timoshenko-cosim {' '.join(map(repr, argv))}\nstatus {done.returncode}\n" \
            f"stdout:\n{done.stdout[-2000:]}\nstderr:\n{done.stderr[-4000:]}"
    assert done.returncode != "timeout", f"the run hung:\n{shown}"
    assert done.returncode >= 0, f"ended by signal {-done.returncode}:\n{shown}"
    assert done.returncode in allowed, f"exit status outside {sorted(allowed)}:\n{shown}"
    assert TRACEBACK not in done.stdout + done.stderr, f"a traceback:\n{shown}"
    assert list((run / "cwd").iterdir()) == [], f"wrote into its working folder:\n{shown}"
    assert sorted(p.name for p in run.iterdir()) == ["cwd", "out", "tmp"], \
        f"wrote beside its output folder:\n{shown}"


def _run_batch(ws: Workspace, examples) -> None:
    """The examples (functions run -> argv) at once; then every property of each."""
    before = ws.snapshot()
    with ThreadPoolExecutor(PARALLEL) as pool:
        results = list(pool.map(lambda argv_of: _run_cli(ws, argv_of), examples))
    for argv, done, run in results:
        _check(argv, done, run)
    after = ws.snapshot()
    changed = sorted(set(before.items()) ^ set(after.items()))
    assert not changed, (f"written outside out/, cache/ and tmp/: {changed[:10]}\n"
                         + "\n".join(" ".join(argv) for argv, _, _ in results))


# ------------------------------------------------------------------ CLI strategies
ODD_NUMBERS = ["0", "-1", "nan", "inf", "-inf", "1e-300", "1e300", "-0",
               "123456789012345678901234567890", "", "abc", "0x10", "1e", " 1"]
SHORT_STOP = ["0.01", "0.02", "0.003"]
NAMES = ["paper", "baseline", "free", "unknown", ""]
PARAMETERS = ["actuator.tip_force_effectiveness", "actuator.hub_torque_right_crossing",
              "actuator.tip_force_failure_time", "controller.M", "controller.k1",
              "controller.derivative_mode", "controller.qhat_initial[3]",
              "controller.qhat_initial[99]", "controller.Qhat_initial[1]", "plant.N", "plant.M",
              "plant.arm_length", "plant.nope", "nope.x", "actuator", ".", "plant.", "theta_d"]
VARIABLES = ["plant.theta", "plant.*", "actuator.tip_moment", "controller.u1", "*", "",
             "nope.theta", "plant.nope", "plant.theta["]


def _value(numbers=ODD_NUMBERS):
    return st.one_of(st.sampled_from(numbers), st.sampled_from(["0.1", "3", "2", "1", "40"]),
                     st.floats(allow_nan=True, allow_infinity=True).map(repr),
                     st.integers(-2 ** 70, 2 ** 70).map(str),
                     st.text(st.characters(codec="utf-8", exclude_characters="\x00"), max_size=6))  # argv has no NUL


def _assignment(names):
    """NAME=VALUE entries, well- and ill-formed."""
    return st.one_of(st.builds(lambda n, v: f"{n}={v}", st.sampled_from(names), _value()),
                     st.sampled_from(["=", "==", "x", "=1", "plant.N", "actuator.a=b=c", ""]))


def _path_choice(ws_inputs: str):
    """A path kind, resolved against the inputs folder and the run's folder."""
    return st.sampled_from(["missing", "missing.fmu", "notes.txt", "folder.fmu", "fmu:FaultyActuator",
                            "fmu:BaselineController", "fmu:TimoshenkoArm", "paper.ssd",
                            "paper.ssp", "empty.ssp", "run-out", "absolute-dir"])


def _resolve(kind: str, ws: Workspace, run: Path) -> str:
    if kind.startswith("fmu:"):
        return str(ws.fmu_dir / f"{kind[4:]}.fmu")
    return str({"missing": run / "out" / "nowhere" / "x", "missing.fmu": ws.inputs / "no.fmu",
                "notes.txt": ws.inputs / "notes.txt", "folder.fmu": ws.inputs / "folder.fmu",
                "paper.ssd": ws.inputs / "system" / "paper.ssd",
                "paper.ssp": ws.inputs / "paper.ssp", "empty.ssp": ws.inputs / "empty.ssp",
                "run-out": run / "out", "absolute-dir": ws.inputs}[kind])


@st.composite
def run_options(draw, command: str):
    """(option list with placeholders, whether the stop time is fuzzed) for run/compare."""
    options: list = []
    odd_stop = draw(st.integers(0, 5)) == 0
    options += ["--stop-time", draw(_value()) if odd_stop else draw(st.sampled_from(SHORT_STOP))]
    if draw(st.booleans()):
        options += ["--step", draw(st.one_of(_value(), st.sampled_from(["1e-3", "0.002", "0.01"])))]
    for _ in range(draw(st.integers(0, 2))):
        options += ["--set", draw(_assignment(PARAMETERS))]
    for _ in range(draw(st.integers(0, 1))):
        options += ["--envelope", draw(st.one_of(st.just("off"), _assignment(VARIABLES)))]
    if command == "compare":
        for option in ("--set-proposed", "--set-baseline"):
            if draw(st.integers(0, 2)) == 0:
                options += [option, draw(_assignment(PARAMETERS))]
    if command == "run":
        for option in ("--output-interval", "--profile-interval"):
            if draw(st.integers(0, 3)) == 0:
                options += [option, draw(_value())]
        if draw(st.integers(0, 2)) == 0:
            options += ["--replace", ("assign", draw(st.sampled_from(
                ["actuator", "controller", "plant", "nope", ""])), draw(_path_choice("")))]
        for _ in range(draw(st.integers(0, 1))):
            options += ["--map", draw(_assignment(["controller.theta", "controller.k",
                                                   "actuator.x", "nope.y", "controller."]))]
        for option, values in (("--ordering", ["jacobi", "gauss-seidel", "sideways"]),
                               ("--stepping", ["auto", "python", "compiled", "quantum"]),
                               ("--blocks", ["native", "python", "C"]),
                               ("--ssp-size-limit", ODD_NUMBERS + ["0.001", "300"])):
            if draw(st.integers(0, 3)) == 0:
                options += [option, draw(st.sampled_from(values))]
        for flag in ("--allow-external-fmus", "--overwrite"):
            if draw(st.integers(0, 3)) == 0:
                options.append(flag)
        options.append("--no-figures" if draw(st.integers(0, 4)) else "--quiet")
    options.append("--quiet")
    if draw(st.integers(0, 3)) == 0:
        options += ["--unknown-option", draw(_value())]
    return options


def _run_arguments(draw) -> list:
    return [draw(st.one_of(st.sampled_from(NAMES), _path_choice("").map(lambda k: ("path", k)))),
            *draw(run_options("run"))]


def _ssp_arguments(draw) -> list:
    parts = draw(st.lists(st.sampled_from(NAMES), max_size=2))
    if draw(st.booleans()):
        parts += ["--stop-time", draw(_value())]
    return parts


def _sweep_arguments(draw) -> list:
    parts = [("spec", draw(sweep_spec()))]
    parts += draw(st.lists(st.sampled_from(
        [["--dry-run"], ["--dry-run"], ["--workers", "1"], ["--workers", "0"],
         ["--workers", "-1"], ["--workers", "x"], ["--figures-only"], ["--retry-failed"],
         ["--metric", "nope"], ["--metric", "rms_error_rad"], ["--scheduler", "tcp://127.0.0.1:9"]]),
        max_size=2).map(lambda lists: sum(lists, [])))
    return parts + ["--no-figures", "--quiet"]


def _params_arguments(draw) -> list:
    parts = draw(st.lists(st.one_of(
        st.sampled_from([*NAMES, "plant", "actuator", "paper.", ".plant", "baseline.controller",
                         "free.ghost", "x.fmu", "x.ssp"]),
        _path_choice("").map(lambda k: ("path", k))), max_size=2))
    return parts + draw(st.sampled_from([[], ["--json"], ["--markdown"], ["--json", "--markdown"]]))


def _figures_arguments(draw) -> list:
    parts = draw(st.lists(_path_choice("").map(lambda k: ("path", k)), max_size=2))
    return parts + draw(st.sampled_from([[], ["--compare"], ["--figure-format", "svg"],
                                         ["--figure-format", "gif"]]))


def _container_arguments(draw) -> list:
    parts = [draw(st.one_of(st.sampled_from(NAMES), _path_choice("").map(lambda k: ("path", k))))]
    if draw(st.booleans()):
        parts += ["--step", draw(st.one_of(_value(), st.sampled_from(["1e-3", "0.002"])))]
    for _ in range(draw(st.integers(0, 2))):
        parts += ["--set", draw(_assignment(PARAMETERS))]
    if draw(st.integers(0, 2)) == 0:
        parts += ["--replace", ("assign", draw(st.sampled_from(
            ["actuator", "controller", "nope"])), draw(_path_choice("")))]
    return parts


def _new_arguments(draw) -> list:
    return [draw(st.sampled_from(["controller", "actuator", "plant", "observer", ""])),
            draw(st.sampled_from(["MyLaw", "my-law", "1st", "", "TimoshenkoArm", "x" * 300]))]


def _reproduce_arguments(draw) -> list:
    # its hidden --stop-time keeps the three runs short
    return ["--stop-time", draw(st.sampled_from(["0.01", "0", "nan"])), "--quiet"]


#: per subcommand of the registry, a strategy of its arguments (the test below checks that
#: every subcommand has one); --out and --fmu-dir are added to those whose parser has them
SUBCOMMAND_ARGUMENTS = {
    "run": _run_arguments,
    "compare": lambda draw: draw(run_options("compare")),
    "ssp": _ssp_arguments,
    "sweep": _sweep_arguments,
    "build": lambda draw: draw(st.lists(st.sampled_from(["Nonexistent", "", "../x", "FaultyActuatorC"]),
                                        min_size=1, max_size=2)),
    "params": _params_arguments,
    "figures": _figures_arguments,
    "container": _container_arguments,
    "host-env": lambda draw: draw(st.sampled_from([[], ["--"], ["true"], ["false"]])),
    "new": _new_arguments,
    "reproduce": _reproduce_arguments,
}


def _subcommand_options() -> dict[str, set[str]]:
    """{subcommand: its option strings}, read from the command line's parser."""
    from orchestration.cli.main import subcommand_parsers

    return {name: set(parser._option_string_actions)
            for name, parser in subcommand_parsers().items()}


SUBCOMMAND_OPTIONS = _subcommand_options()


def test_every_subcommand_has_a_generator():
    from orchestration.cli.subcommands import names

    assert sorted(SUBCOMMAND_ARGUMENTS) == sorted(names())


@st.composite
def cli_example(draw):
    """A function run -> argv: one generated timoshenko-cosim command line."""
    command = draw(st.sampled_from(["run", "run", *SUBCOMMAND_ARGUMENTS, "nonsense", ""]))
    out = draw(st.sampled_from(["out", "out", "out/sub", "file", "inputs-file"] +
                               ["loop.fmu", "loop.fmu", "bad-name.fmu"] * (command == "container")))
    parts: list = [command]
    if command in SUBCOMMAND_ARGUMENTS:
        parts += SUBCOMMAND_ARGUMENTS[command](draw)
    elif command == "nonsense":
        parts += draw(st.lists(_value(), max_size=2))
    options = SUBCOMMAND_OPTIONS.get(command, set())
    if "--out" in options:
        parts += ["--out", ("out", out)]
    if "--fmu-dir" in options:
        parts += ["--fmu-dir", ("fmu-dir",)]
    return parts


@st.composite
def sweep_spec(draw):
    """A sweep SPEC's text (TOML, well- or ill-formed), at most a few very short runs."""
    lines = []
    key = draw(st.sampled_from(["system", "systems", "none"]))
    if key == "system":
        lines.append(f"system = {json.dumps(draw(st.sampled_from(NAMES)))}")
    elif key == "systems":
        lines.append(f"systems = {json.dumps(draw(st.lists(st.sampled_from(NAMES), max_size=2)))}")
    stop = draw(_value()) if draw(st.integers(0, 4)) == 0 else draw(st.sampled_from(SHORT_STOP))
    lines.append(f"stop_time = {stop}")
    if draw(st.booleans()):
        lines.append("step = " + draw(st.sampled_from(
            ["1e-3", "0.002", "0", "-1", "nan", "inf", "1e-300", '"x"'])))
    method = draw(st.sampled_from(["grid", "random", "latin-hypercube", "magic", None]))
    if method:
        lines.append(f'method = "{method}"')
    if method in ("random", "latin-hypercube") or draw(st.booleans()):
        lines.append("size = " + draw(st.sampled_from(["1", "2", "0", "-1", "1e9", '"two"', "1.5"])))
        lines.append("seed = " + draw(st.sampled_from(["1", "-1", '"s"', "1.5"])))
    lines.append("[parameters]")
    for _ in range(draw(st.integers(0, 2))):
        name = draw(st.sampled_from(PARAMETERS))
        value = draw(st.sampled_from([
            "[0.1, 0.5]", "[0.3]", "[]", "0.5", '"x"', "[nan]", "[inf, 1]",
            "{ low = 0.1, high = 1.0, num = 2 }", "{ low = 1, high = 0 }",
            "{ low = 0.1, high = 1.0, num = 1e9 }", "{ low = -1, high = 1, scale = \"log\" }",
            "{ low = 0.1 }", "[[1, 2]]", "{ low = 0.1, high = 1.0, num = 0 }"]))
        lines.append(f"{json.dumps(name)} = {value}")
    if draw(st.integers(0, 3)) == 0:
        lines += ["[set]", json.dumps(draw(st.sampled_from(PARAMETERS))) + " = "
                  + draw(st.sampled_from(["0.5", "nan", '"x"', "[1]"]))]
    if draw(st.integers(0, 4)) == 0:
        lines += ["[envelope]", json.dumps(draw(st.sampled_from(VARIABLES))) + " = "
                  + draw(st.sampled_from(["0.5", "-1", "nan", '"off"']))]
    if draw(st.integers(0, 4)) == 0:
        lines += ["[replace]", f'controller = "{draw(st.sampled_from(["missing.fmu", "notes.txt", "../../x.fmu", ""]))}"']
    if draw(st.integers(0, 5)) == 0:
        lines.insert(draw(st.integers(0, len(lines))), draw(st.sampled_from(
            ["[parameters", "x = ", "= 1", "stop_time = 1\nstop_time = 2", "\x00", "[figure]\nx = 1"])))
    return "\n".join(lines) + "\n"


def _materialize(parts, ws: Workspace, run: Path) -> list[str]:
    """The placeholders of a generated command line as paths of this run's folder."""
    argv = []
    for part in parts:
        if not isinstance(part, tuple):
            argv.append(part)
        elif part[0] == "path":
            argv.append(_resolve(part[1], ws, run))
        elif part[0] == "assign":
            argv.append(f"{part[1]}={_resolve(part[2], ws, run)}")
        elif part[0] == "fmu-dir":
            argv.append(str(ws.fmu_dir))
        elif part[0] == "spec":
            spec = run / "out" / "spec.toml"
            spec.write_text(part[1], encoding="utf-8", errors="surrogateescape")
            argv.append(str(spec))
        elif part[0] == "out":
            argv.append(str({"out": run / "out", "out/sub": run / "out" / "a" / "b",
                             "file": _a_file(run), "inputs-file": ws.inputs / "notes.txt",
                             "loop.fmu": run / "out" / "loop.fmu",
                             "bad-name.fmu": run / "out" / "bad-name.fmu"}[part[1]]))
    return argv


def _a_file(run: Path) -> Path:
    """An output 'folder' that is a file."""
    path = run / "out" / "a-file"
    path.write_text("x")
    return path


def _example(parts, ws):
    return lambda run: _materialize(parts, ws, run)


@pytest.mark.slow
@_fuzz_settings(20)
@given(batch=st.lists(cli_example(), min_size=PARALLEL, max_size=PARALLEL))
def test_generated_command_lines_fail_cleanly(workspace, batch):
    _run_batch(workspace, [_example(parts, workspace) for parts in batch])


# ------------------------------------------------------------------ SSD mutations
@st.composite
def ssd_mutation(draw, element_count: int):
    """A list of (operation, element index, detail) applied to the paper's .ssd."""
    operations = []
    for _ in range(draw(st.integers(1, 3))):
        operations.append((draw(st.sampled_from(["remove", "duplicate", "retype", "drop-attribute",
                                                 "set-attribute", "copy-attribute", "text"])),
                           draw(st.integers(0, element_count - 1)),
                           draw(st.integers(0, 1000)),
                           draw(st.sampled_from(ODD_NUMBERS + [
                               "/etc/passwd", "../../TimoshenkoArm.fmu", "TimoshenkoArm.fmu",
                               "FaultyActuator.fmu", "plant.theta", "controller", "output",
                               "input", "parameter", "x" * 300]))))
    return operations


def _mutate(ssd: bytes, operations) -> bytes:
    from lxml import etree

    root = etree.fromstring(ssd)
    for operation, index, pick, value in operations:
        elements = list(root.iter(etree.Element))
        element = elements[index % len(elements)]
        tags = sorted({e.tag for e in elements})
        attributes = sorted(element.attrib)
        if operation == "remove" and element is not root:
            element.getparent().remove(element)
        elif operation == "duplicate" and element is not root:
            element.addnext(copy.deepcopy(element))
        elif operation == "retype":
            element.tag = tags[pick % len(tags)]
        elif operation == "drop-attribute" and attributes:
            del element.attrib[attributes[pick % len(attributes)]]
        elif operation == "set-attribute" and attributes:
            element.set(attributes[pick % len(attributes)], value)
        elif operation == "copy-attribute":
            donor = elements[pick % len(elements)]
            for name, text in donor.attrib.items():
                element.set(name, text)
        elif operation == "text":
            element.text = value
    return etree.tostring(root, xml_declaration=True, encoding="UTF-8")


@pytest.mark.slow
@_fuzz_settings(12)
@given(data=st.data())
def test_mutated_system_descriptions_fail_cleanly(workspace, data):
    from lxml import etree

    system_dir = workspace.inputs / "system"
    original = (system_dir / "paper.ssd").read_bytes()
    count = len(list(etree.fromstring(original).iter(etree.Element)))
    examples = []
    for _ in range(PARALLEL):
        mutated = _mutate(original, data.draw(ssd_mutation(count)))
        ordering = data.draw(st.sampled_from(["gauss-seidel", "jacobi"]))

        def argv_of(run, mutated=mutated, ordering=ordering):
            ssd = system_dir / f"mutated-{run.name}.ssd"   # beside the FMUs, as it names them
            ssd.write_bytes(mutated)
            return ["run", ssd, "--stop-time", "0.01", "--ordering", ordering, "--no-figures",
                    "--quiet", "--out", run / "out", "--fmu-dir", workspace.fmu_dir]
        examples.append(argv_of)
    _run_batch_with_inputs(workspace, examples, system_dir)


def _run_batch_with_inputs(ws: Workspace, examples, system_dir: Path) -> None:
    """As _run_batch; the mutated .ssd files the examples write beside the FMUs are theirs."""
    before = {k: v for k, v in ws.snapshot().items() if "mutated-" not in k}
    with ThreadPoolExecutor(PARALLEL) as pool:
        results = list(pool.map(lambda argv_of: _run_cli(ws, argv_of), examples))
    for argv, done, run in results:
        _check(argv, done, run)
        (system_dir / f"mutated-{run.name}.ssd").unlink()
    after = ws.snapshot()
    changed = sorted(set(before.items()) ^ set(after.items()))
    assert not changed, f"written outside out/, cache/ and tmp/: {changed[:10]}"


# ------------------------------------------------------------------ FMU-state bytes
@pytest.fixture(scope="module")
def real_states(workspace) -> dict[str, bytes]:
    from state_bytes import serialized_state

    return {name: serialized_state(workspace.fmu_dir / f"{name}.fmu") for name in PYTHON_FMUS}


class _MarkerPayload:
    """Unpickling this creates the file ``path``: what a crafted state would run."""

    def __init__(self, path: str):
        self.path = path

    def __reduce__(self):
        return open, (self.path, "w")


@st.composite
def state_bytes(draw, real: bytes, marker: str):
    kind = draw(st.sampled_from(["random", "mutated", "mutated-checksum", "pickle", "prefix"]))
    if kind == "random":
        return draw(st.binary(max_size=2 * len(real)))
    if kind == "pickle":
        return pickle.dumps(_MarkerPayload(marker))
    if kind == "prefix":
        return real[:draw(st.integers(0, len(real)))]
    data = bytearray(real)
    for _ in range(draw(st.integers(1, 4))):
        position = draw(st.integers(0, len(data) - 1))
        action = draw(st.sampled_from(["set", "cut", "insert"]))
        if action == "set":
            data[position] = draw(st.integers(0, 255))
        elif action == "cut":
            del data[position:position + draw(st.integers(1, 64))]
        else:
            data[position:position] = draw(st.binary(min_size=1, max_size=12))
        if len(data) < 24:
            break
    if kind == "mutated-checksum" and len(data) >= 20:   # past the checksum: the parser itself
        head = bytes(data[:12]) + struct.pack("<I", len(data))
        forged = head + bytes(data[16:-4])
        data = bytearray(forged + struct.pack("<I", zlib.crc32(forged)))
    return bytes(data)


@pytest.mark.slow
@_fuzz_settings(8)
@given(data=st.data())
def test_state_bytes_never_crash_the_host(workspace, real_states, data):
    from state_bytes import HOSTILE_SCRIPT, real_inputs

    identifier = data.draw(st.sampled_from(PYTHON_FMUS))
    run = workspace.new_run()
    marker = run / "out" / "code-from-a-state-ran"
    states = data.draw(st.lists(state_bytes(real_states[identifier], str(marker)),
                                min_size=1, max_size=8))
    fmu = workspace.fmu_dir / f"{identifier}.fmu"
    cases = run / "out" / "cases.json"
    cases.write_text(json.dumps({f"case {i}": s.hex() for i, s in enumerate(states)}))
    before = workspace.snapshot()
    done = subprocess.run([sys.executable, "-c", HOSTILE_SCRIPT, str(TESTS), str(ROOT), str(fmu),
                           str(cases), json.dumps(real_inputs(fmu))], cwd=run / "cwd",
                          env=workspace.env(run), capture_output=True, text=True,
                          timeout=RUN_TIMEOUT)
    _check([identifier, "states"], done, run, allowed={0})
    assert not marker.exists(), "a serialized state ran code"
    for case, result in json.loads(done.stdout.strip().splitlines()[-1]).items():
        assert result["deserialize"] == "ok" and result["set"] in ("ok", 3), (case, result)
        # refused (fmi2Error): the next step discards
        assert result["next_step"] == ("ok" if result["set"] == "ok" else 2), (case, result)
    assert workspace.snapshot() == before


# ------------------------------------------------------------------ what the fuzzer found
def test_build_of_an_unknown_fmu_is_bad_input(tmp_path):
    """Found by the fuzzer: `build ../x` ended with a ValueError traceback (status 1)."""
    done = subprocess.run([sys.executable, "-m", "orchestration.cli", "build", "../x", "--out",
                           str(tmp_path / "out")], cwd=tmp_path, capture_output=True, text=True)
    assert done.returncode == 2 and TRACEBACK not in done.stderr, done.stderr
    assert "unknown FMU '../x'" in done.stderr and "TimoshenkoArm" in done.stderr
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("command", [["ssp", "paper"], ["build", "FaultyActuator"]])
def test_an_output_folder_that_is_a_file_is_bad_input(tmp_path, command):
    """Found by the fuzzer: `ssp --out FILE` ended with a FileExistsError traceback."""
    (tmp_path / "file").write_text("mine")
    done = subprocess.run([sys.executable, "-m", "orchestration.cli", *command, "--out",
                           str(tmp_path / "file" / "sub")], cwd=tmp_path, capture_output=True,
                          text=True)
    assert done.returncode == 2 and TRACEBACK not in done.stderr, done.stderr
    assert f"{tmp_path / 'file'} is a file, not a folder" in done.stderr
    assert (tmp_path / "file").read_text() == "mine"


@pytest.mark.parametrize("argv, words", [
    (["ssp", "nope"], "unknown system 'nope'; known: paper, baseline, free"),
    (["ssp", "paper", "--stop-time", "nan"], "--stop-time nan: must be a finite time > 0 s"),
    (["ssp", "paper", "--stop-time", "-1"], "--stop-time -1.0: must be a finite time > 0 s")])
def test_ssp_refuses_unknown_systems_and_stop_times(tmp_path, argv, words):
    done = subprocess.run([sys.executable, "-m", "orchestration.cli", *argv, "--out",
                           str(tmp_path / "out")], cwd=tmp_path, capture_output=True, text=True)
    assert done.returncode == 2 and words in done.stderr, done.stderr
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("command", ["run", "compare"])
def test_a_block_failing_before_the_first_row_is_a_clean_failure(fmu_dir, tmp_path, command):
    """Found by the fuzzer: a run that failed at initialization (nothing recorded) ended with
    an IndexError traceback while saying how far it had recorded."""
    done = subprocess.run([sys.executable, "-m", "orchestration.cli", command, "--stop-time",
                           "0.01", "--set", "actuator.tip_force_right_crossing=-0.5", "--quiet",
                           "--out", str(tmp_path / "out"), "--fmu-dir", str(fmu_dir)],
                          cwd=tmp_path, capture_output=True, text=True,
                          env={**os.environ, "TMPDIR": str(tmp_path)})
    assert done.returncode == 1 and TRACEBACK not in done.stderr, done.stderr
    assert ("tip_force_right_crossing = -0.5 must be greater than tip_force_left_crossing"
            in done.stderr)
    assert "recorded up to" not in done.stderr


# ------------------------------------------------------------------ odd characters in paths
#: characters a file URI %-escapes (pythonfmu 0.7 decodes only %20), and some it keeps
ODD_CHARACTERS = list("éüñß中😀+@#%,;=()'!$&[]{}^`  ~-_.") + ["\u00a0", "\u200b", "\\"]


def _odd_name():
    """A file name of odd characters (never '.', '..', nor one an option parser reads); no
    control characters: XML cannot hold them, and the run's system.ssp names its FMUs' paths
    (such a path is refused after the run: a separate case, not this property)."""
    return st.text(st.one_of(st.sampled_from(ODD_CHARACTERS),
                             st.characters(codec="utf-8", exclude_characters="/",
                                           exclude_categories=("Cc", "Cs"))),
                   min_size=1, max_size=8).filter(
        lambda name: name not in (".", "..") and not name.startswith("-")
        and len(name.encode()) < 200)


@pytest.fixture(scope="module")
def plain_signals(workspace) -> bytes:
    """signals.csv of the short paper run in the workspace's plain folders."""
    argv, done, run = _run_cli(workspace, lambda run: [
        "run", "paper", "--stop-time", "0.02", "--fmu-dir", workspace.fmu_dir, "--out",
        run / "out" / "plain", "--quiet", "--no-figures"])
    _check(argv, done, run, allowed={0})
    return (run / "out" / "plain" / "signals.csv").read_bytes()


@st.composite
def odd_path_example(draw):
    """Where the odd name goes: any of the output folder, a system file's folder and name, a
    replacement FMU's folder and name, the cache root, the temporary folder."""
    places = draw(st.sets(st.sampled_from(["out", "system", "fmu", "cache", "tmp"]),
                          min_size=1))
    return {place: draw(_odd_name()) for place in sorted(places)}


def _run_odd(ws: Workspace, names: dict[str, str]):
    """``run`` of the paper system with the odd names placed; (argv, done, run, out)."""
    run = ws.new_run()
    odd = run / "tmp"  # the run's own folders only: the workspace check stays as it is
    out = run / "out" / names.get("out", "plain") / "result"
    env = ws.env(run)
    if "cache" in names:
        env["TIMOSHENKO_COSIM_CACHE"] = str(odd / "caches" / names["cache"])
    if "tmp" in names:
        (odd / "temporaries" / names["tmp"]).mkdir(parents=True)
        env["TMPDIR"] = str(odd / "temporaries" / names["tmp"])
    system, fmu_dir = "paper", ws.fmu_dir
    argv = []
    if "system" in names:
        folder = odd / "systems" / names["system"]
        shutil.copytree(ws.inputs / "system", folder)
        system = str(shutil.copy(folder / "paper.ssd", folder / f"{names['system']}.ssd"))
    if "fmu" in names:
        folder = odd / "fmus" / names["fmu"]
        folder.mkdir(parents=True)
        # the file's name without % [ ]: the run's system.ssp names it in an xs:anyURI
        # unescaped, which these make invalid (the run is then refused after it ran, exit 2:
        # a separate case of the SSP writer, not this property)
        stem = "".join(c for c in names["fmu"] if c not in "%[]") or "x"
        replacement = shutil.copy(ws.fmu_dir / "FaultyActuator.fmu", folder / f"{stem}.fmu")
        argv += ["--replace", f"actuator={replacement}"]
    argv = ["run", system, "--stop-time", "0.02", "--fmu-dir", str(fmu_dir), "--out", str(out),
            "--quiet", "--no-figures", *argv]
    try:
        done = subprocess.run([sys.executable, "-m", "orchestration.cli", *argv],
                              cwd=run / "cwd", env=env, capture_output=True, text=True,
                              timeout=RUN_TIMEOUT, stdin=subprocess.DEVNULL)
    except subprocess.TimeoutExpired as error:
        done = subprocess.CompletedProcess(error.cmd, "timeout", str(error.stdout),
                                           str(error.stderr))
    return argv, done, run, out


@pytest.mark.slow
@_fuzz_settings(5)
@given(batch=st.lists(odd_path_example(), min_size=PARALLEL, max_size=PARALLEL))
def test_odd_characters_in_any_path_run_the_same(workspace, plain_signals, batch):
    """Odd characters (accents, emoji, URI-escaped ASCII, spaces) in the output folder, the
    system file, a replacement FMU, the cache root or $TMPDIR: the run ends with status 0 and
    the very same signals (the old code: SIGSEGV in pythonfmu for most of them)."""
    before = workspace.snapshot()
    with ThreadPoolExecutor(PARALLEL) as pool:
        results = list(pool.map(lambda names: _run_odd(workspace, names), batch))
    for names, (argv, done, run, out) in zip(batch, results):
        _check(argv, done, run, allowed={0})
        assert (out / "signals.csv").read_bytes() == plain_signals, (names, argv)
    assert sorted(set(before.items()) ^ set(workspace.snapshot().items())) == []


# ------------------------------------------------------------------ signals at any moment
#: what each signal's interruption exits with
SIGNAL_STATUS = {"SIGINT": 130, "SIGTERM": 143}


@st.composite
def signal_example(draw):
    """(signal, delay after the output folder appears [s], command line kind)."""
    return (draw(st.sampled_from(sorted(SIGNAL_STATUS))),
            draw(st.floats(0.0, 2.5)),
            draw(st.sampled_from(["long run", "short run with figures", "compare"])))


def _signalled(ws: Workspace, example):
    """Run the command, send the signal ``delay`` s after its output folder appeared."""
    import signal as signals

    name, delay, kind = example
    run = ws.new_run()
    out = run / "out" / "result"
    argv = {"long run": ["run", "paper", "--stop-time", "1000", "--no-figures"],
            "short run with figures": ["run", "paper", "--stop-time", "0.3"],
            "compare": ["compare", "--stop-time", "0.2"]}[kind]
    argv = [*argv, "--fmu-dir", str(ws.fmu_dir), "--out", str(out), "--quiet"]
    process = subprocess.Popen([sys.executable, "-m", "orchestration.cli", *argv],
                               cwd=run / "cwd", env=ws.env(run), stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True, stdin=subprocess.DEVNULL)
    import time

    deadline = time.monotonic() + RUN_TIMEOUT
    while not out.exists() and process.poll() is None and time.monotonic() < deadline:
        time.sleep(0.01)
    time.sleep(delay)
    ended_before = process.poll() is not None
    if not ended_before:
        process.send_signal(getattr(signals, name))
    try:
        stdout, stderr = process.communicate(timeout=RUN_TIMEOUT)
        status = process.returncode
    except subprocess.TimeoutExpired:
        process.kill()
        stdout, stderr = process.communicate()
        status = "timeout"
    return argv, subprocess.CompletedProcess(argv, status, stdout, stderr), run, out, \
        ended_before


def _assert_whole_csv(path: Path, shown: str) -> None:
    import csv

    text = path.read_text()
    assert text == "" or text.endswith("\n"), f"{path} ends inside a row:\n{shown}"
    rows = list(csv.reader(text.splitlines()))
    assert all(len(row) == len(rows[0]) for row in rows), f"a torn row in {path}:\n{shown}"


@pytest.mark.slow
@_fuzz_settings(6)
@given(batch=st.lists(signal_example(), min_size=PARALLEL, max_size=PARALLEL))
def test_signals_at_any_moment_stop_cleanly(workspace, batch):
    """SIGINT or SIGTERM at a random moment of a run (loading, stepping, writing, drawing) or
    a comparison: exit 130 or 143 as the signal says (0 only if it had ended already), no
    traceback, every CSV file of whole rows, a metrics.json that is whole JSON."""
    with ThreadPoolExecutor(PARALLEL) as pool:
        results = list(pool.map(lambda example: _signalled(workspace, example), batch))
    for example, (argv, done, run, out, ended_before) in zip(batch, results):
        expected = {0} if ended_before else {SIGNAL_STATUS[example[0]]}
        _check(argv, done, run, allowed=expected)
        shown = f"{example}: {argv}\n{done.stderr[-2000:]}"
        for table in out.rglob("*.csv"):
            _assert_whole_csv(table, shown)
        for metrics in out.rglob("metrics.json"):
            content = json.loads(metrics.read_text())
            if not ended_before and example[2] == "long run":
                assert content["failed"].startswith("interrupted at t = "), shown


# ------------------------------------------------------------------ unit definitions, duplicate SSV names
#: BaseUnit factors and offsets as xs:double literals: impossible ones (0, negative, NaN,
#: infinite, subnormal), extreme ones and plain ones
ODD_DOUBLES = ["0", "-0", "-1", "-0.001", "NaN", "INF", "-INF", "5e-324", "2.2250738585072014e-308",
               "1e-300", "1e300", "1.7976931348623157e308", "0.001", "1", "1000"]


def _xs_double(value: float) -> str:
    return "NaN" if value != value else "INF" if value == math.inf else \
        "-INF" if value == -math.inf else repr(value)


_DOUBLE = st.one_of(st.sampled_from(ODD_DOUBLES), st.floats().map(_xs_double))


@st.composite
def unit_and_names(draw):
    """A unit 'fz' (mass) of random factor and offset, in the system's ssd:Units or the set's
    ssv:Units, perhaps defined twice; the plant's M given in it by a system-level inline set
    that perhaps names M (or theta0) twice."""
    return {"factor": draw(_DOUBLE), "offset": draw(st.one_of(st.none(), _DOUBLE)),
            "in_set": draw(st.booleans()), "unit_twice": draw(st.booleans()),
            "value": draw(st.sampled_from(["3500", "0", "-1", "1e300", "5e-324"])),
            "twice": draw(st.sampled_from([None, "M", "theta0"]))}


def _with_units_and_names(ssd: bytes, example) -> bytes:
    from lxml import etree

    from orchestration.system.ssp import NS

    ssd_ns, ssc_ns, ssv_ns = (f"{{{NS[p]}}}" for p in ("ssd", "ssc", "ssv"))
    root = etree.fromstring(ssd)
    parameter_set = etree.Element(f"{ssv_ns}ParameterSet", version="1.0", name="fuzz")
    parameters = etree.SubElement(parameter_set, f"{ssv_ns}Parameters")
    entries = [("M", example["value"], "fz")]
    if example["twice"]:
        entries += [(example["twice"], "2", "fz" if example["twice"] == "M" else None)] * 2
    for name, value, unit in entries:
        real = etree.SubElement(etree.SubElement(parameters, f"{ssv_ns}Parameter", name=name),
                                f"{ssv_ns}Real", value=value)
        if unit:
            real.set("unit", unit)
    if example["in_set"]:
        units = etree.SubElement(parameter_set, f"{ssv_ns}Units")
    else:
        units = root.find(f"{ssd_ns}Units")
    for _ in range(2 if example["unit_twice"] else 1):
        base = etree.SubElement(etree.SubElement(units, f"{ssc_ns}Unit", name="fz"),
                                f"{ssc_ns}BaseUnit", kg="1", factor=example["factor"])
        if example["offset"] is not None:
            base.set("offset", example["offset"])
    system = root.find(f"{ssd_ns}System")
    bindings = etree.Element(f"{ssd_ns}ParameterBindings")
    binding = etree.SubElement(bindings, f"{ssd_ns}ParameterBinding", prefix="plant.")
    etree.SubElement(binding, f"{ssd_ns}ParameterValues").append(parameter_set)
    system.insert(list(system).index(system.find(f"{ssd_ns}Elements")), bindings)
    return etree.tostring(root, xml_declaration=True, encoding="UTF-8")


@pytest.mark.slow
@_fuzz_settings(8)
@given(data=st.data())
def test_unit_definitions_and_duplicate_names_fail_cleanly(workspace, data):
    """Odd unit definitions and parameters named twice in one set: exit 0, 1 or 2, no
    traceback (the impossible ones refused with the unit and the file)."""
    system_dir = workspace.inputs / "system"
    original = (system_dir / "paper.ssd").read_bytes()
    examples = []
    for _ in range(PARALLEL):
        example = data.draw(unit_and_names())

        def argv_of(run, changed=_with_units_and_names(original, example)):
            ssd = system_dir / f"mutated-{run.name}.ssd"   # beside the FMUs, as it names them
            ssd.write_bytes(changed)
            return ["run", ssd, "--stop-time", "0.003", "--no-figures", "--quiet",
                    "--out", run / "out", "--fmu-dir", workspace.fmu_dir]
        examples.append(argv_of)
    _run_batch_with_inputs(workspace, examples, system_dir)


@pytest.mark.slow   # the module's workspace fixture
@pytest.mark.parametrize("factor", ["0", "-0.001", "NaN", "5e-324"])
def test_an_impossible_unit_factor_is_bad_input_naming_it(workspace, factor):
    """The explicit cases of the generator above: exit 2, the unit and the file named."""
    system_dir = workspace.inputs / "system"
    example = {"factor": factor, "offset": None, "in_set": False, "unit_twice": False,
               "value": "3500", "twice": None}
    changed = _with_units_and_names((system_dir / "paper.ssd").read_bytes(), example)
    seen = {}

    def argv_of(run):
        ssd = system_dir / f"mutated-{run.name}.ssd"
        ssd.write_bytes(changed)
        seen["ssd"] = ssd.name
        return ["run", ssd, "--stop-time", "0.003", "--no-figures", "--quiet",
                "--out", run / "out", "--fmu-dir", workspace.fmu_dir]
    argv, done, run = _run_cli(workspace, argv_of)
    (system_dir / seen["ssd"]).unlink()
    _check(argv, done, run, allowed={2})
    assert "unit 'fz'" in done.stderr and seen["ssd"] in done.stderr, done.stderr

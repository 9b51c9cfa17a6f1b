"""Two versions of one FMU file in one process each run their own code, and a foreign pythonfmu
FMU whose Python module names collide with another's is refused.

pythonfmu 0.7 runs every pythonfmu FMU of a process in one interpreter with one module cache, so
whatever loads FMUs here runs in fresh processes, and the expectation for each FMU version is the
same FMU run alone in a fresh process. The variant is the plant built from a patched copy of the
``fmus`` package (the paper's hub disturbance d3 raised by 0.5 N.m): the same model identifier and
model description as the original, other code.
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from orchestration.sweep import read_table, run_sweep
from orchestration.system.builtin import builtin_system
from orchestration.system.description import Component
from orchestration.system.ssp import write_ssd

ROOT = Path(__file__).resolve().parents[2]
STOP_TIME, STEP = 0.05, 1e-3
D3_PATCH = ("    return d12, d12, c3\n", "    return d12, d12, c3 + 0.5\n")
SWEEP_MASSES = (2.0, 3.0)
#: the sweep's metrics that depend on theta and gamma, compared with the runs alone
COMPARED_METRICS = ("final_abs_error_rad", "rms_error_rad", "rms_gamma_tip_m")

# Builds the plant from the `fmus` package copied to argv[1] (not the installed one).
_BUILD_FROM_COPY = r'''
import os, sys
sys.path.insert(0, sys.argv[1])
from fmus import build
assert build.__file__.startswith(sys.argv[1]), build.__file__
build.build_fmu("TimoshenkoArm", sys.argv[2])
os._exit(0)
'''

# Runs simulate_system for each run of the request, in order, in this one process.
_RUN_IN_ORDER = r'''
import json, os, sys
request = json.loads(sys.argv[1])
sys.path[:0] = request["path"]
for name in request["imports"]:
    __import__(name)
for fmu in request["fmpy_first"]:  # extracted to a temporary folder, removed again
    import fmpy
    fmpy.simulate_fmu(fmu, stop_time=request["stop_time"], step_size=request["step"])
from orchestration import SystemDescriptionError, simulate_system
results = []
for run in request["runs"]:
    try:
        report = simulate_system(run["system"], fmu_dir=request["fmu_dir"], stop_time=request["stop_time"],
                                 step=request["step"], output_interval=request["step"],
                                 set=run["set"], replace=run["replace"], figures=False)
    except SystemDescriptionError as error:
        results.append({"refused": str(error)})
    else:
        results.append({"theta": report.result.signals["plant.theta"].tolist(),
                        "metrics": report.metrics})
print(json.dumps(results), flush=True)
os._exit(0)  # no interpreter teardown: see fmi_harness.module_command
'''


def in_one_process(fmu_dir: Path, runs: list[dict], path=(), imports=(), fmpy_first=()) -> list[dict]:
    """The results of ``runs`` ({"system", "replace", "set"}) run one after the other in one fresh
    process, after putting ``path`` first on sys.path, importing ``imports`` and running the FMUs
    ``fmpy_first`` with ``fmpy.simulate_fmu``."""
    runs = [{"system": "paper", "replace": None, "set": None, **run} for run in runs]
    request = {"fmu_dir": str(fmu_dir), "stop_time": STOP_TIME, "step": STEP, "runs": runs,
               "path": [str(p) for p in path], "imports": list(imports),
               "fmpy_first": [str(f) for f in fmpy_first]}
    done = subprocess.run([sys.executable, "-c", _RUN_IN_ORDER, json.dumps(request)],
                          cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.splitlines()[-1])


@pytest.fixture(scope="module")
def versions(fmu_dir, tmp_path_factory) -> dict[str, Path]:
    """{"original": the plant FMU of the session, "variant": the plant with a modified d3}."""
    work = tmp_path_factory.mktemp("variant")
    source = work / "src" / "fmus"
    shutil.copytree(ROOT / "fmus", source, ignore=shutil.ignore_patterns("__pycache__"))
    arm = source / "plant" / "parameters.py"   # where paper_disturbances is
    text = arm.read_text()
    assert text.count(D3_PATCH[0]) == 1
    arm.write_text(text.replace(*D3_PATCH))
    subprocess.run([sys.executable, "-c", _BUILD_FROM_COPY, str(source.parent), str(work / "out")],
                   cwd=work, check=True, capture_output=True, timeout=300)
    return {"original": fmu_dir / "TimoshenkoArm.fmu", "variant": work / "out" / "TimoshenkoArm.fmu"}


@pytest.fixture(scope="module")
def alone(fmu_dir, versions) -> dict[str, dict]:
    """Each version's paper run, and its free runs at SWEEP_MASSES, alone in a fresh process."""
    results = {}
    for label, plant in versions.items():
        paper, *free = in_one_process(fmu_dir, [
            {"replace": {"plant": str(plant)}},
            *({"system": "free", "replace": {"plant": str(plant)}, "set": {"plant.M": m}}
              for m in SWEEP_MASSES)])
        results[label] = {"theta": np.array(paper["theta"]),
                          "free": {m: run["metrics"] for m, run in zip(SWEEP_MASSES, free)}}
    # the variant is measurably different: d3 + 0.5 N.m moves theta by ~0.5 * 0.5 t^2 / I_h
    difference = np.max(np.abs(results["variant"]["theta"] - results["original"]["theta"]))
    assert 1e-4 < difference < 1e-2, difference
    return results


def _resources(fmu: Path) -> tuple[str, set[str], bytes]:
    """(entry module of slavemodule.txt, top-level names in resources/, model description)."""
    with zipfile.ZipFile(fmu) as archive:
        names = {n.split("/")[1] for n in archive.namelist() if n.startswith("resources/")}
        return (archive.read("resources/slavemodule.txt").decode().strip(), names,
                archive.read("modelDescription.xml"))


# ------------------------------------------------------------------------ this project's FMUs

def test_module_names_follow_the_code_and_the_identifier_stays(versions, tmp_path):
    subprocess.run([sys.executable, "-m", "orchestration.cli", "build", "TimoshenkoArm",
                    "--out", str(tmp_path)], check=True, cwd=ROOT, capture_output=True)
    original, rebuilt, variant = (_resources(p) for p in (
        versions["original"], tmp_path / "TimoshenkoArm.fmu", versions["variant"]))
    assert rebuilt == original                      # reproducible: same sources, same names
    entry, names, description = original
    digest = re.fullmatch(r"TimoshenkoArm_([0-9a-f]{12})", entry).group(1)
    assert names == {f"{entry}.py", f"_timoshenkoarm_{digest}_bundle", "pythonfmu",
                     "slavemodule.txt"}
    assert variant[0] != entry and not names & variant[1] - {"pythonfmu", "slavemodule.txt"}
    assert variant[2] == description                # identifier, GUID: only the code differs
    assert b'modelIdentifier="TimoshenkoArm"' in description


@pytest.mark.parametrize("first", ["original", "variant"])
def test_two_versions_through_the_api_in_one_process(fmu_dir, versions, alone, first):
    order = [first, *(label for label in versions if label != first)]
    runs = in_one_process(fmu_dir, [{"replace": {"plant": str(versions[label])}} for label in order])
    for label, run in zip(order, runs):
        np.testing.assert_array_equal(np.array(run["theta"]), alone[label]["theta"], err_msg=label)


@pytest.mark.parametrize("workers", [1, 2])
@pytest.mark.parametrize("first", ["original", "variant"])
def test_two_versions_in_one_sweep(fmu_dir, versions, alone, tmp_path, first, workers):
    variant = builtin_system("free", fmu_dir, STOP_TIME)
    variant.component("plant").source = str(versions["variant"])
    write_ssd(variant, tmp_path / "variant.ssd")
    systems = {"original": "free", "variant": "variant.ssd"}
    order = [systems[first], *(s for s in systems.values() if s != systems[first])]
    spec = tmp_path / "spec.toml"
    # variant.ssd names its FMUs where they are, outside its folder
    spec.write_text(f"systems = {json.dumps(order)}\nstop_time = {STOP_TIME}\nstep = {STEP}\n"
                    f"output_interval = {STEP}\nallow_external_fmus = true\n[parameters]\n"
                    f'"plant.M" = {json.dumps(list(SWEEP_MASSES))}\n')
    report = run_sweep(spec, tmp_path / "out", fmu_dir=fmu_dir, workers=workers, figures=False,
                       progress=False)
    rows = read_table(report.table)
    assert len(rows) == 4 and report.ok == 4
    label_of = {system: label for label, system in systems.items()}
    for row in rows:
        expected = alone[label_of[row["system"]]]["free"][row["plant.M"]]
        assert {m: row[m] for m in COMPARED_METRICS} == {m: expected[m] for m in COMPARED_METRICS}, \
            (row["system"], row["plant.M"])


# ------------------------------------------------------------- foreign pythonfmu FMUs (refused)

def _foreign_style(fmu: Path, out: Path) -> Path:
    """``fmu`` rewritten with the fixed module names of a builder that does not name them by
    their code (``TimoshenkoArm`` and ``_timoshenkoarm_bundle``, as this project's builder did
    before)."""
    entry, names, _ = _resources(fmu)
    bundle, = (name for name in names if name.endswith("_bundle"))
    out.parent.mkdir(parents=True, exist_ok=True)
    with zipfile.ZipFile(fmu) as source, zipfile.ZipFile(out, "w") as target:
        for item in source.infolist():
            data = source.read(item)
            name = item.filename.replace(bundle, "_timoshenkoarm_bundle")
            if name == f"resources/{entry}.py":
                name, data = "resources/TimoshenkoArm.py", data.replace(bundle.encode(),
                                                                        b"_timoshenkoarm_bundle")
            elif name == "resources/slavemodule.txt":
                data = b"TimoshenkoArm"
            target.writestr(name, data)
    return out


@pytest.fixture(scope="module")
def foreign(versions, tmp_path_factory) -> dict[str, Path]:
    """The two versions with colliding module names, in two folders."""
    base = tmp_path_factory.mktemp("foreign")
    return {label: _foreign_style(fmu, base / label / "TimoshenkoArm.fmu")
            for label, fmu in versions.items()}


def test_colliding_foreign_fmus_are_refused_naming_both(fmu_dir, foreign, alone):
    first, second = in_one_process(fmu_dir, [{"replace": {"plant": str(foreign[label])}}
                                             for label in ("original", "variant")])
    np.testing.assert_array_equal(np.array(first["theta"]), alone["original"]["theta"])
    assert "theta" not in second, "the variant ran (with the original's code)"
    message = second["refused"]
    assert str(foreign["original"]) in message and str(foreign["variant"]) in message
    assert "'_timoshenkoarm_bundle'" in message      # the entry modules are the same text


def test_identical_copies_of_a_foreign_fmu_both_run(fmu_dir, foreign, alone, tmp_path):
    copy = tmp_path / "copy" / "TimoshenkoArm.fmu"
    copy.parent.mkdir()
    shutil.copyfile(foreign["variant"], copy)
    runs = in_one_process(fmu_dir, [{"replace": {"plant": str(p)}} for p in (foreign["variant"], copy)])
    for run in runs:
        np.testing.assert_array_equal(np.array(run["theta"]), alone["variant"]["theta"])


def test_an_fmu_that_fmpy_ran_before_runs_again(fmu_dir, versions, alone):
    """fmpy.simulate_fmu loads the plant from a temporary extraction and removes it: the module
    names (hashes of the code) still stand for the code, and the master runs the same FMU."""
    run, = in_one_process(fmu_dir, [{"replace": {"plant": str(versions["variant"])}}],
                          fmpy_first=[versions["variant"]])
    np.testing.assert_array_equal(np.array(run["theta"]), alone["variant"]["theta"])


def test_a_foreign_module_that_fmpy_loaded_and_removed_is_not_replaced(fmu_dir, foreign):
    run, = in_one_process(fmu_dir, [{"replace": {"plant": str(foreign["variant"])}}],
                          fmpy_first=[foreign["original"]])
    assert "'_timoshenkoarm_bundle'" in run.get("refused", ""), run.get("refused", "it ran")
    assert "no longer there" in run["refused"]


def test_a_module_the_host_imported_is_not_replaced(fmu_dir, foreign, tmp_path):
    host = tmp_path / "host"
    host.mkdir()
    (host / "TimoshenkoArm.py").write_text('"""The host\'s own module of that name."""\n')
    run, = in_one_process(fmu_dir, [{"replace": {"plant": str(foreign["original"])}}],
                          path=[host], imports=["TimoshenkoArm"])
    assert str(foreign["original"]) in run["refused"]
    assert str(host / "TimoshenkoArm.py") in run["refused"]


def test_cli_refuses_colliding_components_with_one_message(fmu_dir, foreign, tmp_path):
    system = builtin_system("free", fmu_dir, STOP_TIME)
    parameters = system.component("plant").parameters
    system.components = [Component(name, str(foreign[label]), dict(parameters))
                         for name, label in (("plant", "original"), ("other_plant", "variant"))]
    write_ssd(system, tmp_path / "two.ssd")
    done = subprocess.run([sys.executable, "-m", "orchestration.cli", "run", str(tmp_path / "two.ssd"),
                           "--stop-time", str(STOP_TIME), "--out", str(tmp_path / "out"), "--quiet",
                           "--no-figures", "--allow-external-fmus"],  # two.ssd: FMUs elsewhere
                          cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert done.returncode == 2, done.stdout + done.stderr
    assert "Traceback" not in done.stderr
    assert str(foreign["original"]) in done.stderr and str(foreign["variant"]) in done.stderr


def test_python_modules_of_a_resources_folder(tmp_path):
    from orchestration.fmi.python_modules import python_modules

    resources = tmp_path / "unzipped" / "resources"
    files = {"slavemodule.txt": "Entry\n", "Entry.py": "import helper\n", "helper.py": "x = 1\n",
             "pkg/__init__.py": "", "pkg/core.py": "y = 2\n", "namespace/part.py": "z = 3\n",
             "fast.cpython-311-x86_64-linux-gnu.so": "binary", "pythonfmu/__init__.py": "",
             "data/table.csv": "1,2\n", "notes.txt": "not code\n", "not-a-name.py": ""}
    for name, text in files.items():
        (resources / name).parent.mkdir(parents=True, exist_ok=True)
        (resources / name).write_text(text)
    modules = python_modules(resources)
    # what `import NAME` finds with resources/ on sys.path; pythonfmu itself is shared by design
    assert set(modules) == {"Entry", "helper", "pkg", "namespace", "fast"}
    assert len(set(modules.values())) == len(modules)
    # the same code elsewhere (plus byte-compiled caches) has the same digests; other code not
    copy = tmp_path / "copy" / "resources"
    shutil.copytree(resources, copy)
    (copy / "pkg" / "__pycache__").mkdir()
    (copy / "pkg" / "__pycache__" / "core.cpython-311.pyc").write_bytes(b"cache")
    (copy / "pkg" / "core.py").write_text("y = 3\n")
    changed = python_modules(copy)
    assert {n for n in modules if changed[n] != modules[n]} == {"pkg"}
    assert python_modules(tmp_path / "copy") == {}   # no slavemodule.txt: not a pythonfmu FMU


# Runs the paper loop briefly, then builds an FMU, in one fresh process (argv: fmu_dir, out).
_BUILD_AFTER_A_RUN = r'''
import json, os, sys, zipfile
from orchestration.api import simulate_system
simulate_system("paper", fmu_dir=sys.argv[1], stop_time=0.002, figures=False, progress=False)
from fmus.build import build_fmu
with zipfile.ZipFile(build_fmu("FaultyActuator", sys.argv[2])) as archive:
    print(json.dumps([n for n in archive.namelist() if n.startswith("binaries/")]))
os._exit(0)
'''


def test_an_fmu_built_after_a_run_in_the_same_process_has_its_binary(fmu_dir, tmp_path):
    """A run loads pythonfmu FMUs, whose loader puts their resources/ (with an embedded copy
    of pythonfmu, without the builder's binaries) first on sys.path; an FMU built afterwards in
    that process still gets pythonfmu's export library, under its model identifier."""
    done = subprocess.run([sys.executable, "-c", _BUILD_AFTER_A_RUN, str(fmu_dir),
                           str(tmp_path / "built")], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    binaries = json.loads(done.stdout.strip().splitlines()[-1])
    assert "binaries/linux64/FaultyActuator.so" in binaries

"""The native switch (``--blocks native``, ``orchestration.system.block_sets``) and any mix of Python
and C blocks in the paper's and the baseline's loop.

The twin rule the orchestration states (model identifier + "C") is checked against the build's
registry of native blocks (fmus/native.py); every subset of the loops' components swapped for
its C twins (``--replace``; all of them by ``--blocks native``) runs the loop as the all-Python
run does: bit for bit where each swapped block is bit-identical to its Python twin, else within
the block's stated tolerance, per recorded signal. A twin that is not built is a clear error.
"""

from __future__ import annotations

import itertools
import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from native_fmus import run_native_paper

ROOT = Path(__file__).resolve().parents[2]

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="the native FMUs need gcc")

#: the components of the two closed loops
LOOP_COMPONENTS = ("plant", "controller", "actuator")

#: per native block, its closed-loop difference from its Python twin as a fraction of each
#: signal's largest value, as the block's own equality tests state it (0: bit-identical, the
#: same IEEE operations in the same order; the plant too since its Python core sums in pinned
#: orders, without BLAS)
TOLERANCE = {"FaultyActuatorC": 0.0, "AdaptiveFTCC": 0.0, "BaselineControllerC": 0.0,
             "TimoshenkoArmC": 0.0}


def _registry() -> dict[str, str]:
    """native model identifier -> its Python twin's, from the build (fmus/native.py)."""
    from fmus.native import NATIVE_BLOCKS

    return {identifier: block.python_identifier for identifier, block in NATIVE_BLOCKS.items()}


@pytest.fixture(scope="module")
def native_dir(tmp_path_factory) -> Path:
    """Every FMU of the project with every native twin beside it (`build --native`)."""
    out = tmp_path_factory.mktemp("native_loop")
    done = subprocess.run([sys.executable, "-m", "orchestration.cli", "build", "--native",
                           "--out", str(out)], cwd=ROOT, capture_output=True, text=True)
    if done.returncode:
        pytest.fail(f"build --native failed:\n{done.stdout}\n{done.stderr}", pytrace=False)
    return out


def test_the_orchestrations_twin_rule_names_every_registered_native_block():
    from orchestration.system.block_sets import native_twin

    registry = _registry()
    assert registry, "no native block registered"
    for native, python in registry.items():
        assert native_twin(python) == native
    assert set(registry) <= set(TOLERANCE), "a native block without its stated tolerance"


def test_the_orchestration_does_not_import_fmus_for_the_switch():
    """block_sets knows the twins by the rule only (the orchestration must not import fmus)."""
    text = (ROOT / "orchestration" / "system" / "block_sets.py").read_text()
    assert "import fmus" not in text and "from fmus" not in text


def test_a_twin_not_built_is_named_with_the_command_that_builds_it(fmu_dir, tmp_path):
    """fmu_dir holds the pythonfmu FMUs only: exit 2, each missing twin and the build command."""
    done = subprocess.run([sys.executable, "-m", "orchestration.cli", "run", "paper", "--blocks",
                           "native", "--fmu-dir", str(fmu_dir), "--out", str(tmp_path / "r"),
                           "--quiet", "--no-figures"], cwd=ROOT, capture_output=True, text=True)
    assert done.returncode == 2, done.stderr
    assert "Traceback" not in done.stderr
    for component, identifier in (("plant", "TimoshenkoArm"), ("controller", "AdaptiveFTC"),
                                  ("actuator", "FaultyActuator")):
        assert f"component {component!r} ({identifier}): its native twin " \
               f"{fmu_dir / (identifier + 'C.fmu')} is not built" in done.stderr
    assert f"timoshenko-cosim build --native --out {fmu_dir}" in done.stderr
    assert not (tmp_path / "r" / "metrics.json").exists()


def _folder_with(native_dir: Path, tmp_path: Path, changed_twin: Path | None = None) -> Path:
    """A copy of native_dir's FMUs (links), with ``changed_twin`` in for its namesake."""
    out = tmp_path / "fmus"
    out.mkdir(parents=True)
    for fmu in native_dir.glob("*.fmu"):
        if changed_twin is None or fmu.name != changed_twin.name:
            (out / fmu.name).symlink_to(fmu)
    if changed_twin is not None:
        shutil.copy2(changed_twin, out / changed_twin.name)
    return out


def test_a_twin_built_from_another_version_of_its_block_is_refused(native_dir, tmp_path):
    """A twin whose interface is not its block's (here the arm's mass M starts at 4.5, not the
    Python block's): it would run the old block silently. Exit 2, naming the variable and the
    rebuild; nothing runs."""
    import zipfile

    from lxml import etree

    source = native_dir / "TimoshenkoArmC.fmu"
    changed = tmp_path / "TimoshenkoArmC.fmu"
    with zipfile.ZipFile(source) as archive, zipfile.ZipFile(changed, "w") as copy:
        for member in archive.namelist():
            data = archive.read(member)
            if member == "modelDescription.xml":
                root = etree.fromstring(data)
                root.find("ModelVariables/ScalarVariable[@name='M']/Real").set("start", "4.5")
                data = etree.tostring(root, xml_declaration=True, encoding="UTF-8")
            copy.writestr(member, data)
    done = run_native_paper(_folder_with(native_dir, tmp_path, changed), tmp_path / "r")
    assert done.returncode == 2, done.stderr
    assert "Traceback" not in done.stderr
    assert "component 'plant' (TimoshenkoArm): its native twin" in done.stderr
    assert "differs from the block in variable 'M': start '4.5', not '2.0'" in done.stderr
    assert "timoshenko-cosim build --native --out" in done.stderr
    assert not (tmp_path / "r" / "metrics.json").exists()


def test_blocks_refuses_an_unknown_block_set(fmu_dir):
    from orchestration.api import simulate_system
    from orchestration.sweep import SweepSpecError
    from orchestration.sweep.spec import parse_spec

    with pytest.raises(ValueError, match="blocks = 'c' is not a block set; expected one of "
                                         "python, native"):
        simulate_system("paper", fmu_dir=fmu_dir, blocks="c", stop_time=0.01, figures=False)
    with pytest.raises(SweepSpecError, match="blocks must be 'python' or 'native', got 'C'"):
        parse_spec('system = "paper"\nblocks = "C"\n[parameters]\n"plant.M" = [1.0]\n')
    done = subprocess.run([sys.executable, "-m", "orchestration.cli", "run", "--blocks", "c"],
                          cwd=ROOT, capture_output=True, text=True)
    assert done.returncode == 2 and "invalid choice: 'c'" in done.stderr


def _available(native_dir: Path, system: str) -> dict[str, Path]:
    """component -> its C twin in native_dir, for the loop's components that have one built."""
    from orchestration.system.block_sets import native_twin
    from orchestration.system.builtin import SYSTEMS

    twins = {c: native_dir / f"{native_twin(identifier)}.fmu"
             for c, identifier in SYSTEMS[system].components.items()}
    return {c: path for c, path in twins.items() if path.is_file()}


def _run(native_dir: Path, system: str, **options):
    from orchestration.api import simulate_system

    options = {"stop_time": 1.0, "output_interval": 1e-3, "figures": False, **options}
    return simulate_system(system, fmu_dir=native_dir, **options)


@pytest.fixture(scope="module")
def python_runs(native_dir) -> dict:
    """The all-Python run of each loop, 1 s (the reference of the mixes)."""
    return {system: _run(native_dir, system).result for system in ("paper", "baseline")}


MIXES = [(system, subset) for system in ("paper", "baseline")
         for size in range(len(LOOP_COMPONENTS) + 1)
         for subset in itertools.combinations(LOOP_COMPONENTS, size)]


@pytest.mark.parametrize("system, native", MIXES,
                         ids=[f"{s}-{'+'.join(n) or 'python'}" for s, n in MIXES])
def test_any_mix_of_python_and_c_blocks_runs_the_loop_as_the_python_blocks(
        native_dir, python_runs, system, native):
    """The loop with the components ``native`` on their C twins (all three: by --blocks native,
    else by --replace) equals the all-Python run per signal: bit for bit when every swapped
    block is bit-identical, else within the largest tolerance of the swapped blocks times the
    signal's largest value."""
    from orchestration.system.block_sets import native_twin
    from orchestration.system.builtin import SYSTEMS

    twins = _available(native_dir, system)
    missing = [c for c in native if c not in twins]
    if missing:
        pytest.skip(f"no native twin built for {', '.join(missing)} yet")
    if len(native) == len(LOOP_COMPONENTS):
        report = _run(native_dir, system, blocks="native")
    else:
        report = _run(native_dir, system, replace={c: str(twins[c]) for c in native})
    ran = {c: native_twin(i) if c in native else i for c, i in SYSTEMS[system].components.items()}
    assert report.label.components == ran
    reference, mixed = python_runs[system].signals, report.result.signals
    assert mixed.dtype.names == reference.dtype.names and len(mixed) == len(reference) == 1001
    tolerance = max((TOLERANCE[ran[c]] for c in native), default=0.0)
    flips = _sign_flips(system, reference, mixed, tolerance)
    for name in reference.dtype.names:
        if tolerance == 0.0:
            assert np.array_equal(mixed[name], reference[name]), name
            continue
        scale = float(np.max(np.abs(reference[name])))
        allowed = np.full(len(reference), tolerance * scale)
        if name in flips:
            allowed[flips[name][0]] += flips[name][1]
        difference = np.abs(mixed[name] - reference[name])
        assert np.all(difference <= allowed), (name, float(np.max(difference - allowed)))


def _sign_flips(system: str, reference, mixed, tolerance: float) -> dict:
    """The baseline law's commands b_i - sgn(varpi_i) varrho_i jump by up to 2 varrho_i where
    varpi_i crosses zero: where either run's varpi_i lies within the tolerance of zero, a
    command may differ by that much more. command -> (those samples, 2 varrho_i)."""
    from orchestration.system.builtin import CHANNELS, PAPER_BASELINE

    if system != "baseline" or tolerance == 0.0:
        return {}
    flips = {}
    for i, channel in enumerate(CHANNELS, start=1):
        varpi = f"controller.varpi[{i}]"
        near_zero = tolerance * float(np.max(np.abs(reference[varpi])))
        samples = (np.abs(reference[varpi]) <= near_zero) | (np.abs(mixed[varpi]) <= near_zero)
        flips[f"controller.{channel}_command"] = (samples, 2 * PAPER_BASELINE[f"varrho[{i}]"])
    return flips


def test_label_and_metrics_say_which_blocks_ran(native_dir, tmp_path):
    """--blocks native with the twins not wanted replaced back: the label says --blocks
    native first, metrics.json the model identifier of every component that ran."""
    out = tmp_path / "run"
    replace = [f"plant={native_dir / 'TimoshenkoArm.fmu'}",
               f"controller={native_dir / 'AdaptiveFTC.fmu'}"]
    done = subprocess.run([sys.executable, "-m", "orchestration.cli", "run", "paper", "--blocks",
                           "native", *[a for r in replace for a in ("--replace", r)],
                           "--fmu-dir", str(native_dir), "--stop-time", "0.1",
                           "--no-figures", "--out", str(out)], cwd=ROOT, capture_output=True,
                          text=True)
    assert done.returncode == 0, done.stderr
    run = json.loads((out / "metrics.json").read_text())["run"]
    assert run["label"] == f"paper (--blocks native --replace {replace[0]} --replace " \
                           f"{replace[1]} --stop-time 0.1)"
    assert run["settings"]["blocks"] == "native"
    assert run["components"] == {"plant": "TimoshenkoArm", "controller": "AdaptiveFTC",
                                 "actuator": "FaultyActuatorC"}
    assert done.stdout.startswith(run["label"])


def test_a_sweep_runs_on_the_native_blocks(native_dir, tmp_path):
    """SPEC blocks = "native": its rows equal those of --blocks native runs of the same points;
    a twin not built stops the sweep before any point runs, naming it."""
    from orchestration.sweep import SweepSpecError, run_sweep
    from orchestration.sweep.table import read_table

    replace = {"plant": str(native_dir / "TimoshenkoArm.fmu"),
               "controller": str(native_dir / "AdaptiveFTC.fmu")}
    replace = {c: p for c, p in replace.items() if c not in _available(native_dir, "paper")}
    spec = {"system": "paper", "stop_time": 1.2, "blocks": "native", "replace": replace,
            "parameters": {"actuator.tip_force_effectiveness": [0.1, 0.6]}}
    run_sweep(spec, tmp_path / "sweep", fmu_dir=native_dir, workers=1)
    rows = read_table(tmp_path / "sweep" / "results.csv")
    for row in rows:
        value = row["actuator.tip_force_effectiveness"]
        alone = _run(native_dir, "paper", blocks="native", replace=replace, stop_time=1.2,
                     output_interval=0.01, set={"actuator.tip_force_effectiveness": value})
        assert row["status"] == "ok"
        assert row["max_abs_error_rad"] == alone.metrics["max_abs_error_rad"]
        assert row["rms_gamma_tip_m"] == alone.metrics["rms_gamma_tip_m"]
    python_only = tmp_path / "python_only"
    python_only.mkdir()
    for fmu in native_dir.glob("*.fmu"):
        if fmu.stem not in _registry():
            shutil.copy(fmu, python_only)
    with pytest.raises(SweepSpecError, match="FaultyActuatorC.fmu is not built"):
        run_sweep(spec, tmp_path / "refused", fmu_dir=python_only, workers=1)
    assert not (tmp_path / "refused" / "results.csv").exists()


@pytest.mark.parametrize("system, law", [("paper", 0), ("baseline", 1)])
def test_the_native_loop_is_the_monolithic_c_loop_of_the_same_cores(native_dir, tmp_path,
                                                                   system, law):
    """benchmarks/native_monolithic.c couples the C cores in one loop without FMI (the oracle's
    schedule): the all-native co-simulation gives its hub angle bit for bit, so the FMI layer
    adds no error of its own and the benchmark compares like with like."""
    from benchmarks.native import monolithic_binary, monolithic_runs

    if len(_available(native_dir, system)) < len(LOOP_COMPONENTS):
        pytest.skip("not every native twin is built yet")
    (_, theta_end), = monolithic_runs(monolithic_binary(tmp_path), 1, stop_time=1.0, law=law)
    native = _run(native_dir, system, blocks="native", output_interval=0.01)
    assert native.result.signals["plant.theta"][-1] == theta_end


def test_the_cached_extraction_leaves_a_source_fmus_sources_in_the_archive(native_dir):
    """What no run reads (sources/) is not extracted: fewer files to check on every use."""
    import zipfile

    from orchestration.fmi.cache import extracted_fmu

    fmu = native_dir / "FaultyActuatorC.fmu"
    with zipfile.ZipFile(fmu) as archive:
        assert any(name.startswith("sources/") for name in archive.namelist())
    folder, _ = extracted_fmu(fmu)
    files = {str(p.relative_to(folder)) for p in folder.rglob("*") if p.is_file()}
    assert "modelDescription.xml" in files and "binaries/linux64/FaultyActuatorC.so" in files
    assert not any(name.startswith("sources") for name in files)


def test_compare_systems_runs_both_sides_on_the_native_blocks(native_dir):
    """compare_systems(blocks="native"): each side as its own blocks="native" run."""
    from orchestration.api import compare_systems

    if len(_available(native_dir, "baseline")) < len(LOOP_COMPONENTS):
        pytest.skip("not every native twin is built yet")
    reports = compare_systems(fmu_dir=native_dir, stop_time=0.3, blocks="native")
    for side, system in (("proposed", "paper"), ("baseline", "baseline")):
        alone = _run(native_dir, system, blocks="native", stop_time=0.3, output_interval=0.01)
        assert str(reports[side].label) == f"{system} (--blocks native --stop-time 0.3)"
        assert reports[side].label.components == alone.label.components
        assert reports[side].result.signals.tobytes() == alone.result.signals.tobytes()


@pytest.mark.slow
def test_compare_runs_both_sides_on_the_native_blocks(native_dir, tmp_path):
    """compare --blocks native: each side on the C twins, as its own --blocks native run."""
    if len(_available(native_dir, "baseline")) < len(LOOP_COMPONENTS):
        pytest.skip("not every native twin is built yet")
    done = subprocess.run([sys.executable, "-m", "orchestration.cli", "compare", "--blocks",
                           "native", "--fmu-dir", str(native_dir), "--stop-time", "0.3",
                           "--quiet", "--out", str(tmp_path / "c")], cwd=ROOT,
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    sides = json.loads((tmp_path / "c" / "comparison.json").read_text())
    for side, system in (("proposed", "paper"), ("baseline", "baseline")):
        alone = _run(native_dir, system, blocks="native", stop_time=0.3, output_interval=0.01)
        assert sides[side]["run"]["label"] == f"{system} (--blocks native --stop-time 0.3)"
        assert sides[side]["run"]["components"] == alone.label.components
        assert sides[side]["max_abs_error_rad"] == alone.metrics["max_abs_error_rad"]


def test_a_system_file_runs_on_the_twins_and_a_native_one_as_it_is(native_dir, tmp_path):
    """--blocks native on an .ssp: its pythonfmu components on the twins in --fmu-dir; the
    recorded system.ssp of that run holds C FMUs already, which --blocks native keeps."""
    from orchestration.api import simulate_system
    from orchestration.system.ssp import write_ssp
    from orchestration.system.builtin import builtin_system

    if len(_available(native_dir, "paper")) < len(LOOP_COMPONENTS):
        pytest.skip("not every native twin is built yet")
    ssp = write_ssp(builtin_system("paper", native_dir, 0.2), tmp_path / "paper.ssp")
    builtin = _run(native_dir, "paper", blocks="native", stop_time=0.2)
    from_file = simulate_system(ssp, fmu_dir=native_dir, blocks="native", stop_time=0.2,
                                output_interval=1e-3, figures=False, out_dir=tmp_path / "run")
    assert from_file.label.components == builtin.label.components
    assert from_file.result.signals.tobytes() == builtin.result.signals.tobytes()
    again = simulate_system(tmp_path / "run" / "system.ssp", fmu_dir=tmp_path / "nowhere",
                            blocks="native", output_interval=1e-3, figures=False)
    assert again.label.components == builtin.label.components
    assert again.result.signals.tobytes() == builtin.result.signals.tobytes()

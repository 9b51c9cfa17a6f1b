"""Each C twin mirrors one version of its Python block, and runs only for that version.

The version of a Python block is the code digest of its FMU (fmus/build.py: the ``<digest>`` of
its entry module ``<identifier>_<digest>``). A twin's C adapter records the version it mirrors
(``#define MIRRORS_CODE_DIGEST``); the native build refuses a Python block of another version and
writes the one it mirrors into the twin's model description (``version``); ``--blocks native``
refuses a twin whose version is not the Python FMU's, or whose C sources are not native/'s, by
their contents (never by file times). Here the block changed is a copy of fmus/actuator whose
delivered force is halved: other physics behind the same interface.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
from fmpy import read_model_description

from native_fmus import run_native_paper
from fmus.native import NATIVE_BLOCKS, NativeBuildError, build_native, mirrored_digest

ROOT = Path(__file__).resolve().parents[2]

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="the native FMUs need gcc")

#: the actuator's delivered force in fmus/actuator/backlash.py, and the changed physics
FORCE, HALVED = "tau.append(e * v)", "tau.append(0.5 * e * v)"

# the build in a subprocess: it imports the bundle, which the runs must load fresh as an FMU
_BUILD = '''
import sys
from fmus.blocks import BLOCKS, Block
from fmus.build import build_fmu
blocks = {**BLOCKS, "FaultyActuator": Block(sys.argv[1], "FaultyActuatorSlave", "actuator")}
print(build_fmu("FaultyActuator", sys.argv[2], blocks=blocks))
'''


def _actuator_from(package: Path, out: Path) -> Path:
    """FaultyActuator.fmu built from the package folder ``package`` into ``out``."""
    done = subprocess.run([sys.executable, "-c", _BUILD, str(package), str(out)], cwd=ROOT,
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    return out / "FaultyActuator.fmu"


def _copy_of_the_actuator(folder: Path, change: bool) -> Path:
    package = folder / "actuator"
    shutil.copytree(ROOT / "fmus" / "actuator", package,
                    ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    if change:
        source = package / "backlash.py"
        text = source.read_text()
        assert text.count(FORCE) == 1, "the actuator's force is no longer computed as the test says"
        source.write_text(text.replace(FORCE, HALVED))
    return package


@pytest.fixture(scope="module")
def changed_actuator(tmp_path_factory) -> Path:
    """FaultyActuator.fmu from a copy of fmus/actuator with the delivered force halved."""
    folder = tmp_path_factory.mktemp("changed_actuator")
    return _actuator_from(_copy_of_the_actuator(folder, change=True), folder)


@pytest.fixture(scope="module")
def reverted_actuator(tmp_path_factory) -> Path:
    """FaultyActuator.fmu rebuilt from a byte-identical copy of fmus/actuator: a block edited and
    reverted (the same content, new files, newer times)."""
    folder = tmp_path_factory.mktemp("reverted_actuator")
    return _actuator_from(_copy_of_the_actuator(folder, change=False), folder)


def _entry_digest(python_fmu: Path) -> str:
    with zipfile.ZipFile(python_fmu) as archive:
        entry = archive.read("resources/slavemodule.txt").decode().strip()
    identifier, _, digest = entry.rpartition("_")
    assert identifier == read_model_description(str(python_fmu)).coSimulation.modelIdentifier
    return digest


def _folder(fmu_dir: Path, native_dir: Path, out: Path, *replaced: Path) -> Path:
    """The Python FMUs of fmu_dir and the twins of native_dir (links), ``replaced`` copied in."""
    out.mkdir(parents=True)
    names = {path.name for path in replaced}
    for fmu in [*fmu_dir.glob("*.fmu"), *native_dir.glob("*.fmu")]:
        if fmu.name not in names:
            (out / fmu.name).symlink_to(fmu)
    for path in replaced:
        shutil.copy2(path, out / path.name)
    return out


def test_each_twin_mirrors_its_block_as_the_sources_are_now(fmu_dir, native_dir):
    """The version each C adapter records is the code digest the Python build gives its block
    (read from the built Python FMU's entry module), and the twin FMU records it as its version.
    This fails when a Python block changed and its twin's C code was not brought along: port the
    change to native/, then `python -m fmus.native --record-mirrors`."""
    from fmus.build import block_code_digest

    for identifier, block in NATIVE_BLOCKS.items():
        built = _entry_digest(fmu_dir / f"{block.python_identifier}.fmu")
        assert block_code_digest(block.python_identifier) == built
        assert mirrored_digest(block) == built, (
            f"{block.adapter_source()} mirrors {block.python_identifier} {mirrored_digest(block)}, "
            f"the block is now {built}: port the change, then python -m fmus.native "
            "--record-mirrors")
        assert read_model_description(str(native_dir / f"{identifier}.fmu")).version == built
    done = subprocess.run([sys.executable, "-m", "fmus.native", "--mirrors"], cwd=ROOT,
                          capture_output=True, text=True)
    assert done.returncode == 0 and done.stdout.count(": the same") == len(NATIVE_BLOCKS), \
        done.stdout + done.stderr


def test_the_twin_of_a_changed_block_is_refused_naming_both_versions(
        fmu_dir, native_dir, changed_actuator, tmp_path):
    """The actuator's physics changed, its interface not: its twin would run the old actuator.
    Exit 2, a sentence naming the twin, the version it records and the block's; nothing runs."""
    twin_version = _entry_digest(fmu_dir / "FaultyActuator.fmu")  # what the twin was built for
    block_version = _entry_digest(changed_actuator)
    assert block_version != twin_version
    fmus = _folder(fmu_dir, native_dir, tmp_path / "fmus", changed_actuator)
    done = run_native_paper(fmus, tmp_path / "r")
    assert done.returncode == 2, done.stderr
    assert "Traceback" not in done.stderr
    assert (f"component 'actuator' (FaultyActuator): its native twin {fmus / 'FaultyActuatorC.fmu'} "
            f"mirrors FaultyActuator version {twin_version}, not the block's version "
            f"{block_version} ({fmus / 'FaultyActuator.fmu'})") in done.stderr
    assert f"timoshenko-cosim build --native --out {fmus}" in done.stderr
    assert "'plant'" not in done.stderr and "'controller'" not in done.stderr
    assert not (tmp_path / "r" / "metrics.json").exists()


def test_the_native_build_refuses_a_block_its_c_code_does_not_mirror(changed_actuator, tmp_path):
    """Rebuilding the twin cannot bring its C code along: the build names the C adapter, the
    version it mirrors and the block's, and writes nothing."""
    block = NATIVE_BLOCKS["FaultyActuatorC"]
    with pytest.raises(NativeBuildError) as error:
        build_native("FaultyActuatorC", tmp_path / "out", python_fmu=changed_actuator)
    message = str(error.value)
    assert str(block.adapter_source()) in message
    assert (f"mirrors FaultyActuator of code digest {mirrored_digest(block)}" in message
            and f"is {_entry_digest(changed_actuator)}: the twin would run the old block" in message)
    assert "python -m fmus.native --record-mirrors" in message
    assert not list((tmp_path / "out").glob("*.fmu*"))


def test_a_python_fmu_not_built_by_the_project_has_no_twin(fmu_dir, native_dir, tmp_path):
    """A pythonfmu FMU of the block's identifier whose entry module carries no code digest (a
    user's own build): no twin is known to mirror it, in the run and in the native build."""
    foreign, entry = tmp_path / "FaultyActuator.fmu", "FaultyActuator_" + _entry_digest(
        fmu_dir / "FaultyActuator.fmu")
    with zipfile.ZipFile(fmu_dir / "FaultyActuator.fmu") as source, \
            zipfile.ZipFile(foreign, "w") as copy:
        for member in source.namelist():  # the entry module renamed: FaultyActuator_mine
            data = source.read(member)
            copy.writestr(member.replace(entry, "FaultyActuator_mine"),
                          b"FaultyActuator_mine" if member.endswith("slavemodule.txt") else data)
    fmus = _folder(fmu_dir, native_dir, tmp_path / "fmus", foreign)
    done = run_native_paper(fmus, tmp_path / "r")
    assert done.returncode == 2, done.stderr
    assert (f"cannot be known to mirror {fmus / 'FaultyActuator.fmu'}: that FMU records no version "
            "of FaultyActuator (its entry module 'FaultyActuator_mine' is not "
            "FaultyActuator_<code digest>") in done.stderr
    with pytest.raises(NativeBuildError, match="is not a build of the block FaultyActuator"):
        build_native("FaultyActuatorC", tmp_path / "out", python_fmu=foreign)


def test_file_times_do_not_decide_a_block_rebuilt_and_a_twin_touched_run(
        fmu_dir, native_dir, reverted_actuator, tmp_path):
    """A block edited and reverted (rebuilt: the same content, newer) and twins whose file times
    are 2001, older than every source: the same versions, so the run goes on, on the twins."""
    twins = []
    for fmu in native_dir.glob("*.fmu"):
        twins.append(shutil.copy2(fmu, tmp_path / fmu.name))
        os.utime(twins[-1], (1e9, 1e9))
    assert _entry_digest(reverted_actuator) == _entry_digest(fmu_dir / "FaultyActuator.fmu")
    fmus = _folder(fmu_dir, native_dir, tmp_path / "fmus", reverted_actuator, *map(Path, twins))
    done = run_native_paper(fmus, tmp_path / "r")
    assert done.returncode == 0, done.stderr
    metrics = json.loads((tmp_path / "r" / "metrics.json").read_text())
    assert set(metrics["run"]["components"].values()) == {"TimoshenkoArmC", "AdaptiveFTCC",
                                                           "FaultyActuatorC"}


def test_a_twin_built_from_other_c_sources_is_refused(fmu_dir, native_dir, tmp_path):
    """A twin whose shipped ftc_core.c is not native/'s (a line added: a build from an older or
    newer core), whatever its file time: refused, naming the file."""
    changed = tmp_path / "AdaptiveFTCC.fmu"
    with zipfile.ZipFile(native_dir / "AdaptiveFTCC.fmu") as source, \
            zipfile.ZipFile(changed, "w") as copy:
        for member in source.namelist():
            data = source.read(member)
            copy.writestr(member, data + b"/* another core */\n"
                          if member == "sources/ftc_core.c" else data)
    fmus = _folder(fmu_dir, native_dir, tmp_path / "fmus", changed)
    done = run_native_paper(fmus, tmp_path / "r")
    assert done.returncode == 2, done.stderr
    assert (f"component 'controller' (AdaptiveFTC): its native twin {fmus / 'AdaptiveFTCC.fmu'} "
            f"was built from other C sources than those in {ROOT / 'native'}: its ftc_core.c "
            f"differs from {ROOT / 'native' / 'controller' / 'ftc_core.c'}") in done.stderr


def test_record_mirrors_writes_the_blocks_version_into_its_c_adapter(tmp_path, monkeypatch):
    """`--record-mirrors` after a port: the new version in the adapter of each block that
    differs, nothing else changed; `--mirrors` then reports them the same (exit 0)."""
    import fmus.build
    import fmus.native

    recorded = mirrored_digest(NATIVE_BLOCKS["FaultyActuatorC"])
    native = tmp_path / "native"
    shutil.copytree(ROOT / "native", native)
    monkeypatch.setattr(fmus.native, "NATIVE", native)
    real = fmus.build.block_code_digest
    monkeypatch.setattr(fmus.build, "block_code_digest", lambda name: "0123456789ab"
                        if name == "FaultyActuator" else real(name))
    before = {p: p.read_bytes() for p in native.rglob("*") if p.is_file()}
    assert fmus.native.main(["--mirrors"]) == 1
    assert fmus.native.main(["--record-mirrors"]) == 0
    adapter = native / "actuator" / "FaultyActuatorC.c"
    assert before[adapter].replace(f'"{recorded}"'.encode(), b'"0123456789ab"') \
        == adapter.read_bytes() != before[adapter]
    assert all(p.read_bytes() == data for p, data in before.items() if p != adapter)
    assert fmus.native.main(["--mirrors"]) == 0

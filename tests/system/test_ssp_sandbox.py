"""SSP files are data: what they may make a run read, extract and execute (orchestration/files/sandbox.py).

* component sources that are absolute, climb with '..' or are symbolic links out of the
  .ssd's folder / the archive are refused (exit 2 naming --allow-external-fmus), run with it;
* an .ssp extracts only what its system references, within a size limit that holds against
  the sizes its directory declares and against a directory that lies;
* nothing is left in the temporary folder after a run, a failed run or Ctrl-C;
* a run's recorded system (system.ssp) reruns from a copy of its output folder.
"""

from __future__ import annotations

import io
import os
import shutil
import signal
import struct
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest
from lxml import etree

from orchestration.api import simulate_system
from orchestration.system.builtin import builtin_system
from orchestration.system.description import SystemDescriptionError
from orchestration.system.ssp import read_system, to_xml, write_ssp

ROOT = Path(__file__).resolve().parents[2]
SSD = "{http://ssp-standard.org/SSP1/SystemStructureDescription}"
STOP = "0.02"


def _ssd_with_sources(system, path: Path, sources: dict[str, str]) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(to_xml(system, sources))
    return path


def _cli(*args, tmpdir: Path | None = None, **popen):
    env = {**os.environ, **({"TMPDIR": str(tmpdir)} if tmpdir else {})}
    return subprocess.run([sys.executable, "-m", "orchestration.cli", *map(str, args)],
                          capture_output=True, text=True, cwd=ROOT, env=env, **popen)


def _run_args(system, out):
    return ["run", system, "--stop-time", STOP, "--out", out, "--no-figures", "--quiet"]


def _escaping_ssd(kind: str, fmu_dir: Path, tmp_path: Path) -> Path:
    """The paper's system in tmp_path/system/paper.ssd whose FMUs are outside that folder:
    named by absolute path, by '../', or by symbolic links inside it that point out."""
    system = builtin_system("paper", fmu_dir)
    fmus = {c.name: system.fmu_path(c) for c in system.components}
    folder = tmp_path / "system"
    folder.mkdir()
    if kind == "absolute":
        sources = {name: str(fmu) for name, fmu in fmus.items()}
    elif kind == "parent":
        shutil.copytree(fmu_dir, tmp_path / "fmus")
        sources = {name: f"../fmus/{fmu.name}" for name, fmu in fmus.items()}
    else:
        for fmu in fmus.values():
            (folder / fmu.name).symlink_to(fmu)
        sources = {name: fmu.name for name, fmu in fmus.items()}
    return _ssd_with_sources(system, folder / "paper.ssd", sources)


@pytest.mark.parametrize("kind", ["absolute", "parent", "symlink"])
def test_fmus_outside_the_ssd_folder_are_refused_unless_allowed(fmu_dir, tmp_path, kind):
    path = _escaping_ssd(kind, fmu_dir, tmp_path)
    refused = _cli(*_run_args(path, tmp_path / "refused"))
    assert refused.returncode == 2, refused.stderr
    assert "--allow-external-fmus" in refused.stderr and "Traceback" not in refused.stderr
    for name in ("plant", "controller", "actuator"):
        assert f"component {name!r}" in refused.stderr
    assert not (tmp_path / "refused" / "signals.csv").exists()  # nothing ran
    allowed = _cli(*_run_args(path, tmp_path / "allowed"), "--allow-external-fmus")
    assert allowed.returncode == 0, allowed.stderr
    assert (tmp_path / "allowed" / "signals.csv").is_file()


def test_fmus_outside_an_ssp_are_refused_unless_allowed(fmu_dir, tmp_path):
    """Inside an .ssp: an absolute source and one that climbs out of the archive; allowed, the
    latter is found beside the archive as if it were a folder."""
    system = builtin_system("baseline", fmu_dir)
    arm = system.fmu_path(system.component("plant"))
    shutil.copy(arm, tmp_path / arm.name)
    path = write_ssp(system, tmp_path / "baseline.ssp")
    with zipfile.ZipFile(path) as archive:
        entries = {info.filename: archive.read(info) for info in archive.infolist()}
    root = etree.fromstring(entries["SystemStructure.ssd"])
    sources = {c.get("name"): c for c in root.iter(f"{SSD}Component")}
    controller = system.fmu_path(system.component("controller"))
    sources["controller"].set("source", str(controller))
    sources["plant"].set("source", f"../{arm.name}")
    entries["SystemStructure.ssd"] = etree.tostring(root)
    with zipfile.ZipFile(path, "w") as archive:
        for name, data in entries.items():
            archive.writestr(name, data)
    with pytest.raises(SystemDescriptionError) as info:
        read_system(path)
    text = str(info.value)
    assert "--allow-external-fmus" in text and "'plant'" in text and "'controller'" in text
    assert "'actuator'" not in text  # its source is inside
    read = read_system(path, allow_external_fmus=True)
    assert read.fmu_path(read.component("plant")) == (tmp_path / arm.name).resolve()
    assert read.fmu_path(read.component("controller")) == controller


def _with_entry(path: Path, name: str, data: bytes) -> Path:
    with zipfile.ZipFile(path, "a", zipfile.ZIP_DEFLATED) as archive:
        archive.writestr(name, data)
    return path


def test_an_unreferenced_entry_is_never_extracted(fmu_dir, tmp_path):
    system = builtin_system("paper", fmu_dir)
    path = _with_entry(write_ssp(system, tmp_path / "paper.ssp"), "resources/big.bin",
                       bytes(100 * 10**6))  # 100 MB of zeros, ~100 kB compressed
    assert path.stat().st_size < 5 * 10**6
    read = read_system(path)
    written = {p.relative_to(read.base_dir).as_posix(): p.stat().st_size
               for p in Path(read.base_dir).rglob("*") if p.is_file()}
    expected = {f"resources/{system.fmu_path(c).name}": system.fmu_path(c).stat().st_size
                for c in system.components}
    assert written == expected


def test_the_declared_sizes_are_held_to_the_limit_before_anything_is_written(fmu_dir, tmp_path,
                                                                              monkeypatch):
    temporary = tmp_path / "tmp"
    temporary.mkdir()
    monkeypatch.setattr("tempfile.tempdir", str(temporary))
    system = builtin_system("paper", fmu_dir)
    path = write_ssp(system, tmp_path / "paper.ssp")
    with zipfile.ZipFile(path) as archive:
        ssd = archive.getinfo("SystemStructure.ssd").file_size
    total = ssd + sum(system.fmu_path(c).stat().st_size for c in system.components)
    with pytest.raises(SystemDescriptionError) as info:
        read_system(path, ssp_size_limit=total - 1)
    assert f"declare {total} bytes" in str(info.value) and f"limit of {total - 1}" in str(info.value)
    assert list(temporary.iterdir()) == []
    assert len(read_system(path, ssp_size_limit=total + 10**5).components) == 3


def _lie_about_size(path: Path, name: str, declared: int) -> None:
    """Patch the uncompressed size of ``name`` in the zip's local and central headers."""
    data = bytearray(path.read_bytes())
    encoded = name.encode()
    for signature, offset in ((b"PK\x03\x04", 22), (b"PK\x01\x02", 24)):
        start = 0
        while (start := data.find(signature, start)) >= 0:
            name_at = start + (30 if signature == b"PK\x03\x04" else 46)
            if data[name_at:name_at + len(encoded)] == encoded:
                data[start + offset:start + offset + 4] = struct.pack("<I", declared)
            start += 4
    path.write_bytes(bytes(data))


def test_a_zip_whose_directory_lies_is_stopped(fmu_dir, tmp_path, monkeypatch):
    """A referenced 'FMU' declared as 1 kB that inflates to 50 MB: refused, nothing left."""
    temporary = tmp_path / "tmp"
    temporary.mkdir()
    monkeypatch.setattr("tempfile.tempdir", str(temporary))
    system = builtin_system("free", fmu_dir)
    path = write_ssp(system, tmp_path / "free.ssp")
    entry = f"resources/{system.fmu_path(system.components[0]).name}"
    with zipfile.ZipFile(path) as archive:
        ssd = archive.read("SystemStructure.ssd")
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as archive:
        archive.writestr("SystemStructure.ssd", ssd)
        archive.writestr(entry, bytes(50 * 10**6))
    _lie_about_size(path, entry, 1000)
    with zipfile.ZipFile(path) as archive:
        assert archive.getinfo(entry).file_size == 1000  # the lie is what a reader sees
    with pytest.raises(SystemDescriptionError, match=str(path)):
        read_system(path, ssp_size_limit=10**6)
    assert list(temporary.iterdir()) == []


def test_the_extraction_counts_the_bytes_it_writes(tmp_path):
    """Against a reader that believes the directory: the bytes written stop at the limit."""
    from orchestration.files.sandbox import ArchiveTooLarge, Budget, extract_members

    class Believing:  # gives 5 MB for an entry declared as 1 kB
        def open(self, info):
            return io.BytesIO(bytes(5 * 10**6))

    info = zipfile.ZipInfo("resources/x.fmu")
    info.file_size = 1000
    budget = Budget("lying.ssp", 2 * 10**6)
    with pytest.raises(ArchiveTooLarge, match="more than their declared sizes"):
        extract_members(Believing(), {Path("resources/x.fmu"): info}, tmp_path, budget)
    assert (tmp_path / "resources" / "x.fmu").stat().st_size <= 2 * 10**6


def _dead_pid() -> int:
    child = subprocess.Popen([sys.executable, "-c", "pass"])
    child.wait()
    return child.pid


@pytest.mark.slow
def test_a_cli_run_of_an_ssp_leaves_nothing_in_the_temporary_folder(fmu_dir, tmp_path):
    """After a run, a refused run, a failing block and Ctrl-C; and the folder a killed run
    left is removed by the next."""
    temporary = tmp_path / "tmp"
    temporary.mkdir()
    orphan = temporary / f"timoshenko-ssp-{_dead_pid()}-x"
    (orphan / "resources").mkdir(parents=True)
    path = write_ssp(builtin_system("paper", fmu_dir), tmp_path / "paper.ssp")
    done = _cli(*_run_args(path, tmp_path / "ok"), tmpdir=temporary)
    assert done.returncode == 0, done.stderr
    assert list(temporary.iterdir()) == []
    refused = _cli(*_run_args(path, tmp_path / "bad"), "--set", "plant.no_such=1", tmpdir=temporary)
    assert refused.returncode == 2 and "no_such" in refused.stderr
    assert list(temporary.iterdir()) == []
    failing = _cli("run", path, "--stop-time", "5", "--out", tmp_path / "fail", "--no-figures",
                   "--quiet", "--set", "controller.k1=300", tmpdir=temporary)
    assert failing.returncode == 1, failing.stderr
    assert list(temporary.iterdir()) == []
    env = {**os.environ, "TMPDIR": str(temporary)}
    run = subprocess.Popen([sys.executable, "-m", "orchestration.cli", "run", str(path),
                            "--stop-time", "60", "--out", str(tmp_path / "stopped"),
                            "--no-figures", "--quiet"],
                           cwd=ROOT, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 60
    while not (tmp_path / "stopped" / "signals.csv").is_file() and time.monotonic() < deadline:
        time.sleep(0.05)
    time.sleep(0.3)
    run.send_signal(signal.SIGINT)
    assert run.wait(timeout=60) == 130
    assert list(temporary.iterdir()) == []


def test_the_recorded_system_reruns_from_a_copy_of_its_folder(fmu_dir, tmp_path):
    ran = simulate_system("paper", fmu_dir=fmu_dir, stop_time=0.2, out_dir=tmp_path / "a",
                          figures=False, set={"controller.k": 25})
    copy = tmp_path / "elsewhere" / "deeper" / "b"
    shutil.copytree(tmp_path / "a", copy)
    shutil.rmtree(tmp_path / "a")
    again = read_system(copy / "system.ssp")
    assert again.component("controller").parameters["k"] == 25
    assert all(not again.fmu_path(c).is_relative_to(fmu_dir) for c in again.components)
    signals = simulate_system(copy / "system.ssp", figures=False).result.signals
    for name in ("plant.theta", "actuator.tip_force", "controller.hub_torque_command"):
        np.testing.assert_array_equal(signals[name], ran.result.signals[name], err_msg=name)


def test_a_sweep_spec_sets_how_its_system_files_are_read(tmp_path):
    from orchestration.sweep import SweepSpecError, make_tasks, parse_spec

    base = {"systems": ["paper"], "parameters": {"actuator.tip_force_effectiveness": [0.5]}}
    spec = parse_spec({**base, "allow_external_fmus": True, "ssp_size_limit": 5}, base_dir=tmp_path)
    assert spec.reading == {"allow_external_fmus": True, "ssp_size_limit": 5 * 10**6}
    assert make_tasks(spec)[0].reading == spec.reading
    for key, value in (("allow_external_fmus", "yes"), ("ssp_size_limit", -1)):
        with pytest.raises(SweepSpecError, match=key):
            parse_spec({**base, key: value}, base_dir=tmp_path)

"""The native FMUs' win64 binaries (fmus/native.py, cross-compiled with mingw-w64): beside the
linux64 ones, exporting the FMI 2.0 functions only and importing Windows' own DLLs only, the
same bytes on every build, a valid FMU; without the cross compiler one line and linux64 only.
Under wine (where it is installed), tests/support/native_host/host.c cross-compiled runs the
paper loop on the three DLLs as the linux host runs it on the .so files, and a serialized FMU
state crosses between the two in both directions."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import tempfile
import zipfile
from pathlib import Path

import pytest
from fmpy.validation import validate_fmu

from fmus.native import FMI2_FUNCTIONS, NATIVE_BLOCKS, NativeBuildError, build_native, check_dll
from fmus.native import win64_compiler
from fmus.pe_image import read_pe_image
from native_host import (Block, build_host, build_win64_host, paper_plan, run_host,
                         shipped_library, windows_path, wine_command,
                         wineserver_command)

H = 1e-3
STEPS = 3000            # the paper loop, 3 s at 1 ms: past the actuators' failure at 1 s
HALF = STEPS // 2
needs_gcc = pytest.mark.skipif(shutil.which("gcc") is None, reason="the native build needs gcc")
needs_mingw = pytest.mark.skipif(win64_compiler() is None,
                                 reason="no mingw-w64 cross compiler (x86_64-w64-mingw32-gcc)")


def _paper_twins() -> dict[str, str]:
    from orchestration.system.builtin import SYSTEMS

    by_python = {block.python_identifier: name for name, block in NATIVE_BLOCKS.items()}
    return {component: by_python[identifier]
            for component, identifier in SYSTEMS["paper"].components.items()}


@pytest.fixture(scope="module")
def win64_dir(fmu_dir, tmp_path_factory) -> Path:
    """The paper's three native FMUs built with their win64 DLLs (from fmu_dir's twins)."""
    if shutil.which("gcc") is None or win64_compiler() is None:
        pytest.skip("the win64 build needs gcc and x86_64-w64-mingw32-gcc")
    out = tmp_path_factory.mktemp("win64_fmus")
    for identifier in _paper_twins().values():
        twin = NATIVE_BLOCKS[identifier].python_identifier
        build_native(identifier, out, python_fmu=fmu_dir / f"{twin}.fmu", win64=True)
    return out


def _objdump(dll: Path) -> tuple[set[str], list[str]] | None:
    """(exported names, DLL Name entries) as binutils' objdump -p lists them, or None."""
    objdump = shutil.which("x86_64-w64-mingw32-objdump")
    if objdump is None:
        return None
    listing = subprocess.run([objdump, "-p", str(dll)], capture_output=True, text=True,
                             check=True).stdout
    table = listing.split("[Ordinal/Name Pointer] Table")[-1].split("\n\n")[0]
    exports = set(re.findall(r"^\s*\[\s*\d+\]\s+(\S+)$", table, re.MULTILINE))
    return exports, re.findall(r"DLL Name: (\S+)", listing)


@needs_mingw
def test_the_win64_dll_beside_the_linux_library_exports_fmi_only(win64_dir, tmp_path):
    """Each FMU holds binaries/win64/<id>.dll beside binaries/linux64/<id>.so, validates clean;
    the DLL is x86-64, exports exactly the 34 FMI 2.0 functions and imports KERNEL32.dll and
    msvcrt.dll only (as objdump lists them too, where it is installed)."""
    for identifier in _paper_twins().values():
        fmu = win64_dir / f"{identifier}.fmu"
        with zipfile.ZipFile(fmu) as archive:
            binaries = sorted(n for n in archive.namelist() if n.startswith("binaries/"))
        assert binaries == [f"binaries/linux64/{identifier}.so",
                            f"binaries/win64/{identifier}.dll"]
        assert validate_fmu(str(fmu)) == []
        dll = shipped_library(fmu, tmp_path, "win64")
        image = read_pe_image(dll)
        assert image.machine == "x86-64"
        assert sorted(image.exports) == sorted(FMI2_FUNCTIONS)
        assert sorted(name.lower() for name in image.imports) == ["kernel32.dll", "msvcrt.dll"]
        listed = _objdump(dll)
        if listed is not None:
            assert listed == (set(image.exports), list(image.imports))


@pytest.mark.slow
@needs_mingw
def test_the_win64_build_gives_the_same_bytes_again(win64_dir, fmu_dir, tmp_path):
    """No link time and no path-derived image base in the DLL: a second build is byte-identical."""
    again = build_native("FaultyActuatorC", tmp_path / "again",
                         python_fmu=fmu_dir / "FaultyActuator.fmu", win64=True)
    first = shipped_library(win64_dir / "FaultyActuatorC.fmu", tmp_path, "win64").read_bytes()
    assert shipped_library(again, tmp_path / "again", "win64").read_bytes() == first


@needs_mingw
def test_a_dll_exporting_more_or_importing_other_dlls_is_refused(tmp_path):
    """check_dll names the extra export and the foreign DLL (here user32's MessageBoxA)."""
    beep = "__declspec(dllimport) int __stdcall MessageBeep(unsigned kind);\n"  # user32's
    source = tmp_path / "other.c"
    source.write_text("__declspec(dllexport) int fmi2GetVersion(void) { return 0; }\n"
                      "__declspec(dllexport) int helper(void) { return 1; }\n")
    dll = tmp_path / "other.dll"
    subprocess.run([win64_compiler(), "-shared", "-o", str(dll), str(source)], check=True,
                   capture_output=True)
    with pytest.raises(NativeBuildError) as refused:
        check_dll(dll)
    message = str(refused.value)
    assert "other.dll must export the FMI 2.0 functions only" in message
    assert "missing: fmi2GetTypesPlatform," in message and "others: helper" in message
    (tmp_path / "fmi.c").write_text(beep + "".join(
        f"__declspec(dllexport) void {name}(void) {{ MessageBeep(0); }}\n" for name in FMI2_FUNCTIONS))
    subprocess.run([win64_compiler(), "-shared", "-o", str(dll), str(tmp_path / "fmi.c"),
                    "-luser32"], check=True, capture_output=True)
    with pytest.raises(NativeBuildError, match="other.dll imports USER32.dll: a win64 binary may "
                                               "import only KERNEL32.dll, msvcrt.dll"):
        check_dll(dll)


@needs_gcc
def test_without_the_cross_compiler_one_line_and_the_linux_library(fmu_dir, tmp_path,
                                                                  monkeypatch, capsys):
    """No mingw-w64 (CC_WIN64 names none): one line says so, the FMU holds linux64 only;
    --win64 asks for it: exit 1 naming the compiler, no FMU."""
    from fmus.native import main

    monkeypatch.setenv("CC_WIN64", "no-such-mingw-gcc")
    command = ["FaultyActuatorC", "--python-fmu", str(fmu_dir / "FaultyActuator.fmu")]
    assert main([*command, "--out", str(tmp_path / "a")]) == 0
    notes = [line for line in capsys.readouterr().out.splitlines() if "win64" in line]
    assert notes == ["note: no win64 binaries: the mingw-w64 compiler no-such-mingw-gcc is not "
                     "found (Debian: apt install gcc-mingw-w64-x86-64, or set CC_WIN64); the "
                     "linux64 ones are built"]
    with zipfile.ZipFile(tmp_path / "a" / "FaultyActuatorC.fmu") as archive:
        assert [n for n in archive.namelist() if n.startswith("binaries/")] == [
            "binaries/linux64/FaultyActuatorC.so"]
    assert main([*command, "--win64", "--out", str(tmp_path / "b")]) == 1
    assert capsys.readouterr().out.strip() == ("error: the win64 binaries need the mingw-w64 compiler "
                                      "'no-such-mingw-gcc', not found (Debian: apt install "
                                      "gcc-mingw-w64-x86-64, or set CC_WIN64)")
    assert not (tmp_path / "b" / "FaultyActuatorC.fmu").exists()


# ------------------------------------------------------------------ under wine
@pytest.fixture(scope="module")
def wine():
    """(wine, its environment): a prefix of the tests' own in the temporary folder ($TMPDIR),
    not ~/.wine, kept between sessions (creating one takes ~5 s); its wineserver started
    persistent and its services by a first run, all on /dev/null (a service that inherits a
    run's stdout pipe holds it open until the server exits: 2.7 s a run instead of 0.08 s),
    the server ended after the module."""
    command, server = wine_command(), wineserver_command()
    if command is None or server is None:
        pytest.skip("no wine64")
    prefix = Path(tempfile.gettempdir()) / "timoshenko-cosim-wineprefix"
    # no Mono or Gecko installer at the prefix's creation, no debug channels
    env = {**os.environ, "WINEPREFIX": str(prefix), "WINEDEBUG": "-all",
           "WINEDLLOVERRIDES": "mscoree,mshtml="}
    quiet = {"stdin": subprocess.DEVNULL, "stdout": subprocess.DEVNULL,
             "stderr": subprocess.DEVNULL, "env": env}
    prefix.mkdir(exist_ok=True)        # the server starts only in an existing folder
    subprocess.run([server, "-p"], **quiet, check=True)
    subprocess.run([command, "cmd", "/c", "exit"], **quiet, timeout=120)
    yield command, env
    subprocess.run([server, "-k"], **quiet)


def _blocks(fmus: Path, folder: Path, platform: str) -> dict[str, Block]:
    """The paper's blocks with their ``platform`` binaries (the DLLs named by Windows paths)."""
    blocks = {}
    for component, identifier in _paper_twins().items():
        (folder / component).mkdir(parents=True)
        library = shipped_library(fmus / f"{identifier}.fmu", folder / component, platform)
        blocks[component] = Block(fmus / f"{identifier}.fmu",
                                  windows_path(library) if platform == "win64" else library)
    return blocks


def _path(path: Path, platform: str) -> str:
    return windows_path(path) if platform == "win64" else str(path)


def _close(rows, others) -> bool:
    """Same times, and each theta within 1e-12 of the other's."""
    return len(rows) == len(others) and all(
        a[0] == b[0] and abs(a[1] - b[1]) <= 1e-12 for a, b in zip(rows, others))


@pytest.mark.slow
@needs_mingw
def test_the_win64_dlls_under_wine_run_the_paper_loop_as_on_linux(win64_dir, wine, tmp_path):
    """The paper loop (Gauss-Seidel, 1 ms, 3 s) on the win64 DLLs in host.exe under wine gives
    the linux run's hub angle theta to 1e-12 (here: bit for bit); plant, actuator and controller
    states serialized after 1.5 s on linux restore in the DLLs and those serialized by the DLLs
    on linux (the same format), each second half within 1e-12 of the linux run's."""
    hosts = {"linux64": build_host(tmp_path), "win64": build_win64_host(tmp_path)}
    command, env = wine
    blocks = {platform: _blocks(win64_dir, tmp_path / platform, platform) for platform in hosts}
    theta = blocks["linux64"]["plant"].variables["theta"].valueReference

    def run(platform: str, name: str, plan) -> list[list[float]]:
        done = run_host(hosts[platform], plan.write(tmp_path / f"{name}.plan"), env=env,
                        wine=command if platform == "win64" else None)
        assert done.returncode == 0, (platform, name, done.stdout[-2000:], done.stderr[-2000:])
        return done.rows("record")

    full, states = {}, {}
    for platform, kind in blocks.items():
        plan = paper_plan(kind).add("record", "plant", theta).add("loop", 0.0, H, STEPS)
        full[platform] = run(platform, f"full-{platform}", plan)
        # the first half, then every block's state serialized into a file
        plan = paper_plan(kind).add("loop", 0.0, H, HALF)
        states[platform] = tmp_path / f"states-{platform}"
        states[platform].mkdir()
        for component in kind:
            plan.add("save", component).add("write", component,
                                            _path(states[platform] / component, platform))
        run(platform, f"first-half-{platform}", plan)
    assert len(full["linux64"]) == STEPS and max(abs(r[1]) for r in full["linux64"]) > 0.1
    assert _close(full["win64"], full["linux64"])

    def second_half(platform: str, source: str) -> list[list[float]]:
        """The second half on ``platform`` from the states ``source`` wrote."""
        plan = paper_plan(blocks[platform])
        for component in blocks[platform]:
            plan.add("read", component, _path(states[source] / component, platform))
            plan.add("restore", component)
        plan.add("record", "plant", theta).add("loop", HALF * H, H, STEPS - HALF)
        return run(platform, f"second-{platform}-from-{source}", plan)

    on_linux = second_half("linux64", "linux64")
    # the restored run continues the uninterrupted one (its times t0 + k h on the other grid)
    assert all(abs(a[0] - b[0]) <= 1e-12 and abs(a[1] - b[1]) <= 1e-12
               for a, b in zip(on_linux, full["linux64"][HALF:]))
    assert _close(second_half("win64", "linux64"), on_linux)
    assert _close(second_half("linux64", "win64"), on_linux)

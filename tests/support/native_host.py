"""The C host of tests/native_host/host.c from Python: compiling it (and an FMU's sources, with
or without sanitizers), writing its plans from a model description, running it.

A plan is plain text, one FMI call per line (host.c's comment is its grammar): no XML in the
host, the value references come from the model description here."""

from __future__ import annotations

import math
import shutil
import subprocess
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

from fmpy import read_model_description

from fmus.native import fmi_headers, win64_compiler

HOST_SOURCE = Path(__file__).resolve().parent / "native_host" / "host.c"
SANITIZE = ["-fsanitize=address,undefined", "-fno-omit-frame-pointer", "-g", "-O1"]
#: what the sanitizers print when they find something
SANITIZER_REPORTS = ("ERROR: AddressSanitizer", "ERROR: LeakSanitizer", "runtime error:",
                     "SUMMARY: UndefinedBehaviorSanitizer")
SANITIZER_ENV = {"ASAN_OPTIONS": "detect_leaks=1:halt_on_error=1:abort_on_error=0",
                 "UBSAN_OPTIONS": "halt_on_error=1:print_stacktrace=1"}
_WARNINGS = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-ffp-contract=off"]


def build_host(folder: Path, sanitize: bool = False) -> Path:
    host = folder / ("host-sanitized" if sanitize else "host")
    subprocess.run(["gcc", *_WARNINGS, *(SANITIZE if sanitize else ["-O2"]), f"-I{fmi_headers()}",
                    "-o", str(host), str(HOST_SOURCE), "-ldl"], check=True, capture_output=True,
                   text=True)
    return host


def build_win64_host(folder: Path) -> Path:
    """host.exe: the same host cross-compiled with mingw-w64 (LoadLibrary for dlopen)."""
    host = folder / "host.exe"
    subprocess.run([win64_compiler(), *_WARNINGS, "-O2", f"-I{fmi_headers()}", "-o", str(host),
                    str(HOST_SOURCE)], check=True, capture_output=True, text=True)
    return host


#: platform folder -> the binary's file extension
_EXTENSIONS = {"linux64": ".so", "win64": ".dll"}


def shipped_library(fmu: Path, folder: Path, platform: str = "linux64") -> Path:
    """The FMU's binary for ``platform`` (linux64, win64), extracted into ``folder``."""
    identifier = read_model_description(str(fmu)).coSimulation.modelIdentifier
    library = folder / f"{identifier}{_EXTENSIONS[platform]}"
    with zipfile.ZipFile(fmu) as archive:
        library.write_bytes(archive.read(f"binaries/{platform}/{identifier}{_EXTENSIONS[platform]}"))
    return library


def _installed(names: tuple[str, ...], debian: str) -> str | None:
    found = next((shutil.which(name) for name in names if shutil.which(name)), None)
    return found or (debian if Path(debian).is_file() else None)


def wine_command() -> str | None:
    """wine64 (or wine) where it is installed: Debian's wine64 package alone puts it in
    /usr/lib/wine/ only."""
    return _installed(("wine64", "wine"), "/usr/lib/wine/wine64")


def wineserver_command() -> str | None:
    """wineserver, as wine_command finds wine."""
    return _installed(("wineserver",), "/usr/lib/wine/wineserver64")


def windows_path(path: Path) -> str:
    """A local path as a program under wine names it: drive Z: is the root of the file system."""
    return "Z:" + str(Path(path).resolve()).replace("/", "\\")


def sanitized_library(fmu: Path, folder: Path) -> Path:
    """The FMU's shipped sources compiled with -fsanitize=address,undefined."""
    sources = folder / "sources"
    sources.mkdir(parents=True, exist_ok=True)
    with zipfile.ZipFile(fmu) as archive:
        for name in archive.namelist():
            if name.startswith("sources/") and not name.endswith("/"):
                (sources / Path(name).name).write_bytes(archive.read(name))
    identifier = read_model_description(str(fmu)).coSimulation.modelIdentifier
    library = folder / f"{identifier}-sanitized.so"
    subprocess.run(["gcc", *_WARNINGS, *SANITIZE, "-shared", "-fPIC", f"-I{fmi_headers()}",
                    f"-I{sources}", "-o", str(library), *map(str, sorted(sources.glob("*.c"))),
                    "-lm"], check=True, capture_output=True, text=True)
    return library


def word(value) -> str:
    """A number as the host reads it (strtod/strtol): exact for floats, nan, inf, -inf."""
    if isinstance(value, bool):
        return str(int(value))
    if isinstance(value, float):
        return "nan" if math.isnan(value) else repr(value)
    return str(value)


@dataclass
class Plan:
    """The lines of a host plan."""

    lines: list[str] = field(default_factory=list)

    def add(self, *words, expect: str = "ok") -> "Plan":
        text = " ".join(word(w) for w in words)
        self.lines.append(text if expect == "ok" else f"{text} -> {expect}")
        return self

    def write(self, path: Path) -> Path:
        path.write_text("\n".join(self.lines) + "\n")
        return path


@dataclass
class Block:
    """An FMU's variables as the plans use them (from its model description)."""

    fmu: Path
    library: Path

    def __post_init__(self):
        self.md = read_model_description(str(self.fmu))
        self.variables = {v.name: v for v in self.md.modelVariables}

    def named(self, causality: str, types=("Real",)) -> list:
        return [v for v in self.md.modelVariables if v.causality == causality and v.type in types]

    def load(self, plan: Plan, slot: str, expect: str = "ok", guid: str | None = None) -> None:
        plan.add("load", slot, self.library, guid or self.md.guid, slot, expect=expect)

    def set(self, plan: Plan, slot: str, values: dict, expect: str = "ok") -> None:
        """set_real/set_integer/set_boolean by name and type."""
        for kind in ("Real", "Integer", "Boolean"):
            words = [w for name, value in values.items() if self.variables[name].type == kind
                     for w in (self.variables[name].valueReference, value)]
            if words:
                plan.add(f"set_{kind.lower()}", slot, *words, expect=expect)

    def vrs(self, variables) -> list[int]:
        return [v.valueReference for v in variables]


def paper_plan(blocks: dict) -> Plan:
    """The paper's closed loop (orchestration/system/builtin.py: components in doStep order,
    bindings, the plant -> controller -> actuator -> plant chain) loaded, initialized and wired
    as a host plan: the loop and the records are the caller's."""
    from orchestration.system.builtin import SYSTEMS, chain_connections

    entry = SYSTEMS["paper"]
    plan = Plan()
    for component, block in blocks.items():
        block.load(plan, component)
        plan.add("setup", component, 0.0).add("enter", component)
        block.set(plan, component, entry.bindings.get(component, {}))
    for component in blocks:
        plan.add("exit", component)
    for c in chain_connections(entry, {name: block.md for name, block in blocks.items()}):
        plan.add("wire", c.start_element, blocks[c.start_element].variables[c.start_connector].valueReference,
                 c.end_element, blocks[c.end_element].variables[c.end_connector].valueReference)
    return plan


@dataclass
class HostRun:
    returncode: int
    stdout: str
    stderr: str

    def rows(self, what: str) -> list[list[float]]:
        """The numbers of the output lines that start with ``what`` (get_real, record)."""
        return [[float(x) for x in line.split()[2 if what.startswith("get_") else 1:]]
                for line in self.stdout.splitlines() if line.startswith(what + " ")]

    def sanitizer_reports(self) -> list[str]:
        return [line for line in self.stderr.splitlines() if any(r in line for r in SANITIZER_REPORTS)]


def run_host(host: Path, plan: Path, env: dict | None = None, clean_env: bool = False,
             timeout: float = 120.0, wine: str | None = None) -> HostRun:
    """``host plan``; ``clean_env``: under `env -i` (no environment variables at all); ``wine``:
    host.exe under that wine (the plan named by its Windows path)."""
    if wine is not None:
        command = [wine, str(host), windows_path(plan)]
    else:
        command = ["env", "-i", str(host), str(plan)] if clean_env else [str(host), str(plan)]
    done = subprocess.run(command, capture_output=True, text=True, timeout=timeout,
                          env=None if clean_env else env)
    return HostRun(done.returncode, done.stdout, done.stderr)

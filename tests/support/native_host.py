"""The C host of tests/native_host/host.c from Python: compiling it (and an FMU's sources, with
or without sanitizers), writing its plans from a model description, running it.

A plan is plain text, one FMI call per line (host.c's comment is its grammar): no XML in the
host, the value references come from the model description here."""

from __future__ import annotations

import math
import subprocess
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

from fmpy import read_model_description

from fmus.native import fmi_headers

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


def shipped_library(fmu: Path, folder: Path) -> Path:
    """The FMU's linux64 binary, extracted into ``folder``."""
    identifier = read_model_description(str(fmu)).coSimulation.modelIdentifier
    library = folder / f"{identifier}.so"
    with zipfile.ZipFile(fmu) as archive:
        library.write_bytes(archive.read(f"binaries/linux64/{identifier}.so"))
    return library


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
             timeout: float = 120.0) -> HostRun:
    """``host plan``; ``clean_env``: under `env -i` (no environment variables at all)."""
    command = ["env", "-i", str(host), str(plan)] if clean_env else [str(host), str(plan)]
    done = subprocess.run(command, capture_output=True, text=True, timeout=timeout,
                          env=None if clean_env else env)
    return HostRun(done.returncode, done.stdout, done.stderr)

"""Building the tests' FMI 3.0 C FMUs (tests/data/fmi3_types, tests/data/fmi3_baseline).

fmpy binds all 75 fmi3* functions when it loads an FMU, so a test FMU must define every one.
A test source defines those it implements; :func:`unsupported_functions` writes the others from
fmpy's own ``fmi3FunctionTypes.h`` (each returns fmi3Error, or NULL, and logs nothing), so no
source repeats 60 stubs. Built with gcc (the tests skip without it).
"""

from __future__ import annotations

import re
import subprocess
import zipfile
from pathlib import Path

from fmpy import platform_tuple

from fmus.native import fmi_headers

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "tests" / "data"
_TYPEDEF = re.compile(r"typedef\s+([\w\s\*]+?)\s*\b(fmi3\w+)TYPE\s*\(([^;]*?)\)\s*;", re.S)
CFLAGS = ["-O2", "-std=c99", "-fPIC", "-shared", "-Wall", "-Wextra", "-ffp-contract=off"]


def unsupported_functions(defined: set[str]) -> str:
    """C definitions of every FMI 3.0 function not in ``defined``: each returns fmi3Error
    (NULL for an instantiation, nothing for a void one)."""
    header = (fmi_headers() / "fmi3FunctionTypes.h").read_text()
    lines = ['#include "fmi3Functions.h"', ""]
    for returns, name, arguments in _TYPEDEF.findall(header):
        if name in defined:
            continue
        returns = " ".join(returns.split())
        body = {"fmi3Status": "return fmi3Error;", "fmi3Instance": "return NULL;",
                "void": "return;"}.get(returns, 'return "3.0";')
        lines.append(f"{returns} {name}({' '.join(arguments.split())}) {{ {body} }}")
    return "\n".join(lines) + "\n"


def build_library(source: Path, out: Path, defines: dict[str, str] | None = None) -> Path:
    """Compile ``source`` and the stubs of the FMI 3.0 functions it does not define (read from
    its object's symbol table) into ``out``."""
    flags = [*CFLAGS, "-Werror", f"-I{fmi_headers()}",
             *(f"-D{k}={v}" for k, v in (defines or {}).items())]
    obj = out.with_suffix(".o")
    subprocess.run(["gcc", *[f for f in flags if f != "-shared"], "-c", "-o", str(obj),
                    str(source)], check=True, capture_output=True, text=True)
    symbols = subprocess.run(["nm", "-g", "--defined-only", str(obj)], check=True,
                             capture_output=True, text=True).stdout
    defined = {line.split()[-1] for line in symbols.splitlines() if line.strip()}
    stubs = out.with_name(out.stem + "_unsupported.c")
    stubs.write_text(unsupported_functions(defined))
    subprocess.run(["gcc", *CFLAGS, f"-I{fmi_headers()}", "-Wno-unused-parameter", "-o",
                    str(out), str(obj), str(stubs), "-lm"], check=True, capture_output=True,
                   text=True)
    return out


def package(folder: Path, identifier: str, description: str, library: Path) -> Path:
    """The FMU ``folder/identifier.fmu`` of ``description`` (modelDescription.xml) and the
    compiled ``library``."""
    folder.mkdir(parents=True, exist_ok=True)
    fmu = folder / f"{identifier}.fmu"
    with zipfile.ZipFile(fmu, "w") as archive:
        archive.writestr("modelDescription.xml", description)
        archive.write(library, f"binaries/{platform_tuple}/{identifier}.so")
    return fmu

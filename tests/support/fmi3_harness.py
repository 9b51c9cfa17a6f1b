"""Building the tests' FMI 3.0 C FMUs (tests/data/fmi3_types, tests/data/fmi3_baseline), and
FMI 2.0 ones of the same kind (benchmarks/fmi3_exchange.py: one C model exported both ways).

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

ROOT = Path(__file__).resolve().parents[2]
DATA = ROOT / "tests" / "support" / "data"
_TYPEDEF = {v: re.compile(rf"typedef\s+([\w\s\*]+?)\s*\b(fmi{v}\w+)TYPE\s*\(([^;]*?)\)\s*;", re.S)
            for v in (2, 3)}
CFLAGS = ["-O2", "-std=c99", "-fPIC", "-shared", "-Wall", "-Wextra", "-ffp-contract=off"]


def unsupported_functions(defined: set[str], version: int = 3) -> str:
    """C definitions of every FMI ``version`` (3 or 2) function not in ``defined``: each
    returns fmi<v>Error (NULL for an instantiation, nothing for a void one)."""
    header = (fmi_headers() / f"fmi{version}FunctionTypes.h").read_text()
    lines = [f'#include "fmi{version}Functions.h"', ""]
    for returns, name, arguments in _TYPEDEF[version].findall(header):
        if name in defined:
            continue
        returns = " ".join(returns.split())
        body = {f"fmi{version}Status": f"return fmi{version}Error;",
                "fmi3Instance": "return NULL;", "fmi2Component": "return NULL;",
                "void": "return;"}.get(returns, f'return "{version}.0";')
        lines.append(f"{returns} {name}({' '.join(arguments.split())}) {{ {body} }}")
    return "\n".join(lines) + "\n"


def build_library(source: Path, out: Path, defines: dict[str, str] | None = None,
                  version: int = 3) -> Path:
    """Compile ``source`` and the stubs of the FMI ``version`` functions it does not define
    (read from its object's symbol table) into ``out``."""
    flags = [*CFLAGS, "-Werror", f"-I{fmi_headers()}",
             *(f"-D{k}={v}" for k, v in (defines or {}).items())]
    obj = out.with_suffix(".o")
    subprocess.run(["gcc", *[f for f in flags if f != "-shared"], "-c", "-o", str(obj),
                    str(source)], check=True, capture_output=True, text=True)
    symbols = subprocess.run(["nm", "-g", "--defined-only", str(obj)], check=True,
                             capture_output=True, text=True).stdout
    defined = {line.split()[-1] for line in symbols.splitlines() if line.strip()}
    stubs = out.with_name(out.stem + "_unsupported.c")
    stubs.write_text(unsupported_functions(defined, version))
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

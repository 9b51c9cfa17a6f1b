"""The foreign test system of tests/data/foreign_msd: a mass-spring-damper (MassSpringDamper.c)
under PI position control (PIController.c), two small FMI 2.0 C FMUs of "another tool", built
here with gcc against fmpy's FMI 2.0 headers, their model descriptions the .xml files beside the
sources, and system.ssd connecting them (start, stop and the OSP annotation's step).

The closed loop m x'' + c x' + k x = Kp (r - x) + Ki int (r - x) with the system's values
(m = 1 kg, c = 2 N.s/m, k = 4 N/m, Kp = 10 N/m, Ki = 8 N/(m.s), r = 0.5 m) has the
characteristic polynomial s^3 + 2 s^2 + 14 s + 8 (stable: 2 x 14 > 8), its slowest root
s = -0.60 1/s, so after 20 s x = r and u = k r to within 1e-4.
"""

from __future__ import annotations

import shutil
import subprocess
import zipfile
from pathlib import Path

import pytest

from fmus.native import fmi_headers

DATA = Path(__file__).resolve().parent / "data" / "foreign_msd"
BLOCKS = {"MassSpringDamper": "{3f1c2b9a-6d4e-4a1f-9c2b-1e5d7a8b9c01}",
          "PIController": "{8a2d4c6e-1b3f-4e5a-8d7c-2f4b6a8c0e12}"}
#: the system's values (system.ssd's binding, the model descriptions' starts)
M, C, K, KP, KI, R = 1.0, 2.0, 4.0, 10.0, 8.0, 0.5

needs_gcc = pytest.mark.skipif(shutil.which("gcc") is None,
                               reason="the foreign C FMUs need gcc")


def build_fmu(identifier: str, out: Path, model_description: str | None = None,
              defines: tuple[str, ...] = ()) -> Path:
    """``out``/<identifier>.fmu compiled from tests/data/foreign_msd/<identifier>.c, with its
    .xml model description (or ``model_description``: a variant of it, same binary); ``defines``:
    preprocessor macros (``LATE_OUTPUTS``: the outputs computed only in doStep, fmi2_common.h)."""
    guid = BLOCKS[identifier]
    out.mkdir(parents=True, exist_ok=True)
    library = out / f"{identifier}.so"
    done = subprocess.run(["gcc", "-O2", "-std=c99", "-fPIC", "-shared", "-Wall", "-Wextra",
                           "-Werror", "-ffp-contract=off", f"-I{fmi_headers()}",
                           f'-DFMU_GUID="{guid}"', *(f"-D{macro}" for macro in defines),
                           "-o", str(library),
                           str(DATA / f"{identifier}.c"), "-lm"], capture_output=True, text=True)
    if done.returncode:
        raise RuntimeError(f"gcc failed on {identifier}.c:\n{done.stderr}")
    xml = model_description if model_description is not None else description_of(identifier)
    fmu = out / f"{identifier}.fmu"
    with zipfile.ZipFile(fmu, "w") as archive:
        archive.writestr("modelDescription.xml", xml)
        archive.write(library, f"binaries/linux64/{identifier}.so")
    library.unlink()
    return fmu


def description_of(identifier: str) -> str:
    """The model description of ``identifier`` with its GUID."""
    return (DATA / f"{identifier}.xml").read_text().replace("{GUID}", BLOCKS[identifier])


def build_system(out: Path) -> Path:
    """``out``/system.ssd beside both FMUs."""
    for identifier in BLOCKS:
        build_fmu(identifier, out)
    return Path(shutil.copy(DATA / "system.ssd", out / "system.ssd"))

"""Build the native (C) actuator FMU ``FaultyActuatorC``: no Python inside.

``native/actuator/FaultyActuatorC.c`` implements fmus/actuator/README.md against the FMI 2.0 headers that
ship with fmpy; it stands for a block exported by a third-party tool. Its model description is
the Python ``FaultyActuator`` FMU's, with only the model identifier, name, GUID, generation tool
and ``needsExecutionTool`` changed, so the interface (names, value references, units,
descriptions, start values, dependencies) is identical by construction. The build checks the
value-reference layout that the C code hard-wires against that description.

    timoshenko-cosim build --native            # the Python FMUs and FaultyActuatorC.fmu
    python -m fmus.native --out build/fmus     # FaultyActuatorC.fmu only

The archive holds ``modelDescription.xml`` and ``binaries/linux64/FaultyActuatorC.so``, as a
binary-only FMU from a third-party tool would (the source stays in ``native/actuator/``).
"""

from __future__ import annotations

import hashlib
import os
import re
import shutil
import subprocess
import tempfile
import uuid
import zipfile
from pathlib import Path

from lxml import etree

from .interface import CHANNEL_NAMES

ROOT = Path(__file__).resolve().parents[1]
SOURCE = ROOT / "native" / "actuator" / "FaultyActuatorC.c"
MODEL_IDENTIFIER = "FaultyActuatorC"
PYTHON_IDENTIFIER = "FaultyActuator"

#: value reference -> variable name, as FaultyActuatorC.c hard-wires them (channel i: the
#: interface's i-th)
_FIELDS = ("slope", "right_crossing", "left_crossing", "failure_time", "effectiveness",
           "ramp_duration", "healthy", "no_backlash")
EXPECTED_LAYOUT: dict[int, str] = {
    **{8 * i + j: f"{c}_{f}" for i, c in enumerate(CHANNEL_NAMES) for j, f in enumerate(_FIELDS)},
    **{24 + i: f"{c}_command" for i, c in enumerate(CHANNEL_NAMES)},
    **{27 + i: c for i, c in enumerate(CHANNEL_NAMES)},
    **{30 + i: f"{c}_ideal" for i, c in enumerate(CHANNEL_NAMES)},
    **{33 + i: f"effectiveness[{i + 1}]" for i in range(3)},
}
#: FMI type of each variable the C code serves (Booleans: healthy, no_backlash)
_BOOLEANS = {name for name in EXPECTED_LAYOUT.values() if name.endswith(("_healthy", "_no_backlash"))}

CFLAGS = ["-O2", "-std=c99", "-fPIC", "-shared", "-Wall", "-Wextra", "-Werror",
          "-ffp-contract=off", "-fvisibility=default"]


class NativeBuildError(RuntimeError):
    """The C FMU could not be built (no compiler, no headers, a layout mismatch, ...)."""


def fmi_headers() -> Path:
    """The folder of fmpy's FMI 2.0 headers (fmi2Functions.h, ...)."""
    import fmpy

    for candidate in sorted(Path(fmpy.__file__).parent.rglob("fmi2Functions.h")):
        if (candidate.parent / "fmi2FunctionTypes.h").is_file():
            return candidate.parent
    raise NativeBuildError(f"no fmi2Functions.h under {Path(fmpy.__file__).parent}")


def _platform_folder() -> str:
    import platform

    machine = platform.machine().lower()
    system = platform.system()
    if system == "Linux" and machine in ("x86_64", "amd64"):
        return "linux64"
    if system == "Linux" and machine in ("i386", "i686"):
        return "linux32"
    raise NativeBuildError(f"the native build supports Linux only (this is {system} {machine})")


def _python_description(python_fmu: Path | None) -> bytes:
    """modelDescription.xml of the Python FaultyActuator FMU (built in a temporary folder when
    no FMU is given)."""
    if python_fmu is not None:
        with zipfile.ZipFile(python_fmu) as archive:
            return archive.read("modelDescription.xml")
    from .build import build_fmu

    with tempfile.TemporaryDirectory(prefix="timoshenko_native_") as staging:
        fmu = build_fmu(PYTHON_IDENTIFIER, staging)
        with zipfile.ZipFile(fmu) as archive:
            return archive.read("modelDescription.xml")


def _compiler_version(cc: str) -> str:
    try:
        out = subprocess.run([cc, "--version"], capture_output=True, text=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError) as error:
        raise NativeBuildError(f"C compiler {cc!r} is not usable: {error}") from None
    return out.splitlines()[0].strip() if out else cc


def model_description(python_xml: bytes, source_digest: str, compiler: str) -> tuple[bytes, str]:
    """The C FMU's model description from the Python one: (xml bytes, guid)."""
    root = etree.fromstring(python_xml)
    layout = {}
    for variable in root.find("ModelVariables"):
        layout[int(variable.get("valueReference"))] = (variable.get("name"), variable[0].tag)
    expected = {vr: (name, "Boolean" if name in _BOOLEANS else "Real")
                for vr, name in EXPECTED_LAYOUT.items()}
    if layout != expected:
        mismatch = sorted(set(layout.items()) ^ set(expected.items()))
        raise NativeBuildError(
            "the Python FaultyActuator's variables no longer match the value references "
            f"FaultyActuatorC.c hard-wires (update the C code and EXPECTED_LAYOUT): {mismatch[:6]}")
    root.set("modelName", MODEL_IDENTIFIER)
    root.set("generationTool", f"timoshenko-cosim fmus/native.py ({compiler})")
    root.set("description", root.get("description", "") + " - native C implementation, no Python")
    cosim = root.find("CoSimulation")
    cosim.set("modelIdentifier", MODEL_IDENTIFIER)
    cosim.set("needsExecutionTool", "false")
    # reproducible GUID: the description (GUID blanked) and the C source
    root.set("guid", "")
    digest = hashlib.sha256(etree.tostring(root) + source_digest.encode()).hexdigest()
    guid = "{%s}" % uuid.UUID(digest[:32])
    root.set("guid", guid)
    xml = etree.tostring(root, xml_declaration=True, encoding="UTF-8", pretty_print=True)
    return xml, guid


def build_native(out_dir: Path | str = "build/fmus", python_fmu: Path | str | None = None,
                 cc: str | None = None) -> Path:
    """Compile FaultyActuatorC.c with gcc and package ``<out_dir>/FaultyActuatorC.fmu``.

    python_fmu  the Python FaultyActuator.fmu to take the interface from (default: build one)
    cc          the C compiler (default $CC or gcc)
    """
    cc = cc or os.environ.get("CC") or "gcc"
    if shutil.which(cc) is None:
        raise NativeBuildError(f"C compiler {cc!r} not found (install gcc, or set CC)")
    if not SOURCE.is_file():
        raise NativeBuildError(f"C source {SOURCE} is missing (the native build needs the "
                               "source tree: pip install -e .)")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    headers = fmi_headers()
    platform_folder = _platform_folder()
    source = SOURCE.read_bytes()
    compiler = _compiler_version(cc)
    xml, guid = model_description(_python_description(Path(python_fmu) if python_fmu else None),
                                  hashlib.sha256(source).hexdigest(), compiler)
    with tempfile.TemporaryDirectory(prefix="timoshenko_native_") as staging:
        staging = Path(staging)
        library = staging / f"{MODEL_IDENTIFIER}.so"
        command = [cc, *CFLAGS, f"-I{headers}", f'-DFMU_GUID="{guid}"', "-o", str(library),
                   str(SOURCE), "-lm"]
        completed = subprocess.run(command, capture_output=True, text=True)
        if completed.returncode != 0:
            raise NativeBuildError(f"compiling {SOURCE.name} failed:\n$ {' '.join(command)}\n"
                                   f"{completed.stdout}{completed.stderr}")
        _check_exports(library)
        fmu = out_dir / f"{MODEL_IDENTIFIER}.fmu"
        partial = fmu.with_suffix(".fmu.partial")
        with zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as archive:
            archive.writestr("modelDescription.xml", xml)
            archive.write(library, f"binaries/{platform_folder}/{MODEL_IDENTIFIER}.so")
        partial.replace(fmu)
    return fmu


def _check_exports(library: Path) -> None:
    """Every FMI 2.0 co-simulation function is exported, and nothing links libpython."""
    import ctypes

    names = ["fmi2GetTypesPlatform", "fmi2GetVersion", "fmi2SetDebugLogging", "fmi2Instantiate",
             "fmi2FreeInstance", "fmi2SetupExperiment", "fmi2EnterInitializationMode",
             "fmi2ExitInitializationMode", "fmi2Terminate", "fmi2Reset", "fmi2GetReal",
             "fmi2GetInteger", "fmi2GetBoolean", "fmi2GetString", "fmi2SetReal", "fmi2SetInteger",
             "fmi2SetBoolean", "fmi2SetString", "fmi2GetFMUstate", "fmi2SetFMUstate",
             "fmi2FreeFMUstate", "fmi2SerializedFMUstateSize", "fmi2SerializeFMUstate",
             "fmi2DeSerializeFMUstate", "fmi2GetDirectionalDerivative",
             "fmi2SetRealInputDerivatives", "fmi2GetRealOutputDerivatives", "fmi2DoStep",
             "fmi2CancelStep", "fmi2GetStatus", "fmi2GetRealStatus", "fmi2GetIntegerStatus",
             "fmi2GetBooleanStatus", "fmi2GetStringStatus"]
    handle = ctypes.CDLL(str(library))
    missing = [n for n in names if not hasattr(handle, n)]
    if missing:
        raise NativeBuildError(f"{library.name} does not export {', '.join(missing)}")
    try:
        linked = subprocess.run(["ldd", str(library)], capture_output=True, text=True).stdout
    except OSError:
        return
    if re.search(r"libpython", linked):
        raise NativeBuildError(f"{library.name} links libpython:\n{linked}")


def main(argv: list[str] | None = None) -> int:
    import argparse

    parser = argparse.ArgumentParser(prog="python -m fmus.native", description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("build/fmus"))
    parser.add_argument("--python-fmu", type=Path, default=None,
                        help="the Python FaultyActuator.fmu to take the interface from")
    args = parser.parse_args(argv)
    print(f"built {build_native(args.out, args.python_fmu)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""The FMI 2.0 test FMU of every type (tests/data/fmi2_types/TypesAll.c), built with gcc against
fmpy's FMI 2.0 headers, and systems of it: for test_fmi2_types.py, test_termination.py and
test_unfed_inputs.py.

``VARIABLES`` is the FMU's interface (the C enum's value references, in order); its start
values are those of TypesAll.c ``defaults``. :func:`package` writes an FMU of the compiled
library with that model description or a variant of it (same binary).
"""

from __future__ import annotations

import shutil
import subprocess
import zipfile
from pathlib import Path
from xml.sax.saxutils import quoteattr

import pytest

from fmus.native import fmi_headers
from orchestration.master.stepping import SteppingUnavailable, load_kernel
from orchestration.system.description import Component, Connection, SystemDescription

ROOT = Path(__file__).resolve().parents[2]
SOURCE = ROOT / "tests" / "support" / "data" / "fmi2_types" / "TypesAll.c"
IDENTIFIER = "TypesAll"
GUID = "{0b6f4c5e-8f3a-4d2e-9a71-24c1e3b5d6f8}"

try:  # the executors a test runs the FMU in: the compiled loop where it builds here
    load_kernel()
    STEPPINGS = ["python", "compiled"]
except SteppingUnavailable:
    STEPPINGS = ["python"]

#: (name, type, causality, start) in value-reference order (the enum of TypesAll.c)
VARIABLES = [
    ("u_real", "Real", "input", 1.5), ("y_real", "Real", "output", None),
    ("gain", "Real", "parameter", 2.0), ("stop_at", "Real", "parameter", 1e300),
    ("discard_at", "Real", "parameter", 1e300), ("clock", "Real", "output", None),
    ("u_int", "Integer", "input", 3), ("y_int", "Integer", "output", None),
    ("offset", "Integer", "parameter", 1), ("steps", "Integer", "output", None),
    ("u_bool", "Boolean", "input", True), ("y_bool", "Boolean", "output", None),
    ("u_str", "String", "input", "hello"), ("y_str", "String", "output", None),
    ("prefix", "String", "parameter", "> "),
    ("u_enum", "Enumeration", "input", 2), ("y_enum", "Enumeration", "output", None),
]
#: every input's start value (TypesAll.c defaults): bound in a system, no input is unfed
STARTS = {name: start for name, _, causality, start in VARIABLES if causality == "input"}
#: output -> the input it depends on directly (None: on none, a state)
FEEDTHROUGH = {"y_real": "u_real", "clock": None, "y_int": "u_int", "steps": None,
               "y_bool": "u_bool", "y_str": "u_str", "y_enum": "u_enum"}
#: the typed connections of a chain a -> b: every output of a into b's input of its type
CHAIN = [("y_real", "u_real"), ("y_int", "u_int"), ("y_bool", "u_bool"), ("y_str", "u_str"),
         ("y_enum", "u_enum")]

needs_gcc = pytest.mark.skipif(shutil.which("gcc") is None,
                               reason="the FMI 2.0 test FMU of every type needs gcc")


def _literal(kind: str, value) -> str:
    if kind == "Boolean":
        return "true" if value else "false"
    return repr(value) if kind == "Real" else str(value)


def model_description(variables=VARIABLES, no_start=()) -> str:
    """An FMI 2.0 co-simulation modelDescription.xml of ``variables`` (value reference = row);
    the inputs named in ``no_start`` declare no start value."""
    rows = []
    for vr, (name, kind, causality, start) in enumerate(variables):
        if causality == "parameter":
            attributes = ' variability="fixed" initial="exact"'
        elif causality == "output":
            attributes = (' variability="continuous"' if kind == "Real" else
                          ' variability="discrete"') + ' initial="calculated"'
        else:
            attributes = ' variability="continuous"' if kind == "Real" else ' variability="discrete"'
        typed = ' declaredType="Mode"' if kind == "Enumeration" else ""
        value = (f" start={quoteattr(_literal(kind, start))}"
                 if start is not None and name not in no_start else "")
        rows.append(f'    <ScalarVariable name="{name}" valueReference="{vr}" '
                    f'causality="{causality}"{attributes}><{kind}{typed}{value}/>'
                    "</ScalarVariable>")
    index = {name: i + 1 for i, (name, *_) in enumerate(variables)}
    unknowns = [f'      <Unknown index="{index[out]}" dependencies="'
                f'{index[source] if source else ""}"/>'
                for out, source in FEEDTHROUGH.items() if out in index]
    return "\n".join([
        '<?xml version="1.0" encoding="UTF-8"?>',
        f'<fmiModelDescription fmiVersion="2.0" modelName="{IDENTIFIER}" guid="{GUID}" '
        'generationTool="tests/support/fmi2_types.py" variableNamingConvention="structured">',
        f'  <CoSimulation modelIdentifier="{IDENTIFIER}" canHandleVariableCommunicationStepSize='
        '"true" canGetAndSetFMUstate="true" canSerializeFMUstate="true"/>',
        "  <TypeDefinitions>", '    <SimpleType name="Mode">', "      <Enumeration>",
        '        <Item name="low" value="1"/>', '        <Item name="mid" value="2"/>',
        '        <Item name="high" value="3"/>', "      </Enumeration>", "    </SimpleType>",
        "  </TypeDefinitions>",
        "  <ModelVariables>", *rows, "  </ModelVariables>",
        "  <ModelStructure>", "    <Outputs>", *unknowns, "    </Outputs>",
        "    <InitialUnknowns>", *unknowns, "    </InitialUnknowns>",
        "  </ModelStructure>", "</fmiModelDescription>", ""])


def build_library(out_dir: Path) -> Path:
    """TypesAll.c compiled into ``out_dir`` (warnings are errors)."""
    library = out_dir / f"{IDENTIFIER}.so"
    command = ["gcc", "-O2", "-std=c99", "-fPIC", "-shared", "-Wall", "-Wextra", "-Werror",
               f"-I{fmi_headers()}", f'-DFMU_GUID="{GUID}"', "-o", str(library), str(SOURCE)]
    subprocess.run(command, check=True, capture_output=True, text=True)
    return library


def built_fmu(folder: Path) -> Path:
    """TypesAll.c compiled and packaged with :func:`model_description` in ``folder``."""
    return package(build_library(folder), folder / "fmu" / f"{IDENTIFIER}.fmu")


def package(library: Path, fmu: Path, no_start=()) -> Path:
    """An FMU at ``fmu`` of the compiled ``library`` with :func:`model_description`."""
    fmu.parent.mkdir(parents=True, exist_ok=True)
    with zipfile.ZipFile(fmu, "w") as archive:
        archive.writestr("modelDescription.xml", model_description(no_start=no_start))
        archive.write(library, f"binaries/linux64/{IDENTIFIER}.so")
    return fmu


def system(fmu: Path, components=("a",), connections=(), parameters=None,
           stop_time: float = 0.1) -> SystemDescription:
    """A system of TypesAll instances ``components`` with ``connections`` ((from component,
    output, to component, input)) and ``parameters`` (component -> {name: value})."""
    parameters = parameters or {}
    return SystemDescription(
        name="types", stop_time=stop_time, base_dir=fmu.parent,
        components=[Component(name, str(fmu), dict(parameters.get(name, {})))
                    for name in components],
        connections=[Connection(*c) for c in connections])


def chain(fmu: Path, **options) -> SystemDescription:
    """a -> b: every output of a feeds b's input of its type (:data:`CHAIN`)."""
    return system(fmu, ("a", "b"), [("a", out, "b", into) for out, into in CHAIN], **options)

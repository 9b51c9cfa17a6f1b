"""Independent readings of the files the project writes, with xml.etree only: an FMU's
modelDescription.xml and an .ssd's components, bindings and connections (the tests compare
the project's readers against these)."""

from __future__ import annotations

import subprocess
import sys
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

SSD = "{http://ssp-standard.org/SSP1/SystemStructureDescription}"
SSV = "{http://ssp-standard.org/SSP1/SystemStructureParameterValues}"
_TYPES = ("Real", "Integer", "Enumeration", "Boolean", "String")


def typed(type_name: str, text: str | None):
    """A literal of the model description or the .ssd as the FMI type's Python value."""
    if text is None:
        return None
    if type_name == "Real":
        return float(text)
    if type_name in ("Integer", "Enumeration"):
        return int(text)
    if type_name == "Boolean":
        return text.strip() in ("true", "1")
    return text


def fmu_variables(fmu: Path) -> tuple[str, dict[str, dict]]:
    """(model identifier, {name: {causality, variability, description, type, start, unit,
    min, max}}) of an FMU, in declaration order."""
    with zipfile.ZipFile(fmu) as archive:
        root = ET.fromstring(archive.read("modelDescription.xml"))
    identifier = root.find("CoSimulation").get("modelIdentifier")
    variables = {}
    for variable in root.iter("ScalarVariable"):
        element = next(child for child in variable if child.tag in _TYPES)
        kind = element.tag
        variables[variable.get("name")] = {
            "causality": variable.get("causality", "local"),
            "variability": variable.get("variability", "continuous"),
            "description": variable.get("description", ""),
            "type": kind, "start": typed(kind, element.get("start")),
            "unit": element.get("unit"),
            "min": typed(kind, element.get("min")), "max": typed(kind, element.get("max"))}
    return identifier, variables


def ssd_system(ssd: Path) -> tuple[dict[str, Path], dict[str, dict], set[tuple[str, str]]]:
    """({component: FMU path}, {component: {parameter: value}}, {(component, fed input)})."""
    root = ET.parse(ssd).getroot()
    sources, bindings = {}, {}
    for component in root.iter(f"{SSD}Component"):
        name = component.get("name")
        sources[name] = (ssd.parent / component.get("source")).resolve()
        bindings[name] = {}
        for parameter in component.iter(f"{SSV}Parameter"):
            value = parameter[0]
            bindings[name][parameter.get("name")] = typed(value.tag.split("}")[1],
                                                          value.get("value"))
    fed = {(c.get("endElement"), c.get("endConnector")) for c in root.iter(f"{SSD}Connection")}
    return sources, bindings, fed


def write_builtin_systems(fmu_dir: Path, out: Path) -> Path:
    """``out`` with paper/baseline/free .ssd and .ssp from `timoshenko-cosim ssp`."""
    done = subprocess.run([sys.executable, "-m", "orchestration.cli", "ssp", "paper", "baseline",
                           "free", "--out", str(out), "--fmu-dir", str(fmu_dir)],
                          cwd=Path(__file__).resolve().parents[2], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    return out

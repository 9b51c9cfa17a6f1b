"""System descriptions in the SSP 1.0 format (``.ssd`` files and ``.ssp`` archives).

A :class:`SystemDescription` holds what the master needs and nothing of the blocks' internals:
components (name, FMU file, parameter values), connections (name to name) and the default
experiment. :func:`read_system` parses an ``.ssd`` (FMU sources relative to the file) or an
``.ssp`` archive (FMUs inside it), validating it against the SSP 1.0 schema that ships with
fmpy; :func:`write_ssd` / :func:`write_ssp` write one that third-party SSP tools can open.
"""

from __future__ import annotations

import shutil
import tempfile
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

from lxml import etree

NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
}
_TYPES = ("Real", "Integer", "Boolean", "String")
#: name of the ssv:ParameterSet holding each component's bindings in the files written here
PARAMETER_SET_NAME = "parameters"


class SystemDescriptionError(Exception):
    """A system description that cannot be read or does not fit its FMUs; ``problems`` lists
    every problem found."""

    def __init__(self, problems: list[str], what: str = "system description"):
        self.problems = list(problems)
        super().__init__(f"{what}: {len(self.problems)} problem(s):\n  - " + "\n  - ".join(self.problems))


@dataclass
class Component:
    """One FMU instance of a system.

    name        instance name (unique in the system)
    source      path of the ``.fmu`` file (absolute, or relative to the system's base folder)
    parameters  FMU variable name -> value (float, int, bool or str) applied before initialization
    """

    name: str
    source: str
    parameters: dict[str, object] = field(default_factory=dict)


@dataclass(frozen=True)
class Connection:
    """``start_element.start_connector`` (an output) feeds ``end_element.end_connector`` (an input)."""

    start_element: str
    start_connector: str
    end_element: str
    end_connector: str

    def __str__(self) -> str:
        return f"{self.start_element}.{self.start_connector} -> {self.end_element}.{self.end_connector}"


@dataclass
class SystemDescription:
    """A co-simulation system: components, connections, default experiment.

    base_dir    folder that relative component sources are resolved against
    """

    name: str
    components: list[Component]
    connections: list[Connection]
    description: str = ""
    start_time: float = 0.0
    stop_time: float | None = None
    base_dir: Path = field(default_factory=Path.cwd)

    def component(self, name: str) -> Component:
        for component in self.components:
            if component.name == name:
                return component
        raise KeyError(f"no component {name!r} in system {self.name!r}; "
                       f"components: {', '.join(c.name for c in self.components)}")

    def fmu_path(self, component: Component) -> Path:
        path = Path(component.source)
        return path if path.is_absolute() else (self.base_dir / path)


# ---------------------------------------------------------------------------- reading
def _schema() -> etree.XMLSchema:
    import fmpy.ssp

    return etree.XMLSchema(file=str(Path(fmpy.ssp.__file__).parent / "schema" /
                                    "SystemStructureDescription.xsd"))


def _parameter_value(type_name: str, literal: str):
    if type_name == "Real":
        return float(literal)
    if type_name == "Integer":
        return int(literal)
    if type_name == "Boolean":
        return literal.strip().lower() in ("true", "1")
    return literal


def parse_ssd(xml: bytes, base_dir: Path, origin: str) -> SystemDescription:
    """Parse the bytes of an ``.ssd``; raise SystemDescriptionError listing what is wrong."""
    try:
        root = etree.fromstring(xml)
    except etree.XMLSyntaxError as error:
        raise SystemDescriptionError([f"{origin} is not well-formed XML: {error}"]) from None
    schema = _schema()
    if not schema.validate(root):
        raise SystemDescriptionError(
            [f"{origin} line {e.line}: {e.message}" for e in schema.error_log],
            what=f"{origin} does not conform to the SSP 1.0 schema")
    system = root.find("ssd:System", NS)
    components = []
    for element in system.findall("ssd:Elements/ssd:Component", NS):
        parameters = {}
        for parameter in element.findall(
                "ssd:ParameterBindings/ssd:ParameterBinding/ssd:ParameterValues/"
                "ssv:ParameterSet/ssv:Parameters/ssv:Parameter", NS):
            for type_name in _TYPES:
                typed = parameter.find(f"ssv:{type_name}", NS)
                if typed is not None:
                    parameters[parameter.get("name")] = _parameter_value(type_name, typed.get("value"))
        components.append(Component(element.get("name"), element.get("source"), parameters))
    connections = [
        Connection(c.get("startElement", ""), c.get("startConnector"),
                   c.get("endElement", ""), c.get("endConnector"))
        for c in system.findall("ssd:Connections/ssd:Connection", NS)
    ]
    experiment = root.find("ssd:DefaultExperiment", NS)
    start = float(experiment.get("startTime", 0.0)) if experiment is not None else 0.0
    stop = experiment.get("stopTime") if experiment is not None else None
    return SystemDescription(
        name=root.get("name"), components=components, connections=connections,
        description=system.get("description", ""), start_time=start,
        stop_time=float(stop) if stop is not None else None, base_dir=base_dir)


def read_system(path: Path | str) -> SystemDescription:
    """Read an ``.ssd`` file or an ``.ssp`` archive (extracted to a temporary folder that
    lives as long as the process)."""
    path = Path(path)
    if not path.is_file():
        raise SystemDescriptionError([f"system file {path} does not exist"])
    if path.suffix.lower() == ".ssp" or zipfile.is_zipfile(path):
        try:
            with zipfile.ZipFile(path) as archive:
                xml = archive.read("SystemStructure.ssd")
                extract_dir = Path(tempfile.mkdtemp(prefix="timoshenko_ssp_"))
                archive.extractall(extract_dir)
        except (zipfile.BadZipFile, KeyError) as error:
            raise SystemDescriptionError(
                [f"{path} is not an SSP archive with a SystemStructure.ssd: {error}"]) from None
        _EXTRACTED.append(extract_dir)
        return parse_ssd(xml, extract_dir, str(path))
    return parse_ssd(path.read_bytes(), path.resolve().parent, str(path))


_EXTRACTED: list[Path] = []


def _cleanup_extracted() -> None:
    for folder in _EXTRACTED:
        shutil.rmtree(folder, ignore_errors=True)


import atexit  # noqa: E402  (registered right after the list it cleans)

atexit.register(_cleanup_extracted)


# ---------------------------------------------------------------------------- writing
def _q(prefix: str, tag: str) -> str:
    return f"{{{NS[prefix]}}}{tag}"


def _literal(value) -> tuple[str, str]:
    if isinstance(value, bool):
        return "Boolean", "true" if value else "false"
    if isinstance(value, int):
        return "Integer", str(value)
    if isinstance(value, float):
        return "Real", repr(value)
    return "String", str(value)


def to_xml(system: SystemDescription, sources: dict[str, str] | None = None) -> bytes:
    """The ``.ssd`` XML of ``system``; ``sources`` overrides component sources by name.

    Connectors (kind, type, unit) and the unit definitions are read from the FMUs' model
    descriptions, so the file states the interface exactly as the FMUs declare it.
    """
    from fmpy import read_model_description

    sources = sources or {}
    root = etree.Element(_q("ssd", "SystemStructureDescription"), nsmap=NS,
                         version="1.0", name=system.name)
    xsystem = etree.SubElement(root, _q("ssd", "System"), name=system.name)
    if system.description:
        xsystem.set("description", system.description)
    elements = etree.SubElement(xsystem, _q("ssd", "Elements"))
    units: dict[str, object] = {}
    for component in system.components:
        md = read_model_description(str(system.fmu_path(component)), validate=False)
        for unit in md.unitDefinitions:
            units.setdefault(unit.name, unit.baseUnit)
        xcomponent = etree.SubElement(elements, _q("ssd", "Component"), name=component.name,
                                      type="application/x-fmu-sharedlibrary",
                                      source=sources.get(component.name, component.source))
        connectors = etree.SubElement(xcomponent, _q("ssd", "Connectors"))
        for variable in md.modelVariables:
            if variable.causality not in ("input", "output"):
                continue
            connector = etree.SubElement(connectors, _q("ssd", "Connector"),
                                         name=variable.name, kind=variable.causality)
            typed = etree.SubElement(connector, _q("ssc", variable.type))
            if variable.type == "Real" and variable.unit:
                typed.set("unit", variable.unit)
        if component.parameters:
            bindings = etree.SubElement(xcomponent, _q("ssd", "ParameterBindings"))
            binding = etree.SubElement(bindings, _q("ssd", "ParameterBinding"))
            values = etree.SubElement(binding, _q("ssd", "ParameterValues"))
            # one set name for every component: masters that apply parameter sets by name
            # (ecos: --parameterSet) then apply all the bindings at once
            parameter_set = etree.SubElement(values, _q("ssv", "ParameterSet"), version="1.0",
                                             name=PARAMETER_SET_NAME)
            parameters = etree.SubElement(parameter_set, _q("ssv", "Parameters"))
            for name, value in component.parameters.items():
                xparameter = etree.SubElement(parameters, _q("ssv", "Parameter"), name=name)
                type_name, literal = _literal(value)
                etree.SubElement(xparameter, _q("ssv", type_name), value=literal)
    if system.connections:
        xconnections = etree.SubElement(xsystem, _q("ssd", "Connections"))
        for c in system.connections:
            etree.SubElement(xconnections, _q("ssd", "Connection"),
                             startElement=c.start_element, startConnector=c.start_connector,
                             endElement=c.end_element, endConnector=c.end_connector)
    if units:
        xunits = etree.SubElement(root, _q("ssd", "Units"))
        for name in sorted(units):
            xunit = etree.SubElement(xunits, _q("ssc", "Unit"), name=name)
            base = units[name]
            attributes = {}
            if base is not None:
                for key in ("kg", "m", "s", "A", "K", "mol", "cd", "rad"):
                    exponent = getattr(base, key, 0)
                    if exponent:
                        attributes[key] = str(int(exponent))
            etree.SubElement(xunit, _q("ssc", "BaseUnit"), attributes)
    experiment = etree.SubElement(root, _q("ssd", "DefaultExperiment"),
                                  startTime=repr(float(system.start_time)))
    if system.stop_time is not None:
        experiment.set("stopTime", repr(float(system.stop_time)))
    xml = etree.tostring(root, pretty_print=True, xml_declaration=True, encoding="UTF-8")
    schema = _schema()
    if not schema.validate(etree.fromstring(xml)):  # our own output must be valid SSP 1.0
        raise SystemDescriptionError([str(e) for e in schema.error_log], what="generated SSD")
    return xml


def write_ssd(system: SystemDescription, path: Path | str) -> Path:
    """Write ``system`` as an ``.ssd`` file; FMU sources are written relative to its folder
    where possible."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    sources = {}
    for component in system.components:
        fmu = system.fmu_path(component).resolve()
        try:
            sources[component.name] = str(Path(_relpath(fmu, path.parent.resolve())))
        except ValueError:
            sources[component.name] = str(fmu)
    path.write_bytes(to_xml(system, sources))
    return path


def _relpath(target: Path, start: Path) -> str:
    import os

    return os.path.relpath(target, start)


def write_ssp(system: SystemDescription, path: Path | str) -> Path:
    """Write ``system`` as a self-contained ``.ssp`` archive: ``SystemStructure.ssd`` plus the
    FMUs under ``resources/``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    sources = {}
    files = {}
    for component in system.components:
        fmu = system.fmu_path(component)
        sources[component.name] = f"resources/{fmu.name}"
        files[fmu.name] = fmu
    xml = to_xml(system, sources)
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as archive:
        archive.writestr("SystemStructure.ssd", xml)
        for name, fmu in files.items():
            archive.write(fmu, f"resources/{name}")
    return path

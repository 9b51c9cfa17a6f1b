"""System descriptions in the SSP 1.0 format (``.ssd`` files and ``.ssp`` archives),
read into and written from the model of ``description``.

:func:`read_system` parses an ``.ssd`` (FMU sources below the file's folder) or an ``.ssp`` archive (FMUs inside it, only the referenced
entries extracted, size-limited: ``orchestration.files.sandbox``), validating it against the SSP 1.0
schemas that ship with fmpy (:func:`opened_system` removes an archive's extraction after
use); :func:`write_ssd` / :func:`write_ssp` write one that third-party SSP tools can open.

What the reader applies, what it ignores and what it refuses: every element of SSP 1.0 is one
of the three, so no content with a meaning is silently dropped.

applied
    ``ssd:Component`` (FMU co-simulation components), ``ssd:Connection`` between component
    connectors with ``suppressUnitConversion`` and ``ssc:LinearTransformation`` (factor,
    offset), ``ssd:ParameterBinding`` on a component or on the system (names
    ``component.parameter``; system bindings take precedence) with ``prefix``, inline
    (``ssd:ParameterValues``) or from an ``.ssv`` file (``source``, below the ``.ssd``'s folder
    or inside the ``.ssp``, validated against the SSV schema), ``ssv:Real`` (with ``unit``:
    converted to the FMU's unit), ``ssv:Integer``, ``ssv:Boolean``, ``ssv:String``,
    ``ssd:Units`` / ``ssv:Units`` (unit conversion, see ``orchestration.system.units``), the
    connectors' declared units (must equal the FMU's), ``ssd:DefaultExperiment`` (start and
    stop time, and the step from libcosim's OSP annotation ``osp:FixedStepAlgorithm
    baseStepSize`` on it: the defaults of ``run``).
ignored (no effect on a run)
    other ``Annotations``, ``ElementGeometry``, ``ConnectorGeometry``, ``ConnectionGeometry``,
    ``SystemGeometry``, ``GraphicalElements``, ``Enumerations``, the top system's own
    ``Connectors`` (nothing can connect to them, see below), metadata attributes (``id``,
    ``description``, ``author``, ...).
refused (SystemDescriptionError naming the element and the file)
    nested ``ssd:System``, ``ssd:SignalDictionaries`` and ``ssd:SignalDictionaryReference``,
    components that are not FMUs (``type``) or ask for ``implementation="ModelExchange"``,
    connections to the system's own connectors (no ``startElement``/``endElement``),
    ``ssd:ParameterMapping``, parameter bindings of another ``type`` or with
    ``sourceBase="component"``, binding sources outside the ``.ssd``'s folder / the archive
    (absolute paths, ``..``, URLs), component sources likewise (unless
    ``allow_external_fmus``), ``ssv:Enumeration`` and ``ssv:Binary`` values,
    ``ssc:BooleanMappingTransformation``, ``ssc:IntegerMappingTransformation`` and
    ``ssc:EnumerationMappingTransformation`` (the master maps Real values only), and any
    element the SSP 1.0 schemas allow as free content (``xs:any``) other than an
    ``ssv:ParameterSet`` in ``ssd:ParameterValues``.
"""

from __future__ import annotations

import contextlib
import math
import numbers
import os
import re
import shutil
import zipfile
import zlib
from collections.abc import Iterator
from pathlib import Path, PurePosixPath

from lxml import etree

from ..files.atomic import atomic_path, write_atomic
from ..files.sandbox import (ALLOW_EXTERNAL_FLAG, DEFAULT_SIZE_LIMIT, ArchiveTooLarge, Budget,
                             SourceRefused, archive_members, check_declared, contained_member,
                             contained_path, extract_members, extraction_folder, read_member)
from .description import (Component, Connection, LinearTransformation, SystemDescription,
                          SystemDescriptionError)
from .units import BASE_UNITS, Unit, conversion, definition_problem, fmu_units

NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
}
_TYPES = ("Real", "Integer", "Boolean", "String")
#: name of the ssv:ParameterSet holding each component's bindings in the files written here
PARAMETER_SET_NAME = "parameters"
_PARAMETER_SET_TYPE = "application/x-ssp-parameter-set"
_FMU_TYPE = "application/x-fmu-sharedlibrary"


# ---------------------------------------------------------------------------- reading
def _q(prefix: str, tag: str) -> str:
    return f"{{{NS[prefix]}}}{tag}"


_PREFIX_OF = {uri: prefix for prefix, uri in NS.items()}


def _tag_name(element) -> str:
    """``ssd:ParameterMapping`` for an element in a known namespace, else its Clark name."""
    qname = etree.QName(element)
    prefix = _PREFIX_OF.get(qname.namespace)
    return f"{prefix}:{qname.localname}" if prefix else element.tag


_APPLIED = {_q("ssd", t) for t in (
    "SystemStructureDescription", "System", "Elements", "Component", "Connectors", "Connector",
    "ParameterBindings", "ParameterBinding", "ParameterValues", "Connections", "Connection",
    "Units", "DefaultExperiment")} | {_q("ssc", t) for t in (
    "Real", "Integer", "Boolean", "String", "Enumeration", "Binary", "LinearTransformation",
    "Unit", "BaseUnit")} | {_q("ssv", t) for t in (
    "ParameterSet", "Parameters", "Parameter", "Real", "Integer", "Boolean", "String", "Units")}
#: subtrees without effect on a run
_IGNORED = {_q("ssd", t) for t in (
    "Annotations", "ElementGeometry", "ConnectorGeometry", "ConnectionGeometry", "SystemGeometry",
    "GraphicalElements", "Enumerations")} | {_q("ssv", "Annotations"), _q("ssv", "Enumerations")}
_REAL_ONLY = "the master maps Real values only (LinearTransformation)"
_REFUSED = {
    _q("ssd", "SignalDictionaries"): "signal dictionaries are not supported",
    _q("ssd", "SignalDictionaryReference"): "signal dictionaries are not supported",
    _q("ssd", "ParameterMapping"): "parameter mappings are not supported (bind the parameters "
                                   "by their FMU variable names)",
    _q("ssc", "BooleanMappingTransformation"): _REAL_ONLY,
    _q("ssc", "IntegerMappingTransformation"): _REAL_ONLY,
    _q("ssc", "EnumerationMappingTransformation"): _REAL_ONLY,
    _q("ssv", "Enumeration"): "enumeration parameter values are not supported (give the "
                              "Integer value)",
    _q("ssv", "Binary"): "binary parameter values are not supported",
}


def _unsupported(root, origin: str) -> list[str]:
    """Every element of ``root``'s tree that this reader would otherwise ignore although it
    means something (see the module docstring), with its line."""
    problems: list[str] = []

    def refuse(element, why):
        problems.append(f"{origin} line {element.sourceline}: <{_tag_name(element)}"
                        f"{_label(element)}> is not supported: {why}")

    def walk(element):
        tag, parent = element.tag, element.getparent()
        if not isinstance(tag, str) or tag in _IGNORED:  # comments, processing instructions
            return
        if tag in _REFUSED:
            return refuse(element, _REFUSED[tag])
        if tag not in _APPLIED:
            return refuse(element, "this reader does not implement it")
        if tag == _q("ssd", "System") and parent is not None and parent.tag == _q("ssd", "Elements"):
            return refuse(element, "nested systems are not supported")
        if tag == _q("ssd", "Connectors") and parent is not None and parent.tag == _q("ssd", "System"):
            return  # the system's own interface: connections to it are refused below
        problem = _attribute_problem(element)
        if problem:
            return refuse(element, problem)
        for child in element:
            walk(child)

    walk(root)
    return problems


def _label(element) -> str:
    name = element.get("name")
    return f' name="{name}"' if name is not None else ""


def _attribute_problem(element) -> str | None:
    """Why an applied element's attributes ask for something this reader does not do."""
    tag = element.tag
    if tag == _q("ssd", "Component"):
        if element.get("type", _FMU_TYPE) != _FMU_TYPE:
            return f"type {element.get('type')!r}: only FMU components ({_FMU_TYPE})"
        if element.get("implementation", "any") == "ModelExchange":
            return "implementation 'ModelExchange': this master runs co-simulation FMUs"
    elif tag == _q("ssd", "Connection"):
        if not element.get("startElement") or not element.get("endElement"):
            return ("a connection to the system's own connectors (no startElement or "
                    "endElement): only connections between components")
    elif tag == _q("ssd", "ParameterBinding"):
        if element.get("type", _PARAMETER_SET_TYPE) != _PARAMETER_SET_TYPE:
            return f"type {element.get('type')!r}: only {_PARAMETER_SET_TYPE}"
        if element.get("sourceBase", "SSD") != "SSD":
            return "sourceBase 'component': only sources relative to the SSD"
        if element.get("source") and element.find("ssd:ParameterValues", NS) is not None:
            return "both a source and inline ParameterValues"
    elif tag == _q("ssd", "ParameterValues"):
        content = [c for c in element if isinstance(c.tag, str)]
        if len(content) > 1 or any(c.tag != _q("ssv", "ParameterSet") for c in content):
            return "only one ssv:ParameterSet"
    elif tag == _q("ssc", "LinearTransformation"):
        for name in ("factor", "offset"):
            if not math.isfinite(float(element.get(name, 0.0))):
                return f"{name} = {element.get(name)}: must be finite"
    return None


_SCHEMAS: dict[str, etree.XMLSchema] = {}


def _schema(file_name: str = "SystemStructureDescription.xsd") -> etree.XMLSchema:
    """An SSP 1.0 schema of the folder that ships with fmpy (SSD, or SSV for parameter sets)."""
    if file_name not in _SCHEMAS:
        import fmpy.ssp

        _SCHEMAS[file_name] = etree.XMLSchema(
            file=str(Path(fmpy.ssp.__file__).parent / "schema" / file_name))
    return _SCHEMAS[file_name]


_SSV_SCHEMA = "SystemStructureParameterValues.xsd"


def _valid_tree(xml: bytes, origin: str, schema_file: str, standard: str):
    """The parsed and schema-valid root of ``xml``, with everything it may not contain refused."""
    try:
        root = etree.fromstring(xml)
    except etree.XMLSyntaxError as error:
        raise SystemDescriptionError([f"{origin} is not well-formed XML: {error}"]) from None
    schema = _schema(schema_file)
    if not schema.validate(root):
        raise SystemDescriptionError([f"{origin} line {e.line}: {e.message}" for e in schema.error_log],
                                     what=f"{origin} does not conform to the {standard} schema")
    problems = _unsupported(root, origin)
    if problems:
        raise SystemDescriptionError(problems, what=f"{origin} has content this reader does not "
                                                    "implement")
    return root


def _parameter_value(type_name: str, literal: str):
    if type_name == "Real":
        return float(literal)
    if type_name == "Integer":
        return int(literal)
    if type_name == "Boolean":
        return literal.strip().lower() in ("true", "1")
    return literal


def _units(element, where: str) -> dict[str, Unit]:
    """The ``ssc:Unit`` definitions of an ``ssd:Units`` / ``ssv:Units`` element (or None) in
    ``where`` (the file); SystemDescriptionError for two of one name or an impossible factor or
    offset (:func:`orchestration.system.units.definition_problem`)."""
    units, lines, problems = {}, {}, []
    for unit in element.findall("ssc:Unit", NS) if element is not None else ():
        name, line = unit.get("name"), unit.sourceline
        base = unit.find("ssc:BaseUnit", NS)
        factor, offset = float(base.get("factor", 1.0)), float(base.get("offset", 0.0))
        if name in units:
            problems.append(f"{where}: two ssc:Unit named {name!r} (lines {lines[name]} and "
                            f"{line}): one definition per name")
        problem = definition_problem(factor, offset)
        if problem is not None:
            problems.append(f"{where} line {line}: unit {name!r}: BaseUnit {problem}")
        units[name], lines[name] = Unit(name, tuple(int(base.get(b, 0)) for b in BASE_UNITS),
                                        factor, offset, where), line
    if problems:
        raise SystemDescriptionError(problems)
    return units


def bound_source(source: str, base_dir: Path, origin: str) -> Path:
    """The file a ParameterBinding's ``source`` names: a relative path that stays below
    ``base_dir`` (the .ssd's folder, or the root of the extracted .ssp)."""
    try:
        path = contained_path(source, base_dir)
        if path.is_file():
            return path
        why = f"{path} does not exist"
    except SourceRefused as refused:
        why = str(refused)
    raise SystemDescriptionError([f"{origin}: ParameterBinding source {source!r} is refused: {why}"])


def _component_sources(root) -> dict[str, str]:
    """component name -> its ``source`` attribute."""
    return {c.get("name"): c.get("source")
            for c in root.findall("ssd:System/ssd:Elements/ssd:Component", NS)}


def _external_fmu(name: str, source: str, why: str, origin: str) -> str:
    return (f"{origin}: component {name!r}: source {source!r} is refused: {why}; an FMU is "
            f"native code this run would execute: pass {ALLOW_EXTERNAL_FLAG} (API: "
            "allow_external_fmus=True) to run FMUs from outside")


def _check_fmu_sources(root, base_dir: Path, origin: str) -> None:
    """Refuse component sources outside ``base_dir`` (an .ssd's folder)."""
    problems = []
    for name, source in _component_sources(root).items():
        try:
            contained_path(source, base_dir)
        except SourceRefused as refused:
            problems.append(_external_fmu(name, source, str(refused), origin))
    if problems:
        raise SystemDescriptionError(problems)


def _binding_entries(owner, base_dir: Path, origin: str) -> list[tuple]:
    """(name with the binding's prefix, value, unit or None, the set's units) of every
    parameter bound on ``owner`` (a Component or the System), later bindings last."""
    entries = []
    for binding in owner.findall("ssd:ParameterBindings/ssd:ParameterBinding", NS):
        source = binding.get("source")
        if source:
            where = f"{origin}: {source}"
            parameter_set = _valid_tree(bound_source(source, base_dir, origin).read_bytes(),
                                        where, _SSV_SCHEMA, "SSP 1.0 parameter values (SSV)")
        else:
            parameter_set = binding.find("ssd:ParameterValues/ssv:ParameterSet", NS)
            if parameter_set is None:
                continue
            # free content to the SSD schema: validate it as the SSV it is
            where = f"{origin} line {parameter_set.sourceline} (inline ParameterSet)"
            _valid_tree(etree.tostring(parameter_set), where, _SSV_SCHEMA,
                        "SSP 1.0 parameter values (SSV)")
        units = _units(parameter_set.find("ssv:Units", NS), where)
        prefix = binding.get("prefix", "")
        lines, duplicates = {}, []
        for parameter in parameter_set.findall("ssv:Parameters/ssv:Parameter", NS):
            name, line = parameter.get("name"), parameter.sourceline
            if name in lines:   # the last would win silently
                duplicates.append(f"{where}: ssv:ParameterSet {parameter_set.get('name')!r}: two "
                                  f"ssv:Parameter named {name!r} (lines {lines[name]} and {line}): "
                                  "one value per name and set")
            lines.setdefault(name, line)
            for type_name in _TYPES:
                typed = parameter.find(f"ssv:{type_name}", NS)
                if typed is not None:
                    entries.append((prefix + parameter.get("name"),
                                    _parameter_value(type_name, typed.get("value")),
                                    typed.get("unit"), units))
        if duplicates:
            raise SystemDescriptionError(duplicates)
    return entries


def _model_description(path: Path):
    from .model_description import read_description  # the master's view (of an FMI 3.0 FMU too)

    try:
        return read_description(str(path))
    except Exception:  # missing or unreadable: the checks report it with the rest
        return None


def _resolve_units(components, connector_units, pending, base_dir: Path, system_units,
                   origin: str) -> list[str]:
    """Convert the parameter values given in a unit other than their FMU variable's (``pending``:
    (component name, parameter) -> (unit, the set's units)), and check that the declared
    connector units (``connector_units``: (component name, connector) -> unit) are the FMU's;
    returns the problems."""
    problems, descriptions = [], {}

    def variable_of(component, name):
        if component.name not in descriptions:
            path = Path(component.source)
            descriptions[component.name] = _model_description(
                path if path.is_absolute() else base_dir / path)
        md = descriptions[component.name]
        variable = next((v for v in md.modelVariables if v.name == name), None) if md else None
        return md, variable

    by_name = {c.name: c for c in components}
    for (component_name, name), (unit, set_units) in pending.items():
        component = by_name[component_name]
        value = component.parameters[name]
        md, variable = variable_of(component, name)
        if variable is None or variable.type != "Real" or not variable.unit or variable.unit == unit:
            continue  # unknown variables and wrong types are the checks' business
        defined = {**fmu_units(md), **system_units, **set_units}
        try:
            factor, offset = conversion(defined.get(unit), defined.get(variable.unit), unit,
                                        variable.unit)
        except ValueError as error:
            problems.append(f"{origin}: parameter {component.name}.{name} = {value!r} {unit}: "
                            f"{error}")
            continue
        component.parameters[name] = factor * float(value) + offset
    for (component_name, name), unit in connector_units.items():
        md, variable = variable_of(by_name[component_name], name)
        if variable is not None and variable.unit and variable.unit != unit:
            problems.append(f"{origin}: connector {component_name}.{name} declares unit {unit!r}, "
                            f"its FMU {variable.unit!r}")
    return problems


def _component_of(name: str, components) -> tuple:
    """(component, variable) of a system-level parameter name ``component.variable``."""
    for component in sorted(components, key=lambda c: -len(c.name)):
        if name.startswith(component.name + "."):
            return component, name[len(component.name) + 1:]
    return None, name


def parse_ssd(xml: bytes, base_dir: Path, origin: str, *,
              allow_external_fmus: bool = False) -> SystemDescription:
    """Parse the bytes of an ``.ssd``; raise SystemDescriptionError listing what is wrong or
    not supported (see the module docstring), or naming a component source outside
    ``base_dir`` (unless ``allow_external_fmus``)."""
    root = _valid_ssd(xml, origin)
    if not allow_external_fmus:
        _check_fmu_sources(root, base_dir, origin)
    return _parse_root(root, base_dir, origin)


def _valid_ssd(xml: bytes, origin: str):
    return _valid_tree(xml, origin, "SystemStructureDescription.xsd", "SSP 1.0")


def _parse_root(root, base_dir: Path, origin: str) -> SystemDescription:
    system = root.find("ssd:System", NS)
    units = _units(root.find("ssd:Units", NS), origin)
    components, pending, connector_units, problems = [], {}, {}, []

    def bind(component, name, value, unit, set_units):
        component.parameters[name] = value
        if unit:  # a later binding of the same parameter replaces the value and its unit
            pending[(component.name, name)] = (unit, set_units)
        else:
            pending.pop((component.name, name), None)

    for element in system.findall("ssd:Elements/ssd:Component", NS):
        component = Component(element.get("name"), element.get("source"), {})
        components.append(component)
        for name, value, unit, set_units in _binding_entries(element, base_dir, origin):
            bind(component, name, value, unit, set_units)
        for connector in element.findall("ssd:Connectors/ssd:Connector", NS):
            real = connector.find("ssc:Real", NS)
            if real is not None and real.get("unit"):
                connector_units[(component.name, connector.get("name"))] = real.get("unit")
    # system-level bindings name component.parameter and take precedence (SSP 1.0)
    for name, value, unit, set_units in _binding_entries(system, base_dir, origin):
        component, parameter = _component_of(name, components)
        if component is None:
            problems.append(f"{origin}: system parameter binding {name!r} names no component "
                            f"(components: {', '.join(c.name for c in components)})")
            continue
        bind(component, parameter, value, unit, set_units)
    problems += _resolve_units(components, connector_units, pending, base_dir, units, origin)
    if problems:
        raise SystemDescriptionError(problems)
    connections = []
    for c in system.findall("ssd:Connections/ssd:Connection", NS):
        linear = c.find("ssc:LinearTransformation", NS)
        transformation = None if linear is None else LinearTransformation(
            float(linear.get("factor", 1.0)), float(linear.get("offset", 0.0)))
        connections.append(Connection(
            c.get("startElement"), c.get("startConnector"), c.get("endElement"),
            c.get("endConnector"), transformation,
            c.get("suppressUnitConversion", "false").strip() in ("true", "1")))
    experiment = root.find("ssd:DefaultExperiment", NS)
    start = float(experiment.get("startTime", 0.0)) if experiment is not None else 0.0
    stop = experiment.get("stopTime") if experiment is not None else None
    return SystemDescription(
        name=root.get("name"), components=components, connections=connections,
        description=system.get("description", ""), start_time=start,
        stop_time=float(stop) if stop is not None else None, base_dir=base_dir, units=units,
        step=_osp_step(experiment, origin))


#: the ``ssc:Annotation`` type of the settings of the master that ran a recorded system (its
#: algorithm, step, extrapolation, corrections, tolerance: a run's system.ssp), and its
#: namespace: one element ``tc:Master`` with one attribute per setting
MASTER_ANNOTATION = "org.timoshenko-cosim.master"
MASTER_NS = "https://github.com/timoshenko-cosim/master"


def _setting_text(value) -> str:
    """A master setting as an XML attribute: a float exactly (repr), a list as its entries
    joined by spaces, anything else as text."""
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, (list, tuple)):
        return " ".join(map(_setting_text, value))
    return str(value)


#: the ``ssc:Annotation`` type of libcosim's (the Open Simulation Platform's) annotations, and
#: the namespace of their elements
OSP_ANNOTATION = "com.opensimulationplatform"
OSP_NS = "http://opensimulationplatform.com/SSP/OSPAnnotations"


def _osp_step(experiment, origin: str) -> float | None:
    """The ``baseStepSize`` [s] of an ``osp:FixedStepAlgorithm`` in the OSP annotation of the
    ``ssd:DefaultExperiment`` (as libcosim reads it), or None; SystemDescriptionError for one
    that is not a finite time > 0 s."""
    if experiment is None:
        return None
    for annotation in experiment.findall("ssd:Annotations/ssc:Annotation", NS):
        if annotation.get("type") != OSP_ANNOTATION:
            continue
        for element in annotation.iter():
            if not (isinstance(element.tag, str)
                    and etree.QName(element).localname == "FixedStepAlgorithm"):
                continue
            literal = element.get("baseStepSize")
            try:
                step = float(literal)
            except (TypeError, ValueError):
                step = math.nan
            if not (math.isfinite(step) and step > 0):
                raise SystemDescriptionError([
                    f"{origin} line {element.sourceline}: <osp:FixedStepAlgorithm "
                    f"baseStepSize={literal!r}>: the step must be a finite time > 0 s"])
            return step
    return None


def read_system(path: Path | str, *, allow_external_fmus: bool = False,
                ssp_size_limit: int = DEFAULT_SIZE_LIMIT) -> SystemDescription:
    """Read an ``.ssd`` file or an ``.ssp`` archive; an archive's referenced entries are
    extracted into a temporary folder removed when the interpreter exits (or by
    :func:`remove_extractions`); :func:`opened_system` removes it when done.

    allow_external_fmus  accept component sources that are absolute or leave the archive /
                         the .ssd's folder (else SystemDescriptionError naming them)
    ssp_size_limit       at most this many bytes extracted from an .ssp (declared and actual)
    """
    system, folder = _read(Path(path), allow_external_fmus, ssp_size_limit)
    if folder is not None:
        _EXTRACTED.append(folder)
    return system


@contextlib.contextmanager
def opened_system(path: Path | str, *, allow_external_fmus: bool = False,
                  ssp_size_limit: int = DEFAULT_SIZE_LIMIT) -> Iterator[SystemDescription]:
    """:func:`read_system` whose extraction (of an ``.ssp``) is removed at the end of the block
    (also on an error or KeyboardInterrupt)."""
    system, folder = _read(Path(path), allow_external_fmus, ssp_size_limit)
    try:
        yield system
    finally:
        if folder is not None:
            shutil.rmtree(folder, ignore_errors=True)


def _read(path: Path, allow_external_fmus: bool,
          limit: int) -> tuple[SystemDescription, Path | None]:
    """The system in ``path`` and the folder its archive was extracted to (None: an .ssd)."""
    if not path.is_file():
        raise SystemDescriptionError([f"system file {path} does not exist"])
    if path.suffix.lower() == ".ssp" or zipfile.is_zipfile(path):
        return _read_archive(path, allow_external_fmus, limit)
    return parse_ssd(path.read_bytes(), path.resolve().parent, str(path),
                     allow_external_fmus=allow_external_fmus), None


def _read_archive(path: Path, allow_external_fmus: bool, limit: int):
    origin, folder = str(path), None
    try:
        with zipfile.ZipFile(path) as archive:
            members = archive_members(archive)
            ssd = members.get(PurePosixPath("SystemStructure.ssd"))
            if ssd is None:
                raise KeyError("no entry SystemStructure.ssd")
            budget = Budget(origin, limit)
            check_declared(origin, [ssd], limit)
            root = _valid_ssd(read_member(archive, ssd, budget), origin)
            wanted, outside = _archive_references(root, members, origin, allow_external_fmus)
            check_declared(origin, [ssd, *wanted.values()], limit)
            folder = extraction_folder()
            extract_members(archive, wanted, folder, budget)
        system = _parse_root(root, folder, origin)
    except BaseException as error:
        if folder is not None:
            shutil.rmtree(folder, ignore_errors=True)
        if isinstance(error, (zipfile.BadZipFile, KeyError, EOFError, zlib.error)):
            raise SystemDescriptionError(
                [f"{path} is not an SSP archive with a SystemStructure.ssd: {error}"]) from None
        if isinstance(error, ArchiveTooLarge):
            raise SystemDescriptionError([str(error)]) from None
        raise
    for component in system.components:  # allowed '..' sources: as if the archive were a folder
        if component.name in outside and not Path(component.source).is_absolute():
            component.source = os.path.normpath(path.resolve() / component.source)
    return system, folder


def _archive_references(root, members: dict, origin: str, allow_external_fmus: bool):
    """(the archive's entries the system references, the components whose sources are
    outside it, allowed); SystemDescriptionError for sources outside it, not allowed."""
    wanted, outside, problems = {}, set(), []
    for name, source in _component_sources(root).items():
        try:
            member = contained_member(source)
        except SourceRefused as refused:
            if not allow_external_fmus:
                problems.append(_external_fmu(name, source, str(refused), origin))
            outside.add(name)
            continue
        if member in members:
            wanted[member] = members[member]
    if problems:
        raise SystemDescriptionError(problems)
    for binding in root.iter(_q("ssd", "ParameterBinding")):
        source = binding.get("source")
        with contextlib.suppress(SourceRefused):  # refused by bound_source with its reason
            member = contained_member(source) if source else None
            if member in members:
                wanted[member] = members[member]
    return wanted, outside


_EXTRACTED: list[Path] = []


def remove_extractions() -> None:
    """Remove the folders :func:`read_system` extracted archives to (for a process that ends
    with os._exit, where atexit does not run)."""
    while _EXTRACTED:
        shutil.rmtree(_EXTRACTED.pop(), ignore_errors=True)


import atexit  # noqa: E402  (registered right after the list it cleans)

atexit.register(remove_extractions)


# ---------------------------------------------------------------------------- writing
_XS_DOUBLE = {"inf": "INF", "-inf": "-INF", "nan": "NaN"}


def typed_literal(component: str, name: str, value, variable) -> tuple[str, str]:
    """(ssv element, value attribute) of ``value`` for the FMU ``variable`` it is bound to:
    the type the variable declares, Real written round-trip exact; raises
    SystemDescriptionError when the value does not convert to that type."""
    declared = "Integer" if variable.type == "Enumeration" else variable.type

    def refuse(allowed=""):
        raise SystemDescriptionError(
            [f"parameter {component}.{name} = {value!r}: not a valid {variable.type} value"
             f"{allowed}"], what="cannot write the system description")

    if declared == "Real":
        if isinstance(value, bool) or not isinstance(value, (numbers.Real, str)):
            refuse()
        try:
            real = float(value)
        except ValueError:
            refuse()
        return "Real", repr(real) if math.isfinite(real) else _XS_DOUBLE[repr(real)]
    if declared == "Integer":
        if isinstance(value, numbers.Real) and not isinstance(value, numbers.Integral) \
                and float(value).is_integer():
            value = int(value)
        elif isinstance(value, str):
            try:
                value = int(value.strip())
            except ValueError:
                refuse(" (a whole number)")
        if isinstance(value, bool) or not isinstance(value, numbers.Integral):
            refuse(" (a whole number)")
        value = int(value)
        if not -2**31 <= value < 2**31:
            refuse(" (a 32-bit integer)")
        return "Integer", str(value)
    if declared == "Boolean":
        if isinstance(value, str) and value.strip().lower() in ("true", "false"):
            value = value.strip().lower() == "true"
        elif isinstance(value, numbers.Integral) and not isinstance(value, bool) and value in (0, 1):
            value = bool(value)
        if not isinstance(value, bool):
            refuse(" (true or false)")
        return "Boolean", "true" if value else "false"
    if declared == "String":
        return "String", str(value)
    refuse(f" (variables of type {variable.type} cannot be bound)")


def _write_unit(parent, unit: Unit) -> None:
    xunit = etree.SubElement(parent, _q("ssc", "Unit"), name=unit.name)
    attributes = {}
    for key, exponent in zip(BASE_UNITS, unit.exponents or ()):
        if exponent:
            attributes[key] = str(int(exponent))
    if unit.factor != 1.0:
        attributes["factor"] = repr(float(unit.factor))
    if unit.offset != 0.0:
        attributes["offset"] = repr(float(unit.offset))
    etree.SubElement(xunit, _q("ssc", "BaseUnit"), attributes)


def to_xml(system: SystemDescription, sources: dict[str, str] | None = None,
           master: dict | None = None) -> bytes:
    """The ``.ssd`` XML of ``system``; ``sources`` overrides component sources by name;
    ``master``: the settings of the master that ran it (name -> value, e.g. a run label's
    ``settings``), written as an annotation of the default experiment (:data:`MASTER_ANNOTATION`)
    that other readers skip.

    Connectors (kind, type, unit), the unit definitions and the type of every parameter value
    are read from the FMUs' model descriptions, so the file states the interface exactly as
    the FMUs declare it (a Real parameter given as 4 is written as the Real 4.0).
    """
    from .model_description import (component_description)  # the master's view (of an FMI 3.0 FMU too)

    sources = sources or {}
    root = etree.Element(_q("ssd", "SystemStructureDescription"), nsmap=NS,
                         version="1.0", name=system.name)
    xsystem = etree.SubElement(root, _q("ssd", "System"), name=system.name)
    if system.description:
        xsystem.set("description", system.description)
    elements = etree.SubElement(xsystem, _q("ssd", "Elements"))
    units: dict[str, Unit] = {}
    for component in system.components:
        md = component_description(system.fmu_path(component), component.parameters)
        for name, unit in fmu_units(md).items():
            units.setdefault(name, unit)
        variables = {v.name: v for v in md.modelVariables}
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
            if variable.type == "Enumeration":  # SSP 1.0 requires the enumeration's name
                typed.set("name", getattr(variable.declaredType, "name", None) or variable.name)
        if component.parameters:
            bindings = etree.SubElement(xcomponent, _q("ssd", "ParameterBindings"))
            binding = etree.SubElement(bindings, _q("ssd", "ParameterBinding"))
            values = etree.SubElement(binding, _q("ssd", "ParameterValues"))
            # one set name for every component: masters that apply parameter sets by name
            # (ecos: --parameterSet) then apply all the bindings at once
            parameter_set = etree.SubElement(values, _q("ssv", "ParameterSet"), version="1.0",
                                             name=PARAMETER_SET_NAME)
            parameters = etree.SubElement(parameter_set, _q("ssv", "Parameters"))
            for name, value in _element_bindings(md, component.parameters):
                if name not in variables:
                    raise SystemDescriptionError(
                        [f"parameter {component.name}.{name}: "
                         f"{md.coSimulation.modelIdentifier} has no variable {name!r}"],
                        what="cannot write the system description")
                xparameter = etree.SubElement(parameters, _q("ssv", "Parameter"), name=name)
                type_name, literal = typed_literal(component.name, name, value, variables[name])
                etree.SubElement(xparameter, _q("ssv", type_name), value=literal)
    if system.connections:
        xconnections = etree.SubElement(xsystem, _q("ssd", "Connections"))
        for c in _element_wise(system):
            xconnection = etree.SubElement(
                xconnections, _q("ssd", "Connection"), startElement=c.start_element,
                startConnector=c.start_connector, endElement=c.end_element,
                endConnector=c.end_connector)
            if c.suppress_unit_conversion:
                xconnection.set("suppressUnitConversion", "true")
            if c.transformation is not None:
                etree.SubElement(xconnection, _q("ssc", "LinearTransformation"),
                                 factor=repr(float(c.transformation.factor)),
                                 offset=repr(float(c.transformation.offset)))
    for name, unit in system.units.items():  # the system's own, for connectors the FMUs leave undefined
        units.setdefault(name, unit)
    if units:
        xunits = etree.SubElement(root, _q("ssd", "Units"))
        for name in sorted(units):
            _write_unit(xunits, units[name])
    experiment = etree.SubElement(root, _q("ssd", "DefaultExperiment"),
                                  startTime=repr(float(system.start_time)))
    if system.stop_time is not None:
        experiment.set("stopTime", repr(float(system.stop_time)))
    annotations = None
    if system.step is not None:  # as libcosim reads it (and this reader)
        annotations = etree.SubElement(experiment, _q("ssd", "Annotations"))
        annotation = etree.SubElement(annotations, _q("ssc", "Annotation"), type=OSP_ANNOTATION)
        algorithm = etree.SubElement(annotation, f"{{{OSP_NS}}}Algorithm", nsmap={"osp": OSP_NS})
        etree.SubElement(algorithm, f"{{{OSP_NS}}}FixedStepAlgorithm",
                         baseStepSize=repr(float(system.step)))
    if master:
        if annotations is None:
            annotations = etree.SubElement(experiment, _q("ssd", "Annotations"))
        annotation = etree.SubElement(annotations, _q("ssc", "Annotation"),
                                      type=MASTER_ANNOTATION)
        etree.SubElement(annotation, f"{{{MASTER_NS}}}Master", nsmap={"tc": MASTER_NS},
                         **{name: _setting_text(value) for name, value in master.items()})
    xml = etree.tostring(root, pretty_print=True, xml_declaration=True, encoding="UTF-8")
    schema = _schema()
    if not schema.validate(etree.fromstring(xml)):  # our own output must be valid SSP 1.0
        raise SystemDescriptionError([str(e) for e in schema.error_log], what="generated SSD")
    return xml


def _element_bindings(md, parameters: dict) -> list[tuple[str, object]]:
    """The bindings ``parameters`` as the .ssd states them: an FMI 3.0 array's list of values
    as one binding per element (``x[0]``, ... row-major: SSP 1.0 binds scalars)."""
    from .fmi3_description import layout

    arrays = getattr(layout(md), "arrays", {})
    items = []
    for name, value in parameters.items():
        if name in arrays and isinstance(value, (list, tuple)) and len(value) == len(arrays[name][1]):
            items += list(zip(arrays[name][1], value))
        else:
            items.append((name, value))
    return items


def _element_wise(system: SystemDescription) -> list:
    """The system's connections, a whole FMI 3.0 array's as one per element (connectors are
    the view's element variables)."""
    from .model_description import component_description
    from .fmi3_description import element_connections

    by_name = {c.name: c for c in system.components}

    def description_of(name):
        try:
            return component_description(system.fmu_path(by_name[name]), by_name[name].parameters)
        except Exception:  # the checks say what is wrong
            return None

    return element_connections(system.connections, description_of)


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
    write_atomic(path, to_xml(system, sources))
    return path


def _relpath(target: Path, start: Path) -> str:
    import os

    return os.path.relpath(target, start)


#: characters of an FMU's file name that are not kept in its entry of a written .ssp
_URI_UNSAFE = re.compile(r"[^A-Za-z0-9._-]")


def write_ssp(system: SystemDescription, path: Path | str, *,
              compress_fmus: bool = True, master: dict | None = None) -> Path:
    """Write ``system`` as a self-contained ``.ssp`` archive: ``SystemStructure.ssd`` plus the
    FMUs under ``resources/`` (two different files of one name get distinct entries);
    ``compress_fmus`` False stores them as they are (an FMU is a zip already: a run's
    ``system.ssp`` is written in milliseconds instead of ~80 ms); ``master`` as for
    :func:`to_xml`."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    sources, entries = {}, {}  # component -> entry; entry -> FMU file
    for component in system.components:
        fmu = system.fmu_path(component).resolve()
        # the entry's name is a component source, an xs:anyURI: only characters that need no
        # escaping (an FMU file called 'Act[1]%20.fmu' is stored as resources/Act_1__20.fmu)
        stem = _URI_UNSAFE.sub("_", fmu.stem) or "fmu"
        entry, number = f"resources/{stem}.fmu", 1
        while entries.get(entry, fmu) != fmu:
            number += 1
            entry = f"resources/{stem}_{number}.fmu"
        sources[component.name], entries[entry] = entry, fmu
    xml = to_xml(system, sources, master)
    with atomic_path(path) as partial, \
            zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as archive:
        archive.writestr("SystemStructure.ssd", xml)
        for entry, fmu in entries.items():
            archive.write(fmu, entry, None if compress_fmus else zipfile.ZIP_STORED)
    return path

"""A whole system as one FMI 2.0 co-simulation FMU: ``timoshenko-cosim container``.

The blocks' FMUs and their connections go into an FMU container built by
fmu-manipulation-toolbox (``FMUContainer``, its Python API of the ``fmucontainer`` command):
a well-kept builder whose runtime (a small C library in the container) steps the embedded
FMUs. This module only says what goes in, from the system and the blocks' model descriptions:

* a link per connection (the container copies values: a connection with a transformation or
  a unit conversion is refused);
* the system's bindings with ``--set`` over them as start values of the embedded FMUs, every
  value at repr precision;
* every parameter of every block exposed as a container parameter ``component.parameter``
  (its start the bound value; the container passes a value the host sets on to the block at
  once, so a fixed one set before initialization reaches the block as the standard has it),
  and every input that no connection feeds as a container input ``component.input`` (passed
  on before each of the block's doSteps);
* every output of every block as a container output ``component.output``: the measurements,
  the commands, the actuator outputs, the estimates, the profiles.

The container runs its FMUs in *sequential* mode, in the system's component order: for each
block, set its inputs from the latest values, doStep, read its outputs
(``orchestration.master.algorithms.Sequential``, which the project's master runs the same way). Its
parallel mode is a Jacobi exchange, unstable at the paper's 1 ms step.

The builder drops units and takes the DefaultExperiment of the first FMU; :func:`finish`
rewrites the container's modelDescription.xml with the blocks' units (and UnitDefinitions),
descriptions and declared ranges and a DefaultExperiment of the system's start and stop time
and the step.
"""

from __future__ import annotations

import contextlib
import logging
import os
import shutil
import tempfile
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

from lxml import etree

from ..files.lock import file_in_the_way
from ..files.sandbox import DEFAULT_SIZE_LIMIT
from ..results.label import value_literal  # the builder reads start values as --set has them
from ..system.defaults import BLOCK_SET, CORRECTIONS, EXTRAPOLATION, FMU_DIR, STEP, STOP_TIME
from ..system.description import SystemDescription, SystemDescriptionError

#: the container's schedule (``orchestration.master.algorithms``): what the project's master runs to
#: reproduce it
ALGORITHM = "sequential"


@dataclass
class ContainerContent:
    """What goes into the container, in the builder's terms (component names; the builder's
    FMU names are :attr:`fmu_names`).

    links    (component, output, component, input), one per connection
    inputs   (exposed name, component, variable): the parameters and the unfed inputs
    outputs  (component, variable, exposed name)
    starts   (component, variable, literal): the system's bindings and --set
    """

    links: list[tuple[str, str, str, str]] = field(default_factory=list)
    inputs: list[tuple[str, str, str]] = field(default_factory=list)
    outputs: list[tuple[str, str, str]] = field(default_factory=list)
    starts: list[tuple[str, str, str]] = field(default_factory=list)
    fmu_names: dict[str, str] = field(default_factory=dict)


@dataclass
class ContainerReport:
    """A container built by :func:`make_container`.

    path       the .fmu file
    system     the system it holds (bindings and --set applied)
    content    what went in (:class:`ContainerContent`)
    step       the communication step of its DefaultExperiment and its internal step [s]
    stop_time  the DefaultExperiment's stop time [s]
    notes      the builder's warnings, one line each
    """

    path: Path
    system: SystemDescription
    content: ContainerContent
    step: float
    stop_time: float
    notes: list[str]


def make_container(system="paper", out: Path | str | None = None, *, fmu_dir=FMU_DIR,
                   step: float = STEP, stop_time: float | None = None, set=None, replace=None,
                   map=None, blocks: str = BLOCK_SET, allow_external_fmus: bool = False,
                   ssp_size_limit: int = DEFAULT_SIZE_LIMIT,
                   extrapolation: int = EXTRAPOLATION,
                   corrections: int = CORRECTIONS) -> ContainerReport:
    """Build ``system`` (a built-in name, an .ssd/.ssp path or a SystemDescription) as one FMU
    at ``out`` (default ``build/container/<system>.fmu``), with ``set``, ``replace`` and
    ``map`` as for ``simulate_system``, and ``blocks="native"`` for the blocks' C twins (a
    container with no Python inside). SystemDescriptionError or ValueError for what cannot
    be built (every check of a run, and the container's own); the builder's warnings are in
    the report's ``notes``. ``extrapolation``: only 0, the container holds each value over its
    step (ValueError for another); ``corrections``: only 0, it steps each block once."""
    if extrapolation != EXTRAPOLATION:
        raise ValueError(f"extrapolation = {extrapolation!r}: the container (fmu-manipulation-"
                         f"toolbox's) holds each exchanged value over its step and cannot "
                         f"extrapolate; allowed: {EXTRAPOLATION} (timoshenko-cosim run "
                         f"--extrapolation 1 runs the loop extrapolated)")
    if corrections != CORRECTIONS:
        raise ValueError(f"corrections = {corrections!r}: the container (fmu-manipulation-"
                         f"toolbox's) steps each block once per step and cannot roll them "
                         f"back; allowed: {CORRECTIONS} (timoshenko-cosim run --corrections K "
                         f"runs the loop with corrector passes)")
    from ..system.block_sets import with_blocks
    from ..system.checks import checked_model_descriptions
    from ..system.loading import loaded_system
    from ..master.simulation import effective_system, step_counts
    from ..system.overrides import parse_map, parse_replacements, split_assignments
    from ..system.replacement import rename_parameters, replace_components
    from ..system.units import connection_maps

    overrides = rename_parameters(split_assignments(set), parse_map(map))
    with loaded_system(system, fmu_dir, stop_time or STOP_TIME,
                       allow_external_fmus=allow_external_fmus,
                       ssp_size_limit=ssp_size_limit) as loaded:
        chosen = with_blocks(loaded, blocks, fmu_dir, replaced=parse_replacements(replace))
        adapted = replace_components(chosen, replace, map, overrides)
        stop = stop_time if stop_time is not None else (adapted.stop_time or STOP_TIME)
        step_counts(adapted.start_time, stop, step, None, None)  # ValueError naming the rule
        effective, applied = effective_system(adapted, stop, overrides)
        descriptions = checked_model_descriptions(effective)
        content = content_of(effective, applied, descriptions,
                             connection_maps(effective, descriptions)[0])
        check_names(content)
        path = output_path(out, system, effective)
        with _builder_log() as notes:
            build(effective, content, path, step, stop)
    return ContainerReport(path, effective, content, step, stop, notes)


def output_path(out, system, effective: SystemDescription) -> Path:
    """The container's file: ``out``, or ``build/container/<system>.fmu``; ValueError when it
    is not a ``.fmu`` whose stem is a C identifier (the container's model identifier and
    library name), is a folder, or is one of the system's own FMUs."""
    name = system.name if isinstance(system, SystemDescription) else Path(str(system)).stem
    path = Path(out) if out is not None else Path("build/container") / f"{name}.fmu"
    option = "--out" if out is not None else f"the default --out {path}"
    if path.suffix != ".fmu":
        raise ValueError(f"{option}: {str(path)!r} must be a .fmu file")
    if not path.stem.isidentifier() or not path.stem.isascii():
        raise ValueError(f"{option}: the file's stem {path.stem!r} is the container's model "
                         f"identifier: letters, digits and _ only, not starting with a digit")
    if path.is_dir():
        raise ValueError(f"{option}: {path} is a folder")
    blocker = file_in_the_way(path.parent)
    if blocker is not None:
        raise ValueError(f"{option}: {blocker} is a file, not a folder")
    sources = {effective.fmu_path(c).resolve() for c in effective.components}
    if path.resolve() in sources:
        raise ValueError(f"{option}: {path} is one of the system's FMUs")
    return path


def exposed(component: str, variable: str) -> str:
    """The container's name of a block's variable."""
    return f"{component}.{variable}"


def content_of(system: SystemDescription, applied: dict[str, dict], descriptions: dict,
               maps: dict) -> ContainerContent:
    """The links, exposed inputs and outputs and start values of ``system`` (``applied``:
    component -> the parameter values the run sets; ``descriptions``: component -> fmpy model
    description, checked against the system; ``maps``: (component, input) -> (factor, offset)
    of the connections that change their value, ``units.connection_maps``)."""
    content = ContainerContent()
    fed = {(c.end_element, c.end_connector) for c in system.connections}
    problems = []
    for c in system.connections:
        if (c.end_element, c.end_connector) in maps:
            factor, offset = maps[(c.end_element, c.end_connector)]
            problems.append(f"connection {c}: changes the value (end = {factor!r} * start + "
                            f"{offset!r}: a transformation or unit conversion); the container "
                            f"copies values unchanged: connect variables of the same unit")
        content.links.append((c.start_element, c.start_connector, c.end_element, c.end_connector))
    for component in system.components:
        name, md = component.name, descriptions[component.name]
        if not str(md.fmiVersion).startswith("2."):
            problems.append(f"component {name!r} ({Path(component.source).name}) is an FMI "
                            f"{md.fmiVersion} FMU; this command builds an FMI 2.0 container of "
                            "FMI 2.0 co-simulation FMUs only: run the system with "
                            "`timoshenko-cosim run`, which runs FMI 3.0 FMUs")
            continue
        content.fmu_names[name] = f"{name}_{Path(component.source).stem}.fmu"
        for v in md.modelVariables:
            if v.causality == "output":
                content.outputs.append((name, v.name, exposed(name, v.name)))
            elif v.causality == "parameter" or (v.causality == "input" and (name, v.name) not in fed):
                content.inputs.append((exposed(name, v.name), name, v.name))
        content.starts += [(name, var, value_literal(value)) for var, value in applied[name].items()]
    if problems:
        raise SystemDescriptionError(problems, what=f"system {system.name!r} cannot be a container")
    return content


def check_names(content: ContainerContent) -> None:
    """The exposed names must not be the builder's own names of the embedded variables
    (``<lowercased FMU stem>.<variable>``): SystemDescriptionError naming them."""
    exposed_names = {e for e, _, _ in content.inputs} | {e for _, _, e in content.outputs}
    internal = {exposed(Path(content.fmu_names[comp]).stem.lower(), var)
                for comp, var, _ in content.outputs} | {
        exposed(Path(content.fmu_names[comp]).stem.lower(), var) for _, comp, var in content.inputs}
    clashes = sorted(exposed_names & internal)
    if clashes:
        raise SystemDescriptionError(
            [f"exposed name {n!r} is also the container builder's internal name of a variable; "
             f"rename the component" for n in clashes], what="the container's names clash")


def build(system: SystemDescription, content: ContainerContent, out: Path, step: float,
          stop_time: float) -> Path:
    """Build the container FMU ``out`` (its model identifier the file's stem) from ``system``
    and its ``content``, with the communication step ``step`` and ``stop_time`` [s] as its
    DefaultExperiment; SystemDescriptionError with the builder's reason if it refuses."""
    from fmu_manipulation_toolbox.container.builder import FMUContainer
    from fmu_manipulation_toolbox.container.errors import FMUContainerError

    out = Path(out)
    with tempfile.TemporaryDirectory(prefix="timoshenko-container-") as folder:
        work = Path(folder)
        try:
            built = _built(FMUContainer(out.stem, work, fmi_version=2), work, system, content,
                           out.name, step, stop_time)
        except FMUContainerError as error:
            raise SystemDescriptionError([str(error)], what="the container builder refused "
                                         f"system {system.name!r}") from None
        out.parent.mkdir(parents=True, exist_ok=True)
        partial = out.with_name(out.name + ".partial")
        shutil.copyfile(built, partial)
    os.replace(partial, out)
    return out


def _built(container, work: Path, system: SystemDescription, content: ContainerContent,
           file_name: str, step: float, stop_time: float) -> Path:
    """The container ``work/file_name`` made by the builder ``container`` (an FMUContainer on
    ``work``) and finished (:func:`finish`)."""
    fmu = content.fmu_names
    for component in system.components:
        shutil.copyfile(system.fmu_path(component), work / fmu[component.name])
    container.start_time, container.stop_time = system.start_time, stop_time
    for component in system.components:  # the doStep order: the system's component order
        container.get_fmu(fmu[component.name])
    for start_comp, output, end_comp, input_ in content.links:
        container.add_link(fmu[start_comp], output, fmu[end_comp], input_)
    for exposed_name, comp, variable in content.inputs:
        container.add_input(exposed_name, fmu[comp], variable)
    for comp, variable, exposed_name in content.outputs:
        container.add_output(fmu[comp], variable, exposed_name)
    for comp, variable, value in content.starts:
        container.add_start_value(fmu[comp], variable, value)
    built = work / file_name
    container.make_fmu(built, step_size=step, sequential=True)
    finish(built, system, content, step, stop_time)
    return built


@contextlib.contextmanager
def _builder_log():
    """The builder's warnings and errors while the block runs, collected as lines into the
    list it yields; its INFO lines (one per port it wires) are not shown."""
    notes: list[str] = []

    class Collect(logging.Handler):
        def emit(self, record):
            notes.append(record.getMessage())

    logger = logging.getLogger("fmu_manipulation_toolbox")
    handler, level = Collect(logging.WARNING), logger.level
    logger.addHandler(handler)
    logger.setLevel(logging.WARNING)
    try:
        yield notes
    finally:
        logger.removeHandler(handler)
        logger.setLevel(level)


#: attributes of a block's variable type element that the container's keeps (the builder
#: writes none of them)
_TYPE_ATTRIBUTES = ("unit", "displayUnit", "min", "max", "nominal")


def finish(fmu: Path, system: SystemDescription, content: ContainerContent, step: float,
           stop_time: float) -> None:
    """Rewrite the container's modelDescription.xml in ``fmu``: each variable that stands for a
    block's variable (exposed, or the builder's own ``<fmu>.<variable>`` locals) gets that
    variable's unit, declared range, nominal and description, the blocks' UnitDefinitions are
    merged in, and the DefaultExperiment is the system's start and stop time and ``step``."""
    sources = {comp: _model_description_xml(system.fmu_path(system.component(comp)))
               for comp in content.fmu_names}
    stands_for = {e: (comp, var) for e, comp, var in content.inputs}
    stands_for.update({e: (comp, var) for comp, var, e in content.outputs})
    for comp, fmu_name in content.fmu_names.items():
        prefix = Path(fmu_name).stem.lower()
        stands_for.update({exposed(prefix, v.get("name")): (comp, v.get("name"))
                           for v in sources[comp].iter("ScalarVariable")})
    root = _model_description_xml(fmu)
    by_name = {comp: {v.get("name"): v for v in md.iter("ScalarVariable")}
               for comp, md in sources.items()}
    for variable in root.find("ModelVariables"):
        origin = stands_for.get(variable.get("name"))
        if origin is not None:
            _copy_declaration(by_name[origin[0]][origin[1]], variable)
    _merge_unit_definitions(root, sources.values())
    experiment = root.find("DefaultExperiment")
    experiment.attrib.clear()
    experiment.attrib.update({"startTime": repr(float(system.start_time)),
                              "stopTime": repr(float(stop_time)), "stepSize": repr(float(step))})
    root.set("description", f"{system.name}: {system.description or 'a system'} as one FMU "
                            f"(blocks: {', '.join(content.fmu_names)}; stepped one after the "
                            f"other, each on the outputs just produced)")
    _write_member(fmu, "modelDescription.xml",
                  etree.tostring(root, xml_declaration=True, encoding="UTF-8", pretty_print=True))


def _copy_declaration(source, target) -> None:
    """The type attributes and the description of ``source`` onto ``target`` (both
    ScalarVariable elements of the same type)."""
    if source.get("description") is not None:
        target.set("description", source.get("description"))
    source_type, target_type = source[0], target[0]
    if source_type.tag != target_type.tag:
        return
    for attribute in _TYPE_ATTRIBUTES:
        if source_type.get(attribute) is not None:
            target_type.set(attribute, source_type.get(attribute))


def _merge_unit_definitions(root, sources) -> None:
    """One UnitDefinitions element with every unit the blocks define (first definition of a
    name), where FMI 2.0 puts it: before the LogCategories."""
    units = {}
    for md in sources:
        for unit in md.findall("UnitDefinitions/Unit"):
            units.setdefault(unit.get("name"), unit)
    if not units:
        return
    definitions = etree.Element("UnitDefinitions")
    definitions.extend(etree.fromstring(etree.tostring(u)) for u in units.values())
    anchor = root.find("TypeDefinitions")
    if anchor is None:
        anchor = root.find("LogCategories")
    if anchor is None:
        anchor = root.find("DefaultExperiment")
    anchor.addprevious(definitions)


def _model_description_xml(fmu: Path):
    return etree.fromstring(_read_member(fmu, "modelDescription.xml"), _PARSER)


_PARSER = etree.XMLParser(remove_blank_text=True)


def _read_member(archive: Path, name: str) -> bytes:
    with zipfile.ZipFile(archive) as zipped:
        return zipped.read(name)


def _write_member(archive: Path, name: str, data: bytes) -> None:
    """``archive`` with its member ``name`` replaced by ``data`` (written beside, then renamed)."""
    partial = archive.with_name(archive.name + ".partial")
    with zipfile.ZipFile(archive) as source, zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as out:
        for item in source.infolist():
            out.writestr(item, data if item.filename == name else source.read(item.filename))
    os.replace(partial, archive)

"""SSP content is applied or refused, never ignored.

* parameter values are written with the type their FMU variable declares (a Real given as 4 is
  the Real 4.0), so third-party masters apply them;
* external ``.ssv`` parameter sets, ``ssc:LinearTransformation`` on connections and unit
  conversion between connectors are applied, in both step executors bit for bit;
* content the reader does not implement is refused with the element and the file.

Independent expectations: the arm is linear with zero initial state, so doubling its inputs
(a LinearTransformation of factor 2) doubles every state output exactly (a power of two scales
IEEE arithmetic without rounding); a unit conversion mm -> m equals a factor 0.001; the
scripted stand-in blocks of test_stepping compute the mapped values by hand; libcosim (which
implements .ssv sources and LinearTransformation) runs the same file.
"""

from __future__ import annotations

import shutil
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description
from lxml import etree

from orchestration.api import simulate_system, split_assignments
from orchestration.export import masters as interop
from orchestration.master.simulation import simulate
from orchestration.master.stepping import Plan, PythonExecutor
from orchestration.system.builtin import CHANNELS, DISTURBANCE_INPUTS, builtin_system
from orchestration.system.description import (Connection, LinearTransformation,
                                              SystemDescriptionError)
from orchestration.system.ssp import NS, parse_ssd, read_system, to_xml, write_ssd, write_ssp

SSD, SSC, SSV = (f"{{{NS[p]}}}" for p in ("ssd", "ssc", "ssv"))
OVERRIDES = ["plant.M=4", "controller.M=3"]          # integer-looking values of Real parameters


# ------------------------------------------------------------------ helpers
def _tree(system, sources=None):
    return etree.fromstring(to_xml(system, sources))


def _write(root, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(etree.tostring(root, xml_declaration=True, encoding="UTF-8"))
    return path


def _externalize(root, component: str, folder: Path, relative: str) -> None:
    """Move ``component``'s inline ParameterSet into the file ``folder/relative`` and bind it
    by ``source`` instead."""
    element = root.find(f"{SSD}System/{SSD}Elements/{SSD}Component[@name='{component}']")
    binding = element.find(f"{SSD}ParameterBindings/{SSD}ParameterBinding")
    values = binding.find(f"{SSD}ParameterValues")
    parameter_set = values.find(f"{SSV}ParameterSet")
    binding.remove(values)
    binding.set("source", relative)
    _write(etree.ElementTree(parameter_set).getroot(), folder / relative)


def _package(root, fmus: dict[str, Path], extra: dict[str, Path], path: Path) -> Path:
    """An .ssp with ``root`` as SystemStructure.ssd, the FMUs and the extra files."""
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as archive:
        archive.writestr("SystemStructure.ssd",
                         etree.tostring(root, xml_declaration=True, encoding="UTF-8"))
        for name, fmu in fmus.items():
            archive.write(fmu, name)
        for name, file in extra.items():
            archive.write(file, name)
    return path


def _open_loop(fmu_dir, factor: float | None, stop_time=0.3):
    """The actuator driven by constant commands into the arm at rest (no disturbances, zero
    initial state); ``factor``: a LinearTransformation on every actuator -> plant connection."""
    system = builtin_system("paper", fmu_dir, stop_time)
    system.components = [c for c in system.components if c.name != "controller"]
    system.component("plant").parameters.update(
        theta_initial=0.0, gamma_tip_initial=0.0, alpha_tip_initial=0.0, paper_disturbances=False)
    system.component("actuator").parameters.update(
        tip_force_command=2.0, tip_moment_command=-1.5, hub_torque_command=3.0)
    transformation = None if factor is None else LinearTransformation(factor, 0.0)
    system.connections = [Connection("actuator", c, "plant", c, transformation) for c in CHANNELS]
    return system


STATE_OUTPUTS = ["plant.theta", "plant.theta_dot", "plant.gamma_tip", "plant.gamma_tip_dot",
                 "plant.alpha_tip", "plant.alpha_slope_tip", "plant.x_tip_dot"]


# ------------------------------------------------------------------ part 3: typed values
def test_written_parameter_types_are_the_model_descriptions(fmu_dir, tmp_path):
    """Every ssv value element is the type its FMU variable declares, and Real values read back
    exactly (integer-looking values of Real parameters, a float for an Integer)."""
    system = builtin_system("paper", fmu_dir)
    for component, values in split_assignments(OVERRIDES + ["controller.derivative_mode=2"]).items():
        system.component(component).parameters.update(values)
    system.component("actuator").parameters["tip_force_slope"] = 2       # Real given as int
    system.component("controller").parameters["derivative_mode"] = 1.0  # Integer given as float
    root = etree.parse(str(write_ssd(system, tmp_path / "typed.ssd"))).getroot()
    checked = 0
    for element in root.iter(f"{SSD}Component"):
        md = read_model_description(str(system.fmu_path(system.component(element.get("name")))))
        declared = {v.name: v.type for v in md.modelVariables}
        given = system.component(element.get("name")).parameters
        for parameter in element.iter(f"{SSV}Parameter"):
            (typed,) = list(parameter)
            kind = etree.QName(typed).localname
            name = parameter.get("name")
            assert kind == {"Enumeration": "Integer"}.get(declared[name], declared[name]), name
            if kind == "Real":
                assert float(typed.get("value")) == float(given[name]), name
            checked += 1
    assert checked == sum(len(c.parameters) for c in system.components)
    assert root.find(f".//{SSD}Component[@name='plant']//{SSV}Parameter[@name='M']/{SSV}Real") \
        .get("value") == "4.0"


@pytest.mark.parametrize("component, name, value, allowed", [
    ("plant", "M", "heavy", "Real"),
    ("controller", "derivative_mode", 1.5, "Integer"),
    ("actuator", "tip_moment_healthy", 2, "Boolean"),
    ("plant", "paper_disturbances", "maybe", "Boolean"),
])
def test_a_value_that_does_not_convert_is_refused(fmu_dir, tmp_path, component, name, value,
                                                  allowed):
    system = builtin_system("paper", fmu_dir)
    system.component(component).parameters[name] = value
    with pytest.raises(SystemDescriptionError) as info:
        write_ssd(system, tmp_path / "bad.ssd")
    assert f"{component}.{name} = {value!r}: not a valid {allowed} value" in str(info.value)


def test_a_runs_system_ssd_states_the_declared_types(fmu_dir, tmp_path):
    """`run paper --set plant.M=4` writes M as the Real it is (the file that ran)."""
    report = simulate_system("paper", fmu_dir=fmu_dir, stop_time=0.01, output_interval=0.01,
                             set=OVERRIDES, out_dir=tmp_path, figures=False)
    with zipfile.ZipFile(tmp_path / "system.ssp") as archive:
        root = etree.fromstring(archive.read("SystemStructure.ssd"))
    for component, expected in (("plant", "4.0"), ("controller", "3.0")):
        value = root.find(f".//{SSD}Component[@name='{component}']//{SSV}Parameter[@name='M']")
        assert [etree.QName(e).localname for e in value] == ["Real"]
        assert value[0].get("value") == expected
    assert report.result.parameters["plant"]["M"] == 4


# ------------------------------------------------------------------ part 4: transformations
def test_linear_transformation_scales_the_linear_arm_exactly(fmu_dir):
    """Factor 2 on every input of the arm at rest doubles every state output, bit for bit, in
    both executors."""
    plain = simulate(_open_loop(fmu_dir, None), step=1e-3, stepping="compiled").signals
    for stepping in ("compiled", "python"):
        doubled = simulate(_open_loop(fmu_dir, 2.0), step=1e-3, stepping=stepping).signals
        for name in STATE_OUTPUTS:
            np.testing.assert_array_equal(doubled[name], 2.0 * plain[name], err_msg=name)
    assert np.max(np.abs(plain["plant.theta"])) > 1e-3  # the inputs move the arm


def _closed_loop_variant(fmu_dir, stop_time):
    """The paper's loop with a transformed command and a transformed measurement, and bindings
    that differ from the FMUs' defaults (so an ignored .ssv shows)."""
    system = builtin_system("paper", fmu_dir, stop_time)
    system.component("plant").parameters.update(theta_initial=1.3, paper_disturbances=False)
    system.component("actuator").parameters.update(
        hub_torque_effectiveness=0.6, hub_torque_failure_time=0.01025)
    transformed = {("controller", "tip_force_command"): LinearTransformation(0.9, 0.05),
                   ("plant", "theta_dot"): LinearTransformation(1.1, -0.01)}
    system.connections = [
        Connection(c.start_element, c.start_connector, c.end_element, c.end_connector,
                   transformed.get((c.start_element, c.start_connector)))
        for c in system.connections]
    return system


def test_external_ssv_and_transformation_run_as_the_inline_system(fmu_dir, tmp_path):
    """An .ssd whose plant and actuator values come from .ssv files runs exactly as the
    in-memory system (the same files inside an .ssp read the same); the transformations change
    the run."""
    system = _closed_loop_variant(fmu_dir, 0.2)
    sources = {c.name: str(system.fmu_path(c)) for c in system.components}
    root = _tree(system, sources)
    assert len(root.findall(f".//{SSD}Connection/{SSC}LinearTransformation")) == 2
    _externalize(root, "plant", tmp_path, "params/plant.ssv")
    _externalize(root, "actuator", tmp_path, "actuator.ssv")
    read = read_system(_write(root, tmp_path / "external.ssd"), allow_external_fmus=True)
    assert read.component("plant").parameters == system.component("plant").parameters
    assert read.component("actuator").parameters == system.component("actuator").parameters
    assert read.connections == system.connections
    fmus = {f"resources/{system.fmu_path(c).name}": system.fmu_path(c) for c in system.components}
    for c in root.iter(f"{SSD}Component"):
        c.set("source", f"resources/{Path(c.get('source')).name}")
    packed = read_system(_package(root, fmus, {"params/plant.ssv": tmp_path / "params/plant.ssv",
                                               "actuator.ssv": tmp_path / "actuator.ssv"},
                                  tmp_path / "external.ssp"))
    assert [c.parameters for c in packed.components] == [c.parameters for c in system.components]
    expected = simulate(system, step=5e-4).signals
    for stepping in ("compiled", "python"):
        ran = simulate(read, step=5e-4, stepping=stepping).signals
        for name in expected.dtype.names:
            np.testing.assert_array_equal(ran[name], expected[name], err_msg=name)
    untransformed = builtin_system("paper", fmu_dir, 0.2)
    untransformed.components = system.components
    other = simulate(untransformed, step=5e-4).signals
    assert np.max(np.abs(other["plant.theta"] - expected["plant.theta"])) > 1e-6


def test_the_maps_are_applied_in_both_executors_and_the_initial_exchange():
    """Scripted blocks: b gets 3*a.y0 + 0.5, a gets b.y0 unchanged and 0.25*b.y1 - 1; both
    executors make these set calls, at t_0 too."""
    from scripted_blocks import HAVE_KERNEL, ScriptedBlock
    from orchestration.master.stepping import CompiledExecutor, RealBatch

    def plan(log):
        a = ScriptedBlock("a", 1, log, n_out=1, n_in=2, gain=1.0)
        b = ScriptedBlock("b", 2, log, n_out=2, n_in=1, gain=10.0)
        set_b = RealBatch(b, "set", ["u0"], [0], [(3.0, 0.5)])
        set_a = RealBatch(a, "set", ["u0", "u1"], [1, 2], [None, (0.25, -1.0)])
        schedule = [RealBatch(a, "get", ["y0"], [0]), set_b, RealBatch(b, "get", ["y0", "y1"], [1, 2]),
                    set_a]
        return Plan(schedule, schedule[:2], [a, b], 3, 0.0, 0.1)

    expected, a_steps, b_steps, a_inputs = [], 0, 0, [0.0, 0.0]
    y_a = 0.0 + 0
    expected += [("a", "get", (0,)), ("b", "set", (3.0 * y_a + 0.5,))]
    b_input = 3.0 * y_a + 0.5
    for k in range(5):
        expected += [("a", "doStep", k * 0.1, (k + 1) * 0.1 - k * 0.1),
                     ("b", "doStep", k * 0.1, (k + 1) * 0.1 - k * 0.1)]
        a_steps, b_steps = a_steps + 1, b_steps + 1
        y_a = 1.0 * a_steps + sum(a_inputs) + 0
        b_input = 3.0 * y_a + 0.5
        y_b = [10.0 * b_steps + b_input + vr for vr in (0, 1)]
        a_inputs = [y_b[0], 0.25 * y_b[1] - 1.0]
        expected += [("a", "get", (0,)), ("b", "set", (b_input,)), ("b", "get", (0, 1)),
                     ("a", "set", tuple(a_inputs))]
    executors = [PythonExecutor] + ([CompiledExecutor] if HAVE_KERNEL else [])
    for executor_class in executors:
        log = []
        loop = executor_class(plan(log))
        loop.exchange(0)
        loop.advance(0, 5)
        assert log == expected, executor_class.__name__


def test_unit_conversion_equals_the_factor(fmu_dir, tmp_path):
    """An arm whose theta_dot is declared in mrad/s (UnitDefinition factor 0.001) into the
    controller's input in rad/s runs as the original arm with a LinearTransformation of 0.001;
    with suppressUnitConversion it runs as the original system."""
    arm_mm = _with_unit(fmu_dir / "TimoshenkoArm.fmu", tmp_path / "TimoshenkoArm_mm.fmu",
                        "theta_dot", "mrad/s", 0.001)
    converted = builtin_system("paper", fmu_dir, 0.1)
    converted.component("plant").source = str(arm_mm)
    scaled = builtin_system("paper", fmu_dir, 0.1)
    scaled.connections = [Connection(c.start_element, c.start_connector, c.end_element,
                                     c.end_connector, LinearTransformation(0.001)
                                     if c.start_connector == "theta_dot" else None)
                          for c in scaled.connections]
    a, b = (simulate(s, step=1e-3).signals for s in (converted, scaled))
    for name in ("plant.theta", "controller.qhat[1]", "actuator.tip_force"):
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)
    suppressed = builtin_system("paper", fmu_dir, 0.1)
    suppressed.component("plant").source = str(arm_mm)
    suppressed.connections = [Connection(c.start_element, c.start_connector, c.end_element,
                                         c.end_connector, suppress_unit_conversion=True)
                              for c in suppressed.connections]
    plain = simulate(builtin_system("paper", fmu_dir, 0.1), step=1e-3).signals
    s = simulate(suppressed, step=1e-3).signals
    np.testing.assert_array_equal(s["plant.theta"], plain["plant.theta"])
    assert np.max(np.abs(a["plant.theta"] - plain["plant.theta"])) > 1e-6
    # written out and read back: the unit definition (factor) and the flags survive
    read = read_system(write_ssd(suppressed, tmp_path / "suppressed.ssd"), allow_external_fmus=True)
    assert all(c.suppress_unit_conversion for c in read.connections)
    xml = etree.fromstring(to_xml(converted))
    assert xml.find(f"{SSD}Units/{SSC}Unit[@name='mrad/s']/{SSC}BaseUnit").get("factor") == "0.001"


def _with_unit(fmu: Path, out: Path, variable: str, unit: str, factor: float) -> Path:
    """A copy of ``fmu`` whose ``variable`` is declared in ``unit``, defined as ``factor`` rad/s."""
    with zipfile.ZipFile(fmu) as source, zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as target:
        for item in source.infolist():
            data = source.read(item.filename)
            if item.filename == "modelDescription.xml":
                root = etree.fromstring(data)
                definitions = root.find("UnitDefinitions")
                etree.SubElement(etree.SubElement(definitions, "Unit", name=unit), "BaseUnit",
                                 rad="1", s="-1", factor=repr(factor))
                root.find(f"ModelVariables/ScalarVariable[@name='{variable}']/Real").set("unit", unit)
                data = etree.tostring(root, xml_declaration=True, encoding="UTF-8")
            target.writestr(item, data)
    return out


def test_units_of_different_dimensions_are_refused(fmu_dir):
    system = builtin_system("paper", fmu_dir, 0.1)
    system.connections.append(Connection("plant", "theta", "plant", "tip_force_disturbance"))
    del system.component("plant").parameters["tip_force_disturbance"]
    with pytest.raises(SystemDescriptionError,
                       match=r"plant.theta -> plant.tip_force_disturbance: unit 'rad' \(rad\) "
                             r"cannot be converted to 'N' \(kg.m.s\^-2\): different dimensions"):
        simulate(system, step=1e-3)


def test_parameter_values_in_another_unit_are_converted(fmu_dir, tmp_path):
    """A system-level .ssv with a prefix gives the plant's mass in g (its own Units)."""
    system = builtin_system("free", fmu_dir)
    root = _tree(system, {"plant": str(fmu_dir / "TimoshenkoArm.fmu")})
    ssv = etree.fromstring(f"""<ssv:ParameterSet xmlns:ssv="{NS['ssv']}" xmlns:ssc="{NS['ssc']}"
        version="1.0" name="mass"><ssv:Parameters>
          <ssv:Parameter name="M"><ssv:Real value="3500" unit="g"/></ssv:Parameter>
        </ssv:Parameters><ssv:Units><ssc:Unit name="g"><ssc:BaseUnit kg="1" factor="0.001"/>
        </ssc:Unit></ssv:Units></ssv:ParameterSet>""".encode())
    _write(ssv, tmp_path / "mass.ssv")
    xsystem = root.find(f"{SSD}System")
    bindings = etree.Element(f"{SSD}ParameterBindings")
    etree.SubElement(bindings, f"{SSD}ParameterBinding", source="mass.ssv", prefix="plant.")
    xsystem.insert(list(xsystem).index(xsystem.find(f"{SSD}Elements")), bindings)
    read = read_system(_write(root, tmp_path / "mass.ssd"), allow_external_fmus=True)
    assert read.component("plant").parameters["M"] == pytest.approx(3.5, rel=1e-15)
    # kg into a length: refused
    ssv.find(f".//{SSC}BaseUnit").attrib.pop("kg")
    ssv.find(f".//{SSC}BaseUnit").set("m", "1")
    _write(ssv, tmp_path / "mass.ssv")
    with pytest.raises(SystemDescriptionError, match=r"parameter plant.M = 3500.0 g: unit 'g' "
                                                     r"\(m\) cannot be converted to 'kg'"):
        read_system(tmp_path / "mass.ssd", allow_external_fmus=True)


# ------------------------------------------------------------------ part 4: refusals
def _paper_root(fmu_dir):
    system = builtin_system("paper", fmu_dir, 0.1)
    return _tree(system, {c.name: str(system.fmu_path(c)) for c in system.components})


def _first(root, path):
    return root.find(path.format(SSD=SSD, SSC=SSC, SSV=SSV))


def _add_signal_dictionary(root):
    xsystem = root.find(f"{SSD}System")
    dictionaries = etree.Element(f"{SSD}SignalDictionaries")
    etree.SubElement(dictionaries, f"{SSD}SignalDictionary", name="signals", source="signals.ssb")
    xsystem.insert(list(xsystem).index(xsystem.find(f"{SSD}Connections")) + 1, dictionaries)


def _add_nested_system(root):
    etree.SubElement(root.find(f"{SSD}System/{SSD}Elements"), f"{SSD}System", name="inner")


def _add_parameter_mapping(root):
    binding = _first(root, "{SSD}System/{SSD}Elements/{SSD}Component/{SSD}ParameterBindings/"
                           "{SSD}ParameterBinding")
    etree.SubElement(binding, f"{SSD}ParameterMapping", source="mapping.ssm")


def _add_boolean_mapping(root):
    connection = _first(root, "{SSD}System/{SSD}Connections/{SSD}Connection")
    mapping = etree.Element(f"{SSC}BooleanMappingTransformation")
    etree.SubElement(mapping, f"{SSC}MapEntry", source="true", target="false")
    connection.insert(0, mapping)


def _drop_start_element(root):
    del _first(root, "{SSD}System/{SSD}Connections/{SSD}Connection").attrib["startElement"]


def _component_type(root):
    _first(root, "{SSD}System/{SSD}Elements/{SSD}Component").set(
        "type", "application/x-ssp-definition")


def _enumeration_value(root):
    parameter = _first(root, ".//{SSV}Parameter")
    for child in list(parameter):
        parameter.remove(child)
    etree.SubElement(parameter, f"{SSV}Enumeration", value="fast")


def _connector_unit(root):
    _first(root, ".//{SSD}Component[@name='plant']/{SSD}Connectors/{SSD}Connector[@name='gamma_tip']/"
                 "{SSC}Real").set("unit", "rad")


@pytest.mark.parametrize("edit, element", [
    (_add_signal_dictionary, "<ssd:SignalDictionaries> is not supported"),
    (_add_nested_system, '<ssd:System name="inner"> is not supported: nested systems'),
    (_add_parameter_mapping, "<ssd:ParameterMapping> is not supported"),
    (_add_boolean_mapping, "<ssc:BooleanMappingTransformation> is not supported"),
    (_drop_start_element, "<ssd:Connection> is not supported: a connection to the system's own"),
    (_component_type, '<ssd:Component name="plant"> is not supported: type'),
    (_enumeration_value, "<ssv:Enumeration> is not supported"),
    (_connector_unit, "connector plant.gamma_tip declares unit 'rad', its FMU 'm'"),
])
def test_unsupported_content_is_refused_with_the_element_and_the_file(fmu_dir, tmp_path, edit,
                                                                      element):
    root = _paper_root(fmu_dir)
    edit(root)
    path = _write(root, tmp_path / "unsupported.ssd")
    with pytest.raises(SystemDescriptionError) as info:
        read_system(path, allow_external_fmus=True)
    assert element in str(info.value)
    assert str(path) in str(info.value)


@pytest.mark.parametrize("source", ["../outside.ssv", "sub/../../outside.ssv",
                                    "/etc/outside.ssv", "http://example.org/p.ssv",
                                    "file:///tmp/p.ssv"])
def test_binding_sources_outside_the_ssd_folder_are_refused(fmu_dir, tmp_path, source):
    root = _paper_root(fmu_dir)
    _externalize(root, "plant", tmp_path / "system", "plant.ssv")
    shutil.copy(tmp_path / "system" / "plant.ssv", tmp_path / "outside.ssv")
    _first(root, ".//{SSD}Component[@name='plant']//{SSD}ParameterBinding").set("source", source)
    path = _write(root, tmp_path / "system" / "escape.ssd")
    with pytest.raises(SystemDescriptionError,
                       match=rf"ParameterBinding source '{source}' is refused"):
        read_system(path, allow_external_fmus=True)


def test_the_cli_refuses_unsupported_content_with_exit_2(fmu_dir, tmp_path):
    import subprocess
    import sys

    root = _paper_root(fmu_dir)
    _add_parameter_mapping(root)
    path = _write(root, tmp_path / "mapped.ssd")
    done = subprocess.run([sys.executable, "-m", "orchestration.cli", "run", str(path),
                           "--stop-time", "0.01", "--out", str(tmp_path / "out"), "--quiet"],
                          capture_output=True, text=True, cwd=Path(__file__).resolve().parents[2])
    assert done.returncode == 2, done.stderr
    assert "<ssd:ParameterMapping> is not supported" in done.stderr
    assert "Traceback" not in done.stderr


def test_an_invalid_ssv_is_reported_against_its_schema(fmu_dir, tmp_path):
    root = _paper_root(fmu_dir)
    _externalize(root, "plant", tmp_path, "plant.ssv")
    (tmp_path / "plant.ssv").write_text((tmp_path / "plant.ssv").read_text()
                                        .replace('value="10.0"', 'value="ten"', 1))
    with pytest.raises(SystemDescriptionError, match="plant.ssv.*SSV"):
        read_system(_write(root, tmp_path / "invalid_ssv.ssd"), allow_external_fmus=True)


def test_the_writer_writes_transformations_back(fmu_dir):
    system = _closed_loop_variant(fmu_dir, 0.1)
    read = parse_ssd(to_xml(system), system.base_dir, "round trip", allow_external_fmus=True)
    assert read.connections == system.connections
    assert sum(c.transformation is not None for c in read.connections) == 2


# ------------------------------------------------------------------ third-party masters
def _require(module: str):
    import importlib.util

    if importlib.util.find_spec(module) is None:
        pytest.skip(f"{module} is not installed (pip install -e '.[interop]')")


@pytest.mark.slow
@pytest.mark.interop
@pytest.mark.parametrize("master", ["libcosim", "fmpy.ssp"])
def test_the_ssp_of_a_run_with_integer_looking_overrides_reproduces_it(master, fmu_dir, tmp_path):
    """`--set plant.M=4 --set controller.M=3`: the .ssp that states the run makes libcosim and
    fmpy.ssp run M = 4 and 3, as the project's master did (Jacobi, same start)."""
    _require({"libcosim": "libcosimpy", "fmpy.ssp": "fmpy"}[master])
    step, stop = 5e-4, 0.3
    system = builtin_system("paper", fmu_dir, stop)
    for component, values in split_assignments(OVERRIDES).items():
        system.component(component).parameters.update(values)
    ssp = write_ssp(system, tmp_path / "overrides.ssp")
    variables = ["plant.theta", "plant.gamma_tip", "controller.qhat[1]"]
    ran = interop.run_isolated(master, ssp, step, stop, variables)
    options = dict(ordering="jacobi", initial_exchange=interop.INITIAL_EXCHANGE[master],
                   output_interval=step, step=step)
    expected = simulate(system, **options).signals[1:]
    default_m = simulate(builtin_system("paper", fmu_dir, stop), **options).signals[1:]
    for name in variables:
        np.testing.assert_allclose(ran[name], expected[name], rtol=0,
                                   atol=1e-9 * np.max(np.abs(expected[name])), err_msg=name)
    # M matters: the default-M run is 1000x farther away than the tolerance
    assert np.max(np.abs(expected["plant.theta"] - default_m["plant.theta"])) > 1e-6


@pytest.mark.interop
def test_external_ssv_and_transformations_run_the_same_in_libcosim(fmu_dir, tmp_path):
    """The .ssp with .ssv parameter files and LinearTransformations: libcosim agrees with the
    project's master (Jacobi, consistent start) to round-off."""
    _require("libcosimpy")
    step, stop = 5e-4, 0.2
    system = _closed_loop_variant(fmu_dir, stop)
    fmus = {f"resources/{system.fmu_path(c).name}": system.fmu_path(c) for c in system.components}
    root = _tree(system, {c.name: f"resources/{system.fmu_path(c).name}" for c in system.components})
    _externalize(root, "plant", tmp_path, "resources/plant.ssv")
    _externalize(root, "actuator", tmp_path, "resources/actuator.ssv")
    ssp = _package(root, fmus, {"resources/plant.ssv": tmp_path / "resources/plant.ssv",
                                "resources/actuator.ssv": tmp_path / "resources/actuator.ssv"},
                   tmp_path / "external.ssp")
    variables = ["plant.theta", "plant.theta_dot", "plant.gamma_tip", "controller.qhat[1]",
                 "actuator.effectiveness[3]"]
    ran = interop.run_isolated("libcosim", ssp, step, stop, variables)
    expected = interop.project_reference(ssp, step, stop, variables,
                                         initial_exchange=interop.INITIAL_EXCHANGE["libcosim"])
    assert ran["plant.theta"][0] == pytest.approx(1.3, abs=1e-3)          # the .ssv applied
    assert ran["actuator.effectiveness[3]"][-1] == 0.6
    for name in variables:
        np.testing.assert_allclose(ran[name], expected[name], rtol=0,
                                   atol=1e-9 * max(1.0, np.max(np.abs(expected[name]))),
                                   err_msg=name)

"""Duplicate and impossible SSP content is refused, naming the file, the set or unit and the name.

* two ``ssv:Parameter`` of one name in one ``ssv:ParameterSet`` (the last won silently);
* a unit whose BaseUnit factor is 0, negative, NaN, infinite or subnormal, or whose offset is
  not finite, in ``ssd:Units`` / ``ssv:Units`` (a ZeroDivisionError traceback, or a silently
  applied negative factor) and in an FMU's UnitDefinitions that a connection converts between;
  two units of one name.

Independent expectation: a mass of 3500 g with a unit of factor -0.001 would be M = -3.5 kg, of
factor 0 a division by zero; every such file is refused before any block runs.
"""

from __future__ import annotations

import zipfile
from pathlib import Path

import pytest
from lxml import etree

from orchestration.cli.main import main
from orchestration.master.simulation import simulate
from orchestration.system.builtin import builtin_system
from orchestration.system.description import SystemDescriptionError
from orchestration.system.ssp import NS, read_system, to_xml

SSD, SSC, SSV = (f"{{{NS[p]}}}" for p in ("ssd", "ssc", "ssv"))
SUBNORMAL = 5e-324
IMPOSSIBLE_FACTORS = ["0", "-0.001", "NaN", "INF", "-INF", repr(SUBNORMAL), "-0"]


def _mass_system(fmu_dir, folder: Path, parameters: str, units: str) -> Path:
    """The free system with a system-level .ssv ``mass.ssv`` (prefix plant.) of ``parameters``
    and ``units`` (SSV XML fragments); the .ssd's path."""
    system = builtin_system("free", fmu_dir)
    root = etree.fromstring(to_xml(system, {"plant": str(fmu_dir / "TimoshenkoArm.fmu")}))
    (folder / "mass.ssv").write_text(
        f'<ssv:ParameterSet xmlns:ssv="{NS["ssv"]}" xmlns:ssc="{NS["ssc"]}" version="1.0" '
        f'name="mass">\n<ssv:Parameters>\n{parameters}\n</ssv:Parameters>\n'
        f'<ssv:Units>\n{units}\n</ssv:Units>\n</ssv:ParameterSet>\n')
    xsystem = root.find(f"{SSD}System")
    bindings = etree.Element(f"{SSD}ParameterBindings")
    etree.SubElement(bindings, f"{SSD}ParameterBinding", source="mass.ssv", prefix="plant.")
    xsystem.insert(list(xsystem).index(xsystem.find(f"{SSD}Elements")), bindings)
    ssd = folder / "mass.ssd"
    ssd.write_bytes(etree.tostring(root, xml_declaration=True, encoding="UTF-8"))
    return ssd


GRAMS = '<ssv:Parameter name="M"><ssv:Real value="3500" unit="g"/></ssv:Parameter>'


def _gram(factor: str = "0.001", offset: str | None = None) -> str:
    extra = f' offset="{offset}"' if offset is not None else ""
    return f'<ssc:Unit name="g"><ssc:BaseUnit kg="1" factor="{factor}"{extra}/></ssc:Unit>'


def test_the_valid_unit_converts(fmu_dir, tmp_path):
    read = read_system(_mass_system(fmu_dir, tmp_path, GRAMS, _gram()), allow_external_fmus=True)
    assert read.component("plant").parameters["M"] == pytest.approx(3.5, rel=1e-15)


@pytest.mark.parametrize("factor", IMPOSSIBLE_FACTORS)
def test_an_impossible_factor_is_refused_naming_the_unit_and_the_file(fmu_dir, tmp_path, factor):
    ssd = _mass_system(fmu_dir, tmp_path, GRAMS, _gram(factor))
    with pytest.raises(SystemDescriptionError) as info:
        read_system(ssd, allow_external_fmus=True)
    text = str(info.value)
    assert "mass.ssv" in text and "unit 'g'" in text and "factor = " in text, text
    assert "must be a finite number > 0" in text, text


@pytest.mark.parametrize("offset", ["NaN", "INF", "-INF"])
def test_a_non_finite_offset_is_refused(fmu_dir, tmp_path, offset):
    ssd = _mass_system(fmu_dir, tmp_path, GRAMS, _gram(offset=offset))
    with pytest.raises(SystemDescriptionError, match=r"mass.ssv line \d+: unit 'g': BaseUnit "
                                                     r"offset = .* must be finite"):
        read_system(ssd, allow_external_fmus=True)


def test_the_cli_refuses_a_zero_factor_with_exit_2_and_no_traceback(fmu_dir, tmp_path, capsys):
    ssd = _mass_system(fmu_dir, tmp_path, GRAMS, _gram("0"))
    status = main(["run", str(ssd), "--stop-time", "0.01", "--no-figures", "--quiet",
                   "--allow-external-fmus",
                   "--out", str(tmp_path / "out"), "--fmu-dir", str(fmu_dir)])
    captured = capsys.readouterr()
    assert status == 2 and "Traceback" not in captured.out + captured.err
    assert "unit 'g'" in captured.err and "factor = 0.0" in captured.err, captured.err


def test_two_units_of_one_name_are_refused(fmu_dir, tmp_path):
    ssd = _mass_system(fmu_dir, tmp_path, GRAMS, _gram("0.001") + "\n" + _gram("1000"))
    with pytest.raises(SystemDescriptionError, match=r"mass.ssv: two ssc:Unit named 'g' "
                                                     r"\(lines \d+ and \d+\)"):
        read_system(ssd, allow_external_fmus=True)


def test_two_parameters_of_one_name_in_one_set_are_refused_naming_both(fmu_dir, tmp_path):
    twice = GRAMS + '\n<ssv:Parameter name="M"><ssv:Real value="2"/></ssv:Parameter>'
    ssd = _mass_system(fmu_dir, tmp_path, twice, _gram())
    with pytest.raises(SystemDescriptionError) as info:
        read_system(ssd, allow_external_fmus=True)
    text = str(info.value)
    assert ("mass.ssv: ssv:ParameterSet 'mass': two ssv:Parameter named 'M' (lines 3 and 4)"
            in text), text


def test_an_inline_set_with_a_duplicate_is_refused_too(fmu_dir, tmp_path):
    system = builtin_system("paper", fmu_dir, 0.1)
    root = etree.fromstring(to_xml(system, {c.name: str(system.fmu_path(c))
                                            for c in system.components}))
    parameter = root.find(f".//{SSD}Component[@name='plant']//{SSV}Parameter")
    parameter.addnext(etree.fromstring(etree.tostring(parameter)))
    ssd = tmp_path / "twice.ssd"
    ssd.write_bytes(etree.tostring(root, xml_declaration=True, encoding="UTF-8"))
    with pytest.raises(SystemDescriptionError,
                       match=rf"twice.ssd line \d+ \(inline ParameterSet\): ssv:ParameterSet "
                             rf"'\w+': two ssv:Parameter named '{parameter.get('name')}'"):
        read_system(ssd, allow_external_fmus=True)


def test_bindings_of_one_parameter_in_two_sets_still_take_the_later(fmu_dir, tmp_path):
    """SSP 1.0: a later binding replaces an earlier one; only duplicates within a set are
    refused."""
    ssd = _mass_system(fmu_dir, tmp_path, GRAMS, _gram())
    root = etree.parse(str(ssd)).getroot()
    component = root.find(f".//{SSD}Component[@name='plant']")
    assert component.find(f".//{SSV}Parameter[@name='M']") is not None   # bound there too
    read = read_system(ssd, allow_external_fmus=True)
    assert read.component("plant").parameters["M"] == pytest.approx(3.5, rel=1e-15)


def _with_unit_factor(fmu: Path, out: Path, variable: str, unit: str, factor: str) -> Path:
    """A copy of ``fmu`` whose ``variable`` is declared in ``unit``, defined with ``factor``
    (a literal) of rad/s."""
    with zipfile.ZipFile(fmu) as source, zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as target:
        for item in source.infolist():
            data = source.read(item.filename)
            if item.filename == "modelDescription.xml":
                root = etree.fromstring(data)
                etree.SubElement(etree.SubElement(root.find("UnitDefinitions"), "Unit", name=unit),
                                 "BaseUnit", rad="1", s="-1", factor=factor)
                root.find(f"ModelVariables/ScalarVariable[@name='{variable}']/Real").set("unit", unit)
                data = etree.tostring(root, xml_declaration=True, encoding="UTF-8")
            target.writestr(item, data)
    return out


@pytest.mark.parametrize("factor", ["0", "-0.001", "nan", repr(SUBNORMAL)])
def test_an_fmu_unit_a_connection_converts_is_refused_naming_the_fmu(fmu_dir, tmp_path, factor):
    """The plant declares theta_dot in a unit of its own; the connection into the controller's
    rad/s would divide by it (or flip the sign): refused before the run, naming the unit and
    the FMU."""
    arm = _with_unit_factor(fmu_dir / "TimoshenkoArm.fmu", tmp_path / "TimoshenkoArm_odd.fmu",
                            "theta_dot", "odd/s", factor)
    system = builtin_system("paper", fmu_dir, 0.1)
    system.component("plant").source = str(arm)
    with pytest.raises(SystemDescriptionError) as info:
        simulate(system, step=1e-3)
    text = str(info.value)
    assert "unit 'odd/s' of the UnitDefinitions of FMU TimoshenkoArm" in text, text
    assert "factor = " in text and "must be a finite number > 0" in text, text


def test_a_conversion_that_overflows_is_refused():
    from orchestration.system.units import Unit, conversion

    huge, tiny = Unit("huge", (0, 1) + (0,) * 6, 1e300), Unit("tiny", (0, 1) + (0,) * 6, 1e-300)
    assert conversion(huge, huge, "huge", "huge") == (1.0, 0.0)
    with pytest.raises(ValueError, match="out of the range of a double"):
        conversion(huge, tiny, "huge", "tiny")
    with pytest.raises(ValueError, match="out of the range of a double"):   # underflows to 0
        conversion(tiny, huge, "tiny", "huge")

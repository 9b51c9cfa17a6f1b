"""`timoshenko-cosim params`: the rows agree with an independent reading of the FMUs' model
descriptions and of the .ssd that `timoshenko-cosim ssp` writes; every parameter of every
block is listed once; --json round-trips; bad targets are one-line errors with exit 2."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from dataclasses import asdict
from pathlib import Path

import pytest

from fmus.blocks import BLOCKS
from model_xml import fmu_variables, ssd_system, write_builtin_systems
from orchestration.cli import main as cli
from orchestration.cli.params import ParameterRow, format_range, format_value, target_rows

ROOT = Path(__file__).resolve().parents[2]


def _cli(capsys, *args) -> tuple[int, str, str]:
    code = cli.main(["params", *args])
    out, err = capsys.readouterr()
    return code, out, err


def _json_rows(capsys, fmu_dir, *targets) -> list[dict]:
    code, out, err = _cli(capsys, *targets, "--json", "--fmu-dir", str(fmu_dir))
    assert code == 0, err
    return json.loads(out)


@pytest.fixture(scope="module")
def paper_ssd(fmu_dir, tmp_path_factory) -> Path:
    """The folder with paper/baseline/free .ssd and .ssp, as `timoshenko-cosim ssp` writes them."""
    return write_builtin_systems(fmu_dir, tmp_path_factory.mktemp("ssp"))


def _expected(ssd: Path) -> list[dict]:
    """The rows of a system from its .ssd and its FMUs' modelDescription.xml, read directly."""
    sources, bindings, fed = ssd_system(ssd)
    rows = []
    for component, fmu in sources.items():
        identifier, variables = fmu_variables(fmu)
        for name, v in variables.items():
            if v["causality"] == "parameter" or (v["causality"] == "input"
                                                  and (component, name) not in fed):
                bound = name in bindings[component]
                rows.append({"component": component, "fmu": identifier, "name": name,
                             "value": bindings[component][name] if bound else v["start"],
                             "start": v["start"], "bound": bound, "unit": v["unit"],
                             "min": v["min"], "max": v["max"], "type": v["type"],
                             "causality": v["causality"], "variability": v["variability"],
                             "description": v["description"]})
    return rows


@pytest.mark.parametrize("system", ["paper", "baseline", "free"])
def test_rows_agree_with_the_model_descriptions_and_the_ssd(system, fmu_dir, paper_ssd, capsys):
    rows = _json_rows(capsys, fmu_dir, system)
    expected = _expected(paper_ssd / f"{system}.ssd")
    assert [(r["component"], r["name"]) for r in rows] == [(e["component"], e["name"])
                                                           for e in expected]
    for row, want in zip(rows, expected):
        assert row["system"] == system
        for key, value in want.items():
            if key in ("value", "start") and isinstance(value, float):
                # pythonfmu writes start values with 16 digits: pi/3 + 0.1 is off by 1 ulp
                assert math.isclose(row[key], value, rel_tol=1e-15), (row["name"], key)
            else:
                assert row[key] == value, (row["name"], key)
        assert type(row["value"]) is type(want["value"]), row["name"]


def test_every_parameter_of_every_block_appears_exactly_once(fmu_dir, capsys):
    rows = _json_rows(capsys, fmu_dir, "paper", "baseline.controller")
    listed: dict[str, list[str]] = {}
    for row in rows:
        if row["causality"] == "parameter":
            listed.setdefault(row["fmu"], []).append(row["name"])
    for fmu in BLOCKS:
        _, variables = fmu_variables(fmu_dir / f"{fmu}.fmu")
        parameters = [n for n, v in variables.items() if v["causality"] == "parameter"]
        assert parameters and sorted(listed[fmu]) == sorted(parameters), fmu
        assert len(set(listed[fmu])) == len(listed[fmu]), fmu
    assert len(listed) == len(BLOCKS)


def test_json_parses_and_round_trips(fmu_dir, capsys):
    code, out, _ = _cli(capsys, "controller", "--json", "--fmu-dir", str(fmu_dir))
    rows = json.loads(out)
    assert code == 0 and json.loads(json.dumps(rows)) == rows
    fields = set(ParameterRow.__dataclass_fields__) | {"kind"}
    assert all(set(row) == fields for row in rows)
    rebuilt = [ParameterRow(**{k: v for k, v in row.items() if k != "kind"}) for row in rows]
    assert rebuilt == target_rows("controller", fmu_dir)
    by_name = {row["name"]: row for row in rows}
    assert by_name["derivative_mode"]["value"] == 0 and by_name["derivative_mode"]["type"] == "Integer"
    assert by_name["theta_d"]["value"] == math.pi / 3 and by_name["theta_d"]["bound"] is True
    assert by_name["qhat_initial[1]"]["bound"] is False and by_name["k"]["kind"] == "fixed"


def test_text_table_is_aligned_and_grouped_per_component(fmu_dir, capsys):
    code, out, _ = _cli(capsys, "paper", "--fmu-dir", str(fmu_dir))
    assert code == 0
    blocks = out.split("\n\n")
    assert [b.splitlines()[0].split(" (")[0] for b in blocks[:3]] == [
        "paper.plant", "paper.controller", "paper.actuator"]
    expected = {(r.component, r.name): asdict(r) for r in target_rows("paper", fmu_dir)}
    for block in blocks[:3]:
        header, columns, *lines = block.splitlines()
        component = header.split(" (")[0].split(".")[1]
        offsets = [columns.index(c) for c in ("value", "unit", "range", "kind", "from")]
        assert len(lines) == int(header.split(", ")[1].split()[0])
        for line in lines:
            name = line.split()[0]
            row = expected[(component, name)]
            cells = [line[a:b].strip() for a, b in zip(offsets, offsets[1:] + [None])]
            assert cells[0] == format_value(row["value"])
            assert cells[1] == (row["unit"] or "")
            assert cells[2] == format_range(row["min"], row["max"])
    assert "arm_length" in out and "theta_d" in out and "tip_force_effectiveness" in out


def test_values_print_as_set_takes_them():
    assert [format_value(v) for v in (10.0, 0.001, math.pi / 3, True, 40, -0.3)] == [
        "10", "0.001", "1.0471975511965976", "true", "40", "-0.3"]
    assert float(format_value(math.pi / 3)) == math.pi / 3
    assert [format_range(0.0, None), format_range(2, 4000), format_range(None, None)] == [
        ">= 0", "[2, 4000]", ""]


@pytest.mark.parametrize("target, words", [
    ("contoller", ["unknown target 'contoller'", "did you mean 'controller'",
                   "paper, baseline, free", "plant, controller, actuator", ".fmu, .ssd or .ssp"]),
    ("baseline.nope", ["no component 'nope' in the system 'baseline'",
                       "plant, controller, actuator"]),
    ("paper.", ["unknown target 'paper.'", "did you mean 'paper'"]),
    ("", ["unknown target ''", "SYSTEM.COMPONENT"]),
    ("nope.fmu", ["FMU file nope.fmu does not exist"]),
    ("README.md", ["README.md is neither an FMU nor a system file"]),
])
def test_an_unknown_target_is_a_one_line_error_with_exit_2(target, words, fmu_dir):
    done = subprocess.run([sys.executable, "-m", "orchestration.cli", "params", target,
                           "--fmu-dir", str(fmu_dir)], cwd=ROOT, capture_output=True, text=True)
    assert done.returncode == 2 and done.stdout == ""
    assert done.stderr.count("\n") == 1 and done.stderr.startswith("error: params: ")
    for word in words:
        assert word in done.stderr


def test_a_lone_fmu_file_lists_its_parameters_and_start_values(fmu_dir, capsys):
    fmu = fmu_dir / "FaultyActuator.fmu"
    rows = _json_rows(capsys, fmu_dir, str(fmu))
    identifier, variables = fmu_variables(fmu)
    parameters = {n: v for n, v in variables.items() if v["causality"] == "parameter"}
    assert [r["name"] for r in rows] == list(parameters)
    for row in rows:
        assert (row["system"], row["component"], row["bound"]) == ("", identifier, False)
        assert row["value"] == row["start"] == parameters[row["name"]]["start"]
    code, out, _ = _cli(capsys, str(fmu))
    assert code == 0 and out.startswith("FaultyActuator (FaultyActuator, 24 values)")


@pytest.mark.parametrize("suffix", [".ssd", ".ssp"])
def test_a_system_file_lists_what_its_built_in_system_lists(suffix, fmu_dir, paper_ssd, capsys):
    from_file = _json_rows(capsys, fmu_dir, str(paper_ssd / f"baseline{suffix}"))
    builtin = _json_rows(capsys, fmu_dir, "baseline")
    assert from_file == builtin


def test_a_reader_that_stops_early_is_no_error(fmu_dir):
    """`params | head`: the pipe closes before the table is written."""
    process = subprocess.Popen([sys.executable, "-m", "orchestration.cli", "params", "paper",
                                "baseline", "--fmu-dir", str(fmu_dir)], cwd=ROOT,
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    process.stdout.close()  # no reader left: every write gets EPIPE
    err = process.stderr.read()
    assert process.wait() == 0 and err == ""


def test_params_reads_the_blocks_without_importing_them(fmu_dir):
    """The orchestration knows the blocks only by their model descriptions."""
    code = ("import sys; from orchestration.cli.params import target_rows; "
            f"rows = target_rows('paper', {str(fmu_dir)!r}) + target_rows('baseline', {str(fmu_dir)!r}); "
            "print(len(rows), sorted(m for m in sys.modules if m.split('.')[0] == 'fmus'))")
    done = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    count, imported = done.stdout.split(" ", 1)
    assert int(count) > 100 and imported.strip() == "[]"

"""The import rule of the blocks (fmus/build.py): a block's modules import only its own package
and what every FMU bundles beside it (``build.SHARED``), so that the FMU holds all it runs;
and the physics cores (every module of a block but its adapter ``fmu.py``) import no FMI code.

The imports are read from the source with ``ast``, relative ones resolved against the module's
package, so a function-level or conditional import counts too."""

from __future__ import annotations

import ast
import sys
from pathlib import Path

import pytest

from fmus import build
from fmus.blocks import BLOCKS as REGISTRY

FMUS = Path(build.__file__).resolve().parent
BLOCKS = sorted({block.package for block in REGISTRY.values()})
#: what the project's own code is (imports of anything else are third-party)
PROJECT = ("fmus", "orchestration", "benchmarks", "tests")
#: FMI code: the shared adapter and pythonfmu
FMI = ("fmus._fmi", "pythonfmu")


def _is_module(name: str) -> bool:
    """Whether the dotted ``name`` is a module or package of the project's tree."""
    path = FMUS.parent.joinpath(*name.split("."))
    return path.is_dir() or path.with_suffix(".py").is_file()


def imports(path: Path) -> list[tuple[int, str]]:
    """(line, absolute dotted module name) of every import in ``path``: ``from a import b`` is
    ``a.b`` where b is a module, else ``a``."""
    package = path.relative_to(FMUS.parent).with_suffix("").parts[:-1]
    found = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            found += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            parts = list(package[:len(package) - node.level + 1]) if node.level else []
            base = ".".join(parts + ([node.module] if node.module else []))
            for alias in node.names:
                name = f"{base}.{alias.name}"
                found.append((node.lineno, name if _is_module(name) else base))
    return found


def _inside(name: str, roots) -> bool:
    return any(name == root or name.startswith(root + ".") for root in roots)


def violations(block: str) -> list[str]:
    """The imports of ``block``'s modules that break the rule, as ``file:line: name``."""
    allowed = build.allowed_imports(block)
    bad = []
    for path in sorted((FMUS / block).rglob("*.py")):
        for line, name in imports(path):
            where = f"{path.relative_to(FMUS.parent)}:{line}: {name}"
            if _inside(name, PROJECT) and not _inside(name, allowed):
                bad.append(where)
            elif path.name != "fmu.py" and _inside(name, FMI):
                bad.append(where + " (FMI code in a physics core)")
    return sorted(set(bad), key=bad.index)


@pytest.mark.parametrize("block", BLOCKS)
def test_a_block_imports_only_its_package_and_the_shared_code(block):
    assert not violations(block)


@pytest.mark.parametrize("identifier", sorted(REGISTRY))
def test_the_rule_is_what_the_build_bundles(identifier, tmp_path):
    block = REGISTRY[identifier]
    build._stage_bundle(block, tmp_path / "bundle")
    bundled = {f"fmus.{Path(p.name).stem}" for p in (tmp_path / "bundle").iterdir()} - {
        "fmus.__init__"}
    assert bundled == build.allowed_imports(block.package)


def test_the_rule_names_the_shared_modules():
    assert {"actuator", "controller", "plant"} <= set(BLOCKS)   # the registry's packages
    assert build.allowed_imports("plant") == {"fmus.plant", "fmus.interface", "fmus._checks",
                                               "fmus._fmi"}


def test_the_check_catches_an_import_of_another_block_or_of_the_orchestration(tmp_path, monkeypatch):
    """The rule fails on a core that reaches into another block, the orchestration, or FMI code."""
    fake = tmp_path / "fmus"
    (fake / "plant").mkdir(parents=True)
    (fake / "controller").mkdir()
    (fake / "_fmi").mkdir()
    for name in ("__init__.py", "interface.py", "_checks.py", "controller/__init__.py",
                 "controller/laws.py", "_fmi/__init__.py", "_fmi/slave.py"):
        (fake / name).write_text("")
    (fake / "plant" / "__init__.py").write_text("")
    (fake / "plant" / "arm.py").write_text(
        "from .. import _checks, interface\nfrom . import fmu\n"
        "from ..controller.laws import x\nimport orchestration.master.simulation\n"
        "def f():\n    from .._fmi import slave\n")
    (fake / "plant" / "fmu.py").write_text("from .._fmi.slave import CoSimulationSlave\n")
    monkeypatch.setattr(sys.modules[__name__], "FMUS", fake)
    bad = violations("plant")
    assert [entry.split(": ", 1)[1] for entry in bad] == [
        "fmus.controller.laws", "orchestration.master.simulation",
        "fmus._fmi.slave (FMI code in a physics core)"], bad

"""``timoshenko-cosim new ROLE NAME``: a block of one's own, outside the repository.

It writes a small package that works with the installed timoshenko-cosim alone: the law to edit
(plain Python), the project's adapter around it with the role's interface (``ROLES`` of
fmus/interface.py: inputs, outputs, units and the direct feedthrough it declares and has), a
test that runs its FMU in the paper's loop against the law, the one command that builds the FMU
(``python make_fmu.py``, through :func:`fmus.build.build_fmu` with the block beside the
registry's) and a README. The texts are fmus/templates/*.tmpl.
"""

from __future__ import annotations

import importlib.util
import keyword
import re
from pathlib import Path
from string import Template

from .blocks import BLOCKS
from .roles import ROLES

TEMPLATES = Path(__file__).resolve().parent / "templates"

_IDENTIFIER = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")


class NewBlockError(ValueError):
    """A ``new`` request that cannot be written (the message names the value and what is allowed)."""


def package_name(identifier: str) -> str:
    """The Python package of block ``identifier``: its name in snake case (MyPD -> my_pd)."""
    return re.sub(r"([a-z0-9])([A-Z])", r"\1_\2", identifier).lower()


def new_block(role: str, identifier: str, out: Path | str | None = None) -> list[Path]:
    """Write the package of a ``role`` block named ``identifier`` (its model identifier) into
    ``out`` (default ./<identifier>), a folder that is new or empty; the files written.
    NewBlockError for an unknown role, a name that is no identifier or taken, a folder in use."""
    if role not in ROLES:
        raise NewBlockError(f"role {role!r}: allowed: {', '.join(ROLES)}")
    if not _IDENTIFIER.match(identifier) or keyword.iskeyword(identifier):
        raise NewBlockError(f"NAME {identifier!r} is not a valid model identifier: letters, "
                            "digits and _, starting with a letter (e.g. MyController)")
    if identifier in {*BLOCKS, *(f"{name}C" for name in BLOCKS)}:
        raise NewBlockError(f"NAME {identifier!r} is the name of one of the project's FMUs "
                            f"({', '.join(BLOCKS)}, their C twins): choose another")
    package = package_name(identifier)
    if keyword.iskeyword(package) or importlib.util.find_spec(package) is not None:
        raise NewBlockError(f"NAME {identifier!r}: its package name {package!r} is a Python "
                            "module already: choose another NAME")
    out = Path(identifier if out is None else out)
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise NewBlockError(f"--out {out}: {'not empty' if out.is_dir() else 'a file'}; "
                            "a new block needs a new or empty folder")
    fields = dict(identifier=identifier, package=package, role=role,
                  compare_command=f"compare --replace baseline:{role}=build/{identifier}.fmu",
                  interface=_interface_table(role), feedthrough=_feedthrough_text(role))
    files = {f"{package}/__init__.py": f'"""{identifier}: a {role} block (README.md)."""\n',
             f"{package}/law.py": _filled(f"law_{role}.py.tmpl", fields),
             f"{package}/role.py": _role_module(role),
             f"{package}/fmu.py": _filled("fmu.py.tmpl", fields),
             "make_fmu.py": _filled("make_fmu.py.tmpl", fields),
             "test_block.py": _filled("test_block.py.tmpl", fields),
             "README.md": _filled("README.md.tmpl", fields)}
    written = []
    for name, text in files.items():
        path = out / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
        written.append(path)
    return written


def _filled(template: str, fields: dict) -> str:
    return Template((TEMPLATES / template).read_text()).substitute(fields)


def _role_module(role: str) -> str:
    """The package's role.py: the role's interface as ROLES has it, written out."""
    interface = ROLES[role]
    lines = [f'"""The interface of the {role} role: fmus/roles.py ROLES["{role}"] as it was when '
             '`timoshenko-cosim new` wrote this\npackage (inputs and outputs as (name, unit, '
             'description); whether the outputs depend directly on\nthe inputs). The FMU '
             'declares exactly this."""', ""]
    for name, variables in (("INPUTS", interface.inputs), ("OUTPUTS", interface.outputs)):
        lines.append(f"{name} = (")
        lines += [f"    {variable!r}," for variable in variables]
        lines.append(")")
    lines.append(f"FEEDTHROUGH = {interface.feedthrough!r}")
    return "\n".join(lines) + "\n"


def _interface_table(role: str) -> str:
    """The role's inputs and outputs as a Markdown table, from ROLES."""
    interface = ROLES[role]
    rows = ["| | name | unit | what it is |", "|---|---|---|---|"]
    for kind, variables in (("input", interface.inputs), ("output", interface.outputs)):
        rows += [f"| {kind} | `{name}` | {unit} | {text} |" for name, unit, text in variables]
    return "\n".join(rows)


def _feedthrough_text(role: str) -> str:
    if ROLES[role].feedthrough:
        return ("Its outputs depend directly on its inputs (direct feedthrough, declared in its "
                "model description): the adapter computes them when they are read, from the "
                "inputs as set at that communication point. A block that computes them only in "
                "fmi2DoStep gives every reader the previous step's values, one step late (at "
                "t = 0 its start values), and the run warns about it.")
    return ("Its outputs depend on its state only, not on the inputs set at the same "
            "communication point (no direct feedthrough, declared in its model description): "
            "`outputs` must not use `inputs`; the inputs act through `advance`, held over the "
            "step.")

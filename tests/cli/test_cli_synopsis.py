"""docs/command-line.md's synopsis and the command line agree: it names every subcommand of the
registry (``orchestration.cli.subcommands``) and no other, and every option it shows for a
subcommand is one of that subcommand's parser."""

from __future__ import annotations

import re
from pathlib import Path

from orchestration.cli.main import subcommand_parsers
from orchestration.cli.subcommands import SUBCOMMANDS, names

ROOT = Path(__file__).resolve().parents[2]


def _synopsis() -> dict[str, set[str]]:
    """{subcommand: the options its synopsis lines show}, read from docs/command-line.md."""
    text = (ROOT / "docs" / "command-line.md").read_text()
    section = text[text.index("## Synopsis"):]
    section = section[:section.index("\n## ", 1)]
    shown: dict[str, set[str]] = {}
    current = None
    for line in section.splitlines():
        code = line.split("#")[0]
        start = re.match(r"\s+timoshenko-cosim ([a-z-]+)", code)
        if start:
            current = start.group(1)
            shown.setdefault(current, set())
        if current is not None:
            shown[current] |= set(re.findall(r"(?<![\w-])--[a-z][a-z0-9-]*", code))
    return shown


def test_the_synopsis_names_every_subcommand_and_no_other():
    shown = set(_synopsis())
    assert shown - {"--version"} == set(names()), (
        f"missing: {sorted(set(names()) - shown)}, unknown: {sorted(shown - set(names()))}")


def test_every_option_of_the_synopsis_is_one_of_its_subcommand():
    parsers = subcommand_parsers()
    unknown = {name: sorted(options - set(parsers[name]._option_string_actions))
               for name, options in _synopsis().items() if name in parsers}
    assert not any(unknown.values()), {k: v for k, v in unknown.items() if v}


def test_the_parser_has_the_registry_s_subcommands_in_its_order():
    assert list(subcommand_parsers()) == names() == [module.NAME for module in SUBCOMMANDS]
    for module in SUBCOMMANDS:  # the shape every subcommand module has
        assert isinstance(module.HELP, str) and callable(module.add_arguments) and callable(module.run)
